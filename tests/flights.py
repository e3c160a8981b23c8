"""Shared, cached flights of the shipped scenarios for the tests (each sortie is flown once per session)."""

from __future__ import annotations

import functools
from pathlib import Path

import numba
import numpy as np

from runner.flight import FlightResult, fly_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@functools.cache
def flown(name: str) -> FlightResult:
    return fly_scenario(SCENARIOS / f"{name}.yaml")


@numba.njit(cache=True)
def integrate_body_rate(q0: np.ndarray, omega: np.ndarray, dt: float) -> np.ndarray:
    """``q[k+1] = q[k] * exp(omega[k] dt / 2)`` (Hamilton, scalar first), renormalized each step."""
    n = omega.shape[0]
    out = np.empty((n, 4))
    w0, x0, y0, z0 = q0[0], q0[1], q0[2], q0[3]
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = w0, x0, y0, z0
    for k in range(n - 1):
        tx, ty, tz = omega[k, 0] * dt, omega[k, 1] * dt, omega[k, 2] * dt
        a = np.sqrt(tx * tx + ty * ty + tz * tz)
        s = 0.5 - a * a / 48.0 if a < 1e-4 else np.sin(0.5 * a) / a
        w1, x1, y1, z1 = np.cos(0.5 * a), s * tx, s * ty, s * tz
        w = w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1
        x = w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1
        y = w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1
        z = w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1
        norm = np.sqrt(w * w + x * x + y * y + z * z)
        w0, x0, y0, z0 = w / norm, x / norm, y / norm, z / norm
        out[k + 1, 0], out[k + 1, 1], out[k + 1, 2], out[k + 1, 3] = w0, x0, y0, z0
    return out
