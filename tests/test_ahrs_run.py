"""End-to-end AHRS runs on synthetic fighter motion (tests/ahrs_synth.py): noiseless, Monte Carlo, NEES."""

import numpy as np
import pytest
from ahrs_synth import TABLE12, attitude_errors_deg, synth
from scipy.stats import chi2

from ahrs.run import run_ahrs


def _rms(err, ok):
    return [float(np.sqrt(np.mean(err[k][ok] ** 2))) for k in ("roll", "pitch", "heading")]


def test_noiseless_cruise_is_exact():
    r = synth(profile=[(0, 20.0)])
    est = run_ahrs(r.log, r.meta, grid=r.grid)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    assert np.max(np.abs(np.degrees(err["eps_n"]))) < 0.02


def test_noiseless_fighter_sortie_near_zero_error():
    """Error-free sensors: what remains is the angle of attack the air-data mean acceleration does not
    model (the synthetic airframe flies with 0.03 rad/g), pulled in by the accelerometer updates; the
    filter's coherent scale-factor noise (which a real gyro needs) lets them pull harder right after the
    180 deg/s rolls, so the bound is 0.08 deg, a tenth of the paper's flight figures."""
    r = synth()
    est = run_ahrs(r.log, r.meta, grid=r.grid)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    assert np.max(np.abs(np.degrees(err["eps_n"]))) < 0.08
    assert np.all(np.isfinite(est.q_nb)) and np.all(np.isfinite(est.P_att_n))


def test_gyro_only_strapdown_noiseless_holds_attitude():
    r = synth()
    est = run_ahrs(r.log, r.meta, variant="gyro_only", grid=r.grid)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    e0 = np.degrees(err["eps_n"][0])
    drift = np.degrees(err["eps_n"]) - e0
    assert np.max(np.abs(drift)) < 0.01  # coning + Earth/transport rate: the strapdown alone is exact


@pytest.mark.slow
def test_monte_carlo_accuracy_and_nees():
    """Table 1/2 grade sensors, 5 seeds: per-run RMS gates and the Monte Carlo NEES band."""
    seeds = range(5)
    rms, nees = [], []
    for s in seeds:
        r = synth(errors=TABLE12, seed=100 + s)
        est = run_ahrs(r.log, r.meta, grid=r.grid)
        err = attitude_errors_deg(est.q_nb, r.q_nb)
        ok = np.abs(err["pitch_true"]) < 80
        rms.append(_rms(err, ok))
        eps = err["eps_n"]
        nees.append(np.einsum("ni,ni->n", eps, np.linalg.solve(est.P_att_n, eps[..., None])[..., 0]))
    rms = np.array(rms)
    print("per-run RMS roll/pitch/heading deg:\n", np.round(rms, 3))
    assert np.all(rms[:, :2] < 0.25) and np.all(rms[:, 2] < 0.4)
    m = len(seeds)
    avg = np.mean(nees, axis=0)[1:]
    lo, hi = chi2.ppf([0.025, 0.975], 3 * m) / m
    inside = np.mean((avg > lo) & (avg < hi))
    print(f"NEES band [{lo:.2f}, {hi:.2f}], mean {avg.mean():.2f}, inside {inside:.3f}, above {np.mean(avg > hi):.3f}")
    assert np.mean(avg > hi) < 0.10  # never overconfident for more than 10 % of the time
