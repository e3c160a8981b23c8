"""The load factor a segment asked for against the one flown (its peak), and a warning where they differ.

The maneuver autopilot commands the requested g through onset limits and a PI loop on the measured load
factor, and the F-16's fly-by-wire has its own pitch-rate limit, so the peak flown is not always the one
asked: a wind-up turn's g may not be reached before its time is up, a pull's g overshoots.  ``fly`` and
``run`` record both per segment (``flight.json``, ``metrics.json``: ``segment_loads``) and warn, one line per
segment, where the peak misses the request by more than :data:`G_TOLERANCE`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: how far (a fraction of the requested g) the peak load factor may miss it before ``fly`` and ``run`` warn
G_TOLERANCE = 0.10


@dataclasses.dataclass(frozen=True)
class SegmentLoad:
    """One segment that asks for a load factor: what it asked (g) and the peak ``nz`` flown in it (g)."""

    index: int
    name: str
    requested_g: float
    peak_g: float

    @property
    def miss(self) -> float:
        """Relative miss of the peak, signed: -0.13 is 13 % short of the request."""
        return self.peak_g / self.requested_g - 1.0

    def to_dict(self) -> dict:
        return {"index": self.index, "name": self.name, "requested_g": self.requested_g,
                "peak_g": round(self.peak_g, 4), "missed": abs(self.miss) > G_TOLERANCE}


def requested_g(seg) -> float | None:
    """The load factor a segment asks for: its ``g`` (a loop-type figure, a barrel roll, a level turn by g),
    the larger end of a wind-up turn; None for a segment that asks for none (a bank angle, a roll rate)."""
    if seg.type == "wind_up_turn":
        return float(max(seg.g_start, seg.g_end))
    g = getattr(seg, "g", None)
    return None if g is None else float(g)


def segment_loads(truth, segments) -> list[SegmentLoad]:
    """Per segment that asks for a load factor: the request and the peak of ``truth.nz_g`` over its samples."""
    seg = np.asarray(truth.segment)
    nz = np.asarray(truth.nz_g, dtype=float)
    out = []
    for i, s in enumerate(segments):
        want = requested_g(s)
        flown = nz[seg == i]
        if want is None or flown.size == 0:
            continue
        out.append(SegmentLoad(i, truth.segment_names[i], want, float(np.nanmax(flown))))
    return out


def load_warnings(loads: list[SegmentLoad]) -> list[str]:
    """One line per segment whose peak load factor misses its request by more than :data:`G_TOLERANCE`."""
    return [f"segment {x.index} ({x.name}) asked for {x.requested_g:g} g and peaked at {x.peak_g:.2f} g "
            f"({100 * x.miss:+.0f} %, more than {100 * G_TOLERANCE:.0f} % off; docs/scenarios.md, 'Load factor')"
            for x in loads if abs(x.miss) > G_TOLERANCE]
