"""``ahrs-testbed replay LOG --meta META.yaml [--mag-cal CAL.yaml] [--truth TRUTH] --out EST.csv``.

Runs the AHRS (:func:`ahrs.run.run_ahrs`) over a recorded sensor log (read and validated by
:mod:`runner.sensor_io`) and writes ``t_s, roll_deg, pitch_deg, heading_deg`` (true heading, 0-360) plus the
one-sigma columns ``sigma_n_deg, sigma_e_deg, sigma_d_deg`` of the NED attitude error and the rejection flags.
With ``--truth`` (a CSV with the same four angle columns, or the ``truth.parquet`` of ``fly`` and ``run``) it
prints RMS and max errors.  Bad input: one line, exit 2; an existing ``--out`` is never overwritten.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import yaml

from ahrs.compass_cal import MagCal
from ahrs.ekf import EkfSettings
from ahrs.estimate import airdata_warning, model_warning
from ahrs.rotations import euler_from_quat
from ahrs.variants import DEFAULT_VARIANT, VARIANTS
from runner import log_import
from runner.filter_config import apply_overrides, read_settings_file
from runner.output_files import OutputError, check_new_file, write_new_file


class ReplayError(Exception):
    exit_code = 2


def print_model_check(est) -> None:
    """Print the share of rejected accelerometer updates, and the warning of
    :func:`ahrs.estimate.model_warning` on stderr when the filter's acceleration model did not hold; for the
    air-data INS the share of its air-data updates (:func:`ahrs.estimate.airdata_warning`)."""
    air = est.air_rejected_fraction()
    if not np.isnan(air):
        print(f"replay: air-data updates rejected by the gate (the channel most rejected): {100.0 * air:.1f} %")
        warn = airdata_warning(air)
        if warn:
            print(f"replay: warning: {warn}", file=sys.stderr)
        return
    frac = est.accel_rejected_fraction()
    if np.isnan(frac):
        print("replay: no accelerometer updates (this variant or log has none)")
        return
    print(f"replay: accelerometer updates rejected by the gate: {100.0 * frac:.1f} %")
    warn = model_warning(frac)
    if warn:
        print(f"replay: warning: {warn}", file=sys.stderr)


def add_parser(sub) -> None:
    p = sub.add_parser("replay", help="run the AHRS over a recorded sensor log")
    p.add_argument("log", help="sensor log (CSV or Parquet), or an autopilot log (.bin, .tlog, .ulg)")
    p.add_argument("--meta", help="metadata YAML (required for CSV/Parquet; optional for autopilot logs)")
    p.add_argument("--mag-cal", help="deviation card YAML written by `calibrate`")
    p.add_argument("--truth", help="truth.parquet (as fly and run write it), or a CSV with t_s, roll_deg, "
                   "pitch_deg, heading_deg")
    p.add_argument("--variant", default=DEFAULT_VARIANT, choices=VARIANTS)
    p.add_argument("--lever-arm", nargs=3, type=float, metavar=("X", "Y", "Z"), default=None,
                   help="IMU position from the CG, body FRD, m (default: --settings' lever_arm_m, else 0 0 0; "
                   "given, it wins over --settings)")
    p.add_argument("--settings", help="YAML mapping of ahrs.ekf.EkfSettings fields over the defaults, as a "
                   "scenario's ahrs: block (docs/scenarios.md, \"What the filter assumes\")")
    p.add_argument("--out", required=True, help="estimate CSV (must not exist)")
    log_import.add_replay_args(p)
    p.set_defaults(func=main)


def read_log_inputs(log_path, meta_path, out_path):
    """Refuse an existing output, then read a sensor log and its metadata; one-line errors.

    Returns ``(out, log, meta, increments)`` (the increments convention the metadata declares).  The
    metadata's ``imu_rate_hz`` must agree with the log's timestamps (:func:`runner.sensor_io.check_imu_rate`);
    a date outside the geomagnetic model's life is the caller's to warn of (:func:`warn_date`)."""
    from runner.sensor_io import SensorLogError, check_imu_rate, read_meta_full, read_sensor_log

    try:
        out = check_new_file(out_path)
    except OutputError as exc:
        raise ReplayError(str(exc)) from None
    try:
        log = read_sensor_log(log_path)
        meta, increments = read_meta_full(meta_path)
        check_imu_rate(meta_path, meta.imu_rate_hz, log_path, log.t_s)
    except SensorLogError as exc:
        raise ReplayError(str(exc)) from None
    check_units(log_path, log, meta)
    return out, log, meta, increments


def warn_date(source, date) -> None:
    """The one-line warning for a date outside the field model's life (:func:`runner.sensor_io.date_warning`),
    on stderr; commands print it once their work has succeeded, so that a refusal stays one line."""
    from runner.sensor_io import date_warning

    warn = date_warning(source, date)
    if warn:
        print(warn, file=sys.stderr)


def lever_arm_and_settings(args) -> tuple[tuple[float, float, float], dict | None]:
    """The ``--lever-arm`` (checked; 0 0 0 when not given) and the ``--settings`` file's fields; an explicit
    ``--lever-arm`` wins over the file's ``lever_arm_m`` (a run's or sense's file always carries one)."""
    given = getattr(args, "lever_arm", None)
    arm = tuple(float(v) for v in given) if given is not None else (0.0, 0.0, 0.0)
    check_lever_arm(arm)
    overrides = read_settings_file(args.settings) if getattr(args, "settings", None) else None
    if overrides and given is not None:
        overrides = {k: v for k, v in overrides.items() if k != "lever_arm_m"}
    return arm, overrides  # type: ignore[return-value]


def check_settings(settings_path, overrides, settings: EkfSettings, imu_rate_hz: float, timing_source) -> None:
    """The ``--settings`` file against the log, as a scenario's ``ahrs:`` block is checked against its IMU rate
    (:func:`runner.filter_config.imu_rate_conflict`): one line naming the settings file, its line and the field
    (``timing_source``, the metadata or the log, when the latency came from there)."""
    from runner.config import load_yaml
    from runner.filter_config import imu_rate_conflict

    given = overrides or {}
    bad = imu_rate_conflict(given, imu_rate_hz, settings.mag_latency_s)
    if bad is None:
        return
    field, what = bad
    if field in given:
        line = load_yaml(settings_path)[1].get((field,))
        src = f"{settings_path}:{line}" if line else str(settings_path)
    else:
        src = timing_source
    raise ReplayError(f"{src}: {field}: {what}")


def check_lever_arm(lever_arm) -> None:
    """``--lever-arm``: three finite numbers (m)."""
    if not all(np.isfinite(float(v)) and abs(float(v)) <= 100.0 for v in lever_arm):
        shown = " ".join(f"{float(v):g}" for v in lever_arm)
        raise ReplayError(f"--lever-arm: {shown}; allowed: three finite numbers within +-100 m (IMU from the CG, FRD)")


def check_units(log_path, log, meta) -> None:
    """Catch a wrong unit that the log's ranges let through, from the physics of the whole log.

    * ``dv_*_mps``: the median specific force must be about g (m/s per interval, not g or ft/s);
    * ``mag_*_nT``: the median field magnitude must be within a factor of 3 of the Earth's field that the
      geomagnetic model gives at the log's site (nanotesla, not gauss or microtesla).  Iron on board changes
      the magnitude by tens of percent, not by a factor of 3.
    """
    from ahrs import geomag

    dt_rows = np.diff(log.t_s, prepend=log.t_s[0] - 1.0 / meta.imu_rate_hz)
    fmed = float(np.nanmedian(np.linalg.norm(log.dv_b, axis=1) / dt_rows))
    if not 2.0 < fmed < 100.0:
        raise ReplayError(f"{log_path}: columns 'dv_*_mps' have median |f| = {fmed:.4g} m/s^2; allowed: about "
                          "9.8 m/s^2 (m/s per interval; wrong unit?)")
    mag = np.asarray(log.mag_b, float)
    rows = np.all(np.isfinite(mag), axis=1)
    if np.any(rows):
        m_med = float(np.median(np.linalg.norm(mag[rows], axis=1))) * 1e9
        m_model = float(np.linalg.norm(geomag.field_n(np.radians(meta.lat_deg), np.radians(meta.lon_deg),
                                                      meta.alt_m, geomag.decimal_year(meta.date)))) * 1e9
        if not m_model / 3.0 < m_med < 3.0 * m_model:
            raise ReplayError(f"{log_path}: columns 'mag_*_nT' have median |m| = {m_med:.4g} nT against "
                              f"{m_model:.0f} nT from the field model at the log's site; allowed: nanotesla "
                              "within a factor of 3 of it (gauss or microtesla?)")


#: keys of a deviation card (written by ``calibrate``)
CARD_KEYS = {"A", "c_nT", "s", "note", "table"}  # "table": the heading table a run directory's card carries
#: the singular values a deviation card's A may have: soft iron changes gains by tens of percent, not 5x
CARD_GAIN = (0.2, 5.0)
CARD_MAX_OFFSET_NT = 130000.0


def read_mag_cal(path: str | Path) -> MagCal:
    """Read a deviation card YAML (``A``: 3 x 3, ``c_nT``: 3)."""
    path = Path(path)
    try:
        d = yaml.safe_load(path.read_text())
        A = np.asarray(d["A"], float)
        c = np.asarray(d["c_nT"], float) * 1e-9
    except FileNotFoundError:
        raise ReplayError(f"{path}: no such file") from None
    except (KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
        raise ReplayError(f"{path}: not a deviation card ({exc}); allowed: keys A (3x3) and c_nT (3)") from None
    if A.shape != (3, 3) or c.shape != (3,) or not (np.all(np.isfinite(A)) and np.all(np.isfinite(c))):
        raise ReplayError(f"{path}: A must be 3x3 and c_nT 3 finite numbers")
    extra = sorted(set(d) - CARD_KEYS)
    if extra:
        raise ReplayError(f"{path}: {extra[0]}: unknown key; allowed: {', '.join(sorted(CARD_KEYS))}")
    bad = card_problem(A, c)
    if bad:
        raise ReplayError(f"{path}: {bad}")
    return MagCal(A, c)


def card_problem(A: np.ndarray, c: np.ndarray) -> str | None:
    """What makes ``m_b = A m_raw + c`` (``c`` in T) no deviation card, as ``field: what; allowed: ...``, or None:
    ``A``'s gains outside :data:`CARD_GAIN` or a reflection (det <= 0), ``|c|`` over :data:`CARD_MAX_OFFSET_NT`.
    ``replay --mag-cal`` refuses such a card and ``calibrate`` does not write one."""
    sv = np.linalg.svd(A, compute_uv=False)
    if not (CARD_GAIN[0] <= sv[-1] and sv[0] <= CARD_GAIN[1]) or np.linalg.det(A) <= 0.0:
        return (f"A: gains {sv.min():.3g}..{sv.max():.3g} (det {np.linalg.det(A):.3g}); allowed: a deviation card, "
                f"gains within {CARD_GAIN[0]}..{CARD_GAIN[1]} and det > 0 (not a reflection)")
    if np.linalg.norm(c) > CARD_MAX_OFFSET_NT * 1e-9:
        return (f"c_nT: |c| = {np.linalg.norm(c) * 1e9:.0f} nT; allowed: up to {CARD_MAX_OFFSET_NT:.0f} nT (twice the "
                "Earth's strongest field)")
    return None


def write_csv_atomic(path: Path, header: list[str], cols: list[np.ndarray]) -> None:
    """Write a CSV whole, as a new file (:func:`runner.output_files.write_new_file`)."""
    data = np.column_stack(cols)

    def write(fh):
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.9g")

    write_new_file(path, write)


TRUTH_COLUMNS = ("t_s", "roll_deg", "pitch_deg", "heading_deg")
#: a truth file may cover more than the log, but not this many times its span (a unit error: ms for s)
TRUTH_SPAN_FACTOR = 10.0


def read_truth_angles(path: Path) -> dict:
    """``--truth``: the four columns of :data:`TRUTH_COLUMNS` (s, deg), finite, time increasing; from a CSV, or
    from the ``truth.parquet`` that ``fly`` and ``run`` write (:func:`read_truth_parquet`)."""
    path = Path(path)
    if path.is_file():
        with path.open("rb") as fh:
            if path.suffix.lower() == ".parquet" or fh.read(4) == b"PAR1":
                return read_truth_parquet(path)
    try:
        import pyarrow.csv as pcsv

        t = pcsv.read_csv(path)
    except FileNotFoundError:
        raise ReplayError(f"{path}: no such file") from None
    except Exception as exc:  # pyarrow's parse errors
        raise ReplayError(f"{path}: not a truth table ({str(exc).splitlines()[0]}); allowed: a CSV with "
                          f"{', '.join(TRUTH_COLUMNS)}, or the truth.parquet of fly or run") from None
    out = {}
    for c in TRUTH_COLUMNS:
        if c not in t.column_names:
            raise ReplayError(f"{path}: column {c!r} is missing; allowed: {', '.join(TRUTH_COLUMNS)}")
        try:
            x = t.column(c).cast("float64").to_numpy(zero_copy_only=False)
        except Exception:  # pyarrow's cast errors: a text cell
            raise ReplayError(f"{path}: column {c!r} holds text; allowed: numbers (deg, s)") from None
        bad = np.flatnonzero(~np.isfinite(x))
        if bad.size:
            raise ReplayError(f"{path}: column {c!r} is empty or not finite at data row {bad[0] + 1}; "
                              "allowed: a finite number on every row")
        out[c] = x
    if out["t_s"].size == 0:
        raise ReplayError(f"{path}: no data rows; allowed: one row per truth sample under the header")
    if np.any(np.diff(out["t_s"]) <= 0.0):
        k = int(np.flatnonzero(np.diff(out["t_s"]) <= 0.0)[0]) + 2
        raise ReplayError(f"{path}: column 't_s' does not increase at data row {k}; allowed: increasing times (s)")
    return out


def read_truth_parquet(path: Path) -> dict:
    """A ``truth.parquet`` (:func:`runner.truth_io.read_truth`) as :data:`TRUTH_COLUMNS`: the ZYX Euler angles of
    its exact ``q_nb`` (deg, heading 0-360).  Anything else is one line saying which formats are allowed."""
    from runner.truth_io import TruthFileError, read_truth

    try:
        truth = read_truth(path)
    except TruthFileError as exc:
        raise ReplayError(f"{exc}; allowed: the truth.parquet of fly or run, or a CSV with "
                          f"{', '.join(TRUTH_COLUMNS)}") from None
    if truth.t_s.size == 0:
        raise ReplayError(f"{path}: no rows; allowed: one row per truth sample")
    e = euler_from_quat(truth.q_nb)
    return {"t_s": np.asarray(truth.t_s, float), "roll_deg": np.degrees(e.roll), "pitch_deg": np.degrees(e.pitch),
            "heading_deg": np.mod(np.degrees(e.heading), 360.0)}


def check_truth_overlap(path, truth: dict, t0: float, t1: float) -> None:
    """The truth must share time with the log, or the comparison would be empty; one-line error."""
    tt = truth["t_s"]
    if not np.any((tt >= t0) & (tt <= t1)):
        raise ReplayError(f"{path}: column 't_s' spans {tt[0]:.3f}..{tt[-1]:.3f} s, outside the log's "
                          f"{t0:.3f}..{t1:.3f} s; allowed: truth on the log's clock")
    if tt[-1] - tt[0] > TRUTH_SPAN_FACTOR * (t1 - t0):
        raise ReplayError(f"{path}: column 't_s' spans {tt[0]:.3f}..{tt[-1]:.3f} s, over {TRUTH_SPAN_FACTOR:g} "
                          f"times the log's {t0:.3f}..{t1:.3f} s; allowed: seconds on the log's clock "
                          "(milliseconds?)")


def error_table(t_s, roll, pitch, heading, truth: dict) -> str:
    """RMS and max roll/pitch/heading errors (deg) at the truth times, scored as ``run`` scores them
    (:mod:`runner.scoring`: the estimate slerped to the truth times, :func:`~runner.scoring.euler_errors`,
    :func:`~runner.scoring.error_stats`): roll and heading only where the true ``|pitch|`` is below
    ``ScoreConfig.heading_pitch_limit`` (80 deg).  The last line says how much was masked."""
    from ahrs.rotations import Euler, quat_from_euler
    from runner.scoring import ScoreConfig, error_stats, euler_errors, slerp_quat

    limit = ScoreConfig().heading_pitch_limit
    tt = truth["t_s"]
    sel = (tt >= t_s[0]) & (tt <= t_s[-1])
    tt = tt[sel]
    q = quat_from_euler(Euler(roll=np.radians(roll), pitch=np.radians(pitch), heading=np.radians(heading)))
    ref = Euler(roll=np.radians(truth["roll_deg"][sel]), pitch=np.radians(truth["pitch_deg"][sel]),
                heading=np.radians(truth["heading_deg"][sel]))
    d = euler_errors(euler_from_quat(slerp_quat(np.asarray(t_s, float), q, tt)), ref, limit)
    lines = ["error   rms_deg   max_deg       n"]
    for name in ("roll", "pitch", "heading"):
        st = error_stats(getattr(d, name))
        if st.n == 0:
            lines.append(f"{name:8s}      n/a       n/a       0")
            continue
        lines.append(f"{name:8s}{st.rms_deg:9.4f}{st.max_deg:10.4f}{st.n:8d}")
    masked = int(np.sum(np.isnan(d.roll)))
    lines.append(f"roll and heading scored where the true |pitch| < {np.degrees(limit):g} deg (as run): "
                 f"{masked} of {tt.size} truth samples masked")
    return "\n".join(lines)


def main(args) -> int:
    # autopilot logs (.bin/.tlog/.ulg): runner/log_import.py (docs/log-formats.md)
    if log_import.is_autopilot_log(args.log):
        return log_import.replay_main(args)
    if not args.meta:
        raise ReplayError(f"{args.log}: --meta META.yaml is required for a CSV/Parquet sensor log")
    if getattr(args, "sensor_class", None) is not None:
        raise ReplayError(f"--sensor-class: applies to autopilot logs (.bin/.tlog/.ulg) only; allowed for "
                          f"{args.log}: its metadata and --settings S.yaml describe the unit")
    arm, overrides = lever_arm_and_settings(args)
    from ahrs.run import run_ahrs

    out, log, meta, increments = read_log_inputs(args.log, args.meta, args.out)
    cal = read_mag_cal(args.mag_cal) if args.mag_cal else None
    truth = read_truth_angles(Path(args.truth)) if args.truth else None
    if truth is not None:
        check_truth_overlap(args.truth, truth, float(log.t_s[0]), float(log.t_s[-1]))
    # the metadata's increments convention decides coning/sculling (ahrs.run.increments_raw)
    meta = dataclasses.replace(meta, increments=increments)
    # the interface timing of the magnetometer and the air data travels in the metadata
    settings = dataclasses.replace(EkfSettings(), lever_arm_m=arm,
                                   mag_latency_s=meta.mag_latency_s, tas_lag_s=meta.tas_lag_s,
                                   gyro_bandwidth_hz=meta.gyro_bandwidth_hz, accel_bandwidth_hz=meta.accel_bandwidth_hz)
    settings = apply_overrides(settings, overrides)
    check_settings(getattr(args, "settings", None), overrides, settings, meta.imu_rate_hz, args.meta)
    gaps = np.diff(log.t_s) > 2.5 / meta.imu_rate_hz
    if np.any(gaps):
        print(f"replay: {int(gaps.sum())} time gaps longer than 2.5 IMU periods; increments are taken to cover "
              "each whole gap")
    try:
        est = run_ahrs(log, meta, settings, args.variant, cal)
    except ValueError as exc:
        raise ReplayError(f"{args.log}: {exc}") from None
    e = euler_from_quat(est.q_nb)
    roll, pitch, heading = np.degrees(e.roll), np.degrees(e.pitch), np.degrees(e.heading)
    sig = np.degrees(est.sigma_att_n)
    cols = [est.t_s, roll, pitch, heading, sig[:, 0], sig[:, 1], sig[:, 2],
            est.rejected_accel.astype(float), est.rejected_mag.astype(float)]
    if not all(np.all(np.isfinite(c)) for c in cols):
        raise ReplayError(f"{args.log}: the filter produced non-finite output; nothing written")
    write_csv_atomic(out, ["t_s", "roll_deg", "pitch_deg", "heading_deg", "sigma_n_deg", "sigma_e_deg",
                           "sigma_d_deg", "rejected_accel", "rejected_mag"], cols)
    print(f"replay: {len(est)} samples, variant {args.variant} -> {out}")
    print_model_check(est)
    if truth is not None:
        print(error_table(est.t_s, roll, pitch, heading, truth))
    warn_date(args.meta, meta.date)
    return 0
