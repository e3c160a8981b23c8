"""The sensor log: what the AHRS receives, one row per IMU sample.  The AHRS's only input.

This is the in-memory form of the documented sensor-log file format (docs/sensor-log.md): increments
over ``(t_s[k-1], t_s[k]]`` in the IMU's axes, the magnetometer where a new serial sample arrived (NaN
elsewhere), air data where present (NaN elsewhere).  SI inside: the file's ``mag_*_nT`` columns are
tesla here.

IMU axes and body axes.  The IMU's axes ``s`` sit at the boresight measured at harmonization
(:attr:`SensorMeta.imu_boresight_roll_deg` etc., ZYX Euler angles of ``s`` relative to body FRD ``b``):
``C_bs = Rz(yaw) Ry(pitch) Rx(roll)``.  The AHRS rotates the increments into body axes with it before
anything else (:func:`to_body_axes`); with a zero boresight (the default) the increments are body FRD
as they stand.  What harmonization leaves (its one-sigma per axis, :attr:`SensorMeta.imu_boresight_sigma_deg`)
is an attitude error no filter can observe; the AHRS adds it to the covariance it outputs.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt

import numpy as np

from ahrs.rotations import Euler, dcm_from_euler

BORESIGHT_LIMIT_DEG = 10.0  # |boresight angle| the AHRS accepts (per-axis saturation and scale-factor states)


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
    gyro_bandwidth_hz: float = 0.0  # IMU: first-order bandwidth of the gyros (datasheet), Hz; 0: unknown
    accel_bandwidth_hz: float = 0.0  # IMU: likewise of the accelerometers
    # IMU boresight measured at harmonization: ZYX Euler angles of the IMU axes relative to body, deg
    imu_boresight_roll_deg: float = 0.0
    imu_boresight_pitch_deg: float = 0.0
    imu_boresight_yaw_deg: float = 0.0
    imu_boresight_sigma_deg: float = 0.0  # one-sigma per axis of the harmonization residual, deg


@dataclasses.dataclass
class SensorLog:
    """Struct of arrays, N rows.

    Attributes:
        t_s: sample time (end of the increment interval), s, (N,).
        dtheta_b: angle increments, rad, (N, 3), in the IMU's axes (body FRD after :func:`to_body_axes`).
        dv_b: velocity increments (integrated specific force), m/s, (N, 3), likewise.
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


def imu_boresight_C_bs(meta: SensorMeta) -> np.ndarray:
    """``C_bs = Rz(yaw) Ry(pitch) Rx(roll)`` (3, 3) of the metadata's IMU boresight: maps IMU axes to body."""
    e = Euler(roll=np.radians(np.float64(meta.imu_boresight_roll_deg)),
              pitch=np.radians(np.float64(meta.imu_boresight_pitch_deg)),
              heading=np.radians(np.float64(meta.imu_boresight_yaw_deg)))
    return np.asarray(dcm_from_euler(e), float)


def _has_boresight(meta: SensorMeta) -> bool:
    return any(float(getattr(meta, f"imu_boresight_{a}_deg", 0.0)) != 0.0 for a in ("roll", "pitch", "yaw"))


def to_body_axes(log: SensorLog, meta: SensorMeta) -> SensorLog:
    """The log with its IMU increments rotated into body axes: ``dtheta_b = C_bs @ dtheta_s``,
    ``dv_b = C_bs @ dv_s`` (:func:`imu_boresight_C_bs`).  The other columns (magnetometer: its own axes,
    calibrated by the compass swing; air data; temperature) are shared, not copied.  With a zero boresight
    the log itself is returned (the same object).  A row with a non-finite component becomes non-finite on
    all three axes (it is a bad row either way)."""
    if not _has_boresight(meta):
        return log
    C_bs = imu_boresight_C_bs(meta)
    return dataclasses.replace(log, dtheta_b=np.asarray(log.dtheta_b, float) @ C_bs.T,
                               dv_b=np.asarray(log.dv_b, float) @ C_bs.T)


def in_body_axes(log: SensorLog, meta: SensorMeta) -> tuple[SensorLog, SensorMeta]:
    """``(to_body_axes(log, meta), meta with the boresight angles zeroed)``: a pair that says "already in body
    axes", so that a function handing both on to others that call :func:`to_body_axes` again does not rotate
    twice.  The boresight sigma stays."""
    if not _has_boresight(meta):
        return log, meta
    return to_body_axes(log, meta), dataclasses.replace(meta, imu_boresight_roll_deg=0.0, imu_boresight_pitch_deg=0.0,
                                                         imu_boresight_yaw_deg=0.0)
