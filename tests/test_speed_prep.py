"""The fast pre-processing paths (issue 5 speed) equal the readable forms they replace.

- ``prepare_inputs`` compiled pass (:mod:`ahrs.prep_kernel`) against its numpy backend, on a synthetic log
  with table 1/2 errors, a lever arm, temperature compensation and bad rows;
- the alignment window sums (numba) against :func:`ahrs.alignment.window_sums_reference`;
- the whole estimate (q_nb, P) of ``run_ahrs`` with both fast paths against the old pipeline, to 1e-12;
- the swing calibration (products instead of rotation matrices, matrices at the magnetometer rows only)
  against a copy of the previous implementation, to 1e-12 relative;
- the campaign's calibration summary comes from a module without matplotlib.
"""

import dataclasses
import datetime as dt
import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ahrs_synth import TABLE12, synth

import ahrs.alignment as A
import ahrs.run as R
from ahrs.compass_cal import (
    MagCal,
    calibrate_swing,
    card_from_s,
    dcm_from_euler_arrays,
    estimate_vertical_terms,
    run_swing,
    swing_angles,
    swing_angles_reference,
    swing_attitude,
    swing_segments,
    tilt_compensated_heading_deg,
)
from ahrs.ekf import EkfSettings
from ahrs.rotations import Euler, dcm_from_euler, quat_from_euler
from ahrs.sensor_log import SensorLog, SensorMeta
from ahrs.variants import model_for

PROFILE = [(0, 6.0), (1, 2.3, 180.0), (2, 8.0, 6.0), (3, 4.0, 4.0), (0, 2.0)]
CAL = MagCal(np.array([[1.03, 0.02, -0.01], [-0.015, 0.98, 0.02], [0.01, -0.02, 1.01]]),
             np.array([1.2e-6, -0.7e-6, 0.4e-6]))


def _log(seed: int, temperature: bool, bad_rows: bool):
    r = synth(profile=PROFILE, errors=TABLE12, seed=seed)
    log = r.log
    n = len(log.t_s)
    if temperature:
        temp = 20.0 + 10.0 * np.sin(np.arange(n) / 3000.0)
        temp[np.arange(n) % 10 != 3] = np.nan  # a 20 Hz sensor, none before row 3
        temp[5000:5400] = np.nan
        log.temp_c[:] = temp
    if bad_rows:
        log.dtheta_b[700, 1] = np.nan  # a lost gyro row
        log.dtheta_b[701] = log.dtheta_b[702]
        log.dv_b[900, 2] = np.inf
        log.dv_b[1300] *= 1e4  # a spike beyond the accelerometer range
        log.dtheta_b[-2, 0] = np.nan  # next to the last row
        log.mag_b[2000:2600] = np.nan  # a magnetometer outage
    return r


def _settings(lever: bool, tc: bool) -> EkfSettings:
    s = EkfSettings()
    if lever:
        s = dataclasses.replace(s, lever_arm_m=(5.85, 0.02, 0.14))
    if tc:
        s = dataclasses.replace(s, gyro_bias_tc_deg_hr_per_c=(0.02, -0.01, 0.03),
                                accel_bias_tc_mg_per_c=(0.01, 0.02, -0.015), temp_ref_c=22.0)
    return s


@pytest.mark.parametrize("lever,tc,bad,cal", [(True, True, True, True), (True, False, False, False),
                                              (False, True, True, False), (False, False, False, True)])
def test_prepare_inputs_numba_equals_numpy(lever, tc, bad, cal):
    r = _log(2, temperature=tc, bad_rows=bad)
    settings = _settings(lever, tc)
    model = model_for("paper9_sf", settings)
    mag_cal = CAL if cal else None
    a = R.prepare_inputs(r.log, r.meta, settings, model, mag_cal, backend="numpy")
    b = R.prepare_inputs(r.log, r.meta, settings, model, mag_cal, backend="numba")
    for name in a._fields:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        if name == "mag":  # the card's matrix product: BLAS sums in its own order
            np.testing.assert_allclose(y, x, rtol=1e-14, atol=1e-22, err_msg=name)
            np.testing.assert_array_equal(np.isnan(x), np.isnan(y))
        else:
            np.testing.assert_array_equal(y, x, err_msg=name)
    if bad:
        assert a.bad_gyro[700] and a.bad_gyro[-2] and a.bad_accel[900] and a.bad_accel[1300]
    if lever:  # the lever arm did something (the test would not see a skipped correction otherwise)
        assert np.max(np.abs(a.dv - np.where(a.bad_accel[:, None], 0.0, r.log.dv_b))) > 1e-6


def test_prepare_inputs_rejects_unknown_backend():
    r = synth(profile=[(0, 1.0)])
    with pytest.raises(ValueError, match="backend"):
        R.prepare_inputs(r.log, r.meta, EkfSettings(), model_for("paper9_sf", EkfSettings()), None, backend="x")


def test_alignment_window_sums_numba_equals_reference():
    r = _log(5, temperature=False, bad_rows=False)
    rng = np.random.default_rng(0)
    n = 1200
    dth, dv, dt_s = r.log.dtheta_b[:n], r.log.dv_b[:n], np.full(n, 1.0 / r.meta.imu_rate_hz)
    mag = r.log.mag_b[:n].copy()
    mag[100:300] = np.nan
    a_bar = rng.normal(0.0, 2.0, (n, 3))
    for n_blocks in (1, A.ALIGN_BLOCKS):
        ref = A.window_sums_reference(dth, dv, dt_s, mag, a_bar, n_blocks)
        got = A._window_sums(dth, dv, dt_s, mag, a_bar, n_blocks)
        np.testing.assert_allclose(got[0], ref[0], rtol=1e-12)
        np.testing.assert_allclose(got[1], ref[1], rtol=1e-13)
        assert got[2] == ref[2] > 0
        np.testing.assert_allclose(got[3], ref[3], rtol=1e-15)
        # rows 1..n-1 in consecutive blocks of (nearly) equal length
        np.testing.assert_allclose(got[3], (n - 1) / n_blocks * dt_s[0], rtol=2 * n_blocks / n)
    for m in (2, 3, 7):  # windows shorter than the block count: some blocks stay empty
        ref_m = A.window_sums_reference(dth[:m], dv[:m], dt_s[:m], mag[:m], a_bar[:m], A.ALIGN_BLOCKS)
        got_m = A._window_sums(dth[:m], dv[:m], dt_s[:m], mag[:m], a_bar[:m], A.ALIGN_BLOCKS)
        np.testing.assert_allclose(got_m[0], ref_m[0], rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(got_m[3], ref_m[3], rtol=1e-15)
        assert np.count_nonzero(got_m[3]) == m - 1
    one = A._window_sums(dth, dv, dt_s, mag, a_bar, 1)
    np.testing.assert_allclose(got[0].sum(axis=0), one[0][0], rtol=1e-12)
    # no magnetometer sample in the window
    got = A._window_sums(dth[:50], dv[:50], dt_s[:50], np.full((50, 3), np.nan), a_bar[:50], A.ALIGN_BLOCKS)
    assert got[2] == 0 and np.all(got[1] == 0.0)


@pytest.mark.parametrize("variant", ["paper9_sf", "no_airdata_mean"])
def test_run_ahrs_estimate_unchanged(monkeypatch, variant):
    """The estimate with both fast paths equals the old pipeline's (numpy pre-processing, Python alignment
    loop) to 1e-12 rad (q_nb) and 1e-12 relative (P)."""
    r = _log(7, temperature=True, bad_rows=True)
    settings = _settings(True, True)
    new = R.run_ahrs(r.log, r.meta, settings, variant=variant, mag_cal=CAL, grid=r.grid)
    monkeypatch.setattr(R, "prepare_inputs", functools.partial(R.prepare_inputs, backend="numpy"))
    monkeypatch.setattr(A, "_window_sums", A.window_sums_reference)
    old = R.run_ahrs(r.log, r.meta, settings, variant=variant, mag_cal=CAL, grid=r.grid)
    np.testing.assert_allclose(new.q_nb, old.q_nb, rtol=0, atol=1e-12)
    scale = np.max(np.abs(old.P_att_n), axis=(1, 2))[:, None, None]
    np.testing.assert_allclose(new.P_att_n / scale, old.P_att_n / scale, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(new.rejected_accel, old.rejected_accel)
    np.testing.assert_array_equal(new.rejected_mag, old.rejected_mag)


# --- the swing: a copy of the previous implementation ------------------------------------------------------

def _old_swing_attitude(log, meta, m_window_s=1.0, zero_rate_deg_s=0.2):
    from ahrs.earth import earth_rate_n

    t = np.asarray(log.t_s, float)
    n = t.size
    dt_ = np.empty(n)
    dt_[1:] = np.diff(t)
    dt_[0] = 1.0 / meta.imu_rate_hz
    dv = np.nan_to_num(np.asarray(log.dv_b, float))
    dth = np.nan_to_num(np.asarray(log.dtheta_b, float))
    half = max(int(round(0.5 * m_window_s * meta.imu_rate_hz)), 1)
    cs = np.vstack([np.zeros((1, 3)), np.cumsum(dv, axis=0)])
    ct = np.concatenate([[0.0], np.cumsum(dt_)])
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    f = (cs[hi] - cs[lo]) / (ct[hi] - ct[lo])[:, None]
    roll = np.arctan2(-f[:, 1], -f[:, 2])
    pitch = np.arctan2(f[:, 0], np.hypot(f[:, 1], f[:, 2]))
    w = dth / dt_[:, None]
    w_ie_n = earth_rate_n(np.float64(np.radians(meta.lat_deg)))
    psi0 = np.radians(meta.start_heading_deg or 0.0)
    heading = np.full(n, psi0)
    k = max(int(meta.imu_rate_hz), 1)
    wn = np.sqrt(np.convolve(np.sum(w * w, axis=1), np.ones(k) / k, mode="same"))
    still = wn < np.radians(zero_rate_deg_s)
    still[:k] = still[-k:] = False
    bias = np.zeros(3)
    for it in range(3):
        C = dcm_from_euler_arrays(roll, pitch, heading)
        w_nb = w - bias - np.einsum("nji,j->ni", C, w_ie_n)
        if it > 0 and still.sum() > 10 * k:
            bias = bias + np.mean(w_nb[still], axis=0)
            w_nb = w - bias - np.einsum("nji,j->ni", C, w_ie_n)
        rate = (np.sin(roll) * w_nb[:, 1] + np.cos(roll) * w_nb[:, 2]) / np.cos(pitch)
        inc = rate * dt_
        inc[0] = 0.0
        heading = psi0 + np.cumsum(inc)
    q = quat_from_euler(Euler(roll=roll, pitch=pitch, heading=np.mod(heading, 2 * np.pi)))
    return roll, pitch, heading, q


def _old_run_swing(log, meta, n_table=8, sigma_nT=100.0):
    from ahrs import geomag

    m_n = geomag.field_n(np.radians(meta.lat_deg), np.radians(meta.lon_deg), meta.alt_m,
                         geomag.decimal_year(meta.date))
    mag = np.asarray(log.mag_b, float)
    rows = np.flatnonzero(np.all(np.isfinite(mag), axis=1))
    roll, pitch, heading, q = _old_swing_attitude(log, meta)
    segs = swing_segments(log, meta)
    C = dcm_from_euler_arrays(roll, pitch, heading)
    m1 = np.full_like(mag, np.nan)
    m1[segs[0]] = mag[segs[0]]
    s, P = calibrate_swing(m1, C, m_n, sigma_nT)
    cal = card_from_s(s)
    if len(segs) > 1:
        cal = estimate_vertical_terms(mag, C, m_n, cal, ridge=1e-6)
    pick = rows[np.linspace(0, rows.size - 1, n_table).astype(int)]
    return (s, P, cal, np.mod(np.degrees(heading[pick]), 360.0),
            tilt_compensated_heading_deg(mag[pick], roll[pick], pitch[pick], m_n),
            tilt_compensated_heading_deg(cal.apply(mag[pick]), roll[pick], pitch[pick], m_n))


def _swing_log(seed: int, rate_hz: float = 100.0):
    """Two ground swings (level, then nose-up 4 deg) with standstills, table 1/2-class noise, a gyro bias
    and hard/soft iron; magnetometer at a quarter of the IMU rate."""
    from ahrs import geomag

    rng = np.random.default_rng(seed)
    lat_deg, lon_deg, date = 47.0, 8.0, dt.date(2025, 6, 1)
    lat = np.radians(lat_deg)
    m_n = geomag.field_n(lat, np.radians(lon_deg), 0.0, geomag.decimal_year(date))
    turn = 2 * np.pi / np.radians(3.0)
    spans = [(30.0, 0.0, 0.0), (turn, 3.0, 0.0), (30.0, 0.0, 0.0), (20.0, 0.0, 4.0 / 20.0), (30.0, 0.0, 0.0),
             (turn, -3.0, 0.0), (30.0, 0.0, 0.0)]
    yaw_rate, pitch_rate = [], []
    for dur, yr, pr in spans:
        m = int(dur * rate_hz)
        yaw_rate.append(np.full(m, np.radians(yr)))
        pitch_rate.append(np.full(m, np.radians(pr)))
    yaw_rate, pitch_rate = np.concatenate(yaw_rate), np.concatenate(pitch_rate)
    n = yaw_rate.size
    t = np.arange(n) / rate_hz
    heading = np.radians(40.0) + np.cumsum(yaw_rate) / rate_hz
    pitch = np.cumsum(pitch_rate) / rate_hz
    roll = np.radians(0.5) + np.zeros(n)
    C = dcm_from_euler(Euler(roll=roll, pitch=pitch, heading=heading))
    w_ie = 7.292115e-5 * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    w_n = np.stack([np.zeros(n), pitch_rate * 0, yaw_rate], axis=-1)  # the pitch ramp is slow; rates in n
    w_b = np.einsum("nji,nj->ni", C, w_n + w_ie) + np.radians(1.0 / 3600) * np.array([0.4, -0.3, 0.8])
    dth = w_b / rate_hz + rng.normal(0.0, np.radians(0.01 / 60) / np.sqrt(rate_hz), (n, 3))
    f_b = np.einsum("nji,j->ni", C, np.array([0.0, 0.0, -9.80665]))
    dv = f_b / rate_hz + rng.normal(0.0, 0.03 / 60 / np.sqrt(rate_hz), (n, 3))
    K = np.array([[1.04, 0.03, 0.01], [-0.02, 0.97, 0.02], [0.01, 0.0, 1.02]])
    mag = np.einsum("nji,j->ni", C, m_n) @ K.T + np.array([1500.0, -800.0, 600.0]) * 1e-9 \
        + rng.normal(0.0, 30e-9, (n, 3))
    mag[np.arange(n) % 4 != 0] = np.nan
    log = SensorLog(t, dth, dv, mag, np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan))
    meta = SensorMeta(lat_deg, lon_deg, date, rate_hz, start_heading_deg=40.0)
    return log, meta


@pytest.mark.parametrize("seed", [1, 2])
def test_swing_calibration_unchanged(seed):
    log, meta = _swing_log(seed)
    if seed == 2:  # lost samples: NaN increments count as zero in the swing attitude
        log.dtheta_b[5000, 2] = np.nan
        log.dv_b[7000:7003] = np.nan
    assert len(swing_segments(log, meta)) == 2
    res = run_swing(log, meta, kinematic=False)
    s, P, cal, ahrs_h, raw_h, cal_h = _old_run_swing(log, meta)
    np.testing.assert_allclose(res.s, s, rtol=1e-12, atol=0)
    np.testing.assert_allclose(res.P, P, rtol=1e-12, atol=1e-12 * np.max(np.abs(P)))
    np.testing.assert_allclose(res.cal.A, cal.A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.cal.c, cal.c, rtol=1e-12, atol=1e-21)
    for got, ref in ((res.heading_ahrs_deg, ahrs_h), (res.heading_compass_raw_deg, raw_h),
                     (res.heading_compass_cal_deg, cal_h)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
    assert not np.allclose(cal.A, np.eye(3), atol=1e-3)  # the card is a real one
    ro, po, ho, qo = _old_swing_attitude(log, meta)
    r1, p1, h1, q1 = swing_attitude(log, meta)
    np.testing.assert_allclose(r1, ro, rtol=0, atol=1e-15)  # compiled atan2: last-bit differences
    np.testing.assert_allclose(p1, po, rtol=0, atol=1e-15)
    np.testing.assert_allclose(h1, ho, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q1, qo, rtol=0, atol=1e-12)


def test_swing_angles_compiled_equals_reference():
    log, meta = _swing_log(3, rate_hz=200.0)
    log.dtheta_b[9000] = np.nan
    got = swing_angles(log, meta)
    ref = swing_angles_reference(log, meta)
    np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[2], ref[2], rtol=0, atol=1e-12)
    assert np.ptp(ref[2]) > 1.9 * np.pi  # a full swing (there and back) integrated
    short = SensorLog(log.t_s[:300], log.dtheta_b[:300], log.dv_b[:300], log.mag_b[:300], log.tas[:300],
                      log.alt[:300], log.temp_c[:300])  # shorter than the smoothing windows: the reference
    np.testing.assert_array_equal(swing_angles(short, meta)[2], swing_angles_reference(short, meta)[2])


def test_campaign_summary_does_not_import_matplotlib():
    code = ("import sys; from runner.calibration_table import calibration_rows; import runner.campaign; "
            "import ahrs.compass_cal, ahrs.run; print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == "False"
    from runner import calibration_table, report

    assert report.calibration_rows is calibration_table.calibration_rows
    rows, summ = calibration_table.calibration_rows([(179.9, -179.9), (10.0, 10.2)])
    assert len(rows) == 2 and summ
