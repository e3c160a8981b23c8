"""``ahrs-testbed run`` end to end on a 40 s piece of the demo sortie (and a short compass swing)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ahrs.variants import DEFAULT_VARIANT
from runner import cmd_run
from runner.cli import main
from runner.scenario import SCENARIO_DIR, gate_metric_names

SHORT = """\
name: short
description: A 40 s piece of the demo sampler (tests).
aircraft: f16
start: {{lat_deg: 40.08, lon_deg: 116.58, alt_m: 5000, tas_mps: 290, heading_deg: 30, date: 2026-06-15}}
segments:
  - {{type: cruise, duration_s: 3}}
  - {{type: aileron_roll, rolls: 1, rate_deg_s: 150, direction: right}}
  - {{type: hesitation_roll, points: 4, rate_deg_s: 150, pause_s: 0.5, direction: left}}
  - {{type: level_turn, bank_deg: 70, heading_change_deg: 60, direction: left}}
  - {{type: cruise, duration_s: 10}}
{extra}
"""

SWING = """\
name: swing_short
description: A quick two-pad compass swing (tests).
aircraft: f16
start: {lat_deg: 40.08, lon_deg: 116.58, alt_m: 35, tas_mps: 0, heading_deg: 352.5, date: 2026-06-15}
rates: {sim_hz: 400}
segments:
  - {type: ground_swing, label: swing_level, start_heading_deg: 352.5, rate_deg_s: 20.0, turns: 1,
     direction: right, settle_s: 5, pitch_deg: 0.6, gear_wobble_deg: 0.05}
  - {type: ground_swing, label: swing_nose_up, start_heading_deg: 352.5, rate_deg_s: 20.0, turns: 1,
     direction: left, settle_s: 5, pitch_deg: 4.0, gear_wobble_deg: 0.05}
"""

RUN_FILES = {
    "scenario.yaml", "swing.yaml", "campaign.json", "truth.parquet", "sensor_log.parquet", "sensor_meta.yaml",
    "realized_errors.yaml", "realized_series.parquet", "estimate.parquet", "errors.parquet", "mag_cal.yaml",
    "metrics.json", "filter_settings.yaml", "runs.parquet", "report.html", "recording.rrd", "seeds",
}


def write_short(d: Path, extra: str = "", name: str = "short.yaml") -> Path:
    p = Path(d) / name
    p.write_text(SHORT.format(extra=extra))
    return p


def write_swing(d: Path) -> Path:
    p = Path(d) / "swing_short.yaml"
    p.write_text(SWING)
    return p


def complete_runs(results: Path, name: str = "short") -> list[Path]:
    parent = results / name
    return sorted(p for p in parent.iterdir() if not p.name.startswith(".")) if parent.is_dir() else []


def partial_runs(results: Path, name: str = "short") -> list[Path]:
    parent = results / name
    return sorted(p for p in parent.iterdir() if p.name.startswith(".")) if parent.is_dir() else []


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    return {"short": write_short(d), "swing": write_swing(d), "dir": d}


@pytest.fixture(scope="module")
def single(inputs, tmp_path_factory):
    """One complete single-seed run with the default outputs (Rerun saved in the run directory)."""
    results = tmp_path_factory.mktemp("results")
    rc = main(["run", str(inputs["short"]), "--swing", str(inputs["swing"]), "--results", str(results), "--quiet"])
    return rc, results


def test_single_run_writes_a_complete_run_directory(single):
    rc, results = single
    assert rc == 0
    runs = complete_runs(results)
    assert len(runs) == 1 and not partial_runs(results)
    run = runs[0]
    assert {p.name for p in run.iterdir()} == RUN_FILES
    m = json.loads((run / "metrics.json").read_text())
    for key in ("scenario", "variant", "seed", "seeds", "score", "calibration", "card_truth", "monte_carlo", "gates",
                "gates_passed", "stage_wall_s", "segment_loads"):
        assert key in m, key
    assert m["scenario"] == "short" and m["seeds"] == [0] and m["monte_carlo"]["n_runs"] == 1
    flat = m["score"]["flat"]
    for key in ("roll_rms_deg", "pitch_rms_deg", "heading_rms_deg", "tilt_rms_deg", "heading_eps_rms_deg"):
        assert flat[key] is not None and 0.0 <= flat[key] < 45.0, key
    assert {s["name"] for s in m["score"]["segments"]} >= {"1:aileron_roll", "3:level_turn"}
    # the estimate covers the flight and its errors match the metrics
    est = pq.read_table(run / "estimate.parquet")
    err = pq.read_table(run / "errors.parquet")
    truth = pq.read_table(run / "truth.parquet")
    assert est.num_rows == err.num_rows > 1000 and truth.num_rows > est.num_rows
    assert est.column("t_s")[-1].as_py() == pytest.approx(truth.column("t_s")[-1].as_py(), abs=0.05)
    roll = err.column("roll_err_deg").to_numpy()[err.column("scored").to_numpy()]
    assert math.sqrt(float((roll**2).mean())) == pytest.approx(flat["roll_rms_deg"], rel=1e-9)
    runs_pq = pq.read_table(run / "runs.parquet")
    assert runs_pq.column("seed").to_pylist() == [0]
    assert runs_pq.column("roll_rms_deg")[0].as_py() == flat["roll_rms_deg"]
    html = (run / "report.html").read_text()
    assert "Compass calibration (table 3 style)" in html and html.count("data:image/png;base64") >= 3
    assert (run / "recording.rrd").stat().st_size > 10_000
    assert m["calibration"]["max_relative_deg"] is not None
    # the card against the injected iron (truth), which table 3 cannot show, in metrics.json and the report
    assert 0.0 < m["card_truth"]["card_level_rms_deg"] < 0.3
    assert m["card_truth"]["card_inverted_rms_deg"] > m["card_truth"]["card_level_rms_deg"]
    assert not any(k.startswith("card_") for k in m["calibration"])  # truth-side figures kept apart
    # what the filter assumed: the defaults with the installation's lever arm (runner.filter_config)
    fs = m["filter_settings"]
    from runner.pipeline import installation_spec
    from runner.scenario import load_aircraft

    arm = list(installation_spec(load_aircraft("f16")).imu_lever_arm_m)
    assert fs["heading_floor_deg"] == 0.03 and fs["lever_arm_m"] == pytest.approx(arm, abs=1e-9) and arm[0] > 1.0
    assert "Against the injected iron and mounting" in html
    # the up-front gate check knows every metric a run produces (a gate on any of them is accepted)
    row = json.loads((run / "seeds" / "0.json").read_text())
    assert set(row["metrics"]) == set(gate_metric_names(with_swing=True))


def test_rerun_recording_reads_back(single):
    from collections import Counter

    from rerun.chunk import RrdReader

    _, results = single
    run = complete_runs(results)[0]
    reader = RrdReader(run / "recording.rrd")
    rows: Counter = Counter()
    for ch in reader.stream().to_chunks():
        if not ch.is_static:
            rows[ch.entity_path] += ch.num_rows
    n_est = pq.read_metadata(run / "estimate.parquet").num_rows
    assert rows["/attitude_deg/roll"] == rows["/error_deg/heading"] == n_est
    assert rows["/sensors/gyro_dps"] == pq.read_metadata(run / "sensor_log.parquet").num_rows
    assert rows["/events"] >= 1 + 5  # the run line and the five segment starts
    assert reader.recordings()[0].recording_id == f"short-{run.name}"


def test_self_check_warns_on_stderr_and_in_the_report(single, inputs, tmp_path, capsys, monkeypatch):
    """``run`` gives the share of gated-out accelerometer updates per seed; above ``ACCEL_REJECTED_WARN``
    (here made negative so that this calm sortie crosses it) one warning line on stderr and a notice in the
    report, the exit status unchanged."""
    import ahrs.estimate

    first = complete_runs(single[1])[0]
    metrics = json.loads((first / "metrics.json").read_text())
    assert 0.0 <= metrics["score"]["flat"]["accel_rejected_frac"] < ahrs.estimate.ACCEL_REJECTED_WARN
    assert "class='warn'" not in (first / "report.html").read_text()
    monkeypatch.setattr(ahrs.estimate, "ACCEL_REJECTED_WARN", -1.0)
    capsys.readouterr()
    rc = main(["run", str(inputs["short"]), "--swing", "none", "--results", str(tmp_path), "--quiet", "--rerun", "none",
               "--no-compare"])
    assert rc == 0
    warn = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warn) == 2 and warn[0].startswith("ahrs-testbed run: warning: the innovation gate rejected")
    # --swing none: the heading sigma leaves out the uncorrected iron, and the run says so, here and in the page
    assert warn[1] == f"ahrs-testbed run: warning: {cmd_run.NO_CARD_WARNING}"
    page = (complete_runs(tmp_path)[0] / "report.html").read_text()
    assert "<p class='warn'>Warning: the innovation gate rejected" in page
    assert page.count("<p class='warn'>Warning: no compass swing (swing: none)") == 1


def test_second_run_never_overwrites(single, inputs):
    _, results = single
    first = complete_runs(results)[0]
    before = (first / "metrics.json").read_bytes()
    rc = main(["run", str(inputs["short"]), "--swing", "none", "--results", str(results), "--quiet", "--rerun", "none"])
    assert rc == 0
    runs = complete_runs(results)
    assert len(runs) == 2 and first in runs
    assert (first / "metrics.json").read_bytes() == before
    second = next(r for r in runs if r != first)
    assert not (second / "recording.rrd").exists() and not (second / "mag_cal.yaml").exists()


def test_monte_carlo_table_parquet_and_seed_files(inputs, tmp_path, capsys):
    rc = main(["run", str(inputs["short"]), "--swing", "none", "--seeds", "3", "--first-seed", "7", "--workers", "1",
               "--results", str(tmp_path), "--rerun", "none"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "per-run metrics" in out and "over 3 runs" in out
    (run,) = complete_runs(tmp_path)
    t = pq.read_table(run / "runs.parquet")
    assert t.column("seed").to_pylist() == [7, 8, 9]
    rms = t.column("roll_rms_deg").to_pylist()
    assert len(set(rms)) == 3  # the seeds really draw different sensor errors
    assert sorted(p.name for p in (run / "seeds").iterdir()) == ["7.json", "8.json", "9.json"]
    m = json.loads((run / "metrics.json").read_text())
    agg = m["monte_carlo"]["aggregate"]["roll_rms_deg"]
    assert m["monte_carlo"]["n_runs"] == 3 and agg["max"] == max(rms) and agg["min"] == min(rms)
    assert "Monte Carlo (3 runs)" in (run / "report.html").read_text()
    # the Monte Carlo NEES over the seeds, from the 1 Hz series each seed file carries
    cons = m["monte_carlo"]["consistency"]
    n_t = len(json.loads((run / "seeds" / "7.json").read_text())["consistency"]["t_s"])
    assert cons["nees"]["n_runs"] == 3 and cons["n_samples"] == n_t > 10
    assert cons["nees"]["bound_lo"] < 3.0 < cons["nees"]["bound_hi"] and 0.0 <= cons["nees"]["frac_inside"] <= 1.0
    assert all(0.0 <= cons["common_share"][a] <= 1.0 for a in ("north", "east", "down"))
    assert all(cons["common_rms_deg"][a] <= cons["rms_deg"][a] for a in ("north", "east", "down"))
    # and per maneuver kind: the kinds partition the samples, the NEES of the whole is their weighted mean
    by = cons["by_maneuver"]
    assert len(by) >= 2 and sum(g["n_samples"] for g in by) == cons["n_samples"]
    assert sum(g["time_share"] * g["mean_nees"] for g in by) == pytest.approx(cons["nees"]["mean_nees"], rel=1e-9)
    assert all(g["variance_ratio"]["north"] > 0 for g in by) and "cruise" in {g["kind"] for g in by}
    # the seed files carry the covariance's off-diagonal terms, so the ratios along P's principal axes exist
    assert len(json.loads((run / "seeds" / "7.json").read_text())["consistency"]["cov_n"]) == n_t
    assert all(0 < g["principal_ratio"][k] < 1e3 for g in by for k in ("smallest", "middle", "largest"))
    assert cons["draws_per_seed"] > 0 and cons["frac_inside_by_block"] == []  # 3 seeds: no blocks of 20
    assert cons["consistent_pass_rate"] is None  # NaN in JSON: too few seeds to say
    report = (run / "report.html").read_text()
    assert "Monte Carlo consistency (3 seeds)" in report and "Consistency by maneuver" in report
    assert "e²/λ smallest" in report and "independent draws" in report
    assert "Monte Carlo consistency over 3 seeds" in out and "consistency by maneuver" in out
    assert "independent draws of each seed's error" in out


def test_failing_gate_exits_4_and_names_it(tmp_path, capsys):
    scen = write_short(tmp_path, "monte_carlo: {seeds: 2, first_seed: 3}\n"
                                 "gates: {roll_rms_p95_deg: 1.0e-6, heading_eps_rms_max_deg: 90.0}")
    rc = main(["run", str(scen), "--swing", "none", "--workers", "1", "--results", str(tmp_path / "r"),
               "--rerun", "none", "--quiet"])
    assert rc == cmd_run.EXIT_GATES == 4
    err = capsys.readouterr().err
    assert "roll_rms_p95_deg FAILED" in err and "heading_eps_rms_max_deg" not in err
    (run,) = complete_runs(tmp_path / "r")  # the run itself is complete: it is the result that failed
    m = json.loads((run / "metrics.json").read_text())
    assert m["seeds"] == [3, 4] and m["gates_passed"] is False
    verdict = {g["gate"]: g["passed"] for g in m["gates"]}
    assert verdict == {"roll_rms_p95_deg": False, "heading_eps_rms_max_deg": True}


_OWN_SWING = "(the scenario's own swing: no --swing)"


@pytest.mark.parametrize(
    "extra, argv, needle",
    [
        ("gates: {roll_wobble_p95_deg: 1.0}", [], "roll_wobble_p95_deg"),
        ("gates: {swing_max_relative_max_deg: 1.0}", [], "swing_max_relative_max_deg"),  # no swing: no such metric
        ("", ["--seeds", "0"], "--seeds"),
        ("", ["--seeds", str(10**12)], "--seeds: 1000000000000; allowed: 1 to 100000"),
        ("", ["--workers", "0"], "--workers"),
        ("", ["--rerun", "save", "x.txt"], ".rrd"),
        ("", ["--rerun", "bogus"], "'connect [URL]' or 'none'"),
        ("", ["--swing", "missing.yaml"], "missing.yaml"),
        ("", ["--resume", "nowhere"], "--resume"),
        ("gates: {tilt_rms_p95_degg: 1.0}", [], "gates: unknown gate 'tilt_rms_p95_degg'"),
        ("swing: demo.yaml", [_OWN_SWING], "swing: demo.yaml:"),  # the key that names it, not only the file
        ("swing: nothere.yaml", [_OWN_SWING], "swing: nothere.yaml: no such scenario file"),
        ("", ["--mavlink", "bogus:thing"], "--mavlink bogus:thing: not a MAVLink address"),
        ("", ["--cluster", "notanaddress"], "--cluster notanaddress: not a scheduler address"),
        ("", ["--seeds", "2", "--cluster", "bogus:thing"], "--cluster bogus:thing: not a scheduler address"),
        ("", ["--first-seed", "99999999999999999999999"], "--first-seed 99999999999999999999999: the last seed"),
        ("", ["--first-seed", str(2**63 - 1), "--seeds", "2"], "allowed: first seed + seeds - 1 <= "),
        ("monte_carlo: {seeds: 1, first_seed: 9223372036854775808}", [], "monte_carlo.first_seed"),
        ("", ["--rerun", "connect", "http://x"], "--rerun connect http://x: not a Rerun URL"),
        # rates the sensor synthesis cannot take: refused before the flight, not a traceback after it
        ("rates: {sim_hz: 100}", [], "rates.sim_hz: 100 Hz is below the IMU rate"),
        ("sensors: {imu_rate_hz: 1000}", [], "sensors.imu_rate_hz: 1000 Hz is above the simulation rate"),
        ("sensors: {mag: {rate_hz: 400}}", [], "sensors.mag.rate_hz: 400 Hz is above the IMU rate"),
        ("rates: {sim_hz: 2000}\nsensors: {imu_rate_hz: 1000}", ["--swing", str(SCENARIO_DIR / "swing.yaml")],
         # the rule load_scenario applies to the scenario's own swing (scenario_checks.check_swing_rate), for --swing
         "short.yaml:12: sensors.imu_rate_hz: 1000 Hz is above the simulation rate of the swing "
         f"{SCENARIO_DIR / 'swing.yaml'} (rates.sim_hz 800 Hz), which this unit senses; allowed <= 800, or a swing "
         "with a higher sim_hz, or --swing none"),
        ("gates: {nees_frac_inside_p50: {min: 1.5}}", [], "allowed: a number from 0 to 1"),
    ],
)
def test_bad_input_exit_2_before_any_work(tmp_path, capsys, monkeypatch, extra, argv, needle):
    monkeypatch.setattr("runner.flight.fly", _no_flying)
    scen = write_short(tmp_path, extra)
    swing = [] if "--swing" in argv or _OWN_SWING in argv else ["--swing", "none"]
    argv = [a for a in argv if a != _OWN_SWING]
    rc = main(["run", str(scen), *swing, "--results", str(tmp_path / "r"), "--quiet", *argv])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("inside", [False, True], ids=["before_the_run_directory", "inside_it"])
def test_a_spec_the_synthesis_refuses_is_one_line_exit_2_and_leaves_nothing(tmp_path, capsys, monkeypatch, inside):
    """Past the scenario's checks (disabled here), the synthesis's own refusal (sensors.synthesize.SynthesisError)
    is bad input: one line, exit 2, and no results directory (it used to be a traceback and an empty one)."""
    import runner.scenario

    monkeypatch.setattr(runner.scenario, "check_rates", lambda *a, **k: None, raising=False)
    if inside:  # the same refusal from the seed's own synthesis, inside the partial run directory
        monkeypatch.setattr(cmd_run, "_check_synthesis", lambda *a, **k: None, raising=False)
    scen = write_short(tmp_path, "rates: {sim_hz: 100}")
    results = tmp_path / "r" / "new"
    rc = main(["run", str(scen), "--swing", "none", "--results", str(results), "--quiet", "--rerun", "none"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert f"{scen}: sensors.imu_rate_hz: 200.0 Hz exceeds the truth rate 100 Hz" in err[0]
    assert not (tmp_path / "r").exists()


def _no_flying(*a, **k):
    raise AssertionError("flew although the input is bad")


def _freed_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("argv, needle", [
    (["--seeds", "2", "--cluster", "tcp://127.0.0.1:{port}"], "--cluster tcp://127.0.0.1:{port}: no Dask scheduler"),
    (["--rerun", "connect", "rerun+http://127.0.0.1:{port}/proxy"], "no Rerun Viewer answers at 127.0.0.1:{port}"),
    (["--rerun", "spawn"], "--rerun spawn: no Rerun Viewer executable 'rerun' on PATH"),
])
def test_missing_services_exit_5_before_any_work(tmp_path, capsys, monkeypatch, argv, needle):
    """A scheduler or viewer that is not there is found before the flight (it used to be after all of it)."""
    monkeypatch.setattr("runner.flight.fly", _no_flying)
    monkeypatch.setenv("PATH", str(tmp_path / "no-bin"))  # no rerun executable to spawn
    port = _freed_port()
    scen = write_short(tmp_path)
    rc = main(["run", str(scen), "--swing", "none", "--results", str(tmp_path / "r"), "--quiet",
               *[a.format(port=port) for a in argv]])
    assert rc == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle.format(port=port) in err[0], err
    assert not (tmp_path / "r").exists()


def test_a_file_where_the_runs_go_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("runner.flight.fly", _no_flying)
    scen = write_short(tmp_path)
    (tmp_path / "r").mkdir()
    mine = tmp_path / "r" / "short"
    mine.write_text("my notes")
    rc = main(["run", str(scen), "--swing", "none", "--results", str(tmp_path / "r"), "--quiet"])
    assert rc == 2 and mine.read_text() == "my notes"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{mine}: exists and is not a directory" in err[0]


def test_a_failed_stream_keeps_the_run(inputs, tmp_path, capsys, monkeypatch):
    """The viewer (or the MAVLink peer) goes away by the end of the run: the run is kept, complete, with the
    recording saved in it and mavlink.tlog written, one warning line each, and the run's own exit status."""
    import sys
    import types

    import runner.rerun_log as RL

    real_log_run = RL.log_run
    targets = []

    def log_run(*a, **kw):
        tgt = RL.parse_target(a[4])
        targets.append(tgt)
        if tgt.mode != "save":
            raise RuntimeError("gRPC has been unable to connect for 6s\nmore detail")
        return real_log_run(*a, **kw)

    sends = []

    def send_run(target, **kw):
        sends.append((target, kw["speed"]))
        if target is not None:
            raise ConnectionRefusedError(111, "Connection refused")
        Path(kw["run_dir"], "mavlink.tlog").write_bytes(b"tlog")

    monkeypatch.setattr(RL, "log_run", log_run)
    monkeypatch.setattr(RL, "check_target", lambda tgt: None)  # the viewer answered when the run started
    fake = types.ModuleType("runner.mavlink_out")
    fake.send_run = send_run
    monkeypatch.setitem(sys.modules, "runner.mavlink_out", fake)
    rc = main(["run", str(inputs["short"]), "--swing", "none", "--results", str(tmp_path), "--quiet",
               "--rerun", "connect", "--mavlink", "tcp:127.0.0.1:5760", "--mavlink-speed", "2"])
    assert rc == 0
    (run,) = complete_runs(tmp_path)
    assert partial_runs(tmp_path) == []
    assert [t.mode for t in targets] == ["connect", "save"] and targets[1].arg.endswith("/recording.rrd")
    assert (run / "recording.rrd").stat().st_size > 10_000 and (run / "metrics.json").is_file()
    assert sends == [("tcp:127.0.0.1:5760", 2.0), (None, 0.0)] and (run / "mavlink.tlog").read_bytes() == b"tlog"
    err = [ln for ln in capsys.readouterr().err.splitlines() if "warning" in ln and "no compass swing" not in ln]
    assert len(err) == 2, err
    assert "Rerun recording was not streamed (--rerun connect rerun+http://127.0.0.1:9876/proxy: gRPC has been " \
           f"unable to connect for 6s); it is saved instead: open it with: rerun {run}/recording.rrd" in err[0]
    assert "MAVLink stream to tcp:127.0.0.1:5760 failed" in err[1] and f"{run}/mavlink.tlog" in err[1]


def test_resume_reads_the_swing_beside_the_campaigns_scenario(inputs, tmp_path):
    """A campaign's scenario.yaml names its swing relative to where it was; --resume uses the copy beside it
    (swing.yaml) and does not look for that file in the partial directory."""
    import hashlib

    from runner.cli import build_parser

    (tmp_path / "in").mkdir()
    scen = write_short(tmp_path / "in", "swing: swing_short.yaml")
    partial = tmp_path / "r" / "short" / ".20260101T000000Z.4194305.partial"  # beyond any pid_max: not running
    partial.mkdir(parents=True)
    (partial / "scenario.yaml").write_bytes(scen.read_bytes())
    (partial / "swing.yaml").write_text(SWING)
    (partial / "campaign.json").write_text(json.dumps({
        "scenario": "short", "seeds": [0, 1], "variant": DEFAULT_VARIANT, "swing": "swing_short",
        "scenario_sha256": hashlib.sha256(scen.read_bytes()).hexdigest()}))
    plan = cmd_run._Plan(build_parser().parse_args(["run", "--resume", str(partial), "--quiet"]))
    assert plan.swing_file == partial / "swing.yaml" and plan.swing_scenario.name == "swing_short"
    assert plan.seeds == [0, 1]


def test_existing_rerun_file_is_not_overwritten(tmp_path, capsys):
    scen = write_short(tmp_path)
    rrd = tmp_path / "mine.rrd"
    rrd.write_bytes(b"precious")
    rc = main(["run", str(scen), "--swing", "none", "--results", str(tmp_path / "r"), "--rerun", "save", str(rrd)])
    assert rc == 2 and rrd.read_bytes() == b"precious"
    assert "mine.rrd" in capsys.readouterr().err


def test_options_before_the_scenario(inputs, tmp_path):
    rrd = tmp_path / "elsewhere.rrd"
    rc = main(["run", "--swing", "none", "--results", str(tmp_path / "r"), "--quiet", "--rerun", "save", str(rrd),
               str(inputs["short"])])
    assert rc == 0 and rrd.stat().st_size > 10_000
    (run,) = complete_runs(tmp_path / "r")
    assert not (run / "recording.rrd").exists()


def test_missing_scenario_and_bad_yaml(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml"), "--results", str(tmp_path / "r")]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text(SHORT.format(extra="").replace("duration_s: 10", "duration_s: -1"))
    assert main(["run", str(bad), "--results", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "nope.yaml" in err and "bad.yaml" in err and "duration_s" in err
    assert not (tmp_path / "r").exists()


def test_failure_leaves_nothing_complete(inputs, tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("report renderer broke")

    monkeypatch.setattr(cmd_run, "_write_report", boom)
    with pytest.raises(RuntimeError, match="report renderer broke"):
        main(["run", str(inputs["short"]), "--swing", "none", "--results", str(tmp_path), "--quiet"])
    assert complete_runs(tmp_path) == [] and partial_runs(tmp_path) == []  # a single run is not kept


def test_interrupted_campaign_keeps_partial_then_resumes(inputs, tmp_path, monkeypatch, capsys):
    """A campaign that dies after some seeds keeps only a hidden partial directory; --resume finishes it."""
    import runner.campaign as campaign

    real = campaign.seed_row
    calls: list[int] = []

    def dies_on_seed_3(flight, seed, *a, **k):
        calls.append(seed)
        if seed == 3:
            raise KeyboardInterrupt
        return real(flight, seed, *a, **k)

    monkeypatch.setattr(campaign, "seed_row", dies_on_seed_3)
    argv = ["run", str(inputs["short"]), "--swing", "none", "--seeds", "5", "--workers", "1", "--rerun", "none"]
    assert main([*argv, "--results", str(tmp_path), "--quiet"]) == 130
    assert complete_runs(tmp_path) == []
    (partial,) = partial_runs(tmp_path)
    assert sorted(p.name for p in (partial / "seeds").iterdir()) == ["0.json", "1.json", "2.json"]
    assert "--resume" in capsys.readouterr().err
    assert not (partial / "metrics.json").exists()

    calls.clear()
    monkeypatch.setattr(campaign, "seed_row", _counting(real, calls))
    assert main(["run", "--resume", str(partial), "--workers", "1", "--rerun", "none", "--quiet"]) == 0
    assert sorted(calls) == [3, 4]  # finished seeds are not run again
    (run,) = complete_runs(tmp_path)
    assert not partial.exists() and run.name == partial.name.split(".")[1]
    t = pq.read_table(run / "runs.parquet")
    assert t.column("seed").to_pylist() == [0, 1, 2, 3, 4]

    # identical to an uninterrupted campaign
    assert main([*argv, "--results", str(tmp_path / "ref"), "--quiet"]) == 0
    (ref,) = complete_runs(tmp_path / "ref")
    a = pq.read_table(run / "runs.parquet").drop(["wall_s"])
    b = pq.read_table(ref / "runs.parquet").drop(["wall_s"])
    assert a.schema == b.schema  # and every column equal, NaN (a share no update fed) as NaN
    for name in a.column_names:
        np.testing.assert_array_equal(a.column(name).to_numpy(), b.column(name).to_numpy(), err_msg=name)


def _counting(fn, calls):
    def wrapped(flight, seed, *a, **k):
        calls.append(seed)
        return fn(flight, seed, *a, **k)

    return wrapped


def test_resume_rejects_a_different_scenario(inputs, tmp_path, monkeypatch, capsys):
    import runner.campaign as campaign

    real = campaign.seed_row

    def dies(flight, seed, *a, **k):
        if seed == 1:
            raise KeyboardInterrupt
        return real(flight, seed, *a, **k)

    monkeypatch.setattr(campaign, "seed_row", dies)
    base = ["run", str(inputs["short"]), "--swing", "none", "--seeds", "3", "--workers", "1", "--rerun", "none"]
    assert main([*base, "--results", str(tmp_path), "--quiet"]) == 130
    (partial,) = partial_runs(tmp_path)
    other = write_short(tmp_path, "gates: {roll_rms_p95_deg: 1.0}", name="other.yaml")
    assert main(["run", str(other), "--resume", str(partial), "--quiet"]) == 2
    assert main(["run", "--resume", str(partial), "--seeds", "4", "--quiet"]) == 2
    # nor a different filter or compass swing, which it would otherwise drop without a word
    assert main(["run", "--resume", str(partial), "--variant", "paper9", "--quiet"]) == 2
    assert main(["run", "--resume", str(partial), "--swing", str(inputs["swing"]), "--quiet"]) == 2
    assert partial.is_dir() and complete_runs(tmp_path) == []
    # nor its own scenario.yaml edited in place (a new gate would meet rows made without it)
    own = partial / "scenario.yaml"
    kept = own.read_bytes()
    own.write_bytes(kept + b"gates: {swing_card_level_rms_p95_deg: 0.1}\n")
    capsys.readouterr()
    assert main(["run", "--resume", str(partial), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "scenario.yaml: changed since the campaign started" in err and "\n" not in err
    own.write_bytes(kept)
    assert partial.is_dir() and complete_runs(tmp_path) == []
    # nor rows made under other filter settings (the code that builds them changed in between)
    state_file = partial / "campaign.json"
    state = json.loads(state_file.read_text())
    assert len(state["filter_settings_sha256"]) == 64
    state_file.write_text(json.dumps({**state, "filter_settings_sha256": "0" * 64}))
    capsys.readouterr()
    assert main(["run", "--resume", str(partial), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "what the filter assumes differs" in err and "\n" not in err
    state_file.write_text(json.dumps(state))
    assert partial.is_dir() and complete_runs(tmp_path) == []
    # the same ones, spelled out, are the campaign's own
    monkeypatch.setattr(campaign, "seed_row", real)
    assert main(["run", "--resume", str(partial), "--swing", "none", "--variant", DEFAULT_VARIANT, "--workers", "1",
                 "--rerun", "none", "--quiet"]) == 0
    assert len(complete_runs(tmp_path)) == 1


def test_ctrl_c_inside_compiled_code_is_an_interrupt(inputs, tmp_path, monkeypatch, capsys):
    """A KeyboardInterrupt raised inside a numba function surfaces as a SystemError chained to it: still
    "interrupted" (exit 130, partial kept), not "failed" with a traceback."""
    import runner.campaign as campaign

    real = campaign.seed_row

    def fails(flight, seed, *a, **k):
        if seed == 1:
            raise SystemError("CPUDispatcher(<function f>) returned a result with an exception set")
        return real(flight, seed, *a, **k)

    monkeypatch.setattr(campaign, "seed_row", fails)
    argv = ["run", str(inputs["short"]), "--swing", "none", "--seeds", "3", "--workers", "1", "--rerun", "none"]
    with pytest.raises(SystemError):  # without an interrupt behind it: a real failure, re-raised
        main([*argv, "--results", str(tmp_path / "a"), "--quiet"])
    assert "failed" in capsys.readouterr().err

    def dies_chained(flight, seed, *a, **k):
        if seed == 1:
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt:
                # implicitly chained, as numba's is (``from err`` would set the cause, not the context)
                raise SystemError("CPUDispatcher(<function f>) returned a result with an exception set")  # noqa: B904
        return real(flight, seed, *a, **k)

    monkeypatch.setattr(campaign, "seed_row", dies_chained)
    assert main([*argv, "--results", str(tmp_path / "b"), "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err
    (partial,) = partial_runs(tmp_path / "b")
    assert sorted(p.name for p in (partial / "seeds").iterdir()) == ["0.json"]


def test_mavlink_hook_calls_the_module(inputs, tmp_path, monkeypatch):
    """--mavlink hands the run to runner.mavlink_out.send_run (issue 6) inside the run directory."""
    import sys
    import types

    calls = []
    fake = types.ModuleType("runner.mavlink_out")
    fake.send_run = lambda target, **kw: calls.append((target, kw))
    monkeypatch.setitem(sys.modules, "runner.mavlink_out", fake)
    rc = main(["run", str(inputs["short"]), "--swing", "none", "--results", str(tmp_path), "--quiet", "--rerun", "none",
               "--mavlink", "udpout:127.0.0.1:14550"])
    assert rc == 0 and len(calls) == 1
    target, kw = calls[0]
    assert target == "udpout:127.0.0.1:14550"
    assert set(kw) >= {"truth", "estimate", "sensor_log", "meta", "run_dir"}
    assert len(kw["estimate"].t_s) == pq.read_metadata(complete_runs(tmp_path)[0] / "estimate.parquet").num_rows


def test_mavlink_without_the_module_is_bad_input(inputs, tmp_path, monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "runner.mavlink_out", None)  # import fails as if the file were absent
    rc = main(["run", str(inputs["short"]), "--results", str(tmp_path), "--mavlink", "udpout:127.0.0.1:14550"])
    assert rc == 2 and "--mavlink" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_the_run_directory_replays_as_run_made_it(single, tmp_path):
    """``replay`` on the run directory's own log, metadata, deviation card and filter_settings.yaml gives the
    estimate.parquet of the run (the representative seed), sample for sample."""
    _, results = single
    run = complete_runs(results)[0]  # the fixture's (the earliest; later tests may add runs beside it)
    est = tmp_path / "est.csv"
    assert main(["replay", str(run / "sensor_log.parquet"), "--meta", str(run / "sensor_meta.yaml"),
                 "--mag-cal", str(run / "mag_cal.yaml"), "--settings", str(run / "filter_settings.yaml"),
                 "--variant", DEFAULT_VARIANT, "--out", str(est)]) == 0
    got = np.genfromtxt(est, delimiter=",", names=True)
    ref = pq.read_table(run / "estimate.parquet").to_pydict()
    assert got.size == len(ref["t_s"])
    for col in ("roll_deg", "pitch_deg", "sigma_d_deg"):
        assert np.max(np.abs(got[col] - np.asarray(ref[col]))) < 1e-6, col
    dh = (got["heading_deg"] - np.asarray(ref["heading_deg"]) + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(dh)) < 1e-6
