"""Exactly consistent synthetic truth for the sensor tests (and checks that it is consistent).

``consistent_truth`` builds an analytic flight on the WGS84 ellipsoid at 800 Hz: the position moves
north-east and climbs/descends, the attitude rolls continuously while the pitch swings by +-70 deg,
the heading turns, and a 25 Hz coning wobble is superimposed.  The inertial body rate of each step is the
constant rate that carries ``q_ib[k]`` to ``q_ib[k+1]`` exactly, with ``q_ib = q_ie(t) q_en(lat, lon) q_nb``,
so integrating it with the Earth and transport rates removed must reproduce ``q_nb`` (the
:class:`sensors.truth.Truth` contract).  ``static_truth`` is a level, motionless IMU on the rotating Earth
(arrays are read-only broadcast views, so very long runs cost no memory).
"""

from __future__ import annotations

import numba
import numpy as np

from ahrs import earth
from ahrs.rotations import (
    Euler,
    dcm_from_quat,
    quat_conj,
    quat_from_dcm,
    quat_from_euler,
    quat_from_rotvec,
    quat_mul,
    rotate,
    rotvec_from_quat,
)
from sensors.truth import Truth

DEG = np.pi / 180.0


def q_ni(lat, lon, earth_angle):
    """``q_ni = q_ne q_ei`` (inertial to NED)."""
    return quat_mul(quat_from_dcm(earth.C_ne(lat, lon)), quat_from_dcm(earth.C_ei(earth_angle)))


def consistent_truth(duration_s: float = 60.0, rate_hz: float = 800.0, lat0_deg: float = 47.0,
                     lon0_deg: float = 8.0, roll_rate_deg_s: float = 120.0, coning_deg: float = 0.2,
                     coning_hz: float = 25.0) -> Truth:
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    # position: analytic lat/lon/alt; velocity from their exact derivatives
    lat = lat0_deg * DEG + 2.5e-5 * t + 1e-4 * np.sin(2 * np.pi * t / 300.0)
    lat_d = 2.5e-5 + 1e-4 * 2 * np.pi / 300.0 * np.cos(2 * np.pi * t / 300.0)
    lon = lon0_deg * DEG + 3.0e-5 * t
    lon_d = np.full(n, 3.0e-5)
    alt = 5000.0 + 1500.0 * np.sin(2 * np.pi * t / 240.0)
    alt_d = 1500.0 * 2 * np.pi / 240.0 * np.cos(2 * np.pi * t / 240.0)
    r_n, r_e = earth.radii(lat)
    v_n = np.stack([lat_d * (r_n + alt), lon_d * (r_e + alt) * np.cos(lat), -alt_d], axis=-1)
    # attitude: continuous roll, pitch swings, heading turns, plus coning
    e = Euler(roll=np.angle(np.exp(1j * roll_rate_deg_s * DEG * t)),
              pitch=70.0 * DEG * np.sin(2 * np.pi * t / 40.0),
              heading=np.mod(0.3 + 0.05 * t, 2 * np.pi))
    w = 2 * np.pi * coning_hz * t
    cone = coning_deg * DEG * np.stack([np.cos(w), np.sin(w), np.zeros(n)], axis=-1)
    q_nb = quat_mul(quat_from_euler(e), quat_from_rotvec(cone))
    earth_angle = earth.OMEGA_IE * t
    q_ib = quat_mul(quat_conj(q_ni(lat, lon, earth_angle)), q_nb)
    dt = 1.0 / rate_hz
    omega = rotvec_from_quat(quat_mul(quat_conj(q_ib[:-1]), q_ib[1:])) / dt
    omega = np.vstack([omega, omega[-1:]])
    omega_dot = np.gradient(omega, dt, axis=0)
    acc_n = np.gradient(v_n, dt, axis=0)
    f_b = rotate(quat_conj(q_nb), acc_n - earth.gravity_n(lat, alt))
    return Truth(t_s=t, lat=lat, lon=lon, alt=alt, v_n=v_n, q_nb=q_nb, omega_ib_b=omega, omega_dot_ib_b=omega_dot,
                 f_b=f_b, earth_angle=earth_angle, tas=np.linalg.norm(v_n, axis=1), alt_pressure=alt.copy(),
                 mach=np.full(n, 0.8), alpha=np.zeros(n), beta=np.zeros(n), nz_g=-f_b[:, 2] / earth.G0,
                 wind_n=np.zeros((n, 3)), segment=np.zeros(n, dtype=np.int64), segment_names=["flight"],
                 on_ground=np.zeros(n, dtype=bool))


def static_truth(duration_s: float, rate_hz: float, lat_deg: float = 45.0, heading_deg: float = 0.0,
                 alt_m: float = 100.0) -> Truth:
    """A level IMU at rest on the rotating Earth: omega_ib_b = Earth rate, f_b = (0, 0, -g)."""
    n = int(round(duration_s * rate_hz)) + 1
    lat = lat_deg * DEG
    q = quat_from_euler(Euler(roll=np.float64(0.0), pitch=np.float64(0.0), heading=np.float64(heading_deg * DEG)))
    C_bn = dcm_from_quat(q).T
    w_b = C_bn @ earth.earth_rate_n(np.float64(lat))
    g = float(earth.gravity_magnitude(lat, alt_m))
    f_b = C_bn @ np.array([0.0, 0.0, -g])
    t = np.arange(n) / rate_hz

    def c(x, shape=()):
        return np.broadcast_to(np.asarray(x, dtype=float), (n,) + shape)

    return Truth(t_s=t, lat=c(lat), lon=c(0.1), alt=c(alt_m), v_n=c(np.zeros(3), (3,)), q_nb=c(q, (4,)),
                 omega_ib_b=c(w_b, (3,)), omega_dot_ib_b=c(np.zeros(3), (3,)), f_b=c(f_b, (3,)),
                 earth_angle=earth.OMEGA_IE * t, tas=c(0.0), alt_pressure=c(alt_m), mach=c(0.0), alpha=c(0.0),
                 beta=c(0.0), nz_g=c(g / earth.G0), wind_n=c(np.zeros(3), (3,)),
                 segment=np.broadcast_to(np.int64(0), (n,)), segment_names=["static"],
                 on_ground=np.broadcast_to(True, (n,)))


@numba.njit(cache=True)
def _cum_right(q0, dq):
    """q[k] = q[k-1] * dq[k] (right multiplication), q[-1] = q0."""
    out = np.empty_like(dq)
    w, x, y, z = q0[0], q0[1], q0[2], q0[3]
    for k in range(dq.shape[0]):
        a, b, c, d = dq[k, 0], dq[k, 1], dq[k, 2], dq[k, 3]
        w, x, y, z = (w * a - x * b - y * c - z * d, w * b + x * a + y * d - z * c,
                      w * c - x * d + y * a + z * b, w * d + x * c - y * b + z * a)
        nrm = np.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w / nrm, x / nrm, y / nrm, z / nrm
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = w, x, y, z
    return out


def cum_right(q0: np.ndarray, dq: np.ndarray) -> np.ndarray:
    return _cum_right(np.asarray(q0, float), np.ascontiguousarray(dq, dtype=float))


def cum_left(q0: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """q[k] = dq[k] * q[k-1]: via conjugates, conj(q[k]) = conj(q[k-1]) conj(dq[k])."""
    return quat_conj(cum_right(quat_conj(q0), quat_conj(dq)))


def angle_between(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) of ``conj(q1) q2``."""
    return np.linalg.norm(rotvec_from_quat(quat_mul(quat_conj(q1), q2)), axis=-1)


def strapdown_nav(truth: Truth, dtheta: np.ndarray, imu_decim: int, coning: bool = False) -> np.ndarray:
    """Integrate angle increments in n with the Earth and transport rates removed (ahrs.earth), truth-aided.

    ``q_nb[k] = exp(-omega_in_n dt / 2) q_nb[k-1] exp(phi_k / 2)`` with ``omega_in_n`` at the interval's
    midpoint from the truth's lat, alt and v_n; ``phi`` = dtheta, or with the two-sample coning correction
    for raw increments.  Returns q_nb at the IMU instants (K, 4).
    """
    k = dtheta.shape[0]
    dt = truth.dt * imu_decim
    phi = dtheta.copy()
    if coning:
        phi[1:] += np.cross(dtheta[:-1], dtheta[1:]) / 12.0
    mid = imu_decim * np.arange(k) + imu_decim // 2
    w_in = earth.earth_rate_n(truth.lat[mid]) + earth.transport_rate_n(truth.lat[mid], truth.alt[mid], truth.v_n[mid])
    right = cum_right(np.array([1.0, 0, 0, 0]), quat_from_rotvec(phi))
    left = cum_left(np.array([1.0, 0, 0, 0]), quat_from_rotvec(-w_in * dt))
    return quat_mul(quat_mul(left, truth.q_nb[0]), right)


# ----------------------------------------------------------------------------------------------
def test_consistent_truth_rate_reproduces_attitude():
    tr = consistent_truth(duration_s=5.0)
    q_ib = quat_mul(quat_conj(q_ni(tr.lat, tr.lon, tr.earth_angle)), tr.q_nb)
    q_hat = quat_mul(q_ib[0], cum_right(np.array([1.0, 0, 0, 0]), quat_from_rotvec(tr.omega_ib_b[:-1] * tr.dt)))
    assert np.max(angle_between(q_hat, q_ib[1:])) < 1e-9


def test_consistent_truth_transport_rate_matches_frame_rotation():
    tr = consistent_truth(duration_s=2.0)
    # rotation of n relative to e over one step from lat/lon vs omega_en_n from ahrs.earth
    q_en = quat_conj(quat_from_dcm(earth.C_ne(tr.lat, tr.lon)))
    d = rotvec_from_quat(quat_mul(quat_conj(q_en[:-1]), q_en[1:])) / tr.dt
    w_en = earth.transport_rate_n(tr.lat[:-1], tr.alt[:-1], tr.v_n[:-1])
    assert np.max(np.abs(d - w_en)) < 1e-6 * np.max(np.abs(w_en))


def test_static_truth_is_level_and_reads_earth_rate():
    tr = static_truth(10.0, 100.0, lat_deg=30.0)
    assert np.allclose(np.linalg.norm(tr.omega_ib_b, axis=1), earth.OMEGA_IE)
    assert np.allclose(tr.f_b[:, :2], 0.0) and np.all(tr.f_b[:, 2] < -9.7)
