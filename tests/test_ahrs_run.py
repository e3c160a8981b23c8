"""End-to-end AHRS runs on synthetic fighter motion (tests/ahrs_synth.py): noiseless, Monte Carlo, NEES."""

import numpy as np
import pytest
from ahrs_synth import TABLE12, attitude_errors_deg, synth
from scipy.stats import chi2

from ahrs.compass_cal import MagCal
from ahrs.run import P_HFLOOR, field_at, prepare, run_ahrs


def _rms(err, ok):
    return [float(np.sqrt(np.mean(err[k][ok] ** 2))) for k in ("roll", "pitch", "heading")]


def test_noiseless_cruise_is_exact():
    r = synth(profile=[(0, 20.0)])
    est = run_ahrs(r.log, r.meta, grid=r.grid)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    assert np.max(np.abs(np.degrees(err["eps_n"]))) < 0.02


@pytest.mark.parametrize("variant", ["paper9_sf", "paper9_sf_ba"])
def test_noiseless_fighter_sortie_near_zero_error(variant):
    """Error-free sensors: what remains is the angle of attack the air-data mean acceleration does not
    model (the synthetic airframe flies with 0.03 rad/g), pulled in by the accelerometer updates; the
    filter's coherent scale-factor noise (which a real gyro needs) lets them pull harder right after the
    180 deg/s rolls (0.078 deg without the airspeed states).  With them the peak is the onset of the
    profile's speed change, a step of 8 m/s^2 in one sample against the airspeed states' jerk prior of
    1 m/s^3 over a second: 0.133 deg in pitch, decaying over the next 10 s.  Bound 0.15 deg, a fifth of
    the paper's flight figures, and 0.08 in the final cruise; the same with the accelerometer-bias and
    card-frame states."""
    r = synth()
    est = run_ahrs(r.log, r.meta, grid=r.grid, variant=variant)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    e = np.max(np.abs(np.degrees(err["eps_n"])), axis=1)
    assert np.max(e) < 0.15
    assert np.max(e[est.t_s > 170.0]) < 0.08  # the final cruise (fighter_profile)
    assert np.all(np.isfinite(est.q_nb)) and np.all(np.isfinite(est.P_att_n))


def test_gyro_only_strapdown_noiseless_holds_attitude():
    r = synth()
    est = run_ahrs(r.log, r.meta, variant="gyro_only", grid=r.grid)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    e0 = np.degrees(err["eps_n"][0])
    drift = np.degrees(err["eps_n"]) - e0
    assert np.max(np.abs(drift)) < 0.01  # coning + Earth/transport rate: the strapdown alone is exact


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["paper9_sf", "paper9_sf_ba"])
def test_monte_carlo_accuracy_and_nees(variant):
    """Table 1/2 grade sensors, 5 seeds: per-run RMS gates and the Monte Carlo NEES band."""
    seeds = range(5)
    rms, nees = [], []
    for s in seeds:
        r = synth(errors=TABLE12, seed=100 + s)
        est = run_ahrs(r.log, r.meta, grid=r.grid, variant=variant)
        err = attitude_errors_deg(est.q_nb, r.q_nb)
        ok = np.abs(err["pitch_true"]) < 80
        rms.append(_rms(err, ok))
        eps = err["eps_n"]
        nees.append(np.einsum("ni,ni->n", eps, np.linalg.solve(est.P_att_n, eps[..., None])[..., 0]))
    rms = np.array(rms)
    print("per-run RMS roll/pitch/heading deg:\n", np.round(rms, 3))
    assert np.all(rms[:, :2] < 0.25) and np.all(rms[:, 2] < 0.4)
    m = len(seeds)
    avg = np.mean(nees, axis=0)[1:]
    lo, hi = chi2.ppf([0.025, 0.975], 3 * m) / m
    inside = np.mean((avg > lo) & (avg < hi))
    print(f"NEES band [{lo:.2f}, {hi:.2f}], mean {avg.mean():.2f}, inside {inside:.3f}, above {np.mean(avg > hi):.3f}")
    assert np.mean(avg > hi) < 0.10  # never overconfident for more than 10 % of the time


def test_log_without_airspeed_runs_the_no_airdata_model():
    """No airspeed sample in the log: the paper's filter cannot form a_bar (eq. 3), so it runs the
    ``no_airdata_mean`` model (ahrs.variants.without_airdata) instead of a constant maneuver sigma."""
    import dataclasses

    from ahrs.run import prepare
    from ahrs.variants import model_for, without_airdata

    r = synth(profile=[(0, 4.0), (1, 2.3, 180.0), (0, 2.0)])
    no_tas = dataclasses.replace(r.log, tas=np.full(len(r.log), np.nan))
    ctx = prepare(no_tas, r.meta, variant="paper9", grid=r.grid)
    assert ctx.model == without_airdata(model_for("paper9"))
    assert not ctx.model.use_airdata_mean and ctx.model.sigma_man_rel == model_for("no_airdata_mean").sigma_man_rel
    a = run_ahrs(no_tas, r.meta, variant="paper9", grid=r.grid)
    b = run_ahrs(no_tas, r.meta, variant="no_airdata_mean", grid=r.grid)
    np.testing.assert_array_equal(a.q_nb, b.q_nb)
    assert prepare(r.log, r.meta, variant="paper9", grid=r.grid).model.use_airdata_mean  # with TAS: unchanged


def test_unknown_heading_consider_mode_is_refused():
    import dataclasses

    from ahrs.ekf import EkfSettings
    from ahrs.variants import model_for

    with pytest.raises(ValueError, match="mag_heading_consider.*allowed: tilt, tilt_sf, tilt_sf_bias"):
        model_for("paper9_sf", dataclasses.replace(EkfSettings(), mag_heading_consider="everything"))


@pytest.mark.parametrize("lockout_s,recovers", [(5.0, True), (0.0, False)])
def test_heading_reacquired_after_a_gate_lockout(lockout_s, recovers):
    """A yaw-gyro fault (20 deg/s for 3 s) turns the heading 60 deg away faster than the magnetometer can
    hold it: every later sample fails the gate.  With ``mag_lockout_s`` the filter takes the
    magnetometer's heading again; without it (0) the heading stays lost, which is what the release is for.
    What stays after the release is the fault's tilt error (the air-data mean acceleration saw a 20 deg/s
    flat yaw, 77 m/s^2 of centripetal acceleration that was not there): about 1 deg, booked through the dip
    as 2 deg of heading until the accelerometers remove it."""
    import dataclasses

    from ahrs.ekf import EkfSettings

    r = synth(profile=[(0, 60.0)])
    log = r.log
    dth = log.dtheta_b.copy()
    t = log.t_s
    fault = (t > 10.0) & (t <= 13.0)
    dth[fault, 2] += np.radians(20.0) * np.diff(t, prepend=t[0] - 1.0 / 200.0)[fault]
    log = dataclasses.replace(log, dtheta_b=dth)
    st = dataclasses.replace(EkfSettings(), mag_lockout_s=lockout_s)
    est = run_ahrs(log, r.meta, st, grid=r.grid)
    err = attitude_errors_deg(est.q_nb, r.q_nb)
    during = (t > 13.2) & (t < 14.0)
    assert np.all(np.abs(err["heading"][during]) > 20.0)  # the fault did lock the heading out
    end = t > 40.0
    if recovers:
        assert np.max(np.abs(err["heading"][end])) < 2.5
        assert not np.any(est.rejected_mag[end])
    else:
        assert np.min(np.abs(err["heading"][end])) > 20.0


def test_maneuver_sigma_follows_the_rate_across_each_axis():
    """A flow-angle error turns with the rotation into the axes across it (ahrs.run.maneuver_sigma_b): a roll
    leaves the axial accelerometer's sigma at its base and raises the lateral and normal ones; a loop leaves
    the lateral one at its base."""
    from ahrs.run import maneuver_sigma_b
    from ahrs.variants import model_for

    model = model_for("paper9_sf")
    base, V = model.sigma_man_base, 250.0
    roll = maneuver_sigma_b(np.array([2.0, 0.0, 0.0]), V, 0.0, np.zeros(3), model)
    np.testing.assert_allclose(roll, [base, base + model.sigma_man_rel * V * 2.0, base + model.sigma_man_rel * V * 2.0])
    loop = maneuver_sigma_b(np.array([0.0, 0.3, 0.0]), V, 0.0, np.zeros(3), model)
    np.testing.assert_allclose(loop, [base + model.sigma_man_rel * V * 0.3, base, base + model.sigma_man_rel * V * 0.3])
    w = np.array([0.1, -0.2, 0.3])
    got = maneuver_sigma_b(w, V, 2.0, np.array([0.01, 0.0, 0.0]), model)
    c = base + model.sigma_man_vdot * 2.0 + model.sigma_man_udot * V * 0.01
    want = [c + model.sigma_man_rel * V * np.hypot(w[1], w[2]), c + model.sigma_man_rel * V * np.hypot(w[0], w[2]),
            c + model.sigma_man_rel * V * np.hypot(w[0], w[1])]
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.all(got < base + model.sigma_man_rel * V * np.linalg.norm(w) + c - base + 1e-12)  # never above isotropic


def test_a_card_raises_the_heading_floor_by_the_swings_leveling_error():
    """prepare() folds ahrs.ekf.with_swing_card in for a run with a deviation card only, at the log's site."""
    r = synth(profile=[(0, 5.0)])
    bare, carded = prepare(r.log, r.meta, grid=r.grid), prepare(r.log, r.meta, mag_cal=MagCal(), grid=r.grid)
    m_n = field_at(r.grid, np.radians(r.meta.lat_deg), np.radians(r.meta.lon_deg), r.meta.alt_m)
    tan_dip = abs(m_n[2]) / np.hypot(m_n[0], m_n[1])
    hf = np.radians(0.03)
    assert bare.model.heading_floor == pytest.approx(hf**2)
    assert carded.model.heading_floor == pytest.approx(hf**2 + (tan_dip * 0.5e-3) ** 2, rel=1e-9)
    assert carded.params[P_HFLOOR] == carded.model.heading_floor


def test_flow_angle_sigma_sizes_the_zero_angle_models_error():
    """With the airframe's wing loading for the sigma (``flow_sigma_wing_loading_kg_m2``), the flow angles the
    zero-angle mean leaves out, turned by the rotation, join the rel term in quadrature per axis:
    ``V (|w_y| a + |w_z| b)`` on x, ``V |w_x| a + |Vd| b`` on y, ``V |w_x| b + |Vd| a`` on z; off by default."""
    import dataclasses

    from ahrs.ekf import EkfSettings
    from ahrs.run import maneuver_sigma_b
    from ahrs.variants import model_for

    assert model_for("paper9_sf").k_alpha_s == 0.0
    s = dataclasses.replace(EkfSettings(), flow_sigma_wing_loading_kg_m2=416.0)
    model = model_for("paper9_sf", s)
    assert model.k_alpha_s == pytest.approx(416.0 / s.lift_curve_slope_per_rad)
    assert model.k_alpha == 0.0  # the mean keeps zero flow angles
    assert model_for("paper9_sf", dataclasses.replace(s, wing_loading_kg_m2=416.0)).k_alpha_s == 0.0
    w, V, Vd, a, b = np.array([0.1, -0.2, 0.3]), 250.0, 2.0, 0.15, -0.02
    got = maneuver_sigma_b(w, V, Vd, np.zeros(3), model, (a, b))
    c = model.sigma_man_base
    rel = model.sigma_man_rel * V * np.array([np.hypot(w[1], w[2]), np.hypot(w[0], w[2]), np.hypot(w[0], w[1])])
    flow = np.array([V * (0.2 * a + 0.3 * abs(b)), V * 0.1 * a + Vd * abs(b), V * 0.1 * abs(b) + Vd * a])
    np.testing.assert_allclose(got, c + np.hypot(rel, flow), rtol=1e-12)
    np.testing.assert_allclose(maneuver_sigma_b(w, V, Vd, np.zeros(3), model), c + rel, rtol=1e-12)


def test_a_card_gives_the_card_frame_states_their_prior_instead_of_the_floor():
    """paper9_sf_ba takes the swing's leveling error as consider states, so a card leaves the floor alone."""
    import dataclasses

    r = synth(profile=[(0, 5.0)])
    meta = dataclasses.replace(r.meta, imu_boresight_sigma_deg=0.03)
    bare = prepare(r.log, meta, variant="paper9_sf_ba", grid=r.grid)
    carded = prepare(r.log, meta, variant="paper9_sf_ba", mag_cal=MagCal(), grid=r.grid)
    assert carded.model.heading_floor == pytest.approx(bare.model.heading_floor)
    assert carded.model.tilt_floor == 0.0
    assert not np.any(np.diag(bare.state0.P)[20:22]) and np.all(np.diag(carded.state0.P)[20:22] > 0.0)
    np.testing.assert_allclose(np.sqrt(np.diag(carded.state0.P)[17:20]), np.radians(0.03), rtol=1e-12)
