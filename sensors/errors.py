"""The errors one synthesis run injected: every draw, recorded exactly (SI units, rad).

These objects describe the *sensor*; they are separate from the truth (:class:`sensors.truth.Truth`)
and from whatever a filter assumes.  Static draws serialize to plain dicts (:meth:`RealizedErrors.to_dict`,
written as YAML/JSON by :mod:`runner.sensor_io`); time series (the slowly varying bias actually applied,
temperature, overrange flags, true sample instants) are in :class:`ErrorSeries`.

Matrices map body to sensor axes: ``v_s = T @ v_b``.  ``C_sb`` is the mounting rotation,
``nonorthogonality`` the off-diagonal part ``N`` of the triad (``I + N``), ``scale_factor`` the per-axis
relative error ``SF`` so that ``T = (I + diag(SF)) (I + N) C_sb``.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


@dataclasses.dataclass(frozen=True)
class MountAngles:
    """A mounting as ZYX Euler angles (deg) of the sensor axes s relative to body:
    ``C_bs = Rz(yaw) Ry(pitch) Rx(roll)`` (:class:`sensors.spec.InstallationSpec`)."""

    roll: float
    pitch: float
    yaw: float


@dataclasses.dataclass
class TriadErrors:
    """Drawn errors of one inertial triad (gyro: rad/s; accelerometer: m/s^2).

    Attributes:
        C_sb: mounting rotation body -> sensor, (3, 3).
        nonorthogonality: off-diagonal misalignment ``N`` (zero diagonal), (3, 3).
        scale_factor: scale-factor error (repeatability draw), fraction, (3,).
        nonlinearity: scale-factor nonlinearity at full scale, fraction, (3,) (gyro odd, accel even).
        T: the composite map ``(I + diag(SF)) (I + N) C_sb``, (3, 3).
        bias_room: constant residual bias at the reference temperature, (3,).
        bias_turn_on: run-to-run (repeatability) bias of this run, (3,).
        temp_c1, temp_c2: injected temperature-bias coefficients per axis, per K and per K^2, (3,)
            (the compensation residual when compensated, else the raw thermal sensitivity).
        temp_raw_c1, temp_raw_c2: the raw (uncompensated) thermal coefficients, (3,).
        g_sensitivity: gyro only, rad/s per m/s^2 of specific force, (3, 3) (zeros for the accelerometer).
        lever_arm_b: where the triad sits, body FRD from the CG, m, (3,).
        quantum: pulse weight (rad or m/s); 0 = none.
        range: saturation limit (rad/s or m/s^2).
        tau_bandwidth_s: time constant of the first-order dynamic response, s (0 = none).
    """

    C_sb: np.ndarray
    nonorthogonality: np.ndarray
    scale_factor: np.ndarray
    nonlinearity: np.ndarray
    T: np.ndarray
    bias_room: np.ndarray
    bias_turn_on: np.ndarray
    temp_c1: np.ndarray
    temp_c2: np.ndarray
    temp_raw_c1: np.ndarray
    temp_raw_c2: np.ndarray
    g_sensitivity: np.ndarray
    lever_arm_b: np.ndarray
    quantum: float
    range: float
    tau_bandwidth_s: float


@dataclasses.dataclass
class MagErrors:
    """Drawn magnetometer errors (T).

    Model: ``m_s = (I + N) C_sb (K m_b + hard_iron_b + d_b(t)) + noise``; ``K = I + soft_iron``.

    Attributes:
        C_sb: mounting rotation, (3, 3).  nonorthogonality: ``N``, (3, 3).
        hard_iron_b: (3,) T (the paper's e, f and a vertical term).  soft_iron: ``S`` of ``K = I + S``, (3, 3).
        lever_arm_b: fluxgate position, body FRD from the CG, m.  latency_s: serial latency.
        load_steps: ``(t_s, dx, dy, dz)`` disturbance steps (T) in body axes.
    """

    C_sb: np.ndarray
    nonorthogonality: np.ndarray
    hard_iron_b: np.ndarray
    soft_iron: np.ndarray
    lever_arm_b: np.ndarray
    latency_s: float
    load_steps: list


@dataclasses.dataclass
class ErrorSeries:
    """Per-IMU-row series of what was applied (K rows, the log's rows before faults).

    Attributes:
        t_s: nominal sample time (the log's time stamp), s.
        sample_time_s: true sample instant (with jitter), s.
        temp_true_c: true sensor temperature, degC.
        gyro_bias_s: total slowly varying gyro bias in sensor axes (room + turn-on + temperature +
            bias instability + rate random walk), rad/s, (K, 3).
        accel_bias_s: the same for the accelerometers, m/s^2, (K, 3).
        gyro_overrange, accel_overrange: saturation flags per axis, (K, 3) bool.
        mag_sample_time_s: true measurement instants of the magnetometer samples, s, (M,).
        mag_row: the log row each sample was delivered on, (M,).
    """

    t_s: np.ndarray
    sample_time_s: np.ndarray
    temp_true_c: np.ndarray
    gyro_bias_s: np.ndarray
    accel_bias_s: np.ndarray
    gyro_overrange: np.ndarray
    accel_overrange: np.ndarray
    mag_sample_time_s: np.ndarray
    mag_row: np.ndarray


@dataclasses.dataclass
class RealizedErrors:
    """Everything one run injected.

    ``spec`` is the :class:`sensors.spec.SensorSpec` as a dict; ``faults`` the records of the faults
    applied; ``overrange`` the per-log-row status bitmask the unit reported (bits 0-2 gyro x, y, z, bits
    3-5 accelerometer x, y, z; aligned with the log after faults), uint8.  ``imu_mount_deg`` is the IMU's
    true mounting of this run: the harmonized boresight plus the drawn harmonization residual (the
    ``C_sb`` of ``gyro`` and ``accel`` is built from it).
    """

    spec: dict
    increments: str
    gyro: TriadErrors
    accel: TriadErrors
    mag: MagErrors
    faults: list
    series: ErrorSeries
    overrange: np.ndarray
    imu_mount_deg: MountAngles

    def to_dict(self) -> dict:
        """The static draws and the spec as plain, YAML/JSON-ready data (no time series)."""
        return {
            "increments": self.increments,
            "imu_mount_deg": _plain(dataclasses.asdict(self.imu_mount_deg)),
            "gyro": _plain(dataclasses.asdict(self.gyro)),
            "accel": _plain(dataclasses.asdict(self.accel)),
            "mag": _plain(dataclasses.asdict(self.mag)),
            "faults": _plain(self.faults),
            "spec": _plain(self.spec),
        }
