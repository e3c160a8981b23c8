# F-16A Block 32: the JSBSim model that ships inside the jsbsim Python package, referenced by name
# (its XML is not copied here), plus the AHRS installation geometry and the maneuver autopilot.
#
# Frames
#   JSBSim structural frame: inches, x aft (from the nose reference), y right wing, z up.
#   Body FRD about the CG: metres, x forward, y right, z down. Positions below are given in the
#   structural frame (as a JSBSim modeller would measure them on the drawings) and converted once,
#   about the CG that JSBSim reports at the start of the flight, by runner/jsbsim_units.py.
#   Mounting misalignments are ZYX Euler angles (yaw, then pitch, then roll) of the sensor axes s
#   relative to body: v_s = C_sb @ v_b with C_bs = Rz(yaw) Ry(pitch) Rx(roll).
#   IMU: misalignment_deg is the boresight measured at harmonization; it goes into the sensor metadata
#   and the AHRS rotates the IMU increments into body axes with it. The true mounting of each run is
#   that boresight plus a harmonization residual drawn with harmonization_sigma_deg per axis.
#   Magnetometer: misalignment_deg is a fixed error the AHRS does not know (the compass swing takes it
#   into the deviation card).
name: f16
jsbsim_model: f16
fuel:
  # Internal tanks (JSBSim tanks 0 and 1, 3486 lb each). Consumption is frozen (JSBSim's
  # propulsion/fuel_freeze): afterburner-heavy 30-minute sorties would otherwise run dry, and a
  # constant weight keeps sorties comparable. The AHRS does not see weight.
  internal_lbs: 6000
  freeze: true
installation:
  imu:
    # forward avionics bay, ahead of the cockpit (radome tip at x = -486.6 in)
    location_structural_in: {x: -420.0, y: 0.0, z: -8.0}
    # boresight measured at harmonization (given to the AHRS in the sensor metadata)
    misalignment_deg: {roll: 0.02, pitch: -0.03, yaw: 0.04}
    # one-sigma per axis of what harmonization leaves (0.5 mrad optical boresighting): the true
    # mounting is drawn per run about the boresight; the AHRS knows only this sigma
    harmonization_sigma_deg: 0.03
  magnetometer:
    # fluxgate near the tip of the vertical tail (tail tip contact point at x = -27.2, z = 123.2 in)
    location_structural_in: {x: -40.0, y: 0.0, z: 110.0}
    misalignment_deg: {roll: 0.3, pitch: -0.2, yaw: 0.5}
autopilot:
  rate_hz: 100              # outer maneuver loops; JSBSim's own FCS runs at the simulation rate
  bank_gain_per_s: 2.5      # roll-rate command per radian of bank error
  roll_rate_kp: 0.25        # stick per rad/s of roll-rate error (on top of the FCS's own roll-rate loop)
  roll_rate_ki: 1.0
  g_ff: 0.11                # stick per g of commanded load factor above 1 g (negative stick = pull)
  g_kp: 0.04
  g_ki: 0.5
  altitude_gain_per_s: 0.2     # vertical-speed command per metre of altitude error
  max_climb_angle_deg: 15      # flight-path angle limit when closing an altitude error
  gamma_gain_per_s: 1.0        # load-factor correction per radian of flight-path error, times V/g
  speed_kp_per_mps: 0.05
  speed_ki_per_m: 0.01
  heading_gain: 1.5         # bank command per radian of heading error
  g_onset_g_per_s: 6.0      # load-factor command slew limit (a test pilot's g onset)
  roll_accel_deg_s2: 400    # roll-rate command slew limit
  max_cruise_bank_deg: 45
envelope:
  g_max: 9.0
  g_min: -3.0
  roll_rate_max_deg_s: 240
  alpha_max_deg: 26
  floor_alt_m: 1000
  min_tas_mps: 80
