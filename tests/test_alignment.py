"""In-flight alignment (ahrs/alignment.py, ahrs.run.initial_alignment): the covariance it claims is the one it
has (issue 4, item 2).

* the tilt covariance of a specific-force error is the leveling's own linearization (finite differences);
* what the window's block means scatter by, beyond the air-data mean, widens the tilt it levels (where the
  settings ask for it: the air-data INS's start);
* Monte Carlo over seeds on a synthetic cruise with noisy TAS: the TAS-rate fit error tilts about the pitch
  axis only, and the error variance about it and in heading matches what the covariance claims (two-sided);
  about the roll axis, where only the steady-flight floor acts, the covariance covers the error (one-sided:
  the floor is there for what the synthetic flight does not have).
"""

import numpy as np
import pytest
from ahrs_synth import SensorErrors, synth
from scipy.stats import chi2

import ahrs.alignment as A
from ahrs.ekf import EkfSettings
from ahrs.rotations import Euler, dcm_from_quat, quat_from_euler
from ahrs.run import prepare
from runner.scoring import attitude_error_n

G = 9.80665


def _level_q(f_b: np.ndarray, heading: float) -> np.ndarray:
    roll, pitch = A.level(f_b)
    return quat_from_euler(Euler(roll, pitch, heading))


def test_tilt_covariance_is_the_leveling_linearization():
    e = Euler(np.radians(20.0), np.radians(10.0), np.radians(130.0))
    q = quat_from_euler(e)
    C = dcm_from_quat(q)
    f_b = C.T @ np.array([0.0, 0.0, -G])
    J = np.zeros((2, 3))  # d(eps_N, eps_E) / d f_b
    h = 1e-4
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        ep = attitude_error_n(q[None], _level_q(f_b + d, e.heading)[None])[0]
        em = attitude_error_n(q[None], _level_q(f_b - d, e.heading)[None])[0]
        J[:, i] = (ep - em)[:2] / (2 * h)
    rng = np.random.default_rng(3)
    L = rng.normal(size=(3, 3))
    cov = L @ L.T * 0.01
    np.testing.assert_allclose(A.tilt_covariance(C, cov, G), J @ cov @ J.T, rtol=1e-5, atol=1e-12)


def test_window_scatter_widens_the_tilt_it_levels():
    """A lateral acceleration the air data do not know (1 m/s^2 at 0.4 Hz, a gust's) tilts the level about
    the roll axis by ~its window mean; the covariance covers it, about that axis, and not without it."""
    rate, n = 200.0, 600
    t = np.arange(n) / rate
    dt = np.full(n, 1 / rate)
    a_y = 1.0 * np.sin(2 * np.pi * 0.4 * t + 0.3)
    f_b = np.column_stack([np.zeros(n), a_y, np.full(n, -G)])
    m_n = np.array([2.0e-5, 1.0e-6, 4.5e-5])
    mag = np.tile(m_n, (n, 1))  # level, heading north: m_b = m_n
    s = EkfSettings(align_window_scatter=True)  # the air-data INS's start (ahrs.ins.InsSettings)
    al = A.align(np.zeros((n, 3)), f_b * dt[:, None], dt, mag, np.zeros((n, 3)), m_n, G, s, np.zeros((3, 3)))
    err = attitude_error_n(np.array([[1.0, 0, 0, 0]]), al.q_nb[None])[0]
    assert abs(err[0]) > np.radians(0.5)  # the gust's mean over the window: a roll error
    sig = np.sqrt(np.diag(al.P_att_n))
    assert abs(err[0]) < 2.0 * sig[0], (np.degrees(err), np.degrees(sig))
    assert sig[1] < 0.2 * sig[0]  # the pitch axis saw no scatter
    calm = A.align(np.zeros((n, 3)), np.column_stack([np.zeros(n), np.zeros(n), np.full(n, -G)]) * dt[:, None], dt,
                   mag, np.zeros((n, 3)), m_n, G, s, np.zeros((3, 3)))
    assert np.sqrt(calm.P_att_n[0, 0]) < 0.1 * sig[0]
    without = A.align(np.zeros((n, 3)), f_b * dt[:, None], dt, mag, np.zeros((n, 3)), m_n, G, EkfSettings(),
                      np.zeros((3, 3)))  # the acceleration-model filters' start leaves the scatter out
    np.testing.assert_allclose(without.P_att_n, calm.P_att_n, rtol=1e-3, atol=1e-15)


@pytest.fixture(scope="module")
def cruise_alignments():
    """40 seeds of a synthetic cruise (heading 30 deg) with 1 m/s of TAS noise, accelerometer bias and
    magnetometer noise: the alignment error (N, E, D; rad) and its covariance per seed."""
    errors = SensorErrors(accel_bias_mg=0.58, accel_vrw_mps_rthr=0.01, tas_noise_mps=1.0, mag_noise_nT=20.0)
    E, P = [], []
    for seed in range(40):
        r = synth(profile=[(0, 4.0)], errors=errors, seed=seed)
        ctx = prepare(r.log, r.meta, EkfSettings(), "paper9_sf", None, r.grid)
        E.append(attitude_error_n(r.q_nb[:1], ctx.alignment.q_nb[None])[0])
        P.append(ctx.alignment.P_att_n)
    return np.array(E), np.array(P)


def test_alignment_tas_rate_error_tilts_about_the_pitch_axis_as_claimed(cruise_alignments):
    E, P = cruise_alignments
    psi = np.radians(30.0)
    axes = {"roll": np.array([np.cos(psi), np.sin(psi)]), "pitch": np.array([-np.sin(psi), np.cos(psi)])}
    var = {k: np.einsum("i,mij,j->m", u, P[:, :2, :2], u).mean() for k, u in axes.items()}
    err2 = {k: np.mean((E[:, :2] @ u) ** 2) for k, u in axes.items()}
    assert var["pitch"] > 4.0 * var["roll"]  # the TAS-rate fit error lies along the flow
    # the pitch axis: error variance within the 99 % chi-square band of its claimed variance (40 dof)
    lo, hi = chi2.ppf([0.005, 0.995], 40) / 40
    assert lo < err2["pitch"] / var["pitch"] < hi, (err2, var)
    assert err2["roll"] / var["roll"] < hi, (err2, var)  # the steady-flight floor covers the roll axis


def test_alignment_heading_variance_is_the_windows(cruise_alignments):
    """The heading error (mostly the pitch axis's tilt through the dip here) against its variance, two-sided.
    The former single-update heading variance (1.07 deg of compass noise equivalent alone) claimed 1.1-1.2
    deg on flights 1-3 against errors of 0.07-0.45 deg, and fails the lower bound here."""
    E, P = cruise_alignments
    lo, hi = chi2.ppf([0.005, 0.995], len(E)) / len(E)
    ratio = np.mean(E[:, 2] ** 2) / np.mean(P[:, 2, 2])
    assert lo < ratio < hi, ratio
