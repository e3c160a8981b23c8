"""The load factor a segment asked for against the one flown, and a warning where they differ.

The maneuver autopilot commands the requested g through onset limits and a PI loop on the measured load
factor, and the F-16's fly-by-wire has its own pitch-rate limit, so the g flown is not always the one
asked: a wind-up turn's g may not be reached before its time is up, a pull's g overshoots.  ``fly`` and
``run`` record per segment (``flight.json``, ``metrics.json``: ``segment_loads``) the g asked, the g held
(the highest mean of ``nz`` over :data:`HOLD_S`, what the maneuver flew) and the instantaneous peak, and warn,
one line per segment, where the g held falls short of the request by more than :data:`G_TOLERANCE` or
exceeds it by more than :data:`G_OVERSHOOT`.  The peak alone
would warn on a transient: demo's 3-g barrel roll peaks at 3.62 g for a moment as the roll ends.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: how far (a fraction of the requested g) the g held may fall short of it before ``fly`` and ``run`` warn:
#: beyond what the autopilot and the fly-by-wire normally leave on the shipped sorties (docs/scenarios.md,
#: "Load factor"; the largest shortfall there is 13 %, a 5.5-g vertical climb)
G_TOLERANCE = 0.15
#: how far the g held may exceed the request before they warn: a segment's samples include its recovery to
#: level flight, which can pull harder than the figure's own g (flight 1's 2.5-g barrel roll holds 3.3 g as it
#: recovers), so only a pull half again the request is taken for a segment not flown as asked
G_OVERSHOOT = 0.5
#: the time over which the load factor is averaged for the g a segment held (s)
HOLD_S = 1.0


@dataclasses.dataclass(frozen=True)
class SegmentLoad:
    """One segment that asks for a load factor: what it asked (g), the highest ``HOLD_S`` mean of ``nz`` flown
    in it and its instantaneous peak (g)."""

    index: int
    name: str
    requested_g: float
    held_g: float
    peak_g: float

    @property
    def miss(self) -> float:
        """Relative miss of the g held, signed: -0.13 is 13 % short of the request."""
        return self.held_g / self.requested_g - 1.0

    def to_dict(self) -> dict:
        return {"index": self.index, "name": self.name, "requested_g": self.requested_g,
                "held_g": round(self.held_g, 4), "peak_g": round(self.peak_g, 4), "missed": self.missed}

    @property
    def missed(self) -> bool:
        """The g held falls short of the request by more than :data:`G_TOLERANCE` or exceeds it by more than
        :data:`G_OVERSHOOT`."""
        return not (-G_TOLERANCE <= self.miss <= G_OVERSHOOT)  # a NaN g held (no finite nz) is missed too


def requested_g(seg) -> float | None:
    """The load factor a segment asks for: its ``g`` (a loop-type figure, a barrel roll, a level turn by g),
    the larger end of a wind-up turn; None for a segment that asks for none (a bank angle, a roll rate)."""
    if seg.type == "wind_up_turn":
        return float(max(seg.g_start, seg.g_end))
    g = getattr(seg, "g", None)
    return None if g is None else float(g)


def held_load(t_s: np.ndarray, nz: np.ndarray, hold_s: float = HOLD_S) -> float:
    """The highest mean of ``nz`` over any ``hold_s`` of the samples: a time-weighted running mean (sample
    ``k`` stands for ``(t[k-1], t[k]]``), so it does not depend on the sample rate; a record shorter than
    ``hold_s`` is averaged whole.  A window that holds a NaN sample does not count; NaN when none is left
    (:attr:`SegmentLoad.missed` then says so)."""
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(nz, dtype=float)
    if t.size < 2:
        return float(x[0]) if x.size else float("nan")
    dt = np.diff(t)
    bad = ~np.isfinite(x[1:])
    area = np.concatenate([[0.0], np.cumsum(np.where(bad, 0.0, x[1:]) * dt)])  # step integral of nz
    n_bad = np.concatenate([[0], np.cumsum(bad)])
    if t[-1] - t[0] <= hold_s:
        i, j = np.array([0]), np.array([t.size - 1])
    else:
        j = np.searchsorted(t, t + hold_s * (1.0 - 1e-9), side="left")  # the first sample hold_s or more later
        i = np.flatnonzero(j < t.size)
        j = j[i]
    ok = (n_bad[j] == n_bad[i]) & (t[j] > t[i])
    if not ok.any():
        return float("nan")
    return float(np.max((area[j[ok]] - area[i[ok]]) / (t[j[ok]] - t[i[ok]])))


def segment_loads(truth, segments) -> list[SegmentLoad]:
    """Per segment that asks for a load factor: the request, the g held (:func:`held_load`) and the peak of
    ``truth.nz_g`` over its samples."""
    seg = np.asarray(truth.segment)
    nz = np.asarray(truth.nz_g, dtype=float)
    t = np.asarray(truth.t_s, dtype=float)
    out = []
    for i, s in enumerate(segments):
        want = requested_g(s)
        mine = seg == i
        if want is None or not mine.any():
            continue
        out.append(SegmentLoad(i, truth.segment_names[i], want, held_load(t[mine], nz[mine]),
                               float(np.nanmax(nz[mine]))))
    return out


def load_warnings(loads: list[SegmentLoad]) -> list[str]:
    """One line per segment whose g held misses its request (:attr:`SegmentLoad.missed`)."""
    return [f"segment {x.index} ({x.name}) asked for {x.requested_g:g} g and held {x.held_g:.2f} g for "
            f"{HOLD_S:g} s ({100 * x.miss:+.1f} %; allowed {-100 * G_TOLERANCE:g} % to {100 * G_OVERSHOOT:+g} %; "
            "docs/scenarios.md, 'Load factor')" for x in loads if x.missed]
