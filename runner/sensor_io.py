"""The sensor-log files: CSV / Parquet log, metadata YAML, realized errors (format: docs/sensor-log.md).

Writing is atomic (a temporary file in the target directory, renamed into place) and never replaces an
existing file.  Reading validates everything and raises :class:`SensorLogError` whose message is one
line naming the file, the column or key, and what is allowed.  In memory the log is
:class:`ahrs.sensor_log.SensorLog` (SI: the file's ``mag_*_nT`` columns are tesla there).
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
import re
from pathlib import Path
from typing import Literal

import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator

from ahrs.geomag import NT
from ahrs.sensor_log import BORESIGHT_LIMIT_DEG, SensorLog, SensorMeta
from runner.config import ConfigError, load_yaml, validate
from runner.truth_io import atomic_write

COLUMNS = [
    "t_s",
    "dtheta_x_rad",
    "dtheta_y_rad",
    "dtheta_z_rad",
    "dv_x_mps",
    "dv_y_mps",
    "dv_z_mps",
    "mag_x_nT",
    "mag_y_nT",
    "mag_z_nT",
    "tas_mps",
    "alt_m",
    "temp_c",
]
OPTIONAL_COLUMNS = ["overrange"]
FORMAT_VERSION = 1

# plausibility limits that catch a wrong unit (deg for rad, g for m/s^2, uT or gauss for nT, ft for m)
RATE_LIMIT_RAD_S = 50.0  # |dtheta| / dt: 2900 deg/s
ACCEL_LIMIT_MPS2 = 2000.0  # |dv| / dt: 200 g
MAG_LIMIT_NT = 1.0e6  # 1 mT; the Earth's field is < 70 000 nT
TAS_RANGE_MPS = (0.0, 1500.0)
ALT_RANGE_M = (-1000.0, 30000.0)
TEMP_RANGE_C = (-100.0, 200.0)
#: flight dates a log may carry: the field model is extrapolated outside its life (a warning), absurd beyond these
DATE_RANGE = (_dt.date(1900, 1, 1), _dt.date(2100, 12, 31))
#: how far the metadata's ``imu_rate_hz`` may be from the rate of the log's timestamps (median interval)
IMU_RATE_TOLERANCE = 0.05


class SensorLogError(Exception):
    """A sensor-log, metadata or realized-errors file is malformed; ``str(err)`` is the one-line message."""

    exit_code = 2


# ------------------------------------------------------------------------------------------------
# log
def log_table(log: SensorLog, overrange: np.ndarray | None = None) -> pa.Table:
    """The log as an Arrow table with the file's column names and units (NaN -> null = empty cell)."""

    def col(x):
        return pa.array(np.asarray(x, dtype=float), type=pa.float64(), from_pandas=True)

    cols = {"t_s": col(log.t_s)}
    for i, a in enumerate("xyz"):
        cols[f"dtheta_{a}_rad"] = col(log.dtheta_b[:, i])
    for i, a in enumerate("xyz"):
        cols[f"dv_{a}_mps"] = col(log.dv_b[:, i])
    for i, a in enumerate("xyz"):
        cols[f"mag_{a}_nT"] = col(log.mag_b[:, i] / NT)
    cols["tas_mps"] = col(log.tas)
    cols["alt_m"] = col(log.alt)
    cols["temp_c"] = col(log.temp_c)
    if overrange is not None:
        cols["overrange"] = pa.array(np.asarray(overrange, dtype=np.uint8), type=pa.uint8())
    return pa.table(cols)


def _write_csv_to(table: pa.Table, tmp: Path) -> None:
    with open(tmp, "wb") as fh:
        fh.write((",".join(table.column_names) + "\n").encode())
        pcsv.write_csv(table, fh, pcsv.WriteOptions(include_header=False, quoting_style="none"))


def write_sensor_log(log: SensorLog, path: str | Path, overrange: np.ndarray | None = None) -> None:
    """Write the log as ``.csv`` or ``.parquet`` (by suffix), atomically; refuses to overwrite."""
    path = Path(path)
    table = log_table(log, overrange)
    writer = _writer_for(path, table)
    atomic_write(path, writer)


def _writer_for(path: Path, table: pa.Table):
    if path.suffix == ".csv":
        return lambda tmp: _write_csv_to(table, tmp)
    if path.suffix == ".parquet":
        return lambda tmp: pq.write_table(table, tmp, compression="zstd")
    raise SensorLogError(f"{path}: unknown sensor-log suffix {path.suffix!r}; allowed: .csv, .parquet")


def _read_table(path: Path) -> pa.Table:
    if not path.is_file():
        raise SensorLogError(f"{path}: no such file")
    if path.suffix == ".parquet":
        try:
            return pq.read_table(path)
        except (pa.ArrowInvalid, OSError) as exc:
            raise SensorLogError(f"{path}: not a readable Parquet file ({str(exc).splitlines()[0]})") from None
    if path.suffix == ".csv":
        with open(path, "rb") as fh:
            header = fh.readline().decode("utf-8", errors="replace").strip().split(",")
        names = [h.strip().strip('"') for h in header]
        _check_columns(path, names)
        types = {n: pa.float64() for n in COLUMNS}
        types["overrange"] = pa.uint8()
        try:
            return pcsv.read_csv(
                path,
                convert_options=pcsv.ConvertOptions(
                    column_types=types, strings_can_be_null=True, null_values=[""], quoted_strings_can_be_null=True
                ),
            )
        except pa.ArrowInvalid as exc:
            msg = str(exc).splitlines()[0]
            num = re.search(r"column #(\d+)", msg)
            col = names[int(num.group(1))] if num and int(num.group(1)) < len(names) else None
            col = col or next((n for n in names if f"'{n}'" in msg), None)
            where = f"column {col!r}: " if col else ""
            allowed = "an integer 0-63 (bit mask) on every row" if col == "overrange" else \
                "decimal numbers or an empty cell"
            raise SensorLogError(
                f"{path}: {where}unreadable value ({msg}); allowed: {allowed}"
            ) from None
    raise SensorLogError(f"{path}: unknown sensor-log suffix {path.suffix!r}; allowed: .csv, .parquet")


def _check_columns(path: Path, names: list[str]) -> None:
    for n in names:
        if n not in COLUMNS and n not in OPTIONAL_COLUMNS:
            raise SensorLogError(f"{path}: unknown column {n!r}; allowed: {', '.join(COLUMNS + OPTIONAL_COLUMNS)}")
    for n in COLUMNS:
        if n not in names:
            raise SensorLogError(f"{path}: column {n!r} is missing; a sensor log has {', '.join(COLUMNS)}")
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SensorLogError(f"{path}: column {sorted(dup)[0]!r} appears twice")


def _num(path: Path, table: pa.Table, name: str) -> np.ndarray:
    c = table.column(name)
    if not (pa.types.is_floating(c.type) or pa.types.is_integer(c.type)):
        raise SensorLogError(f"{path}: column {name!r} has type {c.type}; allowed: numbers (empty = absent)")
    x = c.cast(pa.float64()).to_numpy(zero_copy_only=False)
    return np.where(np.isnan(x), np.nan, x)


def _bad(path, name, rows, what):
    i = int(np.flatnonzero(rows)[0])
    return SensorLogError(f"{path}: column {name!r}, row {i + 1}: {what}")


def read_sensor_log_full(path: str | Path) -> tuple[SensorLog, np.ndarray | None]:
    """Read and validate a log (CSV or Parquet); returns the log and the ``overrange`` column (or None)."""
    path = Path(path)
    table = _read_table(path)
    _check_columns(path, table.column_names)
    n = table.num_rows
    if n < 2:
        raise SensorLogError(f"{path}: {n} rows; a sensor log needs at least 2")
    x = {name: _num(path, table, name) for name in COLUMNS}
    t = x["t_s"]
    if np.any(~np.isfinite(t)):
        raise _bad(path, "t_s", ~np.isfinite(t), "empty or non-finite; allowed: a time in s on every row")
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise _bad(path, "t_s", np.concatenate([[False], dt <= 0]), "not increasing; allowed: strictly increasing s")
    dt_row = np.concatenate([[np.median(dt)], dt])
    groups = (
        ("dtheta", "rad", RATE_LIMIT_RAD_S, "rad per interval (|dtheta|/dt < 50 rad/s)"),
        ("dv", "mps", ACCEL_LIMIT_MPS2, "m/s per interval (|dv|/dt < 2000 m/s^2)"),
    )
    arrays = {}
    for pre, unit, lim, allowed in groups:
        names = [f"{pre}_{a}_{unit}" for a in "xyz"]
        v = np.stack([x[nm] for nm in names], axis=1)
        _check_triplet(path, names, v)
        for i, nm in enumerate(names):
            bad = np.isinf(v[:, i]) | (np.abs(np.nan_to_num(v[:, i])) / dt_row > lim)
            if np.any(bad):
                raise _bad(path, nm, bad, f"{float(v[bad, i][0]):g} is implausible; allowed: {allowed} (wrong unit?)")
        arrays[pre] = v
    names = [f"mag_{a}_nT" for a in "xyz"]
    m = np.stack([x[nm] for nm in names], axis=1)
    _check_triplet(path, names, m)
    for i, nm in enumerate(names):
        bad = np.isinf(m[:, i]) | (np.abs(np.nan_to_num(m[:, i])) > MAG_LIMIT_NT)
        if np.any(bad):
            raise _bad(path, nm, bad,
                       f"{float(m[bad, i][0]):g} is implausible; allowed: nT, |value| < 1e6 (wrong unit?)")
    for nm, (lo, hi), unit in (
        ("tas_mps", TAS_RANGE_MPS, "m/s"),
        ("alt_m", ALT_RANGE_M, "m"),
        ("temp_c", TEMP_RANGE_C, "degC"),
    ):
        v = x[nm]
        bad = np.isinf(v) | (np.nan_to_num(v, nan=lo) < lo) | (np.nan_to_num(v, nan=lo) > hi)
        if np.any(bad):
            raise _bad(path, nm, bad,
                       f"{float(v[bad][0]):g} is out of range; allowed: {lo:g} to {hi:g} {unit} or empty")
    over = None
    if "overrange" in table.column_names:
        o = table.column("overrange")
        if o.null_count:
            raise SensorLogError(f"{path}: column 'overrange' has empty cells; allowed: an integer 0-63 on every row")
        ov = o.cast(pa.int64()).to_numpy()
        if np.any((ov < 0) | (ov > 63)):
            raise _bad(path, "overrange", (ov < 0) | (ov > 63), "allowed: an integer 0-63 (bit mask)")
        over = ov.astype(np.uint8)
    log = SensorLog(
        t_s=t,
        dtheta_b=arrays["dtheta"],
        dv_b=arrays["dv"],
        mag_b=m * NT,
        tas=x["tas_mps"],
        alt=x["alt_m"],
        temp_c=x["temp_c"],
    )
    return log, over


def _check_triplet(path: Path, names: list[str], v: np.ndarray) -> None:
    nan = np.isnan(v)
    partial = nan.any(axis=1) & ~nan.all(axis=1)
    if np.any(partial):
        i = int(np.flatnonzero(partial)[0])
        nm = names[int(np.flatnonzero(nan[i])[0])]
        raise SensorLogError(
            f"{path}: column {nm!r}, row {i + 1}: empty while {', '.join(names)} are not; "
            "allowed: all three present or all three empty"
        )


def read_sensor_log(path: str | Path) -> SensorLog:
    """Read and validate a sensor log (CSV or Parquet by suffix)."""
    return read_sensor_log_full(path)[0]


# ------------------------------------------------------------------------------------------------
# metadata
class MetaFile(BaseModel):
    """The metadata YAML beside a log (docs/sensor-log.md).  Strict: ``imu_rate_hz: true`` or
    ``lat_deg: "40.1"`` is an error, not a 1 Hz log or a silently converted string."""

    model_config = ConfigDict(extra="forbid", strict=True)
    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=360)
    date: _dt.date
    imu_rate_hz: float = Field(gt=0, le=10000)
    start_heading_deg: float | None = Field(None, ge=0, lt=360)
    alt_m: float = Field(0.0, ge=-1000, le=30000)
    increments: Literal["rotvec", "raw"] = "rotvec"
    mag_latency_s: float = Field(0.0, ge=0, le=1.0)
    tas_lag_s: float = Field(0.0, ge=0, le=5.0)
    gyro_bandwidth_hz: float = Field(0.0, ge=0, le=100000)
    accel_bandwidth_hz: float = Field(0.0, ge=0, le=100000)
    imu_boresight_roll_deg: float = 0.0
    imu_boresight_pitch_deg: float = 0.0
    imu_boresight_yaw_deg: float = 0.0
    imu_boresight_sigma_deg: float = Field(0.0, ge=0, le=1.0)
    format_version: int = Field(FORMAT_VERSION, ge=1, le=FORMAT_VERSION)

    @field_validator("date")
    @classmethod
    def _date_plausible(cls, v: _dt.date) -> _dt.date:
        if not DATE_RANGE[0] <= v <= DATE_RANGE[1]:
            raise ValueError(f"{v.isoformat()} is implausible; allowed: a flight date from {DATE_RANGE[0].isoformat()} "
                             f"to {DATE_RANGE[1].isoformat()} (the WMM2025 field is extrapolated outside 2025-2029)")
        return v

    @field_validator("imu_boresight_roll_deg", "imu_boresight_pitch_deg", "imu_boresight_yaw_deg")
    @classmethod
    def _boresight_small(cls, v: float) -> float:
        if not (math.isfinite(v) and abs(v) <= BORESIGHT_LIMIT_DEG):
            lim = f"{BORESIGHT_LIMIT_DEG:g}"
            raise ValueError(
                f"{v!r} deg is out of range; allowed -{lim}..{lim} deg (the filter's per-axis saturation check and "
                "gyro scale-factor states assume IMU axes close to body axes)")
        return v


def meta_dict(meta: SensorMeta, increments: str = "rotvec") -> dict:
    d = {
        "format_version": FORMAT_VERSION,
        "lat_deg": float(meta.lat_deg),
        "lon_deg": float(meta.lon_deg),
        "date": meta.date.isoformat(),
        "imu_rate_hz": float(meta.imu_rate_hz),
        "alt_m": float(meta.alt_m),
        "increments": increments,
        "mag_latency_s": float(meta.mag_latency_s),
        "tas_lag_s": float(meta.tas_lag_s),
        "gyro_bandwidth_hz": float(meta.gyro_bandwidth_hz),
        "accel_bandwidth_hz": float(meta.accel_bandwidth_hz),
        "imu_boresight_roll_deg": float(meta.imu_boresight_roll_deg),
        "imu_boresight_pitch_deg": float(meta.imu_boresight_pitch_deg),
        "imu_boresight_yaw_deg": float(meta.imu_boresight_yaw_deg),
        "imu_boresight_sigma_deg": float(meta.imu_boresight_sigma_deg),
    }
    if meta.start_heading_deg is not None:
        d["start_heading_deg"] = float(meta.start_heading_deg)
    return d


def write_meta(meta: SensorMeta, path: str | Path, increments: str = "rotvec") -> None:
    """Write the metadata YAML atomically; refuses to overwrite."""
    text = yaml.safe_dump(meta_dict(meta, increments), sort_keys=False)
    atomic_write(Path(path), lambda tmp: tmp.write_text(text))


#: what a metadata file is, for the messages about a file that is not one
META_WHAT = "the metadata YAML beside the log (sensor_meta.yaml: lat_deg, lon_deg, date, imu_rate_hz, ...)"


def read_meta_full(path: str | Path) -> tuple[SensorMeta, str]:
    """Read and validate a metadata YAML; returns the meta and the increments convention."""
    path = Path(path)
    if not path.is_file():
        raise SensorLogError(f"{path}: no such file")
    with path.open("rb") as fh:
        parquet = fh.read(4) == b"PAR1"
    if parquet or path.suffix.lower() in (".csv", ".parquet"):
        raise SensorLogError(f"{path}: a sensor log ({'Parquet' if parquet else path.suffix.lstrip('.').upper()}), "
                             f"not its metadata; allowed: {META_WHAT}")
    try:
        data, lines = load_yaml(path, META_WHAT)
        if not isinstance(data, dict):
            raise SensorLogError(f"{path}: not sensor metadata (the document is a {type(data).__name__}); "
                                 f"allowed: {META_WHAT}")
        if isinstance(data, dict) and isinstance(data.get("date"), str):
            try:
                data["date"] = _dt.date.fromisoformat(data["date"])
            except ValueError:
                pass
        m: MetaFile = validate(MetaFile, data, lines, str(path))  # type: ignore[assignment]
    except ConfigError as exc:
        raise SensorLogError(str(exc)) from None
    meta = SensorMeta(
        lat_deg=m.lat_deg,
        lon_deg=m.lon_deg,
        date=m.date,
        imu_rate_hz=m.imu_rate_hz,
        start_heading_deg=m.start_heading_deg,
        alt_m=m.alt_m,
        mag_latency_s=m.mag_latency_s,
        tas_lag_s=m.tas_lag_s,
        gyro_bandwidth_hz=m.gyro_bandwidth_hz,
        accel_bandwidth_hz=m.accel_bandwidth_hz,
        imu_boresight_roll_deg=m.imu_boresight_roll_deg,
        imu_boresight_pitch_deg=m.imu_boresight_pitch_deg,
        imu_boresight_yaw_deg=m.imu_boresight_yaw_deg,
        imu_boresight_sigma_deg=m.imu_boresight_sigma_deg,
    )
    return meta, m.increments


def read_meta(path: str | Path) -> SensorMeta:
    """Read and validate a metadata YAML."""
    return read_meta_full(path)[0]


def check_imu_rate(meta_path, imu_rate_hz: float, log_path, t_s: np.ndarray) -> None:
    """The metadata's ``imu_rate_hz`` against the rates the log's timestamps show: ``1 / median(dt)``, and the
    mean rate over the intervals that are no gap (under 2.5 medians; a scheduler that alternates 4- and 6-ms
    intervals has its median on one of them).  Farther than :data:`IMU_RATE_TOLERANCE` from both is a one-line
    :class:`SensorLogError` naming the metadata file (the filter would take every increment for the wrong
    interval)."""
    dt = np.diff(np.asarray(t_s, dtype=float))
    if dt.size == 0:
        return
    med = float(np.median(dt))
    rates = [1.0 / med]
    steady = dt[(dt > 0.0) & (dt < 2.5 * med)]
    if steady.size:
        rates.append(1.0 / float(np.mean(steady)))
    if all(abs(float(imu_rate_hz) - r) > IMU_RATE_TOLERANCE * r for r in rates):
        raise SensorLogError(
            f"{meta_path}: imu_rate_hz: {float(imu_rate_hz):g} Hz contradicts the timestamps of {log_path} "
            f"({rates[0]:.4g} Hz from the median interval, {rates[-1]:.4g} Hz from the mean); allowed: within "
            f"{100 * IMU_RATE_TOLERANCE:g} % of the timestamps' rate")


def date_warning(source, date: _dt.date) -> str | None:
    """The one-line warning for a flight date outside the geomagnetic model's life (WMM2025: 2025-2029), whose
    field and declination are then extrapolated; None inside it.  (Dates outside :data:`DATE_RANGE` are
    refused where they are read.)"""
    from runner.scenario import in_wmm_life

    if in_wmm_life(date):
        return None
    return (f"WARNING: {source}: date {date.isoformat()} is outside the WMM2025 model's life (2025-01-01 to "
            "2029-12-31); its field and declination are extrapolated (heading less accurate)")


# ------------------------------------------------------------------------------------------------
# realized errors
def _finite(x):
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def realized_text(realized, fmt: str = "yaml") -> str:
    """The static realized errors as YAML or JSON text (deterministic)."""
    d = _finite(realized.to_dict())
    if fmt == "json":
        return json.dumps(d, indent=1, sort_keys=False) + "\n"
    return yaml.safe_dump(d, sort_keys=False)


def series_table(realized) -> pa.Table:
    """The per-row error series (bias actually applied, temperature, flags, sample instants) as a table."""
    s = realized.series
    cols = {"t_s": s.t_s, "sample_time_s": s.sample_time_s, "temp_true_c": s.temp_true_c}
    for i, a in enumerate("xyz"):
        cols[f"gyro_bias_{a}_rad_s"] = s.gyro_bias_s[:, i]
    for i, a in enumerate("xyz"):
        cols[f"accel_bias_{a}_mps2"] = s.accel_bias_s[:, i]
    bits = (s.gyro_overrange * np.array([1, 2, 4])).sum(1) + (s.accel_overrange * np.array([8, 16, 32])).sum(1)
    cols["overrange"] = pa.array(bits.astype(np.uint8), pa.uint8())
    return pa.table(cols)


# ------------------------------------------------------------------------------------------------
# a whole sense run
SENSE_FILES = {
    "parquet": "sensor_log.parquet",
    "csv": "sensor_log.csv",
    "meta": "sensor_meta.yaml",
    "errors": "realized_errors.yaml",
    "series": "realized_series.parquet",
    "settings": "filter_settings.yaml",  # what the filter assumes for this unit (runner.filter_config)
}


def write_sense_outputs(
    out_dir: str | Path, log: SensorLog, meta: SensorMeta, realized, formats: tuple[str, ...] = ("parquet", "csv"),
    settings=None,
) -> dict[str, Path]:
    """Write log (each format), metadata, realized errors and their series into ``out_dir``, all or nothing;
    with ``settings`` (:class:`ahrs.ekf.EkfSettings`) also ``filter_settings.yaml``.

    Every target is checked first: if any exists nothing is written.  Each file is written to a
    temporary name and all are renamed only after every write succeeded.
    """
    out = Path(out_dir)
    keys = (*formats, "meta", "errors", "series") + (("settings",) if settings is not None else ())
    targets = {k: out / SENSE_FILES[k] for k in keys}
    for p in targets.values():
        if p.exists():
            raise SensorLogError(f"{p}: already exists; not overwriting it (choose another --out)")
    table = log_table(log, realized.overrange)
    writers = {k: _writer_for(targets[k], table) for k in formats}
    meta_text = yaml.safe_dump(meta_dict(meta, realized.increments), sort_keys=False)
    writers["meta"] = lambda tmp: tmp.write_text(meta_text)
    err_text = realized_text(realized)
    writers["errors"] = lambda tmp: tmp.write_text(err_text)
    st = series_table(realized)
    writers["series"] = lambda tmp: pq.write_table(st, tmp, compression="zstd")
    if settings is not None:
        from runner.filter_config import settings_yaml

        settings_text = settings_yaml(settings)
        writers["settings"] = lambda tmp: tmp.write_text(settings_text)
    out.mkdir(parents=True, exist_ok=True)
    staged: list[tuple[Path, Path]] = []
    try:
        for k, w in writers.items():
            tmp = out / f".{targets[k].name}.part"
            tmp.unlink(missing_ok=True)
            w(tmp)
            staged.append((tmp, targets[k]))
        for _, final in staged:
            if final.exists():
                raise SensorLogError(f"{final}: appeared while writing; not overwriting it")
        for tmp, final in staged:
            tmp.replace(final)
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        for k in writers:
            (out / f".{targets[k].name}.part").unlink(missing_ok=True)
        raise
    return targets


def csv_bytes(log: SensorLog, overrange: np.ndarray | None = None) -> bytes:
    """The CSV form of a log, in memory (for tests and small tools)."""
    table = log_table(log, overrange)
    buf = io.BytesIO()
    buf.write((",".join(table.column_names) + "\n").encode())
    pcsv.write_csv(table, buf, pcsv.WriteOptions(include_header=False, quoting_style="none"))
    return buf.getvalue()


__all__ = [
    "COLUMNS",
    "SensorLogError",
    "check_imu_rate",
    "date_warning",
    "read_meta",
    "read_meta_full",
    "read_sensor_log",
    "read_sensor_log_full",
    "write_meta",
    "write_sensor_log",
    "write_sense_outputs",
]
