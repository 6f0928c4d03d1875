algo: ppo
env_id: vivenv/BeamTMD-v1
seed: 3
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 64
  - 64
  activation_fn: tanh
  log_std_init: -1.0
normalize:
  norm_obs: true
  norm_reward: false
  clip_obs: 10.0
env_kwargs:
  params:
    mu: 0.005
    r: 784.0
    gamma: null
    c_L: 0.17500000000000002
    c_D: 2.3333333333333335
    Omega_0s: 8.79645943005142
    lam: 0.3
    delta_w: 84.0
    beta: 0.3
    k: 10.637640066902666
    c: 1.2420471603834633
    xi_tmd: 0.5
    m_a: 0.2617993877991494
    n_modes: 10
    n_wake: 32
    wake: distributed
    nonlinearity: local
    absorber: tmd
  control: semi-active
  include_flow_speed: true
  c_min: 0.05
  c_max: 18.0
  damping_map: log
flow_speed_range:
- 0.5
- 1.6
max_episode_steps: 200
frame_stack: 4
imitation:
  method: dagger
  teacher: mpc
  iterations: 3
  copies: 4
  steps: 200
  speed_range:
  - 0.5
  - 1.6
  warmup: 25.0
  frame_stack: 4
  beta: 0.5
  epochs: 30
  batch_size: 256
  learning_rate: 0.001
  net_arch:
  - 64
  - 64
  log_std_init: -1.0
  seed: 3
  device: viscous
env_spec:
  obs_names:
  - eta
  - eta_dot
  - eta_ddot
  - stroke
  - stroke_rate
  - action
  - u
  control: semi-active
  control_dt: 0.025
  c_min: 0.05
  c_max: 18.0
  damping_map: log
  F_max: 0.5
