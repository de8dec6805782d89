schema_version: 1
name: slung_load_force
system: slung-load
action_form: force
homogeneous: true
observation:
- theta
- theta_rate_nd
- x_nd
- x_rate_nd
action_limit_nd: 7.354838709677419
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
  command: policies train slung-load --action force --seed 0 --steps 200000 --stop-after-successes
    3 --out policies/zoo/slung_load_force --no-progress
  seed: 0
  git_commit: 6b0955a8d4415cc89693d8e4479383053b441b77
  wall_time_s: 1015.4
  env_steps: 200000
  updates: 23404
  checkpoint_env_step: 101248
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
    noise_variance_final: 0.1352341311134235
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
      closest_approach_m: 0.05355
      closest_approach_nd: 0.1785
      settle_x_error_nd: 0.8114
    0.5m:
      closest_approach_m: 0.08925
      closest_approach_nd: 0.1785
      settle_x_error_nd: 0.8114
    0.75m:
      closest_approach_m: 0.13388
      closest_approach_nd: 0.1785
      settle_x_error_nd: 0.8114
    1m:
      closest_approach_m: 0.1785
      closest_approach_nd: 0.1785
      settle_x_error_nd: 0.8114
    1.5m:
      closest_approach_m: 0.26775
      closest_approach_nd: 0.1785
      settle_x_error_nd: 0.8114
    2m:
      closest_approach_m: 0.357
      closest_approach_nd: 0.1785
      settle_x_error_nd: 0.8114
  lag_0.07s:
    0.3m:
      closest_approach_m: 0.08783
      closest_approach_nd: 0.29276
      settle_x_error_nd: 0.578
    0.5m:
      closest_approach_m: 0.14614
      closest_approach_nd: 0.29228
      settle_x_error_nd: 0.848
    0.75m:
      closest_approach_m: 0.21476
      closest_approach_nd: 0.28635
      settle_x_error_nd: 0.8572
    1m:
      closest_approach_m: 0.27845
      closest_approach_nd: 0.27845
      settle_x_error_nd: 0.8541
    1.5m:
      closest_approach_m: 0.3992
      closest_approach_nd: 0.26613
      settle_x_error_nd: 0.8435
    2m:
      closest_approach_m: 0.51382
      closest_approach_nd: 0.25691
      settle_x_error_nd: 0.8371
