"""Self-contained HTML report of a scored run (matplotlib Agg PNGs embedded as base64).

The paper's views: attitude truth vs estimate per axis over the flight (its figures 2/4/6), errors per
axis with +-3 sigma bands (figures 3/5/7), a zoom on the 45 s window with the most roll-rate activity
(figure 8), a table-4 style accuracy table next to the paper's own numbers, a per-segment table with
recovery times, NEES consistency, and optionally the table-3 calibration table, the Monte Carlo
distribution of per-run RMS against the gates, and a peer / ablation comparison table.

Use :func:`render_html` for the page as a string and :func:`write_report` to write it (atomically,
never over an existing file unless asked).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import math
import os
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ahrs.estimate import campaign_warning  # noqa: E402
from runner.calibration_table import calibration_rows  # noqa: E402
from runner.consistency import scatter_summary  # noqa: E402
from runner.gates import parse_gate  # noqa: E402
from runner.mc_table import runs_table_columns  # noqa: E402
from runner.output_files import chmod_default  # noqa: E402
from runner.scoring import (  # noqa: E402
    DEG,
    ErrorSeries,
    GateResult,
    RunScore,
    aggregate_runs,
    largest_maneuver_window,
)

__all__ = [
    "PAPER_TABLE4",
    "calibration_rows",
    "fig_attitude",
    "fig_errors",
    "fig_monte_carlo",
    "fig_zoom",
    "render_html",
    "write_report",
]

# The paper's table 4: RMS (deg) of roll, pitch, heading against the INS, 1 Hz recorder.
PAPER_TABLE4 = {
    "paper flight 1": (0.68, 0.58, 0.61),
    "paper flight 2": (0.79, 0.68, 0.52),
    "paper flight 3": (0.72, 0.42, 1.30),
}
EULER_AXES = (("roll", "Roll"), ("pitch", "Pitch"), ("heading", "Heading"))
TRUTH_COLOR, EST_COLOR, ERR_COLOR, BAND_COLOR = "#1f3b73", "#e8731c", "#b0203a", "#9bb7d4"
MAX_POINTS = 6000  # per curve; errors are min/max-decimated so spikes survive


# --------------------------------------------------------------------------- plotting helpers


def _png(fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _stride(n: int) -> int:
    return max(1, int(math.ceil(n / MAX_POINTS)))


def _decimate(t: np.ndarray, *ys: np.ndarray) -> tuple[np.ndarray, ...]:
    s = _stride(t.size)
    return (t[::s],) + tuple(y[::s] for y in ys)


def _minmax(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope decimation: keeps every spike of an error curve."""
    s = _stride(t.size) * 2
    if s <= 2:
        return t, y
    n = (t.size // s) * s
    if n == 0:
        return t, y
    tb = t[:n].reshape(-1, s)
    yb = y[:n].reshape(-1, s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN bins (masked heading) stay NaN
        lo, hi = np.nanmin(yb, axis=1), np.nanmax(yb, axis=1)
    tt = np.repeat(tb[:, 0], 2)
    yy = np.column_stack([lo, hi]).ravel()
    return tt, yy


def _break_wraps(y_deg: np.ndarray, jump: float = 180.0) -> np.ndarray:
    """NaN where an angle wraps (roll through 180, heading through 360) so no vertical line is drawn."""
    y = np.asarray(y_deg, dtype=float).copy()
    d = np.abs(np.diff(y))
    y[1:][d > jump] = np.nan
    return y


def _euler_deg(e) -> dict[str, np.ndarray]:
    return {
        "roll": np.rad2deg(np.asarray(e.roll, dtype=float)),
        "pitch": np.rad2deg(np.asarray(e.pitch, dtype=float)),
        "heading": np.rad2deg(np.asarray(e.heading, dtype=float)),
    }


def _finish(fig, axes, err: ErrorSeries, title: str) -> str:
    """The common foot of the time-series figures: segment names, legend, labels; returns the PNG."""
    _label_segments(axes[0], err)
    _fig_legend(fig, axes[0])
    axes[-1].set_xlabel("time (s)")
    if title:
        fig.suptitle(title, fontsize=11)
    fig.align_ylabels(axes)
    return _png(fig)


def _segment_spans(seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last sample index of each run of one maneuver segment."""
    change = np.flatnonzero(np.diff(seg)) + 1
    return np.concatenate([[0], change]), np.concatenate([change, [seg.size]]) - 1


def _shade_segments(ax, err: ErrorSeries, t0: float | None = None, t1: float | None = None) -> None:
    """Alternate light shading per maneuver segment, names on the top axis."""
    seg = err.segment
    if seg.size == 0:
        return
    starts, ends = _segment_spans(seg)
    for k, (a, b) in enumerate(zip(starts, ends, strict=True)):
        ta, tb = err.t_s[a], err.t_s[b]
        if t0 is not None and (tb < t0 or ta > t1):
            continue
        if k % 2:
            ax.axvspan(ta, tb, color="#000000", alpha=0.04, lw=0)


def _label_segments(ax, err: ErrorSeries, t0: float | None = None, t1: float | None = None) -> None:
    seg = err.segment
    if seg.size == 0:
        return
    starts, ends = _segment_spans(seg)
    lo, hi = ax.get_xlim()
    span = hi - lo
    for a, b in zip(starts, ends, strict=True):
        ta, tb = max(err.t_s[a], lo), min(err.t_s[b], hi)
        if tb <= ta or (tb - ta) < 0.04 * span:
            continue
        idx = int(seg[a])
        name = err.segment_names[idx] if 0 <= idx < len(err.segment_names) else str(idx)
        ax.text(
            0.5 * (ta + tb),
            1.01,
            name,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=7,
            color="#555555",
            clip_on=False,
        )


def _fig_legend(fig, ax) -> None:
    """One legend above the top axes, clear of the data and of the segment names."""
    h, lab = ax.get_legend_handles_labels()
    ax.legend(h, lab, loc="lower right", bbox_to_anchor=(1.0, 1.07), ncol=len(h), fontsize=9, frameon=False)


# --------------------------------------------------------------------------- figures


def fig_attitude(err: ErrorSeries, t0: float | None = None, t1: float | None = None, title: str = "") -> str:
    """Figures 2/4/6: roll, pitch, heading truth vs estimate (deg) over time; base64 PNG."""
    m = np.ones(len(err), dtype=bool) if t0 is None else (err.t_s >= t0) & (err.t_s <= t1)
    tr, es = _euler_deg(err.truth_euler), _euler_deg(err.est_euler)
    fig, axes = plt.subplots(3, 1, figsize=(11, 7.2), sharex=True)
    for ax, (key, label) in zip(axes, EULER_AXES, strict=True):
        t, yt, ye = _decimate(err.t_s[m], tr[key][m], es[key][m])
        jump = 300.0 if key == "heading" else 180.0
        _shade_segments(ax, err, t0, t1)
        ax.plot(t, _break_wraps(yt, jump), color=TRUTH_COLOR, lw=1.6, label="truth")
        ax.plot(t, _break_wraps(ye, jump), color=EST_COLOR, lw=0.9, ls="--", label="AHRS estimate")
        ax.set_ylabel(f"{label} (deg)")
        if key == "roll":
            ax.set_ylim(-185, 185)
            ax.set_yticks([-180, -90, 0, 90, 180])
        elif key == "pitch":
            ax.set_ylim(-92, 92)
            ax.set_yticks([-90, -45, 0, 45, 90])
        else:
            ax.set_ylim(-5, 365)
            ax.set_yticks([0, 90, 180, 270, 360])
        ax.grid(alpha=0.3)
    if m.any():
        axes[-1].set_xlim(err.t_s[m][0], err.t_s[m][-1])
    return _finish(fig, axes, err, title)


def fig_errors(err: ErrorSeries, t0: float | None = None, t1: float | None = None, title: str = "") -> str:
    """Figures 3/5/7: roll, pitch, heading errors (deg) with the filter's +-3 sigma, plus tilt and eps_D."""
    m = np.ones(len(err), dtype=bool) if t0 is None else (err.t_s >= t0) & (err.t_s <= t1)
    t = err.t_s[m]
    series = [
        ("Roll error", np.rad2deg(err.roll[m]), np.rad2deg(err.sigma_euler[m, 0])),
        ("Pitch error", np.rad2deg(err.pitch[m]), np.rad2deg(err.sigma_euler[m, 1])),
        ("Heading error", np.rad2deg(err.heading[m]), np.rad2deg(err.sigma_euler[m, 2])),
        ("Tilt |eps_NE|", np.rad2deg(err.tilt[m]), np.rad2deg(np.hypot(err.sigma_att_n[m, 0], err.sigma_att_n[m, 1]))),
        ("eps_D", np.rad2deg(err.heading_eps[m]), np.rad2deg(err.sigma_att_n[m, 2])),
    ]
    fig, axes = plt.subplots(len(series), 1, figsize=(11, 9.5), sharex=True)
    for ax, (label, y, sig) in zip(axes, series, strict=True):
        _shade_segments(ax, err, t0, t1)
        ts, ss = _minmax(t, sig)
        tilt = label.startswith("Tilt")
        if tilt:
            ax.fill_between(ts, 0.0, 3 * ss, color=BAND_COLOR, alpha=0.45, lw=0, label="3 sigma")
        else:
            ax.fill_between(ts, -3 * ss, 3 * ss, color=BAND_COLOR, alpha=0.45, lw=0, label="±3 sigma")
        te, ye = _minmax(t, y)
        ax.plot(te, ye, color=ERR_COLOR, lw=0.7, label="error (estimate - truth)")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{label}\n(deg)", fontsize=9)
        ax.grid(alpha=0.3)
        # y range: every error sample, and the band's typical width; a band that explodes near gimbal
        # lock is clipped rather than flattening the error
        ae, fs = np.abs(ye[np.isfinite(ye)]), 3 * ss[np.isfinite(ss)]
        top = max(float(ae.max()) if ae.size else 0.0, float(np.median(fs)) if fs.size else 0.0) * 1.15 + 1e-6
        ax.set_ylim(-0.05 * top if tilt else -top, top)
    if t.size:
        axes[-1].set_xlim(t[0], t[-1])
    return _finish(fig, axes, err, title)


def fig_zoom(err: ErrorSeries, window_s: float = 45.0) -> tuple[str, tuple[float, float]]:
    """Figure 8: truth vs estimate (and errors) in the window with the most roll-rate activity."""
    t0, t1 = largest_maneuver_window(err.t_s, err.omega_ib_b[:, 0], window_s)
    m = (err.t_s >= t0) & (err.t_s <= t1)
    tr, es = _euler_deg(err.truth_euler), _euler_deg(err.est_euler)
    fig, axes = plt.subplots(4, 1, figsize=(11, 8.5), sharex=True, gridspec_kw={"height_ratios": [1, 1, 1, 0.9]})
    t = err.t_s[m]
    for ax, (key, label) in zip(axes[:3], EULER_AXES, strict=True):
        jump = 300.0 if key == "heading" else 180.0
        ax.plot(t, _break_wraps(tr[key][m], jump), color=TRUTH_COLOR, lw=1.6, label="truth")
        ax.plot(t, _break_wraps(es[key][m], jump), color=EST_COLOR, lw=0.9, ls="--", label="AHRS estimate")
        ax.set_ylabel(f"{label} (deg)")
        ax.grid(alpha=0.3)
        lo, hi = ax.get_ylim()
        if hi - lo < 5.0:  # a flat axis: do not let a 0.1 deg error look like a maneuver
            c = 0.5 * (lo + hi)
            ax.set_ylim(c - 2.5, c + 2.5)
    ax = axes[3]
    for key, c in (("roll", "#b0203a"), ("pitch", "#2a7f3f"), ("heading", "#5b3fa0")):
        ax.plot(t, np.rad2deg(getattr(err, key)[m]), color=c, lw=0.8, label=f"{key} error")
    ax.set_ylabel("error (deg)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=3, framealpha=0.9)
    _fig_legend(fig, axes[0])
    axes[-1].set_xlabel("time (s)")
    if t.size:
        axes[-1].set_xlim(t[0], t[-1])
    _label_segments(axes[0], err, t0, t1)
    fig.suptitle(f"Largest maneuver: {t0:.1f} s to {t1:.1f} s (most roll-rate activity in {window_s:g} s)", fontsize=11)
    fig.align_ylabels(axes)
    return _png(fig), (t0, t1)


def fig_monte_carlo(rows: Sequence[Mapping[str, float]], gates: Sequence[GateResult]) -> str:
    """Distribution of per-run values of each gated metric, with the limit and the aggregated value."""
    metrics = list(rows[0]) if rows else []
    panels = []
    for g in gates:
        metric, how = parse_gate(g.gate, metrics)
        vals = np.array([float(r[metric]) if r[metric] is not None else np.nan for r in rows])
        panels.append((g, metric, how, vals))
    if not panels:
        for key in ("roll_rms_deg", "pitch_rms_deg", "heading_rms_deg"):
            if key in metrics:
                vals = np.array([float(r[key]) for r in rows])
                panels.append((None, key, "", vals))
    n = max(len(panels), 1)
    ncol = min(n, 3)
    nrow = int(math.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.8 * ncol, 3.0 * nrow), squeeze=False)
    for ax in axes.ravel()[len(panels) :]:
        ax.axis("off")
    for ax, (g, metric, how, vals) in zip(axes.ravel(), panels, strict=False):
        v = vals[np.isfinite(vals)]
        if v.size:
            ax.hist(v, bins=min(30, max(5, v.size // 3)), color="#6d8fb8", edgecolor="white")
            ax.plot(v, np.zeros_like(v), "|", color="k", ms=10, alpha=0.6)  # every run
        ax.set_xlabel(metric, fontsize=8)
        ax.set_ylabel("runs", fontsize=8)
        if g is not None:
            color = "#2a7f3f" if g.passed else "#b0203a"
            ax.axvline(g.limit, color=color, ls="--", lw=1.5, label=f"allowed {g.bound or g.limit}")
            if math.isfinite(g.value):
                ax.axvline(g.value, color="k", lw=1.2, label=f"{how} {g.value:.3g}")
            ax.set_title(f"{g.gate}: {'PASS' if g.passed else 'FAIL'}", fontsize=9, color=color)
            ax.legend(fontsize=7)
        else:
            ax.set_title(metric, fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Monte Carlo: {len(rows)} runs", fontsize=11)
    fig.tight_layout()
    return _png(fig)


# --------------------------------------------------------------------------- tables


def _fmt(v: Any, nd: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    try:
        f = float(v)
    except (TypeError, ValueError):
        return html.escape(str(v))
    if math.isnan(f):
        return "–"
    if math.isinf(f):
        return "never" if f > 0 else "-inf"
    return f"{f:.{nd}f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], cls: str = "", nd: int = 3) -> str:
    h = "".join(f"<th>{html.escape(str(c))}</th>" for c in header)
    body = []
    for r in rows:
        cells = []
        for c in r:
            if isinstance(c, str):
                cells.append(f"<td class='txt'>{c}</td>")
            else:
                cells.append(f"<td>{_fmt(c, nd)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table class='{cls}'><thead><tr>{h}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _table4(score: RunScore) -> str:
    s = score.stats
    rows = []
    for label, key in (
        ("RMS", "rms_deg"),
        ("95th percentile |e|", "p95_deg"),
        ("max |e|", "max_deg"),
        ("mean", "mean_deg"),
        ("std", "std_deg"),
    ):
        rows.append(
            [f"this run, exact truth: {label}"]
            + [getattr(s[a], key) for a in ("roll", "pitch", "heading")]
            + [getattr(s["tilt"], key), getattr(s["heading_eps"], key)]
        )
    rec = score.paper_recorder
    if rec is not None:
        for label, key in (("RMS", "rms_deg"), ("max |e|", "max_deg")):
            rows.append(
                [f"this run, {rec.rate_hz:g} Hz recorder, {1000 * rec.clock_mismatch_s:g} ms clock mismatch: {label}"]
                + [getattr(rec.stats[a], key) for a in ("roll", "pitch", "heading")]
                + [None, None]
            )
    for name, vals in PAPER_TABLE4.items():
        rows.append([f"{html.escape(name)} (vs INS, 1 Hz recorder): RMS", *vals, None, None])
    return _table(["", "roll (deg)", "pitch (deg)", "heading (deg)", "tilt (deg)", "eps_D (deg)"], rows, "t4")


def _segments_table(score: RunScore, loads: Sequence[Any] = ()) -> str:
    rec = {r.index: r for r in score.recovery}
    g = {x.index: x for x in loads}  # runner.segment_loads.SegmentLoad: the g asked and the g held for 1 s
    rows = []
    for sg in score.segments:
        st = sg.stats
        r = rec.get(sg.index)
        asked = g.get(sg.index)
        rows.append(
            [
                html.escape(sg.name if sg.name.startswith(f"{sg.index}:") else f"{sg.index}: {sg.name}"),
                sg.t_start_s,
                sg.t_end_s,
                st["roll"].rms_deg,
                st["roll"].max_deg,
                st["pitch"].rms_deg,
                st["pitch"].max_deg,
                st["heading"].rms_deg,
                st["heading"].max_deg,
                st["tilt"].rms_deg,
                st["heading_eps"].rms_deg,
                r.tilt_s if r else None,
                r.heading_s if r else None,
            ] + ([asked.requested_g if asked else None, asked.held_g if asked else None] if g else [])
        )
    hdr = [
        "segment",
        "start (s)",
        "end (s)",
        "roll RMS",
        "roll max",
        "pitch RMS",
        "pitch max",
        "heading RMS",
        "heading max",
        "tilt RMS",
        "eps_D RMS",
        "tilt recovery (s)",
        "eps_D recovery (s)",
    ] + (["g asked", "g held (1 s)"] if g else [])
    return _table(hdr, rows, "seg")


def _calibration_table(rows: Sequence[tuple[float, float]], card_truth: Mapping[str, float] | None = None) -> str:
    body, summ = calibration_rows(rows)
    t = _table(
        ["#", "compass heading (deg)", "AHRS heading (deg)", "AHRS - compass (deg)", "relative (deg)"],
        body,
        "cal",
        nd=2,
    )
    return t + (
        f"<p>Fixed offset {_fmt(summ['fixed_offset_deg'], 2)} deg; largest relative error "
        f"{_fmt(summ['max_relative_deg'], 2)} deg (paper: about 0.2 deg fixed, below 0.1 deg relative).</p>"
    ) + (_card_truth_note(card_truth) if card_truth else "")


def _card_truth_note(t: Mapping[str, float]) -> str:
    """What the card's heading error really is (against the injected iron, at the sortie's start point)."""
    return (
        f"<p>Against the injected iron and mounting (truth), the card's heading error is "
        f"{_fmt(t['card_level_rms_deg'], 3)} deg RMS over the headings level, {_fmt(t['card_bank60_rms_deg'], 3)} "
        f"in a 60-deg bank and {_fmt(t['card_inverted_rms_deg'], 3)} inverted. The table above cannot show "
        "it: the card is fitted to the swing's own attitude reference (its leveling error included), and the "
        "swing never banks.</p>"
    )


PEER_COLUMNS = (
    ("roll_rms_deg", "roll RMS"),
    ("pitch_rms_deg", "pitch RMS"),
    ("heading_rms_deg", "heading RMS"),
    ("tilt_rms_deg", "tilt RMS"),
    ("heading_eps_rms_deg", "eps_D RMS"),
    ("roll_max_deg", "roll max"),
    ("pitch_max_deg", "pitch max"),
    ("heading_max_deg", "heading max"),
    ("nees_mean", "NEES mean"),
    ("recover_tilt_max_s", "tilt recovery max (s)"),
)


def _peer_table(peers: Mapping[str, Mapping[str, float]]) -> str:
    cols = [(k, lab) for k, lab in PEER_COLUMNS if any(k in m for m in peers.values())]
    rows = [[html.escape(name)] + [m.get(k) for k, _ in cols] for name, m in peers.items()]
    return _table(["variant"] + [lab for _, lab in cols], rows, "peer")


def _gates_table(gates: Sequence[GateResult]) -> str:
    rows = []
    for g in gates:
        verdict = "<span class='pass'>PASS</span>" if g.passed else "<span class='fail'>FAIL</span>"
        rows.append([html.escape(g.gate), g.value, html.escape(g.bound or f"<= {g.limit:g}"), verdict])
    return _table(["gate", "value", "allowed", "result"], rows, "gates", nd=4)


# --------------------------------------------------------------------------- page

CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;max-width:1250px;color:#222}
h1{font-size:22px;margin-bottom:4px} h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ccc}
.meta{color:#666;font-size:13px} img{max-width:100%} p.note{color:#555;font-size:13px;max-width:1000px}
table{border-collapse:collapse;font-size:13px;margin:8px 0} th,td{border:1px solid #ccc;padding:3px 8px}
th{background:#eef2f7} td{text-align:right;font-variant-numeric:tabular-nums} td.txt{text-align:left}
.pass{color:#2a7f3f;font-weight:bold} .fail{color:#b0203a;font-weight:bold}
.summary{display:flex;gap:18px;flex-wrap:wrap} .card{border:1px solid #ccd;border-radius:6px;padding:8px 14px}
.card b{font-size:20px;display:block}
p.warn{color:#8a4b00;background:#fff4e0;border:1px solid #e0b060;padding:6px 10px;max-width:1000px}
"""


def _nees_table(n) -> str:
    """One row: a :class:`runner.scoring.NeesSummary` against its chi-square bounds."""
    return _table(["runs", "mean NEES", "median", "95% lower", "95% upper", "inside", "above", "below"],
                  [[n.n_runs, n.mean_nees, n.median_nees, n.bound_lo, n.bound_hi, n.frac_inside, n.frac_above,
                    n.frac_below]])


def _consistency_section(c) -> str:
    """Monte Carlo NEES over the seeds and the common / per-seed split of eps_n
    (:class:`runner.consistency.MonteCarloConsistency`)."""
    n = c.nees
    rows = [[a, c.rms_deg[a], c.common_rms_deg[a], c.common_share[a], c.common_share_se[a]] for a in c.rms_deg]
    return "\n".join([
        f"<h2>Monte Carlo consistency ({n.n_runs} seeds)</h2>",
        _nees_table(n),
        _table(["eps_n axis", "RMS (deg)", "common to all seeds (deg)", "common share", "± (jackknife)"], rows,
               nd=4),
        "<p class='note'>The seeds fly the same trajectory with new sensor errors. The NEES averaged over "
        "them is compared with chi2(3M)/M. The part of the error every seed repeats is what the filter's model "
        "gets wrong on this trajectory, not sensor noise; a common part near one sigma keeps the average out "
        "of the band whatever the covariance. Errors that are nearly constant in each seed (a mounting "
        "residual, an accelerometer bias) make the share scatter between sets of seeds; ± is its jackknife "
        "standard error over these seeds.</p>",
        _seed_scatter(c),
        *_maneuver_consistency(c.by_maneuver),
    ])


def _seed_scatter(c) -> str:
    """:func:`runner.consistency.scatter_summary` as a note, if there is anything to say."""
    line = scatter_summary(c)
    if not line:
        return ""
    return (f"<p class='note'>How far one set of seeds decides the share inside the band: {html.escape(line)}. "
            "The fewer independent draws a flight holds, the more the seeds drawn decide that share.</p>")


def _maneuver_consistency(by_maneuver) -> list[str]:
    """The consistency per maneuver kind (:class:`runner.consistency.ManeuverConsistency`), if any."""
    if not by_maneuver:
        return []
    rows = [[html.escape(g.kind), g.time_share, g.frac_inside, g.frac_above, g.frac_below, g.mean_nees,
             *g.variance_ratio.values(), *g.principal_ratio.values(), *g.common_share.values()]
            for g in by_maneuver]
    return [
        "<h3>Consistency by maneuver</h3>",
        _table(["maneuver", "time share", "inside", "above", "below", "mean NEES", "e²/P north", "e²/P east",
                "e²/P down", "e²/λ smallest", "e²/λ middle", "e²/λ largest", "common north", "common east",
                "common down"], rows, nd=2),
        "<p class='note'>All segments of one kind together. e²/P is the mean squared error over the mean "
        "variance the filter claims, per NED axis: 1 when the sigma is right, above 1 when it claims too little. "
        "e²/λ is the same along the principal axes of each sample's covariance: above 1 along the smallest and "
        "below along the largest says the covariance claims a correlation the errors do not have. "
        "A kind above the band with ratios near 1 and a large common share is held out by the model error "
        "common to all seeds, not by its covariance.</p>",
    ]


def render_html(
    score: RunScore,
    err: ErrorSeries,
    *,
    title: str = "AHRS run report",
    meta: Mapping[str, Any] | None = None,
    calibration: Sequence[tuple[float, float]] | None = None,
    card_truth: Mapping[str, float] | None = None,
    monte_carlo_rows: Sequence[Mapping[str, float]] | None = None,
    gates: Sequence[GateResult] | None = None,
    peers: Mapping[str, Mapping[str, float]] | None = None,
    zoom_window_s: float = 45.0,
    consistency: Any = None,
    notes: Sequence[str] = (),
    segment_loads: Sequence[Any] = (),
) -> str:
    """The report page (self-contained HTML string).

    ``meta``: free key/value lines for the header (scenario, seed, git revision...).
    ``calibration``: table 3 rows ``(compass_heading_deg, ahrs_heading_deg)`` for a swing run.
    ``card_truth``: :func:`runner.calibration_table.card_truth_summary` of its card, shown under the table.
    ``monte_carlo_rows`` (per-run :meth:`RunScore.flat` dicts) and ``gates`` (from
    :func:`runner.scoring.evaluate_gates`): the Monte Carlo section.  ``peers``: name -> flat metrics.
    ``notes``: warnings about how the run was made (e.g. no compass swing), shown under the header.
    ``segment_loads``: :func:`runner.segment_loads.segment_loads`, the g asked and flown in the segment table.
    """
    s = score.stats
    parts = [
        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
        f"<style>{CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    gen = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    meta_items = {
        "variant": score.variant,
        "duration": f"{score.duration_s:.1f} s",
        "estimate samples": str(score.n_samples),
        "accelerometer updates gated out": "none made" if np.isnan(score.accel_rejected_frac)
        else f"{100.0 * score.accel_rejected_frac:.1f} %",
        **({} if np.isnan(score.air_rejected_frac) else
           {"air-data updates gated out (most of one channel)": f"{100.0 * score.air_rejected_frac:.1f} %"}),
        "generated": gen,
    }
    meta_items.update({str(k): str(v) for k, v in (meta or {}).items()})
    parts.append(
        "<p class='meta'>" + " · ".join(f"{html.escape(k)}: {html.escape(v)}" for k, v in meta_items.items()) + "</p>"
    )
    warn = _model_warning(score, monte_carlo_rows)
    for w in [*notes, *([warn] if warn else [])]:
        parts.append(f"<p class='warn'>Warning: {html.escape(w)}.</p>")
    cards = [
        ("roll RMS", s["roll"].rms_deg),
        ("pitch RMS", s["pitch"].rms_deg),
        ("heading RMS", s["heading"].rms_deg),
        ("tilt RMS", s["tilt"].rms_deg),
        ("eps_D RMS", s["heading_eps"].rms_deg),
    ]
    parts.append(
        "<div class='summary'>"
        + "".join(f"<div class='card'>{html.escape(k)}<b>{_fmt(v)} deg</b></div>" for k, v in cards)
        + f"<div class='card'>NEES mean (3 dof)<b>{_fmt(score.nees.mean_nees, 2)}</b></div>"
        + f"<div class='card'>inside 95% bounds<b>{_fmt(100 * score.nees.frac_inside, 1)} %</b></div></div>"
    )

    parts.append("<h2>Accuracy (table 4 style)</h2>")
    parts.append(_table4(score))
    lim = score.config.heading_pitch_limit / DEG
    parts.append(
        "<p class='note'>Errors are estimate minus exact truth at every estimate sample. Euler heading is scored only "
        f"where |pitch| &lt; {lim:g} deg; tilt = |(eps_N, eps_E)| and eps_D come from the singularity-free NED "
        "attitude error C_nb,est C_nb,true<sup>T</sup> = I - [eps×] and are scored everywhere. The recorder rows "
        "sample at the paper's 1 Hz with a clock mismatch against the reference, which is how its table 4 was "
        "measured (section 5): fast rolls turn the mismatch into error spikes.</p>"
    )

    parts.append("<h2>Attitude: truth vs estimate (figures 2/4/6)</h2>")
    parts.append(f"<img alt='attitude' src='data:image/png;base64,{fig_attitude(err)}'>")
    parts.append("<h2>Attitude errors with ±3σ (figures 3/5/7)</h2>")
    parts.append(f"<img alt='errors' src='data:image/png;base64,{fig_errors(err)}'>")
    parts.append(
        "<p class='note'>The band is the filter's own 3σ (P_att_n mapped to Euler angles through the "
        "attitude). Curves are min/max-decimated, so every spike is drawn.</p>"
    )
    zoom, (z0, z1) = fig_zoom(err, zoom_window_s)
    parts.append(f"<h2>Largest maneuver, {z0:.1f}–{z1:.1f} s (figure 8)</h2>")
    parts.append(f"<img alt='zoom' src='data:image/png;base64,{zoom}'>")

    parts.append("<h2>Per maneuver segment</h2>")
    parts.append(_segments_table(score, segment_loads))
    cfg = score.config
    parts.append(
        f"<p class='note'>Angles in deg. Recovery: time after the segment ends until tilt stays below "
        f"{cfg.recover_tilt / DEG:g} deg (|eps_D| below {cfg.recover_heading / DEG:g} deg) for "
        f"{cfg.recover_hold_s:g} s; 'never' if not by the end of the record.</p>"
    )

    n = score.nees
    parts.append("<h2>Covariance consistency (NEES)</h2>")
    parts.append(_nees_table(n))
    parts.append(
        "<p class='note'>A consistent filter has mean NEES near 3 and 95% of samples inside the bounds; "
        "above means the filter is optimistic, below pessimistic.</p>"
    )

    if consistency is not None:
        parts.append(_consistency_section(consistency))
    if calibration:
        parts.append("<h2>Compass calibration (table 3 style)</h2>")
        parts.append(_calibration_table(calibration, card_truth))
    if monte_carlo_rows:
        parts.append(f"<h2>Monte Carlo ({len(monte_carlo_rows)} runs) and gates</h2>")
        parts.append("<p class='note'>The figures above are the representative run's (the first seed); this table "
                     "is over every run.</p>")
        parts.append(_runs_table(monte_carlo_rows, gates or ()))
        if gates:
            parts.append(_gates_table(gates))
        parts.append(
            f"<img alt='monte carlo' src='data:image/png;base64,{fig_monte_carlo(monte_carlo_rows, gates or [])}'>"
        )
    if peers:
        parts.append("<h2>Peers / ablations</h2>")
        parts.append(_peer_table(peers))
    parts.append("</body></html>")
    return "\n".join(parts)


def _model_warning(score: RunScore, rows: Sequence[Mapping[str, float]] | None) -> str | None:
    """The AHRS's self-check (:func:`ahrs.estimate.campaign_warning`): over the runs' median when there are
    runs, else the run's own share of rejected accelerometer (or, for the air-data INS, air-data) updates."""
    return campaign_warning([r.get("accel_rejected_frac", np.nan) for r in rows or ()], score.accel_rejected_frac,
                            [r.get("air_rejected_frac", np.nan) for r in rows or ()], score.air_rejected_frac)


def _runs_table(rows: Sequence[Mapping[str, float]], gates: Sequence[GateResult] = ()) -> str:
    """p50 / p95 / max / mean over the runs of :func:`runs_table_columns` (the console's "over N runs")."""
    agg = aggregate_runs(rows)
    body = [[k, agg[k]["p50"], agg[k]["p95"], agg[k]["max"], agg[k]["mean"], agg[k]["n"]]
            for k, _ in runs_table_columns(rows, gates) if k in agg]
    return _table(["per-run metric", "p50", "p95", "max", "mean", "runs"], body, cls="runs")


def write_report(path: str | os.PathLike, html_text: str, overwrite: bool = False) -> Path:
    """Write the page atomically (temporary file then rename); refuse to replace an existing file."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise FileExistsError(f"{path}: report exists; refusing to overwrite")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(html_text)
        chmod_default(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
