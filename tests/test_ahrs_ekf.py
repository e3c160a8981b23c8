"""EKF step functions: Jacobians against finite differences, the Joseph update against filterpy, gating."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from ahrs import ekf
from ahrs.ekf import EkfSettings, EkfState, Interval
from ahrs.rotations import Euler, dcm_from_quat, quat_from_euler, quat_from_rotvec, quat_mul
from ahrs.scalar_ops import tilt_floor_2x2
from ahrs.variants import model_for

RNG = np.random.default_rng(7)
Q0 = quat_from_euler(Euler(0.4, -0.3, 2.0))
G_N = np.array([0.0, 0.0, 9.81])
M_N = np.array([20e-6, 1.5e-6, 43e-6])


def _true_q(q_est, eps):
    """C_true = exp(-[eps x]) C_est  (C_est = exp([eps x]) C_true)."""
    return quat_mul(quat_from_rotvec(-eps), q_est)


def _fd(fun, q, h=1e-7):
    J = np.zeros((np.size(fun(q, np.zeros(3))), 3))
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        J[:, i] = (np.atleast_1d(fun(q, e)) - np.atleast_1d(fun(q, -e))) / (2 * h)
    return J


def test_accel_jacobian_matches_finite_difference():
    def f(q, e):
        return -dcm_from_quat(_true_q(q, e)).T @ G_N
    H = ekf.accel_jacobian(Q0, G_N)
    np.testing.assert_allclose(H[:, :3], _fd(f, Q0), atol=1e-6)
    np.testing.assert_array_equal(H[:, 6:9], np.eye(3))
    np.testing.assert_array_equal(H[:, 9:14], np.zeros((3, 5)))  # no scale-factor term; no airspeed columns given
    np.testing.assert_array_equal(H[:, ekf.I_ABIAS], np.eye(3))  # f_meas = f + ba
    np.testing.assert_array_equal(H[:, ekf.I_MIS.start:], np.zeros((3, 5)))  # the card's frame: not here
    st = EkfState(Q0, np.zeros(3), np.zeros(3), np.eye(ekf.N_STATES), accel_bias_b=np.array([1e-3, -2e-3, 3e-3]))
    f0 = ekf.predicted_specific_force(st._replace(accel_bias_b=np.zeros(3)), np.zeros(3), G_N)
    np.testing.assert_allclose(ekf.predicted_specific_force(st, np.zeros(3), G_N) - f0, st.accel_bias_b, atol=1e-15)
    dair = RNG.normal(size=(3, 2))
    np.testing.assert_array_equal(ekf.accel_jacobian(Q0, G_N, dair)[:, 12:14], dair)


def test_mag_jacobian_matches_finite_difference():
    def f(q, e):
        return dcm_from_quat(_true_q(q, e)).T @ M_N
    np.testing.assert_allclose(ekf.mag_jacobian(Q0, M_N)[:, :3], _fd(f, Q0), atol=1e-12)


def test_heading_jacobian_matches_finite_difference():
    m_b = dcm_from_quat(Q0).T @ M_N  # what a perfect magnetometer reads at the true attitude Q0

    def f(q, e):  # estimate = exp(eps) true: residual of the estimate vs the model
        return ekf.heading_residual(quat_mul(quat_from_rotvec(e), q), m_b, M_N)
    np.testing.assert_allclose(ekf.heading_jacobian(M_N)[:, :3], _fd(f, Q0), atol=1e-6)


def test_transition_bias_block_matches_strapdown():
    """eps after T with a bias error db equals Phi_eps_b db (eq. 6)."""
    model = model_for("paper9")
    db = np.array([2e-4, -1e-4, 3e-4])
    w = np.array([0.5, -0.2, 0.3])
    dt, n = 0.005, 40
    st_true = EkfState(Q0, np.zeros(3), np.zeros(3), np.eye(ekf.N_STATES))
    st_est = EkfState(Q0, -db, np.zeros(3), np.eye(ekf.N_STATES))  # estimated bias off by db: omega_est = omega + db
    C_int = np.zeros((3, 3))
    for _ in range(n):
        C_int += dcm_from_quat(st_est.q_nb) * dt
        st_true, _ = ekf.propagate_attitude(st_true, w * dt, np.zeros(3), np.zeros(3), dt, 0.0)
        st_est, _ = ekf.propagate_attitude(st_est, w * dt, np.zeros(3), np.zeros(3), dt, 0.0)
    C_e, C_t = dcm_from_quat(st_est.q_nb), dcm_from_quat(st_true.q_nb)
    E = C_e @ C_t.T
    eps = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    Phi = ekf.transition(Interval(n * dt, C_int, np.zeros(3), np.zeros(3), np.zeros(3), 0.0), model)
    np.testing.assert_allclose(eps, Phi[:3, 3:6] @ db, rtol=2e-3, atol=1e-9)


def test_transition_scale_factor_block_matches_strapdown():
    """eps after T with a scale-factor error ds (true minus estimate) equals Phi_eps_s ds, with
    ``C_phi = sum C_nb diag(phi)`` accumulated as the loops do (eq. 6 with the scale-factor term)."""
    model = model_for("paper9_sf")
    s_true = np.array([3e-4, -2e-4, 1e-4])
    ds = np.array([2e-4, -3e-4, 1.5e-4])
    w = np.array([1.5, -0.8, 0.6])  # a rolling, pitching pull: rad/s
    # the loops take C_nb at the start of each sample: exact to first order in |phi|/2 per sample (0.04 % here)
    dt, n = 0.0005, 400
    meas = (1.0 + s_true) * w * dt
    st_true = EkfState(Q0, np.zeros(3), np.zeros(3), np.eye(ekf.N_STATES), s_true)
    st_est = EkfState(Q0, np.zeros(3), np.zeros(3), np.eye(ekf.N_STATES), s_true - ds)
    C_phi = np.zeros((3, 3))
    for _ in range(n):
        C0 = dcm_from_quat(st_est.q_nb)
        st_true, _ = ekf.propagate_attitude(st_true, meas, np.zeros(3), np.zeros(3), dt, 0.0)
        st_est, phi = ekf.propagate_attitude(st_est, meas, np.zeros(3), np.zeros(3), dt, 0.0)
        C_phi += C0 * phi[None, :]
    C_e, C_t = dcm_from_quat(st_est.q_nb), dcm_from_quat(st_true.q_nb)
    E = C_e @ C_t.T
    eps = 0.5 * np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    iv = Interval(n * dt, np.zeros((3, 3)), np.zeros(3), np.zeros(3), np.zeros(3), 0.0, None, C_phi)
    Phi = ekf.transition(iv, model)
    assert np.linalg.norm(eps) > 1e-5  # the test has something to measure
    np.testing.assert_allclose(eps, Phi[:3, 9:12] @ ds, rtol=2e-3, atol=1e-10)
    assert not np.any(ekf.transition(iv, model_for("paper9"))[:3, 9:12])  # the paper's filter has no such states


def _random_state():
    n = ekf.N_STATES
    A = RNG.normal(size=(n, n))
    P = A @ A.T * 1e-4 + np.eye(n) * 1e-5
    return EkfState(Q0, RNG.normal(size=3) * 1e-5, RNG.normal(size=3) * 0.1, P, RNG.normal(size=3) * 1e-4,
                    np.array([250.0, 1.5]))


def test_joseph_update_equals_filterpy():
    """With no covariance on the consider states (a model without them) the update is filterpy's."""
    st = _random_state()
    P = st.P.copy()
    P[ekf.I_MIS.start:, :] = 0.0
    P[:, ekf.I_MIS.start:] = 0.0
    st = st._replace(P=P)
    H = ekf.accel_jacobian(st.q_nb, G_N, RNG.normal(size=(3, 2)))
    R = np.eye(3) * 0.02
    r = RNG.normal(size=3) * 0.05
    res = ekf.joseph_update(st, r, H, R, gate=1e9)
    kf = KalmanFilter(dim_x=ekf.N_STATES, dim_z=3)
    kf.x, kf.P, kf.R, kf.H = np.zeros(ekf.N_STATES), st.P.copy(), R, H
    kf.update(r)
    np.testing.assert_allclose(res.state.P, kf.P, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(res.state.bias_b - st.bias_b, kf.x[3:6], rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(res.state.accel_b - st.accel_b, kf.x[6:9], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(res.state.sf_b - st.sf_b, kf.x[9:12], rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(res.state.air - st.air, kf.x[12:14], rtol=1e-9, atol=1e-15)
    eps = kf.x[:3]
    np.testing.assert_allclose(res.state.q_nb, quat_mul(quat_from_rotvec(-eps), st.q_nb), atol=1e-14)
    assert abs(res.nis - kf.y @ np.linalg.solve(kf.S, kf.y)) < 1e-9


def test_gate_rejects_outlier_and_keeps_state():
    st = _random_state()
    model = model_for("paper9")
    f_pred = ekf.predicted_specific_force(st, np.zeros(3), G_N)
    res = ekf.update_accel(st, f_pred + np.array([50.0, 0, 0]), np.zeros(3), G_N, model)
    assert res.rejected and res.nis > model.gate_accel
    assert res.state is st
    ok = ekf.update_accel(st, f_pred + 0.01, np.zeros(3), G_N, model)
    assert not ok.rejected and np.trace(ok.state.P) < np.trace(st.P)


def test_predict_lifts_maneuver_variance_and_keeps_symmetry():
    model = model_for("paper9")
    st = EkfState(Q0, np.zeros(3), np.ones(3), np.eye(ekf.N_STATES) * 1e-6)
    iv = Interval(0.04, dcm_from_quat(Q0) * 0.04, np.array([0.1, 0, 0]), np.zeros(3), np.full(3, 5.0), 0.0)
    new = ekf.predict_covariance(st, iv, model)
    assert np.all(np.diag(new.P)[6:9] >= 25.0 - 1e-12)
    np.testing.assert_allclose(new.P, new.P.T)
    np.testing.assert_allclose(new.accel_b, np.exp(-model.alpha * 0.04))
    assert np.all(np.linalg.eigvalsh(new.P) > 0)


def test_maneuver_sigma_follows_the_current_estimate_when_asked():
    """``maneuver_sigma_adapt`` kappa: the interval's maneuver one-sigma per axis becomes ``hypot(sigma, kappa
    |da|)`` (the floor and the Gauss-Markov noise); off by default, so the plain predict is unchanged."""
    import dataclasses

    st = EkfState(Q0, np.zeros(3), np.array([4.0, 0.0, -12.0]), np.eye(ekf.N_STATES) * 1e-6)
    iv = Interval(0.04, dcm_from_quat(Q0) * 0.04, np.array([0.1, 0, 0]), np.zeros(3), np.full(3, 1.0), 0.0)
    off = ekf.predict_covariance(st, iv, model_for("paper9"))
    np.testing.assert_allclose(np.diag(off.P)[6:9], 1.0, rtol=1e-9)  # the floor: sigma 1 m/s^2
    model = model_for("paper9", dataclasses.replace(EkfSettings(), maneuver_sigma_adapt=0.5))
    on = ekf.predict_covariance(st, iv, model)
    np.testing.assert_allclose(np.diag(on.P)[6:9], 1.0 + (0.5 * st.accel_b) ** 2, rtol=1e-9)
    np.testing.assert_allclose(on.P[:6, :6], off.P[:6, :6], rtol=0, atol=0)


def test_settings_are_frozen_and_variants_named():
    s = EkfSettings()
    try:
        s.gyro_arw_deg_rthr = 1.0  # type: ignore[misc]
        raise AssertionError("settings must be frozen")
    except AttributeError:
        pass
    try:
        model_for("nope")
        raise AssertionError
    except ValueError as exc:
        assert "paper9" in str(exc)


def test_heading_update_is_a_consider_update_for_tilt():
    """The magnetic-heading update corrects heading (and what correlates with it) but never the tilt, and its
    Joseph covariance equals the exact covariance of that suboptimal gain."""
    st = _random_state()
    model = model_for("paper9")
    m_b = dcm_from_quat(_true_q(st.q_nb, np.radians([0.5, -0.4, 1.0]))).T @ M_N
    res = ekf.update_mag_heading(st, m_b, M_N, model)
    assert not res.rejected
    q0 = st.q_nb
    d = quat_mul(res.state.q_nb, np.array([q0[0], -q0[1], -q0[2], -q0[3]]))  # the correction, left, in n
    rot_n = 2.0 * d[1:] * np.sign(d[0])
    assert abs(rot_n[0]) < 1e-12 and abs(rot_n[1]) < 1e-12 and abs(rot_n[2]) > 1e-6
    H = ekf.heading_jacobian(M_N, st.q_nb)
    R = np.array([[ekf.mag_variance(st.q_nb, M_N, model) / (M_N[0] ** 2 + M_N[1] ** 2) + model.r_heading_floor]])
    K = st.P @ H.T / (H @ st.P @ H.T + R)
    frozen = list(ekf.HEADING_FROZEN[model.heading_consider])
    # tilt, scale factors, airspeed and accelerometer bias (EkfSettings.mag_heading_consider), card frame
    assert frozen == [0, 1, 9, 10, 11, 12, 13, 14, 15, 16]
    K[frozen + list(ekf.CONSIDER)] = 0.0
    IKH = np.eye(ekf.N_STATES) - K @ H
    np.testing.assert_allclose(res.state.P, IKH @ st.P @ IKH.T + K @ R @ K.T, atol=1e-18)


def test_magnetometer_variance_grows_with_the_tilt_from_level():
    """Level (any heading): the level-flight variance; banked 90 deg: plus (rel |m|)^2 times the squared chord
    2 (1 - cos 90 deg) = 2; inverted: times 4."""
    model = model_for("paper9")
    m2 = float(M_N @ M_N)
    for heading in (0.0, 1.0, 2.5):
        q = quat_from_euler(Euler(np.float64(0.0), np.float64(0.0), np.float64(heading)))
        assert ekf.mag_variance(q, M_N, model) == pytest.approx(model.r_mag, rel=1e-12)
    for roll, chord2 in ((np.pi / 2, 2.0), (np.pi, 4.0)):
        q = quat_from_euler(Euler(np.float64(roll), np.float64(0.0), np.float64(0.3)))
        assert ekf.mag_variance(q, M_N, model) == pytest.approx(model.r_mag + model.r_mag_tilt * m2 * chord2, rel=1e-9)
    assert model.r_mag_tilt > 0.0 and model.r_mag_tilt * m2 * 2.0 > model.r_mag  # it matters in a bank


def test_scale_factor_noise_grows_coherently_over_a_maneuver():
    """Ten intervals of the same rotation: with the leaky accumulation the variance grows like (sf Theta)^2,
    about ten times the incoherent sum of (sf theta)^2."""
    model = model_for("paper9")
    C = dcm_from_quat(Q0)
    run = np.zeros(3)
    total = np.zeros((ekf.N_STATES, ekf.N_STATES))
    phi, omega = np.array([0.1, 0.0, 0.0]), np.array([2.5, 0.0, 0.0])  # a 143 deg/s roll
    w = ekf.sf_weighted_angle(phi, omega, model)
    sf_roll = np.hypot(model.sf, model.sf_nl * 2.5 / model.rate_range)  # the unmodelled scale factor at that rate
    np.testing.assert_allclose(w, [0.1 * sf_roll, 0.0, 0.0])
    assert model.sf < sf_roll < np.hypot(model.sf, model.sf_nl)  # between the rate-free part and full scale
    for _ in range(10):
        iv = Interval(0.04, C * 0.04, w, np.zeros(3), np.zeros(3), 0.0, run)
        total += ekf.process_noise(iv, C, model)
        run = ekf.next_rot_run(run, iv.rot_sf_b, iv.T, model)
    sf_var = total[:3, :3] - np.eye(3) * model.q_arw * 0.4
    coherent = (sf_roll * 1.0) ** 2
    np.testing.assert_allclose(np.trace(sf_var), coherent, rtol=0.02)


def test_scale_factor_noise_of_a_roll_and_back_does_not_add_up():
    """The unmodelled scale-factor error changes sign with the rotation: five intervals of a roll to the left
    and five back add the variance of the first roll alone (the clip keeps the second half at zero, it never
    lowers the variance), where two rolls the same way add four times as much."""
    model = model_for("paper9")
    C = dcm_from_quat(Q0)
    phi, omega = np.array([0.1, 0.0, 0.0]), np.array([2.5, 0.0, 0.0])

    def total(signs):
        run, tot = np.zeros(3), np.zeros((ekf.N_STATES, ekf.N_STATES))
        for s in signs:
            w = ekf.sf_weighted_angle(s * phi, s * omega, model)
            iv = Interval(0.04, C * 0.04, w, np.zeros(3), np.zeros(3), 0.0, run)
            q = ekf.process_noise(iv, C, model)
            assert np.all(np.linalg.eigvalsh(q[:3, :3]) >= -1e-30)  # positive semi-definite
            tot += q
            run = ekf.next_rot_run(run, iv.rot_sf_b, iv.T, model)
        return np.trace(tot[:3, :3]) - 3 * model.q_arw * 0.04 * len(signs)

    one_way = total([1] * 5)
    back = total([1] * 5 + [-1] * 5)
    same = total([1] * 10)
    np.testing.assert_allclose(back, one_way, rtol=1e-9)
    np.testing.assert_allclose(same, 4.0 * one_way, rtol=0.02)


def test_attitude_floor_raises_only_small_variances():
    model = model_for("paper9")
    P = np.eye(ekf.N_STATES) * 1e-12
    P[2, 2] = 1.0
    out = ekf.attitude_floor(P, model)
    assert out[0, 0] == model.tilt_floor and out[1, 1] == model.tilt_floor and out[2, 2] == 1.0
    np.testing.assert_array_equal(out[3:, 3:], P[3:, 3:])
    assert model.tilt_floor > 0 and model.heading_floor > 0


def test_tilt_floor_holds_in_every_horizontal_direction():
    """A correlated horizontal block whose diagonal is above the floor but whose smaller eigenvalue is below
    it (a level turn's): the floor lifts that eigenvalue to the floor and leaves the other, and the rest of
    ``P``; the kernels' closed form (scalar_ops.tilt_floor_2x2) gives the same matrix."""
    model = model_for("paper9")
    f = model.tilt_floor
    rng = np.random.default_rng(7)
    for case in range(200):
        A = rng.normal(size=(ekf.N_STATES, ekf.N_STATES)) * np.sqrt(f) * rng.uniform(0.2, 2.0)
        P = A @ A.T / ekf.N_STATES
        if case == 0:  # diagonal above the floor, one direction below it
            P[:2, :2] = f * np.array([[1.5, 1.2], [1.2, 1.5]])
        lam = np.linalg.eigvalsh(P[:2, :2])
        out = ekf.attitude_floor(P, model)
        lam_out = np.linalg.eigvalsh(out[:2, :2])
        np.testing.assert_allclose(lam_out, np.maximum(lam, f), rtol=1e-9)
        assert np.all(np.linalg.eigvalsh(out - P) > -1e-12 * f)  # a positive semi-definite raise
        rest = np.ones(P.shape, bool)
        rest[:2, :2] = rest[2, 2] = False
        np.testing.assert_array_equal(out[rest], P[rest])
        a, b, c = tilt_floor_2x2(P[0, 0], P[0, 1], P[1, 1], f)
        np.testing.assert_allclose([a, b, c], [out[0, 0], out[0, 1], out[1, 1]], rtol=1e-9, atol=1e-12 * f)


def test_airspeed_columns_of_the_accel_jacobian_match_finite_difference():
    """``d a_bar / dV = omega x u + u_dot`` and ``d a_bar / dVd = u`` (ahrs.strapdown.mean_accel_b, eq. 3)."""
    from ahrs.strapdown import flow_direction, mean_accel_b

    C0 = dcm_from_quat(Q0)
    w, w_ie = np.array([0.3, -0.5, 0.2]), np.array([5e-5, 0.0, -5e-5])
    u, u_dot = flow_direction(0.08, -0.02), np.array([0.0, 0.01, -0.03])
    v_n = np.array([200.0, 50.0, -10.0])
    V, Vd, h = 240.0, 3.0, 1e-3
    def a_bar(V, Vd):
        return mean_accel_b(C0, w, w_ie, V, Vd, u, u_dot, v_n)

    dV = (a_bar(V + h, Vd) - a_bar(V - h, Vd)) / (2 * h)
    dVd = (a_bar(V, Vd + h) - a_bar(V, Vd - h)) / (2 * h)
    np.testing.assert_allclose(dV, np.cross(w, u) + u_dot, atol=1e-9)
    np.testing.assert_allclose(dVd, u, atol=1e-9)


def test_airspeed_transition_and_jerk_noise_match_their_integrals():
    """``Phi[V, Vd] = T``; Q of white jerk (PSD q) is ``int_0^T Phi(s) G G^T Phi(s)^T ds`` with ``G = (0, 1)``."""
    model = model_for("paper9_sf")
    assert model.use_air_states
    T, sj = 0.04, 2.0
    iv = Interval(T, np.zeros((3, 3)), np.zeros(3), np.zeros(3), np.zeros(3), 0.0, None, None, sj)
    Phi = ekf.transition(iv, model)
    assert Phi[12, 13] == T and Phi[12, 12] == 1.0 and Phi[13, 13] == 1.0
    s = np.linspace(0.0, T, 2001)
    g = np.stack([s, np.ones_like(s)])  # Phi(s) G
    Q_num = np.trapezoid(g[:, None, :] * g[None, :, :], s, axis=-1) * sj**2 * model.jerk_tau
    np.testing.assert_allclose(ekf.process_noise(iv, np.eye(3), model)[12:14, 12:14], Q_num, rtol=1e-6)
    assert not np.any(ekf.transition(iv, model_for("paper9"))[12:14, 12:14] - np.eye(2))  # the paper: a tracker


def test_tas_update_corrects_the_airspeed_at_the_sample_time():
    """TAS measured ``to_end`` before the interval end through a ``lag``: ``H = [.., 1, -(to_end + lag)]``.
    With exact (V, Vd) truth and a huge prior the update recovers V at the interval end from that sample."""
    model = model_for("paper9_sf", EkfSettings(tas_lag_s=0.1, tas_noise_mps=0.003))
    n = ekf.N_STATES
    P = np.eye(n) * 1e-8
    P[12, 12], P[13, 13] = 100.0, 1e-12  # V unknown, Vd known
    st = EkfState(Q0, np.zeros(3), np.zeros(3), P, np.zeros(3), np.array([240.0, 4.0]))
    V_true_end, to_end = 250.0, 0.02
    tas = V_true_end - 4.0 * (to_end + 0.1)  # what the lagged sensor read at the sample time
    resid = tas - (st.air[0] - 4.0 * to_end - st.air[1] * model.tas_lag)  # nominal V at t_s, lag removed
    res = ekf.update_tas(st, resid, to_end, model)
    assert not res.rejected
    assert abs(res.state.air[0] - V_true_end) < 1e-3


def test_swing_card_folds_the_swings_leveling_error_into_the_heading_floor():
    """``tan(dip) swing_level_mg`` in quadrature with the swing's residual, once; prepare() applies it for a
    run with a card only."""
    s = EkfSettings()
    m_n = np.array([20e-6, 0.0, 20e-6])  # a 45-deg dip
    out = ekf.with_swing_card(s, m_n)
    expected = np.hypot(s.heading_floor_deg, np.degrees(s.swing_level_mg * 1e-3))
    assert out.heading_floor_deg == pytest.approx(expected) and out.swing_level_mg == 0.0
    assert ekf.with_swing_card(out, m_n).heading_floor_deg == pytest.approx(expected)
    steep = ekf.with_swing_card(s, np.array([10e-6, 0.0, 40e-6])).heading_floor_deg
    assert steep == pytest.approx(np.hypot(s.heading_floor_deg, np.degrees(4.0 * s.swing_level_mg * 1e-3)))


def _card_frame_residual(q_nb, m_n, mu_b):
    """The heading residual of a card whose frame is the IMU's turned by ``mu_b`` (body, rad, exact rotation):
    it returns the field in that frame, ``C_Sn m_n`` with ``C_nS = C_nb exp([mu x])``."""
    C_nS = dcm_from_quat(quat_mul(q_nb, quat_from_rotvec(mu_b)))
    return ekf.heading_residual(q_nb, C_nS.T @ m_n, m_n)


def _card_frame_field(q_nb, m_n, mu_b):
    """The vector residual of that card: ``C_Sn m_n - C_bn m_n``."""
    C_nS = dcm_from_quat(quat_mul(q_nb, quat_from_rotvec(mu_b)))
    return C_nS.T @ m_n - dcm_from_quat(q_nb).T @ m_n


def test_card_frame_columns_match_finite_difference():
    """d r / d (beta_x, beta_y, delta_z): the card frame's rotation mu_b = (beta_x, beta_y, delta_z) seen by the
    heading residual and by the vector residual, against central differences; delta_x, delta_y are not seen."""
    for euler in (Euler(0.4, -0.3, 2.0), Euler(3.0, 0.2, -1.0), Euler(1.2, 0.9, 0.5)):
        q = quat_from_euler(euler)
        H = ekf.heading_jacobian(M_N, q)
        h = 1e-7
        for col, axis in ((20, 0), (21, 1), (19, 2)):
            e = np.zeros(3)
            e[axis] = h
            fd = (_card_frame_residual(q, M_N, e) - _card_frame_residual(q, M_N, -e)) / (2 * h)
            assert H[0, col] == pytest.approx(fd, abs=1e-6)
        assert H[0, 17] == 0.0 and H[0, 18] == 0.0
        Hv = ekf.mag_jacobian(q, M_N)
        for col, axis in ((20, 0), (21, 1), (19, 2)):
            e = np.zeros(3)
            e[axis] = h
            fd = (_card_frame_field(q, M_N, e) - _card_frame_field(q, M_N, -e)) / (2 * h)
            np.testing.assert_allclose(Hv[:, col], fd, atol=1e-12)


def test_output_covariance_is_that_of_the_airframe_error():
    """``eps - C_nb ddelta`` over samples of a random covariance equals ``A P A^T``."""
    st = _random_state()
    P_out = ekf.output_covariance(st.P, st.q_nb)
    x = RNG.multivariate_normal(np.zeros(ekf.N_STATES), st.P, size=200000)
    e = x[:, :3] - x[:, ekf.I_MIS] @ dcm_from_quat(st.q_nb).T
    np.testing.assert_allclose(P_out, np.cov(e.T), rtol=0.03, atol=3e-7)
    assert np.all(np.linalg.eigvalsh(P_out) > 0.0)


def test_leveling_sensitivity_matches_the_alignment():
    """J = d eps / d ba against the alignment itself: the attitude error an added accelerometer bias gives
    :func:`ahrs.alignment.align` (leveling and magnetic heading), by central differences."""
    from ahrs.alignment import align
    n, dt, g = 200, 0.005, 9.8
    q_true = quat_from_euler(Euler(0.1, -0.05, 0.7))
    C = dcm_from_quat(q_true)
    f_b = -C.T @ np.array([0.0, 0.0, g])
    m_b = np.tile(C.T @ M_N, (n, 1))
    s = EkfSettings()

    def eps_of(ba):
        dv = np.tile((f_b + ba) * dt, (n, 1))
        al = align(np.zeros((n, 3)), dv, np.full(n, dt), m_b, np.zeros((n, 3)), M_N, g, s, np.eye(3) * 1e-6)
        d = quat_mul(al.q_nb, np.array([q_true[0], -q_true[1], -q_true[2], -q_true[3]]))  # C_est C_true^T
        return 2.0 * d[1:] * np.sign(d[0])
    J = ekf.leveling_sensitivity(q_true, M_N, g)
    h = 1e-4
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        np.testing.assert_allclose((eps_of(e) - eps_of(-e)) / (2 * h), J[:, i], atol=2e-5)
    assert np.any(np.abs(J[2]) > 1e-3)  # the heading follows the tilt through the dip
    assert not np.any(ekf.leveling_sensitivity(q_true, M_N, g, heading_from_mag=False)[2])


def test_initial_state_carries_the_alignment_correlations():
    """paper9_sf_ba's start: the bias's share of the leveled tilt, the heading's of the card frame, and the
    swing's leveling error correlated with the bias through the shared room-temperature part."""
    s = EkfSettings()
    model = model_for("paper9_sf_ba", s)
    J = ekf.leveling_sensitivity(Q0, M_N, 9.8)
    P0 = np.diag([1e-8, 1e-8, 1e-6])
    st = ekf.initial_state(Q0, P0, s, model, leveling=J, mis_sigma=np.radians(0.03), m_n=M_N, swing_card=True)
    P = st.P
    assert np.all(np.linalg.eigvalsh(P) > -1e-18)
    P_ba = P[ekf.I_ABIAS, ekf.I_ABIAS]
    room = s.accel_bias_room_mg * 1e-3 * ekf.G0
    L = np.array([[0.0, -1.0 / ekf.G0, 0.0], [1.0 / ekf.G0, 0.0, 0.0]])
    G = ekf.heading_jacobian(M_N)[0, :3] @ dcm_from_quat(Q0)  # d eps_D / d mu at the alignment
    expected = J @ P_ba
    expected[2] += G[:2] @ (L * room**2)  # the heading also follows the card's leveling, which shares the room bias
    np.testing.assert_allclose(P[ekf.I_EPS, ekf.I_ABIAS], expected, rtol=1e-12)
    np.testing.assert_allclose(P[ekf.I_LEV, ekf.I_ABIAS], L * room**2, rtol=1e-12)
    lev = (s.accel_bias_room_mg**2 + s.swing_level_mg**2) * 1e-6
    np.testing.assert_allclose(np.diag(P)[ekf.I_LEV], lev, rtol=1e-12)
    # the alignment zeroed the heading residual: H (eps - C mu) = 0 for the parts that mu drives
    assert P[2, 19] == pytest.approx(G[2] * np.radians(0.03) ** 2, rel=1e-9)
    # without the states nothing of this: the paper9_sf start is the alignment's covariance
    st0 = ekf.initial_state(Q0, P0, s, model_for("paper9_sf", s), leveling=J, mis_sigma=0.01, m_n=M_N, swing_card=True)
    np.testing.assert_array_equal(st0.P[:3, :3], P0)
    assert not np.any(st0.P[14:]) and not np.any(st0.P[:, 14:])
