"""Magnetometer (field model, iron, swing ellipse, rate/latency), air data and faults."""

from __future__ import annotations

import dataclasses
import datetime as dt

import numpy as np
import pytest
from test_sensors_truthgen import static_truth

from ahrs import geomag
from ahrs.rotations import Euler, dcm_from_quat, quat_from_euler
from sensors.spec import FaultSpec, MagnetometerSpec, SensorSpec, ideal_spec
from sensors.synthesize import synthesize

DATE = dt.date(2025, 6, 1)
DEG = np.pi / 180.0
NT = geomag.NT


def run(truth, spec, seed=0):
    return synthesize(truth, spec, DATE, np.random.default_rng(seed))


def level_flight(seconds=20.0, heading_deg=70.0, lat_deg=47.0):
    """Straight and level at constant heading (the position is held; field changes along a track are tiny).

    The airspeed is a flying one (200 m/s): the air-data computer flags TAS below ``tas_valid_min_mps``."""
    tr = static_truth(seconds, 800.0, lat_deg=lat_deg, heading_deg=heading_deg, alt_m=6000.0)
    return dataclasses.replace(tr, tas=np.full(len(tr), 200.0))


def swing(seconds=120.0, heading0_deg=10.0, lat_deg=47.0):
    """Ground compass swing: level, heading turning 360 deg at a constant rate."""
    tr = static_truth(seconds, 800.0, lat_deg=lat_deg)
    rate = 2 * np.pi / seconds
    psi = heading0_deg * DEG + rate * tr.t_s
    q = quat_from_euler(Euler(roll=np.zeros_like(psi), pitch=np.zeros_like(psi), heading=np.mod(psi, 2 * np.pi)))
    w = np.zeros((len(tr), 3))
    w[:, 2] = rate
    return dataclasses.replace(tr, q_nb=q, omega_ib_b=w)


def test_level_flight_magnetometer_matches_the_field_model():
    tr = level_flight()
    log, rz = run(tr, ideal_spec())
    rows = ~np.isnan(log.mag_b[:, 0])
    m_n = geomag.field_n(tr.lat[0], tr.lon[0], tr.alt[0], geomag.decimal_year(DATE))
    expect = dcm_from_quat(tr.q_nb[0]).T @ m_n
    assert np.abs(log.mag_b[rows] - expect).max() < 1.0 * NT  # the tail lever arm moves it by far less
    assert np.linalg.norm(expect) > 40000 * NT


def test_magnetometer_rate_and_latency():
    tr = level_flight(10.0)
    spec = SensorSpec(mag=MagnetometerSpec(rate_hz=25.0, latency_s=0.02))
    log, rz = run(tr, spec)
    rows = np.flatnonzero(~np.isnan(log.mag_b[:, 0]))
    assert len(rows) == pytest.approx(250, abs=2)
    assert np.allclose(np.diff(log.t_s[rows]), 0.04, atol=0.0051)
    ok = rz.series.mag_row >= 0
    delay = log.t_s[rz.series.mag_row[ok]] - rz.series.mag_sample_time_s[ok]
    assert delay.min() >= 0.02 - 1e-9 and delay.max() < 0.02 + 0.005 + 1e-9


def test_swing_traces_the_ellipse_of_the_injected_iron():
    tr = swing()
    spec = SensorSpec(mag=MagnetometerSpec(rate_hz=25.0, hard_iron_horizontal_nT=800.0, soft_iron_diag=0.05,
                                           soft_iron_offdiag=0.03, noise_nT=3.0))
    spec = spec.model_copy(update={"installation": spec.installation.model_copy(
        update={"mag_misalignment_deg": (0.0, 0.0, 0.0)})})
    log, rz = run(tr, spec, seed=3)
    m = log.mag_b[~np.isnan(log.mag_b[:, 0])] / NT
    # independent conic fit of the horizontal components: x^T A x + b^T x = 1
    x, y = m[:, 0], m[:, 1]
    D = np.stack([x * x, x * y, y * y, x, y], axis=1)
    c, *_ = np.linalg.lstsq(D, np.ones_like(x), rcond=None)
    A = np.array([[c[0], c[1] / 2], [c[1] / 2, c[2]]])
    center = -0.5 * np.linalg.solve(A, c[3:])
    # expected: m_xy = K_xy m_b,xy + K_xz m_z + h_xy (level swing: m_b,z is constant)
    K = (np.eye(3) + rz.mag.nonorthogonality) @ (np.eye(3) + rz.mag.soft_iron)
    m_n = geomag.field_n(tr.lat[0], tr.lon[0], tr.alt[0], geomag.decimal_year(DATE)) / NT
    h = ((np.eye(3) + rz.mag.nonorthogonality) @ rz.mag.hard_iron_b) / NT
    c_expect = K[:2, 2] * m_n[2] + h[:2]
    assert np.linalg.norm(center - c_expect) < 10.0
    assert np.linalg.norm(c_expect) > 300.0  # the iron really moved it
    # points lie on K_2x2 * circle of radius H about that centre
    u = np.linalg.solve(K[:2, :2], (m[:, :2] - c_expect).T).T
    assert np.abs(np.linalg.norm(u, axis=1) - np.hypot(m_n[0], m_n[1])).max() < 6 * 3.0 + 4


def test_load_step_disturbance_appears_in_body_axes():
    tr = level_flight(4.0)
    spec = ideal_spec()
    spec = spec.model_copy(update={"mag": spec.mag.model_copy(update={"load_steps": ((2.0, 0.0, 150.0, 0.0),)})})
    log, _ = run(tr, spec)
    rows = ~np.isnan(log.mag_b[:, 0])
    before = log.mag_b[rows & (log.t_s < 1.9)]
    after = log.mag_b[rows & (log.t_s > 2.1)]
    assert np.allclose(after.mean(0) - before.mean(0), [0.0, 150 * NT, 0.0], atol=0.5 * NT)


def test_air_data_rate_lag_and_noise():
    tr = static_truth(20.0, 800.0)
    tas = np.where(tr.t_s >= 10.0, 200.0, 150.0)
    tr = dataclasses.replace(tr, tas=tas)
    spec = SensorSpec().model_copy(update={"airdata": SensorSpec().airdata.model_copy(
        update={"tas_noise_mps": 0.0, "tas_lag_s": 0.5})})
    log, _ = run(tr, spec)
    rows = ~np.isnan(log.tas)
    assert rows.sum() == pytest.approx(20 * 16, abs=2)
    t, v = log.t_s[rows], log.tas[rows]
    frac = (np.interp(10.5, t, v) - 150.0) / 50.0
    assert frac == pytest.approx(1 - np.exp(-1.0), abs=0.05)
    noisy, _ = run(static_truth(60.0, 800.0), SensorSpec())
    alt = noisy.alt[~np.isnan(noisy.alt)]
    assert np.std(alt) == pytest.approx(2.0, rel=0.15)


def test_faults_do_what_they_say():
    tr = level_flight(6.0)
    faults = (
        FaultSpec(kind="dropout", sensor="imu", start_s=1.0, duration_s=0.1),
        FaultSpec(kind="nan", sensor="mag", start_s=2.0, duration_s=0.5),
        FaultSpec(kind="spike", sensor="gyro", start_s=3.0, magnitude=1.0, axis=0),
        FaultSpec(kind="stuck", sensor="tas", start_s=3.5, duration_s=1.0),
        FaultSpec(kind="mag_interference", sensor="mag", start_s=4.5, duration_s=0.5, magnitude=500.0, axis=2),
        FaultSpec(kind="time_jump", start_s=5.5, magnitude=0.25),
    )
    clean, _ = run(tr, ideal_spec())
    spec = ideal_spec().model_copy(update={"faults": faults})
    log, rz = run(tr, spec)
    assert len(clean) - len(log) == 20 or len(clean) - len(log) == 21
    gap = np.diff(log.t_s)
    assert gap.max() == pytest.approx(0.105, abs=0.006) or gap.max() > 0.25
    assert np.isnan(log.mag_b[(log.t_s >= 2.0) & (log.t_s <= 2.5)]).all()
    k = np.flatnonzero(log.t_s >= 3.0)[0]
    assert log.dtheta_b[k, 0] - log.dtheta_b[k - 1, 0] == pytest.approx(0.005, abs=1e-9)
    tas = log.tas[(log.t_s >= 3.5) & (log.t_s <= 4.5)]
    assert np.ptp(tas[~np.isnan(tas)]) == 0.0
    m = log.mag_b[(log.t_s > 4.5) & (log.t_s < 5.0) & ~np.isnan(log.mag_b[:, 0])]
    m0 = clean.mag_b[~np.isnan(clean.mag_b[:, 0])][0]
    assert np.allclose(m[:, 2] - m0[2], 500 * NT, atol=1 * NT)
    assert np.diff(log.t_s).max() > 0.25
    assert [r["kind"] for r in rz.faults] == [f.kind for f in faults] and all(r["rows"] > 0 for r in rz.faults)


def test_gyro_saturation_fault_clips_and_flags():
    tr = static_truth(2.0, 800.0)
    w = np.zeros((len(tr), 3))
    w[:, 0] = 200 * DEG
    tr = dataclasses.replace(tr, omega_ib_b=w)
    spec = ideal_spec().model_copy(update={"faults": (FaultSpec(kind="saturation", sensor="gyro", start_s=0.5,
                                                                 duration_s=0.5, magnitude=150.0),)})
    log, rz = run(tr, spec)
    win = (log.t_s >= 0.5) & (log.t_s <= 1.0)
    assert np.allclose(log.dtheta_b[win, 0], 150 * DEG * 0.005)
    assert np.all(rz.overrange[win] & 1) and not np.any(rz.overrange[~win] & 1)
