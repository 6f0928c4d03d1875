n_envs: 16
total_timesteps: 1000000
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 64
  - 64
  activation_fn: tanh
hyperparams:
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
env_kwargs:
  control: semi-active-kc
  warmup: 10.0
  include_flow_speed: true
  stiffness_passive: true
  stiffness_recovery: 0.5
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
flow_speed_range:
- 0.5
- 1.6
reward: amplitude
max_episode_steps: 1000
vec_env: batched
eval:
  freq: 50000
  speeds:
  - 0.5
  - 0.7
  - 0.9
  - 1.1
  - 1.3
  - 1.5
checkpoint_freq: 200000
algo: ppo
env_id: vivenv/BeamTMD-v1
seed: 3
device: den-hartog
env_spec:
  obs_names:
  - eta
  - eta_dot
  - eta_ddot
  - stroke
  - stroke_rate
  - action
  - u
  - k_action
  control: semi-active-kc
  control_dt: 0.025
  c_min: 0.05
  c_max: 18.0
  damping_map: log
  F_max: 0.5
  k_min: 5.0
  k_max: 150.0
  stiffness_map: log
  k_rate: 20.0
