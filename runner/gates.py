"""Monte Carlo aggregates and accuracy gates (pure numpy).

``runner.scoring`` re-exports :data:`AGGREGATES`, :class:`GateResult`, :func:`aggregate_runs` and
:func:`evaluate_gates`; the gate rules (:data:`GATE_RULES`, :func:`gate_rule`, :func:`gate_bounds`) and the gate
parser (:func:`parse_gate`) are imported from here.

A gate names a per-run metric and an aggregate over the runs, ``roll_rms_p95_deg`` (the 95th percentile of
``roll_rms_deg``), and a limit.  Which way a bare number points is the metric's (:func:`gate_rule`): an
upper limit where smaller is better (errors, maxima, recovery times, rejected shares), a lower limit where
larger is better (``nees_frac_inside``, the share of time inside the NEES band).  A metric with no better
direction (a signed mean error, ``nees_mean`` whose right value is 3) takes ``{min: x}``, ``{max: x}`` or
both, and so may any other to say it explicitly.  Limits are finite and within what the metric can be; a
value that is not finite (NaN: no data; inf: a recovery that never came) fails every gate.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

AGGREGATES = ("p50", "p95", "max", "min", "mean")

#: metric -> (the direction of a bare limit: 'max' an upper limit, 'min' a lower one, None: give min/max;
#: the smallest and the largest value the metric can take).  Metrics not named here and not matched by
#: :func:`gate_rule`'s suffixes are errors, maxima and times: upper limits, never negative.
GATE_RULES: dict[str, tuple[str | None, float, float]] = {
    "nees_frac_inside": ("min", 0.0, 1.0),  # share of the time inside the 95 % band: larger is better
    "accel_rejected_frac": ("max", 0.0, 1.0),
    "air_rejected_frac": ("max", 0.0, 1.0),
    "nees_mean": (None, 0.0, math.inf),  # 3 is right: too small is as wrong as too large
    "swing_fixed_offset_deg": (None, -math.inf, math.inf),  # signed
}
_UPPER = ("max", 0.0, math.inf)
_SIGNED = (None, -math.inf, math.inf)


def gate_rule(metric: str) -> tuple[str | None, float, float]:
    """``(direction of a bare limit, lowest value, highest value)`` of a metric (:data:`GATE_RULES`)."""
    if metric in GATE_RULES:
        return GATE_RULES[metric]
    return _SIGNED if metric.endswith("_mean_deg") else _UPPER


def _agg(v: np.ndarray, how: str) -> float:
    v = np.asarray(v, dtype=float)
    v = v[~np.isnan(v)]
    if v.size == 0:
        return float("nan")
    if how == "max":
        return float(v.max())
    if how == "min":
        return float(v.min())
    if how == "mean":
        return float(v.mean())
    # +inf (never recovered) must survive a percentile: interpolate on a finite stand-in
    big = np.finfo(float).max
    p = float(np.percentile(np.where(np.isposinf(v), big, np.where(np.isneginf(v), -big, v)), float(how[1:])))
    return p if abs(p) < 1e300 else math.copysign(math.inf, p)


def aggregate_runs(rows: Sequence[Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """Per-run flat metrics (one mapping per seed) -> ``{metric: {p50, p95, max, min, mean, n}}``."""
    if not rows:
        return {}
    keys = [k for k in rows[0] if all(k in r for r in rows)]
    out = {}
    for k in keys:
        v = np.array([float(r[k]) if r[k] is not None else np.nan for r in rows])
        out[k] = {a: _agg(v, a) for a in AGGREGATES}
        out[k]["n"] = int(np.sum(~np.isnan(v)))
    return out


class GateResult(NamedTuple):
    gate: str
    value: float
    limit: float  # the upper limit, or the lower one of a gate without an upper
    passed: bool
    bound: str = ""  # what passes: '<= 0.15', '>= 0.9', '2.5 to 3.5'


def parse_gate(gate: str, metrics: Sequence[str]) -> tuple[str, str]:
    """``roll_rms_p95_deg`` -> (``roll_rms_deg``, ``p95``); ``nees_mean_p50`` -> (``nees_mean``, ``p50``).

    The aggregate is the last token, or the one before a trailing unit token.
    """
    tok = gate.split("_")
    if len(tok) >= 2 and tok[-1] in AGGREGATES and "_".join(tok[:-1]) in metrics:
        return "_".join(tok[:-1]), tok[-1]
    if len(tok) >= 3 and tok[-2] in AGGREGATES:
        metric = "_".join(tok[:-2] + tok[-1:])
        if metric in metrics:
            return metric, tok[-2]
    raise ValueError(
        f"gates: unknown gate {gate!r}; a gate is a metric with an aggregate ({', '.join(AGGREGATES)}) "
        f"before its unit, e.g. 'roll_rms_p95_deg'; metrics: {', '.join(sorted(metrics))}"
    )


def _range_text(lo: float, hi: float) -> str:
    """What passes (or what is allowed): '>= 0', '<= 0.15', '2.5 to 3.5'; '' for the whole real line."""
    if math.isinf(hi):
        return f">= {lo:g}" if math.isfinite(lo) else ""
    return f"<= {hi:g}" if math.isinf(lo) else f"{lo:g} to {hi:g}"


def gate_bounds(gate: str, metric: str, limit) -> tuple[float, float]:
    """``(lo, hi)`` of what passes a gate on ``metric``: a bare number in the metric's direction, or
    ``{min: x}``, ``{max: x}`` or both.  Raises ValueError (``gates: GATE: ...; allowed: ...``)."""
    direction, lo_ok, hi_ok = gate_rule(metric)
    allowed = (f"a number from {lo_ok:g} to {hi_ok:g}" if math.isfinite(lo_ok) and math.isfinite(hi_ok)
               else f"a finite number {_range_text(lo_ok, hi_ok)}".rstrip())
    form = "{min: x}, {max: x} or both"
    if isinstance(limit, Mapping):
        if not limit or set(limit) - {"min", "max"}:
            raise ValueError(f"gates: {gate}: a limit mapping takes the keys min and/or max, got "
                             f"{', '.join(map(repr, limit)) or 'none'}; allowed: {form}")
        given = dict(limit)
    elif direction is None:
        raise ValueError(f"gates: {gate}: {metric} has no better direction, so a bare limit {limit!r} says "
                         f"nothing; allowed: {form}, each {allowed}")
    else:
        given = {direction: limit}
    for key, v in given.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            where = f"{gate}.{key}" if isinstance(limit, Mapping) else gate
            raise ValueError(f"gates: {where}: the limit must be a finite number, got {v!r}; allowed: {allowed}")
        if not lo_ok <= v <= hi_ok:
            raise ValueError(f"gates: {gate}: the limit {v:g} is outside what {metric} can be; allowed: {allowed}")
    lo, hi = float(given.get("min", -math.inf)), float(given.get("max", math.inf))
    if lo > hi:
        raise ValueError(f"gates: {gate}: min {lo:g} is above max {hi:g}; allowed: min <= max")
    return lo, hi


def evaluate_gates(
    rows_or_agg: Sequence[Mapping[str, float]] | Mapping[str, Mapping[str, float]],
    gates: Mapping[str, float | Mapping[str, float]],
) -> list[GateResult]:
    """Evaluate gates on per-run rows (or their :func:`aggregate_runs`).

    ``{'roll_rms_p95_deg': 0.15}`` passes when the 95th percentile over runs of ``roll_rms_deg`` is <= 0.15,
    ``{'nees_frac_inside_p50': 0.9}`` when the median share inside the band is >= 0.9 (:func:`gate_rule`);
    ``{'nees_mean_p50': {'min': 2.5, 'max': 3.5}}`` both.  A value that is not finite fails, whatever the
    limit: NaN (no run had it) and inf (``recover_tilt_max_s``: never recovered).  Raises ValueError naming an
    unknown gate or a limit :func:`gate_bounds` refuses.
    """
    agg = rows_or_agg if isinstance(rows_or_agg, Mapping) else aggregate_runs(rows_or_agg)
    out = []
    for gate, lim in gates.items():
        metric, how = parse_gate(gate, list(agg))
        lo, hi = gate_bounds(gate, metric, lim)
        value = float(agg[metric][how])
        passed = math.isfinite(value) and lo <= value <= hi
        out.append(GateResult(gate, value, hi if math.isfinite(hi) else lo, bool(passed), _range_text(lo, hi)))
    return out
