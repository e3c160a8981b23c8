"""The columns of the Monte Carlo tables: one choice for the console's and the report's "over N runs"."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from runner.gates import parse_gate

#: the per-run metrics of the Monte Carlo tables (console and report), most important first, with their
#: console labels: the first five always, the gated metrics next, then the rest when the runs carry them
RUNS_TABLE_COLUMNS = (
    ("roll_rms_deg", "roll RMS"),
    ("pitch_rms_deg", "pitch RMS"),
    ("heading_rms_deg", "hdg RMS"),
    ("tilt_rms_deg", "tilt RMS"),
    ("heading_eps_rms_deg", "eps_D RMS"),
    ("roll_max_deg", "roll max"),
    ("pitch_max_deg", "pitch max"),
    ("heading_max_deg", "hdg max"),
    ("nees_mean", "NEES"),
    ("nees_frac_inside", "NEES in"),
    ("accel_rejected_frac", "acc rej"),
    ("air_rejected_frac", "air rej"),
    ("swing_max_relative_deg", "swing"),
)


def runs_table_columns(rows: Sequence[Mapping[str, Any]], gates: Sequence[Any] = (),
                       rest: bool = True) -> list[tuple[str, str]]:
    """``(metric, label)`` of the Monte Carlo tables, in order: the five main accuracy metrics, every gated
    metric (``gates``: gate names or :class:`runner.scoring.GateResult`), then the other
    :data:`RUNS_TABLE_COLUMNS` that some run carries as a number (no air-data share for ``paper9_sf``).
    ``rows`` are flat metric dicts.  The console and the report show the same columns (the console the
    first ones that fit its width, never fewer than ``rest=False`` gives: the main and the gated)."""
    def carried(k: str) -> bool:
        return any(isinstance(r.get(k), (int, float)) and not math.isnan(r.get(k)) for r in rows)

    have = set().union(*(r.keys() for r in rows)) if rows else set()
    cols = [(k, lab) for k, lab in RUNS_TABLE_COLUMNS[:5] if k in have]
    for g in gates:
        k = parse_gate(getattr(g, "gate", g), sorted(have))[0]
        if k not in dict(cols):
            cols.append((k, dict(RUNS_TABLE_COLUMNS).get(k, k.removesuffix("_deg").replace("_", " "))))
    if not rest:
        return cols
    cols += [(k, lab) for k, lab in RUNS_TABLE_COLUMNS[5:] if k in have and k not in dict(cols) and carried(k)]
    return cols
