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

Lever arm: the accelerometers sit at ``r_b`` (m, body FRD) from the CG, so
``f_imu = f_cg + omega_dot x r + omega x (omega x r)``; over one sample
``dv_cg = dv_imu - (omega_k - omega_{k-1}) x r - omega_k x (omega_k x r) dt``.

Mean (air-data) acceleration of the CG in body axes, the ``a_bar`` of eq. 3: with the air velocity taken
along body x, ``V_b = (V, 0, 0)`` (angle of attack and sideslip unknown),
``a_bar_b = (Vdot, 0, 0) + omega_ib_b x V_b + C_bn (omega_ie_n x v_n)``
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


def mean_accel_b(C_nb: np.ndarray, omega_ib_b: np.ndarray, omega_in_n: np.ndarray, omega_ie_n: np.ndarray,
                 tas: float, tas_rate: float, v_n: np.ndarray) -> np.ndarray:
    """Air-data mean acceleration ``a_bar_b`` (m/s^2) of eq. 3 with ``V_b = (TAS, 0, 0)`` (module docstring)."""
    v_b = np.array([tas, 0.0, 0.0])
    return np.array([tas_rate, 0.0, 0.0]) + np.cross(omega_ib_b, v_b) + C_nb.T @ np.cross(omega_ie_n, v_n)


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
    "lever_arm_dv",
    "mean_accel_b",
    "nav_rate_n",
    "track_second_order",
    "velocity_from_airdata",
]
