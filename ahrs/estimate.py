"""The AHRS output: a struct of arrays, one row per IMU sample (what scoring, reports and Rerun read)."""

from __future__ import annotations

import dataclasses

import numpy as np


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

    def __len__(self) -> int:
        return int(self.t_s.shape[0])
