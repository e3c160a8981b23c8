"""Stream a run to Rerun (0.41): 3-D aircraft at true and estimated attitude, flight path, attitude and
error plots with the filter's +-3 sigma, raw sensors, innovations, gating events and maneuver segments.

Everything time-varying is sent with columnar ``rr.send_columns`` on the ``time`` timeline (seconds
since the start of the run); one call per entity, so an hour at 200 Hz streams in seconds.

Display frame
    3-D views use ``d`` = the local East-North-Up tangent plane at the first truth sample, metres
    (``rr.ViewCoordinates.RIGHT_HAND_Z_UP``: x East, y North, z Up).  Positions come from
    lat/lon/alt through ECEF and ``C_ne`` of the origin (exact, not flat-Earth);
    attitudes are ``q_db = q_dn * q_nb`` with the fixed ``C_dn`` = NED -> ENU.  The aircraft mesh is
    defined in body FRD (x nose, y right wing, z down).

Entity layout (all under the recording root)::

    world/path                  LineStrips3D, static: the true flight path
    world/aircraft              Transform3D (translation, quaternion) of the truth, 3-D rate
    world/aircraft/mesh         Mesh3D, static (scaled up so it is visible at path scale)
    attitude/truth[/mesh]       truth attitude, left;    attitude/estimate[/mesh]: estimate, right
    attitude_deg/{roll,pitch,heading}        Scalars [truth, estimate]
    error_deg/{roll,pitch,heading,tilt,eps_D} Scalars [error, +3 sigma, -3 sigma]
    sensors/{gyro_dps,accel_mps2}            Scalars [x, y, z] from the increments
    sensors/mag_uT                           Scalars [x, y, z] on rows with a sample
    sensors/{tas_mps,alt_m,temp_c}           Scalars
    innovations/{accel_mps2,mag_nT}          Scalars [x, y, z] where an update was attempted
    gating/{accel,mag}                       Scalars (points) = 1 where the gate rejected the update
    maneuver/segment                         StateChange at each segment start
    events                                   TextLog: segment starts, gate rejections, run events
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ahrs import earth
from ahrs.estimate import Estimate
from ahrs.rotations import quat_from_dcm, quat_mul, quat_to_xyzw
from ahrs.sensor_log import SensorLog
from runner.output_files import chmod_default
from runner.scoring import ErrorSeries, compute_errors, truth_at
from sensors.truth import Truth

__all__ = [
    "C_DN",
    "RerunTarget",
    "aircraft_mesh",
    "build_blueprint",
    "check_target",
    "display_frame",
    "log_run",
    "parse_target",
]

DEFAULT_CONNECT_URL = "rerun+http://127.0.0.1:9876/proxy"
TIMELINE = "time"
C_DN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # NED -> ENU display frame
TRUTH_RGB = (40, 80, 170)
EST_RGB = (235, 120, 30)
ERR_RGB = (180, 30, 60)
BAND_RGB = (120, 150, 200)
XYZ_RGB = [(220, 60, 60), (50, 160, 70), (60, 90, 220)]


# --------------------------------------------------------------------------- target


@dataclasses.dataclass(frozen=True)
class RerunTarget:
    """Where the stream goes: ``mode`` is 'spawn' (``arg`` = viewer port, None: Rerun's 9876), 'save' (``arg`` =
    .rrd path) or 'connect' (``arg`` = URL)."""

    mode: str
    arg: str | None = None


def parse_target(target: str | Sequence[str] | RerunTarget, allow_none: bool = False) -> RerunTarget | None:
    """``"spawn [PORT]"``, ``"save PATH.rrd"``, ``"connect [URL]"`` (a string or the argv words) -> RerunTarget;
    with ``allow_none``, also ``"none"`` -> None (no recording).

    Raises ValueError with one line naming what is allowed.
    """
    if isinstance(target, RerunTarget):
        words = [target.mode] + ([target.arg] if target.arg else [])
    elif isinstance(target, str):
        words = target.split(maxsplit=1)
    else:
        words = [str(w) for w in target]
    allowed = "--rerun: expected 'spawn [PORT]', 'save PATH.rrd'" + (
        ", 'connect [URL]' or 'none'" if allow_none else " or 'connect [URL]'")
    if not words:
        raise ValueError(f"{allowed}, got nothing")
    if allow_none and words == ["none"]:
        return None
    mode, rest = words[0], words[1:]
    if mode == "spawn" and not rest:
        return RerunTarget("spawn")
    if mode == "spawn" and len(rest) == 1 and rest[0].isdigit() and 0 < int(rest[0]) < 65536:
        return RerunTarget("spawn", rest[0])
    if mode == "save" and len(rest) == 1 and rest[0].strip():
        if not rest[0].endswith(".rrd"):
            raise ValueError(f"{allowed}; the save path must end in .rrd, got {rest[0]!r}")
        return RerunTarget("save", rest[0])
    if mode == "connect" and len(rest) <= 1:
        return RerunTarget("connect", rest[0] if rest else DEFAULT_CONNECT_URL)
    raise ValueError(f"{allowed}, got {' '.join(words)!r}")


class RerunUnavailable(Exception):
    """Nothing to stream to: no Rerun Viewer executable for 'spawn', no viewer answering for 'connect'."""


def check_target(tgt: RerunTarget, timeout_s: float = 2.0) -> None:
    """What can be checked before the work: for 'spawn', a viewer already listening on its port (Rerun then
    streams to it and starts none), else the ``rerun`` executable on PATH and a display to open it on; for
    'connect', a server answering at the URL's host and port ('save' is the caller's to check).

    Raises ValueError for a malformed URL and :class:`RerunUnavailable` when there is nothing to stream to,
    each one line naming the option and what is allowed.
    """
    import shutil
    from urllib.parse import urlsplit

    from runner.netcheck import tcp_answers

    other = "or --rerun save PATH.rrd (open it later with: rerun PATH.rrd) or --rerun none"
    if tgt.mode == "spawn" and tcp_answers("127.0.0.1", int(tgt.arg or 9876), 0.5) is None:
        return  # a viewer (or a tunnel to one) is there already
    if tgt.mode == "spawn" and shutil.which("rerun") is None:
        raise RerunUnavailable(f"--rerun spawn: no Rerun Viewer executable 'rerun' on PATH; allowed: spawn with the "
                               f"viewer on PATH (e.g. the virtualenv's bin directory), {other}")
    if tgt.mode == "spawn" and sys.platform.startswith("linux") and not any(
            os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")):
        raise RerunUnavailable(f"--rerun spawn: no display for the viewer (DISPLAY and WAYLAND_DISPLAY are not set); "
                               f"allowed: spawn where a display is, --rerun connect URL of a viewer elsewhere, {other}")
    if tgt.mode != "connect":
        return
    url = str(tgt.arg)
    try:
        u = urlsplit(url)
        host, port = u.hostname, u.port or 9876
    except ValueError:  # e.g. a port out of range
        host = port = None
    if not host or not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
        raise ValueError(f"--rerun connect {url}: not a Rerun URL; allowed: rerun+http://HOST:PORT/proxy "
                         f"(default {DEFAULT_CONNECT_URL})")
    exc = tcp_answers(host, port, timeout_s)
    if exc is not None:
        raise RerunUnavailable(f"--rerun connect {url}: no Rerun Viewer answers at {host}:{port} ({exc}); allowed: a "
                               f"running viewer or server (start one with: rerun), {other}")


# --------------------------------------------------------------------------- geometry


def aircraft_mesh(length_m: float = 15.0) -> tuple[np.ndarray, np.ndarray]:
    """A simple F-16-like mesh in body FRD (x nose, y right, z down), centred near the CG.

    Returns ``(vertices (V, 3), triangles (T, 3))``: a diamond-section fuselage with a pointed nose,
    cropped-delta wings, horizontal tails and a vertical fin (the fin points up, i.e. to -z).
    """
    s = length_m / 15.0
    v: list[tuple[float, float, float]] = []
    tris: list[tuple[int, int, int]] = []

    def add(points, faces):
        base = len(v)
        v.extend(points)
        tris.extend((a + base, b + base, c + base) for a, b, c in faces)

    # fuselage: nose at +7.5, tail at -7.5; diamond sections at x = 4.5, -6.5
    w, h = 0.6, 0.7
    sec = [
        (4.5, 0, -h),
        (4.5, w, 0),
        (4.5, 0, h),
        (4.5, -w, 0),
        (-6.5, 0, -h),
        (-6.5, w, 0),
        (-6.5, 0, h),
        (-6.5, -w, 0),
        (7.5, 0, 0),
        (-7.5, 0, 0),
    ]
    faces = []
    for k in range(4):
        a, b = k, (k + 1) % 4
        faces += [(8, a, b), (a, a + 4, b + 4), (a, b + 4, b), (9, b + 4, a + 4)]
    add(sec, faces)
    # wings (double-sided triangles in the z = 0 plane): root 1.5 .. -3.5, tip at y = +-4.7
    for sgn in (1.0, -1.0):
        add(
            [(1.5, sgn * w, 0.0), (-3.5, sgn * w, 0.0), (-2.5, sgn * 4.7, 0.0), (-3.5, sgn * 4.7, 0.0)],
            [(0, 1, 2), (1, 3, 2)],
        )
        # horizontal tails
        add([(-5.2, sgn * w, 0.1), (-7.3, sgn * w, 0.1), (-7.3, sgn * 2.8, 0.1)], [(0, 1, 2)])
    # vertical fin, up = -z
    add([(-4.0, 0.0, -h), (-7.3, 0.0, -h), (-7.0, 0.0, -3.6), (-6.0, 0.0, -3.6)], [(0, 1, 2), (0, 2, 3)])
    return np.asarray(v, dtype=np.float32) * s, np.asarray(tris, dtype=np.uint32)


def display_frame(truth: Truth) -> tuple[np.ndarray, np.ndarray]:
    """Truth positions (N, 3) in the ENU display frame at the first sample, and ``q_db`` (N, 4)."""
    p_e = earth.ecef_from_lla(truth.lat, truth.lon, truth.alt)
    C_ne0 = earth.C_ne(truth.lat[0], truth.lon[0])
    p_n = (p_e - p_e[0]) @ C_ne0.T
    p_d = p_n @ C_DN.T
    return p_d, quat_display(truth.q_nb)


def quat_display(q_nb: np.ndarray) -> np.ndarray:
    """``q_db = q_dn * q_nb``: attitude of the body in the ENU display frame."""
    q_dn = quat_from_dcm(C_DN)
    return quat_mul(np.broadcast_to(q_dn, np.shape(q_nb)), q_nb)


# --------------------------------------------------------------------------- logging helpers


def _stride(t: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Indices thinning ``t`` to at most ``rate_hz`` (all when None)."""
    if rate_hz is None or t.size < 2:
        return np.arange(t.size)
    dt = float(np.median(np.diff(t)))
    step = max(1, int(round(1.0 / (rate_hz * dt)))) if dt > 0 else 1
    return np.arange(0, t.size, step)


def _rgb(c) -> list[int]:
    return [int(c[0]), int(c[1]), int(c[2]), 255]


def _series(rec, rr, path: str, t: np.ndarray, cols: np.ndarray, names: Sequence[str], colors, points=False):
    """One entity with ``len(names)`` scalar series, static styling, columnar data."""
    cols = np.asarray(cols, dtype=np.float64)
    if cols.ndim == 1:
        cols = cols[:, None]
    style = rr.SeriesPoints if points else rr.SeriesLines
    kw: dict[str, Any] = {"names": list(names), "colors": [_rgb(c) for c in colors]}
    if points:
        kw["marker_sizes"] = [3.0] * len(names)
    rec.log(path, style(**kw), static=True)
    if t.size == 0:
        return
    rr.send_columns(
        path,
        indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))],
        columns=rr.Scalars.columns(scalars=cols),
        recording=rec,
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the True runs of a boolean array."""
    m = np.asarray(mask, dtype=bool).astype(np.int8)
    d = np.diff(np.concatenate([[0], m, [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def _normalize_events(events) -> list[tuple[float, str, str]]:
    out = []
    for ev in events or []:
        if isinstance(ev, Mapping):
            out.append((float(ev["t_s"]), str(ev.get("level", "INFO")), str(ev["text"])))
        elif len(ev) == 2:
            out.append((float(ev[0]), "INFO", str(ev[1])))
        else:
            out.append((float(ev[0]), str(ev[1]), str(ev[2])))
    return out


# --------------------------------------------------------------------------- blueprint


def build_blueprint():
    """The viewer layout: 3-D views and the maneuver timeline left, attitude plots middle, tabs right."""
    import rerun.blueprint as rrb

    ts = rrb.TimeSeriesView
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="/attitude", name="Attitude: truth (blue, left) | estimate (orange, right)"),
                rrb.Spatial3DView(origin="/world", name="Flight path (ENU display frame, m)"),
                rrb.StateTimelineView(origin="/maneuver", name="Maneuver segment"),
                row_shares=[3, 3, 1],
            ),
            rrb.Vertical(
                ts(origin="/attitude_deg/roll", name="Roll (deg)"),
                ts(origin="/attitude_deg/pitch", name="Pitch (deg)"),
                ts(origin="/attitude_deg/heading", name="Heading (deg)"),
            ),
            rrb.Tabs(
                rrb.Vertical(
                    ts(origin="/error_deg/roll", name="Roll error ±3σ (deg)"),
                    ts(origin="/error_deg/pitch", name="Pitch error ±3σ (deg)"),
                    ts(origin="/error_deg/heading", name="Heading error ±3σ (deg)"),
                    ts(origin="/error_deg/tilt", name="Tilt |eps_NE| 3σ (deg)"),
                    ts(origin="/error_deg/eps_D", name="eps_D ±3σ (deg)"),
                    name="Errors",
                ),
                rrb.Vertical(
                    ts(origin="/sensors/gyro_dps", name="Gyro (deg/s)"),
                    ts(origin="/sensors/accel_mps2", name="Accelerometer (m/s²)"),
                    ts(origin="/sensors/mag_uT", name="Magnetometer (µT)"),
                    rrb.Horizontal(
                        ts(origin="/sensors/tas_mps", name="TAS (m/s)"),
                        ts(origin="/sensors/alt_m", name="Pressure alt (m)"),
                        ts(origin="/sensors/temp_c", name="Temp (°C)"),
                    ),
                    name="Sensors",
                ),
                rrb.Vertical(
                    ts(origin="/innovations/accel_mps2", name="Accel innovation (m/s²)"),
                    ts(origin="/innovations/mag_nT", name="Mag innovation (nT)"),
                    ts(origin="/gating", name="Gate rejections"),
                    rrb.TextLogView(origin="/events", name="Events"),
                    name="Filter",
                ),
            ),
            column_shares=[3, 3, 3],
        ),
        collapse_panels=False,
    )


# --------------------------------------------------------------------------- main entry


def log_run(
    truth: Truth,
    estimate: Estimate,
    sensor_log: SensorLog | None,
    events: Sequence[Any] | None,
    target: str | Sequence[str] | RerunTarget,
    *,
    err: ErrorSeries | None = None,
    application_id: str = "ahrs-testbed",
    recording_id: str | None = None,
    rate_3d_hz: float | None = 25.0,
    rate_scalar_hz: float | None = None,
    mesh_scale_path: float = 40.0,
    overwrite: bool = False,
):
    """Stream a run to Rerun and return the ``rr.RecordingStream`` (already flushed).

    Args:
        truth, estimate, sensor_log: the run (``sensor_log`` may be None: no sensor views).
        events: run events, each ``(t_s, text)``, ``(t_s, level, text)`` or ``{'t_s', 'text', 'level'}``.
        target: 'spawn [PORT]', 'save PATH.rrd' or 'connect [URL]' (see :func:`parse_target`).  A saved file is
            written to a temporary name and renamed when complete; an existing file is an error unless
            ``overwrite``.
        err: the realized errors if already computed (:func:`runner.scoring.compute_errors`).
        rate_3d_hz: rate of the 3-D transforms (None: every estimate sample); rate_scalar_hz likewise for plots.
        mesh_scale_path: the aircraft's magnification in the flight-path view.
    """
    import rerun as rr

    tgt = parse_target(target)
    final: Path | None = None
    tmp: str | None = None
    if tgt.mode == "save":
        final = Path(tgt.arg)
        if final.exists() and not overwrite:
            raise FileExistsError(f"{final}: recording exists; refusing to overwrite")
        final.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
        os.close(fd)

    rec = rr.RecordingStream(application_id, recording_id=recording_id)
    bp = build_blueprint()
    try:
        if tgt.mode == "save":
            rec.save(tmp, default_blueprint=bp)
        elif tgt.mode == "spawn":
            rec.spawn(port=int(tgt.arg) if tgt.arg else 9876, default_blueprint=bp)
        else:
            rec.connect_grpc(tgt.arg, default_blueprint=bp)
        _log_all(rr, rec, truth, estimate, sensor_log, events, err, rate_3d_hz, rate_scalar_hz, mesh_scale_path)
        rec.flush()
        if tgt.mode == "save":
            rec.disconnect()
            chmod_default(tmp)
            os.replace(tmp, final)
            tmp = None
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
    return rec


def _log_all(rr, rec, truth, estimate, sensor_log, events, err, rate_3d_hz, rate_scalar_hz, mesh_scale_path):
    if err is None:
        err = compute_errors(truth, estimate)
    t_e = np.asarray(estimate.t_s, dtype=float)
    verts, tris = aircraft_mesh()
    ident = rr.ViewCoordinates.RIGHT_HAND_Z_UP

    # ---- 3-D: flight path and the aircraft on it (truth at the estimate times, thinned)
    tr_e = truth_at(truth, t_e)
    p_d, q_db_true = display_frame(tr_e)
    q_db_est = quat_display(estimate.q_nb)
    i3 = _stride(t_e, rate_3d_hz)
    rec.log("world", ident, static=True)
    rec.log("attitude", ident, static=True)
    ip = _stride(t_e, 5.0)
    rec.log(
        "world/path",
        rr.LineStrips3D([p_d[ip]], colors=[_rgb(TRUTH_RGB)], radii=[rr.Radius.ui_points(1.5)]),
        static=True,
    )
    rec.log(
        "world/aircraft/mesh",
        rr.Mesh3D(
            vertex_positions=verts * mesh_scale_path,
            triangle_indices=tris,
            albedo_factor=_rgb(TRUTH_RGB),
            face_rendering="DoubleSided",
        ),
        static=True,
    )
    time3 = [rr.TimeColumn(TIMELINE, duration=t_e[i3])]
    rr.send_columns(
        "world/aircraft",
        indexes=time3,
        columns=rr.Transform3D.columns(translation=p_d[i3], quaternion=quat_to_xyzw(q_db_true[i3])),
        recording=rec,
    )
    # ---- 3-D: attitude side by side
    for name, q, y, rgb in (("truth", q_db_true, -10.0, TRUTH_RGB), ("estimate", q_db_est, 10.0, EST_RGB)):
        rec.log(
            f"attitude/{name}/mesh",
            rr.Mesh3D(
                vertex_positions=verts, triangle_indices=tris, albedo_factor=_rgb(rgb), face_rendering="DoubleSided"
            ),
            static=True,
        )
        rec.log(f"attitude/{name}/axes", rr.TransformAxes3D(axis_length=6.0), static=True)
        trans = np.tile([y, 0.0, 0.0], (i3.size, 1))
        rr.send_columns(
            f"attitude/{name}",
            indexes=time3,
            columns=rr.Transform3D.columns(translation=trans, quaternion=quat_to_xyzw(q[i3])),
            recording=rec,
        )

    # ---- attitude and errors
    isc = _stride(t_e, rate_scalar_hz)
    ts = t_e[isc]
    te, ee = err.truth_euler, err.est_euler
    for key in ("roll", "pitch", "heading"):
        cols = np.rad2deg(np.column_stack([getattr(te, key), getattr(ee, key)]))[isc]
        _series(rec, rr, f"attitude_deg/{key}", ts, cols, ["truth", "estimate"], [TRUTH_RGB, EST_RGB])
    sig_e = np.rad2deg(err.sigma_euler)
    sig_n = np.rad2deg(err.sigma_att_n)
    errs = {
        "roll": (np.rad2deg(err.roll), 3 * sig_e[:, 0], True),
        "pitch": (np.rad2deg(err.pitch), 3 * sig_e[:, 1], True),
        "heading": (np.rad2deg(err.heading), 3 * sig_e[:, 2], True),
        "tilt": (np.rad2deg(err.tilt), 3 * np.hypot(sig_n[:, 0], sig_n[:, 1]), False),
        "eps_D": (np.rad2deg(err.heading_eps), 3 * sig_n[:, 2], True),
    }
    for key, (e, band, two_sided) in errs.items():
        if two_sided:
            cols = np.column_stack([e, band, -band])[isc]
            _series(rec, rr, f"error_deg/{key}", ts, cols, ["error", "+3σ", "-3σ"], [ERR_RGB, BAND_RGB, BAND_RGB])
        else:
            cols = np.column_stack([e, band])[isc]
            _series(rec, rr, f"error_deg/{key}", ts, cols, ["error", "3σ"], [ERR_RGB, BAND_RGB])

    # ---- raw sensors
    if sensor_log is not None:
        t_s = np.asarray(sensor_log.t_s, dtype=float)
        dt = np.diff(t_s, prepend=np.nan)
        dt[0] = dt[1] if dt.size > 1 else np.nan
        iss = _stride(t_s, rate_scalar_hz)
        _series(
            rec,
            rr,
            "sensors/gyro_dps",
            t_s[iss],
            np.rad2deg(sensor_log.dtheta_b / dt[:, None])[iss],
            ["x", "y", "z"],
            XYZ_RGB,
        )
        _series(rec, rr, "sensors/accel_mps2", t_s[iss], (sensor_log.dv_b / dt[:, None])[iss], ["x", "y", "z"], XYZ_RGB)
        has = np.all(np.isfinite(sensor_log.mag_b), axis=1)
        _series(rec, rr, "sensors/mag_uT", t_s[has], 1e6 * sensor_log.mag_b[has], ["x", "y", "z"], XYZ_RGB)
        for key, v, rgb in (
            ("tas_mps", sensor_log.tas, (90, 90, 90)),
            ("alt_m", sensor_log.alt, (90, 90, 90)),
            ("temp_c", sensor_log.temp_c, (90, 90, 90)),
        ):
            ok = np.isfinite(v)
            _series(rec, rr, f"sensors/{key}", t_s[ok], np.asarray(v)[ok], [key], [rgb])

    # ---- innovations and gating
    for key, innov, scale in (("accel_mps2", estimate.innov_accel_b, 1.0), ("mag_nT", estimate.innov_mag_b, 1e9)):
        ok = np.all(np.isfinite(innov), axis=1)
        _series(rec, rr, f"innovations/{key}", t_e[ok], scale * np.asarray(innov)[ok], ["x", "y", "z"], XYZ_RGB)
    ev = _normalize_events(events)
    for key, rej, val in (("accel", estimate.rejected_accel, 1.0), ("mag", estimate.rejected_mag, 2.0)):
        rej = np.asarray(rej, dtype=bool)
        _series(
            rec,
            rr,
            f"gating/{key}",
            t_e[rej],
            np.full(int(rej.sum()), val),
            [f"{key} rejected"],
            [ERR_RGB if key == "accel" else (120, 60, 160)],
            points=True,
        )
        for a, b in _runs(rej):
            ev.append(
                (
                    float(t_e[a]),
                    "WARN",
                    f"{key} update rejected by the gate: {b - a} samples, {t_e[b - 1] - t_e[a]:.2f} s",
                )
            )

    # ---- maneuver segments
    seg = np.asarray(truth.segment)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(seg)) + 1])
    names = [
        f"{int(seg[i])}: {truth.segment_names[int(seg[i])]}"
        if 0 <= seg[i] < len(truth.segment_names)
        else str(int(seg[i]))
        for i in starts
    ]
    t_seg = np.asarray(truth.t_s, dtype=float)[starts]
    rr.send_columns(
        "maneuver/segment",
        indexes=[rr.TimeColumn(TIMELINE, duration=t_seg)],
        columns=rr.StateChange.columns(state=names),
        recording=rec,
    )
    ev.extend((float(t), "INFO", f"segment {n}") for t, n in zip(t_seg, names, strict=True))

    # ---- events, time-sorted
    if ev:
        ev.sort(key=lambda x: x[0])
        rr.send_columns(
            "events",
            indexes=[rr.TimeColumn(TIMELINE, duration=np.array([e[0] for e in ev]))],
            columns=rr.TextLog.columns(text=[e[2] for e in ev], level=[e[1] for e in ev]),
            recording=rec,
        )
