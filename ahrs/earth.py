"""WGS84 Earth model: frames n and e, radii of curvature, Earth and transport rates, normal gravity.

The constants are the ones JSBSim uses (FGInertial: a = 20925646.32546 ft, Omega = 7.292115e-5 rad/s),
so that truth recorded from JSBSim and the models here agree to double precision.
Latitudes are geodetic; ``lat``/``lon`` in rad, ``alt`` (height above the ellipsoid) in m.
"""

from __future__ import annotations

import numpy as np

A_M = 6378137.0  # WGS84 semi-major axis
F = 1.0 / 298.257223563  # WGS84 flattening
B_M = A_M * (1.0 - F)
E2 = F * (2.0 - F)  # first eccentricity squared
OMEGA_IE = 7.292115e-5  # Earth rotation rate, rad/s
GM = 3.986004418e14  # m^3/s^2
G_EQUATOR = 9.7803253359  # normal gravity on the equator, m/s^2
G_POLE = 9.8321849378
K_SOMIGLIANA = (B_M * G_POLE - A_M * G_EQUATOR) / (A_M * G_EQUATOR)
G0 = 9.80665  # standard gravity, for g units only


def radii(lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Meridian radius ``R_N`` and prime-vertical radius ``R_E`` (m) at geodetic latitude ``lat``."""
    s2 = np.sin(lat) ** 2
    d = 1.0 - E2 * s2
    r_e = A_M / np.sqrt(d)
    r_n = A_M * (1.0 - E2) / d**1.5
    return r_n, r_e


def C_ne(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """DCM from ECEF to local NED (``v_n = C_ne @ v_e``); (N,) -> (N, 3, 3)."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    out = np.empty(np.shape(lat) + (3, 3))
    out[..., 0, 0] = -sl * co
    out[..., 0, 1] = -sl * so
    out[..., 0, 2] = cl
    out[..., 1, 0] = -so
    out[..., 1, 1] = co
    out[..., 1, 2] = 0.0
    out[..., 2, 0] = -cl * co
    out[..., 2, 1] = -cl * so
    out[..., 2, 2] = -sl
    return out


def C_ei(earth_angle: np.ndarray) -> np.ndarray:
    """DCM from inertial to ECEF after the Earth has turned ``earth_angle`` (rad) about z."""
    c, s = np.cos(earth_angle), np.sin(earth_angle)
    out = np.zeros(np.shape(earth_angle) + (3, 3))
    out[..., 0, 0] = c
    out[..., 0, 1] = s
    out[..., 1, 0] = -s
    out[..., 1, 1] = c
    out[..., 2, 2] = 1.0
    return out


def ecef_from_lla(lat: np.ndarray, lon: np.ndarray, alt: np.ndarray) -> np.ndarray:
    """ECEF position (m), (N, 3)."""
    _, r_e = radii(lat)
    cl = np.cos(lat)
    return np.stack(
        [(r_e + alt) * cl * np.cos(lon), (r_e + alt) * cl * np.sin(lon), (r_e * (1.0 - E2) + alt) * np.sin(lat)],
        axis=-1,
    )


def earth_rate_n(lat: np.ndarray) -> np.ndarray:
    """``omega_ie_n`` = Omega * (cos lat, 0, -sin lat), rad/s, (N, 3)."""
    lat = np.asarray(lat, dtype=float)
    return OMEGA_IE * np.stack([np.cos(lat), np.zeros_like(lat), -np.sin(lat)], axis=-1)


def transport_rate_n(lat: np.ndarray, alt: np.ndarray, v_n: np.ndarray) -> np.ndarray:
    """``omega_en_n``: rate of n relative to e from the ground velocity ``v_n`` (m/s), rad/s, (N, 3).

    ``omega_en_n = (v_E / (R_E + h), -v_N / (R_N + h), -v_E tan(lat) / (R_E + h))``.
    """
    v_n = np.asarray(v_n, dtype=float)
    r_n, r_e = radii(lat)
    return np.stack(
        [v_n[..., 1] / (r_e + alt), -v_n[..., 0] / (r_n + alt), -v_n[..., 1] * np.tan(lat) / (r_e + alt)],
        axis=-1,
    )


def gravity_magnitude(lat: np.ndarray, alt: np.ndarray) -> np.ndarray:
    """Normal gravity (gravitation plus centrifugal), m/s^2: Somigliana with the free-air correction."""
    s2 = np.sin(lat) ** 2
    g_surface = G_EQUATOR * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    m = OMEGA_IE**2 * A_M**2 * B_M / GM
    return g_surface * (1.0 - 2.0 / A_M * (1.0 + F + m - 2.0 * F * s2) * alt + 3.0 / A_M**2 * alt**2)


def gravity_n(lat: np.ndarray, alt: np.ndarray) -> np.ndarray:
    """Normal gravity vector in NED, (N, 3): (0, 0, g)."""
    g = np.asarray(gravity_magnitude(lat, alt), dtype=float)
    return np.stack([np.zeros_like(g), np.zeros_like(g), g], axis=-1)
