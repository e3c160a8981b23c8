"""Compass swing (paper section 3): the 6-state KF recovers injected coefficients; vertical terms in flight."""

import dataclasses

import numpy as np
import pytest
from ahrs_synth import SensorErrors, synth

from ahrs.compass_cal import (
    MagCal,
    calibrate_swing,
    card_from_s,
    estimate_vertical_terms,
    largest_heading_gap_deg,
    run_swing,
)
from ahrs.run import run_ahrs

K_TRUE = ((1.04, 0.03, 0.0), (-0.02, 0.97, 0.0), (0.0, 0.0, 1.0))
H_TRUE = (1500.0, -800.0, 0.0)


def test_swing_recovers_six_coefficients():
    rng = np.random.default_rng(1)
    m_n = np.array([21e-6, 1.2e-6, 43e-6])
    n = 3600
    psi = np.linspace(0, 2 * np.pi, n)
    C = np.zeros((n, 3, 3))
    C[:, 0, 0], C[:, 0, 1], C[:, 1, 0], C[:, 1, 1], C[:, 2, 2] = np.cos(psi), -np.sin(psi), np.sin(psi), \
        np.cos(psi), 1.0
    m_b = np.einsum("nji,j->ni", C, m_n)
    K = np.array(K_TRUE)
    m_raw = m_b @ K.T + np.array(H_TRUE) * 1e-9 + rng.normal(0, 30e-9, (n, 3))
    s, P = calibrate_swing(m_raw, C, m_n, sigma_nT=30.0)
    Kinv = np.linalg.inv(K[:2, :2])
    s_true = np.hstack([(-Kinv @ (np.array(H_TRUE[:2]) * 1e-9 + K[:2, 2] * m_b[0, 2]))[:, None], Kinv])
    np.testing.assert_allclose(s[:, 1:], s_true[:, 1:], atol=2e-3)
    np.testing.assert_allclose(s[:, 0], s_true[:, 0], atol=20e-9)
    cal = card_from_s(s)
    corr = cal.apply(m_raw)
    decl = np.arctan2(m_n[1], m_n[0])
    h_cal = np.arctan2(-corr[:, 1], corr[:, 0]) + decl
    d = np.degrees(np.arctan2(np.sin(h_cal - psi), np.cos(h_cal - psi)))
    assert np.sqrt(np.mean(d**2)) < 0.1  # residual heading error at the swing's headings (paper table 3)


def _ground_swing(turn_fraction=1.0):
    """A synthetic level swing at 3 deg/s through ``turn_fraction`` of a full turn: (log, meta)."""
    from ahrs import geomag
    from ahrs.sensor_log import SensorLog, SensorMeta

    class _M:  # the swing site
        lat_deg, lon_deg, alt_m = 47.0, 8.0, 0.0
        import datetime as _d
        date = _d.date(2025, 6, 1)
    lat = np.radians(_M.lat_deg)
    rate = np.radians(3.0)
    m_n = geomag.field_n(lat, np.radians(_M.lon_deg), 0.0, geomag.decimal_year(_M.date))
    t = np.arange(0, turn_fraction * 2 * np.pi / rate, 1 / 50.0)
    psi = rate * t
    C = np.zeros((t.size, 3, 3))
    C[:, 0, 0], C[:, 0, 1], C[:, 1, 0], C[:, 1, 1], C[:, 2, 2] = np.cos(psi), -np.sin(psi), np.sin(psi), \
        np.cos(psi), 1.0
    m_raw = np.einsum("nji,j->ni", C, m_n) @ np.array(K_TRUE).T + np.array(H_TRUE) * 1e-9
    w_ie = 7.292115e-5 * np.array([np.cos(lat), 0, -np.sin(lat)])
    dth = np.zeros((t.size, 3))
    dth[:, 2] = rate / 50.0
    dth += np.einsum("nji,j->ni", C, w_ie) / 50.0
    dv = np.tile([0.0, 0.0, -9.80665 / 50.0], (t.size, 1))
    log = SensorLog(t, dth, dv, m_raw, np.full(t.size, np.nan), np.full(t.size, np.nan), np.full(t.size, np.nan))
    return log, SensorMeta(_M.lat_deg, _M.lon_deg, _M.date, 50.0, start_heading_deg=0.0)


def test_heading_gap():
    assert largest_heading_gap_deg(np.radians([0.0, 90.0, 180.0, 270.0])) == pytest.approx(90.0)
    assert largest_heading_gap_deg(np.radians([10.0, 20.0])) == pytest.approx(350.0)
    assert largest_heading_gap_deg(np.radians([350.0, 370.0, 400.0])) == pytest.approx(310.0)  # wraps
    assert largest_heading_gap_deg(np.array([])) == 360.0


def test_run_swing_refuses_what_is_not_a_swing():
    """A quarter turn, or an airborne log, would give a card fitted to a few headings: refused, named."""
    log, meta = _ground_swing(0.25)
    with pytest.raises(ValueError, match="unvisited"):
        run_swing(log, meta)
    log, meta = _ground_swing(0.9)  # 36 deg left: still a swing
    assert run_swing(log, meta).cal is not None
    log, meta = _ground_swing()
    log = dataclasses.replace(log, tas=np.full(log.t_s.size, 250.0))
    with pytest.raises(ValueError, match="'tas_mps'.*not a ground swing"):
        run_swing(log, meta)


def test_run_swing_on_synthetic_ground_swing():
    log, meta = _ground_swing()
    res = run_swing(log, meta, n_table=8)
    d = (res.heading_compass_cal_deg - res.heading_ahrs_deg + 180) % 360 - 180
    assert np.max(np.abs(d)) < 0.1
    raw = (res.heading_compass_raw_deg - res.heading_ahrs_deg + 180) % 360 - 180
    assert np.max(np.abs(raw)) > 1.0  # the deviation was real


def test_vertical_terms_from_banked_flight_improve_heading():
    """A z hard-iron offset the 2-D swing cannot see biases heading in banked flight; the in-flight
    least squares recovers it from the first pass's attitude."""
    hard = (0.0, 0.0, 2500.0)
    r = synth(errors=SensorErrors(mag_hard_nT=hard, mag_noise_nT=20.0), seed=4)
    est1 = run_ahrs(r.log, r.meta, grid=r.grid, mag_cal=MagCal())
    from ahrs.rotations import dcm_from_quat

    m_n = np.mean(np.einsum("nij,nj->ni", dcm_from_quat(r.q_nb), r.m_b_true), axis=0)
    cal3 = estimate_vertical_terms(r.log.mag_b, dcm_from_quat(est1.q_nb), m_n, MagCal())
    assert abs(cal3.c[2] + 2500e-9) < 300e-9


def _swing_with_kinematic_errors(sf_z: float, lever_x_m: float, seed: int = 0):
    """One level ground swing (standstill, a full right turn at 2 deg/s with 2 s ramps, standstill) sensed by
    an IMU ``lever_x_m`` ahead of the turn axis (its centripetal and tangential acceleration in the
    accelerometers) with a heading-gyro scale error ``sf_z``; hard and soft iron, 5 nT noise."""
    import datetime as dt

    from ahrs import geomag
    from ahrs.rotations import Euler, dcm_from_euler
    from ahrs.sensor_log import SensorLog, SensorMeta

    rng = np.random.default_rng(seed)
    rate_hz, lat_deg, lon_deg, date = 100.0, 47.0, 8.0, dt.date(2025, 6, 1)
    lat = np.radians(lat_deg)
    m_n = geomag.field_n(lat, np.radians(lon_deg), 0.0, geomag.decimal_year(date))
    w_max, ramp, settle = np.radians(2.0), 2.0, 30.0
    cruise = 2 * np.pi / w_max - ramp  # the ramps turn w_max * ramp / 2 each: one full turn in all
    t = np.arange(1, int((2 * settle + 2 * ramp + cruise) * rate_hz) + 1) / rate_hz
    tau = t - settle
    wz = w_max * np.clip(np.minimum(tau, ramp + cruise + ramp - tau) / ramp, 0.0, 1.0)
    heading = np.radians(352.5) + np.cumsum(wz) / rate_hz
    roll, pitch = np.radians(0.3), np.radians(0.6)
    C = dcm_from_euler(Euler(roll=np.full(t.size, roll), pitch=np.full(t.size, pitch), heading=heading))
    w_ie = 7.292115e-5 * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    w_b = np.einsum("nji,nj->ni", C, np.stack([0 * wz, 0 * wz, wz], axis=-1) + w_ie)
    wdot_b = np.gradient(w_b, 1 / rate_hz, axis=0)
    r = np.array([lever_x_m, 0.0, 0.0])
    f_b = np.einsum("nji,j->ni", C, [0.0, 0.0, -9.80665]) + np.cross(wdot_b, r) + np.cross(w_b, np.cross(w_b, r))
    dth = w_b * np.array([1.0, 1.0, 1.0 + sf_z]) / rate_hz + rng.normal(0.0, np.radians(0.02 / 60) / np.sqrt(rate_hz),
                                                                      (t.size, 3))
    dv = f_b / rate_hz + rng.normal(0.0, 0.02 / 60 / np.sqrt(rate_hz), (t.size, 3))
    K = np.array([[1.02, 0.01, 0.005], [-0.01, 0.98, 0.01], [0.0, 0.0, 1.0]])
    mag = np.einsum("nji,j->ni", C, m_n) @ K.T + np.array([200.0, -150.0, 0.0]) * 1e-9 \
        + rng.normal(0.0, 5e-9, (t.size, 3))
    mag[np.arange(t.size) % 4 != 0] = np.nan
    log = SensorLog(t, dth, dv, mag, np.full(t.size, np.nan), np.full(t.size, np.nan), np.full(t.size, np.nan))
    return log, SensorMeta(lat_deg, lon_deg, date, rate_hz, start_heading_deg=352.5)


def _table_residual_deg(res) -> float:
    return float(np.max(np.abs((res.heading_compass_cal_deg - res.heading_ahrs_deg + 180.0) % 360.0 - 180.0)))


def test_swing_estimates_gyro_scale_and_turn_lever_arm():
    """A 700 ppm heading-gyro scale error makes the gyro reference 0.25 deg apart at the start heading before
    and after the full turn, a sawtooth in heading no deviation card follows, and the IMU 6 m ahead of the
    turn axis tilts the accelerometer levelling by 0.04 deg while turning: the paper's 6-state swing leaves
    more than 0.1 deg on the heading table; the 7-state swing (gyro scale) with the lever-arm-corrected tilt
    recovers both and the table residual."""
    log, meta = _swing_with_kinematic_errors(sf_z=700e-6, lever_x_m=6.0)
    assert _table_residual_deg(run_swing(log, meta, kinematic=False)) > 0.1
    res = run_swing(log, meta)
    assert abs(res.gyro_scale - 700e-6) < 100e-6
    assert abs(res.turn_lever_arm_m[0] - 6.0) < 0.3 and abs(res.turn_lever_arm_m[1]) < 0.3
    assert _table_residual_deg(res) < 0.05
    # without kinematic errors the extra states stay at zero
    log0, meta0 = _swing_with_kinematic_errors(sf_z=0.0, lever_x_m=0.0, seed=1)
    res0 = run_swing(log0, meta0)
    assert abs(res0.gyro_scale) < 100e-6 and np.all(np.abs(res0.turn_lever_arm_m) < 0.3)
    assert _table_residual_deg(res0) < 0.05


@pytest.mark.slow
def test_card_takes_in_the_swings_leveling_error():
    """The swing levels its reference with the accelerometers, and the card agrees with that reference: with
    a turn-on accelerometer bias as the swing's only error, the card's heading error in level flight (at the
    true attitude, 24 headings, 24 seeds) is about ``tan(dip) sigma_b / g``, the term
    ``ahrs.ekf.with_swing_card`` adds to the heading floor, and nearly nothing without the bias."""
    from flights import flown

    from ahrs import ekf
    from ahrs.ekf import EkfSettings
    from ahrs.rotations import Euler, dcm_from_quat, quat_from_euler
    from ahrs.run import field_at, field_grid
    from runner.pipeline import calibrate_on_swing, sensor_spec
    from sensors.spec import ideal_spec

    sw, f1 = flown("swing"), flown("flight1")
    inst = sensor_spec(f1.scenario, f1.aircraft).installation.model_copy(
        update=dict(imu_misalignment_deg=(0.0, 0.0, 0.0), mag_misalignment_deg=(0.0, 0.0, 0.0)))
    ideal = ideal_spec(installation=inst)
    lat, lon = sw.truth.lat[0], sw.truth.lon[0]
    m_n = field_at(field_grid(lat, lon, 2026.45), lat, lon, sw.truth.alt[0])
    s = EkfSettings()
    floor = ekf.with_swing_card(s, m_n).heading_floor_deg
    card_deg = np.sqrt(floor**2 - s.heading_floor_deg**2)
    psis = np.radians(np.arange(0.0, 360.0, 15.0))
    Cs = [dcm_from_quat(quat_from_euler(Euler(roll=0.0, pitch=0.0, heading=p))) for p in psis]

    def level_heading_error_rms(bias_mg):
        acc = ideal.accel.model_copy(update=dict(bias_room_mg=0.0, bias_repeatability_mg=bias_mg))
        spec = ideal.model_copy(update=dict(accel=acc))
        err = []
        for seed in range(24):
            cal = calibrate_on_swing(sw, spec, seed)[0].cal
            for C in Cs:
                mm = C @ cal.apply(C.T @ m_n)
                d = np.arctan2(mm[1], mm[0]) - np.arctan2(m_n[1], m_n[0])
                err.append(np.degrees(np.arctan2(np.sin(d), np.cos(d))))
        return float(np.sqrt(np.mean(np.square(err))))

    with_bias = level_heading_error_rms(s.swing_level_mg)
    assert 0.6 * card_deg < with_bias < 1.4 * card_deg, f"{with_bias:.4f} deg against {card_deg:.4f}"
    assert level_heading_error_rms(0.0) < 0.1 * card_deg
