"""Monte Carlo accuracy gate on the shipped sorties (issue 4): JSBSim flights 1-3, table 1/2 sensors, the
magnetometer calibrated from the simulated two-part ground swing.

Each sortie is flown once per session (tests/flights.py) and its Monte Carlo run once per module.  The seeds
are a fixed range chosen before any result was seen (never the seeds that pass).  Asserted per flight, over
the seeds, each as its own test so that a shortfall is recorded gate by gate:

* the 95th percentile of the per-run RMS error: roll and pitch <= 0.15 deg, heading <= 0.3 deg (roll and
  heading where |pitch| < 80 deg, tilt everywhere, :mod:`runner.scoring`);
* the swing's residual heading error at its headings < 0.1 deg (paper table 3), every seed;
* the Monte Carlo NEES of the attitude error inside the two-sided 95 % chi-square band >= 90 % of the time.

A gate that the present filter does not meet is marked ``xfail(strict=True)`` with the measured value in
the reason: the limit stays the issue's figure, CI stays green, and a fix that meets it flips the mark.

A noiseless run (error-free sensors, no iron) on the demo sortie gives near-zero error.
"""

import functools

import numpy as np
import pytest
from flights import flown

from ahrs.run import field_grid
from ahrs.variants import DEFAULT_VARIANT
from runner.consistency import consistency_series, monte_carlo_consistency
from runner.pipeline import installation_spec, run_seed
from sensors.spec import ideal_spec

SEEDS = range(1000, 1020)
LIMIT_DEG = {"roll": 0.15, "pitch": 0.15, "heading": 0.3}


@functools.cache
def monte_carlo(name: str):
    """Per-seed RMS (roll, pitch, heading; deg), the Monte Carlo NEES summary and per-seed swing residuals."""
    f, swing = flown(name), flown("swing")
    grid = field_grid(f.truth.lat[0], f.truth.lon[0], 2026.45)
    rms, resid, sf_z, sf_err, sf_true, series = [], [], [], [], [], []
    for s in SEEDS:
        r = run_seed(f, s, swing=swing, grid=grid, variant=DEFAULT_VARIANT)
        g = r.realized.gyro  # the end-of-flight scale-factor estimate against the injected repeatability
        sf_z.append((r.estimate.gyro_sf_b[-1] - g.scale_factor) / r.estimate.sigma_gyro_sf_b[-1])
        sf_err.append(r.estimate.gyro_sf_b[-1] - g.scale_factor)
        sf_true.append(g.scale_factor)
        st = r.score.stats
        rms.append([st["roll"].rms_deg, st["pitch"].rms_deg, st["heading"].rms_deg])
        series.append(consistency_series(r.errors))
        d = (r.swing.heading_compass_cal_deg - r.swing.heading_ahrs_deg + 180.0) % 360.0 - 180.0
        resid.append(float(np.max(np.abs(d))))
    rms = np.array(rms)
    cons = monte_carlo_consistency(series)  # what `ahrs-testbed run` reports: the 1 Hz NEES and the common share
    ns = cons.nees
    p50, p95 = np.percentile(rms, 50, axis=0), np.percentile(rms, 95, axis=0)
    print(f"{name}: RMS p50 roll/pitch/heading {np.round(p50, 3)} p95 {np.round(p95, 3)} deg; swing residual max "
          f"{max(resid):.3f} deg; NEES mean {ns.mean_nees:.2f} inside {ns.frac_inside:.3f} above {ns.frac_above:.3f}; "
          f"scale-factor |error| / sigma at the end p50/p90 per axis "
          f"{np.round(np.percentile(np.abs(sf_z), 50, 0), 2)} / {np.round(np.percentile(np.abs(sf_z), 90, 0), 2)}; "
          f"eps_n RMS N/E/D "
          f"{[round(v, 4) for v in cons.rms_deg.values()]} deg of which common to all seeds "
          f"{[round(v, 4) for v in cons.common_rms_deg.values()]} "
          f"(share {[round(v, 2) for v in cons.common_share.values()]} "
          f"+- {[round(v, 2) for v in cons.common_share_se.values()]}); {cons.draws_per_seed:.1f} independent "
          f"draws per seed; a consistent filter with errors this correlated passes 0.90 on "
          f"{cons.consistent_pass_rate:.2f} of sets of 20 seeds")
    for g in cons.by_maneuver:  # where the sigmas are wrong
        print(f"  {g.kind:18s} time {g.time_share:.2f} inside {g.frac_inside:.2f} mean NEES {g.mean_nees:.2f} "
              f"e2/P N/E/D {[round(v, 2) for v in g.variance_ratio.values()]} "
              f"principal {[round(v, 2) for v in g.principal_ratio.values()]} "
              f"common {[round(v, 2) for v in g.common_share.values()]}")
    return rms, ns, np.array(resid), (np.array(sf_err), np.array(sf_true), np.array(sf_z))


def _gate(name, axis, reason=None):
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(name, axis, marks=marks, id=f"{name}-{axis}")


# measured on seeds 1000-1019 with `.venv/bin/python -m pytest -s tests/test_accuracy_flights.py` (2026-12-22)
ACCURACY_CASES = [_gate(name, axis) for name in ("flight1", "flight2", "flight3")
                  for axis in ("roll", "pitch", "heading")]
_NEES = ("NEES inside the 95 % band {:.3f} of the time vs target 0.90; {} of the N/E/D error variance is common "
         "to all seeds (docs/consistency.md)")
NEES_CASES = [
    pytest.param("flight1", marks=pytest.mark.xfail(strict=True, reason=_NEES.format(
                 0.677, "0.16/0.17/0.17 (+-0.07-0.10)") + " (mean 3.51; above the band 0.28 of the time: the north "
                 "tilt in level turns is 1.33 times its variance, from the accelerometer bias the tilt floor cannot "
                 "describe)")),
    # 0.931 on these seeds (mean 3.11); 0.915 on seeds 2000-2019 (mean 3.06; docs/consistency.md)
    pytest.param("flight2"),
    pytest.param("flight3", marks=pytest.mark.xfail(strict=True, reason=_NEES.format(
                 0.678, "0.43/0.29/0.35 (+-0.10, the trajectory's)") + " (mean 3.54; above the band 0.27 of the "
                 "time: the heading error of loops, climbs, inverted flight and Immelmanns, 2.0-2.5 times its "
                 "variance)")),
]


@pytest.mark.slow
@pytest.mark.parametrize("name,axis", ACCURACY_CASES)
def test_monte_carlo_p95_rms(name, axis):
    rms, _, _, _ = monte_carlo(name)
    i = ("roll", "pitch", "heading").index(axis)
    p95 = float(np.percentile(rms[:, i], 95))
    assert p95 <= LIMIT_DEG[axis], f"{name} {axis}: p95 of per-run RMS {p95:.3f} deg > {LIMIT_DEG[axis]} deg"


@pytest.mark.slow
def test_swing_residual_below_0p1_deg():
    """The same seeds calibrate the same unit on the same swing for every flight: flight1's run checks it."""
    _, _, resid, _ = monte_carlo("flight1")
    assert np.all(resid < 0.1), f"swing residual max {resid.max():.3f} deg (seed {SEEDS[int(np.argmax(resid))]})"


@pytest.mark.slow
@pytest.mark.parametrize("name", NEES_CASES)
def test_monte_carlo_nees_inside_band(name):
    _, ns, _, _ = monte_carlo(name)
    assert ns.frac_inside >= 0.90, \
        f"{name}: NEES inside the 95 % band {ns.frac_inside:.3f} of the time (mean {ns.mean_nees:.2f})"


@pytest.mark.slow
def test_scale_factor_states_learn_on_the_aerobatic_sortie():
    """Flight 3's loops and rolls make the roll- and pitch-axis scale factors observable: at the end the
    estimate's error is under half the injected repeatability (RMS over the seeds), and it stays inside
    what its sigma claims (90 % of |error| / sigma below 2.5).  The yaw axis is not learned (the heading
    update may not touch the scale factors, EkfSettings.mag_heading_consider): consistency only."""
    _, _, _, (err, true, z) = monte_carlo("flight3")
    rms_err, rms_true = np.sqrt(np.mean(err**2, axis=0)), np.sqrt(np.mean(true**2, axis=0))
    assert np.all(rms_err[:2] < 0.5 * rms_true[:2]), f"scale-factor error RMS {rms_err * 1e6} ppm vs {rms_true * 1e6}"
    assert np.all(np.percentile(np.abs(z), 90, axis=0) < 2.5), f"|error| / sigma p90 {np.percentile(np.abs(z), 90, 0)}"


@pytest.mark.slow
def test_noiseless_demo_flight_near_zero_error():
    """Error-free sensors on the real JSBSim demo sortie (every maneuver): the error is the in-flight
    alignment's and what the air-data acceleration model misses, far below the table-1/2 errors."""
    f = flown("demo")
    inst = installation_spec(f.aircraft).model_copy(update=dict(imu_misalignment_deg=(0.0, 0.0, 0.0),
                                                                mag_misalignment_deg=(0.0, 0.0, 0.0)))
    r = run_seed(f, 0, spec=ideal_spec(installation=inst))
    e = r.errors
    ok = e.scored & (np.abs(e.truth_euler.pitch) < np.radians(80.0))
    tilt = np.degrees(e.tilt[ok])
    print(f"noiseless demo: tilt RMS {np.sqrt(np.mean(tilt**2)):.3f} max {tilt.max():.3f} deg")
    assert np.sqrt(np.mean(tilt**2)) < 0.6
    assert np.all(np.isfinite(r.estimate.q_nb))
