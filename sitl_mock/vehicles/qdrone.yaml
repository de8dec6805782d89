# The paper's vehicle: a Quanser QDrone (M = 850 g, thrust-to-weight 1.9) carrying the
# 62 g mild-steel payload with three markers on a 0.5 m cable, tracked by OptiTrack at 250 Hz.
# Units are in the key names; every key is optional except schema_version (a missing key takes
# the default of sitl_mock/vehicle_config.py: PX4's defaults for the controller, the values
# written here elsewhere). The controller section is tuned for this airframe (see below).
schema_version: 1
name: qdrone
description: Quanser QDrone with the paper's 62 g slung payload on a 0.5 m cable
drone:
  mass_kg: 0.85
  thrust_to_weight: 1.9
  attitude_time_constant_s: 0.05    # attitude loop as a first-order lag ...
  attitude_delay_s: 0.01            # ... plus a transport delay
  thrust_time_constant_s: 0.02
  max_tilt_deg: 60.0
  drag_linear_n_s_m: 0.05
  drag_quadratic_n_s2_m2: 0.02
load:
  mass_kg: 0.062
  cable_length_m: 0.5
  drag_quadratic_n_s2_m2: 0.0005
  cable_restitution: 0.0
  cable_reel_rate_m_s: 0.5
  marker_offsets_frd_m:             # three markers on the payload's top face
    - [0.02, 0.0, -0.01]
    - [-0.01, 0.0173, -0.01]
    - [-0.01, -0.0173, -0.01]
physics:
  gravity_m_s2: 9.81
  max_substep_s: 0.004
  ground_friction_1_s: 20.0
  initial_drone_pos_ned_m: [0.0, 0.0, 0.0]
  initial_yaw_rad: 0.0
  initial_load_hanging: false
# Tuned for the QDrone with its load (PX4 defaults in brackets): a 0.75 m, 1.5 s
# acceleration-feed-forward move tracks within ~4.5 cm (the 60 ms attitude lag + delay
# dominates), a 1 m step overshoots ~6 % instead of ~11 %.
controller:                         # PX4 MPC_* names in sitl_mock/vehicle_config.py
  xy_p: 1.5                         # [0.95]
  z_p: 1.0
  xy_vel_p_acc: 4.0                 # [1.8]
  xy_vel_i_acc: 1.0                 # [0.4]
  xy_vel_d_acc: 0.3                 # [0.2]
  z_vel_p_acc: 4.0
  z_vel_i_acc: 2.0
  z_vel_d_acc: 0.0
  xy_vel_max_m_s: 12.0
  z_vel_max_up_m_s: 3.0
  z_vel_max_dn_m_s: 1.5
  tilt_max_deg: 45.0
  thr_min_nd: 0.05
  thr_max_nd: 1.0
  thr_xy_margin_nd: 0.3
  hover_thrust_nd: 0.56              # [0.5] (M + m) g / max thrust = 0.565
  hover_thrust_estimator: true
  hover_thrust_time_constant_s: 1.0
  vel_d_filter_time_constant_s: 0.02
  vel_int_limit_m_s2: 5.0
mocap:
  rate_hz: 250.0
  noise_pos_m: 0.0005
  noise_att_rad: 0.002
  latency_s: 0.004
  dropout_probability: 0.0
  dropout_duration_s: 0.1
  dropout_omits_body: false
  lost_frame_probability: 0.0
  frozen: false
  natnet_version: [4, 1, 0, 0]
  server_name: Motive
  drone_body_id: 1
  load_body_id: 2
  drone_marker_offsets_frd_m:
    - [0.1, 0.0, -0.05]
    - [-0.1, 0.08, -0.05]
    - [-0.1, -0.08, -0.05]
    - [0.0, 0.0, -0.08]
wind:
  enabled: false
  mean_ned_m_s: [0.0, 0.0, 0.0]
  gust_std_m_s: 0.0
  gust_time_constant_s: 2.0
faults:
  link_loss_probability: 0.0
  link_corrupt_probability: 0.0
  link_delay_s: 0.0
  link_down_at_s: null
  link_down_duration_s: 1.0
  mocap_freeze_at_s: null
  mocap_freeze_duration_s: 1.0
  mocap_drop_at_s: null
  mocap_drop_duration_s: 0.3
  cable_change_at_s: null
  cable_change_length_m: 0.75
params: {}
