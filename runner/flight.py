"""The flight layer: JSBSim flies a scenario's maneuvers under the maneuver autopilot; truth is exact.

Exactness.  JSBSim's propagator is set to

* rotational position: Buss-1 (``q_ib[k+1] = q_ib[k] * exp(omega_ib_b[k] dt / 2)``, the exact solution
  for a rate held constant over the step),
* rotational and translational rate: rectangular Euler (the derivatives computed at step ``k`` act
  over ``(t_k, t_k+1]``),
* translational position: trapezoidal (exact for a velocity that changes linearly over the step).

So the body rate and specific force recorded at sample ``k`` are exactly the ones that moved the
aircraft from ``k`` to ``k+1``: integrating the recorded ``omega_ib_b`` reproduces the recorded attitude
to rounding (see tests/test_flight_truth.py).  In FGPropagate::Run the attitude is integrated before the
rate, with the rate of the previous state, which is what makes this hold.

The ground compass swing is kinematic truth built here (no JSBSim ground handling): a rigid turn
about the CG at a constant rate with small gear-induced pitch and roll.
"""

from __future__ import annotations

import array
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ahrs import earth
from ahrs.rotations import Euler, quat_conj, quat_from_dcm, quat_from_euler, quat_mul, rotate, rotvec_from_quat
from runner import jsbsim_units as u
from runner.autopilot import APState, ManeuverAutopilot, SegmentFailed
from runner.scenario import Aircraft, Scenario, load_scenario, segment_name
from sensors.truth import Truth

# JSBSim property -> column of the raw record; units are converted once in _to_truth
_RECORD = (
    "velocities/pi-rad_sec",
    "velocities/qi-rad_sec",
    "velocities/ri-rad_sec",
    "accelerations/pidot-rad_sec2",
    "accelerations/qidot-rad_sec2",
    "accelerations/ridot-rad_sec2",
    "forces/fbx-total-lbs",
    "forces/fby-total-lbs",
    "forces/fbz-total-lbs",
    "inertia/mass-slugs",
    "attitude/phi-rad",
    "attitude/theta-rad",
    "attitude/psi-rad",
    "position/lat-geod-rad",
    "position/long-gc-rad",
    "position/geod-alt-ft",
    "velocities/v-north-fps",
    "velocities/v-east-fps",
    "velocities/v-down-fps",
    "position/epa-rad",
    "velocities/vtrue-fps",
    "velocities/mach",
    "aero/alpha-rad",
    "aero/beta-rad",
    "atmosphere/P-psf",
    "atmosphere/total-wind-north-fps",
    "atmosphere/total-wind-east-fps",
    "atmosphere/total-wind-down-fps",
)
_IX = {name: i for i, name in enumerate(_RECORD)}
NCOL = len(_RECORD)

INTEGRATORS = {  # FGPropagate::eIntegrateType
    # enum eIntegrateType: None=0, RectEuler, Trapezoidal, AB2, AB3, AB4, Buss1=6, Buss2, LocalLinearization, AB5
    "simulation/integrator/position/rotational": 6,  # eBuss1
    "simulation/integrator/rate/rotational": 1,  # eRectEuler
    "simulation/integrator/rate/translational": 1,  # eRectEuler
    "simulation/integrator/position/translational": 2,  # eTrapezoidal
}
_TURBULENCE = {"light": (3, 15.0), "moderate": (4, 30.0), "severe": (6, 45.0)}  # (milspec severity, W20 kt)


class FlightError(Exception):
    """A scenario could not be flown; the message names the file, the segment and why."""

    exit_code = 3


@dataclass
class FlightResult:
    truth: Truth
    scenario: Scenario
    aircraft: Aircraft
    wall_s: float
    jsbsim_steps: int
    controls: np.ndarray | None = None  # (ticks, 5): step index, aileron, elevator, throttle, speedbrake


def pressure_altitude(p_pa: np.ndarray) -> np.ndarray:
    """ISA pressure altitude (m) from static pressure (Pa), troposphere and lower stratosphere."""
    p_pa = np.asarray(p_pa, dtype=float)
    p0, t0, lapse, g, r = 101325.0, 288.15, 0.0065, 9.80665, 287.05287
    h_trop = t0 / lapse * (1.0 - (p_pa / p0) ** (lapse * r / g))
    p11 = p0 * (1.0 - lapse * 11000.0 / t0) ** (g / (lapse * r))
    h_strat = 11000.0 - r * 216.65 / g * np.log(p_pa / p11)
    return np.where(p_pa >= p11, h_trop, h_strat)


def _wind_ned_fps(scenario: Scenario) -> tuple[float, float]:
    """The scenario's steady wind (air relative to Earth) as JSBSim's north/east components, ft/s."""
    w = scenario.atmosphere.wind
    to_rad = math.radians(w.from_deg + 180.0)  # wind "from" 0 deg blows towards the south
    return u.m_to_ft(w.speed_mps * math.cos(to_rad)), u.m_to_ft(w.speed_mps * math.sin(to_rad))


def _new_fdm(scenario: Scenario, aircraft: Aircraft):
    """A trimmed JSBSim F-16 at the scenario's start, with the exact-truth integrators and the atmosphere."""
    os.environ.setdefault("JSBSIM_DEBUG", "0")
    import jsbsim

    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.disable_output()
    if not fdm.load_model(aircraft.jsbsim_model):
        raise FlightError(f"JSBSim could not load the model {aircraft.jsbsim_model!r}")
    fdm.set_dt(1.0 / scenario.rates.sim_hz)
    for prop, value in INTEGRATORS.items():
        fdm[prop] = value
    st = scenario.start
    fdm["ic/lat-geod-deg"] = st.lat_deg
    fdm["ic/long-gc-deg"] = st.lon_deg
    fdm["ic/h-sl-ft"] = u.m_to_ft(st.alt_m)
    atm = scenario.atmosphere
    fdm["ic/vt-fps"] = u.m_to_ft(st.tas_mps)
    fdm["ic/psi-true-deg"] = st.heading_deg
    fdm["ic/gamma-deg"] = 0.0
    fdm["propulsion/set-running"] = -1
    fdm["gear/gear-cmd-norm"] = 0.0
    for tank in (0, 1):
        fdm[f"propulsion/tank[{tank}]/contents-lbs"] = aircraft.fuel.internal_lbs / 2.0
    fdm.run_ic()
    for prop, value in INTEGRATORS.items():  # run_ic must not have reset them
        if int(fdm[prop]) != value:
            raise FlightError(f"JSBSim did not accept {prop} = {value}")
    try:
        fdm.do_trim(1)
    except Exception as exc:  # jsbsim.TrimFailureError and friends
        raise FlightError(
            f"could not trim the {aircraft.name} at {st.alt_m:.0f} m, {st.tas_mps:.0f} m/s: {exc}"
        ) from exc
    fdm["propulsion/fuel_freeze"] = 1.0 if aircraft.fuel.freeze else 0.0
    if atm.wind is not None:
        # set after the trim (JSBSim's full trim does not solve for a crab in a crosswind): the aircraft
        # meets the wind at t = 0 and weathervanes into it within a few seconds of the first segment
        n_fps, e_fps = _wind_ned_fps(scenario)
        fdm["atmosphere/wind-north-fps"] = n_fps
        fdm["atmosphere/wind-east-fps"] = e_fps
    if atm.turbulence is not None:  # after the trim, which needs still air
        severity, w20_kt = _TURBULENCE[atm.turbulence.severity]
        fdm["atmosphere/randomseed"] = atm.turbulence.seed
        fdm["atmosphere/turb-type"] = 3  # MIL-F-8785C / MIL-HDBK-1797 Dryden
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = u.m_to_ft(u.kt_to_mps(w20_kt))
        fdm["atmosphere/turbulence/milspec/severity"] = severity
    return fdm


def _state_from_row(row, t: float) -> APState:
    g = 9.80665
    mass = row[_IX["inertia/mass-slugs"]] * u.KG_PER_SLUG
    return APState(
        t=t,
        roll=row[_IX["attitude/phi-rad"]],
        pitch=row[_IX["attitude/theta-rad"]],
        heading=row[_IX["attitude/psi-rad"]],
        p=row[_IX["velocities/pi-rad_sec"]],
        q=row[_IX["velocities/qi-rad_sec"]],
        alt=u.ft_to_m(row[_IX["position/geod-alt-ft"]]),
        hdot=-u.ft_to_m(row[_IX["velocities/v-down-fps"]]),
        tas=u.ft_to_m(row[_IX["velocities/vtrue-fps"]]),
        nz=-row[_IX["forces/fbz-total-lbs"]] * u.N_PER_LBF / mass / g,
        alpha=row[_IX["aero/alpha-rad"]],
    )


def fly(scenario: Scenario, aircraft: Aircraft, source: str = "", progress: bool = False,
        record_controls: bool = False) -> FlightResult:
    """Fly a scenario (or build the kinematic ground swing) and return exact truth.

    Raises :class:`FlightError` naming ``source`` (the scenario file), the segment and why when a
    segment cannot be flown.
    """
    import time

    t_start = time.perf_counter()
    if scenario.on_ground:
        truth = ground_swing_truth(scenario)
        return FlightResult(truth, scenario, aircraft, time.perf_counter() - t_start, 0)

    fdm = _new_fdm(scenario, aircraft)
    pm = fdm.get_property_manager()
    getters = [pm.get_node(name).get_double_value for name in _RECORD]
    aileron = pm.get_node("fcs/aileron-cmd-norm")
    elevator = pm.get_node("fcs/elevator-cmd-norm")
    rudder = pm.get_node("fcs/rudder-cmd-norm")
    throttle = pm.get_node("fcs/throttle-cmd-norm")
    speedbrake = pm.get_node("fcs/speedbrake-cmd-norm", True)
    n2 = pm.get_node("propulsion/engine/n2")
    trim_throttle = throttle.get_double_value()
    rudder.set_double_value(0.0)

    dt = 1.0 / scenario.rates.sim_hz
    n_sub = max(1, int(round(scenario.rates.sim_hz / aircraft.autopilot.rate_hz)))
    ap = ManeuverAutopilot(scenario.segments, aircraft)
    buf = array.array("d")
    controls = array.array("d")
    extend = buf.extend
    run = fdm.run
    extend([g() for g in getters])
    k = 0
    seg_marks: list[tuple[int, int]] = []
    last_seg = -2
    bar = _progress(progress, scenario)
    first = True
    try:
        while True:
            if k % n_sub == 0:
                row = buf[k * NCOL : (k + 1) * NCOL]
                s = _state_from_row(row, k * dt)
                if first:
                    ap.reset_refs(s, trim_throttle)
                    first = False
                try:
                    if n2.get_double_value() < 40.0:
                        raise SegmentFailed("the engine flamed out (N2 below 40 %)")
                    ail, elev, thr, sb = ap.step(s)
                except SegmentFailed as exc:
                    i = ap.segment
                    name = segment_name(i, scenario.segments[i])
                    raise FlightError(
                        f"{source or scenario.name}: segment {i} ({name}) cannot be flown at t = {k * dt:.1f} s: {exc}"
                    ) from None
                if ap.finished:
                    break
                if ap.segment != last_seg:
                    seg_marks.append((k, ap.segment))
                    last_seg = ap.segment
                aileron.set_double_value(ail)
                elevator.set_double_value(elev)
                throttle.set_double_value(thr)
                speedbrake.set_double_value(sb)
                if record_controls:
                    controls.extend((k, ail, elev, thr, sb))
                if bar is not None and k % (n_sub * 50) == 0:
                    bar.update(ap.segment, k * dt)
            run()
            extend([g() for g in getters])
            k += 1
    finally:
        if bar is not None:
            if ap.finished:
                bar.update(len(scenario.segments), k * dt)
            bar.close()
    raw = np.frombuffer(buf, dtype=float).reshape(-1, NCOL)[: k + 1]
    segment = np.zeros(k + 1, dtype=np.int32)
    for start, idx in seg_marks:
        segment[start:] = idx
    names = [segment_name(i, s) for i, s in enumerate(scenario.segments)]
    truth = _to_truth(raw, dt, segment, names)
    ctl = np.frombuffer(controls, dtype=float).reshape(-1, 5).copy() if record_controls else None
    return FlightResult(truth, scenario, aircraft, time.perf_counter() - t_start, k, ctl)


def _to_truth(raw: np.ndarray, dt: float, segment: np.ndarray, names: list[str]) -> Truth:
    c = lambda name: raw[:, _IX[name]]  # noqa: E731
    n = raw.shape[0]
    mass = c("inertia/mass-slugs") * u.KG_PER_SLUG
    f_b = np.stack([c(f"forces/fb{a}-total-lbs") for a in "xyz"], axis=-1) * u.N_PER_LBF / mass[:, None]
    q_nb = quat_from_euler(
        Euler(roll=c("attitude/phi-rad"), pitch=c("attitude/theta-rad"), heading=c("attitude/psi-rad"))
    )
    epa = c("position/epa-rad")
    return Truth(
        t_s=np.arange(n) * dt,
        lat=c("position/lat-geod-rad").copy(),
        lon=c("position/long-gc-rad").copy(),
        alt=u.ft_to_m(c("position/geod-alt-ft")),
        v_n=u.ft_to_m(
            np.stack([c("velocities/v-north-fps"), c("velocities/v-east-fps"), c("velocities/v-down-fps")], -1)
        ),
        q_nb=q_nb,
        omega_ib_b=np.stack([c("velocities/pi-rad_sec"), c("velocities/qi-rad_sec"), c("velocities/ri-rad_sec")], -1),
        omega_dot_ib_b=np.stack(
            [c("accelerations/pidot-rad_sec2"), c("accelerations/qidot-rad_sec2"), c("accelerations/ridot-rad_sec2")],
            -1,
        ),
        f_b=f_b,
        earth_angle=epa - epa[0],
        tas=u.ft_to_m(c("velocities/vtrue-fps")),
        alt_pressure=pressure_altitude(u.psf_to_pa(c("atmosphere/P-psf"))),
        mach=c("velocities/mach").copy(),
        alpha=c("aero/alpha-rad").copy(),
        beta=c("aero/beta-rad").copy(),
        nz_g=-f_b[:, 2] / earth.G0,
        wind_n=u.ft_to_m(np.stack([c(f"atmosphere/total-wind-{a}-fps") for a in ("north", "east", "down")], -1)),
        segment=segment,
        segment_names=names,
        on_ground=np.zeros(n, dtype=bool),
    )


def swing_start_heading_deg(scenario: Scenario) -> float | None:
    """The true heading (deg) a ground-swing scenario is flown from: its first segment's ``start_heading_deg``,
    the heading :func:`ground_swing_truth` turns from and the one ``sense`` and ``run`` write into the swing's
    metadata (``start.heading_deg`` plays no part on the ground).  None for an airborne scenario."""
    if not scenario.on_ground:
        return None
    return float(scenario.segments[0].start_heading_deg)


def ground_swing_truth(scenario: Scenario) -> Truth:
    """Kinematic truth of a ground compass swing (paper section 3).

    The aircraft stands still for ``settle_s`` at ``start_heading_deg``, turns ``turns`` x 360 deg at
    ``rate_deg_s`` (with a smooth 3 s rate ramp at each end) and stands still again for ``settle_s``.
    Pitch is the static ``pitch_deg`` of the gear plus a small wobble (``gear_wobble_deg``) that follows
    the heading, as uneven ground under the gear would give; roll wobbles likewise.  The body rate is
    derived from consecutive exact attitudes (``omega_ib_b[k] = log(q_ib[k]^-1 q_ib[k+1]) / dt``) so the
    Buss-1 relation of the flight truth holds here too.  The specific force is the reaction to normal
    gravity (the CG is the pivot: no centripetal term).
    """
    segs = scenario.segments
    dt = 1.0 / scenario.rates.sim_hz
    st = scenario.start
    lat, lon, alt = math.radians(st.lat_deg), math.radians(st.lon_deg), st.alt_m
    pieces_heading, pieces_seg = [], []
    heading = math.radians(swing_start_heading_deg(scenario))
    ramp = 3.0
    for i, seg in enumerate(segs):
        rate = math.radians(seg.rate_deg_s) * (1.0 if seg.direction == "right" else -1.0)
        angle = seg.turns * 2.0 * math.pi
        t_turn = abs(angle / rate) + ramp  # the two ramps each lose ramp/2 of constant-rate turning
        total = 2.0 * seg.settle_s + t_turn
        t = np.arange(0.0, total, dt)
        # rate profile: raised-cosine ramps of `ramp` s at both ends; its integral is exactly `angle`
        tau = t - seg.settle_s
        shape = np.zeros_like(t)
        up = (tau >= 0) & (tau < ramp)
        mid = (tau >= ramp) & (tau < t_turn - ramp)
        down = (tau >= t_turn - ramp) & (tau < t_turn)
        shape[up] = 0.5 - 0.5 * np.cos(np.pi * tau[up] / ramp)
        shape[mid] = 1.0
        shape[down] = 0.5 + 0.5 * np.cos(np.pi * (tau[down] - (t_turn - ramp)) / ramp)
        psi = heading + _cumtrapz(rate * shape, dt)
        pieces_heading.append(psi)
        pieces_seg.append(np.full(t.size, i, dtype=np.int32))
        heading = psi[-1]
    psi = np.concatenate(pieces_heading)
    segment = np.concatenate(pieces_seg)
    n = psi.size
    t_s = np.arange(n) * dt
    wob = _smooth_steps(np.radians(np.array([s.gear_wobble_deg for s in segs])), segment, segs, dt)
    pitch0 = _smooth_steps(np.radians(np.array([s.pitch_deg for s in segs])), segment, segs, dt)
    pitch = pitch0 + wob * np.sin(psi + 0.7)
    roll = 0.6 * wob * np.sin(2.0 * psi)
    q_nb = quat_from_euler(Euler(roll=roll, pitch=pitch, heading=np.mod(psi, 2 * np.pi)))
    earth_angle = earth.OMEGA_IE * t_s
    q_ib = _q_ib_from_q_nb(q_nb, np.full(n, lat), np.full(n, lon), earth_angle)
    dq = quat_mul(quat_conj(q_ib[:-1]), q_ib[1:])
    omega = np.empty((n, 3))
    omega[:-1] = rotvec_from_quat(dq) / dt
    omega[-1] = omega[-2]
    omega_dot = np.gradient(omega, dt, axis=0)
    g_n = earth.gravity_n(np.full(n, lat), np.full(n, alt))
    f_b = rotate(quat_conj(q_nb), -g_n)
    zeros = np.zeros(n)
    return Truth(
        t_s=t_s,
        lat=np.full(n, lat),
        lon=np.full(n, lon),
        alt=np.full(n, alt),
        v_n=np.zeros((n, 3)),
        q_nb=q_nb,
        omega_ib_b=omega,
        omega_dot_ib_b=omega_dot,
        f_b=f_b,
        earth_angle=earth_angle,
        tas=zeros.copy(),
        alt_pressure=np.full(n, alt),
        mach=zeros.copy(),
        alpha=zeros.copy(),
        beta=zeros.copy(),
        nz_g=-f_b[:, 2] / earth.G0,
        wind_n=np.zeros((n, 3)),
        segment=segment,
        segment_names=[segment_name(i, s) for i, s in enumerate(segs)],
        on_ground=np.ones(n, dtype=bool),
    )


def _smooth_steps(values: np.ndarray, segment: np.ndarray, segs, dt: float) -> np.ndarray:
    """Per-sample value of each swing segment, blended from the previous one over the first 80 % of the
    segment's settling time (the aircraft is towed onto the next pad; no step in attitude)."""
    out = values[segment].astype(float)
    for i in range(1, len(segs)):
        start = int(np.argmax(segment == i))
        n = max(1, int(0.8 * segs[i].settle_s / dt))
        k = np.arange(min(n, out.size - start))
        w = 0.5 - 0.5 * np.cos(np.pi * k / n)
        out[start:start + k.size] = values[i - 1] + (values[i] - values[i - 1]) * w
    return out


def _cumtrapz(y: np.ndarray, dt: float) -> np.ndarray:
    out = np.zeros_like(y)
    out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1])) * dt
    return out


def q_ni(lat: np.ndarray, lon: np.ndarray, earth_angle: np.ndarray) -> np.ndarray:
    """``q_ni``: inertial to NED, from geodetic position and the Earth's rotation angle since the start."""
    return quat_from_dcm(earth.C_ne(lat, lon) @ earth.C_ei(earth_angle))


def _q_ib_from_q_nb(q_nb, lat, lon, earth_angle):
    return quat_mul(quat_conj(q_ni(lat, lon, earth_angle)), q_nb)


def q_ib_of(truth: Truth) -> np.ndarray:
    """Inertial attitude ``q_ib`` of every truth sample (i = e at the start of the run)."""
    return _q_ib_from_q_nb(truth.q_nb, truth.lat, truth.lon, truth.earth_angle)


class _Bar:
    """Progress of a flight by segment (their durations are not known before they are flown)."""

    def __init__(self, scenario: Scenario):
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.names = [segment_name(i, s) for i, s in enumerate(scenario.segments)]
        self.progress = Progress(TextColumn("[bold]fly[/] {task.description}"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("segments"), TimeElapsedColumn())
        self.progress.start()
        self.task = self.progress.add_task(scenario.name, total=len(self.names))

    def update(self, segment: int, t: float) -> None:
        name = self.names[min(max(segment, 0), len(self.names) - 1)]
        self.progress.update(self.task, completed=max(segment, 0), description=f"{name:<22} t = {t:6.0f} s")

    def close(self) -> None:
        self.progress.stop()


def _progress(enabled: bool, scenario: Scenario):
    return _Bar(scenario) if enabled else None


def fly_scenario(path: str | Path, progress: bool = False) -> FlightResult:
    """Load, validate and fly a scenario file."""
    scenario, aircraft = load_scenario(path)
    return fly(scenario, aircraft, source=str(path), progress=progress)
