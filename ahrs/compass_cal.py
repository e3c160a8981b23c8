"""Compass deviation: the magnetometer calibration applied before the EKF (section 3 of the paper).

Every entry that reads a log's IMU increments with its metadata (:func:`run_swing`, :func:`swing_angles`,
:func:`swing_angles_reference`, :func:`swing_attitude`, :func:`swing_segments`, :func:`swing_tilt_lever_arm`)
first rotates them into body axes with the metadata's IMU boresight (:func:`ahrs.sensor_log.in_body_axes`),
as :func:`ahrs.run.prepare` does for flight: the swing and the flight use the same body frame.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np

from ahrs.rotations import skew
from ahrs.sensor_log import in_body_axes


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
    gyro_scale: float = 0.0  # heading gyro scale error estimated by the swing (``kinematic``), fraction
    turn_lever_arm_m: tuple[float, float] = (0.0, 0.0)  # IMU offset from the turn axis (x, y body), m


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
    ``m_n`` is one field vector (3,) or one per row (N, 3).  Returns ``(s, P)`` with ``s`` in eq. 2 form
    (offset column in T).

    Vectorized: with ``X' = 0`` and ``Q = 0`` the sequence of updates equals one update with all observations
    stacked, and that equals one update with their sufficient statistic: with the information
    ``I = sum H^T R^-1 H = L L^T`` (Cholesky) the 6-dimensional measurement ``z' = L^-1 sum H^T R^-1 z``,
    ``H' = L^T``, ``R' = I`` gives the identical posterior.  filterpy's ``update`` applies it.
    """
    ok = np.all(np.isfinite(m_raw_b), axis=1)
    mr = m_raw_b[ok, :2] / UT
    mn = np.broadcast_to(np.asarray(m_n, float), m_raw_b.shape)[ok]
    mb = np.einsum("nji,nj->ni", C_nb_gyro[ok], mn)[:, :2] / UT
    x, P = _kf_all_rows(_card_rows(mr, 6), mb, np.array([0.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
                        [(prior_sigma_offset_nT * 1e-3) ** 2, prior_sigma_soft**2, prior_sigma_soft**2] * 2, sigma_nT)
    s = x.reshape(2, 3).copy()
    s[:, 0] *= UT
    return s, P


def _card_rows(mr: np.ndarray, n_states: int) -> np.ndarray:
    """The rows of ``H`` (N, 2, n_states) of the eq. 2 states for the x and y components: ``[1, m_x, m_y]``
    (raw field in microtesla) in columns 0-2 for x and 3-5 for y; further columns zero."""
    X = np.hstack([np.ones((mr.shape[0], 1)), mr])
    H = np.zeros((mr.shape[0], 2, n_states))
    H[:, 0, :3] = X
    H[:, 1, 3:6] = X
    return H


def _kf_all_rows(H: np.ndarray, z: np.ndarray, x0: np.ndarray, p0_diag, sigma_nT: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """One :class:`filterpy.kalman.KalmanFilter` update with the sufficient statistic of all rows ``z ~ H x``
    (N, 2) with ``R = sigma^2 I`` (microtesla), from the prior ``x0``, ``diag(p0_diag)``: the posterior of the
    sequence of updates with ``X' = 0`` (see :func:`calibrate_swing`).  Returns ``(x, P)``."""
    from filterpy.kalman import KalmanFilter

    k = x0.size
    r_inv = 1.0 / (sigma_nT * 1e-3) ** 2
    info = np.einsum("nki,nkj->ij", H, H) * r_inv
    b = np.einsum("nki,nk->i", H, z) * r_inv
    kf = KalmanFilter(dim_x=k, dim_z=k)
    kf.x = np.asarray(x0, float).copy()
    kf.P = np.diag(p0_diag)
    kf.F = np.eye(k)
    kf.Q = np.zeros((k, k))
    if H.shape[0]:
        L = np.linalg.cholesky(info + 1e-12 * np.eye(k))
        kf.R = np.eye(k)
        kf.update(np.linalg.solve(L, b), H=L.T)
    return kf.x.copy(), kf.P.copy()


def calibrate_swing_scale(m_raw_b: np.ndarray, C_nb_gyro: np.ndarray, m_n: np.ndarray, turn_rad: np.ndarray,
                          sigma_nT: float = 100.0, prior_sigma_offset_nT: float = 20000.0,
                          prior_sigma_soft: float = 0.5,
                          prior_sigma_scale: float = 0.01) -> tuple[np.ndarray, float, np.ndarray]:
    """Beyond the paper: the 6-state KF of :func:`calibrate_swing` with the gyro heading scale error as a 7th
    (constant) state.  Returns ``(s, kappa, P)`` (``P`` 7 x 7, the last state ``kappa``).

    The paper takes the gyro-propagated heading of the swing as exact, but a scale-factor error ``kappa`` of the
    heading gyro makes it ``psi_g = psi0 + (1 + kappa) (psi - psi0)``: the reference is off by ``kappa`` times the
    angle turned, ``turn_rad = psi_g - psi0`` (unwrapped; 0.24 deg after a full turn for a 3-sigma 670 ppm
    FOG).  As a function of heading that error is a sawtooth with its jump at the start heading, which the
    deviation model (harmonics 0-2 of heading) cannot follow: the eq. 2 fit takes its mean and first two
    harmonics into the card, and the heading table still differs by ``kappa 360 deg`` at the start heading
    before and after the turn.  With ``m_b(psi) = m_b(psi_g) - kappa turn dm_b/dpsi`` and
    ``dm_b/dpsi = C_bn (m_n x e_z)``, the observation becomes ``z = m_b(psi_g) = s [1, m_x, m_y]^T +
    kappa turn (C_bn (m_n x e_z))_xy``: linear in the 7 states, solved through the same sufficient statistic
    (one :class:`filterpy.kalman.KalmanFilter` update).  ``kappa`` is observable from a swing that closes its
    circle (a full turn: the start heading is seen with ``turn = 0`` and ``turn = 2 pi``).
    """
    ok = np.all(np.isfinite(m_raw_b), axis=1)
    mr = m_raw_b[ok, :2] / UT
    mn = np.broadcast_to(np.asarray(m_n, float), m_raw_b.shape)[ok]
    Cb = C_nb_gyro[ok]
    mb = np.einsum("nji,nj->ni", Cb, mn)[:, :2] / UT
    dmb = np.einsum("nji,nj->ni", Cb, np.cross(mn, [0.0, 0.0, 1.0]))[:, :2] / UT
    H = _card_rows(mr, 7)
    H[:, :, 6] = np.asarray(turn_rad, float)[ok][:, None] * dmb
    x, P = _kf_all_rows(H, mb, np.array([0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
                        [(prior_sigma_offset_nT * 1e-3) ** 2, prior_sigma_soft**2, prior_sigma_soft**2] * 2
                        + [prior_sigma_scale**2], sigma_nT)
    s = x[:6].reshape(2, 3).copy()
    s[:, 0] *= UT
    return s, float(x[6]), P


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


def tilt_compensated_heading_deg(m_b: np.ndarray, roll: np.ndarray, pitch: np.ndarray,
                                 m_n: np.ndarray) -> np.ndarray:
    """True heading (deg, [0, 360)) from body fields (T, (N, 3)) levelled with roll and pitch (rad), as in
    :func:`ahrs.alignment.mag_heading`: ``m_l = Ry(pitch) Rx(roll) m_b``, ``psi = atan2(m_nE, m_nN) -
    atan2(m_lE, m_lN)`` (``m_n`` the WMM field, so the declination is included)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    x, y, z = m_b[..., 0], m_b[..., 1], m_b[..., 2]
    y1 = cr * y - sr * z
    z1 = sr * y + cr * z
    xl = cp * x + sp * z1
    return np.mod(np.degrees(np.arctan2(m_n[1], m_n[0]) - np.arctan2(y1, xl)), 360.0)


def swing_attitude(log, meta, m_window_s: float = 1.0,
                   zero_rate_deg_s: float = 0.2) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Attitude through a ground swing, vectorized (no per-sample loop): ``(roll, pitch, heading, q_nb)``.

    On the ground the CG barely accelerates, so the accelerometers give roll and pitch at every sample
    (specific force averaged over ``m_window_s`` by a centred running mean, which removes pulse
    quantization and noise); the heading is the start heading plus the integral of the Euler heading rate
    ``psi' = (sin(roll) w_y + cos(roll) w_z) / cos(pitch)`` of the Earth-rate compensated gyro rates (the
    Earth rate resolved with a first-pass heading) minus the gyro bias, estimated where the aircraft stands
    still (smoothed |rate| below ``zero_rate_deg_s``: the body rate there is the Earth rate).  A gyro that
    clips in a jolt between two swings (the nose raised onto the run-up pad) costs tilt, which the
    accelerometers restore, and hardly any heading.
    """
    from ahrs.rotations import Euler, quat_from_euler

    roll, pitch, heading = swing_angles(log, meta, m_window_s, zero_rate_deg_s)
    q = quat_from_euler(Euler(roll=roll, pitch=pitch, heading=np.mod(heading, 2 * np.pi)))
    return roll, pitch, heading, q


def earth_rate_b(w_ie_n: np.ndarray, cr: np.ndarray, sr: np.ndarray, cp: np.ndarray, sp: np.ndarray,
                 heading: np.ndarray) -> np.ndarray:
    """``C_bn w_ie_n`` (rad/s, (N, 3)) for ZYX Euler angles given by the cosines and sines of roll and pitch and
    the heading (rad): ``Rx(roll)^T Ry(pitch)^T Rz(heading)^T w`` product by product, without the (N, 3, 3)
    matrices (equal to ``einsum("nji,j->ni", dcm_from_euler_arrays(...), w)`` to rounding)."""
    ch, sh = np.cos(heading), np.sin(heading)
    u = ch * w_ie_n[0] + sh * w_ie_n[1]
    v = ch * w_ie_n[1] - sh * w_ie_n[0]
    z1 = sp * u + cp * w_ie_n[2]
    out = np.empty((np.size(heading), 3))
    out[:, 0] = cp * u - sp * w_ie_n[2]
    out[:, 1] = cr * v + sr * z1
    out[:, 2] = cr * z1 - sr * v
    return out


def _body_log_dt(log, meta):
    """``(log, meta, t_s, dt)``: the log in body axes (:func:`ahrs.sensor_log.in_body_axes`) and its sample
    intervals, s (the first one nominal, ``1 / imu_rate_hz``)."""
    log, meta = in_body_axes(log, meta)
    t = np.asarray(log.t_s, float)
    dt = np.empty(t.size)
    dt[1:] = np.diff(t)
    dt[0] = 1.0 / meta.imu_rate_hz
    return log, meta, t, dt


def swing_angles(log, meta, m_window_s: float = 1.0,
                 zero_rate_deg_s: float = 0.2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(roll, pitch, heading)`` (rad, (N,)) of :func:`swing_attitude` (heading not wrapped), compiled:
    :func:`_swing_tilt` and :func:`_swing_heading` (numba) around the numpy running mean of ``|w|^2``;
    :func:`swing_angles_reference` is the readable form they are tested against."""
    from ahrs.earth import earth_rate_n

    log, meta = in_body_axes(log, meta)
    t = np.ascontiguousarray(log.t_s, dtype=float)
    n = t.size
    k = max(int(meta.imu_rate_hz), 1)
    if n < 2 * k + 2:  # shorter than the smoothing windows: the reference handles the edge cases
        return swing_angles_reference(log, meta, m_window_s, zero_rate_deg_s)
    half = max(int(round(0.5 * m_window_s * meta.imu_rate_hz)), 1)
    dt, w, roll, pitch, w2 = _swing_tilt(t, np.ascontiguousarray(log.dv_b, dtype=float),
                                         np.ascontiguousarray(log.dtheta_b, dtype=float), 1.0 / meta.imu_rate_hz, half)
    wn = np.sqrt(np.convolve(w2, np.ones(k) / k, mode="same"))
    still = wn < np.radians(zero_rate_deg_s)
    still[:k] = still[-k:] = False
    w_ie_n = earth_rate_n(np.float64(np.radians(meta.lat_deg)))
    psi0 = float(np.radians(meta.start_heading_deg or 0.0))
    heading = _swing_heading(w, dt, roll, pitch, still, still.sum() > 10 * k, np.asarray(w_ie_n, float), psi0)
    return roll, pitch, heading


@numba.njit(cache=True)
def _swing_tilt(t, dv_in, dth_in, dt0, half):
    """The first half of :func:`swing_angles_reference`: ``dt``, the rates ``w`` (non-finite increments as
    ``numpy.nan_to_num``), roll and pitch from the centred running mean of the specific force, ``|w|^2``."""
    n = t.shape[0]
    big = np.finfo(np.float64).max
    dt = np.empty(n)
    w = np.empty((n, 3))
    w2 = np.empty(n)
    cs = np.zeros((n + 1, 3))
    ct = np.zeros(n + 1)
    for i in range(n):
        dt[i] = dt0 if i == 0 else t[i] - t[i - 1]
        ct[i + 1] = ct[i] + dt[i]
        for j in range(3):
            v = dv_in[i, j]
            if not np.isfinite(v):
                v = 0.0 if np.isnan(v) else (big if v > 0 else -big)
            cs[i + 1, j] = cs[i, j] + v
            a = dth_in[i, j]
            if not np.isfinite(a):
                a = 0.0 if np.isnan(a) else (big if a > 0 else -big)
            w[i, j] = a / dt[i]
        w2[i] = w[i, 0] * w[i, 0] + w[i, 1] * w[i, 1] + w[i, 2] * w[i, 2]
    roll = np.empty(n)
    pitch = np.empty(n)
    for i in range(n):
        lo = min(max(i - half, 0), n)
        hi = min(max(i + half + 1, 0), n)
        span = ct[hi] - ct[lo]
        f0 = (cs[hi, 0] - cs[lo, 0]) / span
        f1 = (cs[hi, 1] - cs[lo, 1]) / span
        f2 = (cs[hi, 2] - cs[lo, 2]) / span
        roll[i] = np.arctan2(-f1, -f2)
        pitch[i] = np.arctan2(f0, np.hypot(f1, f2))
    return dt, w, roll, pitch, w2


@numba.njit(cache=True)
def _swing_heading(w, dt, roll, pitch, still, use_bias, w_ie_n, psi0):
    """The heading iterations of :func:`swing_angles_reference` (Earth rate resolved with the previous pass's
    heading, the bias from the still rows from the second pass on), as scalars per row."""
    n = w.shape[0]
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    heading = np.full(n, psi0)
    ch = np.full(n, np.cos(psi0))
    sh = np.full(n, np.sin(psi0))
    wN, wE, wD = w_ie_n[0], w_ie_n[1], w_ie_n[2]
    b0 = b1 = b2 = 0.0
    for it in range(3):
        if it > 0:
            for i in range(n):
                ch[i], sh[i] = np.cos(heading[i]), np.sin(heading[i])
        if it > 0 and use_bias:
            s0 = s1 = s2 = 0.0
            m = 0
            for i in range(n):
                if still[i]:
                    u = ch[i] * wN + sh[i] * wE
                    v = ch[i] * wE - sh[i] * wN
                    z1 = sp[i] * u + cp[i] * wD
                    s0 += w[i, 0] - b0 - (cp[i] * u - sp[i] * wD)
                    s1 += w[i, 1] - b1 - (cr[i] * v + sr[i] * z1)
                    s2 += w[i, 2] - b2 - (cr[i] * z1 - sr[i] * v)
                    m += 1
            b0, b1, b2 = b0 + s0 / m, b1 + s1 / m, b2 + s2 / m
        acc = 0.0
        for i in range(1, n):
            u = ch[i] * wN + sh[i] * wE
            v = ch[i] * wE - sh[i] * wN
            z1 = sp[i] * u + cp[i] * wD
            y = w[i, 1] - b1 - (cr[i] * v + sr[i] * z1)
            z = w[i, 2] - b2 - (cr[i] * z1 - sr[i] * v)
            acc += (sr[i] * y + cr[i] * z) / cp[i] * dt[i]
            heading[i] = psi0 + acc
    return heading


def swing_angles_reference(log, meta, m_window_s: float = 1.0,
                           zero_rate_deg_s: float = 0.2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Readable numpy form of :func:`swing_angles` (its specification)."""
    from ahrs.earth import earth_rate_n

    log, meta, t, dt = _body_log_dt(log, meta)
    n = t.size
    dv = np.nan_to_num(np.asarray(log.dv_b, float))
    dth = np.nan_to_num(np.asarray(log.dtheta_b, float))
    half = max(int(round(0.5 * m_window_s * meta.imu_rate_hz)), 1)
    cs = np.vstack([np.zeros((1, 3)), np.cumsum(dv, axis=0)])
    ct = np.concatenate([[0.0], np.cumsum(dt)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    f = (cs[hi] - cs[lo]) / (ct[hi] - ct[lo])[:, None]
    roll = np.arctan2(-f[:, 1], -f[:, 2])
    pitch = np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    w = dth / dt[:, None]
    lat = np.radians(meta.lat_deg)
    w_ie_n = earth_rate_n(np.float64(lat))
    psi0 = np.radians(meta.start_heading_deg or 0.0)
    heading = np.full(n, psi0)
    # zero-rate update: where the aircraft stands still (the settling before each swing) the body rate is
    # the Earth rate, so the mean of the rate minus the resolved Earth rate there is the gyro bias; without
    # it a 1 deg/h bias drifts the reference heading by 0.1 deg over the swings
    k = max(int(meta.imu_rate_hz), 1)
    wn = np.sqrt(np.convolve(np.sum(w * w, axis=1), np.ones(k) / k, mode="same"))
    still = wn < np.radians(zero_rate_deg_s)
    still[:k] = still[-k:] = False
    bias = np.zeros(3)
    for it in range(3):
        w_ie_b = earth_rate_b(w_ie_n, cr, sr, cp, sp, heading)
        w_nb = w - bias - w_ie_b
        if it > 0 and still.sum() > 10 * k:
            bias = bias + np.mean(w_nb[still], axis=0)
            w_nb = w - bias - w_ie_b
        rate = (sr * w_nb[:, 1] + cr * w_nb[:, 2]) / cp
        inc = rate * dt
        inc[0] = 0.0
        heading = psi0 + np.cumsum(inc)
    return roll, pitch, heading


def dcm_from_euler_arrays(roll: np.ndarray, pitch: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """``C_nb`` (N, 3, 3) of ZYX Euler arrays (rad)."""
    from ahrs.rotations import Euler, dcm_from_euler

    return dcm_from_euler(Euler(roll=roll, pitch=pitch, heading=heading))


def swing_segments(log, meta, min_gap_s: float = 5.0) -> list[np.ndarray]:
    """Row indices of each swing in a log: a swing is a run of turning (|yaw rate| > 0.3 deg/s, smoothed
    over 1 s) with the standstill around it; a log of two swings (level, then nose-up) gives two."""
    log, meta, t, dt = _body_log_dt(log, meta)
    wz = np.nan_to_num(np.asarray(log.dtheta_b, float))[:, 2] / dt
    k = max(int(meta.imu_rate_hz), 1)
    sm = np.convolve(wz, np.ones(k) / k, mode="same")
    turning = np.abs(sm) > np.radians(0.3)
    idx = np.flatnonzero(turning)
    if idx.size == 0:
        return [np.arange(t.size)]
    breaks = np.flatnonzero(np.diff(t[idx]) > min_gap_s)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    # split the standstill between two swings at its middle
    cuts = [0] + [int((ends[i] + starts[i + 1]) // 2) for i in range(len(starts) - 1)] + [t.size]
    return [np.arange(cuts[i], cuts[i + 1]) for i in range(len(cuts) - 1)]


def _centred_mean(x: np.ndarray, half: int) -> np.ndarray:
    """Centred running mean over rows ``i - half .. i + half`` (truncated at the ends), any trailing shape."""
    n = x.shape[0]
    cs = np.concatenate([np.zeros((1,) + x.shape[1:]), np.cumsum(x, axis=0)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (cs[hi] - cs[lo]) / (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))


def swing_tilt_lever_arm(log, meta, m_window_s: float = 1.0, highpass_s: float = 20.0,
                         prior_sigma_m: float = 20.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Beyond the paper: roll and pitch through the swing (rad) from the accelerometers with the IMU's own
    turn kinematics removed, and the IMU's horizontal offset from the turn axis ``r = (r_x, r_y)`` (m, body).

    :func:`swing_attitude` levels with the specific force, but an IMU a few metres from the axis the aircraft
    turns about senses ``w' x r + w x (w x r)`` on top of gravity: at 2 deg/s and 6 m the centripetal term is
    0.7 mg along x (a 0.04 deg pitch error for the whole turn) and the angular acceleration at the start and
    stop of the turn tilts roll by tenths of a degree.  The reference field ``C_bn m_n`` of the swing KF tilts
    with it (``m_D`` into the body x axis: ~30 nT), which the deviation card and the gyro scale state of
    :func:`calibrate_swing_scale` would otherwise absorb.  ``r`` is the least-squares fit of the high-passed
    (``highpass_s`` centred running mean removed) ``m_window_s`` mean specific force to the equally filtered
    mean lever-arm matrix: the turn's steps in ``w^2`` and spikes in ``w'`` are fast, the ground's slope under
    the turning aircraft is slow.  Ridge toward 0 with ``prior_sigma_m`` (a swing without steps gives ``r = 0``).
    """
    log, meta, t, dt = _body_log_dt(log, meta)
    n = t.size
    f = np.nan_to_num(np.asarray(log.dv_b, float)) / dt[:, None]
    w = np.nan_to_num(np.asarray(log.dtheta_b, float)) / dt[:, None]
    half = max(int(round(0.5 * m_window_s * meta.imu_rate_hz)), 1)
    f_bar = _centred_mean(f, half)
    w_bar = _centred_mean(w, half)
    # the window mean of w' telescopes: (w at its last row - w before its first row) / its span
    lo = np.clip(np.arange(n) - half - 1, 0, n - 1)
    hi = np.clip(np.arange(n) + half, 0, n - 1)
    span = np.maximum(t[hi] - t[lo], dt)
    wdot_bar = (w[hi] - w[lo]) / span[:, None]
    Sw = skew(w_bar)
    A = (skew(wdot_bar) + Sw @ Sw)[:, :, :2]  # f_imu = f_axis + A r (r_z: no lever effect of a yaw turn)
    hp = max(int(round(0.5 * highpass_s * meta.imu_rate_hz)), 1)
    X = (A - _centred_mean(A, hp)).reshape(-1, 2)
    y = (f_bar - _centred_mean(f_bar, hp)).reshape(-1)
    sigma_f = 1e-3  # m/s^2: the residual slope and wobble of the ground in the filtered force
    r = np.linalg.solve(X.T @ X + (sigma_f / prior_sigma_m) ** 2 * np.eye(2), X.T @ y)
    fc = f_bar - A @ r
    roll = np.arctan2(-fc[:, 1], -fc[:, 2])
    pitch = np.arctan2(fc[:, 0], np.hypot(fc[:, 1], fc[:, 2]))
    return roll, pitch, r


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


#: a ground swing turns through every heading: the largest gap (deg) between its samples' headings allowed
MAX_SWING_GAP_DEG = 60.0
#: the median true airspeed (m/s) above which a log is a flight, not a ground swing
MAX_SWING_TAS = 30.0


def largest_heading_gap_deg(heading_rad: np.ndarray) -> float:
    """Largest arc (deg) of the circle that no heading of ``heading_rad`` falls in (360 for none)."""
    h = np.sort(np.mod(np.degrees(np.asarray(heading_rad, float)), 360.0))
    if h.size == 0:
        return 360.0
    return float(np.max(np.diff(np.concatenate([h, [h[0] + 360.0]]))))


def run_swing(log, meta, coning: bool = True, n_table: int = 8, sigma_nT: float = 100.0,
              kinematic: bool = True, mag_latency_s: float | None = None) -> SwingResult:
    """Calibrate from a ground swing log (:class:`ahrs.sensor_log.SensorLog`, metadata with the true start
    heading), vectorized throughout.

    1. Attitude through the swing(s) from the accelerometers (tilt) and the gyros (heading),
       :func:`swing_attitude`.
    2. The first swing (level) calibrates the paper's 2-D model (eq. 2) with the 6-state KF,
       :func:`calibrate_swing`.
    3. With a second swing (nose-up on a slope, which tilts the field into the body z axis by a few
       degrees) the full 3-D card ``m_b = A m_raw + c`` (the vertical hard/soft-iron terms included) is fitted
       on both swings by :func:`estimate_vertical_terms`, regularized toward the 2-D card.  With one swing
       the card is the 2-D one.
    With ``kinematic`` (default; beyond the paper) the swing's own kinematic errors are estimated rather than
    taken into the card: the tilt comes from :func:`swing_tilt_lever_arm` (the IMU's centripetal and
    tangential acceleration about the turn axis removed), and the KF of step 2 carries the heading gyro's
    scale error as a 7th state (:func:`calibrate_swing_scale`); the swing heading is corrected with it
    (``psi0 + (psi_g - psi0) / (1 + kappa)``) before step 3 and the table.  Without it a 600 ppm scale error
    (3 sigma of a 200 ppm FOG) leaves the reference 0.2 deg apart at the start heading before and after the
    turn, which no deviation card can follow (residual 0.145 deg on the table).
    4. The heading table (the paper's table 3) compares the tilt-compensated compass heading (raw and
       calibrated) with the AHRS heading at ``n_table`` evenly spaced magnetometer samples of the swings.

    ``mag_latency_s`` (None: the metadata's ``mag_latency_s``): the fluxgate's serial latency (its interface
    document): every sample is compared with
    the attitude at its measurement time, ``latency`` before its row (interpolated).  Uncompensated, a 20 ms
    latency at the swing's 2 deg/s is 0.04 deg of heading lag that the card takes in, with opposite signs
    in the two turn directions; measured on flight 3 (seeds 1000-1002, airspeed states) that card gave 0.30
    deg of heading RMS in flight against 0.15 with a latency-free swing.

    ``coning`` is accepted for compatibility (the heading integral does not need it on the ground).
    """
    from ahrs import geomag
    from ahrs.run import check_time

    check_time(log.t_s)
    log, meta = in_body_axes(log, meta)  # once: the calls below get the body-axes pair (no second rotation)
    lat, lon = np.radians(meta.lat_deg), np.radians(meta.lon_deg)
    year = geomag.decimal_year(meta.date)
    m_n = geomag.field_n(lat, lon, meta.alt_m, year)
    mag = np.asarray(log.mag_b, float)
    rows = np.flatnonzero(np.all(np.isfinite(mag), axis=1))
    if rows.size == 0:
        raise ValueError("columns 'mag_*_nT' are empty on every row; a swing needs the magnetometer")
    tas = np.asarray(log.tas, float)
    if np.any(np.isfinite(tas)) and np.nanmedian(tas) > MAX_SWING_TAS:
        raise ValueError(f"column 'tas_mps' has a median of {np.nanmedian(tas):.0f} m/s: this is a flight, not "
                         f"a ground swing; allowed: a log taxied through all headings (under {MAX_SWING_TAS:.0f} m/s)")
    roll, pitch, heading = swing_angles(log, meta)
    t = np.asarray(log.t_s, float)
    if mag_latency_s is None:
        mag_latency_s = float(getattr(meta, "mag_latency_s", 0.0))

    def at_sample(x: np.ndarray) -> np.ndarray:
        """``x`` at the measurement times of the magnetometer rows (the rows' times minus the latency)."""
        out = x.copy()
        if mag_latency_s > 0.0:
            out[rows] = np.interp(t[rows] - mag_latency_s, t, x)
        return out

    kappa, r_turn = 0.0, np.zeros(2)
    if kinematic:
        roll, pitch, r_turn = swing_tilt_lever_arm(log, meta)
    heading = at_sample(heading)
    roll, pitch = at_sample(roll), at_sample(pitch)
    segs = swing_segments(log, meta)
    in_first = np.zeros(mag.shape[0], bool)
    in_first[segs[0]] = True
    gap = largest_heading_gap_deg(heading[rows[in_first[rows]]])
    if gap > MAX_SWING_GAP_DEG:
        raise ValueError(f"the swing leaves {gap:.0f} deg of headings unvisited; a compass swing turns through "
                         f"every heading (allowed: no gap over {MAX_SWING_GAP_DEG:.0f} deg between the "
                         "magnetometer samples' headings)")
    m1 = np.where(in_first[rows, None], mag[rows], np.nan)
    # the attitude matrices are needed at the magnetometer samples only
    C = dcm_from_euler_arrays(roll[rows], pitch[rows], heading[rows])
    if kinematic:
        psi0 = float(np.radians(meta.start_heading_deg or 0.0))
        s, kappa, P7 = calibrate_swing_scale(m1, C, m_n, heading[rows] - psi0, sigma_nT)
        P = P7[:6, :6].copy()
        heading = psi0 + (heading - psi0) / (1.0 + kappa)
        C = dcm_from_euler_arrays(roll[rows], pitch[rows], heading[rows])
    else:
        s, P = calibrate_swing(m1, C, m_n, sigma_nT)
    cal = card_from_s(s)
    if len(segs) > 1:
        cal = estimate_vertical_terms(mag[rows], C, m_n, cal, ridge=1e-6)
    pick = rows[np.linspace(0, rows.size - 1, n_table).astype(int)]
    ahrs_h = np.mod(np.degrees(heading[pick]), 360.0)
    raw_h = tilt_compensated_heading_deg(mag[pick], roll[pick], pitch[pick], m_n)
    cal_h = tilt_compensated_heading_deg(cal.apply(mag[pick]), roll[pick], pitch[pick], m_n)
    return SwingResult(s, P, cal, ahrs_h, raw_h, cal_h, float(kappa), (float(r_turn[0]), float(r_turn[1])))
