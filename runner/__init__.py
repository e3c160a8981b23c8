"""runner: everything that does I/O: JSBSim, files, command line, reports, Rerun, MAVLink, Dask."""
