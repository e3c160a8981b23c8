"""runner.scoring on synthetic flights with injected, known errors."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation, Slerp
from scipy.stats import chi2
from synth_truth import (
    DEG,
    EST_DECIM,
    ROLL_RATE,
    _estimate_from_q,
    estimate_eps,
    estimate_euler_offset,
    estimate_times,
    make_truth,
)

from ahrs.rotations import (
    Euler,
    dcm_from_quat,
    dcm_from_rotvec,
    euler_from_quat,
    quat_from_dcm,
    quat_from_euler,
    quat_from_xyzw,
    quat_to_xyzw,
    skew,
)
from runner import scoring as S


@pytest.fixture(scope="module")
def truth():
    return make_truth()


# --------------------------------------------------------------------------- resampling


def test_slerp_matches_scipy_between_samples(truth):
    t_src = truth.t_s[:2000]
    q_src = truth.q_nb[:2000]
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(t_src[0], t_src[-1], 500))
    ours = S.slerp_quat(t_src, q_src, t)
    ref = Slerp(t_src, Rotation.from_quat(quat_to_xyzw(q_src)))(t)
    dot = np.abs(np.sum(ours * quat_from_xyzw(ref.as_quat()), axis=-1))
    np.testing.assert_allclose(dot, 1.0, atol=1e-12)


def test_slerp_exact_at_samples_and_handles_sign_flip():
    q = np.array([[1.0, 0, 0, 0], [-np.cos(0.5), 0, 0, -np.sin(0.5)]])  # second is +1 rad about z, as -q
    mid = S.slerp_quat(np.array([0.0, 1.0]), q, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(mid[0], q[0], atol=1e-15)
    np.testing.assert_allclose(np.abs(mid[2] @ q[1]), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.abs(mid[1] @ [np.cos(0.25), 0, 0, np.sin(0.25)]), 1.0, atol=1e-15)


def test_truth_at_common_clock_is_exact_for_both_methods(truth):
    t = estimate_times(truth)
    for method in ("slerp", "nearest"):
        tr = S.truth_at(truth, t, method=method)
        np.testing.assert_allclose(tr.q_nb, truth.q_nb[::EST_DECIM], atol=1e-14)
        np.testing.assert_array_equal(tr.segment, truth.segment[::EST_DECIM])
        np.testing.assert_allclose(tr.alt, truth.alt[::EST_DECIM], atol=1e-9)
        assert tr.segment_names == truth.segment_names


def test_truth_at_interpolates_between_samples(truth):
    t = truth.t_s[100:110] + 0.25 * truth.dt
    tr = S.truth_at(truth, t)
    np.testing.assert_allclose(tr.alt, 0.75 * truth.alt[100:110] + 0.25 * truth.alt[101:111], rtol=1e-12)
    near = S.truth_at(truth, t, method="nearest")
    np.testing.assert_array_equal(near.q_nb, truth.q_nb[100:110])


def test_truth_at_rejects_times_outside_truth(truth):
    with pytest.raises(ValueError, match="outside the truth span"):
        S.truth_at(truth, np.array([0.0, truth.t_s[-1] + 0.1]))
    with pytest.raises(ValueError, match="method"):
        S.truth_at(truth, truth.t_s[:3], method="cubic")


# --------------------------------------------------------------------------- error vector


def test_attitude_error_recovers_injected_eps(truth):
    rng = np.random.default_rng(1)
    n = len(estimate_times(truth))
    eps = rng.normal(scale=2.0 * DEG, size=(n, 3))
    est = estimate_eps(truth, eps)
    got = S.attitude_error_n(truth.q_nb[::EST_DECIM], est.q_nb)
    np.testing.assert_allclose(got, eps, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(
    arrays(np.float64, (4,), elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 0.1),
    arrays(np.float64, (3,), elements=st.floats(-1e-3, 1e-3)),
)
def test_attitude_error_first_order_definition(q, eps):
    """C_nb_est C_nb_true^T ~= I - [eps x] to second order, for any attitude."""
    q_true = q / np.linalg.norm(q)
    C_true = dcm_from_quat(q_true)
    C_est = (np.eye(3) - skew(eps)) @ C_true
    u, _, vt = np.linalg.svd(C_est)  # re-orthonormalize the first-order matrix
    C_est = u @ vt
    q_est = quat_from_xyzw(Rotation.from_matrix(C_est).as_quat())
    got = S.attitude_error_n(q_true[None], q_est[None])[0]
    np.testing.assert_allclose(got, eps, atol=1e-6 * max(np.linalg.norm(eps), 1e-3) + 1e-15)


def test_heading_offset_sign_convention(truth):
    """In level flight an estimate heading of truth + d gives Euler heading error +d and eps_D = -d."""
    lvl = truth.slice(0, 8001)  # 0-10 s, level
    d = 0.5 * DEG
    est = estimate_euler_offset(lvl, d_heading=d)
    _, err = S.score_run(lvl, est)
    np.testing.assert_allclose(err.heading, d, atol=1e-12)
    np.testing.assert_allclose(err.heading_eps, -d, atol=1e-9)
    np.testing.assert_allclose(err.tilt, 0.0, atol=1e-9)


def test_tilt_from_roll_and_pitch_in_level_flight(truth):
    lvl = truth.slice(0, 8001)
    est = estimate_euler_offset(lvl, d_roll=0.3 * DEG, d_pitch=0.4 * DEG)
    score, err = S.score_run(lvl, est)
    np.testing.assert_allclose(np.rad2deg(err.tilt), 0.5, rtol=1e-3)  # 3-4-5
    assert score.stats["tilt"].rms_deg == pytest.approx(0.5, rel=1e-3)


# --------------------------------------------------------------------------- table-4 statistics


def test_injected_constant_roll_error_gives_its_rms(truth):
    est = estimate_euler_offset(truth, d_roll=0.1 * DEG)
    score, err = S.score_run(truth, est)
    s = score.stats
    for key in ("rms_deg", "max_deg", "p95_deg", "mean_deg"):
        assert getattr(s["roll"], key) == pytest.approx(0.1, abs=1e-9)  # through two full rolls
    assert s["roll"].std_deg == pytest.approx(0.0, abs=1e-9)
    assert s["pitch"].rms_deg == pytest.approx(0.0, abs=1e-9)
    assert s["heading"].rms_deg == pytest.approx(0.0, abs=1e-9)
    # roll, like heading, is scored only away from gimbal lock (the synthetic pull-up passes 80 deg)
    euler_ok = np.abs(err.truth_euler.pitch) < 80 * DEG
    assert 0 < euler_ok.sum() < len(est)
    assert s["roll"].n == euler_ok.sum() and s["pitch"].n == len(est)


def test_sinusoidal_error_rms_and_percentile(truth):
    t = estimate_times(truth)
    a = 0.6 * DEG
    est = estimate_euler_offset(truth, d_pitch=a * np.sin(2 * np.pi * t / 4.0))  # whole periods in 80 s
    score, _ = S.score_run(truth, est)
    s = score.stats["pitch"]
    assert s.rms_deg == pytest.approx(0.6 / np.sqrt(2), rel=1e-3)
    assert s.max_deg == pytest.approx(0.6, rel=1e-6)
    assert s.p95_deg == pytest.approx(0.6 * np.sin(0.95 * np.pi / 2), rel=2e-3)
    assert s.mean_deg == pytest.approx(0.0, abs=1e-3)


def test_heading_wraps_across_north(truth):
    lvl = truth.slice(0, 8001)  # heading 30 deg
    est = estimate_euler_offset(lvl, d_heading=-40.0 * DEG)  # estimate at 350 deg
    score, err = S.score_run(lvl, est)
    assert np.all(euler_from_quat(est.q_nb).heading > 6.0)
    assert score.stats["heading"].rms_deg == pytest.approx(40.0, rel=1e-9)
    assert score.stats["heading"].mean_deg == pytest.approx(-40.0, rel=1e-9)


def test_heading_masked_above_pitch_limit(truth):
    t = estimate_times(truth)
    pitch = euler_from_quat(truth.q_nb[::EST_DECIM]).pitch
    high = np.abs(pitch) >= 80 * DEG
    assert high.sum() > 100  # the pull-up goes to 85 deg
    d_head = np.where(high, 20 * DEG, 0.0)  # a huge heading error only near the vertical
    est = estimate_euler_offset(truth, d_heading=d_head)
    score, err = S.score_run(truth, est)
    assert np.all(np.isnan(err.heading[high]))
    assert score.stats["heading"].n == int((~high).sum())
    assert score.stats["heading"].max_deg < 1e-6
    # the singularity-free heading error does see it
    assert score.stats["heading_eps"].max_deg > 5.0
    assert len(t) == len(err)


# --------------------------------------------------------------------------- segments and recovery


def test_per_segment_stats(truth):
    t = estimate_times(truth)
    seg = truth.segment[::EST_DECIM]
    d_roll = np.select([seg == 1, seg == 2], [0.2 * DEG, 0.3 * DEG], 0.05 * DEG)
    est = estimate_euler_offset(truth, d_roll=d_roll)
    score, err = S.score_run(truth, est)
    names = [s.name for s in score.segments]
    assert names == ["level", "roll", "turn", "pullup", "level"]
    want = {0: 0.05, 1: 0.2, 2: 0.3, 3: 0.05, 4: 0.05}
    for s in score.segments:
        assert s.stats["roll"].rms_deg == pytest.approx(want[s.index], abs=1e-9)
    turn = score.segments[2]
    assert turn.t_start_s == pytest.approx(20.0) and turn.t_end_s == pytest.approx(50.0 - 0.005)
    assert len(t) == sum(s.stats["pitch"].n for s in score.segments)
    assert np.sum(np.abs(err.truth_euler.pitch) < 80 * DEG) == sum(s.stats["roll"].n for s in score.segments)


def test_recovery_time_of_an_exponential_decay(truth):
    t = estimate_times(truth)
    tau = 2.0
    e0 = 1.0 * DEG
    e_n = np.where(t < 50.0, np.where(t >= 20.0, e0, 0.0), e0 * np.exp(-(t - 50.0) / tau))
    eps = np.column_stack([e_n, np.zeros_like(t), np.zeros_like(t)])
    est = estimate_eps(truth, eps)
    cfg = S.ScoreConfig(recover_tilt=0.1 * DEG, recover_hold_s=3.0)
    score, _ = S.score_run(truth, est, cfg)
    rec = {r.index: r for r in score.recovery}
    assert sorted(rec) == [0, 1, 2, 3]
    # after the turn (ends 50 s): e0 exp(-t/tau) < 0.1 e0 after tau ln 10
    assert rec[2].tilt_s == pytest.approx(tau * np.log(10.0), abs=0.006)
    assert rec[0].tilt_s == 0.0  # level ends at 10 s, the error only starts at 20 s
    # after "roll" (ends 20 s) the error jumps to 1 deg and only decays after 50 s
    assert rec[1].tilt_s == pytest.approx(30.0 + tau * np.log(10.0), abs=0.006)
    assert rec[3].tilt_s == 0.0  # after the pull-up (60 s) it is already small
    assert all(r.heading_s == 0.0 for r in score.recovery)


def test_recovery_inf_when_never_recovered(truth):
    t = estimate_times(truth)
    eps = np.column_stack([np.where(t > 55.0, 1.0 * DEG, 0.0), np.zeros_like(t), np.zeros_like(t)])
    score, _ = S.score_run(truth, estimate_eps(truth, eps))
    d = score.to_dict()
    assert score.recovery[3].tilt_s == np.inf
    assert d["recovery"][3]["tilt_s"] == "Infinity"  # "never", apart from null (not applicable)
    assert score.flat()["recover_tilt_max_s"] == np.inf
    assert S.to_jsonable(score.flat())["recover_tilt_max_s"] == "Infinity"
    back = json.loads(json.dumps(d, allow_nan=False))
    assert back["recovery"][3]["tilt_s"] == "Infinity"
    # an exact file (the seed files) gives every value back, and a string of the data stays a string
    row = {"a": float("nan"), "b": [-np.inf, np.inf, 1.5], "label": "NaN", "kinds": ["Infinity", "loop"]}
    exact = json.loads(json.dumps(S.to_jsonable(row, exact=True), allow_nan=False))
    assert exact["a"] == {"$float": "NaN"} and exact["label"] == "NaN"
    again = S.from_jsonable(exact)
    assert math.isnan(again["a"]) and again["b"] == [-np.inf, np.inf, 1.5]
    assert again["label"] == "NaN" and again["kinds"] == ["Infinity", "loop"]


# --------------------------------------------------------------------------- NEES


def test_nees_bounds_match_chi2():
    lo, hi = S.nees_bounds(1)
    assert lo == pytest.approx(chi2.ppf(0.025, 3), rel=1e-10)
    assert hi == pytest.approx(chi2.ppf(0.975, 3), rel=1e-10)
    lo, hi = S.nees_bounds(25, prob=0.99)
    assert lo == pytest.approx(chi2.ppf(0.005, 75) / 25, rel=1e-10)
    assert hi == pytest.approx(chi2.ppf(0.995, 75) / 25, rel=1e-10)


def test_nees_with_full_covariance_uses_solve():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(50, 3, 3))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
    e = rng.normal(size=(50, 3))
    ref = np.einsum("ni,nij,nj->n", e, np.linalg.inv(P), e)
    np.testing.assert_allclose(S.nees(e, P), ref, rtol=1e-9)
    P[3] = 0.0
    assert np.isnan(S.nees(e, P)[3])


def _mc_runs(truth, n_runs, sigma, scale_p, seed):
    """n_runs estimates whose errors are N(0, sigma^2) per axis, covariance reported scale_p * sigma^2."""
    rng = np.random.default_rng(seed)
    n = len(estimate_times(truth))
    out = []
    for _ in range(n_runs):
        eps = rng.normal(scale=sigma, size=(n, 3))
        est = estimate_eps(truth, eps, sigma_n=np.sqrt(scale_p) * sigma)
        _, err = S.score_run(truth, est, S.ScoreConfig(paper_recorder=False))
        out.append(err.nees)
    return np.array(out)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_consistent_filter_nees_inside_bounds(truth, seed):
    nees = _mc_runs(truth, 8, 0.2 * DEG, 1.0, seed)
    s = S.monte_carlo_nees(nees)
    n = nees.shape[1]
    assert s.n_runs == 8
    assert s.mean_nees == pytest.approx(3.0, abs=5 * np.sqrt(6 / (8 * n)))
    # fraction inside the 95% bounds: binomial, 5 sigma
    assert s.frac_inside == pytest.approx(0.95, abs=5 * np.sqrt(0.95 * 0.05 / n))
    single = S.monte_carlo_nees(nees[0])
    assert single.frac_inside == pytest.approx(0.95, abs=5 * np.sqrt(0.95 * 0.05 / n))


@pytest.mark.parametrize("seed", [21, 22])
def test_pessimistic_and_optimistic_covariance_detected(truth, seed):
    pess = S.monte_carlo_nees(_mc_runs(truth, 8, 0.2 * DEG, 4.0, seed))
    assert pess.mean_nees == pytest.approx(0.75, rel=0.02)
    assert pess.frac_below > 0.9
    opt = S.monte_carlo_nees(_mc_runs(truth, 8, 0.2 * DEG, 0.25, seed))
    assert opt.mean_nees == pytest.approx(12.0, rel=0.02)
    assert opt.frac_above > 0.9


# --------------------------------------------------------------------------- paper recorder


def test_paper_recorder_spikes_from_clock_mismatch(truth):
    est = estimate_euler_offset(truth)  # a perfect estimate
    score, _ = S.score_run(truth, est, S.ScoreConfig(recorder_mismatch_s=0.02))
    rec = score.paper_recorder
    assert score.stats["roll"].max_deg == pytest.approx(0.0, abs=1e-9)
    assert rec.n_frames in (80, 81)
    # during the 72 deg/s roll the 20 ms mismatch alone gives 1.44 deg
    assert rec.stats["roll"].max_deg == pytest.approx(np.rad2deg(ROLL_RATE) * 0.02, rel=1e-6)
    assert rec.max_excess_deg["roll"] == pytest.approx(1.44, rel=1e-6)
    zero = S.paper_recorder(truth, est, clock_mismatch_s=0.0)
    assert zero.stats["roll"].max_deg == pytest.approx(0.0, abs=1e-9)
    neg = S.paper_recorder(truth, est, clock_mismatch_s=-0.05, rate_hz=2.0)
    assert neg.stats["roll"].max_deg == pytest.approx(np.rad2deg(ROLL_RATE) * 0.05, rel=1e-6)
    assert neg.n_frames >= 159


def test_paper_recorder_holds_the_last_estimate(truth):
    """Frames between estimate samples take the previous estimate (sample-and-hold), not a future one."""
    t = estimate_times(truth)
    roll_err = np.where(np.isclose(t, 12.0), 5 * DEG, 0.0)  # a glitch exactly on one frame
    est = estimate_euler_offset(truth, d_roll=roll_err)
    rec = S.paper_recorder(truth, est, clock_mismatch_s=0.0, phase_s=0.0)
    assert rec.stats["roll"].max_deg == pytest.approx(5.0, rel=1e-9)
    rec = S.paper_recorder(truth, est, clock_mismatch_s=0.0, phase_s=0.003)  # frame at 12.003: holds 12.000
    assert rec.stats["roll"].max_deg == pytest.approx(5.0, abs=0.3)


# --------------------------------------------------------------------------- serialization


def test_metrics_json_round_trip(truth):
    est = estimate_euler_offset(truth, d_roll=0.1 * DEG)
    score, _ = S.score_run(truth, est)
    d = score.to_dict()
    text = json.dumps(d, allow_nan=False)
    back = json.loads(text)
    assert back["stats"]["roll"]["rms_deg"] == pytest.approx(0.1)
    assert back["flat"]["roll_rms_deg"] == pytest.approx(0.1)
    assert back["config"]["heading_pitch_limit_deg"] == pytest.approx(80.0)
    assert [s["name"] for s in back["segments"]] == truth.segment_names
    assert "paper_roll_max_deg" in back["flat"]


def test_ground_samples_excluded(truth):
    tr = make_truth()
    tr.on_ground[:8000] = True  # the first 10 s are "ground"
    d_roll = np.where(estimate_times(tr) < 10.0, 3.0 * DEG, 0.1 * DEG)
    score, _ = S.score_run(tr, estimate_euler_offset(tr, d_roll=d_roll))
    assert score.stats["roll"].max_deg == pytest.approx(0.1, abs=1e-9)


def test_variant_is_reported(truth):
    q = truth.q_nb[::EST_DECIM]
    est = _estimate_from_q(estimate_times(truth), q, 0.1 * DEG)
    est.variant = "mahony"
    score, _ = S.score_run(truth, est)
    assert score.to_dict()["variant"] == "mahony"


# --------------------------------------------------------------------------- Monte Carlo and gates


def _rows():
    rng = np.random.default_rng(5)
    return [
        {"roll_rms_deg": float(r), "roll_max_deg": float(3 * r), "nees_frac_inside": float(f)}
        for r, f in zip(rng.uniform(0.05, 0.2, 40), rng.uniform(0.8, 0.99, 40), strict=True)
    ]


def test_aggregate_percentiles():
    rows = _rows()
    agg = S.aggregate_runs(rows)
    v = np.array([r["roll_rms_deg"] for r in rows])
    assert agg["roll_rms_deg"]["p50"] == pytest.approx(np.percentile(v, 50))
    assert agg["roll_rms_deg"]["p95"] == pytest.approx(np.percentile(v, 95))
    assert agg["roll_rms_deg"]["max"] == pytest.approx(v.max())
    assert agg["roll_rms_deg"]["n"] == 40


def test_gates_pass_and_fail():
    rows = _rows()
    v = np.array([r["roll_rms_deg"] for r in rows])
    p95 = np.percentile(v, 95)
    res = S.evaluate_gates(rows, {"roll_rms_p95_deg": p95 + 1e-6, "roll_max_max_deg": 0.3})
    assert [g.gate for g in res] == ["roll_rms_p95_deg", "roll_max_max_deg"]
    assert res[0].passed and res[0].value == pytest.approx(p95) and res[0].limit == pytest.approx(p95 + 1e-6)
    assert not res[1].passed  # max of 3 r is about 0.6 deg
    gate, value, limit, passed, bound = S.evaluate_gates(rows, {"roll_rms_p95_deg": p95 - 1e-6})[0]
    assert not passed and bound == f"<= {p95 - 1e-6:g}"
    lower = S.evaluate_gates(rows, {"nees_frac_inside_min": {"min": 0.5}, "nees_frac_inside_p50": {"min": 0.99}})
    assert lower[0].passed and not lower[1].passed


def test_a_bare_limit_points_the_way_its_metric_is_better():
    """A share inside the NEES band is better larger: a bare limit on it is a lower limit (it used to be an
    upper one, so a filter that was never inside the band passed ``nees_frac_inside_min: 0.9``)."""
    rows = _rows()  # nees_frac_inside 0.8 to 0.99
    fracs = np.array([r["nees_frac_inside"] for r in rows])
    res = {g.gate: g for g in S.evaluate_gates(rows, {"nees_frac_inside_min": 0.9, "nees_frac_inside_max": 0.9})}
    assert fracs.min() < 0.9 < fracs.max()
    assert not res["nees_frac_inside_min"].passed and res["nees_frac_inside_max"].passed
    assert res["nees_frac_inside_min"].bound == ">= 0.9"
    never = S.evaluate_gates([{"nees_frac_inside": 0.0}] * 2, {"nees_frac_inside_min": 0.9})[0]
    assert not never.passed
    both = S.evaluate_gates([{"nees_mean": 3.0}, {"nees_mean": 3.2}], {"nees_mean_p50": {"min": 2.5, "max": 3.5}})[0]
    assert both.passed and both.bound == "2.5 to 3.5"


@pytest.mark.parametrize("limit, needle", [
    (-1.0, "outside what roll_rms_deg can be; allowed: a finite number >= 0"),
    (math.inf, "must be a finite number, got inf"),
    (math.nan, "must be a finite number, got nan"),
    (True, "must be a finite number, got True"),
    ({"max": -0.1}, "outside what roll_rms_deg can be"),
    ({"min": 0.2, "max": 0.1}, "min 0.2 is above max 0.1"),
    ({}, "a limit mapping takes the keys min and/or max"),
])
def test_nonsense_limits_are_refused(limit, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        S.evaluate_gates(_rows(), {"roll_rms_p95_deg": limit})


def test_a_metric_without_a_better_direction_needs_min_or_max():
    with pytest.raises(ValueError, match=r"nees_mean has no better direction"):
        S.evaluate_gates([{"nees_mean": 3.0}], {"nees_mean_p50": 3.5})
    with pytest.raises(ValueError, match=r"outside what nees_frac_inside can be; allowed: a number from 0 to 1"):
        S.evaluate_gates(_rows(), {"nees_frac_inside_p50": 1.5})


def test_gate_parse_prefers_the_rightmost_aggregate():
    from runner.gates import parse_gate

    metrics = ["roll_max_deg", "roll_p95_deg"]
    assert parse_gate("roll_max_p95_deg", metrics) == ("roll_max_deg", "p95")
    assert parse_gate("roll_p95_max_deg", metrics) == ("roll_p95_deg", "max")


@pytest.mark.parametrize("metric, bad, gates, good", [
    # a recovery that never came (inf) passed {min: x}; a bare upper limit must fail it too
    ("recover_tilt_max_s", math.inf, {"recover_tilt_max_max_s": {"min": 0.0}}, 2.0),
    ("recover_tilt_max_s", math.inf, {"recover_tilt_max_max_s": 30.0}, 2.0),
    ("recover_heading_max_s", math.inf, {"recover_heading_max_p50_s": {"min": 0.0, "max": 30.0}}, 2.0),
    ("nees_mean", math.inf, {"nees_mean_p50": {"min": 2.5}}, 3.0),
    ("swing_fixed_offset_deg", -math.inf, {"swing_fixed_offset_mean_deg": {"max": 1.0}}, 0.2),
    ("nees_frac_inside", math.inf, {"nees_frac_inside_p50": 0.9}, 0.95),  # a lower limit: no share is inf
], ids=["min_only", "bare_upper", "min_max", "nees_min", "neg_inf_max", "bare_lower"])
def test_a_value_that_is_not_finite_fails_every_gate(metric, bad, gates, good):
    (res,) = S.evaluate_gates([{metric: bad}] * 3, gates)
    assert not res.passed and res.value == bad, res
    # the same gate on a finite value within its bounds passes: the refusal is the infinity's
    assert S.evaluate_gates([{metric: good}] * 3, gates)[0].passed


def test_a_limit_mapping_key_with_a_newline_stays_on_one_line():
    with pytest.raises(ValueError) as info:
        S.evaluate_gates(_rows(), {"roll_rms_p95_deg": {"mi\nn": 1}})
    msg = str(info.value)
    assert "\n" not in msg and "got 'mi\\nn'; allowed: {min: x}, {max: x} or both" in msg, msg


def test_unknown_gate_is_named():
    with pytest.raises(ValueError, match="roll_rmss_p95_deg"):
        S.evaluate_gates(_rows(), {"roll_rmss_p95_deg": 0.1})
    with pytest.raises(ValueError, match="min"):
        S.evaluate_gates(_rows(), {"roll_rms_p95_deg": {"below": 0.1}})


def test_nan_metric_fails_gate():
    rows = [{"heading_rms_deg": float("nan")}, {"heading_rms_deg": float("nan")}]
    (res,) = S.evaluate_gates(rows, {"heading_rms_p95_deg": 1.0})
    assert not res.passed


def test_gates_from_real_scores(truth):
    rows = []
    for k, d in enumerate([0.05, 0.08, 0.12]):
        est = estimate_euler_offset(truth, d_roll=d * DEG)
        score, _ = S.score_run(truth, est, S.ScoreConfig(paper_recorder=False))
        rows.append(score.flat())
        assert rows[k]["roll_rms_deg"] == pytest.approx(d, abs=1e-9)
    res = S.evaluate_gates(rows, {"roll_rms_max_deg": 0.15, "roll_rms_p50_deg": 0.07})
    assert res[0].passed and not res[1].passed
    assert res[1].value == pytest.approx(0.08, abs=1e-9)


# --------------------------------------------------------------------------- Euler sigma and figure-8 window


def test_euler_error_jacobian_matches_finite_errors():
    rng = np.random.default_rng(7)
    e = Euler(roll=rng.uniform(-3, 3, 50), pitch=rng.uniform(-1.2, 1.2, 50), heading=rng.uniform(0, 6, 50))
    q = quat_from_euler(e)
    eps = rng.normal(scale=1e-5, size=(50, 3))
    q_est = quat_from_dcm(dcm_from_rotvec(-eps) @ dcm_from_quat(q))
    ee = euler_from_quat(q_est)
    d = np.column_stack([S.wrap_pi(ee.roll - e.roll), ee.pitch - e.pitch, S.wrap_pi(ee.heading - e.heading)])
    J = S.euler_error_jacobian(q)
    np.testing.assert_allclose(d, np.einsum("nij,nj->ni", J, eps), atol=1e-9)


def test_euler_sigma_in_level_flight():
    """Level, heading 90 deg (East): roll error is -eps_E, pitch error +eps_N, heading error -eps_D."""
    q = quat_from_euler(Euler(roll=np.zeros(1), pitch=np.zeros(1), heading=np.full(1, np.pi / 2)))
    P = np.diag([0.1, 0.2, 0.3]) ** 2
    sig = S.euler_error_sigma(q, P[None])[0]
    np.testing.assert_allclose(sig, [0.2, 0.1, 0.3], atol=1e-12)
    J = S.euler_error_jacobian(q)[0]
    np.testing.assert_allclose(J, [[0, -1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-12)


def test_largest_maneuver_window_finds_the_rolls(truth):
    t = estimate_times(truth)
    p = truth.omega_ib_b[::EST_DECIM, 0]
    t0, t1 = S.largest_maneuver_window(t, p, window_s=12.0)
    assert t0 == pytest.approx(10.0, abs=0.01) and t1 == pytest.approx(22.0, abs=0.01)
    assert S.largest_maneuver_window(t[:100], p[:100], 45.0) == (t[0], t[99])


def test_euler_errors_wrap_and_mask_roll_and_heading_near_gimbal_lock():
    """One rule for every Euler score: wrapped differences; roll and heading NaN where the reference |pitch| is
    at or above the limit (there only their sum or difference is defined), pitch always."""
    from ahrs.rotations import Euler

    ref = Euler(roll=np.radians([10.0, 179.0, 0.0, 5.0]), pitch=np.radians([0.0, 30.0, 80.0, -85.0]),
                heading=np.radians([359.5, 0.0, 90.0, 180.0]))
    est = Euler(roll=np.radians([11.0, -179.0, 90.0, 0.0]), pitch=np.radians([0.5, 31.0, 79.0, -84.0]),
                heading=np.radians([0.5, 358.0, 0.0, 0.0]))
    d = S.euler_errors(est, ref, np.radians(80.0))
    np.testing.assert_allclose(np.degrees(d.roll[:2]), [1.0, 2.0], atol=1e-9)
    np.testing.assert_allclose(np.degrees(d.heading[:2]), [1.0, -2.0], atol=1e-9)
    assert np.all(np.isnan(d.roll[2:])) and np.all(np.isnan(d.heading[2:]))
    np.testing.assert_allclose(np.degrees(d.pitch), [0.5, 1.0, -1.0, 1.0], atol=1e-9)
