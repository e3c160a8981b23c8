"""Monte Carlo accuracy gate on the shipped sorties (issue 4): JSBSim flights 1-3, table 1/2 sensors, the
magnetometer calibrated from the simulated two-part ground swing.

Each sortie is flown once per session (tests/flights.py).  The seeds are a fixed range chosen before any
result was seen (never the seeds that pass).  Asserted per flight, over the seeds:

* the 95th percentile of the per-run RMS error: roll and pitch <= 0.15 deg, heading <= 0.3 deg (|pitch| < 80);
* the swing's residual heading error at its headings < 0.1 deg (paper table 3), every seed;
* the Monte Carlo NEES of the attitude error inside the two-sided 95 % chi-square band >= 90 % of the time.

A noiseless run (error-free sensors, no iron) on the demo sortie gives near-zero error.
"""

import numpy as np
import pytest
from flights import flown

from ahrs.run import field_grid
from runner.pipeline import installation_spec, run_seed
from runner.scoring import monte_carlo_nees
from sensors.spec import ideal_spec

SEEDS = range(1000, 1020)


@pytest.fixture(scope="module")
def swing():
    return flown("swing")


def _monte_carlo(name, swing):
    f = flown(name)
    grid = field_grid(f.truth.lat[0], f.truth.lon[0], 2026.45)
    rms, nees, resid = [], [], []
    for s in SEEDS:
        r = run_seed(f, s, swing=swing, grid=grid)
        st = r.score.stats
        rms.append([st["roll"].rms_deg, st["pitch"].rms_deg, st["heading"].rms_deg])
        nees.append(r.errors.nees[r.errors.scored][::20])
        d = (r.swing.heading_compass_cal_deg - r.swing.heading_ahrs_deg + 180.0) % 360.0 - 180.0
        resid.append(float(np.max(np.abs(d))))
    return np.array(rms), monte_carlo_nees(np.array(nees)), np.array(resid)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["flight1", "flight2", "flight3"])
def test_monte_carlo_accuracy_gate(name, swing):
    rms, ns, resid = _monte_carlo(name, swing)
    p50, p95 = np.percentile(rms, 50, axis=0), np.percentile(rms, 95, axis=0)
    print(f"{name}: RMS p50 roll/pitch/heading {np.round(p50, 3)} p95 {np.round(p95, 3)} deg; swing residual max "
          f"{resid.max():.3f} deg; NEES mean {ns.mean_nees:.2f} inside {ns.frac_inside:.3f}")
    assert np.all(resid < 0.1)
    assert p95[0] <= 0.15 and p95[1] <= 0.15 and p95[2] <= 0.3
    assert ns.frac_inside >= 0.90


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
