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
    assert names[0] == "paper9 (this run)" and c.metrics[names[0]] == rep.score.flat()
    assert set(ABLATIONS) <= set(names) and any(n.startswith("imufusion (gain ") for n in names)
    # the peer keeps the best gain of its sweep, and the ratio is its RMS over ours
    assert c.imufusion_gain == min(c.imufusion_sweep_rms_deg, key=c.imufusion_sweep_rms_deg.get)
    peer = c.metrics[f"imufusion (gain {c.imufusion_gain:g})"]
    ours = rep.score.flat()
    assert math.isclose(c.ratio_imufusion_to_ours["tilt_rms_deg"], peer["tilt_rms_deg"] / ours["tilt_rms_deg"])
    # the variants really differ from the paper's filter (they are not the same estimate relabelled)
    assert len({round(c.metrics[v]["tilt_rms_deg"], 9) for v in ("paper9 (this run)",) + ABLATIONS}) == 4
    assert c.to_dict()["imufusion"]["gain"] == c.imufusion_gain
