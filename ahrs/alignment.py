"""Initial alignment, on the ground or in flight: leveling from the accelerometers, heading from the
calibrated magnetometer, and the covariance of the attitude error that this alignment really has.

Model.  Over a short window the body frames ``b_k`` are related to the first one, ``b_0``, by the gyro
increments (``C_b0bk``, coning corrected).  The accelerometer minus the air-data mean acceleration,
averaged in ``b_0``, is ``f_b0 = -C_b0n g_n`` (eq. 7 with ``da = 0``), giving
``roll = atan2(-f_y, -f_z)``, ``pitch = atan2(f_x, hypot(f_y, f_z))``.  The field averaged in ``b_0`` and
levelled, ``m_l = Ry(pitch) Rx(roll) m_b0``, has horizontal direction ``atan2(m_lE, m_lN)``; since
``m_n = Rz(psi) m_l`` the true heading is ``psi = atan2(m_nE, m_nN) - atan2(m_lE, m_lN)`` with ``m_n`` from
the WMM (the declination is thereby included).

Covariance (``eps_n`` of :mod:`ahrs.ekf`).  Tilt: the mean specific force is wrong by ``df_b`` with covariance
``Sigma = Sigma_abar + (b_a^2 + sigma_f^2 / n) I + S``: what the caller's air-data mean may miss
(:func:`ahrs.run.initial_alignment`: a floor for steady flight and the ground, and a share of the centripetal
term about every axis, the TAS-rate fit error along the flow), the accelerometer bias, the noise averaged over
the window's filter intervals, and ``S``, the scatter of the window's ``ALIGN_BLOCKS`` block means about their
mean (what the acceleration did that the air data do not describe: a gust's, correlated over the window, so
``S`` is not divided by the block count; only with ``EkfSettings.align_window_scatter``, which the air-data
INS sets and the acceleration-model filters do not, see there).  A horizontal ``df_n = C_nb df_b`` tilts the
level by ``(eps_N, eps_E) = (df_E, -df_N) / g`` (:func:`tilt_covariance`).  So an error of the TAS rate tilts
about the pitch axis alone, a gust's lateral push about the roll axis.  Measured on flights 1-3 (seeds
1000-1019, the error at the start against its one-sigma, deg): about the roll axis 0.08 / 0.15, the pitch axis
0.27 / 0.32; the former isotropic ``sigma_t`` claimed 0.36 about both; in light turbulence the error is 0.4-5
deg, against 2.6-10 claimed (0.36 before).

Heading: the alignment nulls the heading residual ``eps_D + H_N eps_N + H_E eps_E + v = 0`` of
:func:`ahrs.ekf.heading_jacobian`, so ``eps = J (eps_N, eps_E, -v)`` with ``J=[[1,0,0],[0,1,0],[-H_N,-H_E,1]]``
and ``P = J blkdiag(P_tilt, sigma_v^2) J^T``: the tilt error leaks into heading through the dip of the field,
and the two are correlated.  ``sigma_v^2`` is the filter's white-equivalent variance of one level heading update
(:func:`ahrs.ekf.update_mag_heading`) over the updates the filter would make in the window (its samples, at most
one per filter interval), plus the swing's residual (``heading_floor_deg``), which no averaging removes: the
same information the filter's own updates would take from the window.  The former single-update variance claimed
1.1-1.2 deg against errors of 0.07-0.45 deg (mean NEES at the start 0.6, now 1.3-1.7; 3 is consistent).

The window sums run compiled (:func:`_window_sums`, numba); :func:`window_sums_reference` is the readable
numpy form they are tested against (``tests/test_speed_prep.py``).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from ahrs.ekf import DEG, EkfSettings, accel_bias_sigma_mg, heading_jacobian
from ahrs.rotations import Euler, dcm_from_quat, quat_from_euler, quat_from_rotvec, quat_mul
from ahrs.scalar_ops import qexp as _qexp
from ahrs.scalar_ops import qmul as _qmul

ALIGN_BLOCKS = 6  # blocks of the window whose means give its scatter (0.5 s each in 3 s)


class Alignment(NamedTuple):
    """q_nb at the first sample of the window, its error covariance (rad^2, NED), and the Euler angles."""

    q_nb: np.ndarray
    P_att_n: np.ndarray
    euler: Euler
    heading_from_mag: bool


def level(f_b: np.ndarray) -> tuple[float, float]:
    """Roll and pitch (rad) from a specific force ``f_b = -C_bn g_n`` (m/s^2)."""
    return float(np.arctan2(-f_b[1], -f_b[2])), float(np.arctan2(f_b[0], np.hypot(f_b[1], f_b[2])))


def mag_heading(m_b: np.ndarray, roll: float, pitch: float, m_n: np.ndarray) -> float:
    """True heading (rad, [0, 2 pi)) from a calibrated body field (T), roll and pitch (rad), and ``m_n``."""
    C_l = dcm_from_quat(quat_from_euler(Euler(roll, pitch, 0.0)))
    m_l = C_l @ m_b
    return float(np.mod(np.arctan2(m_n[1], m_n[0]) - np.arctan2(m_l[1], m_l[0]), 2 * np.pi))


def alignment_covariance(P_tilt: np.ndarray, sigma_heading: float, m_n: np.ndarray) -> np.ndarray:
    """``P = J blkdiag(P_tilt, sigma_v^2) J^T`` (rad^2) of the module docstring; ``P_tilt`` (2, 2) is the
    covariance of ``(eps_N, eps_E)``."""
    H = heading_jacobian(m_n)[0]
    J = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-H[0], -H[1], 1.0]])
    P0 = np.zeros((3, 3))
    P0[:2, :2] = P_tilt
    P0[2, 2] = sigma_heading**2
    return J @ P0 @ J.T


def tilt_covariance(C_nb: np.ndarray, accel_cov_b: np.ndarray, g: float) -> np.ndarray:
    """Covariance (2, 2; rad^2) of ``(eps_N, eps_E)`` from leveling with a mean specific force whose error has
    covariance ``accel_cov_b`` (3, 3; m^2/s^4, in ``b_0``): a horizontal error ``df_n`` tilts the level by
    ``(eps_N, eps_E) = (df_E, -df_N) / g``."""
    S = (C_nb @ accel_cov_b @ C_nb.T)[:2, :2]
    M = np.array([[0.0, 1.0], [-1.0, 0.0]])
    return M @ S @ M.T / g**2


def window_sums_reference(dtheta_b: np.ndarray, dv_b: np.ndarray, dt_s: np.ndarray, mag_b: np.ndarray,
                          a_bar_b: np.ndarray, n_blocks: int = 1) -> tuple[np.ndarray, np.ndarray, int, np.ndarray]:
    """The sums of :func:`align` over a window, readable numpy form (the specification of :func:`_window_sums`).

    The body frame ``b_k`` relative to ``b_0`` is ``q_rel`` (two-sample coning, not renormalized); the
    specific force minus the mean acceleration is resolved in ``b_0`` with the attitude of the middle of each
    sample, the field with the attitude at the sample.  Rows ``1..n-1`` fall into ``n_blocks`` consecutive
    blocks (row ``k`` into block ``(k - 1) n_blocks // (n - 1)``).  Returns ``(f_blocks (n_blocks, 3), m/s;
    m_sum, T; m_count; t_blocks (n_blocks,), s)``: the specific-force and time sums per block.
    """
    n = dtheta_b.shape[0]
    q_rel = np.array([1.0, 0.0, 0.0, 0.0])
    f_blocks = np.zeros((n_blocks, 3))
    t_blocks = np.zeros(n_blocks)
    m_sum = np.zeros(3)
    m_count = 0
    prev = dtheta_b[1] if n > 1 else np.zeros(3)
    if np.all(np.isfinite(mag_b[0])):
        m_sum += mag_b[0]
        m_count += 1
    for k in range(1, n):
        phi = dtheta_b[k] + np.cross(prev, dtheta_b[k]) / 12.0
        prev = dtheta_b[k]
        C_mid = dcm_from_quat(quat_mul(q_rel, quat_from_rotvec(0.5 * phi)))
        q_rel = quat_mul(q_rel, quat_from_rotvec(phi))
        j = (k - 1) * n_blocks // (n - 1)
        f_blocks[j] += C_mid @ (dv_b[k] - a_bar_b[k] * dt_s[k])
        t_blocks[j] += dt_s[k]
        if np.all(np.isfinite(mag_b[k])):
            m_sum += dcm_from_quat(q_rel) @ mag_b[k]
            m_count += 1
    return f_blocks, m_sum, m_count, t_blocks


@numba.njit(cache=True, inline="always")
def _rot_add(acc, w, x, y, z, v0, v1, v2):
    """``acc += dcm_from_quat((w, x, y, z)) @ v`` (the same element formulas)."""
    acc[0] += (w * w + x * x - y * y - z * z) * v0 + 2.0 * (x * y - w * z) * v1 + 2.0 * (x * z + w * y) * v2
    acc[1] += 2.0 * (x * y + w * z) * v0 + (w * w - x * x + y * y - z * z) * v1 + 2.0 * (y * z - w * x) * v2
    acc[2] += 2.0 * (x * z - w * y) * v0 + 2.0 * (y * z + w * x) * v1 + (w * w - x * x - y * y + z * z) * v2


@numba.njit(cache=True)
def _window_sums(dtheta_b, dv_b, dt_s, mag_b, a_bar_b, n_blocks):
    """Compiled :func:`window_sums_reference` (same arithmetic, scalars, no allocation in the loop)."""
    n = dtheta_b.shape[0]
    f_blocks = np.zeros((n_blocks, 3))
    t_blocks = np.zeros(n_blocks)
    m_sum = np.zeros(3)
    m_count = 0
    q0, q1, q2, q3 = 1.0, 0.0, 0.0, 0.0
    p0, p1, p2 = (dtheta_b[1, 0], dtheta_b[1, 1], dtheta_b[1, 2]) if n > 1 else (0.0, 0.0, 0.0)
    if np.isfinite(mag_b[0, 0]) and np.isfinite(mag_b[0, 1]) and np.isfinite(mag_b[0, 2]):
        for i in range(3):
            m_sum[i] += mag_b[0, i]
        m_count += 1
    for k in range(1, n):
        d0, d1, d2 = dtheta_b[k, 0], dtheta_b[k, 1], dtheta_b[k, 2]
        f0 = d0 + (p1 * d2 - p2 * d1) / 12.0
        f1 = d1 + (p2 * d0 - p0 * d2) / 12.0
        f2 = d2 + (p0 * d1 - p1 * d0) / 12.0
        p0, p1, p2 = d0, d1, d2
        e0, e1, e2, e3 = _qexp(0.5 * f0, 0.5 * f1, 0.5 * f2)
        c0, c1, c2, c3 = _qmul(q0, q1, q2, q3, e0, e1, e2, e3)
        e0, e1, e2, e3 = _qexp(f0, f1, f2)
        q0, q1, q2, q3 = _qmul(q0, q1, q2, q3, e0, e1, e2, e3)
        dt = dt_s[k]
        j = (k - 1) * n_blocks // (n - 1)
        _rot_add(f_blocks[j], c0, c1, c2, c3, dv_b[k, 0] - a_bar_b[k, 0] * dt, dv_b[k, 1] - a_bar_b[k, 1] * dt,
                 dv_b[k, 2] - a_bar_b[k, 2] * dt)
        t_blocks[j] += dt
        if np.isfinite(mag_b[k, 0]) and np.isfinite(mag_b[k, 1]) and np.isfinite(mag_b[k, 2]):
            _rot_add(m_sum, q0, q1, q2, q3, mag_b[k, 0], mag_b[k, 1], mag_b[k, 2])
            m_count += 1
    return f_blocks, m_sum, m_count, t_blocks


def align(dtheta_b: np.ndarray, dv_b: np.ndarray, dt_s: np.ndarray, mag_b: np.ndarray, a_bar_b: np.ndarray,
          m_n: np.ndarray, g: float, settings: EkfSettings, abar_cov_b: np.ndarray,
          start_heading_deg: float | None = None) -> Alignment:
    """Align over a window of n samples (rows ``0..n-1``; row 0's increments are not used: ``b_0`` is the
    body frame at ``t[0]``).

    Args:
        dtheta_b, dv_b: increments, rad and m/s, (n, 3).  dt_s: sample intervals, s, (n,).
        mag_b: calibrated field, T, (n, 3), NaN rows where no sample.  a_bar_b: air-data mean acceleration,
        m/s^2, (n, 3) (zero on the ground).  m_n: WMM field, T.  g: gravity, m/s^2.
        abar_cov_b: covariance (3, 3; m^2/s^4, in ``b_0``) of the error of the window's mean ``a_bar_b`` that
        the caller's air-data model knows of; the accelerometer bias, the averaged noise and, with
        ``settings.align_window_scatter``, the window's own scatter (``ALIGN_BLOCKS`` block means) are added
        here (module docstring).
        start_heading_deg: heading used when the window has no magnetometer sample.
    """
    arrs = (np.ascontiguousarray(a, dtype=float) for a in (dtheta_b, dv_b, dt_s, mag_b, a_bar_b))
    f_blocks, m_sum, m_count, t_blocks = _window_sums(*arrs, ALIGN_BLOCKS)
    t_sum = float(t_blocks.sum())
    f_mean = f_blocks.sum(axis=0) / max(t_sum, 1e-12)
    roll, pitch = level(f_mean)
    sigma_f2 = settings.accel_noise_mps2**2 / max(t_sum * settings.filter_rate_hz, 1.0)
    sigma_ba2 = (accel_bias_sigma_mg(settings) * 1e-3 * 9.80665) ** 2
    cov_b = np.asarray(abar_cov_b, float) + (sigma_ba2 + sigma_f2) * np.eye(3)
    if settings.align_window_scatter:
        cov_b = cov_b + window_scatter(f_blocks, t_blocks)
    if m_count > 0:
        heading = mag_heading(m_sum / m_count, roll, pitch, m_n)
        mh2 = m_n[0] ** 2 + m_n[1] ** 2
        # the white-equivalent variance of one level heading update (ahrs.ekf.update_mag_heading) over the
        # updates the filter would make in the window (one per filter interval at most), and the deviation
        # the swing left, which no averaging removes
        n_upd = max(min(float(m_count), t_sum * settings.filter_rate_hz), 1.0)
        r_heading = (settings.mag_noise_nT * 1e-9) ** 2 / mh2 + (settings.mag_heading_floor_deg * DEG) ** 2
        sigma_h = np.sqrt(r_heading / n_upd + (settings.heading_floor_deg * DEG) ** 2)
        from_mag = True
    else:
        heading = np.radians(start_heading_deg) if start_heading_deg is not None else 0.0
        sigma_h = 0.5 * DEG if start_heading_deg is not None else np.pi
        from_mag = False
    e = Euler(roll, pitch, float(np.mod(heading, 2 * np.pi)))
    q = quat_from_euler(e)
    P_tilt = tilt_covariance(dcm_from_quat(q), cov_b, g)
    if sigma_h >= np.pi:  # no heading at all: the tilt's axes in n are unknown, so round it (its larger axis)
        P_tilt = np.max(np.linalg.eigvalsh(P_tilt)) * np.eye(2)
    P = alignment_covariance(P_tilt, sigma_h, m_n)
    return Alignment(q, P, e, from_mag)


def window_scatter(f_blocks: np.ndarray, t_blocks: np.ndarray) -> np.ndarray:
    """Covariance (3, 3; m^2/s^4) of the block means ``f_blocks / t_blocks`` of the specific force less the
    air-data mean (the blocks with time; zero with fewer than two): what the mean acceleration did inside the
    window that the air data do not describe.  It stands for the error of the window's mean as a whole, not
    divided by the number of blocks: a gust's acceleration is correlated over seconds, the window's length."""
    ok = t_blocks > 0.0
    if ok.sum() < 2:
        return np.zeros((3, 3))
    fb = f_blocks[ok] / t_blocks[ok, None]
    return np.atleast_2d(np.cov(fb.T, ddof=1))
