"""The IMU's first-order bandwidth lags each channel by tau = 1 / (2 pi B); the AHRS takes the lag out of the
increments before anything else (ahrs.strapdown.undo_first_order_lag, ahrs.run.without_sensor_lag in
ahrs.run.prepare_inputs)."""

from __future__ import annotations

import dataclasses
import datetime as dt

import numpy as np
from synth_truth import make_truth

from ahrs.ekf import EkfSettings
from ahrs.rotations import quat_conj, quat_mul, rotvec_from_quat
from ahrs.run import run_ahrs
from ahrs.strapdown import undo_first_order_lag
from sensors.spec import ideal_spec
from sensors.synthesize import sensor_meta, synthesize

DATE = dt.date(2025, 6, 1)


def test_undo_first_order_lag_recovers_the_input_of_the_filter():
    """A ramp-and-sine rate through the exact first-order response (time constant tau), sampled as interval
    increments: the corrected increments are the true ones to second order; a clipped or NaN neighbour is
    left alone."""
    tau, h, n = 1.06e-3, 1.0 / 400.0, 4000
    t = np.arange(n + 1) * h
    sub = 50  # integrate the filter exactly on a fine grid
    tf = np.linspace(0.0, t[-1], n * sub + 1)
    w_true = 2.0 * np.sin(3.0 * tf) + 0.5 * tf  # rad/s
    y = np.zeros_like(tf)
    a = np.exp(-(tf[1] - tf[0]) / tau)
    for k in range(1, tf.size):  # first-order hold of the input over each fine step
        dt_f = tf[k] - tf[k - 1]
        slope = (w_true[k] - w_true[k - 1]) / dt_f
        y[k] = w_true[k] - tau * slope + (y[k - 1] - w_true[k - 1] + tau * slope) * a
    y[0] = w_true[0] - 0.5 * tau  # start on the filter's steady response to the ramp
    cum_m = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(tf))])[::sub]
    cum_t = np.concatenate([[0.0], np.cumsum(0.5 * (w_true[1:] + w_true[:-1]) * np.diff(tf))])[::sub]
    inc_m = np.diff(cum_m)[:, None] * np.ones(3)
    inc_t = np.diff(cum_t)[:, None] * np.ones(3)
    dt_ = np.full(n, h)
    fixed = undo_first_order_lag(inc_m, dt_, tau)
    lag_err = np.abs(inc_m - inc_t)[200:].max()
    fix_err = np.abs(fixed - inc_t)[200:].max()
    assert lag_err > 4e-6  # tau * d(omega)/dt * h: the lag is there ...
    assert fix_err < lag_err / 50.0  # ... and gone
    # the correction telescopes: the summed angle differs from the lagged sum by tau (w_end - w_start) only
    assert abs(fixed[:, 0].sum() - inc_m[:, 0].sum() - tau * (inc_m[-1, 0] - inc_m[0, 0]) / h) < 1e-12
    bad = inc_m.copy()
    bad[10, 1] = np.nan
    bad[20, 2] = 10.0 * h  # 10 rad/s: clipped for a limit of 5 rad/s
    out = undo_first_order_lag(bad, dt_, tau, limit_rate=5.0)
    assert out[11, 1] == bad[11, 1] and np.isnan(out[10, 1])
    assert out[20, 2] == bad[20, 2] and out[21, 2] == bad[21, 2]
    assert out[11, 0] != bad[11, 0]  # the other axes are corrected
    np.testing.assert_array_equal(undo_first_order_lag(inc_m, dt_, 0.0), inc_m)


def _estimate(bw_hz: float | None, compensate: bool) -> np.ndarray:
    tr = make_truth(25.0)
    base = ideal_spec()
    spec = base.model_copy(update={"gyro": base.gyro.model_copy(update={"bandwidth_hz": bw_hz}),
                                   "accel": base.accel.model_copy(update={"bandwidth_hz": bw_hz})})
    log, _ = synthesize(tr, spec, DATE, np.random.default_rng(0))
    meta = sensor_meta(tr, spec, DATE)
    assert meta.gyro_bandwidth_hz == meta.accel_bandwidth_hz == (bw_hz or 0.0)  # the datasheet travels in the meta
    bw = meta.gyro_bandwidth_hz if compensate else 0.0
    est = run_ahrs(log, meta, dataclasses.replace(EkfSettings(), gyro_bandwidth_hz=bw, accel_bandwidth_hz=bw))
    return est.q_nb[est.t_s > 3.0]


def _diff_deg(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs(rotvec_from_quat(quat_mul(qa, quat_conj(qb)))))


def test_sensor_bandwidth_is_undone_in_a_roll_and_a_turn():
    """Ideal sensors with a 150 Hz bandwidth through the synthetic flight's 72 deg/s roll and its turn against
    the same sensors without dynamics: uncompensated the attitude lags by 72 deg/s x 1.06 ms = 0.076 deg and
    the low-passed rates of the roll in the turn leave a heading drift; compensated it is the same attitude to
    a few thousandths of a degree on every axis (but for the one sample where the profile steps its roll rate, an
    infinite angular acceleration no bandwidth passes)."""
    none = _estimate(None, False)
    lagged = _diff_deg(_estimate(150.0, False), none)
    compensated = _diff_deg(_estimate(150.0, True), none)
    assert lagged.max() > 0.06 and lagged[:, 2].max() > 0.01
    assert np.all(np.percentile(compensated, 99.9, axis=0) < 3e-3)
    assert compensated.max() < 0.02


def test_fluxgate_latency_is_held_beyond_a_few_samples_and_refused_beyond_the_buffer():
    """The attitude history covers the spec's whole latency range (1 s at its fastest 4 kHz IMU): 0.5 s at
    200 Hz is 100 samples, which the buffer used to clamp to 63 without a word; beyond the buffer the
    settings are refused, naming the field."""
    import pytest

    from ahrs.run import HIST, P_MAGLAG, loop_params
    from ahrs.variants import model_for

    s = dataclasses.replace(EkfSettings(), mag_latency_s=0.5)
    assert loop_params(s, model_for("paper9_sf", s), 200.0)[P_MAGLAG] == 100.0
    assert 1.0 * 4000.0 + 0.5 <= HIST - 1
    with pytest.raises(ValueError, match="mag_latency_s: 1.1 s is 4400 IMU samples"):
        loop_params(dataclasses.replace(s, mag_latency_s=1.1), model_for("paper9_sf", s), 4000.0)
    # a filter rate above the IMU's runs one update per IMU sample
    assert loop_params(dataclasses.replace(s, filter_rate_hz=400.0), model_for("paper9_sf", s), 200.0)[0] == 1.0
