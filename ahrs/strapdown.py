"""Strapdown attitude mechanization from angle and velocity increments (pure computation).

Frames and conventions: see :mod:`ahrs`.  All functions act on one IMU sample (readable reference
forms; :mod:`ahrs.kernel` fuses the same arithmetic).

Attitude (body b relative to local-level NED n), one sample ``k`` over ``(t[k-1], t[k]]``::

    phi_k   = dtheta_k + (1/12) dtheta_{k-1} x dtheta_k            (two-sample coning correction)
    q_nb   <- exp(-omega_in_n dt / 2) * q_nb * exp(phi_k / 2)       (body rotation, then n-frame rotation)
    omega_in_n = omega_ie_n(lat) + omega_en_n(lat, h, v_n)          (Earth rate + transport rate)

The paper (section 4.2) neglects ``omega_in``; at 0.5 deg/h gyro bias the Earth's 15 deg/h and the
~10 deg/h transport rate of a fighter are not negligible, so they are compensated here.  The ground
velocity ``v_n`` is not measured: it is formed from the air data, ``v_n = (V_h cos psi, V_h sin psi, -hdot)``
with ``V_h = sqrt(TAS^2 - hdot^2)`` and ``psi`` the heading of the body x axis (wind is neglected).

Increments.  With ``raw`` increments (plain pulse sums, the default of the paper's FPGA counters) the
strapdown compensates coning (above) and rotation plus sculling of the velocity increment, resolved in the
body frame at the start of the sample (two-sample algorithm)::

    dv'_k = dv_k + 1/2 dtheta_k x dv_k + 1/12 (dtheta_{k-1} x dv_k + dv_{k-1} x dtheta_k)

With ``rotvec`` increments (an IMU with its own coning/sculling processor) both corrections are off, so
nothing is corrected twice.

Lever arm: the accelerometers sit at ``r_b`` (m, body FRD) from the CG, so
``f_imu = f_cg + omega_dot x r + omega x (omega x r)``; over sample ``k`` (rates ``w_k = dtheta_k / dt``)
``dv_cg = dv_imu - (w_{k+1} - w_{k-1}) / 2 x r - w_k x (w_k x r) dt`` (the central difference is the change of
the instantaneous rate over the sample; :func:`lever_arm_dv_series`).

Sensor bandwidth: each channel reaches the log through a first-order response of bandwidth ``B`` (table 1
and 2: > 100 Hz), ``tau x_m' + x_m = x`` with ``tau = 1 / (2 pi B)`` (1.06 ms at 150 Hz), so ``x = x_m + tau x_m'``:
over sample ``k`` the true increment is ``dx_k = dx_m,k + tau (w_k - w_{k-1})`` with the interval-mean rates
``w_k = dx_m,k / dt`` (:func:`undo_first_order_lag`).  Uncompensated, the delay shows as 0.16 deg of attitude
error in a 150 deg/s roll, and the low-passed rates of a roll in a turn integrate to a heading drift (0.06 deg
after one roll of the synthetic test flight); the correction telescopes, so it adds no long-term noise.

Mean (air-data) acceleration of the CG in body axes, the ``a_bar`` of eq. 3: the air velocity is
``V_b = V u_b``, ``u_b = (cos a cos b, sin b, sin a cos b)`` with the flow angles from the airframe's lift and
side-force equations (:func:`flow_angles`; ``a = b = 0`` without airframe data), and
``a_bar_b = Vdot u_b + V u_b' + omega_ib_b x V_b + C_bn (omega_ie_n x v_n)``
(``= Vdot_b + omega_nb x V_b + C_bn ((2 omega_ie + omega_en) x v_n)``, the Coriolis term included) so that
``f_b = a_bar_b + delta_a_b - C_bn g_n`` (eq. 7; ``g_n`` is normal gravity, centrifugal included;
the inertial rate ``omega_ib`` already carries ``omega_in x v``).
"""

from __future__ import annotations

import numpy as np

from ahrs import earth
from ahrs.rotations import dcm_from_quat, quat_from_rotvec, quat_mul, quat_normalize


def coning_rotvec(dtheta_prev: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of one sample from two successive angle increments (rad), two-sample coning."""
    return dtheta + np.cross(dtheta_prev, dtheta) / 12.0


def attitude_update(q_nb: np.ndarray, phi_b: np.ndarray, omega_in_n: np.ndarray, dt: float) -> np.ndarray:
    """``q_nb <- exp(-omega_in_n dt/2) * q_nb * exp(phi_b/2)``, renormalized (phi_b rad, omega_in_n rad/s)."""
    q = quat_mul(q_nb, quat_from_rotvec(phi_b))
    q = quat_mul(quat_from_rotvec(-omega_in_n * dt), q)
    return quat_normalize(q)


def lever_arm_dv(dv_imu_b: np.ndarray, omega_b: np.ndarray, omega_prev_b: np.ndarray, r_b: np.ndarray,
                 dt: float) -> np.ndarray:
    """Velocity increment (m/s) at the CG from the one at the IMU at ``r_b`` (m); rates in rad/s."""
    return dv_imu_b - np.cross(omega_b - omega_prev_b, r_b) - np.cross(omega_b, np.cross(omega_b, r_b)) * dt


def lever_arm_dv_series(dtheta_b: np.ndarray, dv_b: np.ndarray, dt: np.ndarray, r_b: np.ndarray,
                        bad: np.ndarray | None = None) -> np.ndarray:
    """Velocity increments (m/s, (N, 3)) at the CG from those at the IMU at ``r_b`` (m), vectorized.

    Rates ``w_k = dtheta_k / dt_k`` (rad/s); ``omega_dot x r`` integrated over a sample is the change of the
    instantaneous rate, ``(w_{k+1} - w_{k-1}) / 2`` (one-sided at the ends; zero next to ``bad`` rows).
    The readable form of step 4 of :func:`ahrs.prep_kernel.prep_pass`, which the replay runs compiled.
    """
    r = np.asarray(r_b, float)
    if not np.any(r):
        return np.array(dv_b, float, copy=True)
    w = dtheta_b / dt[:, None]
    n = w.shape[0]
    dw = np.zeros_like(w)
    if n >= 3:
        dw[1:-1] = 0.5 * (w[2:] - w[:-2])
    if n >= 2:
        dw[0] = w[1] - w[0]
        dw[-1] = w[-1] - w[-2]
    if bad is not None and np.any(bad):
        near = bad.copy()
        near[1:] |= bad[:-1]
        near[:-1] |= bad[1:]
        dw[near] = 0.0
    return dv_b - np.cross(dw, r) - np.cross(w, np.cross(w, r)) * dt[:, None]


def undo_first_order_lag(inc: np.ndarray, dt: np.ndarray, tau: float, limit_rate: float = np.inf) -> np.ndarray:
    """Increments ``(N, 3)`` of a first-order channel (time constant ``tau``, s) with the lag removed:
    ``inc_k + tau (inc_k / dt_k - inc_{k-1} / dt_{k-1})`` (module docstring).  A row next to a non-finite row or
    to a rate beyond ``limit_rate`` (a clipped axis: its derivative means nothing) is left as it is."""
    inc = np.asarray(inc, dtype=float)
    if tau <= 0.0 or inc.shape[0] < 2:
        return inc
    w = inc / np.asarray(dt, dtype=float)[:, None]
    d = w[1:] - w[:-1]
    ok = np.isfinite(d) & (np.abs(w[1:]) < limit_rate) & (np.abs(w[:-1]) < limit_rate)
    out = inc.copy()
    out[1:] += np.where(ok, tau * d, 0.0)
    return out


def isa_density(h: float) -> float:
    """ISA air density (kg/m^3) at pressure altitude ``h`` (m): troposphere and the lower stratosphere."""
    if h < 11000.0:
        return 1.225 * (1.0 - 2.25577e-5 * h) ** 4.2559
    return 0.36392 * np.exp(-(h - 11000.0) / 6341.62)


def flow_angles(f_b: np.ndarray, tas: float, h: float, k_alpha: float, k_beta: float,
                alpha0: float) -> tuple[float, float]:
    """Angle of attack and sideslip (rad) from the lift and side-force equations of the airframe.

    ``a = alpha0 + k_alpha (-f_z) / q``, ``b = k_beta f_y / q`` with ``q = rho(h) V^2 / 2`` (Pa), ``f_b`` the
    specific force (m/s^2) and ``k = (W/S) / C_L_alpha`` (kg/m^2 per rad) (:class:`ahrs.ekf.EkfSettings`).
    Clipped to +-20 deg / +-10 deg; zero below 40 m/s (on the ground no lift model applies).
    """
    if tas < 40.0 or (k_alpha == 0.0 and k_beta == 0.0):
        return 0.0, 0.0
    q = 0.5 * isa_density(h) * tas * tas
    a = min(max(alpha0 + k_alpha * (-f_b[2]) / q, -0.35), 0.35)
    b = min(max(k_beta * f_b[1] / q, -0.175), 0.175)
    return float(a), float(b)


def flow_direction(alpha: float, beta: float) -> np.ndarray:
    """Unit air-velocity direction in body axes ``u_b = (cos a cos b, sin b, sin a cos b)``."""
    return np.array([np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)])


def body_x_heading_dir(C_nb: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """Unit horizontal direction (N, E) of the body x axis; ``prev`` when the nose points vertically."""
    u = np.array([C_nb[0, 0], C_nb[1, 0]])
    n = np.hypot(u[0], u[1])
    return u / n if n > 1e-3 else prev


def velocity_from_airdata(heading_dir: np.ndarray, tas: float, alt_rate: float) -> np.ndarray:
    """Ground velocity ``v_n`` (m/s) from TAS (m/s), the body-x heading direction and the altitude rate (m/s)."""
    vh = np.sqrt(max(tas * tas - alt_rate * alt_rate, 0.0))
    return np.array([vh * heading_dir[0], vh * heading_dir[1], -alt_rate])


def nav_rate_n(lat: float, alt: float, v_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(omega_ie_n, omega_in_n)`` in rad/s: Earth rate and Earth plus transport rate at lat (rad), alt (m)."""
    w_ie = earth.earth_rate_n(np.float64(lat))
    w_en = earth.transport_rate_n(np.float64(lat), np.float64(alt), v_n)
    return w_ie, w_ie + w_en


def mean_accel_b(C_nb: np.ndarray, omega_ib_b: np.ndarray, omega_ie_n: np.ndarray, tas: float, tas_rate: float,
                 u_b: np.ndarray, u_b_rate: np.ndarray, v_n: np.ndarray) -> np.ndarray:
    """Air-data mean acceleration ``a_bar_b`` (m/s^2) of eq. 3 with ``V_b = TAS u_b`` (module docstring).

    ``u_b`` the flow direction (:func:`flow_direction`), ``u_b_rate`` its rate (1/s), ``v_n`` (m/s) for the
    Coriolis term.
    """
    v_b = tas * u_b
    return tas_rate * u_b + tas * u_b_rate + np.cross(omega_ib_b, v_b) + C_nb.T @ np.cross(omega_ie_n, v_n)


def dead_reckon(lat: float, lon: float, alt: float, v_n: np.ndarray, dt: float) -> tuple[float, float]:
    """Latitude and longitude (rad) advanced by ``v_n`` (m/s) over ``dt`` (s) at height ``alt`` (m)."""
    r_n, r_e = earth.radii(lat)
    lat_new = lat + v_n[0] / (r_n + alt) * dt
    lon_new = lon + v_n[1] / ((r_e + alt) * np.cos(lat)) * dt
    return float(lat_new), float(lon_new)


def track_second_order(x: float, xdot: float, y: float, dt: float, bandwidth: float) -> tuple[float, float]:
    """One step of a critically damped second-order tracker of a measured signal ``y`` and its rate.

    ``x' = xdot + 2 w (y - x)``, ``xdot' = w^2 (y - x)`` with ``w = bandwidth`` (rad/s), explicit Euler
    over ``dt`` (s) (stable for ``w dt < 1``).  Used for TAS and its rate, altitude and its rate.
    """
    r = y - x
    return x + dt * (xdot + 2.0 * bandwidth * r), xdot + dt * bandwidth * bandwidth * r


def gyro_only(q0_nb: np.ndarray, dtheta_b: np.ndarray, lat: float, omega_in_n: np.ndarray | None = None,
              dt: float | None = None) -> np.ndarray:
    """Gyro-only attitude history (N, 4) from ``q0_nb`` with coning correction and Earth-rate compensation.

    ``omega_in_n`` defaults to the Earth rate at ``lat`` (a vehicle at rest); ``dt`` (s) is the sample period.
    """
    n = dtheta_b.shape[0]
    w_in = earth.earth_rate_n(np.float64(lat)) if omega_in_n is None else omega_in_n
    out = np.empty((n, 4))
    q = quat_normalize(np.asarray(q0_nb, float))
    prev = np.zeros(3) if n == 0 else dtheta_b[0]
    step = 0.0 if dt is None else dt
    for k in range(n):
        q = attitude_update(q, coning_rotvec(prev, dtheta_b[k]), w_in, step)
        prev = dtheta_b[k]
        out[k] = q
    return out


__all__ = [
    "attitude_update",
    "body_x_heading_dir",
    "coning_rotvec",
    "dcm_from_quat",
    "dead_reckon",
    "gyro_only",
    "flow_angles",
    "flow_direction",
    "isa_density",
    "lever_arm_dv",
    "lever_arm_dv_series",
    "mean_accel_b",
    "nav_rate_n",
    "track_second_order",
    "velocity_from_airdata",
]
