"""``mpc``: receding-horizon sampling control on the true model (``agents.references.base``)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import Reference, _check_int
from .planning import Planner, window_weight


@dataclass(frozen=True)
class MPCSettings:
    """Receding-horizon sampling control (``mpc``).

    Attributes
    ----------
    horizon : int
        Planned control steps.
    tail : int
        Steps of the law after the plan, in the cost (so a plan is not judged
        by where it leaves the state only at its end).
    samples : int
        Candidate plans per step and episode (the law and the shifted
        previous plan included).
    sigma : float
        Standard deviation of the perturbations of the shifted plan (action units).
    seed : int
    """

    horizon: int = 10
    tail: int = 40
    samples: int = 24
    sigma: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        _check_int("horizon", self.horizon, 1)
        _check_int("tail", self.tail, 0)
        _check_int("samples", self.samples, 3)
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"sigma must be a positive number, got {self.sigma!r}")


class MPC(Reference):
    """``mpc``: receding-horizon sampling control on the true model (module docstring)."""

    name = kind = "mpc"

    def attach(self, venv: Any, rows: Any, settings: Any) -> None:
        super().attach(venv, rows, settings)
        o: MPCSettings = self.options
        self.planner: Planner | None = None
        self.plans = np.zeros((len(self.rows), o.horizon), np.float32)
        self.have_plan = np.zeros(len(self.rows), dtype=bool)
        self.live = np.zeros((len(self.rows), settings.n_steps), np.float32)
        self.key: dict[str, Any] | None = None
        self.step_times: list[float] = []

    def _cached(self, states: list[dict[str, Any]]) -> np.ndarray | None:
        self.key = self.cache_key(states) if self.cache is not None else None
        return super()._cached(states)

    def _act_live(self, states: list[dict[str, Any]], t: int) -> np.ndarray:
        t0 = time.perf_counter()
        action = mpc_step(self, states, t)
        self.step_times.append(time.perf_counter() - t0)
        return action

    def _record(self, t: int, action: np.ndarray) -> None:
        if self.history is not None:
            return
        self.live[:, t] = action
        if t == self.settings.n_steps - 1:
            self.elapsed = float(sum(self.step_times))
            if self.planner is not None:
                self.planner.close()
                self.planner = None
            if self.key is not None and self.cache is not None:
                self.cache.put(self.key, self.live, None)


def mpc_step(ref: MPC, states: list[dict[str, Any]], t: int) -> np.ndarray:
    """The first action of the best plan for every copy at step ``t``."""
    o: MPCSettings = ref.options
    s = ref.settings
    E, N, H = len(states), o.samples, o.horizon
    steps = min(H + o.tail, s.n_steps - t)
    obs = np.stack([np.asarray(x["obs"], np.float32) for x in states])
    if t + steps <= s.skip:  # the horizon does not reach the window: nothing to weigh
        a, _ = ref.law.predict(obs, deterministic=True)
        return np.asarray(a, np.float32).reshape(-1)
    if ref.planner is None:
        ref.planner = Planner(ref.venv, E * N, ref.law)
    rng = np.random.default_rng([o.seed, t])
    shifted = np.concatenate([ref.plans[:, 1:], ref.plans[:, -1:]], axis=1)
    if not ref.have_plan.all():  # the first plan: the law's next actions
        first = ~ref.have_plan
        shifted[first] = _law_actions(ref, [states[i] for i in np.flatnonzero(first)], H)
    # Candidate 0: the law throughout; 1: the shifted plan; the others perturb it.
    cand = np.repeat(shifted[:, None, :], N, axis=1)  # (E, N, H)
    noise = rng.standard_normal((E, N - 2, H)).astype(np.float32) * np.float32(o.sigma)
    cand[:, 2:] = np.clip(cand[:, 2:] + noise, -1.0, 1.0)
    law_from = np.full((E, N), H)
    law_from[:, 0] = 0
    ref.planner.restore([x for x in states for _ in range(N)])
    tr = ref.planner.run(steps, _pad(cand.reshape(E * N, H), steps),
                         window_weight(t, steps, s.skip, s.n_steps),
                         law_from=law_from.reshape(-1))  # fmt: skip
    total = tr.cost.sum(axis=1).reshape(E, N)
    best = np.argmin(total, axis=1)
    taken = tr.actions.reshape(E, N, steps)[np.arange(E), best]
    ref.plans[:, : min(H, steps)] = taken[:, :H]
    ref.have_plan[:] = True
    return taken[:, 0].copy()


def _pad(a: np.ndarray, steps: int) -> np.ndarray:
    if a.shape[1] >= steps:
        return a
    return np.concatenate([a, np.zeros((a.shape[0], steps - a.shape[1]), a.dtype)], axis=1)


def _law_actions(ref: MPC, states: list[dict[str, Any]], H: int) -> np.ndarray:
    """The law's next ``H`` actions from each of ``states``, shape ``(len(states), H)``."""
    p = Planner(ref.venv, len(states), ref.law)
    try:
        p.restore(states)
        return p.run(H, None, np.zeros(H), np.zeros(len(states), int)).actions
    finally:
        p.close()
