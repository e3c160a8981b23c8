"""``ahrs-testbed calibrate SWING_LOG --meta META.yaml --out CAL.yaml``: compass swing (paper section 3).

The swing starts at the known true heading ``start_heading_deg`` of the metadata; the accelerometers give
the tilt and the gyros carry the heading round the swing (Earth rate compensated); the 6-state Kalman
filter of :func:`ahrs.compass_cal.calibrate_swing` estimates the eq. 2 coefficients from the first (level)
swing, and a second (nose-up) swing in the same log adds the vertical terms
(:func:`ahrs.compass_cal.run_swing`).  Writes the deviation card (YAML,
never overwriting) and prints a table like the paper's table 3.
"""

from __future__ import annotations

import numpy as np
import yaml

from runner.cmd_replay import ReplayError, read_log_inputs, warn_date
from runner.output_files import write_new_file


def add_parser(sub) -> None:
    p = sub.add_parser("calibrate", help="compass-swing calibration (6-state KF, paper section 3)")
    p.add_argument("log", help="swing sensor log, CSV or Parquet")
    p.add_argument("--meta", required=True, help="metadata YAML with start_heading_deg")
    p.add_argument("--out", required=True, help="deviation card YAML (must not exist)")
    p.add_argument("--headings", type=int, default=8, help="rows of the heading table (6 to 360)")
    p.set_defaults(func=main)


MAX_HEADINGS = 360


def main(args) -> int:
    from ahrs.compass_cal import run_swing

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
    card = {"A": res.cal.A.tolist(), "c_nT": (res.cal.c * 1e9).tolist(),
            "s": [[float(res.s[i, 0] * 1e9)] + [float(v) for v in res.s[i, 1:]] for i in range(2)],
            "note": "m_b = A m_raw + c; s rows: offset (nT), soft-iron (eq. 2)"}
    text = yaml.safe_dump(card, sort_keys=False)
    write_new_file(out, lambda fh: fh.write(text))
    print("      compass_raw_deg  compass_cal_deg  ahrs_deg  residual_deg")
    for i, (r, c, a) in enumerate(zip(res.heading_compass_raw_deg, res.heading_compass_cal_deg,
                                      res.heading_ahrs_deg, strict=True)):
        d = (c - a + 180.0) % 360.0 - 180.0
        print(f"{i + 1:4d}  {r:15.2f}  {c:15.2f}  {a:8.2f}  {d:12.3f}")
    print(f"calibrate: s = {np.array2string(res.s * np.array([[1e9, 1, 1]]), precision=4)} -> {out}")
    warn_date(args.meta, meta.date)
    return 0
