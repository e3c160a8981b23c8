"""What ``ahrs-testbed run`` writes into a run directory, and the resumable campaign directory itself.

Files (all written to a temporary name and renamed, never over an existing file):

``estimate.parquet``
    one row per estimate sample: ``t_s``, ``q_nb_{w,x,y,z}``, ``roll_deg``/``pitch_deg``/``heading_deg``
    (ZYX, true heading 0-360), ``sigma_{n,e,d}_deg`` (one-sigma of the NED attitude error), the gyro bias
    estimate ``gyro_bias_{x,y,z}_dph``, ``gyro_sf_{x,y,z}_ppm`` (scale-factor estimate) and the rejection flags.
``errors.parquet``
    the realized errors (estimate minus exact truth) at the estimate times, deg: roll, pitch, heading
    (NaN where heading is masked near +-90 deg pitch), tilt, eps_D, their one-sigma, NEES, segment.
``seeds/<seed>.json``
    one finished Monte Carlo seed (its flat metrics row); written as soon as the seed finishes so an
    interrupted campaign resumes from them.
``runs.parquet``
    every seed's row, sorted by seed.
``mag_cal.yaml``
    the deviation card calibrated on the compass swing (representative seed).
``filter_settings.yaml``
    what the filter assumed (:mod:`runner.filter_config`), the form ``replay --settings`` reads: with
    ``sensor_log.parquet``, ``sensor_meta.yaml`` and ``mag_cal.yaml`` it replays the run as ``run`` made it.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from ahrs.estimate import Estimate
from ahrs.rotations import euler_from_quat
from runner.results import RunDir, pid_alive
from runner.scoring import ErrorSeries, from_jsonable, to_jsonable
from runner.truth_io import atomic_write

__all__ = [
    "CampaignDir",
    "SeedStore",
    "estimate_table",
    "errors_table",
    "runs_table",
    "write_json",
    "write_mag_cal",
    "write_parquet",
    "write_settings",
]

DPH = math.pi / 180.0 / 3600.0  # rad/s per deg/h
_PARTIAL_RE = re.compile(r"^\.(?P<stamp>\d{8}T\d{6}Z(?:-\d+)?)\.(?P<pid>\d+)\.partial$")


# --------------------------------------------------------------------------- atomic writers


def write_json(path: Path, obj: Any) -> None:
    """Strict JSON: pass :func:`runner.scoring.to_jsonable` output (NaN as ``null``, an infinity as ``"Infinity"``);
    a bare NaN or Infinity, which other JSON readers refuse, is a ValueError here."""
    text = json.dumps(obj, indent=1, allow_nan=False) + "\n"
    atomic_write(Path(path), lambda tmp: tmp.write_text(text))


def write_parquet(path: Path, table: pa.Table) -> None:
    atomic_write(Path(path), lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def estimate_table(est: Estimate) -> pa.Table:
    e = euler_from_quat(est.q_nb)
    sig = np.degrees(est.sigma_att_n)
    cols: dict[str, Any] = {"t_s": est.t_s}
    for i, c in enumerate("wxyz"):
        cols[f"q_nb_{c}"] = est.q_nb[:, i]
    cols["roll_deg"] = np.degrees(e.roll)
    cols["pitch_deg"] = np.degrees(e.pitch)
    cols["heading_deg"] = np.mod(np.degrees(e.heading), 360.0)
    for i, c in enumerate("ned"):
        cols[f"sigma_{c}_deg"] = sig[:, i]
    for i, c in enumerate("xyz"):
        cols[f"gyro_bias_{c}_dph"] = est.gyro_bias_b[:, i] / DPH
    if est.gyro_sf_b is not None:
        for i, c in enumerate("xyz"):
            cols[f"gyro_sf_{c}_ppm"] = est.gyro_sf_b[:, i] * 1e6
    cols["rejected_accel"] = np.asarray(est.rejected_accel, dtype=bool)
    cols["rejected_mag"] = np.asarray(est.rejected_mag, dtype=bool)
    return pa.table(cols).replace_schema_metadata({b"variant": est.variant.encode()})


def errors_table(err: ErrorSeries) -> pa.Table:
    d = np.degrees
    sig = d(err.sigma_euler)
    names = np.array(err.segment_names, dtype=object)
    cols = {
        "t_s": err.t_s,
        "roll_err_deg": d(err.roll),
        "pitch_err_deg": d(err.pitch),
        "heading_err_deg": d(err.heading),
        "tilt_err_deg": d(err.tilt),
        "eps_d_err_deg": d(err.heading_eps),
        "sigma_roll_deg": sig[:, 0],
        "sigma_pitch_deg": sig[:, 1],
        "sigma_heading_deg": sig[:, 2],
        "nees": err.nees,
        "scored": np.asarray(err.scored, dtype=bool),
        "segment": pa.DictionaryArray.from_arrays(
            pa.array(np.asarray(err.segment, dtype=np.int32), pa.int32()), pa.array(list(names), pa.string())
        ),
    }
    return pa.table(cols)


def runs_table(rows: Sequence[Mapping[str, Any]]) -> pa.Table:
    """Per-seed flat metric rows (``seed`` first) -> a table sorted by seed (NaN/inf kept as floats)."""
    rows = sorted(rows, key=lambda r: int(r["seed"]))
    keys: list[str] = ["seed"]
    for r in rows:
        keys += [k for k in r["metrics"] if k not in keys]
    cols: dict[str, Any] = {"seed": pa.array([int(r["seed"]) for r in rows], pa.int64())}
    for k in keys[1:]:
        cols[k] = pa.array([_float(r["metrics"].get(k)) for r in rows], pa.float64())
    cols["wall_s"] = pa.array([_float(r.get("wall_s")) for r in rows], pa.float64())
    return pa.table(cols)


def _float(v) -> float:
    return float("nan") if v is None else float(v)


def write_mag_cal(path: Path, swing) -> None:
    """The deviation card (same form as ``ahrs-testbed calibrate`` writes) plus its heading table."""
    card = {
        "A": np.asarray(swing.cal.A).tolist(),
        "c_nT": (np.asarray(swing.cal.c) * 1e9).tolist(),
        "s": [[float(swing.s[i, 0] * 1e9)] + [float(v) for v in swing.s[i, 1:]] for i in range(2)],
        "note": "m_b = A m_raw + c; s rows: offset (nT), soft-iron (eq. 2)",
        "table": [
            {"compass_raw_deg": float(r), "compass_cal_deg": float(c), "ahrs_deg": float(a)}
            for r, c, a in zip(swing.heading_compass_raw_deg, swing.heading_compass_cal_deg, swing.heading_ahrs_deg,
                               strict=True)
        ],
    }
    text = yaml.safe_dump(card, sort_keys=False)
    atomic_write(Path(path), lambda tmp: tmp.write_text(text))


def write_settings(path: Path, settings) -> None:
    """Filter settings (:class:`ahrs.ekf.EkfSettings`) as the YAML ``replay --settings`` reads."""
    from runner.filter_config import settings_yaml

    text = settings_yaml(settings)
    atomic_write(Path(path), lambda tmp: tmp.write_text(text))


# --------------------------------------------------------------------------- per-seed store


class SeedStore:
    """``seeds/<seed>.json`` in a (partial) run directory: one finished seed per file, written atomically.

    A seed is recorded once: a second result for the same seed (a task that ran twice because its
    worker died after finishing) is compared and dropped, so nothing is double-counted.
    """

    def __init__(self, run_path: Path):
        self.dir = Path(run_path) / "seeds"

    def path(self, seed: int) -> Path:
        return self.dir / f"{int(seed)}.json"

    def load(self) -> dict[int, dict]:
        """Every finished seed on disk; a file that is not a complete row is an error naming it."""
        out: dict[int, dict] = {}
        if not self.dir.is_dir():
            return out
        for p in sorted(self.dir.glob("*.json")):
            try:
                row = from_jsonable(json.loads(p.read_text()))
                seed = int(row["seed"])
                if not isinstance(row["metrics"], dict) or p.stem != str(seed):
                    raise ValueError("seed and file name differ")
            except (ValueError, KeyError, TypeError) as exc:
                raise CampaignDirError(f"{p}: not a finished seed row ({exc}); remove it to rerun that seed") from None
            out[seed] = row
        return out

    def save(self, row: Mapping[str, Any]) -> bool:
        """Write a seed's row; False (and nothing written) when that seed is already recorded."""
        p = self.path(int(row["seed"]))
        if p.exists():
            return False
        self.dir.mkdir(parents=True, exist_ok=True)
        text = json.dumps(to_jsonable(row, exact=True), indent=1, allow_nan=False) + "\n"  # comes back exactly
        try:
            atomic_write(p, lambda tmp: tmp.write_text(text))
        except FileExistsError:
            return False
        return True


# --------------------------------------------------------------------------- the run directory


class CampaignDirError(Exception):
    exit_code = 2


class CampaignDir(RunDir):
    """A :class:`runner.results.RunDir` that a Monte Carlo campaign can resume.

    While running, everything lives in the hidden ``.<stamp>.<pid>.partial`` directory and is renamed to
    ``<stamp>`` only when complete.  On failure or interruption the partial directory is removed, unless
    ``keep_partial()`` says it holds finished seeds: then it stays (hidden, named ``.partial``; nothing
    there looks like a complete run) and ``--resume`` continues from it.
    """

    def __init__(self, root: Path, scenario_name: str, resume: Path | None = None):
        if resume is None:
            super().__init__(root, scenario_name)
            self.resumed = False
            return
        resume = Path(resume)
        m = _PARTIAL_RE.match(resume.name)
        if m is None or not resume.is_dir():
            raise CampaignDirError(
                f"--resume {resume}: not a partial run directory; allowed: a results/<scenario>/.<stamp>.<pid>.partial "
                "directory left by an interrupted campaign"
            )
        if not (resume / "campaign.json").is_file():
            raise CampaignDirError(f"--resume {resume}: campaign.json is missing; nothing to resume from")
        pid = int(m.group("pid"))
        if pid != os.getpid() and pid_alive(pid):
            raise CampaignDirError(f"--resume {resume}: process {pid} is still running this campaign; "
                                   "wait for it or stop it first")
        super().__init__(resume.parent.parent, resume.parent.name, stamp=m.group("stamp"))
        self.path = resume
        self.resumed = True

    def __enter__(self) -> CampaignDir:
        if self.resumed:
            return self
        super().__enter__()
        return self

    def keep_partial(self) -> bool:
        store = self.path / "seeds"
        return (self.path / "campaign.json").is_file() and store.is_dir() and any(store.glob("*.json"))

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            if self.keep_partial():
                self.kept = True
                for p in self.path.glob(".*.part"):  # half-written temporaries of atomic writes
                    p.unlink(missing_ok=True)
                return False
            shutil.rmtree(self.path, ignore_errors=True)
            self.remove_made_dirs()
            return False
        return super().__exit__(exc_type, exc, tb)

    kept = False

