"""Monte Carlo consistency across seeds (runner/consistency.py): decimation, alignment, common-error share."""

import numpy as np
import pytest

from ahrs.rotations import dcm_from_rotvec
from runner.consistency import (
    MIN_SEEDS_PASS_RATE,
    consistency_series,
    consistent_pass_rate,
    maneuver_kind,
    monte_carlo_consistency,
    principal_ratios,
)
from runner.scoring import ErrorSeries, monte_carlo_nees

DEG = np.pi / 180.0


def _err(t, eps, nees, scored=None, sigma=None, segment=None, names=("a",)) -> ErrorSeries:
    n = t.size
    z = np.zeros(n)
    return ErrorSeries(t_s=t, roll=z, pitch=z, heading=z, eps_n=eps, tilt=z, heading_eps=z, truth_euler=None,
                       est_euler=None, sigma_att_n=np.ones((n, 3)) if sigma is None else sigma,
                       sigma_euler=np.ones((n, 3)), nees=nees,
                       segment=np.zeros(n, int) if segment is None else segment, segment_names=list(names),
                       scored=np.ones(n, bool) if scored is None else scored, omega_ib_b=np.zeros((n, 3)))


def _series(common, rng, m, n=8000, sigma=0.05 * DEG, rate=10.0):
    """m seeds at ``rate`` Hz: eps = common(t) + independent N(0, sigma^2) per axis; NEES with P = sigma^2 I."""
    t = np.arange(n) / rate
    out = []
    for _ in range(m):
        eps = common(t) + rng.standard_normal((n, 3)) * sigma
        out.append(consistency_series(_err(t, eps, np.sum(eps**2, axis=1) / sigma**2)))
    return out


def test_series_one_sample_per_second_from_scored_samples_only():
    t = np.arange(0, 10, 0.04)
    scored = t >= 2.5
    s = consistency_series(_err(t, np.tile(t[:, None], (1, 3)), t.copy(), scored), every_s=1.0)
    np.testing.assert_allclose(s["t_s"], [2.52, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0], atol=1e-9)
    np.testing.assert_allclose(s["nees"], s["t_s"], rtol=5e-7)
    assert np.asarray(s["eps_n"]).shape == (8, 3) and np.asarray(s["var_n"]).shape == (8, 3)
    # stored to 7 significant digits (a row's JSON halves), never more than 5e-7 relative from the values
    eps = np.random.default_rng(0).standard_normal((t.size, 3)) * 1e-3
    s = consistency_series(_err(t, eps, t.copy(), scored))
    kept = eps[np.searchsorted(t, s["t_s"])]
    np.testing.assert_allclose(s["eps_n"], kept, rtol=5e-7)
    assert s["eps_n"] != kept.tolist()  # really rounded
    with pytest.raises(ValueError, match="every_s"):
        consistency_series(_err(t, np.zeros((t.size, 3)), t), every_s=0.0)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_independent_errors_have_no_common_share_and_a_consistent_nees(seed):
    rng = np.random.default_rng(seed)
    c = monte_carlo_consistency(_series(lambda t: np.zeros((t.size, 3)), rng, m=10))
    assert all(v < 0.025 for v in c.common_share.values()), c.common_share  # 1/M = 0.1 uncorrected
    assert c.nees.mean_nees == pytest.approx(3.0, abs=0.05)
    assert 0.9 < c.nees.frac_inside <= 1.0
    assert c.rms_deg["north"] == pytest.approx(0.05, rel=0.03)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_common_error_share_and_its_effect_on_the_nees(seed):
    """A common north error of one sigma (a slow sine) and none on east / down: share 1/2 north, 0 elsewhere,
    and the Monte Carlo NEES leaves the band although each seed's P is right about its own noise."""
    rng = np.random.default_rng(seed)
    amp = 0.05 * DEG * np.sqrt(2.0)  # RMS of the sine = sigma

    def common(t):
        return np.stack([amp * np.sin(2 * np.pi * t / 100.0), 0 * t, 0 * t], axis=1)

    series = _series(common, rng, m=20)
    c = monte_carlo_consistency(series)
    assert c.common_share["north"] == pytest.approx(0.5, abs=0.04)
    assert c.common_share["east"] < 0.025 and c.common_share["down"] < 0.025
    assert c.common_rms_deg["north"] == pytest.approx(0.05, rel=0.06)
    direct = monte_carlo_nees(np.array([s["nees"] for s in series]))
    assert c.nees.frac_inside == pytest.approx(direct.frac_inside) and c.nees.frac_inside < 0.8


def test_alignment_on_common_times_and_errors():
    rng = np.random.default_rng(7)
    a, b = _series(lambda t: np.zeros((t.size, 3)), rng, m=2)
    b_short = {k: v if k == "kinds" else v[100:] for k, v in b.items()}
    assert monte_carlo_consistency([a, b_short]).n_samples == len(a["t_s"]) - 100
    b_nan = {k: list(v) for k, v in b.items()}
    b_nan["nees"][5] = float("nan")
    assert monte_carlo_consistency([a, b_nan]).n_samples == len(a["t_s"]) - 1
    with pytest.raises(ValueError, match="at least 2"):
        monte_carlo_consistency([a])
    moved = dict(b, t_s=[x + 0.5 for x in b["t_s"]])
    with pytest.raises(ValueError, match="share no sample time"):
        monte_carlo_consistency([a, moved])


@pytest.mark.parametrize("seed", [8, 9])
def test_jackknife_standard_error_matches_the_scatter_between_seed_sets(seed):
    """Errors constant within each seed (a mounting residual): the flight holds one independent sample of
    them, so the share of 10 seeds scatters from set to set; the jackknife SE must report that scatter
    (mean SE within a factor 1.6 of the empirical standard deviation over 60 sets)."""
    rng = np.random.default_rng(seed)
    t = np.arange(200.0)
    shares, ses = [], []
    for _ in range(60):
        series = []
        for _ in range(10):
            eps = rng.standard_normal(3) * 0.05 * DEG + rng.standard_normal((t.size, 3)) * 0.02 * DEG
            series.append(consistency_series(_err(t, eps, np.sum(eps**2, axis=1) / (0.054 * DEG) ** 2)))
        c = monte_carlo_consistency(series)
        shares.append(c.common_share["north"])
        ses.append(c.common_share_se["north"])
    scatter = np.std(shares)
    assert scatter > 0.05  # the effect the SE is for: independent samples would scatter by about 0.01
    assert scatter / 1.6 < np.mean(ses) < scatter * 1.6, (scatter, np.mean(ses))
    two = monte_carlo_consistency(series[:2])
    assert np.isnan(two.common_share_se["north"])


def test_run_keeps_its_results_when_the_seeds_give_no_consistency(capsys):
    """`run` reports no consistency (one stderr line) rather than failing after the campaign."""
    from runner.cmd_run import _consistency

    rng = np.random.default_rng(10)
    a, b = _series(lambda t: np.zeros((t.size, 3)), rng, m=2, n=100)
    b_nan = dict(b, nees=[float("nan")] * len(b["nees"]))
    assert _consistency([{"consistency": a}, {"consistency": b_nan}]) is None
    assert "no Monte Carlo consistency: " in capsys.readouterr().err
    assert _consistency([{"consistency": a}, {}]) is None  # a resumed run's older row
    assert _consistency([{"consistency": a}, {"consistency": b}]).nees.n_runs == 2


def test_maneuver_kind_of_segment_names():
    assert maneuver_kind("12:level_turn") == "level_turn"
    assert maneuver_kind("0:cruise") == "cruise"
    assert maneuver_kind("break turn east") == "break turn east"  # a scenario's label is its own kind
    assert maneuver_kind("phase:2") == "phase:2" and maneuver_kind("3:") == "3:"


@pytest.mark.parametrize("seed", [11, 12])
def test_consistency_by_maneuver_says_which_kind_has_the_wrong_sigma(seed):
    """Four segments, two of them cruise: the loop's errors are twice the claimed sigma (variance ratio 4, NEES
    above the band), half the labelled turn's error variance is common to all seeds, on every axis, with the
    right total;
    cruise is consistent.  Both cruise segments must be pooled into one kind."""
    rng = np.random.default_rng(seed)
    sig = 0.05 * DEG
    t = np.arange(4000) / 10.0
    segment = np.repeat([0, 1, 2, 3], 1000)
    names = ["0:cruise", "1:loop", "2:cruise", "turn east"]
    common = np.where(segment == 3, sig * np.sin(2 * np.pi * t / 20.0), 0.0)  # RMS sig / sqrt(2)
    series = []
    for _ in range(20):
        scale = np.where(segment == 1, 2.0, 1.0)[:, None]
        indep = rng.standard_normal((t.size, 3)) * sig * scale
        indep[segment == 3] /= np.sqrt(2.0)
        eps = indep + common[:, None]
        series.append(consistency_series(_err(t, eps, np.sum(eps**2, axis=1) / sig**2, sigma=np.full((t.size, 3), sig),
                                              segment=segment, names=names), every_s=0.1))
    c = monte_carlo_consistency(series)
    by = {g.kind: g for g in c.by_maneuver}
    assert list(by) == ["cruise", "loop", "turn east"]  # largest time share first
    assert by["cruise"].n_samples == 2000 and by["cruise"].time_share == pytest.approx(0.5)
    assert all(v == pytest.approx(1.0, abs=0.08) for v in by["cruise"].variance_ratio.values())
    assert by["cruise"].frac_inside > 0.9 and by["cruise"].mean_nees == pytest.approx(3.0, abs=0.1)
    assert all(v == pytest.approx(4.0, rel=0.08) for v in by["loop"].variance_ratio.values())
    assert by["loop"].frac_above > 0.99
    turn = by["turn east"]
    assert all(v == pytest.approx(1.0, abs=0.1) for v in turn.variance_ratio.values())
    assert all(v == pytest.approx(0.5, abs=0.06) for v in turn.common_share.values())
    assert all(v < 0.03 for g in ("cruise", "loop") for v in by[g].common_share.values())
    assert turn.frac_inside < 0.8  # the common error holds the seed average out of the band
    other = [dict(s) for s in series[:2]]
    other[1]["kind"] = [0] * len(other[1]["kind"])  # a second seed that flew something else
    with pytest.raises(ValueError, match="maneuver segments differ"):
        monte_carlo_consistency(other)
    old = [{k: s[k] for k in ("t_s", "nees", "eps_n")} for s in series[:3]]  # rows of an older campaign
    assert monte_carlo_consistency(old).by_maneuver == [] and monte_carlo_consistency(old).nees.n_runs == 3


def _err_cov(t, eps, P, segment=None, names=("a",)) -> ErrorSeries:
    """An ErrorSeries carrying the whole covariance ``P`` (N, 3, 3) and the NEES it gives."""
    e = _err(t, eps, np.einsum("ni,ni->n", eps, np.linalg.solve(P, eps[..., None])[..., 0]),
             sigma=np.sqrt(np.einsum("nii->ni", P)), segment=segment, names=names)
    e.P_att_n = P
    return e


@pytest.mark.parametrize("seed", [21, 22])
def test_principal_ratios_see_a_covariance_of_the_wrong_shape(seed):
    """The errors are independent per axis, sigma each, but P claims a 0.8 correlation of north and down (the
    heading following the north tilt): every per-axis ratio is 1, while along P's principal axes (eigenvalues
    0.2, 1, 1.8 sigma^2) the error variance is sigma^2, ratios 5 / 1 / 0.56.  In a second kind P is right."""
    rng = np.random.default_rng(seed)
    sig = 0.05 * DEG
    t = np.arange(2000.0)
    segment = np.repeat([0, 1], 1000)
    P = np.tile(np.eye(3) * sig**2, (t.size, 1, 1))
    P[segment == 0, 0, 2] = P[segment == 0, 2, 0] = 0.8 * sig**2
    series = [consistency_series(_err_cov(t, rng.standard_normal((t.size, 3)) * sig, P, segment,
                                          ["0:turn", "1:cruise"])) for _ in range(20)]
    assert np.asarray(series[0]["cov_n"]).shape == (t.size, 3)
    by = {g.kind: g for g in monte_carlo_consistency(series).by_maneuver}
    wrong, right = by["turn"], by["cruise"]
    assert all(v == pytest.approx(1.0, abs=0.05) for v in wrong.variance_ratio.values())
    assert list(wrong.principal_ratio.values()) == pytest.approx([5.0, 1.0, 1 / 1.8], rel=0.06)
    assert list(wrong.principal_sigma_deg.values()) == pytest.approx(np.sqrt([0.2, 1.0, 1.8]) * 0.05, rel=1e-6)
    assert list(right.principal_ratio.values()) == pytest.approx([1.0, 1.0, 1.0], abs=0.06)
    # series without the off-diagonal terms (an older campaign's rows): per-axis ratios only
    old = [{k: v for k, v in s.items() if k != "cov_n"} for s in series]
    assert all(np.isnan(v) for g in monte_carlo_consistency(old).by_maneuver for v in g.principal_ratio.values())


def test_principal_ratios_project_on_the_right_axes():
    """P with eigenvalues 1, 4, 9 sigma^2 along a rotated, non-symmetric set of axes, and errors drawn with
    variances 2, 1, 0.5 sigma^2 along the same axes: ratios 2 / 0.25 / 0.056.  Every off-diagonal entry of P
    differs, so a series that rebuilt P with two of them swapped, or projected on the rows of the eigenvector
    matrix instead of its columns, would not give these."""
    rng = np.random.default_rng(27)
    sig = 0.05 * DEG
    R = dcm_from_rotvec(np.array([0.4, -0.7, 0.3]))
    P = R @ np.diag([1.0, 4.0, 9.0]) @ R.T * sig**2
    assert len({round(P[i, j] / sig**2, 6) for i, j in ((0, 1), (0, 2), (1, 2))}) == 3
    t = np.arange(4000.0)
    series = [consistency_series(_err_cov(t, (rng.standard_normal((t.size, 3)) * np.sqrt([2.0, 1.0, 0.5]))
                                          @ R.T * sig, np.tile(P, (t.size, 1, 1)))) for _ in range(10)]
    (g,) = monte_carlo_consistency(series).by_maneuver
    assert list(g.principal_ratio.values()) == pytest.approx([2.0, 0.25, 0.5 / 9.0], rel=0.05)
    assert list(g.principal_sigma_deg.values()) == pytest.approx([0.05, 0.1, 0.15], rel=1e-6)


def test_principal_ratios_leave_out_covariances_that_are_not_positive_definite():
    """Eigenvalues 1 (y), 4 (x), 9 (z): an error of 2 along x is one sigma along the middle axis; the second
    sample's singular covariance is left out."""
    e = np.array([[2.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    C = np.array([np.diag([4.0, 1.0, 9.0]), np.diag([1.0, 1.0, 0.0])])
    ratio, sigma = principal_ratios(e, C)
    np.testing.assert_allclose(ratio, [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(sigma, [1.0, 2.0, 3.0])
    assert np.all(np.isnan(principal_ratios(e, np.zeros((2, 3, 3)))[0]))


@pytest.mark.parametrize("seed", [23, 24])
def test_draws_per_seed_and_the_share_per_block_of_seeds(seed):
    """Errors constant over each seed's flight give one draw per seed (chi2(3): mean 3, variance 6), whatever
    the size of P; white errors give as many as samples.  Of 60 seeds in blocks of 20, a block whose errors
    are 0.6 of the claimed sigma (NEES 0.36 x 3) is below its band all the time, the others near 0.95."""
    rng = np.random.default_rng(seed)
    sig = 0.05 * DEG
    t = np.arange(300.0)

    def seeds(m, const, scale=1.0):
        out = []
        for _ in range(m):
            eps = (np.tile(rng.standard_normal(3), (t.size, 1)) if const else rng.standard_normal((t.size, 3)))
            eps = eps * sig * scale
            out.append(consistency_series(_err(t, eps, np.sum(eps**2, axis=1) / sig**2)))
        return out

    const = monte_carlo_consistency(seeds(400, True))
    assert const.draws_per_seed == pytest.approx(1.0, rel=0.3)  # from 400 chi2(3) draws: within 10 % (1 sd)
    big = monte_carlo_consistency(seeds(400, True, scale=5.0))  # P 25 times too small: the same draws
    assert big.nees.mean_nees > 50 and big.draws_per_seed == pytest.approx(1.0, rel=0.3)
    white = monte_carlo_consistency(seeds(20, False))
    assert white.draws_per_seed > 100  # 300 independent samples per seed
    c = monte_carlo_consistency(seeds(20, False) + seeds(20, False, scale=0.6) + seeds(20, False))
    assert c.block == 20 and len(c.frac_inside_by_block) == 3
    assert c.frac_inside_by_block[0] > 0.85 and c.frac_inside_by_block[2] > 0.85
    assert c.frac_inside_by_block[1] == 0.0
    assert monte_carlo_consistency(seeds(30, False)).frac_inside_by_block == []  # fewer than two blocks
    assert np.isnan(monte_carlo_consistency(seeds(2, False)).draws_per_seed)


@pytest.mark.parametrize("seed", [25, 26])
def test_consistent_pass_rate_for_errors_of_known_structure(seed):
    """Errors constant over each seed's flight: a block's mean NEES is one draw of chi2(60)/20 for the whole
    flight, inside its band for all of it with probability 0.95 and never otherwise, so the rate is 0.95.
    Constant over each half of the flight, independently: both halves must be inside, 0.95^2 = 0.90.  White
    errors put every block near 0.95 of the time inside: near 1.  The rate is the errors' alone: scaling every
    seed's error by the same factor at each time (a consistent filter's P would follow it) changes nothing."""
    rng = np.random.default_rng(seed)
    sig = 0.05 * DEG
    n = 200
    A = np.array([[1.0, 0.0, 0.3], [0.0, 0.8, 0.0], [0.3, 0.0, 1.5]]) * sig  # correlated axes

    def pieces(k, m=60):
        draws = rng.standard_normal((m, k, 3)) @ A.T
        return np.repeat(draws, n // k, axis=1)

    const = pieces(1)
    rate = consistent_pass_rate(const, draws=1000, rng=np.random.default_rng(seed))
    assert rate == pytest.approx(0.95, abs=0.025)
    assert consistent_pass_rate(pieces(2), draws=1000) == pytest.approx(0.95**2, abs=0.035)
    white = rng.standard_normal((60, n, 3)) @ A.T
    assert consistent_pass_rate(white, draws=200) > 0.97
    scale = np.exp(np.sin(np.arange(n) / 20.0))[None, :, None]
    assert consistent_pass_rate(const * scale, draws=1000, rng=np.random.default_rng(seed)) == pytest.approx(
        rate, abs=1e-12)
    # the run's figure is the function's, from the series' errors
    t = np.arange(float(n))
    P = np.tile(A @ A.T, (n, 1, 1))
    halves = pieces(2, m=MIN_SEEDS_PASS_RATE)
    series = [consistency_series(_err_cov(t, e, P)) for e in halves]
    c = monte_carlo_consistency(series)
    assert c.consistent_pass_rate == consistent_pass_rate(np.asarray([s["eps_n"] for s in series]), c.block)
    assert np.isnan(monte_carlo_consistency(series[:MIN_SEEDS_PASS_RATE - 1]).consistent_pass_rate)  # too few
    assert np.isnan(consistent_pass_rate(np.zeros((5, n, 3))))  # no time with errors in every direction
    with pytest.raises(ValueError, match="at least 3 seeds"):
        consistent_pass_rate(const[:2])
    with pytest.raises(ValueError, match="finite"):
        consistent_pass_rate(np.where(np.arange(n)[None, :, None] == 3, np.nan, const))
