"""The paper's table 3 (compass swing) as rows and a summary: light (numpy only), so that a Monte Carlo row
(:mod:`runner.campaign`) needs no plotting library; :mod:`runner.report` renders the same rows."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from runner.scoring import wrap_pi

__all__ = ["calibration_rows"]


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
