"""The compiled filter loop: a numba (``@njit(cache=True)``) transcription of :func:`ahrs.run.numpy_loop`.

Same model, same step order and the same parameter vector (:func:`ahrs.run.loop_params`); the numpy
reference built from the readable step functions of :mod:`ahrs.ekf` is the specification, and
``tests/test_ahrs_kernel.py`` holds the two equal to 1e-9.
"""

from __future__ import annotations

import numba
import numpy as np

from ahrs import earth
from ahrs.ekf import EkfState
from ahrs.run import HIST, FieldGrid, LoopInputs, LoopOutputs, _alloc_outputs

_A, _E2, _OM = earth.A_M, earth.E2, earth.OMEGA_IE
_GE, _KS, _F, _GM, _B = earth.G_EQUATOR, earth.K_SOMIGLIANA, earth.F, earth.GM, earth.B_M
_HIST = HIST


@numba.njit(cache=True)
def _qmul(p, q):
    return np.array([
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]])


@numba.njit(cache=True)
def _qexp(th):
    a = np.sqrt(th[0] * th[0] + th[1] * th[1] + th[2] * th[2])
    k = 0.5 - a * a / 48.0 if a < 1e-4 else np.sin(0.5 * a) / a
    return np.array([np.cos(0.5 * a), k * th[0], k * th[1], k * th[2]])


@numba.njit(cache=True)
def _qnorm(q):
    q = q / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return -q if q[0] < 0.0 else q


@numba.njit(cache=True)
def _dcm(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array([
        [w * w + x * x - y * y - z * z, 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), w * w - x * x + y * y - z * z, 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), w * w - x * x - y * y + z * z]])


@numba.njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@numba.njit(cache=True)
def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@numba.njit(cache=True)
def _gravity(lat, alt):
    s2 = np.sin(lat) ** 2
    g0 = _GE * (1.0 + _KS * s2) / np.sqrt(1.0 - _E2 * s2)
    m = _OM * _OM * _A * _A * _B / _GM
    return g0 * (1.0 - 2.0 / _A * (1.0 + _F + m - 2.0 * _F * s2) * alt + 3.0 / _A**2 * alt * alt)


@numba.njit(cache=True)
def _field(g_lat0, g_dlat, g_lon0, g_dlon, alts, B, lat, lon, alt):
    x = min(max((lat - g_lat0) / g_dlat, 0.0), B.shape[0] - 1.000001)
    y = min(max((lon - g_lon0) / g_dlon, 0.0), B.shape[1] - 1.000001)
    i, j = int(x), int(y)
    fx, fy = x - i, y - j
    a0, a1 = alts[0], alts[alts.shape[0] - 1]
    fz = min(max((alt - a0) / (a1 - a0), 0.0), 1.0)
    out = np.zeros(3)
    na = B.shape[2] - 1
    for di in range(2):
        wx = 1.0 - fx if di == 0 else fx
        for dj in range(2):
            wy = 1.0 - fy if dj == 0 else fy
            out += wx * wy * ((1.0 - fz) * B[i + di, j + dj, 0] + fz * B[i + di, j + dj, na])
    return out


@numba.njit(cache=True)
def _track(x, xdot, y, dt, bw):
    r = y - x
    return x + dt * (xdot + 2.0 * bw * r), xdot + dt * bw * bw * r


@numba.njit(cache=True)
def _joseph(q, b, a, P, r, H, R, gate):
    """Gated Joseph update; returns (q, b, a, P, nis, rejected)."""
    S = H @ P @ H.T + R
    nis = r @ np.linalg.solve(S, r)
    if not np.isfinite(nis) or nis > gate:
        return q, b, a, P, nis, True
    K = np.linalg.solve(S, H @ P).T
    dx = K @ r
    IKH = np.eye(9) - K @ H
    Pn = IKH @ P @ IKH.T + K @ R @ K.T
    Pn = 0.5 * (Pn + Pn.T)
    q = _qnorm(_qmul(_qexp(-dx[0:3]), q))
    return q, b + dx[3:6], a + dx[6:9], Pn, nis, False


@numba.njit(cache=True)
def _density(h):
    if h < 11000.0:
        return 1.225 * (1.0 - 2.25577e-5 * h) ** 4.2559
    return 0.36392 * np.exp(-(h - 11000.0) / 6341.62)


@numba.njit(cache=True)
def _loop(dts, dtheta, dvs, bad_gyro, bad_accel, mags, tass, alts_in, q, bias, acc_b, P, lat, lon, aid0,
          g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, prm,
          o_q, o_P, o_b, o_sb, o_a, o_rf, o_rm, o_rh, o_jf, o_jm, o_sat):
    n = dts.shape[0]
    dec = int(prm[0])
    q_arw, q_brw, sf, alpha = prm[1], prm[2], prm[3], prm[4]
    s_base, s_rel, r_acc, r_mag, r_hfl = prm[5], prm[6], prm[7], prm[8], prm[9]
    gate_a, gate_m, mtol, sat_rate, sat_sig, _fmax = prm[10], prm[11], prm[12], prm[13], prm[14], prm[15]
    use_acc, use_mag, use_man, use_air, mag_vec = prm[16] > 0.5, prm[17] > 0.5, prm[18] > 0.5, prm[19] > 0.5, \
        prm[20] > 0.5
    bw = prm[21]
    con, rot, scul = prm[22], prm[23], prm[24]
    a0, k_a, k_b, tau_f, s_vdot, s_udot = prm[25], prm[26], prm[27], prm[28], prm[29], prm[30]
    mag_lag = int(prm[31])
    mag_ts = prm[32]
    V, Vdot, h, hdot = aid0[0], aid0[1], aid0[2], aid0[3]
    t_tas = 0.0
    t_alt = 0.0
    prev_dth = np.zeros(3)
    prev_dv = np.zeros(3)
    prev_w = np.zeros(3)
    k1 = min(1, n - 1)
    f_lp = dvs[k1] / dts[k1]
    u_prev = np.zeros(3)
    have_u = False
    hist = np.empty((_HIST, 4))
    for i in range(_HIST):
        hist[i] = q
    C = _dcm(q)
    hx, hy = 1.0, 0.0
    nh = np.hypot(C[0, 0], C[1, 0])
    if nh > 1e-3:
        hx, hy = C[0, 0] / nh, C[1, 0] / nh
    dv_n = np.zeros(3)
    da_n = np.zeros(3)
    C_int = np.zeros((3, 3))
    rot_abs = np.zeros(3)
    T = 0.0
    sig_max = 0.0
    sat_s = 0.0
    bad_f = False
    cnt = 0
    have_mag = False
    pend = np.zeros(3)
    pend_w = 0.0
    o_q[0] = q
    o_P[0] = P[0:3, 0:3]
    o_b[0] = bias
    for i in range(3):
        o_sb[0, i] = np.sqrt(P[3 + i, 3 + i])
    o_a[0] = acc_b
    t_now = 0.0
    for k in range(1, n):
        dt = dts[k]
        t_now += dt
        if np.isfinite(tass[k]):
            V, Vdot = _track(V, Vdot, tass[k], t_now - t_tas, bw)
            t_tas = t_now
        if np.isfinite(alts_in[k]):
            h, hdot = _track(h, hdot, alts_in[k], t_now - t_alt, bw)
            t_alt = t_now
        if bad_gyro[k]:
            raw = (prev_w + bias) * dt
        else:
            raw = dtheta[k].copy()
        sat = bad_gyro[k]
        for i in range(3):
            if abs(raw[i]) > sat_rate * dt:
                sat = True
        C0 = _dcm(q)
        vh = np.sqrt(max(V * V - hdot * hdot, 0.0))
        v_n = np.array([vh * hx, vh * hy, -hdot])
        s2 = np.sin(lat) ** 2
        d = 1.0 - _E2 * s2
        r_e = _A / np.sqrt(d)
        r_n = _A * (1.0 - _E2) / d**1.5
        w_ie = np.array([_OM * np.cos(lat), 0.0, -_OM * np.sin(lat)])
        w_en = np.array([v_n[1] / (r_e + h), -v_n[0] / (r_n + h), -v_n[1] * np.tan(lat) / (r_e + h)])
        w_in = w_ie + w_en
        dth = raw - bias * dt
        phi = dth + con * _cross(prev_dth, dth)
        q = _qnorm(_qmul(_qexp(-w_in * dt), _qmul(q, _qexp(phi))))
        w = dth / dt
        if k == 1:
            prev_w = w
        dv = dvs[k].copy()
        if use_air:
            f_lp = f_lp + (dv / dt - f_lp) * (1.0 - np.exp(-dt / tau_f))
            al = 0.0
            be = 0.0
            if V >= 40.0 and (k_a != 0.0 or k_b != 0.0):
                qb = 0.5 * _density(h) * V * V
                al = min(max(a0 + k_a * (-f_lp[2]) / qb, -0.35), 0.35)
                be = min(max(k_b * f_lp[1] / qb, -0.175), 0.175)
            u = np.array([np.cos(al) * np.cos(be), np.sin(be), np.sin(al) * np.cos(be)])
            if have_u:
                u_dot = (u - u_prev) / dt
            else:
                u_dot = np.zeros(3)
            u_prev = u
            have_u = True
            a_bar = Vdot * u + V * u_dot + _cross(w, V * u) + C0.T @ _cross(w_ie, v_n)
            w_nb = w - C0.T @ w_in
            sig = s_base + s_rel * V * np.sqrt(w_nb[0] ** 2 + w_nb[1] ** 2 + w_nb[2] ** 2) + s_vdot * abs(Vdot) \
                + s_udot * V * np.sqrt(u_dot[0] ** 2 + u_dot[1] ** 2 + u_dot[2] ** 2)
        else:
            a_bar = np.zeros(3)
            sig = s_base + s_rel * abs(np.sqrt(dv[0] ** 2 + dv[1] ** 2 + dv[2] ** 2) / dt - _gravity(lat, h))
        dv_c = dv + rot * _cross(dth, dv) + scul * (_cross(prev_dth, dv) + _cross(prev_dv, dth))
        dv_n += C0 @ dv_c
        da_n += C0 @ (a_bar + 0.5 * _cross(phi, a_bar)) * dt
        C_int += C0 * dt
        rot_abs += np.abs(phi)
        T += dt
        sig_max = max(sig_max, sig)
        if sat:
            sat_s += dt
        bad_f = bad_f or bad_accel[k]
        C1 = _dcm(q)
        hist[k % _HIST] = q
        nh = np.hypot(C1[0, 0], C1[1, 0])
        if nh > 1e-3:
            hx, hy = C1[0, 0] / nh, C1[1, 0] / nh
        lat += v_n[0] / (r_n + h) * dt
        lon += v_n[1] / ((r_e + h) * np.cos(lat)) * dt
        prev_dth = dth
        prev_w = w
        prev_dv = dv
        m = mags[k]
        if np.isfinite(m[0]) and np.isfinite(m[1]) and np.isfinite(m[2]):
            pend = _dcm(hist[(k - mag_lag) % _HIST]) @ m
            pend_w = np.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
            have_mag = True
        cnt += 1
        rej_f = False
        rej_m = False
        if cnt >= dec or k == n - 1:
            m_n = _field(g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, lat, lon, h)
            g_n = np.array([0.0, 0.0, _gravity(lat, h)])
            # covariance prediction (ekf.predict_covariance)
            Cq = _dcm(q)
            Phi = np.eye(9)
            Phi[0:3, 0:3] -= _skew(w_in) * T
            Phi[0:3, 3:6] = C_int
            ea = np.exp(-alpha * T)
            for i in range(3):
                Phi[6 + i, 6 + i] = ea if use_man else 0.0
            Q = np.zeros((9, 9))
            sfd = np.diag((sf * rot_abs) ** 2)
            Q[0:3, 0:3] = np.eye(3) * (q_arw * T + (sat_sig * sat_s) ** 2) + Cq @ sfd @ Cq.T
            for i in range(3):
                Q[3 + i, 3 + i] = q_brw * T
                if use_man:
                    Q[6 + i, 6 + i] = sig_max * sig_max * (1.0 - np.exp(-2.0 * alpha * T))
            P = Phi @ P @ Phi.T + Q
            for i in range(6, 9):
                P[i, i] += max(sig_max * sig_max - P[i, i], 0.0)
            P = 0.5 * (P + P.T)
            if use_man:
                acc_b = acc_b * ea
            else:
                acc_b = np.zeros(3)
            # accelerometer update (ekf.update_accel)
            if use_acc and sat_s == 0.0 and not bad_f:
                C_bn = _dcm(q).T
                f_m = C_bn @ dv_n / T
                ab = C_bn @ da_n / T
                r = f_m - (ab + acc_b - C_bn @ g_n)
                H = np.zeros((3, 9))
                H[:, 0:3] = C_bn @ _skew(g_n)
                R = np.eye(3) * r_acc
                if use_man:
                    H[:, 6:9] = np.eye(3)
                else:
                    for i in range(3):
                        R[i, i] += P[6 + i, 6 + i]
                q, bias, acc_b, P, _nis, rej_f = _joseph(q, bias, acc_b, P, r, H, R, gate_a)
                o_rf[k] = r
            # magnetometer update (ekf.update_mag / update_mag_heading)
            if use_mag and have_mag:
                C_bn = _dcm(q).T
                m_b = C_bn @ pend
                nm = np.sqrt(m_b[0] ** 2 + m_b[1] ** 2 + m_b[2] ** 2)
                nn = np.sqrt(m_n[0] ** 2 + m_n[1] ** 2 + m_n[2] ** 2)
                tv = (pend_w * mag_ts) ** 2
                if np.isfinite(nm) and abs(nm - nn) <= mtol * nn:
                    rm = m_b - C_bn @ m_n
                    o_rm[k] = rm
                    if mag_vec:
                        H = np.zeros((3, 9))
                        H[:, 0:3] = -C_bn @ _skew(m_n)
                        R = np.eye(3) * (r_mag + nn * nn * tv)
                        q, bias, acc_b, P, _nis, rej_m = _joseph(q, bias, acc_b, P, rm, H, R, gate_m)
                    else:
                        mm = C_bn.T @ m_b
                        dpsi = np.arctan2(mm[1], mm[0]) - np.arctan2(m_n[1], m_n[0])
                        rh = np.array([np.arctan2(np.sin(dpsi), np.cos(dpsi))])
                        mh2 = m_n[0] ** 2 + m_n[1] ** 2
                        H = np.zeros((1, 9))
                        H[0, 0] = -m_n[2] * m_n[0] / mh2
                        H[0, 1] = -m_n[2] * m_n[1] / mh2
                        H[0, 2] = 1.0
                        R = np.array([[r_mag / mh2 + r_hfl + tv]])
                        o_rh[k] = rh[0]
                        q, bias, acc_b, P, _nis, rej_m = _joseph(q, bias, acc_b, P, rh, H, R, gate_m)
                else:
                    rej_m = True
            have_mag = False
            dv_n = np.zeros(3)
            da_n = np.zeros(3)
            C_int = np.zeros((3, 3))
            rot_abs = np.zeros(3)
            T = 0.0
            sig_max = 0.0
            sat_s = 0.0
            bad_f = False
            cnt = 0
        o_q[k] = q
        o_P[k] = P[0:3, 0:3]
        o_b[k] = bias
        for i in range(3):
            o_sb[k, i] = np.sqrt(P[3 + i, 3 + i])
        o_a[k] = acc_b
        o_jf[k] = rej_f
        o_jm[k] = rej_m
        o_sat[k] = sat


def kernel_loop(inp: LoopInputs, st0: EkfState, lat0: float, lon0: float, aid0: np.ndarray, grid: FieldGrid,
                params: np.ndarray) -> LoopOutputs:
    """Run the compiled loop; same arguments (minus the Model, carried in ``params``) as ``numpy_loop``."""
    n = inp.dt.shape[0]
    out = _alloc_outputs(n)
    _loop(np.ascontiguousarray(inp.dt), np.ascontiguousarray(inp.dtheta), np.ascontiguousarray(inp.dv),
          np.ascontiguousarray(inp.bad_gyro), np.ascontiguousarray(inp.bad_accel), np.ascontiguousarray(inp.mag),
          np.ascontiguousarray(inp.tas), np.ascontiguousarray(inp.alt), st0.q_nb.astype(float).copy(),
          st0.bias_b.astype(float).copy(), st0.accel_b.astype(float).copy(), st0.P.astype(float).copy(),
          float(lat0), float(lon0), np.asarray(aid0, float), grid.lat0, grid.dlat, grid.lon0, grid.dlon,
          np.asarray(grid.alts, float), np.ascontiguousarray(grid.B), np.asarray(params, float),
          out.q_nb, out.P_att, out.bias, out.sigma_bias, out.accel, out.innov_accel, out.innov_mag,
          out.innov_heading, out.rejected_accel, out.rejected_mag, out.saturated)
    return out
