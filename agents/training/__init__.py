"""Training a policy with stable-baselines3: ``python -m agents.train``.

``command`` (arguments, the resolved config, ``run``/``main``), ``checks``
(config validation), ``session`` (the SB3 model, its envs, callbacks),
``wrappers`` (training-only env wrappers), ``checkpoint`` (atomic
checkpoints, resume), ``rundir`` (the run directory's files).
"""
