# The paper's 25 first-swing trials with the drone's start placed from the training target T,
# without calibrating the policy's own first-swing point (compare with paper_first_swing.yaml).
schema_version: 1
name: paper_first_swing_uncalibrated
description: The paper's campaign with the start placed from the training target (no calibration of the policy's bias).
policy: slung_load_accel
setpoint_mode: trajectory
# the start from the training target T, not from the policy's measured first-swing point
start_from: target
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
