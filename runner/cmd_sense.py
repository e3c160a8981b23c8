"""``ahrs-testbed sense SCENARIO_OR_TRUTH --seed N --out DIR``: synthesize the AHRS's sensor log.

The input is either a ``truth.parquet`` (as written by ``fly``) or a scenario YAML, which is flown first
(``runner.flight.fly``), once the sensor settings are known to be good.  The sensor specification is
:class:`sensors.spec.SensorSpec`'s defaults (paper tables 1 and 2), updated by the scenario's ``sensors:``
section and then by ``--sensors FILE.yaml``, key by key; the installation geometry (lever arms, mounting
misalignments) comes from the scenario's aircraft YAML unless the sensor settings give it.  For a truth file,
the scenario is the ``scenario.yaml`` beside it when present (``fly`` puts it there); otherwise ``--date`` is
required.  A ground swing's metadata carries the heading its truth was turned from
(:func:`runner.flight.swing_start_heading_deg`, as ``run`` writes it).

Writes into DIR (refusing to overwrite anything): ``sensor_log.parquet``, ``sensor_log.csv``,
``sensor_meta.yaml``, ``realized_errors.yaml`` and ``realized_series.parquet`` (docs/sensor-log.md).
"""

from __future__ import annotations

import datetime as _dt
import sys
import time
from pathlib import Path

import numpy as np

from runner.config import ConfigError, deep_merge, load_yaml, validate
from runner.output_files import check_results_root
from runner.scenario import WMM_LIFE_TEXT, in_wmm_life
from runner.sensor_io import SensorLogError, write_sense_outputs
from sensors.spec import InstallationSpec, SensorSpec


class SenseError(Exception):
    """Bad input to ``sense``: one line naming the file or option and what is allowed."""

    exit_code = 2


def add_parser(sub) -> None:
    p = sub.add_parser("sense", help="synthesize FOG / accelerometer / fluxgate / air-data outputs from truth")
    p.add_argument("source", metavar="SCENARIO_OR_TRUTH", help="truth.parquet, or a scenario YAML to fly first")
    p.add_argument("--seed", type=int, default=0, help="seed of the run's random generator (default 0)")
    p.add_argument("--turn-on", type=int, default=0, metavar="K",
                   help="power-on of the seed's unit (default 0); a swing and a sortie of one unit: same seed, "
                        "different K (run uses 1 for the swing)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (files are never overwritten)")
    p.add_argument("--sensors", metavar="FILE", help="YAML with sensor settings (keys of SensorSpec)")
    p.add_argument("--date", metavar="YYYY-MM-DD", help="flight date for the WMM (truth input without a scenario)")
    p.add_argument("--format", default="parquet,csv", help="log formats, comma separated: parquet, csv")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=main)


def build_spec(
    scenario_sensors: dict | None,
    sensors_file: str | None,
    installation: InstallationSpec | None,
    source: str = "scenario",
    scenario=None,
) -> SensorSpec:
    """Defaults <- scenario ``sensors:`` <- ``--sensors`` file, merged key by key (:func:`runner.config.deep_merge`:
    the file's ``gyro: {arw_deg_rthr: 0.05}`` keeps the block's other gyro figures), validated (one-line errors).
    With the ``scenario`` (a :class:`runner.scenario.Scenario`), the merged rates are checked against it as
    :func:`runner.scenario.load_scenario` checks its own (:func:`runner.scenario_checks.check_rates`), naming
    the ``--sensors`` file, its line and key: before the scenario is flown."""
    data: dict = dict(scenario_sensors or {})
    lines: dict = {}
    file = source
    if sensors_file:
        extra, lines = load_yaml(sensors_file, "a sensor settings file (SensorSpec keys)")
        if extra is None:
            extra = {}
        if not isinstance(extra, dict):
            raise SenseError(f"{sensors_file}: the document must be a mapping of SensorSpec keys")
        data = deep_merge(data, extra)
        file = sensors_file
    if installation is not None and "installation" not in data:
        data["installation"] = installation.model_dump()
    spec: SensorSpec = validate(SensorSpec, data, lines, file, strict_json=True)  # type: ignore[assignment]
    if sensors_file and scenario is not None:  # the scenario's own block was checked when it was loaded
        from runner.scenario_checks import check_rates

        check_rates(scenario, spec, sensors_file, lines, sensors=())
    return spec


def _load_input(args):
    """``(truth, scenario, aircraft, source)`` without flying: ``truth`` is None for a scenario YAML (flown by
    :func:`_fly` once the sensor settings are known to be good), ``scenario`` and ``aircraft`` None for a truth
    file without a ``scenario.yaml`` beside it; ``source`` the file the scenario was read from."""
    src = Path(args.source)
    if not src.is_file():
        raise SenseError(f"{src}: no such file; allowed: a truth .parquet or a scenario .yaml")
    if src.suffix in (".yaml", ".yml"):
        from runner.scenario import load_scenario

        scenario, aircraft = load_scenario(src)
        return None, scenario, aircraft, str(src)
    if src.suffix == ".parquet":
        from runner.truth_io import read_truth

        truth = read_truth(src)
        beside = src.parent / "scenario.yaml"
        if beside.is_file():
            from runner.scenario import load_scenario

            # a run directory's copy: its swing (if any) was flown already and need not be beside it
            scenario, aircraft = load_scenario(beside, check_swing=False)
            return truth, scenario, aircraft, str(beside)
        return truth, None, None, str(src)
    raise SenseError(f"{src}: unknown input type {src.suffix!r}; allowed: .parquet (truth) or .yaml (scenario)")


def _flight_date(args, scenario) -> _dt.date:
    """``--date`` (checked against the WMM's life), else the scenario's."""
    if args.date:
        try:
            date = _dt.date.fromisoformat(args.date)
        except ValueError:
            raise SenseError(f"--date: {args.date!r} is not a date; allowed: YYYY-MM-DD") from None
        if not in_wmm_life(date):
            raise SenseError(f"--date: {args.date}: {WMM_LIFE_TEXT}")
        return date
    if scenario is None:
        raise SenseError(f"{args.source}: no scenario.yaml beside it to give the flight date; pass --date YYYY-MM-DD")
    return scenario.start.date


def _fly(args, scenario, aircraft):
    """The scenario's truth (:func:`runner.flight.fly`)."""
    try:
        from runner.flight import fly
    except ImportError as exc:
        raise SenseError(f"{args.source}: flying a scenario needs runner.flight.fly, which is not available ({exc}); "
                         "pass a truth.parquet instead") from None
    return fly(scenario, aircraft, source=str(args.source), progress=not args.quiet).truth


def _installation(aircraft) -> InstallationSpec | None:
    """The lever arms about the fuelled CG, as run computes them (:func:`runner.pipeline.installation_spec`): one
    seed of one scenario is one sensor log, whichever command synthesizes it."""
    if aircraft is None:
        return None
    from runner.pipeline import installation_spec

    return installation_spec(aircraft)


def main(args) -> int:
    from runner.pipeline import ahrs_settings
    from sensors.synthesize import SynthesisError, sensor_meta, synthesize

    formats = tuple(f.strip() for f in args.format.split(",") if f.strip())
    for f in formats:
        if f not in ("parquet", "csv"):
            raise SenseError(f"--format: {f!r} is not a log format; allowed: parquet, csv")
    if not formats:
        raise SenseError("--format: empty; allowed: parquet, csv")
    if args.seed < 0:
        raise SenseError(f"--seed: {args.seed} is negative; allowed: an integer >= 0")
    if args.turn_on < 0:
        raise SenseError(f"--turn-on: {args.turn_on} is negative; allowed: an integer >= 0")
    check_results_root(args.out, "--out")  # a directory, made if missing: before the work, not after
    try:
        truth, scenario, aircraft, source = _load_input(args)
        date = _flight_date(args, scenario)
        sensors = dict(scenario.sensors) if scenario is not None else None
        # before the flight, not after
        spec = build_spec(sensors, args.sensors, _installation(aircraft), source, scenario=scenario)
    except ConfigError as exc:
        raise SenseError(str(exc)) from None
    if truth is None:
        truth = _fly(args, scenario, aircraft)
    # a swing's metadata: the heading its truth was turned from (the first segment's), not start.heading_deg
    heading = None
    if scenario is not None:
        from runner.flight import swing_start_heading_deg

        heading = swing_start_heading_deg(scenario)  # None for an airborne scenario
    ahrs_block = dict(scenario.ahrs) if scenario is not None else None
    t0 = time.perf_counter()
    try:
        log, realized = synthesize(truth, spec, date, np.random.default_rng(args.seed), turn_on=args.turn_on)
    except SynthesisError as exc:
        raise SenseError(f"{args.source}: {exc}") from None
    wall = time.perf_counter() - t0
    meta = sensor_meta(truth, spec, date, start_heading_deg=heading)
    # what the filter assumes for this unit: the datasheet, the installation and the scenario's ahrs: block
    settings = ahrs_settings(spec, None, ahrs_block)
    try:
        paths = write_sense_outputs(args.out, log, meta, realized, formats, settings=settings)
    except (SensorLogError, FileExistsError) as exc:
        raise SenseError(str(exc)) from None
    if not args.quiet:
        print(
            f"sensed {len(log)} IMU samples ({log.t_s[-1] - log.t_s[0]:.0f} s) in {wall:.2f} s, seed {args.seed}, "
            f"turn-on {args.turn_on}"
            f" -> {Path(args.out)} ({', '.join(p.name for p in paths.values())})",
            file=sys.stdout,
        )
    return 0
