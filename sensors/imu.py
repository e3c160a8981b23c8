"""IMU synthesis: FOG angle increments and quartz-accelerometer velocity increments from truth sub-steps.

Frames: body ``b`` (FRD, about the CG), sensor triad axes ``s`` (nominally ``b``; the log is "in body
axes" and every deviation of ``s`` from ``b`` is an error).  SI units, rad.

Sub-step model (truth at e.g. 800 Hz, :class:`sensors.truth.Truth`): over ``(t_j, t_j+1]`` the body rate
``omega_j`` and specific force ``f_j`` are constant.  For each sub-step :func:`sense_substeps` forms what
the triads sense::

    f_imu   = f_cg + omega_dot x r + omega x (omega x r)          (accelerometer lever arm r, body)
    w_bar   = first-order low-pass of omega  (bandwidth), averaged exactly over the sub-step
    f_bar   = first-order low-pass of f_imu
    w_s     = T_g w_bar + G f_bar                                  (T_g = (I+SF)(I+N) C_sb; G: g-sensitivity)
    w_s_i  += k_g,i w_s,i |w_s,i| / range_g                        (odd scale-factor nonlinearity)
    f_s     = T_a f_bar ;  f_s,i += k_a,i f_s,i^2 / range_a        (even, K2-type nonlinearity)
    clip |w_s,i| <= range_g, |f_s,i| <= range_a  (overrange flag per axis)

:func:`integrate_increments` then composes the sub-steps over each IMU interval ``(tau_k-1, tau_k]``,
whose boundaries may fall inside a sub-step (sample-time jitter): a piece of length ``h`` of sub-step
``j`` is the exact rotation ``exp(w_s h)``.  In ``rotvec`` mode::

    q_k     = prod_pieces exp(w_s h / 2)            dtheta_k = rotvec(q_k)   (exact; coning is real)
    dv_k    = sum_pieces C_{s(k-1) s(t)} Phi(w_s, h) f_s
    Phi(w,h) f = h f + (1 - cos wh)/w^2 (w x f) + (wh - sin wh)/w^3 (w x (w x f))

i.e. ``dv_k = integral of C_{b(t_k-1) b(t)} f(t) dt``: the velocity increment resolved in the body frame at
the **start** of the interval, rotation and sculling included, which is exactly what a strapdown adds as
``v_n += C_nb(t_k-1) dv_k`` (plus gravity and Coriolis).  In ``raw`` mode (plain pulse counters) the sums
``sum w_s h`` and ``sum f_s h`` in the instantaneous axes are returned instead.

The slowly varying errors (biases, temperature, bias instability, random walks), white noise and
pulse quantization are added per IMU interval by :mod:`sensors.synthesize`.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False)
def sense_substeps(omega, omega_dot, f_cg, dt, r_imu, T_g, G_g, nl_g, range_g, T_a, nl_a, range_a, tau_g, tau_a):
    """Sensed rate and specific force per truth sub-step (see the module docstring).

    Args:
        omega, omega_dot, f_cg: truth ``omega_ib_b`` (rad/s), its derivative (rad/s^2), ``f_b`` at the CG
            (m/s^2), each (N, 3).
        dt: truth step, s.  r_imu: accelerometer lever arm in body FRD, m, (3,).
        T_g, T_a: (3, 3) body-to-sensor maps including scale factor, non-orthogonality and mounting.
        G_g: (3, 3) gyro g-sensitivity, rad/s per m/s^2.  nl_g, nl_a: (3,) nonlinearity at full scale.
        range_g (rad/s), range_a (m/s^2): saturation.  tau_g, tau_a: low-pass time constants, s (0 = none).

    Returns:
        w_s, f_s (N, 3) and the saturation flags sat_g, sat_a (N, 3) bool.
    """
    n = omega.shape[0]
    w_s = np.empty((n, 3))
    f_s = np.empty((n, 3))
    sat_g = np.zeros((n, 3), dtype=np.bool_)
    sat_a = np.zeros((n, 3), dtype=np.bool_)
    ag = np.exp(-dt / tau_g) if tau_g > 0.0 else 0.0
    cg = tau_g * (1.0 - ag) / dt if tau_g > 0.0 else 0.0
    aa = np.exp(-dt / tau_a) if tau_a > 0.0 else 0.0
    ca = tau_a * (1.0 - aa) / dt if tau_a > 0.0 else 0.0
    yg = np.empty(3)
    ya = np.empty(3)
    wb = np.empty(3)
    fb = np.empty(3)
    fi = np.empty(3)
    for j in range(n):
        wx, wy, wz = omega[j, 0], omega[j, 1], omega[j, 2]
        dx, dy, dz = omega_dot[j, 0], omega_dot[j, 1], omega_dot[j, 2]
        rx, ry, rz = r_imu[0], r_imu[1], r_imu[2]
        # omega x r, then omega x (omega x r), and omega_dot x r
        cx, cy, cz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
        fi[0] = f_cg[j, 0] + (dy * rz - dz * ry) + (wy * cz - wz * cy)
        fi[1] = f_cg[j, 1] + (dz * rx - dx * rz) + (wz * cx - wx * cz)
        fi[2] = f_cg[j, 2] + (dx * ry - dy * rx) + (wx * cy - wy * cx)
        if j == 0:
            for i in range(3):
                yg[i] = omega[0, i]
                ya[i] = fi[i]
        for i in range(3):
            x = omega[j, i]
            wb[i] = x + (yg[i] - x) * cg  # exact mean over the sub-step of the first-order response
            yg[i] = x + (yg[i] - x) * ag
            x = fi[i]
            fb[i] = x + (ya[i] - x) * ca
            ya[i] = x + (ya[i] - x) * aa
        for i in range(3):
            v = T_g[i, 0] * wb[0] + T_g[i, 1] * wb[1] + T_g[i, 2] * wb[2]
            v += G_g[i, 0] * fb[0] + G_g[i, 1] * fb[1] + G_g[i, 2] * fb[2]
            v += nl_g[i] * v * abs(v) / range_g
            if v > range_g:
                v = range_g
                sat_g[j, i] = True
            elif v < -range_g:
                v = -range_g
                sat_g[j, i] = True
            w_s[j, i] = v
            a = T_a[i, 0] * fb[0] + T_a[i, 1] * fb[1] + T_a[i, 2] * fb[2]
            a += nl_a[i] * a * a / range_a
            if a > range_a:
                a = range_a
                sat_a[j, i] = True
            elif a < -range_a:
                a = -range_a
                sat_a[j, i] = True
            f_s[j, i] = a
    return w_s, f_s, sat_g, sat_a


@numba.njit(cache=True, fastmath=False)
def integrate_increments(w_s, f_s, sat_g, sat_a, bounds, dt, raw):
    """Compose sub-steps into IMU increments over ``(bounds[k], bounds[k+1]]`` (in sub-step units).

    ``bounds`` (K+1,) are the sample instants as fractional truth-step indices, non-decreasing; sub-step
    ``j`` covers ``[j, j+1)``; indices past the last sub-step hold its value.  Returns ``dtheta`` (K, 3) rad,
    ``dv`` (K, 3) m/s (see the module docstring for ``raw``) and the per-interval overrange flags (K, 3).
    """
    n = w_s.shape[0]
    k_count = bounds.shape[0] - 1
    dth = np.empty((k_count, 3))
    dv = np.empty((k_count, 3))
    og = np.zeros((k_count, 3), dtype=np.bool_)
    oa = np.zeros((k_count, 3), dtype=np.bool_)
    for k in range(k_count):
        s = bounds[k]
        b = bounds[k + 1]
        qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
        vx, vy, vz = 0.0, 0.0, 0.0
        tx, ty, tz = 0.0, 0.0, 0.0
        while s < b:
            j = int(np.floor(s))
            e = min(j + 1.0, b)
            h = (e - s) * dt
            s = e
            if j >= n:
                j = n - 1
            wx, wy, wz = w_s[j, 0], w_s[j, 1], w_s[j, 2]
            fx, fy, fz = f_s[j, 0], f_s[j, 1], f_s[j, 2]
            for i in range(3):
                if sat_g[j, i]:
                    og[k, i] = True
                if sat_a[j, i]:
                    oa[k, i] = True
            if raw:
                tx += wx * h
                ty += wy * h
                tz += wz * h
                vx += fx * h
                vy += fy * h
                vz += fz * h
                continue
            w2 = wx * wx + wy * wy + wz * wz
            th2 = w2 * h * h
            if th2 < 1e-4:
                ca = h * h * (0.5 - th2 / 24.0 + th2 * th2 / 720.0)
                cb = h * h * h * (1.0 / 6.0 - th2 / 120.0 + th2 * th2 / 5040.0)
                ks = 0.5 * h * (1.0 - th2 / 24.0 + th2 * th2 / 1920.0)
                ch = 1.0 - th2 / 8.0 + th2 * th2 / 384.0
            else:
                th = np.sqrt(th2)
                wn = th / h
                ca = (1.0 - np.cos(th)) / w2
                cb = (th - np.sin(th)) / (w2 * wn)
                ks = np.sin(0.5 * th) / wn
                ch = np.cos(0.5 * th)
            # piece integral in the frame at the start of the piece
            c1x, c1y, c1z = wy * fz - wz * fy, wz * fx - wx * fz, wx * fy - wy * fx
            c2x, c2y, c2z = wy * c1z - wz * c1y, wz * c1x - wx * c1z, wx * c1y - wy * c1x
            px = h * fx + ca * c1x + cb * c2x
            py = h * fy + ca * c1y + cb * c2y
            pz = h * fz + ca * c1z + cb * c2z
            # rotate into the frame at the start of the interval: v += q p q*
            ux, uy, uz = 2.0 * (qy * pz - qz * py), 2.0 * (qz * px - qx * pz), 2.0 * (qx * py - qy * px)
            vx += px + qw * ux + (qy * uz - qz * uy)
            vy += py + qw * uy + (qz * ux - qx * uz)
            vz += pz + qw * uz + (qx * uy - qy * ux)
            # q <- q * exp(w h / 2)
            ew, ex, ey, ez = ch, ks * wx, ks * wy, ks * wz
            nw = qw * ew - qx * ex - qy * ey - qz * ez
            nx = qw * ex + qx * ew + qy * ez - qz * ey
            ny = qw * ey - qx * ez + qy * ew + qz * ex
            nz = qw * ez + qx * ey - qy * ex + qz * ew
            qw, qx, qy, qz = nw, nx, ny, nz
        if raw:
            dth[k, 0], dth[k, 1], dth[k, 2] = tx, ty, tz
        else:
            nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
            if qw < 0.0:
                qw, qx, qy, qz = -qw, -qx, -qy, -qz
            sv = np.sqrt(qx * qx + qy * qy + qz * qz)
            kk = 2.0 * np.arctan2(sv, qw) / sv if sv > 1e-9 else 2.0 / qw * (1.0 + sv * sv / (3.0 * qw * qw))
            dth[k, 0], dth[k, 1], dth[k, 2] = kk * qx, kk * qy, kk * qz
        dv[k, 0], dv[k, 1], dv[k, 2] = vx, vy, vz
    return dth, dv, og, oa


@numba.njit(cache=True, fastmath=False)
def sense_increments(omega, omega_dot, f_cg, dt, r_imu, T_g, G_g, nl_g, range_g, T_a, nl_a, range_a, tau_g, tau_a,
                     bounds, raw):
    """:func:`sense_substeps` followed by :func:`integrate_increments`, fused: each sub-step is sensed when the
    composition first reaches it (the same arithmetic in the same order, so the outputs are bit-identical to
    the two-pass form) and the per-sub-step arrays of the whole truth are never stored.

    Returns ``dtheta``, ``dv``, and the overrange flags (K, 3) as :func:`integrate_increments`.
    """
    n = omega.shape[0]
    k_count = bounds.shape[0] - 1
    dth = np.empty((k_count, 3))
    dv = np.empty((k_count, 3))
    og = np.zeros((k_count, 3), dtype=np.bool_)
    oa = np.zeros((k_count, 3), dtype=np.bool_)
    ag = np.exp(-dt / tau_g) if tau_g > 0.0 else 0.0
    cg = tau_g * (1.0 - ag) / dt if tau_g > 0.0 else 0.0
    aa = np.exp(-dt / tau_a) if tau_a > 0.0 else 0.0
    ca = tau_a * (1.0 - aa) / dt if tau_a > 0.0 else 0.0
    yg = np.empty(3)
    ya = np.empty(3)
    wb = np.empty(3)
    fb = np.empty(3)
    fi = np.empty(3)
    cw = np.empty(3)  # the current sub-step's sensed rate, specific force and saturation flags
    cf = np.empty(3)
    csg = np.zeros(3, dtype=np.bool_)
    csa = np.zeros(3, dtype=np.bool_)
    jc = -1  # the sub-step held in cw, cf, csg, csa
    rx, ry, rz = r_imu[0], r_imu[1], r_imu[2]
    for k in range(k_count):
        s = bounds[k]
        b = bounds[k + 1]
        qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
        vx, vy, vz = 0.0, 0.0, 0.0
        tx, ty, tz = 0.0, 0.0, 0.0
        while s < b:
            j = int(np.floor(s))
            e = min(j + 1.0, b)
            h = (e - s) * dt
            s = e
            if j >= n:
                j = n - 1
            while jc < j:  # sense the sub-steps up to j (sense_substeps, one step at a time)
                jc += 1
                wx, wy, wz = omega[jc, 0], omega[jc, 1], omega[jc, 2]
                dx, dy, dz = omega_dot[jc, 0], omega_dot[jc, 1], omega_dot[jc, 2]
                c0, c1, c2 = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
                fi[0] = f_cg[jc, 0] + (dy * rz - dz * ry) + (wy * c2 - wz * c1)
                fi[1] = f_cg[jc, 1] + (dz * rx - dx * rz) + (wz * c0 - wx * c2)
                fi[2] = f_cg[jc, 2] + (dx * ry - dy * rx) + (wx * c1 - wy * c0)
                if jc == 0:
                    for i in range(3):
                        yg[i] = omega[0, i]
                        ya[i] = fi[i]
                for i in range(3):
                    x = omega[jc, i]
                    wb[i] = x + (yg[i] - x) * cg
                    yg[i] = x + (yg[i] - x) * ag
                    x = fi[i]
                    fb[i] = x + (ya[i] - x) * ca
                    ya[i] = x + (ya[i] - x) * aa
                for i in range(3):
                    v = T_g[i, 0] * wb[0] + T_g[i, 1] * wb[1] + T_g[i, 2] * wb[2]
                    v += G_g[i, 0] * fb[0] + G_g[i, 1] * fb[1] + G_g[i, 2] * fb[2]
                    v += nl_g[i] * v * abs(v) / range_g
                    csg[i] = False
                    if v > range_g:
                        v = range_g
                        csg[i] = True
                    elif v < -range_g:
                        v = -range_g
                        csg[i] = True
                    cw[i] = v
                    a = T_a[i, 0] * fb[0] + T_a[i, 1] * fb[1] + T_a[i, 2] * fb[2]
                    a += nl_a[i] * a * a / range_a
                    csa[i] = False
                    if a > range_a:
                        a = range_a
                        csa[i] = True
                    elif a < -range_a:
                        a = -range_a
                        csa[i] = True
                    cf[i] = a
            wx, wy, wz = cw[0], cw[1], cw[2]
            fx, fy, fz = cf[0], cf[1], cf[2]
            for i in range(3):
                if csg[i]:
                    og[k, i] = True
                if csa[i]:
                    oa[k, i] = True
            if raw:
                tx += wx * h
                ty += wy * h
                tz += wz * h
                vx += fx * h
                vy += fy * h
                vz += fz * h
                continue
            w2 = wx * wx + wy * wy + wz * wz
            th2 = w2 * h * h
            if th2 < 1e-4:
                ca2 = h * h * (0.5 - th2 / 24.0 + th2 * th2 / 720.0)
                cb = h * h * h * (1.0 / 6.0 - th2 / 120.0 + th2 * th2 / 5040.0)
                ks = 0.5 * h * (1.0 - th2 / 24.0 + th2 * th2 / 1920.0)
                ch = 1.0 - th2 / 8.0 + th2 * th2 / 384.0
            else:
                th = np.sqrt(th2)
                wn = th / h
                ca2 = (1.0 - np.cos(th)) / w2
                cb = (th - np.sin(th)) / (w2 * wn)
                ks = np.sin(0.5 * th) / wn
                ch = np.cos(0.5 * th)
            c1x, c1y, c1z = wy * fz - wz * fy, wz * fx - wx * fz, wx * fy - wy * fx
            c2x, c2y, c2z = wy * c1z - wz * c1y, wz * c1x - wx * c1z, wx * c1y - wy * c1x
            px = h * fx + ca2 * c1x + cb * c2x
            py = h * fy + ca2 * c1y + cb * c2y
            pz = h * fz + ca2 * c1z + cb * c2z
            ux, uy, uz = 2.0 * (qy * pz - qz * py), 2.0 * (qz * px - qx * pz), 2.0 * (qx * py - qy * px)
            vx += px + qw * ux + (qy * uz - qz * uy)
            vy += py + qw * uy + (qz * ux - qx * uz)
            vz += pz + qw * uz + (qx * uy - qy * ux)
            ew, ex, ey, ez = ch, ks * wx, ks * wy, ks * wz
            nw = qw * ew - qx * ex - qy * ey - qz * ez
            nx = qw * ex + qx * ew + qy * ez - qz * ey
            ny = qw * ey - qx * ez + qy * ew + qz * ex
            nz = qw * ez + qx * ey - qy * ex + qz * ew
            qw, qx, qy, qz = nw, nx, ny, nz
        if raw:
            dth[k, 0], dth[k, 1], dth[k, 2] = tx, ty, tz
        else:
            nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
            if qw < 0.0:
                qw, qx, qy, qz = -qw, -qx, -qy, -qz
            sv = np.sqrt(qx * qx + qy * qy + qz * qz)
            kk = 2.0 * np.arctan2(sv, qw) / sv if sv > 1e-9 else 2.0 / qw * (1.0 + sv * sv / (3.0 * qw * qw))
            dth[k, 0], dth[k, 1], dth[k, 2] = kk * qx, kk * qy, kk * qz
        dv[k, 0], dv[k, 1], dv[k, 2] = vx, vy, vz
    return dth, dv, og, oa


def sample_bounds(n_truth: int, truth_dt: float, imu_dt: float, jitter: np.ndarray | None) -> np.ndarray:
    """IMU sample instants as fractional truth-step indices: ``bounds[0] = 0``, ``bounds[k] = k * ratio + jitter``.

    The number of IMU samples is the largest ``K`` with ``K * imu_dt <= (n_truth - 1) * truth_dt``; a ratio
    within 1e-9 of an integer is snapped to it so that nominal boundaries are exact sub-step edges.
    ``jitter`` (K,) is in seconds; boundaries are clipped to ``[0, n_truth - 1]`` and kept monotonic.
    """
    ratio = imu_dt / truth_dt
    if abs(ratio - round(ratio)) < 1e-9:
        ratio = float(round(ratio))
    k_count = int(np.floor((n_truth - 1) / ratio + 1e-9))
    b = np.arange(k_count + 1, dtype=float) * ratio
    if jitter is not None and k_count > 0:
        b[1:] += jitter[:k_count] / truth_dt
        b = np.clip(b, 0.0, n_truth - 1.0)
        b = np.maximum.accumulate(b)
    b[0] = 0.0
    return b
