# A quick-look sampler of every airborne maneuver (about 4.5 minutes: the F-16 FCS limits pitch rate to
# about 12 deg/s, so each loop-type figure takes 25-40 s).  It opens with 20 s of level cruise: the AHRS
# aligns in flight on the first 3 s, where the TAS-rate fit leaves about 0.3 deg of tilt (one sigma), and
# needs steady flight to refine that before the first roll (with 3 s of cruise, seed 509 of the demo
# started its maneuvers 0.6 deg out in pitch and kept it for three minutes).
name: demo
description: Sampler of the maneuver library for quick looks.
aircraft: f16
start: {lat_deg: 40.08, lon_deg: 116.58, alt_m: 5000, tas_mps: 290, heading_deg: 30, date: 2026-06-15}
monte_carlo: {seeds: 6, first_seed: 500}
# A safety net on the sampler: the paper's headline figures (0.8 deg attitude, 1 deg heading)
gates: {tilt_rms_p95_deg: 0.8, heading_eps_rms_p95_deg: 1.0}
segments:
  - {type: cruise, duration_s: 20}
  - {type: aileron_roll, rolls: 1, rate_deg_s: 150, direction: right}
  - {type: hesitation_roll, points: 4, rate_deg_s: 150, pause_s: 0.5, direction: left}
  - {type: level_turn, bank_deg: 70, heading_change_deg: 60, direction: left}
  - {type: inverted, hold_s: 3}
  - {type: barrel_roll, g: 3, rate_deg_s: 60}
  - {type: speed_change, tas_mps: 300}
  - {type: loop, g: 5.5}
  - {type: wind_up_turn, g_start: 2, g_end: 6, duration_s: 8}
  - {type: speed_change, tas_mps: 290}
  - {type: cuban_eight, g: 5.5}
  - {type: cruise, duration_s: 25, alt_m: 5000}
  - {type: speed_change, tas_mps: 300}
  - {type: immelmann, g: 5.5}
  - {type: split_s, g: 5}
  - {type: climbing_turn, bank_deg: 60, climb_angle_deg: -8, heading_change_deg: 45}
  - {type: speed_change, tas_mps: 300}
  - {type: vertical_climb, g: 5.5, pitch_deg: 86, hold_s: 2}
  - {type: cruise, duration_s: 5}
