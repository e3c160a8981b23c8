"""The air-data INS (variant ``airdata_ins``, :mod:`ahrs.ins`): Jacobians and the transition against finite
differences, the kernel against the numpy reference, a noiseless sortie, the consider heading update."""

import dataclasses

import numpy as np
import pytest
from ahrs_synth import TABLE12, assert_loop_outputs_equal, attitude_errors_deg, synth

from ahrs import ins
from ahrs.ekf import EkfSettings
from ahrs.ins import InsInterval, InsSettings
from ahrs.ins_kernel import ins_kernel_loop
from ahrs.ins_loop import first_good_accel_row, numpy_ins_loop, prepare_ins, run_ins
from ahrs.rotations import dcm_from_quat, dcm_from_rotvec, quat_from_rotvec, quat_mul, quat_normalize, skew
from ahrs.run import run_ahrs

# the synthetic airframe of tests/ahrs_synth.py: alpha = 0.03 rad per g at 220 m/s and 5000 m, no sideslip.
# Its kinematics have no side force: rolling about body x at alpha it reads f_y = -p V sin(alpha) with zero
# sideslip (20 m/s^2 in its 180 deg/s rolls), so the side-force model is off (slope 0: beta_m = 0).
SYNTH_AIRFRAME = InsSettings(lift_curve_slope_per_rad=416.0 / 54.4, alpha_zero_lift_deg=0.0,
                             sideforce_slope_per_rad=0.0)
MODEL = ins.make_ins_model(EkfSettings(tas_lag_s=0.1, alt_lag_s=0.3), SYNTH_AIRFRAME)


def _state(rng) -> ins.InsState:
    q = quat_normalize(rng.normal(size=4))
    v = np.array([180.0, -90.0, 12.0]) + rng.normal(0, 5, 3)
    P = np.eye(ins.N) * 1e-4
    return ins.InsState(q, v, 4000.0, 0.8, 0.14, rng.normal(0, 1e-5, 3), rng.normal(0, 1e-4, 3), P,
                        rng.normal(0, 1.0, 3), mis_b=rng.normal(0, 5e-4, 3), accel_bias_b=rng.normal(0, 5e-3, 3),
                        flow_err=rng.normal(0, 5e-3, 2))


def _error(true: ins.InsState, est: ins.InsState) -> np.ndarray:
    """``dx = true - est`` in the filter's convention (``C_est = exp([eps x]) C_true``)."""
    E = dcm_from_quat(est.q_nb) @ dcm_from_quat(true.q_nb).T
    eps = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    return np.concatenate([eps, true.v_n - est.v_n, [true.h - est.h], true.bias_b - est.bias_b,
                           true.sf_b - est.sf_b, true.w_n - est.w_n, true.accel_bias_b - est.accel_bias_b,
                           true.flow_err - est.flow_err, true.mis_b - est.mis_b])


def _measurements(st: ins.InsState) -> np.ndarray:
    """The measured quantities as functions of the state: |v_a|, the flow angles with the models' errors
    (what the models give: ``beta + c_beta``, ``alpha + c_alpha``), the lagged altitude."""
    alpha, beta = ins.flow_angles_of(ins.body_air_velocity(st))
    return np.array([np.linalg.norm(ins.air_velocity_n(st)), beta + st.flow_err[1], alpha + st.flow_err[0],
                     st.h_lag])


def _compass(st: ins.InsState, m_n: np.ndarray) -> np.ndarray:
    """What the calibrated compass reads in state ``st``: the field in the card's frame, the IMU's axes turned
    about body z by the harmonization residual's ``delta_z`` (the deviation card's heading is the airframe's,
    its tilt the IMU's): ``C_card,n m_n`` with ``C_n,card = C_nb R_z(delta_z)``."""
    C = dcm_from_quat(st.q_nb)
    return (C @ dcm_from_rotvec(np.array([0.0, 0.0, float(st.mis_b[2])]))).T @ m_n


def test_measurement_jacobians_against_finite_differences():
    """For each measurement ``z = h(x)``: ``h(x + dx) - h(x) = H dx`` to first order, with the Jacobians the
    updates use (``apply_correction`` is how an error is added); the compass residual of what the true state
    reads is ``H dx``; the airframe's attitude error is ``eps - C_nb ddelta``."""
    rng = np.random.default_rng(1)
    m_n = np.array([20e-6, 1e-6, 43e-6])
    for _ in range(5):
        est = _state(rng)
        dx = rng.normal(0, 1, ins.N) * np.r_[[1e-4] * 3, [1e-3] * 3, 1e-3, [1e-8] * 3, [1e-7] * 3, [1e-3] * 3,
                                             [1e-4] * 3, [1e-4] * 2, [1e-4] * 3]
        true = ins.apply_correction(est, dx, est.P)
        np.testing.assert_allclose(_error(true, est), dx, rtol=1e-6, atol=1e-12)
        H_a, H_b = ins.flow_jacobians(est)
        H = np.stack([ins.tas_jacobian(est), H_b, H_a, ins.baro_jacobian()])
        lin = H @ dx
        np.testing.assert_allclose(_measurements(true) - _measurements(est), lin, rtol=2e-3,
                                   atol=1e-3 * np.abs(lin).max())
        Hv = ins.body_velocity_jacobian(est.q_nb, ins.air_velocity_n(est), est.mis_b)
        np.testing.assert_allclose(ins.body_air_velocity(true) - ins.body_air_velocity(est), Hv @ dx, rtol=2e-3,
                                   atol=1e-3 * np.abs(Hv @ dx).max())
        q_t, _ = ins.output_attitude(true)
        q_e, _ = ins.output_attitude(est)
        E = dcm_from_quat(q_e) @ dcm_from_quat(q_t).T
        eps_out = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
        want = dx[ins.I_EPS] - dcm_from_quat(est.q_nb) @ dx[ins.I_MIS]
        np.testing.assert_allclose(eps_out, want, rtol=1e-3, atol=1e-3 * np.abs(want).max())
        r = ins.heading_residual(est, _compass(true, m_n), m_n)
        H_h = ins.heading_jacobian(est, m_n)
        assert r == pytest.approx(float(H_h @ dx), rel=5e-3, abs=1e-9)
        assert abs(float(H_h[ins.I_MIS] @ dx[ins.I_MIS])) > 1e-6  # the residual's part in the test
        # what the true state reads, against the true state: zero to second order in delta (the card's turn is
        # linearized), a hundredth of its first-order effect
        first = abs(float(H_h[ins.I_MIS] @ true.mis_b))
        assert abs(ins.heading_residual(true, _compass(true, m_n), m_n)) < 1e-2 * first


def _propagated_error(est: ins.InsState, dx: np.ndarray):
    """Propagate ``est`` and ``est + dx`` with the same increments of a rolling 4 g pull over one 25 Hz
    interval; returns ``(error after, Phi)``."""
    true = ins.apply_correction(est, dx, est.P)
    dt, n = 0.005, 8
    w_b = np.array([0.8, -0.3, 0.4])  # rad/s
    f_b = np.array([2.0, 1.0, -40.0])  # m/s^2
    C_int, C_phi, F_int, T = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), 0.0
    prev_e, prev_t = w_b * dt, w_b * dt
    for _ in range(n):
        dth, dv = w_b * dt + est.bias_b * dt, f_b * dt
        C0 = dcm_from_quat(est.q_nb)
        w_ie, w_en = ins.nav_rates(est.lat, est.h, est.v_n)
        est, phi, prev_e, f_n = ins.propagate(est, dth, prev_e, dv, dt, 1.0 / 12.0, 0.5)
        true, _, prev_t, _ = ins.propagate(true, dth, prev_t, dv, dt, 1.0 / 12.0, 0.5)
        C_int += C0 * dt
        C_phi += C0 * phi[None, :]
        F_int += f_n * dt
        T += dt
    iv = InsInterval(T, C_int, C_phi, F_int, w_ie + w_en, np.zeros(3), 0.0, 0.0, omega_ie_n=w_ie)
    Phi = ins.transition(iv, MODEL.gust_tau, MODEL.flow_tau)
    decay = {"w_n": np.exp(-T / MODEL.gust_tau), "flow_err": np.exp(-T / MODEL.flow_tau)}  # in the prediction
    est = est._replace(**{k: getattr(est, k) * v for k, v in decay.items()})
    true = true._replace(**{k: getattr(true, k) * v for k, v in decay.items()})
    return _error(true, est), Phi, iv


# error-state blocks, the size of their test error, and the rows each must move (beyond its own)
BLOCKS = {"eps": (ins.I_EPS, 2e-5, (ins.I_VEL, ins.I_ALT)), "vel": (ins.I_VEL, 2e-2, (ins.I_ALT,)),
          "gyro bias": (ins.I_BIAS, 2e-6, (ins.I_EPS, ins.I_VEL)), "gyro sf": (ins.I_SF, 1e-4, (ins.I_EPS, ins.I_VEL)),
          "accel bias": (ins.I_ABIAS, 5e-3, (ins.I_VEL, ins.I_ALT)), "gust": (ins.I_GUST, 0.1, ()),
          "flow": (ins.I_FLOW, 1e-3, ()), "misalignment": (ins.I_MIS, 1e-4, ())}


@pytest.mark.parametrize("block", BLOCKS)
def test_transition_against_finite_differences(block):
    """An error in one block at a time, propagated through the nonlinear strapdown: the error after one
    interval is ``Phi dx`` to 7 % of what the interval changed, row by row (``Phi``'s integrals take each
    sample's attitude at its start: up to 6 % in this 0.8 rad/s roll, measured), and the rows the block must
    reach do change, far above the tolerance's floor, so a wrong sign or a missing term fails.  The altitude
    row gets 15 %: it integrates the velocity of each sample's start, ``-(T - dt)/2 [F x] eps`` against
    ``Phi``'s ``-T/2``.  The Earth and transport rate terms (1e-12 rad and 1e-7 m/s here) are checked as
    they are written."""
    sl, size, reached = BLOCKS[block]
    rng = np.random.default_rng(2)
    est = _state(rng)._replace(sf_b=np.zeros(3))
    dx = np.zeros(ins.N)
    dx[sl] = rng.normal(0, 1, len(range(ins.N)[sl])) * size
    got, Phi, iv = _propagated_error(est, dx)
    want = Phi @ dx
    change, err = want - dx, got - want
    # what Phi leaves out by design (the transport rate's dependence on v, third-order terms): < 0.4 % measured
    floor = 5e-3 * np.abs(change).max() + 1e-15
    tol = 0.07 * np.abs(change) + floor
    tol[ins.I_ALT] = 0.15 * abs(change[ins.I_ALT]) + floor
    assert np.all(np.abs(err) <= tol), (err, change)
    for rows in reached:
        assert np.max(np.abs(change[rows])) > floor, rows  # then a wrong sign (error 2 x change) fails
    np.testing.assert_allclose(Phi[ins.I_EPS, ins.I_EPS], np.eye(3) - skew(iv.omega_in_n) * iv.T, rtol=0, atol=1e-18)
    np.testing.assert_allclose(Phi[ins.I_VEL, ins.I_VEL], np.eye(3) - skew(iv.omega_in_n + iv.omega_ie_n) * iv.T,
                               rtol=0, atol=1e-18)


@pytest.mark.parametrize("misalignment_estimated", [False, True])
def test_kernel_equals_numpy_reference(misalignment_estimated):
    """Table 1/2 errors, a magnetometer outage, an unusable gyro row and an unusable first accelerometer row;
    the harmonization residual a consider state (the default) or estimated.  Every output of the two loops,
    the heading innovations, the air-data NIS and the rejections included."""
    profile = [(0, 4.0), (1, 2.3, 180.0), (2, 8.0, 6.0), (3, 4.0, 4.0), (0, 2.0)]
    r = synth(profile=profile, errors=TABLE12, seed=3)
    log = r.log
    log.mag_b[3000:3500] = np.nan
    log.dtheta_b[1500] = np.nan
    log.dv_b[1] = np.nan
    log.dv_b[2500] = np.nan
    log.tas[2000:2400] += 25.0  # a TAS fault: the gate's rejections are compared too
    settings = dataclasses.replace(EkfSettings(), lever_arm_m=(4.0, 0.1, 0.3), tas_lag_s=0.1, alt_lag_s=0.3)
    meta = dataclasses.replace(r.meta, imu_boresight_sigma_deg=0.03)
    airframe = dataclasses.replace(SYNTH_AIRFRAME, misalignment_estimated=misalignment_estimated)
    inputs, st0, grid, model, params = prepare_ins(log, meta, settings, None, r.grid, airframe)
    assert first_good_accel_row(inputs) == 2  # row 1 is unusable: the held specific force starts at row 2
    a = numpy_ins_loop(inputs, st0, grid, model, params)
    b = ins_kernel_loop(inputs, st0, grid, params)
    def atol(name, x):  # relative to the field's own size
        scale = float(np.nanmax(np.abs(x))) if np.any(np.isfinite(x)) else 1.0
        return 1e-9 * (scale or 1.0)

    assert_loop_outputs_equal(a, b, atol)
    assert np.isfinite(a.innov_heading).sum() > 100 and np.isnan(a.innov_heading[3010:3500]).all()
    assert np.isfinite(a.nis_air).sum(axis=0).min() > 100  # every air-data channel's NIS compared
    assert a.rejected_air[:, 0].any()  # and the TAS fault's rejections
    assert np.all(np.isfinite(a.q_nb)) and np.all(np.isfinite(a.P_att))


def test_settings_out_of_range_are_refused():
    with pytest.raises(ValueError, match="^InsSettings.gust_tau_s: 0.0; allowed: > 0$"):
        ins.make_ins_model(EkfSettings(), InsSettings(gust_tau_s=0.0))


def test_noiseless_sortie_near_zero_error():
    """Error-free sensors on the synthetic fighter sortie with its airframe's lift model.  What remains is the
    difference between the synthetic incidence (0.03 rad/g through a 0.3 s lag of the load factor) and the
    flow model's (the lift equation on the specific force low-passed over 0.3 s), the largest after the
    sortie's rolls, turns and loop: at most 0.037 deg (measured); bound 0.1, and 0.04 in the final cruise
    (0.022 measured)."""
    r = synth()
    est = run_ins(r.log, r.meta, EkfSettings(), None, "numba", r.grid, SYNTH_AIRFRAME)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    e = np.max(np.abs(np.degrees(err["eps_n"])), axis=1)
    assert np.max(e) < 0.1
    assert np.max(e[est.t_s > 170.0]) < 0.04
    assert np.all(np.isfinite(est.P_att_n))


def test_variant_by_name_and_without_airspeed():
    r = synth(profile=[(0, 6.0)])
    est = run_ahrs(r.log, r.meta, variant="airdata_ins", grid=r.grid)
    assert est.variant == "airdata_ins"
    r.log.tas[:] = np.nan
    with pytest.raises(ValueError, match="^tas: the airdata_ins variant needs true airspeed"):
        run_ahrs(r.log, r.meta, variant="airdata_ins", grid=r.grid)


def test_heading_update_corrects_eps_d_alone():
    """The compass is a consider update (:func:`ahrs.ins.update_heading`): neither the tilt nor the velocity
    take its correction, even when correlated with the heading."""
    rng = np.random.default_rng(4)
    st = _state(rng)
    A = rng.normal(size=(ins.N, ins.N)) * 1e-2
    st = st._replace(P=A @ A.T + np.eye(ins.N) * 1e-4)
    m_n = np.array([20e-6, 1e-6, 43e-6])
    C = dcm_from_quat(quat_mul(quat_from_rotvec(np.array([0.0, 0.0, 2e-3])), st.q_nb))
    res = ins.update_heading(st, C.T @ m_n, m_n, MODEL)
    assert not res.rejected
    moved = _error(res.state, st)
    assert abs(moved[2]) > 1e-5 and np.all(np.abs(moved[[0, 1]]) < 1e-12) and np.all(moved[3:] == 0.0)
    assert np.all(np.linalg.eigvalsh(res.state.P) > 0.0)  # Joseph form: still a covariance


def test_a_card_raises_the_ins_heading_floor_once():
    """prepare_ins folds the swing's leveling error (ahrs.ekf.with_swing_card) into the INS model and its
    parameters for a run with a deviation card, once, as prepare() does for the alignment."""
    from ahrs.compass_cal import MagCal
    from ahrs.ins_loop import Q_HFLOOR
    from ahrs.run import field_at

    r = synth(profile=[(0, 5.0)])
    s = EkfSettings()
    bare = prepare_ins(r.log, r.meta, s, None, r.grid)
    carded = prepare_ins(r.log, r.meta, s, MagCal(), r.grid)
    m_n = field_at(r.grid, np.radians(r.meta.lat_deg), np.radians(r.meta.lon_deg), r.meta.alt_m)
    card = (abs(m_n[2]) / np.hypot(m_n[0], m_n[1]) * s.swing_level_mg * 1e-3) ** 2
    hf = np.radians(s.heading_floor_deg) ** 2
    assert bare[3].base.heading_floor == pytest.approx(hf)
    assert carded[3].base.heading_floor == pytest.approx(hf + card, rel=1e-9)
    assert carded[4][Q_HFLOOR] == carded[3].base.heading_floor
