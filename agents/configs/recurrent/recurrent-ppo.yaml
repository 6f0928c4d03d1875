# Residual recurrent PPO (sb3_contrib.RecurrentPPO, MlpLstmPolicy): the residual policy of
# agents/configs/residual/ppo.yaml (a bounded correction of groundhook-hybrid-scheduled's
# action, the action head starting at zero) with an LSTM in front of the actor and the
# critic, so the correction can depend on the history of the measurements, not on the
# last one only. The file is named after the algorithm (agents.train reads <algo>.yaml):
#   python -m agents.train --algo recurrent-ppo --config-dir agents/configs/recurrent --env-id vivenv/BeamTMD-v1 --seeds 0 1 2 3 4
# Budget 150k steps, half the feed-forward residual's 300k: the LSTM costs ~5x the CPU per
# env-step (~1100 vs ~5100 env-steps per CPU-s measured; 137 CPU-s a seed), and 5 seeds had
# to fit in ~35 min of a shared 2-core machine (docs/training.md). n_epochs 5 (not 10) for
# the same reason.
default:
  n_envs: 16
  total_timesteps: 150000
  policy: MlpLstmPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    log_std_init: -1.0
    lstm_hidden_size: 32
    n_lstm_layers: 1
  hyperparams:
    n_steps: 256
    batch_size: 512
    n_epochs: 5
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
  checkpoint_freq: 50000

vivenv/BeamTMD-v1: {}
