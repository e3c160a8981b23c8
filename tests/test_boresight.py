"""IMU harmonization: the boresight travels in the metadata and the AHRS rotates the increments into body axes
with it (flight and compass swing alike); the true mounting is the boresight plus a residual drawn per seed
from its own stream; the AHRS adds the residual's sigma^2 I to the attitude covariance it outputs."""

from __future__ import annotations

import dataclasses
import datetime as dt
from pathlib import Path

import numpy as np
import pytest
from synth_truth import make_truth
from test_ahrs_compass import _swing_with_kinematic_errors
from test_sensors_truthgen import static_truth

from ahrs.compass_cal import run_swing, swing_angles, swing_segments
from ahrs.rotations import quat_conj, quat_mul, rotvec_from_quat
from ahrs.run import run_ahrs
from ahrs.sensor_log import imu_boresight_C_bs, in_body_axes, to_body_axes
from runner.config import ConfigError, load_yaml, validate
from runner.pipeline import installation_spec, sensor_spec
from runner.scenario import AIRCRAFT_DIR, Aircraft, load_aircraft
from sensors.spec import InstallationSpec, SensorSpec, ideal_spec
from sensors.synthesize import _mount, imu_mounting, sensor_meta, synthesize

DATE = dt.date(2025, 6, 1)
BORESIGHT = (0.5, -0.3, 0.8)  # roll, pitch, yaw, deg


def _untold(meta):
    """The metadata with the boresight withheld from the AHRS."""
    return dataclasses.replace(meta, imu_boresight_roll_deg=0.0, imu_boresight_pitch_deg=0.0, imu_boresight_yaw_deg=0.0)


def _inst(boresight=(0.0, 0.0, 0.0), sigma=0.0) -> InstallationSpec:
    return InstallationSpec(imu_misalignment_deg=boresight, mag_misalignment_deg=(0.0, 0.0, 0.0),
                            imu_harmonization_sigma_deg=sigma)


def _max_err_deg(truth, est, skip_s: float = 5.0) -> np.ndarray:
    """Per-axis max |attitude error| (deg) after the first ``skip_s``."""
    idx = np.clip(np.searchsorted(truth.t_s, est.t_s), 0, len(truth) - 1)
    e = rotvec_from_quat(quat_mul(truth.q_nb[idx], quat_conj(est.q_nb)))
    return np.degrees(np.abs(e[est.t_s >= skip_s]).max(axis=0))


def test_to_body_axes_undoes_the_mounting_and_is_a_no_op_at_zero():
    tr = static_truth(0.5, 800.0)
    spec = ideal_spec(installation=_inst(BORESIGHT))
    log, rz = synthesize(tr, spec, DATE, np.random.default_rng(0))
    meta = sensor_meta(tr, spec, DATE)
    # C_bs of the metadata is the transpose of the C_sb the sensors were mounted with
    np.testing.assert_allclose(imu_boresight_C_bs(meta) @ rz.gyro.C_sb, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(imu_boresight_C_bs(meta), _mount(BORESIGHT).T, rtol=0, atol=1e-16)
    body = to_body_axes(log, meta)
    np.testing.assert_allclose(body.dv_b, log.dv_b @ _mount(BORESIGHT), rtol=0, atol=1e-15)
    assert np.abs(body.dv_b - log.dv_b).max() > 1e-5  # it did rotate
    assert body.mag_b is log.mag_b and body.tas is log.tas  # the magnetometer and air data are left alone
    assert to_body_axes(log, _untold(meta)) is log
    b2, m2 = in_body_axes(log, meta)
    np.testing.assert_array_equal(b2.dtheta_b, body.dtheta_b)
    assert (m2.imu_boresight_roll_deg, m2.imu_boresight_pitch_deg, m2.imu_boresight_yaw_deg) == (0.0, 0.0, 0.0)
    assert m2.imu_boresight_sigma_deg == meta.imu_boresight_sigma_deg
    assert to_body_axes(b2, m2) is b2  # the pair is not rotated twice


def test_noiseless_run_with_known_boresight_is_as_good_as_zero_boresight():
    """Ideal sensors, IMU mounted at a large boresight known through the metadata: the AHRS is as exact as with
    a zero boresight; withheld from it, its attitude shows the boresight."""
    tr = static_truth(20.0, 800.0)
    errs = {}
    for name, bs in (("zero", (0.0, 0.0, 0.0)), ("told", BORESIGHT)):
        spec = ideal_spec(installation=_inst(bs))
        log, rz = synthesize(tr, spec, DATE, np.random.default_rng(3))
        assert (rz.imu_mount_deg.roll, rz.imu_mount_deg.pitch, rz.imu_mount_deg.yaw) == bs
        meta = sensor_meta(tr, spec, DATE)
        errs[name] = _max_err_deg(tr, run_ahrs(log, meta))
        if name == "told":
            errs["untold"] = _max_err_deg(tr, run_ahrs(log, _untold(meta)))
    assert np.all(errs["zero"] < 0.01)
    np.testing.assert_allclose(errs["told"], errs["zero"], rtol=0, atol=1e-6)
    # the tilt error of the untold AHRS is the boresight's roll and pitch
    assert errs["untold"][0] > 0.4 and errs["untold"][1] > 0.25


def test_known_boresight_rotates_gyros_in_a_maneuvering_flight():
    """On the 72 deg/s roll and 60 deg turn of the synthetic flight the gyro increments matter: with the
    boresight known the estimate equals the zero-boresight estimate to rounding, unknown it does not."""
    tr = make_truth(25.0)
    q = {}
    for name, bs in (("zero", (0.0, 0.0, 0.0)), ("told", BORESIGHT)):
        spec = ideal_spec(installation=_inst(bs))
        log, _ = synthesize(tr, spec, DATE, np.random.default_rng(0))
        meta = sensor_meta(tr, spec, DATE)
        q[name] = run_ahrs(log, meta).q_nb
        if name == "told":
            q["untold"] = run_ahrs(log, _untold(meta)).q_nb
    d_told = np.degrees(np.abs(rotvec_from_quat(quat_mul(q["zero"], quat_conj(q["told"])))).max())
    d_untold = np.degrees(np.abs(rotvec_from_quat(quat_mul(q["zero"], quat_conj(q["untold"])))).max())
    assert d_told < 1e-8
    assert d_untold > 0.3


def test_swing_uses_the_same_body_frame():
    """A swing logged in IMU axes at a boresight given in the metadata calibrates exactly as the same swing
    logged in body axes; withheld, the swing's tilt and heading reference (and so the card) are off."""
    log_b, meta = _swing_with_kinematic_errors(sf_z=300e-6, lever_x_m=6.0)
    C_sb = _mount(BORESIGHT)
    log_s = dataclasses.replace(log_b, dtheta_b=log_b.dtheta_b @ C_sb.T, dv_b=log_b.dv_b @ C_sb.T)
    told = dataclasses.replace(meta, imu_boresight_roll_deg=BORESIGHT[0], imu_boresight_pitch_deg=BORESIGHT[1],
                               imu_boresight_yaw_deg=BORESIGHT[2])
    ref = run_swing(log_b, meta)
    got = run_swing(log_s, told)
    np.testing.assert_allclose(got.heading_ahrs_deg, ref.heading_ahrs_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.heading_compass_cal_deg, ref.heading_compass_cal_deg, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.cal.A, ref.cal.A, rtol=0, atol=1e-9)
    np.testing.assert_allclose(got.cal.c, ref.cal.c, rtol=0, atol=1e-13)
    assert got.gyro_scale == pytest.approx(ref.gyro_scale, abs=1e-9)
    # the public pieces rotate too (each once)
    for a, b in zip(swing_angles(log_s, told), swing_angles(log_b, meta), strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
    assert [s.tolist() for s in swing_segments(log_s, told)] == [s.tolist() for s in swing_segments(log_b, meta)]
    bad = run_swing(log_s, meta)
    roll_bad = swing_angles(log_s, meta)[0]
    assert np.degrees(np.abs(roll_bad - swing_angles(log_b, meta)[0])).min() > 0.2
    assert np.abs(bad.cal.c - ref.cal.c).max() > 100e-9  # the tilted reference field moved the card's offsets


def test_harmonization_residual_is_drawn_per_seed_from_its_own_stream():
    tr = static_truth(0.1, 800.0)
    sigma = 0.03
    spec = SensorSpec(installation=SensorSpec().installation.model_copy(update={"imu_harmonization_sigma_deg": sigma}))
    nominal = np.array(spec.installation.imu_misalignment_deg)
    draws = []
    for seed in range(400):
        _, rz = synthesize(tr, spec, DATE, np.random.default_rng(seed))
        m = rz.imu_mount_deg
        draws.append((m.roll, m.pitch, m.yaw))
        if seed < 3:  # the sensors were mounted at the drawn angles; the draw is the seed's 8th spawned stream
            np.testing.assert_allclose(rz.gyro.C_sb, _mount(draws[-1]), rtol=0, atol=0)
            np.testing.assert_allclose(rz.accel.C_sb, _mount(draws[-1]), rtol=0, atol=0)
            assert m == imu_mounting(spec.installation, np.random.default_rng(seed).spawn(8)[7])
    d = np.array(draws) - nominal
    assert np.all(np.abs(d.mean(axis=0)) < 0.2 * sigma)  # standard error of the mean: sigma / 20
    assert np.all(np.abs(d.std(axis=0) / sigma - 1.0) < 0.15)
    # the same seed gives the same draw; the metadata gives the nominal boresight, never the draw
    _, again = synthesize(tr, spec, DATE, np.random.default_rng(7))
    assert (again.imu_mount_deg.roll, again.imu_mount_deg.pitch, again.imu_mount_deg.yaw) == draws[7]
    meta = sensor_meta(tr, spec, DATE)
    assert (meta.imu_boresight_roll_deg, meta.imu_boresight_pitch_deg, meta.imu_boresight_yaw_deg) == tuple(nominal)
    assert meta.imu_boresight_sigma_deg == sigma
    # sigma 0: the true mounting is the boresight exactly, and every other stream of the seed is unchanged
    spec0 = spec.model_copy(update={"installation": spec.installation.model_copy(
        update={"imu_harmonization_sigma_deg": 0.0})})
    log0, rz0 = synthesize(tr, spec0, DATE, np.random.default_rng(5))
    log5, rz5 = synthesize(tr, spec, DATE, np.random.default_rng(5))
    assert (rz0.imu_mount_deg.roll, rz0.imu_mount_deg.pitch, rz0.imu_mount_deg.yaw) == tuple(nominal)
    for tri in ("gyro", "accel"):
        for f in ("bias_room", "bias_turn_on", "scale_factor", "nonorthogonality", "temp_c1", "g_sensitivity"):
            np.testing.assert_array_equal(getattr(getattr(rz0, tri), f), getattr(getattr(rz5, tri), f))
    np.testing.assert_array_equal(rz0.series.gyro_bias_s, rz5.series.gyro_bias_s)
    np.testing.assert_array_equal(rz0.series.sample_time_s, rz5.series.sample_time_s)
    np.testing.assert_array_equal(rz0.mag.hard_iron_b, rz5.mag.hard_iron_b)
    for f in ("mag_b", "tas", "alt", "temp_c"):
        np.testing.assert_array_equal(getattr(log0, f), getattr(log5, f))
    assert not np.array_equal(log0.dv_b, log5.dv_b)  # the mounting did change


def test_ideal_spec_has_no_harmonization_residual():
    assert ideal_spec().installation.imu_harmonization_sigma_deg == 0.0
    assert ideal_spec(installation=_inst(BORESIGHT, sigma=0.05)).installation.imu_harmonization_sigma_deg == 0.0
    assert ideal_spec(installation=_inst(BORESIGHT)).installation.imu_misalignment_deg == BORESIGHT
    assert SensorSpec().installation.imu_harmonization_sigma_deg == 0.03


def test_output_covariance_includes_the_harmonization_sigma():
    tr = static_truth(6.0, 800.0)
    spec = SensorSpec()
    log, _ = synthesize(tr, spec, DATE, np.random.default_rng(2))
    meta = sensor_meta(tr, spec, DATE)
    a = run_ahrs(log, dataclasses.replace(meta, imu_boresight_sigma_deg=0.0))
    b = run_ahrs(log, dataclasses.replace(meta, imu_boresight_sigma_deg=0.05))
    np.testing.assert_array_equal(a.q_nb, b.q_nb)
    np.testing.assert_array_equal(a.gyro_bias_b, b.gyro_bias_b)
    s2 = np.radians(0.05) ** 2
    np.testing.assert_allclose(b.P_att_n - a.P_att_n, np.broadcast_to(s2 * np.eye(3), a.P_att_n.shape), rtol=0,
                               atol=1e-15)
    np.testing.assert_allclose(b.sigma_att_n**2, a.sigma_att_n**2 + s2, rtol=1e-12, atol=0)


def test_aircraft_yaml_carries_the_harmonization_sigma(tmp_path):
    ac = load_aircraft("f16")
    assert ac.installation.imu.harmonization_sigma_deg == 0.03
    inst = installation_spec(ac)
    assert inst.imu_harmonization_sigma_deg == 0.03 and inst.imu_misalignment_deg == (0.02, -0.03, 0.04)
    text = (AIRCRAFT_DIR / "f16.yaml").read_text()
    line = next(i for i, t in enumerate(text.splitlines(), 1) if "harmonization_sigma_deg:" in t)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("harmonization_sigma_deg: 0.03", "harmonization_sigma_deg: -0.1"))
    with pytest.raises(ConfigError, match=rf"bad.yaml:{line}: installation.imu.harmonization_sigma_deg: -0.1 is out "
                                          r"of range; allowed >= 0"):
        validate(Aircraft, *load_yaml(bad), str(bad))
    # the magnetometer has no harmonization (its misalignment is the swing's to calibrate); optional for the IMU
    bad.write_text(text.replace("    misalignment_deg: {roll: 0.3, pitch: -0.2, yaw: 0.5}",
                                "    misalignment_deg: {roll: 0.3, pitch: -0.2, yaw: 0.5}\n"
                                "    harmonization_sigma_deg: 0.03"))
    with pytest.raises(ConfigError, match=r"installation.magnetometer.harmonization_sigma_deg: unknown key"):
        validate(Aircraft, *load_yaml(bad), str(bad))
    bad.write_text(text.replace("    harmonization_sigma_deg: 0.03\n", ""))
    assert validate(Aircraft, *load_yaml(bad), str(bad)).installation.imu.harmonization_sigma_deg == 0.0


def test_sense_and_run_give_one_seed_the_same_sensor_spec(tmp_path):
    """``sense`` on a fly output (truth.parquet with its scenario.yaml beside it) builds the unit that ``run``
    builds: the lever arms about the fuelled CG that JSBSim computes (``sense`` used the empty-fuel nominal CG
    before: 5.766 m against 5.850 m for the IMU, so one seed gave two different logs)."""
    import argparse
    import shutil

    from synth_truth import make_truth

    from runner import cmd_sense
    from runner.scenario import load_scenario
    from runner.truth_io import write_truth

    src = Path(__file__).resolve().parents[1] / "scenarios" / "flight1.yaml"
    shutil.copy(src, tmp_path / "scenario.yaml")
    write_truth(make_truth(), tmp_path / "truth.parquet")
    args = argparse.Namespace(source=str(tmp_path / "truth.parquet"), date=None, quiet=True, sensors=None)
    _, scenario, aircraft, source = cmd_sense._load_input(args)
    spec = cmd_sense.build_spec(dict(scenario.sensors), None, cmd_sense._installation(aircraft), source)
    scenario, aircraft = load_scenario(src)
    want = sensor_spec(scenario, aircraft)
    assert spec.installation == want.installation
    assert spec.model_dump() == want.model_dump()
    cg = installation_spec(aircraft).imu_lever_arm_m
    assert abs(cg[0] - 5.850) < 0.01  # the fuelled CG, not the nominal one
