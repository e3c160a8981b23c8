"""Cross-checks of a scenario that its schema alone cannot make: against the aircraft's envelope, between
its rates, and between its start and a ground swing's first segment (called by
:func:`runner.scenario.load_scenario`; each refusal is one :class:`ConfigError` line naming the file, the
line, the key and what is allowed)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from runner.config import ConfigError, line_of

if TYPE_CHECKING:
    from runner.scenario import Aircraft, Scenario
    from sensors.spec import SensorSpec

#: the slowest airborne start (m/s) the trim and the maneuver autopilot take
MIN_AIRBORNE_TAS = 100.0


def _at(file: str, lines: dict, loc: tuple, *, instead: tuple | None = None) -> str:
    """``FILE:LINE`` of the key path ``loc``: its own line; else, when the file has it, the line of the key
    ``instead`` (the one that made ``loc``'s value wrong); else the nearest enclosing key's
    (:func:`runner.config.line_of`); ``FILE`` alone when the file has none of them."""
    line = lines.get(instead) if instead is not None and loc not in lines else None
    if line is None:
        line = line_of(loc, lines, document=False)
    return f"{file}:{line}" if line is not None else file


def check_envelope(scenario: Scenario, aircraft: Aircraft, file: str, lines: dict) -> None:
    """Load factors and roll rates within the aircraft's limits; the start and every segment's altitude and
    speed targets above its floor altitude and minimum airspeed."""
    env = aircraft.envelope
    for i, seg in enumerate(scenario.segments):
        at = lambda key: _at(file, lines, ("segments", i, key))  # noqa: B023, E731
        for key in ("g", "g_start", "g_end"):
            g = getattr(seg, key, None)
            if g is not None and g > env.g_max:
                raise ConfigError(f"{at(key)}: segments[{i}].{key}: {g} is beyond the {aircraft.name} limit; "
                                  f"allowed <= {env.g_max}")
        rate = getattr(seg, "rate_deg_s", None)
        if rate is not None and seg.type != "ground_swing" and rate > env.roll_rate_max_deg_s:
            raise ConfigError(f"{at('rate_deg_s')}: segments[{i}].rate_deg_s: {rate} is beyond the {aircraft.name} "
                              f"roll-rate limit; allowed <= {env.roll_rate_max_deg_s}")
        alt = getattr(seg, "alt_m", None)
        if alt is not None and alt < env.floor_alt_m:
            raise ConfigError(f"{at('alt_m')}: segments[{i}].alt_m: {alt} is below the {aircraft.name} floor "
                              f"altitude; allowed >= {env.floor_alt_m:g}")
        tas = getattr(seg, "tas_mps", None)
        if tas is not None and tas < env.min_tas_mps:
            raise ConfigError(f"{at('tas_mps')}: segments[{i}].tas_mps: {tas} is below the {aircraft.name} minimum "
                              f"airspeed; allowed >= {env.min_tas_mps:g}")
    if scenario.on_ground:
        return
    st = scenario.start
    if st.tas_mps < MIN_AIRBORNE_TAS:
        raise ConfigError(f"{_at(file, lines, ('start', 'tas_mps'))}: start.tas_mps: {st.tas_mps} is too "
                          f"slow for an airborne start; allowed >= {MIN_AIRBORNE_TAS:g}")
    if st.alt_m < env.floor_alt_m:
        raise ConfigError(f"{_at(file, lines, ('start', 'alt_m'))}: start.alt_m: {st.alt_m} is below the "
                          f"floor altitude; allowed >= {env.floor_alt_m}")


def check_rates(scenario: Scenario, spec: SensorSpec, file: str, lines: dict, sensors: tuple = ("sensors",)) -> None:
    """The IMU samples the simulated truth, so it runs at most at ``rates.sim_hz``; the magnetometer and the
    air data are placed on IMU rows, so they run at most at the IMU rate (as ``sense`` requires).

    ``sensors``: where the sensor keys sit in ``file``: ``("sensors",)`` in a scenario, ``()`` in a
    ``--sensors`` file of SensorSpec keys (``spec`` is then the merged one; :func:`runner.cmd_sense.build_spec`)."""
    sim, imu = scenario.rates.sim_hz, spec.imu_rate_hz
    imu_key = sensors + ("imu_rate_hz",)
    imu_name = ".".join(imu_key)
    if imu > sim:
        if imu_key in lines:
            raise ConfigError(f"{_at(file, lines, imu_key)}: {imu_name}: {imu:g} Hz is above the simulation rate "
                              f"rates.sim_hz {sim:g} Hz; allowed <= {sim:g}")
        raise ConfigError(f"{_at(file, lines, ('rates', 'sim_hz'))}: rates.sim_hz: {sim:g} Hz is below "
                          f"the IMU rate {imu_name} {imu:g} Hz; allowed >= {imu:g}")
    for block in ("mag", "airdata"):
        rate = getattr(spec, block).rate_hz
        if rate > imu:
            key = sensors + (block, "rate_hz")
            raise ConfigError(f"{_at(file, lines, key, instead=imu_key)}: {'.'.join(key)}: {rate:g} Hz is above "
                              f"the IMU rate {imu_name} {imu:g} Hz; allowed <= {imu:g}")


def check_swing_start(scenario: Scenario, file: str, lines: dict) -> None:
    """A ground swing starts where the aircraft stands: ``start.heading_deg`` is its first segment's
    ``start_heading_deg`` (within 0.01 deg), or the two would say different things."""
    if not scenario.on_ground:
        return
    first = scenario.segments[0].start_heading_deg
    start = scenario.start.heading_deg
    if abs((first - start + 180.0) % 360.0 - 180.0) > 0.01:
        raise ConfigError(f"{_at(file, lines, ('segments', 0, 'start_heading_deg'))}: "
                          f"segments[0].start_heading_deg: {first:g} differs from start.heading_deg {start:g} "
                          f"(line {lines.get(('start', 'heading_deg'), '?')}); allowed: {start:g}, the heading the "
                          "aircraft stands at")


def check_swing_rate(imu_rate_hz: float, swing: Scenario, swing_path, file: str, lines: dict,
                     no_swing: str = "swing: none") -> None:
    """An airborne scenario's unit also senses its compass swing: the swing's truth rate must be at least
    the scenario's IMU rate.  ``no_swing``: how the user goes without a swing (``run``'s ``--swing none``)."""
    sim = swing.rates.sim_hz
    if imu_rate_hz > sim:
        raise ConfigError(f"{_at(file, lines, ('sensors', 'imu_rate_hz'), instead=('swing',))}: "
                          f"sensors.imu_rate_hz: {imu_rate_hz:g} Hz is above the simulation rate of the swing "
                          f"{swing_path} (rates.sim_hz {sim:g} Hz), which this unit senses; allowed <= {sim:g}, "
                          f"or a swing with a higher sim_hz, or {no_swing}")
