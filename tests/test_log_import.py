"""Import of real autopilot logs (../shared/logs, read in place) and the replay against the autopilot's attitude.

Figures measured on the two shared logs (MEMS settings ``mems`` of runner.log_import, fixed a priori; the
filter is not tuned to these logs), estimate - autopilot after the 3 s alignment, RMS deg (2026-12-22):

=====================  ================  =====  =====  =======
log                    variant           roll   pitch  heading
=====================  ================  =====  =====  =======
ArduCopter .bin (ATT)  paper9(_sf)       2.5    3.8    7.8
ArduCopter .bin (ATT)  no_maneuver_st.   2.0    3.2    5.8
ArduCopter .bin (ATT)  no_airdata_mean   2.5    3.8    7.8
PX4 .ulg               paper9(_sf)       1.5    2.3    3.3
PX4 .ulg               no_maneuver_st.   0.2    0.3    1.7

Without airspeed every variant runs the no-air-data maneuver sigma (:func:`ahrs.variants.without_airdata`),
so paper9 equals no_airdata_mean here; the ``mems`` class has no scale-factor states, so paper9_sf equals
paper9.  Since the alignment's heading variance became that of the window's compass updates (2026-12-21,
:mod:`ahrs.alignment`) the ArduCopter rows moved from 2.5 / 3.1 / 6.5 (paper9) and 2.6 / 3.6 / 5.4
(no_maneuver_states) to 2.62 / 3.80 / 7.78 and 2.76 / 3.21 / 5.79: the class's 1 deg compass floor is then
about the start's heading sigma, and this log's compass is worse than that; the PX4 rows moved by under 0.1.
Since 2026-12-22 roll is scored, like heading, only where the autopilot's |pitch| < 80 deg (as ``run``
scores; :func:`runner.log_import.compare_attitude`): that masks one ATT sample, at 238.98 s in the crash,
whose roll error was 20-40 deg, and the roll figures above drop from 2.62 and 2.76.
=====================  ================  =====  =====  =======

The gates below sit about 1.5x above these figures: they catch a broken import (axis, unit, sign or time
error gives tens of degrees), not a tenth of a degree.  The six-state pitch gates were set when the
six-state variant gave 2.5 deg (1.2 before the crash); the whole-log one is met again (3.2, with the
level-flight acceleration noise of :mod:`ahrs.variants`), the one before the crash (2.2) stays a strict xfail.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from runner import cli
from runner.log_import import LogImportError, detect_format, import_log, replay_log
from runner.sensor_io import read_meta

LOGS = Path(__file__).resolve().parents[1] / ".." / "shared" / "logs"
BIN = LOGS / "arducopter-3.3-log171.bin"
ULG = LOGS / "px4-sample.ulg"
pytestmark = pytest.mark.skipif(not (BIN.is_file() and ULG.is_file()), reason="../shared/logs not present")

# The PX4 sample has no GPS: a position must be given.  Its measured field (48 uT, dip 65 deg) matches central
# Europe; the heading comparison is with the autopilot's magnetic heading (ATT_MAG_DECL = 0), so the location
# only moves the heading mean by the declination (about 2 deg).
PX4_META = "lat_deg: 47.37\nlon_deg: 8.54\ndate: '2016-06-01'\nimu_rate_hz: 250.0\nalt_m: 500.0\n"


@pytest.fixture(scope="module")
def px4_meta(tmp_path_factory):
    p = tmp_path_factory.mktemp("meta") / "px4.yaml"
    p.write_text(PX4_META)
    return read_meta(p)


@pytest.fixture(scope="module")
def ap_runs():
    return {v: replay_log(BIN, variant=v) for v in ("paper9", "no_maneuver_states")}


@pytest.fixture(scope="module")
def px4_runs(px4_meta):
    return {v: replay_log(ULG, meta=px4_meta, variant=v) for v in ("paper9", "no_maneuver_states")}


def test_dataflash_import_model():
    imp = import_log(BIN)
    log, rep = imp.log, imp.report
    assert rep.format == "dataflash" and rep.imu.startswith("IMU ")
    assert set(rep.imu_health) == {"IMU", "IMU2", "IMU3"}
    assert rep.reference.startswith("ATT")
    # boot clock, 50 Hz, about 242 s
    assert 11.0 < log.t_s[0] < 12.0 and 250.0 < log.t_s[-1] < 256.0
    assert abs(imp.meta.imu_rate_hz - 50.0) < 1.0
    # on the ground before take-off: |f| = g along -z body (FRD), rates small
    dt = np.diff(log.t_s)
    f = log.dv_b[1:] / dt[:, None]
    ground = (log.t_s[1:] > 15.0) & (log.t_s[1:] < 60.0)
    assert abs(np.median(np.linalg.norm(f[ground], axis=1)) - 9.8) < 0.3
    assert np.median(f[ground, 2]) < -9.0
    assert np.median(np.linalg.norm(log.dtheta_b[1:][ground] / dt[ground, None], axis=1)) < 0.02
    # magnetometer in tesla, about the WMM's 58 uT at Canberra, on 10 Hz rows only
    m = log.mag_b[np.isfinite(log.mag_b[:, 0])]
    assert 40e-6 < np.median(np.linalg.norm(m, axis=1)) < 75e-6
    assert 0.15 < np.isfinite(log.mag_b[:, 0]).mean() < 0.25
    # barometer as ISA pressure altitude near the GPS altitude (590 m); position and date from GPS
    assert abs(np.nanmedian(log.alt[:500]) - 530.0) < 60.0
    assert abs(imp.meta.lat_deg + 35.36) < 0.01 and abs(imp.meta.lon_deg - 149.17) < 0.01
    assert imp.meta.date.year == 2015
    # the crash: saturation detected from the data, gyro at full scale near 239 s
    sat = rep.saturation
    assert sat and sat[0].sensor == "gyro" and 236.0 < sat[0].t_start_s < 241.0
    assert np.degrees(sat[0].peak) > 1800.0
    assert any("SATURATION" in ln for ln in rep.lines())
    assert imp.overrange.shape == log.t_s.shape and imp.overrange[log.t_s < 230.0].max() == 0


def test_ulog_import_model(px4_meta):
    imp = import_log(ULG, px4_meta)
    log = imp.log
    assert imp.report.format == "ulog" and "sensor_combined" in imp.report.imu
    assert abs(imp.meta.imu_rate_hz - 250.0) < 5.0
    assert 112.0 < log.t_s[0] < 113.0  # PX4 boot clock, s
    f = log.dv_b[1:] / np.diff(log.t_s)[:, None]
    assert abs(np.median(np.linalg.norm(f, axis=1)) - 9.8) < 0.3
    m = log.mag_b[np.isfinite(log.mag_b[:, 0])]
    assert 30e-6 < np.median(np.linalg.norm(m, axis=1)) < 70e-6  # gauss -> tesla
    assert np.all(np.isnan(log.alt))  # the sample's barometer was missing (logged as invalid)
    assert imp.report.saturation == []


def test_ulog_without_gps_needs_meta():
    with pytest.raises(LogImportError, match="no GPS fix.*--meta"):
        import_log(ULG)


def test_dataflash_replay_survives_the_crash_on_the_log_clock(ap_runs):
    for v, r in ap_runs.items():
        est = r.estimate
        assert np.all(np.isfinite(est.q_nb)) and np.all(np.isfinite(est.sigma_att_n)), v  # survived the crash
        assert est.t_s[0] == r.imported.log.t_s[0]  # the log's boot clock
    # the heading before arming is the autopilot's magnetic heading: excluded, and said so
    r = ap_runs["no_maneuver_states"]
    assert r.imported.reference.heading_from_s > 70.0
    assert any("declination" in n for n in r.imported.report.notes)


def test_dataflash_follows_autopilot(ap_runs):
    six = ap_runs["no_maneuver_states"].errors
    assert six["roll"].rms_deg < 4.5 and six["heading"].rms_deg < 13.0
    clean = ap_runs["no_maneuver_states"].errors_clean  # before the crash
    assert clean["roll"].rms_deg < 4.0
    nine = ap_runs["paper9"].errors
    assert nine["roll"].rms_deg < 4.0 and nine["pitch"].rms_deg < 4.5 and nine["heading"].rms_deg < 10.0


def test_dataflash_magnetometer_not_locked_out(ap_runs):
    """Issue #6: a tilt error booked as heading put the heading outside the magnetometer gate for good
    (1013 of ~2300 samples rejected).  Before the crash, nearly every sample must pass the gate."""
    for v, r in ap_runs.items():
        est, t_sat = r.estimate, r.imported.report.saturation[0].t_start_s
        has_mag = np.isfinite(r.imported.log.mag_b[:, 0]) & (est.t_s < t_sat)
        assert est.rejected_mag[has_mag].mean() < 0.1, v


def test_dataflash_six_state_pitch(ap_runs):
    """The six-state variant's level-flight acceleration noise (ahrs.variants): pitch RMS 3.2 deg over the
    whole log (2026-12-22; 4.25 with ``| |f| - g |`` when it was 3.6)."""
    assert ap_runs["no_maneuver_states"].errors["pitch"].rms_deg < 4.0


@pytest.mark.xfail(strict=True, reason=(
    "the six-state ablation variant on a multirotor: pitch RMS 2.2 deg before the crash vs the 2.0 it met with "
    "white scale-factor noise.  Measured driver: the coherent 2 % MEMS scale-factor noise (gyro_sf_coherence_s "
    "1 s) books tilt variance in every lean, which the accelerometer (no maneuver states) then pulls toward the "
    "lean's acceleration; tracking the scale factors as consider states in this variant met it (1.8) but cost "
    "the PX4 log 0.05 deg on every axis"))
def test_dataflash_six_state_pitch_before_the_crash(ap_runs):
    assert ap_runs["no_maneuver_states"].errors_clean["pitch"].rms_deg < 2.0


def test_dataflash_recovers_after_crash(ap_runs):
    """After the crash the vehicle lies inverted: the filter keeps running and ends near roll 180 deg."""
    r = ap_runs["no_maneuver_states"]
    from runner.log_import import compare_attitude

    after = compare_attitude(r.estimate.t_s, r.estimate.q_nb, r.imported.reference, t_from=248.0)
    assert after["roll"].n > 0 and after["roll"].rms_deg < 10.0 and after["pitch"].rms_deg < 10.0


def test_ulog_follows_autopilot(px4_runs):
    six = px4_runs["no_maneuver_states"].errors
    assert six["roll"].rms_deg < 1.0 and six["pitch"].rms_deg < 0.6 and six["heading"].rms_deg < 3.0
    nine = px4_runs["paper9"].errors
    assert nine["roll"].rms_deg < 5.0 and nine["pitch"].rms_deg < 3.0 and nine["heading"].rms_deg < 7.0


@pytest.mark.parametrize("src,frac", [(BIN, 0.5), (BIN, 0.02), (ULG, 0.6), (ULG, 0.05)])
def test_truncated_logs(tmp_path, px4_meta, src, frac):
    """A truncated copy imports what it holds (documented partial import) or fails with one clear line."""
    data = src.read_bytes()
    p = tmp_path / src.name
    p.write_bytes(data[: int(len(data) * frac)])
    try:
        imp = import_log(p, None if src == BIN else px4_meta)
    except LogImportError as exc:
        msg = str(exc)
        assert str(p) in msg and "\n" not in msg
        return
    assert len(imp.log) > 10 and np.all(np.diff(imp.log.t_s) > 0)
    full_end = 254.0 if src == BIN else 181.0
    assert imp.log.t_s[-1] < full_end


@pytest.mark.parametrize("suffix", [".bin", ".ulg", ".tlog"])
def test_random_bytes(tmp_path, suffix):
    p = tmp_path / f"noise{suffix}"
    p.write_bytes(np.random.default_rng(6).bytes(50_000))
    with pytest.raises(LogImportError) as exc:
        import_log(p)
    assert str(p) in str(exc.value) and "\n" not in str(exc.value)


def test_empty_and_mislabelled(tmp_path):
    e = tmp_path / "empty.bin"
    e.write_bytes(b"")
    with pytest.raises(LogImportError, match="empty"):
        detect_format(e)
    m = tmp_path / "px4.bin"
    m.write_bytes(ULG.read_bytes()[:4096])
    with pytest.raises(LogImportError, match="not an ArduPilot DataFlash"):
        detect_format(m)


def test_replay_command_on_bin(tmp_path, capsys):
    out = tmp_path / "EST.csv"
    assert cli.main(["replay", str(BIN), "--out", str(out), "--variant", "no_maneuver_states"]) == 0
    cap = capsys.readouterr()
    text = cap.out
    # a 2015 log replays, with one warning that the field model (WMM2025) is extrapolated to its date
    assert cap.err.splitlines() == [f"WARNING: {BIN}: date 2015-11-21 is outside the WMM2025 model's life "
                                    "(2025-01-01 to 2029-12-31); its field and declination are extrapolated "
                                    "(heading less accurate)"]
    assert "SATURATION" in text and "estimate - autopilot" in text and "heading" in text
    assert "accelerometer updates rejected by the gate: 1.1 %" in text  # the filter's self-check
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape[1] == 9 and np.all(np.isfinite(rows)) and rows[0, 0] > 11.0
    # never overwrites
    assert cli.main(["replay", str(BIN), "--out", str(out)]) == 2
    # --settings over the sensor class: a 3-deg heading floor reaches every heading sigma of the estimate
    (tmp_path / "s.yaml").write_text("heading_floor_deg: 3.0\n")
    out2 = tmp_path / "EST2.csv"
    assert cli.main(["replay", str(BIN), "--out", str(out2), "--variant", "no_maneuver_states",
                     "--settings", str(tmp_path / "s.yaml")]) == 0
    sig_d = np.loadtxt(out2, delimiter=",", skiprows=1)[:, 6]
    assert sig_d.min() >= 2.999 and np.loadtxt(out, delimiter=",", skiprows=1)[:, 6].min() < 2.999


def test_imu_health_catches_unit_errors_not_a_maneuvering_fighter():
    """The median |f| check is for unit errors: an IMU in g (median about 1) or milli-g (about 1000) is unhealthy;
    a fighter pulling 2.4 g for most of the log (the demo's mavlink.tlog: 23.7 m/s^2), or a multirotor at 1 g,
    is healthy."""
    from runner.log_import import G0, _Imu, imu_health

    rng = np.random.default_rng(4)
    n = 3000
    t = np.arange(n) * 0.02
    gyro = rng.normal(0.0, 0.05, (n, 3))

    def accel(g):
        return np.column_stack([rng.normal(0.0, 0.2, n), rng.normal(0.0, 0.2, n), rng.normal(-g * G0, 0.2, n)])

    for g in (1.0, 2.4, 8.0):
        assert imu_health(_Imu("IMU", t, gyro, accel(g), np.full(n, 25.0))) == "healthy", g
    for g, scale in ((1.0, 1.0 / G0), (2.4, 1.0 / G0), (1.0, 1000.0 / G0), (0.5, 1000.0 / G0)):  # g, milli-g
        h = imu_health(_Imu("IMU", t, gyro, accel(g) * scale, np.full(n, 25.0)))
        assert h.startswith("unhealthy: median |f| = ") and "not g or milli-g" in h, (g, scale, h)


def test_autopilot_log_metadata_rate_and_settings_are_checked(tmp_path, px4_meta, capsys):
    """``--meta``'s imu_rate_hz against the log's timestamps (the PX4 sample's median interval is 4 ms: 250 Hz
    passes, 25 does not),
    and ``--settings`` against the log's IMU rate (ArduCopter 50 Hz): one line naming the file and the field."""
    import dataclasses

    with pytest.raises(LogImportError) as exc:
        import_log(ULG, dataclasses.replace(px4_meta, imu_rate_hz=25.0), meta_file="px4_25.yaml")
    assert str(exc.value).startswith("px4_25.yaml: imu_rate_hz: 25 Hz contradicts the timestamps of ")
    assert "(250 Hz" in str(exc.value) and "\n" not in str(exc.value)
    for body, key in (("filter_rate_hz: 100\n", "filter_rate_hz"), ("mag_latency_s: 100\n", "mag_latency_s")):
        (tmp_path / "s.yaml").write_text(body)
        capsys.readouterr()
        code = cli.main(["replay", str(BIN), "--settings", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "e.csv")])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and not (tmp_path / "e.csv").exists()
        assert f"{tmp_path / 's.yaml'}:1: {key}: " in err[0], err


def test_absurd_gps_date_is_refused(monkeypatch):
    """A GPS date the field model cannot be extrapolated to (after 2100) asks for ``--meta``."""
    import datetime as dt

    from runner import log_import

    monkeypatch.setattr(log_import, "_gps_to_date", lambda week, ms: dt.date(2150, 1, 1))
    with pytest.raises(LogImportError, match=r"date 2150-01-01 .* is implausible; allowed: 1900-01-01 to "
                                             r"2100-12-31: give --meta"):
        import_log(BIN)


def test_roll_is_compared_only_away_from_gimbal_lock():
    """As ``run`` scores (runner.scoring): near |pitch| = 90 deg a 0.05 deg error reads as tens of degrees of
    roll, so roll, like heading, is compared only where the reference |pitch| < 80 deg."""
    from ahrs.rotations import Euler, euler_from_quat, quat_from_euler, quat_from_rotvec, quat_mul
    from runner.log_import import ReferenceAttitude, compare_attitude

    t = np.arange(0.0, 20.0, 0.01)
    pitch = np.radians(89.9) * np.sin(np.pi * t / 20.0)
    e = Euler(np.full_like(t, 0.2), pitch, np.full_like(t, 0.5))
    q = quat_mul(quat_from_euler(e), quat_from_rotvec(np.full((t.size, 3), np.radians(0.05))))
    ref = ReferenceAttitude(t, e.roll, e.pitch, e.heading, "test")
    errs = compare_attitude(t, q, ref)
    near = np.abs(np.degrees(pitch)) >= 80.0
    assert near.sum() > 100 and errs["pitch"].n == t.size
    for ax in ("roll", "heading"):
        assert errs[ax].n == t.size - near.sum() and errs[ax].max_deg < 1.0, (ax, errs[ax])
    assert np.degrees(np.abs(euler_from_quat(q).roll - e.roll)).max() > 10.0  # what the mask leaves out


def test_replay_csv_still_requires_meta(tmp_path, capsys):
    p = tmp_path / "log.csv"
    p.write_text("t_s\n")
    assert cli.main(["replay", str(p), "--out", str(tmp_path / "e.csv")]) == 2
    assert "--meta" in capsys.readouterr().err


def test_logs_not_copied_into_repo():
    repo = Path(__file__).resolve().parents[1]
    names = {BIN.name, ULG.name}
    for root, dirs, files in os.walk(repo):
        dirs[:] = [d for d in dirs if d not in (".venv", ".git")]
        assert not names & set(files), root
