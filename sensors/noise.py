"""Stochastic sensor-noise processes on a uniform time grid, and pulse quantization (pure numpy).

Definitions follow IEEE Std 952 (Allan variance of a rate output ``y`` averaged over ``tau``)::

    white rate noise (ARW / VRW)   N   sigma(tau) = N / sqrt(tau)
    flicker rate noise (bias inst.) B  sigma(tau) = sqrt(2 ln 2 / pi) B = 0.664 B   (flat floor)
    rate random walk (RRW / AcRW)  K   sigma(tau) = K sqrt(tau / 3)
    quantization of the integral   Q   sigma(tau) = sqrt(3) Q / tau

All functions draw from the explicit ``rng`` in a fixed order, so a seed fixes every sample.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.fft

LN2 = float(np.log(2.0))
FLICKER_FLOOR = float(np.sqrt(2.0 * LN2 / np.pi))  # Allan floor / bias instability = 0.664


def white_increments(rng: np.random.Generator, n: int, dt: np.ndarray | float, density: float) -> np.ndarray:
    """Integrated white rate noise over each interval: N(0, density^2 dt) per axis, (n, 3).

    ``density`` is N in unit/sqrt(s) (e.g. rad/sqrt(s) for ARW); ``dt`` the interval lengths (s).
    """
    w = rng.standard_normal((n, 3))
    dt = np.broadcast_to(np.asarray(dt, dtype=float), (n,))
    return w * (density * np.sqrt(dt))[:, None]


def flicker_rate(rng: np.random.Generator, n: int, dt: float, bias_instability: float) -> np.ndarray:
    """Flicker (1/f) rate noise sampled every ``dt`` s, (n, 3), whose Allan floor is 0.664 * ``bias_instability``.

    White Gaussian noise is shaped in the frequency domain to the one-sided PSD ``S(f) = h / f`` with
    ``h = B^2 / pi`` (so ``sigma^2 = 2 ln2 h = (2 ln2 / pi) B^2``).  The series is generated at twice its
    length and truncated so that the 1/f band extends a factor of two below ``1 / (n dt)``: the floor
    then holds for averaging times up to a good fraction of the record.
    """
    if bias_instability == 0.0 or n < 2:
        rng.standard_normal((n, 3))  # drawn even when B = 0 so later draws do not shift
        return np.zeros((n, 3))
    m = scipy.fft.next_fast_len(2 * n, real=True)
    w2 = np.empty((m, 3))
    rng.standard_normal(out=w2[:n])  # the same stream as drawing (n, 3) and then (m - n, 3)
    rng.standard_normal(out=w2[n:])
    spec = scipy.fft.rfft(w2, axis=0)
    del w2
    spec *= _flicker_gain(m, float(dt), float(bias_instability))[:, None]
    x = scipy.fft.irfft(spec, n=m, axis=0)
    return x[:n]


@functools.lru_cache(maxsize=8)
def _flicker_gain(m: int, dt: float, bias_instability: float) -> np.ndarray:
    """The spectral gain of :func:`flicker_rate` for an ``m``-point series (the same for every seed)."""
    f = scipy.fft.rfftfreq(m, dt)
    h = bias_instability**2 / np.pi
    # white noise of unit variance has one-sided PSD 2 dt; the gain makes it h / f
    gain = np.zeros_like(f)
    gain[1:] = np.sqrt(h / (f[1:] * 2.0 * dt))
    gain.flags.writeable = False
    return gain


def random_walk_rate(rng: np.random.Generator, n: int, dt: float, density: float) -> np.ndarray:
    """Rate random walk sampled every ``dt`` s, starting at zero, (n, 3): steps N(0, density^2 dt).

    ``density`` is K in unit/s/sqrt(s) (e.g. rad/s/sqrt(s)).
    """
    w = rng.standard_normal((n, 3))
    return np.cumsum(w * (density * np.sqrt(dt)), axis=0)


def quantize_carry(x: np.ndarray, quantum: float) -> np.ndarray:
    """Pulse quantization with the remainder carried (no pulse lost), along axis 0.

    A counter accumulates the continuous increments ``x`` and outputs whole pulses: row ``k`` is
    ``quantum * (floor(S_k / quantum) - floor(S_{k-1} / quantum))`` with ``S_k`` the running sum.  The sum
    of the outputs therefore differs from the sum of ``x`` by less than one quantum at every row.
    ``quantum`` = 0 returns ``x`` unchanged.
    """
    if quantum <= 0.0:
        return np.array(x, dtype=float, copy=True)
    s = np.cumsum(x, axis=0) / quantum
    counts = np.floor(s)
    out = np.diff(counts, axis=0, prepend=np.zeros((1,) + x.shape[1:]))
    return out * quantum
