# Asymmetric actor-critic (agents.control.asymmetric, issue 17): PPO whose
# critic reads the sensors and the true model state (env_kwargs.privileged:
# the modal state, the wake, the flow speed), whose actor reads the sensors
# only. The true state is for the critic's value baseline during training;
# the deployed policy never sees it (agents.control.policy feeds it NaN).
#   python -m agents.train --config-dir agents/configs/asymmetric --env-id vivenv/BeamTMD-v1 --seeds 0 1 2 3 4
# Built on the residual policy around groundhook-hybrid-scheduled
# (agents/configs/residual/ppo.yaml), the best learner so far: the correction
# starts from the law, so a better critic can only sharpen an already good
# policy; everything else is that config's (budget, network, normalisation,
# which normalises the privileged entry too: its scales span decades).
# No frame stacking: the privileged state is Markov, and agents.train refuses it.
default:
  n_envs: 16
  total_timesteps: 300000
  policy: AsymmetricPolicy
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
    privileged: true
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

vivenv/BeamTMD-v1: {}
