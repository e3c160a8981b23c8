"""The AHRS output: a struct of arrays, one row per IMU sample (what scoring, reports and Rerun read)."""

from __future__ import annotations

import dataclasses

import numpy as np

#: share of rejected accelerometer updates above which the acceleration model does not describe the flight.
#: Measured (per-update share, seeds 1000-1002): flights 1 / 2 / 3 in calm air 0.03 / 0.07 / 0.19, the demo
#: sampler 0.19 (loops reject most), the shared PX4 and ArduPilot logs 0.00-0.01; the same sorties in light
#: turbulence 0.93 / 0.87 / 0.81 and the demo 0.75-0.79 (docs/turbulence.md).
ACCEL_REJECTED_WARN = 0.5

#: the air-data INS's counterpart: the share of one air-data channel's updates (TAS, sideslip, angle of
#: attack) the gate rejected.  Measured (flights 1 and 3, seeds 1000-1001): calm air and light turbulence
#: 0.0000-0.0001; a TAS 15 m/s high, or 20 % low, over the second half of flight 1: 0.39 / 0.50 of the TAS
#: updates.  An airframe model off by 30 % (wing loading, lift slope) rejects none: the flow-model error
#: states take it, and the attitude stays within 0.01 deg of the right model's.
AIR_REJECTED_WARN = 0.05


def model_warning(accel_rejected_frac: float) -> str | None:
    """The one-line warning for a run whose accelerometer updates the gate mostly rejected, else None."""
    if not accel_rejected_frac > ACCEL_REJECTED_WARN:  # NaN (no update) gives no warning
        return None
    return (f"the innovation gate rejected {100.0 * accel_rejected_frac:.0f} % of the accelerometer updates (the "
            "shipped calm-air sorties reject 3-19 %): the filter's acceleration model does not describe this flight "
            "(turbulence?), the attitude rests on the gyros and the sigmas understate the error "
            "(docs/turbulence.md)")


def airdata_warning(air_rejected_frac: float) -> str | None:
    """The one-line warning for an air-data INS run whose gate rejected many of one air-data channel's
    updates (:meth:`Estimate.air_rejected_fraction`), else None."""
    if not air_rejected_frac > AIR_REJECTED_WARN:  # NaN (no update) gives no warning
        return None
    return (f"the innovation gate rejected {100.0 * air_rejected_frac:.0f} % of one air-data channel's updates (the "
            "shipped sorties, calm or in light turbulence, reject at most 0.01 %): the air data disagree with the "
            "inertial velocity (a pitot or air-data fault?) and the attitude rests on the rest")


def campaign_warning(accel_rejected_fracs, fallback: float, air_rejected_fracs=(),
                     air_fallback: float = float("nan")) -> str | None:
    """:func:`model_warning` (or, for the air-data INS, :func:`airdata_warning`) for the median over a
    campaign's runs (NaN entries, e.g. rows of a campaign resumed from an older code, left out); ``fallback``
    (the representative run's own share) when none has it."""
    def median_or(values, default):
        v = [float(f) for f in values if not np.isnan(f)]
        return float(np.median(v)) if v else float(default)

    air = median_or(air_rejected_fracs, air_fallback)
    if not np.isnan(air):
        return airdata_warning(air)
    return model_warning(median_or(accel_rejected_fracs, fallback))


@dataclasses.dataclass
class Estimate:
    """Attitude solution and its uncertainty.

    Attributes:
        t_s: time, s, (N,) (the sensor log's time base).
        q_nb: estimated attitude body->NED, (N, 4), scalar first; heading is true heading.
        sigma_att_n: one-sigma of the attitude error vector (eps_N, eps_E, eps_D) of eq. 5, rad, (N, 3).
        P_att_n: covariance of that attitude error vector, rad^2, (N, 3, 3) (for NEES).
        gyro_bias_b: estimated gyro bias, rad/s, (N, 3).
        sigma_gyro_bias_b: its one-sigma, rad/s, (N, 3).
        accel_maneuver_b: estimated maneuvering acceleration error delta-a of eq. 4, m/s^2, (N, 3).
        innov_accel_b: accelerometer innovation (eq. 7), m/s^2, (N, 3); NaN where no update.
        innov_mag_b: magnetometer innovation (eq. 8), T, (N, 3); NaN where no update.
        rejected_accel, rejected_mag: True where the innovation gate rejected that update, (N,).
        variant: the filter variant that produced this estimate.
        gyro_sf_b: estimated gyro scale-factor error per body axis, dimensionless, (N, 3) (None: not estimated).
        sigma_gyro_sf_b: its one-sigma, (N, 3) (zero for a variant without the scale-factor states).
        nis_air: normalized innovation squared ``r^2 / S`` of the air-data INS's TAS, sideslip and
            angle-of-attack updates, (N, 3); NaN where none (every other variant).
        rejected_air: True where the gate rejected that update, (N, 3).
        accel_bias_b: estimated accelerometer bias, m/s^2, (N, 3) (zero for a variant without the states).
        sigma_accel_bias_b: its one-sigma, (N, 3).
    """

    t_s: np.ndarray
    q_nb: np.ndarray
    sigma_att_n: np.ndarray
    P_att_n: np.ndarray
    gyro_bias_b: np.ndarray
    sigma_gyro_bias_b: np.ndarray
    accel_maneuver_b: np.ndarray
    innov_accel_b: np.ndarray
    innov_mag_b: np.ndarray
    rejected_accel: np.ndarray
    rejected_mag: np.ndarray
    variant: str = "paper9_sf"
    gyro_sf_b: np.ndarray | None = None
    sigma_gyro_sf_b: np.ndarray | None = None
    nis_air: np.ndarray | None = None
    rejected_air: np.ndarray | None = None
    accel_bias_b: np.ndarray | None = None
    sigma_accel_bias_b: np.ndarray | None = None

    def accel_rejected_fraction(self) -> float:
        """Share of the accelerometer updates (rows with an innovation) that the innovation gate rejected; NaN
        without any update.  The filter's own check of its acceleration model, needing no truth
        (:data:`ACCEL_REJECTED_WARN`)."""
        upd = np.isfinite(self.innov_accel_b[:, 0])
        n = int(upd.sum())
        return float(np.count_nonzero(self.rejected_accel[upd]) / n) if n else float("nan")

    def air_rejected_fraction(self) -> float:
        """The air-data INS's check of its air data, needing no truth (:data:`AIR_REJECTED_WARN`): the share of
        updates the innovation gate rejected, for the channel (TAS, sideslip, angle of attack) it rejected most;
        NaN without any update (every other variant)."""
        if self.nis_air is None:
            return float("nan")
        shares = [np.count_nonzero(self.rejected_air[upd, j]) / upd.sum()
                  for j, upd in enumerate(np.isfinite(self.nis_air).T) if upd.any()]
        return float(max(shares)) if shares else float("nan")

    def air_nis_mean(self) -> np.ndarray:
        """Mean NIS of the accepted TAS / sideslip / angle-of-attack updates, (3,); NaN without updates.  Not a
        chi-square figure to hold at 1: those variances are white-noise equivalents of errors correlated over
        seconds (measured 0.08 / under 0.01 / under 0.01 on the shipped sorties, docs/turbulence.md)."""
        out = np.full(3, np.nan)
        if self.nis_air is None:
            return out
        for j in range(3):
            ok = np.isfinite(self.nis_air[:, j]) & ~self.rejected_air[:, j]
            if ok.any():
                out[j] = float(np.mean(self.nis_air[ok, j]))
        return out

    def __len__(self) -> int:
        return int(self.t_s.shape[0])
