"""ahrs.earth against published WGS84 values and against finite differences of its own frames.

Reference values: NIMA TR8350.2 (WGS84), table 3.3 / 3.4 and eq. 4-1 (Somigliana normal gravity),
and the free-air gradient of normal gravity, about -3.086e-6 s^-2 near 45 deg latitude.
"""

from __future__ import annotations

import numpy as np
import pytest

from ahrs import earth
from ahrs.rotations import skew

DEG = np.pi / 180.0


# --------------------------------------------------------------------------- constants and radii


def test_wgs84_derived_constants():
    assert earth.B_M == pytest.approx(6356752.314245, abs=1e-6)  # TR8350.2 table 3.3
    assert earth.E2 == pytest.approx(6.69437999014e-3, rel=1e-11)


def test_radii_at_equator_and_pole():
    r_n, r_e = earth.radii(0.0)
    assert r_e == pytest.approx(earth.A_M, abs=1e-9)
    assert r_n == pytest.approx(6335439.327, abs=1e-3)  # a (1 - e^2)
    r_n, r_e = earth.radii(np.pi / 2)
    assert r_n == pytest.approx(6399593.626, abs=1e-3)  # polar radius of curvature a^2 / b
    assert r_e == pytest.approx(6399593.626, abs=1e-3)
    assert r_n == pytest.approx(earth.A_M**2 / earth.B_M, rel=1e-14)


def test_radii_vectorized_symmetric_and_ordered():
    lat = np.linspace(-np.pi / 2, np.pi / 2, 181)
    r_n, r_e = earth.radii(lat)
    assert r_n.shape == r_e.shape == lat.shape
    np.testing.assert_allclose(r_n, r_n[::-1], rtol=1e-15)
    assert np.all(r_e >= r_n - 1e-6)  # prime vertical never smaller than meridian
    assert np.all(np.diff(r_n[90:]) > 0)  # both grow from equator to pole


def test_meridian_radius_is_arc_length_derivative():
    """R_N = ds/dlat of the meridian ellipse r(lat) = (R_E cos lat, R_E (1-e2) sin lat)."""
    lat = np.linspace(-1.4, 1.4, 29)
    h = 1e-6
    _, re_p = earth.radii(lat + h)
    _, re_m = earth.radii(lat - h)
    xp, zp = re_p * np.cos(lat + h), re_p * (1 - earth.E2) * np.sin(lat + h)
    xm, zm = re_m * np.cos(lat - h), re_m * (1 - earth.E2) * np.sin(lat - h)
    ds = np.hypot(xp - xm, zp - zm) / (2 * h)
    r_n, _ = earth.radii(lat)
    np.testing.assert_allclose(ds, r_n, rtol=1e-8)


# --------------------------------------------------------------------------- gravity


def test_normal_gravity_at_equator_and_pole():
    assert earth.gravity_magnitude(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-10)
    assert earth.gravity_magnitude(np.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-9)
    assert earth.gravity_magnitude(-np.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-9)


def test_normal_gravity_at_45_deg():
    # Somigliana closed form, TR8350.2 eq. 4-1 with its published k and e^2: 9.8061977694 m/s^2 at 45 deg
    k, e2 = 0.00193185265241, 6.69437999014e-3
    for lat_deg in (15.0, 45.0, 75.0):
        s2 = np.sin(lat_deg * DEG) ** 2
        ref = 9.7803253359 * (1 + k * s2) / np.sqrt(1 - e2 * s2)
        assert earth.gravity_magnitude(lat_deg * DEG, 0.0) == pytest.approx(ref, abs=1e-9)
    assert earth.gravity_magnitude(45 * DEG, 0.0) == pytest.approx(9.8061977694, abs=1e-9)


def test_free_air_gradient():
    g0 = earth.gravity_magnitude(45 * DEG, 0.0)
    g1 = earth.gravity_magnitude(45 * DEG, 1000.0)
    assert (g1 - g0) / 1000.0 == pytest.approx(-3.086e-6, rel=2e-3)
    # at 10 km about 0.03 m/s^2 less (the quadratic term adds ~ +7e-5 m/s^2)
    g10 = earth.gravity_magnitude(45 * DEG, 10000.0)
    assert g0 - g10 == pytest.approx(0.03079, abs=2e-4)


def test_gravity_n_points_down():
    lat = np.array([0.1, 0.7, -0.3])
    alt = np.array([0.0, 5000.0, 12000.0])
    g = earth.gravity_n(lat, alt)
    assert g.shape == (3, 3)
    np.testing.assert_array_equal(g[:, :2], 0.0)
    np.testing.assert_allclose(g[:, 2], earth.gravity_magnitude(lat, alt))
    assert np.all(g[:, 2] > 9.7)


# --------------------------------------------------------------------------- ECEF and C_ne


def test_ecef_known_points():
    np.testing.assert_allclose(earth.ecef_from_lla(0.0, 0.0, 0.0), [earth.A_M, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(earth.ecef_from_lla(0.0, np.pi / 2, 100.0), [0.0, earth.A_M + 100.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(earth.ecef_from_lla(np.pi / 2, 0.3, 1000.0), [0.0, 0.0, earth.B_M + 1000.0], atol=1e-6)
    np.testing.assert_allclose(earth.ecef_from_lla(-np.pi / 2, 0.0, 0.0), [0.0, 0.0, -earth.B_M], atol=1e-6)
    # 45 N 45 E, 1000 m (textbook value: N = a / sqrt(1 - e2/2) = 6388838.290 m)
    p = earth.ecef_from_lla(45 * DEG, 45 * DEG, 1000.0)
    np.testing.assert_allclose(p, [3194919.145, 3194919.145, 4488055.516], atol=2e-3)


def test_ecef_on_ellipsoid_and_height_along_normal():
    rng = np.random.default_rng(0)
    lat = rng.uniform(-1.5, 1.5, 100)
    lon = rng.uniform(-np.pi, np.pi, 100)
    p0 = earth.ecef_from_lla(lat, lon, np.zeros(100))
    ell = (p0[:, 0] ** 2 + p0[:, 1] ** 2) / earth.A_M**2 + p0[:, 2] ** 2 / earth.B_M**2
    np.testing.assert_allclose(ell, 1.0, atol=1e-14)
    # h moves the point along the geodetic normal, i.e. along -D of C_ne
    p1 = earth.ecef_from_lla(lat, lon, np.full(100, 1234.5))
    up_e = -earth.C_ne(lat, lon)[:, 2, :]
    np.testing.assert_allclose(p1 - p0, 1234.5 * up_e, atol=1e-7)


def test_C_ne_orthonormal_and_axes():
    rng = np.random.default_rng(1)
    lat = rng.uniform(-1.5, 1.5, 200)
    lon = rng.uniform(-np.pi, np.pi, 200)
    C = earth.C_ne(lat, lon)
    np.testing.assert_allclose(C @ np.swapaxes(C, -1, -2), np.broadcast_to(np.eye(3), C.shape), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(C), 1.0, atol=1e-14)
    # at lat = lon = 0: North = +z_e, East = +y_e, Down = -x_e
    np.testing.assert_allclose(earth.C_ne(0.0, 0.0), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-16)


def test_north_points_along_increasing_latitude():
    lat, lon, h = 0.6, -1.2, 0.0
    d = 1e-7
    dp = earth.ecef_from_lla(lat + d, lon, h) - earth.ecef_from_lla(lat - d, lon, h)
    north_e = earth.C_ne(lat, lon)[0]
    np.testing.assert_allclose(dp / np.linalg.norm(dp), north_e, atol=1e-8)
    dp = earth.ecef_from_lla(lat, lon + d, h) - earth.ecef_from_lla(lat, lon - d, h)
    np.testing.assert_allclose(dp / np.linalg.norm(dp), earth.C_ne(lat, lon)[1], atol=1e-8)


def test_C_ei_is_earth_rotation():
    """A point fixed in e moves eastward in i: C_ie = C_ei^T rotates by +angle about z."""
    ang = 0.3
    C = earth.C_ei(ang)
    np.testing.assert_allclose(C.T @ [1.0, 0.0, 0.0], [np.cos(ang), np.sin(ang), 0.0], atol=1e-15)
    np.testing.assert_allclose(C @ C.T, np.eye(3), atol=1e-15)


# --------------------------------------------------------------------------- rates


def test_earth_rate_n_is_C_ne_of_omega_ie_e():
    lat = np.linspace(-1.5, 1.5, 31)
    lon = np.full_like(lat, 0.4)
    w_n = earth.earth_rate_n(lat)
    ref = earth.C_ne(lat, lon) @ np.array([0.0, 0.0, earth.OMEGA_IE])
    np.testing.assert_allclose(w_n, ref, atol=1e-20)
    assert earth.earth_rate_n(0.5)[2] < 0  # northern hemisphere: Earth rate has an up (-D) component


@pytest.mark.parametrize(
    "v_n",
    [[200.0, 0.0, 0.0], [0.0, 250.0, 0.0], [-150.0, 120.0, 0.0], [100.0, -80.0, 30.0]],
)
def test_transport_rate_matches_finite_difference_of_C_ne(v_n):
    """d/dt C_en = C_en [omega_en_n x] with lat_dot = v_N/(R_N+h), lon_dot = v_E/((R_E+h) cos lat)."""
    lat, lon, h = 0.7, 0.2, 3000.0
    v_n = np.asarray(v_n)
    r_n, r_e = earth.radii(lat)
    lat_dot = v_n[0] / (r_n + h)
    lon_dot = v_n[1] / ((r_e + h) * np.cos(lat))
    dt = 1e-2
    C_en_p = earth.C_ne(lat + lat_dot * dt, lon + lon_dot * dt).T
    C_en_m = earth.C_ne(lat - lat_dot * dt, lon - lon_dot * dt).T
    C_en = earth.C_ne(lat, lon).T
    omega_skew = C_en.T @ (C_en_p - C_en_m) / (2 * dt)
    w = earth.transport_rate_n(lat, h, v_n)
    np.testing.assert_allclose(omega_skew, skew(w), atol=1e-11)


def test_transport_rate_signs():
    lat = 0.7
    north = earth.transport_rate_n(lat, 0.0, np.array([200.0, 0.0, 0.0]))
    assert north[0] == 0.0 and north[1] < 0.0 and north[2] == 0.0  # flying north tips n about -East
    east = earth.transport_rate_n(lat, 0.0, np.array([0.0, 200.0, 0.0]))
    assert east[0] > 0.0 and east[1] == 0.0 and east[2] < 0.0  # about +North, and up in the north
    south_hemi = earth.transport_rate_n(-lat, 0.0, np.array([0.0, 200.0, 0.0]))
    assert south_hemi[2] > 0.0
    # magnitude: 200 m/s north at sea level ~ 3.1e-5 rad/s
    assert abs(north[1]) == pytest.approx(200.0 / earth.radii(lat)[0], rel=1e-14)


def test_transport_rate_vectorized():
    lat = np.array([0.1, 0.5])
    alt = np.array([0.0, 1e4])
    v = np.array([[100.0, 0.0, 0.0], [0.0, 100.0, 0.0]])
    w = earth.transport_rate_n(lat, alt, v)
    assert w.shape == (2, 3)
    assert w[1, 0] < 100.0 / earth.A_M  # altitude lowers the rate
