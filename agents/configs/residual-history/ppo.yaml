# Residual PPO with a history (frame_stack: 4, the last 4 observations, oldest first;
# the law still reads the newest) -- otherwise agents/configs/residual/ppo.yaml.
# Residual PPO (agents.control.residual): the agent's action is a bounded
# correction of groundhook-hybrid-scheduled's, action = clip(law + bound * a, -1, 1);
# the action head starts at zero, so training starts from the law. The law needs
# vivenv/BeamTMD-v1's damper and the measured flow speed:
#   python -m agents.train --config-dir agents/configs/residual-history --env-id vivenv/BeamTMD-v1 --seeds 0 1 2 3 4
# Other entries as agents/configs/ppo.yaml; log_std_init -1 (std 0.37, times the
# bound): exploration scaled to a correction, not to the whole damper range.
default:
  n_envs: 16
  total_timesteps: 300000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -1.0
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
    freq: 50000
    speeds: [0.5, 0.7, 0.9, 1.1, 1.3, 1.5]
  checkpoint_freq: 200000
  frame_stack: 4

vivenv/BeamTMD-v1: {}
