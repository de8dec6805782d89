schema_version: 1
name: slung_load_plain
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
  - 0.5
  - 0.5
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
  command: policies train slung-load --plain --seed 0 --steps 150000 --stop-after-successes
    3 --out policies/zoo/slung_load_plain --no-progress
  seed: 0
  git_commit: 11e1238f3d318dbc55d6d5c56c79823f23d3f360
  wall_time_s: 673.5
  env_steps: 150016
  updates: 17156
  checkpoint_env_step: 72320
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
      closest_approach_m: 0.02618
      closest_approach_nd: 0.08727
      settle_x_error_nd: 0.9358
    0.5m:
      closest_approach_m: 0.03325
      closest_approach_nd: 0.0665
      settle_x_error_nd: 0.1048
    0.75m:
      closest_approach_m: 0.09261
      closest_approach_nd: 0.12348
      settle_x_error_nd: 0.3689
    1m:
      closest_approach_m: 0.27111
      closest_approach_nd: 0.27111
      settle_x_error_nd: 0.4364
    1.5m:
      closest_approach_m: 0.37785
      closest_approach_nd: 0.2519
      settle_x_error_nd: 0.1694
    2m:
      closest_approach_m: 0.18809
      closest_approach_nd: 0.09405
      settle_x_error_nd: 0.3723
  lag_0.07s:
    0.3m:
      closest_approach_m: 0.0325
      closest_approach_nd: 0.10835
      settle_x_error_nd: 1.3125
    0.5m:
      closest_approach_m: 0.03654
      closest_approach_nd: 0.07308
      settle_x_error_nd: 0.1562
    0.75m:
      closest_approach_m: 0.04877
      closest_approach_nd: 0.06503
      settle_x_error_nd: 0.1733
    1m:
      closest_approach_m: 0.2062
      closest_approach_nd: 0.2062
      settle_x_error_nd: 0.4239
    1.5m:
      closest_approach_m: 0.43978
      closest_approach_nd: 0.29319
      settle_x_error_nd: 0.3596
    2m:
      closest_approach_m: 0.50229
      closest_approach_nd: 0.25114
      settle_x_error_nd: 0.4333
