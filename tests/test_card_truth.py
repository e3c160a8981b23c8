"""The deviation card scored against the injected iron (runner.calibration_table.card_heading_error_deg):
what the swing's table 3 cannot show.  Known answers: an exact card reads no error at any attitude; a hard
iron the card leaves out, and a vertical coupling the card cancels only at level, give the heading errors
that follow from the geometry."""

import numpy as np
import pytest

from ahrs import geomag
from runner.calibration_table import CARD_ATTITUDES, card_heading_error_deg, card_truth_summary
from sensors.errors import MagErrors
from sensors.magnetometer import apply_iron_and_sensor

M_N = geomag.field_n(np.radians(40.08), np.radians(116.58), 5000.0, 2026.45)  # dip about 59 deg
M_H = float(np.hypot(M_N[0], M_N[1]))
HEADINGS = np.arange(0.0, 360.0, 5.0)


def _errors(rng=None, soft=None, hard=(0.0, 0.0, 0.0)) -> MagErrors:
    if rng is not None:
        small = lambda s: rng.normal(0.0, s, (3, 3))  # noqa: E731
        ang = rng.normal(0.0, 0.01, 3)
        C_sb = np.eye(3) + np.array([[0, -ang[2], ang[1]], [ang[2], 0, -ang[0]], [-ang[1], ang[0], 0]])
        u, _, vt = np.linalg.svd(C_sb)
        return MagErrors(C_sb=u @ vt, nonorthogonality=np.triu(small(1e-3), 1), hard_iron_b=rng.normal(0, 2e-6, 3),
                         soft_iron=small(0.02), lever_arm_b=np.zeros(3), latency_s=0.0, load_steps=[])
    return MagErrors(C_sb=np.eye(3), nonorthogonality=np.zeros((3, 3)), hard_iron_b=np.asarray(hard, float),
                     soft_iron=np.zeros((3, 3)) if soft is None else soft, lever_arm_b=np.zeros(3), latency_s=0.0,
                     load_steps=[])


def test_a_card_fitted_to_the_sensor_model_reads_no_error_anywhere():
    """The card least-squares fitted to raw fields made by the sensor model itself
    (sensors.magnetometer.apply_iron_and_sensor) is exact: no heading error level, banked or inverted."""
    rng = np.random.default_rng(7)
    mag = _errors(rng)
    m_b = rng.normal(0.0, 50e-6, (200, 3))
    raw = apply_iron_and_sensor(m_b, np.zeros(200), mag.soft_iron, mag.hard_iron_b, [], mag.C_sb,
                                mag.nonorthogonality)
    X = np.hstack([raw, np.ones((200, 1))])
    sol, *_ = np.linalg.lstsq(X, m_b, rcond=None)
    A, c = sol[:3].T, sol[3]
    for roll, pitch in [(0, 0), (60, 0), (180, 0), (20, 70), (-120, -30)]:
        assert np.max(np.abs(card_heading_error_deg(A, c, mag, M_N, roll, pitch, HEADINGS))) < 1e-7
    # and the identity card on the same unit is far off (the errors are real)
    assert card_truth_summary(np.eye(3), np.zeros(3), mag, M_N)["card_level_rms_deg"] > 0.5


def test_the_error_is_what_a_tilt_compensated_compass_reads_wrong():
    """Signed, at banked and pitched attitudes and headings across +-180 deg: the compass heading of the
    card's body field (ahrs.compass_cal.tilt_compensated_heading_deg, leveled with the true roll and pitch)
    less the true heading."""
    from ahrs.compass_cal import tilt_compensated_heading_deg
    from ahrs.rotations import Euler, dcm_from_euler

    rng = np.random.default_rng(3)
    mag = _errors(rng)
    A, c = np.eye(3) + rng.normal(0.0, 0.01, (3, 3)), rng.normal(0.0, 0.5e-6, 3)  # a card that is off
    heads = np.array([-179.5, -120.0, -30.0, 0.0, 45.0, 135.0, 179.5])
    for roll, pitch in [(20.0, 40.0), (-120.0, -30.0), (75.0, 10.0), (0.0, 0.0)]:
        e = card_heading_error_deg(A, c, mag, M_N, roll, pitch, heads)
        C_nb = dcm_from_euler(Euler(roll=np.full(heads.size, np.radians(roll)),
                                    pitch=np.full(heads.size, np.radians(pitch)), heading=np.radians(heads)))
        m_b = np.einsum("kji,j->ki", C_nb, M_N)
        raw = apply_iron_and_sensor(m_b, np.zeros(heads.size), mag.soft_iron, mag.hard_iron_b, [], mag.C_sb,
                                    mag.nonorthogonality)
        compass = tilt_compensated_heading_deg(raw @ A.T + c, np.radians(roll), np.radians(pitch), M_N)
        ref = (compass - heads + 180.0) % 360.0 - 180.0
        assert np.max(np.abs(e - ref)) < 1e-9, (roll, pitch)
        assert np.max(np.abs(e)) > 0.1  # the card is off by tenths of a degree: a sign error would show


def test_a_horizontal_hard_iron_left_in_is_a_first_harmonic_of_the_heading():
    """A body-y offset ``h`` turns the card's field with the aircraft: at level the compass errs by
    ``-(h / m_H) cos(psi - D)`` (``D`` the declination: the field's azimuth), RMS ``h / (m_H sqrt 2)``."""
    h = 50e-9  # 50 nT
    e = card_heading_error_deg(np.eye(3), np.zeros(3), _errors(hard=(0.0, h, 0.0)), M_N, 0.0, 0.0, HEADINGS)
    dec = np.arctan2(M_N[1], M_N[0])
    expect = -np.degrees(h / M_H) * np.cos(np.radians(HEADINGS) - dec)
    assert np.max(np.abs(e - expect)) < 1e-3 * np.degrees(h / M_H)  # second order in h / m_H
    assert np.sqrt(np.mean(e**2)) == pytest.approx(np.degrees(h / M_H) / np.sqrt(2.0), rel=0.01)


def test_a_vertical_coupling_cancelled_at_level_doubles_inverted():
    """Soft iron coupling the body-z field into body y (``k``) with a card whose offset cancels it at level
    (``c_y = -k m_D``, what a level swing fits): no error level, ``2 k m_D`` of body-y error inverted."""
    k = 3e-3
    soft = np.zeros((3, 3))
    soft[1, 2] = k
    card_c = np.array([0.0, -k * M_N[2], 0.0])
    mag = _errors(soft=soft)
    s = card_truth_summary(np.eye(3), card_c, mag, M_N, n_headings=72)
    assert s["card_level_rms_deg"] < 1e-9
    assert s["card_inverted_rms_deg"] == pytest.approx(np.degrees(2 * k * abs(M_N[2]) / M_H) / np.sqrt(2.0), rel=0.02)
    assert 0.0 < s["card_bank60_rms_deg"] < s["card_inverted_rms_deg"]
    assert set(s) == {f"card_{a}_rms_deg" for a in CARD_ATTITUDES}
