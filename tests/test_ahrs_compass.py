"""Compass swing (paper section 3): the 6-state KF recovers injected coefficients; vertical terms in flight."""

import numpy as np
from ahrs_synth import SensorErrors, synth

from ahrs.compass_cal import MagCal, calibrate_swing, card_from_s, estimate_vertical_terms, run_swing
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


def test_run_swing_on_synthetic_ground_swing():
    from ahrs import geomag

    class _M:  # the swing site
        lat_deg, lon_deg, alt_m = 47.0, 8.0, 0.0
        import datetime as _d
        date = _d.date(2025, 6, 1)
    lat = np.radians(_M.lat_deg)
    rate = np.radians(3.0)
    m_n = geomag.field_n(lat, np.radians(_M.lon_deg), 0.0, geomag.decimal_year(_M.date))
    T = 2 * np.pi / rate
    t = np.arange(0, T, 1 / 50.0)
    psi = rate * t
    C = np.zeros((t.size, 3, 3))
    C[:, 0, 0], C[:, 0, 1], C[:, 1, 0], C[:, 1, 1], C[:, 2, 2] = np.cos(psi), -np.sin(psi), np.sin(psi), \
        np.cos(psi), 1.0
    m_b = np.einsum("nji,j->ni", C, m_n)
    m_raw = m_b @ np.array(K_TRUE).T + np.array(H_TRUE) * 1e-9
    w_ie = 7.292115e-5 * np.array([np.cos(lat), 0, -np.sin(lat)])
    dth = np.zeros((t.size, 3))
    dth[:, 2] = rate / 50.0
    dth += np.einsum("nji,j->ni", C, w_ie) / 50.0
    dv = np.tile([0.0, 0.0, -9.80665 / 50.0], (t.size, 1))
    from ahrs.sensor_log import SensorLog, SensorMeta

    log = SensorLog(t, dth, dv, m_raw, np.full(t.size, np.nan), np.full(t.size, np.nan), np.full(t.size, np.nan))
    meta = SensorMeta(_M.lat_deg, _M.lon_deg, _M.date, 50.0, start_heading_deg=0.0)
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
