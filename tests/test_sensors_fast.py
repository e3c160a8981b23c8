"""The fused / compiled synthesis paths are bit-identical to the numpy formulations they replace (issue 5).

A Monte Carlo seed must give the same log on any engine and after any speed change: these tests compare
the fast paths with the reference expressions on random inputs, and whole syntheses with and without the
truth caches.
"""

from __future__ import annotations

import dataclasses
import datetime as dt

import numpy as np
import pytest
import scipy.fft
import scipy.signal
from test_sensors_truthgen import consistent_truth

from sensors import airdata, imu, noise
from sensors.spec import SensorSpec
from sensors.synthesize import SynthesisError, _bias_and_counts, synthesize

DATE = dt.date(2025, 6, 1)


@pytest.fixture(scope="module")
def truth():
    return consistent_truth(duration_s=20.0)


@pytest.mark.parametrize("raw", [False, True])
@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_fused_sense_increments_equal_two_passes(truth, raw, jitter):
    rng = np.random.default_rng(7)
    n = len(truth)
    dt_t = truth.dt
    T_g = np.eye(3) + 1e-3 * rng.standard_normal((3, 3))
    T_a = np.eye(3) + 1e-3 * rng.standard_normal((3, 3))
    G = 1e-5 * rng.standard_normal((3, 3))
    args = (np.ascontiguousarray(truth.omega_ib_b), np.ascontiguousarray(truth.omega_dot_ib_b),
            np.ascontiguousarray(truth.f_b), dt_t, np.array([1.5, -0.2, 0.4]), T_g, G, 1e-4 * rng.standard_normal(3),
            1.5, T_a, 1e-4 * rng.standard_normal(3), 30.0, 1.0 / (2 * np.pi * 400.0), 1.0 / (2 * np.pi * 300.0))
    # a range low enough that both triads saturate somewhere (overrange flags exercised)
    imu_dt = 4 * dt_t
    jit = rng.uniform(-jitter, jitter, n) * imu_dt
    bounds = imu.sample_bounds(n, dt_t, imu_dt, jit)
    w_s, f_s, sg, sa = imu.sense_substeps(*args)
    assert sg.any() and sa.any()
    ref = imu.integrate_increments(w_s, f_s, sg, sa, bounds, dt_t, raw)
    got = imu.sense_increments(*args, bounds, raw)
    for r, g in zip(ref, got, strict=True):
        assert r.dtype == g.dtype and np.array_equal(r, g)


@pytest.mark.parametrize("quantum", [0.0, 1e-6])
def test_bias_and_counts_equal_numpy_expressions(quantum):
    rng = np.random.default_rng(8)
    k = 5000
    b0, c1, c2 = rng.standard_normal(3) * 1e-5, rng.standard_normal(3) * 1e-7, rng.standard_normal(3) * 1e-9
    d_temp = rng.uniform(-40, 40, k)
    fl, rw, inc, wn = (rng.standard_normal((k, 3)) * s for s in (1e-6, 1e-6, 1e-3, 1e-7))
    dt_k = 0.005 + 1e-5 * rng.standard_normal(k)
    d = d_temp[:, None]
    b_ref = b0 + c1 * d + c2 * d**2 + fl + rw
    x_ref = noise.quantize_carry(inc + b_ref * dt_k[:, None] + wn, quantum)
    b, x = _bias_and_counts(b0, c1, c2, d_temp, fl, rw, inc, dt_k, wn, quantum)
    assert np.array_equal(b, b_ref) and np.array_equal(x, x_ref)


@pytest.mark.parametrize("lag", [0.05, 0.5, 3.0])
def test_first_order_lag_is_lfilter(lag):
    x = 150.0 + np.cumsum(np.random.default_rng(9).standard_normal(20000))
    a = np.exp(-(1 / 800) / lag)
    ref, _ = scipy.signal.lfilter([0.0, 1.0 - a], [1.0, -a], x, zi=[x[0]])
    assert np.array_equal(airdata.first_order_lag(x, 1 / 800, lag), ref)


def test_flicker_rate_is_the_concatenated_draw():
    """Drawing into one buffer and scaling the spectrum in place is the former concatenate-and-multiply."""
    n, dt_s, b = 3001, 0.005, 2e-6
    got = noise.flicker_rate(np.random.default_rng(10), n, dt_s, b)
    rng = np.random.default_rng(10)
    w = rng.standard_normal((n, 3))
    m = scipy.fft.next_fast_len(2 * n, real=True)
    spec = scipy.fft.rfft(np.concatenate([w, rng.standard_normal((m - n, 3))], axis=0), axis=0)
    f = scipy.fft.rfftfreq(m, dt_s)
    gain = np.zeros_like(f)
    gain[1:] = np.sqrt(b**2 / np.pi / (f[1:] * 2.0 * dt_s))
    assert np.array_equal(got, scipy.fft.irfft(spec * gain[:, None], n=m, axis=0)[:n])
    # a zero instability still consumes its draws
    r1, r2 = np.random.default_rng(11), np.random.default_rng(11)
    assert not noise.flicker_rate(r1, n, dt_s, 0.0).any()
    r2.standard_normal((n, 3))
    assert r1.standard_normal() == r2.standard_normal()


def _same(a, b) -> bool:
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_synthesis_identical_with_truth_caches(truth):
    """The truth-only caches (checks, magnetometer field, lagged air data) do not change any output."""
    spec = SensorSpec()
    a = synthesize(truth, spec, DATE, np.random.default_rng(3))
    assert "_sensed" in truth.__dict__
    b = synthesize(truth, spec, DATE, np.random.default_rng(3))
    fresh = type(truth)(**{f.name: getattr(truth, f.name) for f in dataclasses.fields(truth)})
    c = synthesize(fresh, spec, DATE, np.random.default_rng(3))
    assert _same(a, b) and _same(a, c)
    other = synthesize(truth, spec, DATE, np.random.default_rng(4))
    assert not np.array_equal(a[0].dtheta_b, other[0].dtheta_b)
    # a changed magnetometer lever arm is a different cache entry, not a stale one
    inst = spec.installation.model_copy(update={"mag_lever_arm_m": (3.0, 0.0, -1.5)})
    moved = synthesize(truth, spec.model_copy(update={"installation": inst}), DATE, np.random.default_rng(3))
    assert not np.array_equal(np.nan_to_num(moved[0].mag_b), np.nan_to_num(a[0].mag_b))


def test_another_turn_on_redraws_only_the_run_to_run_errors(truth):
    """``turn_on`` 1 is the same unit on another day (a swing against its sortie): the mounting, room biases,
    temperature coefficients, misalignment, nonlinearity and iron are turn-on 0's; the turn-on bias and the
    scale factor of both triads are new draws; turn-on 0 is the default call."""
    spec = SensorSpec()
    first = synthesize(truth, spec, DATE, np.random.default_rng(3))
    assert _same(first, synthesize(truth, spec, DATE, np.random.default_rng(3), turn_on=0))
    _, r0 = first
    _, r1 = synthesize(truth, spec, DATE, np.random.default_rng(3), turn_on=1)
    _, r2 = synthesize(truth, spec, DATE, np.random.default_rng(3), turn_on=2)
    for t0, t1, t2 in ((r0.gyro, r1.gyro, r2.gyro), (r0.accel, r1.accel, r2.accel)):
        for name in ("C_sb", "nonorthogonality", "nonlinearity", "bias_room", "temp_c1", "temp_c2"):
            np.testing.assert_array_equal(getattr(t1, name), getattr(t0, name), err_msg=name)
        for name in ("bias_turn_on", "scale_factor"):
            a, b, c = getattr(t0, name), getattr(t1, name), getattr(t2, name)
            assert not np.allclose(a, b) and not np.allclose(b, c), name
    np.testing.assert_array_equal(r1.mag.hard_iron_b, r0.mag.hard_iron_b)
    np.testing.assert_array_equal(r1.mag.soft_iron, r0.mag.soft_iron)
    with pytest.raises(SynthesisError, match="turn_on: -1"):
        synthesize(truth, spec, DATE, np.random.default_rng(3), turn_on=-1)
