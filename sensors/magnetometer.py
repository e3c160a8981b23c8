"""Fluxgate magnetometer on the vertical tail: WMM2025 field, hard/soft iron, serial sampling and latency.

Model (T; body ``b`` FRD, sensor ``s``), for a sample measured at ``t_m``::

    p_n     = position of the fluxgate: CG + C_nb r_mag           (lever arm r_mag, body)
    m_n     = WMM2025 main field at p_n and the date (ahrs.geomag)
    m_b     = C_bn(t_m) m_n
    m_s     = (I + N) C_sb ((I + S) m_b + h + d(t_m)) + noise      (soft iron S, hard iron h, disturbance d)
    output  = round(m_s / quantum) * quantum, clipped to +-range

The attitude at ``t_m`` between truth samples is propagated exactly with the held body rate,
``q_nb(t_m) = q_nb[j] exp(omega_ib_b[j] (t_m - t_j) / 2)`` (the n-frame rotation over less than one step,
about 1e-7 rad, is neglected).  The sample arrives ``latency`` later and is delivered on the first IMU
row whose time stamp is at or after its arrival.
"""

from __future__ import annotations

import numpy as np

from ahrs import earth, geomag
from ahrs.rotations import quat_conj, quat_from_rotvec, quat_mul, rotate
from sensors.truth import Truth


def attitude_at(truth: Truth, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``q_nb`` at times ``t`` (s) by exact propagation from the previous truth sample; also that sample's index."""
    t0 = truth.t_s[0]
    dt = (truth.t_s[-1] - t0) / max(len(truth) - 1, 1)
    j = np.clip(np.floor((t - t0) / dt + 1e-9).astype(np.int64), 0, len(truth) - 1)
    h = t - truth.t_s[j]
    q = quat_mul(truth.q_nb[j], quat_from_rotvec(truth.omega_ib_b[j] * h[:, None]))
    return q, j


def sensor_position(truth: Truth, j: np.ndarray, q_nb: np.ndarray, r_b: np.ndarray):
    """Geodetic position (lat, lon, alt) of a point at ``r_b`` (m, body) from the CG at truth samples ``j``."""
    d_n = rotate(q_nb, np.broadcast_to(r_b, q_nb.shape[:-1] + (3,)))
    lat, lon, alt = truth.lat[j], truth.lon[j], truth.alt[j]
    r_n, r_e = earth.radii(lat)
    return (lat + d_n[:, 0] / (r_n + alt), lon + d_n[:, 1] / ((r_e + alt) * np.cos(lat)), alt - d_n[:, 2])


def body_field(truth: Truth, t_m: np.ndarray, r_b: np.ndarray, year: float,
               grid_s: float) -> tuple[np.ndarray, np.ndarray]:
    """True field in body axes ``m_b`` (T, (M, 3)) at the fluxgate at times ``t_m``; also ``m_n`` (M, 3)."""
    q, j = attitude_at(truth, t_m)
    lat, lon, alt = sensor_position(truth, j, q, r_b)
    m_n = geomag.field_n_along(t_m, lat, lon, alt, year, step_s=grid_s)
    return rotate(quat_conj(q), m_n), m_n


def apply_iron_and_sensor(m_b: np.ndarray, t_m: np.ndarray, soft: np.ndarray, hard: np.ndarray,
                          load_steps: list, C_sb: np.ndarray, nonorth: np.ndarray) -> np.ndarray:
    """``(I + N) C_sb ((I + S) m_b + h + d(t))`` for (M, 3) body fields (T), before noise and quantization."""
    m = m_b @ (np.eye(3) + soft).T + hard
    for t_step, dx, dy, dz in load_steps:
        m = m + np.where((t_m >= t_step)[:, None], np.array([dx, dy, dz]), 0.0)
    return m @ ((np.eye(3) + nonorth) @ C_sb).T


def quantize_round(x: np.ndarray, quantum: float, limit: float) -> np.ndarray:
    """Round to the nearest multiple of ``quantum`` (0 = none) and clip to ``+-limit``."""
    y = np.round(x / quantum) * quantum if quantum > 0 else x
    return np.clip(y, -limit, limit)
