"""Ablation variants and the imufusion peer on the same log (runner.compare)."""

from __future__ import annotations

import math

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
