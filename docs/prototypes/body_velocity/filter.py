"""Prototype, not part of the product: an air-data-aided INS AHRS (docs/turbulence.md, "A prototype").

The accelerometers are integrated into the inertial velocity (NED), which the air data measure: TAS for its
size, the flow angles as pseudo-measurements of its direction in body axes (sideslip from the side-force
model, angle of attack from the lift model), the barometric altitude through an altitude state; the compass
heading as a consider update that corrects the heading alone.

Error state ``[eps_n (3), dv_n (3), dh, db_b (3), ds_b (3)]``: attitude error (``C_nb_est = exp([eps x])
C_nb``), velocity, altitude, gyro bias and scale-factor errors (true minus estimate).  Error dynamics
``eps' = -w_in x eps + C_nb db + C_nb diag(w) ds``, ``dv' = [f_n x] eps``, ``dh' = -dv_D``; a body-axis
measurement of ``v_b = C_bn v_n`` has the rows ``C_bn [-[v_n x], I]``.  Untuned: the product's tilt and
heading floors and compass variance, but no coherent scale-factor model, no maneuver noise on the velocity,
and white pseudo-measurements decorrelated over ``prm[15]`` seconds.
"""
import numba
import numpy as np

from ahrs import earth
from ahrs.kernel import _density, _field, _gravity
from ahrs.scalar_ops import cross3, dcm_into, mtv, mv, qexp, qmul, qnorm

N = 13
_A, _E2, _OM = earth.A_M, earth.E2, earth.OMEGA_IE


@numba.njit(cache=True)
def upd(P, Hrow, r, R, gate, frz, dx):
    """Scalar Joseph update; frz: states not corrected (Schmidt).  Returns (nis, rejected)."""
    n = P.shape[0]
    PH = np.zeros(n)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += P[i, j] * Hrow[j]
        PH[i] = s
    S = R
    for j in range(n):
        S += Hrow[j] * PH[j]
    nis = r * r / S
    for i in range(n):
        dx[i] = 0.0
    if not nis <= gate:
        return nis, True
    K = PH / S
    for i in range(n):
        if frz[i]:
            K[i] = 0.0
    # Joseph: P = (I - K H) P (I - K H)^T + K R K^T
    IKH = np.eye(n)
    for i in range(n):
        for j in range(n):
            IKH[i, j] -= K[i] * Hrow[j]
    A = IKH @ P @ IKH.T
    for i in range(n):
        for j in range(n):
            P[i, j] = 0.5 * (A[i, j] + A[j, i]) + K[i] * R * K[j]
    for i in range(n):
        dx[i] = K[i] * r
    return nis, False


@numba.njit(cache=True)
def _apply(dx, qw, qx, qy, qz, vn0, vn1, vn2, h, b0, b1, b2, s0, s1, s2):
    """The correction: ``q <- exp(-eps) q``, the other states plus their errors (true minus estimate)."""
    a_, b_, c_, d_ = qexp(-dx[0], -dx[1], -dx[2])
    t0, t1, t2, t3 = qmul(a_, b_, c_, d_, qw, qx, qy, qz)
    qw, qx, qy, qz = qnorm(t0, t1, t2, t3)
    return (qw, qx, qy, qz, vn0 + dx[3], vn1 + dx[4], vn2 + dx[5], h + dx[6], b0 + dx[7], b1 + dx[8],
            b2 + dx[9], s0 + dx[10], s1 + dx[11], s2 + dx[12])


@numba.njit(cache=True)
def run(dts, dth, dvs, mags, tass, alts, q0, P0, v0n, h0, lat, lon, g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B,
        prm, o_q, o_P, o_rej):
    n = dts.shape[0]
    dec = int(prm[0])
    q_arw, q_acc, q_brw = prm[1], prm[2], prm[3]
    sig_beta, sig_alpha, r_tas, tas_lag, r_alt, alt_lag = prm[4], prm[5], prm[6], prm[7], prm[8], prm[9]
    k_a, a0, tau_f, r_mag, r_hfl, pm_dt = prm[10], prm[11], prm[12], prm[13], prm[14], prm[15]
    gate1, mag_ts, use_bias = prm[16], prm[17], prm[18] > 0.5
    P = P0.copy()
    qw, qx, qy, qz = q0[0], q0[1], q0[2], q0[3]
    vn0, vn1, vn2 = v0n[0], v0n[1], v0n[2]
    h = h0
    b0 = b1 = b2 = 0.0
    s0 = s1 = s2 = 0.0
    Cphi = np.zeros((3, 3))
    qsf = 0.0
    C = np.empty((3, 3))
    Cint = np.zeros((3, 3))
    Fint = np.zeros(3)  # integral of f_n dt over the interval
    T = 0.0
    cnt = 0
    tas_r_have = False
    tas_v = 0.0
    alt_have = False
    alt_v = 0.0
    mag_have = False
    pm0 = pm1 = pm2 = 0.0
    pend_w = 0.0
    fl2 = dvs[1, 2] / dts[1]
    fl1 = dvs[1, 1] / dts[1]
    ad0 = ad1 = ad2 = 0.0  # last body acceleration (for the TAS lag)
    H = np.zeros(N)
    dx = np.zeros(N)
    frz_none = np.zeros(N, np.bool_)
    frz_head = np.zeros(N, np.bool_)
    for i in range(N):  # the compass corrects the heading alone (and eps_D's correlates: none here)
        frz_head[i] = i != 2
    Phi = np.eye(N)
    Qd = np.zeros((N, N))
    for k in range(n):
        dt = dts[k]
        if k > 0:
            dcm_into(C, qw, qx, qy, qz)
            sl, cl = np.sin(lat), np.cos(lat)
            d = 1.0 - _E2 * sl * sl
            r_e = _A / np.sqrt(d)
            r_n = _A * (1.0 - _E2) / d ** 1.5
            wie0, wie2 = _OM * cl, -_OM * sl
            wen0 = vn1 / (r_e + h)
            wen1 = -vn0 / (r_n + h)
            wen2 = -vn1 * np.tan(lat) / (r_e + h)
            wi0, wi1, wi2 = wie0 + wen0, wen1, wie2 + wen2
            e0 = (dth[k, 0] - b0 * dt) / (1.0 + s0)
            e1 = (dth[k, 1] - b1 * dt) / (1.0 + s1)
            e2 = (dth[k, 2] - b2 * dt) / (1.0 + s2)
            f0, f1, f2 = dvs[k, 0] / dt, dvs[k, 1] / dt, dvs[k, 2] / dt
            g = 1.0 - np.exp(-dt / tau_f)
            fl2 += (f2 - fl2) * g
            fl1 += (f1 - fl1) * g
            # velocity (NED): v' = C f + g - (2 w_ie + w_en) x v, with the attitude at the sample's start
            fn0, fn1, fn2 = mv(C, f0, f1, f2)
            gz = _gravity(lat, h)
            c0, c1, c2 = cross3(2.0 * wie0 + wen0, wen1, 2.0 * wie2 + wen2, vn0, vn1, vn2)
            an0, an1, an2 = fn0 - c0, fn1 - c1, fn2 + gz - c2
            vn0 += an0 * dt
            vn1 += an1 * dt
            vn2 += an2 * dt
            ad0, ad1, ad2 = mtv(C, an0, an1, an2)
            h -= vn2 * dt
            lat += vn0 / (r_n + h) * dt
            lon += vn1 / ((r_e + h) * np.cos(lat)) * dt
            # attitude
            a_, b_, c_, d_ = qexp(e0, e1, e2)
            t0, t1, t2, t3 = qmul(qw, qx, qy, qz, a_, b_, c_, d_)
            a_, b_, c_, d_ = qexp(-wi0 * dt, -wi1 * dt, -wi2 * dt)
            t0, t1, t2, t3 = qmul(a_, b_, c_, d_, t0, t1, t2, t3)
            qw, qx, qy, qz = qnorm(t0, t1, t2, t3)
            for i in range(3):
                for j in range(3):
                    Cint[i, j] += C[i, j] * dt
                Cphi[i, 0] += C[i, 0] * e0
                Cphi[i, 1] += C[i, 1] * e1
                Cphi[i, 2] += C[i, 2] * e2
            qsf += (prm[20] * e0) ** 2 + (prm[20] * e1) ** 2 + (prm[20] * e2) ** 2
            Fint[0] += fn0 * dt
            Fint[1] += fn1 * dt
            Fint[2] += fn2 * dt
            T += dt
            cnt += 1
            pend_w = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2) / dt
        if np.isfinite(tass[k]):
            tas_v = tass[k]
            tas_r_have = True
        if np.isfinite(alts[k]):
            alt_v = alts[k]
            alt_have = True
        if np.isfinite(mags[k, 0]):
            dcm_into(C, qw, qx, qy, qz)
            pm0, pm1, pm2 = mv(C, mags[k, 0], mags[k, 1], mags[k, 2])
            mag_have = True
        if (cnt >= dec or k == n - 1) and T > 0.0:
            # ---- covariance prediction: eps' = -w_in x eps - C db ; dv' = [f_n x] eps ; dh' = -dv_D
            for i in range(N):
                for j in range(N):
                    Phi[i, j] = 1.0 if i == j else 0.0
                    Qd[i, j] = 0.0
            Phi[0, 1], Phi[0, 2] = wi2 * T, -wi1 * T
            Phi[1, 0], Phi[1, 2] = -wi2 * T, wi0 * T
            Phi[2, 0], Phi[2, 1] = wi1 * T, -wi0 * T
            # [F x] with F = integral of f_n
            Phi[3, 1], Phi[3, 2] = -Fint[2], Fint[1]
            Phi[4, 0], Phi[4, 2] = Fint[2], -Fint[0]
            Phi[5, 0], Phi[5, 1] = -Fint[1], Fint[0]
            Phi[6, 5] = -T
            if use_bias:
                for i in range(3):
                    for j in range(3):
                        Phi[i, 7 + j] = Cint[i, j]
                        Phi[i, 10 + j] = Cphi[i, j]
            for i in range(3):
                Qd[i, i] = q_arw * T
                Qd[3 + i, 3 + i] = q_acc * T
                Qd[7 + i, 7 + i] = q_brw * T if use_bias else 0.0
                Qd[10 + i, 10 + i] = prm[21] * T if use_bias else 0.0
                Qd[i, i] += qsf / 3.0
            P[:, :] = Phi @ P @ Phi.T + Qd
            dcm_into(C, qw, qx, qy, qz)
            # body velocity and its Jacobian rows: dv_b = C^T (-[v x] eps + dv)
            vb0, vb1, vb2 = mtv(C, vn0, vn1, vn2)
            V = np.sqrt(vb0 * vb0 + vb1 * vb1 + vb2 * vb2)
            # M = C^T [-[v x], I]: row a: -C[:,a]^T [v x] , C[:,a]^T
            # -[v x] eps = eps x v ; C[:,a]^T (eps x v) = eps . (v x C[:,a])
            for src in range(4):
                # 0: TAS, 1: sideslip pseudo, 2: alpha pseudo, 3: baro
                if src == 0 and not tas_r_have:
                    continue
                if src == 3 and not alt_have:
                    continue
                for j in range(N):
                    H[j] = 0.0
                if src == 3:
                    H[6] = 1.0
                    H[5] = -alt_lag
                    r = alt_v - (h - vn2 * alt_lag)
                    R = r_alt
                else:
                    dcm_into(C, qw, qx, qy, qz)
                    vb0, vb1, vb2 = mtv(C, vn0, vn1, vn2)
                    V = np.sqrt(vb0 * vb0 + vb1 * vb1 + vb2 * vb2)
                    if src == 0:
                        w0, w1, w2 = vb0 / V, vb1 / V, vb2 / V
                        u0, u1, u2 = mv(C, w0, w1, w2)  # the flow direction in NED
                        Vd = w0 * ad0 + w1 * ad1 + w2 * ad2
                        r = tas_v - (V - Vd * tas_lag)
                        R = r_tas
                    elif src == 1:
                        u0, u1, u2 = C[0, 1], C[1, 1], C[2, 1]
                        qb = 0.5 * _density(h) * V * V
                        be = min(max(prm[19] * fl1 / qb, -0.175), 0.175)
                        r = V * np.sin(be) - vb1
                        R = (V * sig_beta) ** 2 * pm_dt / T if pm_dt > T else (V * sig_beta) ** 2
                    else:
                        u0, u1, u2 = C[0, 2], C[1, 2], C[2, 2]
                        qb = 0.5 * _density(h) * V * V
                        al = a0 + k_a * (-fl2) / qb
                        al = min(max(al, -0.35), 0.35)
                        r = V * np.sin(al) - vb2
                        R = (V * sig_alpha) ** 2 * pm_dt / T if pm_dt > T else (V * sig_alpha) ** 2
                    x0, x1, x2 = cross3(vn0, vn1, vn2, u0, u1, u2)
                    H[0], H[1], H[2] = x0, x1, x2
                    H[3], H[4], H[5] = u0, u1, u2
                nis, rej = upd(P, H, r, R, gate1, frz_none, dx)
                if src == 0:
                    o_rej[k] = rej
                if not rej:
                    qw, qx, qy, qz, vn0, vn1, vn2, h, b0, b1, b2, s0, s1, s2 = _apply(
                        dx, qw, qx, qy, qz, vn0, vn1, vn2, h, b0, b1, b2, s0, s1, s2)
            tas_r_have = False
            alt_have = False
            # heading (consider: the tilt is not corrected)
            if mag_have:
                mn0, mn1, mn2 = _field(g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, lat, lon, h)
                dcm_into(C, qw, qx, qy, qz)
                # pm is the sample rotated to NED with the attitude of its time: compare horizontal directions
                dpsi = np.arctan2(pm1, pm0) - np.arctan2(mn1, mn0)
                r = np.arctan2(np.sin(dpsi), np.cos(dpsi))
                mh2 = mn0 * mn0 + mn1 * mn1
                for j in range(N):
                    H[j] = 0.0
                H[0] = -mn2 * mn0 / mh2
                H[1] = -mn2 * mn1 / mh2
                H[2] = 1.0
                tv = (pend_w * mag_ts) ** 2
                nn2 = mn0 * mn0 + mn1 * mn1 + mn2 * mn2  # the product's ekf.mag_variance: grows with the tilt
                R = (r_mag + prm[22] * nn2 * 2.0 * (1.0 - C[2, 2])) / mh2 + r_hfl + tv
                nis, rej = upd(P, H, r, R, gate1, frz_head, dx)
                if not rej:
                    qw, qx, qy, qz, vn0, vn1, vn2, h, b0, b1, b2, s0, s1, s2 = _apply(
                        dx, qw, qx, qy, qz, vn0, vn1, vn2, h, b0, b1, b2, s0, s1, s2)
                mag_have = False
            # the product's consider floors: accelerometer bias on the tilt, swing residual on the heading
            P[0, 0] += max(prm[23] - P[0, 0], 0.0)
            P[1, 1] += max(prm[23] - P[1, 1], 0.0)
            P[2, 2] += max(prm[24] - P[2, 2], 0.0)
            for i in range(3):
                for j in range(3):
                    Cint[i, j] = 0.0
                Fint[i] = 0.0
                for j in range(3):
                    Cphi[i, j] = 0.0
            qsf = 0.0
            T = 0.0
            cnt = 0
        o_q[k, 0], o_q[k, 1], o_q[k, 2], o_q[k, 3] = qw, qx, qy, qz
        for i in range(3):
            for j in range(3):
                o_P[k, i, j] = P[i, j]
