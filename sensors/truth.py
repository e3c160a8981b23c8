"""Exact truth of a flight: the struct of arrays that the flight layer records at the simulation rate.

Sample ``k`` holds the state at ``t_s[k]``.  The body rate ``omega_ib_b[k]`` and the specific force
``f_b[k]`` are the values the simulator held constant over the step ``(t_s[k], t_s[k+1]]``
(JSBSim with Buss-1 attitude and rectangular-Euler rate integrators, see :mod:`runner.flight`), so
``q_ib[k+1] = q_ib[k] * exp(omega_ib_b[k] * dt / 2)`` exactly.  This is what lets the sensor layer form
exact angle increments (coning included) from the sub-steps.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class Truth:
    """Truth time series; every array has leading dimension N (the number of simulation steps).

    Attributes:
        t_s: time since the start of the run, s.
        lat, lon: geodetic latitude and longitude, rad.
        alt: height above the WGS84 ellipsoid, m.
        v_n: velocity of the CG relative to the Earth in NED, m/s, (N, 3).
        q_nb: attitude quaternion body->NED, (N, 4), scalar first.
        omega_ib_b: inertial angular rate of b in b (FRD), rad/s, (N, 3).
        omega_dot_ib_b: its time derivative, rad/s^2, (N, 3) (for accelerometer lever arms).
        f_b: specific force at the CG in b, m/s^2, (N, 3).
        earth_angle: rotation of e relative to i since the start, rad (JSBSim's EPA minus its start value).
        tas: true airspeed, m/s.  alt_pressure: pressure altitude (ISA), m.
        mach, alpha, beta (rad), nz_g: air data and load factor (positive up, g).
        wind_n: wind velocity (air relative to Earth) in NED, m/s, (N, 3).
        segment: index into ``segment_names`` of the maneuver segment flown at each sample.
        segment_names: names of the segments, in flight order.
        on_ground: True where the sample is kinematic ground truth (compass swing), not JSBSim flight.
    """

    t_s: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    alt: np.ndarray
    v_n: np.ndarray
    q_nb: np.ndarray
    omega_ib_b: np.ndarray
    omega_dot_ib_b: np.ndarray
    f_b: np.ndarray
    earth_angle: np.ndarray
    tas: np.ndarray
    alt_pressure: np.ndarray
    mach: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    nz_g: np.ndarray
    wind_n: np.ndarray
    segment: np.ndarray
    segment_names: list[str]
    on_ground: np.ndarray

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def __getstate__(self) -> dict:
        # derived caches (e.g. scoring's resampled truth) are not part of the truth: never pickle them
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @property
    def dt(self) -> float:
        """The (uniform) simulation step, s."""
        return float(self.t_s[1] - self.t_s[0]) if len(self) > 1 else 0.0

    def slice(self, start: int, stop: int) -> Truth:
        """Samples ``start:stop`` as a new Truth (arrays are views)."""
        kw = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            kw[f.name] = v if f.name == "segment_names" else v[start:stop]
        return Truth(**kw)
