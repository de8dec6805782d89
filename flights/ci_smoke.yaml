# Three trials, one per paper cable length: what .ci/run flies (fails when a trial fails).
schema_version: 1
name: ci_smoke
description: One trial per paper cable length.
policy: slung_load_accel
setpoint_mode: trajectory
load_masses_kg: [0.062]
cables_m: [0.5, 0.75, 1.0]
trials: 3
seed: 11
target:
  swing_angle_deg: 45.0
  step_nd: 1.5
  tolerance_m: 0.05
  distance_m: 1.1
  height_m: 1.0
mocap_noise_m: 0.0005
attitude_lag_s: 0.05
attitude_delay_s: 0.01
