# Baseline: the paper's trials flown by the plain policy (no homogeneity transformation).
schema_version: 1
name: baseline_plain
description: Plain policy (physical coordinates, trained at l = 0.5 m, no transformation) on the paper's trials.
policy: slung_load_plain
setpoint_mode: trajectory
# simulation only: flown on cables outside the range it was trained on, to measure how it fails
fly_outside_validity: true
vehicle: qdrone
drone_mass_kg: 0.85
load_masses_kg: [0.062]
cables_m: [0.5, 0.75, 1.0]
trials: 25
seed: 2024
target:
  swing_angle_deg: 45.0
  step_nd: 1.5
  tolerance_m: 0.05
  distance_m: 1.1
  height_m: 1.0
mocap_noise_m: 0.0005
attitude_lag_s: 0.05
attitude_delay_s: 0.01
