"""Sensor synthesis on real JSBSim sorties: error-free increments reproduce the flown attitude."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from flights import flown
from test_sensors_truthgen import angle_between, strapdown_nav

from runner.pipeline import installation_spec
from sensors.spec import ideal_spec
from sensors.synthesize import synthesize

DEG = np.pi / 180.0


@pytest.mark.parametrize("name", ["flight1", "flight3"])
@pytest.mark.parametrize("increments", ["rotvec", "raw"])
def test_error_free_increments_reproduce_a_flown_sortie(name, increments):
    res = flown(name)
    truth = res.truth
    spec = ideal_spec(increments=increments, installation=installation_spec(res.aircraft))
    spec = spec.model_copy(update={"installation": spec.installation.model_copy(
        update={"imu_misalignment_deg": (0.0, 0.0, 0.0), "mag_misalignment_deg": (0.0, 0.0, 0.0)})})
    log, _ = synthesize(truth, spec, dt.date(2026, 6, 15), np.random.default_rng(0))
    decim = int(round(spec.imu_rate_hz ** -1 / truth.dt))
    q = strapdown_nav(truth, log.dtheta_b, decim, coning=(increments == "raw"))
    err = angle_between(q, truth.q_nb[decim::decim][: len(q)])
    assert truth.t_s[-1] > 1800 and len(q) > 1800 * spec.imu_rate_hz
    assert np.max(err) < 0.005 * DEG, f"max {np.degrees(err.max()):.2e} deg"
