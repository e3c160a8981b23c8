"""The 9-state maneuvering-acceleration EKF of the paper (section 4, eq. 3-8), error-state form, with three
gyro scale-factor states, two airspeed states and three accelerometer-bias states beyond the paper.

State (eq. 5, plus ``ds_b``, the airspeed and the accelerometer bias), each block resolved as named:

    dx = [eps_n (3), db_b (3), da_b (3), ds_b (3), dV, dVd, dba_b (3), ddelta_b (3), dbeta_b (2)]

``eps_n = (eps_N, eps_E, eps_D)`` (rad) is the attitude error in NED, defined by
``C_nb_est = exp([eps_n x]) C_nb_true`` (a right-handed tilt of the estimated n-frame); it is reset to
zero after each update by ``q_nb <- exp(-eps_n/2) * q_nb``.  ``b_b`` (rad/s) is the gyro bias (random
walk) and ``da_b`` (m/s^2) the maneuvering-acceleration error of eq. 4, a first-order Gauss-Markov process
in body axes (the "current statistical" model, eq. 3-4: ``a = a_bar + da``, ``da' = -alpha da + w_a``).
``ds_b`` (dimensionless) is the error of the per-axis gyro scale-factor estimate: the gyro model is
``omega_meas = (1 + s) omega + b`` per axis, corrected as ``omega = (omega_meas - b_est) / (1 + s_est)``.
At a FOG's 200 ppm scale-factor repeatability (table 1) a 5 g loop (2 pi rad) leaves 0.07 deg of attitude
error behind, and a sortie of loops and rolls piles such errors up faster than the accelerometers, blinded by
the maneuver, can remove them: measured on flight 3, the repeatability alone is 60 % of the tilt error
of the 9-state filter.  The same rotations make ``ds_b`` observable.  The paper's 9-state filter is the
variant with these states switched off (:mod:`ahrs.variants`).
The nominal state carries ``q_nb``, the bias, the estimate of ``da_b`` and the scale-factor estimate.

Accelerometer-bias states (beyond the paper, ``use_accel_bias``, the ``paper9_sf_ba`` variant): ``ba_b``
(m/s^2, body axes, a slow random walk), with ``f_meas = f + ba``.  In straight flight a horizontal bias and a
tilt give the same reading, so the states add nothing to the tilt there; but the tilt that a body-fixed bias
makes follows gravity in body axes: rolled inverted, the same bias tilts the other way in n.  Without the
states the filter keeps the heading it took through the dip from the level tilt (the heading update pins
``eps_D - tan(dip) eps_N``) and cannot know that the tilt behind it changed sign: measured on flight 3 (seeds
1000-1019), the heading error in inverted flight, loops and Immelmanns was 2.0-2.5 times its variance, and 1.3
times without injected accelerometer bias.  The states carry the correlation; the alignment's tilt starts
correlated with them (:func:`leveling_sensitivity`).  Variants without them floor the tilt variance instead
(:func:`attitude_floor`).

The deviation card's frame (consider states, ``use_mis``, the ``paper9_sf_ba`` variant).  The card maps the
fluxgate into the axes of the swing's attitude reference, and that frame is not quite the IMU's, in which the
filter lives: a body-fixed rotation ``mu_b`` from the IMU's axes, which the compass measurement sees as an
attitude error ``-C_nb mu_b`` (the field the card returns, read in the IMU's axes, is ``C_bn (I - [C_nb mu x])
m_n``), so the heading residual gains ``-H_eps C_nb mu_b`` (``H_eps`` the attitude part of
:func:`heading_jacobian`).  Two things make ``mu_b``:

* the harmonization residual ``delta_b`` (rad), the rotation of the airframe's axes from the IMU's after the
  measured boresight, ``C_n,body = C_n,imu (I + [delta x])``, a constant of the installation (one-sigma
  ``imu_boresight_sigma_deg`` of the metadata), as in :mod:`ahrs.ins`.  The swing's heading reference is the
  surveyed heading of the airframe turned with the gyros, so the card's frame is the IMU's turned by
  ``delta_z`` about body z: ``mu_z = delta_z``.  Its heading effect changes sign when the aircraft rolls
  inverted, where the filter holds the level heading with the gyros: the error against the airframe jumps
  by twice ``delta_z`` less what the inverted compass pulls back (measured on flight 3, seeds 1000-1009: 1.5
  times the drawn ``delta_z``, 0.02-0.14 deg, at every entry into inverted flight).  The output is the
  airframe's attitude, whose error is ``eps - C_nb ddelta`` (:func:`output_covariance`);
* the swing's leveling error ``beta_b`` (rad, about body x and y): the swing levels its reference with the
  accelerometers of another turn-on (``beta = (-ba_y, ba_x) / g`` of the swing's bias), so the card's frame is
  tilted by it: ``mu_x, mu_y = beta``.  The swing's bias shares the unit's room-temperature part
  (``accel_bias_room_mg``) with the sortie's, so ``beta`` starts correlated with the bias states: at level a
  bias the swing and the sortie share tilts both alike and cancels in the compass.  Only with a card from a
  swing (``with_swing_card``, which otherwise widens the heading floor).

No update corrects these states (their estimates stay zero); every update and the output account for them.
Variants without them add ``sigma^2 I`` to the output covariance (:func:`ahrs.run.to_estimate`), which says
the same on average but not when.

Airspeed states (beyond the paper, ``use_air_states``): the true airspeed ``V`` (m/s) and its rate ``Vd``
(m/s^2), with TAS as their measurement.  The paper (and the ``paper9`` variant) takes ``Vd`` for eq. 3 from
a fixed-bandwidth tracker of TAS, whose noise (0.04 m/s^2 at 1 rad/s from 0.3 m/s of TAS noise) is pitch
noise of 0.2 deg and whose lag through a loop (``2 jerk / w``, several m/s^2) is covered only by a wider
maneuver sigma.  As states, ``Vd`` enters the accelerometer measurement through ``a_bar`` (``d a_bar / d Vd
= u``, the flow direction) and TAS through ``V``: the accelerometers give the fast part of the speed change
(the attitude known from the gyros), TAS the slow part, and a pitch error, which the x accelerometer cannot
tell from a speed change, is seen in the TAS it makes drift.  ``Vd`` is a random walk driven by the jerk,
one-sigma ``jerk_base + g |omega_nb|`` over a second (thrust and drag transients; the gravity component
along a turning flight path changes at ``g cos(gamma) gamma'``).

Continuous error dynamics (eq. 6, with the Earth/transport-rate term the paper neglects)::

    eps'  = -omega_in_n x eps + C_nb db + C_nb diag(omega_ib_b) ds + w_g
    db'   = w_b
    da'   = -alpha da + w_a
    ds'   = w_s
    dV'   = dVd,  dVd' = w_j
    dba'  = w_ba

Measurements:
    accelerometer (eq. 7): ``f_b = a_bar_b + da_b - C_bn g_n + ba_b + v_f`` so that
        ``f_meas - f_pred = C_bn [g_n x] eps + da + (d a_bar/dV) dV + (d a_bar/dVd) dVd + dba + v_f``,
        ``H = [C_bn [g_n x], 0, I, 0, d a_bar/dV, d a_bar/dVd, I]`` (the airspeed columns with airspeed
        states; the bias columns are there always, against a zero variance without the bias states);
    true airspeed (airspeed states): ``TAS = V(t_s - lag) + v_V`` at its sample time ``t_s``, with
        ``H = [0, ..., 1, -(t_end - t_s + lag)]`` against the states at the interval end ``t_end``;
    magnetometer, vector form (eq. 8): ``m_meas - C_bn m_n = -C_bn [m_n x] eps + v_m``
        (the paper writes this ``[m_b x] dp`` with the error resolved in b; with eps in n and the sign
        convention above, ``H = [-C_bn [m_n x], 0, 0] = [-[m_b x] C_bn, 0, 0]``);
    magnetometer, heading form (beyond the paper, default): the horizontal direction of
        ``C_nb m_meas`` against that of ``m_n``: ``psi_meas - psi_model = H_eps (eps - C_nb mu_b)`` with
        ``H_eps = (-m_D m_N/m_H^2, -m_D m_E/m_H^2, 1)`` and the card frame's ``mu_b = (beta_x, beta_y, delta_z)``.
        It keeps the magnetometer out of roll and pitch, where residual hard/soft iron would bias them.

Every update is a Joseph-form update with a chi-square innovation gate; the gains come from linear solves.
Settings (noise parameters, units in the names) are a frozen dataclass kept apart from the state.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from ahrs.earth import G0
from ahrs.rotations import dcm_from_quat, quat_from_rotvec, quat_mul, quat_normalize, skew

DEG = np.pi / 180.0
DEG_HR = DEG / 3600.0
DEG_RTHR = DEG / 60.0  # deg/sqrt(h) in rad/sqrt(s)
N_STATES = 22
I_EPS, I_BIAS, I_ACC, I_SF, I_AIR = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 14)
I_V, I_VD = 12, 13
I_ABIAS, I_MIS, I_LEV = slice(14, 17), slice(17, 20), slice(20, 22)
#: consider states: no update corrects them (the harmonization residual and the swing's leveling error)
CONSIDER = (17, 18, 19, 20, 21)
#: what the magnetic-heading update may leave uncorrected (a consider update), by name -> state indices; the
#: accelerometer bias is never among what it corrects: the bias is known through the tilt, which it leaves alone
HEADING_FROZEN = {"tilt": (0, 1, 14, 15, 16), "tilt_sf": (0, 1, 9, 10, 11, 12, 13, 14, 15, 16),
                  "tilt_sf_bias": (0, 1, 3, 4, 5, 9, 10, 11, 12, 13, 14, 15, 16)}
HEADING_CONSIDER = tuple(HEADING_FROZEN)  # the names, in the order the kernel's parameter encodes them
#: the magnetometer measurement forms (``EkfSettings.mag_measurement``): the heading form and eq. 8's vector
MAG_MEASUREMENTS = ("heading", "vector")


@dataclasses.dataclass(frozen=True)
class EkfSettings:
    """What the filter assumes (not what the sensors inject).  Defaults: table 1/2 grade sensors, an F-16.

    Physical grounds of the noise parameters:

    * ``gyro_arw_deg_rthr`` 0.02 deg/sqrt(h): a 0.5 deg/h class closed-loop FOG (table 1 implies it).
    * ``gyro_bias_init_deg_hr`` 0.71 and ``gyro_bias_temp_deg_hr`` 1.09: one-sigma of the turn-on bias, the
      accelerometer's rule (``accel_bias_mg`` below): the room-temperature bias 0.5 and the repeatability 0.5
      deg/h (table 1) in quadrature, and the residual of the temperature compensation, 1.09 deg/h at the ends
      of the range (``sqrt(1.2^2 - 0.5^2)``: the full-range figure 1.2 includes the room bias), taken as
      growing linearly with the log's largest departure from ``temp_ref_c`` (:func:`gyro_bias_sigma_deg_hr`):
      0.78 deg/h for a sortie that warms the unit from 20 to 44 degC, 1.30 without temperatures.  The former
      1.2 throughout claimed a start 2.4 times the injected bias variance.
    * ``gyro_bias_rw_deg_hr_rthr`` 0.3: the residual of the temperature compensation follows the warm-up of
      the block (up to ~1 deg/h over the first tens of minutes) plus bias instability and rate random walk;
      a random walk of 0.3 deg/h/sqrt(h) lets the bias move by that much in a sortie.
    * ``gyro_sf_init_ppm`` 200: one-sigma of the scale-factor repeatability (table 1), the initial
      uncertainty of the scale-factor states ``ds_b``; ``gyro_sf_rw_ppm_rthr`` 20: their random walk (the
      repeatability is a constant of a turn-on; the walk covers its slow change with temperature).
    * ``gyro_scale_factor_ppm`` 100 and ``gyro_sf_nonlinearity_ppm`` 200: what no state models, the axis
      misalignment (0.1 mrad) and the scale-factor nonlinearity (table 1: 200 ppm at full scale; an odd
      nonlinearity ``k omega |omega| / range`` is a scale error of ``k |omega| / range``, 100 ppm in a
      150 deg/s roll, 8 ppm in a 12 deg/s loop), in quadrature per sample: ``sf(omega) = hypot(sf,
      sf_nl |omega| / range)``; a variant without the scale-factor states adds the repeatability to ``sf``
      (hypot(100, 200) = 224 ppm).  The attitude error a rotation of angle ``theta`` leaves behind is
      ``sf(omega) * theta`` per axis.  The error is a
      constant of the unit, not white noise: over a maneuver its one-sigma grows like ``sf * Theta`` with the
      accumulated rotation ``Theta``, not like ``sf * sqrt(sum theta_k^2)``.  The prediction carries a leaky
      per-axis accumulation ``Theta`` (time constant ``gyro_sf_coherence_s`` 20 s, the length of a roll
      sequence or of a sustained turn, after which the accelerometer and magnetometer updates have seen
      what it did) and adds ``max((Theta + theta)^2 - Theta^2, 0)`` per interval (:func:`process_noise`), with
      the angles weighted by ``sf(omega)`` (:func:`sf_weighted_angle`).  ``Theta`` and ``theta`` are signed:
      the error of a scale factor, of an odd nonlinearity and of a misalignment all change sign with the
      rotation, so a roll back undoes what the roll did (a roll to inverted and back leaves no scale-factor
      error); the variance is never lowered (the clip keeps ``Q`` positive semi-definite, conservatively: a
      consider state would lower it).  Measured (seeds 1000-1019, flight 2): NEES inside its band 0.72 with
      ``|theta|`` against 0.87 signed, accuracy unchanged.  Measured on flights 2 and 3 (seeds
      1000-1019) against a constant 224 ppm: p95 RMS roll / pitch / heading 0.111 / 0.103 / 0.142 and 0.101 /
      0.098 / 0.118 deg (from 0.124 / 0.109 / 0.146 and 0.097 / 0.102 / 0.129), NEES inside its band 0.54 /
      0.44 of the time (from 0.32 / 0.38).
    * ``accel_noise_mps2`` 0.03: one-sigma of an interval-mean specific force error beyond the model:
      white noise and pulse quantization (1e-4 m/s per pulse over a 40 ms interval = 2.5e-3 m/s^2), the
      residual of the lever-arm compensation with rates from the gyro increments, and vibration.
    * ``accel_bias_mg`` 0.58: room bias 0.3 and repeatability 0.5 mg (table 2) in quadrature, and
      ``accel_bias_temp_mg`` 0.5, the bias stability over temperature (table 2), reached at ``temp_span_c``
      65 degC from ``temp_ref_c`` (the ends of a -40..70 degC range about 25): the filter takes the residual
      as growing linearly with the largest departure of the log's temperature from the reference (the
      whole 0.5 mg when the log carries no temperature; :func:`accel_bias_sigma_mg`), 0.15 mg for a sortie
      that warms the unit from 20 to 45 degC.  With the accelerometer-bias states (``paper9_sf_ba``, module
      docstring) this is their initial one-sigma per axis and ``accel_bias_rw_mg_rthr`` 0.1 their random
      walk (the bias follows the unit's temperature over a sortie; the air-data INS's figure).  A variant
      without the states (the paper's) bounds the tilt with it: it never claims a tilt variance below
      ``(sigma / g)^2`` about any horizontal axis (a "consider" floor in the matrix order,
      :func:`attitude_floor`), because a constant bias and a constant tilt give the same reading.  With 0.8
      mg taken whole, the cruise tilt error was half its claimed variance (flight 3, seeds 1000-1019).
    * ``heading_floor_deg`` 0.03: the same argument for heading: the compass deviation the swing leaves
      behind is constant over a sortie, so repeated magnetometer updates cannot average it away; the eps_D
      variance is floored at its square.  0.03 deg is the RMS residual of the swing at its headings (table 3;
      its maximum stays below 0.07).  A floor of 0.1 deg (the issue's bound on that maximum) held the
      heading sigma at 0.1 deg through whole sorties whose heading error was 0.04 deg RMS.
    * ``swing_level_mg`` 0.5: what the swing's residual does not show.  The swing levels its attitude
      reference with the accelerometers, and the card is fitted to agree with that reference, tilt error and
      all, so table 3 cannot see it.  The card's share of the swing's tilt error is a heading error of about
      ``tan(dip) b / g`` (0.05 deg at Beijing's 59-deg dip for ``b`` = 0.5 mg).  Measured (the swing
      calibrated with a 0.58 mg bias as its only error, 24 seeds, the card's heading error at the true
      attitude over 24 headings): 0.050 deg RMS level, 0.067 in a 60-deg bank, 0.29 inverted (0.002 / 0.016
      / 0.11 without the bias).  The sortie is another turn-on: its bias shares the unit's room-temperature
      part (0.3 mg) with the swing's, whose tilt the card then cancels in the compass, but not the turn-on
      repeatability (0.5 mg, table 2), which is this term.  ``paper9_sf_ba`` carries the swing's leveling
      error as consider states of the card's frame (module docstring), with the room part
      ``accel_bias_room_mg`` 0.3 shared with the sortie's bias states; for the variants without them
      :func:`with_swing_card` adds the level figure to ``heading_floor_deg`` when there is a card.
    * ``mag_noise_nT`` 500 and ``mag_tilt_noise_rel`` 0.03: not the fluxgate's noise (5 nT) but the deviation
      left after a ground swing, per axis, as a white-noise equivalent (:func:`mag_variance`).  Measured on
      the simulated unit (flights 2 and 3, seeds 1000-1003, calibrated field against truth) it is 30-50 nT
      in level flight, 50-90 nT at 60-90 deg of bank and up to 250 nT inverted: it grows with the chord
      ``|m| 2 sin(tilt / 2)`` between the body field and the field the swing saw at that heading, on which
      the iron the 2-D swing cannot see acts.  It is a function of the attitude, constant while the attitude
      holds, so 25 Hz samples are far from independent: a white variance that gives the same information
      over a correlation time ``tau`` is ``sigma^2 (1 + 2 tau f)``, with ``tau`` of seconds in maneuvers
      (the constant part of straight flight is the heading floor's).  500 nT and 3 % of the chord (1.5
      microtesla in a 90 deg bank of a 50 microtesla field) are these residuals at ``tau`` of 2-5 s.
      Measured on flight 3 (seeds 1000-1019, p95 of heading RMS): 0.090 deg with the former constant
      2000 nT, 0.068 with this model.

    * ``mag_heading_consider`` "tilt_sf": the states the magnetic-heading update leaves uncorrected (a
      consider update, :func:`update_mag_heading`).  The deviation the swing leaves behind changes with the
      bank and reaches the tilt through the dip; corrected scale factors carry it there too, at the next
      roll or loop (measured on flight 3, seeds 1000-1001: tilt RMS 0.20 deg when the heading update may
      correct the scale factors, 0.14 deg when it may not).  "tilt" leaves only the tilt alone (the
      paper's 9 states), "tilt_sf_bias" also the gyro bias.

    * ``airdata_bandwidth_rad_s`` 1.0: the second-order trackers that give TAS, altitude and their rates.
      Without air-data-rate lag, the TAS rate ``Vdot`` is what tells pitch from the along-track
      acceleration, so its noise is pitch noise: ``sigma_Vdot = sigma_V sqrt(w^3 / (4 f))`` (0.3 m/s TAS
      noise at 16 Hz: 0.07 m/s^2 = 0.4 deg at ``w`` = 1.5 rad/s, 0.04 m/s^2 at 1.0), against a lag of about
      ``2 / w`` seconds in the rate through speed changes, which the ``vdot_rel`` term of the maneuver sigma
      covers.  Measured (20 seeds each): 1.0 against 1.5 lowers the p95 of pitch RMS on flight 3 from 0.21
      to 0.18 deg and of roll / pitch on flight 2 from 0.17 / 0.18 to 0.13 / 0.15 deg (seeds 1000-1019), and
      from 0.23 / 0.23 to 0.16 / 0.17 deg on seeds 2000-2019, where the heading p95 rose from 0.25 to 0.31.
      With ``airspeed_states`` (the default) the tracker gives only the altitude rate, and TAS is a measurement.

    * ``airspeed_states`` True: ``V`` and ``Vd`` are filter states (module docstring); ``tas_noise_mps`` 0.3 is
      the air-data computer's datasheet noise and ``tas_lag_s`` its first-order TAS lag (from its interface
      document; 0.1 s on the simulated installation): the TAS of a loop's 10 m/s^2 speed change lags by 1 m/s,
      three sigma of its noise, which the states would otherwise read as a speed error and pass into pitch.
      ``airspeed_jerk_base_mps3`` 1.0 is the thrust / drag change over a second (an engine spooling from idle to
      military power changes thrust over mass by ~5 m/s^2 in ~5 s), ``airspeed_jerk_rel`` 1.0 takes the
      gravity component along a turning flight path (``g |omega_nb|`` bounds ``g cos(gamma) gamma'``).  The
      ``vdot_rel`` term of the maneuver sigma (the tracker's lag) is then dropped.  Measured (seeds 1000-1019,
      p95 of RMS roll / pitch / heading, deg): flight 2 0.142 / 0.144 / 0.170 with the tracker, 0.124 / 0.109 /
      0.146 with the states; flight 3 0.140 / 0.172 / 0.197 against 0.097 / 0.102 / 0.129.  Without the TAS lag
      flight 3's pitch was 0.157; keeping the ``vdot_rel`` term gave flight 3 0.126 / 0.141 / 0.175 but flight 2
      0.161 / 0.157 / 0.239.

    * ``align_duration_s`` 3 and ``align_accel_sigma_mps2`` 0.015: the in-flight alignment's window and the
      floor of what the air-data mean acceleration misses over it in steady flight (and on the ground), per axis
      (:mod:`ahrs.alignment`).  Measured on flights 1-3 (seeds 1000-1019), the start's error about the roll
      axis, where neither the TAS rate nor a turn acts, is 0.08 deg RMS (0.013 m/s^2), 0.06 of it common to
      every seed; the maneuver model's ``maneuver_sigma_base_mps2`` (0.03), used before, claimed 0.18 deg.
      ``align_window_scatter`` False: the window's own scatter (:mod:`ahrs.alignment`) is left out of the
      acceleration-model filters' start.  With it the start covers a 3-s alignment made in gusts (2.6-10 deg
      claimed, 0.4-5 deg out), but the wide tilt variance lets those filters take gust-corrupted accelerometer
      updates: on the demo in light turbulence paper9_sf's p95 tilt / heading RMS went from 4.4 / 6.2 to 15.6
      / 28.5 deg.  The air-data INS, which does not level on the accelerometers, starts with it
      (:class:`ahrs.ins.InsSettings`).

    Air-data mean acceleration (eq. 3).  The air velocity in body axes is
    ``V_b = V (cos a cos b, sin b, sin a cos b)`` with the angle of attack ``a`` and the sideslip ``b`` from
    the lift and side-force equations of the airframe, ``a = a0 + (W/S)/CL_a * (-f_z) / q``,
    ``b = (W/S)/CY_b * f_y / q`` (``q = rho(h) V^2 / 2`` from the ISA density at the pressure altitude,
    ``f`` the measured specific force, low-passed with ``aero_filter_s``).  The defaults are F-16 airframe
    data for the lift model are optional: ``wing_loading_kg_m2`` (F-16: 416 kg/m^2 at 11.7 t over 27.9 m^2,
    lift-curve slope 4.2 /rad, side-force derivative -0.9 /rad, zero-lift angle -1.5 deg); the default 0
    takes ``a = b = 0`` (velocity along body x): measured on JSBSim flights, the flow-angle rate that the
    lift model needs amplifies the accelerometer pulse quantization (1e-4 m/s) into ~0.1 m/s^2 of
    interval noise, which costs more than the better direction buys.  What the model misses (flaps,
    Mach, pitch-rate lift, the lag of the TAS-rate tracker) is the maneuvering-acceleration error ``da``
    of eq. 4: one-sigma ``base + rel * V |omega_nb| + vdot_rel * |Vdot| + udot_rel * V |u_dot|``
    (``rel`` 0.035 rad = 2 deg of angle-of-attack error turned by the rotation; ``vdot_rel`` the tracker's
    lag error; ``udot_rel`` the error of the modelled rate of change of the flow angles) with a correlation
    time of about a second (``maneuver_alpha_per_s``, the short-period mode).  ``base`` 0.03 m/s^2 also covers
    what the flow-angle model misses at low rates; 0.015 (calm air alone) gave flight 3 a better p95 of RMS
    pitch / heading (0.085 / 0.106 against 0.098 / 0.122 deg, seeds 1000-1019) and NEES inside its band
    0.97 / 0.77 of the time on flights 2 / 1 (0.89 / 0.73), but it let the deterministic error of the
    zero-angle-of-attack model through a loop into the pitch scale factor: a -73 ppm error common to every
    seed, 2.8 of its sigma (1.98 at 0.03).  Measured again on 2026-12-22 with the present filter: over 100
    seeds per flight 0.015 puts more time inside the NEES band (0.805 against 0.758 on average), but on
    seeds 1000-1019 flight 3's pitch scale factor ends at 2.75 sigma (p90; the gate is 2.5), and on those
    seeds the mean NEES is 3.7-3.8 on every flight (docs/consistency.md).

    The zero-flow-angle mean's deterministic error (``flow_sigma_wing_loading_kg_m2``, default 0: off).  With
    error-free sensors (flight 3, ``ideal_spec``) the zero-angle mean leaves 0.05 deg of tilt and 0.076 deg of
    heading error RMS, the same in every seed: a 5 g loop at 280 m/s flies at about 10 deg of angle of attack,
    and ``V omega x (0, b, a)`` is then 8 m/s^2 on the axial accelerometer, five times the ``rel`` term.  The
    lift model with its rate in the mean removes it on error-free sensors (0.021 deg), but the flow angles'
    rate takes in the accelerometers' velocity random walk (0.28 m/s^2 per 200 Hz sample): p95 roll 1.5 deg on
    flight 3 with table 2 sensors; without the rate the heading error common to every seed grew (0.12 deg
    RMS).  This setting leaves the mean alone and sizes the error instead: with the airframe's wing loading
    (and the lift and side-force slopes above) the flow angles ``(a, b)`` of the lift model, turned by the
    rotation, join the ``rel`` term in quadrature per axis, ``V (|w_y| a + |w_z| b)`` on x, ``V |w_x| a + |Vd|
    b`` on y, ``V |w_x| b + |Vd| a`` on z (:func:`ahrs.run.maneuver_sigma_b`).  Measured with 416 kg/m^2
    (seeds 1000-1019 / 2000-2019, NEES inside its band): flight 1 0.729 / 0.806, flight 2 0.874 / 0.936,
    flight 3 0.723 / 0.751 (0.677 / 0.813, 0.931 / 0.915, 0.678 / 0.737 without), flight 3's mean NEES 2.73 /
    2.53 (3.54 / 3.55) and its common error a third; but in flight 2's sustained turns the accelerometers
    lose the weight they had: p95 of RMS pitch 0.112 / 0.129 deg (0.086 / 0.093), heading 0.194 / 0.138
    (0.142 / 0.156).  Not the default for that; the error is persistent over a maneuver, which a one-second
    Gauss-Markov sigma treats as new every second (docs/consistency.md).

    The current-statistical adaptation of Zhou and Kumar (the paper's reference [4];
    ``maneuver_sigma_adapt`` ``kappa``, default 0: off): each interval's one-sigma per body axis becomes
    ``hypot(sigma_i, kappa |da_i|)`` with ``da_i`` the maneuver state's current estimate, in the process noise
    and in the variance floor (:func:`predict_covariance`).  Measured with 0.5 (seeds 1000-1019 / 2000-2019, NEES
    inside its band): flight 1 0.763 / 0.843, flight 2 0.891 / 0.736, flight 3 0.789 / 0.787 (0.677 / 0.813,
    0.931 / 0.915, 0.678 / 0.737 without): flight 3's common error falls, flight 2, whose large estimate is the
    autopilot's ``V alpha'`` that the state already tracks, turns pessimistic.  Not the default for that
    (docs/consistency.md, "A maneuver sigma that follows the current estimate").
    """

    filter_rate_hz: float = 25.0  # covariance propagation / accelerometer update rate
    gyro_arw_deg_rthr: float = 0.02
    gyro_bias_init_deg_hr: float = 0.71
    gyro_bias_temp_deg_hr: float = 1.09
    gyro_bias_rw_deg_hr_rthr: float = 0.3
    gyro_scale_factor_ppm: float = 100.0
    gyro_sf_nonlinearity_ppm: float = 200.0  # at full scale (gyro_range_deg_s), see above
    gyro_sf_init_ppm: float = 200.0
    gyro_sf_rw_ppm_rthr: float = 20.0
    gyro_sf_coherence_s: float = 20.0  # memory of the coherent scale-factor accumulation (see above)
    gyro_range_deg_s: float = 300.0  # table 1
    gyro_bandwidth_hz: float = 0.0  # first-order bandwidth of the gyros (datasheet), Hz; 0: no lag removed
    accel_bandwidth_hz: float = 0.0  # likewise the accelerometers'
    gyro_saturated_rate_sigma_deg_s: float = 30.0  # assumed rate uncertainty while an axis is clipped
    accel_noise_mps2: float = 0.03
    accel_bias_mg: float = 0.58  # room and repeatability (see the docstring)
    accel_bias_temp_mg: float = 0.5  # over temperature, at temp_span_c from temp_ref_c
    accel_bias_rw_mg_rthr: float = 0.1  # random walk of the accelerometer-bias states (see accel_bias_mg)
    accel_range_g: float = 35.0  # table 2; beyond this |f| is a unit error, not a measurement
    maneuver_alpha_per_s: float = 1.0  # maneuver frequency alpha of eq. 4
    maneuver_sigma_base_mps2: float = 0.03
    maneuver_sigma_rel: float = 0.035
    maneuver_sigma_vdot_rel: float = 0.3
    maneuver_sigma_udot_rel: float = 0.3
    wing_loading_kg_m2: float = 0.0
    lift_curve_slope_per_rad: float = 4.2
    sideforce_slope_per_rad: float = -0.9
    alpha_zero_lift_deg: float = -1.5
    aero_filter_s: float = 0.05
    flow_sigma_wing_loading_kg_m2: float = 0.0  # the airframe's, for the zero-angle model's sigma (docstring)
    maneuver_sigma_adapt: float = 0.0  # kappa: the maneuver sigma follows the current estimate (docstring); 0 off
    mag_measurement: str = "heading"  # one of MAG_MEASUREMENTS: "heading" (default) or "vector" (eq. 8)
    mag_heading_consider: str = "tilt_sf"  # what the heading update leaves alone: one of HEADING_CONSIDER
    mag_noise_nT: float = 500.0  # one-sigma per axis after calibration, level flight (see the docstring)
    mag_tilt_noise_rel: float = 0.03  # growth with the tilt from level, relative to |m| (see the docstring)
    mag_heading_floor_deg: float = 0.3
    heading_floor_deg: float = 0.03  # consider floor of the eps_D one-sigma (residual deviation card)
    swing_level_mg: float = 0.5  # the swing's leveling error the card took in (with_swing_card)
    accel_bias_room_mg: float = 0.3  # the part of the bias every turn-on shares (table 2's room bias)
    mag_norm_tolerance: float = 0.15  # relative |m| mismatch beyond which a sample is a disturbance
    mag_lockout_s: float = 5.0  # heading form: re-acquire heading after this long of gate rejections (0: never)
    mag_latency_s: float = 0.0  # serial latency of the fluxgate (sample time = arrival - latency), s
    gate_accel_chi2: float = 16.27  # 3 dof, 99.9 %
    gate_mag_chi2: float = 10.83  # 1 dof, 99.9 % (16.27 used for the vector form)
    airdata_bandwidth_rad_s: float = 1.0  # TAS / altitude trackers (see the docstring)
    airspeed_states: bool = True  # V and Vd as filter states with TAS as a measurement (module docstring)
    tas_noise_mps: float = 0.3  # one-sigma of the air-data computer's TAS (its datasheet)
    tas_lag_s: float = 0.0  # the air-data computer's TAS lag (its interface document), s
    alt_noise_m: float = 2.0  # one-sigma of its pressure altitude (datasheet; the airdata_ins variant's baro update)
    alt_lag_s: float = 0.0  # its first-order static-pressure lag (interface document), s
    airspeed_jerk_base_mps3: float = 1.0  # thrust / drag transients (see the module docstring)
    airspeed_jerk_rel: float = 1.0  # times g |omega_nb|: the gravity along a turning flight path
    gate_tas_chi2: float = 10.83  # 1 dof, 99.9 %
    align_duration_s: float = 3.0
    align_accel_sigma_mps2: float = 0.015  # the alignment's steady-flight floor (see the docstring)
    align_window_scatter: bool = False  # add the window's scatter to the alignment covariance (docstring)
    lever_arm_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # IMU position from the CG, body FRD
    gyro_bias_tc_deg_hr_per_c: tuple[float, float, float] = (0.0, 0.0, 0.0)  # temperature compensation
    accel_bias_tc_mg_per_c: tuple[float, float, float] = (0.0, 0.0, 0.0)
    temp_ref_c: float = 25.0
    temp_span_c: float = 65.0  # largest departure from temp_ref_c in the unit's temperature range, degC
    # coning/sculling compensation: None follows the log's metadata (``increments`` "raw" -> on, "rotvec" -> off)
    coning_compensation: bool | None = None


@dataclasses.dataclass(frozen=True)
class Model:
    """Numeric filter model in SI built from :class:`EkfSettings` and a variant (see :mod:`ahrs.variants`)."""

    q_arw: float  # gyro angle random walk PSD, rad^2/s
    q_bias_rw: float  # gyro bias random-walk PSD, rad^2/s^3
    sf: float  # unmodelled gyro scale-factor uncertainty (coherent process noise), dimensionless
    alpha: float  # maneuver frequency, 1/s
    sigma_man_base: float  # m/s^2
    sigma_man_rel: float
    r_accel: float  # accelerometer measurement variance, (m/s^2)^2
    r_mag: float  # magnetometer variance per axis in level flight, T^2
    r_heading_floor: float  # rad^2
    gate_accel: float
    gate_mag: float
    mag_norm_tol: float
    sat_rate: float  # rad/s
    sat_sigma: float  # rad/s
    f_max: float  # m/s^2
    use_accel: bool = True
    use_mag: bool = True
    use_maneuver: bool = True
    use_airdata_mean: bool = True
    mag_vector: bool = False
    sigma_man_vdot: float = 0.3
    sigma_man_udot: float = 0.3
    k_alpha: float = 0.0  # rad per (m/s^2 / Pa): (W/S) / CL_alpha
    k_beta: float = 0.0  # (W/S) / CY_beta
    alpha0: float = 0.0  # rad
    tau_aero: float = 0.05  # s
    sf_tau: float = 20.0  # s, memory of the coherent scale-factor accumulation
    tilt_floor: float = 0.0  # rad^2, consider floor of the eps_N / eps_E variances
    heading_floor: float = 0.0  # rad^2, consider floor of the eps_D variance
    use_sf: bool = True  # gyro scale-factor states ds_b
    sf_init: float = 0.0  # initial one-sigma of ds_b, dimensionless
    q_sf_rw: float = 0.0  # random-walk PSD of ds_b, 1/s
    heading_consider: str = "tilt_sf"  # see HEADING_CONSIDER
    mag_lockout_n: int = 0  # consecutive rejected plausible heading samples that release a lock-out (0: never)
    use_air_states: bool = False  # airspeed states V, Vd with TAS as a measurement (module docstring)
    r_tas: float = 0.09  # TAS variance, (m/s)^2
    tas_lag: float = 0.0  # s
    jerk_base: float = 1.0  # m/s^3
    jerk_rel: float = 1.0  # times g |omega_nb|
    jerk_tau: float = 1.0  # s: the jerk one-sigma is the change of Vd over this time
    gate_tas: float = 10.83
    sf_nl: float = 0.0  # unmodelled scale-factor nonlinearity at full scale, dimensionless
    rate_range: float = 1.0  # gyro range, rad/s
    r_mag_tilt: float = 0.0  # (mag_tilt_noise_rel)^2: per-axis variance per |m|^2 per 2 (1 - cos tilt)
    k_alpha_s: float = 0.0  # the lift model of the maneuver sigma's flow-angle term (zero-angle mean only)
    k_beta_s: float = 0.0
    alpha0_s: float = 0.0  # rad
    sigma_man_adapt: float = 0.0  # kappa of the current-estimate term of the maneuver sigma (EkfSettings)
    use_accel_bias: bool = False  # accelerometer-bias states ba_b (module docstring); else the tilt floor
    use_mis: bool = False  # card-frame consider states delta_b, beta_b (module docstring)
    ba_init: float = 0.0  # m/s^2, initial one-sigma of ba_b per axis
    q_ba: float = 0.0  # random-walk PSD of ba_b, (m/s^2)^2/s


def temperature_fraction(settings: EkfSettings, temp_c: np.ndarray | None = None) -> float:
    """``min(max |T - temp_ref_c| / temp_span_c, 1)`` over a log of sensor temperatures ``temp_c`` (degC, NaN
    where absent): how far into its temperature range the unit went; 1 without a finite temperature."""
    s = settings
    if temp_c is not None:
        t = np.asarray(temp_c, float)
        t = t[np.isfinite(t)]
        if t.size and s.temp_span_c > 0.0:
            return min(float(np.max(np.abs(t - s.temp_ref_c))) / s.temp_span_c, 1.0)
    return 1.0


def accel_bias_sigma_mg(settings: EkfSettings, temp_c: np.ndarray | None = None) -> float:
    """One-sigma accelerometer bias (mg) a log of sensor temperatures ``temp_c`` can have:
    ``hypot(accel_bias_mg, accel_bias_temp_mg * frac)`` with :func:`temperature_fraction` (the whole
    temperature term without a finite temperature; :class:`EkfSettings`)."""
    frac = temperature_fraction(settings, temp_c)
    return float(np.hypot(settings.accel_bias_mg, settings.accel_bias_temp_mg * frac))


def gyro_bias_sigma_deg_hr(settings: EkfSettings, temp_c: np.ndarray | None = None) -> float:
    """One-sigma turn-on gyro bias (deg/h) a log of sensor temperatures ``temp_c`` can have:
    ``hypot(gyro_bias_init_deg_hr, gyro_bias_temp_deg_hr * frac)`` (:func:`temperature_fraction`), the
    accelerometer's rule (:func:`accel_bias_sigma_mg`) for the gyro."""
    frac = temperature_fraction(settings, temp_c)
    return float(np.hypot(settings.gyro_bias_init_deg_hr, settings.gyro_bias_temp_deg_hr * frac))


def with_log_temperatures(settings: EkfSettings, temp_c: np.ndarray | None) -> EkfSettings:
    """The settings with the accelerometer and gyro bias priors a log of temperatures allows folded in
    (their temperature terms then zero): what the model, the alignment and the start take."""
    return dataclasses.replace(settings, accel_bias_mg=accel_bias_sigma_mg(settings, temp_c), accel_bias_temp_mg=0.0,
                               gyro_bias_init_deg_hr=gyro_bias_sigma_deg_hr(settings, temp_c),
                               gyro_bias_temp_deg_hr=0.0)


def with_swing_card(settings: EkfSettings, m_n: np.ndarray) -> EkfSettings:
    """The settings for a deviation card calibrated on a ground swing: the heading floor takes in the swing's
    leveling error, ``tan(dip) swing_level_mg`` (``EkfSettings.swing_level_mg``; ``m_n`` the field at the
    site, T, NED), in quadrature with the swing's residual ``heading_floor_deg`` (the term then zero)."""
    tan_dip = abs(float(m_n[2])) / float(np.hypot(m_n[0], m_n[1]))
    card_deg = np.degrees(tan_dip * settings.swing_level_mg * 1e-3)
    return dataclasses.replace(settings, heading_floor_deg=float(np.hypot(settings.heading_floor_deg, card_deg)),
                               swing_level_mg=0.0)


def make_model(settings: EkfSettings, use_accel=True, use_mag=True, use_maneuver=True, use_airdata_mean=True,
               sigma_man_base_mps2: float | None = None, sigma_man_rel: float | None = None,
               use_sf: bool = True, use_air_states: bool | None = None, use_accel_bias: bool = False,
               use_mis: bool = False) -> Model:
    """Convert settings to SI and apply variant switches (without scale-factor states, their initial
    uncertainty joins the unmodelled coherent scale-factor noise).  ``use_air_states`` None follows
    ``settings.airspeed_states``; the states need the air-data mean and the maneuver states.  Without
    accelerometer-bias states (or accelerometer updates) the tilt is floored instead (:func:`attitude_floor`)."""
    s = settings
    use_air = (s.airspeed_states if use_air_states is None else use_air_states) and use_airdata_mean \
        and use_maneuver
    ws = s.wing_loading_kg_m2
    use_sf = use_sf and s.gyro_sf_init_ppm > 0.0
    if s.mag_heading_consider not in HEADING_CONSIDER:
        raise ValueError(f"mag_heading_consider: {s.mag_heading_consider!r}; allowed: {', '.join(HEADING_CONSIDER)}")
    if s.mag_measurement not in MAG_MEASUREMENTS:
        raise ValueError(f"mag_measurement: {s.mag_measurement!r}; allowed: {', '.join(MAG_MEASUREMENTS)}")
    use_ba = use_accel_bias and use_accel
    # the flow angles of the lift model size the zero-angle mean's error; with the lift model in the mean, its
    # residual is the rel term's
    wsf = s.flow_sigma_wing_loading_kg_m2 if ws <= 0 and use_airdata_mean else 0.0
    ba_sigma = accel_bias_sigma_mg(s) * 1e-3 * G0
    sf_coherent = s.gyro_scale_factor_ppm if use_sf else float(np.hypot(s.gyro_scale_factor_ppm, s.gyro_sf_init_ppm))
    return Model(
        q_arw=(s.gyro_arw_deg_rthr * DEG_RTHR) ** 2,
        q_bias_rw=(s.gyro_bias_rw_deg_hr_rthr * DEG_HR / 60.0) ** 2,
        sf=sf_coherent * 1e-6,
        sf_nl=s.gyro_sf_nonlinearity_ppm * 1e-6,
        rate_range=s.gyro_range_deg_s * DEG,
        alpha=s.maneuver_alpha_per_s,
        sigma_man_base=s.maneuver_sigma_base_mps2 if sigma_man_base_mps2 is None else sigma_man_base_mps2,
        sigma_man_rel=s.maneuver_sigma_rel if sigma_man_rel is None else sigma_man_rel,
        r_accel=s.accel_noise_mps2**2,
        r_mag=(s.mag_noise_nT * 1e-9) ** 2,
        r_mag_tilt=s.mag_tilt_noise_rel**2,
        r_heading_floor=(s.mag_heading_floor_deg * DEG) ** 2,
        gate_accel=s.gate_accel_chi2,
        gate_mag=s.gate_mag_chi2 if s.mag_measurement == "heading" else 16.27,
        mag_norm_tol=s.mag_norm_tolerance,
        sat_rate=0.999 * s.gyro_range_deg_s * DEG,
        sat_sigma=s.gyro_saturated_rate_sigma_deg_s * DEG,
        f_max=s.accel_range_g * 9.80665,
        use_accel=use_accel,
        use_mag=use_mag,
        use_maneuver=use_maneuver,
        use_airdata_mean=use_airdata_mean,
        mag_vector=s.mag_measurement == "vector",
        sigma_man_vdot=0.0 if use_air else s.maneuver_sigma_vdot_rel,  # that term is the tracker's lag
        sigma_man_udot=s.maneuver_sigma_udot_rel,
        k_alpha=ws / s.lift_curve_slope_per_rad if ws > 0 and s.lift_curve_slope_per_rad != 0 else 0.0,
        k_beta=ws / s.sideforce_slope_per_rad if ws > 0 and s.sideforce_slope_per_rad != 0 else 0.0,
        alpha0=s.alpha_zero_lift_deg * DEG if ws > 0 else 0.0,
        tau_aero=s.aero_filter_s,
        sf_tau=s.gyro_sf_coherence_s,
        tilt_floor=(accel_bias_sigma_mg(s) * 1e-3) ** 2 if use_accel and not use_ba else 0.0,
        heading_floor=(s.heading_floor_deg * DEG) ** 2 if use_mag else 0.0,
        use_sf=use_sf,
        sf_init=s.gyro_sf_init_ppm * 1e-6 if use_sf else 0.0,
        q_sf_rw=(s.gyro_sf_rw_ppm_rthr * 1e-6 / 60.0) ** 2 if use_sf else 0.0,
        heading_consider=s.mag_heading_consider,
        mag_lockout_n=int(round(s.mag_lockout_s * s.filter_rate_hz)),
        use_air_states=use_air,
        r_tas=s.tas_noise_mps**2,
        tas_lag=s.tas_lag_s,
        jerk_base=s.airspeed_jerk_base_mps3,
        jerk_rel=s.airspeed_jerk_rel,
        jerk_tau=1.0 / s.maneuver_alpha_per_s,
        gate_tas=s.gate_tas_chi2,
        use_accel_bias=use_ba,
        use_mis=use_mis,
        k_alpha_s=wsf / s.lift_curve_slope_per_rad if wsf > 0 and s.lift_curve_slope_per_rad != 0 else 0.0,
        k_beta_s=wsf / s.sideforce_slope_per_rad if wsf > 0 and s.sideforce_slope_per_rad != 0 else 0.0,
        alpha0_s=s.alpha_zero_lift_deg * DEG if wsf > 0 else 0.0,
        sigma_man_adapt=s.maneuver_sigma_adapt,
        ba_init=ba_sigma if use_ba else 0.0,
        q_ba=(s.accel_bias_rw_mg_rthr * 1e-3 * G0 / 60.0) ** 2 if use_ba else 0.0,
    )


class EkfState(NamedTuple):
    """Nominal state and error covariance.

    q_nb: attitude body->NED (4,); bias_b: gyro bias, rad/s (3,); accel_b: estimate of da_b, m/s^2 (3,);
    P: covariance of ``[eps_n, db_b, da_b, ds_b, dV, dVd, dba_b, ddelta_b, dbeta_b]`` (22, 22) in rad^2,
    (rad/s)^2, (m/s^2)^2, 1, (m/s)^2, (m/s^2)^2, (m/s^2)^2, rad^2, rad^2; sf_b: gyro scale-factor estimate
    per body axis, dimensionless (3,);
    air: airspeed and its rate ``(V, Vd)``, m/s and m/s^2 (2,) (the airspeed states; zero without them);
    accel_bias_b: accelerometer-bias estimate, m/s^2 (3,) (zero without the states).
    """

    q_nb: np.ndarray
    bias_b: np.ndarray
    accel_b: np.ndarray
    P: np.ndarray
    sf_b: np.ndarray = np.zeros(3)
    air: np.ndarray = np.zeros(2)
    accel_bias_b: np.ndarray = np.zeros(3)


class Interval(NamedTuple):
    """What the strapdown accumulated over one filter interval (the inputs of the covariance prediction).

    T: length, s; C_int: integral of C_nb dt over it, s (3, 3); rot_sf_b: the unmodelled scale-factor
    error's signed angle per body axis, ``sum sf(omega) phi`` (:func:`sf_weighted_angle`), rad (3,);
    omega_in_n: n-frame rate, rad/s (3,); sigma_man_b: one-sigma of the maneuver-acceleration error for
    this interval, m/s^2 (3,); saturated_s: time any gyro axis was clipped, s; rot_run_b: the leaky
    accumulated |rotation| per body axis before this interval, rad (3,) (None: zero), see :func:`process_noise`;
    C_phi: ``sum_k C_nb diag(phi_k)`` over the interval's increments, rad (3, 3) (None: zero), the
    sensitivity of the attitude error to the scale-factor error ``ds_b``; sigma_jerk: one-sigma of the
    airspeed jerk for this interval, m/s^3 (airspeed states).
    """

    T: float
    C_int: np.ndarray
    rot_sf_b: np.ndarray
    omega_in_n: np.ndarray
    sigma_man_b: np.ndarray
    saturated_s: float
    rot_run_b: np.ndarray | None = None
    C_phi: np.ndarray | None = None
    sigma_jerk: float = 0.0


class UpdateResult(NamedTuple):
    state: EkfState
    innovation: np.ndarray
    nis: float
    rejected: bool


def leveling_tilt(g: float) -> np.ndarray:
    """``L`` (2, 3, rad per m/s^2): the tilt about body x and y that leveling on a level unit's accelerometers
    takes from a bias ``ba``, ``(-ba_y, ba_x) / g``."""
    return np.array([[0.0, -1.0 / g, 0.0], [1.0 / g, 0.0, 0.0]])


def leveling_sensitivity(q_nb: np.ndarray, m_n: np.ndarray, g: float, heading_from_mag: bool = True) -> np.ndarray:
    """``J = d eps_n / d ba_b`` (rad per m/s^2, (3, 3)): the attitude error an accelerometer bias ``ba_b`` gives
    an alignment that levels on the mean specific force and takes heading from the magnetometer.

    Leveling zeroes the horizontal part of the accelerometer residual (eq. 7, :func:`accel_jacobian`):
    ``C_bn [g_n x] eps + ba = 0`` about the two horizontal axes, so with ``b_n = C_nb ba``:
    ``eps_N = -b_E / g``, ``eps_E = b_N / g``.  The magnetic heading then zeroes the heading residual
    (:func:`heading_jacobian`): ``eps_D = m_D (m_N eps_N + m_E eps_E) / m_H^2``; without a magnetometer heading
    the heading row is zero.  The vertical component of the bias does not tilt."""
    C = dcm_from_quat(q_nb)
    L = np.vstack([leveling_tilt(g), np.zeros(3)])
    if heading_from_mag:
        mh2 = m_n[0] ** 2 + m_n[1] ** 2
        L[2] = m_n[2] * (m_n[0] * L[0] + m_n[1] * L[1]) / mh2
    return L @ C


def initial_state(q_nb: np.ndarray, P_att_n: np.ndarray, settings: EkfSettings, model: Model,
                  air0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
                  leveling: np.ndarray | None = None, mis_sigma: float = 0.0, m_n: np.ndarray | None = None,
                  swing_card: bool = False) -> EkfState:
    """State after alignment: zero bias, maneuver error and scale factor, the alignment's attitude covariance;
    with airspeed states ``air0 = (V, Vd, var_V, var_Vd)`` from the alignment window's TAS fit.

    The start's attitude error is ``eps = eps_0 + J_b ba + J_mu mu`` over independent ``eps_0`` (covariance
    ``P_att_n``) and the states it depends on, and ``P`` is the covariance of that linear map:

    * with accelerometer-bias states, ``P_att_n`` is the alignment's covariance without the bias's share and
      ``leveling`` its sensitivity to the bias, ``J_b`` (:func:`leveling_sensitivity`; None: uncorrelated);
    * with the card-frame states (module docstring) and a heading from the magnetometer (``m_n``, the field, T,
      given), the alignment zeroed the heading residual ``H_eps (eps - C_nb mu)``, so ``eps_D`` gains
      ``H_eps C_nb mu``.  ``mis_sigma`` (rad per axis) is the harmonization residual's one-sigma;
      ``swing_card`` True gives the swing's leveling error ``beta`` its prior, ``(room^2 + swing_level^2)``
      per axis (mg as mrad), correlated with the bias states through the shared room-temperature bias:
      ``Cov(beta, ba) = L room^2`` with ``beta = L ba_swing``, ``L = [[0, -1/g, 0], [1/g, 0, 0]]``.
    """
    n_src = 3 + 3 + 3 + 2  # eps_0, ba, delta, beta
    S = np.zeros((n_src, n_src))
    S[:3, :3] = P_att_n
    T = np.zeros((N_STATES, n_src))
    T[I_EPS, :3] = np.eye(3)
    if model.use_accel_bias:
        S[3:6, 3:6] = np.eye(3) * model.ba_init**2
        T[I_ABIAS, 3:6] = np.eye(3)
        if leveling is not None:
            T[I_EPS, 3:6] = np.asarray(leveling, float)
    if model.use_mis:
        S[6:9, 6:9] = np.eye(3) * mis_sigma**2
        T[I_MIS, 6:9] = np.eye(3)
        T[I_LEV, 9:11] = np.eye(2)
        if swing_card:
            room = settings.accel_bias_room_mg * 1e-3 * G0
            S[9:11, 9:11] = np.eye(2) * ((settings.accel_bias_room_mg**2 + settings.swing_level_mg**2) * 1e-6)
            if model.use_accel_bias:
                S[9:11, 3:6] = leveling_tilt(G0) * room**2
                S[3:6, 9:11] = S[9:11, 3:6].T
        if m_n is not None:
            G = heading_jacobian(m_n)[0, :3] @ dcm_from_quat(q_nb)  # d eps_D / d mu
            T[2, 8] = G[2]
            T[2, 9:11] = G[:2]
    P = T @ S @ T.T
    P[I_BIAS, I_BIAS] = np.eye(3) * (gyro_bias_sigma_deg_hr(settings) * DEG_HR) ** 2
    P[I_ACC, I_ACC] = np.eye(3) * (model.sigma_man_base**2 if model.use_maneuver else 0.0)
    P[I_SF, I_SF] = np.eye(3) * model.sf_init**2
    air = np.zeros(2)
    if model.use_air_states:
        air = np.array([air0[0], air0[1]], float)
        P[I_V, I_V], P[I_VD, I_VD] = air0[2], air0[3]
    return EkfState(quat_normalize(np.asarray(q_nb, float)), np.zeros(3), np.zeros(3), 0.5 * (P + P.T), np.zeros(3),
                    air, np.zeros(3))


def propagate_attitude(state: EkfState, dtheta_b: np.ndarray, dtheta_prev_b: np.ndarray, omega_in_n: np.ndarray,
                       dt: float, coning: float = 1.0 / 12.0) -> tuple[EkfState, np.ndarray]:
    """Strapdown step of the nominal attitude with bias and scale factor removed (see :mod:`ahrs.strapdown`).

    Returns the new state and the corrected increment ``phi_b`` (rad, coning included),
    ``dtheta = (dtheta_meas - b dt) / (1 + s)`` per axis.  ``dtheta_prev_b`` must already be corrected.
    """
    dth = (dtheta_b - state.bias_b * dt) / (1.0 + state.sf_b)
    phi = dth + coning * np.cross(dtheta_prev_b, dth)
    q = quat_mul(state.q_nb, quat_from_rotvec(phi))
    q = quat_normalize(quat_mul(quat_from_rotvec(-omega_in_n * dt), q))
    return state._replace(q_nb=q), phi


def transition(iv: Interval, model: Model) -> np.ndarray:
    """State-transition matrix Phi (22, 22) over one interval (eq. 6 discretized to first order)."""
    Phi = np.eye(N_STATES)
    Phi[I_EPS, I_EPS] -= skew(iv.omega_in_n) * iv.T
    Phi[I_EPS, I_BIAS] = iv.C_int
    if model.use_sf and iv.C_phi is not None:
        Phi[I_EPS, I_SF] = iv.C_phi
    Phi[I_ACC, I_ACC] = np.eye(3) * np.exp(-model.alpha * iv.T) if model.use_maneuver else 0.0
    if model.use_air_states:
        Phi[I_V, I_VD] = iv.T
    return Phi


def process_noise(iv: Interval, C_nb: np.ndarray, model: Model) -> np.ndarray:
    """Discrete process noise Q (22, 22) of one interval.

    ARW ``q_arw T``, scale-factor uncertainty ``C_nb diag(max((R + rot_sf_b)^2 - R^2, 0)) C_bn`` with
    ``R = rot_run_b`` (signed coherent growth over a maneuver, see :class:`EkfSettings`), clipped-rate
    uncertainty ``sat_sigma^2 saturated_s^2``, bias random walk ``q_bias_rw T``, the Gauss-Markov
    ``sigma_man^2 (1 - exp(-2 alpha T))``, the scale-factor random walk ``q_sf_rw T``, the airspeed's
    jerk, white with PSD ``q = sigma_jerk^2 jerk_tau``: ``q [[T^3/3, T^2/2], [T^2/2, T]]`` on ``(dV, dVd)``,
    and the accelerometer bias's random walk ``q_ba T``.
    """
    Q = np.zeros((N_STATES, N_STATES))
    run = np.zeros(3) if iv.rot_run_b is None else iv.rot_run_b
    sf = np.maximum((2.0 * run + iv.rot_sf_b) * iv.rot_sf_b, 0.0)
    Q[I_EPS, I_EPS] = np.eye(3) * (model.q_arw * iv.T + (model.sat_sigma * iv.saturated_s) ** 2) \
        + C_nb @ np.diag(sf) @ C_nb.T
    Q[I_BIAS, I_BIAS] = np.eye(3) * model.q_bias_rw * iv.T
    Q[I_SF, I_SF] = np.eye(3) * model.q_sf_rw * iv.T
    Q[I_ABIAS, I_ABIAS] = np.eye(3) * model.q_ba * iv.T
    if model.use_maneuver:
        Q[I_ACC, I_ACC] = np.diag(iv.sigma_man_b**2) * (1.0 - np.exp(-2.0 * model.alpha * iv.T))
    if model.use_air_states:
        q, T = iv.sigma_jerk**2 * model.jerk_tau, iv.T
        Q[I_AIR, I_AIR] = q * np.array([[T**3 / 3.0, T**2 / 2.0], [T**2 / 2.0, T]])
    return Q


def predict_covariance(state: EkfState, iv: Interval, model: Model) -> EkfState:
    """``P <- Phi P Phi^T + Q``; ``da <- exp(-alpha T) da``; then each ``da`` variance is raised to at least
    ``sigma_man^2`` (the current-statistical adaptation: the variance follows the present maneuver)."""
    C_nb = dcm_from_quat(state.q_nb)
    Phi = transition(iv, model)
    if model.sigma_man_adapt > 0.0 and model.use_maneuver:  # the current estimate's term (EkfSettings)
        iv = iv._replace(sigma_man_b=np.hypot(iv.sigma_man_b, model.sigma_man_adapt * state.accel_b))
    P = Phi @ state.P @ Phi.T + process_noise(iv, C_nb, model)
    idx = np.arange(6, 9)  # (the 6-state variant keeps sigma_man^2 here as extra accelerometer noise)
    P[idx, idx] += np.maximum(iv.sigma_man_b**2 - P[idx, idx], 0.0)
    P = 0.5 * (P + P.T)
    accel = state.accel_b * np.exp(-model.alpha * iv.T) if model.use_maneuver else np.zeros(3)
    return state._replace(P=P, accel_b=accel)


def sf_weighted_angle(phi_b: np.ndarray, omega_b: np.ndarray, model: Model) -> np.ndarray:
    """Per body axis, the signed attitude error one increment ``phi_b`` (rad) leaves through the unmodelled scale
    factor, ``hypot(sf, sf_nl |omega| / range) phi`` (rad; ``omega_b`` the rate, rad/s; :class:`EkfSettings`)."""
    return np.asarray(phi_b, float) * np.sqrt(model.sf**2 + (model.sf_nl * np.abs(omega_b) / model.rate_range) ** 2)


def next_rot_run(rot_run_b: np.ndarray, rot_sf_b: np.ndarray, T: float, model: Model) -> np.ndarray:
    """Leaky accumulation of the signed weighted rotation per body axis: ``(R + rot_sf_b) exp(-T / sf_tau)`` (rad)."""
    return (rot_run_b + rot_sf_b) * np.exp(-T / model.sf_tau)


def attitude_floor(P: np.ndarray, model: Model) -> np.ndarray:
    """Consider floors of the attitude variances (after the updates of an interval).

    The horizontal block is raised to ``P[eps_N, eps_E] >= tilt_floor I`` in the matrix order (its variance
    in every horizontal direction, not only along N and E), ``P[eps_D] >= heading_floor`` (rad^2): errors
    that are constant over a sortie (accelerometer bias against tilt, residual compass deviation against
    heading, see :class:`EkfSettings`) are not states (the tilt floor is zero for a model with
    accelerometer-bias states), and no number of updates can make the attitude better known than they
    allow.  The bias is a body-fixed vector of any direction, so the tilt it leaves has the floor's variance
    about every horizontal axis.  A floor on the two diagonal entries alone left the block
    correlated below it: on flight 1 (seeds 1000-1019) its smaller eigenvalue was a median 0.6-0.7 of the
    floor in cruise and in level turns.  The raise is ``V diag(max(f - l, 0))
    V^T`` over the block's eigenpairs ``(l, V)``, a positive semi-definite addition, so ``P`` stays a
    covariance (:func:`ahrs.scalar_ops.tilt_floor_2x2` is the kernels' closed form of it).
    """
    P = P.copy()
    if model.tilt_floor > 0.0:
        lam, V = np.linalg.eigh(P[:2, :2])
        P[:2, :2] += V @ np.diag(np.maximum(model.tilt_floor - lam, 0.0)) @ V.T
    P[2, 2] += max(model.heading_floor - P[2, 2], 0.0)
    return P


def predict(state: EkfState, dtheta_b: np.ndarray, dtheta_prev_b: np.ndarray, dt: float, omega_in_n: np.ndarray,
            sigma_man_b: np.ndarray, model: Model) -> EkfState:
    """One-sample prediction (attitude and covariance), for use outside the decimated loop."""
    new, phi = propagate_attitude(state, dtheta_b, dtheta_prev_b, omega_in_n, dt)
    C = dcm_from_quat(new.q_nb)
    iv = Interval(dt, C * dt, sf_weighted_angle(phi, phi / dt, model), omega_in_n, sigma_man_b,
                  dt if np.any(np.abs(dtheta_b) > model.sat_rate * dt) else 0.0, None, C * phi[None, :])
    return predict_covariance(new, iv, model)


def accel_jacobian(q_nb: np.ndarray, g_n: np.ndarray, dabar_dair_b: np.ndarray | None = None) -> np.ndarray:
    """H (3, 22) of eq. 7: ``[C_bn [g_n x], 0, I, 0, d a_bar/dV, d a_bar/dVd, I, 0]``; ``dabar_dair_b`` (3, 2)
    are the airspeed columns (interval means, body axes), zero without airspeed states."""
    H = np.zeros((3, N_STATES))
    H[:, I_EPS] = dcm_from_quat(q_nb).T @ skew(g_n)
    H[:, I_ACC] = np.eye(3)
    H[:, I_ABIAS] = np.eye(3)
    if dabar_dair_b is not None:
        H[:, I_AIR] = dabar_dair_b
    return H


def card_frame_columns(H_eps: np.ndarray, C_nb: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Fill the card-frame columns of a magnetometer Jacobian ``H`` (m, N) from its attitude part ``H_eps``
    (m, 3): the card's frame rotated by ``mu_b = (beta_x, beta_y, delta_z)`` is an attitude error ``-C_nb mu_b``
    (module docstring), so ``d r / d delta_z = -H_eps C_nb[:, 2]``, ``d r / d beta = -H_eps C_nb[:, :2]``."""
    G = -H_eps @ C_nb
    H[:, 19] = G[:, 2]
    H[:, I_LEV] = G[:, :2]
    return H


def mag_jacobian(q_nb: np.ndarray, m_n: np.ndarray) -> np.ndarray:
    """H (3, 22) of eq. 8 (vector form): ``-C_bn [m_n x]`` on ``eps`` and the card frame's columns
    (:func:`card_frame_columns`)."""
    H = np.zeros((3, N_STATES))
    C = dcm_from_quat(q_nb)
    H[:, I_EPS] = -C.T @ skew(m_n)
    return card_frame_columns(H[:, I_EPS], C, H)


def heading_jacobian(m_n: np.ndarray, q_nb: np.ndarray | None = None) -> np.ndarray:
    """H (1, 22) of the magnetic-heading measurement: ``[-m_D m_N/m_H^2, -m_D m_E/m_H^2, 1, 0, ...]`` on
    ``eps`` and the card frame's columns (:func:`card_frame_columns`; zero without ``q_nb``)."""
    mh2 = m_n[0] ** 2 + m_n[1] ** 2
    H = np.zeros((1, N_STATES))
    H[0, 0] = -m_n[2] * m_n[0] / mh2
    H[0, 1] = -m_n[2] * m_n[1] / mh2
    H[0, 2] = 1.0
    if q_nb is not None:
        card_frame_columns(H[:, I_EPS], dcm_from_quat(q_nb), H)
    return H


def output_covariance(P: np.ndarray, q_nb: np.ndarray) -> np.ndarray:
    """The covariance (3, 3) of the airframe's attitude error ``eps - C_nb ddelta`` (module docstring):
    ``A P A^T`` with ``A = [I, 0, ..., -C_nb]`` on ``(eps, ddelta)``."""
    A = np.zeros((3, N_STATES))
    A[:, I_EPS] = np.eye(3)
    A[:, I_MIS] = -dcm_from_quat(q_nb)
    return A @ P @ A.T


def predicted_specific_force(state: EkfState, a_bar_b: np.ndarray, g_n: np.ndarray) -> np.ndarray:
    """``f_pred = a_bar_b + da_b - C_bn g_n + ba_b`` (m/s^2), eq. 7 with the accelerometer bias."""
    return a_bar_b + state.accel_b - dcm_from_quat(state.q_nb).T @ g_n + state.accel_bias_b


def joseph_update(state: EkfState, r: np.ndarray, H: np.ndarray, R: np.ndarray, gate: float,
                  frozen: tuple[int, ...] = ()) -> UpdateResult:
    """Gated Joseph-form update for an innovation ``r = z - h(x)`` with ``r ~ H dx + v``, ``v ~ N(0, R)``.

    Steps: innovation covariance ``S = H P H^T + R``; normalized innovation squared ``r^T S^-1 r`` (solve)
    against ``gate``; gain ``K = P H^T S^-1`` (solve); correction ``dx = K r``; Joseph covariance
    ``(I - K H) P (I - K H)^T + K R K^T``; reset of ``eps`` into ``q_nb``.

    ``frozen`` lists states the update must not correct (a Schmidt "consider" update): their gain rows are
    zeroed, and so are those of the consider states (``CONSIDER``) in every update.  The Joseph form is the
    exact covariance for any gain, so ``P`` stays consistent.
    """
    P = state.P
    S = H @ P @ H.T + R
    nis = float(r @ np.linalg.solve(S, r))
    if not np.isfinite(nis) or nis > gate:
        return UpdateResult(state, r, nis, True)
    K = np.linalg.solve(S, H @ P).T
    K[list(frozen) + list(CONSIDER), :] = 0.0
    dx = K @ r
    IKH = np.eye(N_STATES) - K @ H
    P_new = IKH @ P @ IKH.T + K @ R @ K.T
    return UpdateResult(apply_correction(state, dx, 0.5 * (P_new + P_new.T)), r, nis, False)


def apply_correction(state: EkfState, dx: np.ndarray, P: np.ndarray) -> EkfState:
    """Inject an error-state correction: ``q_nb <- exp(-eps/2) * q_nb``, ``b += db``, ``da += dda``, ``s += ds``,
    ``(V, Vd) += (dV, dVd)``, ``ba += dba``."""
    q = quat_normalize(quat_mul(quat_from_rotvec(-dx[I_EPS]), state.q_nb))
    return EkfState(q, state.bias_b + dx[I_BIAS], state.accel_b + dx[I_ACC], P, state.sf_b + dx[I_SF],
                    state.air + dx[I_AIR], state.accel_bias_b + dx[I_ABIAS])


def update_accel(state: EkfState, f_meas_b: np.ndarray, a_bar_b: np.ndarray, g_n: np.ndarray,
                 model: Model, dabar_dair_b: np.ndarray | None = None) -> UpdateResult:
    """Accelerometer update, eq. 7 (f in m/s^2, g_n normal gravity in NED); ``dabar_dair_b`` (3, 2): the
    sensitivity of the interval's mean ``a_bar_b`` to ``(V, Vd)`` (airspeed states)."""
    r = f_meas_b - predicted_specific_force(state, a_bar_b, g_n)
    H = accel_jacobian(state.q_nb, g_n, dabar_dair_b if model.use_air_states else None)
    if not model.use_maneuver:
        H[:, I_ACC] = 0.0
    R = np.eye(3) * model.r_accel
    if not model.use_maneuver:  # the 6-state variant carries the maneuver error as measurement noise
        R = R + np.diag(np.diag(state.P[I_ACC, I_ACC]))
    return joseph_update(state, r, H, R, model.gate_accel)


def update_tas(state: EkfState, tas_residual: float, to_end_s: float, model: Model) -> UpdateResult:
    """True-airspeed update (airspeed states): ``r = TAS - (V(t_s) - Vd lag)`` formed at the sample time
    ``t_s`` with the nominal airspeed then, ``H = [0, ..., 1, -(to_end_s + lag)]`` against the states at the
    interval end (``to_end_s = t_end - t_s``), ``R = tas_noise^2``."""
    H = np.zeros((1, N_STATES))
    H[0, I_V] = 1.0
    H[0, I_VD] = -(to_end_s + model.tas_lag)
    return joseph_update(state, np.array([tas_residual]), H, np.array([[model.r_tas]]), model.gate_tas)


def mag_variance(q_nb: np.ndarray, m_n: np.ndarray, model: Model) -> float:
    """Per-axis variance of the calibrated magnetometer (T^2): ``r_mag + r_mag_tilt |m|^2 2 (1 - cos tilt)``,
    ``cos tilt = C_nb[2, 2]`` (body z against the local vertical).  ``2 (1 - cos tilt)`` is the squared chord
    ``|m_b - m_b,level|^2 / |m|^2`` between the body field and its level-flight value at the same heading: the
    residual iron error acts on that change (:class:`EkfSettings`, ``mag_noise_nT``)."""
    c22 = dcm_from_quat(q_nb)[2, 2]
    return float(model.r_mag + model.r_mag_tilt * float(m_n @ m_n) * 2.0 * (1.0 - c22))


def update_mag(state: EkfState, m_meas_b: np.ndarray, m_n: np.ndarray, model: Model,
               timing_var: float = 0.0) -> UpdateResult:
    """Magnetometer vector update, eq. 8 (T): ``r = m_meas - C_bn m_n``.

    ``timing_var`` (rad^2): variance of the rotation over the uncertain sample instant (``(|omega| sigma_t)^2``),
    added as ``|m|^2 timing_var`` per axis.
    """
    r = m_meas_b - dcm_from_quat(state.q_nb).T @ m_n
    R = np.eye(3) * (mag_variance(state.q_nb, m_n, model) + float(m_n @ m_n) * timing_var)
    return joseph_update(state, r, mag_jacobian(state.q_nb, m_n), R, model.gate_mag)


def heading_residual(q_nb: np.ndarray, m_meas_b: np.ndarray, m_n: np.ndarray) -> float:
    """``psi_meas - psi_model`` (rad, wrapped to (-pi, pi]) of the horizontal field direction in n."""
    mm = dcm_from_quat(q_nb) @ m_meas_b
    d = np.arctan2(mm[1], mm[0]) - np.arctan2(m_n[1], m_n[0])
    return float(np.arctan2(np.sin(d), np.cos(d)))


def update_mag_heading(state: EkfState, m_meas_b: np.ndarray, m_n: np.ndarray, model: Model,
                       timing_var: float = 0.0) -> UpdateResult:
    """Magnetic-heading update (scalar): variance ``r / m_H^2 + r_heading_floor + timing_var`` with the per-axis
    variance ``r`` of :func:`mag_variance`
    (``timing_var``, rad^2: the rotation over the uncertain sample instant, see :func:`update_mag`).

    The measurement depends on the tilt (through the dip, ``H`` below), but it corrects neither the tilt nor
    (by default) the gyro scale factors: their rows of the gain are zeroed (a consider update, Joseph form;
    ``EkfSettings.mag_heading_consider``).
    The compass error left after the swing is a body-fixed deviation of about a microtesla (see
    :class:`EkfSettings`) that changes sign with the bank; through the dip (``m_D / m_H`` ~ 1.7 at mid
    latitudes) a degree of such heading error would otherwise be booked as tilt, which the accelerometers
    measure far better."""
    r = np.array([heading_residual(state.q_nb, m_meas_b, m_n)])
    mh2 = m_n[0] ** 2 + m_n[1] ** 2
    R = np.array([[mag_variance(state.q_nb, m_n, model) / mh2 + model.r_heading_floor + timing_var]])
    frozen = HEADING_FROZEN[model.heading_consider]
    return joseph_update(state, r, heading_jacobian(m_n, state.q_nb), R, model.gate_mag, frozen=frozen)


def release_heading_lockout(P: np.ndarray, r_heading: float, n_rejected: int, model: Model) -> tuple[np.ndarray, int]:
    """Heading re-acquisition: ``(P, n_rejected)`` after one more gate rejection of a plausible heading sample.

    A heading error beyond the gate (a tilt excursion booked through the dip, a gyro fault) makes every
    later magnetometer sample fail the gate too: the heading is lost for good.  After ``mag_lockout_n``
    consecutive rejections (``EkfSettings.mag_lockout_s``) the heading variance is raised by the squared
    innovation, a positive semi-definite addition, so that the next sample passes the gate and the filter
    takes the magnetometer's heading again (what the yaw resets of PX4 and ArduPilot do).  Returns the
    (possibly raised) covariance and the new count (0 after a release).
    """
    n = n_rejected + 1
    if model.mag_lockout_n <= 0 or n < model.mag_lockout_n:
        return P, n
    P = P.copy()
    P[2, 2] += r_heading * r_heading
    return P, 0


def track_heading_lockout(res, r_heading: float, n_rejected: int, model: Model):
    """A heading update's result with :func:`release_heading_lockout` applied: after a rejection the
    (possibly raised) covariance replaces the state's, after an acceptance the count restarts.  ``res`` is any
    update result with ``state`` (carrying ``P``) and ``rejected`` (:class:`UpdateResult`, :class:`ahrs.ins.Update`);
    returns ``(res, n_rejected)``."""
    if not res.rejected:
        return res, 0
    P, n = release_heading_lockout(res.state.P, r_heading, n_rejected, model)
    return res._replace(state=res.state._replace(P=P)), n


def mag_plausible(m_meas_b: np.ndarray, m_n: np.ndarray, model: Model) -> bool:
    """False for a missing sample or one whose magnitude departs from the model's by more than the tolerance."""
    if not np.all(np.isfinite(m_meas_b)):
        return False
    nm, nn = np.linalg.norm(m_meas_b), np.linalg.norm(m_n)
    return bool(abs(nm - nn) <= model.mag_norm_tol * nn)
