"""The sensor log: what the AHRS receives, one row per IMU sample.  The AHRS's only input.

This is the in-memory form of the documented sensor-log file format (docs/sensor-log.md): increments
over ``(t_s[k-1], t_s[k]]`` in body FRD, the magnetometer where a new serial sample arrived (NaN
elsewhere), air data where present (NaN elsewhere).  SI inside: the file's ``mag_*_nT`` columns are
tesla here.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt

import numpy as np


@dataclasses.dataclass
class SensorMeta:
    """Metadata that travels beside a log: where and when it was recorded."""

    lat_deg: float
    lon_deg: float
    date: _dt.date
    imu_rate_hz: float
    start_heading_deg: float | None = None  # for a compass swing: the heading it started at
    alt_m: float = 0.0
    increments: str = "raw"  # "raw" pulse sums (the strapdown compensates coning/sculling) or "rotvec"
    mag_latency_s: float = 0.0  # magnetometer: measurement to its row (serial latency), s
    tas_lag_s: float = 0.0  # air-data computer: first-order lag of its TAS, s


@dataclasses.dataclass
class SensorLog:
    """Struct of arrays, N rows.

    Attributes:
        t_s: sample time (end of the increment interval), s, (N,).
        dtheta_b: angle increments, rad, (N, 3).
        dv_b: velocity increments (integrated specific force), m/s, (N, 3).
        mag_b: magnetometer, T, (N, 3); NaN on rows without a new sample.
        tas: true airspeed, m/s, (N,); NaN when absent.
        alt: pressure altitude, m, (N,); NaN when absent.
        temp_c: sensor temperature, degC, (N,); NaN when absent.
    """

    t_s: np.ndarray
    dtheta_b: np.ndarray
    dv_b: np.ndarray
    mag_b: np.ndarray
    tas: np.ndarray
    alt: np.ndarray
    temp_c: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])
