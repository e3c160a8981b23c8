"""``replay`` checks its inputs against each other: the metadata's IMU rate against the log's timestamps, the
flight date against the geomagnetic model's life, ``--settings`` against the log's IMU rate; and its
``--truth`` table scores roll and heading as ``run`` does (not near gimbal lock)."""

import dataclasses
import datetime as dt

import numpy as np
import pytest
from ahrs_synth import TABLE12, synth

from ahrs.rotations import Euler, euler_from_quat, quat_from_euler, quat_from_rotvec, quat_mul
from runner import cmd_replay
from runner.cli import main
from runner.sensor_io import write_meta, write_sensor_log


@pytest.fixture(scope="module")
def run():
    return synth(profile=[(0, 4.0), (2, 4.0, 4.0), (0, 2.0)], errors=TABLE12, seed=7)


def _files(tmp, r, **meta):
    write_sensor_log(r.log, tmp / "log.csv")
    write_meta(dataclasses.replace(r.meta, **meta), tmp / "m.yaml", increments="raw")
    return tmp / "log.csv", tmp / "m.yaml"


def _replay(capsys, log, meta, out, *extra):
    capsys.readouterr()
    code = main(["replay", str(log), "--meta", str(meta), "--variant", "paper9", "--out", str(out), *extra])
    return code, capsys.readouterr()


def test_metadata_rate_that_contradicts_the_timestamps_is_refused(tmp_path, run, capsys):
    """A 200 Hz log whose metadata says 20 Hz: one line naming the metadata file, the field, the value and the
    rate the timestamps show; exit 2, nothing written."""
    log, meta = _files(tmp_path, run, imu_rate_hz=20.0)
    code, out = _replay(capsys, log, meta, tmp_path / "est.csv")
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "est.csv").exists()
    assert f"{meta}: imu_rate_hz: 20 Hz" in err[0] and "(200 Hz" in err[0] and "Traceback" not in out.err


def test_date_outside_the_field_model_warns_and_an_absurd_one_is_refused(tmp_path, run, capsys):
    """2045: replayed with one WARNING line on stderr (the field is extrapolated), exit 0; 1850: refused in one
    line naming the file and the field."""
    log, meta = _files(tmp_path, run, date=dt.date(2045, 6, 1))
    code, out = _replay(capsys, log, meta, tmp_path / "est.csv")
    err = out.err.strip().splitlines()
    assert code == 0 and (tmp_path / "est.csv").exists()
    assert len(err) == 1 and err[0].startswith(f"WARNING: {meta}: date 2045-06-01") and "extrapolated" in err[0]
    (tmp_path / "m1850.yaml").write_text(meta.read_text().replace("2045-06-01", "1850-06-01"))
    code, out = _replay(capsys, log, tmp_path / "m1850.yaml", tmp_path / "e2.csv")
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "e2.csv").exists()
    assert f"{tmp_path / 'm1850.yaml'}:" in err[0] and ": date: 1850-06-01 is implausible; allowed:" in err[0]
    # a refusal after the date was read is still one line (the warning comes only once the work succeeded)
    (tmp_path / "s.yaml").write_text("filter_rate_hz: 500\n")
    code, out = _replay(capsys, log, meta, tmp_path / "e4.csv", "--settings", str(tmp_path / "s.yaml"))
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "filter_rate_hz: 500 Hz is above" in err[0], err
    # inside the model's life: no warning
    (tmp_path / "m2026.yaml").write_text(meta.read_text().replace("2045-06-01", "2026-06-01"))
    code, out = _replay(capsys, log, tmp_path / "m2026.yaml", tmp_path / "e3.csv")
    assert code == 0 and out.err == ""


@pytest.mark.parametrize("body,field", [("heading_floor_deg: 0.1\nfilter_rate_hz: 500\n", "filter_rate_hz"),
                                        ("mag_latency_s: 30\n", "mag_latency_s")])
def test_settings_the_log_cannot_run_are_refused_naming_the_settings_file(tmp_path, run, capsys, monkeypatch,
                                                                           body, field):
    """A filter rate above the log's 200 Hz (it would run at 200 Hz silently) and a latency of more samples than
    the loops hold: one line naming the settings file, its line and the field, before the filter runs."""
    import ahrs.run

    def never(*a, **k):
        raise AssertionError("the filter ran")

    monkeypatch.setattr(ahrs.run, "run_ahrs", never)
    log, meta = _files(tmp_path, run)
    (tmp_path / "s.yaml").write_text(body)
    code, out = _replay(capsys, log, meta, tmp_path / "est.csv", "--settings", str(tmp_path / "s.yaml"))
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "est.csv").exists()
    line = body.splitlines().index(next(b for b in body.splitlines() if b.startswith(field))) + 1
    assert f"{tmp_path / 's.yaml'}:{line}: {field}: " in err[0] and str(log) not in err[0]


def test_truth_table_masks_roll_and_heading_near_gimbal_lock():
    """The truth pitches up through 89.9 deg; the estimate is 0.05 deg off about each body axis.  Near the
    vertical that small error reads as tens of degrees of roll and heading: the table scores them, as ``run``
    does, only where the true |pitch| < 80 deg, and says how much it masked."""
    t = np.arange(0.0, 20.0, 0.01)
    pitch = np.radians(89.9) * np.sin(np.pi * t / 20.0)
    true = Euler(roll=np.full_like(t, np.radians(10.0)), pitch=pitch, heading=np.full_like(t, np.radians(30.0)))
    q = quat_mul(quat_from_euler(true), quat_from_rotvec(np.full((t.size, 3), np.radians(0.05))))
    e = euler_from_quat(q)
    truth = {"t_s": t, "roll_deg": np.degrees(true.roll), "pitch_deg": np.degrees(true.pitch),
             "heading_deg": np.degrees(true.heading)}
    text = cmd_replay.error_table(t, np.degrees(e.roll), np.degrees(e.pitch), np.degrees(e.heading), truth)
    rows = {ln.split()[0]: ln.split()[1:] for ln in text.splitlines()[1:4]}
    near = np.abs(np.degrees(pitch)) >= 80.0
    assert near.sum() > 100
    for ax in ("roll", "heading"):
        assert float(rows[ax][1]) < 1.0 and int(rows[ax][2]) == t.size - near.sum(), text
    assert int(rows["pitch"][2]) == t.size and float(rows["pitch"][1]) < 0.1
    assert f"{near.sum()} of {t.size} truth samples masked" in text.splitlines()[-1]


def test_sensor_class_on_a_csv_log_is_refused(tmp_path, run, capsys):
    """``--sensor-class`` picks the filter settings of an autopilot log; a CSV/Parquet log's unit is its metadata
    and ``--settings``, so the option would be ignored: refused in one line, nothing written."""
    log, meta = _files(tmp_path, run)
    code, out = _replay(capsys, log, meta, tmp_path / "est.csv", "--sensor-class", "fog")
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "est.csv").exists()
    assert "replay: --sensor-class: applies to autopilot logs" in err[0] and str(log) in err[0]
    assert _replay(capsys, log, meta, tmp_path / "est.csv")[0] == 0


def test_truth_parquet_of_fly_is_taken_as_the_truth(tmp_path, run, capsys):
    """``replay --truth truth.parquet`` (what ``fly`` and ``run`` write) failed with a garbled 'not a CSV (CSV
    parse error ...)'; it is read with the project's truth reader and scores as the CSV of its angles does.
    A Parquet file that is no truth is one line saying which formats are allowed."""
    from synth_truth import make_truth

    from runner.truth_io import write_truth

    log, meta = _files(tmp_path, run)
    write_sensor_log(run.log, log.with_suffix(".parquet"))  # a Parquet file that is not a truth
    truth = make_truth()
    write_truth(truth, tmp_path / "truth.parquet")
    e = euler_from_quat(truth.q_nb)
    with (tmp_path / "truth.csv").open("w") as fh:
        fh.write("t_s,roll_deg,pitch_deg,heading_deg\n")
        for row in zip(truth.t_s, np.degrees(e.roll), np.degrees(e.pitch), np.degrees(e.heading), strict=True):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    tables = []
    for name in ("truth.parquet", "truth.csv"):
        code, out = _replay(capsys, log, meta, tmp_path / f"est_{name}.csv", "--truth", str(tmp_path / name))
        assert code == 0, out.err
        tables.append([ln for ln in out.out.splitlines() if ln.split()[0] in ("roll", "pitch", "heading")])
    assert len(tables[0]) == 4 and tables[0] == tables[1]  # three axes and the masking line
    code, out = _replay(capsys, log, meta, tmp_path / "est_bad.csv", "--truth", str(log.with_suffix(".parquet")))
    err = out.err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "est_bad.csv").exists()
    assert "column 'lat_deg' is missing" in err[0] and "allowed: the truth.parquet of fly or run, or a CSV" in err[0]
