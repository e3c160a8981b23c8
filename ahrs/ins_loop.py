"""The air-data INS over a whole log: the numpy reference loop of :mod:`ahrs.ins` and its entry point.

Per IMU sample ``k`` (increments over ``(t[k-1], t[k]]``, pre-processed by :func:`ahrs.run.prepare_inputs`):

1. gyro: a row with non-finite increments keeps the previous rate and counts as clipped (as in
   :mod:`ahrs.run`); an accelerometer row flagged bad keeps the previous specific force and adds
   ``bad_accel_sigma`` to the velocity's process noise;
2. strapdown (:func:`ahrs.ins.propagate`), the flow-angle models' low-passed specific force;
3. the air-data lags run on the nominal airspeed and altitude (:func:`ahrs.ins.advance_lags`); the TAS and
   altitude residuals formed at their sample's time (:func:`ahrs.ins.tas_residual`,
   :func:`ahrs.ins.baro_residual`) held for the interval's end;
4. accumulate the interval integrals (:class:`ahrs.ins.InsInterval`); the magnetometer sample rotated to n
   with the attitude of its measurement instant (ring buffer, as in :mod:`ahrs.run`).

Every ``imu_rate / filter_rate`` samples: covariance prediction, then the TAS, sideslip, angle-of-attack,
altitude and heading updates (each scalar, gated, Joseph form), the consider floors.  The flow angles are
used above ``FLOW_MIN_TAS`` (below it no lift model applies).  A log without any true airspeed raises
ValueError: nothing would measure the velocity.
"""

from __future__ import annotations

import numpy as np

from ahrs import earth, ekf, ins
from ahrs.ins import InsInterval, InsModel, InsState
from ahrs.rotations import dcm_from_quat
from ahrs.run import HIST, FieldGrid, LoopInputs, LoopOutputs, _alloc_outputs, field_at

FLOW_MIN_TAS = 40.0  # m/s

# index of each entry of the flat parameter vector (shared with ahrs.ins_kernel)
(Q_DEC, Q_CON, Q_ROT, Q_MAGLAG, Q_MAGTS, Q_QARW, Q_QBRW, Q_QSF, Q_SF, Q_SFNL, Q_RANGE, Q_SFTAU, Q_SATR, Q_SATS,
 Q_RMAG, Q_RMAGT, Q_RHFL, Q_GATEM, Q_MTOL, Q_MLOCK, Q_TFLOOR, Q_HFLOOR, Q_KA, Q_KB, Q_A0, Q_TAUF, Q_SA, Q_SB,
 Q_FCORR, Q_RTAS, Q_TASLAG, Q_RALT, Q_ALTLAG, Q_SVEL, Q_BADA, Q_GATE, Q_FLOWMIN, Q_GVAR, Q_GTAU, Q_SAR, Q_SBR,
 Q_PREF, Q_NCORR, Q_QBA, Q_FTAU, Q_SAW, Q_SBW, Q_SVREL) = range(48)


def ins_params(model: InsModel, dec: int, raw: bool, mag_lag: int, imu_rate_hz: float) -> np.ndarray:
    """The flat float64 parameter vector of both loops (indices ``Q_*``)."""
    m = model.base
    return np.array([
        dec, 1.0 / 12.0 if raw else 0.0, 0.5 if raw else 0.0, mag_lag, 0.5 / imu_rate_hz, m.q_arw, m.q_bias_rw,
        m.q_sf_rw, m.sf, m.sf_nl, m.rate_range, m.sf_tau, m.sat_rate, m.sat_sigma, m.r_mag, m.r_mag_tilt,
        m.r_heading_floor, m.gate_mag, m.mag_norm_tol, m.mag_lockout_n, m.tilt_floor, m.heading_floor,
        model.k_alpha, model.k_beta, model.alpha0, model.tau_flow, model.sig_alpha, model.sig_beta, model.flow_corr,
        model.r_tas, model.tas_lag, model.r_alt, model.alt_lag, model.sig_vel, model.bad_accel_sigma, model.gate,
        FLOW_MIN_TAS, model.gust_var, model.gust_tau, model.sig_alpha_roll, model.sig_beta_roll,
        model.flow_roll_rate, model.air_corrects, model.q_ba, model.flow_tau, model.sig_alpha_white,
        model.sig_beta_white, model.sig_vel_rel,
    ], float)


def _new_acc() -> dict:
    return {"T": 0.0, "C_int": np.zeros((3, 3)), "C_phi": np.zeros((3, 3)), "F_int": np.zeros(3), "rot": np.zeros(3),
            "sat": 0.0, "bad": 0.0, "p": 0.0, "a": 0.0, "n": 0}


def numpy_ins_loop(inp: LoopInputs, st0: InsState, grid: FieldGrid, model: InsModel, params: np.ndarray) -> LoopOutputs:
    """The reference loop (module docstring); outputs as :func:`ahrs.run.numpy_loop` (no maneuver states:
    ``accel`` zero, no accelerometer innovations; ``innov_heading`` the heading residuals); the attitude is
    the airframe's (:func:`ahrs.ins.output_attitude`)."""
    n = inp.dt.shape[0]
    base = model.base
    dec, con, rot_c = int(params[Q_DEC]), params[Q_CON], params[Q_ROT]
    mag_lag, mag_ts = int(params[Q_MAGLAG]), params[Q_MAGTS]
    out = _alloc_outputs(n)
    st = st0
    prev_dth = np.zeros(3)
    prev_w = np.zeros(3)
    k1 = first_good_accel_row(inp)
    f_prev = inp.dv[k1] / inp.dt[k1]
    f_lp = f_prev.copy()
    hist = np.tile(st.q_nb, (HIST, 1))
    acc = _new_acc()
    rot_run = np.zeros(3)
    tas_r = alt_r = None
    pend_mag, pend_w = None, 0.0
    n_rej_head = 0
    _store(out, 0, st, None, False, False)
    for k in range(1, n):
        dt = inp.dt[k]
        # 1. gyro and accelerometer rows
        raw = inp.dtheta[k] if not inp.bad_gyro[k] else (prev_w * (1.0 + st.sf_b) + st.bias_b) * dt
        sat = bool(inp.bad_gyro[k] or np.any(np.abs(raw) > base.sat_rate * dt))
        bad_f = bool(inp.bad_accel[k])
        dv = f_prev * dt if bad_f else inp.dv[k]
        # 2. strapdown
        C0 = dcm_from_quat(st.q_nb)
        w_ie, w_en = ins.nav_rates(st.lat, st.h, st.v_n)
        st, phi, dth, f_n = ins.propagate(st, raw, prev_dth, dv, dt, con, rot_c)
        st = ins.advance_lags(st, dt, model)
        w = dth / dt
        if k == 1:
            prev_w = w
        f_b = dv / dt
        f_lp = f_lp + (f_b - f_lp) * (1.0 - np.exp(-dt / model.tau_flow))
        # 3. air data at their sample's time
        if np.isfinite(inp.tas[k]):
            tas_r = ins.tas_residual(st, float(inp.tas[k]))
        if np.isfinite(inp.alt[k]):
            alt_r = ins.baro_residual(st, float(inp.alt[k]))
        # 4. interval integrals
        acc["T"] += dt
        acc["C_int"] += C0 * dt
        acc["C_phi"] += C0 * phi[None, :]
        acc["F_int"] += f_n * dt
        acc["rot"] += ekf.sf_weighted_angle(phi, w, base)
        acc["sat"] += dt if sat else 0.0
        acc["bad"] += dt if bad_f else 0.0
        acc["p"] = max(acc["p"], abs(float(w[0])))
        acc["a"] = max(acc["a"], abs(float(np.linalg.norm(dv)) / dt - earth.G0))
        hist[k % HIST] = st.q_nb
        if np.all(np.isfinite(inp.mag[k])):
            pend_mag = dcm_from_quat(hist[(k - mag_lag) % HIST]) @ inp.mag[k]
            pend_w = float(np.linalg.norm(w))
        prev_dth, prev_w = dth, w
        if not bad_f:
            f_prev = f_b
        acc["n"] += 1
        r_h, rej_m = None, False
        if acc["n"] >= dec or k == n - 1:
            T = acc["T"]
            iv = InsInterval(T, acc["C_int"], acc["C_phi"], acc["F_int"], w_ie + w_en, acc["rot"], acc["sat"],
                             acc["bad"], acc["p"], acc["a"], w_ie)
            st = ins.predict_covariance(st, iv, rot_run, model)
            rot_run = ekf.next_rot_run(rot_run, acc["rot"], T, base)
            if tas_r is not None:
                u = ins.update_tas(st, tas_r, model)
                st = u.state
                if np.isfinite(u.nis):  # made (none below MIN_TAS_UPDATE)
                    out.nis_air[k, 0], out.rejected_air[k, 0] = u.nis, u.rejected
                tas_r = None
            if np.linalg.norm(ins.air_velocity_n(st)) > params[Q_FLOWMIN]:
                ub, ua = ins.update_flow(st, f_lp, T, model)
                st = ua.state
                out.nis_air[k, 1:] = ub.nis, ua.nis
                out.rejected_air[k, 1:] = ub.rejected, ua.rejected
            if alt_r is not None:
                st = ins.update_baro(st, alt_r, model).state
                alt_r = None
            if pend_mag is not None:
                m_n = field_at(grid, st.lat, st.lon, st.h)
                m_b = dcm_from_quat(st.q_nb).T @ pend_mag
                if ekf.mag_plausible(m_b, m_n, base):
                    res = ins.update_heading(st, m_b, m_n, model, (pend_w * mag_ts) ** 2)
                    r_h = res.innovation
                    res, n_rej_head = ekf.track_heading_lockout(res, r_h, n_rej_head, base)
                    st, rej_m = res.state, res.rejected
                else:
                    rej_m = True
                pend_mag = None
            st = st._replace(P=ekf.attitude_floor(st.P, base))
            acc = _new_acc()
        _store(out, k, st, r_h, rej_m, sat)
    return out


def first_good_accel_row(inp: LoopInputs) -> int:
    """The first row after the start whose accelerometer reading is usable (the specific force a bad row
    holds until then); row 1 when there is none."""
    good = np.flatnonzero(~np.asarray(inp.bad_accel[1:], bool))
    return int(good[0]) + 1 if good.size else min(1, inp.dt.shape[0] - 1)


def _store(out: LoopOutputs, k: int, st: InsState, r_h, rej_m: bool, sat: bool) -> None:
    out.q_nb[k], out.P_att[k] = ins.output_attitude(st)
    out.bias[k] = st.bias_b
    out.sigma_bias[k] = np.sqrt(np.diag(st.P)[ins.I_BIAS])
    out.sf[k] = st.sf_b
    out.sigma_sf[k] = np.sqrt(np.diag(st.P)[ins.I_SF])
    out.accel_bias[k] = st.accel_bias_b
    out.sigma_accel_bias[k] = np.sqrt(np.diag(st.P)[ins.I_ABIAS])
    if r_h is not None:
        out.innov_heading[k] = r_h
    out.rejected_mag[k] = rej_m
    out.saturated[k] = sat


def prepare_ins(log, meta, settings=None, mag_cal=None, grid: FieldGrid | None = None,
                ins_settings: ins.InsSettings | None = None,
                ) -> tuple[LoopInputs, InsState, FieldGrid, InsModel, np.ndarray]:
    """What both loops take: :func:`ahrs.run.prepare`'s pre-processing and in-flight alignment, the INS model
    and start (:func:`ahrs.ins.initial_state`) and the parameter vector.  ValueError for a log without true
    airspeed."""
    import dataclasses

    from ahrs.ekf import EkfSettings, with_log_temperatures
    from ahrs.run import P_MAGLAG, increments_raw, prepare, swing_card_settings

    settings = EkfSettings() if settings is None else settings
    if log.tas is None or not np.any(np.isfinite(np.asarray(log.tas, float))):
        raise ValueError("tas: the airdata_ins variant needs true airspeed and this log has none; "
                         "allowed: a variant of the acceleration model (paper9_sf, ...)")
    ins_s = ins.InsSettings() if ins_settings is None else ins_settings
    align_s = dataclasses.replace(settings, align_window_scatter=ins_s.align_window_scatter)
    ctx = prepare(log, meta, align_s, "paper9_sf", mag_cal, grid)
    s = swing_card_settings(with_log_temperatures(settings, log.temp_c), meta, ctx.grid, mag_cal)
    model = ins.make_ins_model(s, ins_s)
    V0, _, h0, hdot0 = (float(x) for x in ctx.aid0[:4])
    mis = np.radians(float(getattr(meta, "imu_boresight_sigma_deg", 0.0)))
    st0 = ins.initial_state(ctx.alignment.q_nb, ctx.alignment.P_att_n, V0, hdot0, h0, ctx.lat0, ctx.lon0, s, model, mis)
    dec = max(int(round(meta.imu_rate_hz / s.filter_rate_hz)), 1)
    params = ins_params(model, dec, increments_raw(s, meta), int(ctx.params[P_MAGLAG]), meta.imu_rate_hz)
    return ctx.inputs, st0, ctx.grid, model, params


def run_ins(log, meta, settings=None, mag_cal=None, backend: str = "numba", grid: FieldGrid | None = None,
            ins_settings: ins.InsSettings | None = None):
    """The ``airdata_ins`` variant over a log (:func:`prepare_ins`), with the numba kernel
    (:mod:`ahrs.ins_kernel`) or the numpy reference loop; returns the :class:`ahrs.estimate.Estimate`."""
    from ahrs.run import to_estimate

    inputs, st0, grid, model, params = prepare_ins(log, meta, settings, mag_cal, grid, ins_settings)
    if backend == "numpy":
        out = numpy_ins_loop(inputs, st0, grid, model, params)
    elif backend == "numba":
        from ahrs.ins_kernel import ins_kernel_loop

        out = ins_kernel_loop(inputs, st0, grid, params)
    else:
        raise ValueError(f"backend: {backend!r}; allowed: numba, numpy")
    return to_estimate(log.t_s, out, "airdata_ins")  # the harmonization residual is a state (ahrs.ins)
