"""Named filter variants for ablation: what each part of the design buys.

``paper9`` (default)
    The 9-state EKF of eq. 5-8 with the air-data mean acceleration (eq. 3) and the maneuver states (eq. 4).
``no_maneuver_states``
    Six states (attitude, gyro bias): the maneuver-acceleration error is not estimated; its one-sigma is
    carried as extra accelerometer noise instead.
``no_airdata_mean``
    Nine states but ``a_bar = 0``: the maneuver states must carry the whole maneuver acceleration
    (the plain current-statistical model; its one-sigma follows ``| |f| - g |``).
``gyro_only``
    Strapdown from the alignment on, no accelerometer or magnetometer updates.
"""

from __future__ import annotations

from ahrs.ekf import EkfSettings, Model, make_model

VARIANTS = ("paper9", "no_maneuver_states", "no_airdata_mean", "gyro_only")


def model_for(variant: str, settings: EkfSettings | None = None) -> Model:
    """The numeric :class:`ahrs.ekf.Model` of a named variant; ValueError names the allowed ones."""
    s = EkfSettings() if settings is None else settings
    if variant == "paper9":
        return make_model(s)
    if variant == "no_maneuver_states":
        return make_model(s, use_maneuver=False)
    if variant == "no_airdata_mean":
        return make_model(s, use_airdata_mean=False, sigma_man_rel=1.0)
    if variant == "gyro_only":
        return make_model(s, use_accel=False, use_mag=False)
    raise ValueError(f"unknown AHRS variant {variant!r}; allowed: {', '.join(VARIANTS)}")
