"""One seed of a run, end to end in memory: sense the swing and the flight, calibrate, estimate, score.

Truth, what the sensors inject and what the filter assumes stay separate objects here:
``FlightResult.truth`` (exact), ``RealizedErrors`` (injected), and the AHRS's settings and deviation
card (assumed/estimated).  The same seed draws the same unit and the same installation for the swing
and the flight (hard and soft iron belong to the aircraft), so the card calibrated on the ground is
the one that applies in the air.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from ahrs import geomag
from ahrs.compass_cal import MagCal, SwingResult, run_swing
from ahrs.ekf import EkfSettings
from ahrs.estimate import Estimate
from ahrs.run import FieldGrid, field_grid, run_ahrs
from ahrs.sensor_log import SensorLog, SensorMeta
from ahrs.variants import DEFAULT_VARIANT
from runner import jsbsim_units as u
from runner.filter_config import apply_overrides, datasheet_settings
from runner.flight import FlightResult, swing_start_heading_deg
from runner.scenario import Aircraft, Scenario
from runner.scoring import ErrorSeries, RunScore, ScoreConfig, score_run
from sensors.errors import RealizedErrors
from sensors.spec import InstallationSpec, SensorSpec
from sensors.synthesize import sensor_meta, synthesize


@functools.lru_cache(maxsize=8)
def cg_structural_in(aircraft: Aircraft) -> tuple[float, float, float]:
    """The CG (structural frame, inches) of the aircraft with its fuel load, as JSBSim computes it."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model(aircraft.jsbsim_model)
    for tank in (0, 1):
        fdm[f"propulsion/tank[{tank}]/contents-lbs"] = aircraft.fuel.internal_lbs / 2.0
    fdm.run_ic()
    cg = np.asarray(fdm.get_mass_balance().get_xyz_cg(), dtype=float).ravel()
    return float(cg[0]), float(cg[1]), float(cg[2])


@functools.lru_cache(maxsize=8)
def _site_grid(lat_deg: float, lon_deg: float, date) -> FieldGrid:
    """The WMM grid :func:`ahrs.run.run_ahrs` would build for a log starting at this site and date (the same
    call), built once per site: every seed of a flight starts at the same point (~75 ms of WMM evaluations)."""
    return field_grid(np.radians(lat_deg), np.radians(lon_deg), geomag.decimal_year(date))


def installation_spec(aircraft: Aircraft) -> InstallationSpec:
    """Lever arms (body FRD about the CG, m), misalignments (the IMU's: its harmonized boresight) and the IMU's
    harmonization sigma of the aircraft YAML."""
    cg = cg_structural_in(aircraft)
    inst = aircraft.installation

    def lever(mount):
        p = mount.location_structural_in
        return tuple(u.structural_in_to_body_m((p.x, p.y, p.z), cg))

    def mis(mount):
        m = mount.misalignment_deg
        return (m.roll, m.pitch, m.yaw)

    return InstallationSpec(imu_lever_arm_m=lever(inst.imu), imu_misalignment_deg=mis(inst.imu),
                            imu_harmonization_sigma_deg=float(inst.imu.harmonization_sigma_deg),
                            mag_lever_arm_m=lever(inst.magnetometer), mag_misalignment_deg=mis(inst.magnetometer))


def sensor_spec(scenario: Scenario, aircraft: Aircraft) -> SensorSpec:
    """The scenario's ``sensors:`` block over the defaults, with the aircraft's installation geometry."""
    spec = SensorSpec.model_validate(dict(scenario.sensors)) if scenario.sensors else SensorSpec()
    if "installation" not in scenario.sensors:
        spec = spec.model_copy(update={"installation": installation_spec(aircraft)})
    return spec


@dataclasses.dataclass
class SeedResult:
    """Everything one seed produced (arrays included; the campaign keeps only ``score`` for most seeds)."""

    seed: int
    log: SensorLog
    meta: SensorMeta
    realized: RealizedErrors
    swing: SwingResult | None
    mag_cal: MagCal | None
    estimate: Estimate
    score: RunScore
    errors: ErrorSeries


#: the swing is another power-on of the sortie's unit (:func:`sensors.synthesize.synthesize`, ``turn_on``)
SWING_TURN_ON = 1


def sense_swing(swing: FlightResult, spec: SensorSpec, seed: int) -> tuple[SensorLog, SensorMeta, RealizedErrors]:
    """The ground swing's sensor log, metadata and realized errors for this seed's unit.

    The swing is flown on another day than the sortie: the same unit and iron, another turn-on
    (``SWING_TURN_ON``), so its turn-on accelerometer bias is not the sortie's.  The card takes in the
    swing's leveling error, which that bias makes: with one turn-on for both, the card cancelled the sortie's
    bias tilt in the compass and flattered the heading (docs/consistency.md, 2026-12-22)."""
    truth, date = swing.truth, swing.scenario.start.date
    log, realized = synthesize(truth, spec, date, np.random.default_rng(seed), turn_on=SWING_TURN_ON)
    meta = sensor_meta(truth, spec, date, start_heading_deg=swing_start_heading_deg(swing.scenario))
    return log, meta, realized  # the metadata carries the fluxgate latency


def calibrate_on_swing(swing: FlightResult, spec: SensorSpec, seed: int) -> tuple[SwingResult, RealizedErrors]:
    """Sense the ground swing with this seed's unit (:func:`sense_swing`) and calibrate the deviation card
    from it (paper 3)."""
    log, meta, realized = sense_swing(swing, spec, seed)
    return run_swing(log, meta), realized


def ahrs_settings(spec: SensorSpec, settings: EkfSettings | None = None,
                  overrides: Mapping[str, Any] | None = None) -> EkfSettings:
    """The AHRS's settings for a run (:mod:`runner.filter_config`): the given or default settings, with the
    datasheet figures the spec changes (:func:`runner.filter_config.datasheet_settings`), then the
    installation: the IMU lever arm of the aircraft (what the installer measured on the drawings), the
    fluxgate's serial latency and the air-data computer's TAS and altitude lags (their interface documents)
    and the IMU's gyro and accelerometer bandwidths (its datasheet), then a scenario's ``ahrs:`` block
    (``overrides``).  Sensor errors are not passed: the filter knows only its datasheet figures
    (:class:`ahrs.ekf.EkfSettings`), never the errors a seed drew."""
    base = datasheet_settings(spec, settings)
    base = dataclasses.replace(base, lever_arm_m=tuple(float(x) for x in spec.installation.imu_lever_arm_m),
                               mag_latency_s=float(spec.mag.latency_s), tas_lag_s=float(spec.airdata.tas_lag_s),
                               alt_lag_s=float(spec.airdata.alt_lag_s),
                               gyro_bandwidth_hz=float(spec.gyro.bandwidth_hz or 0.0),
                               accel_bandwidth_hz=float(spec.accel.bandwidth_hz or 0.0))
    return apply_overrides(base, overrides)


def scenario_ahrs_settings(flight: FlightResult, spec: SensorSpec, settings: EkfSettings | None = None) -> EkfSettings:
    """:func:`ahrs_settings` with the flight's scenario's ``ahrs:`` block."""
    return ahrs_settings(spec, settings, getattr(flight.scenario, "ahrs", None))


def run_seed(flight: FlightResult, seed: int, swing: FlightResult | None = None, variant: str = DEFAULT_VARIANT,
             score_config: ScoreConfig | None = None, spec: SensorSpec | None = None,
             settings: EkfSettings | None = None, grid=None, detail: bool = True) -> SeedResult:
    """Sense, calibrate (when a swing is given), estimate and score one seed of a flight.

    ``settings`` replaces the default AHRS assumptions (:func:`ahrs_settings` puts the datasheet, the
    installation and the scenario's ``ahrs:`` block over them);
    ``grid`` reuses a WMM grid (:func:`ahrs.run.field_grid`) across seeds of one site (by default the one
    of the flight's start point, built once per process).  ``detail=False``: score only what a Monte Carlo
    row needs (:func:`runner.scoring.score_run`).
    """
    spec = spec or sensor_spec(flight.scenario, flight.aircraft)
    swing_result, mag_cal = None, None
    if swing is not None:
        swing_result, realized_swing = calibrate_on_swing(swing, spec, seed)
        mag_cal = swing_result.cal
    log, realized = synthesize(flight.truth, spec, flight.scenario.start.date, np.random.default_rng(seed))
    if swing is not None:
        assert np.array_equal(realized.mag.hard_iron_b, realized_swing.mag.hard_iron_b), "iron must match"
    meta = sensor_meta(flight.truth, spec, flight.scenario.start.date)
    if grid is None:
        grid = _site_grid(meta.lat_deg, meta.lon_deg, meta.date)
    estimate = run_ahrs(log, meta, scenario_ahrs_settings(flight, spec, settings), variant=variant, mag_cal=mag_cal,
                        grid=grid)
    score, errors = score_run(flight.truth, estimate, score_config, detail=detail)
    return SeedResult(seed, log, meta, realized, swing_result, mag_cal, estimate, score, errors)
