"""The compiled scoring paths against the numpy reference definitions they replace (issue 5 speed work).

Scoring a Monte Carlo seed runs compiled kernels (:func:`runner.scoring._errors_kernel`,
:func:`runner.scoring._group_stats`) and truth-only tables cached per flight; the numpy functions
(:func:`attitude_error_n`, :func:`euler_error_sigma`, :func:`nees`, :func:`error_stats`) stay the
reference.  Every estimate sample is still compared with the truth at the same instant.
"""

from __future__ import annotations

import numpy as np
import pytest
from synth_truth import DEG, estimate_realistic, make_truth

from ahrs.estimate import Estimate
from ahrs.rotations import euler_from_quat, quat_from_rotvec, quat_mul
from runner import scoring as S


@pytest.fixture(scope="module")
def truth():
    return make_truth()


def _random_estimate(truth, seed: int) -> Estimate:
    """Estimate = truth at the estimate times perturbed by random rotations (up to ~4 deg, some near pi), random
    SPD covariances, a few singular / non-finite covariances and a non-finite quaternion row."""
    rng = np.random.default_rng(seed)
    t = truth.t_s[::4][1:-1] + 1e-4 * rng.standard_normal(truth.t_s[::4][1:-1].size).clip(-0.5, 0.5) * truth.dt
    tr = S.truth_at(truth, t)
    n = t.size
    eps = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-6, -1.2, (n, 1))
    eps[:5] = np.array([np.pi - 1e-3, 0.0, 0.0])  # near the half-turn
    eps[5:10] = 0.0  # exact
    q = quat_mul(quat_from_rotvec(-eps), tr.q_nb)
    q[11] = -q[11]  # the other representative
    L = rng.standard_normal((n, 3, 3)) * 1e-3
    P = L @ np.swapaxes(L, -1, -2) + 1e-10 * np.eye(3)
    P[20] = 0.0  # singular
    P[21, 0, 0] = np.nan
    q[30] = np.nan
    return Estimate(t_s=t, q_nb=q, sigma_att_n=np.sqrt(np.abs(np.einsum("nii->ni", P))), P_att_n=P,
                    gyro_bias_b=np.zeros((n, 3)), sigma_gyro_bias_b=np.zeros((n, 3)), accel_maneuver_b=np.zeros((n, 3)),
                    innov_accel_b=np.full((n, 3), np.nan), innov_mag_b=np.full((n, 3), np.nan),
                    rejected_accel=np.zeros(n, bool), rejected_mag=np.zeros(n, bool))


def _reference_errors(truth, est, limit=80.0 * DEG):
    """The pre-kernel numpy composition of compute_errors (the definitions of the module docstring)."""
    tr = S.truth_at(truth, est.t_s)
    et, ee = euler_from_quat(tr.q_nb), euler_from_quat(est.q_nb)
    ok = np.abs(et.pitch) < limit
    return {
        "roll": np.where(ok, S.wrap_pi(ee.roll - et.roll), np.nan),
        "pitch": ee.pitch - et.pitch,
        "heading": np.where(ok, S.wrap_pi(ee.heading - et.heading), np.nan),
        "eps_n": S.attitude_error_n(tr.q_nb, est.q_nb),
        "sigma_euler": S.euler_error_sigma(est.q_nb, est.P_att_n),
        "nees": S.nees(S.attitude_error_n(tr.q_nb, est.q_nb), est.P_att_n),
        "est_roll": ee.roll, "est_pitch": ee.pitch, "est_heading": ee.heading,
    }


@pytest.mark.parametrize("seed", [0, 1])
def test_error_kernel_matches_numpy_reference(truth, seed):
    est = _random_estimate(truth, seed)
    err = S.compute_errors(truth, est)
    ref = _reference_errors(truth, est)
    got = {"roll": err.roll, "pitch": err.pitch, "heading": err.heading, "eps_n": err.eps_n,
           "sigma_euler": err.sigma_euler, "nees": err.nees, "est_roll": err.est_euler.roll,
           "est_pitch": err.est_euler.pitch, "est_heading": err.est_euler.heading}
    for k, r in ref.items():
        g = got[k]
        assert np.array_equal(np.isnan(g), np.isnan(r)), k
        fin = np.isfinite(r)
        if k == "nees":
            np.testing.assert_allclose(g[fin], r[fin], rtol=1e-9, err_msg=k)
        elif k == "est_heading":  # [0, 2 pi): a value at the wrap may land on either end
            d = np.abs(S.wrap_pi(g[fin] - r[fin]))
            assert d.max() < 1e-12, k
        else:
            assert np.max(np.abs(g[fin] - r[fin])) < 1e-12, k  # rad; the gate is 1e-9 deg
    assert np.isnan(err.nees[20]) and np.isnan(err.nees[21]) and np.isnan(err.nees[30])
    np.testing.assert_array_equal(err.tilt, np.hypot(err.eps_n[:, 0], err.eps_n[:, 1]))
    # the samples near gimbal lock of the synthetic pull-up are masked as before
    assert 0 < np.isnan(err.heading).sum() < len(est)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_group_stats_bit_identical_to_error_stats(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 50_000))
    x = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 1)
    x[rng.random(n) < 0.05] = np.nan
    sizes = rng.integers(0, 3000, 40)
    idx = rng.permutation(n)[: min(n, int(sizes.sum()))].astype(np.int64)
    starts = np.concatenate([[0], np.minimum(np.cumsum(sizes), idx.size)]).astype(np.int64)
    rows = S._stats_rows(S._group_stats(x, idx, starts))
    for g, st in enumerate(rows):
        ref = S.error_stats(x[idx[starts[g]:starts[g + 1]]])
        assert st == ref or (st.n == ref.n == 0), (g, st, ref)


def test_pairwise_sum_is_numpys():
    rng = np.random.default_rng(3)
    for n in [1, 7, 8, 9, 127, 128, 129, 1000, 12345, 400_001]:
        a = rng.standard_normal(n) * 1e3
        assert S._pairwise_sum(a, 0, n) + 0.0 == np.sum(a), n


def test_score_run_unchanged_by_truth_caches(truth):
    """Scoring twice (tables cached on the resampled truth) and on a fresh copy of the truth gives the same."""
    est = estimate_realistic(truth, seed=4)
    a, _ = S.score_run(truth, est)
    b, _ = S.score_run(truth, est)
    fresh = type(truth)(**{f: getattr(truth, f) for f in truth.__dataclass_fields__})
    c, _ = S.score_run(fresh, est)
    assert a.to_dict() == b.to_dict() == c.to_dict()
    assert "_score_tables" not in fresh.__getstate__()


def test_segment_and_recovery_without_tables_match_score_run(truth):
    est = estimate_realistic(truth, seed=5)
    score, err = S.score_run(truth, est)
    assert [S.to_jsonable(s) for s in S.segment_scores(err)] == [S.to_jsonable(s) for s in score.segments]
    assert S.to_jsonable(S.recovery_times(err)) == S.to_jsonable(score.recovery)
    # per-segment statistics are those of error_stats on each segment's scored samples
    for seg in score.segments:
        m = (err.segment == seg.index) & err.scored
        assert seg.stats["tilt"] == S.error_stats(err.tilt[m])
    assert score.stats["heading"] == S.error_stats(err.heading[err.scored])


def test_score_without_detail_has_the_same_flat_metrics(truth):
    """A Monte Carlo row (detail=False: no per-segment statistics or Euler sigmas) is the full score's flat()."""
    est = estimate_realistic(truth, seed=6)
    full, err_full = S.score_run(truth, est)
    lean, err_lean = S.score_run(truth, est, detail=False)
    fa, fl = full.flat(), lean.flat()  # NaN where a variant has no such update (e.g. air_rejected_frac)
    assert fa.keys() == fl.keys()
    np.testing.assert_array_equal(list(fa.values()), list(fl.values()))
    assert full.segments and lean.segments == []
    assert np.isfinite(err_full.sigma_euler).any() and np.isnan(err_lean.sigma_euler).all()
    assert np.array_equal(err_full.nees, err_lean.nees, equal_nan=True)
