"""Scalar quaternion and 3-vector helpers for the compiled loops (numba, inlined; conventions of :mod:`ahrs`).

They work on scalars and return tuples (kept in registers) so that the hot loops allocate nothing; each
repeats the formula of its readable numpy twin in :mod:`ahrs.rotations` (``qmul`` = ``quat_mul``, ``qexp``
= ``quat_from_rotvec``, ``qnorm`` = ``quat_normalize`` with a non-negative scalar part, ``dcm_into`` =
``dcm_from_quat``; ``attitude_step`` and ``attitude_reset`` are the strapdown step and the error-state reset
of both filter kernels; ``tilt_floor_2x2`` is the horizontal floor of :func:`ahrs.ekf.attitude_floor`).
Shared by :mod:`ahrs.kernel`, :mod:`ahrs.ins_kernel`, :mod:`ahrs.alignment` and :mod:`runner.scoring`.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def qmul(p0, p1, p2, p3, q0, q1, q2, q3):
    return (p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
            p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0)


@numba.njit(cache=True, inline="always")
def qexp(t0, t1, t2):
    a = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    k = 0.5 - a * a / 48.0 if a < 1e-4 else np.sin(0.5 * a) / a
    return np.cos(0.5 * a), k * t0, k * t1, k * t2


@numba.njit(cache=True, inline="always")
def qnorm(q0, q1, q2, q3):
    s = 1.0 / np.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if q0 * s < 0.0:
        s = -s
    return q0 * s, q1 * s, q2 * s, q3 * s


@numba.njit(cache=True, inline="always")
def dcm_into(C, w, x, y, z):
    C[0, 0] = w * w + x * x - y * y - z * z
    C[0, 1] = 2.0 * (x * y - w * z)
    C[0, 2] = 2.0 * (x * z + w * y)
    C[1, 0] = 2.0 * (x * y + w * z)
    C[1, 1] = w * w - x * x + y * y - z * z
    C[1, 2] = 2.0 * (y * z - w * x)
    C[2, 0] = 2.0 * (x * z - w * y)
    C[2, 1] = 2.0 * (y * z + w * x)
    C[2, 2] = w * w - x * x - y * y + z * z


@numba.njit(cache=True, inline="always")
def cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True, inline="always")
def mv(C, x0, x1, x2):
    return (C[0, 0] * x0 + C[0, 1] * x1 + C[0, 2] * x2,
            C[1, 0] * x0 + C[1, 1] * x1 + C[1, 2] * x2,
            C[2, 0] * x0 + C[2, 1] * x1 + C[2, 2] * x2)


@numba.njit(cache=True, inline="always")
def mtv(C, x0, x1, x2):
    return (C[0, 0] * x0 + C[1, 0] * x1 + C[2, 0] * x2,
            C[0, 1] * x0 + C[1, 1] * x1 + C[2, 1] * x2,
            C[0, 2] * x0 + C[1, 2] * x1 + C[2, 2] * x2)


@numba.njit(cache=True, inline="always")
def attitude_step(qw, qx, qy, qz, p0, p1, p2, r0, r1, r2):
    """The strapdown attitude step of :func:`ahrs.strapdown.attitude_update` on scalars:
    ``q <- normalize(exp(-r) q exp(phi))`` with the body rotation ``phi`` and the n-frame rotation
    ``r = omega_in_n dt`` (rad)."""
    a_, b_, c_, d_ = qexp(p0, p1, p2)
    t0, t1, t2, t3 = qmul(qw, qx, qy, qz, a_, b_, c_, d_)
    a_, b_, c_, d_ = qexp(-r0, -r1, -r2)
    t0, t1, t2, t3 = qmul(a_, b_, c_, d_, t0, t1, t2, t3)
    return qnorm(t0, t1, t2, t3)


@numba.njit(cache=True, inline="always")
def attitude_reset(qw, qx, qy, qz, e0, e1, e2):
    """The error-state reset of :func:`ahrs.ekf.apply_correction` on scalars: ``q <- normalize(exp(-eps) q)``
    for the attitude error ``eps`` (rad, NED)."""
    a_, b_, c_, d_ = qexp(-e0, -e1, -e2)
    t0, t1, t2, t3 = qmul(a_, b_, c_, d_, qw, qx, qy, qz)
    return qnorm(t0, t1, t2, t3)


@numba.njit(cache=True, inline="always")
def tilt_floor_2x2(a, b, c, f):
    """``[[a, b], [b, c]]`` raised to at least ``f I`` in every direction (:func:`ahrs.ekf.attitude_floor`), in
    closed form: with eigenvalues ``l1 = m - r <= l2 = m + r``, a smaller ``l1`` is lifted to ``f`` along its
    eigenvector (projector ``(P - l2 I) / (l1 - l2)``); when both are below ``f`` the result is ``f I``."""
    if f <= 0.0:
        return a, b, c
    m = 0.5 * (a + c)
    r = np.sqrt(0.25 * (a - c) * (a - c) + b * b)
    l1, l2 = m - r, m + r
    if l1 >= f:
        return a, b, c
    if l2 <= f:
        return f, 0.0, f
    k = (f - l1) / (2.0 * r)  # r > 0 here: l1 < f < l2
    return a - k * (a - l2), b - k * b, c - k * (c - l2)
