"""Ablation variants and the imufusion peer on the same log (runner.compare)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flights import flown

from runner.compare import ABLATIONS, compare
from runner.pipeline import run_seed, sensor_spec


def test_variants_and_peer_are_scored_on_the_same_log():
    flight, swing = flown("demo"), flown("swing")
    spec = sensor_spec(flight.scenario, flight.aircraft)
    rep = run_seed(flight, 3, swing=swing, spec=spec)
    c = compare(flight, rep, spec, gains=(0.005, 0.02, 0.1))
    names = list(c.metrics)
    this = f"{rep.estimate.variant} (this run)"
    assert rep.estimate.variant == "paper9_sf" and names[0] == this and c.metrics[this] == rep.score.flat()
    others = tuple(v for v in ABLATIONS if v != rep.estimate.variant)
    assert "paper9" in others and set(others) <= set(names) and rep.estimate.variant not in names
    assert any(n.startswith("imufusion (gain ") for n in names)
    # the peer keeps the best gain of its sweep, and the ratio is its RMS over ours
    assert c.imufusion_gain == min(c.imufusion_sweep_rms_deg, key=c.imufusion_sweep_rms_deg.get)
    peer = c.metrics[f"imufusion (gain {c.imufusion_gain:g})"]
    ours = rep.score.flat()
    assert math.isclose(c.ratio_imufusion_to_ours["tilt_rms_deg"], peer["tilt_rms_deg"] / ours["tilt_rms_deg"])
    # the variants really differ from the paper's filter (they are not the same estimate relabelled)
    assert len({round(c.metrics[v]["tilt_rms_deg"], 9) for v in (this,) + others}) == 1 + len(others)
    assert c.to_dict()["imufusion"]["gain"] == c.imufusion_gain


# Issue #6: our AHRS beats imufusion (its gain swept on the run, best kept) by a wide margin on every shipped
# sortie.  The sorties are 4.5-43 min long, so the short demo gets several seeds and each long flight one; the
# seeds are fixed here before any result was seen.  "Wide": the peer's RMS at least twice ours per axis at the
# median over seeds, and at least 1.5 times on every seed (on the demo, seeds 500-511 measured 1.9-14x).
PEER_SEEDS = {"demo": range(600, 606), "flight1": [610], "flight2": [611], "flight3": [612]}


@pytest.mark.parametrize("name", list(PEER_SEEDS))
def test_wide_margin_over_imufusion_on_every_shipped_sortie(name):
    flight, swing = flown(name), flown("swing")
    spec = sensor_spec(flight.scenario, flight.aircraft)
    ratios = []
    for seed in PEER_SEEDS[name]:
        rep = run_seed(flight, seed, swing=swing, spec=spec)
        c = compare(flight, rep, spec, variants=())
        ratios.append([c.ratio_imufusion_to_ours[f"{ax}_rms_deg"] for ax in ("roll", "pitch", "heading")])
    ratios = np.array(ratios)
    print(f"\n{name}: imufusion / ours RMS roll, pitch, heading per seed\n{np.round(ratios, 2)}")
    assert np.all(np.median(ratios, axis=0) >= 2.0), np.round(ratios, 2)
    assert np.all(ratios >= 1.5), np.round(ratios, 2)
