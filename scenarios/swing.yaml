# Ground compass swing (paper section 3): the aircraft is towed through 360 deg on the compass rose at a
# constant rate, starting with its heading axis on magnetic north (true heading = declination, about
# 352.5 deg at this site). A second swing on the sloped run-up pad (nose 4 deg up) gives the vertical
# hard/soft-iron terms the paper's horizontal 2-D model cannot see. Kinematic truth; no JSBSim.
name: swing
description: Two ground compass swings for magnetometer calibration (paper section 3).
aircraft: f16
start: {lat_deg: 40.08, lon_deg: 116.58, alt_m: 35, tas_mps: 0, heading_deg: 352.5, date: 2026-06-15}
rates: {sim_hz: 800}
monte_carlo: {seeds: 8, first_seed: 400}
# Calibration gate (paper table 3): heading error relative between the swing's headings under 0.1 deg
gates: {swing_max_relative_p95_deg: 0.1}
segments:
  - {type: ground_swing, label: swing_level, start_heading_deg: 352.5, rate_deg_s: 2.0, turns: 1,
     direction: right, settle_s: 30, pitch_deg: 0.6, gear_wobble_deg: 0.05}
  - {type: ground_swing, label: swing_nose_up, start_heading_deg: 352.5, rate_deg_s: 2.0, turns: 1,
     direction: left, settle_s: 30, pitch_deg: 4.0, gear_wobble_deg: 0.05}
