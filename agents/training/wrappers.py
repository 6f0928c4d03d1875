"""Training-time wrappers: a lag drawn per copy and episode; a residual around a law.

``RandomLag`` wraps a VecEnv of ``BeamTMDEnv`` copies (``BeamTMDVecEnv`` or a
``DummyVecEnv``): at each episode start copy ``i`` draws a time constant
``tau ~ U(low, high)`` from a generator of its own (seeded ``seed + i`` on
``LAG_STREAM``) and filters its commands as ``vivenv.wrappers.ActuatorLag``
does, ``a_k = a_{k-1} + (1 - exp(-control_dt / tau)) (clip(a_cmd,k) - a_{k-1})``,
starting from the env's initial applied action. The observation's ``action``
entry then shows the applied (lagged) action, as under the evaluation's
``--lag``. A policy trained on a range of lags meets the lag conditions of the
robustness suite (``--suite robustness``) as a plant it has seen, without
knowing the value.

``ResidualAction`` turns the policy's action into a bounded correction of a
classical law's (``agents.control.residual``), so the agent trains around the
law; the evaluation's ``ResidualPolicy`` does the same arithmetic.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from vivenv.envs.config import initial_action
from vivenv.envs.privileged import OBS_KEY

from ..control.residual import check_bound, residual_action

#: Stream of the lag draws (independent of the env's and the wrappers' streams).
LAG_STREAM = 0xA61


def lag_rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(LAG_STREAM,)))


def check_lag_range(value: Any) -> tuple[float, float]:
    """``[low, high]`` with ``0 <= low <= high <= 10`` (dimensionless time), else ValueError."""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"randomize_lag must be [low, high], got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi <= 10.0):
        raise ValueError(f"randomize_lag must satisfy 0 <= low <= high <= 10, got {value!r}")
    return lo, hi


class RandomLag(VecEnvWrapper):
    """First-order actuator lag with a time constant drawn per copy and episode.

    Parameters
    ----------
    venv : VecEnv
        Copies of ``BeamTMDEnv`` with a one-dimensional action.
    tau_range : (low, high)
        ``0 <= low <= high``; ``tau = 0`` is no lag.
    seed : int
        Copy ``i`` draws from ``lag_rng(seed + i)``.
    """

    def __init__(self, venv: Any, tau_range: Any, seed: int) -> None:
        if venv.action_space.shape != (1,):
            raise ValueError(f"RandomLag needs a one-dimensional action, got shape "
                             f"{venv.action_space.shape}")  # fmt: skip
        super().__init__(venv)
        self.low, self.high = check_lag_range(tau_range)
        cfg = venv.get_attr("config", [0])[0]
        self.dt = float(cfg.control_dt)
        self.a0 = float(initial_action(cfg))
        n = venv.num_envs
        self.rngs = [lag_rng(seed + i) for i in range(n)]
        self.tau = np.zeros(n)
        self.alpha = np.ones(n)
        self.applied = np.full(n, self.a0)

    def _start(self, i: int) -> None:
        tau = float(self.rngs[i].uniform(self.low, self.high))
        self.tau[i] = tau
        self.alpha[i] = 1.0 if tau == 0.0 else -math.expm1(-self.dt / tau)
        self.applied[i] = self.a0

    def reset(self) -> np.ndarray:
        for i in range(self.num_envs):
            self._start(i)
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        cmd = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
        self.applied = self.applied + self.alpha * (cmd - self.applied)
        self.venv.step_async(self.applied.astype(np.float32).reshape(-1, 1))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            self._start(int(i))
        for i, info in enumerate(infos):
            info["lag_tau"] = float(self.tau[i])
        return obs, rewards, dones, infos


class ResidualAction(VecEnvWrapper):
    """The policy's action as a correction of ``law``: ``residual_action(law(obs), a, bound)``.

    The law reads the raw observation of ``venv`` (the one the last ``reset``
    or ``step`` returned, i.e. after an auto-reset the new episode's first), as
    the evaluation's ``ResidualPolicy`` does; wrap it below any normalisation.

    Parameters
    ----------
    venv : VecEnv
        Copies of ``BeamTMDEnv`` with a one-dimensional action and a Box observation
        (or a privileged env's dict, whose ``"obs"`` entry the law reads).
    law : Controller
        A classical law (``agents.control.residual.build_law``); bound here.
    bound : float
        In (0, 1].
    """

    def __init__(self, venv: Any, law: Any, bound: float) -> None:
        space = venv.observation_space
        #: A privileged env's dict observation: the law reads its sensor entry.
        self._key = OBS_KEY if isinstance(space, spaces.Dict) and OBS_KEY in space.spaces else None
        if self._key is not None:
            space = space[self._key]
        if venv.action_space.shape != (1,) or len(space.shape or ()) != 1:
            raise ValueError("ResidualAction needs a one-dimensional action and a Box observation")
        super().__init__(venv)
        self.law = law.bind(venv)
        self.bound = check_bound(bound)
        self._obs: np.ndarray | None = None
        #: The last actions sent to the env (law + correction), for inspection.
        self.applied: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("ResidualAction: reset() before step()")
        law, _ = self.law.predict(self._obs if self._key is None else self._obs[self._key])
        self.applied = residual_action(law, actions, self.bound)
        self.venv.step_async(self.applied)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        return obs, rewards, dones, infos
