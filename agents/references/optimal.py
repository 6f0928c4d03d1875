"""``optimal``: the damping history optimised offline per episode (``agents.references.base``)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .. import registry
from ..control.base import Controller
from . import WARM_START_LAW
from .base import Reference, _check_int, run_offline
from .cache import ReferenceCache
from .mpc import MPC, MPCSettings
from .planning import Planner, window_weight


@dataclass(frozen=True)
class OptimalSettings:
    """Hill climbing of the damping history (``optimal``).

    Attributes
    ----------
    block : int
        Control steps per block of the history (one coordinate block).
    lead : int
        Steps before the window that are optimised too (they set the state at
        its start); earlier actions stay the law's.
    candidates : int
        Candidate histories per block and episode, the current one included.
    sweeps : int
        Forward passes over the blocks.
    sigmas : tuple of float
        Standard deviations of the Gaussian action perturbations (action units,
        cycled over the candidates), clipped to [-1, 1].
    shifts : tuple of int
        Candidates that move the block's actions by this many steps (switching
        earlier or later: the laws are on-off).
    seed : int
        Seed of the perturbations (with the episode's block and sweep).
    """

    block: int = 25
    lead: int = 50
    candidates: int = 16
    sweeps: int = 6
    sigmas: tuple[float, ...] = (0.1, 0.3, 0.6, 1.0)
    shifts: tuple[int, ...] = (-2, -1, 1, 2)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("block", "candidates", "sweeps"):
            _check_int(name, getattr(self, name), 1)
        _check_int("lead", self.lead, 0)
        if self.candidates < 2 + len(self.shifts):
            raise ValueError(
                f"candidates must be >= {2 + len(self.shifts)} (the current "
                f"history, the shifts, one perturbation), got {self.candidates}"
            )
        if not self.sigmas or not all(np.isfinite(s) and s > 0 for s in self.sigmas):
            raise ValueError(f"sigmas must be positive numbers, got {self.sigmas!r}")


class Optimal(Reference):
    """``optimal``: the damping history optimised offline per episode (module docstring)."""

    name = kind = "optimal"

    def __init__(self, law: Controller, options: OptimalSettings,
                 cache: ReferenceCache | None, mpc: MPC | None = None) -> None:  # fmt: skip
        super().__init__(law, options, cache)
        self.mpc = mpc

    def cache_key(self, states: list[dict[str, Any]]) -> dict[str, Any]:
        mpc = None if self.mpc is None else asdict(self.mpc.options)
        return ReferenceCache.key(self.name, self.settings, {**asdict(self.options), "mpc": mpc},
                                  self.law.describe(), self.venv, states)  # fmt: skip

    def _act_live(self, states: list[dict[str, Any]], t: int) -> np.ndarray:
        if t != 0:
            raise RuntimeError("optimal: the history is computed at the first step")
        t0 = time.perf_counter()
        starts = () if self.mpc is None else (run_offline(self.mpc, states, self.venv,
                                                          self.settings),)  # fmt: skip
        self.history, cost = optimise_history(states, self.venv, self.law, self.settings,
                                              self.options, starts)  # fmt: skip
        self.elapsed = time.perf_counter() - t0
        if self.cache is not None:
            self.cache.put(self.cache_key(states), self.history, cost)
        return self.history[:, 0]


def optimise_history(
    states: list[dict[str, Any]],
    venv: Any,
    law: Controller,
    settings: Any,
    o: OptimalSettings,
    starts: tuple[np.ndarray, ...] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Histories ``(E, n_steps)`` float32 and their window cost per episode (sum of eta**2).

    The warm start of each episode is the best of the law's closed-loop history
    and the open-loop ``starts`` (each ``(E, n_steps)``, e.g. ``mpc``'s).
    """
    E, n, K = len(states), settings.n_steps, o.candidates
    skip = settings.skip
    start = max(0, skip - o.lead)
    M = 1 + len(starts)
    warm = Planner(venv, E * M, law)
    try:  # candidate 0 of each episode: the law from the true state, recorded
        warm.restore([s for s in states for _ in range(M)])
        given = np.zeros((E, M, n), np.float32)
        for m, h in enumerate(starts, 1):
            given[:, m] = h
        law_from = np.tile(np.r_[0, np.full(M - 1, n)], E)
        tr = warm.run(n, given.reshape(E * M, n), window_weight(0, n, skip, n), law_from,
                      capture_at=start)  # fmt: skip
    finally:
        warm.close()
    pick = np.arange(E) * M + np.argmin(tr.cost.sum(axis=1).reshape(E, M), axis=1)
    hist, cost = tr.actions[pick].copy(), tr.cost[pick].copy()
    assert tr.states is not None
    at_start = [tr.states[j] for j in pick.tolist()]
    plan = Planner(venv, E * K)
    try:
        for sweep in range(o.sweeps):
            snap = at_start
            for b0 in range(start, n, o.block):
                b1 = min(b0 + o.block, n)
                rng = np.random.default_rng([o.seed, sweep, b0])
                cand = np.repeat(hist[:, None, b0:], K, axis=1)  # (E, K, n - b0)
                _perturb(cand, hist[:, b0:], b1 - b0, o, rng)
                plan.restore([s for s in snap for _ in range(K)])
                tr = plan.run(n - b0, cand.reshape(E * K, -1), window_weight(b0, n - b0, skip, n),
                              capture_at=b1 - b0)  # fmt: skip
                total = tr.cost.sum(axis=1).reshape(E, K)
                best = np.argmin(total, axis=1)
                # Only a strict improvement replaces the current history (candidate 0).
                keep = np.where(total[np.arange(E), best] < total[:, 0], best, 0)
                assert tr.states is not None
                for e, k in enumerate(keep.tolist()):
                    hist[e, b0:b1] = cand[e, k, : b1 - b0]
                    cost[e, b0:] = tr.cost[e * K + k]
                snap = [tr.states[e * K + k] for e, k in enumerate(keep.tolist())]
    finally:
        plan.close()
    return hist, cost.sum(axis=1)


def _perturb(cand: np.ndarray, hist: np.ndarray, m: int, o: OptimalSettings,
             rng: np.random.Generator) -> None:  # fmt: skip
    """Candidates 1.. of ``cand`` (E, K, T): the first ``m`` actions shifted or perturbed."""
    E, K, T = cand.shape
    k = 1
    for d in o.shifts:  # action at step j becomes the current one at j - d
        idx = np.clip(np.arange(m) - d, 0, T - 1)
        cand[:, k, :m] = hist[:, idx]
        k += 1
    for j, kk in enumerate(range(k, K)):
        sigma = o.sigmas[j % len(o.sigmas)]
        noise = rng.standard_normal((E, m)).astype(np.float32) * np.float32(sigma)
        cand[:, kk, :m] = np.clip(hist[:, :m] + noise, -1.0, 1.0)


def build(b: Any, kind: str = "optimal") -> Reference:
    """Entry point of the table (``agents.registry``): ``optimal`` or ``mpc``.

    Both start from the tuned warm-start law (``agents.references.WARM_START_LAW``);
    ``optimal`` starts from the better of that law and ``mpc``, per episode.
    """
    law = registry.make_controller(WARM_START_LAW, b.tuned, b.base)
    mpc = MPC(law, MPCSettings(), ReferenceCache())
    if kind == "optimal":
        return Optimal(law, OptimalSettings(), ReferenceCache(), mpc)
    return mpc
