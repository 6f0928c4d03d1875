# PPO hyperparameters, keyed by environment id; the env entry is merged over
# `default`. Values are plain YAML: names (activation_fn, "lin_<x>" schedules)
# are mapped explicitly in agents/training/session.py, never evaluated.
# 64 copies x 64 steps per update (4096 env-steps, as the earlier 16 x 256): the same
# minibatches and epochs, so the same gradient work per env-step, in a quarter of the
# policy calls of the rollout. 1.55x the end-to-end throughput with the same learning
# (3 seeds x 300k steps: final evaluation return -108.8 +- 1.8 against -108.3 +- 1.1;
# results/learning/training_cost/, benchmarks/bench_train.py). Larger minibatches go
# faster still and learn less per env-step (same file).
default:
  n_envs: 64
  total_timesteps: 1000000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
  hyperparams:
    n_steps: 64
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
