# Residual TQC (sb3_contrib.TQC): the off-policy learner around groundhook-hybrid-scheduled,
# action = clip(law + bound * a, -1, 1), the actor's mean head starting at zero (training
# starts from the law); otherwise the SAC entries of agents/configs/sac.yaml.
#   python -m agents.train --algo tqc --config-dir agents/configs/residual --env-id vivenv/BeamTMD-v1 --seeds 0 1 2 3 4
default:
  n_envs: 8
  total_timesteps: 60000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    n_critics: 2
    n_quantiles: 25
  hyperparams:
    learning_rate: 1.0e-3
    buffer_size: 200000
    learning_starts: 2000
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
    include_flow_speed: true
  residual:
    law: groundhook-hybrid-scheduled
    bound: 0.5
  flow_speed_range: [0.5, 1.6]
  reward: amplitude
  max_episode_steps: 1000
  vec_env: batched
  eval:
    freq: 20000
    speeds: [0.5, 0.7, 0.9, 1.1, 1.3, 1.5]
  checkpoint_freq: 20000

vivenv/BeamTMD-v1: {}
