"""Rotation algebra: Hamilton scalar-first quaternions, DCMs, rotation vectors, ZYX Euler angles.

Every function accepts a single item or a stack (leading dimension N) and is vectorized.
Conventions (see :mod:`ahrs`): ``q_ab`` and ``C_ab`` map frame ``b`` to frame ``a``
(``v_a = C_ab @ v_b``); ``C_nb = Rz(heading) @ Ry(pitch) @ Rx(roll)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "Euler",
    "dcm_from_euler",
    "dcm_from_quat",
    "dcm_from_rotvec",
    "euler_from_dcm",
    "euler_from_quat",
    "quat_conj",
    "quat_from_dcm",
    "quat_from_euler",
    "quat_from_rotvec",
    "quat_from_xyzw",
    "quat_mul",
    "quat_normalize",
    "quat_to_xyzw",
    "rotate",
    "rotvec_from_quat",
    "skew",
]


class Euler(NamedTuple):
    """ZYX Euler angles in radians; each field is a scalar or an (N,) array.

    ``heading`` is wrapped to [0, 2*pi), ``roll`` to (-pi, pi], ``pitch`` in [-pi/2, pi/2].
    """

    roll: np.ndarray
    pitch: np.ndarray
    heading: np.ndarray


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[v x]`` such that ``skew(a) @ b == cross(a, b)``; (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q`` of scalar-first quaternions, (..., 4)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion): ``q_ba = quat_conj(q_ab)``."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternion with a non-negative scalar part (one representative of +-q)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_from_rotvec(theta: np.ndarray) -> np.ndarray:
    """Quaternion of the rotation vector ``theta`` (axis times angle, rad): ``exp(theta / 2)``."""
    theta = np.asarray(theta, dtype=float)
    angle = np.linalg.norm(theta, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(x/2)/x with a Taylor series near zero (exact to double precision below 1e-4 rad)
    small = angle < 1e-4
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / safe)
    return np.concatenate([np.cos(half), k * theta], axis=-1)


def rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a unit quaternion, angle in [0, pi]: the inverse of :func:`quat_from_rotvec`."""
    q = quat_normalize(q)
    w = np.clip(q[..., :1], -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-12
    k = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    return k * q[..., 1:]


def dcm_from_quat(q: np.ndarray) -> np.ndarray:
    """DCM ``C_ab`` of ``q_ab``, (..., 4) -> (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (3, 3))
    out[..., 0, 0] = w * w + x * x - y * y - z * z
    out[..., 0, 1] = 2.0 * (x * y - w * z)
    out[..., 0, 2] = 2.0 * (x * z + w * y)
    out[..., 1, 0] = 2.0 * (x * y + w * z)
    out[..., 1, 1] = w * w - x * x + y * y - z * z
    out[..., 1, 2] = 2.0 * (y * z - w * x)
    out[..., 2, 0] = 2.0 * (x * z - w * y)
    out[..., 2, 1] = 2.0 * (y * z + w * x)
    out[..., 2, 2] = w * w - x * x - y * y + z * z
    return out


def quat_from_dcm(C: np.ndarray) -> np.ndarray:
    """Unit quaternion ``q_ab`` (non-negative scalar) of a DCM ``C_ab``; branch-free Shepperd-style."""
    C = np.asarray(C, dtype=float)
    m00, m11, m22 = C[..., 0, 0], C[..., 1, 1], C[..., 2, 2]
    tr = m00 + m11 + m22
    c = C
    rows = [
        [1 + tr, c[..., 2, 1] - c[..., 1, 2], c[..., 0, 2] - c[..., 2, 0], c[..., 1, 0] - c[..., 0, 1]],
        [c[..., 2, 1] - c[..., 1, 2], 1 + m00 - m11 - m22, c[..., 0, 1] + c[..., 1, 0], c[..., 0, 2] + c[..., 2, 0]],
        [c[..., 0, 2] - c[..., 2, 0], c[..., 0, 1] + c[..., 1, 0], 1 - m00 + m11 - m22, c[..., 1, 2] + c[..., 2, 1]],
        [c[..., 1, 0] - c[..., 0, 1], c[..., 0, 2] + c[..., 2, 0], c[..., 1, 2] + c[..., 2, 1], 1 - m00 - m11 + m22],
    ]
    cand = np.stack([np.stack(r, -1) for r in rows], axis=-2)
    diag = np.stack([tr, m00, m11, m22], axis=-1)
    idx = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cand, idx[..., None, None], axis=-2)[..., 0, :]
    return quat_normalize(q)


def dcm_from_rotvec(theta: np.ndarray) -> np.ndarray:
    """DCM of a rotation vector (Rodrigues): ``exp([theta x])``."""
    return dcm_from_quat(quat_from_rotvec(theta))


def rotate(q_ab: np.ndarray, v_b: np.ndarray) -> np.ndarray:
    """``v_a = q_ab * v_b * conj(q_ab)`` for (..., 4) and (..., 3)."""
    q_ab = np.asarray(q_ab, dtype=float)
    v_b = np.asarray(v_b, dtype=float)
    u = q_ab[..., 1:]
    w = q_ab[..., :1]
    t = 2.0 * np.cross(u, v_b)
    return v_b + w * t + np.cross(u, t)


def dcm_from_euler(e: Euler) -> np.ndarray:
    """``C_nb = Rz(heading) @ Ry(pitch) @ Rx(roll)``."""
    return dcm_from_quat(quat_from_euler(e))


def quat_from_euler(e: Euler) -> np.ndarray:
    """``q_nb`` from ZYX Euler angles (rad)."""
    hr, hp, hy = 0.5 * np.asarray(e.roll, float), 0.5 * np.asarray(e.pitch, float), 0.5 * np.asarray(e.heading, float)
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    q = np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )
    return quat_normalize(q)


def euler_from_dcm(C: np.ndarray) -> Euler:
    """ZYX Euler angles of ``C_nb``; heading in [0, 2*pi).

    At gimbal lock (``cos(pitch) < 1e-7``) roll and heading are not separable and ``atan2`` of the
    rounding noise in ``C[2, 1], C[2, 2]`` is meaningless: there roll is set to 0 and heading taken
    from ``C[0, 1], C[1, 1]`` so that the angles still reproduce ``C`` (to about ``cos(pitch)``).
    """
    C = np.asarray(C, dtype=float)
    cp = np.hypot(C[..., 2, 1], C[..., 2, 2])
    lock = cp < 1e-7
    roll = np.where(lock, 0.0, np.arctan2(C[..., 2, 1], C[..., 2, 2]))[()]
    pitch = np.arctan2(-C[..., 2, 0], cp)
    heading = np.where(lock, np.arctan2(-C[..., 0, 1], C[..., 1, 1]), np.arctan2(C[..., 1, 0], C[..., 0, 0]))
    heading = np.mod(heading, 2.0 * np.pi)[()]
    return Euler(roll=roll, pitch=pitch, heading=heading)


def euler_from_quat(q: np.ndarray) -> Euler:
    """ZYX Euler angles of ``q_nb``; heading in [0, 2*pi)."""
    return euler_from_dcm(dcm_from_quat(q))


def quat_to_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    """Scalar-first (project) to scalar-last (scipy, Rerun)."""
    q_wxyz = np.asarray(q_wxyz, dtype=float)
    return np.concatenate([q_wxyz[..., 1:], q_wxyz[..., :1]], axis=-1)


def quat_from_xyzw(q_xyzw: np.ndarray) -> np.ndarray:
    """Scalar-last (scipy, Rerun) to scalar-first (project)."""
    q_xyzw = np.asarray(q_xyzw, dtype=float)
    return np.concatenate([q_xyzw[..., 3:], q_xyzw[..., :3]], axis=-1)
