schema_version: 1
name: pendulum
system: pendulum
action_form: torque
homogeneous: true
observation:
- cos_theta
- sin_theta
- theta_rate_nd
action_limit_nd: 30.0
dt_tau: 0.05
sample_period_s: null
nominal:
  mass_kg: 1.0
  cable_length_m: 9.81
  g_m_s2: 9.81
  torque_limit_nm: 30.0
validity:
  cable_length_m:
  - 0.1
  - 100.0
  mass_kg:
  - 0.01
  - 100.0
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
  command: policies train pendulum --seed 0 --steps 400000 --out policies/zoo/pendulum
    --no-progress
  seed: 0
  git_commit: 83e9a54e7e4f7f846deea01bc42f9e47b34ea4ec
  wall_time_s: 744.4
  env_steps: 400000
  updates: 48402
  checkpoint_env_step: 169600
  first_success_env_step: 64000
  first_success_wall_s: 117.1
  torch_version: 2.13.0+cpu
  hyperparameters:
    seed: 0
    total_env_steps: 400000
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
    stop_after_successes: 0
    hidden:
    - 400
    - 300
    actor_out_init: null
    torch_threads: 1
    progress: false
final_evaluation:
  grid_scaled_limit:
    points: 24.0
    successes: 24.0
    ts_itae_mean: 112.35834849519308
    ts_itae_spread: 6.869814822886518e-11
  grid_fixed_50nm:
    points: 24.0
    successes: 17.0
    ts_itae_mean: 112.35834849436924
    ts_itae_spread: 6.86981482293689e-11
  nominal_30nm:
    points: 1.0
    successes: 1.0
    ts_itae_mean: 112.35834841006825
    ts_itae_spread: 0.0
