# The paper's trials with loads of 30, 62, 150 and 300 g (the QDrone's limit). The
# acceleration-action policy holds no mass parameter; the force-action one (Theorem 2) is
# exact only at its training mass ratio: fly this file once per policy (see README).
schema_version: 1
name: load_mass_force
description: Load masses 30 to 300 g on the paper's cables, force-action policy (Theorem 2).
policy: slung_load_force
setpoint_mode: trajectory
drone_mass_kg: 0.85
load_masses_kg: [0.030, 0.062, 0.150, 0.300]
cables_m: [0.5, 0.75, 1.0]
trials: 24
seed: 4040
target:
  swing_angle_deg: 45.0
  step_nd: 1.5
  tolerance_m: 0.05
  distance_m: 1.1
  height_m: 1.0
mocap_noise_m: 0.0005
attitude_lag_s: 0.05
attitude_delay_s: 0.01
