# PPO hyperparameters, keyed by environment id; the env entry is merged over
# `default`. Values are plain YAML: names (activation_fn, "lin_<x>" schedules)
# are mapped explicitly in agents/training/session.py, never evaluated.
default:
  n_envs: 16
  total_timesteps: 1000000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
  hyperparams:
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    gamma: 0.99
    gae_lambda: 0.95
    learning_rate: 3.0e-4
    clip_range: 0.2
    ent_coef: 0.0
    max_grad_norm: 0.5
  normalize:
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
  # Environment: the Den Hartog-tuned absorber with a variable damper
  # (agents.tuning), flow speed drawn per episode across lock-in.
  device: den-hartog
  env_kwargs:
    control: semi-active
    warmup: 10.0
  flow_speed_range: [0.5, 1.6]
  # "amplitude": train on the interval RMS amplitude, -sqrt(-r) (agents.train.REWARDS)
  reward: amplitude
  max_episode_steps: 1000
  vec_env: batched
  eval:
    freq: 50000
    speeds: [0.5, 0.7, 0.9, 1.1, 1.3, 1.5]
  checkpoint_freq: 200000

vivenv/BeamTMD-v0: {}
