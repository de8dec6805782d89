schema_version: 1
name: slung_load_dr
system: slung-load
action_form: acceleration
homogeneous: false
observation:
- theta
- theta_rate_rad_s
- x_m
- x_rate_m_s
- target_dx_m
- target_dz_m
action_limit_nd: 0.5
dt_tau: 0.08858893836140042
sample_period_s: 0.02
nominal:
  cable_length_m: 0.5
  drone_mass_kg: 0.85
  load_mass_kg: 0.062
  mass_ratio: 0.06798245614035088
  g_m_s2: 9.81
  accel_limit_g: 0.5
validity:
  cable_length_m:
  - 0.3
  - 1.0
  mass_ratio:
  - 0.06798245614035088
  - 0.06798245614035088
task:
  step_nd: 1.5
  swing_angle_deg: 45.0
  target_x_nd: 2.2071067811865475
  target_z_nd: 0.7071067811865476
  episode_tau: 20.0
network:
  hidden:
  - 400
  - 300
  activation: relu
  output: tanh
  weights: actor.npz
training:
  command: policies train slung-load --dr --seed 0 --steps 150000 --stop-after-successes
    3 --out policies/zoo/slung_load_dr --no-progress
  seed: 0
  git_commit: a63f7237fbe1d8d5603c463584a65f91f04abef8
  wall_time_s: 592.0
  env_steps: 150016
  updates: 17156
  checkpoint_env_step: 101248
  first_success_env_step: null
  first_success_wall_s: null
  torch_version: 2.13.0+cpu
  hyperparameters:
    seed: 0
    total_env_steps: 150000
    buffer_size: 1000000
    batch_size: 256
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.0001
    critic_lr: 0.001
    noise_variance: 0.6
    noise_variance_final: 0.0006250000000000001
    noise_spread: 1.0
    learning_starts: 12800
    updates_per_env_step: 0.125
    reward_scale: 1.0
    eval_every_env_steps: 14464
    stop_after_successes: 3
    hidden:
    - 400
    - 300
    actor_out_init: 0.003
    torch_threads: 1
    progress: false
final_evaluation:
  lag_0.00s:
    0.3m:
      closest_approach_m: 0.0835
      closest_approach_nd: 0.27834
      settle_x_error_nd: 0.3601
    0.5m:
      closest_approach_m: 0.12673
      closest_approach_nd: 0.25346
      settle_x_error_nd: 0.2292
    0.75m:
      closest_approach_m: 0.16367
      closest_approach_nd: 0.21823
      settle_x_error_nd: 0.1558
    1m:
      closest_approach_m: 0.19537
      closest_approach_nd: 0.19537
      settle_x_error_nd: 0.0402
    1.5m:
      closest_approach_m: 0.24134
      closest_approach_nd: 0.16089
      settle_x_error_nd: 0.1953
    2m:
      closest_approach_m: 0.24396
      closest_approach_nd: 0.12198
      settle_x_error_nd: 0.3093
  lag_0.07s:
    0.3m:
      closest_approach_m: 0.08339
      closest_approach_nd: 0.27798
      settle_x_error_nd: 0.3615
    0.5m:
      closest_approach_m: 0.12767
      closest_approach_nd: 0.25534
      settle_x_error_nd: 0.2277
    0.75m:
      closest_approach_m: 0.16826
      closest_approach_nd: 0.22435
      settle_x_error_nd: 0.1443
    1m:
      closest_approach_m: 0.1969
      closest_approach_nd: 0.1969
      settle_x_error_nd: 0.0212
    1.5m:
      closest_approach_m: 0.17862
      closest_approach_nd: 0.11908
      settle_x_error_nd: 0.2945
    2m:
      closest_approach_m: 0.22213
      closest_approach_nd: 0.11106
      settle_x_error_nd: 0.506
