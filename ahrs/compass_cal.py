"""Compass deviation: the magnetometer calibration applied before the EKF (section 3 of the paper)."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class MagCal:
    """Deviation card: ``m_b = A @ m_raw + c`` (T).  The paper's eq. 2 fills the upper-left 2 x 3 of
    ``[c | A]`` (``s``); the vertical terms come from :func:`estimate_vertical_terms`."""

    A: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(3))
    c: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))

    def apply(self, m_raw_b: np.ndarray) -> np.ndarray:
        """Corrected body field (T), (..., 3); NaN rows stay NaN."""
        return np.asarray(m_raw_b, float) @ np.asarray(self.A, float).T + np.asarray(self.c, float)


# --- Section 3: the 6-state compass-swing Kalman filter (eq. 1-2) -------------------------------------------

UT = 1e-6  # the filter works in microtesla for conditioning


@dataclasses.dataclass
class SwingResult:
    """Swing calibration: the s matrix of eq. 2 (2 x 3: offset column in T, then the 2 x 2 soft-iron part),
    its covariance (6 x 6, microtesla units for the offsets), the card, and the heading table."""

    s: np.ndarray
    P: np.ndarray
    cal: MagCal
    heading_ahrs_deg: np.ndarray
    heading_compass_raw_deg: np.ndarray
    heading_compass_cal_deg: np.ndarray


def swing_observation(m_raw_xy: np.ndarray) -> np.ndarray:
    """H (2, 6) of eq. 2: ``m_b = s [1, m_x, m_y]^T`` with the state ``x = vec_rows(s)`` (row-major)."""
    row = np.array([1.0, m_raw_xy[0] / UT, m_raw_xy[1] / UT])
    H = np.zeros((2, 6))
    H[0, :3] = row
    H[1, 3:] = row
    return H


def calibrate_swing(m_raw_b: np.ndarray, C_nb_gyro: np.ndarray, m_n: np.ndarray, sigma_nT: float = 100.0,
                    prior_sigma_offset_nT: float = 20000.0,
                    prior_sigma_soft: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The paper's 6-state KF (section 3) with :class:`filterpy.kalman.KalmanFilter`.

    State ``X = (s11..s13, s21..s23)`` of eq. 2, ``X' = 0`` (F = I, Q = 0).  Observation at each magnetometer
    sample: ``z = m_b`` (x, y of ``C_bn_gyro m_n``, the body field predicted by the gyro-propagated attitude of
    the swing), ``H = swing_observation(m_raw)``; ``R = sigma^2 I``.  Inputs in T; rows with NaN are skipped.
    Returns ``(s, P)`` with ``s`` in eq. 2 form (offset column in T).
    """
    from filterpy.kalman import KalmanFilter

    kf = KalmanFilter(dim_x=6, dim_z=2)
    kf.x = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    kf.P = np.diag([(prior_sigma_offset_nT * 1e-3) ** 2, prior_sigma_soft**2, prior_sigma_soft**2] * 2)
    kf.F = np.eye(6)
    kf.Q = np.zeros((6, 6))
    kf.R = np.eye(2) * (sigma_nT * 1e-3) ** 2
    for k in range(m_raw_b.shape[0]):
        if not np.all(np.isfinite(m_raw_b[k])):
            continue
        m_b = C_nb_gyro[k].T @ m_n
        kf.update(m_b[:2] / UT, H=swing_observation(m_raw_b[k, :2]))
    s = kf.x.reshape(2, 3).copy()
    s[:, 0] *= UT
    return s, kf.P.copy()


def card_from_s(s: np.ndarray) -> MagCal:
    """Deviation card of the 2-D model: horizontal rows from ``s``, the vertical axis left as measured."""
    A = np.eye(3)
    A[:2, :2] = s[:, 1:]
    c = np.zeros(3)
    c[:2] = s[:, 0]
    return MagCal(A, c)


def horizontal_heading_deg(m_xy: np.ndarray, declination: float) -> np.ndarray:
    """Compass heading (deg, true, [0, 360)) of a level aircraft from body x/y field components."""
    return np.mod(np.degrees(np.arctan2(-m_xy[..., 1], m_xy[..., 0])) + np.degrees(declination), 360.0)


def estimate_vertical_terms(m_raw_b: np.ndarray, C_nb: np.ndarray, m_n: np.ndarray, base: MagCal,
                            ridge: float = 1e-3) -> MagCal:
    """Beyond the paper: the full 3-D card ``m_b = A m_raw + c`` from in-flight (or a second, tilted swing's)
    data with a good attitude ``C_nb`` (for instance a first EKF pass, whose heading the gyros hold).

    Linear least squares per body axis ``i``: ``m_b,i = A_i . m_raw + c_i`` over all samples, ridge-regularized
    toward ``base`` (the swing's 2-D card) so that the terms the data do not excite stay at the swing values.
    The banked attitudes of flight excite the vertical hard/soft-iron terms the ground swing cannot see.
    """
    ok = np.all(np.isfinite(m_raw_b), axis=1)
    mr = m_raw_b[ok] / UT
    mb = np.einsum("nji,j->ni", C_nb[ok], m_n) / UT
    X = np.hstack([mr, np.ones((mr.shape[0], 1))])
    n = X.shape[0]
    lam = ridge * n
    A = np.zeros((3, 3))
    c = np.zeros(3)
    for i in range(3):
        prior = np.concatenate([base.A[i], [base.c[i] / UT]])
        sol = np.linalg.solve(X.T @ X + lam * np.eye(4), X.T @ mb[:, i] + lam * prior)
        A[i], c[i] = sol[:3], sol[3] * UT
    return MagCal(A, c)


def run_swing(log, meta, coning: bool = True, n_table: int = 8, sigma_nT: float = 100.0) -> SwingResult:
    """Calibrate from a ground swing log (:class:`ahrs.sensor_log.SensorLog`, metadata with the true start
    heading): level from the first second of accelerometer data, gyro-propagate (Earth rate compensated),
    run :func:`calibrate_swing`, and tabulate compass heading (raw and calibrated) against the AHRS heading
    at ``n_table`` evenly spaced samples of the swing (the paper's table 3)."""
    from ahrs import geomag
    from ahrs.alignment import level
    from ahrs.earth import earth_rate_n
    from ahrs.rotations import Euler, dcm_from_quat, euler_from_quat, quat_from_euler
    from ahrs.run import check_time
    from ahrs.strapdown import attitude_update

    check_time(log.t_s)
    n = len(log)
    lat, lon = np.radians(meta.lat_deg), np.radians(meta.lon_deg)
    year = geomag.decimal_year(meta.date)
    m_n = geomag.field_n(lat, lon, meta.alt_m, year)
    n1 = int(min(max(meta.imu_rate_hz, 2), n))
    dt = np.diff(log.t_s[:n1]).sum()
    roll, pitch = level(np.nansum(log.dv_b[1:n1], axis=0) / dt)
    q0 = quat_from_euler(Euler(roll, pitch, np.radians(meta.start_heading_deg or 0.0)))
    dth = np.nan_to_num(np.asarray(log.dtheta_b, float))
    w_ie = earth_rate_n(np.float64(lat))
    q = np.empty((n, 4))
    q[0] = q0
    for k in range(1, n):
        phi = dth[k] + (np.cross(dth[k - 1], dth[k]) / 12.0 if coning and k > 1 else 0.0)
        q[k] = attitude_update(q[k - 1], phi, w_ie, log.t_s[k] - log.t_s[k - 1])
    C = dcm_from_quat(q)
    s, P = calibrate_swing(np.asarray(log.mag_b, float), C, m_n, sigma_nT)
    cal = card_from_s(s)
    rows = np.flatnonzero(np.all(np.isfinite(log.mag_b), axis=1))
    if rows.size == 0:
        raise ValueError("columns 'mag_*_nT' are empty on every row; a swing needs the magnetometer")
    pick = rows[np.linspace(0, rows.size - 1, n_table).astype(int)]
    decl = float(np.arctan2(m_n[1], m_n[0]))
    ahrs_h = np.degrees(euler_from_quat(q[pick]).heading)
    raw_h = horizontal_heading_deg(log.mag_b[pick, :2], decl)
    cal_h = horizontal_heading_deg(cal.apply(log.mag_b[pick])[:, :2], decl)
    return SwingResult(s, P, cal, ahrs_h, raw_h, cal_h)

