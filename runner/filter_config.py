"""What the filter assumes, for a run: the unit's datasheet, the installation and the scenario's ``ahrs:`` block.

Three objects stay apart (DEVELOPERS.md): what the sensors inject (drawn per seed from the
:class:`sensors.spec.SensorSpec`), the truth, and what the filter assumes (:class:`ahrs.ekf.EkfSettings`).
The filter's settings for a run are built here, in this order, each step over the one before:

1. :class:`ahrs.ekf.EkfSettings` defaults: the paper's table 1/2 unit, with the roundings and tuned figures
   its docstring explains;
2. the datasheet figures of the scenario's sensor spec, where the scenario changed them
   (:func:`datasheet_settings`): a scenario that fits a gyro of 2 deg/h room bias tells the filter so;
3. the installation (:func:`runner.pipeline.ahrs_settings`): the lever arm the installer measured, the
   fluxgate's latency, the air-data lags and the IMU's bandwidths;
4. the scenario's ``ahrs:`` block, explicit settings of any :class:`ahrs.ekf.EkfSettings` field
   (:class:`AhrsOverrides` validates it; a lever arm there is a mis-measured one, what-if studies).

``replay`` of a recorded log has no scenario: its settings come from the metadata (timing, lever arm) or the
sensor class of an autopilot log, and ``--settings FILE.yaml`` (:func:`read_settings_file`) is the same
mapping as the ``ahrs:`` block, over them.

Only this module and :mod:`runner.pipeline` build run settings; ``ahrs/`` stays pure computation.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from ahrs.ekf import HEADING_CONSIDER, MAG_MEASUREMENTS, EkfSettings
from sensors.spec import SensorSpec

__all__ = ["AhrsOverrides", "apply_overrides", "datasheet_figures", "datasheet_settings", "imu_rate_conflict",
           "read_settings_file", "settings_yaml"]

#: settings that may be negative (every other number must be >= 0)
_SIGNED = frozenset({"sideforce_slope_per_rad", "alpha_zero_lift_deg", "temp_ref_c", "lever_arm_m",
                     "gyro_bias_tc_deg_hr_per_c", "accel_bias_tc_mg_per_c"})
#: settings that must be > 0 (a rate, a range, a time constant the filter divides by)
_POSITIVE = frozenset({"filter_rate_hz", "gyro_range_deg_s", "accel_range_g", "maneuver_alpha_per_s",
                       "airdata_bandwidth_rad_s", "align_duration_s", "gyro_sf_coherence_s", "aero_filter_s",
                       "temp_span_c", "lift_curve_slope_per_rad", "mag_norm_tolerance", "gate_accel_chi2",
                       "gate_mag_chi2", "gate_tas_chi2"})
_CHOICES = {"mag_measurement": tuple(MAG_MEASUREMENTS), "mag_heading_consider": tuple(HEADING_CONSIDER)}


def _override_field(name: str, hint) -> tuple[Any, Any]:
    """The field of a key that may be left out but, when given, must hold a value of the setting's own type
    (``null`` only where the setting itself takes None: pydantic does not validate the None default)."""
    if name in _CHOICES:
        return (Literal[_CHOICES[name]], None)  # type: ignore[valid-type]
    if hint is float and name not in _SIGNED:
        return (float, Field(None, gt=0) if name in _POSITIVE else Field(None, ge=0))
    return (hint, None)  # bools, signed numbers, the three-number tuples, coning_compensation (bool | None)


class _OverridesBase(BaseModel):
    """A scenario's ``ahrs:`` block: any field of ahrs.ekf.EkfSettings (units in the names); every number
    finite, >= 0 unless signed by nature."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    #: what runner.config.validate names as allowed for an unknown key
    keys_hint: ClassVar[str] = "a field of ahrs.ekf.EkfSettings (docs/scenarios.md)"


def _build_overrides_model() -> type[BaseModel]:
    hints = typing.get_type_hints(EkfSettings)
    fields = {f.name: _override_field(f.name, hints[f.name]) for f in dataclasses.fields(EkfSettings)}
    return create_model("AhrsOverrides", __base__=_OverridesBase, **fields)


#: the pydantic model of a scenario's ``ahrs:`` block (every :class:`ahrs.ekf.EkfSettings` field, optional)
AhrsOverrides: type[BaseModel] = _build_overrides_model()


def datasheet_figures(spec: SensorSpec) -> dict[str, float]:
    """The :class:`ahrs.ekf.EkfSettings` figures a datasheet gives, from a sensor spec (its docstring's rules):

    * gyro: ARW; the turn-on bias, room-temperature bias and repeatability in quadrature; the residual of
      the temperature compensation, ``sqrt(full_range^2 - room^2)`` (the full-range figure includes the room
      bias); the scale-factor repeatability (the states' prior) and nonlinearity; the misalignment as a scale
      error (1 mrad = 1000 ppm); the rate range;
    * accelerometer: the turn-on bias (room and repeatability in quadrature), its stability over temperature,
      the room part every turn-on shares, the repeatability as the swing's leveling error the card keeps
      (``swing_level_mg``: the swing is another turn-on), the range;
    * a unit without temperature compensation (``temperature.compensated`` false): the raw thermal bias
      (``temp_raw_deg_hr``, ``temp_raw_mg``) in quadrature with the compensation residual;
    * air data: the TAS and altitude noise;
    * temperature: the compensation's reference and the largest departure from it in the unit's range.
    """
    g, a, air, temp = spec.gyro, spec.accel, spec.airdata, spec.temperature
    gyro_temp = math.sqrt(max(g.bias_full_temp_deg_hr**2 - g.bias_room_deg_hr**2, 0.0))
    accel_temp = a.bias_stability_mg
    if not temp.compensated:  # the log carries the raw thermal bias: the table the unit would remove, and more
        gyro_temp, accel_temp = math.hypot(g.temp_raw_deg_hr, gyro_temp), math.hypot(a.temp_raw_mg, accel_temp)
    return {
        "gyro_arw_deg_rthr": g.arw_deg_rthr,
        "gyro_bias_init_deg_hr": math.hypot(g.bias_room_deg_hr, g.bias_repeatability_deg_hr),
        "gyro_bias_temp_deg_hr": gyro_temp,
        "gyro_sf_init_ppm": g.sf_repeatability_ppm,
        "gyro_sf_nonlinearity_ppm": g.sf_nonlinearity_ppm,
        "gyro_scale_factor_ppm": 1000.0 * g.misalignment_mrad,
        "gyro_range_deg_s": g.range_deg_s,
        "accel_bias_mg": math.hypot(a.bias_room_mg, a.bias_repeatability_mg),
        "accel_bias_temp_mg": accel_temp,
        "accel_bias_room_mg": a.bias_room_mg,
        "swing_level_mg": a.bias_repeatability_mg,
        "accel_range_g": a.range_g,
        "tas_noise_mps": air.tas_noise_mps,
        "alt_noise_m": air.alt_noise_m,
        "temp_ref_c": temp.ref_c,
        "temp_span_c": max(abs(temp.range_c[0] - temp.ref_c), abs(temp.range_c[1] - temp.ref_c)),
    }


def datasheet_settings(spec: SensorSpec, base: EkfSettings | None = None) -> EkfSettings:
    """``base`` (default :class:`ahrs.ekf.EkfSettings`) with each datasheet figure that ``spec`` changes from
    the default spec's (:func:`datasheet_figures`).  Figures the spec leaves alone keep ``base``'s value, so
    the paper's unit runs with the documented defaults (0.71 deg/h, not its unrounded 0.707) and a scenario
    that changes one sensor figure moves only what follows from it."""
    base = base or EkfSettings()
    mine, paper = datasheet_figures(spec), datasheet_figures(SensorSpec())
    changed = {k: float(v) for k, v in mine.items() if v != paper[k]}
    return dataclasses.replace(base, **changed)


def apply_overrides(settings: EkfSettings, overrides: Mapping[str, Any] | None) -> EkfSettings:
    """``settings`` with a scenario's ``ahrs:`` block over it (validated here as well as at load time:
    ValueError names the first bad key)."""
    if not overrides:
        return settings
    model = AhrsOverrides.model_validate(dict(overrides))
    return dataclasses.replace(settings, **model.model_dump(exclude_unset=True))


def read_settings_file(path) -> dict[str, Any]:
    """The ``EkfSettings`` fields of a settings YAML (a mapping, as a scenario's ``ahrs:`` block); a bad file,
    key or value is a one-line :class:`runner.config.ConfigError` naming the file, line and key."""
    from runner.config import load_yaml, validate

    data, lines = load_yaml(path, "a filter settings file (EkfSettings fields)")
    validate(AhrsOverrides, data, lines, str(path), strict_json=True)
    return dict(data)


def imu_rate_conflict(fields: Mapping[str, Any], imu_rate_hz: float,
                      mag_latency_s: float | None = None) -> tuple[str, str] | None:
    """What a log at ``imu_rate_hz`` cannot run among these settings (a scenario's ``ahrs:`` block, a ``replay
    --settings`` file): ``(field, what is wrong and what is allowed)``, or None.  An explicit ``filter_rate_hz``
    above the IMU rate (the loops would silently run one update per sample); a fluxgate latency (the fields',
    else ``mag_latency_s``) of more IMU samples than the loops hold (:func:`ahrs.run.mag_latency_samples`)."""
    from ahrs.run import mag_latency_samples

    rate = fields.get("filter_rate_hz")
    if rate is not None and rate > imu_rate_hz:
        return "filter_rate_hz", f"{rate:g} Hz is above the IMU rate ({imu_rate_hz:g} Hz); allowed: up to the IMU rate"
    latency = fields.get("mag_latency_s", mag_latency_s)
    if latency is not None:
        try:
            mag_latency_samples(latency, imu_rate_hz)
        except ValueError as exc:
            return "mag_latency_s", str(exc).removeprefix("mag_latency_s: ")
    return None


def settings_yaml(settings: EkfSettings) -> str:
    """Filter settings as the YAML :func:`read_settings_file` and ``replay --settings`` read
    (``filter_settings.yaml`` of a run or a ``sense`` directory)."""
    import yaml

    from runner.scoring import to_jsonable

    return "# what the filter assumes for this unit (ahrs.ekf.EkfSettings; replay --settings reads it)\n" \
        + yaml.safe_dump(to_jsonable(settings), sort_keys=False)
