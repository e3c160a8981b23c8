"""Stream a run as a MAVLink vehicle would (pymavlink), and record it as a ``.tlog``.

Messages and what fills them (frames and units as MAVLink defines them: NED, body FRD, rad, rad/s):

=====================  ==========================================================================
HEARTBEAT (1 Hz)       fixed wing, generic autopilot, armed, active
ATTITUDE               roll/pitch/yaw (yaw in (-pi, pi]) of the selected source (``estimate`` by
                       default, or ``truth``); body rates from the sensor log (estimate) or truth
ATTITUDE_QUATERNION    the same attitude as ``q_nb`` (w, x, y, z: MAVLink's order is ours)
AHRS2                  truth, as the "second" solution (roll, pitch, yaw, altitude, lat, lon)
GLOBAL_POSITION_INT    truth position (alt = ellipsoid height, relative_alt from the start),
                       NED velocity, heading of the selected source
VFR_HUD                truth TAS and ground speed, selected heading, truth altitude and climb
HIGHRES_IMU            the sensor log: rates = dtheta/dt, accelerations = dv/dt, magnetometer in
                       gauss (latest sample, ``fields_updated`` bits 6-8 only when new), pressure
                       altitude and its ISA static pressure (hPa), IMU temperature
=====================  ==========================================================================

Time: ``time_boot_ms`` / ``time_usec`` are the run's own clock (``estimate.t_s``, s since the start), so a
receiver lines the stream up with the run's files.  Each message type is sent on the first estimate row at
or after its next due time (``1 / rate``), with that row's values (sample-and-hold).  Pacing: ``speed``
times real time (``speed = 2`` plays 60 s in 30 s); ``speed = 0`` sends as fast as possible.  The
``.tlog`` holds each packet behind an 8-byte big-endian microsecond time stamp (what MAVProxy and
QGroundControl write); the stamps are the wall clock at the start plus the run time, so the file replays at
the run's own pace whatever ``speed`` was.  It is written to a temporary name and renamed when the stream
ends; an existing file is never overwritten.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import struct
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ahrs.estimate import Estimate
from ahrs.rotations import euler_from_quat
from ahrs.sensor_log import SensorLog

DEFAULT_RATES: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 25.0,
    "ATTITUDE_QUATERNION": 25.0,
    "AHRS2": 10.0,
    "GLOBAL_POSITION_INT": 10.0,
    "VFR_HUD": 4.0,
    "HIGHRES_IMU": 50.0,
}
ADDRESS_RE = re.compile(r"^(udpout|udpin|udp|tcp|tcpin):[^:\s]+:\d{1,5}$")
TLOG_NAME = "mavlink.tlog"


class MavlinkError(Exception):
    """Bad MAVLink options; one line."""

    exit_code = 2


@dataclasses.dataclass
class StreamStats:
    counts: dict[str, int]
    n_sent: int
    wall_s: float
    tlog_path: Path | None


ADDRESS_ALLOWED = "udpout:HOST:PORT, udpin:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT (port 1-65535)"


def check_address(address: str) -> None:
    """A MAVLink address this module can stream to, e.g. ``udpout:127.0.0.1:14550``; else ValueError (one line)."""
    if not ADDRESS_RE.match(address) or not 0 < int(address.rsplit(":", 1)[1]) < 65536:
        raise ValueError(f"not a MAVLink address; allowed: {ADDRESS_ALLOWED}")


def _isa_pressure_hpa(alt_m: float) -> float:
    return 1013.25 * (1.0 - alt_m / 44330.77) ** (1.0 / 0.190263)


def _msg(mavlink, name: str, **fields):
    """A message of the loaded dialect; extension fields it does not know (MAVLink 1) are left out."""
    import inspect

    cls = getattr(mavlink, f"MAVLink_{name}_message")
    params = inspect.signature(cls.__init__).parameters
    return cls(**{k: v for k, v in fields.items() if k in params})


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(x))))


def stream(
    truth,
    estimate: Estimate,
    log: SensorLog,
    address: str | None,
    tlog_path: str | Path | None,
    speed: float = 1.0,
    rates: Mapping[str, float] | None = None,
    attitude_source: str = "estimate",
    sysid: int = 1,
    compid: int = 1,
) -> StreamStats:
    """Send the run to ``address`` (e.g. ``udpout:127.0.0.1:14550``; None: only the tlog) and write the tlog.

    ``truth`` is a :class:`sensors.truth.Truth` on the run clock, ``estimate`` and ``log`` share their rows.
    ``rates`` (Hz per message type, :data:`DEFAULT_RATES` by default; a type left out or at 0 is not sent).
    """
    from pymavlink import mavutil
    from pymavlink.dialects.v10 import ardupilotmega as mavlink  # common + AHRS2, MAVLink 1 framing

    if attitude_source not in ("estimate", "truth"):
        raise MavlinkError(f"attitude source {attitude_source!r}; allowed: estimate, truth")
    if speed < 0 or not math.isfinite(speed):
        raise MavlinkError(f"speed {speed!r}; allowed: >= 0 (0 = as fast as possible)")
    if address is not None:
        try:
            check_address(address)
        except ValueError as exc:
            raise MavlinkError(f"MAVLink address {address!r}: {exc}") from None
    rates = dict(DEFAULT_RATES if rates is None else rates)
    for k, v in rates.items():
        if k not in DEFAULT_RATES or not (v >= 0 and math.isfinite(v)):
            raise MavlinkError(f"rate {k}={v!r}; allowed: {', '.join(DEFAULT_RATES)} at >= 0 Hz")
    rates = {k: v for k, v in rates.items() if v > 0}
    tlog_path = Path(tlog_path) if tlog_path is not None else None
    if tlog_path is not None and tlog_path.exists():
        raise MavlinkError(f"{tlog_path}: exists; not overwritten")

    t = np.asarray(estimate.t_s, float)
    n = t.size
    e_est = euler_from_quat(estimate.q_nb)
    tt = truth.t_s
    it = np.clip(np.searchsorted(tt, t, side="right") - 1, 0, len(tt) - 1)
    e_tru = euler_from_quat(truth.q_nb[it])
    il = np.clip(np.searchsorted(log.t_s, t, side="right") - 1, 0, len(log) - 1)
    dt_log = np.diff(log.t_s, prepend=log.t_s[0] - (log.t_s[1] - log.t_s[0] if len(log) > 1 else 0.01))
    w_log = log.dtheta_b / dt_log[:, None]
    f_log = log.dv_b / dt_log[:, None]
    mag_ok = np.all(np.isfinite(log.mag_b), axis=1)
    alt_ok = np.isfinite(log.alt)
    if attitude_source == "estimate":
        att, q_att, w_att = e_est, estimate.q_nb, w_log[il]
    else:
        att, q_att, w_att = e_tru, truth.q_nb[it], truth.omega_ib_b[it]

    conn = None
    if address is not None:
        conn = mavutil.mavlink_connection(address, source_system=sysid, source_component=compid, input=False)
        mav = conn.mav
    else:
        mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    tmp = None
    fh = None
    if tlog_path is not None:
        tmp = tlog_path.with_name(f".{tlog_path.name}.part")
        fh = open(tmp, "wb")
    counts = {k: 0 for k in rates}
    due = {k: t[0] for k in rates}
    wall0 = time.time()
    mono0 = time.monotonic()
    last_mag = np.full(3, np.nan)
    last_alt = math.nan
    last_mag_row = last_alt_row = -1
    sent_mag_row = -1
    alt0 = float(truth.alt[0])
    n_sent = 0
    try:
        for k in range(n):
            tk = float(t[k])
            if speed > 0:
                wait = (tk - t[0]) / speed - (time.monotonic() - mono0)
                if wait > 0:
                    time.sleep(wait)
            j = int(il[k])
            # latest magnetometer / air-data sample at or before this row
            if last_mag_row < j:
                rows = np.flatnonzero(mag_ok[last_mag_row + 1 : j + 1])
                if rows.size:
                    last_mag_row = last_mag_row + 1 + int(rows[-1])
                    last_mag = log.mag_b[last_mag_row]
            if last_alt_row < j:
                rows = np.flatnonzero(alt_ok[last_alt_row + 1 : j + 1])
                if rows.size:
                    last_alt_row = last_alt_row + 1 + int(rows[-1])
                    last_alt = float(log.alt[last_alt_row])
            ms = int(round(tk * 1000.0))
            i = int(it[k])
            for name in rates:
                if tk + 1e-9 < due[name]:
                    continue
                due[name] += 1.0 / rates[name]
                if due[name] <= tk:
                    due[name] = tk + 1.0 / rates[name]
                yaw = math.atan2(math.sin(att.heading[k]), math.cos(att.heading[k]))
                if name == "HEARTBEAT":
                    msg = _msg(
                        mavlink,
                        "heartbeat",
                        type=mavlink.MAV_TYPE_FIXED_WING,
                        autopilot=mavlink.MAV_AUTOPILOT_GENERIC,
                        base_mode=mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        custom_mode=0,
                        system_status=mavlink.MAV_STATE_ACTIVE,
                        mavlink_version=3,
                    )
                elif name == "ATTITUDE":
                    msg = _msg(
                        mavlink,
                        "attitude",
                        time_boot_ms=ms,
                        roll=float(att.roll[k]),
                        pitch=float(att.pitch[k]),
                        yaw=yaw,
                        rollspeed=float(w_att[k, 0]),
                        pitchspeed=float(w_att[k, 1]),
                        yawspeed=float(w_att[k, 2]),
                    )
                elif name == "ATTITUDE_QUATERNION":
                    q = q_att[k]
                    msg = _msg(
                        mavlink,
                        "attitude_quaternion",
                        time_boot_ms=ms,
                        q1=float(q[0]),
                        q2=float(q[1]),
                        q3=float(q[2]),
                        q4=float(q[3]),
                        rollspeed=float(w_att[k, 0]),
                        pitchspeed=float(w_att[k, 1]),
                        yawspeed=float(w_att[k, 2]),
                        repr_offset_q=[0.0, 0.0, 0.0, 0.0],
                    )
                elif name == "AHRS2":
                    msg = _msg(
                        mavlink,
                        "ahrs2",
                        roll=float(e_tru.roll[k]),
                        pitch=float(e_tru.pitch[k]),
                        yaw=math.atan2(math.sin(e_tru.heading[k]), math.cos(e_tru.heading[k])),
                        altitude=float(truth.alt[i]),
                        lat=int(round(math.degrees(truth.lat[i]) * 1e7)),
                        lng=int(round(math.degrees(truth.lon[i]) * 1e7)),
                    )
                elif name == "GLOBAL_POSITION_INT":
                    v = truth.v_n[i]
                    msg = _msg(
                        mavlink,
                        "global_position_int",
                        time_boot_ms=ms,
                        lat=int(round(math.degrees(truth.lat[i]) * 1e7)),
                        lon=int(round(math.degrees(truth.lon[i]) * 1e7)),
                        alt=int(round(truth.alt[i] * 1000.0)),
                        relative_alt=int(round((truth.alt[i] - alt0) * 1000.0)),
                        vx=_i16(v[0] * 100),
                        vy=_i16(v[1] * 100),
                        vz=_i16(v[2] * 100),
                        hdg=int(round(math.degrees(att.heading[k]) % 360.0 * 100)) % 36000,
                    )
                elif name == "VFR_HUD":
                    v = truth.v_n[i]
                    msg = _msg(
                        mavlink,
                        "vfr_hud",
                        airspeed=float(truth.tas[i]),
                        groundspeed=float(math.hypot(v[0], v[1])),
                        heading=int(round(math.degrees(att.heading[k]))) % 360,
                        throttle=0,
                        alt=float(truth.alt[i]),
                        climb=float(-v[2]),
                    )
                else:  # HIGHRES_IMU
                    upd = 0x3F | 0x1000
                    mag_g = np.nan_to_num(last_mag) / 1e-4
                    if last_mag_row > sent_mag_row:
                        upd |= 0x1C0
                        sent_mag_row = last_mag_row
                    pa = last_alt if math.isfinite(last_alt) else 0.0
                    if math.isfinite(last_alt):
                        upd |= 0x200 | 0x800
                    temp = float(log.temp_c[j]) if math.isfinite(log.temp_c[j]) else 0.0
                    f, w = f_log[j], w_log[j]
                    msg = _msg(
                        mavlink,
                        "highres_imu",
                        time_usec=int(round(tk * 1e6)),
                        xacc=float(f[0]),
                        yacc=float(f[1]),
                        zacc=float(f[2]),
                        xgyro=float(w[0]),
                        ygyro=float(w[1]),
                        zgyro=float(w[2]),
                        xmag=float(mag_g[0]),
                        ymag=float(mag_g[1]),
                        zmag=float(mag_g[2]),
                        abs_pressure=_isa_pressure_hpa(pa) if math.isfinite(last_alt) else 0.0,
                        diff_pressure=0.0,
                        pressure_alt=float(pa),
                        temperature=temp,
                        fields_updated=upd,
                        id=0,
                    )
                if conn is not None:
                    mav.send(msg)
                    buf = msg.get_msgbuf()
                else:
                    buf = msg.pack(mav)
                    mav.seq = (mav.seq + 1) % 256
                if fh is not None:
                    fh.write(struct.pack(">Q", int(round((wall0 + tk - t[0]) * 1e6))) + bytes(buf))
                counts[name] += 1
                n_sent += 1
        if fh is not None:
            fh.close()
            fh = None
            if tlog_path.exists():
                raise MavlinkError(f"{tlog_path}: appeared while streaming; not overwritten")
            os.replace(tmp, tlog_path)
            tmp = None
    finally:
        if fh is not None:
            fh.close()
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if conn is not None:
            conn.close()
    return StreamStats(counts, n_sent, time.time() - wall0, tlog_path)


# ------------------------------------------------------------------------------------------------
# command-line hook for `ahrs-testbed run` (runner/cmd_run.py calls these)
def add_mavlink_args(parser) -> None:
    """``--mavlink ADDRESS``, ``--mavlink-speed``, ``--mavlink-attitude``."""
    parser.add_argument(
        "--mavlink",
        metavar="ADDRESS",
        help="stream the run as MAVLink, e.g. udpout:127.0.0.1:14550 (also writes mavlink.tlog)",
    )
    parser.add_argument(
        "--mavlink-speed",
        type=float,
        default=1.0,
        help="pace as a multiple of real time; 0 = as fast as possible (default 1)",
    )
    parser.add_argument(
        "--mavlink-attitude",
        choices=("estimate", "truth"),
        default="estimate",
        help="what ATTITUDE / ATTITUDE_QUATERNION carry (AHRS2 is always truth)",
    )


def run_mavlink(args, run_dir, truth, estimate: Estimate, log: SensorLog) -> StreamStats | None:
    """Stream when ``--mavlink`` was given; writes ``run_dir/mavlink.tlog``.  Returns None otherwise."""
    address = getattr(args, "mavlink", None)
    if not address:
        return None
    tlog = Path(run_dir) / TLOG_NAME
    st = stream(
        truth,
        estimate,
        log,
        address,
        tlog,
        speed=getattr(args, "mavlink_speed", 1.0),
        attitude_source=getattr(args, "mavlink_attitude", "estimate"),
    )
    print(f"mavlink: {st.n_sent} messages to {address} in {st.wall_s:.1f} s -> {tlog}")
    return st


def send_run(target: str, *, truth, estimate: Estimate, sensor_log: SensorLog, meta=None, run_dir,
             quiet: bool = False, speed: float = 1.0, attitude_source: str = "estimate") -> StreamStats:
    """The ``run`` command's hook: stream one run to ``target`` and write ``run_dir/mavlink.tlog``."""
    tlog = Path(run_dir) / TLOG_NAME
    st = stream(truth, estimate, sensor_log, target, tlog, speed=speed, attitude_source=attitude_source)
    if not quiet:
        print(f"mavlink: {st.n_sent} messages to {target} in {st.wall_s:.1f} s -> {tlog.name}")
    return st
