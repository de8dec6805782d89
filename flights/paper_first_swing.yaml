# The paper's real-flight campaign (Section "Experimental Results"): 25 first-swing trials,
# the Quanser QDrone (0.85 kg) with a 62 g load, cables 0.5, 0.75 and 1.0 m, the 45 degree
# first-swing target, realistic mocap noise (0.5 mm) and the attitude loop's lag.
# Paper: 96 % success, 3-D RMSE 0.0253 m.
schema_version: 1
name: paper_first_swing
description: Homogenized acceleration-action policy, trained once at l = 0.5 m, flown on three cables.
policy: slung_load_accel
setpoint_mode: trajectory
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
