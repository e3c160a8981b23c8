"""Replay CLI and malformed logs: one clear line and exit 2, or documented handling; never NaN output."""

import argparse

import numpy as np
import pytest
from ahrs_synth import TABLE12, synth

from ahrs.run import run_ahrs
from runner import cmd_replay
from runner.sensor_io import write_meta, write_sensor_log


@pytest.fixture(scope="module")
def run():
    return synth(profile=[(0, 4.0), (2, 6.0, 5.0), (0, 2.0)], errors=TABLE12, seed=5)


def _args(tmp, log, **kw):
    d = dict(log=str(log), meta=str(tmp / "m.yaml"), mag_cal=None, truth=None, variant="paper9",
             lever_arm=(0.0, 0.0, 0.0), out=str(tmp / "est.csv"))
    d.update(kw)
    return argparse.Namespace(**d)


def _write(tmp, r, name="log.csv"):
    write_sensor_log(r.log, tmp / name)
    if not (tmp / "m.yaml").exists():
        write_meta(r.meta, tmp / "m.yaml", increments="raw")
    return tmp / name


def test_replay_writes_estimate_and_refuses_overwrite(tmp_path, run, capsys):
    log = _write(tmp_path, run)
    assert cmd_replay.main(_args(tmp_path, log)) == 0
    est = np.genfromtxt(tmp_path / "est.csv", delimiter=",", names=True)
    assert np.all(np.isfinite(est["heading_deg"])) and est.size == len(run.log)
    with pytest.raises(cmd_replay.ReplayError, match="exists"):
        cmd_replay.main(_args(tmp_path, log))


def test_missing_column_is_one_line(tmp_path, run):
    log = _write(tmp_path, run)
    text = log.read_text().splitlines()
    hdr = text[0].split(",")
    i = hdr.index("dv_z_mps")
    bad = [",".join(c for j, c in enumerate(line.split(",")) if j != i) for line in text]
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(Exception, match="dv_z_mps") as e:
        cmd_replay.main(_args(tmp_path, p))
    assert "\n" not in str(e.value) and getattr(e.value, "exit_code", 0) == 2
    assert not (tmp_path / "est.csv").exists()


def test_non_increasing_time_rejected_by_filter_api(run):
    log = run.log
    t = log.t_s.copy()
    t[100] = t[99]
    bad = type(log)(t, log.dtheta_b, log.dv_b, log.mag_b, log.tas, log.alt, log.temp_c)
    with pytest.raises(ValueError, match="t_s: not strictly increasing at row 100"):
        run_ahrs(bad, run.meta, grid=run.grid)


def test_nan_rows_and_absurd_f_are_handled(run):
    log = run.log
    dth, dv = log.dtheta_b.copy(), log.dv_b.copy()
    dth[500:503] = np.nan
    dv[800:805] = np.nan
    dv[1200] *= 1000.0  # a spike / unit error on one row: |f| absurd
    bad = type(log)(log.t_s, dth, dv, log.mag_b, log.tas, log.alt, log.temp_c)
    est = run_ahrs(bad, run.meta, grid=run.grid)
    ref = run_ahrs(log, run.meta, grid=run.grid)
    assert np.all(np.isfinite(est.q_nb)) and np.all(np.isfinite(est.P_att_n))
    d = np.degrees(np.abs(est.sigma_att_n - ref.sigma_att_n)).max()
    assert d > 0  # the lost gyro rows inflated the covariance
    # the lost rows cost little: the worst error against truth is within 0.1 deg of the clean run's
    # (measured 0.15 against 0.095 deg in pitch, 0.117 against 0.081 in roll)
    from ahrs_synth import attitude_errors_deg

    worst = [np.degrees(np.abs(attitude_errors_deg(e.q_nb, run.q_nb)["eps_n"])).max(axis=0) for e in (est, ref)]
    assert np.all(worst[0] < worst[1] + 0.1), worst


def test_wrong_unit_dv_in_g_is_one_line(tmp_path, run):
    r = run
    log = type(r.log)(r.log.t_s, r.log.dtheta_b, r.log.dv_b / 9.80665, r.log.mag_b, r.log.tas, r.log.alt,
                      r.log.temp_c)
    write_sensor_log(log, tmp_path / "g.csv")
    write_meta(r.meta, tmp_path / "m.yaml", increments="raw")
    with pytest.raises(cmd_replay.ReplayError, match="dv_"):
        cmd_replay.main(_args(tmp_path, tmp_path / "g.csv"))


@pytest.mark.parametrize("scale,unit", [(1e-5, "gauss"), (1e-3, "microtesla")])
def test_wrong_unit_mag_is_one_line(tmp_path, run, scale, unit):
    """The magnetometer's median |m| is checked against the field model at the log's site."""
    r = run
    log = type(r.log)(r.log.t_s, r.log.dtheta_b, r.log.dv_b, r.log.mag_b * scale, r.log.tas, r.log.alt,
                      r.log.temp_c)
    write_sensor_log(log, tmp_path / "m.csv")
    write_meta(r.meta, tmp_path / "m.yaml", increments="raw")
    with pytest.raises(cmd_replay.ReplayError, match=r"'mag_\*_nT' have median .* factor of 3") as e:
        cmd_replay.main(_args(tmp_path, tmp_path / "m.csv"))
    assert "\n" not in str(e.value)
    assert not (tmp_path / "est.csv").exists()


def test_bad_out_and_lever_arm_fail_before_the_run(tmp_path, run, monkeypatch):
    """A bad --out or --lever-arm is refused before the filter runs (it would be lost work after)."""
    log = _write(tmp_path, run)
    import ahrs.run

    def never(*a, **k):
        raise AssertionError("the filter ran before the arguments were checked")

    monkeypatch.setattr(ahrs.run, "run_ahrs", never)
    with pytest.raises(Exception, match="directory .*missing.* does not exist") as e:
        cmd_replay.main(_args(tmp_path, log, out=str(tmp_path / "missing" / "est.csv")))
    assert getattr(e.value, "exit_code", 0) == 2
    (tmp_path / "afile").write_text("x")
    with pytest.raises(Exception, match="is not a directory"):
        cmd_replay.main(_args(tmp_path, log, out=str(tmp_path / "afile" / "est.csv")))
    with pytest.raises(cmd_replay.ReplayError, match="--lever-arm: nan 0 0"):
        cmd_replay.main(_args(tmp_path, log, lever_arm=(float("nan"), 0.0, 0.0)))


def test_output_files_get_the_users_permissions(tmp_path, run):
    import os

    old = os.umask(0o022)
    try:
        log = _write(tmp_path, run)
        assert cmd_replay.main(_args(tmp_path, log)) == 0
    finally:
        os.umask(old)
    assert (tmp_path / "est.csv").stat().st_mode & 0o777 == 0o644
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("body,pattern", [
    ("t_s,roll_deg,pitch_deg,heading_deg\n1,abc,1,2\n", r"'roll_deg' holds text"),
    ("t_s,roll_deg,pitch_deg,heading_deg\n", r"no data rows"),
    ("t_s,roll_deg,pitch_deg,heading_deg\n1,0,0,0\n1,0,0,0\n", r"'t_s' does not increase at data row 2"),
    ("t_s,roll_deg,pitch_deg,heading_deg\n1,0,,0\n", r"'pitch_deg' is empty or not finite at data row 1"),
    ("t_s,roll_deg,pitch_deg,heading_deg\n5000,0,0,0\n5001,0,0,0\n", r"outside the log's"),
    ("t_s,roll_deg,pitch_deg,heading_deg\n" + "".join(f"{k * 5},0,0,0\n" for k in range(0, 6000)),
     r"over 10 times the log's .*milliseconds"),
])
def test_bad_truth_csv_is_one_line(tmp_path, run, body, pattern):
    log = _write(tmp_path, run)
    (tmp_path / "truth.csv").write_text(body)
    with pytest.raises(cmd_replay.ReplayError, match=pattern) as e:
        cmd_replay.main(_args(tmp_path, log, truth=str(tmp_path / "truth.csv")))
    assert "\n" not in str(e.value)
    assert not (tmp_path / "est.csv").exists()


@pytest.mark.parametrize("card,pattern", [
    ("A: [[0,0,0],[0,0,0],[0,0,0]]\nc_nT: [0,0,0]\n", r"A: gains 0\.\.0"),
    ("A: [[-1,0,0],[0,1,0],[0,0,1]]\nc_nT: [0,0,0]\n", r"not a reflection"),
    ("A: [[1,0,0],[0,1,0],[0,0,1]]\nc_nT: [0,0,0]\nfoo: 1\n", r"foo: unknown key"),
    ("A: [[1,0,0],[0,1,0],[0,0,1]]\nc_nT: [1.0e6,0,0]\n", r"c_nT: \|c\| = 1000000 nT"),
])
def test_implausible_deviation_card_is_refused(tmp_path, card, pattern):
    (tmp_path / "cal.yaml").write_text(card)
    with pytest.raises(cmd_replay.ReplayError, match=pattern):
        cmd_replay.read_mag_cal(tmp_path / "cal.yaml")
    (tmp_path / "ok.yaml").write_text("A: [[1.05,0.02,0],[0,0.97,0],[0,0,1]]\nc_nT: [1500,-800,300]\n")
    assert cmd_replay.read_mag_cal(tmp_path / "ok.yaml").A[0, 0] == 1.05


def test_time_gap_is_reported_and_output_finite(tmp_path, run, capsys):
    r = run
    keep = np.ones(len(r.log), bool)
    keep[1000:1040] = False
    sl = type(r.log)(*(getattr(r.log, f)[keep] for f in ("t_s", "dtheta_b", "dv_b", "mag_b", "tas", "alt", "temp_c")))
    write_sensor_log(sl, tmp_path / "gap.csv")
    write_meta(r.meta, tmp_path / "m.yaml", increments="raw")
    assert cmd_replay.main(_args(tmp_path, tmp_path / "gap.csv")) == 0
    assert "gaps" in capsys.readouterr().out
    est = np.genfromtxt(tmp_path / "est.csv", delimiter=",", names=True)
    assert np.all(np.isfinite(est["roll_deg"]))


def test_magnetometer_outage_keeps_running(run):
    mag = run.log.mag_b.copy()
    mag[200:] = np.nan
    bad = type(run.log)(run.log.t_s, run.log.dtheta_b, run.log.dv_b, mag, run.log.tas, run.log.alt, run.log.temp_c)
    est = run_ahrs(bad, run.meta, grid=run.grid)
    assert np.all(np.isfinite(est.q_nb))
    assert est.sigma_att_n[-1, 2] > run_ahrs(run.log, run.meta, grid=run.grid).sigma_att_n[-1, 2]


def test_replay_takes_the_interface_timing_from_the_metadata(tmp_path, run, monkeypatch):
    """The fluxgate latency, the TAS lag and the IMU's bandwidths of the metadata reach the filter's settings
    (a log replayed without them would compare every compass sample with the wrong attitude, and leave the
    sensors' lag in every rotation)."""
    import dataclasses

    import ahrs.run

    write_sensor_log(run.log, tmp_path / "log.csv")
    write_meta(dataclasses.replace(run.meta, mag_latency_s=0.02, tas_lag_s=0.1, gyro_bandwidth_hz=150.0,
                                   accel_bandwidth_hz=120.0), tmp_path / "m.yaml",
               increments="raw")
    seen = {}
    real = ahrs.run.run_ahrs

    def spy(log, meta, settings=None, *a, **kw):
        seen["settings"] = settings
        return real(log, meta, settings, *a, **kw)

    monkeypatch.setattr(ahrs.run, "run_ahrs", spy)
    assert cmd_replay.main(_args(tmp_path, tmp_path / "log.csv")) == 0
    assert (seen["settings"].mag_latency_s, seen["settings"].tas_lag_s) == (0.02, 0.1)
    assert (seen["settings"].gyro_bandwidth_hz, seen["settings"].accel_bandwidth_hz) == (150.0, 120.0)


def test_replay_takes_the_imu_boresight_from_the_metadata(tmp_path, run, monkeypatch):
    """The harmonization boresight and its sigma written beside a log reach the AHRS (which rotates the
    increments with the boresight and adds the sigma to its output covariance)."""
    import csv
    import dataclasses

    import ahrs.run

    write_sensor_log(run.log, tmp_path / "log.csv")
    write_meta(dataclasses.replace(run.meta, imu_boresight_roll_deg=0.02, imu_boresight_pitch_deg=-0.03,
                                   imu_boresight_yaw_deg=0.04, imu_boresight_sigma_deg=0.5), tmp_path / "m.yaml",
               increments="raw")
    seen = {}
    real = ahrs.run.run_ahrs

    def spy(log, meta, *a, **kw):
        seen["meta"] = meta
        return real(log, meta, *a, **kw)

    monkeypatch.setattr(ahrs.run, "run_ahrs", spy)
    assert cmd_replay.main(_args(tmp_path, tmp_path / "log.csv")) == 0
    m = seen["meta"]
    assert (m.imu_boresight_roll_deg, m.imu_boresight_pitch_deg, m.imu_boresight_yaw_deg,
            m.imu_boresight_sigma_deg) == (0.02, -0.03, 0.04, 0.5)
    rows = list(csv.DictReader((tmp_path / "est.csv").open()))
    assert min(float(r["sigma_d_deg"]) for r in rows) >= 0.5  # sigma^2 I added to every row's covariance


def test_replay_prints_the_self_check_and_warns_above_its_threshold(tmp_path, run, capsys, monkeypatch):
    """The share of gated-out accelerometer updates is printed; above ``ACCEL_REJECTED_WARN`` a warning
    goes to stderr and the exit status stays 0 (a threshold below zero makes this calm log cross it)."""
    import ahrs.estimate

    log = _write(tmp_path, run)
    assert cmd_replay.main(_args(tmp_path, log)) == 0
    out = capsys.readouterr()
    assert "accelerometer updates rejected by the gate:" in out.out and out.err == ""
    monkeypatch.setattr(ahrs.estimate, "ACCEL_REJECTED_WARN", -1.0)
    assert cmd_replay.main(_args(tmp_path, log, out=str(tmp_path / "est2.csv"))) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("replay: warning: the innovation gate rejected")


def test_replay_settings_file_reaches_the_filter_and_a_bad_one_is_one_line(tmp_path, run, capsys):
    """``--settings FILE.yaml`` (EkfSettings fields, as a scenario's ahrs: block) over the metadata's: a 2-deg
    heading floor shows in every heading sigma; a misspelt key is one line naming the file, line and key,
    exit 2, and no EST.csv."""
    from runner.cli import main

    log = _write(tmp_path, run)
    (tmp_path / "s.yaml").write_text("# what this unit's filter assumes\nheading_floor_deg: 2.0\n")
    assert cmd_replay.main(_args(tmp_path, log, settings=str(tmp_path / "s.yaml"))) == 0
    est = np.genfromtxt(tmp_path / "est.csv", delimiter=",", names=True)
    assert est["sigma_d_deg"].min() >= 1.999
    assert cmd_replay.main(_args(tmp_path, log, out=str(tmp_path / "plain.csv"))) == 0
    assert np.genfromtxt(tmp_path / "plain.csv", delimiter=",", names=True)["sigma_d_deg"].max() < 1.0
    # an explicit --lever-arm wins over the file's lever_arm_m; without it the file's holds
    import ahrs.run

    seen, real = [], ahrs.run.run_ahrs

    def spy(log, meta, settings=None, *a, **kw):
        seen.append(settings.lever_arm_m)
        return real(log, meta, settings, *a, **kw)

    (tmp_path / "arm.yaml").write_text("lever_arm_m: [1.0, 2.0, 3.0]\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ahrs.run, "run_ahrs", spy)
        assert cmd_replay.main(_args(tmp_path, log, settings=str(tmp_path / "arm.yaml"), lever_arm=None,
                                     out=str(tmp_path / "a1.csv"))) == 0
        assert cmd_replay.main(_args(tmp_path, log, settings=str(tmp_path / "arm.yaml"), lever_arm=(0.5, 0.0, 0.0),
                                     out=str(tmp_path / "a2.csv"))) == 0
    assert seen == [(1.0, 2.0, 3.0), (0.5, 0.0, 0.0)]
    (tmp_path / "bad.yaml").write_text("heading_floor_deg: 0.1\nheding_floor_deg: 2.0\n")
    capsys.readouterr()
    code = main(["replay", str(log), "--meta", str(tmp_path / "m.yaml"), "--settings", str(tmp_path / "bad.yaml"),
                 "--out", str(tmp_path / "never.csv")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and not (tmp_path / "never.csv").exists()
    assert "bad.yaml:2: heding_floor_deg: unknown key; did you mean 'heading_floor_deg'?" in err[0]
