"""Allan deviation (allantools) of long static runs recovers the configured ARW, bias instability and RRW.

Each noise term is isolated in its own static run (the other stochastic terms off, every constant error
of tables 1/2 on, constant temperature), three seeds x three axes are averaged, and the coefficient is
read in its own regime of the Allan curve: ``N = sigma sqrt(tau)``, ``B = sigma_floor / 0.664``,
``K = sigma / sqrt(tau / 3)``.  The ARW run keeps the pulse quantization and fits ``3 Q^2 / tau^2 + N^2 / tau``.
"""

from __future__ import annotations

import datetime as dt

import allantools
import numpy as np
import pytest
from test_sensors_truthgen import static_truth

from sensors.noise import FLICKER_FLOOR
from sensors.spec import MagnetometerSpec, SensorSpec, TemperatureSpec
from sensors.synthesize import synthesize

DEG = np.pi / 180.0
RATE = 10.0
SEEDS = (1, 2, 3)


def _spec(sensor: str, term: str) -> SensorSpec:
    base = SensorSpec(imu_rate_hz=RATE, jitter_s=0.0, temperature=TemperatureSpec(start_c=25.0, final_c=25.0),
                      mag=MagnetometerSpec(rate_hz=1.0, field_grid_s=3600.0),
                      airdata=SensorSpec().airdata.model_copy(update={"rate_hz": 1.0}))
    g_terms = {"white": "arw_deg_rthr", "flicker": "bias_instability_deg_hr", "rw": "rrw_deg_hr_rthr"}
    a_terms = {"white": "vrw_mps_rthr", "flicker": "bias_instability_mg", "rw": "rrw_mps2_rthr"}
    gyro = {k: (getattr(base.gyro, v) if k == term else 0.0) for k, v in g_terms.items()}
    accel = {k: (getattr(base.accel, v) if k == term else 0.0) for k, v in a_terms.items()}
    gq = {} if term == "white" else {"quantum_arcsec": 0.0}
    aq = {} if term == "white" else {"quantum_mps": 0.0}
    return base.model_copy(update={
        "gyro": base.gyro.model_copy(update={g_terms[k]: v for k, v in gyro.items()} | gq),
        "accel": base.accel.model_copy(update={a_terms[k]: v for k, v in accel.items()} | aq),
    })


def _avar(term: str, sensor: str, hours: float):
    truth = static_truth(hours * 3600.0, RATE)
    spec = _spec(sensor, term)
    taus = (2.0 ** np.arange(0, 30)) / RATE
    taus = taus[taus <= hours * 3600.0 / 10]
    acc = []
    for seed in SEEDS:
        log, _ = synthesize(truth, spec, dt.date(2025, 6, 1), np.random.default_rng(seed))
        y = (log.dtheta_b if sensor == "gyro" else log.dv_b) * RATE
        for i in range(3):
            t, ad, _, _ = allantools.oadev(y[:, i], rate=RATE, data_type="freq", taus=taus)
            acc.append(ad**2)
    return t, np.mean(acc, axis=0), spec


@pytest.mark.slow
@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_allan_recovers_white_noise_density(sensor):
    t, av, spec = _avar("white", sensor, 2.0)
    m = (t >= 0.1) & (t <= 200.0)
    A = np.stack([3.0 / t[m] ** 2, 1.0 / t[m]], axis=1) / av[m, None]
    coef, *_ = np.linalg.lstsq(A, np.ones(m.sum()), rcond=None)
    n_fit = np.sqrt(coef[1])
    n_cfg = spec.gyro.arw_deg_rthr * DEG / 60 if sensor == "gyro" else spec.accel.vrw_mps_rthr / 60
    assert n_fit == pytest.approx(n_cfg, rel=0.10)


@pytest.mark.slow
@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_allan_recovers_bias_instability(sensor):
    t, av, spec = _avar("flicker", sensor, 6.0)
    m = (t >= 1.0) & (t <= 1000.0)
    b_fit = np.mean(np.sqrt(av[m])) / FLICKER_FLOOR
    b_cfg = (spec.gyro.bias_instability_deg_hr * DEG / 3600 if sensor == "gyro"
             else spec.accel.bias_instability_mg * 9.80665e-3)
    assert b_fit == pytest.approx(b_cfg, rel=0.10)
    # and it is a floor: flat within 15 % across three decades
    assert np.ptp(np.sqrt(av[m])) / np.mean(np.sqrt(av[m])) < 0.15


@pytest.mark.slow
@pytest.mark.parametrize("sensor", ["gyro", "accel"])
def test_allan_recovers_rate_random_walk(sensor):
    t, av, spec = _avar("rw", sensor, 6.0)
    m = (t >= 1.0) & (t <= 1000.0)
    k_fit = np.sqrt(np.mean(av[m] / (t[m] / 3.0)))
    k_cfg = spec.gyro.rrw_deg_hr_rthr * DEG / 3600 / 60 if sensor == "gyro" else spec.accel.rrw_mps2_rthr / 60
    assert k_fit == pytest.approx(k_cfg, rel=0.10)
