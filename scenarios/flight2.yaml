# Sortie 2 of the paper (section 5): rolling to about 60 deg bank again and again through the whole flight, small pitch changes.
name: flight2
description: 'Sortie 2 of the paper (section 5): rolling to about 60 deg bank again and again through the whole flight, small
  pitch changes.'
aircraft: f16
start: {lat_deg: 40.08, lon_deg: 116.58, alt_m: 6000, tas_mps: 250, heading_deg: 0, date: 2026-06-15}
monte_carlo: {seeds: 8, first_seed: 200}
# Accuracy gates (p95 over the seeds of each run's RMS): beat the paper's sortie-2 flight test (table 4)
gates: {roll_rms_p95_deg: 0.79, pitch_rms_p95_deg: 0.68, heading_rms_p95_deg: 0.52}
segments:
- {type: cruise, duration_s: 60}
- {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: right}
- {type: climbing_turn, bank_deg: 55, climb_angle_deg: 4, heading_change_deg: 60, direction: left}
- {type: cruise, duration_s: 10, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 120, direction: left}
- {type: climbing_turn, bank_deg: 60, climb_angle_deg: -4, heading_change_deg: 90, direction: right}
- {type: cruise, duration_s: 20, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 60, direction: right}
- {type: climbing_turn, bank_deg: 58, climb_angle_deg: 6, heading_change_deg: 45, direction: left}
- {type: cruise, duration_s: 15, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 150, direction: left}
- {type: climbing_turn, bank_deg: 62, climb_angle_deg: -6, heading_change_deg: 75, direction: right}
- {type: cruise, duration_s: 25, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: right}
- {type: climbing_turn, bank_deg: 55, climb_angle_deg: 4, heading_change_deg: 60, direction: left}
- {type: cruise, duration_s: 10, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 120, direction: left}
- {type: climbing_turn, bank_deg: 60, climb_angle_deg: -4, heading_change_deg: 90, direction: right}
- {type: cruise, duration_s: 20, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 60, direction: right}
- {type: climbing_turn, bank_deg: 58, climb_angle_deg: 6, heading_change_deg: 45, direction: left}
- {type: cruise, duration_s: 15, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 150, direction: left}
- {type: climbing_turn, bank_deg: 62, climb_angle_deg: -6, heading_change_deg: 75, direction: right}
- {type: cruise, duration_s: 25, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: right}
- {type: climbing_turn, bank_deg: 55, climb_angle_deg: 4, heading_change_deg: 60, direction: left}
- {type: cruise, duration_s: 10, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 120, direction: left}
- {type: climbing_turn, bank_deg: 60, climb_angle_deg: -4, heading_change_deg: 90, direction: right}
- {type: cruise, duration_s: 20, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 60, direction: right}
- {type: climbing_turn, bank_deg: 58, climb_angle_deg: 6, heading_change_deg: 45, direction: left}
- {type: cruise, duration_s: 15, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 150, direction: left}
- {type: climbing_turn, bank_deg: 62, climb_angle_deg: -6, heading_change_deg: 75, direction: right}
- {type: cruise, duration_s: 25, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: right}
- {type: climbing_turn, bank_deg: 55, climb_angle_deg: 4, heading_change_deg: 60, direction: left}
- {type: cruise, duration_s: 10, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 120, direction: left}
- {type: climbing_turn, bank_deg: 60, climb_angle_deg: -4, heading_change_deg: 90, direction: right}
- {type: cruise, duration_s: 20, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 60, direction: right}
- {type: climbing_turn, bank_deg: 58, climb_angle_deg: 6, heading_change_deg: 45, direction: left}
- {type: cruise, duration_s: 15, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 150, direction: left}
- {type: climbing_turn, bank_deg: 62, climb_angle_deg: -6, heading_change_deg: 75, direction: right}
- {type: cruise, duration_s: 25, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: right}
- {type: climbing_turn, bank_deg: 55, climb_angle_deg: 4, heading_change_deg: 60, direction: left}
- {type: cruise, duration_s: 10, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 120, direction: left}
- {type: climbing_turn, bank_deg: 60, climb_angle_deg: -4, heading_change_deg: 90, direction: right}
- {type: cruise, duration_s: 20, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 60, direction: right}
- {type: climbing_turn, bank_deg: 58, climb_angle_deg: 6, heading_change_deg: 45, direction: left}
- {type: cruise, duration_s: 15, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 150, direction: left}
- {type: climbing_turn, bank_deg: 62, climb_angle_deg: -6, heading_change_deg: 75, direction: right}
- {type: cruise, duration_s: 25, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 90, direction: right}
- {type: climbing_turn, bank_deg: 55, climb_angle_deg: 4, heading_change_deg: 60, direction: left}
- {type: cruise, duration_s: 10, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 120, direction: left}
- {type: climbing_turn, bank_deg: 60, climb_angle_deg: -4, heading_change_deg: 90, direction: right}
- {type: cruise, duration_s: 20, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 60, direction: right}
- {type: climbing_turn, bank_deg: 58, climb_angle_deg: 6, heading_change_deg: 45, direction: left}
- {type: cruise, duration_s: 15, alt_m: 6000}
- {type: level_turn, bank_deg: 60, heading_change_deg: 150, direction: left}
- {type: climbing_turn, bank_deg: 62, climb_angle_deg: -6, heading_change_deg: 75, direction: right}
- {type: cruise, duration_s: 25, alt_m: 6000}
- {type: cruise, duration_s: 60}
