"""What the filter assumes for a run (runner.filter_config): the defaults for the paper's unit, the datasheet
figures a scenario's sensors block changes, the installation, then the scenario's ``ahrs:`` block."""

from __future__ import annotations

import dataclasses
import math

import pytest
from flights import flown

from ahrs.ekf import EkfSettings
from runner.filter_config import apply_overrides, datasheet_figures, datasheet_settings
from runner.pipeline import ahrs_settings, run_seed, scenario_ahrs_settings, sensor_spec
from sensors.spec import SensorSpec


def _changed(settings: EkfSettings) -> dict:
    base = dataclasses.asdict(EkfSettings())
    return {k: v for k, v in dataclasses.asdict(settings).items() if v != base[k]}


def test_the_papers_unit_runs_with_the_documented_defaults():
    """The defaults are the paper's datasheet figures as EkfSettings documents them, rounded to two decimals
    (0.71 for hypot(0.5, 0.5) deg/h, ...): the figures computed from the default spec round to every one."""
    d = EkfSettings()
    for k, v in datasheet_figures(SensorSpec()).items():
        assert getattr(d, k) == pytest.approx(v, abs=0.005), k
    assert datasheet_settings(SensorSpec()) == d  # and the paper's unit keeps the documented values


@pytest.mark.parametrize("sensors,expected", [
    ({"gyro": {"arw_deg_rthr": 0.1}}, {"gyro_arw_deg_rthr": 0.1}),
    # the full-range figure includes the room bias: the temperature residual is what it adds
    ({"gyro": {"bias_room_deg_hr": 1.0, "bias_full_temp_deg_hr": 2.0}},
     {"gyro_bias_init_deg_hr": math.hypot(1.0, 0.5), "gyro_bias_temp_deg_hr": math.sqrt(3.0)}),
    ({"gyro": {"sf_repeatability_ppm": 500.0}}, {"gyro_sf_init_ppm": 500.0}),
    ({"gyro": {"misalignment_mrad": 0.5, "range_deg_s": 400.0}},
     {"gyro_scale_factor_ppm": 500.0, "gyro_range_deg_s": 400.0}),
    ({"accel": {"bias_room_mg": 1.0}}, {"accel_bias_mg": math.hypot(1.0, 0.5), "accel_bias_room_mg": 1.0}),
    # the repeatability is also the swing's leveling error that the card keeps (the swing is another turn-on)
    ({"accel": {"bias_repeatability_mg": 2.0}}, {"accel_bias_mg": math.hypot(0.3, 2.0), "swing_level_mg": 2.0}),
    # without temperature compensation the log carries the raw thermal bias too
    ({"temperature": {"compensated": False}},
     {"gyro_bias_temp_deg_hr": math.hypot(10.0, math.sqrt(1.2**2 - 0.5**2)),
      "accel_bias_temp_mg": math.hypot(2.0, 0.5)}),
    ({"accel": {"bias_stability_mg": 2.0, "range_g": 20.0}}, {"accel_bias_temp_mg": 2.0, "accel_range_g": 20.0}),
    ({"airdata": {"tas_noise_mps": 1.0, "alt_noise_m": 5.0}}, {"tas_noise_mps": 1.0, "alt_noise_m": 5.0}),
    ({"temperature": {"ref_c": 20.0, "range_c": [-20.0, 60.0]}}, {"temp_ref_c": 20.0, "temp_span_c": 40.0}),
])
def test_a_changed_datasheet_figure_moves_only_what_follows_from_it(sensors, expected):
    got = _changed(datasheet_settings(SensorSpec.model_validate(sensors)))
    assert got.keys() == expected.keys()
    for k, v in expected.items():
        assert got[k] == pytest.approx(v, rel=1e-12), k


def test_installation_then_the_ahrs_block_come_last():
    spec = SensorSpec()
    s = ahrs_settings(spec)
    assert s.lever_arm_m == pytest.approx(spec.installation.imu_lever_arm_m)
    assert s.mag_latency_s == spec.mag.latency_s and s.tas_lag_s == spec.airdata.tas_lag_s
    o = ahrs_settings(spec, overrides={"lever_arm_m": [1.0, -2.0, 3.0], "gyro_arw_deg_rthr": 0.05,
                                       "mag_heading_consider": "tilt"})
    assert o.lever_arm_m == (1.0, -2.0, 3.0)  # a mis-measured lever arm wins over the drawings
    assert _changed(o).keys() - _changed(s).keys() == {"gyro_arw_deg_rthr", "mag_heading_consider"}
    assert ahrs_settings(spec, overrides={"coning_compensation": None}).coning_compensation is None  # its own None
    for bad in ({"nope": 1.0}, {"filter_rate_hz": 0.0}, {"accel_noise_mps2": -1.0}, {"heading_floor_deg": math.inf},
                {"mag_measurement": "both"}, {"heading_floor_deg": None}, {"lever_arm_m": None},
                {"airspeed_states": None}, {"lever_arm_m": [1.0, 2.0]}):
        with pytest.raises(ValueError):
            apply_overrides(EkfSettings(), bad)


@pytest.mark.slow
def test_the_scenarios_ahrs_block_reaches_the_filter():
    """The demo with ``ahrs: {heading_floor_deg: 2}``: every heading sigma is at least 2 deg, where the
    default's stays far below it; the same seed's sensor log is the same (only the filter changed)."""
    f = flown("demo")
    g = dataclasses.replace(f, scenario=f.scenario.model_copy(update={"ahrs": {"heading_floor_deg": 2.0}}))
    spec = sensor_spec(f.scenario, f.aircraft)
    assert scenario_ahrs_settings(g, spec).heading_floor_deg == 2.0
    a, b = run_seed(f, 3, spec=spec, detail=False), run_seed(g, 3, spec=spec, detail=False)
    assert (a.log.dtheta_b == b.log.dtheta_b).all()
    sig_a, sig_b = a.estimate.sigma_att_n[:, 2], b.estimate.sigma_att_n[:, 2]
    assert float(sig_b.min()) >= 0.999 * math.radians(2.0)
    assert float(sig_a.max()) < 0.5 * math.radians(2.0)
