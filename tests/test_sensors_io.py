"""Sensor-log files: exact columns, round trips, validation messages, no overwrite, same seed -> same bytes."""

from __future__ import annotations

import argparse
import datetime as dt

import numpy as np
import pytest
import yaml
from test_sensors_truthgen import consistent_truth

from runner import cmd_sense, sensor_io
from runner.truth_io import write_truth
from sensors.spec import SensorSpec
from sensors.synthesize import sensor_meta, synthesize

DATE = dt.date(2025, 6, 1)
COLUMNS = ("t_s, dtheta_x_rad, dtheta_y_rad, dtheta_z_rad, dv_x_mps, dv_y_mps, dv_z_mps, mag_x_nT, mag_y_nT, "
           "mag_z_nT, tas_mps, alt_m, temp_c").split(", ")


@pytest.fixture(scope="module")
def synth():
    tr = consistent_truth(duration_s=4.0, coning_deg=0.02)
    log, rz = synthesize(tr, SensorSpec(), DATE, np.random.default_rng(1))
    return tr, log, rz


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_with_exact_columns(tmp_path, synth, suffix):
    _, log, rz = synth
    p = tmp_path / f"log{suffix}"
    sensor_io.write_sensor_log(log, p, rz.overrange)
    back, over = sensor_io.read_sensor_log_full(p)
    for name in ("t_s", "dtheta_b", "dv_b", "tas", "alt", "temp_c"):
        assert np.array_equal(getattr(back, name), getattr(log, name), equal_nan=True)
    assert np.allclose(back.mag_b, log.mag_b, rtol=1e-15, atol=0, equal_nan=True)
    assert np.array_equal(over, rz.overrange)
    if suffix == ".csv":
        lines = p.read_text().splitlines()
        assert lines[0].split(",") == COLUMNS + ["overrange"]
        row = lines[1].split(",")
        assert row[7] == "" and row[8] == "" and row[9] == ""  # no mag sample on the first row
    with pytest.raises(FileExistsError):
        sensor_io.write_sensor_log(log, p)


def _csv(tmp_path, synth, edit):
    _, log, _ = synth
    text = sensor_io.csv_bytes(log).decode().splitlines()
    text = edit(text)
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(text) + "\n")
    return p


@pytest.mark.parametrize("edit, match", [
    (lambda t: [t[0].replace("mag_x_nT", "mag_x_uT")] + t[1:], "unknown column 'mag_x_uT'; allowed: t_s"),
    (lambda t: [t[0].replace(",temp_c", "")] + [r.rsplit(",", 1)[0] for r in t[1:]], "column 'temp_c' is missing"),
    (lambda t: t[:1] + [t[2], t[1]] + t[3:], "column 't_s', row 2: not increasing"),
    (lambda t: t[:1] + ["x" + t[1]] + t[2:], "unreadable value"),
    # the column pyarrow names by number (#13) is named right, not confused with #1
    (lambda t: [t[0] + ",overrange"] + [t[1] + ",nan"] + [r + ",0" for r in t[2:]],
     r"column 'overrange': unreadable value .*allowed: an integer 0-63"),
    (lambda t: t[:1] + [",".join(r.split(",")[:1] + [str(float(v) * 57.3 * 1000) if v else v
                                                    for v in r.split(",")[1:4]] + r.split(",")[4:]) for r in t[1:]],
     "column 'dtheta_x_rad', row 1: .* implausible"),
])
def test_malformed_logs_give_one_line_errors(tmp_path, synth, edit, match):
    p = _csv(tmp_path, synth, edit)
    with pytest.raises(sensor_io.SensorLogError, match=match) as exc:
        sensor_io.read_sensor_log(p)
    assert "\n" not in str(exc.value) and str(p) in str(exc.value)


def test_partial_magnetometer_row_is_rejected(tmp_path, synth):
    _, log, _ = synth
    m = log.mag_b.copy()
    k = np.flatnonzero(~np.isnan(m[:, 0]))[0]
    m[k, 1] = np.nan
    bad = type(log)(**{**log.__dict__, "mag_b": m})
    p = tmp_path / "l.parquet"
    sensor_io.write_sensor_log(bad, p)
    with pytest.raises(sensor_io.SensorLogError, match="mag_y_nT.*all three present or all three empty"):
        sensor_io.read_sensor_log(p)


def test_meta_round_trip_and_errors(tmp_path, synth):
    tr, _, _ = synth
    meta = sensor_meta(tr, SensorSpec(), DATE, start_heading_deg=90.0)
    p = tmp_path / "m.yaml"
    sensor_io.write_meta(meta, p, "raw")
    back, inc = sensor_io.read_meta_full(p)
    assert back == meta and inc == "raw"
    # the interface timing the AHRS compensates travels with the log (replay, calibrate)
    assert (back.mag_latency_s, back.tas_lag_s) == (SensorSpec().mag.latency_s, SensorSpec().airdata.tas_lag_s) \
        and back.mag_latency_s > 0 and back.tas_lag_s > 0
    assert (back.gyro_bandwidth_hz, back.accel_bandwidth_hz) == (SensorSpec().gyro.bandwidth_hz,
                                                                SensorSpec().accel.bandwidth_hz) != (0.0, 0.0)
    bad = tmp_path / "bad.yaml"
    head = "lon_deg: 8\ndate: 2025-06-01\n"
    for text, match in [
        ("lat_deg: 45\n" + head + "imu_rate_hz: 200\ntas_lag_s: -0.1\n", r"bad.yaml:5: tas_lag_s"),
        ("lat_deg: 95\n" + head + "imu_rate_hz: 200\n", r"bad.yaml:1: lat_deg"),
        ("lat_deg: 45\n" + head + "imu_rate_hz: 200\nimu_rate: 3\n", "imu_rate"),
        # strict types: a boolean is not a rate, a quoted number is not a latitude
        ("lat_deg: 45\n" + head + "imu_rate_hz: true\n", r"bad.yaml:4: imu_rate_hz: True: Input should be a valid"),
        ('lat_deg: "45"\n' + head + "imu_rate_hz: 200\n", r"bad.yaml:1: lat_deg: '45'"),
    ]:
        bad.write_text(text)
        with pytest.raises(sensor_io.SensorLogError, match=match):
            sensor_io.read_meta(bad)
    bad.write_text("lat_deg: 45\nlon_deg: 8\ndate: '2025-06-01'\nimu_rate_hz: 200\n")  # a quoted date is a date
    assert sensor_io.read_meta(bad).date == DATE


def test_meta_carries_the_imu_boresight(tmp_path, synth):
    tr, _, _ = synth
    inst = SensorSpec().installation.model_copy(update={"imu_misalignment_deg": (0.5, -0.3, 0.8),
                                                        "imu_harmonization_sigma_deg": 0.05})
    spec = SensorSpec(installation=inst)
    meta = sensor_meta(tr, spec, DATE)
    # the nominal boresight and the residual's sigma, as named fields
    assert (meta.imu_boresight_roll_deg, meta.imu_boresight_pitch_deg, meta.imu_boresight_yaw_deg,
            meta.imu_boresight_sigma_deg) == (0.5, -0.3, 0.8, 0.05)
    p = tmp_path / "m.yaml"
    sensor_io.write_meta(meta, p, "raw")
    back = sensor_io.read_meta(p)
    assert back == meta
    assert (back.imu_boresight_roll_deg, back.imu_boresight_pitch_deg, back.imu_boresight_yaw_deg,
            back.imu_boresight_sigma_deg) == (0.5, -0.3, 0.8, 0.05)
    # optional: a metadata file without them is a log already in body axes
    plain = tmp_path / "plain.yaml"
    plain.write_text("lat_deg: 45\nlon_deg: 8\ndate: 2025-06-01\nimu_rate_hz: 200\n")
    old = sensor_io.read_meta(plain)
    assert (old.imu_boresight_roll_deg, old.imu_boresight_pitch_deg, old.imu_boresight_yaw_deg,
            old.imu_boresight_sigma_deg) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("line, match", [
    ("imu_boresight_yaw_deg: 20", r"bad.yaml:5: imu_boresight_yaw_deg: 20.0 deg is out of range; allowed -10..10 deg "
                                  r"\(the filter's per-axis saturation check"),
    ("imu_boresight_roll_deg: -10.5", r"bad.yaml:5: imu_boresight_roll_deg: -10.5 deg is out of range; "
                                      r"allowed -10..10"),
    ("imu_boresight_pitch_deg: .nan", r"bad.yaml:5: imu_boresight_pitch_deg: nan deg is out of range"),
    ("imu_boresight_sigma_deg: 1.5", r"bad.yaml:5: imu_boresight_sigma_deg: 1.5 is out of range; allowed <= 1"),
    ("imu_boresight_sigma_deg: -0.1", r"bad.yaml:5: imu_boresight_sigma_deg: -0.1 is out of range; allowed >= 0"),
    ("imu_boresight_yaw_deg: north", r"bad.yaml:5: imu_boresight_yaw_deg: 'north'"),
])
def test_bad_boresight_in_meta_gives_one_line_error(tmp_path, line, match):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"lat_deg: 45\nlon_deg: 8\ndate: 2025-06-01\nimu_rate_hz: 200\n{line}\n")
    with pytest.raises(sensor_io.SensorLogError, match=match) as exc:
        sensor_io.read_meta(bad)
    assert "\n" not in str(exc.value) and str(bad) in str(exc.value)
    bad.write_text(f"lat_deg: 45\nlon_deg: 8\ndate: 2025-06-01\nimu_rate_hz: 200\n{line.split(':')[0]}: 9.5\n")
    if "sigma" not in line:
        assert getattr(sensor_io.read_meta(bad), line.split(":")[0]) == 9.5  # within the limit: accepted


def _args(src, out, seed, **kw):
    ns = dict(source=str(src), seed=seed, out=str(out), sensors=None, date="2025-06-01", format="parquet,csv",
              quiet=True, turn_on=0)
    ns.update(kw)
    return argparse.Namespace(**ns)


def test_sense_command_is_deterministic_and_never_overwrites(tmp_path, synth):
    tr, _, _ = synth
    truth_path = tmp_path / "truth.parquet"
    write_truth(tr, truth_path)
    assert cmd_sense.main(_args(truth_path, tmp_path / "a", 5)) == 0
    assert cmd_sense.main(_args(truth_path, tmp_path / "b", 5)) == 0
    assert cmd_sense.main(_args(truth_path, tmp_path / "c", 6)) == 0
    for name in sensor_io.SENSE_FILES.values():
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert (tmp_path / "a" / "sensor_log.csv").read_bytes() != (tmp_path / "c" / "sensor_log.csv").read_bytes()
    # what the filter assumes for the unit goes beside the log: the datasheet's figures, here a noisier gyro
    (tmp_path / "s.yaml").write_text("gyro: {arw_deg_rthr: 0.1}\n")
    assert cmd_sense.main(_args(truth_path, tmp_path / "e", 5, sensors=str(tmp_path / "s.yaml"))) == 0
    from runner.filter_config import read_settings_file

    assert read_settings_file(tmp_path / "e" / "filter_settings.yaml")["gyro_arw_deg_rthr"] == 0.1
    assert read_settings_file(tmp_path / "a" / "filter_settings.yaml")["gyro_arw_deg_rthr"] == 0.02
    before = (tmp_path / "a" / "sensor_log.csv").read_bytes()
    with pytest.raises(cmd_sense.SenseError, match="already exists"):
        cmd_sense.main(_args(truth_path, tmp_path / "a", 9))
    assert (tmp_path / "a" / "sensor_log.csv").read_bytes() == before
    assert not list((tmp_path / "a").glob(".*part"))
    # --out is a directory: a file there is refused before any work; the date must be in the WMM's life
    (tmp_path / "afile").write_text("mine")
    with pytest.raises(Exception, match="afile: --out: exists and is not a directory"):
        cmd_sense.main(_args(truth_path, tmp_path / "afile", 9))
    assert (tmp_path / "afile").read_text() == "mine"
    with pytest.raises(cmd_sense.SenseError, match="--date: 2020-01-01: date must be within the WMM2025"):
        cmd_sense.main(_args(truth_path, tmp_path / "d", 9, date="2020-01-01"))
    assert not (tmp_path / "d").exists()
    log = sensor_io.read_sensor_log(tmp_path / "a" / "sensor_log.parquet")
    assert len(log) == 800
    # the harmonized boresight and its residual sigma travel in the metadata (nominal, not the run's draw),
    # and the realized errors record the run's true IMU mounting about it
    meta = sensor_io.read_meta(tmp_path / "a" / "sensor_meta.yaml")
    inst = SensorSpec().installation
    assert (meta.imu_boresight_roll_deg, meta.imu_boresight_pitch_deg, meta.imu_boresight_yaw_deg) \
        == inst.imu_misalignment_deg and meta.imu_boresight_sigma_deg == inst.imu_harmonization_sigma_deg > 0
    mount = yaml.safe_load((tmp_path / "a" / "realized_errors.yaml").read_text())["imu_mount_deg"]
    d = np.array([mount["roll"], mount["pitch"], mount["yaw"]]) - np.array(inst.imu_misalignment_deg)
    assert np.all(d != 0.0) and np.all(np.abs(d) < 5 * inst.imu_harmonization_sigma_deg)


def test_sense_command_bad_inputs(tmp_path, synth):
    tr, _, _ = synth
    truth_path = tmp_path / "truth.parquet"
    write_truth(tr, truth_path)
    with pytest.raises(cmd_sense.SenseError, match="--date"):
        cmd_sense.main(_args(truth_path, tmp_path / "o", 1, date=None))
    bad = tmp_path / "s.yaml"
    bad.write_text("gyro:\n  arw_deg_rthr: -1\n")
    with pytest.raises(cmd_sense.SenseError, match=r"s.yaml:2: gyro.arw_deg_rthr"):
        cmd_sense.main(_args(truth_path, tmp_path / "o", 1, sensors=str(bad)))
    with pytest.raises(cmd_sense.SenseError, match="--format"):
        cmd_sense.main(_args(truth_path, tmp_path / "o", 1, format="xls"))
    with pytest.raises(cmd_sense.SenseError, match="--turn-on: -1 is negative; allowed: an integer >= 0"):
        cmd_sense.main(_args(truth_path, tmp_path / "o", 1, turn_on=-1))
    assert not (tmp_path / "o").exists()


def test_out_of_range_values_are_printed_as_plain_numbers(tmp_path, synth):
    """The message shows ``50000``, not numpy's ``np.float64(50000.0)``."""
    i = COLUMNS.index("alt_m")

    def edit(t):
        row = t[1].split(",")
        row[i] = "50000"
        return [t[0], ",".join(row)] + t[2:]

    p = _csv(tmp_path, synth, edit)
    with pytest.raises(sensor_io.SensorLogError) as exc:
        sensor_io.read_sensor_log(p)
    assert f"{p}: column 'alt_m', row 1: 50000 is out of range; allowed: -1000 to 30000 m or empty" == str(exc.value)


def test_imu_rate_must_agree_with_the_timestamps(tmp_path):
    """``imu_rate_hz`` within 5 % of ``1 / median(dt)`` passes (a little jitter and a dropped row do not move the
    median); 20 Hz for a 200 Hz log, or 6 % off, is one line naming the metadata file, the field and both rates."""
    t = np.arange(2000) / 200.0 + np.random.default_rng(3).normal(0.0, 2e-5, 2000)
    t = np.delete(t, 700)
    for rate in (200.0, 194.0, 206.0):
        sensor_io.check_imu_rate("m.yaml", rate, "log.csv", t)
    for rate in (20.0, 188.0, 212.0):
        with pytest.raises(sensor_io.SensorLogError) as exc:
            sensor_io.check_imu_rate("m.yaml", rate, "log.csv", t)
        msg = str(exc.value)
        assert msg.startswith(f"m.yaml: imu_rate_hz: {rate:g} Hz contradicts the timestamps of log.csv (200 Hz")
        assert "\n" not in msg and "np." not in msg
    # a scheduler mixing 4- and 6-ms intervals: its median interval says 250 Hz (or 200), its mean rate is right
    for pattern, rate in (((0.004, 0.004, 0.006, 0.006, 0.004), 5.0 / 0.024), ((0.004, 0.006), 200.0)):
        t = np.concatenate([[0.0], np.cumsum(np.resize(pattern, 3000))])
        sensor_io.check_imu_rate("m.yaml", rate, "log.csv", t)
        with pytest.raises(sensor_io.SensorLogError):
            sensor_io.check_imu_rate("m.yaml", 1.1 * rate, "log.csv", t)


def test_meta_date_far_outside_the_field_model_is_refused_and_outside_its_life_warned(tmp_path):
    """The WMM2025 covers 2025-2029: other dates are extrapolated (a warning, for replaying real logs from
    2015); before 1900 or after 2100 the date is refused (a typo, not a flight)."""
    bad = tmp_path / "m.yaml"
    for date in ("1850-06-01", "2150-01-01"):
        bad.write_text(f"lat_deg: 45\nlon_deg: 8\ndate: '{date}'\nimu_rate_hz: 200\n")
        with pytest.raises(sensor_io.SensorLogError, match=rf"m.yaml:3: date: {date} is implausible; allowed: a "
                                                           r"flight date from 1900-01-01 to 2100-12-31") as exc:
            sensor_io.read_meta(bad)
        assert "\n" not in str(exc.value)
    bad.write_text("lat_deg: 45\nlon_deg: 8\ndate: '2015-11-21'\nimu_rate_hz: 200\n")
    meta = sensor_io.read_meta(bad)
    warn = sensor_io.date_warning(bad, meta.date)
    assert warn.startswith(f"WARNING: {bad}: date 2015-11-21 is outside the WMM2025") and "extrapolated" in warn
    assert sensor_io.date_warning(bad, dt.date(2029, 12, 31)) is None
    assert sensor_io.date_warning(bad, dt.date(2030, 1, 1)) is not None


def test_sensors_file_merges_key_by_key_over_the_scenarios_block(tmp_path):
    """A scenario's ``sensors: {gyro: {bias_room_deg_hr: 2, bias_full_temp_deg_hr: 3}}`` with ``--sensors`` giving
    ``gyro: {arw_deg_rthr: 0.05}``: the file changes the ARW and keeps the block's 2 and 3 (the shallow merge
    replaced the whole gyro block by the file's, back to the 0.5 / 1.2 deg/h defaults)."""
    from pathlib import Path

    from runner.cli import main
    from runner.filter_config import read_settings_file

    block = {"gyro": {"bias_room_deg_hr": 2.0, "bias_full_temp_deg_hr": 3.0}, "mag": {"noise_nT": 20.0}}
    f = tmp_path / "s.yaml"
    f.write_text("gyro: {arw_deg_rthr: 0.05}\nmag: {}\n")
    spec = cmd_sense.build_spec(block, str(f), None)
    assert (spec.gyro.bias_room_deg_hr, spec.gyro.bias_full_temp_deg_hr, spec.gyro.arw_deg_rthr) == (2.0, 3.0, 0.05)
    assert spec.mag.noise_nT == 20.0 and block["gyro"] == {"bias_room_deg_hr": 2.0, "bias_full_temp_deg_hr": 3.0}
    # the file wins key by key: its room bias over the block's 3 deg/h full-range figure is refused, naming the file
    f.write_text("gyro:\n  arw_deg_rthr: 0.05\n  bias_room_deg_hr: 4\n")
    with pytest.raises(Exception, match=r"s.yaml:1: gyro: bias_full_temp_deg_hr must be >= bias_room_deg_hr"):
        cmd_sense.build_spec(block, str(f), None)
    # end to end: what the filter assumes for the unit follows both
    scen = tmp_path / "swing.yaml"
    text = (Path(__file__).resolve().parents[1] / "scenarios" / "swing.yaml").read_text()
    scen.write_text(text + "sensors: {gyro: {bias_room_deg_hr: 2, bias_full_temp_deg_hr: 3}}\n")
    f.write_text("gyro: {arw_deg_rthr: 0.05}\n")
    assert main(["sense", str(scen), "--sensors", str(f), "--seed", "1", "--out", str(tmp_path / "o"),
                 "--format", "parquet", "--quiet"]) == 0
    fs = read_settings_file(tmp_path / "o" / "filter_settings.yaml")
    assert fs["gyro_arw_deg_rthr"] == 0.05 and abs(fs["gyro_bias_temp_deg_hr"] - 5.0**0.5) < 0.01


def test_a_bad_sensors_file_is_refused_before_the_scenario_is_flown(tmp_path, capsys, monkeypatch):
    """``sense SCENARIO --sensors bad.yaml`` flew the whole scenario before reading the file; now the file is
    checked first: one line naming it, its line and key, exit 2, nothing flown or written."""
    from pathlib import Path

    import runner.flight
    from runner.cli import main

    def never(*a, **k):
        raise AssertionError("the scenario was flown")

    monkeypatch.setattr(runner.flight, "fly", never)
    monkeypatch.setattr(runner.flight, "fly_scenario", never)
    bad = tmp_path / "bad.yaml"
    bad.write_text("gyro:\n  arw_deg_rthr: -1\n")
    demo = Path(__file__).resolve().parents[1] / "scenarios" / "demo.yaml"
    capsys.readouterr()
    assert main(["sense", str(demo), "--sensors", str(bad), "--seed", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{bad}:2: gyro.arw_deg_rthr: -1 is out of range" in err[0], err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize("text, needle", [
    # the merged rates are checked as load_scenario checks a scenario's own: the file, its line, its key
    ("gyro: {arw_deg_rthr: 0.05}\nimu_rate_hz: 2000\n",
     ":2: imu_rate_hz: 2000 Hz is above the simulation rate rates.sim_hz 800 Hz; allowed <= 800"),
    ("mag:\n  noise_nT: 4\n  rate_hz: 400\n", ":3: mag.rate_hz: 400 Hz is above the IMU rate imu_rate_hz 200 Hz; "
                                                     "allowed <= 200"),
    # the IMU rate the file lowers is what makes the scenario's fluxgate (25 Hz) too fast: its line
    ("imu_rate_hz: 20\n", ":1: mag.rate_hz: 25 Hz is above the IMU rate imu_rate_hz 20 Hz; allowed <= 20"),
], ids=["imu_above_truth", "mag_above_imu", "imu_below_mag"])
def test_a_sensors_file_whose_rates_the_scenario_cannot_feed_is_refused_before_flying(tmp_path, capsys, monkeypatch,
                                                                                     text, needle):
    """``sense SCENARIO --sensors F`` with ``imu_rate_hz: 2000`` flew the scenario for seconds and then named the
    scenario, with no "allowed"; now one line naming F, before anything is flown or written, exit 2."""
    from pathlib import Path

    import runner.flight
    from runner.cli import main

    def never(*a, **k):
        raise AssertionError("the scenario was flown")

    monkeypatch.setattr(runner.flight, "fly", never)
    monkeypatch.setattr(runner.flight, "fly_scenario", never)
    f = tmp_path / "fast.yaml"
    f.write_text(text)
    demo = Path(__file__).resolve().parents[1] / "scenarios" / "demo.yaml"
    capsys.readouterr()
    assert main(["sense", str(demo), "--sensors", str(f), "--seed", "1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(f"{f}{needle}"), err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
