"""Replay: run the AHRS over a whole sensor log (``run_ahrs``), numpy reference loop and numba kernel.

Per IMU sample ``k`` (increments over ``(t[k-1], t[k]]``):

1. air data: TAS and pressure altitude, sample-and-hold, each tracked with its rate by a second-order
   tracker (:func:`ahrs.strapdown.track_second_order`);
2. gyro: bias and temperature compensated increment, saturation check, two-sample coning (``raw``
   increments only: the metadata's ``increments`` decides, :func:`increments_raw`);
3. accelerometers: lever-arm compensation to the CG (in :func:`prepare_inputs`, compiled); rotation and
   sculling compensation (``raw`` only, :mod:`ahrs.strapdown`);
4. the air-data mean acceleration ``a_bar_b`` (eq. 3) with the flow angles of the airframe's lift and
   side-force equations, and the maneuver one-sigma
   ``sigma_man = base + rel V |omega_nb| + vdot_rel |Vdot| + udot_rel V |u_dot|`` (:class:`ahrs.ekf.EkfSettings`);
   a log without a single airspeed sample runs without the air-data mean
   (:func:`ahrs.variants.without_airdata`: the maneuver states carry the whole acceleration);
5. accumulate ``Dv_n = sum C_nb dv``, ``Da_n = sum C_nb a_bar dt``, ``int C_nb dt``, ``sum |phi|``;
6. attitude update with Earth and transport rate; dead-reckoned latitude/longitude from the air data.

Every ``imu_rate / filter_rate`` samples (one filter interval): covariance prediction (eq. 6), the
accelerometer update (eq. 7) with ``f = C_bn Dv_n / T`` against ``a_bar = C_bn Da_n / T``, and the
magnetometer update (eq. 8 or the heading form) with the last sample of the interval, rotated to n with
the attitude of its measurement instant (arrival minus ``mag_latency_s``, from a ring buffer of attitudes);
the residual timing uncertainty (half an IMU period) enters its variance as ``(|omega| T_imu / 2)^2``;
the heading form corrects no tilt (a consider update, :func:`ahrs.ekf.update_mag_heading`).  The
scale-factor process noise grows coherently over a maneuver (a leaky accumulation of the rotation carried
across intervals, :func:`ahrs.ekf.next_rot_run`), and after the updates the attitude variances are held at
their consider floors (:func:`ahrs.ekf.attitude_floor`).
The WMM field comes from a grid around the start point, interpolated along the
dead-reckoned track, so that both loops need no callbacks.

Before all of it the increments are rotated into body axes with the IMU's harmonization boresight and freed
of the lag of the sensors' bandwidth (:func:`prepare_inputs`); the harmonization residual joins the output
covariance (:func:`to_estimate`).

Bad rows (documented handling, never NaN output): a row whose increments are not finite keeps the
previous rate for the attitude and counts as a clipped-gyro interval (covariance inflated), its
accelerometer interval gets no update; a row with ``|f| > accel_range`` (a unit error or a spike) gets
no accelerometer update; missing magnetometer / air-data values are simply absent samples.
Non-increasing time raises ``ValueError``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ahrs import earth, ekf, geomag
from ahrs.alignment import Alignment, align
from ahrs.compass_cal import MagCal
from ahrs.ekf import EkfSettings, EkfState, Interval, Model
from ahrs.estimate import Estimate
from ahrs.rotations import dcm_from_quat
from ahrs.sensor_log import SensorLog, SensorMeta, to_body_axes
from ahrs.strapdown import (
    body_x_heading_dir,
    flow_angles,
    flow_direction,
    lever_arm_dv_series,
    mean_accel_b,
    track_second_order,
    undo_first_order_lag,
)
from ahrs.variants import DEFAULT_VARIANT, INS_VARIANT, model_for, without_airdata


class FieldGrid(NamedTuple):
    """WMM field ``m_n`` (T) on a lat/lon/alt grid: ``B[i_lat, i_lon, i_alt, :]``; lat/lon in rad, alt in m."""

    lat0: float
    dlat: float
    lon0: float
    dlon: float
    alts: np.ndarray
    B: np.ndarray


def field_grid(lat: float, lon: float, year: float, half_span_deg: float = 3.0, step_deg: float = 0.5,
               alts_m: tuple[float, ...] = (0.0, 16000.0)) -> FieldGrid:
    """Evaluate the WMM on a grid centred on (lat, lon) (rad); bilinear error is a few nT."""
    n = int(round(2 * half_span_deg / step_deg)) + 1
    lats = lat + np.radians(np.linspace(-half_span_deg, half_span_deg, n))
    span_lon = half_span_deg / max(np.cos(lat), 0.2)
    lons = lon + np.radians(np.linspace(-span_lon, span_lon, n))
    B = np.empty((n, n, len(alts_m), 3))
    for i, la in enumerate(lats):
        for j, lo in enumerate(lons):
            for m, al in enumerate(alts_m):
                B[i, j, m] = geomag.field_n(la, lo, al, year)
    return FieldGrid(float(lats[0]), float(lats[1] - lats[0]), float(lons[0]), float(lons[1] - lons[0]),
                     np.asarray(alts_m, float), B)


def field_at(grid: FieldGrid, lat: float, lon: float, alt: float) -> np.ndarray:
    """Trilinear interpolation of the field grid, clamped at its edges."""
    B = grid.B
    x = min(max((lat - grid.lat0) / grid.dlat, 0.0), B.shape[0] - 1.000001)
    y = min(max((lon - grid.lon0) / grid.dlon, 0.0), B.shape[1] - 1.000001)
    i, j = int(x), int(y)
    fx, fy = x - i, y - j
    a0, a1 = grid.alts[0], grid.alts[-1]
    fz = min(max((alt - a0) / (a1 - a0), 0.0), 1.0)
    out = np.zeros(3)
    for di, wx in ((0, 1 - fx), (1, fx)):
        for dj, wy in ((0, 1 - fy), (1, fy)):
            out += wx * wy * ((1 - fz) * B[i + di, j + dj, 0] + fz * B[i + di, j + dj, -1])
    return out


def gravity(lat: float, alt: float) -> float:
    """Normal gravity (m/s^2), :func:`ahrs.earth.gravity_magnitude` for one point."""
    return float(earth.gravity_magnitude(lat, alt))


class LoopInputs(NamedTuple):
    """Pre-processed arrays fed to both loops (SI, body FRD)."""

    dt: np.ndarray  # (N,) s; dt[0] is nominal
    dtheta: np.ndarray  # (N, 3) rad, temperature compensated; non-finite rows flagged in bad_gyro
    dv: np.ndarray  # (N, 3) m/s
    bad_gyro: np.ndarray  # (N,) bool
    bad_accel: np.ndarray  # (N,) bool
    mag: np.ndarray  # (N, 3) T, calibrated; NaN where no sample
    tas: np.ndarray  # (N,) m/s, NaN where no sample
    alt: np.ndarray  # (N,) m, NaN where no sample


class LoopOutputs(NamedTuple):
    q_nb: np.ndarray
    P_att: np.ndarray
    bias: np.ndarray
    sigma_bias: np.ndarray
    accel: np.ndarray
    innov_accel: np.ndarray
    innov_mag: np.ndarray
    innov_heading: np.ndarray
    rejected_accel: np.ndarray
    rejected_mag: np.ndarray
    saturated: np.ndarray
    sf: np.ndarray  # (N, 3) gyro scale-factor estimate, dimensionless
    sigma_sf: np.ndarray  # (N, 3) its one-sigma
    nis_air: np.ndarray  # (N, 3) NIS of the air-data INS's TAS / sideslip / angle-of-attack updates, NaN: none
    rejected_air: np.ndarray  # (N, 3) True where the gate rejected that update
    accel_bias: np.ndarray  # (N, 3) accelerometer-bias estimate, m/s^2 (zero without the states)
    sigma_accel_bias: np.ndarray  # (N, 3) its one-sigma


def increments_raw(settings: EkfSettings, meta: SensorMeta) -> bool:
    """True when the strapdown must compensate coning and sculling: the settings' explicit choice, else the
    log's metadata (``increments: raw``)."""
    if settings.coning_compensation is not None:
        return bool(settings.coning_compensation)
    return getattr(meta, "increments", "raw") == "raw"


# index of each entry of the flat parameter vector (shared by the numpy loop and the numba kernel)
P_DEC, P_QARW, P_QBRW, P_SF, P_ALPHA, P_SBASE, P_SREL, P_RACC, P_RMAG, P_RHFL, P_GATEA, P_GATEM, P_MTOL, \
    P_SATR, P_SATS, P_FMAX, P_USEA, P_USEM, P_USEMAN, P_USEAIR, P_MAGVEC, P_BW, P_CON, P_ROT, P_SCUL, P_A0, \
    P_KA, P_KB, P_TAUF, P_SVDOT, P_SUDOT, P_MAGLAG, P_MAGTS, P_TFLOOR, P_HFLOOR, P_SFTAU, P_USESF, P_QSF, \
    P_HCONS, P_MLOCK, P_USEAIRS, P_RTAS, P_TASLAG, P_JBASE, P_JREL, P_JTAU, P_GATET, P_SFNL, P_RANGE, \
    P_RMAGT, P_QBA, P_KAS, P_KBS, P_A0S, P_NX, P_SADAPT = range(56)
HIST = 4096  # longest magnetometer latency (IMU samples) the loops take: the spec's 1 s at its 4 kHz IMU rate


def mag_latency_samples(latency_s: float, imu_rate_hz: float) -> float:
    """The fluxgate's latency in whole IMU samples; ValueError beyond :data:`HIST` - 1 (never clamped: the
    compass would meet the wrong attitude)."""
    lag = float(round(max(latency_s * imu_rate_hz + 0.5, 0.0)))  # (as the loops have always rounded it)
    if not lag <= HIST - 1.0:
        raise ValueError(f"mag_latency_s: {latency_s} s is {lag:.0f} IMU samples at {imu_rate_hz} Hz; "
                         f"allowed: up to {HIST - 1} samples")
    return lag


def active_states(model: Model) -> int:
    """How many of the error states (:data:`ahrs.ekf.N_STATES`, in their order) the model uses: 14 without the
    accelerometer-bias and card-frame states, 17 with the bias only, 22 with the card frame."""
    return ekf.N_STATES if model.use_mis else (ekf.I_ABIAS.stop if model.use_accel_bias else ekf.I_ABIAS.start)


def loop_params(settings: EkfSettings, model: Model, imu_rate_hz: float, raw: bool = True) -> np.ndarray:
    """The flat float64 parameter vector shared by the numpy loop and the numba kernel (indices ``P_*``)."""
    dec = max(int(round(imu_rate_hz / settings.filter_rate_hz)), 1)  # at most one update per IMU sample
    lag = mag_latency_samples(settings.mag_latency_s, imu_rate_hz)
    return np.array([
        dec, model.q_arw, model.q_bias_rw, model.sf, model.alpha, model.sigma_man_base, model.sigma_man_rel,
        model.r_accel, model.r_mag, model.r_heading_floor, model.gate_accel, model.gate_mag, model.mag_norm_tol,
        model.sat_rate, model.sat_sigma, model.f_max, float(model.use_accel), float(model.use_mag),
        float(model.use_maneuver), float(model.use_airdata_mean), float(model.mag_vector),
        settings.airdata_bandwidth_rad_s, 1.0 / 12.0 if raw else 0.0, 0.5 if raw else 0.0,
        1.0 / 12.0 if raw else 0.0, model.alpha0, model.k_alpha, model.k_beta, model.tau_aero,
        model.sigma_man_vdot, model.sigma_man_udot, lag, 0.5 / imu_rate_hz, model.tilt_floor,
        model.heading_floor, model.sf_tau, float(model.use_sf), model.q_sf_rw,
        float(ekf.HEADING_CONSIDER.index(model.heading_consider)), float(model.mag_lockout_n),
        float(model.use_air_states), model.r_tas, model.tas_lag, model.jerk_base, model.jerk_rel, model.jerk_tau,
        model.gate_tas, model.sf_nl, model.rate_range, model.r_mag_tilt, model.q_ba, model.k_alpha_s, model.k_beta_s,
        model.alpha0_s, float(active_states(model)), model.sigma_man_adapt,
    ])


def maneuver_sigma_b(w_nb: np.ndarray, V: float, Vdot: float, u_dot: np.ndarray, model: Model,
                     flow_s: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """One-sigma of the maneuvering-acceleration error per body axis (m/s^2, (3,)):
    ``base + vdot_rel |Vdot| + udot_rel V |u_dot| + rel V |omega_nb across the axis|``.

    The air-data mean takes the flow along ``u`` (body x without airframe data); a flow-angle error
    ``(0, db, da)`` turns with the rotation into ``V omega_nb x (0, db, da) = V (w_y da - w_z db, -w_x da,
    w_x db)``: each axis sees only the rate across it, ``|omega| sqrt(1 - (omega_i / |omega|)^2)``, with
    ``rel`` the one-sigma of the flow angles (and ``w_y``, ``w_z`` standing in for their rates on z and y).
    A roll blinds the lateral and normal accelerometers, a loop the axial and normal ones, and the lateral
    one keeps the roll through a loop.  Measured (seeds 1000-1019, p95 of RMS roll / pitch / heading, deg,
    against the isotropic ``rel V |omega_nb|``): flight 2 0.127 / 0.088 / 0.100 from 0.182 / 0.106 / 0.140,
    flight 3 0.119 / 0.098 / 0.122 from 0.117 / 0.096 / 0.121."""
    c = model.sigma_man_base + model.sigma_man_vdot * abs(Vdot) \
        + model.sigma_man_udot * V * float(np.linalg.norm(u_dot))
    w2 = w_nb * w_nb
    a, b = abs(flow_s[0]), abs(flow_s[1])
    w = np.abs(w_nb)
    flow = np.array([V * (w[1] * a + w[2] * b), V * w[0] * a + abs(Vdot) * b, V * w[0] * b + abs(Vdot) * a])
    rel = model.sigma_man_rel * V * np.sqrt(np.array([w2[1] + w2[2], w2[0] + w2[2], w2[0] + w2[1]]))
    return c + np.sqrt(rel * rel + flow * flow)


def numpy_loop(inp: LoopInputs, st0: EkfState, lat0: float, lon0: float, aid0: np.ndarray, grid: FieldGrid,
               model: Model, params: np.ndarray) -> LoopOutputs:
    """The reference filter loop built from the pure step functions of :mod:`ahrs.ekf` (module docstring).

    ``aid0 = (V, Vdot, h, hdot)`` initial air-data tracker state.
    """
    n = inp.dt.shape[0]
    dec = int(params[P_DEC])
    bw = params[P_BW]
    con, rot, scul = params[P_CON], params[P_ROT], params[P_SCUL]
    mag_lag = int(params[P_MAGLAG])
    out = _alloc_outputs(n)
    st = st0
    lat, lon = lat0, lon0
    V, Vdot, h, hdot = aid0[:4]
    air = model.use_air_states  # V, Vdot are then the nominal airspeed states (ekf module docstring)
    if air:
        V, Vdot = st.air
    tas_pend = None  # (residual, sample time) of the interval's last TAS sample (airspeed states)
    t_tas = t_alt = 0.0
    prev_dth = np.zeros(3)
    prev_dv = np.zeros(3)
    prev_w = np.zeros(3)
    f_lp = inp.dv[min(1, n - 1)] / inp.dt[min(1, n - 1)]
    u_prev = None
    hist = np.tile(st.q_nb, (HIST, 1))
    hdir = body_x_heading_dir(dcm_from_quat(st.q_nb), np.array([1.0, 0.0]))
    acc = _new_acc()
    pend_mag = None
    pend_w = 0.0
    rot_run = np.zeros(3)
    n_rej_head = 0  # consecutive gate rejections of plausible heading samples (ekf.release_heading_lockout)
    _store(out, 0, st, None, None, None, False, False, False)
    t_now = 0.0
    for k in range(1, n):
        dt = inp.dt[k]
        t_now += dt
        # 1. air data
        if air:
            V += Vdot * dt
            if np.isfinite(inp.tas[k]):
                tas_pend = (inp.tas[k] - (V - Vdot * model.tas_lag), t_now)
        elif np.isfinite(inp.tas[k]):
            V, Vdot = track_second_order(V, Vdot, inp.tas[k], t_now - t_tas, bw)
            t_tas = t_now
        if np.isfinite(inp.alt[k]):
            h, hdot = track_second_order(h, hdot, inp.alt[k], t_now - t_alt, bw)
            t_alt = t_now
        # 2. gyro
        raw = inp.dtheta[k] if not inp.bad_gyro[k] else (prev_w * (1.0 + st.sf_b) + st.bias_b) * dt
        sat = bool(inp.bad_gyro[k] or np.any(np.abs(raw) > model.sat_rate * dt))
        # 5/6 first: velocity and n-frame rate from the attitude at the start of the sample
        C0 = dcm_from_quat(st.q_nb)
        V = max(V, 0.0)
        vh = np.sqrt(max(V * V - hdot * hdot, 0.0))
        v_n = np.array([vh * hdir[0], vh * hdir[1], -hdot])
        r_n, r_e = earth.radii(lat)
        w_ie = earth.OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])
        w_en = np.array([v_n[1] / (r_e + h), -v_n[0] / (r_n + h), -v_n[1] * np.tan(lat) / (r_e + h)])
        w_in = w_ie + w_en
        st, phi = ekf.propagate_attitude(st, raw, prev_dth, w_in, dt, con)
        dth = (raw - st.bias_b * dt) / (1.0 + st.sf_b)
        w = dth / dt
        if k == 1:
            prev_w = w
        # 3. accelerometers (at the CG: lever arm removed in prepare_inputs)
        dv = inp.dv[k]
        # 4. mean acceleration and maneuver sigma
        if model.use_airdata_mean:
            f_lp = f_lp + (dv / dt - f_lp) * (1.0 - np.exp(-dt / model.tau_aero))
            al, be = flow_angles(f_lp, V, h, model.k_alpha, model.k_beta, model.alpha0)
            u = flow_direction(al, be)
            u_dot = np.zeros(3) if u_prev is None else (u - u_prev) / dt
            u_prev = u
            a_bar = mean_accel_b(C0, w, w_ie, V, Vdot, u, u_dot, v_n)
            w_nb = w - C0.T @ w_in
            sig = maneuver_sigma_b(w_nb, V, Vdot, u_dot, model,
                                   flow_angles(f_lp, V, h, model.k_alpha_s, model.k_beta_s, model.alpha0_s))
            if air:  # d a_bar / dV = omega x u + u_dot, d a_bar / dVd = u (ekf.accel_jacobian), and the jerk
                acc["dadv_n"] += C0 @ (np.cross(w, u) + u_dot) * dt
                acc["dadvd_n"] += C0 @ u * dt
                acc["sj"] = max(acc["sj"], model.jerk_base + model.jerk_rel * gravity(lat, h) * np.linalg.norm(w_nb))
        else:
            a_bar = np.zeros(3)
            fn, g0 = np.linalg.norm(dv) / dt, gravity(lat, h)
            # |a| given |f|: at least | |f| - g |; without maneuver states (the six-state variant) the level-flight
            # value sqrt(|f|^2 - g^2) (thrust along body z, a horizontal: g tan(tilt)), see ahrs.variants
            a_mag = np.sqrt(max(fn * fn - g0 * g0, 0.0)) if not model.use_maneuver else abs(fn - g0)
            sig = np.full(3, model.sigma_man_base + model.sigma_man_rel * a_mag)
        dv_c = dv + rot * np.cross(dth, dv) + scul * (np.cross(prev_dth, dv) + np.cross(prev_dv, dth))
        acc["dv_n"] += C0 @ dv_c
        acc["da_n"] += C0 @ (a_bar + 0.5 * np.cross(phi, a_bar)) * dt
        acc["C_int"] += C0 * dt
        acc["C_phi"] += C0 * phi[None, :]

        acc["rot"] += ekf.sf_weighted_angle(phi, w, model)
        acc["T"] += dt
        acc["sig"] = np.maximum(acc["sig"], sig)
        acc["sat"] += dt if sat else 0.0
        acc["bad_f"] = acc["bad_f"] or bool(inp.bad_accel[k])
        C1 = dcm_from_quat(st.q_nb)
        hist[k % HIST] = st.q_nb
        hdir = body_x_heading_dir(C1, hdir)
        lat += v_n[0] / (r_n + h) * dt
        lon += v_n[1] / ((r_e + h) * np.cos(lat)) * dt
        prev_dth, prev_w, prev_dv = dth, w, dv
        if np.all(np.isfinite(inp.mag[k])):
            # the sample was measured mag_latency earlier: rotate it with the attitude of that time
            pend_mag = dcm_from_quat(hist[(k - mag_lag) % HIST]) @ inp.mag[k]
            pend_w = float(np.linalg.norm(w))
        acc["n"] += 1
        r_f = r_m = r_h = None
        rej_f = rej_m = False
        if acc["n"] >= dec or k == n - 1:
            # interval end: predict, accelerometer update, magnetometer update
            m_n = field_at(grid, lat, lon, h)
            g_n = np.array([0.0, 0.0, gravity(lat, h)])
            iv = Interval(acc["T"], acc["C_int"], acc["rot"], w_in, acc["sig"], acc["sat"], rot_run,
                          acc["C_phi"], acc["sj"])
            st = ekf.predict_covariance(st, iv, model)
            rot_run = ekf.next_rot_run(rot_run, acc["rot"], acc["T"], model)
            if air:
                st = st._replace(air=np.array([V, Vdot]))
                if tas_pend is not None:
                    st = ekf.update_tas(st, tas_pend[0], t_now - tas_pend[1], model).state
                    tas_pend = None
            if model.use_accel and acc["sat"] == 0.0 and not acc["bad_f"]:
                C_bn = dcm_from_quat(st.q_nb).T
                dair = C_bn @ np.stack([acc["dadv_n"], acc["dadvd_n"]], axis=1) / acc["T"] if air else None
                res = ekf.update_accel(st, C_bn @ acc["dv_n"] / acc["T"], C_bn @ acc["da_n"] / acc["T"], g_n, model,
                                       dair)
                st, r_f, rej_f = res.state, res.innovation, res.rejected
            if model.use_mag and pend_mag is not None:
                m_b = dcm_from_quat(st.q_nb).T @ pend_mag
                if ekf.mag_plausible(m_b, m_n, model):
                    r_m = m_b - dcm_from_quat(st.q_nb).T @ m_n
                    timing = (pend_w * params[P_MAGTS]) ** 2
                    if model.mag_vector:
                        res = ekf.update_mag(st, m_b, m_n, model, timing)
                    else:
                        res = ekf.update_mag_heading(st, m_b, m_n, model, timing)
                        r_h = float(res.innovation[0])
                        res, n_rej_head = ekf.track_heading_lockout(res, r_h, n_rej_head, model)
                    st, rej_m = res.state, res.rejected
                else:
                    rej_m = True
            st = st._replace(P=ekf.attitude_floor(st.P, model))
            if air:
                V, Vdot = st.air
            pend_mag = None
            acc = _new_acc()
        _store(out, k, st, r_f, r_m, r_h, rej_f, rej_m, sat)
    return out


def _new_acc() -> dict:
    return {"dv_n": np.zeros(3), "da_n": np.zeros(3), "C_int": np.zeros((3, 3)), "C_phi": np.zeros((3, 3)),
            "rot": np.zeros(3), "T": 0.0, "dadv_n": np.zeros(3), "dadvd_n": np.zeros(3), "sj": 0.0,
            "sig": np.zeros(3), "sat": 0.0, "bad_f": False, "n": 0}


def _alloc_outputs(n: int) -> LoopOutputs:
    nan3 = np.full((n, 3), np.nan)
    return LoopOutputs(np.zeros((n, 4)), np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)),
                       nan3.copy(), nan3.copy(), np.full(n, np.nan), np.zeros(n, bool), np.zeros(n, bool),
                       np.zeros(n, bool), np.zeros((n, 3)), np.zeros((n, 3)), nan3.copy(), np.zeros((n, 3), bool),
                       np.zeros((n, 3)), np.zeros((n, 3)))


def _store(out: LoopOutputs, k: int, st: EkfState, r_f, r_m, r_h, rej_f, rej_m, sat) -> None:
    out.q_nb[k] = st.q_nb
    # the airframe's attitude error (ekf.output_covariance); the eps block itself without card-frame states
    out.P_att[k] = ekf.output_covariance(st.P, st.q_nb) if np.any(np.diag(st.P)[ekf.I_MIS] > 0.0) else st.P[:3, :3]
    out.bias[k] = st.bias_b
    out.sigma_bias[k] = np.sqrt(np.diag(st.P)[3:6])
    out.sf[k] = st.sf_b
    out.sigma_sf[k] = np.sqrt(np.diag(st.P)[9:12])
    out.accel_bias[k] = st.accel_bias_b
    out.sigma_accel_bias[k] = np.sqrt(np.diag(st.P)[ekf.I_ABIAS])
    out.accel[k] = st.accel_b
    if r_f is not None:
        out.innov_accel[k] = r_f
    if r_m is not None:
        out.innov_mag[k] = r_m
    if r_h is not None:
        out.innov_heading[k] = r_h
    out.rejected_accel[k] = rej_f
    out.rejected_mag[k] = rej_m
    out.saturated[k] = sat


def check_time(t_s: np.ndarray) -> None:
    """ValueError unless time is finite and strictly increasing."""
    t_s = np.asarray(t_s, float)
    if t_s.size < 2:
        raise ValueError("t_s: a log needs at least 2 samples")
    if not np.all(np.isfinite(t_s)):
        raise ValueError(f"t_s: not finite at row {int(np.flatnonzero(~np.isfinite(t_s))[0])}")
    bad = np.flatnonzero(np.diff(t_s) <= 0.0)
    if bad.size:
        raise ValueError(f"t_s: not strictly increasing at row {int(bad[0]) + 1} "
                         f"({t_s[bad[0]]!r} -> {t_s[bad[0] + 1]!r})")


def prepare_inputs(log: SensorLog, meta: SensorMeta, settings: EkfSettings, model: Model,
                   mag_cal: MagCal | None, backend: str = "numba") -> LoopInputs:
    """Validate time, rotate the IMU increments into body axes with the metadata's harmonization boresight
    (:func:`ahrs.sensor_log.to_body_axes`), take the sensors' bandwidth lag out of them
    (:func:`without_sensor_lag`), apply temperature compensation and the deviation card, flag bad rows.

    ``backend="numba"``: one compiled pass (:func:`ahrs.prep_kernel.prep_pass`); ``"numpy"``: the readable
    vectorized form below, its specification (``tests/test_speed_prep.py`` holds them equal).
    """
    check_time(log.t_s)
    log = without_sensor_lag(to_body_axes(log, meta), meta, settings, model)
    n = len(log)
    if backend == "numba":
        from ahrs.prep_kernel import prep_pass

        cal = mag_cal
        dt, dth, dv, bad_gyro, bad_accel, mag = prep_pass(
            np.ascontiguousarray(log.t_s, float), np.ascontiguousarray(log.dtheta_b, float),
            np.ascontiguousarray(log.dv_b, float), np.ascontiguousarray(log.temp_c, float),
            np.asarray(settings.gyro_bias_tc_deg_hr_per_c, float) * ekf.DEG_HR,
            np.asarray(settings.accel_bias_tc_mg_per_c, float) * 1e-3 * earth.G0, float(settings.temp_ref_c),
            np.asarray(settings.lever_arm_m, float), float(model.f_max), 1.0 / meta.imu_rate_hz,
            np.ascontiguousarray(cal.A if cal is not None else np.eye(3), float),
            np.ascontiguousarray(cal.c if cal is not None else np.zeros(3), float),
            np.ascontiguousarray(log.mag_b, float), cal is not None)
        return LoopInputs(dt, dth, dv, bad_gyro, bad_accel, mag, np.asarray(log.tas, float),
                          np.asarray(log.alt, float))
    if backend != "numpy":
        raise ValueError(f"backend: {backend!r}; allowed: numba, numpy")
    dt = np.empty(n)
    dt[0] = 1.0 / meta.imu_rate_hz
    dt[1:] = np.diff(log.t_s)
    dth = np.array(log.dtheta_b, float, copy=True)
    dv = np.array(log.dv_b, float, copy=True)
    temp = np.asarray(log.temp_c, float)
    if np.any(np.isfinite(temp)):
        idx = np.where(np.isfinite(temp), np.arange(n), 0)
        np.maximum.accumulate(idx, out=idx)
        first = np.flatnonzero(np.isfinite(temp))[0]
        th = np.where(np.arange(n) < first, temp[first], temp[idx]) - settings.temp_ref_c
        dth -= np.outer(th * dt, np.asarray(settings.gyro_bias_tc_deg_hr_per_c) * ekf.DEG_HR)
        dv -= np.outer(th * dt, np.asarray(settings.accel_bias_tc_mg_per_c) * 1e-3 * earth.G0)
    bad_gyro = ~np.all(np.isfinite(dth), axis=1)
    fmag = np.linalg.norm(dv, axis=1) / dt
    bad_accel = ~np.all(np.isfinite(dv), axis=1) | ~(fmag <= model.f_max)
    dth[bad_gyro] = 0.0
    dv[bad_accel] = 0.0
    dv = lever_arm_dv_series(dth, dv, dt, np.asarray(settings.lever_arm_m, float), bad_gyro)
    dv[bad_accel] = 0.0
    mag = np.asarray(log.mag_b, float)
    mag = mag_cal.apply(mag) if mag_cal is not None else mag.copy()
    return LoopInputs(dt, dth, dv, bad_gyro, bad_accel, mag, np.asarray(log.tas, float), np.asarray(log.alt, float))


def initial_alignment(inp: LoopInputs, meta: SensorMeta, settings: EkfSettings, model: Model,
                      m_n: np.ndarray, g: float) -> tuple[Alignment, np.ndarray]:
    """Align on the first ``align_duration_s``; returns the alignment and the air-data start
    ``(V, Vdot, h, hdot, var_V, var_Vdot)`` (the trackers' start, and the airspeed states' prior)."""
    n_al = int(np.clip(round(settings.align_duration_s * meta.imu_rate_hz), 2, inp.dt.shape[0]))
    t = np.cumsum(inp.dt[:n_al])
    tas = inp.tas[:n_al]
    ok = np.isfinite(tas)
    se_vdot = 0.0
    var_v, var_vd = settings.tas_noise_mps**2, 1.0  # without a fit: one TAS sample, an unknown rate
    if ok.sum() >= 3:
        Vdot, V0 = np.polyfit(t[ok], tas[ok], 1)
        res = tas[ok] - (V0 + Vdot * t[ok])
        span = t[ok][-1] - t[ok][0]
        sd = max(float(np.std(res)), 0.01)
        se_vdot = np.sqrt(12.0 / ok.sum()) * sd / max(span, 1e-3)
        # the fit's variance at the window start (the end of a line fit: 4 sigma^2 / n) and of its slope
        var_v, var_vd = 4.0 * sd**2 / ok.sum(), se_vdot**2
    elif ok.sum() == 1:
        V0, Vdot = float(tas[ok][0]), 0.0
    else:
        V0, Vdot = 0.0, 0.0
    V = V0 + Vdot * t
    alt = inp.alt[:n_al]
    oka = np.isfinite(alt)
    if oka.sum() >= 2:
        hdot, h0 = np.polyfit(t[oka], alt[oka], 1)
    else:
        h0, hdot = (float(alt[oka][0]) if oka.any() else meta.alt_m), 0.0
    w = inp.dtheta[:n_al] / inp.dt[:n_al, None]
    f_mean = np.sum(inp.dv[1:n_al], axis=0) / max(float(np.sum(inp.dt[1:n_al])), 1e-9)
    al_, be_ = flow_angles(f_mean, float(V0), float(h0), model.k_alpha, model.k_beta, model.alpha0)
    u = flow_direction(al_, be_)
    a_model = Vdot * u[None, :] + np.cross(w, V[:, None] * u[None, :])
    cent = np.mean(np.linalg.norm(w, axis=1) * V)
    # what the window's mean air-data acceleration may be wrong by (ahrs.alignment.align adds the accelerometer
    # bias, the noise and, where asked, the window's scatter): about every axis a floor and a share of the
    # turn's centripetal term, along the flow the TAS rate's fit error.  The floor is the steady-flight one
    # (the ground alike) with the air-data mean; without it (no TAS, or the ablation) nothing says the flight
    # is steady, the maneuver model's base stands in, and the speed change it does not subtract is error too
    use_mean = model.use_airdata_mean
    a_bar = a_model if use_mean else np.zeros((n_al, 3))
    floor = settings.align_accel_sigma_mps2 if use_mean else model.sigma_man_base
    var_along = se_vdot**2 + (0.0 if use_mean else Vdot**2)
    abar_cov = (floor + model.sigma_man_rel * cent) ** 2 * np.eye(3) + var_along * np.outer(u, u)
    lat = np.radians(meta.lat_deg)
    w_ie = earth.OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    al = None
    for _ in range(2):  # second pass: Coriolis term C_bn (omega_ie x v_n) with the first pass's attitude
        cor = np.zeros(3)
        if al is not None and model.use_airdata_mean:
            C = dcm_from_quat(al.q_nb)
            v_n = C @ (u * V0)
            cor = C.T @ np.cross(w_ie, v_n)
        al = align(inp.dtheta[:n_al], inp.dv[:n_al], inp.dt[:n_al], inp.mag[:n_al], a_bar + cor, m_n, g,
                   settings, abar_cov, meta.start_heading_deg)
    return al, np.array([V0 + Vdot * t[0], Vdot, h0 + hdot * t[0], hdot, var_v, var_vd])


@dataclasses.dataclass
class RunContext:
    """Everything ``run_ahrs`` derived before the loop (exposed for tests and the bench)."""

    inputs: LoopInputs
    state0: EkfState
    alignment: Alignment
    lat0: float
    lon0: float
    aid0: np.ndarray
    grid: FieldGrid
    model: Model
    params: np.ndarray


def without_sensor_lag(log: SensorLog, meta: SensorMeta, settings: EkfSettings, model: Model) -> SensorLog:
    """The log with the first-order lag of the gyros' and accelerometers' bandwidths (``gyro_bandwidth_hz``,
    ``accel_bandwidth_hz``; 0: none known) taken out of the increments
    (:func:`ahrs.strapdown.undo_first_order_lag`; clipped rows are left alone).  The same object without any.
    Time must have been checked (:func:`check_time`)."""
    bw_g, bw_a = settings.gyro_bandwidth_hz, settings.accel_bandwidth_hz
    if bw_g <= 0.0 and bw_a <= 0.0:
        return log
    dt = np.diff(log.t_s, prepend=log.t_s[0] - 1.0 / meta.imu_rate_hz)
    dth, dv = log.dtheta_b, log.dv_b
    if bw_g > 0.0:
        dth = undo_first_order_lag(dth, dt, 1.0 / (2.0 * np.pi * bw_g), model.sat_rate)
    if bw_a > 0.0:
        dv = undo_first_order_lag(dv, dt, 1.0 / (2.0 * np.pi * bw_a), model.f_max)
    return dataclasses.replace(log, dtheta_b=dth, dv_b=dv)


def card_frame_leveling(model: Model) -> bool:
    """True when the model carries the swing's leveling error as card-frame states (:mod:`ahrs.ekf`): it needs
    the accelerometer-bias states, with which it shares the room-temperature bias; else the heading floor takes
    it (:func:`swing_card_settings`)."""
    return model.use_mis and model.use_accel_bias


def swing_card_settings(settings: EkfSettings, meta: SensorMeta, grid: FieldGrid,
                        mag_cal: MagCal | None) -> EkfSettings:
    """:func:`ahrs.ekf.with_swing_card` at the log's start point when there is a card, else the settings
    unchanged (a card that no gyro-leveled swing made, such as a sphere fit, sets ``swing_level_mg`` 0)."""
    if mag_cal is None:
        return settings
    m_n = field_at(grid, np.radians(meta.lat_deg), np.radians(meta.lon_deg), float(meta.alt_m))
    return ekf.with_swing_card(settings, m_n)


def prepare(log: SensorLog, meta: SensorMeta, settings: EkfSettings | None = None, variant: str = DEFAULT_VARIANT,
            mag_cal: MagCal | None = None, grid: FieldGrid | None = None) -> RunContext:
    """Pre-processing (:func:`prepare_inputs`), WMM grid and alignment: the loop's inputs."""
    settings = EkfSettings() if settings is None else settings
    # the accelerometer and gyro biases this log's temperatures allow, for the model, alignment and start
    settings = ekf.with_log_temperatures(settings, log.temp_c)
    lat0, lon0 = np.radians(meta.lat_deg), np.radians(meta.lon_deg)
    year = geomag.decimal_year(meta.date)
    grid = field_grid(lat0, lon0, year) if grid is None else grid
    model = model_for(variant, settings)
    # a card from a gyro-leveled swing: its leveling error is a consider state of the card's frame where the
    # model has them (ahrs.ekf), else a wider heading floor
    swing_card = mag_cal is not None and settings.swing_level_mg > 0.0
    if not card_frame_leveling(model):
        settings = swing_card_settings(settings, meta, grid, mag_cal)
        model = model_for(variant, settings)
    inp = prepare_inputs(log, meta, settings, model, mag_cal)
    if not np.any(np.isfinite(inp.tas)):
        model = without_airdata(model)
    alt0 = float(inp.alt[np.isfinite(inp.alt)][0]) if np.any(np.isfinite(inp.alt)) else meta.alt_m
    m_n = field_at(grid, lat0, lon0, alt0)
    g0 = gravity(lat0, alt0)
    al, aid0 = initial_alignment(inp, meta, settings, model, m_n, g0)
    P_att0, leveling = al.P_att_n, None
    if model.use_accel_bias:  # the states carry the bias's share of the leveled tilt, correlated with it
        unbiased = dataclasses.replace(settings, accel_bias_mg=0.0, accel_bias_temp_mg=0.0)
        P_att0 = initial_alignment(inp, meta, unbiased, model, m_n, g0)[0].P_att_n
        leveling = ekf.leveling_sensitivity(al.q_nb, m_n, g0, al.heading_from_mag)
    mis_sigma = np.radians(float(getattr(meta, "imu_boresight_sigma_deg", 0.0)))
    st0 = ekf.initial_state(al.q_nb, P_att0, settings, model, (aid0[0], aid0[1], aid0[4], aid0[5]), leveling,
                            mis_sigma, m_n if al.heading_from_mag else None, swing_card and card_frame_leveling(model))
    params = loop_params(settings, model, meta.imu_rate_hz, increments_raw(settings, meta))
    return RunContext(inp, st0, al, float(lat0), float(lon0), aid0, grid, model, params)


def run_ahrs(log: SensorLog, meta: SensorMeta, settings: EkfSettings | None = None, variant: str = DEFAULT_VARIANT,
             mag_cal: MagCal | None = None, backend: str = "numba", grid: FieldGrid | None = None) -> Estimate:
    """Run the AHRS over a log and return the :class:`ahrs.estimate.Estimate` (one row per IMU sample).

    ``backend`` is ``"numba"`` (compiled :mod:`ahrs.kernel`) or ``"numpy"`` (the reference loop).
    ``variant`` ``"airdata_ins"`` runs the air-data INS of :mod:`ahrs.ins` (:func:`ahrs.ins_loop.run_ins`).
    ``grid`` reuses a WMM grid (Monte Carlo over one site).  Raises ValueError on a malformed log.
    """
    if variant == INS_VARIANT:
        from ahrs.ins_loop import run_ins

        return run_ins(log, meta, settings, mag_cal, backend, grid)
    ctx = prepare(log, meta, settings, variant, mag_cal, grid)
    if backend == "numpy":
        out = numpy_loop(ctx.inputs, ctx.state0, ctx.lat0, ctx.lon0, ctx.aid0, ctx.grid, ctx.model, ctx.params)
    elif backend == "numba":
        from ahrs.kernel import kernel_loop

        out = kernel_loop(ctx.inputs, ctx.state0, ctx.lat0, ctx.lon0, ctx.aid0, ctx.grid, ctx.params)
    else:
        raise ValueError(f"backend: {backend!r}; allowed: numba, numpy")
    # with the harmonization states the loop's output covariance is already the airframe's (ekf.output_covariance)
    bore = 0.0 if ctx.model.use_mis else np.radians(float(getattr(meta, "imu_boresight_sigma_deg", 0.0)))
    return to_estimate(log.t_s, out, variant, bore)



def to_estimate(t_s: np.ndarray, out: LoopOutputs, variant: str, boresight_sigma_rad: float = 0.0) -> Estimate:
    """Pack loop outputs into an :class:`Estimate`.

    ``boresight_sigma_rad``: one-sigma per axis of the IMU's harmonization residual (the metadata's
    ``imu_boresight_sigma_deg``) for a filter whose covariance does not carry it (every variant but
    ``paper9_sf_ba``): a
    fixed rotation between the IMU's axes and body, ``sigma^2 I`` in body axes, which resolved in n stays
    ``C_nb sigma^2 I C_bn = sigma^2 I``, added to the output ``P_att_n`` and ``sigma_att_n``.  It says nothing
    of the compass, whose heading is the airframe's (:mod:`ahrs.ekf`, the deviation card's frame):
    ``paper9_sf_ba`` carries the residual as consider states and passes 0 here."""
    P = out.P_att
    if boresight_sigma_rad > 0.0:
        P = P + boresight_sigma_rad**2 * np.eye(3)
    sig = np.sqrt(np.clip(np.einsum("nii->ni", P), 0.0, None))
    return Estimate(
        t_s=np.asarray(t_s, float), q_nb=out.q_nb, sigma_att_n=sig, P_att_n=P, gyro_bias_b=out.bias,
        sigma_gyro_bias_b=out.sigma_bias, accel_maneuver_b=out.accel, innov_accel_b=out.innov_accel,
        innov_mag_b=out.innov_mag, rejected_accel=out.rejected_accel, rejected_mag=out.rejected_mag,
        variant=variant, gyro_sf_b=out.sf, sigma_gyro_sf_b=out.sigma_sf, nis_air=out.nis_air,
        rejected_air=out.rejected_air, accel_bias_b=out.accel_bias, sigma_accel_bias_b=out.sigma_accel_bias,
    )
