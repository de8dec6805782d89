schema_version: 1
name: pendulum_dr
system: pendulum
action_form: torque
homogeneous: false
observation:
- cos_theta
- sin_theta
- theta_rate_rad_s
action_limit_nd: 30.0
dt_tau: 0.05
sample_period_s: 0.05
nominal:
  mass_kg: 1.0
  cable_length_m: 9.81
  g_m_s2: 9.81
  torque_limit_nm: 30.0
validity:
  cable_length_m:
  - 6.0
  - 8.0
  mass_kg:
  - 0.5
  - 2.5
task:
  episode_tau: 20.0
  start_theta_rad: 3.141592653589793
network:
  hidden:
  - 400
  - 300
  activation: relu
  output: tanh
  weights: actor.npz
training:
  command: policies train pendulum --dr --seed 0 --steps 300000 --stop-after-successes
    3 --out policies/zoo/pendulum_dr --no-progress
  seed: 0
  git_commit: cfc4d0163042bece59a1bc236436819747a73adf
  wall_time_s: 677.3
  env_steps: 300000
  updates: 35902
  checkpoint_env_step: 201600
  first_success_env_step: null
  first_success_wall_s: null
  torch_version: 2.13.0+cpu
  hyperparameters:
    seed: 0
    total_env_steps: 300000
    buffer_size: 1000000
    batch_size: 256
    gamma: 0.99
    tau: 0.005
    actor_lr: 0.0001
    critic_lr: 0.001
    noise_variance: 0.6
    noise_variance_final: 0.6
    noise_spread: 4.0
    learning_starts: 12800
    updates_per_env_step: 0.125
    reward_scale: 0.1
    n_step: 3
    eval_every_env_steps: 3200
    stop_after_successes: 3
    hidden:
    - 400
    - 300
    actor_out_init: null
    torch_threads: 1
    progress: false
final_evaluation:
  grid_scaled_limit:
    points: 24.0
    successes: 6.0
    ts_itae_mean: 108.38751939219503
    ts_itae_spread: 0.02283848809224788
  grid_fixed_50nm:
    points: 24.0
    successes: 11.0
    ts_itae_mean: 54.51374664090729
    ts_itae_spread: 1.9745709416511725
  nominal_30nm:
    points: 1.0
    successes: 1.0
    ts_itae_mean: 110.09871560404513
    ts_itae_spread: 0.0
