"""IMU synthesis: exact increments, quantization, static reading, saturation, lever arm, dynamics, draws."""

from __future__ import annotations

import dataclasses
import datetime as dt

import numpy as np
import pytest
from test_sensors_truthgen import angle_between, consistent_truth, static_truth, strapdown_nav

from ahrs import earth
from ahrs.rotations import dcm_from_quat, quat_from_rotvec
from sensors import imu
from sensors.spec import AccelSpec, GyroSpec, SensorSpec, TemperatureSpec, ideal_spec
from sensors.synthesize import SynthesisError, synthesize

DATE = dt.date(2025, 6, 1)
DEG = np.pi / 180.0
MAX_ATT_ERR = 0.005 * DEG


def run(truth, spec, seed=0):
    return synthesize(truth, spec, DATE, np.random.default_rng(seed))


def with_gyro(spec: SensorSpec, **kw) -> SensorSpec:
    return spec.model_copy(update={"gyro": spec.gyro.model_copy(update=kw)})


def with_accel(spec: SensorSpec, **kw) -> SensorSpec:
    return spec.model_copy(update={"accel": spec.accel.model_copy(update=kw)})


@pytest.fixture(scope="module")
def sortie():
    """A 30-minute analytic fighter sortie at 800 Hz (continuous rolling, +-70 deg pitch, coning)."""
    return consistent_truth(duration_s=1800.0)


@pytest.mark.slow
@pytest.mark.parametrize("increments", ["rotvec", "raw"])
def test_error_free_increments_reproduce_attitude_over_a_sortie(sortie, increments):
    log, _ = run(sortie, ideal_spec(increments=increments))
    q = strapdown_nav(sortie, log.dtheta_b, 4, coning=(increments == "raw"))
    err = angle_between(q, sortie.q_nb[4::4][: len(q)])
    assert len(q) == 1800 * 200
    assert np.max(err) < MAX_ATT_ERR


@pytest.mark.slow
def test_quantized_increments_sum_to_ideal_within_one_quantum(sortie):
    spec = ideal_spec()
    spec = with_accel(with_gyro(spec, quantum_arcsec=0.2), quantum_mps=1e-4)
    ideal, _ = run(sortie, ideal_spec())
    quant, rz = run(sortie, spec)
    qg, qa = rz.gyro.quantum, rz.accel.quantum
    assert qg == pytest.approx(0.2 / 3600 * DEG) and qa == 1e-4
    # every row is a whole number of pulses, and the running sums never drift by a quantum
    assert np.allclose(quant.dtheta_b / qg, np.round(quant.dtheta_b / qg), atol=1e-6)
    # in whole pulses: the counter total trails the ideal integral by [0, 1) pulse at every row
    # (1e-6 pulse of slack for the float rounding of sums of order 1e4)
    for out, ref, q in ((quant.dtheta_b, ideal.dtheta_b, qg), (quant.dv_b, ideal.dv_b, qa)):
        lag = np.cumsum(ref, 0) / q - np.cumsum(np.round(out / q), 0)
        assert lag.min() > -1e-6 and lag.max() < 1.0 + 1e-6
    assert np.abs(quant.dtheta_b - ideal.dtheta_b).max() > 0.5 * qg  # quantization did act
    # the default increments are raw (pulse counters): the strapdown needs the coning correction for them
    q = strapdown_nav(sortie, quant.dtheta_b, 4, coning=(spec.increments == "raw"))
    assert np.max(angle_between(q, sortie.q_nb[4::4][: len(q)])) < MAX_ATT_ERR


def _fine_dv(truth, k0, k1, sub=200):
    """Reference: integral of C_{b(t0) b(t)} f dt by brute-force sub-division of each truth step."""
    q = np.array([1.0, 0, 0, 0])
    dv = np.zeros(3)
    dt = truth.dt / sub
    for j in range(k0, k1):
        w, f = truth.omega_ib_b[j], truth.f_b[j]
        dq = quat_from_rotvec(w * dt)
        dqh = quat_from_rotvec(w * dt / 2)
        for _ in range(sub):
            qm = _qmul(q, dqh)  # midpoint rule on each tiny piece
            dv += dcm_from_quat(qm) @ f * dt
            q = _qmul(q, dq)
    return dv


def _qmul(p, q):
    from ahrs.rotations import quat_mul

    return quat_mul(p, q)


def test_velocity_increment_is_sculling_exact_in_start_frame():
    tr = consistent_truth(duration_s=0.05, coning_deg=2.0, coning_hz=10.0, roll_rate_deg_s=250.0)
    spec = ideal_spec(increments="rotvec",
                      installation=ideal_spec().installation.model_copy(update={"imu_lever_arm_m": (0.0, 0.0, 0.0)}))
    log, _ = run(tr, spec)
    for k in (0, 3, 7):
        ref = _fine_dv(tr, 4 * k, 4 * k + 4)
        assert np.allclose(log.dv_b[k], ref, rtol=0, atol=1e-9 * np.linalg.norm(ref) + 1e-12)
    raw, _ = run(tr, spec.model_copy(update={"increments": "raw"}))
    k = 5
    assert np.allclose(raw.dv_b[k], tr.f_b[4 * k: 4 * k + 4].sum(0) * tr.dt, atol=1e-13)
    assert np.allclose(raw.dtheta_b[k], tr.omega_ib_b[4 * k: 4 * k + 4].sum(0) * tr.dt, atol=1e-15)
    # rotation + sculling terms are present: raw and start-frame increments differ
    assert np.abs(raw.dv_b - log.dv_b).max() > 1e-4


def test_static_level_imu_reads_minus_g_and_earth_rate():
    lat = 52.0
    tr = static_truth(60.0, 800.0, lat_deg=lat, heading_deg=30.0)
    g = earth.gravity_magnitude(lat * DEG, 100.0)
    spec = ideal_spec(increments="rotvec")
    log, _ = run(tr, spec)
    rate = log.dtheta_b / np.diff(np.concatenate([[0.0], log.t_s]))[:, None]
    w_b = dcm_from_quat(tr.q_nb[0]).T @ earth.earth_rate_n(np.float64(lat * DEG))
    assert np.allclose(rate, w_b, atol=1e-12)
    # start-of-interval frame: f dt plus the rotation term (w x f) dt^2 / 2 of the Earth's rate
    r = np.array(spec.installation.imu_lever_arm_m)
    f = np.array([0.0, 0.0, -g]) + np.cross(w_b, np.cross(w_b, r))
    assert np.allclose(log.dv_b, f * 0.005 + np.cross(w_b, f) * 0.005**2 / 2, atol=1e-13)
    raw, _ = run(tr, ideal_spec(increments="raw"))
    assert np.allclose(raw.dv_b / 0.005, f, atol=1e-7)  # Earth-rate centripetal at the lever arm: 3e-8
    # with every table 1/2 error the mean still reads -g and Earth rate, within the bias budget
    log, rz = run(tr, SensorSpec(), seed=4)
    mean_rate = log.dtheta_b.sum(0) / (log.t_s[-1])
    assert np.all(np.abs(mean_rate - w_b) < 5 * 1.6 * DEG / 3600 + 0.02 * np.abs(w_b).max())
    mean_f = log.dv_b.sum(0) / log.t_s[-1]
    assert np.all(np.abs(mean_f - np.array([0.0, 0.0, -g])) < 5 * 0.8e-3 * earth.G0 + 5e-3 * g)


def test_realized_errors_explain_the_static_output():
    """Log minus (T w + recorded bias) dt leaves only white noise of the configured ARW / VRW."""
    tr = static_truth(600.0, 200.0, lat_deg=40.0)
    spec = SensorSpec(temperature=TemperatureSpec(start_c=10.0, final_c=50.0, tau_s=200.0))
    spec = with_gyro(with_accel(spec, quantum_mps=0.0), quantum_arcsec=0.0)
    log, rz = run(tr, spec, seed=11)
    dt_k = np.diff(np.concatenate([[0.0], rz.series.sample_time_s]))[:, None]
    f_imu = tr.f_b[0]  # static: no lever-arm term
    expect_g = (rz.gyro.T @ tr.omega_ib_b[0] + rz.gyro.g_sensitivity @ f_imu)[None, :] * dt_k
    expect_g = expect_g * (1 + rz.gyro.nonlinearity * np.abs(rz.gyro.T @ tr.omega_ib_b[0]) / rz.gyro.range)
    res_g = log.dtheta_b - expect_g - rz.series.gyro_bias_s * dt_k
    arw = spec.gyro.arw_deg_rthr * DEG / 60.0
    assert abs(res_g.mean()) < 5 * arw * np.sqrt(0.005) / np.sqrt(res_g.size)
    assert np.std(res_g) == pytest.approx(arw * np.sqrt(0.005), rel=0.03)
    fs = rz.accel.T @ f_imu
    fs = fs + rz.accel.nonlinearity * fs**2 / rz.accel.range
    res_a = log.dv_b - fs * dt_k - rz.series.accel_bias_s * dt_k
    vrw = spec.accel.vrw_mps_rthr / 60.0
    assert np.std(res_a) == pytest.approx(vrw * np.sqrt(0.005), rel=0.03)
    # the bias series is the recorded constant + temperature parts plus bias instability and random walk
    d_t = (rz.series.temp_true_c - spec.temperature.ref_c)[:, None]
    det = rz.gyro.bias_room + rz.gyro.bias_turn_on + rz.gyro.temp_c1 * d_t + rz.gyro.temp_c2 * d_t**2
    stoch = rz.series.gyro_bias_s - det
    assert np.std(stoch) < 3 * spec.gyro.bias_instability_deg_hr * DEG / 3600 + spec.gyro.rrw_deg_hr_rthr * DEG / 3600
    assert np.ptp(det, axis=0).max() > 0  # the warm-up moved the bias


def _ramp_truth(kind: str, peak: float, seconds: float = 2.0, hz: float = 800.0):
    tr = static_truth(seconds, hz)
    n = len(tr)
    x = np.linspace(0.0, peak, n)
    omega = np.zeros((n, 3))
    f = np.zeros((n, 3))
    f[:, 2] = -earth.G0
    if kind == "gyro":
        omega[:, 1] = x
    else:
        f[:, 0] = x
    return dataclasses.replace(tr, omega_ib_b=omega, f_b=f, omega_dot_ib_b=np.zeros((n, 3)))


def test_gyro_saturates_and_flags_exactly_at_table1_range():
    assert GyroSpec().range_deg_s == 300.0
    tr = _ramp_truth("gyro", 400.0 * DEG)
    spec = ideal_spec(installation=ideal_spec().installation.model_copy(update={"imu_lever_arm_m": (0, 0, 0)}))
    log, rz = run(tr, spec)
    rate = log.dtheta_b[:, 1] / 0.005
    sub_max = tr.omega_ib_b[:-1, 1].reshape(-1, 4).max(1)[: len(log)]
    assert np.array_equal(rz.series.gyro_overrange[:, 1], sub_max > 300.0 * DEG)
    assert np.array_equal(rz.overrange & 2 > 0, sub_max > 300.0 * DEG)
    assert rate.max() <= 300.0 * DEG * (1 + 1e-12) and rate.max() > 299.99 * DEG
    assert not rz.series.gyro_overrange[:, [0, 2]].any() and not rz.series.accel_overrange.any()


def test_accelerometer_saturates_and_flags_exactly_at_table2_range():
    assert AccelSpec().range_g == 35.0
    tr = _ramp_truth("accel", 40.0 * earth.G0)
    spec = ideal_spec(installation=ideal_spec().installation.model_copy(update={"imu_lever_arm_m": (0, 0, 0)}))
    log, rz = run(tr, spec)
    sub_max = tr.f_b[:-1, 0].reshape(-1, 4).max(1)[: len(log)]
    assert np.array_equal(rz.series.accel_overrange[:, 0], sub_max > 35.0 * earth.G0)
    assert np.array_equal(rz.overrange & 8 > 0, sub_max > 35.0 * earth.G0)
    assert (log.dv_b[:, 0] / 0.005).max() <= 35.0 * earth.G0 * (1 + 1e-12)


def test_accelerometer_lever_arm_adds_centripetal_and_tangential_terms():
    tr = static_truth(1.0, 800.0)
    n = len(tr)
    w = np.zeros((n, 3))
    w[:, 2] = 2.0  # yaw at 2 rad/s
    wd = np.zeros((n, 3))
    wd[:, 2] = 3.0  # and accelerating (held constant in the truth's omega_dot only)
    f = np.zeros((n, 3))
    tr = dataclasses.replace(tr, omega_ib_b=w, omega_dot_ib_b=wd, f_b=f)
    r = (5.0, 0.0, 0.0)
    inst = ideal_spec().installation.model_copy(update={"imu_lever_arm_m": r})
    log, _ = run(tr, ideal_spec(increments="raw", installation=inst))
    expect = (np.cross(wd[0], r) + np.cross(w[0], np.cross(w[0], r))) * 0.005  # (-20, 15, 0) m/s^2
    assert np.allclose(log.dv_b, expect, atol=1e-12)


def test_bandwidth_attenuates_and_lags_a_fast_oscillation():
    hz = 4000.0
    tr = static_truth(1.0, hz)
    n = len(tr)
    t = tr.t_s
    f0 = 100.0
    w = np.zeros((n, 3))
    w[:, 0] = 0.5 * np.sin(2 * np.pi * f0 * t)
    tr = dataclasses.replace(tr, omega_ib_b=w, omega_dot_ib_b=np.zeros((n, 3)), f_b=np.zeros((n, 3)))
    base = ideal_spec(imu_rate_hz=hz)
    spec = with_gyro(base, bandwidth_hz=150.0)
    out, _ = run(tr, spec)
    ref, _ = run(tr, base)
    # steady-state amplitude ratio of a first-order low-pass at f0
    a_out = np.std(out.dtheta_b[n // 2:, 0])
    a_ref = np.std(ref.dtheta_b[n // 2:, 0])
    assert a_out / a_ref == pytest.approx(1 / np.sqrt(1 + (f0 / 150.0) ** 2), rel=0.01)
    # the total angle is preserved (no pulse lost in the dynamics beyond the lag state)
    assert abs(out.dtheta_b[:, 0].sum() - ref.dtheta_b[:, 0].sum()) < 0.5 / (2 * np.pi * 150.0)


def test_sample_time_jitter_moves_interval_ends_but_loses_nothing():
    tr = static_truth(2.0, 800.0)
    n = len(tr)
    w = np.zeros((n, 3))
    w[:, 0] = 1.0
    tr = dataclasses.replace(tr, omega_ib_b=w, f_b=np.zeros((n, 3)), omega_dot_ib_b=np.zeros((n, 3)))
    spec = ideal_spec().model_copy(update={"jitter_s": 2e-5})
    log, rz = run(tr, spec, seed=5)
    tau = rz.series.sample_time_s
    assert np.std(tau - log.t_s) == pytest.approx(2e-5, rel=0.15)
    assert np.allclose(log.dtheta_b[:, 0], np.diff(np.concatenate([[0.0], tau])) * 1.0, atol=1e-14)
    assert log.dtheta_b[:, 0].sum() == pytest.approx(tau[-1], abs=1e-12)


def test_scale_factor_nonlinearity_follows_rate_squared():
    tr = static_truth(1.0, 800.0)
    n = len(tr)
    outs = []
    for rate in (50.0 * DEG, 250.0 * DEG):
        w = np.zeros((n, 3))
        w[:] = rate
        tri = dataclasses.replace(tr, omega_ib_b=w, f_b=np.zeros((n, 3)), omega_dot_ib_b=np.zeros((n, 3)))
        log, rz = run(tri, with_gyro(ideal_spec(), sf_nonlinearity_ppm=200.0), seed=2)
        rel = log.dtheta_b.mean(0) / (rate * 0.005) - 1.0
        outs.append(rel)
        assert np.allclose(rel, rz.gyro.nonlinearity * rate / rz.gyro.range, rtol=1e-6, atol=1e-12)
    assert np.all(np.abs(outs[1]) > 4.9 * np.abs(outs[0]))


def test_draws_follow_the_table_one_sigmas():
    """Over many runs the per-axis draws have the one-sigmas of tables 1/2 (every row named and used)."""
    tr = static_truth(0.05, 800.0)
    spec = SensorSpec()
    rs = [run(tr, spec, seed=s)[1] for s in range(300)]

    def sd(get):
        return np.std(np.concatenate([get(r) for r in rs]))

    assert sd(lambda r: r.gyro.bias_room) == pytest.approx(0.5 * DEG / 3600, rel=0.1)
    assert sd(lambda r: r.gyro.bias_turn_on) == pytest.approx(0.5 * DEG / 3600, rel=0.1)
    assert sd(lambda r: r.gyro.scale_factor) == pytest.approx(200e-6, rel=0.1)
    assert sd(lambda r: r.gyro.nonlinearity) == pytest.approx(200e-6, rel=0.1)
    assert sd(lambda r: r.accel.bias_room) == pytest.approx(0.3e-3 * earth.G0, rel=0.1)
    assert sd(lambda r: r.accel.bias_turn_on) == pytest.approx(0.5e-3 * earth.G0, rel=0.1)
    assert sd(lambda r: r.accel.scale_factor) == pytest.approx(300e-6, rel=0.1)
    # full-temperature-range bias: room part plus temperature residual at the range ends = 1.2 deg/h
    for temp in (-40.0, 70.0):
        d = temp - 25.0
        tot = np.concatenate([r.gyro.bias_room + r.gyro.temp_c1 * d + r.gyro.temp_c2 * d * d for r in rs])
        if temp == -40.0:
            assert np.std(tot) == pytest.approx(1.2 * DEG / 3600, rel=0.1)
        acc = np.concatenate([r.accel.temp_c1 * d + r.accel.temp_c2 * d * d for r in rs])
        assert np.std(acc) < 0.5e-3 * earth.G0 * 1.15
    mis = np.concatenate([r.gyro.nonorthogonality[~np.eye(3, dtype=bool)] for r in rs])
    assert np.std(mis) == pytest.approx(0.1e-3, rel=0.1)


def test_filter_bias_priors_match_what_the_sensors_inject():
    """What the filter assumes at turn-on (ahrs.ekf.gyro_bias_sigma_deg_hr / accel_bias_sigma_mg, from the
    log's temperatures) against the turn-on bias the sensors draw at that temperature, 300 runs: the prior
    covers the draws (to the 300 runs' sampling, 8 %) and is at most 1.25 times their one-sigma (the
    temperature term is taken linear where the sensors' is quadratic).  Without temperatures the prior is the
    worst case of the range."""
    from ahrs.ekf import EkfSettings, accel_bias_sigma_mg, gyro_bias_sigma_deg_hr

    tr = static_truth(0.05, 800.0)
    rs = [run(tr, SensorSpec(), seed=s)[1] for s in range(300)]
    settings = EkfSettings()
    for temp in (25.0, 20.0, 44.0, -40.0):
        d = temp - 25.0
        g = np.concatenate([r.gyro.bias_room + r.gyro.bias_turn_on + r.gyro.temp_c1 * d + r.gyro.temp_c2 * d * d
                            for r in rs])
        a = np.concatenate([r.accel.bias_room + r.accel.bias_turn_on + r.accel.temp_c1 * d + r.accel.temp_c2 * d * d
                            for r in rs])
        g_prior = gyro_bias_sigma_deg_hr(settings, np.array([20.0, temp])) * DEG / 3600
        a_prior = accel_bias_sigma_mg(settings, np.array([20.0, temp])) * 1e-3 * earth.G0
        for drawn, prior in ((np.std(g), g_prior), (np.std(a), a_prior)):
            assert 0.92 * drawn <= prior <= 1.25 * drawn, (temp, drawn, prior)
    assert gyro_bias_sigma_deg_hr(settings, None) == pytest.approx(np.hypot(0.71, 1.09))
    assert gyro_bias_sigma_deg_hr(settings, np.full(4, np.nan)) == gyro_bias_sigma_deg_hr(settings, None)


def test_uncompensated_temperature_bias_is_the_raw_sensitivity():
    tr = static_truth(0.05, 800.0)
    comp = run(tr, SensorSpec(), seed=8)[1]
    raw = run(tr, SensorSpec(temperature=TemperatureSpec(compensated=False)), seed=8)[1]
    assert np.array_equal(comp.gyro.temp_raw_c1, raw.gyro.temp_raw_c1)
    assert np.array_equal(raw.gyro.temp_c1, raw.gyro.temp_raw_c1)
    assert not np.array_equal(comp.gyro.temp_c1, raw.gyro.temp_c1)


def test_same_seed_same_output_and_different_seed_differs(sortie_short=None):
    tr = consistent_truth(duration_s=3.0, coning_deg=0.02)
    a, ra = run(tr, SensorSpec(), seed=7)
    b, rb = run(tr, SensorSpec(), seed=7)
    c, _ = run(tr, SensorSpec(), seed=8)
    for f in dataclasses.fields(a):
        assert np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=True)
    assert ra.to_dict() == rb.to_dict()
    assert not np.array_equal(a.dtheta_b, c.dtheta_b)


def test_bad_truth_or_spec_is_a_clear_error():
    tr = static_truth(1.0, 100.0)
    with pytest.raises(SynthesisError, match="imu_rate_hz"):
        run(tr, SensorSpec(imu_rate_hz=200.0))
    bad = dataclasses.replace(tr, t_s=tr.t_s * np.r_[1.0, np.ones(len(tr) - 2), 1.5])
    with pytest.raises(SynthesisError, match="uniformly"):
        run(bad, SensorSpec(imu_rate_hz=50.0))


def test_sample_bounds_are_exact_substep_edges_without_jitter():
    b = imu.sample_bounds(801, 1 / 800, 1 / 200, None)
    assert b.size == 201 and np.array_equal(b, np.arange(201) * 4.0)
