"""The compiled air-data INS loop: a numba transcription of :func:`ahrs.ins_loop.numpy_ins_loop`.

Same model, step order and parameter vector (:func:`ahrs.ins_loop.ins_params`); the numpy reference built
from the step functions of :mod:`ahrs.ins` is the specification, and ``tests/test_ins.py`` holds the two
equal to 1e-9.  As in :mod:`ahrs.kernel` the strapdown works on scalars and the covariance algebra in place
on work arrays allocated once per run; the updates are scalar, so the gain needs one division, no solve.
"""

from __future__ import annotations

import numba
import numpy as np

from ahrs import earth
from ahrs.ins import MIN_TAS_UPDATE, InsState
from ahrs.ins_loop import (
    Q_A0,
    Q_ALTLAG,
    Q_BADA,
    Q_CON,
    Q_DEC,
    Q_FCORR,
    Q_FLOWMIN,
    Q_FTAU,
    Q_GATE,
    Q_GATEM,
    Q_GTAU,
    Q_GVAR,
    Q_HFLOOR,
    Q_KA,
    Q_KB,
    Q_MAGLAG,
    Q_MAGTS,
    Q_MLOCK,
    Q_MTOL,
    Q_NCORR,
    Q_PREF,
    Q_QARW,
    Q_QBA,
    Q_QBRW,
    Q_QSF,
    Q_RALT,
    Q_RANGE,
    Q_RHFL,
    Q_RMAG,
    Q_RMAGT,
    Q_ROT,
    Q_RTAS,
    Q_SA,
    Q_SAR,
    Q_SATR,
    Q_SATS,
    Q_SAW,
    Q_SB,
    Q_SBR,
    Q_SBW,
    Q_SF,
    Q_SFNL,
    Q_SFTAU,
    Q_SVEL,
    Q_SVREL,
    Q_TASLAG,
    Q_TAUF,
    Q_TFLOOR,
    first_good_accel_row,
)
from ahrs.kernel import _density, _field, _gravity
from ahrs.run import FieldGrid, LoopInputs, LoopOutputs, _alloc_outputs
from ahrs.scalar_ops import attitude_reset, attitude_step, cross3, dcm_into, mtv, mv, qexp, qmul, qnorm, tilt_floor_2x2

_N = 24
_A, _E2, _OM, _G0 = earth.A_M, earth.E2, earth.OMEGA_IE, earth.G0
_MIN_TAS = MIN_TAS_UPDATE


@numba.njit(cache=True)
def _update(P, H, r, R, gate, c_lo, c_hi, dx, PH, IKH, A):
    """Scalar gated Joseph update of ``P`` in place (:func:`ahrs.ins.joseph_update`); it corrects the states
    ``[c_lo, c_hi)``, the others are considered.  Writes ``dx``; returns (nis, rejected).

    The Joseph form ``(I - K H) P (I - K H)^T + K R K^T`` expanded for a scalar measurement with ``h = P H^T``
    and ``S = H P H^T + R``: ``P - K h^T - h K^T + S K K^T``, the same expression for any gain (the consider
    update's masked one included), in O(n^2) instead of the matrix products' O(n^3).  ``IKH`` and ``A`` are
    unused (kept for the signature)."""
    for i in range(_N):
        s = 0.0
        for j in range(_N):
            s += P[i, j] * H[j]
        PH[i] = s
    S = 0.0
    for j in range(_N):
        S += H[j] * PH[j]
    S += R
    nis = r * r / S
    for i in range(_N):
        dx[i] = 0.0
    if not nis <= gate:
        return nis, True
    for i in range(_N):
        dx[i] = PH[i] / S if c_lo <= i < c_hi else 0.0  # the gain, then the correction
    for i in range(_N):
        for j in range(i + 1):
            s = P[i, j] - dx[i] * PH[j] - PH[i] * dx[j] + S * dx[i] * dx[j]
            P[i, j] = s
            P[j, i] = s
    for i in range(_N):
        dx[i] *= r
    return nis, False


@numba.njit(cache=True, inline="always")
def _inject(dx, qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, g0, g1, g2, hl, Vl, m0, m1, m2, a0, a1, a2,
            ca, cb):
    """:func:`ahrs.ins.apply_correction` on the kernel's scalars (the lagged altitude and airspeed included)."""
    qw, qx, qy, qz = attitude_reset(qw, qx, qy, qz, dx[0], dx[1], dx[2])
    va0, va1, va2 = v0 - g0, v1 - g1, v2 - g2
    nv = np.sqrt(va0 * va0 + va1 * va1 + va2 * va2)
    dV = (va0 * (dx[3] - dx[13]) + va1 * (dx[4] - dx[14]) + va2 * (dx[5] - dx[15])) / nv if nv > 0.0 else 0.0
    return (qw, qx, qy, qz, v0 + dx[3], v1 + dx[4], v2 + dx[5], h + dx[6], b0 + dx[7], b1 + dx[8], b2 + dx[9],
            s0 + dx[10], s1 + dx[11], s2 + dx[12], g0 + dx[13], g1 + dx[14], g2 + dx[15], hl + dx[6], Vl + dV,
            m0 + dx[21], m1 + dx[22], m2 + dx[23], a0 + dx[16], a1 + dx[17], a2 + dx[18], ca + dx[19], cb + dx[20])


@numba.njit(cache=True)
def _loop(dts, dtheta, dvs, bad_gyro, bad_accel, mags, tass, alts, q_in, v_in, h, lat, lon, b_in, s_in, w_in, hl, Vl,
          m_in, a_in, c_in, k1, P,
          g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, prm, o_q, o_P, o_b, o_sb, o_sf, o_ssf, o_rh, o_jm, o_sat,
          o_nis, o_jair, o_ab, o_sab):
    n = dts.shape[0]
    dec, con, rotc = int(prm[Q_DEC]), prm[Q_CON], prm[Q_ROT]
    mag_lag, mag_ts = int(prm[Q_MAGLAG]), prm[Q_MAGTS]
    sat_rate = prm[Q_SATR]
    nc = int(prm[Q_NCORR])
    qw, qx, qy, qz = q_in[0], q_in[1], q_in[2], q_in[3]
    v0, v1, v2 = v_in[0], v_in[1], v_in[2]
    b0, b1, b2 = b_in[0], b_in[1], b_in[2]
    s0, s1, s2 = s_in[0], s_in[1], s_in[2]
    gu0, gu1, gu2 = w_in[0], w_in[1], w_in[2]
    mi0, mi1, mi2 = m_in[0], m_in[1], m_in[2]
    ab0, ab1, ab2 = a_in[0], a_in[1], a_in[2]
    ca, cb = c_in[0], c_in[1]
    C = np.empty((3, 3))
    Cint = np.zeros((3, 3))
    Cphi = np.zeros((3, 3))
    Fint = np.zeros(3)
    rot = np.zeros(3)
    run = np.zeros(3)
    Phi = np.eye(_N)
    PP = np.zeros((_N, _N))
    H = np.zeros(_N)
    dx = np.zeros(_N)
    PH = np.zeros(_N)
    IKH = np.zeros((_N, _N))
    A = np.zeros((_N, _N))
    nhist = mag_lag + 1  # the attitude ring buffer: the magnetometer's latency in IMU samples, and this one
    hist = np.empty((nhist, 4))
    for i in range(nhist):
        hist[i, 0], hist[i, 1], hist[i, 2], hist[i, 3] = qw, qx, qy, qz
    T = tsat = tbad = pmax = amax = 0.0
    cnt = 0
    pw0 = pw1 = pw2 = 0.0
    pd0 = pd1 = pd2 = 0.0
    fp0, fp1, fp2 = dvs[k1, 0] / dts[k1], dvs[k1, 1] / dts[k1], dvs[k1, 2] / dts[k1]
    fl0, fl1, fl2 = fp0, fp1, fp2
    have_tas = have_alt = have_mag = False
    tas_r = alt_r = 0.0
    pm0 = pm1 = pm2 = 0.0
    pend_w = 0.0
    n_rej_head = 0
    wi0 = wi1 = wi2 = 0.0
    for k in range(n):
        rh = np.nan
        rej_m = False
        sat = False
        if k > 0:
            dt = dts[k]
            if bad_gyro[k]:
                r0, r1, r2 = (pw0 * (1.0 + s0) + b0) * dt, (pw1 * (1.0 + s1) + b1) * dt, (pw2 * (1.0 + s2) + b2) * dt
                sat = True
            else:
                r0, r1, r2 = dtheta[k, 0], dtheta[k, 1], dtheta[k, 2]
                sat = abs(r0) > sat_rate * dt or abs(r1) > sat_rate * dt or abs(r2) > sat_rate * dt
            bad_f = bad_accel[k]
            if bad_f:
                u0, u1, u2 = fp0 * dt, fp1 * dt, fp2 * dt
            else:
                u0, u1, u2 = dvs[k, 0], dvs[k, 1], dvs[k, 2]
            # strapdown (ahrs.ins.propagate)
            dcm_into(C, qw, qx, qy, qz)
            sl, cl = np.sin(lat), np.cos(lat)
            d = 1.0 - _E2 * sl * sl
            r_e = _A / np.sqrt(d)
            r_n = _A * (1.0 - _E2) / d**1.5
            we0, we2 = _OM * cl, -_OM * sl
            wn0, wn1, wn2 = v1 / (r_e + h), -v0 / (r_n + h), -v1 * np.tan(lat) / (r_e + h)
            wi0, wi1, wi2 = we0 + wn0, wn1, we2 + wn2
            e0, e1, e2 = (r0 - b0 * dt) / (1.0 + s0), (r1 - b1 * dt) / (1.0 + s1), (r2 - b2 * dt) / (1.0 + s2)
            c0, c1, c2 = cross3(pd0, pd1, pd2, e0, e1, e2)
            ph0, ph1, ph2 = e0 + con * c0, e1 + con * c1, e2 + con * c2
            uc0, uc1, uc2 = u0 - ab0 * dt, u1 - ab1 * dt, u2 - ab2 * dt  # accelerometer bias removed
            c0, c1, c2 = cross3(e0, e1, e2, uc0, uc1, uc2)
            fn0, fn1, fn2 = mv(C, uc0 + rotc * c0, uc1 + rotc * c1, uc2 + rotc * c2)
            fn0, fn1, fn2 = fn0 / dt, fn1 / dt, fn2 / dt
            g = _gravity(lat, h)
            c0, c1, c2 = cross3(2.0 * we0 + wn0, wn1, 2.0 * we2 + wn2, v0, v1, v2)
            an0, an1, an2 = fn0 - c0, fn1 - c1, fn2 + g - c2
            vo0, vo1, vo2, ho = v0, v1, v2, h
            v0, v1, v2 = v0 + an0 * dt, v1 + an1 * dt, v2 + an2 * dt
            h = ho - vo2 * dt
            lat = lat + vo0 / (r_n + ho) * dt
            lon = lon + vo1 / ((r_e + ho) * np.cos(lat)) * dt
            qw, qx, qy, qz = attitude_step(qw, qx, qy, qz, ph0, ph1, ph2, wi0 * dt, wi1 * dt, wi2 * dt)
            w0, w1, w2 = e0 / dt, e1 / dt, e2 / dt
            if k == 1:
                pw0, pw1, pw2 = w0, w1, w2
            gl = 1.0 - np.exp(-dt / prm[Q_TAUF])
            fb0, fb1, fb2 = u0 / dt, u1 / dt, u2 / dt
            fl0, fl1, fl2 = fl0 + (fb0 - fl0) * gl, fl1 + (fb1 - fl1) * gl, fl2 + (fb2 - fl2) * gl
            # the air-data lags on the nominal (ahrs.ins.advance_lags); residuals at their sample's time
            if prm[Q_ALTLAG] > 0.0:
                hl = hl + (h - hl) * (1.0 - np.exp(-dt / prm[Q_ALTLAG]))
            else:
                hl = h
            V = np.sqrt((v0 - gu0) ** 2 + (v1 - gu1) ** 2 + (v2 - gu2) ** 2)
            if prm[Q_TASLAG] > 0.0:
                Vl = Vl + (V - Vl) * (1.0 - np.exp(-dt / prm[Q_TASLAG]))
            else:
                Vl = V
            if np.isfinite(tass[k]):
                tas_r = tass[k] - Vl
                have_tas = True
            if np.isfinite(alts[k]):
                alt_r = alts[k] - hl
                have_alt = True
            # interval integrals
            T += dt
            for i in range(3):
                for j in range(3):
                    Cint[i, j] += C[i, j] * dt
                Cphi[i, 0] += C[i, 0] * ph0
                Cphi[i, 1] += C[i, 1] * ph1
                Cphi[i, 2] += C[i, 2] * ph2
            Fint[0] += fn0 * dt
            Fint[1] += fn1 * dt
            Fint[2] += fn2 * dt
            sfa, sfn, rr = prm[Q_SF], prm[Q_SFNL], prm[Q_RANGE]
            rot[0] += ph0 * np.sqrt(sfa * sfa + (sfn * abs(w0) / rr) ** 2)
            rot[1] += ph1 * np.sqrt(sfa * sfa + (sfn * abs(w1) / rr) ** 2)
            rot[2] += ph2 * np.sqrt(sfa * sfa + (sfn * abs(w2) / rr) ** 2)
            if sat:
                tsat += dt
            if bad_f:
                tbad += dt
            pmax = max(pmax, abs(w0))
            amax = max(amax, abs(np.sqrt(u0 * u0 + u1 * u1 + u2 * u2) / dt - _G0))
            hk = k % nhist
            hist[hk, 0], hist[hk, 1], hist[hk, 2], hist[hk, 3] = qw, qx, qy, qz
            if np.isfinite(mags[k, 0]) and np.isfinite(mags[k, 1]) and np.isfinite(mags[k, 2]):
                hx = (k - mag_lag) % nhist
                dcm_into(C, hist[hx, 0], hist[hx, 1], hist[hx, 2], hist[hx, 3])
                pm0, pm1, pm2 = mv(C, mags[k, 0], mags[k, 1], mags[k, 2])
                pend_w = np.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
                have_mag = True
            pd0, pd1, pd2 = e0, e1, e2
            pw0, pw1, pw2 = w0, w1, w2
            if not bad_f:
                fp0, fp1, fp2 = fb0, fb1, fb2
            cnt += 1
            if cnt >= dec or k == n - 1:
                # ---- covariance prediction (ahrs.ins.transition, process_noise)
                for i in range(_N):
                    for j in range(_N):
                        Phi[i, j] = 1.0 if i == j else 0.0
                Phi[0, 1], Phi[0, 2] = wi2 * T, -wi1 * T
                Phi[1, 0], Phi[1, 2] = -wi2 * T, wi0 * T
                Phi[2, 0], Phi[2, 1] = wi1 * T, -wi0 * T
                for i in range(3):
                    for j in range(3):
                        Phi[i, 7 + j] = Cint[i, j]
                        Phi[i, 10 + j] = Cphi[i, j]
                # Coriolis on the velocity error: -[(2 w_ie + w_en) x] T (ahrs.ins.transition)
                Phi[3, 4], Phi[3, 5] = (wi2 + we2) * T, -wi1 * T
                Phi[4, 3], Phi[4, 5] = -(wi2 + we2) * T, (wi0 + we0) * T
                Phi[5, 3], Phi[5, 4] = wi1 * T, -(wi0 + we0) * T
                Phi[3, 1], Phi[3, 2] = -Fint[2], Fint[1]
                Phi[4, 0], Phi[4, 2] = Fint[2], -Fint[0]
                Phi[5, 0], Phi[5, 1] = -Fint[1], Fint[0]
                Phi[6, 5] = -T
                for j in range(3):  # second order: 0.5 [F x] C_int, 0.5 [F x] C_phi, -T/2 ([F x] eps)_D
                    Phi[3 + 0, 7 + j] = 0.5 * (-Fint[2] * Cint[1, j] + Fint[1] * Cint[2, j])
                    Phi[3 + 1, 7 + j] = 0.5 * (Fint[2] * Cint[0, j] - Fint[0] * Cint[2, j])
                    Phi[3 + 2, 7 + j] = 0.5 * (-Fint[1] * Cint[0, j] + Fint[0] * Cint[1, j])
                    Phi[3 + 0, 10 + j] = 0.5 * (-Fint[2] * Cphi[1, j] + Fint[1] * Cphi[2, j])
                    Phi[3 + 1, 10 + j] = 0.5 * (Fint[2] * Cphi[0, j] - Fint[0] * Cphi[2, j])
                    Phi[3 + 2, 10 + j] = 0.5 * (-Fint[1] * Cphi[0, j] + Fint[0] * Cphi[1, j])
                Phi[6, 0], Phi[6, 1] = -0.5 * T * Phi[5, 0], -0.5 * T * Phi[5, 1]
                for i in range(3):  # the accelerometer bias: -C_int on the velocity, T/2 C_int[2] on h
                    for j in range(3):
                        Phi[3 + i, 16 + j] = -Cint[i, j]
                for j in range(3):
                    Phi[6, 16 + j] = 0.5 * T * Cint[2, j]
                eg = np.exp(-T / prm[Q_GTAU])
                Phi[13, 13] = Phi[14, 14] = Phi[15, 15] = eg
                ef = np.exp(-T / prm[Q_FTAU])
                Phi[19, 19] = Phi[20, 20] = ef
                for i in range(_N):
                    for j in range(_N):
                        s = 0.0
                        for l in range(_N):
                            s += Phi[i, l] * P[l, j]
                        PP[i, j] = s
                for i in range(_N):
                    for j in range(_N):
                        s = 0.0
                        for l in range(_N):
                            s += PP[i, l] * Phi[j, l]
                        A[i, j] = s
                dcm_into(C, qw, qx, qy, qz)
                q0 = prm[Q_QARW] * T + (prm[Q_SATS] * tsat) ** 2
                sf0 = max((2.0 * run[0] + rot[0]) * rot[0], 0.0)
                sf1 = max((2.0 * run[1] + rot[1]) * rot[1], 0.0)
                sf2 = max((2.0 * run[2] + rot[2]) * rot[2], 0.0)
                for i in range(3):
                    for j in range(3):
                        A[i, j] += C[i, 0] * sf0 * C[j, 0] + C[i, 1] * sf1 * C[j, 1] + C[i, 2] * sf2 * C[j, 2]
                    A[i, i] += q0
                    A[3 + i, 3 + i] += (prm[Q_SVEL] + prm[Q_SVREL] * amax) ** 2 * T + (prm[Q_BADA] * tbad) ** 2
                    A[7 + i, 7 + i] += prm[Q_QBRW] * T
                    A[10 + i, 10 + i] += prm[Q_QSF] * T
                    A[13 + i, 13 + i] += prm[Q_GVAR] * (1.0 - np.exp(-2.0 * T / prm[Q_GTAU]))
                    A[16 + i, 16 + i] += prm[Q_QBA] * T
                gr = 1.0 - np.exp(-pmax / prm[Q_PREF])  # ahrs.ins.flow_sigmas
                sa, sb = prm[Q_SA] + prm[Q_SAR] * gr, prm[Q_SB] + prm[Q_SBR] * gr
                A[19, 19] += sa * sa * (1.0 - ef * ef)
                A[20, 20] += sb * sb * (1.0 - ef * ef)
                for i in range(_N):
                    for j in range(_N):
                        P[i, j] = 0.5 * (A[i, j] + A[j, i])
                P[19, 19] += max(sa * sa - P[19, 19], 0.0)
                P[20, 20] += max(sb * sb - P[20, 20], 0.0)
                ca, cb = ca * ef, cb * ef
                gu0, gu1, gu2 = gu0 * eg, gu1 * eg, gu2 * eg
                lk = np.exp(-T / prm[Q_SFTAU])
                for i in range(3):
                    run[i] = (run[i] + rot[i]) * lk
                # ---- TAS
                va0, va1, va2 = v0 - gu0, v1 - gu1, v2 - gu2
                V = np.sqrt(va0 * va0 + va1 * va1 + va2 * va2)
                if have_tas and V > _MIN_TAS:
                    for j in range(_N):
                        H[j] = 0.0
                    H[3], H[4], H[5] = va0 / V, va1 / V, va2 / V
                    H[13], H[14], H[15] = -H[3], -H[4], -H[5]
                    nis, rej = _update(P, H, tas_r, prm[Q_RTAS], prm[Q_GATE], 0, nc, dx, PH, IKH, A)
                    o_nis[k, 0], o_jair[k, 0] = nis, rej
                    if not rej:
                        (qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl, mi0, mi1,
                         mi2, ab0, ab1, ab2, ca, cb) = _inject(
                            dx, qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl,
                            mi0, mi1, mi2,
                            ab0, ab1, ab2, ca, cb)
                have_tas = False
                # ---- flow angles (ahrs.ins.update_flow): sideslip, then angle of attack
                if np.sqrt((v0 - gu0) ** 2 + (v1 - gu1) ** 2 + (v2 - gu2) ** 2) > prm[Q_FLOWMIN]:
                    cr = max(prm[Q_FCORR] / T, 1.0)  # ahrs.ins.flow_variances
                    var_a = prm[Q_SAW] ** 2 * cr
                    var_b = prm[Q_SBW] ** 2 * cr
                    for ax in range(2):
                        dcm_into(C, qw, qx, qy, qz)
                        va0, va1, va2 = v0 - gu0, v1 - gu1, v2 - gu2
                        vi0, vi1, vi2 = mtv(C, va0, va1, va2)  # IMU axes; the airframe's (ahrs.ins.body_air_velocity)
                        c0, c1, c2 = cross3(vi0, vi1, vi2, mi0, mi1, mi2)
                        vb0, vb1, vb2 = vi0 + c0, vi1 + c1, vi2 + c2
                        V = np.sqrt(vb0 * vb0 + vb1 * vb1 + vb2 * vb2)
                        qb = 0.5 * _density(h) * V * V
                        am = min(max(prm[Q_A0] + prm[Q_KA] * (-fl2) / qb, -0.35), 0.35)
                        bm = min(max(prm[Q_KB] * fl1 / qb, -0.175), 0.175)
                        vxz2 = vb0 * vb0 + vb2 * vb2
                        if ax == 0:
                            ang = np.arcsin(min(max(vb1 / V, -1.0), 1.0))
                            res = bm - (ang + cb)
                            sq = np.sqrt(vxz2)
                            g0 = (0.0 - vb1 * vb0 / (V * V)) / sq
                            g1 = (1.0 - vb1 * vb1 / (V * V)) / sq
                            g2 = (0.0 - vb1 * vb2 / (V * V)) / sq
                            Rv = var_b
                        else:
                            ang = np.arctan2(vb2, vb0)
                            res = am - (ang + ca)
                            g0, g1, g2 = -vb2 / vxz2, 0.0, vb0 / vxz2
                            Rv = var_a
                        # H = g^T C_bn [-[v_a x], I, -I]: velocity C g, attitude v_a x (C g), gust -C g
                        c0, c1, c2 = cross3(mi0, mi1, mi2, g0, g1, g2)  # (I - [delta x])^T g = g + delta x g
                        cg0, cg1, cg2 = mv(C, g0 + c0, g1 + c1, g2 + c2)
                        x0, x1, x2 = cross3(va0, va1, va2, cg0, cg1, cg2)
                        for j in range(_N):
                            H[j] = 0.0
                        H[0], H[1], H[2] = x0, x1, x2
                        H[3], H[4], H[5] = cg0, cg1, cg2
                        H[13], H[14], H[15] = -cg0, -cg1, -cg2
                        H[21], H[22], H[23] = cross3(g0, g1, g2, vi0, vi1, vi2)  # g^T [v_imu x]
                        H[20 if ax == 0 else 19] = 1.0  # the model-error state
                        nis, rej = _update(P, H, res, Rv, prm[Q_GATE], 0, nc, dx, PH, IKH, A)
                        o_nis[k, 1 + ax], o_jair[k, 1 + ax] = nis, rej
                        if not rej:
                            (qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl, mi0, mi1,
                             mi2, ab0, ab1, ab2, ca, cb) = _inject(
                                dx, qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl,
                                mi0, mi1, mi2,
                                ab0, ab1, ab2, ca, cb)
                # ---- altitude
                if have_alt:
                    for j in range(_N):
                        H[j] = 0.0
                    H[6] = 1.0
                    nis, rej = _update(P, H, alt_r, prm[Q_RALT], prm[Q_GATE], 0, nc, dx, PH, IKH, A)
                    if not rej:
                        (qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl, mi0, mi1,
                         mi2, ab0, ab1, ab2, ca, cb) = _inject(
                            dx, qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl,
                            mi0, mi1, mi2,
                            ab0, ab1, ab2, ca, cb)
                    have_alt = False
                # ---- magnetic heading (consider: eps_D alone)
                if have_mag:
                    mn0, mn1, mn2 = _field(g_lat0, g_dlat, g_lon0, g_dlon, g_alts, g_B, lat, lon, h)
                    dcm_into(C, qw, qx, qy, qz)
                    mb0, mb1, mb2 = mtv(C, pm0, pm1, pm2)
                    nm = np.sqrt(mb0 * mb0 + mb1 * mb1 + mb2 * mb2)
                    nn2 = mn0 * mn0 + mn1 * mn1 + mn2 * mn2
                    nn = np.sqrt(nn2)
                    if abs(nm - nn) <= prm[Q_MTOL] * nn:
                        mm0, mm1, mm2 = mv(C, mb0, mb1, mb2)
                        dpsi = np.arctan2(mm1, mm0) - np.arctan2(mn1, mn0)
                        mh2 = mn0 * mn0 + mn1 * mn1
                        for j in range(_N):
                            H[j] = 0.0
                        H[0] = -mn2 * mn0 / mh2
                        H[1] = -mn2 * mn1 / mh2
                        H[2] = 1.0
                        # the card's frame is the IMU's turned by delta_z about body z (ahrs.ekf.card_frame_columns)
                        H[23] = -(H[0] * C[0, 2] + H[1] * C[1, 2] + C[2, 2])
                        rh = np.arctan2(np.sin(dpsi), np.cos(dpsi)) - H[23] * mi2
                        rv = prm[Q_RMAG] + prm[Q_RMAGT] * nn2 * 2.0 * (1.0 - C[2, 2])
                        Rh = rv / mh2 + prm[Q_RHFL] + (pend_w * mag_ts) ** 2
                        nis, rej_m = _update(P, H, rh, Rh, prm[Q_GATEM], 2, 3, dx, PH, IKH, A)
                        if rej_m:
                            n_rej_head += 1
                            if prm[Q_MLOCK] > 0.0 and n_rej_head >= prm[Q_MLOCK]:
                                P[2, 2] += rh * rh
                                n_rej_head = 0
                        else:
                            n_rej_head = 0
                            (qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl, mi0, mi1,
                             mi2, ab0, ab1, ab2, ca, cb) = _inject(
                                dx, qw, qx, qy, qz, v0, v1, v2, h, b0, b1, b2, s0, s1, s2, gu0, gu1, gu2, hl, Vl,
                                mi0, mi1, mi2,
                                ab0, ab1, ab2, ca, cb)
                    else:
                        rej_m = True
                    have_mag = False
                # ---- consider floors (ahrs.ekf.attitude_floor)
                P[0, 0], P[0, 1], P[1, 1] = tilt_floor_2x2(P[0, 0], P[0, 1], P[1, 1], prm[Q_TFLOOR])
                P[1, 0] = P[0, 1]
                P[2, 2] += max(prm[Q_HFLOOR] - P[2, 2], 0.0)
                for i in range(3):
                    for j in range(3):
                        Cint[i, j] = 0.0
                        Cphi[i, j] = 0.0
                    Fint[i] = 0.0
                    rot[i] = 0.0
                T = tsat = tbad = pmax = amax = 0.0
                cnt = 0
        # the airframe's attitude q exp(delta / 2) and A P A^T, A = [I, -C] (ahrs.ins.output_attitude)
        a_, b_, c_, d_ = qexp(mi0, mi1, mi2)
        t0, t1, t2, t3 = qmul(qw, qx, qy, qz, a_, b_, c_, d_)
        o_q[k, 0], o_q[k, 1], o_q[k, 2], o_q[k, 3] = qnorm(t0, t1, t2, t3)
        dcm_into(C, qw, qx, qy, qz)
        for i in range(3):
            for j in range(3):
                s = P[i, j]
                for l in range(3):
                    s -= P[i, 21 + l] * C[j, l] + C[i, l] * P[21 + l, j]
                    for m in range(3):
                        s += C[i, l] * P[21 + l, 21 + m] * C[j, m]
                o_P[k, i, j] = s
        o_b[k, 0], o_b[k, 1], o_b[k, 2] = b0, b1, b2
        o_sb[k, 0], o_sb[k, 1], o_sb[k, 2] = np.sqrt(P[7, 7]), np.sqrt(P[8, 8]), np.sqrt(P[9, 9])
        o_sf[k, 0], o_sf[k, 1], o_sf[k, 2] = s0, s1, s2
        o_ssf[k, 0], o_ssf[k, 1], o_ssf[k, 2] = np.sqrt(P[10, 10]), np.sqrt(P[11, 11]), np.sqrt(P[12, 12])
        o_ab[k, 0], o_ab[k, 1], o_ab[k, 2] = ab0, ab1, ab2
        o_sab[k, 0], o_sab[k, 1], o_sab[k, 2] = np.sqrt(P[16, 16]), np.sqrt(P[17, 17]), np.sqrt(P[18, 18])
        o_rh[k] = rh
        o_jm[k] = rej_m
        o_sat[k] = sat


def ins_kernel_loop(inp: LoopInputs, st0: InsState, grid: FieldGrid, params: np.ndarray) -> LoopOutputs:
    """Run the compiled loop; the arguments of :func:`ahrs.ins_loop.numpy_ins_loop` minus the model (in
    ``params``)."""
    n = inp.dt.shape[0]
    out = _alloc_outputs(n)
    _loop(np.ascontiguousarray(inp.dt), np.ascontiguousarray(inp.dtheta), np.ascontiguousarray(inp.dv),
          np.ascontiguousarray(inp.bad_gyro), np.ascontiguousarray(inp.bad_accel), np.ascontiguousarray(inp.mag),
          np.ascontiguousarray(inp.tas), np.ascontiguousarray(inp.alt), np.asarray(st0.q_nb, float).copy(),
          np.asarray(st0.v_n, float).copy(), float(st0.h), float(st0.lat), float(st0.lon),
          np.asarray(st0.bias_b, float).copy(), np.asarray(st0.sf_b, float).copy(), np.asarray(st0.w_n, float).copy(),
          float(st0.h_lag), float(st0.V_lag), np.asarray(st0.mis_b, float).copy(),
          np.asarray(st0.accel_bias_b, float).copy(), np.asarray(st0.flow_err, float).copy(),
          first_good_accel_row(inp),
          np.asarray(st0.P, float).copy(),
          grid.lat0, grid.dlat, grid.lon0, grid.dlon, np.asarray(grid.alts, float), np.ascontiguousarray(grid.B),
          np.asarray(params, float), out.q_nb, out.P_att, out.bias, out.sigma_bias, out.sf, out.sigma_sf,
          out.innov_heading, out.rejected_mag, out.saturated, out.nis_air, out.rejected_air, out.accel_bias,
          out.sigma_accel_bias)
    return out
