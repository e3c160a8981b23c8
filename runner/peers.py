"""Peer AHRS: x-io Fusion (``imufusion``) on the same sensor log, scored like ours.

Convention mapping (checked in tests/test_peers.py against known attitudes):

* Fusion runs with ``CONVENTION_NED``: its earth frame is NED and its sensor frame is our body FRD, so the
  quaternion it returns (w, x, y, z) is our ``q_nb`` (body -> NED, Hamilton, scalar first) directly.
* gyroscope: ``degrees(dtheta / dt)`` in deg/s, body FRD.
* accelerometer: in g.  imufusion 1.3 in NED expects the *gravity* direction (+1 g on z when level), i.e.
  minus the specific force: ``-(dv / dt) / g0``.
* magnetometer: the latest sample (held between samples; ``update_no_magnetometer`` before the first) in
  microtesla; Fusion normalises it, so only the direction matters.  Fusion's heading is magnetic: the result
  is turned to true heading by the WMM declination at the log's start (``q_true = Rz(decl) * q``).

Settings (:class:`FusionSettings`): gain (swept by :func:`sweep_gain`), the gyroscope range of the sensor
(deg/s), acceleration and magnetic rejection thresholds of 10 deg, a rejection timeout of 5 s; everything
else is Fusion's default (3 s start-up at high gain).  The result is an :class:`ahrs.estimate.Estimate` with
NaN in every uncertainty and bias field (Fusion has none), ``rejected_accel`` / ``rejected_mag`` from its
``accelerometer_ignored`` / ``magnetometer_ignored`` states, so :func:`runner.scoring.score_run` scores it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from ahrs import geomag
from ahrs.estimate import Estimate
from ahrs.rotations import quat_mul
from ahrs.sensor_log import SensorLog, SensorMeta, to_body_axes

G0 = 9.80665
DEFAULT_GAINS = (0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


@dataclasses.dataclass(frozen=True)
class FusionSettings:
    gain: float = 0.5
    gyroscope_range_deg_s: float = 2000.0
    acceleration_rejection_deg: float = 10.0
    magnetic_rejection_deg: float = 10.0
    rejection_timeout_s: float = 5.0
    use_mag: bool = True


def fusion_inputs(log: SensorLog, imu_rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(dt, gyro_deg_s, accel_g, mag_uT)`` for Fusion from the SensorLog (module docstring); mag NaN where none."""
    dt = np.diff(log.t_s, prepend=log.t_s[0] - 1.0 / imu_rate_hz)
    gyro = np.degrees(log.dtheta_b / dt[:, None])
    acc = -(log.dv_b / dt[:, None]) / G0
    mag = log.mag_b * 1e6
    return dt, gyro, acc, mag


def run_imufusion(log: SensorLog, meta: SensorMeta, settings: FusionSettings | None = None) -> Estimate:
    """Run Fusion over the log; returns an Estimate on the log's rows (module docstring)."""
    import imufusion

    s = settings or FusionSettings()
    rate = float(meta.imu_rate_hz)
    log = to_body_axes(log, meta)  # the same harmonization boresight as ours (ahrs.sensor_log)
    ahrs = imufusion.Ahrs()
    ahrs.set_settings(
        imufusion.AhrsSettings(
            sample_rate=rate,
            convention=imufusion.CONVENTION_NED,
            gain=s.gain,
            gyroscope_range=s.gyroscope_range_deg_s,
            acceleration_rejection=s.acceleration_rejection_deg,
            magnetic_rejection=s.magnetic_rejection_deg,
            rejection_timeout=s.rejection_timeout_s * rate,
        )
    )
    dt, gyro, acc, mag = fusion_inputs(log, rate)
    n = len(log)
    q = np.empty((n, 4))
    rej_a = np.zeros(n, bool)
    rej_m = np.zeros(n, bool)
    have_mag = np.all(np.isfinite(mag), axis=1) & s.use_mag
    held = None
    for k in range(n):
        g, a = gyro[k], acc[k]
        if not (np.all(np.isfinite(g)) and np.all(np.isfinite(a))):
            q[k] = q[k - 1] if k else (1.0, 0.0, 0.0, 0.0)
            continue
        ahrs.set_sample_period(float(dt[k]))
        if have_mag[k]:
            held = mag[k]
        if held is not None:
            ahrs.update(g, a, held)
        else:
            ahrs.update_no_magnetometer(g, a)
        q[k] = ahrs.get_quaternion()
        st = ahrs.get_internal_states()
        rej_a[k], rej_m[k] = st.accelerometer_ignored, st.magnetometer_ignored and held is not None
    dec = geomag.declination(
        math.radians(meta.lat_deg), math.radians(meta.lon_deg), meta.alt_m, geomag.decimal_year(meta.date)
    )
    qz = np.array([math.cos(dec / 2), 0.0, 0.0, math.sin(dec / 2)])
    q = quat_mul(np.broadcast_to(qz, q.shape), q)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    nan3 = np.full((n, 3), np.nan)
    return Estimate(
        t_s=np.asarray(log.t_s, float).copy(),
        q_nb=q,
        sigma_att_n=nan3.copy(),
        P_att_n=np.full((n, 3, 3), np.nan),
        gyro_bias_b=nan3.copy(),
        sigma_gyro_bias_b=nan3.copy(),
        accel_maneuver_b=nan3.copy(),
        innov_accel_b=nan3.copy(),
        innov_mag_b=nan3.copy(),
        rejected_accel=rej_a,
        rejected_mag=rej_m,
        variant="imufusion",
    )


def attitude_rms_deg(q_true: np.ndarray, q_est: np.ndarray, skip: int = 0) -> float:
    """RMS of the attitude error angle ``|eps_n|`` (deg) over rows ``skip:``."""
    from runner.scoring import attitude_error_n

    e = np.linalg.norm(attitude_error_n(q_true[skip:], q_est[skip:]), axis=1)
    return float(np.degrees(np.sqrt(np.mean(e**2))))


@dataclasses.dataclass
class GainSweep:
    best_gain: float
    rms_deg: dict[float, float]  # gain -> RMS attitude error angle, deg
    settings: FusionSettings


def sweep_gain(
    log: SensorLog,
    meta: SensorMeta,
    truth_fn: Callable[[np.ndarray], np.ndarray],
    gains: Sequence[float] = DEFAULT_GAINS,
    settings: FusionSettings | None = None,
    skip_s: float = 5.0,
) -> GainSweep:
    """Run Fusion at each gain on one scenario; keep the gain with the smallest RMS attitude error.

    ``truth_fn(t_s) -> q_nb`` (N, 4) gives the true attitude at the log's times.  The first ``skip_s``
    (Fusion's start-up) are not scored.
    """
    base = settings or FusionSettings()
    q_true = np.asarray(truth_fn(np.asarray(log.t_s, float)), float)
    skip = int(np.searchsorted(log.t_s, log.t_s[0] + skip_s))
    table = {}
    for g in gains:
        est = run_imufusion(log, meta, dataclasses.replace(base, gain=float(g)))
        table[float(g)] = attitude_rms_deg(q_true, est.q_nb, skip)
    best = min(table, key=table.get)
    return GainSweep(best, table, dataclasses.replace(base, gain=best))


@dataclasses.dataclass
class PeerComparison:
    """Our AHRS vs the peer on the same run: RMS per axis (deg) and the ratio peer / ours (> 1: we are better)."""

    ours_rms_deg: dict[str, float]
    peer_rms_deg: dict[str, float]
    ratio: dict[str, float]
    peer: str

    def table(self) -> str:
        lines = [f"axis       ours_rms  {self.peer}_rms   ratio"]
        for k in self.ratio:
            lines.append(f"{k:10s}{self.ours_rms_deg[k]:9.4f}{self.peer_rms_deg[k]:14.4f}{self.ratio[k]:8.1f}")
        return "\n".join(lines)


def compare_peers(
    truth, ours: Estimate, peer: Estimate, config=None, axes: Sequence[str] = ("roll", "pitch", "heading", "tilt")
) -> PeerComparison:
    """Score both estimates with :func:`runner.scoring.score_run` against ``truth``; report the ratios."""
    from runner.scoring import score_run

    s_ours, _ = score_run(truth, ours, config)
    s_peer, _ = score_run(truth, peer, config)
    o = {a: float(s_ours.stats[a].rms_deg) for a in axes}
    p = {a: float(s_peer.stats[a].rms_deg) for a in axes}
    r = {a: (p[a] / o[a]) if o[a] > 0 else math.inf for a in axes}
    return PeerComparison(o, p, r, peer.variant)
