# rl-baselines3-zoo hyperparameters for vivenv, in the zoo's own format
# (keyed by environment id; the zoo evaluates the policy_kwargs and normalize
# strings itself). Train with:
#   python -m rl_zoo3.train --algo ppo --env vivenv/BeamTMD-v0 --gym-packages vivenv \
#       --conf-file agents/zoo/ppo.yml
# The same setting as agents/configs/ppo.yaml: the Den Hartog-tuned absorber
# with a variable damper (preset "tuned"), semi-active control, 10 time units
# of passive warm-up, the flow speed drawn per episode across lock-in
# (RandomFlowSpeed, u in [0.5, 1.6]), 1000 control steps per episode. One
# difference: the zoo trains on the env's own reward (minus the interval's mean
# squared amplitude); agents.train's "amplitude" transform (minus its RMS) has
# no zoo counterpart, so the two are not expected to give the same policy.
vivenv/BeamTMD-v0:
  n_envs: 64
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  n_steps: 64
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  normalize: "{'norm_obs': True, 'norm_reward': True, 'clip_obs': 10.0}"
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"
  env_kwargs:
    params: tuned
    control: semi-active
    warmup: 10.0
    max_episode_steps: 1000
  env_wrapper:
    - vivenv.wrappers.RandomFlowSpeed:
        low: 0.5
        high: 1.6
