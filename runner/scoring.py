"""Scoring an AHRS estimate against exact truth (pure numpy; the runner writes what this returns).

Error conventions (frames and quaternions as in :mod:`ahrs`):

* Euler errors are ``estimate - truth`` of the ZYX angles, wrapped to (-pi, pi].  Heading and roll are
  scored only where the true ``|pitch| < heading_pitch_limit`` (80 deg by default): near gimbal lock
  both are ill-defined (only their sum or difference is), and a 0.01 deg attitude error at 89 deg pitch
  reads as a degree of roll.  These are the paper's table-4 quantities; the singularity-free tilt and
  heading errors below are scored everywhere.
* The singularity-free NED attitude error vector ``eps_n = (eps_N, eps_E, eps_D)`` of eq. 5 is defined by
  ``C_nb_est @ C_nb_true.T = exp(-[eps_n x]) ~= I - [eps_n x]``; the tilt error is
  ``|(eps_N, eps_E)|`` and the heading error is ``eps_D``.  With this sign a pure heading offset of the
  estimate by ``+d`` gives ``eps_D = -d``.
* Statistics are over airborne samples (``Truth.on_ground`` False) unless a run is all ground.
  RMS, max of ``|e|`` and 95th percentile of ``|e|``; mean and standard deviation as well (the paper's
  "均方差" is ambiguous between RMS and standard deviation).

Truth is sampled at the estimate times by :func:`truth_at` (quaternion slerp, or nearest sample) on the
common clock.  Everything returned is a plain dataclass with ``to_dict()`` (JSON-ready: NaN -> None),
angles in degrees at that boundary (``_deg`` suffix), times in s.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numba
import numpy as np

from ahrs.estimate import Estimate
from ahrs.rotations import (
    Euler,
    dcm_from_quat,
    euler_from_quat,
    quat_conj,
    quat_from_rotvec,
    quat_mul,
    rotvec_from_quat,
)
from ahrs.scalar_ops import dcm_into
from runner.gates import AGGREGATES, GateResult, aggregate_runs, evaluate_gates  # noqa: F401
from sensors.truth import Truth

__all__ = [
    "AGGREGATES",
    "ErrorSeries",
    "ErrorStats",
    "GateResult",
    "RunScore",
    "ScoreConfig",
    "aggregate_runs",
    "attitude_error_n",
    "compute_errors",
    "error_stats",
    "euler_error_jacobian",
    "euler_error_sigma",
    "largest_maneuver_window",
    "evaluate_gates",
    "monte_carlo_nees",
    "nees",
    "nees_bounds",
    "paper_recorder",
    "recovery_times",
    "score_run",
    "segment_scores",
    "slerp_quat",
    "to_jsonable",
    "from_jsonable",
    "truth_at",
    "wrap_pi",
]

DEG = math.pi / 180.0
AXES = ("roll", "pitch", "heading", "tilt", "heading_eps")


# --------------------------------------------------------------------------- helpers


def wrap_pi(a: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


#: an infinity in strict JSON: text that Python's ``float()`` and JavaScript's ``Number()`` both read back
JSON_INFINITY = {math.inf: "Infinity", -math.inf: "-Infinity"}
#: the key of the object an exact file (:func:`to_jsonable` with ``exact=True``) holds a non-finite float in
EXACT_FLOAT_KEY = "$float"


def to_jsonable(obj: Any, exact: bool = False) -> Any:
    """Plain Python for json.dump (strict JSON): dataclasses and NamedTuples to dicts, numpy to Python.

    What a float cannot be in JSON: by default an infinity is the string ``"Infinity"`` / ``"-Infinity"``
    (e.g. a recovery that never happened) and NaN is None (``null``: undefined or not applicable), the form
    of ``metrics.json``.  With ``exact`` (a file that must give every value back, the seed files a campaign
    resumes from) a non-finite float is the object ``{"$float": "NaN" | "Infinity" | "-Infinity"}``, which no
    string of the data can be mistaken for; :func:`from_jsonable` reads it back."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name), exact) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple) and hasattr(obj, "_asdict"):
        return {k: to_jsonable(v, exact) for k, v in obj._asdict().items()}
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v, exact) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return [to_jsonable(v, exact) for v in obj.tolist()]
    if isinstance(obj, list | tuple):
        return [to_jsonable(v, exact) for v in obj]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)
        if math.isfinite(v):
            return v
        text = "NaN" if math.isnan(v) else JSON_INFINITY[v]
        if exact:
            return {EXACT_FLOAT_KEY: text}
        return None if math.isnan(v) else text
    return obj


def from_jsonable(obj: Any) -> Any:
    """The inverse of :func:`to_jsonable` with ``exact``, for what JSON gives back: each ``{"$float": text}``
    to its float, everything else as it is (strings too; a bare ``NaN`` or ``Infinity`` from an older file is
    already a float)."""
    if isinstance(obj, dict):
        if len(obj) == 1 and EXACT_FLOAT_KEY in obj:
            return float(obj[EXACT_FLOAT_KEY])
        return {k: from_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_jsonable(v) for v in obj]
    return obj


# --------------------------------------------------------------------------- truth at the estimate times


def slerp_quat(t_src: np.ndarray, q_src: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Quaternion ``q_src`` (N, 4) sampled at ``t_src`` interpolated to ``t`` by slerp (shortest arc).

    ``t`` must lie within ``[t_src[0], t_src[-1]]``.  Exact at the sample times.
    """
    t_src = np.asarray(t_src, dtype=float)
    q_src = np.asarray(q_src, dtype=float)
    t = np.asarray(t, dtype=float)
    i = np.clip(np.searchsorted(t_src, t, side="right") - 1, 0, len(t_src) - 2)
    span = t_src[i + 1] - t_src[i]
    f = np.clip((t - t_src[i]) / span, 0.0, 1.0)
    q0, q1 = q_src[i], q_src[i + 1]
    dq = quat_mul(quat_conj(q0), q1)  # shortest arc: rotvec_from_quat takes the w >= 0 representative
    out = quat_mul(q0, quat_from_rotvec(f[:, None] * rotvec_from_quat(dq)))
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def truth_at(truth: Truth, t_s: np.ndarray, method: str = "slerp", tol_s: float | None = None) -> Truth:
    """Truth resampled at the times ``t_s`` (same clock): quaternions by slerp or nearest sample,
    continuous fields linearly, ``segment`` and ``on_ground`` from the nearest sample.

    Raises ValueError when a time lies outside the truth span by more than ``tol_s`` (default half a
    truth step); such times are clamped to the ends when within tolerance.
    """
    if method not in ("slerp", "nearest"):
        raise ValueError(f"truth_at: method must be 'slerp' or 'nearest', got {method!r}")
    t_s = np.asarray(t_s, dtype=float)
    tt = truth.t_s
    tol = 0.5 * truth.dt if tol_s is None else tol_s
    if t_s.size and (t_s.min() < tt[0] - tol or t_s.max() > tt[-1] + tol):
        raise ValueError(
            f"truth_at: estimate times [{t_s.min():.3f}, {t_s.max():.3f}] s lie outside the truth span "
            f"[{tt[0]:.3f}, {tt[-1]:.3f}] s"
        )
    # a Monte Carlo scores every seed of a flight at the same estimate times: resample the truth once
    key = (method, t_s.size, hashlib.blake2b(t_s.tobytes(), digest_size=16).digest())
    cache = truth.__dict__.setdefault("_resampled", {})
    if key in cache:
        return cache[key]
    tc = np.clip(t_s, tt[0], tt[-1])
    i = np.clip(np.searchsorted(tt, tc, side="right") - 1, 0, len(tt) - 2)
    f = (tc - tt[i]) / (tt[i + 1] - tt[i])
    nearest = np.where(f < 0.5, i, i + 1)
    kw: dict[str, Any] = {}
    for fld in dataclasses.fields(truth):
        name = fld.name
        v = getattr(truth, name)
        if name == "segment_names":
            kw[name] = list(v)
        elif name == "t_s":
            kw[name] = t_s.copy()
        elif name == "q_nb":
            kw[name] = truth.q_nb[nearest] if method == "nearest" else slerp_quat(tt, truth.q_nb, tc)
        elif name in ("segment", "on_ground") or method == "nearest":
            kw[name] = np.asarray(v)[nearest]
        else:
            v = np.asarray(v, dtype=float)
            ff = f.reshape((-1,) + (1,) * (v.ndim - 1))
            kw[name] = v[i] + ff * (v[i + 1] - v[i])
    out = Truth(**kw)
    if len(cache) >= 4:
        cache.pop(next(iter(cache)))
    cache[key] = out
    return out



# --------------------------------------------------------------------------- compiled kernels
#
# Scoring a Monte Carlo seed is a few passes over every estimate sample; the numpy formulation above
# (kept as the reference: attitude_error_n, euler_error_sigma, nees) makes ~100 temporaries of the
# record's length.  These kernels do the same arithmetic in one pass per sample (same formulas and
# operation order; transcendental functions from libm instead of numpy's SIMD versions: differences of
# an ulp, ~1e-16 rad) and the statistics bit-identically to numpy (pairwise summation as numpy's
# ``add.reduce``, the 'linear' percentile by selection).


@numba.njit(cache=True, inline="always")
def _pymod(a, b):
    """``numpy.mod(a, b)`` for ``b > 0`` (floor modulo, result in [0, b))."""
    m = np.fmod(a, b)
    if m != 0.0:
        if m < 0.0:
            m += b
    elif m == m:
        m = 0.0
    return m


@numba.njit(cache=True, inline="always")
def _wrap_pi1(a):
    w = _pymod(a + math.pi, 2.0 * math.pi) - math.pi
    return math.pi if w == -math.pi else w


@numba.njit(cache=True, inline="always")
def _euler_sigma(C, P, k, sr, cr, tp, cpp, J, sig):
    """``sig[k] = sqrt(diag(J P_k J^T))``, ``J = -E(roll, pitch) C_bn`` (:func:`euler_error_jacobian`)."""
    e01, e02, e11, e12, e21, e22 = sr * tp, cr * tp, cr, -sr, sr / cpp, cr / cpp
    for j in range(3):  # C_bn[i, j] = C[j, i]
        J[0, j] = -(C[j, 0] + e01 * C[j, 1] + e02 * C[j, 2])
        J[1, j] = -(e11 * C[j, 1] + e12 * C[j, 2])
        J[2, j] = -(e21 * C[j, 1] + e22 * C[j, 2])
    for i in range(3):
        v = 0.0
        for a in range(3):
            t = J[i, 0] * P[k, 0, a] + J[i, 1] * P[k, 1, a] + J[i, 2] * P[k, 2, a]
            v += t * J[i, a]
        sig[k, i] = math.sqrt(v) if v > 0.0 else 0.0 if v == v else np.nan


@numba.njit(cache=True)
def _errors_kernel(q_t, q_e, P, et_roll, et_pitch, et_heading, euler_ok, with_sigma):
    """Per-sample errors of :func:`compute_errors` (see the reference functions for the definitions);
    ``with_sigma`` False leaves the Euler-error sigmas NaN (a Monte Carlo row does not use them)."""
    n = q_e.shape[0]
    d_roll = np.empty(n)
    d_pitch = np.empty(n)
    d_head = np.empty(n)
    eps = np.empty((n, 3))
    tilt = np.empty(n)
    ee_roll = np.empty(n)
    ee_pitch = np.empty(n)
    ee_head = np.empty(n)
    sig = np.empty((n, 3))
    nees_out = np.empty(n)
    twopi = 2.0 * math.pi
    C = np.empty((3, 3))
    J = np.empty((3, 3))
    A = np.empty((3, 4))
    for k in range(n):
        w, x, y, z = q_e[k, 0], q_e[k, 1], q_e[k, 2], q_e[k, 3]
        # estimate Euler angles (euler_from_quat = euler_from_dcm(dcm_from_quat))
        dcm_into(C, w, x, y, z)
        cp = math.hypot(C[2, 1], C[2, 2])
        if cp < 1e-7:
            roll = 0.0
            head = math.atan2(-C[0, 1], C[1, 1])
        else:
            roll = math.atan2(C[2, 1], C[2, 2])
            head = math.atan2(C[1, 0], C[0, 0])
        pitch = math.atan2(-C[2, 0], cp)
        head = _pymod(head, twopi)
        ee_roll[k], ee_pitch[k], ee_head[k] = roll, pitch, head
        # wrapped Euler errors, masked near gimbal lock of the truth
        if euler_ok[k]:
            d_roll[k] = _wrap_pi1(roll - et_roll[k])
            d_head[k] = _wrap_pi1(head - et_heading[k])
        else:
            d_roll[k] = np.nan
            d_head[k] = np.nan
        d_pitch[k] = pitch - et_pitch[k]
        # eps_n = rotvec(q_true * conj(q_est))
        pw, px, py, pz = q_t[k, 0], q_t[k, 1], q_t[k, 2], q_t[k, 3]
        qw, qx, qy, qz = w, -x, -y, -z
        rw = pw * qw - px * qx - py * qy - pz * qz
        rx = pw * qx + px * qw + py * qz - pz * qy
        ry = pw * qy - px * qz + py * qw + pz * qx
        rz = pw * qz + px * qy - py * qx + pz * qw
        nq = math.sqrt(rw * rw + rx * rx + ry * ry + rz * rz)
        rw, rx, ry, rz = rw / nq, rx / nq, ry / nq, rz / nq
        if rw < 0.0:
            rw, rx, ry, rz = -rw, -rx, -ry, -rz
        rw = min(max(rw, -1.0), 1.0)
        s = math.sqrt(rx * rx + ry * ry + rz * rz)
        if s < 1e-12:
            kk = 2.0 / (1.0 if rw == 0.0 else rw)
        else:
            kk = 2.0 * math.atan2(s, rw) / s
        e0, e1, e2 = kk * rx, kk * ry, kk * rz
        eps[k, 0], eps[k, 1], eps[k, 2] = e0, e1, e2
        tilt[k] = math.hypot(e0, e1)
        # one-sigma of the Euler errors: J = -E C_bn, diag(J P J^T)
        if not with_sigma:
            sig[k, 0] = sig[k, 1] = sig[k, 2] = np.nan
        else:
            # sin/cos of roll, tan/cos of pitch from the DCM they came from (atan2(y, x): sin y/r, cos x/r)
            if cp < 1e-7:
                sr, cr = 0.0, 1.0
            else:
                sr, cr = C[2, 1] / cp, C[2, 2] / cp
            if cp > 0.0:
                tp, cpp = -C[2, 0] / cp, cp / math.hypot(C[2, 0], cp)
            else:  # exactly vertical: the (huge, finite) values of the rounded pitch
                tp, cpp = math.tan(pitch), math.cos(pitch)
            _euler_sigma(C, P, k, sr, cr, tp, cpp, J, sig)
        # NEES e^T P^-1 e by Gaussian elimination with partial pivoting; NaN when P is singular
        ok = np.isfinite(e0) and np.isfinite(e1) and np.isfinite(e2)
        for i in range(3):
            for j in range(3):
                A[i, j] = P[k, i, j]
                if not np.isfinite(A[i, j]):
                    ok = False
        if not ok:
            nees_out[k] = np.nan
            continue
        A[0, 3], A[1, 3], A[2, 3] = e0, e1, e2
        for c in range(3):
            piv = c
            for r in range(c + 1, 3):
                if abs(A[r, c]) > abs(A[piv, c]):
                    piv = r
            if A[piv, c] == 0.0:
                ok = False
                break
            if piv != c:
                for j in range(4):
                    A[c, j], A[piv, j] = A[piv, j], A[c, j]
            for r in range(c + 1, 3):
                f = A[r, c] / A[c, c]
                for j in range(c, 4):
                    A[r, j] -= f * A[c, j]
        if not ok:
            nees_out[k] = np.nan
            continue
        x2 = A[2, 3] / A[2, 2]
        x1 = (A[1, 3] - A[1, 2] * x2) / A[1, 1]
        x0 = (A[0, 3] - A[0, 1] * x1 - A[0, 2] * x2) / A[0, 0]
        nees_out[k] = e0 * x0 + e1 * x1 + e2 * x2
    return d_roll, d_pitch, d_head, eps, tilt, ee_roll, ee_pitch, ee_head, sig, nees_out


@numba.njit(cache=True, inline="always")
def _pairwise_leaf(a, lo, n):
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    m = n - (n % 8)
    while i < m:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@numba.njit(cache=True)
def _pairwise_sum(a, lo, n):
    """``numpy.add.reduce`` of ``a[lo:lo + n]``: numpy's pairwise summation (blocks of 128 unrolled by 8, halves
    split at a multiple of 8), the same additions in the same tree, evaluated with an explicit stack (a
    recursive function cannot be loaded from numba's cache)."""
    if n <= 128:
        return _pairwise_leaf(a, lo, n)
    t_lo = np.empty(256, np.int64)
    t_n = np.empty(256, np.int64)
    t_kind = np.empty(256, np.int64)  # 0: evaluate the range, 1: add the two values on top
    vals = np.empty(128)
    nt = 1
    nv = 0
    t_lo[0], t_n[0], t_kind[0] = lo, n, 0
    while nt > 0:
        nt -= 1
        a_lo, a_n, kind = t_lo[nt], t_n[nt], t_kind[nt]
        if kind == 1:
            nv -= 1
            vals[nv - 1] = vals[nv - 1] + vals[nv]
        elif a_n <= 128:
            vals[nv] = _pairwise_leaf(a, a_lo, a_n)
            nv += 1
        else:
            n2 = a_n // 2
            n2 -= n2 % 8
            t_lo[nt], t_n[nt], t_kind[nt] = 0, 0, 1
            t_lo[nt + 1], t_n[nt + 1], t_kind[nt + 1] = a_lo + n2, a_n - n2, 0
            t_lo[nt + 2], t_n[nt + 2], t_kind[nt + 2] = a_lo, n2, 0
            nt += 3
    return vals[0]


@numba.njit(cache=True)
def _group_stats(x, idx, starts):
    """:func:`error_stats` (in rad) of ``x[idx[starts[g]:starts[g + 1]]]`` for every group ``g``: (G, 6) of
    rms, max |e|, p95 |e|, mean, std, n.  Bit-identical to the numpy expressions of :func:`error_stats`."""
    g_count = starts.shape[0] - 1
    out = np.full((g_count, 6), np.nan)
    big = 0
    for g in range(g_count):
        big = max(big, starts[g + 1] - starts[g])
    buf = np.empty(big)
    sq = np.empty(big)
    for g in range(g_count):
        m = 0
        for i in range(starts[g], starts[g + 1]):
            v = x[idx[i]]
            if np.isfinite(v):
                buf[m] = v
                m += 1
        out[g, 5] = m
        if m == 0:
            continue
        for i in range(m):
            sq[i] = buf[i] * buf[i]
        out[g, 0] = math.sqrt((0.0 + _pairwise_sum(sq, 0, m)) / m)
        mean = (0.0 + _pairwise_sum(buf, 0, m)) / m
        out[g, 3] = mean
        for i in range(m):
            d = buf[i] - mean
            sq[i] = d * d
        out[g, 4] = math.sqrt((0.0 + _pairwise_sum(sq, 0, m)) / m)
        amax = 0.0
        for i in range(m):
            sq[i] = abs(buf[i])
            amax = max(amax, sq[i])
        out[g, 1] = amax
        # numpy's 'linear' percentile: virtual index (n - 1) q, lerp between the neighbouring order stats
        vi = (m - 1) * 0.95
        if vi >= m - 1:
            out[g, 2] = amax
            continue
        lo = int(math.floor(vi))
        part = np.partition(sq[:m], lo)
        a = part[lo]
        b = part[lo + 1]
        for i in range(lo + 2, m):
            b = min(b, part[i])
        gam = vi - lo
        diff = b - a
        out[g, 2] = b - diff * (1.0 - gam) if gam >= 0.5 else a + diff * gam
    return out


def _stats_rows(rows: np.ndarray) -> list[ErrorStats]:
    """ErrorStats (deg) from rows of :func:`_group_stats` (rad), as :func:`error_stats` converts them."""
    out = []
    for r in rows:
        n = int(r[5])
        if n == 0:
            nan = float("nan")
            out.append(ErrorStats(nan, nan, nan, nan, nan, 0))
        else:
            out.append(ErrorStats(rms_deg=float(r[0]) / DEG, max_deg=float(r[1]) / DEG, p95_deg=float(r[2]) / DEG,
                                  mean_deg=float(r[3]) / DEG, std_deg=float(r[4]) / DEG, n=n))
    return out


class _Tables(NamedTuple):
    """What scoring needs that depends only on the truth and the estimate times (cached per flight)."""

    truth_euler: Any  # Euler of the resampled truth
    euler_ok: np.ndarray  # |true pitch| below the heading/roll limit
    scored: np.ndarray  # the statistics mask
    seg_idx: np.ndarray  # scored sample indices grouped by segment (time order within a segment)
    seg_starts: np.ndarray  # group boundaries in seg_idx, (G + 1,)
    seg_info: list  # (index, name, t_start_s, t_end_s) of each group
    whole_idx: np.ndarray  # all scored indices, time order
    whole_starts: np.ndarray
    rec_info: list  # (index, name, t0 of recovery, first sample index at or after t0), all segments but the last
    hold_end: dict  # hold_s -> searchsorted(t, t + hold_s, 'right') (the recovery windows)


def _segment_name(names: Sequence[str], idx: int) -> str:
    return names[idx] if 0 <= idx < len(names) else f"segment{idx}"


def _tables(tr: Truth, t_s: np.ndarray, heading_pitch_limit: float, skip_s: float, names: Sequence[str]) -> _Tables:
    """The truth-only tables of :func:`score_run` for the resampled truth ``tr`` (cached on it)."""
    cache = tr.__dict__.setdefault("_score_tables", {})
    key = (float(heading_pitch_limit), float(skip_s), tuple(names))
    if key in cache:
        return cache[key]
    et = euler_from_quat(tr.q_nb)
    euler_ok = np.abs(et.pitch) < heading_pitch_limit
    on_ground = np.asarray(tr.on_ground, dtype=bool)
    scored = ~on_ground if np.any(~on_ground) else np.ones_like(on_ground)
    scored = scored & (t_s >= t_s[0] + skip_s)
    out = _Tables(et, euler_ok, scored, *_grouping(np.asarray(tr.segment), t_s, scored, names), {})
    if len(cache) >= 4:
        cache.pop(next(iter(cache)))
    cache[key] = out
    return out


def _grouping(seg: np.ndarray, t_s: np.ndarray, scored: np.ndarray, names: Sequence[str]) -> tuple:
    """``seg_idx, seg_starts, seg_info, whole_idx, whole_starts, rec_info`` of :class:`_Tables`."""
    whole = np.flatnonzero(scored).astype(np.int64)
    uniq, first = np.unique(seg, return_index=True)
    last = seg.size - 1 - np.unique(seg[::-1], return_index=True)[1]  # last sample of each segment value
    order = whole[np.argsort(seg[whole], kind="stable")]
    gseg, gfirst = np.unique(seg[order], return_index=True)
    info = []
    for idx in gseg:
        u = int(np.searchsorted(uniq, idx))
        info.append((int(idx), _segment_name(names, int(idx)), float(t_s[first[u]]), float(t_s[last[u]])))
    rec = []
    for u, idx in enumerate(uniq[:-1]):
        lst = int(last[u])
        # the first sample after the segment is where recovery starts
        t0 = float(t_s[lst + 1]) if lst + 1 < t_s.size else float(t_s[lst])
        rec.append((int(idx), _segment_name(names, int(idx)), t0, int(np.searchsorted(t_s, t0, side="left"))))
    return (order, np.append(gfirst, order.size).astype(np.int64), info, whole,
            np.array([0, whole.size], dtype=np.int64), rec)


# --------------------------------------------------------------------------- error series


def attitude_error_n(q_nb_true: np.ndarray, q_nb_est: np.ndarray) -> np.ndarray:
    """NED attitude error vector ``eps_n`` (rad, (N, 3)): ``C_nb_est C_nb_true^T = exp(-[eps_n x])``.

    Exact (not only first order): ``eps_n = rotvec(q_nb_true * conj(q_nb_est))``.
    """
    return rotvec_from_quat(quat_mul(q_nb_true, quat_conj(q_nb_est)))


@dataclasses.dataclass
class ErrorSeries:
    """Realized errors at the estimate times (rad; NaN heading where masked).

    Attributes:
        t_s: time, s, (N,).
        roll, pitch, heading: wrapped Euler errors estimate - truth, rad, (N,).
        eps_n: NED attitude error vector, rad, (N, 3).
        tilt: ``|(eps_N, eps_E)|``, rad.  heading_eps: ``eps_D``, rad.
        truth_euler, est_euler: the Euler angles themselves (for plots), rad.
        sigma_att_n: the filter's one-sigma of ``eps_n``, rad, (N, 3).
        sigma_euler: the one-sigma of the (roll, pitch, heading) errors it implies, rad, (N, 3).
        nees: ``eps_n^T P^-1 eps_n`` per sample (3 dof).
        segment: maneuver segment index per sample; scored: mask of samples used in statistics.
        omega_ib_b: true body rate at these times (for finding the largest maneuver), rad/s.
        P_att_n: the filter's whole covariance of ``eps_n``, rad^2, (N, 3, 3) (None where only the sigmas are
            known); the Monte Carlo consistency uses its principal axes (:mod:`runner.consistency`).
    """

    t_s: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray
    heading: np.ndarray
    eps_n: np.ndarray
    tilt: np.ndarray
    heading_eps: np.ndarray
    truth_euler: Any
    est_euler: Any
    sigma_att_n: np.ndarray
    sigma_euler: np.ndarray
    nees: np.ndarray
    segment: np.ndarray
    segment_names: list[str]
    scored: np.ndarray
    omega_ib_b: np.ndarray
    P_att_n: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def axis(self, name: str) -> np.ndarray:
        """One of ``AXES`` ('roll', 'pitch', 'heading', 'tilt', 'heading_eps'), rad."""
        if name not in AXES:
            raise KeyError(f"unknown error axis {name!r}; allowed: {', '.join(AXES)}")
        return getattr(self, name)


def euler_error_jacobian(q_nb: np.ndarray) -> np.ndarray:
    """``d(roll, pitch, heading)_est / d eps_n`` at attitude ``q_nb``, (N, 3, 3).

    ``C_nb_est = exp(-[eps_n x]) C_nb = C_nb exp(-[C_bn eps_n x])``, and a body-frame rotation
    ``dtheta_b`` changes the ZYX angles by ``E(roll, pitch) dtheta_b`` (the Euler-rate matrix), so
    ``J = -E C_bn``.  Singular at ``|pitch| = 90 deg``.
    """
    e = euler_from_quat(q_nb)
    sr, cr = np.sin(e.roll), np.cos(e.roll)
    tp, cp = np.tan(e.pitch), np.cos(e.pitch)
    n = np.shape(e.roll)
    E = np.zeros(n + (3, 3))
    E[..., 0, 0] = 1.0
    E[..., 0, 1] = sr * tp
    E[..., 0, 2] = cr * tp
    E[..., 1, 1] = cr
    E[..., 1, 2] = -sr
    E[..., 2, 1] = sr / cp
    E[..., 2, 2] = cr / cp
    C_bn = np.swapaxes(dcm_from_quat(q_nb), -1, -2)
    return -E @ C_bn


def euler_error_sigma(q_nb: np.ndarray, P_att_n: np.ndarray) -> np.ndarray:
    """One-sigma of the (roll, pitch, heading) errors implied by the covariance of ``eps_n``, rad, (N, 3)."""
    J = euler_error_jacobian(q_nb)
    cov = J @ np.asarray(P_att_n, dtype=float) @ np.swapaxes(J, -1, -2)
    return np.sqrt(np.clip(np.diagonal(cov, axis1=-2, axis2=-1), 0.0, None))


def nees(eps_n: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Normalized estimation error squared ``e^T P^-1 e`` (by solve), (N,); NaN where P is singular."""
    eps_n = np.asarray(eps_n, dtype=float)
    P = np.asarray(P, dtype=float)
    out = np.full(eps_n.shape[0], np.nan)
    ok = np.all(np.isfinite(P), axis=(1, 2)) & np.all(np.isfinite(eps_n), axis=1)
    ok &= np.abs(np.linalg.det(P)) > 0.0
    if np.any(ok):
        x = np.linalg.solve(P[ok], eps_n[ok][..., None])[..., 0]
        out[ok] = np.einsum("ni,ni->n", eps_n[ok], x)
    return out


def compute_errors(
    truth: Truth,
    estimate: Estimate,
    method: str = "slerp",
    heading_pitch_limit: float = 80.0 * DEG,
    skip_s: float = 0.0,
) -> ErrorSeries:
    """Errors of ``estimate`` against ``truth`` sampled at the estimate times (see the module docstring).

    ``skip_s`` excludes the first seconds (alignment) from the statistics (``scored`` mask).
    """
    return _compute_errors(truth, estimate, method, heading_pitch_limit, skip_s)[0]


def _compute_errors(truth: Truth, estimate: Estimate, method: str, heading_pitch_limit: float,
                    skip_s: float, with_sigma: bool = True) -> tuple[ErrorSeries, _Tables]:
    """:func:`compute_errors` and the truth-only tables it used (compiled kernel, every sample).

    The reference composition (same definitions) is :func:`attitude_error_n`, :func:`euler_error_sigma`
    and :func:`nees` on :func:`truth_at`."""
    t_s = np.asarray(estimate.t_s, dtype=float)
    tr = truth_at(truth, t_s, method=method)
    tab = _tables(tr, t_s, heading_pitch_limit, skip_s, truth.segment_names)
    et = tab.truth_euler
    d_roll, d_pitch, d_head, eps, tilt, er, ep, eh, sig, nees_v = _errors_kernel(
        np.ascontiguousarray(tr.q_nb, dtype=float), np.ascontiguousarray(estimate.q_nb, dtype=float),
        np.ascontiguousarray(estimate.P_att_n, dtype=float), np.ascontiguousarray(et.roll, dtype=float),
        np.ascontiguousarray(et.pitch, dtype=float), np.ascontiguousarray(et.heading, dtype=float), tab.euler_ok,
        bool(with_sigma))
    err = ErrorSeries(
        t_s=t_s,
        roll=d_roll,
        pitch=d_pitch,
        heading=d_head,
        eps_n=eps,
        tilt=tilt,
        heading_eps=eps[:, 2].copy(),
        truth_euler=et,
        est_euler=Euler(er, ep, eh),
        sigma_att_n=np.asarray(estimate.sigma_att_n, dtype=float),
        sigma_euler=sig,
        nees=nees_v,
        segment=np.asarray(tr.segment),
        segment_names=list(truth.segment_names),
        scored=tab.scored,
        omega_ib_b=np.asarray(tr.omega_ib_b, dtype=float),
        P_att_n=np.asarray(estimate.P_att_n, dtype=float),
    )
    return err, tab


def largest_maneuver_window(t_s: np.ndarray, roll_rate: np.ndarray, window_s: float = 45.0) -> tuple[float, float]:
    """The ``window_s`` window with the largest integral of ``|roll_rate|`` (the paper's figure 8 zoom).

    Returns ``(t_start, t_end)`` in s; the whole record when it is shorter than the window.
    """
    t = np.asarray(t_s, dtype=float)
    if t.size == 0:
        return 0.0, 0.0
    if t[-1] - t[0] <= window_s:
        return float(t[0]), float(t[-1])
    a = np.abs(np.nan_to_num(np.asarray(roll_rate, dtype=float)))
    dt = np.diff(t, append=t[-1])
    cs = np.concatenate([[0.0], np.cumsum(a * dt)])
    j = np.searchsorted(t, t + window_s, side="left")
    valid = t + window_s <= t[-1]
    act = np.where(valid, cs[np.minimum(j, t.size)] - cs[np.arange(t.size)], -1.0)
    i = int(np.argmax(act))
    return float(t[i]), float(t[i] + window_s)


# --------------------------------------------------------------------------- statistics


@dataclasses.dataclass
class ErrorStats:
    """Statistics of one error axis, degrees (boundary values); NaN when no sample (``n == 0``)."""

    rms_deg: float
    max_deg: float
    p95_deg: float
    mean_deg: float
    std_deg: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(self)


def error_stats(e: np.ndarray) -> ErrorStats:
    """RMS, max ``|e|``, 95th percentile of ``|e|``, mean and standard deviation of ``e`` (rad in, deg out).

    NaN samples (masked heading) are ignored.
    """
    e = np.asarray(e, dtype=float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        nan = float("nan")
        return ErrorStats(nan, nan, nan, nan, nan, 0)
    a = np.abs(e)
    return ErrorStats(
        rms_deg=float(np.sqrt(np.mean(e * e))) / DEG,
        max_deg=float(a.max()) / DEG,
        p95_deg=float(np.percentile(a, 95.0)) / DEG,
        mean_deg=float(e.mean()) / DEG,
        std_deg=float(e.std()) / DEG,
        n=int(e.size),
    )


def _axes_stats(err: ErrorSeries, mask: np.ndarray) -> dict[str, ErrorStats]:
    return {ax: error_stats(err.axis(ax)[mask]) for ax in AXES}


@dataclasses.dataclass
class SegmentScore:
    """Statistics over one maneuver segment (one entry of ``Truth.segment_names``)."""

    index: int
    name: str
    t_start_s: float
    t_end_s: float
    stats: dict[str, ErrorStats]


def segment_scores(err: ErrorSeries, _tables: _Tables | None = None) -> list[SegmentScore]:
    """Per maneuver segment statistics of every axis (scored samples only), in flight order."""
    tab = _group_tables(err) if _tables is None else _tables
    stats = {ax: _stats_rows(_group_stats(np.ascontiguousarray(err.axis(ax), dtype=float), tab.seg_idx,
                                          tab.seg_starts)) for ax in AXES}
    return [SegmentScore(idx, name, t0, t1, {ax: stats[ax][g] for ax in AXES})
            for g, (idx, name, t0, t1) in enumerate(tab.seg_info)]


def _group_tables(err: ErrorSeries) -> _Tables:
    """:class:`_Tables` from an error series alone (callers outside :func:`score_run`)."""
    return _Tables(err.truth_euler, None, err.scored,
                   *_grouping(np.asarray(err.segment), np.asarray(err.t_s, dtype=float), np.asarray(err.scored, bool),
                              err.segment_names), {})


@dataclasses.dataclass
class Recovery:
    """Time after the end of a segment until the error stays below the threshold for ``hold_s``.

    ``tilt_s`` / ``heading_s`` are inf ("never"; ``"Infinity"`` in JSON) when the error had not recovered by
    the end of the record; 0 when it was already below at the segment end.
    """

    index: int
    name: str
    t_end_s: float
    tilt_s: float
    heading_s: float


def _recovered_from(t: np.ndarray, e: np.ndarray, thr: float, hold_s: float,
                    end: np.ndarray | None = None) -> np.ndarray:
    """Indices ``i`` (sorted) where ``|e| < thr`` holds on all of ``[t_i, t_i + hold_s]`` (clipped to the record).

    One O(N) pass for the whole series; a segment's recovery is then a binary search (NaN counts as not
    recovered).  ``end``: ``searchsorted(t, t + hold_s, 'right')`` if already known."""
    above = ~(np.abs(e) < thr)
    cs = np.concatenate([[0], np.cumsum(above)])
    j = np.searchsorted(t, t + hold_s, side="right") if end is None else end  # window [i, j)
    return np.flatnonzero(cs[j] - cs[: t.size] == 0)


def _time_to_stay_below(t: np.ndarray, ok: np.ndarray, t0: float, i0: int | None = None) -> float:
    """First ``t >= t0`` in the recovered set ``ok`` (from :func:`_recovered_from`), minus ``t0``; inf if none."""
    if i0 is None:
        i0 = int(np.searchsorted(t, t0, side="left"))
    k = int(np.searchsorted(ok, i0, side="left"))
    return float(t[ok[k]] - t0) if k < ok.size else math.inf


def recovery_times(
    err: ErrorSeries, tilt_threshold: float = 0.1 * DEG, heading_threshold: float = 0.3 * DEG, hold_s: float = 5.0,
    _tables: _Tables | None = None,
) -> list[Recovery]:
    """Time to recover after each segment (except the last): tilt and ``|eps_D|`` below thresholds (rad)."""
    t = err.t_s
    tab = _group_tables(err) if _tables is None else _tables
    end = tab.hold_end.get(float(hold_s))
    if end is None:
        end = tab.hold_end[float(hold_s)] = np.searchsorted(t, t + hold_s, side="right")
    ok_tilt = _recovered_from(t, err.tilt, tilt_threshold, hold_s, end)
    ok_head = _recovered_from(t, err.heading_eps, heading_threshold, hold_s, end)
    out = []
    for idx, name, t0, i0 in tab.rec_info:
        tilt_s, head_s = _time_to_stay_below(t, ok_tilt, t0, i0), _time_to_stay_below(t, ok_head, t0, i0)
        out.append(Recovery(idx, name, t0, tilt_s, head_s))
    return out


# --------------------------------------------------------------------------- NEES


def nees_bounds(n_runs: int = 1, dof: int = 3, prob: float = 0.95) -> tuple[float, float]:
    """Two-sided ``prob`` bounds of the run-averaged NEES: ``chi2(dof * n_runs) / n_runs`` quantiles."""
    from scipy.special import gammaincinv

    k = dof * n_runs
    lo = 2.0 * gammaincinv(0.5 * k, 0.5 * (1.0 - prob)) / n_runs
    hi = 2.0 * gammaincinv(0.5 * k, 0.5 * (1.0 + prob)) / n_runs
    return float(lo), float(hi)


@dataclasses.dataclass
class NeesSummary:
    """Consistency of the attitude covariance: average NEES against chi-square bounds."""

    n_runs: int
    mean_nees: float
    median_nees: float
    bound_lo: float
    bound_hi: float
    frac_inside: float
    frac_above: float
    frac_below: float


def monte_carlo_nees(nees_runs: np.ndarray | Sequence[np.ndarray], prob: float = 0.95, dof: int = 3) -> NeesSummary:
    """NEES consistency of M runs on a common time base: ``nees_runs`` (M, N) (or (N,) for one run).

    The average over runs at each time is compared with ``chi2(dof M) / M`` bounds; ``frac_inside``
    near ``prob`` means a consistent filter.  Times where any run has NaN are left out.
    """
    a = np.atleast_2d(np.asarray(nees_runs, dtype=float))
    m = a.shape[0]
    good = np.all(np.isfinite(a), axis=0)
    avg = a[:, good].mean(axis=0)
    lo, hi = nees_bounds(m, dof, prob)
    n = max(avg.size, 1)
    return NeesSummary(
        n_runs=m,
        mean_nees=float(avg.mean()) if avg.size else float("nan"),
        median_nees=float(np.median(avg)) if avg.size else float("nan"),
        bound_lo=lo,
        bound_hi=hi,
        frac_inside=float(np.sum((avg >= lo) & (avg <= hi)) / n),
        frac_above=float(np.sum(avg > hi) / n),
        frac_below=float(np.sum(avg < lo) / n),
    )


# --------------------------------------------------------------------------- paper recorder


@dataclasses.dataclass
class PaperRecorderScore:
    """Table-4 statistics as the paper's 1 Hz recorder would have measured them (section 5)."""

    rate_hz: float
    clock_mismatch_s: float
    n_frames: int
    stats: dict[str, ErrorStats]
    max_excess_deg: dict[str, float]  # recorder max error minus exact max error, per Euler axis (deg)
    rms_ratio: dict[str, float]  # recorder RMS / exact RMS (NaN when the exact RMS is below 1e-9 deg)


def euler_errors(est: Euler, ref: Euler, heading_pitch_limit: float = 80.0 * DEG) -> Euler:
    """Estimate minus reference per ZYX Euler angle (rad, wrapped to [-pi, pi)), with roll and heading NaN where
    the reference ``|pitch|`` is not below ``heading_pitch_limit``: near gimbal lock only their sum or
    difference is defined.  The rule every Euler score here follows (``run``, the paper recorder, ``replay
    --truth`` and the autopilot comparison)."""
    ok = np.abs(ref.pitch) < heading_pitch_limit
    return Euler(roll=np.where(ok, wrap_pi(est.roll - ref.roll), np.nan),
                 pitch=np.asarray(est.pitch - ref.pitch, dtype=float),
                 heading=np.where(ok, wrap_pi(est.heading - ref.heading), np.nan))


def paper_recorder(
    truth: Truth,
    estimate: Estimate,
    rate_hz: float = 1.0,
    clock_mismatch_s: float = 0.02,
    phase_s: float = 0.0,
    heading_pitch_limit: float = 80.0 * DEG,
    exact: dict[str, ErrorStats] | None = None,
) -> PaperRecorderScore:
    """Recorder frames at ``rate_hz``: the AHRS value held at frame time ``t_k`` (last estimate at or before
    ``t_k``) against the reference (truth, standing in for the INS) at ``t_k + clock_mismatch_s``.

    During fast rolls the mismatch alone produces error spikes of ``roll_rate * mismatch``
    (72 deg/s x 20 ms = 1.4 deg), which is how the paper's method inflates its errors.
    """
    t0 = max(estimate.t_s[0], truth.t_s[0] - min(clock_mismatch_s, 0.0)) + phase_s
    t1 = min(estimate.t_s[-1], truth.t_s[-1] - max(clock_mismatch_s, 0.0))
    if t1 <= t0:
        raise ValueError("paper_recorder: the record is shorter than the clock mismatch")
    tk = np.arange(t0, t1 + 1e-9, 1.0 / rate_hz)
    k = np.clip(np.searchsorted(estimate.t_s, tk + 1e-9, side="right") - 1, 0, len(estimate) - 1)
    ref = truth_at(truth, tk + clock_mismatch_s, tol_s=1e-6)
    et = euler_from_quat(ref.q_nb)
    ee = euler_from_quat(estimate.q_nb[k])
    on_ground = np.asarray(ref.on_ground, dtype=bool)
    air = ~on_ground if np.any(~on_ground) else np.ones_like(on_ground)
    d = euler_errors(ee, et, heading_pitch_limit)
    stats = {ax: error_stats(getattr(d, ax)[air]) for ax in ("roll", "pitch", "heading")}
    excess, ratio = {}, {}
    for ax, s in stats.items():
        ex = exact.get(ax) if exact is not None else None
        excess[ax] = s.max_deg - ex.max_deg if ex is not None else float("nan")
        ratio[ax] = s.rms_deg / ex.rms_deg if ex is not None and ex.rms_deg > 1e-9 else float("nan")
    return PaperRecorderScore(rate_hz, clock_mismatch_s, int(tk.size), stats, excess, ratio)


# --------------------------------------------------------------------------- one run


@dataclasses.dataclass
class ScoreConfig:
    """Scoring options (angles in rad, times in s)."""

    method: str = "slerp"
    heading_pitch_limit: float = 80.0 * DEG
    skip_s: float = 0.0
    recover_tilt: float = 0.1 * DEG
    recover_heading: float = 0.3 * DEG
    recover_hold_s: float = 5.0
    paper_recorder: bool = True
    recorder_rate_hz: float = 1.0
    recorder_mismatch_s: float = 0.02


@dataclasses.dataclass
class RunScore:
    """Everything scored about one run; ``to_dict()`` is metrics.json, ``flat()`` one Monte Carlo row."""

    variant: str
    duration_s: float
    n_samples: int
    stats: dict[str, ErrorStats]
    segments: list[SegmentScore]
    recovery: list[Recovery]
    nees: NeesSummary
    paper_recorder: PaperRecorderScore | None
    config: ScoreConfig
    accel_rejected_frac: float = float("nan")  # Estimate.accel_rejected_fraction (the filter's self-check)
    air_rejected_frac: float = float("nan")  # Estimate.air_rejected_fraction (the air-data INS's)

    def to_dict(self) -> dict[str, Any]:
        d = to_jsonable(self)
        cfg = d["config"]
        for key in ("heading_pitch_limit", "recover_tilt", "recover_heading"):
            cfg[key + "_deg"] = cfg.pop(key) / DEG
        d["flat"] = to_jsonable(self.flat())
        return d

    def flat(self) -> dict[str, float]:
        """Flat scalar metrics (``roll_rms_deg``, ``tilt_p95_deg``, ``nees_mean``, ...), the gate inputs."""
        out: dict[str, float] = {}
        for ax, s in self.stats.items():
            out[f"{ax}_rms_deg"] = s.rms_deg
            out[f"{ax}_max_deg"] = s.max_deg
            out[f"{ax}_p95_deg"] = s.p95_deg
            out[f"{ax}_mean_deg"] = s.mean_deg
            out[f"{ax}_std_deg"] = s.std_deg
        out["nees_mean"] = self.nees.mean_nees
        out["nees_frac_inside"] = self.nees.frac_inside
        out["accel_rejected_frac"] = self.accel_rejected_frac
        out["air_rejected_frac"] = self.air_rejected_frac
        rec_t = [r.tilt_s for r in self.recovery]
        rec_h = [r.heading_s for r in self.recovery]
        out["recover_tilt_max_s"] = _max_recovery(rec_t)
        out["recover_heading_max_s"] = _max_recovery(rec_h)
        if self.paper_recorder is not None:
            for ax, s in self.paper_recorder.stats.items():
                out[f"paper_{ax}_rms_deg"] = s.rms_deg
                out[f"paper_{ax}_max_deg"] = s.max_deg
        return out


def _max_recovery(v: list[float]) -> float:
    """Largest recovery time (inf when a segment never recovered); NaN when there is none."""
    return float(np.max(v)) if v else math.nan


def score_run(truth: Truth, estimate: Estimate, config: ScoreConfig | None = None,
              detail: bool = True) -> tuple[RunScore, ErrorSeries]:
    """Score one run: table-4 statistics, tilt/heading, per segment, recovery, NEES, paper recorder.

    Returns the score and the realized error series (for the report, Rerun and the run directory).
    ``detail=False`` computes only what :meth:`RunScore.flat` reads (a Monte Carlo row): no per-segment
    statistics (``segments`` empty) and no Euler-error sigmas (``sigma_euler`` NaN); the rest is the same.
    """
    cfg = config or ScoreConfig()
    err, tab = _compute_errors(truth, estimate, cfg.method, cfg.heading_pitch_limit, cfg.skip_s, detail)
    stats = {ax: _stats_rows(_group_stats(np.ascontiguousarray(err.axis(ax), dtype=float), tab.whole_idx,
                                          tab.whole_starts))[0] for ax in AXES}
    nees_sum = monte_carlo_nees(err.nees[err.scored][None, :])
    rec = None
    if cfg.paper_recorder:
        rec = paper_recorder(
            truth,
            estimate,
            cfg.recorder_rate_hz,
            cfg.recorder_mismatch_s,
            heading_pitch_limit=cfg.heading_pitch_limit,
            exact=stats,
        )
    score = RunScore(
        variant=estimate.variant,
        duration_s=float(err.t_s[-1] - err.t_s[0]),
        n_samples=len(err),
        stats=stats,
        segments=segment_scores(err, tab) if detail else [],
        recovery=recovery_times(err, cfg.recover_tilt, cfg.recover_heading, cfg.recover_hold_s, tab),
        nees=nees_sum,
        paper_recorder=rec,
        config=cfg,
        accel_rejected_frac=estimate.accel_rejected_fraction(),
        air_rejected_frac=estimate.air_rejected_fraction(),
    )
    return score, err
