# The homogenized policy on cable lengths from 0.3 to 2.0 m (one nominal policy, no retraining).
schema_version: 1
name: cable_sweep
description: Homogenized acceleration-action policy over cable lengths 0.3 to 2.0 m.
policy: slung_load_accel
setpoint_mode: trajectory
load_masses_kg: [0.062]
cables_m: [0.3, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0]
trials: 14
seed: 3030
target:
  swing_angle_deg: 45.0
  step_nd: 1.5
  tolerance_m: 0.05
  distance_m: 2.5
  height_m: 2.5
mocap_noise_m: 0.0005
attitude_lag_s: 0.05
attitude_delay_s: 0.01
