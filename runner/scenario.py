"""Scenario and aircraft files: their schema (pydantic), limits, and loading.

A scenario names the aircraft, the start state, the rates and a list of maneuver segments that the
maneuver autopilot (:mod:`runner.autopilot`) flies one after the other.  Angles in degrees and other
non-SI values carry their unit in the key (``bank_deg``, ``rate_deg_s``), as everywhere at the project's
boundaries.  See docs/scenarios.md for the reference.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from runner.config import ConfigError, load_yaml, register_tags, validate
from runner.scenario_checks import (  # noqa: F401
    MIN_AIRBORNE_TAS,
    check_envelope,
    check_rates,
    check_swing_rate,
    check_swing_start,
)

REPO = Path(__file__).resolve().parents[1]
AIRCRAFT_DIR = REPO / "aircraft"
SCENARIO_DIR = REPO / "scenarios"
NAME_RE = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"
#: the largest seed: ``numpy.random.default_rng`` takes any, the int64 ``seed`` column of runs.parquet not
MAX_SEED = 2**63 - 1
MAX_SEEDS = 100_000  # seeds of one campaign (scenario monte_carlo.seeds and run --seeds)


WMM_LIFE_TEXT = "date must be within the WMM2025 model's life, 2025-01-01 to 2029-12-31"


def in_wmm_life(date: _dt.date) -> bool:
    """True for a date the geomagnetic model (WMM2025) covers: a simulated flight must fall in it."""
    return _dt.date(2025, 1, 1) <= date < _dt.date(2030, 1, 1)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


# ----------------------------------------------------------------------------------------------
# aircraft
class XYZ(_Strict):
    x: float
    y: float
    z: float


class Misalignment(_Strict):
    roll: float = Field(0.0, ge=-5, le=5)
    pitch: float = Field(0.0, ge=-5, le=5)
    yaw: float = Field(0.0, ge=-5, le=5)


class Mount(_Strict):
    """A sensor's place (structural frame, in) and mounting (ZYX Euler angles of its axes relative to body, deg).
    For the magnetometer the misalignment is an error unknown to the AHRS (the compass swing calibrates it)."""

    location_structural_in: XYZ
    misalignment_deg: Misalignment = Misalignment()


class ImuMount(Mount):
    """The IMU's mount: ``misalignment_deg`` is the boresight measured at harmonization, which the AHRS is given
    (sensor metadata) and applies; ``harmonization_sigma_deg`` is the one-sigma per axis of what harmonization
    leaves, drawn per run for the true mounting (:class:`sensors.spec.InstallationSpec`)."""

    harmonization_sigma_deg: float = Field(0.0, ge=0, le=1)


class Installation(_Strict):
    imu: ImuMount
    magnetometer: Mount


class AutopilotGains(_Strict):
    rate_hz: float = Field(100.0, gt=0, le=1000)
    bank_gain_per_s: float = Field(gt=0)
    roll_rate_kp: float = Field(ge=0)
    roll_rate_ki: float = Field(ge=0)
    g_ff: float = Field(ge=0)
    g_kp: float = Field(ge=0)
    g_ki: float = Field(ge=0)
    altitude_gain_per_s: float = Field(gt=0)
    max_climb_angle_deg: float = Field(gt=0, le=45)
    gamma_gain_per_s: float = Field(gt=0)
    speed_kp_per_mps: float = Field(ge=0)
    speed_ki_per_m: float = Field(ge=0)
    heading_gain: float = Field(ge=0)
    g_onset_g_per_s: float = Field(gt=0, le=30)
    roll_accel_deg_s2: float = Field(gt=0, le=2000)
    max_cruise_bank_deg: float = Field(gt=0, le=80)


class Envelope(_Strict):
    g_max: float = Field(gt=1, le=12)
    g_min: float = Field(ge=-6, lt=1)
    roll_rate_max_deg_s: float = Field(gt=0, le=400)
    alpha_max_deg: float = Field(gt=0, le=40)
    floor_alt_m: float = Field(ge=0)
    min_tas_mps: float = Field(gt=0)


class Fuel(_Strict):
    internal_lbs: float = Field(gt=0, le=6972)
    freeze: bool = True


class Aircraft(_Strict):
    name: str = Field(pattern=NAME_RE)
    jsbsim_model: Literal["f16"]
    fuel: Fuel
    installation: Installation
    autopilot: AutopilotGains
    envelope: Envelope


# ----------------------------------------------------------------------------------------------
# maneuver segments
Direction = Literal["left", "right"]


class _Seg(_Strict):
    label: str | None = Field(None, max_length=80)


class Cruise(_Seg):
    """Hold altitude, heading and speed (each defaults to the value at the segment's start)."""

    type: Literal["cruise"]
    duration_s: float = Field(gt=0, le=36000)
    alt_m: float | None = Field(None, ge=0, le=16000)
    heading_deg: float | None = Field(None, ge=0, lt=360)
    tas_mps: float | None = Field(None, gt=0, le=700)


class _Turn(_Seg):
    """A turn ends after a duration or a heading change (exactly one of them)."""

    direction: Direction = "right"
    duration_s: float | None = Field(None, gt=0, le=3600)
    heading_change_deg: float | None = Field(None, gt=0, le=3600)

    @model_validator(mode="after")
    def _one_end(self):
        if (self.duration_s is None) == (self.heading_change_deg is None):
            raise ValueError("give exactly one of duration_s or heading_change_deg")
        return self


class LevelTurn(_Turn):
    """Level turn at a bank angle or a load factor, for a duration or a heading change."""

    type: Literal["level_turn"]
    bank_deg: float | None = Field(None, gt=0, le=85)
    g: float | None = Field(None, gt=1, le=9)

    @model_validator(mode="after")
    def _bank_or_g(self):
        if (self.bank_deg is None) == (self.g is None):
            raise ValueError("give exactly one of bank_deg (0 < bank_deg <= 85) or g (1 < g <= 9)")
        return self


class ClimbingTurn(_Turn):
    """Climbing (positive) or descending (negative) turn at a bank angle and flight-path angle."""

    type: Literal["climbing_turn"]
    bank_deg: float = Field(gt=0, le=80)
    climb_angle_deg: float = Field(ge=-45, le=45)


class WindUpTurn(_Seg):
    """Turn with the load factor wound up linearly from g_start to g_end over the duration."""

    type: Literal["wind_up_turn"]
    g_start: float = Field(gt=1, le=9)
    g_end: float = Field(gt=1, le=9)
    duration_s: float = Field(gt=0, le=600)
    direction: Direction = "right"


class SpeedChange(_Seg):
    """Level acceleration or deceleration to a true airspeed (afterburner / idle and speed brake)."""

    type: Literal["speed_change"]
    tas_mps: float = Field(gt=60, le=700)
    timeout_s: float = Field(180.0, gt=0, le=3600)


class AileronRoll(_Seg):
    """n x 360 deg roll at a constant roll rate."""

    type: Literal["aileron_roll"]
    rolls: float = Field(1.0, gt=0, le=20)
    rate_deg_s: float = Field(180.0, gt=0, le=300)
    direction: Direction = "right"


class HesitationRoll(_Seg):
    """Point roll: stops at every 360/points deg for pause_s."""

    type: Literal["hesitation_roll"]
    points: Literal[2, 4, 8] = 4
    rolls: float = Field(1.0, gt=0, le=10)
    rate_deg_s: float = Field(180.0, gt=0, le=300)
    pause_s: float = Field(1.0, gt=0, le=10)
    direction: Direction = "right"


class Inverted(_Seg):
    """Roll to inverted, hold inverted level flight, roll back upright."""

    type: Literal["inverted"]
    hold_s: float = Field(gt=0, le=120)
    rate_deg_s: float = Field(120.0, gt=0, le=300)
    direction: Direction = "right"


class Loop(_Seg):
    """Inside loop in the vertical plane of the entry heading."""

    type: Literal["loop"]
    g: float = Field(5.0, gt=1.5, le=9)


class Immelmann(_Seg):
    """Half loop up, then half roll to upright: reverses heading, gains altitude."""

    type: Literal["immelmann"]
    g: float = Field(5.0, gt=1.5, le=9)
    rate_deg_s: float = Field(150.0, gt=0, le=300)


class SplitS(_Seg):
    """Half roll to inverted, then half loop down: reverses heading, loses altitude."""

    type: Literal["split_s"]
    g: float = Field(5.0, gt=1.5, le=9)
    rate_deg_s: float = Field(150.0, gt=0, le=300)


class CubanEight(_Seg):
    """Two 5/8 loops joined by half rolls on the 45 deg down lines."""

    type: Literal["cuban_eight"]
    g: float = Field(5.0, gt=1.5, le=9)
    rate_deg_s: float = Field(150.0, gt=0, le=300)


class BarrelRoll(_Seg):
    """Roll combined with a pull: a helix around the flight path."""

    type: Literal["barrel_roll"]
    g: float = Field(3.0, gt=1, le=9)
    rate_deg_s: float = Field(60.0, gt=0, le=300)
    rolls: float = Field(1.0, gt=0, le=10)
    direction: Direction = "right"


class VerticalClimb(_Seg):
    """Pull to a near-vertical climb, hold it, recover over the top and roll upright."""

    type: Literal["vertical_climb"]
    g: float = Field(5.0, gt=1.5, le=9)
    pitch_deg: float = Field(86.0, ge=60, le=89.5)
    hold_s: float = Field(3.0, ge=0, le=60)
    rate_deg_s: float = Field(150.0, gt=0, le=300)


class GroundSwing(_Seg):
    """Ground compass swing: turned on the ground through turns x 360 deg at a constant rate (kinematic)."""

    type: Literal["ground_swing"]
    start_heading_deg: float = Field(ge=0, lt=360)
    rate_deg_s: float = Field(3.0, gt=0, le=30)
    turns: float = Field(1.0, gt=0, le=5)
    direction: Direction = "right"
    settle_s: float = Field(30.0, ge=5, le=600)
    pitch_deg: float = Field(0.6, ge=-5, le=5)
    gear_wobble_deg: float = Field(0.05, ge=0, le=1)


Segment = Annotated[
    Cruise | LevelTurn | ClimbingTurn | WindUpTurn | SpeedChange | AileronRoll | HesitationRoll | Inverted
    | Loop | Immelmann | SplitS | CubanEight | BarrelRoll | VerticalClimb | GroundSwing,
    Field(discriminator="type"),
]
MANEUVERS = [
    "cruise",
    "level_turn",
    "climbing_turn",
    "wind_up_turn",
    "speed_change",
    "aileron_roll",
    "hesitation_roll",
    "inverted",
    "loop",
    "immelmann",
    "split_s",
    "cuban_eight",
    "barrel_roll",
    "vertical_climb",
    "ground_swing",
]
register_tags(set(MANEUVERS))


class Start(_Strict):
    lat_deg: float = Field(ge=-89, le=89)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: float = Field(ge=0, le=15000)
    tas_mps: float = Field(ge=0, le=600)
    heading_deg: float = Field(ge=0, lt=360)
    date: _dt.date

    @field_validator("date", mode="before")
    @classmethod
    def _date_text(cls, v):
        """A quoted ``'2026-06-15'`` (as ``sense`` writes dates) is the date it names."""
        if isinstance(v, str):
            try:
                return _dt.date.fromisoformat(v)
            except ValueError:
                raise ValueError(f"{v!r} is not a date; allowed: YYYY-MM-DD") from None
        return v

    @model_validator(mode="after")
    def _date_in_model(self):
        if not in_wmm_life(self.date):
            raise ValueError(WMM_LIFE_TEXT)
        return self


class Rates(_Strict):
    sim_hz: float = Field(800.0, ge=100, le=4000)


class Wind(_Strict):
    speed_mps: float = Field(ge=0, le=80)
    from_deg: float = Field(ge=0, lt=360)


class Turbulence(_Strict):
    severity: Literal["light", "moderate", "severe"] = "light"
    # JSBSim's atmosphere/randomseed: 0 flies the same gust field as 1, so the seeds start at 1
    seed: int = Field(1, ge=1, le=2**31 - 1)


class Atmosphere(_Strict):
    wind: Wind | None = None
    turbulence: Turbulence | None = None


class MonteCarlo(_Strict):
    seeds: int = Field(ge=1, le=MAX_SEEDS)
    first_seed: int = Field(0, ge=0, le=MAX_SEED)

    @model_validator(mode="after")
    def _last_seed(self):
        if self.first_seed + self.seeds - 1 > MAX_SEED:
            raise ValueError(f"the last seed, first_seed + seeds - 1 = {self.first_seed + self.seeds - 1}, is above "
                             f"the largest seed; allowed: first_seed <= {MAX_SEED - self.seeds + 1} with {self.seeds} "
                             "seeds (2**63 - 1 at most)")
        return self


class Scenario(_Strict):
    name: str = Field(pattern=NAME_RE)
    description: str = Field("", max_length=2000)
    aircraft: str = Field(pattern=NAME_RE)
    start: Start
    rates: Rates = Rates()
    atmosphere: Atmosphere = Atmosphere()
    segments: list[Segment] = Field(min_length=1, max_length=500)
    sensors: dict[str, Any] = Field(default_factory=dict)
    # what the filter assumes beyond the datasheet and the installation: ahrs.ekf.EkfSettings fields
    # (runner.filter_config), validated at load time like the sensors
    ahrs: dict[str, Any] = Field(default_factory=dict)
    monte_carlo: MonteCarlo | None = None
    # limits of the Monte Carlo gates: a number (its direction the metric's) or {min: x} / {max: x}
    # (runner.gates; load_scenario checks them, with the line, through check_gates)
    gates: dict[str, Any] = Field(default_factory=dict)
    # the ground-swing scenario whose calibration the run uses: a file relative to this one, or "none"
    swing: str | None = Field(None, min_length=1, max_length=500)

    @model_validator(mode="after")
    def _ground_swing_alone(self):
        kinds = {s.type for s in self.segments}
        if "ground_swing" in kinds and kinds != {"ground_swing"}:
            raise ValueError("a ground_swing scenario contains only ground_swing segments (it is flown on the ground)")
        if kinds == {"ground_swing"}:
            heading = self.segments[0].start_heading_deg
            for i, seg in enumerate(self.segments):
                if abs((seg.start_heading_deg - heading + 180.0) % 360.0 - 180.0) > 0.01:
                    raise ValueError(
                        f"segments[{i}].start_heading_deg must be {heading % 360.0:.2f}, where the previous "
                        "swing ends (the aircraft is not turned between swings)"
                    )
                heading = seg.start_heading_deg + 360.0 * seg.turns * (1 if seg.direction == "right" else -1)
        return self

    @property
    def on_ground(self) -> bool:
        return self.segments[0].type == "ground_swing"


def aircraft_path(name: str) -> Path:
    return AIRCRAFT_DIR / f"{name}.yaml"


def load_aircraft(name: str, referenced_from: str = "") -> Aircraft:
    """Load ``aircraft/<name>.yaml``; an unknown name is a ConfigError naming the referencing file."""
    path = aircraft_path(name)
    if not path.is_file():
        known = sorted(p.stem for p in AIRCRAFT_DIR.glob("*.yaml"))
        where = f"{referenced_from}: aircraft: " if referenced_from else ""
        raise ConfigError(f"{where}unknown aircraft {name!r}; allowed: {', '.join(known)}")
    data, lines = load_yaml(path)
    return validate(Aircraft, data, lines, str(path))  # type: ignore[return-value]


def load_scenario(path: str | Path, check_swing: bool = False) -> tuple[Scenario, Aircraft]:
    """Read, validate and cross-check a scenario and its aircraft; raises :class:`ConfigError`.

    Also checks what ``run`` would refuse: the ``gates:`` names (against every metric a run can have), and
    with ``check_swing`` (``validate``, and ``run`` without ``--swing``) the scenario's own swing choice: the
    ``swing:`` file exists and is a compass swing, and the swing gates have a swing to score.  ``fly`` and
    ``sense`` fly no swing, and ``run --swing`` chooses its own, so they leave it alone.  A run directory's
    scenario.yaml finds its swing in the swing.yaml copied beside it (:func:`swing_file`)."""
    file = str(path)
    data, lines = load_yaml(path)
    scenario: Scenario = validate(Scenario, data, lines, file)  # type: ignore[assignment]
    line = lines.get(("aircraft",))
    aircraft = load_aircraft(scenario.aircraft, f"{file}:{line}" if line else file)
    check_envelope(scenario, aircraft, file, lines)
    check_swing_start(scenario, file, lines)
    from sensors.spec import SensorSpec

    spec = SensorSpec()
    if scenario.sensors:  # checked here, before anything is flown (runner.pipeline.sensor_spec uses it)
        spec = validate(SensorSpec, dict(scenario.sensors), lines, file, prefix=("sensors",), strict_json=True)
    check_rates(scenario, spec, file, lines)
    if scenario.ahrs:
        from runner.filter_config import AhrsOverrides, imu_rate_conflict

        validate(AhrsOverrides, dict(scenario.ahrs), lines, file, prefix=("ahrs",), strict_json=True)
        bad = imu_rate_conflict(scenario.ahrs, spec.imu_rate_hz)
        if bad is not None:
            field, what = bad
            raise ConfigError(f"{file}:{lines.get(('ahrs', field), '')}: ahrs.{field}: {what}")
    if scenario.gates:
        with_swing = scenario.on_ground or scenario.swing != "none" or not check_swing
        gates = check_gates(file, dict(scenario.gates), with_swing, lines)
        if gates != scenario.gates:
            scenario = scenario.model_copy(update={"gates": gates})
    if check_swing and not scenario.on_ground and scenario.swing != "none":
        _check_swing_key(scenario, Path(path), lines, spec.imu_rate_hz)
    return scenario, aircraft


def gate_metric_names(with_swing: bool) -> list[str]:
    """Names of the per-run metrics (RunScore.flat and the swing summary) that a gate may name."""
    from runner.scoring import AXES

    names = [f"{ax}_{s}_deg" for ax in AXES for s in ("rms", "max", "p95", "mean", "std")]
    names += ["nees_mean", "nees_frac_inside", "recover_tilt_max_s", "recover_heading_max_s", "accel_rejected_frac",
              "air_rejected_frac"]
    names += [f"paper_{ax}_{s}_deg" for ax in ("roll", "pitch", "heading") for s in ("rms", "max")]
    if with_swing:
        names += ["swing_fixed_offset_deg", "swing_max_relative_deg"]
        from runner.calibration_table import CARD_ATTITUDES

        names += [f"swing_card_{a}_rms_deg" for a in CARD_ATTITUDES]
    return names


def check_gates(file: str, gates: dict[str, Any], with_swing: bool, lines: dict | None = None) -> dict[str, Any]:
    """Every gate names a metric with an aggregate and has a limit :func:`runner.gates.gate_bounds` takes (a
    finite number in the metric's direction and range, or ``{min: x}`` / ``{max: x}``); else a one-line
    :class:`ConfigError` naming the file (and line), the gate and what is allowed.  Returns the gates with
    YAML 1.2 number texts (``6e-2``, :class:`runner.config.Lines`) as the numbers they are."""
    from runner.gates import gate_bounds, parse_gate

    lines = lines or {}
    texts = getattr(lines, "number_text", set())
    names = gate_metric_names(with_swing)
    out: dict[str, Any] = {}
    for gate, limit in gates.items():
        path = ("gates", gate)
        if isinstance(limit, dict):
            limit = {k: float(v) if path + (k,) in texts and isinstance(v, str) else v for k, v in limit.items()}
        elif path in texts and isinstance(limit, str):
            limit = float(limit)
        line = lines.get(path)
        where = f"{file}:{line}" if line else file
        try:
            metric, _ = parse_gate(gate, names)
            gate_bounds(gate, metric, limit)
        except ValueError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        out[gate] = limit
    return out


def swing_file(named: str, scenario_file: Path) -> Path:
    """The file a scenario's ``swing:`` key names: relative to the scenario file, else in scenarios/; for a run
    directory's scenario.yaml whose swing is not there, the swing.yaml copied beside it."""
    p = Path(named)
    if not p.is_absolute():
        p = scenario_file.parent / p
        if not p.is_file() and (SCENARIO_DIR / named).is_file():
            p = SCENARIO_DIR / named
    copy = scenario_file.parent / "swing.yaml"
    if not p.is_file() and scenario_file.name == "scenario.yaml" and copy.is_file():
        p = copy
    return p


def _check_swing_key(scenario: Scenario, scenario_file: Path, lines: dict, imu_rate_hz: float) -> None:
    """The scenario's swing (its ``swing:`` file, else scenarios/swing.yaml): a compass swing that this
    scenario's unit can sense (its ``rates.sim_hz`` at least the IMU rate)."""
    if scenario.swing is None:
        default = SCENARIO_DIR / "swing.yaml"
        if default.is_file():
            check_swing_rate(imu_rate_hz, load_scenario(default)[0], default, str(scenario_file), lines)
        return
    line = lines.get(("swing",))
    where = f"{scenario_file}:{line}: swing: {scenario.swing}" if line else f"{scenario_file}: swing: {scenario.swing}"
    allowed = "allowed: a scenario of ground_swing segments (relative to this file or in scenarios/), or 'none'"
    p = swing_file(str(scenario.swing), scenario_file)
    if not p.is_file():
        raise ConfigError(f"{where}: no such scenario file ({p}); {allowed}")
    try:
        swing, _ = load_scenario(p)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if not swing.on_ground:
        raise ConfigError(f"{where}: {p} is not a compass swing; {allowed}")
    check_swing_rate(imu_rate_hz, swing, p, str(scenario_file), lines)


def segment_name(i: int, seg) -> str:
    """Display name of a segment: its label, or ``<index>:<type>``."""
    return seg.label or f"{i}:{seg.type}"
