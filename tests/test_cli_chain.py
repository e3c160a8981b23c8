"""The documented command chain on shipped scenarios: sense -> calibrate -> replay, as a user runs it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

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
