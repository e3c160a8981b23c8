# A 2-3 minute sampler of every airborne maneuver, for quick looks.
name: demo
description: Sampler of the maneuver library (about 3 minutes).
aircraft: f16
start: {lat_deg: 40.08, lon_deg: 116.58, alt_m: 6000, tas_mps: 260, heading_deg: 30, date: 2026-06-15}
segments:
  - {type: cruise, duration_s: 5}
  - {type: aileron_roll, rolls: 1, rate_deg_s: 150, direction: right}
  - {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: left}
  - {type: loop, g: 5}
  - {type: inverted, hold_s: 3}
  - {type: barrel_roll, g: 3, rate_deg_s: 60}
  - {type: speed_change, tas_mps: 290}
  - {type: immelmann, g: 5}
  - {type: split_s, g: 4.5}
  - {type: hesitation_roll, points: 4, rate_deg_s: 150, pause_s: 0.5}
  - {type: vertical_climb, g: 5, pitch_deg: 86, hold_s: 2}
  - {type: wind_up_turn, g_start: 2, g_end: 6, duration_s: 10}
  - {type: climbing_turn, bank_deg: 45, climb_angle_deg: 10, heading_change_deg: 90}
  - {type: cuban_eight, g: 5}
  - {type: cruise, duration_s: 5}
