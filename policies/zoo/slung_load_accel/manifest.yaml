schema_version: 1
name: slung_load_accel
system: slung-load
action_form: acceleration
homogeneous: true
observation:
- theta
- theta_rate_nd
- x_nd
- x_rate_nd
action_limit_nd: 0.5
dt_tau: 0.08858893836140042
sample_period_s: null
nominal:
  cable_length_m: 0.5
  drone_mass_kg: 0.85
  load_mass_kg: 0.062
  mass_ratio: 0.06798245614035088
  g_m_s2: 9.81
  accel_limit_g: 0.5
validity:
  cable_length_m:
  - 0.1
  - 5.0
  mass_ratio:
  - 0.0
  - 0.5
task:
  step_nd: 1.5
  swing_angle_deg: 45.0
  target_x_nd: 2.2071067811865475
  target_z_nd: 0.7071067811865476
  episode_tau: 20.0
  lag_tau_range:
  - 0.0
  - 0.3
network:
  hidden:
  - 400
  - 300
  activation: relu
  output: tanh
  weights: actor.npz
training:
  command: policies train slung-load --action acceleration --seed 0 --steps 200000
    --stop-after-successes 3 --out policies/zoo/slung_load_accel --no-progress
  seed: 0
  git_commit: bbe7247e8184f7627db52794600cbed6349e0315
  wall_time_s: 982.2
  env_steps: 200000
  updates: 23404
  checkpoint_env_step: 86784
  first_success_env_step: null
  first_success_wall_s: null
  torch_version: 2.13.0+cpu
  hyperparameters:
    seed: 0
    total_env_steps: 200000
    buffer_size: 1000000
    batch_size: 256
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.0001
    critic_lr: 0.001
    noise_variance: 0.6
    noise_variance_final: 0.0006250000000000001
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
      closest_approach_m: 0.02545
      closest_approach_nd: 0.08483
      settle_x_error_nd: 0.2984
    0.5m:
      closest_approach_m: 0.04241
      closest_approach_nd: 0.08483
      settle_x_error_nd: 0.2984
    0.75m:
      closest_approach_m: 0.06362
      closest_approach_nd: 0.08483
      settle_x_error_nd: 0.2984
    1m:
      closest_approach_m: 0.08483
      closest_approach_nd: 0.08483
      settle_x_error_nd: 0.2984
    1.5m:
      closest_approach_m: 0.12724
      closest_approach_nd: 0.08483
      settle_x_error_nd: 0.2984
    2m:
      closest_approach_m: 0.16966
      closest_approach_nd: 0.08483
      settle_x_error_nd: 0.2984
  lag_0.07s:
    0.3m:
      closest_approach_m: 0.0237
      closest_approach_nd: 0.07899
      settle_x_error_nd: 0.4291
    0.5m:
      closest_approach_m: 0.04467
      closest_approach_nd: 0.08934
      settle_x_error_nd: 0.4052
    0.75m:
      closest_approach_m: 0.06254
      closest_approach_nd: 0.08339
      settle_x_error_nd: 0.3732
    1m:
      closest_approach_m: 0.08362
      closest_approach_nd: 0.08362
      settle_x_error_nd: 0.3613
    1.5m:
      closest_approach_m: 0.12766
      closest_approach_nd: 0.08511
      settle_x_error_nd: 0.3483
    2m:
      closest_approach_m: 0.17009
      closest_approach_nd: 0.08504
      settle_x_error_nd: 0.3405
