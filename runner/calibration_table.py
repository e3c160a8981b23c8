"""The paper's table 3 (compass swing) as rows and a summary, and the card's heading error against the
injected iron (what table 3 cannot show): light (numpy only), so that a Monte Carlo row
(:mod:`runner.campaign`) needs no plotting library; :mod:`runner.report` renders the same rows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from runner.scoring import wrap_pi

__all__ = ["CARD_ATTITUDES", "calibration_rows", "card_heading_error_deg", "card_truth_summary"]


def calibration_rows(rows: Sequence[tuple[float, float]]) -> tuple[list[list[Any]], dict[str, float]]:
    """Table 3: (compass heading, AHRS heading) in deg -> rows with the difference and its fixed part.

    The difference is AHRS minus compass, wrapped to (-180, 180]; the fixed offset is its mean and the
    relative error the difference minus that mean (the paper: ~0.2 deg fixed, < 0.1 deg relative).
    """
    c = np.array([r[0] for r in rows], dtype=float)
    a = np.array([r[1] for r in rows], dtype=float)
    d = np.rad2deg(wrap_pi(np.deg2rad(a - c)))
    mean = float(np.mean(d)) if d.size else float("nan")
    out = [[str(i + 1), c[i], a[i], d[i], d[i] - mean] for i in range(d.size)]
    summary = {"fixed_offset_deg": mean, "max_relative_deg": float(np.max(np.abs(d - mean))) if d.size else math.nan}
    return out, summary


#: the attitudes (name: roll, pitch in deg) at which :func:`card_truth_summary` scores the card
CARD_ATTITUDES = {"level": (0.0, 0.0), "bank60": (60.0, 0.0), "inverted": (180.0, 0.0)}


def card_heading_error_deg(A: np.ndarray, c: np.ndarray, mag, m_n: np.ndarray, roll_deg: float, pitch_deg: float,
                           heading_deg: np.ndarray) -> np.ndarray:
    """Heading error (deg, wrapped) of a deviation card ``m = A m_raw + c`` at the attitudes ``(roll, pitch,
    heading_k)`` (ZYX, deg) in the field ``m_n`` (T, NED), against the injected magnetometer errors ``mag``
    (:class:`sensors.errors.MagErrors`: ``m_raw = (I + N) C_sb ((I + S) m_b + h)``), noise-free.

    The error is the compass's heading less the true one (estimate minus truth), with the compass leveled
    by the true attitude: ``az(m_n) - az(C_nb m_card)``, ``az`` the azimuth of a field's horizontal part (a
    card field turned east by ``d`` makes the compass read ``d`` west).  The swing's table 3 compares the
    card with the swing's own attitude reference, which the card was fitted to, so it cannot show the
    reference's errors (its leveling above all) nor the iron terms that only act away from the swing's
    attitudes."""
    from ahrs.rotations import Euler, dcm_from_euler
    from sensors.magnetometer import apply_iron_and_sensor

    psi = np.radians(np.asarray(heading_deg, float))
    C_nb = dcm_from_euler(Euler(roll=np.full_like(psi, np.radians(roll_deg)),
                                pitch=np.full_like(psi, np.radians(pitch_deg)), heading=psi))  # (K, 3, 3)
    m_b = np.einsum("kji,j->ki", C_nb, np.asarray(m_n, float))
    raw = apply_iron_and_sensor(m_b, np.zeros(len(psi)), np.asarray(mag.soft_iron, float),
                                np.asarray(mag.hard_iron_b, float), [], np.asarray(mag.C_sb, float),
                                np.asarray(mag.nonorthogonality, float))  # the sensor's own model, no steps
    m_card_n = np.einsum("kij,kj->ki", C_nb, raw @ np.asarray(A, float).T + np.asarray(c, float))
    d = np.arctan2(m_n[1], m_n[0]) - np.arctan2(m_card_n[:, 1], m_card_n[:, 0])
    return np.degrees(wrap_pi(d))


def card_truth_summary(A: np.ndarray, c: np.ndarray, mag, m_n: np.ndarray, n_headings: int = 36) -> dict[str, float]:
    """RMS over ``n_headings`` evenly spaced headings of :func:`card_heading_error_deg` at each of
    :data:`CARD_ATTITUDES`: ``{"card_level_rms_deg", "card_bank60_rms_deg", "card_inverted_rms_deg"}``."""
    h = np.arange(n_headings) * 360.0 / n_headings
    return {f"card_{name}_rms_deg": float(np.sqrt(np.mean(card_heading_error_deg(A, c, mag, m_n, r, p, h) ** 2)))
            for name, (r, p) in CARD_ATTITUDES.items()}
