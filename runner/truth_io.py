"""truth.parquet: the on-disk form of :class:`sensors.truth.Truth` (degrees and named columns at the boundary).

The required columns (issue 2) come first, in this order; extra columns carry what the struct needs to
round-trip exactly (angular acceleration, Earth rotation angle, wind, ground flag).  Angles are stored
in degrees but the attitude quaternion and the rates keep full double precision, so reading a file
gives back the struct bit for bit except for lat/lon (stored in degrees: ~1e-16 relative).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ahrs.rotations import euler_from_quat
from runner.output_files import chmod_default
from sensors.truth import Truth

REQUIRED = [
    "t_s",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "v_n_mps",
    "v_e_mps",
    "v_d_mps",
    "q_nb_w",
    "q_nb_x",
    "q_nb_y",
    "q_nb_z",
    "roll_deg",
    "pitch_deg",
    "heading_deg",
    "omega_ib_x_rad_s",
    "omega_ib_y_rad_s",
    "omega_ib_z_rad_s",
    "f_b_x_mps2",
    "f_b_y_mps2",
    "f_b_z_mps2",
    "tas_mps",
    "alt_pressure_m",
    "mach",
    "alpha_deg",
    "beta_deg",
    "nz_g",
    "segment",
]
EXTRA = [
    "omega_dot_ib_x_rad_s2",
    "omega_dot_ib_y_rad_s2",
    "omega_dot_ib_z_rad_s2",
    "earth_angle_rad",
    "wind_n_mps",
    "wind_e_mps",
    "wind_d_mps",
    "on_ground",
]


class TruthFileError(Exception):
    exit_code = 2


def truth_table(truth: Truth) -> pa.Table:
    e = euler_from_quat(truth.q_nb)
    names = np.array(truth.segment_names, dtype=object)
    cols = {
        "t_s": truth.t_s,
        "lat_deg": np.degrees(truth.lat),
        "lon_deg": np.degrees(truth.lon),
        "alt_m": truth.alt,
        "v_n_mps": truth.v_n[:, 0],
        "v_e_mps": truth.v_n[:, 1],
        "v_d_mps": truth.v_n[:, 2],
        "q_nb_w": truth.q_nb[:, 0],
        "q_nb_x": truth.q_nb[:, 1],
        "q_nb_y": truth.q_nb[:, 2],
        "q_nb_z": truth.q_nb[:, 3],
        "roll_deg": np.degrees(e.roll),
        "pitch_deg": np.degrees(e.pitch),
        "heading_deg": np.degrees(e.heading),
        "omega_ib_x_rad_s": truth.omega_ib_b[:, 0],
        "omega_ib_y_rad_s": truth.omega_ib_b[:, 1],
        "omega_ib_z_rad_s": truth.omega_ib_b[:, 2],
        "f_b_x_mps2": truth.f_b[:, 0],
        "f_b_y_mps2": truth.f_b[:, 1],
        "f_b_z_mps2": truth.f_b[:, 2],
        "tas_mps": truth.tas,
        "alt_pressure_m": truth.alt_pressure,
        "mach": truth.mach,
        "alpha_deg": np.degrees(truth.alpha),
        "beta_deg": np.degrees(truth.beta),
        "nz_g": truth.nz_g,
        "segment": pa.DictionaryArray.from_arrays(
            pa.array(truth.segment, pa.int32()), pa.array(list(names), pa.string())
        ),
        "omega_dot_ib_x_rad_s2": truth.omega_dot_ib_b[:, 0],
        "omega_dot_ib_y_rad_s2": truth.omega_dot_ib_b[:, 1],
        "omega_dot_ib_z_rad_s2": truth.omega_dot_ib_b[:, 2],
        "earth_angle_rad": truth.earth_angle,
        "wind_n_mps": truth.wind_n[:, 0],
        "wind_e_mps": truth.wind_n[:, 1],
        "wind_d_mps": truth.wind_n[:, 2],
        "on_ground": truth.on_ground,
    }
    table = pa.table(cols)
    meta = {b"segment_names": "\x1f".join(truth.segment_names).encode()}
    return table.replace_schema_metadata(meta)


def atomic_write(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename onto ``path``; refuses to replace an existing file."""
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path}: already exists; not overwriting it")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    chmod_default(tmp)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_truth(truth: Truth, path: str | Path) -> None:
    """Write ``truth.parquet`` atomically (zstd-compressed)."""
    table = truth_table(truth)
    atomic_write(Path(path), lambda tmp: pq.write_table(table, tmp, compression="zstd"))


def read_truth(path: str | Path) -> Truth:
    """Read a truth.parquet written by :func:`write_truth`; clear errors for anything else."""
    path = Path(path)
    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise TruthFileError(f"{path}: no such file") from None
    except (pa.ArrowInvalid, OSError) as exc:
        raise TruthFileError(f"{path}: not a readable Parquet file ({exc})") from None
    missing = [c for c in REQUIRED + EXTRA if c not in table.column_names]
    if missing:
        raise TruthFileError(f"{path}: column {missing[0]!r} is missing; a truth file has {', '.join(REQUIRED)}")
    col = lambda n: table.column(n).to_numpy()  # noqa: E731
    seg = table.column("segment").combine_chunks()
    if isinstance(seg, pa.DictionaryArray):
        names = [str(s) for s in seg.dictionary.to_pylist()]
        segment = seg.indices.to_numpy().astype(np.int32)
    else:
        names = (table.schema.metadata or {}).get(b"segment_names", b"").decode().split("\x1f")
        segment = np.asarray(seg.to_numpy(), dtype=np.int32)
    stack = lambda *ns: np.stack([col(n) for n in ns], axis=-1)  # noqa: E731
    t_s = col("t_s")
    if t_s.size > 1 and not np.all(np.diff(t_s) > 0):
        raise TruthFileError(f"{path}: column 't_s' must increase strictly")
    return Truth(
        t_s=t_s,
        lat=np.radians(col("lat_deg")),
        lon=np.radians(col("lon_deg")),
        alt=col("alt_m"),
        v_n=stack("v_n_mps", "v_e_mps", "v_d_mps"),
        q_nb=stack("q_nb_w", "q_nb_x", "q_nb_y", "q_nb_z"),
        omega_ib_b=stack("omega_ib_x_rad_s", "omega_ib_y_rad_s", "omega_ib_z_rad_s"),
        omega_dot_ib_b=stack("omega_dot_ib_x_rad_s2", "omega_dot_ib_y_rad_s2", "omega_dot_ib_z_rad_s2"),
        f_b=stack("f_b_x_mps2", "f_b_y_mps2", "f_b_z_mps2"),
        earth_angle=col("earth_angle_rad"),
        tas=col("tas_mps"),
        alt_pressure=col("alt_pressure_m"),
        mach=col("mach"),
        alpha=np.radians(col("alpha_deg")),
        beta=np.radians(col("beta_deg")),
        nz_g=col("nz_g"),
        wind_n=stack("wind_n_mps", "wind_e_mps", "wind_d_mps"),
        segment=segment,
        segment_names=names,
        on_ground=col("on_ground").astype(bool),
    )
