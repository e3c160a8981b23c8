"""Synthetic sensor logs from analytic fighter motion, for testing ahrs/ without JSBSim or sensors/.

The motion is generated on a fine sub-step grid (``substeps`` per IMU sample): body rates relative to NED
``omega_nb_b`` from a simple maneuver autopilot (cruise, rolls, coordinated level turns at n g, loops,
speed changes), held constant over a sub-step; the attitude is integrated exactly as
``q_nb <- exp(-omega_in h/2) q_nb exp(omega_ib h/2)`` with ``omega_ib = omega_nb + C_bn omega_in``.
The air velocity is ``V_b = V (cos a, 0, sin a)`` with an angle of attack ``a`` that follows the load
factor (``alpha_per_g`` rad per g) through a 0.3 s lag, so that the AHRS's ``V_b = (TAS, 0, 0)`` is wrong
the way a real one is.  Kinematics (NED mechanization, no wind):
``f_b = Vdot_b + omega_nb x V_b + C_bn ((2 omega_ie + omega_en) x v_n - g_n)``.
Sensors: ideal increments (sums over the sub-steps) plus optional bias, white noise, scale factor and a
hard/soft-iron magnetometer; magnetometer and air data at lower rates (NaN between).
"""

from __future__ import annotations

import dataclasses
import datetime as dt

import numba
import numpy as np

from ahrs import earth
from ahrs.run import FieldGrid, field_at, field_grid
from ahrs.sensor_log import SensorLog, SensorMeta

G = 9.80665
CRUISE, ROLL, TURN, LOOP, ACCEL = 0, 1, 2, 3, 4


def fighter_profile(scale: float = 1.0) -> list[tuple]:
    """A ~3 min fighter sortie: rolls at 180 deg/s, 5-7 g sustained turns, a 4 g loop, a speed change."""
    return [
        (CRUISE, 20.0), (ROLL, 2.0 + 0.3, 180.0), (CRUISE, 8.0), (TURN, 22.0, 6.0), (CRUISE, 8.0),
        (LOOP, 2 * np.pi * 220.0 / (4.0 * G) + 1.0, 4.0), (CRUISE, 8.0), (ROLL, 4.0 + 0.3, -180.0), (CRUISE, 6.0),
        (TURN, 20.0, -7.0),
        (CRUISE, 6.0), (ACCEL, 10.0, 8.0), (TURN, 15.0, 5.0), (CRUISE, 15.0),
    ]


@dataclasses.dataclass
class SensorErrors:
    """What the synthetic sensors inject (kept apart from what the filter assumes)."""

    gyro_bias_deg_hr: float = 0.0
    gyro_arw_deg_rthr: float = 0.0
    gyro_sf_ppm: float = 0.0
    accel_bias_mg: float = 0.0
    accel_vrw_mps_rthr: float = 0.0
    mag_noise_nT: float = 0.0
    mag_hard_nT: tuple = (0.0, 0.0, 0.0)
    mag_soft: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    tas_noise_mps: float = 0.0
    alt_noise_m: float = 0.0


TABLE12 = SensorErrors(gyro_bias_deg_hr=0.5, gyro_arw_deg_rthr=0.01, gyro_sf_ppm=200.0, accel_bias_mg=0.3,
                       accel_vrw_mps_rthr=0.03, mag_noise_nT=30.0, tas_noise_mps=0.3, alt_noise_m=1.0)


@dataclasses.dataclass
class SynthRun:
    log: SensorLog
    meta: SensorMeta
    q_nb: np.ndarray  # truth at the IMU samples (N, 4)
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    m_b_true: np.ndarray  # undistorted body field (N, 3), T
    grid: FieldGrid


@numba.njit(cache=True)
def _qmul(p, q):
    return np.array([
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]])


@numba.njit(cache=True)
def _qexp(th):
    a = np.sqrt(th[0] ** 2 + th[1] ** 2 + th[2] ** 2)
    k = 0.5 - a * a / 48.0 if a < 1e-4 else np.sin(0.5 * a) / a
    return np.array([np.cos(0.5 * a), k * th[0], k * th[1], k * th[2]])


@numba.njit(cache=True)
def _dcm(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z]])


@numba.njit(cache=True)
def _smooth(t, t0, t1, ramp):
    u = min(max((t - t0) / ramp, 0.0), 1.0) * min(max((t1 - t) / ramp, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


@numba.njit(cache=True)
def _simulate(seg, rate_hz, substeps, lat0, lon0, alt0, V0, heading0, alpha_per_g, q_lat, q_alt):
    n_seg = seg.shape[0]
    T = seg[n_seg - 1, 2]
    N = int(T * rate_hz) + 1
    h = 1.0 / (rate_hz * substeps)
    out_q = np.zeros((N, 4))
    out_dth = np.zeros((N, 3))
    out_dv = np.zeros((N, 3))
    out_pos = np.zeros((N, 3))
    out_V = np.zeros(N)
    a0 = alpha_per_g
    alpha = a0
    c, s = np.cos(0.5 * heading0), np.sin(0.5 * heading0)
    p0 = np.cos(0.5 * a0)
    ps = np.sin(0.5 * a0)
    q = _qmul(np.array([c, 0.0, 0.0, s]), np.array([p0, 0.0, ps, 0.0]))
    lat, lon, alt, V = lat0, lon0, alt0, V0
    out_q[0] = q
    out_pos[0, 0], out_pos[0, 1], out_pos[0, 2] = lat, lon, alt
    out_V[0] = V
    t = 0.0
    si = 0
    for k in range(1, N):
        dth = np.zeros(3)
        dv = np.zeros(3)
        for _ in range(substeps):
            tm = t + 0.5 * h
            while si < n_seg - 1 and tm > seg[si, 2]:
                si += 1
            typ, t0, t1, p1 = int(seg[si, 0]), seg[si, 1], seg[si, 2], seg[si, 3]
            C = _dcm(q)
            roll = np.arctan2(C[2, 1], C[2, 2])
            pitch = np.arctan2(-C[2, 0], np.hypot(C[2, 1], C[2, 2]))
            Vdot = p1 * _smooth(tm, t0, t1, 1.0) if typ == ACCEL else 0.0
            w = np.zeros(3)
            ca, sa = np.cos(alpha), np.sin(alpha)
            if typ == ROLL:  # about the velocity vector (stability axis), as an aircraft rolls
                pr = np.radians(p1) * _smooth(tm, t0, t1, 0.3)
                w[0], w[2] = pr * ca, pr * sa
            elif typ == LOOP:
                w[1] = (p1 * G / V) * _smooth(tm, t0, t1, 1.0)
            else:
                phi_c = 0.0
                if typ == TURN:
                    u = _smooth(tm, t0, t1, 2.0)
                    phi_c = np.sign(p1) * np.arccos(1.0 / max(1.0 + (abs(p1) - 1.0) * u, 1.0))
                err = phi_c - roll
                err = np.arctan2(np.sin(err), np.cos(err))
                phid = min(max(2.0 * err, -1.5), 1.5)
                thd = min(max(1.0 * (alpha * np.cos(roll) - pitch), -0.3), 0.3)
                psid = G * np.tan(roll) / V if abs(roll) < 1.45 else 0.0
                sp, cp, sr, cr = np.sin(pitch), np.cos(pitch), np.sin(roll), np.cos(roll)
                w[0] = phid * ca - psid * sp
                w[1] = thd * cr + psid * sr * cp
                w[2] = phid * sa - thd * sr + psid * cr * cp
            a_tgt = a0 * (V * w[1] + G * np.cos(pitch) * np.cos(roll)) / G
            alpha_dot = (a_tgt - alpha) / 0.3
            V_b = np.array([V * ca, 0.0, V * sa])
            Vd_b = np.array([Vdot * ca - V * sa * alpha_dot, 0.0, Vdot * sa + V * ca * alpha_dot])
            v_n = C @ V_b
            r_n = earth_rn(lat)
            r_e = earth_re(lat)
            w_ie = np.array([7.292115e-5 * np.cos(lat), 0.0, -7.292115e-5 * np.sin(lat)])
            w_en = np.array([v_n[1] / (r_e + alt), -v_n[0] / (r_n + alt), -v_n[1] * np.tan(lat) / (r_e + alt)])
            w_in = w_ie + w_en
            g = grav(lat, alt)
            cor = np.cross(2.0 * w_ie + w_en, v_n)
            cor[2] -= g
            f_b = Vd_b + np.cross(w, V_b) + C.T @ cor
            w_ib = w + C.T @ w_in
            dth += w_ib * h
            dv += f_b * h
            q = _qmul(q, _qexp(w_ib * h))
            q = _qmul(_qexp(-w_in * h), q)
            q = q / np.sqrt(np.sum(q * q))
            lat += v_n[0] / (r_n + alt) * h
            lon += v_n[1] / ((r_e + alt) * np.cos(lat)) * h
            alt -= v_n[2] * h
            V += Vdot * h
            alpha += alpha_dot * h
            t += h
        out_q[k] = q if q[0] >= 0 else -q
        out_dth[k] = dth
        out_dv[k] = dv
        out_pos[k, 0], out_pos[k, 1], out_pos[k, 2] = lat, lon, alt
        out_V[k] = V
    return out_q, out_dth, out_dv, out_pos, out_V


@numba.njit(cache=True)
def earth_rn(lat):
    e2 = 6.69437999014e-3
    d = 1.0 - e2 * np.sin(lat) ** 2
    return 6378137.0 * (1.0 - e2) / d**1.5


@numba.njit(cache=True)
def earth_re(lat):
    e2 = 6.69437999014e-3
    return 6378137.0 / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)


@numba.njit(cache=True)
def grav(lat, alt):
    s2 = np.sin(lat) ** 2
    a, f, gm, om = 6378137.0, 1.0 / 298.257223563, 3.986004418e14, 7.292115e-5
    b = a * (1 - f)
    e2 = f * (2 - f)
    ge, gp = 9.7803253359, 9.8321849378
    k = (b * gp - a * ge) / (a * ge)
    g0 = ge * (1.0 + k * s2) / np.sqrt(1.0 - e2 * s2)
    m = om * om * a * a * b / gm
    return g0 * (1.0 - 2.0 / a * (1.0 + f + m - 2.0 * f * s2) * alt + 3.0 / a**2 * alt**2)


def encode(profile: list[tuple]) -> np.ndarray:
    rows, t = [], 0.0
    for item in profile:
        typ, dur = item[0], item[1]
        p1 = item[2] if len(item) > 2 else 0.0
        rows.append([typ, t, t + dur, p1, 0.0])
        t += dur
    return np.array(rows, float)


_GRID_CACHE: dict = {}


def synth(profile: list[tuple] | None = None, errors: SensorErrors | None = None, seed: int = 0,
          rate_hz: float = 200.0, substeps: int = 4, lat_deg: float = 47.0, lon_deg: float = 8.0,
          alt0: float = 5000.0, V0: float = 220.0, heading0_deg: float = 30.0, alpha_per_g: float = 0.03,
          mag_rate_hz: float = 50.0, air_rate_hz: float = 50.0, date: dt.date = dt.date(2025, 6, 1),
          start_heading_deg: float | None = None) -> SynthRun:
    """Generate truth and a sensor log (module docstring); random errors from ``default_rng(seed)``."""
    profile = fighter_profile() if profile is None else profile
    errors = SensorErrors() if errors is None else errors
    rng = np.random.default_rng(seed)
    lat0, lon0 = np.radians(lat_deg), np.radians(lon_deg)
    seg = encode(profile)
    q, dth, dv, pos, V = _simulate(seg, rate_hz, substeps, lat0, lon0, alt0, V0, np.radians(heading0_deg),
                                   alpha_per_g, np.zeros(1), np.zeros(1))
    n = q.shape[0]
    t = np.arange(n) / rate_hz
    key = (lat_deg, lon_deg, date)
    if key not in _GRID_CACHE:
        from ahrs.geomag import decimal_year

        _GRID_CACHE[key] = field_grid(lat0, lon0, decimal_year(date))
    grid = _GRID_CACHE[key]
    step = max(int(rate_hz / 2), 1)
    m_n = np.array([field_at(grid, pos[i, 0], pos[i, 1], pos[i, 2]) for i in range(0, n, step)])
    m_n = np.stack([np.interp(np.arange(n), np.arange(0, n, step), m_n[:, j]) for j in range(3)], -1)
    from ahrs.rotations import dcm_from_quat

    C = dcm_from_quat(q)
    m_b = np.einsum("nji,nj->ni", C, m_n)
    dt_s = 1.0 / rate_hz
    e = errors
    dth_m = dth * (1.0 + e.gyro_sf_ppm * 1e-6)
    bias_g = rng.normal(0.0, 1.0, 3) * e.gyro_bias_deg_hr * np.pi / 180 / 3600
    arw = e.gyro_arw_deg_rthr * np.pi / 180 / 60
    dth_m = dth_m + bias_g * dt_s + rng.normal(0.0, 1.0, (n, 3)) * arw * np.sqrt(dt_s)
    bias_a = rng.normal(0.0, 1.0, 3) * e.accel_bias_mg * 1e-3 * G
    dv_m = dv + bias_a * dt_s + rng.normal(0.0, 1.0, (n, 3)) * e.accel_vrw_mps_rthr / 60 * np.sqrt(dt_s)
    dth_m[0] = 0.0
    dv_m[0] = dv_m[1]
    dth_m[0] = dth_m[1]
    K = np.asarray(e.mag_soft, float)
    mag = m_b @ K.T + np.asarray(e.mag_hard_nT) * 1e-9 + rng.normal(0.0, 1.0, (n, 3)) * e.mag_noise_nT * 1e-9
    mask = (np.arange(n) % max(int(round(rate_hz / mag_rate_hz)), 1)) != 0
    mag[mask] = np.nan
    am = (np.arange(n) % max(int(round(rate_hz / air_rate_hz)), 1)) != 0
    tas = V + rng.normal(0.0, 1.0, n) * e.tas_noise_mps
    alt = pos[:, 2] + rng.normal(0.0, 1.0, n) * e.alt_noise_m
    tas[am] = np.nan
    alt[am] = np.nan
    log = SensorLog(t_s=t, dtheta_b=dth_m, dv_b=dv_m, mag_b=mag, tas=tas, alt=alt, temp_c=np.full(n, np.nan))
    meta = SensorMeta(lat_deg=lat_deg, lon_deg=lon_deg, date=date, imu_rate_hz=rate_hz,
                      start_heading_deg=start_heading_deg, alt_m=alt0)
    return SynthRun(log, meta, q, pos[:, 0], pos[:, 1], pos[:, 2], m_b, grid)


def attitude_errors_deg(q_est: np.ndarray, q_true: np.ndarray) -> dict:
    """Roll/pitch/heading errors (deg, wrapped) and the NED error vector eps_n (rad) with C_est = exp(eps x) C_true."""
    from ahrs.rotations import euler_from_quat, quat_conj, quat_mul, rotvec_from_quat

    ee, et = euler_from_quat(q_est), euler_from_quat(q_true)

    def wrap(a):
        return np.degrees(np.arctan2(np.sin(a), np.cos(a)))

    eps = rotvec_from_quat(quat_mul(q_est, quat_conj(q_true)))
    return {"roll": wrap(ee.roll - et.roll), "pitch": wrap(ee.pitch - et.pitch),
            "heading": wrap(ee.heading - et.heading), "eps_n": eps, "pitch_true": np.degrees(et.pitch)}


__all__ = ["TABLE12", "SensorErrors", "SynthRun", "attitude_errors_deg", "earth", "fighter_profile", "synth"]


def assert_loop_outputs_equal(a, b, atol_of) -> None:
    """Two loops' outputs (``LoopOutputs``) field by field: booleans equal, NaN in the same places, values to
    ``rtol`` 1e-9 and ``atol_of(name, values)``."""
    for name in a._fields:
        x, y = getattr(a, name), getattr(b, name)
        if x.dtype == bool:
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y), err_msg=name)
            np.testing.assert_allclose(np.nan_to_num(x), np.nan_to_num(y), rtol=1e-9, atol=atol_of(name, x),
                                       err_msg=name)
