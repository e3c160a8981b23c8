"""Monte Carlo consistency across seeds (runner/consistency.py): decimation, alignment, common-error share."""

import numpy as np
import pytest

from runner.consistency import consistency_series, monte_carlo_consistency
from runner.scoring import ErrorSeries, monte_carlo_nees

DEG = np.pi / 180.0


def _err(t, eps, nees, scored=None) -> ErrorSeries:
    n = t.size
    z = np.zeros(n)
    return ErrorSeries(t_s=t, roll=z, pitch=z, heading=z, eps_n=eps, tilt=z, heading_eps=z, truth_euler=None,
                       est_euler=None, sigma_att_n=np.ones((n, 3)), sigma_euler=np.ones((n, 3)), nees=nees,
                       segment=np.zeros(n, int), segment_names=["a"],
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
    assert s["nees"] == s["t_s"] and np.asarray(s["eps_n"]).shape == (8, 3)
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
    b_short = {k: v[100:] for k, v in b.items()}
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
