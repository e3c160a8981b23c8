"""ahrs.rotations against scipy.spatial.transform.Rotation (an independent implementation).

scipy uses scalar-last quaternions; the only bridge is quat_to_xyzw / quat_from_xyzw.
scipy's ``as_matrix`` is the active rotation ``v' = R v``, which is our ``C_ab`` for ``q_ab``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from ahrs import rotations as R

RNG_SEED = 20240611


def _random_quats(n: int, seed: int = RNG_SEED) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _same_rotation(q1: np.ndarray, q2: np.ndarray, atol: float = 1e-12) -> None:
    """q and -q are the same rotation: compare |<q1, q2>| to one."""
    dot = np.abs(np.sum(q1 * q2, axis=-1))
    np.testing.assert_allclose(dot, 1.0, atol=atol)


finite = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False, allow_infinity=False)
quat_strategy = arrays(np.float64, (4,), elements=finite).filter(lambda q: np.linalg.norm(q) > 0.1)
vec_strategy = arrays(np.float64, (3,), elements=st.floats(-100.0, 100.0, allow_nan=False))


# --------------------------------------------------------------------------- xyzw bridge


def test_xyzw_pair_is_a_permutation_and_inverse():
    q = np.array([0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(R.quat_to_xyzw(q), [0.2, 0.3, 0.4, 0.1])
    np.testing.assert_array_equal(R.quat_from_xyzw([0.2, 0.3, 0.4, 0.1]), q)
    qs = _random_quats(50)
    np.testing.assert_array_equal(R.quat_from_xyzw(R.quat_to_xyzw(qs)), qs)


def test_xyzw_matches_scipy_scalar_first_flag():
    qs = _random_quats(20)
    ours = Rotation.from_quat(R.quat_to_xyzw(qs)).as_matrix()
    scipy_sf = Rotation.from_quat(qs, scalar_first=True).as_matrix()
    np.testing.assert_allclose(ours, scipy_sf, atol=1e-14)


# --------------------------------------------------------------------------- DCM <-> quaternion


def test_dcm_from_quat_matches_scipy():
    qs = _random_quats(500)
    np.testing.assert_allclose(R.dcm_from_quat(qs), Rotation.from_quat(R.quat_to_xyzw(qs)).as_matrix(), atol=1e-14)


def test_dcm_from_quat_single_item():
    q = np.array([np.cos(0.25), 0.0, 0.0, np.sin(0.25)])  # 0.5 rad about z
    C = R.dcm_from_quat(q)
    assert C.shape == (3, 3)
    np.testing.assert_allclose(C @ [1.0, 0.0, 0.0], [np.cos(0.5), np.sin(0.5), 0.0], atol=1e-15)


def test_quat_from_dcm_matches_scipy_and_has_nonnegative_scalar():
    rots = Rotation.from_quat(R.quat_to_xyzw(_random_quats(500, seed=1)))
    q = R.quat_from_dcm(rots.as_matrix())
    assert np.all(q[:, 0] >= 0.0)
    _same_rotation(q, R.quat_from_xyzw(rots.as_quat()))


@pytest.mark.parametrize(
    "axis_angle",
    [
        [np.pi, 0, 0],
        [0, np.pi, 0],
        [0, 0, np.pi],
        [np.pi / np.sqrt(2), np.pi / np.sqrt(2), 0],
        [0, 0, 0],
        [1e-9, -2e-9, 3e-9],
        [0, 0, np.pi - 1e-9],
    ],
)
def test_quat_from_dcm_every_branch(axis_angle):
    """Shepperd's four branches: identity (trace), and 180 deg about each axis (one diagonal dominant)."""
    rot = Rotation.from_rotvec(axis_angle)
    q = R.quat_from_dcm(rot.as_matrix())
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-15)
    np.testing.assert_allclose(R.dcm_from_quat(q), rot.as_matrix(), atol=1e-14)


# --------------------------------------------------------------------------- rotation vectors


def test_quat_from_rotvec_matches_scipy():
    rng = np.random.default_rng(2)
    theta = rng.uniform(-2.0, 2.0, size=(500, 3))
    q = R.quat_from_rotvec(theta)
    _same_rotation(q, R.quat_from_xyzw(Rotation.from_rotvec(theta).as_quat()))
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)


def test_rotvec_from_quat_matches_scipy():
    qs = _random_quats(500, seed=3)
    np.testing.assert_allclose(R.rotvec_from_quat(qs), Rotation.from_quat(R.quat_to_xyzw(qs)).as_rotvec(), atol=1e-12)


@pytest.mark.parametrize("mag", [0.0, 1e-14, 1e-10, 1e-7, 9.99e-5, 1.0001e-4, 1e-3])
def test_rotvec_small_angles(mag):
    """Both branches of the small-angle series agree with scipy to double precision."""
    axis = np.array([0.3, -0.5, 0.81])
    theta = mag * axis / np.linalg.norm(axis)
    q = R.quat_from_rotvec(theta)
    _same_rotation(q, R.quat_from_xyzw(Rotation.from_rotvec(theta).as_quat()), atol=1e-15)
    np.testing.assert_allclose(q[1:], 0.5 * theta, rtol=1e-6, atol=1e-30)
    np.testing.assert_allclose(R.rotvec_from_quat(q), theta, rtol=1e-12, atol=1e-30)


def test_dcm_from_rotvec_is_rodrigues():
    theta = np.array([0.3, -0.2, 1.1])
    np.testing.assert_allclose(R.dcm_from_rotvec(theta), Rotation.from_rotvec(theta).as_matrix(), atol=1e-14)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, (3,), elements=st.floats(-3.0, 3.0, allow_nan=False)))
def test_rotvec_round_trip(theta):
    angle = np.linalg.norm(theta)
    q = R.quat_from_rotvec(theta)
    back = R.rotvec_from_quat(q)
    if angle < np.pi - 1e-6:
        np.testing.assert_allclose(back, theta, atol=1e-12)
    # whatever the angle: the same rotation
    _same_rotation(R.quat_from_rotvec(back), q, atol=1e-12)


# --------------------------------------------------------------------------- Euler ZYX


def test_euler_convention_is_scipy_intrinsic_ZYX():
    rng = np.random.default_rng(4)
    n = 500
    e = R.Euler(
        roll=rng.uniform(-np.pi, np.pi, n), pitch=rng.uniform(-1.5, 1.5, n), heading=rng.uniform(0, 2 * np.pi, n)
    )
    ref = Rotation.from_euler("ZYX", np.column_stack([e.heading, e.pitch, e.roll]))
    np.testing.assert_allclose(R.dcm_from_euler(e), ref.as_matrix(), atol=1e-14)
    _same_rotation(R.quat_from_euler(e), R.quat_from_xyzw(ref.as_quat()))
    back = R.euler_from_quat(R.quat_from_euler(e))
    np.testing.assert_allclose(back.roll, e.roll, atol=1e-12)
    np.testing.assert_allclose(back.pitch, e.pitch, atol=1e-12)
    np.testing.assert_allclose(back.heading, e.heading, atol=1e-12)


def test_euler_from_dcm_matches_scipy_and_ranges():
    rots = Rotation.from_quat(R.quat_to_xyzw(_random_quats(500, seed=5)))
    e = R.euler_from_dcm(rots.as_matrix())
    h, p, r = rots.as_euler("ZYX").T
    np.testing.assert_allclose(e.roll, r, atol=1e-12)
    np.testing.assert_allclose(e.pitch, p, atol=1e-12)
    np.testing.assert_allclose(e.heading, np.mod(h, 2 * np.pi), atol=1e-12)
    assert np.all((e.heading >= 0) & (e.heading < 2 * np.pi))
    assert np.all(np.abs(e.pitch) <= np.pi / 2)
    assert np.all((e.roll > -np.pi) & (e.roll <= np.pi))


def test_euler_elementary_rotations():
    """Positive roll puts the right wing down, positive pitch the nose up, heading 90 deg points East (NED/FRD)."""
    C = R.dcm_from_euler(R.Euler(roll=np.deg2rad(30.0), pitch=0.0, heading=0.0))
    right_wing_n = C @ [0.0, 1.0, 0.0]
    assert right_wing_n[2] > 0.0  # down is +D
    C = R.dcm_from_euler(R.Euler(roll=0.0, pitch=np.deg2rad(30.0), heading=0.0))
    assert (C @ [1.0, 0.0, 0.0])[2] < 0.0  # nose up is -D
    C = R.dcm_from_euler(R.Euler(roll=0.0, pitch=0.0, heading=np.pi / 2))
    np.testing.assert_allclose(C @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-np.pi + 1e-9, np.pi, allow_nan=False),
    st.floats(-np.pi / 2 + 1e-4, np.pi / 2 - 1e-4, allow_nan=False),
    st.floats(0.0, 2 * np.pi - 1e-9, allow_nan=False),
)
def test_euler_round_trip_hypothesis(roll, pitch, heading):
    e = R.Euler(roll=roll, pitch=pitch, heading=heading)
    back = R.euler_from_quat(R.quat_from_euler(e))
    # errors of the angles grow as 1/cos(pitch) towards gimbal lock: scale the tolerance
    tol = 1e-12 / np.cos(pitch)
    assert abs(np.angle(np.exp(1j * (back.roll - roll)))) < tol
    assert abs(back.pitch - pitch) < 1e-12
    assert abs(np.angle(np.exp(1j * (back.heading - heading)))) < tol


@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-8, -np.pi / 2 + 1e-10])
def test_near_gimbal_lock_the_rotation_survives(pitch):
    """At |pitch| -> 90 deg roll and heading are not separable, but the rotation must round-trip."""
    e = R.Euler(roll=0.4, pitch=pitch, heading=1.3)
    C = R.dcm_from_euler(e)
    back = R.euler_from_dcm(C)
    np.testing.assert_allclose(R.dcm_from_euler(back), C, atol=1e-7)
    assert abs(back.pitch - pitch) < 1e-7
    ref = Rotation.from_euler("ZYX", [e.heading, e.pitch, e.roll]).as_matrix()
    np.testing.assert_allclose(C, ref, atol=1e-14)


# --------------------------------------------------------------------------- algebra


def test_quat_mul_is_matrix_product():
    p = _random_quats(300, seed=6)
    q = _random_quats(300, seed=7)
    np.testing.assert_allclose(R.dcm_from_quat(R.quat_mul(p, q)), R.dcm_from_quat(p) @ R.dcm_from_quat(q), atol=1e-14)
    ref = Rotation.from_quat(R.quat_to_xyzw(p)) * Rotation.from_quat(R.quat_to_xyzw(q))
    _same_rotation(R.quat_mul(p, q), R.quat_from_xyzw(ref.as_quat()))


def test_quat_mul_chain_rule_of_frames():
    """q_ac = q_ab * q_bc, and q_ab * conj(q_ab) is the identity."""
    q_ab = _random_quats(10, seed=8)
    q_bc = _random_quats(10, seed=9)
    v_c = np.random.default_rng(10).normal(size=(10, 3))
    q_ac = R.quat_mul(q_ab, q_bc)
    np.testing.assert_allclose(R.rotate(q_ac, v_c), R.rotate(q_ab, R.rotate(q_bc, v_c)), atol=1e-13)
    ident = R.quat_mul(q_ab, R.quat_conj(q_ab))
    np.testing.assert_allclose(ident, np.tile([1.0, 0, 0, 0], (10, 1)), atol=1e-15)


def test_right_multiplication_is_body_rate_propagation():
    """q_nb * exp(theta_b / 2) rotates about the body axis: C_nb(t+dt) = C_nb(t) @ exp([theta x])."""
    q = _random_quats(1, seed=11)[0]
    theta_b = np.array([0.01, -0.02, 0.005])
    q_next = R.quat_mul(q, R.quat_from_rotvec(theta_b))
    np.testing.assert_allclose(R.dcm_from_quat(q_next), R.dcm_from_quat(q) @ R.dcm_from_rotvec(theta_b), atol=1e-14)


def test_rotate_matches_dcm_and_scipy():
    qs = _random_quats(300, seed=12)
    v = np.random.default_rng(13).normal(size=(300, 3))
    np.testing.assert_allclose(R.rotate(qs, v), np.einsum("nij,nj->ni", R.dcm_from_quat(qs), v), atol=1e-13)
    np.testing.assert_allclose(R.rotate(qs, v), Rotation.from_quat(R.quat_to_xyzw(qs)).apply(v), atol=1e-13)


def test_rotate_broadcasts_one_quaternion_over_many_vectors():
    q = _random_quats(1, seed=14)[0]
    v = np.random.default_rng(15).normal(size=(7, 3))
    np.testing.assert_allclose(R.rotate(q, v), v @ R.dcm_from_quat(q).T, atol=1e-13)


@settings(max_examples=200, deadline=None)
@given(quat_strategy, vec_strategy)
def test_rotate_preserves_length_and_conj_inverts(q, v):
    q = q / np.linalg.norm(q)
    w = R.rotate(q, v)
    np.testing.assert_allclose(np.linalg.norm(w), np.linalg.norm(v), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(R.rotate(R.quat_conj(q), w), v, atol=1e-11)


def test_quat_normalize_picks_nonnegative_scalar():
    q = np.array([[-2.0, 0.0, 0.0, 0.0], [-0.5, 0.5, 0.5, 0.5], [0.0, 0.0, 3.0, 4.0]])
    n = R.quat_normalize(q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0)
    assert np.all(n[:, 0] >= 0)
    np.testing.assert_allclose(n[0], [1.0, 0, 0, 0])
    np.testing.assert_allclose(n[2], [0.0, 0.0, 0.6, 0.8])


def test_skew_is_cross_product():
    rng = np.random.default_rng(16)
    a, b = rng.normal(size=(2, 20, 3))
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R.skew(a), b), np.cross(a, b), atol=1e-14)
    S = R.skew(a[0])
    np.testing.assert_allclose(S, -S.T)


@settings(max_examples=200, deadline=None)
@given(quat_strategy)
def test_dcm_quat_round_trip_hypothesis(q):
    q = q / np.linalg.norm(q)
    C = R.dcm_from_quat(q)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-13)
    assert np.linalg.det(C) == pytest.approx(1.0, abs=1e-13)
    _same_rotation(R.quat_from_dcm(C), q, atol=1e-12)
