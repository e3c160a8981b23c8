"""CI's accuracy gates: every shipped scenario's Monte Carlo campaign, as `ahrs-testbed run` runs it.

Each scenario's ``monte_carlo:`` block sets the seeds and its ``gates:`` block the limits (the paper's
table 4 for the sorties, its table 3 for the swing); a failed gate makes ``run`` exit 4 naming it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from runner.cli import main
from runner.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
GATED = [p for p in sorted(SCENARIOS.glob("*.yaml")) if load_scenario(p)[0].gates]


def test_every_shipped_scenario_has_gates_and_enough_seeds():
    assert {p.stem for p in GATED} == {p.stem for p in SCENARIOS.glob("*.yaml")}
    for p in GATED:
        assert load_scenario(p)[0].monte_carlo.seeds >= 6, p.name


@pytest.mark.parametrize("path", GATED, ids=lambda p: p.stem)
def test_monte_carlo_gates_pass(path, tmp_path, capsys):
    rc = main(["run", str(path), "--results", str(tmp_path), "--rerun", "none", "--quiet", "--no-compare"])
    err = capsys.readouterr().err
    (metrics,) = tmp_path.rglob("metrics.json")
    m = json.loads(metrics.read_text())
    summary = {g["gate"]: (round(g["value"], 4), g["limit"]) for g in m["gates"]}
    assert rc == 0, f"{path.name}: {err.strip()} {summary}"
    assert m["gates_passed"] and len(m["gates"]) == len(load_scenario(path)[0].gates)
    assert m["monte_carlo"]["n_runs"] == load_scenario(path)[0].monte_carlo.seeds
