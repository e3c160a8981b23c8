"""The compiled pre-processing of a sensor log: :func:`ahrs.run.prepare_inputs` in one pass (numba).

Same arithmetic as the readable numpy form (``prepare_inputs(..., backend="numpy")``), which is the
specification; ``tests/test_speed_prep.py`` holds the two equal.  Per row ``k``:

1. ``dt_k = t_k - t_{k-1}`` (``dt_0`` nominal);
2. temperature compensation ``dtheta -= (T_k - T_ref) dt_k k_g``, ``dv -= (T_k - T_ref) dt_k k_a`` with the
   temperature held from its last sample (the first sample before it);
3. bad rows: a gyro row with a non-finite increment, an accelerometer row with a non-finite increment or
   ``|dv| / dt > f_max``; both are zeroed;
4. lever arm to the CG, :func:`ahrs.strapdown.lever_arm_dv_series` (central difference of the rates, zero
   next to bad gyro rows), bad accelerometer rows zeroed again;
5. the deviation card ``m_b = A m_raw + c`` (:class:`ahrs.compass_cal.MagCal`), NaN rows staying NaN.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def prep_pass(t, dth_in, dv_in, temp, k_g, k_a, temp_ref, r, f_max, dt0, A, c, mag_in, use_cal):
    """Steps 1-5 of the module docstring.  ``temp`` is used when any of it is finite; ``r`` all zero skips the
    lever arm; ``use_cal`` False copies the field.  Returns ``(dt, dtheta, dv, bad_gyro, bad_accel, mag)``."""
    n = t.shape[0]
    dt = np.empty(n)
    dth = np.empty((n, 3))
    dv = np.empty((n, 3))
    bad_g = np.zeros(n, np.bool_)
    bad_a = np.zeros(n, np.bool_)
    first = -1
    for k in range(n):
        if np.isfinite(temp[k]):
            first = k
            break
    th_hold = temp[first] if first >= 0 else 0.0
    for k in range(n):
        dtk = dt0 if k == 0 else t[k] - t[k - 1]
        dt[k] = dtk
        if first >= 0:
            if np.isfinite(temp[k]):
                th_hold = temp[k]
            s = (th_hold - temp_ref) * dtk
            for i in range(3):
                dth[k, i] = dth_in[k, i] - s * k_g[i]
                dv[k, i] = dv_in[k, i] - s * k_a[i]
        else:
            for i in range(3):
                dth[k, i] = dth_in[k, i]
                dv[k, i] = dv_in[k, i]
        if not (np.isfinite(dth[k, 0]) and np.isfinite(dth[k, 1]) and np.isfinite(dth[k, 2])):
            bad_g[k] = True
            dth[k, 0] = dth[k, 1] = dth[k, 2] = 0.0
        x, y, z = dv[k, 0], dv[k, 1], dv[k, 2]
        fmag = np.sqrt(x * x + y * y + z * z) / dtk
        if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)) or not fmag <= f_max:
            bad_a[k] = True
            dv[k, 0] = dv[k, 1] = dv[k, 2] = 0.0
    r0, r1, r2 = r[0], r[1], r[2]
    if r0 != 0.0 or r1 != 0.0 or r2 != 0.0:
        for k in range(n):
            dtk = dt[k]
            w0, w1, w2 = dth[k, 0] / dtk, dth[k, 1] / dtk, dth[k, 2] / dtk
            near = bad_g[k] or (k > 0 and bad_g[k - 1]) or (k < n - 1 and bad_g[k + 1])
            if near or n < 2:
                a0 = a1 = a2 = 0.0
            else:
                lo = k - 1 if k > 0 else 0
                hi = k + 1 if k < n - 1 else n - 1
                dlo, dhi = dt[lo], dt[hi]
                if k == 0 or k == n - 1:  # one-sided at the ends
                    a0 = dth[hi, 0] / dhi - dth[lo, 0] / dlo
                    a1 = dth[hi, 1] / dhi - dth[lo, 1] / dlo
                    a2 = dth[hi, 2] / dhi - dth[lo, 2] / dlo
                else:
                    a0 = 0.5 * (dth[hi, 0] / dhi - dth[lo, 0] / dlo)
                    a1 = 0.5 * (dth[hi, 1] / dhi - dth[lo, 1] / dlo)
                    a2 = 0.5 * (dth[hi, 2] / dhi - dth[lo, 2] / dlo)
            # w x r, then w x (w x r)
            u0, u1, u2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0
            if bad_a[k]:
                continue
            dv[k, 0] = dv[k, 0] - (a1 * r2 - a2 * r1) - (w1 * u2 - w2 * u1) * dtk
            dv[k, 1] = dv[k, 1] - (a2 * r0 - a0 * r2) - (w2 * u0 - w0 * u2) * dtk
            dv[k, 2] = dv[k, 2] - (a0 * r1 - a1 * r0) - (w0 * u1 - w1 * u0) * dtk
    mag = np.empty((n, 3))
    for k in range(n):
        m0, m1, m2 = mag_in[k, 0], mag_in[k, 1], mag_in[k, 2]
        if use_cal:
            for i in range(3):
                mag[k, i] = m0 * A[i, 0] + m1 * A[i, 1] + m2 * A[i, 2] + c[i]
        else:
            mag[k, 0], mag[k, 1], mag[k, 2] = m0, m1, m2
    return dt, dth, dv, bad_g, bad_a, mag
