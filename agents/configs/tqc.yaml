# TQC hyperparameters (sb3_contrib.TQC), keyed by environment id (see ppo.yaml): the SAC
# entries of sac.yaml plus TQC's quantile critics. Not tuned and not trained here; the tuned
# TQC is the residual one, agents/configs/residual/tqc.yaml.
#   python -m agents.train --algo tqc --seed 0
default:
  n_envs: 8
  total_timesteps: 200000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    n_critics: 2
    n_quantiles: 25
  hyperparams:
    learning_rate: 1.0e-3
    buffer_size: 200000
    learning_starts: 5000
    batch_size: 256
    gamma: 0.98
    tau: 0.02
    train_freq: 8
    gradient_steps: 4
    ent_coef: auto
    top_quantiles_to_drop_per_net: 2
  normalize:
    norm_obs: true
    norm_reward: true
    clip_obs: 10.0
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
    freq: 25000
    speeds: [0.5, 0.7, 0.9, 1.1, 1.3, 1.5]
  checkpoint_freq: 100000

vivenv/BeamTMD-v0: {}
