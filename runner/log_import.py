"""Import real autopilot logs into the AHRS's input model (formats, units and axes: docs/log-formats.md).

Reads ArduPilot DataFlash (``.bin``, pymavlink's DFReader), MAVLink telemetry (``.tlog``, mavutil) and PX4
ULog (``.ulg``, pyulog) into :class:`ahrs.sensor_log.SensorLog` + :class:`ahrs.sensor_log.SensorMeta` plus the
autopilot's own attitude (:class:`ReferenceAttitude`), with an :class:`ImportReport` that says which IMU,
magnetometer, barometer, GPS fix and reference were used, what was missing, and where the data show sensor
overrange (saturation).

Increments
    The SensorLog carries increments over ``(t[k-1], t[k]]``.  Logs carry rates and accelerations:

    * ArduPilot ``IMU`` and MAVLink ``HIGHRES_IMU`` / ``SCALED_IMU`` hold *point samples* of the low-pass
      filtered rate and specific force at the row time, so the increments are the **trapezoidal** integral
      ``0.5 (x[k-1] + x[k]) (t[k] - t[k-1])`` (exact for a signal linear between samples; at 50 Hz logging a
      rectangle would lag the motion by half a period, 10 ms).
    * PX4 ``sensor_combined`` holds the *mean* rate and specific force over the sensor's integration interval
      ending at the row time (``gyro_rad`` = integral / ``gyro_integral_dt``), so the increment is
      **rate * dt** (sample-and-hold of the interval mean; exact when no logger row was dropped, and it keeps
      the whole ``(t[k-1], t[k]]`` covered when one was).

    Either way the increments are plain integrals in the instantaneous axes (the ``raw`` convention of
    docs/sensor-log.md), so the replay runs with coning compensation on.

Time
    ``t_s`` is the log's own boot clock in seconds (ArduPilot ``TimeUS``/``TimeMS``, PX4 ``timestamp``,
    MAVLink ``time_boot_ms``/``time_usec``), so the estimate lines up with the log's messages.

Bad input
    A file that is not the format its extension says (or random bytes), or one without IMU data, raises
    :class:`LogImportError` with one line naming the file and what is wrong.  A truncated log is imported up
    to its last complete message (the parsers stop there); the report's ``partial`` note says so when the
    parser flags it or when the data stop well before the file's other messages.  Non-increasing or
    non-finite IMU rows are dropped and counted in the report.  Nothing here writes a file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import io
import math
from pathlib import Path

import numpy as np

from ahrs.ekf import EkfSettings
from ahrs.rotations import Euler, euler_from_quat, quat_from_euler
from ahrs.sensor_log import SensorLog, SensorMeta
from ahrs.variants import DEFAULT_VARIANT

G0 = 9.80665
GAUSS = 1e-4  # T
MILLIGAUSS = 1e-7  # T
FORMATS = {".bin": "dataflash", ".tlog": "tlog", ".ulg": "ulog"}
ULOG_MAGIC = b"ULog\x01\x12\x35"
DATAFLASH_MAGIC = b"\xa3\x95"

# ------------------------------------------------------------------------------------------------
# sensor classes: what the filter assumes about the sensors (EkfSettings is the paper's FOG AHRS)

#: Consumer MEMS IMU and magnetometer of a Pixhawk-class autopilot on a small vehicle.  Values are class
#: priors from data sheets and autopilot practice, fixed before looking at any log (never fitted to one):
#: InvenSense MPU-6000 gyro noise 0.005 deg/s/rtHz = 0.3 deg/rt-h; residual bias after the autopilot's
#: at-rest calibration ~0.1 deg/s; temperature drift ~0.01 deg/s/degC as a bias random walk; +-2 %
#: sensitivity; the +-2000 deg/s / +-16 g ranges ArduPilot and PX4 configure; interval-mean accelerometer
#: error dominated by propeller vibration; a magnetometer near motors and power wires after a sphere-fit
#: calibration (1.5 uT residual, 25 % magnitude tolerance); accelerations of a small vehicle without air
#: data (about 1 m/s^2) as the maneuver floor.
#: The settings the fighter defaults carry for the FOG and would otherwise leak into this class:
#:
#: * ``gyro_sf_coherence_s`` 1 s (fighter: 20 s, a roll sequence): the scale-factor error adds up
#:   coherently only while the rotation keeps its sense.  A small vehicle's attitude loop ends every lean
#:   (to at most ANGLE_MAX, about 45 deg) within about a second and then reverses it, and a yaw turn of
#:   90-180 deg at its 90-200 deg/s yaw rates takes about as long; over 20 s the summed |rotation| per axis
#:   of a manoeuvring multirotor is about ten radians while its net tilt change stays below 1 rad, so a
#:   20 s memory with a 2 % scale factor books ~10 deg of tilt uncertainty that the gyros do not have.
#: * ``accel_bias_mg`` 10 (consider floor of the tilt, 0.57 deg): the MPU-6000's +-50 mg initial zero-g
#:   offset is removed by the autopilot's six-position calibration; what stays is the zero-g change with
#:   temperature (data sheet: +-35 mg over 0..70 degC, 0.5 mg/degC) over the 15-20 degC between calibration
#:   and flight, plus a few mg of calibration residual.
#: * ``heading_floor_deg`` 1 (fighter: 0.03, the swing residual): a sphere fit removes hard iron only; the
#:   soft iron of the board's surroundings (1-2 % of the field) stays as a deviation of about 1 deg that
#:   repeated magnetometer updates cannot average away.
#: * ``gyro_sf_init_ppm`` 0: no scale-factor states for this class (the default variant then runs the
#:   paper's 9 states); the +-2 % sensitivity stays coherent process noise (``gyro_scale_factor_ppm``): the
#:   few minutes and moderate rotations of a small-vehicle log do not make 2 % scale factors observable.
MEMS_SMALL_UAV = dataclasses.replace(
    EkfSettings(),
    gyro_arw_deg_rthr=0.3,
    gyro_bias_init_deg_hr=360.0,
    gyro_bias_temp_deg_hr=0.0,  # the 360 deg/h include the temperature change
    gyro_bias_rw_deg_hr_rthr=300.0,
    gyro_scale_factor_ppm=20000.0,
    gyro_sf_init_ppm=0.0,
    gyro_sf_coherence_s=1.0,
    gyro_range_deg_s=2000.0,
    gyro_saturated_rate_sigma_deg_s=300.0,
    accel_noise_mps2=0.3,
    accel_bias_mg=10.0,
    accel_bias_temp_mg=0.0,  # the 10 mg include the temperature change
    accel_range_g=16.0,
    maneuver_sigma_base_mps2=1.0,
    mag_noise_nT=1500.0,
    mag_tilt_noise_rel=0.0,  # the 1500 nT hold at any attitude (no swing: a sphere fit)
    mag_heading_floor_deg=1.0,
    heading_floor_deg=1.0,
    swing_level_mg=0.0,  # a sphere fit, not a gyro-leveled swing: no leveling error in the card
    mag_norm_tolerance=0.25,
)
SENSOR_CLASSES = {"fog": EkfSettings(), "mems": MEMS_SMALL_UAV}

# full-scale ranges assumed for overrange detection (what ArduPilot and PX4 configure on Pixhawk-class
# InvenSense/ST sensors); a logged sample at >= 90 % of full scale is flagged: the logs hold low-pass
# filtered values (ArduPilot INS_GYRO_FILTER 20 Hz), so a clipped sensor shows up as a peak just below it
GYRO_RANGE_RAD_S = math.radians(2000.0)
ACCEL_RANGE_MPS2 = 16.0 * G0
OVERRANGE_FRACTION = 0.9


def sensor_class_settings(name: str) -> EkfSettings:
    """The filter settings of a sensor class (``fog``: the paper's defaults; ``mems``: :data:`MEMS_SMALL_UAV`)."""
    try:
        return SENSOR_CLASSES[name]
    except KeyError:
        raise LogImportError(f"sensor class {name!r}; allowed: {', '.join(SENSOR_CLASSES)}") from None


class LogImportError(Exception):
    """A log cannot be imported; ``str(err)`` is one line naming the file and what is wrong."""

    exit_code = 2


# ------------------------------------------------------------------------------------------------
# results
@dataclasses.dataclass
class ReferenceAttitude:
    """The autopilot's own attitude: struct of arrays on the log's boot clock (rad, heading 0..2pi true)."""

    t_s: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    heading: np.ndarray
    source: str
    heading_from_s: float = -math.inf  # heading is comparable (true heading) only from this time on

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclasses.dataclass
class SaturationEvent:
    """Rows where a gyro or accelerometer axis reached >= 90 % of its full scale."""

    t_start_s: float
    t_end_s: float
    sensor: str  # "gyro" or "accel"
    axes: str  # e.g. "xyz"
    peak: float  # largest |value|, rad/s or m/s^2
    full_scale: float
    rows: int

    def line(self) -> str:
        if self.sensor == "gyro":
            pk, fs, u = math.degrees(self.peak), math.degrees(self.full_scale), "deg/s"
        else:
            pk, fs, u = self.peak / G0, self.full_scale / G0, "g"
        return (
            f"{self.sensor} overrange on axes {self.axes}: {self.rows} rows from {self.t_start_s:.3f} to "
            f"{self.t_end_s:.3f} s, peak {pk:.0f} {u} (full scale {fs:.0f} {u})"
        )


@dataclasses.dataclass
class ImportReport:
    """What the import used and found (printed by ``replay``, kept for tests)."""

    path: str
    format: str
    imu: str = ""
    imu_health: dict[str, str] = dataclasses.field(default_factory=dict)
    integration: str = ""
    mag: str = "none"
    baro: str = "none"
    airspeed: str = "none"
    position: str = ""
    reference: str = "none"
    saturation: list[SaturationEvent] = dataclasses.field(default_factory=list)
    notes: list[str] = dataclasses.field(default_factory=list)
    partial: bool = False

    def lines(self) -> list[str]:
        out = [f"import: {self.path} ({self.format})", f"  IMU: {self.imu} ({self.integration})"]
        others = {k: v for k, v in self.imu_health.items() if k not in self.imu.split(" ")[0]}
        for k, v in others.items():
            out.append(f"    {k}: {v}")
        out += [
            f"  magnetometer: {self.mag}",
            f"  barometer: {self.baro}",
            f"  airspeed: {self.airspeed}",
            f"  position/date: {self.position}",
            f"  reference attitude: {self.reference}",
        ]
        if self.saturation:
            out.append(
                f"  SATURATION detected ({len(self.saturation)} events); the estimate after the first one is degraded:"
            )
            out += [f"    {e.line()}" for e in self.saturation]
        else:
            out.append("  saturation: none detected")
        if self.partial:
            out.append("  PARTIAL import: the log is truncated or corrupt; imported up to the last readable message")
        out += [f"  note: {n}" for n in self.notes]
        return out


@dataclasses.dataclass
class ImportedLog:
    log: SensorLog
    meta: SensorMeta
    reference: ReferenceAttitude | None
    report: ImportReport
    overrange: np.ndarray  # uint8 per row: bits 0-2 gyro x,y,z, bits 3-5 accel x,y,z (docs/sensor-log.md)
    increments: str = "raw"


# ------------------------------------------------------------------------------------------------
# the intermediate form every reader produces
@dataclasses.dataclass
class _Imu:
    name: str
    t: np.ndarray
    gyro: np.ndarray  # rad/s, body FRD
    accel: np.ndarray  # m/s^2, body FRD
    temp: np.ndarray
    errors: np.ndarray | None = None  # error counter (ArduPilot ErrG + ErrA)


@dataclasses.dataclass
class _Raw:
    imus: list[_Imu]
    integration: str  # "trapezoid" | "hold"
    mags: list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None]] = dataclasses.field(default_factory=list)
    baro: tuple[str, np.ndarray, np.ndarray] | None = None
    tas: tuple[str, np.ndarray, np.ndarray] | None = None
    fix: tuple[str, float, float, float, _dt.date | None] | None = None  # source, lat, lon, alt, date
    date_hint: tuple[str, _dt.date] | None = None
    ref: ReferenceAttitude | None = None
    others: list[str] = dataclasses.field(default_factory=list)
    partial: bool = False
    notes: list[str] = dataclasses.field(default_factory=list)


# ------------------------------------------------------------------------------------------------
# format detection
def detect_format(path: str | Path) -> str:
    """``dataflash``, ``tlog`` or ``ulog`` by extension, checked against the file's first bytes."""
    path = Path(path)
    if not path.is_file():
        raise LogImportError(f"{path}: no such file")
    with open(path, "rb") as fh:
        head = fh.read(16)
    by_magic = None
    if head.startswith(ULOG_MAGIC[:4]):
        by_magic = "ulog"
    elif head.startswith(DATAFLASH_MAGIC):
        by_magic = "dataflash"
    elif len(head) >= 10 and head[8] in (0xFE, 0xFD) and 0 < int.from_bytes(head[:8], "big") < 2**62:
        by_magic = "tlog"
    fmt = FORMATS.get(path.suffix.lower())
    names = {
        "ulog": "a PX4 ULog (header 'ULog')",
        "dataflash": "an ArduPilot DataFlash log (header 0xA3 0x95)",
        "tlog": "a MAVLink telemetry log (8-byte time stamp, then 0xFE/0xFD)",
    }
    if fmt is None:
        if by_magic is None:
            raise LogImportError(
                f"{path}: unknown log format (extension {path.suffix!r}, first bytes "
                f"{head[:8].hex()}); allowed: .bin, .tlog, .ulg"
            )
        return by_magic
    if by_magic != fmt:
        if not head:
            raise LogImportError(f"{path}: empty file; expected {names[fmt]}")
        raise LogImportError(f"{path}: not {names[fmt]}: first bytes are {head[:8].hex()}")
    return fmt


# ------------------------------------------------------------------------------------------------
# helpers
def _gps_to_date(week: float, ms: float) -> _dt.date:
    """UTC date of a GPS week / time of week (leap seconds from a table; they matter only near midnight)."""
    t = _dt.datetime(1980, 1, 6) + _dt.timedelta(weeks=float(week), milliseconds=float(ms))
    leap = 18 if t >= _dt.datetime(2017, 1, 1) else 17 if t >= _dt.datetime(2015, 7, 1) else 16
    return (t - _dt.timedelta(seconds=leap)).date()


def isa_pressure_altitude(p_pa: np.ndarray) -> np.ndarray:
    """ISA pressure altitude (m) from static pressure (Pa), troposphere."""
    return 44330.77 * (1.0 - (np.asarray(p_pa, float) / 101325.0) ** 0.190263)


def _euler_ref(t, roll, pitch, heading, source) -> ReferenceAttitude:
    t = np.asarray(t, float)
    order = np.argsort(t, kind="stable")
    t, roll, pitch, heading = t[order], np.asarray(roll)[order], np.asarray(pitch)[order], np.asarray(heading)[order]
    keep = np.concatenate([[True], np.diff(t) > 0]) & np.isfinite(roll) & np.isfinite(pitch) & np.isfinite(heading)
    return ReferenceAttitude(
        t[keep],
        np.asarray(roll, float)[keep],
        np.asarray(pitch, float)[keep],
        np.mod(np.asarray(heading, float)[keep], 2 * np.pi),
        source,
    )


def _quiet():
    """pymavlink prints parse complaints on stdout; keep the command's output to one clear report."""
    return contextlib.redirect_stdout(io.StringIO())


# ------------------------------------------------------------------------------------------------
# ArduPilot DataFlash
_AP_REFS = ("ATT", "XKF1", "NKF1", "EKF1", "AHR2")
_AP_REF_TEXT = {
    "ATT": "ATT (the attitude the autopilot flew on)",
    "XKF1": "XKF1 (EKF3 core 0)",
    "NKF1": "NKF1 (EKF2 core 0)",
    "EKF1": "EKF1 (EKF1)",
    "AHR2": "AHR2 (secondary DCM solution)",
}


def _ap_time(m: dict) -> float | None:
    if "TimeUS" in m:
        return m["TimeUS"] * 1e-6
    if "TimeMS" in m:
        return m["TimeMS"] * 1e-3
    return None


def _read_dataflash(path: Path) -> _Raw:
    from pymavlink import DFReader

    want = {"IMU", "IMU2", "IMU3", "MAG", "MAG2", "MAG3", "BARO", "ARSP", "GPS", "PARM", *_AP_REFS}
    rows: dict[str, list[dict]] = {k: [] for k in want}
    armed_s = None  # EV 10 (ARMED); old EV messages carry no time: the last IMU time before it
    last_t = None
    try:
        with _quiet():
            f = DFReader.DFReader_binary(str(path), zero_time_base=False)
            while True:
                m = f.recv_msg()
                if m is None:
                    break
                ty = m.get_type()
                if ty in want:
                    d = m.to_dict()
                    rows[ty].append(d)
                    if ty == "IMU":
                        last_t = _ap_time(d)
                elif ty == "EV" and getattr(m, "Id", None) == 10 and armed_s is None:
                    armed_s = _ap_time(m.to_dict()) or last_t
            remaining = getattr(f, "remaining", 0)
    except Exception as exc:  # DFReader raises assorted errors on corrupt formats
        raise LogImportError(f"{path}: unreadable DataFlash log ({type(exc).__name__}: {exc})") from None
    raw = _Raw(imus=[], integration="trapezoid")
    raw.partial = bool(remaining and remaining > 0)
    params = {r["Name"]: r["Value"] for r in rows["PARM"] if "Name" in r}

    def series(msgs: list[dict], fields: list[str], instance: int | None = None):
        if instance is not None:
            msgs = [m for m in msgs if m.get("I", m.get("C", 0)) == instance]
        msgs = [m for m in msgs if _ap_time(m) is not None and all(k in m for k in fields)]
        t = np.array([_ap_time(m) for m in msgs], float)
        v = np.array([[float(m[k]) for k in fields] for m in msgs], float).reshape(len(msgs), len(fields))
        return t, v

    # IMUs: old logs IMU/IMU2/IMU3, new logs IMU with instance field I
    imu_fields = ["GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ"]
    if rows["IMU"] and "I" in rows["IMU"][0]:
        sources = [(f"IMU[I={i}]", rows["IMU"], i) for i in sorted({m["I"] for m in rows["IMU"]})]
    else:
        sources = [(n, rows[n], None) for n in ("IMU", "IMU2", "IMU3") if rows[n]]
    for name, msgs, inst in sources:
        t, v = series(msgs, imu_fields, inst)
        _, tmp = series(msgs, ["Temp"], inst) if msgs and "Temp" in msgs[0] else (t, np.full((t.size, 1), np.nan))
        err = None
        if msgs and "ErrG" in msgs[0]:
            _, e = series(msgs, ["ErrG", "ErrA"], inst)
            err = e.sum(axis=1)
        raw.imus.append(
            _Imu(name, t, v[:, :3], v[:, 3:], tmp[:, 0] if tmp.shape[0] == t.size else np.full(t.size, np.nan), err)
        )
    # magnetometers: milligauss, body frame (orientation and offsets already applied by the autopilot)
    mag_fields = ["MagX", "MagY", "MagZ"]
    if rows["MAG"] and "I" in rows["MAG"][0]:
        msrc = [(f"MAG[I={i}]", rows["MAG"], i) for i in sorted({m["I"] for m in rows["MAG"]})]
    else:
        msrc = [(n, rows[n], None) for n in ("MAG", "MAG2", "MAG3") if rows[n]]
    for name, msgs, inst in msrc:
        t, v = series(msgs, mag_fields, inst)
        health = None
        if msgs and "Health" in msgs[0]:
            health = series(msgs, ["Health"], inst)[1][:, 0]
        raw.mags.append((name + " (mGauss, offsets applied by the autopilot)", t, v * MILLIGAUSS, health))
    # barometer: ISA pressure altitude from the static pressure
    if rows["BARO"]:
        inst = 0 if "I" in rows["BARO"][0] else None
        t, v = series(rows["BARO"], ["Press"], inst)
        if t.size:
            raw.baro = ("BARO.Press -> ISA pressure altitude", t, isa_pressure_altitude(v[:, 0]))
    if rows["ARSP"]:
        t, v = series(rows["ARSP"], ["Airspeed"], 0 if "I" in rows["ARSP"][0] else None)
        if t.size:
            raw.tas = ("ARSP.Airspeed (taken as TAS)", t, v[:, 0])
    # GPS: first good fix (3D, week known)
    for m in rows["GPS"]:
        if m.get("I", 0) != 0:
            continue
        week = m.get("GWk", m.get("Week", 0))
        tow = m.get("GMS", m.get("TimeMS") if "TimeUS" not in m else None)
        if m.get("Status", 0) >= 3 and week and tow is not None and (m.get("Lat") or m.get("Lng")):
            boot = m["T"] * 1e-3 if "T" in m else _ap_time(m)
            raw.fix = (
                f"GPS first 3D fix at t = {boot:.1f} s (week {int(week)})",
                float(m["Lat"]),
                float(m["Lng"]),
                float(m.get("Alt", 0.0)),
                _gps_to_date(week, tow),
            )
            break
    # reference attitude
    present = [r for r in _AP_REFS if rows[r]]
    for r in present:
        msgs = [m for m in rows[r] if m.get("C", 0) == 0]
        t, v = series(msgs, ["Roll", "Pitch", "Yaw"])
        if t.size >= 2:
            raw.ref = _euler_ref(t, np.radians(v[:, 0]), np.radians(v[:, 1]), np.radians(v[:, 2]), _AP_REF_TEXT[r])
            raw.others = [x for x in present if x != r]
            break
    dec = params.get("COMPASS_DEC")
    if dec is not None:
        note = (
            f"autopilot declination COMPASS_DEC = {math.degrees(dec):.2f} deg at start "
            f"(COMPASS_AUTODEC = {params.get('COMPASS_AUTODEC', 'n/a')})"
        )
        if dec == 0.0 and params.get("COMPASS_AUTODEC", 0) and raw.ref is not None:
            # the autopilot sets the declination from its GPS fix when it arms; before that its yaw is magnetic
            if armed_s is not None:
                raw.ref.heading_from_s = armed_s + 10.0
                note += (
                    f"; the declination is set from GPS at arming (t = {armed_s:.1f} s): reference heading "
                    f"scored from t = {armed_s + 10.0:.1f} s (arming + 10 s for the yaw to settle)"
                )
            else:
                raw.ref.heading_from_s = math.inf
                note += "; never armed: the reference heading is magnetic, not scored"
        raw.notes.append(note)
    # AHRS_TRIM: the vehicle body frame is the autopilot (IMU) frame rotated by the trim (roll x, pitch y);
    # ATT is reported in the vehicle frame, so the IMU and magnetometer vectors are rotated the same way
    tx, ty_ = params.get("AHRS_TRIM_X", 0.0), params.get("AHRS_TRIM_Y", 0.0)
    if tx or ty_:
        R = _rx_ry(tx, ty_)
        for imu in raw.imus:
            imu.gyro, imu.accel = imu.gyro @ R.T, imu.accel @ R.T
        raw.mags = [(n, t, m @ R.T, h) for n, t, m, h in raw.mags]
        raw.notes.append(
            f"IMU and magnetometer rotated by AHRS_TRIM (x {math.degrees(tx):.2f}, "
            f"y {math.degrees(ty_):.2f} deg) into the vehicle body frame the reference uses"
        )
    return raw


def _rx_ry(roll: float, pitch: float) -> np.ndarray:
    """``v_vehicle = R v_autopilot`` for ArduPilot's trim: ``R = Ry(pitch) Rx(roll)`` (from_euler(r, p, 0))."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return ry @ rx


# ------------------------------------------------------------------------------------------------
# PX4 ULog
def _read_ulog(path: Path) -> _Raw:
    from pyulog import ULog

    try:
        with _quiet(), contextlib.redirect_stderr(io.StringIO()):
            u = ULog(str(path))
    except Exception as exc:
        raise LogImportError(f"{path}: unreadable ULog ({type(exc).__name__}: {str(exc).splitlines()[0]})") from None
    raw = _Raw(imus=[], integration="hold")
    raw.partial = bool(getattr(u, "file_corruption", False))

    def ds(name, multi=0):
        for d in u.data_list:
            if d.name == name and d.multi_id == multi:
                return d.data
        return None

    sc = ds("sensor_combined")
    if sc is not None and "gyro_rad[0]" in sc:
        t = sc["timestamp"] * 1e-6
        g = np.stack([sc[f"gyro_rad[{i}]"] for i in range(3)], axis=1).astype(float)
        a = np.stack([sc[f"accelerometer_m_s2[{i}]"] for i in range(3)], axis=1).astype(float)
        raw.imus.append(_Imu("sensor_combined (the autopilot's primary/voted IMU)", t, g, a, np.full(t.size, np.nan)))
        if "magnetometer_ga[0]" in sc:
            rel = sc["magnetometer_timestamp_relative"].astype(np.int64)
            ok = rel != 2147483647
            tm = sc["timestamp"].astype(np.int64) + rel
            new = ok & np.concatenate([[True], np.diff(tm) != 0])
            m = np.stack([sc[f"magnetometer_ga[{i}]"] for i in range(3)], axis=1).astype(float)
            raw.mags.append(
                ("sensor_combined.magnetometer_ga (gauss, calibrated)", tm[new] * 1e-6, m[new] * GAUSS, None)
            )
        if "baro_alt_meter" in sc:
            rel = sc["baro_timestamp_relative"].astype(np.int64)
            ok = rel != 2147483647
            if ok.any():
                tb = sc["timestamp"].astype(np.int64) + rel
                new = ok & np.concatenate([[True], np.diff(tb) != 0])
                raw.baro = ("sensor_combined.baro_alt_meter", tb[new] * 1e-6, sc["baro_alt_meter"][new].astype(float))
    if not raw.mags:
        vm = ds("vehicle_magnetometer")
        if vm is not None and "magnetometer_ga[0]" in vm:
            m = np.stack([vm[f"magnetometer_ga[{i}]"] for i in range(3)], axis=1).astype(float)
            raw.mags.append(("vehicle_magnetometer (gauss)", vm["timestamp"] * 1e-6, m * GAUSS, None))
    if raw.baro is None:
        ad = ds("vehicle_air_data")
        if ad is not None and "baro_alt_meter" in ad:
            raw.baro = ("vehicle_air_data.baro_alt_meter", ad["timestamp"] * 1e-6, ad["baro_alt_meter"].astype(float))
    for topic in ("airspeed_validated", "airspeed"):
        asp = ds(topic)
        if asp is not None and "true_airspeed_m_s" in asp:
            raw.tas = (f"{topic}.true_airspeed_m_s", asp["timestamp"] * 1e-6, asp["true_airspeed_m_s"].astype(float))
            break
    gps = ds("vehicle_gps_position") or ds("sensor_gps")
    if gps is not None and "fix_type" in gps:
        good = np.flatnonzero(gps["fix_type"] >= 3)
        if good.size:
            i = int(good[0])
            if "latitude_deg" in gps:
                lat, lon, alt = gps["latitude_deg"][i], gps["longitude_deg"][i], gps.get("altitude_msl_m", [0.0])[i]
            else:
                lat, lon, alt = gps["lat"][i] * 1e-7, gps["lon"][i] * 1e-7, gps["alt"][i] * 1e-3
            date = None
            if "time_utc_usec" in gps and gps["time_utc_usec"][i] > 1e15:
                date = _dt.datetime.fromtimestamp(gps["time_utc_usec"][i] * 1e-6, _dt.UTC).date()
            raw.fix = (
                f"vehicle_gps_position first 3D fix at t = {gps['timestamp'][i] * 1e-6:.1f} s",
                float(lat),
                float(lon),
                float(alt),
                date,
            )
    utc = u.msg_info_dict.get("time_ref_utc", 0)
    if isinstance(utc, int | float) and utc > 1e9 and raw.fix is not None and raw.fix[4] is None:
        raw.fix = (*raw.fix[:4], _dt.datetime.fromtimestamp(u.start_timestamp * 1e-6 + utc, _dt.UTC).date())
    va = ds("vehicle_attitude")
    if va is not None and "q[0]" in va:
        q = np.stack([va[f"q[{i}]"] for i in range(4)], axis=1).astype(float)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        e = euler_from_quat(q)
        raw.ref = _euler_ref(
            va["timestamp"] * 1e-6, e.roll, e.pitch, e.heading, "vehicle_attitude (the autopilot's attitude estimate)"
        )
    p = u.initial_parameters
    for k in ("ATT_MAG_DECL", "EKF2_MAG_DECL"):
        if k in p:
            nofix = "; with no GPS fix the reference heading is magnetic + that" if raw.fix is None else ""
            raw.notes.append(f"autopilot declination {k} = {p[k]:.2f} deg{nofix}")
    return raw


# ------------------------------------------------------------------------------------------------
# MAVLink telemetry log
def _read_tlog(path: Path) -> _Raw:
    from pymavlink import mavutil

    want = {
        "HIGHRES_IMU",
        "SCALED_IMU",
        "SCALED_IMU2",
        "SCALED_IMU3",
        "RAW_IMU",
        "ATTITUDE",
        "GPS_RAW_INT",
        "GLOBAL_POSITION_INT",
        "SYSTEM_TIME",
        "SCALED_PRESSURE",
        "HEARTBEAT",
    }
    rows: dict[str, list] = {k: [] for k in want}
    vehicle = None
    try:
        with _quiet():
            conn = mavutil.mavlink_connection(str(path))
            while True:
                m = conn.recv_match()
                if m is None:
                    break
                ty = m.get_type()
                if ty not in want:
                    continue
                if ty == "HEARTBEAT" and getattr(m, "type", 6) == 6:  # a GCS
                    continue
                src = m.get_srcSystem()
                if vehicle is None and ty != "HEARTBEAT":
                    vehicle = src
                if src == vehicle or ty == "HEARTBEAT":
                    rows[ty].append((m, getattr(m, "_timestamp", 0.0)))
    except Exception as exc:
        raise LogImportError(f"{path}: unreadable MAVLink log ({type(exc).__name__}: {exc})") from None
    raw = _Raw(imus=[], integration="trapezoid")
    boot_offset = None  # unix - boot, from SYSTEM_TIME
    for m, _ in rows["SYSTEM_TIME"]:
        if m.time_unix_usec > 1e15 and m.time_boot_ms > 0:
            boot_offset = m.time_unix_usec * 1e-6 - m.time_boot_ms * 1e-3
            raw.date_hint = ("SYSTEM_TIME", _dt.datetime.fromtimestamp(m.time_unix_usec * 1e-6, _dt.UTC).date())
            break
    if raw.date_hint is None:
        stamps = [ts for k in rows for _, ts in rows[k] if ts > 1e9]
        if stamps:
            raw.date_hint = ("the tlog's receive time stamps", _dt.datetime.fromtimestamp(stamps[0], _dt.UTC).date())

    def boot_s(usec: float) -> float:
        s = usec * 1e-6
        if s > 1e9 and boot_offset is not None:  # UNIX epoch stamps -> boot clock
            return s - boot_offset
        return s

    hi = rows["HIGHRES_IMU"]
    if hi:
        t = np.array([boot_s(m.time_usec) for m, _ in hi])
        g = np.array([[m.xgyro, m.ygyro, m.zgyro] for m, _ in hi], float)
        a = np.array([[m.xacc, m.yacc, m.zacc] for m, _ in hi], float)
        tmp = np.array([m.temperature for m, _ in hi], float)
        raw.imus.append(_Imu("HIGHRES_IMU", t, g, a, tmp))
        upd = np.array([m.fields_updated for m, _ in hi], int)
        mnew = (upd & 0x1C0) != 0 if np.any(upd) else np.ones(len(hi), bool)
        mg = np.array([[m.xmag, m.ymag, m.zmag] for m, _ in hi], float)
        if np.any(mnew) and np.any(np.abs(mg) > 0):
            raw.mags.append(("HIGHRES_IMU.xmag (gauss)", t[mnew], mg[mnew] * GAUSS, None))
        pnew = (upd & 0x800) != 0 if np.any(upd) else np.ones(len(hi), bool)
        pa = np.array([m.pressure_alt for m, _ in hi], float)
        if np.any(pnew) and np.any(pa != 0):
            raw.baro = ("HIGHRES_IMU.pressure_alt", t[pnew], pa[pnew])
    for name in ("SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3"):
        s = rows[name]
        if not s:
            continue
        t = np.array([m.time_boot_ms * 1e-3 for m, _ in s])
        g = np.array([[m.xgyro, m.ygyro, m.zgyro] for m, _ in s], float) * 1e-3
        a = np.array([[m.xacc, m.yacc, m.zacc] for m, _ in s], float) * 1e-3 * G0
        raw.imus.append(_Imu(f"{name} (mrad/s, mG)", t, g, a, np.full(t.size, np.nan)))
        if not raw.mags:
            mg = np.array([[m.xmag, m.ymag, m.zmag] for m, _ in s], float)
            if np.any(mg != 0):
                raw.mags.append((f"{name}.xmag (mgauss)", t, mg * MILLIGAUSS, None))
    if rows["RAW_IMU"] and not raw.imus:
        raw.notes.append("RAW_IMU holds raw ADC counts of unknown scale; not imported")
    if raw.baro is None and rows["SCALED_PRESSURE"]:
        s = rows["SCALED_PRESSURE"]
        raw.baro = (
            "SCALED_PRESSURE.press_abs -> ISA pressure altitude",
            np.array([m.time_boot_ms * 1e-3 for m, _ in s]),
            isa_pressure_altitude(np.array([m.press_abs * 100.0 for m, _ in s])),
        )
    for m, _ in rows["GPS_RAW_INT"]:
        if m.fix_type >= 3 and (m.lat or m.lon):
            date = None
            if m.time_usec > 1e15:
                date = _dt.datetime.fromtimestamp(m.time_usec * 1e-6, _dt.UTC).date()
            raw.fix = ("GPS_RAW_INT first 3D fix", m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, date)
            break
    if raw.fix is None:
        for m, _ in rows["GLOBAL_POSITION_INT"]:
            if m.lat or m.lon:
                raw.fix = (
                    f"GLOBAL_POSITION_INT (the autopilot's fused position) at t = {m.time_boot_ms * 1e-3:.1f} s",
                    m.lat * 1e-7,
                    m.lon * 1e-7,
                    m.alt * 1e-3,
                    None,
                )
                break
    at = rows["ATTITUDE"]
    if at:
        raw.ref = _euler_ref(
            [m.time_boot_ms * 1e-3 for m, _ in at],
            [m.roll for m, _ in at],
            [m.pitch for m, _ in at],
            [m.yaw for m, _ in at],
            "ATTITUDE (the autopilot's attitude)",
        )
    return raw


# ------------------------------------------------------------------------------------------------
# assembly
#: the median |f| an IMU in m/s^2 may have: a fighter pulling g for much of a log reaches a few g, while an IMU
#: read in g (median about 1) or milli-g (about 1000) falls outside (the unit errors this check is for)
ACCEL_MEDIAN_RANGE_MPS2 = (0.3 * G0, 10.0 * G0)


def imu_health(imu: _Imu) -> str:
    """``"healthy"`` or why not: finite, changing, median |f| in :data:`ACCEL_MEDIAN_RANGE_MPS2` (m/s^2, not g or
    milli-g), error counters not climbing."""
    n = imu.t.size
    if n < 10:
        return f"unhealthy: {n} samples"
    if not (np.all(np.isfinite(imu.gyro)) and np.all(np.isfinite(imu.accel))):
        bad = int((~np.isfinite(imu.gyro).all(1) | ~np.isfinite(imu.accel).all(1)).sum())
        if bad > 0.01 * n:
            return f"unhealthy: {bad} non-finite samples"
    if np.any(np.nanstd(imu.gyro, axis=0) == 0.0) or np.any(np.nanstd(imu.accel, axis=0) == 0.0):
        return "unhealthy: an axis never changes (stuck)"
    fmed = float(np.nanmedian(np.linalg.norm(imu.accel, axis=1)))
    lo, hi = ACCEL_MEDIAN_RANGE_MPS2
    if not lo < fmed < hi:
        return f"unhealthy: median |f| = {fmed:.4g} m/s^2 (allowed {lo:.3g} to {hi:.3g}: m/s^2, not g or milli-g)"
    if imu.errors is not None and imu.errors.size and imu.errors[-1] - imu.errors[0] > 0.01 * n:
        return f"unhealthy: error counter rose by {int(imu.errors[-1] - imu.errors[0])}"
    return "healthy"


def _clean_time(imu: _Imu) -> tuple[_Imu, int]:
    ok = np.isfinite(imu.t) & np.all(np.isfinite(imu.gyro), axis=1) & np.all(np.isfinite(imu.accel), axis=1)
    idx = np.flatnonzero(ok)
    keep = [int(i) for i in idx[:1]]
    for i in idx[1:]:
        if imu.t[i] > imu.t[keep[-1]]:
            keep.append(int(i))
    k = np.asarray(keep, int)
    errs = imu.errors[k] if imu.errors is not None else None
    return _Imu(imu.name, imu.t[k], imu.gyro[k], imu.accel[k], imu.temp[k], errs), imu.t.size - k.size


def increments(t: np.ndarray, x: np.ndarray, method: str, dt0: float) -> np.ndarray:
    """Per-row integrals of a sampled rate over ``(t[k-1], t[k]]`` (module docstring); row 0 spans ``dt0``."""
    dt = np.diff(t)
    out = np.empty_like(x)
    out[0] = x[0] * dt0
    if method == "trapezoid":
        out[1:] = 0.5 * (x[1:] + x[:-1]) * dt[:, None]
    elif method == "hold":
        out[1:] = x[1:] * dt[:, None]
    else:
        raise ValueError(f"increments: method {method!r}; allowed: trapezoid, hold")
    return out


def place_on_rows(t_rows: np.ndarray, t_samp: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Put each sample on the row whose interval ``(t[k-1], t[k]]`` holds its time (NaN elsewhere; last wins)."""
    v = np.asarray(v, float)
    out = np.full((t_rows.size,) + v.shape[1:], np.nan)
    if t_samp.size == 0:
        return out
    k = np.searchsorted(t_rows, t_samp, side="left")
    inside = (t_samp >= t_rows[0] - 1e-9) & (k < t_rows.size) & np.all(np.isfinite(v.reshape(v.shape[0], -1)), axis=1)
    out[k[inside]] = v[inside]
    return out


def detect_overrange(t: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> tuple[np.ndarray, list[SaturationEvent]]:
    """Overrange mask (bits as docs/sensor-log.md) and events: |axis| >= 90 % of the assumed full scale."""
    g_hit = np.abs(gyro) >= OVERRANGE_FRACTION * GYRO_RANGE_RAD_S
    a_hit = np.abs(accel) >= OVERRANGE_FRACTION * ACCEL_RANGE_MPS2
    bits = (g_hit * np.array([1, 2, 4])).sum(1) + (a_hit * np.array([8, 16, 32])).sum(1)
    events = []
    for sensor, hit, x, fs in (("gyro", g_hit, gyro, GYRO_RANGE_RAD_S), ("accel", a_hit, accel, ACCEL_RANGE_MPS2)):
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size == 0:
            continue
        groups = np.split(rows, np.flatnonzero(np.diff(t[rows]) > 0.5) + 1)
        for grp in groups:
            axes = "".join(a for i, a in enumerate("xyz") if hit[grp, i].any())
            events.append(
                SaturationEvent(
                    float(t[grp[0]]), float(t[grp[-1]]), sensor, axes, float(np.abs(x[grp]).max()), fs, int(grp.size)
                )
            )
    events.sort(key=lambda e: e.t_start_s)
    return bits.astype(np.uint8), events


def import_log(path: str | Path, meta: SensorMeta | None = None, meta_file: str | Path | None = None) -> ImportedLog:
    """Read a ``.bin`` / ``.tlog`` / ``.ulg`` log into the AHRS input model (module docstring).

    ``meta`` (read from ``meta_file``, named in errors) overrides position and date; its ``imu_rate_hz`` must
    agree with the log's timestamps (:func:`runner.sensor_io.check_imu_rate`).  Without it position and date
    come from the log's first good GPS fix (and its date), and a log without one raises
    :class:`LogImportError` asking for ``--meta``; a GPS date outside
    :data:`runner.sensor_io.DATE_RANGE` is refused.
    """
    from runner.sensor_io import DATE_RANGE, SensorLogError, check_imu_rate

    path = Path(path)
    fmt = detect_format(path)
    reader = {"dataflash": _read_dataflash, "tlog": _read_tlog, "ulog": _read_ulog}[fmt]
    raw = reader(path)
    rep = ImportReport(path=str(path), format=fmt, partial=raw.partial, notes=list(raw.notes))
    if not raw.imus:
        what = {
            "dataflash": "IMU messages",
            "tlog": "HIGHRES_IMU or SCALED_IMU messages",
            "ulog": "a sensor_combined topic",
        }[fmt]
        raise LogImportError(
            f"{path}: no {what}; the AHRS needs rates and accelerations"
            + (" (the file looks truncated)" if raw.partial else "")
        )
    chosen = None
    for imu in raw.imus:
        imu_c, dropped = _clean_time(imu)
        h = imu_health(imu_c)
        rep.imu_health[imu.name] = h + (f" ({dropped} non-increasing or non-finite rows dropped)" if dropped else "")
        if chosen is None and h == "healthy":
            chosen, n_drop = imu_c, dropped
    if chosen is None:
        raise LogImportError(f"{path}: no healthy IMU ({'; '.join(f'{k}: {v}' for k, v in rep.imu_health.items())})")
    rep.imu = f"{chosen.name} - first healthy of {', '.join(i.name for i in raw.imus)}"
    if n_drop:
        rep.notes.append(f"{n_drop} IMU rows dropped (time not increasing or values not finite)")
    t = chosen.t
    dt = np.diff(t)
    rate = 1.0 / float(np.median(dt))
    rep.integration = (
        "trapezoidal integration of point samples" if raw.integration == "trapezoid" else "interval-mean rate x dt"
    ) + f", {rate:.1f} Hz"
    gaps = dt > 2.5 / rate
    if gaps.any():
        rep.notes.append(
            f"{int(gaps.sum())} IMU gaps longer than 2.5 periods (longest {dt.max():.3f} s at "
            f"{t[1:][np.argmax(dt)]:.2f} s); the increments bridge them"
        )
    dth = increments(t, chosen.gyro, raw.integration, 1.0 / rate)
    dv = increments(t, chosen.accel, raw.integration, 1.0 / rate)
    mag = np.full((t.size, 3), np.nan)
    for name, tm, m, health in raw.mags:
        ok = np.all(np.isfinite(m), axis=1) & (np.linalg.norm(m, axis=1) > 0)
        if health is not None:
            ok &= health > 0
        if ok.sum() < 2:
            continue
        mag = place_on_rows(t, tm[ok], m[ok])
        rep.mag = f"{name}, {ok.sum()} samples" + (f" (first usable of {len(raw.mags)})" if len(raw.mags) > 1 else "")
        break
    alt = np.full(t.size, np.nan)
    if raw.baro is not None:
        name, tb, hb = raw.baro
        alt = place_on_rows(t, tb, hb)
        rep.baro = f"{name}, {np.isfinite(alt).sum()} samples"
    tas = np.full(t.size, np.nan)
    if raw.tas is not None:
        name, ta, va = raw.tas
        tas = place_on_rows(t, ta, np.clip(va, 0.0, None))
        rep.airspeed = f"{name}, {np.isfinite(tas).sum()} samples"
    temp = np.where((chosen.temp > -100) & (chosen.temp < 200), chosen.temp, np.nan)
    log = SensorLog(t_s=t, dtheta_b=dth, dv_b=dv, mag_b=mag, tas=tas, alt=alt, temp_c=temp)
    if meta is not None:
        try:
            check_imu_rate(meta_file or "--meta", meta.imu_rate_hz, path, t)
        except SensorLogError as exc:
            raise LogImportError(str(exc)) from None
        meta = dataclasses.replace(meta, imu_rate_hz=meta.imu_rate_hz or rate)
        rep.position = f"from --meta: {meta.lat_deg:.5f}, {meta.lon_deg:.5f}, {meta.date}"
    else:
        if raw.fix is None:
            raise LogImportError(
                f"{path}: no GPS fix in the log; position and date are needed for the magnetic "
                "field: give --meta META.yaml (docs/sensor-log.md)"
            )
        src, lat, lon, alt0, date = raw.fix
        if date is None and raw.date_hint is not None:
            date, src = raw.date_hint[1], src + f"; date from {raw.date_hint[0]}"
        if date is None:
            raise LogImportError(f"{path}: the log's GPS gives no date; give --meta META.yaml with the flight date")
        if not DATE_RANGE[0] <= date <= DATE_RANGE[1]:
            raise LogImportError(f"{path}: the log's date {date} ({src}) is implausible; allowed: "
                                 f"{DATE_RANGE[0]} to {DATE_RANGE[1]}: give --meta META.yaml with the flight date")
        meta = SensorMeta(lat_deg=lat, lon_deg=lon, date=date, imu_rate_hz=rate, alt_m=alt0)
        rep.position = f"{lat:.6f}, {lon:.6f}, {alt0:.0f} m, {date} ({src})"
    if raw.ref is not None and len(raw.ref) >= 2:
        rep.reference = raw.ref.source + (f"; also present: {', '.join(raw.others)}" if raw.others else "")
    over, events = detect_overrange(t, chosen.gyro, chosen.accel)
    rep.saturation = events
    if raw.ref is not None and raw.ref.t_s[-1] > t[-1] + 5.0:
        rep.partial = True
    return ImportedLog(log, meta, raw.ref if raw.ref is not None and len(raw.ref) >= 2 else None, rep, over)


# ------------------------------------------------------------------------------------------------
# comparison with the autopilot's attitude
@dataclasses.dataclass
class AxisError:
    rms_deg: float
    max_deg: float
    mean_deg: float
    n: int


def compare_attitude(
    t_est: np.ndarray,
    q_est: np.ndarray,
    ref: ReferenceAttitude,
    t_from: float | None = None,
    t_to: float | None = None,
    heading_pitch_limit_deg: float = 80.0,
) -> dict[str, AxisError]:
    """RMS / max / mean of (estimate - reference) roll, pitch, heading (deg) at the reference times.

    The estimate is slerped to each reference time inside ``[t_from, t_to]`` (default: its span); roll and
    heading only where ``|reference pitch| < heading_pitch_limit_deg`` (gimbal lock; as ``run`` scores them,
    :mod:`runner.scoring`).
    """
    from runner.scoring import euler_errors, slerp_quat

    lo = t_est[0] if t_from is None else max(t_from, t_est[0])
    hi = t_est[-1] if t_to is None else min(t_to, t_est[-1])
    sel = (ref.t_s >= lo) & (ref.t_s <= hi)
    out = {}
    if sel.sum() < 1:
        return {k: AxisError(math.nan, math.nan, math.nan, 0) for k in ("roll", "pitch", "heading")}
    e = euler_from_quat(slerp_quat(t_est, q_est, ref.t_s[sel]))
    err = euler_errors(e, Euler(roll=ref.roll[sel], pitch=ref.pitch[sel], heading=ref.heading[sel]),
                       math.radians(heading_pitch_limit_deg))
    for name in ("roll", "pitch", "heading"):
        d = np.degrees(getattr(err, name))
        ok = np.isfinite(d)
        if name == "heading":
            ok &= ref.t_s[sel] >= ref.heading_from_s
        d = d[ok]
        out[name] = (
            AxisError(float(np.sqrt(np.mean(d**2))), float(np.max(np.abs(d))), float(np.mean(d)), int(d.size))
            if d.size
            else AxisError(math.nan, math.nan, math.nan, 0)
        )
    return out


def comparison_table(errs: dict[str, AxisError], title: str) -> str:
    lines = [title, "  axis      rms_deg   max_deg  mean_deg      n"]
    for k, v in errs.items():
        lines.append(f"  {k:8s}{v.rms_deg:9.3f}{v.max_deg:10.3f}{v.mean_deg:10.3f}{v.n:7d}")
    return "\n".join(lines)


def reference_quat(ref: ReferenceAttitude) -> np.ndarray:
    """The reference attitude as ``q_nb`` (N, 4)."""
    return quat_from_euler(Euler(roll=ref.roll, pitch=ref.pitch, heading=ref.heading))


# ------------------------------------------------------------------------------------------------
# the replay command for these formats (called from runner.cmd_replay.main)
def is_autopilot_log(path: str | Path) -> bool:
    """True for a path that :func:`import_log` reads (by extension, or by magic for an unknown extension)."""
    p = Path(path)
    if p.suffix.lower() in FORMATS:
        return True
    if p.suffix.lower() in (".csv", ".parquet"):
        return False
    try:
        detect_format(p)
    except LogImportError:
        return False
    return True


@dataclasses.dataclass
class LogReplay:
    imported: ImportedLog
    estimate: object  # ahrs.estimate.Estimate
    settings: EkfSettings
    errors: dict[str, AxisError] | None  # after alignment, whole log
    errors_clean: dict[str, AxisError] | None  # after alignment, before the first saturation


def replay_log(
    path: str | Path,
    meta: SensorMeta | None = None,
    sensor_class: str = "mems",
    variant: str = DEFAULT_VARIANT,
    lever_arm_m=(0.0, 0.0, 0.0),
    mag_cal=None,
    overrides=None,
    meta_file=None,
    settings_file=None,
) -> LogReplay:
    """Import a log, run the AHRS with the sensor class's settings (and ``overrides``, a mapping of
    ``EkfSettings`` fields over them: ``replay --settings``, checked against the log's IMU rate as
    :func:`runner.cmd_replay.check_settings`), compare with the autopilot's attitude.  ``meta_file`` and
    ``settings_file`` name the files in errors."""
    from ahrs.run import run_ahrs
    from runner.cmd_replay import check_settings  # (cmd_replay imports this module)
    from runner.filter_config import apply_overrides

    imp = import_log(path, meta, meta_file)
    settings = dataclasses.replace(
        sensor_class_settings(sensor_class), lever_arm_m=tuple(lever_arm_m), coning_compensation=True
    )
    settings = apply_overrides(settings, overrides)
    check_settings(settings_file, overrides, settings, imp.meta.imu_rate_hz, path)
    try:
        est = run_ahrs(imp.log, imp.meta, settings, variant, mag_cal)
    except ValueError as exc:
        raise LogImportError(f"{path}: {exc}") from None
    errs = clean = None
    if imp.reference is not None:
        t0 = imp.log.t_s[0] + settings.align_duration_s
        errs = compare_attitude(est.t_s, est.q_nb, imp.reference, t_from=t0)
        if imp.report.saturation:
            clean = compare_attitude(
                est.t_s, est.q_nb, imp.reference, t_from=t0, t_to=imp.report.saturation[0].t_start_s
            )
    return LogReplay(imp, est, settings, errs, clean)


def add_replay_args(p) -> None:
    """Options of ``replay`` that only autopilot logs use."""
    p.add_argument(
        "--sensor-class",
        choices=sorted(SENSOR_CLASSES),
        default=None,
        help="filter settings for autopilot logs (.bin/.tlog/.ulg): mems (default) or fog",
    )


def replay_main(args) -> int:
    """``replay`` for ``.bin`` / ``.tlog`` / ``.ulg``: import, run, write EST.csv, print the comparison."""
    from runner.cmd_replay import (
        check_truth_overlap,
        error_table,
        lever_arm_and_settings,
        read_mag_cal,
        read_truth_angles,
        warn_date,
        write_csv_atomic,
    )
    from runner.output_files import OutputError, check_new_file
    from runner.sensor_io import SensorLogError, read_meta_full

    try:
        out = check_new_file(args.out)
    except OutputError as exc:
        raise LogImportError(str(exc)) from None
    arm, overrides = lever_arm_and_settings(args)
    meta = None
    if args.meta:
        try:
            meta = read_meta_full(args.meta)[0]
        except SensorLogError as exc:
            raise LogImportError(str(exc)) from None
    cal = read_mag_cal(args.mag_cal) if args.mag_cal else None
    truth = read_truth_angles(Path(args.truth)) if args.truth else None
    r = replay_log(args.log, meta, getattr(args, "sensor_class", None) or "mems", args.variant, arm, cal, overrides,
                   meta_file=args.meta, settings_file=getattr(args, "settings", None))
    if truth is not None:
        check_truth_overlap(args.truth, truth, float(r.estimate.t_s[0]), float(r.estimate.t_s[-1]))
    for line in r.imported.report.lines():
        print(line)
    if args.variant in ("paper9", "paper9_sf") and not np.any(np.isfinite(r.imported.log.tas)):
        print(
            "  note: no airspeed in this log: without air data the maneuver states see the whole acceleration; "
            "--variant no_maneuver_states may do better on a vehicle that rarely accelerates (docs/log-formats.md)"
        )
    est = r.estimate
    e = euler_from_quat(est.q_nb)
    roll, pitch, heading = np.degrees(e.roll), np.degrees(e.pitch), np.degrees(e.heading)
    sig = np.degrees(est.sigma_att_n)
    cols = [
        est.t_s,
        roll,
        pitch,
        heading,
        sig[:, 0],
        sig[:, 1],
        sig[:, 2],
        est.rejected_accel.astype(float),
        est.rejected_mag.astype(float),
    ]
    if not all(np.all(np.isfinite(c)) for c in cols):
        raise LogImportError(f"{args.log}: the filter produced non-finite output; nothing written")
    write_csv_atomic(
        out,
        [
            "t_s",
            "roll_deg",
            "pitch_deg",
            "heading_deg",
            "sigma_n_deg",
            "sigma_e_deg",
            "sigma_d_deg",
            "rejected_accel",
            "rejected_mag",
        ],
        cols,
    )
    sensor_class = getattr(args, "sensor_class", None) or "mems"
    print(f"replay: {len(est)} samples, variant {args.variant}, sensor class {sensor_class} -> {out} (t_s on the log's "
          "boot clock)")
    from runner.cmd_replay import print_model_check  # (cmd_replay imports this module)

    print_model_check(est)
    if r.errors is not None:
        print(comparison_table(r.errors, f"estimate - autopilot ({r.imported.reference.source}), after alignment:"))
        if r.errors_clean is not None:
            t_sat = r.imported.report.saturation[0].t_start_s
            print(comparison_table(r.errors_clean, f"before the first saturation (t < {t_sat:.2f} s):"))
    else:
        print("replay: the log carries no reference attitude; no comparison")
    if truth is not None:
        print(error_table(est.t_s, roll, pitch, heading, truth))
    warn_date(args.meta or args.log, r.imported.meta.date)  # once the work has succeeded: a refusal is one line
    return 0
