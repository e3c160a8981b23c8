"""Synthetic truth, estimates and sensor logs with known answers, for scoring, report and Rerun tests.

The flight (``make_truth``) is analytic in ZYX Euler angles at 800 Hz, flat-Earth kinematics,
constant 200 m/s true airspeed:

=========  ========  ===========================================================
segment    time, s   attitude
=========  ========  ===========================================================
level      0-10      wings level, heading 30 deg
roll       10-20     constant-rate aileron roll, 72 deg/s (two full rolls)
turn       20-50     coordinated 60 deg bank turn (bank ramps in/out over 2 s)
pullup     50-60     pitch 0 -> 85 deg -> 0 (half sine), wings level
level      60-80     wings level
=========  ========  ===========================================================

Estimates are built on a 200 Hz clock that is every 4th truth sample (a common clock), with errors
injected either as ZYX Euler offsets or as an exact NED attitude error vector ``eps_n``
(``C_nb_est = exp(-[eps_n x]) C_nb_true``), so a test knows the answer.
"""

from __future__ import annotations

import numpy as np

from ahrs import earth
from ahrs.estimate import Estimate
from ahrs.rotations import (
    Euler,
    dcm_from_quat,
    dcm_from_rotvec,
    euler_from_quat,
    quat_conj,
    quat_from_dcm,
    quat_from_euler,
    quat_mul,
    rotate,
    rotvec_from_quat,
)
from ahrs.sensor_log import SensorLog
from sensors.truth import Truth

DEG = np.pi / 180.0
TRUTH_HZ = 800.0
EST_DECIM = 4  # 200 Hz
SEGMENTS = [
    ("level", 0.0, 10.0),
    ("roll", 10.0, 20.0),
    ("turn", 20.0, 50.0),
    ("pullup", 50.0, 60.0),
    ("level", 60.0, 80.0),
]
V_TAS = 200.0
HEADING0 = 30.0 * DEG
ROLL_RATE = 72.0 * DEG
BANK = 60.0 * DEG
PULLUP_PITCH = 85.0 * DEG


def euler_profile(t: np.ndarray) -> Euler:
    """The flight's true ZYX Euler angles (rad) at times ``t``."""
    t = np.asarray(t, dtype=float)
    roll = np.zeros_like(t)
    pitch = np.zeros_like(t)
    heading = np.full_like(t, HEADING0)
    m = (t >= 10.0) & (t < 20.0)
    roll[m] = ROLL_RATE * (t[m] - 10.0)
    # coordinated turn: bank with 2 s ramps, heading rate g tan(bank) / V, integrated analytically
    ramp = np.clip(np.minimum(t - 20.0, 50.0 - t) / 2.0, 0.0, 1.0)
    bank = BANK * np.where((t > 20.0) & (t < 50.0), ramp, 0.0)
    roll = roll + bank
    rate = earth.G0 * np.tan(bank) / V_TAS
    dt = np.diff(t, prepend=t[0])
    heading = HEADING0 + np.cumsum(rate * dt)
    m = (t >= 50.0) & (t < 60.0)
    pitch[m] = PULLUP_PITCH * np.sin(np.pi * (t[m] - 50.0) / 10.0)
    roll = np.angle(np.exp(1j * roll))
    return Euler(roll=roll, pitch=pitch, heading=np.mod(heading, 2 * np.pi))


def make_truth(
    duration_s: float = 80.0, rate_hz: float = TRUTH_HZ, lat_deg: float = 45.0, lon_deg: float = 7.0
) -> Truth:
    """Truth of the synthetic flight (see the module docstring), ``duration_s`` <= 80 s."""
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    e = euler_profile(t)
    q_nb = quat_from_euler(e)
    dt = 1.0 / rate_hz
    # body rate that carries q[k] to q[k+1] exactly (flat, non-rotating Earth: omega_ib = omega_nb)
    dq = quat_mul(quat_conj(q_nb[:-1]), q_nb[1:])
    omega = rotvec_from_quat(dq) / dt
    omega = np.vstack([omega, omega[-1:]])
    omega_dot = np.gradient(omega, dt, axis=0)
    # velocity along the nose, flat Earth for lat/lon
    C = dcm_from_quat(q_nb)
    v_n = V_TAS * C[:, :, 0]
    pos = np.cumsum(v_n * dt, axis=0) - v_n[0] * dt
    lat0, lon0 = lat_deg * DEG, lon_deg * DEG
    r_n, r_e = earth.radii(lat0)
    alt = 3000.0 - pos[:, 2]
    lat = lat0 + pos[:, 0] / r_n
    lon = lon0 + pos[:, 1] / (r_e * np.cos(lat0))
    acc_n = np.gradient(v_n, dt, axis=0)
    f_n = acc_n - earth.gravity_n(lat, alt)
    f_b = rotate(quat_conj(q_nb), f_n)
    seg = np.zeros(n, dtype=np.int64)
    for i, (_, a, b) in enumerate(SEGMENTS):
        seg[(t >= a) & (t < b)] = i
    seg[t >= SEGMENTS[-1][2]] = len(SEGMENTS) - 1
    return Truth(
        t_s=t,
        lat=lat,
        lon=lon,
        alt=alt,
        v_n=v_n,
        q_nb=q_nb,
        omega_ib_b=omega,
        omega_dot_ib_b=omega_dot,
        f_b=f_b,
        earth_angle=earth.OMEGA_IE * t,
        tas=np.full(n, V_TAS),
        alt_pressure=alt.copy(),
        mach=np.full(n, V_TAS / 328.0),
        alpha=np.full(n, 3.0 * DEG),
        beta=np.zeros(n),
        nz_g=-f_b[:, 2] / earth.G0,
        wind_n=np.zeros((n, 3)),
        segment=seg,
        segment_names=[s[0] for s in SEGMENTS],
        on_ground=np.zeros(n, dtype=bool),
    )


def _estimate_from_q(t: np.ndarray, q: np.ndarray, sigma_n: np.ndarray | float) -> Estimate:
    n = t.shape[0]
    sig = np.broadcast_to(np.asarray(sigma_n, dtype=float), (n, 3)).copy()
    P = np.zeros((n, 3, 3))
    P[:, [0, 1, 2], [0, 1, 2]] = sig**2
    nan3 = np.full((n, 3), np.nan)
    innov_a = nan3.copy()
    innov_a[::2] = 0.01
    innov_m = nan3.copy()
    innov_m[::8] = 5e-9
    rej = np.zeros(n, dtype=bool)
    rej_a = rej.copy()
    rej_a[(t > 20.0) & (t < 22.0)] = True  # gated during the turn entry
    return Estimate(
        t_s=t,
        q_nb=q,
        sigma_att_n=sig,
        P_att_n=P,
        gyro_bias_b=np.zeros((n, 3)),
        sigma_gyro_bias_b=np.full((n, 3), 1e-6),
        accel_maneuver_b=np.zeros((n, 3)),
        innov_accel_b=innov_a,
        innov_mag_b=innov_m,
        rejected_accel=rej_a,
        rejected_mag=rej,
    )


def estimate_times(truth: Truth) -> np.ndarray:
    """The 200 Hz estimate clock: every 4th truth sample."""
    return truth.t_s[::EST_DECIM].copy()


def estimate_euler_offset(
    truth: Truth,
    d_roll: float | np.ndarray = 0.0,
    d_pitch: float | np.ndarray = 0.0,
    d_heading: float | np.ndarray = 0.0,
    sigma_n: float | np.ndarray = 0.1 * DEG,
) -> Estimate:
    """Estimate at 200 Hz whose ZYX Euler angles are truth's plus the given offsets (rad)."""
    e = euler_from_quat(truth.q_nb[::EST_DECIM])
    e2 = Euler(roll=e.roll + d_roll, pitch=e.pitch + d_pitch, heading=e.heading + d_heading)
    return _estimate_from_q(estimate_times(truth), quat_from_euler(e2), sigma_n)


def estimate_eps(truth: Truth, eps_n: np.ndarray, sigma_n: float | np.ndarray = 0.1 * DEG) -> Estimate:
    """Estimate at 200 Hz with the exact NED attitude error ``eps_n`` (rad, (3,) or (N, 3)).

    ``C_nb_est = exp(-[eps_n x]) @ C_nb_true``, the convention of :func:`runner.scoring.attitude_error_n`.
    """
    q_true = truth.q_nb[::EST_DECIM]
    n = q_true.shape[0]
    eps = np.broadcast_to(np.asarray(eps_n, dtype=float), (n, 3))
    C_est = dcm_from_rotvec(-eps) @ dcm_from_quat(q_true)
    return _estimate_from_q(estimate_times(truth), quat_from_dcm(C_est), sigma_n)


def make_sensor_log(truth: Truth) -> SensorLog:
    """A plausible 200 Hz sensor log from truth (no sensor errors): increments over 4 truth steps."""
    t = estimate_times(truth)
    dt = truth.dt
    n = t.shape[0]
    omega = truth.omega_ib_b
    dth = np.add.reduceat(omega[:-1] * dt, np.arange(0, len(truth) - 1, EST_DECIM), axis=0)
    dv = np.add.reduceat(truth.f_b[:-1] * dt, np.arange(0, len(truth) - 1, EST_DECIM), axis=0)
    dth = np.vstack([np.zeros((1, 3)), dth])[:n]
    dv = np.vstack([np.zeros((1, 3)), dv])[:n]
    m_n = np.array([20e-6, 1e-6, 43e-6])
    mag = rotate(quat_conj(truth.q_nb[::EST_DECIM]), m_n)
    mag[np.arange(n) % 4 != 0] = np.nan
    return SensorLog(
        t_s=t,
        dtheta_b=dth,
        dv_b=dv,
        mag_b=mag,
        tas=truth.tas[::EST_DECIM].copy(),
        alt=truth.alt_pressure[::EST_DECIM].copy(),
        temp_c=np.full(n, 25.0),
    )


def estimate_realistic(truth: Truth, seed: int = 0) -> Estimate:
    """An estimate that looks like a filter's: low-pass noise, tilt error growing in the maneuvers and
    decaying after, a small heading offset; sigma grows with the maneuvers (for report/Rerun views)."""
    rng = np.random.default_rng(seed)
    t = estimate_times(truth)
    n = t.size
    dt = t[1] - t[0]
    seg = truth.segment[::EST_DECIM]
    a = np.exp(-dt / 3.0)
    w = rng.normal(scale=0.04 * DEG * np.sqrt(1 - a * a), size=(n, 3))
    noise = np.zeros((n, 3))
    for k in range(1, n):
        noise[k] = a * noise[k - 1] + w[k]
    drive = np.where((seg == 1) | (seg == 3), 1.0, 0.0)
    grow = np.zeros(n)
    for k in range(1, n):
        grow[k] = grow[k - 1] + dt * (drive[k] * 0.04 * DEG - grow[k - 1] / 4.0)
    eps = noise.copy()
    eps[:, 0] += grow
    eps[:, 1] -= 0.5 * grow
    eps[:, 2] += 0.15 * DEG + 2.0 * grow
    sig = np.column_stack([0.05 * DEG + 1.5 * grow, 0.05 * DEG + 1.5 * grow, 0.12 * DEG + 2.5 * grow])
    est = estimate_eps(truth, eps, sigma_n=sig)
    est.innov_accel_b[::2] = rng.normal(scale=0.05, size=(len(est.innov_accel_b[::2]), 3))
    est.innov_mag_b[::8] = rng.normal(scale=50e-9, size=(len(est.innov_mag_b[::8]), 3))
    return est
