"""The Earth's main magnetic field from the World Magnetic Model (WMM2025, via pygeomag).

Used both by the sensor synthesizer (the truth field) and by the AHRS (the field it assumes, and the
declination that turns magnetic heading into true heading).  Field vectors are in NED and in tesla.
pygeomag evaluates one point per call (about 0.1 ms), so long trajectories are evaluated on a coarse
time grid and interpolated: the main field changes by well under 1 nT over a second of flight.
"""

from __future__ import annotations

import datetime as _dt
from functools import lru_cache

import numpy as np

NT = 1e-9  # one nanotesla in tesla


@lru_cache(maxsize=1)
def _model():
    from pygeomag import GeoMag

    return GeoMag(coefficients_file="wmm/WMM_2025.COF")


def decimal_year(date: _dt.date) -> float:
    """Decimal year of a calendar date (noon), the time argument of the WMM."""
    start = _dt.date(date.year, 1, 1)
    days = (_dt.date(date.year + 1, 1, 1) - start).days
    return date.year + ((date - start).days + 0.5) / days


def field_n(lat: float, lon: float, alt: float, year: float) -> np.ndarray:
    """Main field ``m_n`` (T) in NED at geodetic ``lat``/``lon`` (rad), height ``alt`` (m), decimal ``year``."""
    r = _model().calculate(
        glat=float(np.degrees(lat)), glon=float(np.degrees(lon)), alt=float(alt) / 1000.0, time=float(year),
        allow_date_outside_lifespan=True,
    )
    return np.array([r.x, r.y, r.z]) * NT


def declination(lat: float, lon: float, alt: float, year: float) -> float:
    """Magnetic declination (rad, east positive): true heading = magnetic heading + declination."""
    m = field_n(lat, lon, alt, year)
    return float(np.arctan2(m[1], m[0]))


def field_n_along(t_s: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray, year: float,
                  step_s: float = 1.0) -> np.ndarray:
    """``m_n`` (T), (N, 3), along a trajectory: evaluated every ``step_s`` seconds and interpolated linearly."""
    t_s = np.asarray(t_s, dtype=float)
    if t_s.size == 0:
        return np.zeros((0, 3))
    grid = np.arange(t_s[0], t_s[-1] + step_s, step_s)
    idx = np.clip(np.searchsorted(t_s, grid), 0, t_s.size - 1)
    samples = np.array([field_n(lat[i], lon[i], alt[i], year) for i in idx])
    tg = t_s[idx]
    if tg.size == 1:
        return np.repeat(samples, t_s.size, axis=0)
    return np.stack([np.interp(t_s, tg, samples[:, k]) for k in range(3)], axis=-1)
