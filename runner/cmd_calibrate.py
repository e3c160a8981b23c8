"""``ahrs-testbed calibrate SWING_LOG --meta META.yaml --out CAL.yaml``: compass swing (paper section 3).

The swing starts at the known true heading ``start_heading_deg`` of the metadata; the accelerometers give
the tilt and the gyros carry the heading round the swing (Earth rate compensated); the 6-state Kalman
filter of :func:`ahrs.compass_cal.calibrate_swing` estimates the eq. 2 coefficients from the first (level)
swing, and a second (nose-up) swing in the same log adds the vertical terms
(:func:`ahrs.compass_cal.run_swing`).  Prints the paper's table 3 (:func:`runner.calibration_table.calibration_rows`,
the report's rows: AHRS minus compass) and writes the deviation card (YAML, never overwriting).

A card is written only when the swing gives a plausible one (:func:`swing_problem`): one line and exit 2
otherwise, nothing written.
"""

from __future__ import annotations

import numpy as np
import yaml

from runner.calibration_table import calibration_rows
from runner.cmd_replay import ReplayError, card_problem, read_log_inputs, warn_date
from runner.output_files import write_new_file


def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="compass-swing calibration (6-state KF, paper section 3)")
    p.add_argument("log", help="swing sensor log, CSV or Parquet")
    p.add_argument("--meta", required=True, help="metadata YAML with start_heading_deg")
    p.add_argument("--out", required=True, help="deviation card YAML (must not exist)")
    p.add_argument("--headings", type=int, default=8, help="rows of the heading table (6 to 360)")
    p.add_argument("--max-card-yaw", type=float, default=None, metavar="DEG",
                   help="largest yaw by which the card may turn the raw compass (default 5 deg): raise it for a "
                        "fluxgate known to be mounted further off, once the start heading is checked")
    p.set_defaults(func=main)


MAX_HEADINGS = 360
#: the largest yaw (deg) by which a card may turn the raw field: a fluxgate's mounting yaw and the soft iron's
#: antisymmetric part turn it by a degree or two (the default unit: under 0.6 deg).  More is a start heading
#: that is not the one the swing started at: the card would carry that error into every heading in flight.
MAX_CARD_YAW_DEG = 5.0
#: the largest |AHRS - compass| (deg) on the swing's table: the paper's table 3 gives about 0.2 deg fixed and
#: under 0.1 deg relative, the simulated swings under 0.08 deg relative; ten times that is no swing's card
#: (a wrong reference heading, a disturbed site or a log that is not one swing of this aircraft)
MAX_SWING_RESIDUAL_DEG = 1.0


def card_yaw_deg(s: np.ndarray) -> float:
    """The yaw (deg) by which the level swing's eq. 2 soft-iron part ``s[:, 1:]`` (2 x 2) turns the raw field:
    the angle of its rotation part, ``atan2(s21 - s12, s11 + s22)``."""
    k = np.asarray(s, float)[:, 1:]
    return float(np.degrees(np.arctan2(k[1, 0] - k[0, 1], k[0, 0] + k[1, 1])))


def swing_problem(res, rows, summary, log_path, meta_path, start_heading_deg: float,
                  max_yaw_deg: float = MAX_CARD_YAW_DEG) -> str | None:
    """Why the swing's card must not be written (one line naming the file and field), or None.

    In this order: the card turns the field by more than ``max_yaw_deg`` (:data:`MAX_CARD_YAW_DEG` unless
    ``--max-card-yaw`` says otherwise: the metadata's ``start_heading_deg`` disagrees with the raw compass, or
    the fluxgate is mounted that far off, which the swing alone cannot tell apart); the card is no deviation card
    (:func:`runner.cmd_replay.card_problem`, what ``replay --mag-cal`` refuses); the table's ``|AHRS - compass|``
    exceeds :data:`MAX_SWING_RESIDUAL_DEG`."""
    yaw = card_yaw_deg(res.s)
    if abs(yaw) > max_yaw_deg:
        return (f"{meta_path}: start_heading_deg: {start_heading_deg:g} deg disagrees with the raw compass, which puts "
                f"the swing's start near {(start_heading_deg + yaw) % 360.0:.1f} deg (the card would turn the field by "
                f"{yaw:.1f} deg); allowed: the true heading the swing started at, within {max_yaw_deg:g} deg of "
                "the compass's (--max-card-yaw for a fluxgate mounted further off); nothing written")
    bad = card_problem(res.cal.A, res.cal.c)
    if bad:
        return f"{log_path}: the swing gives no deviation card ({bad}); nothing written"
    worst = max(rows, key=lambda r: abs(r[3]))
    if abs(worst[3]) > MAX_SWING_RESIDUAL_DEG:
        return (f"{log_path}: AHRS - compass is {worst[3]:.2f} deg at table row {worst[0]} (fixed offset "
                f"{summary['fixed_offset_deg']:.2f}, largest relative {summary['max_relative_deg']:.2f} deg); allowed: "
                f"up to {MAX_SWING_RESIDUAL_DEG:g} deg (paper table 3: about 0.2 fixed, under 0.1 relative); check "
                f"{meta_path}: start_heading_deg and that the log is one swing of this aircraft; nothing written")
    return None


def table_lines(res, rows, summary) -> list[str]:
    """The paper's table 3 as the report gives it (AHRS minus compass, its fixed part and the relative error),
    the raw compass beside it, and the card's coefficients."""
    out = ["   #  compass_raw_deg  compass_deg  ahrs_deg  ahrs_minus_compass_deg  relative_deg"]
    for raw, (i, c, a, d, rel) in zip(res.heading_compass_raw_deg, rows, strict=True):
        out.append(f"{i:>4s}  {raw:15.2f}  {c:11.2f}  {a:8.2f}  {d:22.3f}  {rel:12.3f}")
    out.append(f"fixed offset {summary['fixed_offset_deg']:.3f} deg, largest relative error "
               f"{summary['max_relative_deg']:.3f} deg (paper table 3: about 0.2 deg fixed, below 0.1 deg relative)")
    for axis, (off, kx, ky) in zip("xy", res.s, strict=True):
        out.append(f"eq. 2 (level swing): m_b{axis} = {off * 1e9:.1f} nT {kx:+.5f} m_x {ky:+.5f} m_y")
    A, c = res.cal.A, res.cal.c * 1e9
    for k in range(3):
        lead = "card m_b = A m_raw + c:" if k == 0 else ""
        out.append(f"{lead:23s} [{A[k, 0]:9.5f} {A[k, 1]:9.5f} {A[k, 2]:9.5f}]  c_{'xyz'[k]} = {c[k]:9.1f} nT")
    return out


def main(args) -> int:
    from ahrs.compass_cal import run_swing

    if args.max_card_yaw is not None and not 0.0 < args.max_card_yaw <= 180.0:
        raise ReplayError(f"--max-card-yaw: {args.max_card_yaw:g}; allowed: more than 0 and up to 180 deg")
    if not 6 <= args.headings <= MAX_HEADINGS:
        raise ReplayError(f"--headings: {args.headings}; allowed: 6 to {MAX_HEADINGS} rows (the paper's table 3 has "
                          f"six; {MAX_HEADINGS} is one per degree)")
    out, log, meta, _increments = read_log_inputs(args.log, args.meta, args.out)
    if meta.start_heading_deg is None:
        raise ReplayError(f"{args.meta}: key 'start_heading_deg' is missing; a swing needs its start heading (deg)")
    try:
        res = run_swing(log, meta, n_table=args.headings)  # latency: the metadata's
    except ValueError as exc:
        raise ReplayError(f"{args.log}: {exc}") from None
    rows, summary = calibration_rows(list(zip(res.heading_compass_cal_deg, res.heading_ahrs_deg, strict=True)))
    max_yaw = MAX_CARD_YAW_DEG if args.max_card_yaw is None else float(args.max_card_yaw)
    bad = swing_problem(res, rows, summary, args.log, args.meta, float(meta.start_heading_deg), max_yaw)
    if bad:
        raise ReplayError(bad)
    card = {"A": res.cal.A.tolist(), "c_nT": (res.cal.c * 1e9).tolist(),
            "s": [[float(res.s[i, 0] * 1e9)] + [float(v) for v in res.s[i, 1:]] for i in range(2)],
            "note": "m_b = A m_raw + c; s rows: offset (nT), soft-iron (eq. 2)"}
    text = yaml.safe_dump(card, sort_keys=False)
    write_new_file(out, lambda fh: fh.write(text))
    print("\n".join(table_lines(res, rows, summary)))
    print(f"calibrate: deviation card -> {out}")
    warn_date(args.meta, meta.date)
    return 0
