"""Air data: true airspeed and pressure altitude with lag, noise and a sample rate (aiding for the EKF).

Model for a truth series ``x`` (tas m/s, alt_pressure m) held constant over each truth step ``dt``::

    y[j+1] = a y[j] + (1 - a) x[j],  a = exp(-dt / lag),  y[0] = x[0]      (first-order pneumatic lag)
    sample i at t_i = t0 + i / rate:  y(t_i) + N(0, noise^2)

Each sample is delivered on the first IMU row whose time stamp is at or after ``t_i``.
"""

from __future__ import annotations

import numba
import numpy as np


def first_order_lag(x: np.ndarray, dt: float, lag_s: float) -> np.ndarray:
    """Exact discrete first-order lag of a step-held series (``lag_s`` = 0 returns a copy)."""
    x = np.asarray(x, dtype=float)
    if lag_s <= 0.0 or x.size == 0:
        return x.copy()
    a = np.exp(-dt / lag_s)
    # y[j+1] = a y[j] + (1-a) x[j], y[0] = x[0]: scipy.signal.lfilter([0, 1-a], [1, -a], x, zi=[x[0]]),
    # with its arithmetic (direct form II transposed), without importing scipy.signal (~0.6 s per process)
    return _lag_df2t(np.ascontiguousarray(x), float(1.0 - a), float(-a))


@numba.njit(cache=True)
def _lag_df2t(x, b1, a1):
    """``lfilter([0, b1], [1, a1], x, zi=[x[0]])``: ``y_n = 0 x_n + z``, ``z = x_n b1 - y_n a1``."""
    y = np.empty(x.size)
    z = x[0]
    for n in range(x.size):
        yn = z + 0.0 * x[n]
        y[n] = yn
        z = x[n] * b1 - yn * a1
    return y


def sample(truth_t: np.ndarray, y: np.ndarray, t_sample: np.ndarray) -> np.ndarray:
    """Value of the step-held series ``y`` at times ``t_sample`` (the last truth sample at or before)."""
    t0 = truth_t[0]
    dt = (truth_t[-1] - t0) / max(truth_t.size - 1, 1)
    j = np.clip(np.floor((t_sample - t0) / dt + 1e-9).astype(np.int64), 0, truth_t.size - 1)
    return y[j]
