"""The numba kernel equals the numpy reference loop to 1e-9 (every variant, both magnetometer forms)."""

import dataclasses

import numpy as np
import pytest
from ahrs_synth import TABLE12, assert_loop_outputs_equal, synth

from ahrs.compass_cal import MagCal
from ahrs.ekf import EkfSettings
from ahrs.kernel import kernel_loop
from ahrs.run import numpy_loop, prepare

PROFILE = [(0, 4.0), (1, 2.3, 180.0), (2, 8.0, 6.0), (3, 4.0, 4.0), (0, 2.0)]


@pytest.mark.parametrize("variant,mag,tas", [
    ("paper9_sf", "heading", "full"), ("paper9_sf", "vector", "full"), ("paper9_sf", "heading", "gap"),
    ("paper9", "heading", "floor"), ("paper9_sf_ba", "heading", "card"), ("paper9_sf_ba", "vector", "card"),
    ("paper9_sf_ba", "heading", "full"), ("paper9_sf", "heading", "flow"),
    ("paper9", "heading", "full"), ("paper9", "vector", "full"), ("no_maneuver_states", "heading", "full"),
    ("no_maneuver_states", "heading", "none"), ("no_airdata_mean", "heading", "full"),
    ("gyro_only", "heading", "full"), ("paper9_sf", "heading", "latency"), ("paper9_sf", "heading", "adapt")])
def test_kernel_equals_numpy_reference(variant, mag, tas):
    """``tas``: "gap" drops the airspeed for 2 s (the airspeed states coast), "none" has no airspeed at all
    (the no-air-data model, ahrs.variants.without_airdata), "floor" a 5 mg accelerometer-bias prior, whose
    tilt floor (ahrs.ekf.attitude_floor) binds on most intervals, so that its lifted-eigenvalue branch is
    compared too (at the datasheet's 0.58 mg only no_maneuver_states reaches it on this profile), "card" a
    deviation card from a swing, which gives paper9_sf_ba's swing-leveling states their prior (without one
    they stay zero), "flow" the flow-angle sigma (``flow_sigma_wing_loading_kg_m2``), "latency" a 0.5-s fluxgate
    latency (100 IMU samples: the kernel's attitude history is sized from it, the reference's is fixed), "adapt"
    the maneuver sigma's current-estimate term (``maneuver_sigma_adapt``)."""
    r = synth(profile=PROFILE, errors=TABLE12, seed=3)
    log = r.log
    log.mag_b[3000:3500] = np.nan  # a magnetometer outage
    if tas == "gap":
        log.tas[2000:2400] = np.nan
    elif tas == "none":
        log.tas[:] = np.nan
    settings = dataclasses.replace(EkfSettings(), mag_measurement=mag, lever_arm_m=(4.0, 0.1, 0.3),
                                   accel_bias_mg=5.0 if tas == "floor" else EkfSettings.accel_bias_mg,
                                   flow_sigma_wing_loading_kg_m2=416.0 if tas == "flow" else 0.0,
                                   mag_latency_s=0.5 if tas == "latency" else 0.0,
                                   maneuver_sigma_adapt=0.5 if tas == "adapt" else 0.0)
    meta = dataclasses.replace(r.meta, imu_boresight_sigma_deg=0.03) if tas == "card" else r.meta
    ctx = prepare(log, meta, settings, variant, mag_cal=MagCal() if tas == "card" else None, grid=r.grid)
    if tas == "card":
        assert np.all(np.diag(ctx.state0.P)[17:22] > 0.0)
    if tas == "flow":
        assert ctx.model.k_alpha_s > 0.0 and np.nanmin(log.tas) > 40.0  # the branch runs
    if tas == "adapt":
        assert ctx.model.sigma_man_adapt == 0.5
    a = numpy_loop(ctx.inputs, ctx.state0, ctx.lat0, ctx.lon0, ctx.aid0, ctx.grid, ctx.model, ctx.params)
    b = kernel_loop(ctx.inputs, ctx.state0, ctx.lat0, ctx.lon0, ctx.aid0, ctx.grid, ctx.params)
    if tas == "floor":  # the smaller horizontal eigenvalue sits at the floor on many rows
        lam = np.linalg.eigvalsh(a.P_att[:, :2, :2])[:, 0]
        assert np.mean(np.abs(lam / ctx.model.tilt_floor - 1.0) < 1e-3) > 0.2
    scales = {"P_att": 1e-6, "sigma_bias": 1e-9, "bias": 1e-9, "innov_mag": 1e-9}
    assert_loop_outputs_equal(a, b, lambda name, x: 1e-9 * scales.get(name, 1.0))
