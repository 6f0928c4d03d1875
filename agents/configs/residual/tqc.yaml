# Residual TQC (sb3_contrib.TQC): the off-policy learner around groundhook-hybrid-scheduled,
# action = clip(law + bound * a, -1, 1), the actor's mean head starting at zero (training
# starts from the law); otherwise the SAC entries of agents/configs/sac.yaml.
#   python -m agents.train --algo tqc --config-dir agents/configs/residual --env-id vivenv/BeamTMD-v1 --seeds 0 1 2 3 4
# learning_rate, gamma, tau, gradient_steps, top_quantiles_to_drop_per_net and batch_size
# are the best trial (38c73be0: score 0.002190, the law's 0.002264 on the same grid) of an
# Optuna/ASHA search of 8 trials x 30k steps (3 finished, 5 pruned), from the repository root:
#   python -m agents.tune --algo tqc --config-dir agents/configs/residual --env-id vivenv/BeamTMD-v1 \
#     --search --n-trials 8 --total-timesteps 30000 --report-every 10000 -s eval.freq=0 \
#     --num-cpus 2 --space learning_rate=loguniform:2e-4:3e-3 gamma=choice:0.95,0.98,0.99 \
#     tau=loguniform:0.005:0.05 gradient_steps=choice:2,4,8 \
#     top_quantiles_to_drop_per_net=int:0:5 batch_size=choice:128,256
# (before the search: learning_rate 1e-3, tau 0.02, top_quantiles_to_drop_per_net 2).
# total_timesteps 30k, the trials' budget: 5 seeds x 60k scored worse than 5 x 30k on the
# default evaluation (mean RMS 2.504e-3 vs 2.230e-3, the law 2.203e-3; the correction grows
# and spends more damper energy); ~900 env-steps per CPU-s (docs/training.md).
default:
  n_envs: 8
  total_timesteps: 30000
  policy: MlpPolicy
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
    n_critics: 2
    n_quantiles: 25
  hyperparams:
    learning_rate: 0.001847536201967415
    buffer_size: 200000
    learning_starts: 2000
    batch_size: 256
    gamma: 0.98
    tau: 0.04736193848026205
    train_freq: 8
    gradient_steps: 4
    ent_coef: auto
    top_quantiles_to_drop_per_net: 4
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
