"""Batched what-if simulation for the reference controllers (``agents.references``).

A ``Planner`` holds a second ``BeamTMDVecEnv`` built from the evaluated
env's own configuration (``config_kwargs``): the true model. Its copies
are restored from snapshots of the evaluated copies (``BeamTMDVecEnv.get_state``
/ ``set_state``, public and bit for bit), then advanced under candidate
action sequences, optionally followed by a feedback law, while the squared
midspan amplitude of every step is recorded: many candidate futures of one
true state per batched step. Only the public env API is used.
"""

from __future__ import annotations

import inspect
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Episode length of the planning env: never reached, so no copy is truncated.
_NEVER = 2**62


def config_kwargs(config: Any) -> dict[str, Any]:
    """``BeamTMDEnv`` keyword arguments that rebuild an env of ``config`` (an ``EnvConfig``).

    Every argument of ``make_config`` that the config carries, the resolved
    integration step and the absorber, with no warm-up (copies are restored
    from snapshots, never reset on purpose).
    """
    from vivenv.envs.config import make_config

    names = inspect.signature(make_config).parameters
    out = {n: getattr(config, n) for n in names if hasattr(config, n)}
    out["absorber"] = config.params.absorber
    out["warmup"] = 0.0
    return out


@dataclass
class Trace:
    """What a batch of candidate futures did (``Planner.run``).

    Attributes
    ----------
    cost : ndarray, shape (n, T)
        ``eta_mid**2`` after each step where ``weight`` is 1, else 0; a copy
        that failed (stroke limit, divergence) costs inf from its failure on.
    actions : ndarray, shape (n, T), float32
        The actions applied (the given ones, or the law's).
    states : list of dict or None
        Snapshots of every copy after ``capture_at`` steps (None if not asked).
    """

    cost: np.ndarray
    actions: np.ndarray
    states: list[dict[str, Any]] | None


class Planner:
    """``n`` copies of the evaluated system for candidate futures.

    Parameters
    ----------
    env : BeamTMDVecEnv
        The evaluated env (its ``config`` is copied; its copies are never touched).
    n : int
        Number of planning copies.
    law : controller, optional
        Feedback law (``predict`` interface) for the steps a plan leaves open;
        bound to the planning env here.
    """

    def __init__(self, env: Any, n: int, law: Any = None) -> None:
        from vivenv.vector import BeamTMDVecEnv

        kwargs = config_kwargs(env.get_attr("config", [0])[0])
        self.env = BeamTMDVecEnv(n, max_episode_steps=_NEVER, **kwargs)
        self.n = n
        # set_state marks the copies started; reset() once so the env accepts steps
        # even before the first restore (its warm-up is zero, so this is cheap).
        self.env.seed(0)
        self.obs = self.env.reset()
        self.law = law.bind(self.env) if law is not None else None

    def restore(self, states: Sequence[dict[str, Any]]) -> None:
        """Set copy ``j`` to ``states[j]`` (len ``n``); the observation comes with it."""
        if len(states) != self.n:
            raise ValueError(f"need {self.n} states, got {len(states)}")
        for j, s in enumerate(states):
            self.env.set_state(j, s)
        self.obs = np.stack([np.asarray(s["obs"], np.float32) for s in states])

    def run(
        self,
        steps: int,
        actions: np.ndarray | None,
        weight: np.ndarray,
        law_from: np.ndarray | None = None,
        capture_at: int | None = None,
    ) -> Trace:
        """Advance every copy ``steps`` steps from where it is.

        Parameters
        ----------
        steps : int
        actions : ndarray, shape (n, >= steps) or None
            Action of copy ``j`` at step ``h``; ignored where the law acts.
        weight : ndarray, shape (steps,)
            1 where a step's amplitude counts (the evaluation's window), else 0.
        law_from : ndarray of int, shape (n,), optional
            Copy ``j`` follows the law from its step ``law_from[j]`` on (0: only
            the law; ``steps`` or more: only ``actions``). Default: never.
        capture_at : int, optional
            Snapshot every copy after this many steps (``Trace.states``).
        """
        n = self.n
        cost = np.zeros((n, steps))
        applied = np.zeros((n, steps), np.float32)
        alive = np.ones(n, dtype=bool)
        if law_from is None:
            law_from = np.full(n, steps)
        if (law_from < steps).any() and self.law is None:
            raise ValueError("law_from asks for the law, but this planner has none")
        states = None
        obs = self.obs
        for h in range(steps):
            if capture_at == h:
                states = [self.env.get_state(j) for j in range(n)]
            use_law = law_from <= h
            a = np.empty(n, np.float32)
            if actions is not None:
                a[:] = actions[:, h]
            if use_law.any():
                la, _ = self.law.predict(obs, deterministic=True)
                a[use_law] = np.asarray(la, np.float32).reshape(-1)[use_law]
            applied[:, h] = a
            obs, _, dones, infos = self.env.step(a.reshape(-1, 1))
            eta = np.fromiter((i["eta_mid"] for i in infos), float, n)
            # A done copy failed (the time limit is never reached) and was reset:
            # it costs inf from here, whatever its reset copy does afterwards.
            alive &= ~dones
            cost[:, h] = np.where(alive, weight[h] * eta * eta, np.inf)
        if capture_at == steps:
            states = [self.env.get_state(j) for j in range(n)]
        self.obs = obs
        return Trace(cost, applied, states)

    def close(self) -> None:
        self.env.close()


def plant_only(condition: Any) -> bool:
    """True if ``condition`` (``agents.evaluation.conditions.Condition``) changes the plant at most.

    A planner on the env's model knows plant changes (they are the env's), not
    sensor noise, actuator lag or a flow that varies on its own. ``None`` is the
    design condition (a caller below the evaluation, such as an imitation teacher).
    """
    if condition is None:
        return True
    return not (condition.noise or condition.lag or condition.ramp or condition.turbulence)


def window_weight(t0: int, steps: int, skip: int, n_steps: int) -> np.ndarray:
    """1 for the steps ``t0 .. t0 + steps - 1`` that lie in the window ``[skip, n_steps)``."""
    t = t0 + np.arange(steps)
    return ((t >= skip) & (t < n_steps)).astype(float)
