"""Named filter variants for ablation: what each part of the design buys.

``paper9_sf`` (default, :data:`DEFAULT_VARIANT`)
    The paper's 9-state EKF plus three gyro scale-factor states and the airspeed states (:mod:`ahrs.ekf`):
    what a FOG AHRS for fighter maneuvers needs beyond the paper (at 200 ppm repeatability a 5 g loop leaves
    0.07 deg behind; TAS as a measurement of V and Vd instead of a tracker's noisy, lagging rate).
``paper9_sf_ba``
    ``paper9_sf`` plus three accelerometer-bias states (instead of the tilt floor) and the deviation card's
    frame as consider states: the harmonization residual and the swing's leveling error (:mod:`ahrs.ekf`).
    A body-fixed accelerometer bias and the compass's airframe heading both change sign in the n frame when
    the aircraft rolls inverted, which floors cannot say.  Not the default: measured on flights 1-3 (seeds
    1000-1019 and 2000-2019) its Monte Carlo NEES is inside its band 0.857 / 0.479, 0.970 / 0.912 and 0.449 /
    0.341 of the time, against paper9_sf's 0.677 / 0.813, 0.931 / 0.915 and 0.678 / 0.737: flight 1 and 2
    gain on the first set, and flight 3 is left with the zero-flow-angle model's deterministic error, which
    the floors partly covered (docs/consistency.md).
``paper9``
    The 9-state EKF of eq. 5-8 with the air-data mean acceleration (eq. 3) and the maneuver states (eq. 4);
    the scale-factor repeatability is carried as coherent process noise instead of states, and ``Vd`` comes
    from the fixed-bandwidth TAS tracker.
``no_maneuver_states``
    Six states (attitude, gyro bias): the maneuver-acceleration error is not estimated; its one-sigma is
    carried as extra accelerometer noise instead.  Without air data that one-sigma follows the acceleration of
    level flight, ``base + rel sqrt(|f|^2 - g^2)``: a multirotor's thrust is along body z, so a lean of
    ``tilt`` accelerates it horizontally by ``g tan(tilt)`` while ``| |f| - g |`` (the least ``|a|`` can be)
    is second order in the tilt (ArduCopter log: pitch RMS 4.25 -> 3.64 deg, PX4 log unchanged).
``no_airdata_mean``
    Nine states but ``a_bar = 0``: the maneuver states must carry the whole maneuver acceleration
    (the plain current-statistical model; its one-sigma follows ``| |f| - g |``).
``gyro_only``
    Strapdown from the alignment on, no accelerometer or magnetometer updates.
``airdata_ins``
    Not an ablation of the paper's filter but its alternative (:mod:`ahrs.ins`): the accelerometers
    integrated into a ground velocity that TAS, the airframe's flow-angle models and the altimeter measure,
    with no acceleration model to break in turbulence (docs/turbulence.md).  Needs true airspeed.

Every variant but ``paper9_sf`` and ``paper9_sf_ba`` runs without the scale-factor and airspeed states (the
paper's state vector),
so that the ablation table shows what each part buys against the paper's filter.
"""

from __future__ import annotations

import dataclasses

from ahrs.ekf import EkfSettings, Model, make_model

VARIANTS = ("paper9_sf", "paper9_sf_ba", "paper9", "no_maneuver_states", "no_airdata_mean", "gyro_only",
            "airdata_ins")
DEFAULT_VARIANT = "paper9_sf"
INS_VARIANT = "airdata_ins"


def model_for(variant: str, settings: EkfSettings | None = None) -> Model:
    """The numeric :class:`ahrs.ekf.Model` of a named variant; ValueError names the allowed ones."""
    s = EkfSettings() if settings is None else settings
    if variant == "paper9_sf":
        return make_model(s)
    if variant == "paper9_sf_ba":
        return make_model(s, use_accel_bias=True, use_mis=True)
    paper = dict(use_sf=False)  # the paper's state vector
    if variant == "paper9":
        return make_model(s, use_air_states=False, **paper)
    if variant == "no_maneuver_states":
        return make_model(s, use_maneuver=False, **paper)
    if variant == "no_airdata_mean":
        return make_model(s, use_airdata_mean=False, sigma_man_rel=1.0, **paper)
    if variant == "gyro_only":
        return make_model(s, use_accel=False, use_mag=False, **paper)
    if variant == INS_VARIANT:  # the model of its in-flight alignment; the INS's own: ahrs.ins.make_ins_model
        return make_model(s)
    raise ValueError(f"unknown AHRS variant {variant!r}; allowed: {', '.join(VARIANTS)}")


def without_airdata(model: Model) -> Model:
    """The model for a log that carries no airspeed: the air-data mean of eq. 3 cannot be formed, so the
    maneuver states carry the whole acceleration, with the one-sigma of ``no_airdata_mean``
    (``base + | |f| - g |``) instead of the air-data one (``base`` alone when ``V`` = 0)."""
    if not model.use_airdata_mean:
        return model
    return dataclasses.replace(model, use_airdata_mean=False, sigma_man_rel=1.0, use_air_states=False)
