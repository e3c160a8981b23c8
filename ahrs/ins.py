"""The air-data-aided INS AHRS (variant ``airdata_ins``): the accelerometers integrated into a velocity that
the air data measure, instead of an acceleration model (docs/turbulence.md, "What would fix it").

Why.  The paper's filter (:mod:`ahrs.ekf`, eq. 3-8) measures the tilt with the specific force against a
model of the acceleration, ``a = V' u + omega x V u``, which takes the body rates for the rotation of the
flight path.  In gusts the airframe weathercocks and pitches at 1-3 deg/s about a path that barely turns,
an error of ``V omega`` = several m/s^2 against a model sigma of tenths.  Integrated, a gust moves the
velocity by its own size (about 1 m/s), not by ``V`` times the oscillation rate.

Nominal state: ``q_nb``; the ground velocity ``v_n`` (NED, m/s, relative to the Earth); the altitude ``h``
(m, the pressure altitude of the ISA, which the altimeter measures); latitude and longitude (rad,
dead-reckoned); the gyro bias ``b_b`` (rad/s) and scale factor ``s_b`` of :mod:`ahrs.ekf`.

Error state (24), true minus estimate except the attitude::

    dx = [eps_n (3), dv_n (3), dh, db_b (3), ds_b (3), dw_n (3), dba_b (3), dc_alpha, dc_beta, ddelta_b (3)]

``c_alpha``, ``c_beta`` (rad) are the errors of the airframe's flow-angle models (model minus truth): first-order
Gauss-Markov states (``flow_bias_tau_s``) whose variance is held at least at the square of a one-sigma that
follows the roll rate (:func:`flow_sigmas`, :func:`predict_covariance`).  The models' error is large where the
airframe rolls and turns (with error-free sensors the models alone left 0.05 deg of tilt and 0.06 of heading
error in flight 1's level turns); as states with that floor they cut flight 1's error common to all seeds
from 0.031 / 0.034 / 0.032 to 0.021 / 0.022 / 0.012 deg.  Letting the variance fall below the floor after a
roll (adding only its rise) brought that error back and took the Monte Carlo NEES inside its band on
flights 1 / 3 from 0.87 / 0.92 to 0.70 / 0.66 (seeds 1000-1019).

``ba_b`` (m/s^2) is the accelerometer bias (random walk, ``f = f_meas - ba``).  Velocity aiding makes it
observable as soon as the specific force turns relative to it; until then it is the tilt's equal
(``ba / g``) and their covariance says so.  (The acceleration-model filter of :mod:`ahrs.ekf` floors the tilt
variance at ``(sigma_ba / g)^2`` instead; in level turns that floor was 0.6 of the tilt error's variance.)

``w_n`` (m/s, NED) is the gust: the velocity of the air about the aircraft relative to the steady air mass.
The velocity ``v_n`` is relative to the steady air mass: a steady wind moves the air mass and the aircraft
alike, changes no measurement and needs no state (the transport rate it leaves out is that of the wind,
under 0.3 deg/h at 30 m/s).

with ``C_nb_est = exp([eps_n x]) C_nb_true`` as in :mod:`ahrs.ekf` (reset ``q_nb <- exp(-eps/2) q_nb``).

``delta_b`` (rad) is the harmonization residual: the rotation of the airframe's axes from the IMU's after the
measured boresight, ``C_n,body = C_n,imu (I + [delta x])``, a constant drawn at installation (one-sigma
``imu_boresight_sigma_deg`` of the metadata, 0.03 deg on the F-16).  The strapdown and the accelerometers live
in the IMU's axes; the flow angles are the airframe's, so they see it, ``v_body = v_imu + [v_imu x] delta``;
the compass sees ``delta_z``, the card's frame being the IMU's turned by it (:func:`heading_residual`).
Flying inverted turns it into twice its heading error (on flight 3 the heading error jumped by 0.04-0.15 deg
at every entry into inverted flight before it was a state).  The output is the airframe's attitude
``q_nb exp(delta / 2)``, its error ``eps_out = eps - C_nb ddelta`` (:func:`output_attitude`).  By default ``delta``
is a consider state (``InsSettings.misalignment_estimated`` False): no update corrects it, but every update
and the output covariance account for it.  The flow-angle models' errors (0.1-1 deg, correlated over whole
turns) are larger than ``delta`` (0.03 deg) and an estimated ``delta`` takes them in: measured before the
flow-error and accelerometer-bias states (seeds 1000-1019, p95 of RMS roll / pitch / heading), flight 2 went
from 0.086 / 0.070 / 0.065 to 0.107 / 0.127 / 0.153 deg with its Monte Carlo NEES inside its band 0.09 of the
time, while flight 3, with its inverted passes, gained (heading 0.114 to 0.110, NEES 0.61 to 0.70).

Strapdown, per IMU sample (increments over ``dt``)::

    phi_b = (dtheta - b dt) / (1 + s) + coning          q_nb <- exp(-omega_in_n dt) q_nb exp(phi_b)
    v_n  <- v_n + (C_nb (dv + rot dtheta x dv) / dt + g_n - (2 omega_ie_n + omega_en_n) x v_n) dt,  dv - ba dt
    h    <- h - v_D dt,   lat, lon dead-reckoned with v_n

(``C_nb`` at the start of the sample; ``rot`` 1/2 for raw increments, the first-order rotation correction).

Continuous error dynamics::

    eps'  = -omega_in_n x eps + C_nb db + C_nb diag(omega_ib_b) ds + w_g
    dv'   = [f_n x] eps - (2 omega_ie_n + omega_en_n) x dv - C_nb dba + w_v      (f_n = C_nb f_b)
    dh'   = -dv_D
    db'   = w_b,   ds' = w_s,   dba' = w_ba
    dw'   = -dw / tau_g + w_w           (a first-order Gauss-Markov gust, one-sigma sigma_g)

(``dv' = (C_true - C_est) f = -[eps x] f_n``; ``w_v`` covers the other accelerometer errors and the
strapdown's velocity approximations).

Measurements, of the air velocity ``v_a = v_n - w_n``:

* true airspeed, the air-data computer's first-order lag of ``|v_a|`` (``tas_lag_s``): residual
  ``TAS - V_lag`` formed at the sample's time, with ``V_lag`` the same lag run on the nominal ``|v_a|`` at the
  IMU rate, ``H``: ``u_n^T`` on the velocity, ``-u_n^T`` on the gust (``u_n = v_a / |v_a|``; the norm does
  not depend on the attitude);
* sideslip ``beta = asin(v_y / |v_b|)`` and angle of attack ``alpha = atan2(v_z, v_x)`` of the body air velocity
  ``v_b = C_bn v_a`` against the airframe's side-force and lift models
  (``beta_m = (W/S)/CY_beta f_y / q``, ``alpha_m = alpha0 + (W/S)/CL_alpha (-f_z) / q``, ``q = rho V^2 / 2``,
  :func:`ahrs.strapdown.flow_angles`), pseudo-measurements whose model error is correlated over
  ``flow_corr_s``: a white variance ``sigma^2 max(flow_corr_s / T, 1)`` per interval ``T``.  With
  ``dv_b = C_bn (-[v_a x] eps + dv_n - dw_n)`` (:func:`body_velocity_jacobian`, with ``delta``) their rows are
  ``d angle / d v_b`` times that;
* the barometric altitude, its static-pressure lag of ``h`` (``alt_lag_s``): residual ``alt - h_lag`` with
  the lag run on the nominal ``h``, ``H = [0, 0, 0, 0, 0, 0, 1, 0...]``.  The lag filters are exact where
  ``h + v_D lag`` is not: in a loop's pull ``lag^2 h''`` is 4 m at 0.3 s (the filter's pitch error on
  flight 3, sensor seeds 1000-1002, fell from 0.094 to 0.041 deg RMS with it).  A correction moves the
  lagged values with the unlagged ones (``h_lag += dh``, ``V_lag += u . (dv - dw)``), so that it is not
  measured a second time;
* the magnetic heading of :func:`ahrs.ekf.update_mag_heading`, a consider update that corrects ``eps_D``
  alone (neither the tilt nor the velocity, which it would otherwise turn with the deviation card's error).

After the updates the heading variance is held at the consider floor of :func:`ahrs.ekf.attitude_floor` (the
deviation card's residual); the tilt has no floor, the accelerometer bias being a state.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ahrs import earth, ekf
from ahrs.ekf import EkfSettings, Model
from ahrs.rotations import dcm_from_quat, quat_from_rotvec, quat_mul, quat_normalize, skew
from ahrs.strapdown import isa_density

N = 24
I_EPS, I_VEL, I_ALT, I_BIAS, I_SF, I_GUST = slice(0, 3), slice(3, 6), 6, slice(7, 10), slice(10, 13), slice(13, 16)
I_ABIAS, I_FLOW, I_MIS = slice(16, 19), slice(19, 21), slice(21, 24)
I_CA, I_CB = 19, 20
#: the states the heading update may correct (everything else is considered): eps_D
HEADING_CORRECTS = (2,)
MIN_TAS_UPDATE = 1.0  # m/s: below it the TAS update is skipped (its direction is not defined at rest)


@dataclasses.dataclass(frozen=True)
class InsSettings:
    """What the air-data INS assumes beyond :class:`ahrs.ekf.EkfSettings` (defaults: an F-16).

    * Airframe (the flow-angle models): ``wing_loading_kg_m2`` 416 (11.7 t over 27.9 m^2),
      ``lift_curve_slope_per_rad`` 4.2, ``sideforce_slope_per_rad`` -0.9, ``alpha_zero_lift_deg`` -1.5; the
      specific force they read is low-passed with ``flow_filter_s`` 0.3 (the short-period response: the
      lift follows the incidence, not the accelerometer pulse).
    * The one-sigma of the models' error grows with the roll rate ``p`` (interval maximum of ``|omega_x|``):
      ``sigma = sigma_0 + sigma_roll (1 - exp(-|p| / flow_roll_rate_deg_s))`` with ``alpha_sigma_deg`` 1.0
      and ``alpha_sigma_roll_deg`` 2.5, ``beta_sigma_deg`` 0.2 and ``beta_sigma_roll_deg`` 0.9,
      ``flow_roll_rate_deg_s`` 5: the model-error states (module docstring), with a correlation time of
      ``flow_bias_tau_s`` 10, their variance raised to at least ``sigma^2`` after every prediction; beyond
      them a white part, ``alpha_white_deg`` 0.2 and ``beta_white_deg`` 0.03, correlated over
      ``flow_corr_s`` 1.0.  Measured on the JSBSim
      F-16 (flights 2 and 3, the models against the true flow angles): RMS sideslip / angle-of-attack error
      0.03-0.08 / 0.5-1.0 deg below 0.3 deg/s of roll rate, 0.25-0.38 / 1.5-1.7 at 1-5 deg/s, 0.4-0.8 /
      1.6-2.9 at 5-60 deg/s, 0.9-1.1 / 3.2-4.0 above (the lift model has no pitch-rate, flap or Mach term
      and the fly-by-wire coordinates rolls with the rudder, which the side-force slope does not describe).
    * ``tas_sigma_mps`` 1.0: TAS against the air-mass speed beyond the gust states (sensor noise 0.3).
    * ``gust_sigma_mps`` 1.0 and ``gust_tau_s`` 2.0: the gust states, a first-order Gauss-Markov process per
      NED axis.  Light turbulence (MIL-F-8785C) is about 1 m/s with a length scale of 533 m above 2000 ft:
      ``L / V`` is 2 s at 270 m/s.
    * ``velocity_noise_mps2`` 0.06 plus ``velocity_noise_rel`` 0.0025 per m/s^2 of ``| |f| - g |`` (the
      interval's largest): the one-sigma of the white acceleration noise of the velocity prediction per axis,
      what the velocity does that the strapdown does not model (accelerometer noise, scale factor,
      nonlinearity and misalignment, sculling and lever-arm residuals), 0.06 in level flight, 0.085 in a 2 g
      turn, 0.16 in a 5 g loop (NEES inside its band on flights 1 / 3: 0.86 / 0.93 at 0.002, 0.87 / 0.92 at
      0.0025, 0.88 / 0.89 at 0.003).  No single sensor error dominates (flight 3: removing one group of errors at
      a time lowers the roll RMS by 0.02 deg each), so this is where their sum is carried.  Measured (seeds
      1000-1019, Monte Carlo NEES inside its band on flights 1 / 2 / 3) with a constant: 0.05 gave 0.79 /
      0.92 / 0.38, 0.07 0.84 / 0.96 / 0.56, 0.1 0.84 / 0.88 / 0.86: the aerobatic sortie needs more than the
      others.
    * ``start_velocity_sigma_mps`` 10: the start velocity comes from the air data (TAS along the aligned
      heading, the altitude rate), so that its error does not share the alignment's tilt error.
    * ``bad_accel_sigma_mps2`` 10: per axis, the acceleration uncertainty of a sample whose accelerometer
      reading is unusable (the previous specific force is held).
    * ``mag_tilt_noise_rel`` None: the compass's tilt-dependent variance of ``EkfSettings.mag_tilt_noise_rel``
      unless given (0.06-0.1 moved flight 1 / 2's NEES by under 0.02; kept for such ablations).
    * ``misalignment_estimated`` False: the harmonization residual a consider state (module docstring); True
      lets the air-data updates correct it.
    * ``accel_bias_rw_mg_rthr`` 0.1: the accelerometer bias states' random walk (mg per sqrt(h)): the bias
      follows the unit's temperature over a sortie; their initial one-sigma is ``EkfSettings.accel_bias_mg``
      with its temperature term (:func:`ahrs.ekf.accel_bias_sigma_mg`).
    * ``align_window_scatter`` True: the start's covariance includes the alignment window's scatter
      (:mod:`ahrs.alignment`; ``EkfSettings.align_window_scatter`` says why the other variants leave it out).
    """

    wing_loading_kg_m2: float = 416.0
    lift_curve_slope_per_rad: float = 4.2
    sideforce_slope_per_rad: float = -0.9
    alpha_zero_lift_deg: float = -1.5
    flow_filter_s: float = 0.3
    alpha_sigma_deg: float = 1.0
    alpha_sigma_roll_deg: float = 2.5
    beta_sigma_deg: float = 0.2
    beta_sigma_roll_deg: float = 0.9
    flow_roll_rate_deg_s: float = 5.0
    flow_corr_s: float = 1.0
    flow_bias_tau_s: float = 10.0
    alpha_white_deg: float = 0.2
    beta_white_deg: float = 0.03
    tas_sigma_mps: float = 1.0
    gust_sigma_mps: float = 1.0
    gust_tau_s: float = 2.0
    velocity_noise_mps2: float = 0.06
    velocity_noise_rel: float = 0.0025
    start_velocity_sigma_mps: float = 10.0
    bad_accel_sigma_mps2: float = 10.0
    mag_tilt_noise_rel: float | None = None
    misalignment_estimated: bool = False
    accel_bias_rw_mg_rthr: float = 0.1
    align_window_scatter: bool = True


@dataclasses.dataclass(frozen=True)
class InsModel:
    """Numeric model in SI: the shared sensor terms of :class:`ahrs.ekf.Model` plus the INS's own."""

    base: Model  # gyro noise, scale factor, magnetometer, gates, floors (ahrs.ekf.make_model)
    k_alpha: float  # rad per (m/s^2 / Pa)
    k_beta: float
    alpha0: float  # rad
    tau_flow: float  # s
    sig_alpha: float  # rad, at zero roll rate
    sig_alpha_roll: float  # rad, its growth with the roll rate
    sig_beta: float  # rad
    sig_beta_roll: float  # rad
    flow_roll_rate: float  # rad/s
    flow_corr: float  # s
    flow_tau: float  # s
    sig_alpha_white: float  # rad
    sig_beta_white: float  # rad
    r_tas: float  # (m/s)^2
    gust_var: float  # (m/s)^2, stationary variance of each gust state
    gust_tau: float  # s
    tas_lag: float  # s
    r_alt: float  # m^2
    alt_lag: float  # s
    sig_vel: float  # m/s^2: one-sigma of w_v in level flight
    sig_vel_rel: float  # its growth per m/s^2 of | |f| - g |
    v0_sigma: float  # m/s
    bad_accel_sigma: float  # m/s^2
    gate: float  # chi-square gate of the scalar air-data updates (1 dof)
    air_corrects: int = N  # the air-data updates correct states [0, air_corrects): N, or I_MIS.start (consider)
    ba_sigma: float = 0.0  # m/s^2, initial one-sigma of the accelerometer bias states
    q_ba: float = 0.0  # (m/s^2)^2 / s, their random walk


def make_ins_model(settings: EkfSettings, ins: InsSettings | None = None) -> InsModel:
    """Convert settings to SI; the scale factor is a state (``gyro_sf_init_ppm`` > 0), the heading form of the
    magnetometer update is used (the vector form would correct the tilt with the iron)."""
    s, ins = settings, InsSettings() if ins is None else ins
    for name in ("flow_filter_s", "gust_tau_s", "flow_bias_tau_s", "flow_roll_rate_deg_s"):
        if not getattr(ins, name) > 0.0:
            raise ValueError(f"InsSettings.{name}: {getattr(ins, name)!r}; allowed: > 0")
    base = ekf.make_model(dataclasses.replace(s, mag_measurement="heading"), use_maneuver=False,
                          use_airdata_mean=False, use_air_states=False)
    base = dataclasses.replace(base, tilt_floor=0.0)  # the accelerometer bias is a state, not a floor
    if ins.mag_tilt_noise_rel is not None:
        base = dataclasses.replace(base, r_mag_tilt=ins.mag_tilt_noise_rel**2)
    ws = ins.wing_loading_kg_m2
    return InsModel(
        base=base,
        k_alpha=ws / ins.lift_curve_slope_per_rad if ins.lift_curve_slope_per_rad else 0.0,
        k_beta=ws / ins.sideforce_slope_per_rad if ins.sideforce_slope_per_rad else 0.0,
        alpha0=np.radians(ins.alpha_zero_lift_deg),
        tau_flow=ins.flow_filter_s,
        sig_alpha=np.radians(ins.alpha_sigma_deg),
        sig_alpha_roll=np.radians(ins.alpha_sigma_roll_deg),
        sig_beta=np.radians(ins.beta_sigma_deg),
        sig_beta_roll=np.radians(ins.beta_sigma_roll_deg),
        flow_roll_rate=np.radians(ins.flow_roll_rate_deg_s),
        flow_corr=ins.flow_corr_s,
        flow_tau=ins.flow_bias_tau_s,
        sig_alpha_white=np.radians(ins.alpha_white_deg),
        sig_beta_white=np.radians(ins.beta_white_deg),
        r_tas=ins.tas_sigma_mps**2,
        gust_var=ins.gust_sigma_mps**2,
        gust_tau=ins.gust_tau_s,
        tas_lag=s.tas_lag_s,
        r_alt=s.alt_noise_m**2,
        alt_lag=s.alt_lag_s,
        sig_vel=ins.velocity_noise_mps2,
        sig_vel_rel=ins.velocity_noise_rel,
        v0_sigma=ins.start_velocity_sigma_mps,
        bad_accel_sigma=ins.bad_accel_sigma_mps2,
        gate=s.gate_tas_chi2,
        air_corrects=N if ins.misalignment_estimated else I_MIS.start,
        ba_sigma=s.accel_bias_mg * 1e-3 * earth.G0,
        q_ba=(ins.accel_bias_rw_mg_rthr * 1e-3 * earth.G0 / 60.0) ** 2,
    )


class InsState(NamedTuple):
    """Nominal state and the (24, 24) error covariance of
    ``[eps_n, dv_n, dh, db_b, ds_b, dw_n, dba_b, dc_alpha, dc_beta, ddelta_b]``."""

    q_nb: np.ndarray
    v_n: np.ndarray
    h: float
    lat: float
    lon: float
    bias_b: np.ndarray
    sf_b: np.ndarray
    P: np.ndarray
    w_n: np.ndarray = np.zeros(3)
    h_lag: float = 0.0  # the altimeter's lag run on h, m
    V_lag: float = 0.0  # the air-data computer's lag run on |v_a|, m/s
    mis_b: np.ndarray = np.zeros(3)  # harmonization residual delta_b, rad
    flow_err: np.ndarray = np.zeros(2)  # flow-angle model errors (c_alpha, c_beta), rad
    accel_bias_b: np.ndarray = np.zeros(3)  # accelerometer bias, m/s^2


class InsInterval(NamedTuple):
    """What the strapdown accumulated over one filter interval: ``T`` (s); ``C_int = int C_nb dt`` (s);
    ``C_phi = sum C_nb diag(phi_k)`` (rad); ``F_int = int f_n dt`` (m/s); ``omega_in_n`` (rad/s, the last);
    ``rot_sf_b`` the scale-factor-weighted signed angle (:func:`ahrs.ekf.sf_weighted_angle`); ``saturated_s``
    the time a gyro axis was clipped; ``bad_accel_s`` the time the accelerometers were unusable;
    ``roll_rate`` the largest ``|omega_x|`` (rad/s); ``accel_load`` the largest ``| |f| - g0 |`` (m/s^2);
    ``omega_ie_n`` the Earth rate (rad/s, for the Coriolis term ``2 omega_ie + omega_en = omega_in + omega_ie``)."""

    T: float
    C_int: np.ndarray
    C_phi: np.ndarray
    F_int: np.ndarray
    omega_in_n: np.ndarray
    rot_sf_b: np.ndarray
    saturated_s: float
    bad_accel_s: float
    roll_rate: float = 0.0
    accel_load: float = 0.0
    omega_ie_n: np.ndarray = np.zeros(3)


def initial_state(q_nb: np.ndarray, P_att_n: np.ndarray, V: float, hdot: float, h: float, lat: float, lon: float,
                  settings: EkfSettings, model: InsModel, mis_sigma: float = 0.0) -> InsState:
    """The start after alignment: the velocity from the air data, ``|v_h| = sqrt(V^2 - hdot^2)`` along the
    heading of body x, ``v_D = -hdot``, with ``start_velocity_sigma`` per axis; the altitude from the
    altimeter (its noise); zero gyro bias, scale factor, gust and harmonization residual with their sigmas
    (``mis_sigma``, rad per axis: the metadata's ``imu_boresight_sigma_deg``)."""
    C = dcm_from_quat(q_nb)
    psi = np.arctan2(C[1, 0], C[0, 0])
    vh = np.sqrt(max(V * V - hdot * hdot, 0.0))
    v_n = np.array([vh * np.cos(psi), vh * np.sin(psi), -hdot])
    P = np.zeros((N, N))
    P[I_EPS, I_EPS] = P_att_n
    P[I_VEL, I_VEL] = np.eye(3) * model.v0_sigma**2
    P[I_ALT, I_ALT] = model.r_alt
    P[I_BIAS, I_BIAS] = np.eye(3) * (ekf.gyro_bias_sigma_deg_hr(settings) * ekf.DEG_HR) ** 2
    P[I_SF, I_SF] = np.eye(3) * model.base.sf_init**2
    P[I_GUST, I_GUST] = np.eye(3) * model.gust_var
    P[I_ABIAS, I_ABIAS] = np.eye(3) * model.ba_sigma**2
    P[I_CA, I_CA], P[I_CB, I_CB] = np.square(flow_sigmas(0.0, model))
    P[I_MIS, I_MIS] = np.eye(3) * mis_sigma**2
    return InsState(quat_normalize(np.asarray(q_nb, float)), v_n, float(h), float(lat), float(lon), np.zeros(3),
                    np.zeros(3), P, np.zeros(3), float(h), float(np.linalg.norm(v_n)))


def nav_rates(lat: float, h: float, v_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(omega_ie_n, omega_en_n)`` (rad/s): Earth rate and transport rate at ``lat``, ``h`` with ``v_n``."""
    r_n, r_e = earth.radii(lat)
    w_ie = earth.OMEGA_IE * np.array([np.cos(lat), 0.0, -np.sin(lat)])
    w_en = np.array([v_n[1] / (r_e + h), -v_n[0] / (r_n + h), -v_n[1] * np.tan(lat) / (r_e + h)])
    return w_ie, w_en


def propagate(state: InsState, dtheta_b: np.ndarray, dtheta_prev_b: np.ndarray, dv_b: np.ndarray, dt: float,
              coning: float, rot: float) -> tuple[InsState, np.ndarray, np.ndarray, np.ndarray]:
    """One strapdown step (module docstring).  ``dtheta_prev_b`` is the previous corrected increment.

    Returns ``(state, phi_b, dtheta_b_corrected, f_n)``: the corrected rotation with coning, the corrected
    increment and the specific force in n (m/s^2) of the sample.
    """
    C0 = dcm_from_quat(state.q_nb)
    w_ie, w_en = nav_rates(state.lat, state.h, state.v_n)
    dth = (dtheta_b - state.bias_b * dt) / (1.0 + state.sf_b)
    phi = dth + coning * np.cross(dtheta_prev_b, dth)
    dv_c = dv_b - state.accel_bias_b * dt
    f_n = C0 @ (dv_c + rot * np.cross(dth, dv_c)) / dt
    g = float(earth.gravity_magnitude(state.lat, state.h))
    a_n = f_n + np.array([0.0, 0.0, g]) - np.cross(2.0 * w_ie + w_en, state.v_n)
    v_n = state.v_n + a_n * dt
    h = state.h - state.v_n[2] * dt
    r_n, r_e = earth.radii(state.lat)
    lat = state.lat + state.v_n[0] / (r_n + state.h) * dt
    lon = state.lon + state.v_n[1] / ((r_e + state.h) * np.cos(lat)) * dt
    q = quat_mul(state.q_nb, quat_from_rotvec(phi))
    q = quat_normalize(quat_mul(quat_from_rotvec(-(w_ie + w_en) * dt), q))
    return state._replace(q_nb=q, v_n=v_n, h=float(h), lat=float(lat), lon=float(lon)), phi, dth, f_n


def lag_filter(y_lag: float, y: float, dt: float, tau: float) -> float:
    """One step of the first-order lag ``y_lag' = (y - y_lag) / tau`` over ``dt`` with ``y`` held (``y`` itself
    for ``tau`` = 0)."""
    if tau <= 0.0:
        return float(y)
    return float(y_lag + (y - y_lag) * (1.0 - np.exp(-dt / tau)))


def advance_lags(state: InsState, dt: float, model: InsModel) -> InsState:
    """The air-data lags run on the nominal altitude and airspeed after a strapdown step."""
    V = float(np.linalg.norm(air_velocity_n(state)))
    return state._replace(h_lag=lag_filter(state.h_lag, state.h, dt, model.alt_lag),
                          V_lag=lag_filter(state.V_lag, V, dt, model.tas_lag))


def transition(iv: InsInterval, gust_tau: float, flow_tau: float) -> np.ndarray:
    """Phi (24, 24) over one interval: ``I + F T`` with the interval integrals, plus the second-order terms
    of what the attitude error does to the velocity within the interval (``[F x] C_int db / 2``,
    ``[F x] C_phi ds / 2``, ``dh = -T/2 ([F x] eps)_D``: 2 % of the first-order change in a 4 g pull at
    25 Hz without them, ``tests/test_ins.py``); the gust's ``exp(-T / tau_g)``."""
    Phi = np.eye(N)
    Fx = skew(iv.F_int)
    Phi[I_EPS, I_EPS] -= skew(iv.omega_in_n) * iv.T
    Phi[I_EPS, I_BIAS] = iv.C_int
    Phi[I_EPS, I_SF] = iv.C_phi
    Phi[I_VEL, I_EPS] = Fx
    Phi[I_VEL, I_VEL] -= skew(iv.omega_in_n + iv.omega_ie_n) * iv.T  # Coriolis: dv' = -(2 w_ie + w_en) x dv
    Phi[I_VEL, I_BIAS] = 0.5 * Fx @ iv.C_int
    Phi[I_VEL, I_SF] = 0.5 * Fx @ iv.C_phi
    Phi[I_ALT, I_EPS] = -0.5 * iv.T * Fx[2]
    Phi[I_ALT, 5] = -iv.T
    Phi[I_VEL, I_ABIAS] = -iv.C_int
    Phi[I_FLOW, I_FLOW] = np.eye(2) * np.exp(-iv.T / flow_tau)
    Phi[I_ALT, I_ABIAS] = 0.5 * iv.T * iv.C_int[2]
    Phi[I_GUST, I_GUST] = np.eye(3) * np.exp(-iv.T / gust_tau)
    return Phi


def process_noise(iv: InsInterval, C_nb: np.ndarray, rot_run_b: np.ndarray, model: InsModel) -> np.ndarray:
    """Q (24, 24): the attitude terms of :func:`ahrs.ekf.process_noise` (ARW, the coherent scale-factor growth
    ``C diag(max((2 R + theta) theta, 0)) C^T``, clipped rates), ``(sig_vel + rel a)^2 T`` (``a`` the largest
    ``| |f| - g |``) plus
    ``(bad_accel_sigma bad_accel_s)^2`` on the velocity, the bias and scale-factor random walks, the gust's
    ``sigma_g^2 (1 - exp(-2 T / tau_g))``."""
    m = model.base
    Q = np.zeros((N, N))
    sf = np.maximum((2.0 * rot_run_b + iv.rot_sf_b) * iv.rot_sf_b, 0.0)
    Q[I_EPS, I_EPS] = np.eye(3) * (m.q_arw * iv.T + (m.sat_sigma * iv.saturated_s) ** 2) + C_nb @ np.diag(sf) @ C_nb.T
    q_vel = (model.sig_vel + model.sig_vel_rel * iv.accel_load) ** 2
    Q[I_VEL, I_VEL] = np.eye(3) * (q_vel * iv.T + (model.bad_accel_sigma * iv.bad_accel_s) ** 2)
    Q[I_BIAS, I_BIAS] = np.eye(3) * m.q_bias_rw * iv.T
    Q[I_SF, I_SF] = np.eye(3) * m.q_sf_rw * iv.T
    Q[I_GUST, I_GUST] = np.eye(3) * model.gust_var * (1.0 - np.exp(-2.0 * iv.T / model.gust_tau))
    Q[I_ABIAS, I_ABIAS] = np.eye(3) * model.q_ba * iv.T
    sig_flow = np.array(flow_sigmas(iv.roll_rate, model))
    Q[I_FLOW, I_FLOW] = np.diag(sig_flow**2) * (1.0 - np.exp(-2.0 * iv.T / model.flow_tau))
    return Q


def predict_covariance(state: InsState, iv: InsInterval, rot_run_b: np.ndarray, model: InsModel) -> InsState:
    """``P <- Phi P Phi^T + Q`` (symmetrized), then the flow models' error variances raised to at least
    :func:`flow_sigmas` squared (a positive semi-definite addition), as the current-statistical model raises
    its maneuver variance (:func:`ahrs.ekf.predict_covariance`): the filter never takes its estimate of the
    models' error for better than the present roll rate allows.  The consequence is that the
    pseudo-measurements weigh about like white noise of that sigma per interval: the estimate of ``c`` is
    renewed, not remembered (:class:`InsSettings` has the measurements); the gust and flow-error estimates
    decay."""
    Phi = transition(iv, model.gust_tau, model.flow_tau)
    P = Phi @ state.P @ Phi.T + process_noise(iv, dcm_from_quat(state.q_nb), rot_run_b, model)
    P = 0.5 * (P + P.T)
    for i, sig in zip((I_CA, I_CB), flow_sigmas(iv.roll_rate, model), strict=True):
        P[i, i] += max(sig * sig - P[i, i], 0.0)
    return state._replace(P=P, w_n=state.w_n * np.exp(-iv.T / model.gust_tau),
                          flow_err=state.flow_err * np.exp(-iv.T / model.flow_tau))


def air_velocity_n(state: InsState) -> np.ndarray:
    """``v_a = v_n - w_n`` (m/s): the air velocity of the aircraft, NED."""
    return state.v_n - state.w_n


def body_air_velocity(state: InsState) -> np.ndarray:
    """The air velocity in the airframe's axes, ``v_body = v_imu + v_imu x delta`` with ``v_imu = C_bn v_a``."""
    v_imu = dcm_from_quat(state.q_nb).T @ air_velocity_n(state)
    return v_imu + np.cross(v_imu, state.mis_b)


def body_velocity_jacobian(q_nb: np.ndarray, v_a_n: np.ndarray, mis_b: np.ndarray) -> np.ndarray:
    """``d v_body / d dx`` (3, 24) of ``v_body = (I - [delta x]) C_bn v_a``: ``M [-C_bn [v_a x], C_bn, 0, ...,
    -C_bn, 0, 0]`` with ``M = I - [delta x]``, and ``[v_imu x]`` on ``ddelta``."""
    C_bn = dcm_from_quat(q_nb).T
    M = np.eye(3) - skew(mis_b)
    H = np.zeros((3, N))
    H[:, I_EPS] = -M @ C_bn @ skew(v_a_n)
    H[:, I_VEL] = M @ C_bn
    H[:, I_GUST] = -M @ C_bn
    H[:, I_MIS] = skew(C_bn @ v_a_n)
    return H


def output_attitude(state: InsState) -> tuple[np.ndarray, np.ndarray]:
    """The airframe's attitude and its error covariance: ``q_nb exp(delta / 2)`` and ``A P A^T`` with
    ``A = [I, 0, ..., -C_nb]`` on ``(eps, ddelta)`` (module docstring)."""
    q = quat_normalize(quat_mul(state.q_nb, quat_from_rotvec(state.mis_b)))
    A = np.zeros((3, N))
    A[:, I_EPS] = np.eye(3)
    A[:, I_MIS] = -dcm_from_quat(state.q_nb)
    return q, A @ state.P @ A.T


def flow_angles_of(v_b: np.ndarray) -> tuple[float, float]:
    """``(alpha, beta) = (atan2(v_z, v_x), asin(v_y / |v|))`` of a body velocity (rad)."""
    V = float(np.linalg.norm(v_b))
    return float(np.arctan2(v_b[2], v_b[0])), float(np.arcsin(np.clip(v_b[1] / V, -1.0, 1.0)))


def flow_angle_gradients(v_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(d alpha / d v_b, d beta / d v_b)`` (each (3,), rad per m/s) of :func:`flow_angles_of`."""
    vx, vy, vz = v_b
    vxz2 = vx * vx + vz * vz
    V2 = vxz2 + vy * vy
    d_alpha = np.array([-vz, 0.0, vx]) / vxz2
    d_beta = (np.array([0.0, 1.0, 0.0]) - vy * v_b / V2) / np.sqrt(vxz2)  # d asin(vy/V) = d(vy/V) / cos(beta)
    return d_alpha, d_beta


def model_flow_angles(f_lp_b: np.ndarray, V: float, h: float, model: InsModel) -> tuple[float, float]:
    """The airframe's ``(alpha_m, beta_m)`` (rad) from the low-passed specific force (module docstring),
    clipped to +-20 / +-10 deg."""
    q = 0.5 * isa_density(h) * V * V
    a = min(max(model.alpha0 + model.k_alpha * (-f_lp_b[2]) / q, -0.35), 0.35)
    b = min(max(model.k_beta * f_lp_b[1] / q, -0.175), 0.175)
    return float(a), float(b)


class Update(NamedTuple):
    state: InsState
    innovation: float
    nis: float
    rejected: bool


def joseph_update(state: InsState, r: float, H: np.ndarray, R: float, gate: float,
                  corrects: tuple[int, ...] | None = None) -> Update:
    """Gated scalar Joseph update of :func:`ahrs.ekf.joseph_update` for ``r ~ H dx + v``, ``v ~ N(0, R)``;
    ``corrects`` (None: all) lists the states the update may correct, the others are considered."""
    P = state.P
    PH = P @ H
    S = float(H @ PH) + R
    nis = r * r / S
    if not nis <= gate:
        return Update(state, r, nis, True)
    K = PH / S
    if corrects is not None:
        keep = np.zeros(N, bool)
        keep[list(corrects)] = True
        K = np.where(keep, K, 0.0)
    IKH = np.eye(N) - np.outer(K, H)
    P_new = IKH @ P @ IKH.T
    P_new = 0.5 * (P_new + P_new.T) + np.outer(K, K) * R
    return Update(apply_correction(state, K * r, P_new), r, nis, False)


def apply_correction(state: InsState, dx: np.ndarray, P: np.ndarray) -> InsState:
    """``q_nb <- exp(-eps/2) q_nb``; velocity, altitude, bias, scale factor and gust plus their errors; the
    lagged altitude and airspeed move with them (``h_lag += dh``, ``V_lag += u . (dv - dw)``)."""
    q = quat_normalize(quat_mul(quat_from_rotvec(-dx[I_EPS]), state.q_nb))
    v_a = air_velocity_n(state)
    nv = float(np.linalg.norm(v_a))
    dV = float(v_a @ (dx[I_VEL] - dx[I_GUST])) / nv if nv > 0.0 else 0.0
    return state._replace(q_nb=q, v_n=state.v_n + dx[I_VEL], h=state.h + float(dx[I_ALT]),
                          bias_b=state.bias_b + dx[I_BIAS], sf_b=state.sf_b + dx[I_SF], P=P,
                          w_n=state.w_n + dx[I_GUST], h_lag=state.h_lag + float(dx[I_ALT]), V_lag=state.V_lag + dV,
                          mis_b=state.mis_b + dx[I_MIS], accel_bias_b=state.accel_bias_b + dx[I_ABIAS],
                          flow_err=state.flow_err + dx[I_FLOW])


def _air(model: InsModel) -> tuple[int, ...] | None:
    """The states the air-data updates may correct (None: all)."""
    return None if model.air_corrects >= N else tuple(range(model.air_corrects))


def tas_residual(state: InsState, tas: float) -> float:
    """``TAS - V_lag`` at the sample's time (module docstring)."""
    return float(tas - state.V_lag)


def tas_jacobian(state: InsState) -> np.ndarray:
    """``d |v_a| / d dx``: ``u_n^T`` on the velocity, ``-u_n^T`` on the gust (``u_n = v_a / |v_a|``)."""
    v_a = air_velocity_n(state)
    H = np.zeros(N)
    H[I_VEL] = v_a / np.linalg.norm(v_a)
    H[I_GUST] = -H[I_VEL]
    return H


def update_tas(state: InsState, r: float, model: InsModel) -> Update:
    """TAS update with the residual of :func:`tas_residual` and :func:`tas_jacobian`; none below
    ``MIN_TAS_UPDATE`` of estimated airspeed (the direction ``u_n`` is not defined at rest)."""
    if not np.linalg.norm(air_velocity_n(state)) > MIN_TAS_UPDATE:
        return Update(state, r, float("nan"), True)
    return joseph_update(state, r, tas_jacobian(state), model.r_tas, model.gate, _air(model))


def baro_residual(state: InsState, alt: float) -> float:
    """``alt - h_lag`` at the sample's time (module docstring)."""
    return float(alt - state.h_lag)


def baro_jacobian() -> np.ndarray:
    """``d h_lag / d dx = e_h`` (a correction moves ``h_lag`` with ``h``, :func:`apply_correction`)."""
    H = np.zeros(N)
    H[I_ALT] = 1.0
    return H


def update_baro(state: InsState, r: float, model: InsModel) -> Update:
    """Altitude update with the residual of :func:`baro_residual` and :func:`baro_jacobian`."""
    return joseph_update(state, r, baro_jacobian(), model.r_alt, model.gate, _air(model))


def flow_sigmas(roll_rate: float, model: InsModel) -> tuple[float, float]:
    """``(sigma_alpha, sigma_beta)`` (rad) of the flow-angle models' error at the roll rate ``|p|`` (rad/s, the
    interval's largest): ``sigma_0 + sigma_roll (1 - exp(-|p| / p_ref))`` (:class:`InsSettings`)."""
    g = 1.0 - np.exp(-abs(roll_rate) / model.flow_roll_rate)
    return model.sig_alpha + model.sig_alpha_roll * g, model.sig_beta + model.sig_beta_roll * g


def flow_variances(T: float, model: InsModel) -> tuple[float, float]:
    """``(var_alpha, var_beta)`` (rad^2) of the white part of the flow-angle models' error beyond the
    model-error states, as the white-noise equivalent of an error correlated over ``flow_corr``:
    ``sigma_white^2 max(flow_corr / T, 1)``."""
    c = max(model.flow_corr / T, 1.0)
    return model.sig_alpha_white**2 * c, model.sig_beta_white**2 * c


def update_flow(state: InsState, f_lp_b: np.ndarray, T: float, model: InsModel) -> tuple[Update, Update]:
    """Sideslip then angle-of-attack pseudo-measurements against the airframe models (module docstring):
    ``r = angle_model - (angle(v_body) + c)``, ``H = d angle / d v_body . d v_body / d dx + e_c``, with the
    white variances of :func:`flow_variances`."""
    var_a, var_b = flow_variances(T, model)
    out = []
    for axis in ("beta", "alpha"):
        v_b = body_air_velocity(state)
        a_m, b_m = model_flow_angles(f_lp_b, float(np.linalg.norm(v_b)), state.h, model)
        a_e, b_e = flow_angles_of(v_b)
        H_a, H_b = flow_jacobians(state)
        if axis == "beta":
            res = joseph_update(state, b_m - (b_e + state.flow_err[1]), H_b, var_b, model.gate, _air(model))
        else:
            res = joseph_update(state, a_m - (a_e + state.flow_err[0]), H_a, var_a, model.gate, _air(model))
        state = res.state
        out.append(res)
    return out[0], out[1]


def flow_jacobians(state: InsState) -> tuple[np.ndarray, np.ndarray]:
    """``(H_alpha, H_beta)``: ``d (angle(v_body) + c) / d dx`` (:func:`flow_angle_gradients` times
    :func:`body_velocity_jacobian`, plus 1 on the angle's model-error state)."""
    d_a, d_b = flow_angle_gradients(body_air_velocity(state))
    Hv = body_velocity_jacobian(state.q_nb, air_velocity_n(state), state.mis_b)
    H_a, H_b = d_a @ Hv, d_b @ Hv
    H_a[I_CA] = 1.0
    H_b[I_CB] = 1.0
    return H_a, H_b


def update_heading(state: InsState, m_meas_b: np.ndarray, m_n: np.ndarray, model: InsModel,
                   timing_var: float = 0.0) -> Update:
    """Magnetic-heading consider update of :func:`ahrs.ekf.update_mag_heading`, correcting ``eps_D`` alone,
    with :func:`heading_residual` and :func:`heading_jacobian`."""
    m = model.base
    mh2 = m_n[0] ** 2 + m_n[1] ** 2
    R = ekf.mag_variance(state.q_nb, m_n, m) / mh2 + m.r_heading_floor + timing_var
    return joseph_update(state, heading_residual(state, m_meas_b, m_n), heading_jacobian(state, m_n), R,
                         m.gate_mag, corrects=HEADING_CORRECTS)


def heading_residual(state: InsState, m_meas_b: np.ndarray, m_n: np.ndarray) -> float:
    """The calibrated compass's heading against the model's, ``psi(C_nb m_b) - psi(m_n) - G delta``, with
    ``G`` the harmonization residual's columns of :func:`heading_jacobian`.

    The deviation card's heading is the airframe's (the swing's reference is the surveyed heading of the
    airframe, turned with the gyros), its tilt the IMU's (the swing levels with the accelerometers): the
    card's frame is the IMU's turned by ``delta_z`` about body z, and no other part of ``delta`` reaches the
    compass.  As in :mod:`ahrs.ekf` (:func:`ahrs.ekf.card_frame_columns`), that turn is an attitude error
    ``-C_nb (0, 0, delta_z)`` of what the compass sees: in a bank it tilts the field too, which the dip turns
    into heading.
    """
    H = heading_jacobian(state, m_n)
    return ekf.heading_residual(state.q_nb, m_meas_b, m_n) - float(H[I_MIS] @ state.mis_b)


def heading_jacobian(state: InsState, m_n: np.ndarray) -> np.ndarray:
    """``d r / d dx`` of :func:`heading_residual`: :func:`ahrs.ekf.heading_jacobian` on the attitude and
    ``-H_eps C_nb[:, 2]`` on ``delta_z`` (:func:`ahrs.ekf.card_frame_columns`)."""
    H = np.zeros(N)
    H[:3] = ekf.heading_jacobian(m_n)[0, :3]
    H[I_MIS.start + 2] = -float(H[:3] @ dcm_from_quat(state.q_nb)[:, 2])
    return H
