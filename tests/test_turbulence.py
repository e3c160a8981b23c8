"""The AHRS in light turbulence (MIL-F-8785C Dryden, ``atmosphere: {turbulence: {severity: light}}``): the
demo sampler flown through two turbulence fields, four sensor seeds each.

The accelerometer model of eq. 3 takes the body rates for the rotation of the flight path; in turbulence the
airframe oscillates about a path that does not follow it, the model is off by metres per second squared, and
the innovation gate rejects most accelerometer updates (docs/turbulence.md).  The filter's self-check must
say so; the accuracy it then reaches is far from the paper's (a strict xfail with the measured values).  The
air-data INS (``airdata_ins``, :mod:`ahrs.ins`) integrates the accelerometers instead and meets them."""

import functools

import numpy as np
import pytest
from flights import SCENARIOS, flown

from ahrs.estimate import ACCEL_REJECTED_WARN
from ahrs.run import field_grid
from runner.flight import fly
from runner.pipeline import run_seed
from runner.scenario import Atmosphere, Turbulence, load_scenario

SENSOR_SEEDS = range(500, 504)
TURBULENCE_SEEDS = (1, 2)
PAPER_LIMIT_DEG = {"tilt": 0.8, "heading_eps": 1.0}  # the demo's gates: the paper's table 4


@functools.cache
def demo_in_turbulence(seed: int):
    sc, ac = load_scenario(SCENARIOS / "demo.yaml")
    sc = sc.model_copy(update={"atmosphere": Atmosphere(turbulence=Turbulence(severity="light", seed=seed))})
    return fly(sc, ac)


@functools.cache
def runs(turbulent: bool, variant: str = "paper9_sf"):
    """(tilt RMS, eps_D RMS, share of rejected accelerometer updates) per run."""
    flights = [demo_in_turbulence(s) for s in TURBULENCE_SEEDS] if turbulent else [flown("demo")]
    out = []
    for f in flights:
        grid = field_grid(f.truth.lat[0], f.truth.lon[0], 2026.45)
        for s in SENSOR_SEEDS:
            m = run_seed(f, s, swing=flown("swing"), grid=grid, detail=False, variant=variant).score.flat()
            out.append([m["tilt_rms_deg"], m["heading_eps_rms_deg"], m["accel_rejected_frac"]])
    out = np.array(out)
    print(f"demo {'light turbulence' if turbulent else 'calm'}, {variant}: p95 tilt / eps_D RMS "
          f"{np.round(np.percentile(out[:, :2], 95, axis=0), 3)} deg, rejected updates "
          f"{np.round(out[:, 2].min(), 3)}-{np.round(out[:, 2].max(), 3)}")
    return out


@pytest.mark.slow
def test_turbulence_is_flown():
    """The turbulence reaches the aircraft: gusts of about a metre per second, a different field per seed."""
    w1, w2 = (demo_in_turbulence(s).truth.wind_n for s in TURBULENCE_SEEDS)
    assert 0.3 < float(np.std(w1)) < 3.0
    assert not np.allclose(w1[: len(w2)], w2[: len(w1)])
    assert float(np.abs(flown("demo").truth.wind_n).max()) < 1e-6  # calm air


@pytest.mark.slow
def test_self_check_flags_turbulence_and_not_calm_air():
    """Every turbulent run rejects more than the warning threshold of its accelerometer updates, every
    calm-air run of the same sortie less."""
    assert np.all(runs(True)[:, 2] > ACCEL_REJECTED_WARN)
    assert np.all(runs(False)[:, 2] < ACCEL_REJECTED_WARN)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "light turbulence: p95 of per-run tilt / eps_D RMS 3.8 / 4.5 deg over these 8 runs (calm air 0.16 / 0.09), "
    "against the paper's 0.8 / 1.0; 75-77 % of the accelerometer updates are gated out (calm 19 %): the "
    "body-rate model of the flight path's rotation does not hold (docs/turbulence.md)"))
def test_light_turbulence_meets_the_papers_figures():
    p95 = np.percentile(runs(True)[:, :2], 95, axis=0)
    assert p95[0] <= PAPER_LIMIT_DEG["tilt"] and p95[1] <= PAPER_LIMIT_DEG["heading_eps"], p95


@pytest.mark.slow
def test_airdata_ins_meets_the_papers_figures_in_light_turbulence():
    """The same 8 turbulent runs with the air-data INS: a gust moves its velocity by the gust's metre per second
    instead of its acceleration model by ``V`` times the airframe's oscillation rate.  Measured: p95 tilt /
    eps_D RMS 0.50 / 0.62 deg (paper9_sf 3.8 / 4.5), most of it the start (the 3-s alignment is 3-5 deg out
    in gusts, its covariance now says so, and the INS takes a minute to converge on this 4.5-minute sortie)."""
    p95 = np.percentile(runs(True, "airdata_ins")[:, :2], 95, axis=0)
    assert p95[0] <= PAPER_LIMIT_DEG["tilt"] and p95[1] <= PAPER_LIMIT_DEG["heading_eps"], p95


@pytest.mark.slow
def test_airdata_ins_in_calm_air_keeps_the_default_filters_accuracy():
    """The same INS on the calm demo, sensor seeds 500-503, against paper9_sf on the same logs: p95 tilt /
    eps_D RMS 0.140 / 0.085 deg measured (paper9_sf 0.16 / 0.09); it may be at most 10 % worse per axis."""
    ins_p95 = np.percentile(runs(False, "airdata_ins")[:, :2], 95, axis=0)
    base_p95 = np.percentile(runs(False)[:, :2], 95, axis=0)
    assert np.all(ins_p95 <= 1.1 * base_p95), (ins_p95, base_p95)
