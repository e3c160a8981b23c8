"""Scripted sensor faults (reliability tests), applied to a synthesized log; see :class:`sensors.spec.FaultSpec`.

A fault acts on the rows whose time stamp lies in ``[start_s, start_s + duration_s]`` (a spike: the first
row of its channel at or after ``start_s``).  Every fault applied is returned as a record (kind, sensor,
the rows touched) for :class:`sensors.errors.RealizedErrors`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ahrs.geomag import NT
from ahrs.sensor_log import SensorLog
from sensors.spec import FaultSpec

GYRO_BITS = np.array([1, 2, 4], dtype=np.uint8)   # overrange bitmask: bits 0-2 gyro x, y, z
ACCEL_BITS = np.array([8, 16, 32], dtype=np.uint8)  # bits 3-5 accelerometer x, y, z


def _channel(log: SensorLog, sensor: str) -> tuple[str, float]:
    """(SensorLog attribute, scale from the fault's magnitude unit to the stored quantity)."""
    return {"gyro": ("dtheta_b", 1.0), "imu": ("dtheta_b", 1.0), "accel": ("dv_b", 1.0), "mag": ("mag_b", NT),
            "tas": ("tas", 1.0), "alt": ("alt", 1.0)}[sensor]


def apply_faults(log: SensorLog, overrange: np.ndarray, faults: tuple[FaultSpec, ...], imu_dt: float):
    """Apply ``faults`` in order to a copy of ``log``; returns ``(log, overrange, records)``.

    ``overrange`` is the per-row uint8 bitmask (:data:`GYRO_BITS`, :data:`ACCEL_BITS`); increments scale
    rate-unit magnitudes by ``imu_dt``.
    """
    arrays = {f.name: np.array(getattr(log, f.name), copy=True) for f in dataclasses.fields(log)}
    over = np.array(overrange, dtype=np.uint8, copy=True)
    records = []
    for fault in faults:
        t = arrays["t_s"]
        in_win = (t >= fault.start_s) & (t <= fault.start_s + fault.duration_s)
        attr, scale = _channel(log, fault.sensor)
        x = arrays[attr]
        axes = slice(None) if fault.axis is None else fault.axis
        present = np.ones(t.shape, bool) if attr in ("dtheta_b", "dv_b") else ~np.isnan(x if x.ndim == 1 else x[:, 0])
        rate_scale = imu_dt if attr in ("dtheta_b", "dv_b") else 1.0
        kind = fault.kind
        rows = np.flatnonzero(in_win & present)
        if kind == "dropout":
            if fault.sensor == "imu":
                keep = ~in_win
                arrays = {k: v[keep] for k, v in arrays.items()}
                over = over[keep]
            else:
                x[rows] = np.nan
        elif kind == "nan":
            if fault.sensor == "imu":
                arrays["dtheta_b"][rows] = np.nan
                arrays["dv_b"][rows] = np.nan
            else:
                x[rows] = np.nan
        elif kind == "spike":
            cand = np.flatnonzero((t >= fault.start_s) & present)
            rows = cand[:1]
            if x.ndim == 1:
                x[rows] += fault.magnitude * scale * rate_scale
            else:
                x[rows, axes] += fault.magnitude * scale * rate_scale
        elif kind == "stuck":
            before = np.flatnonzero((t <= fault.start_s) & present)
            src = before[-1] if before.size else (rows[0] if rows.size else None)
            if src is not None:
                x[rows] = x[src]
        elif kind == "saturation":
            lim = np.deg2rad(fault.magnitude) * imu_dt
            d = arrays["dtheta_b"]
            hit = in_win[:, None] & (np.abs(d) > lim)
            d[:] = np.where(in_win[:, None], np.clip(d, -lim, lim), d)
            over |= (hit * GYRO_BITS).sum(axis=1).astype(np.uint8)
            rows = np.flatnonzero(hit.any(axis=1))
        elif kind == "mag_interference":
            m = arrays["mag_b"]
            mrows = np.flatnonzero(in_win & ~np.isnan(m[:, 0]))
            m[mrows, axes] += fault.magnitude * NT
            rows = mrows
        elif kind == "time_jump":
            rows = np.flatnonzero(t >= fault.start_s)
            arrays["t_s"] = t + np.where(t >= fault.start_s, fault.magnitude, 0.0)
        records.append({"kind": kind, "sensor": fault.sensor, "start_s": fault.start_s,
                        "duration_s": fault.duration_s, "magnitude": fault.magnitude, "axis": fault.axis,
                        "rows": int(rows.size), "first_row": int(rows[0]) if rows.size else None})
    return SensorLog(**arrays), over, records
