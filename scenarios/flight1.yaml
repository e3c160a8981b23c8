# Sortie 1 of the paper (section 5): several rolls to about 180 deg bank, one pitch excursion beyond 80 deg, a continuous 360 deg roll while pitch changes (its figure 8).
name: flight1
description: 'Sortie 1 of the paper (section 5): several rolls to about 180 deg bank, one pitch excursion beyond 80 deg, a
  continuous 360 deg roll while pitch changes (its figure 8).'
aircraft: f16
start: {lat_deg: 40.08, lon_deg: 116.58, alt_m: 6000, tas_mps: 250, heading_deg: 30, date: 2026-06-15}
monte_carlo: {seeds: 8, first_seed: 100}
# Accuracy gates (p95 over the seeds of each run's RMS): beat the paper's sortie-1 flight test (table 4)
gates: {roll_rms_p95_deg: 0.68, pitch_rms_p95_deg: 0.58, heading_rms_p95_deg: 0.61}
segments:
- {type: cruise, duration_s: 120}
- {type: level_turn, bank_deg: 45, heading_change_deg: 180, direction: right}
- {type: cruise, duration_s: 90}
- {type: inverted, hold_s: 10, direction: right}
- {type: cruise, duration_s: 120}
- {type: level_turn, bank_deg: 60, heading_change_deg: 360, direction: left}
- {type: cruise, duration_s: 120}
- {type: inverted, hold_s: 15, direction: left, rate_deg_s: 90}
- {type: cruise, duration_s: 150}
- {type: aileron_roll, rolls: 1, rate_deg_s: 120, direction: right}
- {type: cruise, duration_s: 120}
- {type: speed_change, tas_mps: 300}
- {type: vertical_climb, g: 5, pitch_deg: 82, hold_s: 3}
- {type: cruise, duration_s: 60, alt_m: 6000}
- {type: level_turn, bank_deg: 30, heading_change_deg: 180, direction: right}
- {type: cruise, duration_s: 150}
- {type: inverted, hold_s: 8, direction: right}
- {type: cruise, duration_s: 150}
- {type: level_turn, bank_deg: 45, heading_change_deg: 270, direction: left}
- {type: cruise, duration_s: 100}
- {type: aileron_roll, rolls: 1, rate_deg_s: 90, direction: left}
- {type: cruise, duration_s: 120}
- {type: barrel_roll, g: 2.5, rate_deg_s: 20, rolls: 1, direction: right, label: fig8_barrel_roll}
- {type: cruise, duration_s: 150}
- {type: inverted, hold_s: 12, direction: left}
- {type: cruise, duration_s: 200}
- {type: level_turn, bank_deg: 60, heading_change_deg: 180, direction: right}
- {type: cruise, duration_s: 120}
