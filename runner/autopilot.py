"""Closed-loop maneuver autopilot on the F-16's fly-by-wire inputs.

Two layers, both run at ``autopilot.rate_hz`` (the F-16 FCS in JSBSim runs at the simulation rate):

* **Inner loops** turn a roll-rate command ``p_cmd`` (rad/s) and a load-factor command ``nz_cmd`` (g,
  positive pulling) into stick inputs: ``fcs/aileron-cmd-norm`` (the FCS is a roll-rate command
  system, 1.0 = pi rad/s) and ``fcs/elevator-cmd-norm`` (-1 = full aft stick), each with a
  feed-forward term and a PI loop on the measured roll rate and load factor; throttle by a PI on
  true airspeed (0.5 = military power, 1.0 = full afterburner).
* **Maneuvers** are sequences of primitives (roll through an angle, pull through an angle in a
  plane, hold a bank or inverted flight, hold altitude/heading/speed), each producing
  ``(p_cmd, nz_cmd, throttle)`` from the state.  Progress through loops is measured from the
  attitude (the angle of the body x axis in the loop plane), not from Euler angles, so loops and
  vertical lines pass through pitch +-90 deg without singularities.

Pure Python on floats (the ``math`` module): it runs every few simulation steps inside the JSBSim
loop, where numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import dataclasses
import math

from runner.scenario import Aircraft

G0 = 9.80665
TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@dataclasses.dataclass
class APState:
    """What the autopilot sees (SI, rad): attitude, body rates, air data, load factor."""

    t: float
    roll: float
    pitch: float
    heading: float
    p: float
    q: float
    alt: float
    hdot: float
    tas: float
    nz: float  # load factor along -z body, g
    alpha: float

    def axes_n(self) -> tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]:
        """Body x, y, z axes resolved in NED (the columns of C_nb)."""
        cr, sr = math.cos(self.roll), math.sin(self.roll)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        cy, sy = math.cos(self.heading), math.sin(self.heading)
        x = (cy * cp, sy * cp, -sp)
        y = (cy * sp * sr - sy * cr, sy * sp * sr + cy * cr, cp * sr)
        z = (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)
        return x, y, z


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@dataclasses.dataclass
class Command:
    p_cmd: float
    nz_cmd: float
    throttle: float | None = None  # None: hold the target speed
    speedbrake: float = 0.0


class SegmentFailed(Exception):
    """The segment cannot be flown (out of energy, below the floor, past the alpha limit, timed out)."""


class Controller:
    """Inner loops and shared outer-loop laws for one aircraft."""

    def __init__(self, aircraft: Aircraft):
        self.ap = aircraft.autopilot
        self.env = aircraft.envelope
        self.dt = 1.0 / self.ap.rate_hz
        self.p_int = 0.0
        self.g_int = 0.0
        self.v_int = 0.0
        self.throttle_base = 0.45  # speed-loop operating point; reset_refs moves it to the trimmed throttle
        self.p_max = math.radians(self.env.roll_rate_max_deg_s)
        self.p_last: float | None = None
        self.nz_last: float = 1.0
        # targets shared across segments: altitude, heading, speed to hold between maneuvers
        self.alt_ref = 0.0
        self.heading_ref = 0.0
        self.tas_ref = 0.0

    # ---- outer-loop laws -------------------------------------------------------------------
    def bank_to(self, s: APState, roll_cmd: float) -> float:
        """Roll-rate command that brings the bank angle to ``roll_cmd`` (valid away from pitch +-90)."""
        return self.ap.bank_gain_per_s * wrap_pi(roll_cmd - s.roll)

    def gamma(self, s: APState) -> float:
        """Flight-path angle (rad) from the vertical speed and the airspeed."""
        return math.asin(max(-1.0, min(1.0, s.hdot / max(s.tas, 1.0))))

    def gamma_for_alt(self, s: APState, alt_cmd: float) -> float:
        """Flight-path angle that closes the altitude error: a first-order vertical-speed law, limited."""
        lim = s.tas * math.sin(math.radians(self.ap.max_climb_angle_deg))
        vs = max(-lim, min(lim, self.ap.altitude_gain_per_s * (alt_cmd - s.alt)))
        return math.asin(vs / max(s.tas, 1.0))

    def vertical_load(self, s: APState, gamma_cmd: float) -> float:
        """Vertical component of the load factor (g) that tracks the flight-path angle ``gamma_cmd``."""
        corr = self.ap.gamma_gain_per_s * (gamma_cmd - self.gamma(s)) * s.tas / G0
        return math.cos(gamma_cmd) + max(-2.0, min(2.0, corr))

    def level_nz(self, s: APState, alt_cmd: float | None = None, gamma_cmd: float = 0.0) -> float:
        """Load factor that holds altitude ``alt_cmd`` (or the flight-path angle ``gamma_cmd``) at the bank."""
        if alt_cmd is not None:
            gamma_cmd = self.gamma_for_alt(s, alt_cmd)
        vertical = self.vertical_load(s, gamma_cmd)
        c = math.cos(s.roll)
        if abs(c) < 0.2:
            return vertical * 0.2 * math.copysign(1.0, c)
        return vertical / c

    def heading_bank(self, s: APState, heading_cmd: float) -> float:
        lim = math.radians(self.ap.max_cruise_bank_deg)
        return max(-lim, min(lim, self.ap.heading_gain * wrap_pi(heading_cmd - s.heading)))

    def plane_roll_rate(self, s: APState, normal_n) -> float:
        """Roll-rate command that keeps the body y axis along ``normal_n`` (loop-plane keeping)."""
        x, y, _ = s.axes_n()
        err = _dot(_cross(y, normal_n), x)  # = -(roll away from the plane), small-angle
        # and bank the lift back towards the plane when the nose has left it (like heading -> bank)
        return self.ap.bank_gain_per_s * (err - 2.0 * _dot(x, normal_n))

    # ---- inner loops -----------------------------------------------------------------------
    def sticks(self, s: APState, cmd: Command) -> tuple[float, float, float, float]:
        """(aileron, elevator, throttle, speedbrake) normalized stick commands."""
        ap, dt = self.ap, self.dt
        p_cmd = max(-self.p_max, min(self.p_max, cmd.p_cmd))
        nz_cmd = max(self.env.g_min, min(self.env.g_max, cmd.nz_cmd))
        # onset limits: commands slew, as a pilot's hands do, so segment switches give no g steps
        dp = math.radians(ap.roll_accel_deg_s2) * dt
        dg = ap.g_onset_g_per_s * dt
        if self.p_last is not None:
            p_cmd = max(self.p_last - dp, min(self.p_last + dp, p_cmd))
            nz_cmd = max(self.nz_last - dg, min(self.nz_last + dg, nz_cmd))
        self.p_last, self.nz_last = p_cmd, nz_cmd
        e_p = p_cmd - s.p
        ail = p_cmd / math.pi + ap.roll_rate_kp * e_p + self.p_int
        if -1.0 < ail < 1.0:
            self.p_int += ap.roll_rate_ki * e_p * dt
            self.p_int = max(-0.3, min(0.3, self.p_int))
        ail = max(-1.0, min(1.0, ail))
        e_g = nz_cmd - s.nz
        elev = -(ap.g_ff * (nz_cmd - 1.0) + ap.g_kp * e_g + self.g_int)
        if -1.0 < elev < 0.44:
            self.g_int += ap.g_ki * e_g * dt * 0.1
            self.g_int = max(-0.6, min(0.6, self.g_int))
        elev = max(-1.0, min(0.44, elev))
        if cmd.throttle is None:
            e_v = self.tas_ref - s.tas
            thr = self.throttle_base + ap.speed_kp_per_mps * e_v + self.v_int
            if 0.0 < thr < 1.0:
                self.v_int += ap.speed_ki_per_m * e_v * dt
                self.v_int = max(-0.5, min(0.6, self.v_int))
            thr = max(0.0, min(1.0, thr))
        else:
            thr = cmd.throttle
        return ail, elev, thr, cmd.speedbrake

    def check_envelope(self, s: APState) -> None:
        env = self.env
        if s.alt < env.floor_alt_m:
            raise SegmentFailed(f"altitude {past(s.alt, env.floor_alt_m)} m is below the floor altitude "
                                f"{env.floor_alt_m:g} m")
        if s.tas < env.min_tas_mps:
            raise SegmentFailed(f"out of energy: true airspeed {past(s.tas, env.min_tas_mps)} m/s below "
                                f"{env.min_tas_mps:g} m/s")
        alpha = math.degrees(s.alpha)
        if alpha > env.alpha_max_deg:
            raise SegmentFailed(f"angle of attack {past(alpha, env.alpha_max_deg, 1)} deg past the "
                                f"{env.alpha_max_deg:g} deg limit")


def past(value: float, limit: float, least: int = 0) -> str:
    """``value`` with the fewest decimals (``least`` to 6) that do not read as ``limit`` shown as ``{limit:g}``:
    999.96 m against a 1000 m floor is '999.96', not '1000'."""
    for nd in range(least, 7):
        if round(value, nd) != round(limit, nd):
            return f"{value:.{nd}f}"
    return f"{value:.6g}"


# ------------------------------------------------------------------------------------------------
# primitives: each returns a Command or None when finished
class Primitive:
    def start(self, s: APState, c: Controller) -> None:  # pragma: no cover - trivial default
        pass

    def step(self, s: APState, c: Controller) -> Command | None:
        raise NotImplementedError


class Hold(Primitive):
    """Hold bank (default wings level), altitude and speed for a time."""

    def __init__(self, duration: float, roll: float = 0.0, throttle: float | None = None):
        self.duration, self.roll, self.throttle = duration, roll, throttle

    def start(self, s, c):
        self.t0 = s.t

    def step(self, s, c):
        if s.t - self.t0 >= self.duration:
            return None
        return Command(c.bank_to(s, self.roll), c.level_nz(s, c.alt_ref), self.throttle)


class Cruise(Primitive):
    """Hold altitude, heading and speed for a time."""

    def __init__(self, duration: float, alt=None, heading=None, tas=None):
        self.duration, self.alt, self.heading, self.tas = duration, alt, heading, tas

    def start(self, s, c):
        self.t0 = s.t
        if self.alt is not None:
            c.alt_ref = self.alt
        if self.heading is not None:
            c.heading_ref = self.heading
        if self.tas is not None:
            c.tas_ref = self.tas

    def step(self, s, c):
        if s.t - self.t0 >= self.duration:
            return None
        roll = c.heading_bank(s, c.heading_ref)
        return Command(c.bank_to(s, roll), c.level_nz(s, c.alt_ref))


class Recover(Primitive):
    """Return to wings-level flight after a maneuver: done once bank, climb and rates are small."""

    def __init__(self, timeout: float = 60.0):
        self.timeout = timeout

    def start(self, s, c):
        self.t0 = s.t

    def step(self, s, c):
        gamma = c.gamma(s)
        if abs(wrap_pi(s.roll)) < math.radians(3) and abs(gamma) < math.radians(3) and abs(s.p) < 0.05:
            c.alt_ref = s.alt
            c.heading_ref = s.heading
            return None
        if s.t - self.t0 > self.timeout:
            raise SegmentFailed("could not recover to wings-level flight")
        if abs(s.pitch) > math.radians(60):
            return Command(0.0, 2.5, 1.0)
        nz = c.level_nz(s, None, 0.0)
        if abs(wrap_pi(s.roll)) > math.radians(15) and abs(wrap_pi(s.roll)) < math.radians(165):
            nz = max(0.5, nz)  # no push while banked: it would turn the aircraft back
        return Command(c.bank_to(s, 0.0), nz)


class Roll(Primitive):
    """Roll through ``angle`` (rad, signed: positive right) at ``rate`` with a path-keeping load factor.

    ``extra_g`` adds a constant pull (a barrel roll); ``hold_alt`` trims the load for the altitude.
    """

    def __init__(self, angle: float, rate: float, extra_g: float | None = None, hold_alt: bool = False):
        self.angle, self.rate, self.extra_g, self.hold_alt = angle, rate, extra_g, hold_alt

    def start(self, s, c):
        self.done = 0.0
        self.last_p = s.p

    def step(self, s, c):
        self.done += 0.5 * (s.p + self.last_p) * c.dt
        self.last_p = s.p
        sign = 1.0 if self.angle >= 0 else -1.0
        remaining = abs(self.angle) - sign * self.done
        if remaining < math.radians(1.0):
            return None
        p_cmd = sign * min(self.rate, max(0.05, c.ap.bank_gain_per_s * 1.5 * remaining))
        nz = math.cos(s.pitch) * math.cos(s.roll)
        if self.extra_g is not None:
            # barrel roll: a constant pull on top of the gravity-cancelling load traces a closed helix
            nz += self.extra_g
        elif self.hold_alt:
            corr = c.vertical_load(s, c.gamma_for_alt(s, c.alt_ref)) - math.cos(s.pitch)
            nz += math.cos(s.roll) * max(-0.5, min(0.5, corr))
        return Command(p_cmd, nz, 1.0 if self.extra_g is not None else None)


class Pull(Primitive):
    """Pull at ``g`` through ``angle`` (rad) of body-x rotation in the plane held at the start."""

    def __init__(self, angle: float, g: float, throttle: float = 1.0, plane: list | None = None):
        self.angle, self.g, self.throttle = angle, g, throttle
        self.plane = plane  # shared by the primitives of one figure: the first one fixes the vertical plane

    def start(self, s, c):
        x, y, z = s.axes_n()
        self.normal = shared_normal(self.plane, s)
        # in-plane basis: e1 along the nose, e2 the pull direction (body up, projected into the plane)
        up = (-z[0], -z[1], -z[2])
        k = _dot(up, self.normal)
        e2 = (up[0] - k * self.normal[0], up[1] - k * self.normal[1], up[2] - k * self.normal[2])
        m = math.sqrt(_dot(e2, e2))
        self.e1 = x
        self.e2 = (e2[0] / m, e2[1] / m, e2[2] / m)
        self.prev = 0.0
        self.total = 0.0

    def step(self, s, c):
        x, _, _ = s.axes_n()
        a = math.atan2(_dot(x, self.e2), _dot(x, self.e1))
        self.total += wrap_pi(a - self.prev)
        self.prev = a
        remaining = self.angle - self.total
        if remaining < math.radians(1.0):
            return None
        g = self.g if remaining > math.radians(15) else max(1.5, self.g * remaining / math.radians(15))
        return Command(c.plane_roll_rate(s, self.normal), g, self.throttle)


class PullTo(Pull):
    """Pull at ``g`` in the vertical plane until the nose is ``target`` (rad) from the horizontal.

    The angle is measured in the plane from the horizontal direction of the nose at the start, positive
    in the pull direction (so from upright level flight 90 deg is straight up and 180 deg inverted level,
    from a dive at -45 deg a target of 0 is the pull-out).  Figures built of several pulls (the Cuban
    eight) end where they should however long the rolls between them took.
    """

    def __init__(self, target: float, g: float, throttle: float = 1.0, plane: list | None = None):
        super().__init__(0.0, g, throttle, plane)
        self.target = target

    def start(self, s, c):
        super().start(s, c)
        x = s.axes_n()[0]
        h = math.hypot(x[0], x[1])
        h0 = (x[0] / h, x[1] / h, 0.0)
        up = (0.0, 0.0, -1.0) if self.e2[2] <= 0.0 else (0.0, 0.0, 1.0)  # world up, or down when inverted
        self.angle = self.target - math.atan2(_dot(x, up), _dot(x, h0))


def vertical_plane_normal(x, y):
    """Unit normal of the vertical plane that contains the nose ``x`` (NED), on the side of the wing ``y``.

    Loop-type figures are flown in a vertical plane even when they start with a little bank; near the
    vertical (nose within ~12 deg of up or down) the plane is taken from the wing instead.
    """
    n = (x[1], -x[0], 0.0)  # x cross down
    m = math.hypot(n[0], n[1])
    if m < 0.2:
        return y
    n = (n[0] / m, n[1] / m, 0.0)
    return n if _dot(n, y) >= 0.0 else (-n[0], -n[1], 0.0)


def shared_normal(plane: list | None, s: APState):
    """The figure's vertical plane (fixed by the first primitive that asks), signed to the current wing."""
    x, y, _ = s.axes_n()
    if plane is None:
        return vertical_plane_normal(x, y)
    if not plane:
        plane.append(vertical_plane_normal(x, y))
    n = plane[0]
    return n if _dot(n, y) >= 0.0 else (-n[0], -n[1], -n[2])


class CapturePlane(Primitive):
    """Fix a figure's vertical plane at the figure's entry (before any roll can yaw the aircraft)."""

    def __init__(self, plane: list):
        self.plane = plane

    def step(self, s, c):
        shared_normal(self.plane, s)
        return None


class PitchTo(Primitive):
    """Pull at ``g`` in the (figure's) vertical plane until the pitch angle reaches ``pitch`` (rad)."""

    def __init__(self, pitch: float, g: float, plane: list | None = None):
        self.pitch, self.g, self.plane = pitch, g, plane

    def start(self, s, c):
        self.normal = shared_normal(self.plane, s)

    def step(self, s, c):
        if s.pitch >= self.pitch - math.radians(1.0):
            return None
        return Command(c.plane_roll_rate(s, self.normal), self.g, 1.0)


class HoldLine(Primitive):
    """Hold the current flight line (no pitch rate) for a time: zero-lift-rate along the path."""

    def __init__(self, duration: float, plane: list | None = None):
        self.duration, self.plane = duration, plane

    def start(self, s, c):
        self.t0 = s.t
        self.normal = shared_normal(self.plane, s)
        self.pitch0 = s.pitch

    def step(self, s, c):
        if s.t - self.t0 >= self.duration:
            return None
        nz = math.cos(s.pitch) * math.cos(s.roll) + 2.0 * (self.pitch0 - s.pitch) * s.tas / G0
        return Command(c.plane_roll_rate(s, self.normal), nz, 1.0)


class HoldInverted(Primitive):
    """Inverted level flight for a time."""

    def __init__(self, duration: float):
        self.duration = duration

    def start(self, s, c):
        self.t0 = s.t

    def step(self, s, c):
        if s.t - self.t0 >= self.duration:
            return None
        return Command(c.bank_to(s, math.pi), c.level_nz(s, c.alt_ref), None)


class Turn(Primitive):
    """Level or climbing turn at a bank (or a load factor) for a time or a heading change."""

    def __init__(self, sign: float, bank=None, g=None, duration=None, heading_change=None, gamma=None, g_end=None):
        self.sign, self.bank, self.g, self.duration, self.dpsi = sign, bank, g, duration, heading_change
        self.gamma, self.g_end = gamma, g_end

    def start(self, s, c):
        self.t0 = s.t
        self.turned = 0.0
        self.last_psi = s.heading

    def _g_now(self, s):
        if self.g_end is None:
            return self.g
        f = min(1.0, (s.t - self.t0) / self.duration)
        return self.g + (self.g_end - self.g) * f

    def step(self, s, c):
        # heading turned in the commanded direction (a wobble the other way counts against it)
        self.turned += self.sign * wrap_pi(s.heading - self.last_psi)
        self.last_psi = s.heading
        if self.duration is not None and s.t - self.t0 >= self.duration:
            return None
        # lead the roll-out: a first-order roll-out at the bank gain still turns rate / gain
        turn_rate = G0 * math.tan(min(abs(s.roll), 1.4)) / max(s.tas, 1.0)
        lead = turn_rate / c.ap.bank_gain_per_s
        if self.dpsi is not None and self.turned >= self.dpsi - lead:
            c.heading_ref = s.heading
            return None
        if self.g is not None:
            g = self._g_now(s)
            # bank for level flight at this load factor, trimmed by the altitude error
            vertical = c.vertical_load(s, c.gamma_for_alt(s, c.alt_ref))
            cos_bank = max(0.05, min(0.99, vertical / g))
            bank = self.sign * math.acos(cos_bank)
            throttle = 1.0 if self.g_end is not None else None
            return Command(c.bank_to(s, bank), g, throttle)
        bank = self.sign * self.bank
        if self.gamma is None:
            nz = c.level_nz(s, c.alt_ref)
        else:
            nz = c.level_nz(s, None, self.gamma)
        # never push in a turn: negative g at bank reverses the turn (a pilot eases off, no more)
        return Command(c.bank_to(s, bank), max(0.5, nz), None)


class SpeedTo(Primitive):
    def __init__(self, tas: float, timeout: float):
        self.tas, self.timeout = tas, timeout

    def start(self, s, c):
        self.t0 = s.t
        self.faster = self.tas > s.tas

    def step(self, s, c):
        if (s.tas >= self.tas) if self.faster else (s.tas <= self.tas):
            c.tas_ref = self.tas
            return None
        if s.t - self.t0 > self.timeout:
            raise SegmentFailed(f"did not reach {self.tas:.0f} m/s within {self.timeout:.0f} s (at {s.tas:.0f} m/s)")
        roll = c.heading_bank(s, c.heading_ref)
        return Command(
            c.bank_to(s, roll), c.level_nz(s, c.alt_ref), 1.0 if self.faster else 0.0, 0.0 if self.faster else 1.0
        )


# ------------------------------------------------------------------------------------------------
def primitives_for(seg, c: Controller) -> list[Primitive]:
    """The sequence of primitives that flies one scenario segment."""
    r = math.radians
    side = 1.0 if getattr(seg, "direction", "right") == "right" else -1.0
    t = seg.type
    if t == "cruise":
        return [Cruise(seg.duration_s, seg.alt_m, None if seg.heading_deg is None else r(seg.heading_deg), seg.tas_mps)]
    if t == "level_turn":
        return [
            Turn(
                side,
                bank=None if seg.bank_deg is None else r(seg.bank_deg),
                g=seg.g,
                duration=seg.duration_s,
                heading_change=None if seg.heading_change_deg is None else r(seg.heading_change_deg),
            ),
            Recover(),
        ]
    if t == "climbing_turn":
        return [
            Turn(
                side,
                bank=r(seg.bank_deg),
                duration=seg.duration_s,
                gamma=r(seg.climb_angle_deg),
                heading_change=None if seg.heading_change_deg is None else r(seg.heading_change_deg),
            ),
            Recover(),
        ]
    if t == "wind_up_turn":
        return [Turn(side, g=seg.g_start, g_end=seg.g_end, duration=seg.duration_s), Recover()]
    if t == "speed_change":
        return [SpeedTo(seg.tas_mps, seg.timeout_s)]
    if t == "aileron_roll":
        return [Roll(side * TWO_PI * seg.rolls, r(seg.rate_deg_s), hold_alt=True), Recover()]
    if t == "hesitation_roll":
        step = TWO_PI / seg.points
        n = int(round(seg.rolls * seg.points))
        prims: list[Primitive] = []
        for k in range(n):
            prims.append(Roll(side * step, r(seg.rate_deg_s), hold_alt=True))
            prims.append(Hold(seg.pause_s, roll=wrap_pi(side * step * (k + 1))))
        return prims + [Recover()]
    if t == "inverted":
        return [
            Roll(side * math.pi, r(seg.rate_deg_s), hold_alt=True),
            HoldInverted(seg.hold_s),
            Roll(side * math.pi, r(seg.rate_deg_s), hold_alt=True),
            Recover(),
        ]
    plane: list = []  # loop-type figures are flown in the vertical plane of their entry
    if t == "loop":
        return [Pull(TWO_PI, seg.g), Recover()]
    if t == "immelmann":
        return [PullTo(math.pi, seg.g, plane=plane), Roll(math.pi, r(seg.rate_deg_s)), Recover()]
    if t == "split_s":
        # power back for the half loop down, as a pilot would, or the dive ends far above the entry speed
        return [CapturePlane(plane), Roll(math.pi, r(seg.rate_deg_s), hold_alt=True),
                PullTo(math.pi, seg.g, throttle=0.2, plane=plane), Recover()]
    if t == "cuban_eight":
        rate = r(seg.rate_deg_s)
        return [
            PullTo(r(225), seg.g, plane=plane),
            Roll(math.pi, rate),
            PullTo(r(225), seg.g, plane=plane),
            Roll(math.pi, rate),
            PullTo(0.0, seg.g, plane=plane),
            Recover(),
        ]
    if t == "barrel_roll":
        return [Roll(side * TWO_PI * seg.rolls, r(seg.rate_deg_s), extra_g=seg.g - 1.0), Recover()]
    if t == "vertical_climb":
        return [
            PitchTo(r(seg.pitch_deg), seg.g, plane=plane),
            HoldLine(seg.hold_s, plane=plane),
            Pull(r(180 - seg.pitch_deg), seg.g),
            Roll(math.pi, r(seg.rate_deg_s)),
            Recover(),
        ]
    raise ValueError(f"no autopilot for segment type {t!r}")


def expected_duration(seg) -> float:
    """A generous upper bound on how long a segment can take (its timeout)."""
    t = seg.type
    if t == "cruise":
        return seg.duration_s + 5
    if t in ("level_turn", "climbing_turn"):
        return (seg.duration_s or seg.heading_change_deg / 3.0) * 2 + 120
    if t == "wind_up_turn":
        return seg.duration_s + 120
    if t == "speed_change":
        return seg.timeout_s + 5
    if t in ("aileron_roll", "barrel_roll"):
        return 360 * seg.rolls / seg.rate_deg_s * 3 + 120
    if t == "hesitation_roll":
        return (360 * seg.rolls / seg.rate_deg_s + seg.points * seg.rolls * seg.pause_s) * 3 + 120
    if t == "inverted":
        return seg.hold_s + 180
    return 300.0


class ManeuverAutopilot:
    """Flies a list of segments in order; ``step`` returns sticks, ``segment`` the current index."""

    def __init__(self, segments, aircraft: Aircraft):
        self.c = Controller(aircraft)
        self.segments = list(segments)
        self.segment = -1
        self.queue: list[Primitive] = []
        self.current: Primitive | None = None
        self.finished = False
        self.seg_t0 = 0.0

    def reset_refs(self, s: APState, trim_throttle: float | None = None) -> None:
        """Take over from the trim: hold its altitude, heading and speed.

        With ``trim_throttle`` the transfer is bumpless: the speed loop starts at the trimmed throttle, so
        the first seconds are as steady as the trim (a 0.45 operating point against a 0.38 trim gave the
        F-16 1.3 m/s^2 of unrequested acceleration at t = 0, which an AHRS aligning in flight then has
        to sort out from tilt).
        """
        self.c.alt_ref, self.c.heading_ref, self.c.tas_ref = s.alt, s.heading, s.tas
        if trim_throttle is not None:
            self.c.throttle_base = trim_throttle

    def _next_segment(self, s: APState) -> None:
        self.segment += 1
        if self.segment >= len(self.segments):
            self.finished = True
            return
        self.queue = primitives_for(self.segments[self.segment], self.c)
        self.seg_t0 = s.t
        self.current = None

    def step(self, s: APState) -> tuple[float, float, float, float]:
        c = self.c
        if self.segment < 0:
            self._next_segment(s)
        while not self.finished:
            if self.current is None:
                if not self.queue:
                    self._next_segment(s)
                    continue
                self.current = self.queue.pop(0)
                c.p_int = 0.0  # each primitive starts its roll loop afresh (no wind-up carried over)
                self.current.start(s, c)
            cmd = self.current.step(s, c)
            if cmd is not None:
                break
            self.current = None
        if self.finished:
            cmd = Command(c.bank_to(s, 0.0), c.level_nz(s, c.alt_ref))
        else:
            c.check_envelope(s)
            if s.t - self.seg_t0 > expected_duration(self.segments[self.segment]):
                raise SegmentFailed(f"did not complete within {expected_duration(self.segments[self.segment]):.0f} s")
        return c.sticks(s, cmd)
