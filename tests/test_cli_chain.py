"""The documented command chain on shipped scenarios: sense -> calibrate -> replay, as a user runs it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from runner.cli import main

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def test_sense_calibrate_replay(tmp_path, capsys):
    sw, fl = tmp_path / "swing", tmp_path / "demo"
    assert main(["sense", str(SCENARIOS / "swing.yaml"), "--seed", "7", "--turn-on", "1", "--out", str(sw),
                 "--quiet"]) == 0
    assert main(["sense", str(SCENARIOS / "demo.yaml"), "--seed", "7", "--out", str(fl), "--quiet"]) == 0
    # same seed, same bytes
    again = tmp_path / "swing_again"
    assert main(["sense", str(SCENARIOS / "swing.yaml"), "--seed", "7", "--turn-on", "1", "--out", str(again),
                 "--quiet"]) == 0
    assert (sw / "sensor_log.csv").read_bytes() == (again / "sensor_log.csv").read_bytes()

    cal = tmp_path / "cal.yaml"
    capsys.readouterr()
    assert main(["calibrate", str(sw / "sensor_log.parquet"), "--meta", str(sw / "sensor_meta.yaml"),
                 "--out", str(cal)]) == 0
    table = [ln.split() for ln in capsys.readouterr().out.splitlines() if ln.strip()[:1].isdigit()]
    assert len(table) >= 6
    assert max(abs(float(r[-1])) for r in table) < 0.1  # paper table 3: relative error under 0.1 deg

    # a flight is not a swing: refused, and no card is written
    meta_fl = tmp_path / "meta_fl.yaml"
    meta_fl.write_text((fl / "sensor_meta.yaml").read_text() + "start_heading_deg: 30.0\n")
    bad = tmp_path / "bad_cal.yaml"
    assert main(["calibrate", str(fl / "sensor_log.csv"), "--meta", str(meta_fl), "--out", str(bad)]) == 2
    assert "not a ground swing" in capsys.readouterr().err and not bad.exists()
    assert main(["calibrate", str(sw / "sensor_log.parquet"), "--meta", str(sw / "sensor_meta.yaml"),
                 "--out", str(bad), "--headings", "3"]) == 2
    assert "--headings: 3; allowed: 6 to 360 rows" in capsys.readouterr().err and not bad.exists()
    assert main(["calibrate", str(sw / "sensor_log.parquet"), "--meta", str(sw / "sensor_meta.yaml"),
                 "--out", str(bad), "--headings", "100000"]) == 2
    assert "--headings: 100000; allowed: 6 to 360 rows" in capsys.readouterr().err and not bad.exists()

    est = tmp_path / "est.csv"
    assert main(["replay", str(fl / "sensor_log.csv"), "--meta", str(fl / "sensor_meta.yaml"), "--mag-cal", str(cal),
                 "--settings", str(fl / "filter_settings.yaml"), "--out", str(est)]) == 0
    rows = list(csv.DictReader(est.open()))
    assert {"t_s", "roll_deg", "pitch_deg", "heading_deg"} <= set(rows[0])
    assert len(rows) > 200 * 200 and all(math.isfinite(float(r["heading_deg"])) for r in rows[::500])
    assert all(0.0 <= float(r["heading_deg"]) < 360.0 for r in rows[::500])
    # without the unit's filter_settings.yaml the filter assumes no lever arm: another estimate
    plain = tmp_path / "plain.csv"
    assert main(["replay", str(fl / "sensor_log.csv"), "--meta", str(fl / "sensor_meta.yaml"), "--mag-cal", str(cal),
                 "--out", str(plain)]) == 0
    other = list(csv.DictReader(plain.open()))
    assert max(abs(float(a["pitch_deg"]) - float(b["pitch_deg"])) for a, b in zip(rows, other, strict=True)) > 1e-3
    # nothing is overwritten
    assert main(["replay", str(fl / "sensor_log.csv"), "--meta", str(fl / "sensor_meta.yaml"), "--out", str(est)]) == 2


@pytest.fixture(scope="module")
def swing(tmp_path_factory):
    """One sensed swing (the shipped two-swing scenario, seed 11, the swing's turn-on)."""
    sw = tmp_path_factory.mktemp("swing") / "s"
    assert main(["sense", str(SCENARIOS / "swing.yaml"), "--seed", "11", "--turn-on", "1", "--out", str(sw),
                 "--quiet"]) == 0
    return sw


def _calibrate(capsys, log, meta, out, *extra):
    capsys.readouterr()
    code = main(["calibrate", str(log), "--meta", str(meta), "--out", str(out), *extra])
    return code, capsys.readouterr()


def test_sense_writes_the_heading_the_swing_was_turned_from(tmp_path, capsys, monkeypatch):
    """A swing whose ``start.heading_deg`` (200) is not its first segment's ``start_heading_deg`` (352.5): the
    truth turns from the segment's heading, and so must the metadata (it said 200 once, and ``calibrate``
    then wrote a card turned by 150 deg, exit 0).  ``run`` (runner.pipeline) and the truth take the same one."""
    import runner.scenario
    from ahrs.rotations import euler_from_quat
    from runner.flight import ground_swing_truth, swing_start_heading_deg
    from runner.sensor_io import read_meta

    scen, aircraft = runner.scenario.load_scenario(SCENARIOS / "swing.yaml")
    odd = scen.model_copy(update={"start": scen.start.model_copy(update={"heading_deg": 200.0})})
    assert swing_start_heading_deg(odd) == odd.segments[0].start_heading_deg == 352.5
    # validate may refuse this contradiction: the scenario is handed to sense as loaded
    monkeypatch.setattr(runner.scenario, "load_scenario", lambda *a, **k: (odd, aircraft))
    sw = tmp_path / "s"
    assert main(["sense", str(SCENARIOS / "swing.yaml"), "--seed", "5", "--turn-on", "1", "--out", str(sw),
                 "--quiet"]) == 0
    assert read_meta(sw / "sensor_meta.yaml").start_heading_deg == 352.5
    code, out = _calibrate(capsys, sw / "sensor_log.parquet", sw / "sensor_meta.yaml", tmp_path / "cal.yaml")
    assert code == 0 and (tmp_path / "cal.yaml").exists(), out.err
    # the truth sense flies (runner.flight.ground_swing_truth) starts there too
    heading0 = math.degrees(float(euler_from_quat(ground_swing_truth(odd).q_nb[:1]).heading[0])) % 360.0
    assert abs(heading0 - 352.5) < 0.1


@pytest.mark.parametrize("off", [180.0, 10.0])
def test_calibrate_refuses_a_start_heading_the_compass_contradicts(tmp_path, capsys, swing, off):
    """The metadata's start heading 180 deg off gave a reflection (det A < 0, residuals of 5 deg, |c| of
    112000 nT) that replay then refused; 10 deg off a card turned by 10 deg.  Both: one line naming the
    metadata file and the field, exit 2, nothing written."""
    text = (swing / "sensor_meta.yaml").read_text()
    h = yaml.safe_load(text)["start_heading_deg"]
    meta = tmp_path / "m.yaml"
    meta.write_text(text.replace(f"start_heading_deg: {h}", f"start_heading_deg: {(h + off) % 360.0}"))
    code, out = _calibrate(capsys, swing / "sensor_log.parquet", meta, tmp_path / "cal.yaml")
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "cal.yaml").exists(), out.err
    assert f"{meta}: start_heading_deg: " in err[0] and "disagrees with the raw compass" in err[0]
    near = float(err[0].split("puts the swing's start near ")[1].split()[0])
    assert abs((near - h + 180.0) % 360.0 - 180.0) < 1.0  # where the compass says the swing started
    assert out.out == ""


def test_calibrate_max_card_yaw_lets_a_fluxgate_mounted_further_off_through(tmp_path, capsys, swing):
    """The swing cannot tell a start heading 10 deg off from a fluxgate mounted 10 deg off: --max-card-yaw
    is the user's word that the start heading is right; the card then takes the 10 deg."""
    text = (swing / "sensor_meta.yaml").read_text()
    h = yaml.safe_load(text)["start_heading_deg"]
    meta = tmp_path / "m.yaml"
    meta.write_text(text.replace(f"start_heading_deg: {h}", f"start_heading_deg: {(h + 10.0) % 360.0}"))
    code, out = _calibrate(capsys, swing / "sensor_log.parquet", meta, tmp_path / "cal.yaml", "--max-card-yaw", "15")
    assert code == 0 and (tmp_path / "cal.yaml").exists(), out.err
    A = np.array(yaml.safe_load((tmp_path / "cal.yaml").read_text())["A"])
    assert abs(abs(np.degrees(np.arctan2(A[1, 0] - A[0, 1], A[0, 0] + A[1, 1]))) - 10.0) < 1.0
    code, out = _calibrate(capsys, swing / "sensor_log.parquet", meta, tmp_path / "c2.yaml", "--max-card-yaw", "0")
    assert code == 2 and "--max-card-yaw: 0; allowed: more than 0 and up to 180 deg" in out.err
    assert not (tmp_path / "c2.yaml").exists()


def test_calibrate_prints_the_reports_table_3(tmp_path, capsys, swing):
    """The CLI's table is the report's (runner.calibration_table.calibration_rows): AHRS minus compass, the
    relative error about the fixed offset, and both figures of table 3; the coefficients as numbers, no numpy
    array dump."""
    code, out = _calibrate(capsys, swing / "sensor_log.parquet", swing / "sensor_meta.yaml", tmp_path / "cal.yaml")
    assert code == 0, out.err
    lines = out.out.splitlines()
    assert lines[0].split() == ["#", "compass_raw_deg", "compass_deg", "ahrs_deg", "ahrs_minus_compass_deg",
                                "relative_deg"]
    rows = [[float(v) for v in ln.split()] for ln in lines[1:] if ln.strip()[:1].isdigit()]
    assert len(rows) == 8
    d = [((a - c + 180.0) % 360.0) - 180.0 for _, _, c, a, _, _ in rows]
    # AHRS - compass, as the report has it (the headings are printed to 0.01 deg)
    assert all(abs(r[4] - x) < 0.011 for r, x in zip(rows, d, strict=True))
    fixed = sum(r[4] for r in rows) / len(rows)
    assert all(abs(r[5] - (r[4] - fixed)) < 3e-3 for r in rows)
    summary = next(ln for ln in lines if ln.startswith("fixed offset"))
    assert abs(float(summary.split()[2]) - fixed) < 3e-3
    assert abs(float(summary.split("largest relative error ")[1].split()[0]) - max(abs(r[5]) for r in rows)) < 3e-3
    assert sum(ln.startswith("eq. 2 (level swing): m_b") for ln in lines) == 2
    assert "array(" not in out.out and "[[" not in out.out


def test_calibrate_names_a_log_given_as_the_metadata(tmp_path, capsys, swing):
    """``--meta sensor_log.csv`` said 'a scenario is a small text file'; now it names what --meta takes."""
    for bad in (swing / "sensor_log.csv", swing / "sensor_log.parquet"):
        code, out = _calibrate(capsys, swing / "sensor_log.parquet", bad, tmp_path / "cal.yaml")
        err = out.err.strip().splitlines()
        assert code == 2 and len(err) == 1 and not (tmp_path / "cal.yaml").exists()
        assert f"{bad}: a sensor log (" in err[0] and "not its metadata; allowed: the metadata YAML" in err[0]
        assert "scenario" not in err[0]
    big = tmp_path / "meta.yaml"  # a log under another name: too large for metadata
    big.write_bytes((swing / "sensor_log.csv").read_bytes())
    code, out = _calibrate(capsys, swing / "sensor_log.parquet", big, tmp_path / "cal.yaml")
    assert code == 2 and "allowed: the metadata YAML" in out.err and "scenario" not in out.err


def test_calibrate_writes_no_card_replay_would_refuse():
    """Past the start-heading check, calibrate applies replay's card checks (runner.cmd_replay.card_problem:
    a reflection, gains, |c|) and the residual limit before writing; each is one line naming the file."""
    from types import SimpleNamespace

    import numpy as np

    from ahrs.compass_cal import MagCal
    from runner.cmd_calibrate import MAX_SWING_RESIDUAL_DEG, swing_problem

    s = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    good_rows = [[str(i + 1), 10.0 * i, 10.0 * i + 0.02, 0.02, 0.0] for i in range(6)]
    summ = {"fixed_offset_deg": 0.02, "max_relative_deg": 0.0}

    def problem(A, c_nT, rows=good_rows, summary=summ):
        res = SimpleNamespace(s=s, cal=MagCal(np.asarray(A, float), np.asarray(c_nT, float) * 1e-9))
        return swing_problem(res, rows, summary, "log.csv", "m.yaml", 30.0)

    assert problem(np.eye(3), [100.0, 0, 0]) is None
    msg = problem(np.diag([1.0, 1.0, -1.04]), [0, 0, 0])
    assert msg.startswith("log.csv: the swing gives no deviation card (A: gains") and "not a reflection" in msg
    msg = problem(np.eye(3), [150000.0, 0, 0])
    assert msg.startswith("log.csv: the swing gives no deviation card (c_nT: |c| = 150000 nT")
    bad = [list(r) for r in good_rows]
    bad[3][3] = MAX_SWING_RESIDUAL_DEG + 0.5
    msg = problem(np.eye(3), [0, 0, 0], bad, {"fixed_offset_deg": 0.27, "max_relative_deg": 1.23})
    assert msg.startswith("log.csv: AHRS - compass is 1.50 deg at table row 4") and "m.yaml: start_heading_deg" in msg
    assert "\n" not in msg
