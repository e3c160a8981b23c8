"""`ahrs-testbed fly`: run directories, no overwrite, atmosphere options."""

from __future__ import annotations

import json
import math

import numpy as np

from runner.cli import main
from runner.flight import fly
from runner.results import RunDir
from runner.scenario import load_scenario
from runner.truth_io import read_truth

SHORT = """\
name: short
aircraft: f16
start: {lat_deg: 40, lon_deg: 116, alt_m: 5000, tas_mps: 250, heading_deg: 90, date: 2026-06-15}
segments:
  - {type: cruise, duration_s: 4}
  - {type: aileron_roll, rolls: 1, rate_deg_s: 150}
"""


def test_fly_writes_a_complete_run_and_never_overwrites(tmp_path, capsys):
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    results = tmp_path / "results"
    assert main(["fly", str(scen), "--results", str(results), "--quiet"]) == 0
    assert main(["fly", str(scen), "--results", str(results), "--quiet"]) == 0
    runs = sorted(p for p in (results / "short").iterdir())
    assert len(runs) == 2 and all(not p.name.startswith(".") for p in runs)
    for run in runs:
        assert {p.name for p in run.iterdir()} == {"truth.parquet", "scenario.yaml", "flight.json"}
        summary = json.loads((run / "flight.json").read_text())
        assert summary["segments"] == ["0:cruise", "1:aileron_roll"]
    truth = read_truth(runs[0] / "truth.parquet")
    assert abs(truth.t_s[-1] - summary["duration_s"]) < 1e-9
    assert (runs[0] / "scenario.yaml").read_text() == SHORT


def test_results_that_is_a_file_is_refused_before_flying(tmp_path, capsys):
    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    (tmp_path / "afile").write_text("mine")
    for cmd in (["fly"], ["run", "--swing", "none"]):
        assert main([*cmd, str(scen), "--results", str(tmp_path / "afile"), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "afile: --results: exists and is not a directory" in err[0]
    assert (tmp_path / "afile").read_text() == "mine"


def test_a_file_in_place_of_the_run_directory_is_refused_before_flying(tmp_path, capsys, monkeypatch):
    """``results/<scenario>`` taken by a file: one line naming it, exit 2, before the flight (fly is not called)."""
    import runner.flight

    scen = tmp_path / "short.yaml"
    scen.write_text(SHORT)
    name = load_scenario_text(SHORT)[0].name
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / name).write_text("mine")

    def no_flight(*a, **k):
        raise AssertionError("flew before checking the run directory")

    monkeypatch.setattr(runner.flight, "fly", no_flight)
    assert main(["fly", str(scen), "--results", str(tmp_path / "res"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"res/{name}: exists and is not a directory" in err[0]
    assert (tmp_path / "res" / name).read_text() == "mine"


def test_failed_run_leaves_nothing_that_looks_complete(tmp_path):
    """A failed run removes its partial directory and the directories it made for it (a new results root,
    results/<scenario>), but none that held anything before."""
    root = tmp_path / "results"

    def fail():
        try:
            with RunDir(root, "x") as run:
                (run.path / "truth.parquet").write_text("half")
                raise RuntimeError("boom")
        except RuntimeError:
            pass

    fail()
    assert not root.exists()
    (root / "x" / "earlier").mkdir(parents=True)
    fail()
    assert [p.name for p in (root / "x").iterdir()] == ["earlier"]


def test_wind_separates_air_and_ground_velocity():
    # flying east into a 20 m/s wind from the east: the wind blows west, (0, -20, 0) in NED
    wind = "atmosphere: {wind: {speed_mps: 20, from_deg: 90}}\nsegments:"
    truth = fly(*load_scenario_text(SHORT.replace("segments:", wind))).truth
    np.testing.assert_allclose(truth.wind_n[-1], [0.0, -20.0, 0.0], atol=1e-6)
    late = truth.t_s > 2.0
    v_air_n = truth.v_n - truth.wind_n
    np.testing.assert_allclose(np.linalg.norm(v_air_n, axis=1)[late], truth.tas[late], rtol=3e-3)
    ground = np.linalg.norm(truth.v_n, axis=1)[late]
    assert np.abs(ground - (truth.tas[late] - 20.0)).max() < 1.0


def test_turbulence_is_seeded():
    base = SHORT.replace("segments:", "atmosphere: {turbulence: {severity: moderate, seed: SEED}}\nsegments:")
    runs = [fly(*load_scenario_text(base.replace("SEED", str(s)))).truth for s in (1, 1, 2)]
    np.testing.assert_array_equal(runs[0].omega_ib_b, runs[1].omega_ib_b)
    assert not np.array_equal(runs[0].omega_ib_b, runs[2].omega_ib_b)
    calm = fly(*load_scenario_text(SHORT)).truth
    assert np.std(runs[0].nz_g[: 3000]) > 3 * np.std(calm.nz_g[: 3000]) + 1e-6
    assert math.isfinite(float(runs[2].q_nb.sum()))


def load_scenario_text(text, _n=[0]):  # noqa: B006 - a counter for unique temp names
    import tempfile
    from pathlib import Path

    _n[0] += 1
    d = Path(tempfile.mkdtemp())
    p = d / f"s{_n[0]}.yaml"
    p.write_text(text)
    return load_scenario(p)


WIND_UP = """\
name: wind_up
aircraft: f16
start: {lat_deg: 40, lon_deg: 116, alt_m: 9000, tas_mps: 150, heading_deg: 90, date: 2026-06-15}
segments:
  - {type: cruise, duration_s: 2}
  - {type: wind_up_turn, g_start: 2, g_end: 7, duration_s: 4}
"""


def test_fly_records_the_g_asked_and_flown_and_warns_when_they_differ(tmp_path, capsys):
    """flight.json has the g each segment asked for next to the g it held for a second and its peak; a wind-up
    to 7 g at 150 m/s and 9 km has not the lift for it (about 2.5 g), so it holds less than 85 % of it and that
    is one warning line on stderr, the exit status unchanged."""
    from runner.segment_loads import G_TOLERANCE, SegmentLoad, held_load, load_warnings

    scen = tmp_path / "wind_up.yaml"
    scen.write_text(WIND_UP)
    assert main(["fly", str(scen), "--results", str(tmp_path / "r"), "--quiet"]) == 0
    (run,) = (tmp_path / "r" / "wind_up").iterdir()
    (load,) = json.loads((run / "flight.json").read_text())["segment_loads"]  # the cruise asks for no g
    truth = read_truth(run / "truth.parquet")
    mine = truth.segment == 1
    held, peak = held_load(truth.t_s[mine], truth.nz_g[mine]), float(truth.nz_g[mine].max())
    assert load["index"] == 1 and load["name"] == "1:wind_up_turn" and load["requested_g"] == 7.0
    assert math.isclose(load["held_g"], held, abs_tol=1e-3) and math.isclose(load["peak_g"], peak, abs_tol=1e-3)
    assert 1.5 < held <= peak < 7.0 * (1.0 - G_TOLERANCE) and load["missed"] is True
    warn = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    (expected,) = load_warnings([SegmentLoad(1, "1:wind_up_turn", 7.0, held, peak)])
    assert warn == [f"ahrs-testbed fly: warning: {expected}"]
    assert expected.startswith(f"segment 1 (1:wind_up_turn) asked for 7 g and held {held:.2f} g for 1 s (")
