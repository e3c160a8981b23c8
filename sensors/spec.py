"""Sensor parameter sets: every row of the paper's tables 1 and 2, plus what a real unit also has.

These are *specifications*: the statistics from which :func:`sensors.synthesize.synthesize` draws one
unit's errors for one run (the draws are recorded in :class:`sensors.errors.RealizedErrors`).  They are
neither the truth nor what the filter assumes.  Values carry their unit in the name because they sit at
the boundary (YAML files, datasheets); :mod:`sensors.synthesize` converts them to SI once.

Interpretation of the datasheet rows
------------------------------------
* Every "bias", "repeatability" and "scale factor" row is taken as the **one-sigma** of a zero-mean
  Gaussian draw, independent per axis (the usual reading of a tactical-grade datasheet in simulation).
* FOG "room-temperature bias" (table 1, 0.5 deg/h): the residual constant bias at 25 degC after the
  factory calibration; drawn once per unit (one seed is one unit).
* FOG "bias repeatability" (0.5 deg/h): the turn-on to turn-on bias, drawn per power-on of the unit (a
  seed's ``turn_on``, :func:`sensors.synthesize.synthesize`), added to the above.
* FOG "full-temperature-range bias" (1.2 deg/h): the *compensated* bias anywhere in -40..+70 degC.
  It includes the room-temperature part, so the temperature-dependent residual has the one-sigma
  ``sqrt(1.2^2 - 0.5^2) = 1.09 deg/h`` at the ends of the range (quadratic in temperature, see
  :class:`TemperatureSpec`).  The unit's own temperature compensation (the paper's DSP does it before
  the strapdown) removes the raw thermal sensitivity down to this residual.
* Accelerometer "bias" (table 2, 0.3 mg) and "bias repeatability" (0.5 mg) as for the FOG.
  "Bias stability" (0.5 mg): a quartz pendulous accelerometer's in-run stability at constant
  temperature is tens of micro-g (its Allan floor, :attr:`AccelSpec.bias_instability_mg`), so a 0.5 mg
  stability figure can only describe the in-run excursion over the operating conditions: it is modelled
  as the one-sigma of the compensated temperature residual at the ends of the range.
* "Scale-factor repeatability" (200 / 300 ppm): a per-axis scale-factor error drawn per power-on.
* "Scale-factor nonlinearity" (200 / 300 ppm): the deviation from the linear fit reaches this
  fraction of the reading at full scale.  The FOG's is odd, ``d_omega = k omega |omega| / range``; the
  quartz accelerometer's is its second-order coefficient, ``d_f = k f^2 / range`` (300 ppm at 35 g is
  K2 = 8.6 micro-g/g^2, typical of a Q-Flex class sensor).
* "Range" (300 deg/s, 35 g): the output saturates per sensor axis; an overrange flag is raised on every
  IMU sample whose interval contained a saturated sub-step.
* "Bandwidth > 100 Hz": a first-order low-pass of the sensed rate and specific force with a -3 dB
  frequency of :attr:`GyroSpec.bandwidth_hz` (150 Hz default, i.e. comfortably "> 100 Hz").
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Vec3 = tuple[float, float, float]


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class GyroSpec(_Spec):
    """Closed-loop interferometric FOG triad (paper table 1) and the errors every real unit also has.

    Defaults beyond table 1 are those of a medium-accuracy (0.5 deg/h class) closed-loop FOG:

    * ``arw_deg_rthr`` = 0.02 deg/sqrt(h): with 10 s smoothing this contributes 0.38 deg/h, consistent
      with a 0.5 deg/h bias-stability rating (a noisier gyro could not meet table 1 at all).
    * ``bias_instability_deg_hr`` = 0.1 deg/h (the Allan floor is 0.664 times this, IEEE 952), a
      fifth of the room-temperature bias, typical of 0.5 deg/h FOGs.
    * ``rrw_deg_hr_rthr`` = 0.1 deg/h/sqrt(h): the bias wanders by 0.1 deg/h in an hour.
    * ``misalignment_mrad`` = 0.1 mrad (20 arcsec) per off-diagonal element: axis non-orthogonality and
      misalignment to the IMU case after a good factory calibration.
    * ``g_sensitivity_deg_hr_g`` = 0.1 deg/h/g per element: a closed-loop FOG is nominally g-insensitive;
      coil-mounting strain leaves a residual of this order.
    * ``quantum_arcsec`` = 0.2 arcsec per pulse (0.97 microrad): the weight of one output pulse counted by
      the FPGA; the counter carries the remainder, so no pulse is lost.
    * ``bandwidth_hz`` = 150 (table 1 says > 100 Hz); ``None`` disables the dynamic response.
    """

    range_deg_s: float = Field(300.0, gt=0, description="table 1: rate range (saturation)")
    bias_room_deg_hr: float = Field(0.5, ge=0, description="table 1: room-temperature bias, 1 sigma")
    bias_full_temp_deg_hr: float = Field(1.2, ge=0, description="table 1: full-temperature-range bias, 1 sigma")
    bias_repeatability_deg_hr: float = Field(0.5, ge=0, description="table 1: bias repeatability, 1 sigma")
    sf_nonlinearity_ppm: float = Field(200.0, ge=0, description="table 1: scale-factor nonlinearity")
    sf_repeatability_ppm: float = Field(200.0, ge=0, description="table 1: scale-factor repeatability")
    bandwidth_hz: float | None = Field(150.0, gt=0, description="table 1: bandwidth > 100 Hz (first order)")
    arw_deg_rthr: float = Field(0.02, ge=0)
    bias_instability_deg_hr: float = Field(0.1, ge=0)
    rrw_deg_hr_rthr: float = Field(0.1, ge=0)
    misalignment_mrad: float = Field(0.1, ge=0)
    g_sensitivity_deg_hr_g: float = Field(0.1, ge=0)
    quantum_arcsec: float = Field(0.2, ge=0, description="pulse weight; 0 = no quantization")
    temp_raw_deg_hr: float = Field(10.0, ge=0, description="uncompensated thermal bias at the range ends, 1 sigma")

    @model_validator(mode="after")
    def _full_temp_covers_room(self):
        if self.bias_full_temp_deg_hr < self.bias_room_deg_hr:
            raise ValueError("bias_full_temp_deg_hr must be >= bias_room_deg_hr (it includes it)")
        return self


class AccelSpec(_Spec):
    """Quartz pendulous (servo) accelerometer triad (paper table 2) with an I/F converter.

    Defaults beyond table 2 are those of a Q-Flex class navigation accelerometer:

    * ``vrw_mps_rthr`` = 0.02 m/s/sqrt(h) (34 micro-g/sqrt(Hz)).
    * ``bias_instability_mg`` = 0.02 mg: a quartz flexure's in-run floor at constant temperature.
    * ``rrw_mps2_rthr`` (acceleration random walk) = 3e-4 m/s^2/sqrt(h): the bias wanders by 30 micro-g in
      an hour.
    * ``misalignment_mrad`` = 0.1 mrad per off-diagonal element (factory-calibrated triad).
    * ``quantum_mps`` = 1e-4 m/s per pulse: a 100 kHz/g-class I/F converter.
    * ``temp_raw_mg`` = 2 mg uncompensated thermal bias at the ends of the temperature range.
    """

    range_g: float = Field(35.0, gt=0, description="table 2: acceleration range (saturation)")
    bias_room_mg: float = Field(0.3, ge=0, description="table 2: bias, 1 sigma")
    bias_stability_mg: float = Field(0.5, ge=0, description="table 2: bias stability (temperature residual)")
    bias_repeatability_mg: float = Field(0.5, ge=0, description="table 2: bias repeatability, 1 sigma")
    sf_nonlinearity_ppm: float = Field(300.0, ge=0, description="table 2: scale-factor nonlinearity")
    sf_repeatability_ppm: float = Field(300.0, ge=0, description="table 2: scale-factor repeatability")
    bandwidth_hz: float | None = Field(150.0, gt=0, description="table 2: bandwidth > 100 Hz (first order)")
    vrw_mps_rthr: float = Field(0.02, ge=0)
    bias_instability_mg: float = Field(0.02, ge=0)
    rrw_mps2_rthr: float = Field(3e-4, ge=0)
    misalignment_mrad: float = Field(0.1, ge=0)
    quantum_mps: float = Field(1e-4, ge=0, description="pulse weight; 0 = no quantization")
    temp_raw_mg: float = Field(2.0, ge=0)


class InstallationSpec(_Spec):
    """Where the sensors sit: lever arms from the CG in body FRD (m) and mounting misalignments.

    A misalignment is the ZYX Euler triple (roll, pitch, yaw; deg) of the sensor axes s relative to body:
    ``C_bs = Rz(yaw) Ry(pitch) Rx(roll)``, ``v_s = C_sb @ v_b``.

    * IMU: ``imu_misalignment_deg`` is the boresight measured at harmonization (optical boresighting of the
      mounting tray against the airframe's reference).  It travels in the metadata
      (:attr:`ahrs.sensor_log.SensorMeta.imu_boresight_roll_deg` etc.) and the AHRS rotates the increments
      into body axes with it; the log is in the IMU's axes.  The IMU's *true* mounting differs from it by the
      harmonization residual, drawn per run (per unit and installation) as ``N(0, sigma^2)`` per Euler axis with
      ``sigma = imu_harmonization_sigma_deg`` (recorded in :attr:`sensors.errors.RealizedErrors.imu_mount_deg`);
      the AHRS knows only ``sigma`` (the metadata's ``imu_boresight_sigma_deg``, added to its output
      covariance).  The default 0.03 deg (0.5 mrad) is the accuracy of optical boresighting.
    * Magnetometer: ``mag_misalignment_deg`` is a fixed error unknown to the AHRS (the log's magnetometer
      columns are nominally in body axes); the compass swing calibrates it with the iron.

    The defaults are the F-16's ``aircraft/f16.yaml`` (forward avionics bay and vertical-tail tip) about the
    F-16 model's CG (structural x = -193, z = -5.1 in); the flight layer passes the exact values converted
    about JSBSim's CG.
    """

    imu_lever_arm_m: Vec3 = (5.766, 0.0, 0.074)
    imu_misalignment_deg: Vec3 = (0.02, -0.03, 0.04)
    imu_harmonization_sigma_deg: float = Field(
        0.03, ge=0, le=1.0, description="one-sigma per Euler axis of the true IMU mounting about its boresight")
    mag_lever_arm_m: Vec3 = (-3.886, 0.0, -2.924)
    mag_misalignment_deg: Vec3 = (0.3, -0.2, 0.5)


class MagnetometerSpec(_Spec):
    """Three-axis fluxgate on the vertical tail, read over a serial port.

    Model (body axes b, sensor axes s): ``m_s = M (C_sb (K m_b + h)) + d + noise``, quantized, where
    ``m_b = C_bn m_n`` is the WMM2025 field at the sensor's position, ``K = I + S`` the soft iron (full 3x3,
    the paper's ``k`` of eq. 1 is its upper-left 2x2), ``h`` the hard iron (the paper's ``e, f`` plus a
    vertical term), ``M = I + N`` the sensor's non-orthogonality and ``d`` aircraft disturbances.

    Defaults: a fighter's tail is chosen for low deviation, so 200 nT hard iron and 2 % / 1 % soft iron
    (diagonal / off-diagonal) one-sigma; 5 nT noise (fluxgate plus airframe noise); 2 nT resolution
    (16 bits over +-65 microtesla); 25 Hz serial output with 20 ms latency (table in the issue).
    ``load_steps`` are aircraft disturbances: ``(t_s, dx_nT, dy_nT, dz_nT)`` steps in body axes that
    persist from ``t_s`` on (an electrical load switched on).
    """

    rate_hz: float = Field(25.0, gt=0)
    latency_s: float = Field(0.02, ge=0, le=1.0)
    noise_nT: float = Field(5.0, ge=0)
    quantum_nT: float = Field(2.0, ge=0)
    hard_iron_horizontal_nT: float = Field(200.0, ge=0)
    hard_iron_vertical_nT: float = Field(200.0, ge=0)
    soft_iron_diag: float = Field(0.02, ge=0, le=0.5)
    soft_iron_offdiag: float = Field(0.01, ge=0, le=0.5)
    misalignment_mrad: float = Field(1.0, ge=0)
    range_nT: float = Field(100000.0, gt=0)
    field_grid_s: float = Field(10.0, gt=0, description="WMM evaluation step along the trajectory")
    load_steps: tuple[tuple[float, float, float, float], ...] = ()


class AirDataSpec(_Spec):
    """Air-data computer: true airspeed and pressure altitude, sampled, lagged and noisy.

    Model: first-order lag (time constant ``*_lag_s``) of the truth, white Gaussian noise, sampled at
    ``rate_hz`` and placed on the first IMU row at or after the sample time (NaN elsewhere).  Defaults:
    an ARINC 429 air-data word at 16 Hz, pneumatic lag 0.1 s (pitot) / 0.3 s (static), 0.3 m/s and 2 m
    one-sigma noise.  Below ``tas_valid_min_mps`` (about 50 kt) a pitot-static computer cannot resolve
    airspeed and flags it invalid: the log's ``tas`` is empty there (on the ground, for a compass swing).
    """

    rate_hz: float = Field(16.0, gt=0)
    tas_valid_min_mps: float = Field(25.0, ge=0)
    tas_noise_mps: float = Field(0.3, ge=0)
    tas_lag_s: float = Field(0.1, ge=0)
    alt_noise_m: float = Field(2.0, ge=0)
    alt_lag_s: float = Field(0.3, ge=0)


class TemperatureSpec(_Spec):
    """Sensor temperature over the flight and how bias follows it.

    Profile (degC): ``T(t) = T_final + (T_start - T_final) exp(-t / tau)`` (warm-up of the IMU block after
    power-on, the usual dominant thermal effect in a sortie).  The temperature bias is quadratic about
    ``ref_c``: ``b_T = c1 (T - ref) + c2 (T - ref)^2`` per axis, with one-sigma coefficients chosen so that
    ``b_T`` has the specified one-sigma at the ends of the ``range_c`` (half from each term).  With
    ``compensated`` (default) the log carries the unit's compensated output: the raw thermal bias minus the
    unit's compensation table, i.e. the residual; otherwise the raw bias.  ``temp_c`` in the log is
    ``T`` plus noise, quantized (a digital temperature sensor).
    """

    start_c: float = 20.0
    final_c: float = 45.0
    tau_s: float = Field(900.0, gt=0)
    ref_c: float = 25.0
    range_c: tuple[float, float] = (-40.0, 70.0)
    compensated: bool = True
    noise_c: float = Field(0.05, ge=0)
    quantum_c: float = Field(0.0625, ge=0)


FaultKind = Literal["dropout", "spike", "stuck", "nan", "saturation", "mag_interference", "time_jump"]
FaultSensor = Literal["imu", "gyro", "accel", "mag", "tas", "alt"]


class FaultSpec(_Spec):
    """One scripted fault (for reliability tests), applied to the log after synthesis.

    * ``dropout``: IMU rows in the window are missing (the log has a time gap, the increments are lost);
      for mag / tas / alt the samples are absent (empty).
    * ``spike``: ``magnitude`` added to one sample at ``start_s`` (rad/s for gyro, m/s^2 for accel, nT, m/s, m),
      on ``axis`` (0, 1, 2) or all axes when ``axis`` is None.
    * ``stuck``: the output repeats the value at ``start_s`` for the window.
    * ``nan``: NaN samples in the window.
    * ``saturation``: the gyro range drops to ``magnitude`` deg/s in the window (snap-roll saturation test);
      the overrange flag is raised where it clips.
    * ``mag_interference``: ``magnitude`` nT added to the magnetometer in the window (on ``axis`` or all).
    * ``time_jump``: the time stamps jump forward by ``magnitude`` s at ``start_s`` (a clock fault).
    """

    kind: FaultKind
    sensor: FaultSensor = "imu"
    start_s: float = Field(ge=0)
    duration_s: float = Field(0.0, ge=0)
    magnitude: float = 0.0
    axis: int | None = Field(None, ge=0, le=2)


class SensorSpec(_Spec):
    """Everything needed to synthesize one AHRS's outputs from truth.

    ``increments`` selects what an IMU row's increments mean (see docs/sensor-log.md):

    * ``"raw"`` (default): the FPGA pulse counters' plain integrals ``sum(omega dt)`` and ``sum(f dt)`` in the
      instantaneous sensor axes, which is what the paper's FPGA counters deliver (section 2.1); the strapdown
      must do its own coning and sculling compensation.
    * ``"rotvec"``: ``dtheta`` is the exact rotation vector of the body rotation over the
      interval and ``dv`` the specific force integrated in the body frame at the *start* of the interval
      (rotation and sculling included), as an IMU with an internal high-rate coning/sculling processor
      delivers them.  A strapdown applies them with no further coning or sculling correction.
    """

    imu_rate_hz: float = Field(200.0, gt=0, le=4000)
    increments: Literal["rotvec", "raw"] = "raw"
    jitter_s: float = Field(1e-6, ge=0, le=1e-3, description="one-sigma sample-time jitter")
    gyro: GyroSpec = GyroSpec()
    accel: AccelSpec = AccelSpec()
    mag: MagnetometerSpec = MagnetometerSpec()
    airdata: AirDataSpec = AirDataSpec()
    temperature: TemperatureSpec = TemperatureSpec()
    installation: InstallationSpec = InstallationSpec()
    faults: tuple[FaultSpec, ...] = ()


def ideal_spec(imu_rate_hz: float = 200.0, increments: Literal["rotvec", "raw"] = "raw",
               installation: InstallationSpec | None = None) -> SensorSpec:
    """Error-free sensors: no bias, noise, scale factor, misalignment, lag, quantization, jitter or iron.

    The range limits stay (a perfect sensor still saturates); lever arms stay, mounting misalignments are
    zeroed (unless ``installation`` is given), the IMU's harmonization residual is zero in any case (the true
    mounting is the boresight), the magnetometer has no latency.
    """
    inst = installation or InstallationSpec(imu_misalignment_deg=(0.0, 0.0, 0.0),
                                            mag_misalignment_deg=(0.0, 0.0, 0.0))
    inst = inst.model_copy(update={"imu_harmonization_sigma_deg": 0.0})
    zero_g = dict(bias_room_deg_hr=0.0, bias_full_temp_deg_hr=0.0, bias_repeatability_deg_hr=0.0,
                  sf_nonlinearity_ppm=0.0, sf_repeatability_ppm=0.0, bandwidth_hz=None, arw_deg_rthr=0.0,
                  bias_instability_deg_hr=0.0, rrw_deg_hr_rthr=0.0, misalignment_mrad=0.0,
                  g_sensitivity_deg_hr_g=0.0, quantum_arcsec=0.0, temp_raw_deg_hr=0.0)
    zero_a = dict(bias_room_mg=0.0, bias_stability_mg=0.0, bias_repeatability_mg=0.0, sf_nonlinearity_ppm=0.0,
                  sf_repeatability_ppm=0.0, bandwidth_hz=None, vrw_mps_rthr=0.0, bias_instability_mg=0.0,
                  rrw_mps2_rthr=0.0, misalignment_mrad=0.0, quantum_mps=0.0, temp_raw_mg=0.0)
    zero_m = dict(latency_s=0.0, noise_nT=0.0, quantum_nT=0.0, hard_iron_horizontal_nT=0.0,
                  hard_iron_vertical_nT=0.0, soft_iron_diag=0.0, soft_iron_offdiag=0.0, misalignment_mrad=0.0)
    zero_air = dict(tas_noise_mps=0.0, tas_lag_s=0.0, alt_noise_m=0.0, alt_lag_s=0.0)
    return SensorSpec(
        imu_rate_hz=imu_rate_hz,
        increments=increments,
        jitter_s=0.0,
        gyro=GyroSpec(**zero_g),
        accel=AccelSpec(**zero_a),
        mag=MagnetometerSpec(**zero_m),
        airdata=AirDataSpec(**zero_air),
        temperature=TemperatureSpec(noise_c=0.0, quantum_c=0.0),
        installation=inst,
    )
