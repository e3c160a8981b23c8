"""Truth exactness and physical consistency of flown sorties."""

from __future__ import annotations

import numpy as np
import pytest
from flights import flown, integrate_body_rate

from ahrs import earth
from ahrs.rotations import quat_conj, quat_from_rotvec, quat_mul, rotate, rotvec_from_quat
from runner.flight import q_ib_of, q_ni
from runner.truth_io import REQUIRED, read_truth, truth_table, write_truth


def _angle_deg(q_a, q_b):
    return np.degrees(np.linalg.norm(rotvec_from_quat(quat_mul(quat_conj(q_a), q_b)), axis=-1))


@pytest.mark.parametrize("name", ["flight1", "flight2", "flight3", "swing"])
def test_integrated_inertial_rate_reproduces_attitude(name):
    """omega_ib integrated (exact n-frame rotation removed) gives q_nb within 0.005 deg over the sortie."""
    truth = flown(name).truth
    assert truth.t_s[-1] > (1800 if name != "swing" else 400)
    q_ib = integrate_body_rate(q_ib_of(truth)[0], truth.omega_ib_b, truth.dt)
    q_nb = quat_mul(q_ni(truth.lat, truth.lon, truth.earth_angle), q_ib)
    err = _angle_deg(truth.q_nb, q_nb)
    assert err.max() < 0.005, f"max {err.max():.2e} deg at t = {truth.t_s[np.argmax(err)]:.1f} s"


@pytest.mark.parametrize("name", ["flight1", "flight3"])
def test_rate_form_with_earth_and_transport_rates(name):
    """The navigation form: integrate omega_nb_b = omega_ib_b - C_bn (omega_ie_n + omega_en_n)."""
    truth = flown(name).truth
    w_in_n = earth.earth_rate_n(truth.lat) + earth.transport_rate_n(truth.lat, truth.alt, truth.v_n)
    omega_nb = truth.omega_ib_b - rotate(quat_conj(truth.q_nb), w_in_n)
    q_nb = integrate_body_rate(truth.q_nb[0], omega_nb, truth.dt)
    err = _angle_deg(truth.q_nb, q_nb)
    assert err.max() < 0.005, f"max {err.max():.2e} deg"
    # and the Earth rate matters: ignoring it fails the same bound
    q_bad = integrate_body_rate(truth.q_nb[0], truth.omega_ib_b, truth.dt)
    assert _angle_deg(truth.q_nb, q_bad).max() > 0.05


def test_wrong_rate_timing_is_detected():
    """The exactness test can fail: using the next sample's rate (a one-step shift) breaks it."""
    truth = flown("demo").truth
    shifted = np.vstack([truth.omega_ib_b[1:], truth.omega_ib_b[-1:]])
    q_ib = integrate_body_rate(q_ib_of(truth)[0], shifted, truth.dt)
    q_nb = quat_mul(q_ni(truth.lat, truth.lon, truth.earth_angle), q_ib)
    assert _angle_deg(truth.q_nb, q_nb).max() > 0.05


def test_specific_force_in_trimmed_level_flight():
    """Trimmed, wings-level cruise: the accelerometers feel only the reaction to gravity, (0, 0, -g) in
    the level frame (in body axes it is tilted by the trim pitch attitude)."""
    truth = flown("flight1").truth
    m = (truth.segment == 0) & (truth.t_s > 20.0)
    g = earth.gravity_magnitude(truth.lat[m], truth.alt[m])
    expected = np.stack([np.zeros_like(g), np.zeros_like(g), -g], axis=-1)
    f_n = rotate(truth.q_nb[m], truth.f_b[m])
    assert np.abs(f_n - expected).max() < 0.01 * earth.G0
    assert np.abs(np.linalg.norm(truth.f_b[m], axis=1) - g).max() < 0.01 * earth.G0


def test_specific_force_matches_velocity_change():
    """f_b is consistent with the motion: C_nb f_b + g_n + Coriolis/centripetal = dv_n/dt."""
    truth = flown("demo").truth
    dt = truth.dt
    dv = np.diff(truth.v_n, axis=0) / dt
    f_n = rotate(truth.q_nb, truth.f_b)[:-1]
    w_ie = earth.earth_rate_n(truth.lat)[:-1]
    w_en = earth.transport_rate_n(truth.lat, truth.alt, truth.v_n)[:-1]
    g_n = earth.gravity_n(truth.lat, truth.alt)[:-1]
    pred = f_n + g_n - np.cross(2 * w_ie + w_en, truth.v_n[:-1])
    resid = dv - pred
    # JSBSim's gravity is J2 gravitation + centrifugal; the normal-gravity model here agrees to ~1e-3 m/s^2
    assert np.sqrt(np.mean(resid**2, axis=0)).max() < 0.02
    assert np.abs(resid).max() < 0.2


def test_truth_parquet_round_trip(tmp_path):
    truth = flown("demo").truth
    path = tmp_path / "truth.parquet"
    write_truth(truth, path)
    table = truth_table(truth)
    assert table.column_names[: len(REQUIRED)] == REQUIRED
    back = read_truth(path)
    np.testing.assert_array_equal(back.q_nb, truth.q_nb)
    np.testing.assert_array_equal(back.omega_ib_b, truth.omega_ib_b)
    np.testing.assert_allclose(back.lat, truth.lat, rtol=0, atol=1e-15)
    assert back.segment_names == truth.segment_names
    np.testing.assert_array_equal(back.segment, truth.segment)
    with pytest.raises(FileExistsError):
        write_truth(truth, path)


def test_heading_is_true_and_wrapped():
    truth = flown("flight2").truth
    hdg = truth_table(truth).column("heading_deg").to_numpy()
    assert hdg.min() >= 0.0 and hdg.max() < 360.0
    assert hdg.max() - hdg.min() > 300  # flight 2 turns through every heading


def test_swing_truth_is_static_and_turns_once_per_segment():
    truth = flown("swing").truth
    assert truth.on_ground.all()
    assert np.abs(truth.v_n).max() == 0.0
    for i in range(2):
        m = truth.segment == i
        yaw = np.unwrap(np.arctan2(*rotate(truth.q_nb[m], np.array([1.0, 0, 0]))[:, [1, 0]].T))
        assert abs(abs(yaw[-1] - yaw[0]) - 2 * np.pi) < np.radians(0.01)
    # the second swing is on the nose-up pad
    from ahrs.rotations import euler_from_quat

    pitch = np.degrees(euler_from_quat(truth.q_nb).pitch)
    assert abs(np.median(pitch[truth.segment == 0]) - 0.6) < 0.1
    assert abs(np.median(pitch[truth.segment == 1]) - 4.0) < 0.1


def test_quaternion_helpers_used_for_truth_are_consistent():
    """exp/log pair used by the swing's rate derivation round-trips."""
    rng = np.random.default_rng(3)
    theta = rng.normal(scale=0.01, size=(100, 3))
    np.testing.assert_allclose(rotvec_from_quat(quat_from_rotvec(theta)), theta, atol=1e-15)
