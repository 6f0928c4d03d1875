n_envs: 16
total_timesteps: 300000
policy: MlpPolicy
policy_kwargs:
  net_arch:
  - 64
  - 64
  activation_fn: tanh
  log_std_init: -1.0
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
  control: semi-active
  warmup: 10.0
  include_flow_speed: true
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
residual:
  law: groundhook-hybrid-scheduled
  bound: 0.5
  constants:
    angle:
    - 90.0
    - 87.5
    - 88.33333333333333
    - 90.0
    - 90.0
    - 74.16666666666667
    - 75.0
    - 60.833333333333336
    - 15.833333333333334
    - 4.166666666666667
    - 10.833333333333336
    - 15.0
    mean_rms: 0.0022026801138826705
    rms:
    - 0.0012052499391497192
    - 0.0006924450451655368
    - 0.0007136975402479713
    - 0.0009438803455612149
    - 0.0018681967348475968
    - 0.0027000990562955998
    - 0.0032437711901124114
    - 0.003345954900004702
    - 0.00329445349835348
    - 0.0029970475435342177
    - 0.002771521673703865
    - 0.0026558438996157323
    speeds:
    - 0.5
    - 0.6
    - 0.7
    - 0.8
    - 0.9
    - 1.0
    - 1.1
    - 1.2
    - 1.3
    - 1.4
    - 1.5
    - 1.6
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
frame_stack: 4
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
  control: semi-active
  control_dt: 0.025
  c_min: 0.05
  c_max: 18.0
  damping_map: log
  F_max: 0.5
