"""sensors: turns exact truth into what the AHRS's FPGA counters and serial ports deliver.

Pure computation (numpy, numba): no file, JSBSim, Rerun or MAVLink I/O.  Conventions: see :mod:`ahrs`.
"""
