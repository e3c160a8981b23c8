"""The compiled filter loop: a numba (``@njit(cache=True)``) transcription of :func:`ahrs.run.numpy_loop`.

Same model, same step order and the same parameter vector (:func:`ahrs.run.loop_params`); the numpy
reference built from the readable step functions of :mod:`ahrs.ekf` is the specification, and
``tests/test_ahrs_kernel.py`` holds the two equal to 1e-9.

For speed the per-sample strapdown works on scalars (helpers return tuples, which numba keeps in
registers) and the per-interval covariance algebra works in place on work arrays allocated once per run:
nothing is allocated inside the loop.  The updates are the same gated Joseph form as
:func:`ahrs.ekf.joseph_update`; the innovation covariance (at most 3 x 3) is factored by Cholesky and
solved, never inverted.
"""

from __future__ import annotations

import numba
import numpy as np

from ahrs import earth
from ahrs.ekf import EkfState
from ahrs.run import FieldGrid, LoopInputs, LoopOutputs, _alloc_outputs
from ahrs.scalar_ops import attitude_reset as _attitude_reset
from ahrs.scalar_ops import attitude_step as _attitude_step
from ahrs.scalar_ops import cross3 as _cross
from ahrs.scalar_ops import dcm_into as _dcm_into
from ahrs.scalar_ops import mtv as _mtv
from ahrs.scalar_ops import mv as _mv
from ahrs.scalar_ops import tilt_floor_2x2 as _tilt_floor_2x2

_A, _E2, _OM = earth.A_M, earth.E2, earth.OMEGA_IE
_GE, _KS, _F, _GM, _B = earth.G_EQUATOR, earth.K_SOMIGLIANA, earth.F, earth.GM, earth.B_M
_N = 22  # error states (ahrs.ekf.N_STATES): eps_n, db_b, da_b, ds_b, dV, dVd, dba_b; consider ddelta_b, dbeta_b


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
    o0 = o1 = o2 = 0.0
    na = B.shape[2] - 1
    for di in range(2):
        wx = 1.0 - fx if di == 0 else fx
        for dj in range(2):
            wy = 1.0 - fy if dj == 0 else fy
            c = wx * wy
            o0 += c * ((1.0 - fz) * B[i + di, j + dj, 0, 0] + fz * B[i + di, j + dj, na, 0])
            o1 += c * ((1.0 - fz) * B[i + di, j + dj, 0, 1] + fz * B[i + di, j + dj, na, 1])
            o2 += c * ((1.0 - fz) * B[i + di, j + dj, 0, 2] + fz * B[i + di, j + dj, na, 2])
    return o0, o1, o2


@numba.njit(cache=True, inline="always")
def _track(x, xdot, y, dt, bw):
    r = y - x
    return x + dt * (xdot + 2.0 * bw * r), xdot + dt * bw * bw * r


@numba.njit(cache=True)
def _density(h):
    if h < 11000.0:
        return 1.225 * (1.0 - 2.25577e-5 * h) ** 4.2559
    return 0.36392 * np.exp(-(h - 11000.0) / 6341.62)


@numba.njit(cache=True)
def _chol_solve(L, m, b):
    """Solve ``L L^T x = b`` in place of ``b`` (length m) with the Cholesky factor ``L`` (lower)."""
    for i in range(m):
        s = b[i]
        for j in range(i):
            s -= L[i, j] * b[j]
        b[i] = s / L[i, i]
    for i in range(m - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, m):
            s -= L[j, i] * b[j]
        b[i] = s / L[i, i]


@numba.njit(cache=True)
def _joseph(P, H, R, r, m, gate, dx, W, frozen, nx):
    """Gated Joseph update of ``P`` (22, 22) in place for ``r`` (m,) ~ ``H`` (m, 22) dx + N(0, R), over the
    first ``nx`` states (the rest have zero covariance: their rows add exact zeros, so skipping them changes
    no result).

    Writes the correction into ``dx`` (22,); returns (nis, rejected).  ``W`` holds the work arrays
    ``PHt (22, 3), S (3, 3), K (22, 3), IKH (22, 22), A (22, 22), v (3,)``.
    """
    PHt, S, K, IKH, A, v = W
    for i in range(nx):
        for a in range(m):
            s = 0.0
            for j in range(nx):
                s += P[i, j] * H[a, j]
            PHt[i, a] = s
    for a in range(m):
        for b in range(m):
            s = R[a, b]
            for j in range(nx):
                s += H[a, j] * PHt[j, b]
            S[a, b] = s
    # Cholesky of S (lower, in place of its lower triangle)
    ok = True
    for i in range(m):
        for j in range(i + 1):
            s = S[i, j]
            for l in range(j):
                s -= S[i, l] * S[j, l]
            if i == j:
                if not s > 0.0:
                    ok = False
                    s = 1.0
                S[i, i] = np.sqrt(s)
            else:
                S[i, j] = s / S[j, j]
    for a in range(m):
        v[a] = r[a]
    _chol_solve(S, m, v)
    nis = 0.0
    for a in range(m):
        nis += r[a] * v[a]
    if not ok or not np.isfinite(nis) or nis > gate:
        return nis, True
    # K = P H^T S^-1: solve S k_i = PHt[i, :] row by row
    for i in range(nx):
        for a in range(m):
            K[i, a] = PHt[i, a]
        _chol_solve(S, m, K[i])
    for i in range(nx):  # consider update (ekf.joseph_update ``frozen``): these states are not corrected
        if frozen[i]:
            for a in range(m):
                K[i, a] = 0.0
    for i in range(nx):
        s = 0.0
        for a in range(m):
            s += K[i, a] * r[a]
        dx[i] = s
    for i in range(nx):
        for j in range(nx):
            s = 1.0 if i == j else 0.0
            for a in range(m):
                s -= K[i, a] * H[a, j]
            IKH[i, j] = s
    for i in range(nx):
        for j in range(nx):
            s = 0.0
            for l in range(nx):
                s += IKH[i, l] * P[l, j]
            A[i, j] = s
    for i in range(nx):
        for j in range(i + 1):
            s = 0.0
            for l in range(nx):
                s += A[i, l] * IKH[j, l]
            for a in range(m):
                ka = 0.0
                for b in range(m):
                    ka += K[i, a] * R[a, b] * K[j, b]
                s += ka
            P[i, j] = s
            P[j, i] = s
    return nis, False


@numba.njit(cache=True, inline="always")
def _inject(dx, qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot, use_airs, ab):
    """:func:`ahrs.ekf.apply_correction` on the kernel's scalars: ``q <- exp(-eps/2) q``, the other states
    plus their corrections (the airspeed states only when they are states: else V, Vdot are the tracker's);
    the accelerometer bias ``ab`` (3,) in place."""
    qw, qx, qy, qz = _attitude_reset(qw, qx, qy, qz, dx[0], dx[1], dx[2])
    if use_airs:
        V, Vdot = V + dx[12], Vdot + dx[13]
    for i in range(3):
        ab[i] += dx[14 + i]
    return (qw, qx, qy, qz, b0 + dx[3], b1 + dx[4], b2 + dx[5], c0 + dx[6], c1 + dx[7], c2 + dx[8],
            s0 + dx[9], s1 + dx[10], s2 + dx[11], V, Vdot)


@numba.njit(cache=True, inline="always")
def _flow_angles(f1, f2, V, h, k_a, k_b, a0):
    """:func:`ahrs.strapdown.flow_angles` on the kernel's scalars (``f1``, ``f2`` the lateral and normal
    specific force): zero below 40 m/s or without airframe data."""
    if V < 40.0 or (k_a == 0.0 and k_b == 0.0):
        return 0.0, 0.0
    qb = 0.5 * _density(h) * V * V
    return min(max(a0 + k_a * (-f2) / qb, -0.35), 0.35), min(max(k_b * f1 / qb, -0.175), 0.175)


@numba.njit(cache=True, inline="always")
def _card_frame_row(H, a, C):
    """Row ``a`` of :func:`ahrs.ekf.card_frame_columns`: ``H[a, 19..21] = -H[a, :3] C_nb[:, (2, 0, 1)]``."""
    for c, j in ((19, 2), (20, 0), (21, 1)):
        H[a, c] = -(H[a, 0] * C[0, j] + H[a, 1] * C[1, j] + H[a, 2] * C[2, j])


@numba.njit(cache=True)
def _out_cov(o_P, k, P, C, use_mis):
    """Row ``k`` of the output covariance, :func:`ahrs.ekf.output_covariance`: ``A P A^T`` with ``A = [I, -C_nb]``
    on ``(eps, ddelta)`` (the eps block itself without harmonization states)."""
    for i in range(3):
        for j in range(3):
            s = P[i, j]
            if use_mis:
                for l in range(3):
                    s -= P[i, 17 + l] * C[j, l] + C[i, l] * P[17 + l, j]
                    for m in range(3):
                        s += C[i, l] * P[17 + l, 17 + m] * C[j, m]
            o_P[k, i, j] = s


@numba.njit(cache=True)
def _loop(dts, dtheta, dvs, bad_gyro, bad_accel, mags, tass, alts_in, q_in, bias_in, acc_in, sf_in, ab, P, lat, lon,
          aid0, g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, prm,
          o_q, o_P, o_b, o_sb, o_a, o_rf, o_rm, o_rh, o_jf, o_jm, o_sat, o_s, o_ss, o_ab, o_sab):
    n = dts.shape[0]
    dec = int(prm[0])
    q_arw, q_brw, sf, alpha = prm[1], prm[2], prm[3], prm[4]
    s_base, s_rel, r_acc, r_mag, r_hfl = prm[5], prm[6], prm[7], prm[8], prm[9]
    gate_a, gate_m, mtol, sat_rate, sat_sig = prm[10], prm[11], prm[12], prm[13], prm[14]
    use_acc, use_mag, use_man, use_air, mag_vec = prm[16] > 0.5, prm[17] > 0.5, prm[18] > 0.5, prm[19] > 0.5, \
        prm[20] > 0.5
    bw = prm[21]
    con, rot, scul = prm[22], prm[23], prm[24]
    a0, k_a, k_b, tau_f, s_vdot, s_udot = prm[25], prm[26], prm[27], prm[28], prm[29], prm[30]
    mag_lag = int(prm[31])
    mag_ts = prm[32]
    t_floor, h_floor, sf_tau = prm[33], prm[34], prm[35]
    use_sf, q_sf = prm[36] > 0.5, prm[37]
    mlock = int(prm[39])
    use_airs = prm[40] > 0.5  # airspeed states (ahrs.ekf): V, Vdot are then the nominal states
    r_tas, tas_lag, j_base, j_rel, j_tau, gate_t = prm[41], prm[42], prm[43], prm[44], prm[45], prm[46]
    sf_nl, w_rng = prm[47], prm[48]
    r_mag_t = prm[49]  # ekf.mag_variance
    q_ba = prm[50]
    k_as, k_bs, a0s = prm[51], prm[52], prm[53]  # the zero-angle mean's flow angles (run.maneuver_sigma_b)
    s_adapt = prm[55]  # the current estimate's term of the maneuver sigma (ekf.predict_covariance)
    nx = int(prm[54])  # the states in use: the others keep zero covariance, and the loops skip them
    # the harmonization states' covariance is constant (no update corrects them, no process noise): with none,
    # the output covariance is the eps block itself (ekf.output_covariance)
    use_mis = P[17, 17] > 0.0 or P[18, 18] > 0.0 or P[19, 19] > 0.0
    have_tas = False
    tas_r = 0.0
    tas_ts = 0.0
    dav0 = dav1 = dav2 = 0.0  # integral of C_nb d a_bar / dV dt (airspeed states)
    dad0 = dad1 = dad2 = 0.0  # integral of C_nb d a_bar / dVd dt
    sj_max = 0.0
    n_rej_head = 0

    frz_none = np.zeros(_N, np.bool_)  # every update: the consider states (ekf.CONSIDER)
    frz_head = np.zeros(_N, np.bool_)  # ekf.HEADING_FROZEN: what the magnetic-heading update leaves alone
    for i in range(17, 22):
        frz_none[i] = True
        frz_head[i] = True
    for i in range(14, 17):
        frz_head[i] = True
    frz_head[0] = True
    frz_head[1] = True
    if prm[38] > 0.5:
        for i in range(9, 14):
            frz_head[i] = True
    if prm[38] > 1.5:
        for i in range(3, 6):
            frz_head[i] = True
    # work arrays (allocated once)
    C0 = np.empty((3, 3))
    Cq = np.empty((3, 3))
    Cm = np.empty((3, 3))
    Phi = np.zeros((3, _N))  # the eps rows of Phi (the other rows are I, with exp(-alpha T) on da)
    M = np.empty((_N, _N))
    H = np.zeros((3, _N))
    R = np.zeros((3, 3))
    rv = np.zeros(3)
    dx = np.zeros(_N)
    W = (np.zeros((_N, 3)), np.zeros((3, 3)), np.zeros((_N, 3)), np.zeros((_N, _N)), np.zeros((_N, _N)), np.zeros(3))
    C_int = np.zeros((3, 3))
    C_phi = np.zeros((3, 3))
    nhist = mag_lag + 1  # the attitude ring buffer: the magnetometer's latency in IMU samples, and this one
    hist = np.empty((nhist, 4))
    qw, qx, qy, qz = q_in[0], q_in[1], q_in[2], q_in[3]
    b0, b1, b2 = bias_in[0], bias_in[1], bias_in[2]
    c0, c1, c2 = acc_in[0], acc_in[1], acc_in[2]
    s0, s1, s2 = sf_in[0], sf_in[1], sf_in[2]
    for i in range(nhist):
        hist[i, 0], hist[i, 1], hist[i, 2], hist[i, 3] = qw, qx, qy, qz
    V, Vdot, h, hdot = aid0[0], aid0[1], aid0[2], aid0[3]
    t_tas = 0.0
    t_alt = 0.0
    pd0 = pd1 = pd2 = 0.0  # previous bias-corrected increment
    pv0 = pv1 = pv2 = 0.0  # previous dv
    pw0 = pw1 = pw2 = 0.0  # previous rate
    k1 = min(1, n - 1)
    fl0, fl1, fl2 = dvs[k1, 0] / dts[k1], dvs[k1, 1] / dts[k1], dvs[k1, 2] / dts[k1]
    up0 = up1 = up2 = 0.0
    have_u = False
    _dcm_into(C0, qw, qx, qy, qz)
    hx, hy = 1.0, 0.0
    nh = np.hypot(C0[0, 0], C0[1, 0])
    if nh > 1e-3:
        hx, hy = C0[0, 0] / nh, C0[1, 0] / nh
    dvn0 = dvn1 = dvn2 = 0.0
    dan0 = dan1 = dan2 = 0.0
    ra0 = ra1 = ra2 = 0.0
    rr0 = rr1 = rr2 = 0.0
    T = 0.0
    sig_max = sm1 = sm2 = 0.0  # maneuver one-sigma per body axis, max over the interval
    sat_s = 0.0
    bad_f = False
    cnt = 0
    have_mag = False
    pm0 = pm1 = pm2 = 0.0
    pend_w = 0.0
    o_q[0, 0], o_q[0, 1], o_q[0, 2], o_q[0, 3] = qw, qx, qy, qz
    _dcm_into(C0, qw, qx, qy, qz)
    _out_cov(o_P, 0, P, C0, use_mis)
    for i in range(3):
        o_sb[0, i] = np.sqrt(P[3 + i, 3 + i])
        o_ss[0, i] = np.sqrt(P[9 + i, 9 + i])
        o_ab[0, i] = ab[i]
        o_sab[0, i] = np.sqrt(P[14 + i, 14 + i])
    o_s[0, 0], o_s[0, 1], o_s[0, 2] = s0, s1, s2
    o_b[0, 0], o_b[0, 1], o_b[0, 2] = b0, b1, b2
    o_a[0, 0], o_a[0, 1], o_a[0, 2] = c0, c1, c2
    t_now = 0.0
    for k in range(1, n):
        dt = dts[k]
        t_now += dt
        if use_airs:
            V += Vdot * dt
            if np.isfinite(tass[k]):
                tas_r = tass[k] - (V - Vdot * tas_lag)
                tas_ts = t_now
                have_tas = True
        elif np.isfinite(tass[k]):
            V, Vdot = _track(V, Vdot, tass[k], t_now - t_tas, bw)
            t_tas = t_now
        if np.isfinite(alts_in[k]):
            h, hdot = _track(h, hdot, alts_in[k], t_now - t_alt, bw)
            t_alt = t_now
        if bad_gyro[k]:
            w0, w1, w2 = (pw0 * (1.0 + s0) + b0) * dt, (pw1 * (1.0 + s1) + b1) * dt, (pw2 * (1.0 + s2) + b2) * dt
        else:
            w0, w1, w2 = dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]
        lim = sat_rate * dt
        sat = bad_gyro[k] or abs(w0) > lim or abs(w1) > lim or abs(w2) > lim
        _dcm_into(C0, qw, qx, qy, qz)
        V = max(V, 0.0)
        vh = np.sqrt(max(V * V - hdot * hdot, 0.0))
        vn0, vn1, vn2 = vh * hx, vh * hy, -hdot
        sl, cl = np.sin(lat), np.cos(lat)
        d = 1.0 - _E2 * sl * sl
        r_e = _A / np.sqrt(d)
        r_n = _A * (1.0 - _E2) / d**1.5
        wie0, wie2 = _OM * cl, -_OM * sl
        wi0 = wie0 + vn1 / (r_e + h)
        wi1 = -vn0 / (r_n + h)
        wi2 = wie2 - vn1 * np.tan(lat) / (r_e + h)
        e0, e1, e2 = (w0 - b0 * dt) / (1.0 + s0), (w1 - b1 * dt) / (1.0 + s1), (w2 - b2 * dt) / (1.0 + s2)  # dth
        x0, x1, x2 = _cross(pd0, pd1, pd2, e0, e1, e2)
        f0, f1, f2 = e0 + con * x0, e1 + con * x1, e2 + con * x2  # phi
        qw, qx, qy, qz = _attitude_step(qw, qx, qy, qz, f0, f1, f2, wi0 * dt, wi1 * dt, wi2 * dt)
        om0, om1, om2 = e0 / dt, e1 / dt, e2 / dt
        if k == 1:
            pw0, pw1, pw2 = om0, om1, om2
        v0, v1, v2 = dvs[k, 0], dvs[k, 1], dvs[k, 2]
        if use_air:
            g = 1.0 - np.exp(-dt / tau_f)
            fl0 += (v0 / dt - fl0) * g
            fl1 += (v1 / dt - fl1) * g
            fl2 += (v2 / dt - fl2) * g
            al, be = _flow_angles(fl1, fl2, V, h, k_a, k_b, a0)
            u0, u1, u2 = np.cos(al) * np.cos(be), np.sin(be), np.sin(al) * np.cos(be)
            if have_u:
                ud0, ud1, ud2 = (u0 - up0) / dt, (u1 - up1) / dt, (u2 - up2) / dt
            else:
                ud0 = ud1 = ud2 = 0.0
            up0, up1, up2 = u0, u1, u2
            have_u = True
            x0, x1, x2 = _cross(om0, om1, om2, V * u0, V * u1, V * u2)
            y0, y1, y2 = _cross(wie0, 0.0, wie2, vn0, vn1, vn2)
            y0, y1, y2 = _mtv(C0, y0, y1, y2)
            ab0 = Vdot * u0 + V * ud0 + x0 + y0
            ab1 = Vdot * u1 + V * ud1 + x1 + y1
            ab2 = Vdot * u2 + V * ud2 + x2 + y2
            y0, y1, y2 = _mtv(C0, wi0, wi1, wi2)
            n0, n1, n2 = om0 - y0, om1 - y1, om2 - y2
            # per body axis: the rate across that axis (ahrs.run.maneuver_sigma_b)
            sig_c = s_base + s_vdot * abs(Vdot) + s_udot * V * np.sqrt(ud0 * ud0 + ud1 * ud1 + ud2 * ud2)
            g0_ = s_rel * V * np.sqrt(n1 * n1 + n2 * n2)
            g1_ = s_rel * V * np.sqrt(n0 * n0 + n2 * n2)
            g2_ = s_rel * V * np.sqrt(n0 * n0 + n1 * n1)
            fa, fb = _flow_angles(fl1, fl2, V, h, k_as, k_bs, a0s)  # the flow angles the zero-angle mean leaves out
            fa, fb = abs(fa), abs(fb)
            h0_ = V * (abs(n1) * fa + abs(n2) * fb)
            h1_ = V * abs(n0) * fa + abs(Vdot) * fb
            h2_ = V * abs(n0) * fb + abs(Vdot) * fa
            sig = sig_c + np.sqrt(g0_ * g0_ + h0_ * h0_)
            sig1 = sig_c + np.sqrt(g1_ * g1_ + h1_ * h1_)
            sig2 = sig_c + np.sqrt(g2_ * g2_ + h2_ * h2_)
            if use_airs:
                j0, j1, j2 = _cross(om0, om1, om2, u0, u1, u2)
                j0, j1, j2 = _mv(C0, j0 + ud0, j1 + ud1, j2 + ud2)
                dav0 += j0 * dt
                dav1 += j1 * dt
                dav2 += j2 * dt
                j0, j1, j2 = _mv(C0, u0, u1, u2)
                dad0 += j0 * dt
                dad1 += j1 * dt
                dad2 += j2 * dt
                sj_max = max(sj_max, j_base + j_rel * _gravity(lat, h) * np.sqrt(n0 * n0 + n1 * n1 + n2 * n2))
        else:
            ab0 = ab1 = ab2 = 0.0
            fn, g0 = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2) / dt, _gravity(lat, h)
            a_mag = np.sqrt(max(fn * fn - g0 * g0, 0.0)) if not use_man else abs(fn - g0)  # see numpy_loop
            sig = s_base + s_rel * a_mag
            sig1 = sig2 = sig
        x0, x1, x2 = _cross(e0, e1, e2, v0, v1, v2)
        y0, y1, y2 = _cross(pd0, pd1, pd2, v0, v1, v2)
        z0, z1, z2 = _cross(pv0, pv1, pv2, e0, e1, e2)
        x0, x1, x2 = _mv(C0, v0 + rot * x0 + scul * (y0 + z0), v1 + rot * x1 + scul * (y1 + z1),
                         v2 + rot * x2 + scul * (y2 + z2))
        dvn0 += x0
        dvn1 += x1
        dvn2 += x2
        x0, x1, x2 = _cross(f0, f1, f2, ab0, ab1, ab2)
        x0, x1, x2 = _mv(C0, ab0 + 0.5 * x0, ab1 + 0.5 * x1, ab2 + 0.5 * x2)
        dan0 += x0 * dt
        dan1 += x1 * dt
        dan2 += x2 * dt
        for i in range(3):
            for j in range(3):
                C_int[i, j] += C0[i, j] * dt
            C_phi[i, 0] += C0[i, 0] * f0
            C_phi[i, 1] += C0[i, 1] * f1
            C_phi[i, 2] += C0[i, 2] * f2
        # the unmodelled scale factor's signed angle (ekf.sf_weighted_angle)
        ra0 += f0 * np.sqrt(sf * sf + (sf_nl * abs(om0) / w_rng) ** 2)
        ra1 += f1 * np.sqrt(sf * sf + (sf_nl * abs(om1) / w_rng) ** 2)
        ra2 += f2 * np.sqrt(sf * sf + (sf_nl * abs(om2) / w_rng) ** 2)
        T += dt
        sig_max = max(sig_max, sig)
        sm1 = max(sm1, sig1)
        sm2 = max(sm2, sig2)
        if sat:
            sat_s += dt
        bad_f = bad_f or bad_accel[k]
        kh = k % nhist
        hist[kh, 0], hist[kh, 1], hist[kh, 2], hist[kh, 3] = qw, qx, qy, qz
        c00 = qw * qw + qx * qx - qy * qy - qz * qz
        c10 = 2.0 * (qx * qy + qw * qz)
        nh = np.hypot(c00, c10)
        if nh > 1e-3:
            hx, hy = c00 / nh, c10 / nh
        lat += vn0 / (r_n + h) * dt
        lon += vn1 / ((r_e + h) * np.cos(lat)) * dt
        pd0, pd1, pd2 = e0, e1, e2
        pw0, pw1, pw2 = om0, om1, om2
        pv0, pv1, pv2 = v0, v1, v2
        m0, m1, m2 = mags[k, 0], mags[k, 1], mags[k, 2]
        if np.isfinite(m0) and np.isfinite(m1) and np.isfinite(m2):
            kl = (k - mag_lag) % nhist
            _dcm_into(Cm, hist[kl, 0], hist[kl, 1], hist[kl, 2], hist[kl, 3])
            pm0, pm1, pm2 = _mv(Cm, m0, m1, m2)
            pend_w = np.sqrt(om0 * om0 + om1 * om1 + om2 * om2)
            have_mag = True
        cnt += 1
        rej_f = False
        rej_m = False
        if cnt >= dec or k == n - 1:
            mn0, mn1, mn2 = _field(g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, lat, lon, h)
            gz = _gravity(lat, h)
            # covariance prediction (ekf.predict_covariance): P <- Phi P Phi^T + Q
            _dcm_into(Cq, qw, qx, qy, qz)
            # Phi = I except its eps rows [I - [w_in x] T, C_int, 0, C_phi] and exp(-alpha T) on da
            for j in range(nx):
                for i in range(3):
                    Phi[i, j] = 1.0 if i == j else 0.0
            Phi[0, 1], Phi[0, 2] = wi2 * T, -wi1 * T
            Phi[1, 0], Phi[1, 2] = -wi2 * T, wi0 * T
            Phi[2, 0], Phi[2, 1] = wi1 * T, -wi0 * T
            for i in range(3):
                for j in range(3):
                    Phi[i, 3 + j] = C_int[i, j]
                    Phi[i, 9 + j] = C_phi[i, j] if use_sf else 0.0
            ea = np.exp(-alpha * T)
            em = ea if use_man else 0.0
            # M = Phi P (rows), then P = M Phi^T (columns), using the structure of Phi
            for j in range(nx):
                for i in range(3):
                    s = 0.0
                    for l in range(nx):
                        s += Phi[i, l] * P[l, j]
                    M[i, j] = s
                for i in range(3, nx):
                    M[i, j] = em * P[i, j] if 6 <= i < 9 else P[i, j]
                if use_airs:  # the dV row of Phi: dV + T dVd
                    M[12, j] = P[12, j] + T * P[13, j]
            for i in range(nx):
                for j in range(3):
                    s = 0.0
                    for l in range(nx):
                        s += M[i, l] * Phi[j, l]
                    P[i, j] = s
                for j in range(3, nx):
                    P[i, j] = em * M[i, j] if 6 <= j < 9 else M[i, j]
                if use_airs:
                    P[i, 12] = M[i, 12] + T * M[i, 13]
            sd0 = max((2.0 * rr0 + ra0) * ra0, 0.0)
            sd1 = max((2.0 * rr1 + ra1) * ra1, 0.0)
            sd2 = max((2.0 * rr2 + ra2) * ra2, 0.0)
            el = np.exp(-T / sf_tau)
            rr0, rr1, rr2 = (rr0 + ra0) * el, (rr1 + ra1) * el, (rr2 + ra2) * el
            qd = q_arw * T + (sat_sig * sat_s) ** 2
            for i in range(3):
                for j in range(3):
                    s = Cq[i, 0] * sd0 * Cq[j, 0] + Cq[i, 1] * sd1 * Cq[j, 1] + Cq[i, 2] * sd2 * Cq[j, 2]
                    if i == j:
                        s += qd
                    P[i, j] += s
            if use_man:  # the current estimate's term of the maneuver sigma (ekf.predict_covariance)
                sig_max = np.sqrt(sig_max * sig_max + (s_adapt * c0) ** 2)
                sm1 = np.sqrt(sm1 * sm1 + (s_adapt * c1) ** 2)
                sm2 = np.sqrt(sm2 * sm2 + (s_adapt * c2) ** 2)
            em2 = 1.0 - np.exp(-2.0 * alpha * T)
            for i in range(3):
                P[3 + i, 3 + i] += q_brw * T
                P[9 + i, 9 + i] += q_sf * T
                P[14 + i, 14 + i] += q_ba * T
                if use_man:
                    si = sig_max if i == 0 else (sm1 if i == 1 else sm2)
                    P[6 + i, 6 + i] += si * si * em2
            if use_airs:  # white jerk on Vdot (ekf.process_noise)
                qj = sj_max * sj_max * j_tau
                P[12, 12] += qj * T**3 / 3.0
                P[12, 13] += qj * T**2 / 2.0
                P[13, 12] += qj * T**2 / 2.0
                P[13, 13] += qj * T
            for i in range(6, 9):
                si = sig_max if i == 6 else (sm1 if i == 7 else sm2)
                P[i, i] += max(si * si - P[i, i], 0.0)
            for i in range(nx):
                for j in range(i):
                    s = 0.5 * (P[i, j] + P[j, i])
                    P[i, j] = s
                    P[j, i] = s
            if use_man:
                c0, c1, c2 = c0 * ea, c1 * ea, c2 * ea
            else:
                c0 = c1 = c2 = 0.0
            # true-airspeed update (ekf.update_tas)
            if use_airs and have_tas:
                for j in range(_N):
                    H[0, j] = 0.0
                H[0, 12] = 1.0
                H[0, 13] = -((t_now - tas_ts) + tas_lag)
                R[0, 0] = r_tas
                rv[0] = tas_r
                _nis, rej_t = _joseph(P, H, R, rv, 1, gate_t, dx, W, frz_none, nx)
                if not rej_t:
                    (qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot) = _inject(
                        dx, qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot, use_airs, ab)
            have_tas = False
            # accelerometer update (ekf.update_accel)
            if use_acc and sat_s == 0.0 and not bad_f:
                _dcm_into(Cq, qw, qx, qy, qz)
                fm0, fm1, fm2 = _mtv(Cq, dvn0, dvn1, dvn2)
                am0, am1, am2 = _mtv(Cq, dan0, dan1, dan2)
                gb0, gb1, gb2 = _mtv(Cq, 0.0, 0.0, gz)
                rv[0] = fm0 / T - (am0 / T + c0 - gb0 + ab[0])
                rv[1] = fm1 / T - (am1 / T + c1 - gb1 + ab[1])
                rv[2] = fm2 / T - (am2 / T + c2 - gb2 + ab[2])
                for a in range(3):
                    # row a of C_bn [g_n x] with g_n = (0, 0, gz): (C[1, a] gz, -C[0, a] gz, 0)
                    H[a, 0] = Cq[1, a] * gz
                    H[a, 1] = -Cq[0, a] * gz
                    H[a, 2] = 0.0
                    for j in range(3, _N):
                        H[a, j] = 0.0
                    if use_man:
                        H[a, 6 + a] = 1.0
                    H[a, 14 + a] = 1.0
                    if use_airs:  # row a of C_bn (d a_bar / dV, d a_bar / dVd), interval means
                        H[a, 12] = (Cq[0, a] * dav0 + Cq[1, a] * dav1 + Cq[2, a] * dav2) / T
                        H[a, 13] = (Cq[0, a] * dad0 + Cq[1, a] * dad1 + Cq[2, a] * dad2) / T
                    for b in range(3):
                        R[a, b] = r_acc if a == b else 0.0
                    if not use_man:
                        R[a, a] += P[6 + a, 6 + a]
                _nis, rej_f = _joseph(P, H, R, rv, 3, gate_a, dx, W, frz_none, nx)
                if not rej_f:
                    (qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot) = _inject(
                        dx, qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot, use_airs, ab)
                o_rf[k, 0], o_rf[k, 1], o_rf[k, 2] = rv[0], rv[1], rv[2]
            # magnetometer update (ekf.update_mag / update_mag_heading)
            if use_mag and have_mag:
                _dcm_into(Cq, qw, qx, qy, qz)
                mb0, mb1, mb2 = _mtv(Cq, pm0, pm1, pm2)
                nm = np.sqrt(mb0 * mb0 + mb1 * mb1 + mb2 * mb2)
                nn = np.sqrt(mn0 * mn0 + mn1 * mn1 + mn2 * mn2)
                tv = (pend_w * mag_ts) ** 2
                r_m = r_mag + r_mag_t * nn * nn * 2.0 * (1.0 - Cq[2, 2])  # ekf.mag_variance
                if np.isfinite(nm) and abs(nm - nn) <= mtol * nn:
                    p0, p1, p2 = _mtv(Cq, mn0, mn1, mn2)
                    o_rm[k, 0], o_rm[k, 1], o_rm[k, 2] = mb0 - p0, mb1 - p1, mb2 - p2
                    for a in range(3):
                        for j in range(_N):
                            H[a, j] = 0.0
                    if mag_vec:
                        rv[0], rv[1], rv[2] = mb0 - p0, mb1 - p1, mb2 - p2
                        for a in range(3):
                            # row a of -C_bn [m_n x]
                            H[a, 0] = -(Cq[1, a] * mn2 - Cq[2, a] * mn1)
                            H[a, 1] = -(Cq[2, a] * mn0 - Cq[0, a] * mn2)
                            H[a, 2] = -(Cq[0, a] * mn1 - Cq[1, a] * mn0)
                        for a in range(3):
                            _card_frame_row(H, a, Cq)
                            for b in range(3):
                                R[a, b] = (r_m + nn * nn * tv) if a == b else 0.0
                        _nis, rej_m = _joseph(P, H, R, rv, 3, gate_m, dx, W, frz_none, nx)
                    else:
                        mm0, mm1, _mm2 = _mv(Cq, mb0, mb1, mb2)
                        dpsi = np.arctan2(mm1, mm0) - np.arctan2(mn1, mn0)
                        rv[0] = np.arctan2(np.sin(dpsi), np.cos(dpsi))
                        mh2 = mn0 * mn0 + mn1 * mn1
                        H[0, 0] = -mn2 * mn0 / mh2
                        H[0, 1] = -mn2 * mn1 / mh2
                        H[0, 2] = 1.0
                        _card_frame_row(H, 0, Cq)
                        R[0, 0] = r_m / mh2 + r_hfl + tv
                        o_rh[k] = rv[0]
                        _nis, rej_m = _joseph(P, H, R, rv, 1, gate_m, dx, W, frz_head, nx)
                        if rej_m:  # ekf.release_heading_lockout
                            n_rej_head += 1
                            if mlock > 0 and n_rej_head >= mlock:
                                P[2, 2] += rv[0] * rv[0]
                                n_rej_head = 0
                        else:
                            n_rej_head = 0
                    if not rej_m:
                        (qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot) = _inject(
                            dx, qw, qx, qy, qz, b0, b1, b2, c0, c1, c2, s0, s1, s2, V, Vdot, use_airs, ab)
                else:
                    rej_m = True
            P[0, 0], P[0, 1], P[1, 1] = _tilt_floor_2x2(P[0, 0], P[0, 1], P[1, 1], t_floor)
            P[1, 0] = P[0, 1]
            P[2, 2] += max(h_floor - P[2, 2], 0.0)
            have_mag = False
            dvn0 = dvn1 = dvn2 = 0.0
            dan0 = dan1 = dan2 = 0.0
            for i in range(3):
                for j in range(3):
                    C_int[i, j] = 0.0
                    C_phi[i, j] = 0.0
            ra0 = ra1 = ra2 = 0.0
            dav0 = dav1 = dav2 = 0.0
            dad0 = dad1 = dad2 = 0.0
            sj_max = 0.0
            T = 0.0
            sig_max = sm1 = sm2 = 0.0
            sat_s = 0.0
            bad_f = False
            cnt = 0
        o_q[k, 0], o_q[k, 1], o_q[k, 2], o_q[k, 3] = qw, qx, qy, qz
        if use_mis:
            _dcm_into(C0, qw, qx, qy, qz)
        _out_cov(o_P, k, P, C0, use_mis)
        for i in range(3):
            o_sb[k, i] = np.sqrt(P[3 + i, 3 + i])
            o_ss[k, i] = np.sqrt(P[9 + i, 9 + i])
            o_ab[k, i] = ab[i]
            o_sab[k, i] = np.sqrt(P[14 + i, 14 + i])
        o_s[k, 0], o_s[k, 1], o_s[k, 2] = s0, s1, s2
        o_b[k, 0], o_b[k, 1], o_b[k, 2] = b0, b1, b2
        o_a[k, 0], o_a[k, 1], o_a[k, 2] = c0, c1, c2
        o_jf[k] = rej_f
        o_jm[k] = rej_m
        o_sat[k] = sat


def kernel_loop(inp: LoopInputs, st0: EkfState, lat0: float, lon0: float, aid0: np.ndarray, grid: FieldGrid,
                params: np.ndarray) -> LoopOutputs:
    """Run the compiled loop; same arguments (minus the Model, carried in ``params``) as ``numpy_loop``."""
    n = inp.dt.shape[0]
    out = _alloc_outputs(n)
    aid = np.asarray(aid0, float)[:4].copy()
    if params[40] > 0.5:  # airspeed states: their nominal start is the state's (ahrs.ekf.initial_state)
        aid[0], aid[1] = st0.air[0], st0.air[1]
    _loop(np.ascontiguousarray(inp.dt), np.ascontiguousarray(inp.dtheta), np.ascontiguousarray(inp.dv),
          np.ascontiguousarray(inp.bad_gyro), np.ascontiguousarray(inp.bad_accel), np.ascontiguousarray(inp.mag),
          np.ascontiguousarray(inp.tas), np.ascontiguousarray(inp.alt), st0.q_nb.astype(float).copy(),
          st0.bias_b.astype(float).copy(), st0.accel_b.astype(float).copy(), np.asarray(st0.sf_b, float).copy(),
          np.asarray(st0.accel_bias_b, float).copy(), st0.P.astype(float).copy(),
          float(lat0), float(lon0), aid, grid.lat0, grid.dlat, grid.lon0, grid.dlon,
          np.asarray(grid.alts, float), np.ascontiguousarray(grid.B), np.asarray(params, float),
          out.q_nb, out.P_att, out.bias, out.sigma_bias, out.accel, out.innov_accel, out.innov_mag,
          out.innov_heading, out.rejected_accel, out.rejected_mag, out.saturated, out.sf, out.sigma_sf,
          out.accel_bias, out.sigma_accel_bias)
    return out
