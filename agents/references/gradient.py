"""``optimal-gradient``: the damping history of each episode optimised by L-BFGS-B.

A reference as ``optimal`` (``agents.references.optimal``): per episode, from the
true state right after the evaluation's warm-up, the damping actions from
step ``start = skip - lead`` to the episode's end are optimised for the
evaluation's window cost (sum of ``eta_mid**2`` over ``[skip, n_steps)``,
exactly what ``agents.rollout`` scores), with bounds [-1, 1], by
``scipy.optimize.minimize(method="L-BFGS-B")``; the gradient by batched
forward differences on restored planning copies
(``agents.references.lockstep.WindowCost``). The earlier actions are the
start's.

Starts, per episode: the scheduled hybrid law's closed-loop history,
``optimal``'s history and ``mpc``'s (each through its cache, so the
committed histories of the default evaluation cost nothing). Every start
is searched for ``screen`` evaluations (one evaluation: the cost and its
gradient), then only the episode's best continues, to ``evaluations`` in
all. All searches of all episodes run in lockstep, their evaluations in
one batch of planning copies (``lockstep.Lockstep``). The best
history evaluated is kept, so the result is never worse than the best
start (with ``optimal`` among the starts, never worse than ``optimal``).
It is replayed open loop and the model is exact: the evaluated episode is
the optimised one bit for bit. Ctrl-C ends the search and keeps the best
history so far (not cached); every run keeps a journal of its evaluations
beside the cache, so a killed or interrupted run resumes where it stopped,
bit for bit.
"""

from __future__ import annotations

import functools
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import registry
from ..control.base import Controller
from . import WARM_START_LAW
from .base import Reference, _check_int, run_offline
from .cache import ReferenceCache
from .lockstep import Lockstep, WindowCost, load_journal, save_journal
from .planning import Planner, window_weight

#: Bump when the search code here changes its results (part of the cache key).
GRADIENT_VERSION = 1


@dataclass(frozen=True)
class GradientSettings:
    """L-BFGS-B over the damping history (``optimal-gradient``).

    Attributes
    ----------
    lead : int
        Steps before the window that are optimised too (they set the state at
        its start); ``start = max(0, skip - lead)``.
    evaluations : int
        Evaluations (window cost and gradient) of the best start per episode,
        its screening included.
    screen : int
        Evaluations of every start before only the best per episode continues.
    block : int
        Steps perturbed together (planning copies per search and batch).
    step : float
        Forward-difference step in action units (float32 actions; see
        ``lockstep.perturbed``).
    memory : int
        L-BFGS-B's number of correction pairs (``maxcor``).
    first_step : float
        2-norm of L-BFGS-B's first step in action units (``Lockstep``'s ``unit``).
    """

    lead: int = 50
    evaluations: int = 28
    screen: int = 3
    block: int = 25
    step: float = 1e-5
    memory: int = 10
    first_step: float = 0.1

    def __post_init__(self) -> None:
        _check_int("lead", self.lead, 0)
        for name in ("evaluations", "screen", "block", "memory"):
            _check_int(name, getattr(self, name), 1)
        if self.screen > self.evaluations:
            raise ValueError(
                f"screen must be <= evaluations ({self.evaluations}), got {self.screen}"
            )
        if not (np.isfinite(self.first_step) and self.first_step > 0):
            raise ValueError(f"first_step must be a positive number, got {self.first_step!r}")
        if not (np.isfinite(self.step) and 0 < self.step <= 0.1):
            raise ValueError(f"step must be a number in (0, 0.1], got {self.step!r}")


@dataclass
class GradientResult:
    """What ``optimise_gradient`` found.

    Attributes
    ----------
    history : ndarray, shape (E, n_steps), float32
        The best history per episode.
    cost : ndarray, shape (E,)
        Its window cost (sum of ``eta_mid**2``).
    starts : tuple of str
        The starts' names.
    start_cost : ndarray, shape (E, S)
        Window cost of every start.
    trail : ndarray, shape (batches, E) and (batches, E) int
        ``trail_cost``: the best cost per episode after each batch;
        ``trail_evals``: the evaluations the episode had used by then.
    interrupted : bool
    env_steps : int
    seconds : float
    picked : tuple of str
        The start each episode's best history came from.
    values : list of list of float
        Every cost evaluated, per search (episode ``e``, start ``s``: ``e * S + s``).
    """

    history: np.ndarray
    cost: np.ndarray
    starts: tuple[str, ...]
    start_cost: np.ndarray
    trail_cost: np.ndarray
    trail_evals: np.ndarray
    interrupted: bool
    env_steps: int
    seconds: float
    picked: tuple[str, ...]
    values: list[list[float]]


class OptimalGradient(Reference):
    """``optimal-gradient``: the history per episode optimised by L-BFGS-B (module docstring).

    Parameters
    ----------
    law : Controller
        The warm-start law (memoryless); its closed-loop history is a start.
    options : GradientSettings
    cache : ReferenceCache or None
    optimal, mpc : Reference, optional
        Their histories are starts too (run through their own caches).
    """

    name = kind = "optimal-gradient"
    #: Where the progress lines go (one per batch of evaluations, flushed: the
    #: runs are long); None: silent.
    log: Callable[[str], None] | None = functools.partial(print, flush=True)

    def __init__(
        self,
        law: Controller,
        options: GradientSettings,
        cache: ReferenceCache | None,
        optimal: Reference | None = None,
        mpc: Reference | None = None,
    ) -> None:
        super().__init__(law, options, cache)
        self.optimal, self.mpc = optimal, mpc
        self.result: GradientResult | None = None

    def _start_refs(self) -> list[Reference]:
        return [r for r in (self.optimal, self.mpc) if r is not None]

    #: The search code's version in the cache key.
    version = GRADIENT_VERSION

    def cache_key(self, states: list[dict[str, Any]]) -> dict[str, Any]:
        starts = {r.name: r.describe() for r in self._start_refs()}
        options = {**asdict(self.options), "version": self.version, "starts": starts}
        return ReferenceCache.key(
            self.name, self.settings, options, self.law.describe(), self.venv, states
        )

    def _starts(self, states: list[dict[str, Any]]) -> dict[str, np.ndarray]:
        """The starting histories besides the law's (each through its reference's cache)."""
        return {r.name: run_offline(r, states, self.venv, self.settings)
                for r in self._start_refs()}  # fmt: skip

    def _journal(self, key: dict[str, Any]) -> Path:
        return journal_path(self.cache.path, key)  # type: ignore[union-attr]

    def _search(self, states: list[dict[str, Any]], given: dict[str, np.ndarray],
                journal: Path | None) -> Any:  # fmt: skip
        return optimise_gradient(states, self.venv, self.law, self.settings, self.options,
                                 given, self.log, journal)  # fmt: skip

    def _act_live(self, states: list[dict[str, Any]], t: int) -> np.ndarray:
        if t != 0:
            raise RuntimeError(f"{self.name}: the history is computed at the first step")
        t0 = time.perf_counter()
        given = self._starts(states)
        key = self.cache_key(states)
        journal = None if self.cache is None else self._journal(key)
        self.result = self._search(states, given, journal)
        self.history = self.result.history
        self.elapsed = time.perf_counter() - t0
        if self.result.interrupted:
            if self.log is not None:
                self.log(f"{self.name}: interrupted; using the best histories so far "
                         f"(not cached; the next run resumes from {journal})")  # fmt: skip
        elif self.cache is not None:
            self.cache.put(key, self.history, self.result.cost)
            if journal is not None:
                journal.unlink(missing_ok=True)
        return self.history[:, 0]

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out["warm_start"] = [self.law.name, *(r.name for r in self._start_refs())]
        out["starts"] = {r.name: r.describe() for r in self._start_refs()}
        out.pop("mpc", None)
        return out


def journal_path(cache_file: Path, key: dict[str, Any]) -> Path:
    """Where the run of cache ``key`` keeps its journal: beside the cache file."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return cache_file.with_name(f"optimal-gradient-journal-{digest}.npz")


def law_history(
    states: list[dict[str, Any]], venv: Any, law: Controller, n_steps: int
) -> np.ndarray:
    """The actions ``law`` takes in closed loop from ``states``, shape ``(E, n_steps)``."""
    p = Planner(venv, len(states), law)
    try:
        p.restore(states)
        return p.run(n_steps, None, np.zeros(n_steps), np.zeros(len(states), int)).actions
    finally:
        p.close()


def _replay_starts(
    states: list[dict[str, Any]], venv: Any, settings: Any, hist: np.ndarray, start: int
) -> tuple[np.ndarray, np.ndarray, list]:
    """Per start history ``hist`` (E, S, n): window cost, cost before ``start``, state at it."""
    E, S, n = hist.shape
    p = Planner(venv, E * S)
    try:
        p.restore([s for s in states for _ in range(S)])
        tr = p.run(
            n, hist.reshape(E * S, n), window_weight(0, n, settings.skip, n), capture_at=start
        )
    finally:
        p.close()
    assert tr.states is not None
    return tr.cost.sum(axis=1), tr.cost[:, :start].sum(axis=1), tr.states


def optimise_gradient(
    states: list[dict[str, Any]],
    venv: Any,
    law: Controller,
    settings: Any,
    o: GradientSettings,
    starts: dict[str, np.ndarray] | None = None,
    log: Callable[[str], None] | None = None,
    journal: Path | None = None,
) -> GradientResult:
    """Optimise the history of every episode of ``states`` (module docstring).

    Parameters
    ----------
    states : list of dict
        The true state of every episode after the warm-up (``get_state``).
    venv : BeamTMDVecEnv
        The evaluated env (the planners copy its configuration).
    law : Controller
        Memoryless law; its closed-loop history is the first start.
    settings : EvalSettings
        The window (``skip``, ``n_steps``).
    o : GradientSettings
    starts : dict of str to ndarray (E, n_steps), optional
        Further starting histories (e.g. ``optimal``'s, ``mpc``'s).
    log : callable, optional
        Receives one progress line per batch of evaluations.
    journal : Path, optional
        Written after every batch (``lockstep.save_journal``); if it exists and
        fits, the run resumes from it, bit for bit (the caller deletes it).
    """
    t_begin = time.perf_counter()
    n, E = settings.n_steps, len(states)
    start = max(0, settings.skip - o.lead)
    given = {"law": law_history(states, venv, law, n), **(starts or {})}
    names = tuple(given)
    S = len(names)
    hist = np.stack([np.asarray(given[k], np.float32) for k in names], axis=1)  # (E, S, n)
    full, prefix, at_start = _replay_starts(states, venv, settings, hist, start)
    start_cost = full.reshape(E, S)
    wc = WindowCost(venv, settings, start, o.block, o.step)
    scale = np.repeat(start_cost.min(axis=1), S)

    def evaluate(go: list[int], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, g = wc.value_and_grad([at_start[p] for p in go], x)
        return f + prefix[go], g

    replay = None if journal is None else load_journal(journal, E * S, n - start)
    if replay is not None and log is not None:
        done = sum(len(j) for j in replay)
        log(f"optimal-gradient: resuming from {journal} ({done} evaluations)")

    def report(ls: Lockstep) -> None:
        if journal is not None and ls.used.sum() > ls.replayed:  # a batch not replayed
            save_journal(journal, ls.journal)
        if log is None:
            return
        best = ls.best.reshape(E, S).min(axis=1)
        ratio = np.sqrt(best / start_cost.min(axis=1))  # of the RMS
        log(
            f"optimal-gradient: batch {ls.batches:4d}  searches {ls.searches:3d}  "
            f"evaluations/episode {ls.used.reshape(E, S).sum(axis=1).mean():6.1f}  "
            f"RMS best/start mean {ratio.mean():.4f} min {ratio.min():.4f}  "
            f"{wc.env_steps / 1e6:8.1f}M env-steps  {time.perf_counter() - t_begin:7.0f} s"
        )

    try:
        ls = Lockstep(
            hist[:, :, start:].reshape(E * S, -1),
            full,
            scale,
            evaluate,
            _screening(E, S, o),
            o.memory,
            report,
            unit=o.first_step,
            replay=replay,
        ).run()
    finally:
        wc.close()
    best = ls.best.reshape(E, S)
    pick = np.argmin(best, axis=1)
    out = hist[np.arange(E), pick].copy()
    out[:, start:] = ls.best_x.reshape(E, S, -1)[np.arange(E), pick]
    trail_cost = np.array([b.reshape(E, S).min(axis=1) for b, _ in ls.trail]).reshape(-1, E)
    trail_evals = np.array([u.reshape(E, S).sum(axis=1) for _, u in ls.trail]).reshape(-1, E)
    return GradientResult(
        out,
        best[np.arange(E), pick],
        names,
        start_cost,
        trail_cost,
        trail_evals,
        ls.interrupted,
        wc.env_steps,
        time.perf_counter() - t_begin,
        tuple(names[k] for k in pick.tolist()),
        ls.values,
    )


def _screening(E: int, S: int, o: GradientSettings) -> Callable[..., np.ndarray]:
    """Evaluations allowed per search: ``screen`` per start, then the best one continues.

    An episode's winner is chosen once every start of it has used its
    ``screen`` evaluations or stopped; with one start, no screening.
    """
    limit = np.full(E * S, o.screen if S > 1 else o.evaluations)
    decided = np.zeros(E, dtype=bool) if S > 1 else np.ones(E, dtype=bool)

    def schedule(used: np.ndarray, best: np.ndarray, running: np.ndarray) -> np.ndarray:
        for e in np.flatnonzero(~decided):
            s = slice(e * S, (e + 1) * S)
            if np.all((used[s] >= o.screen) | ~running[s]):
                limit[e * S + int(np.argmin(best[s]))] = o.evaluations
                decided[e] = True
        return limit.copy()

    return schedule


def build(b: Any) -> OptimalGradient:
    """Entry point of the table (``agents.registry``): starts from the law, ``optimal``, ``mpc``.

    ``optimal`` and ``mpc`` are the table's own (their default settings and
    caches), so their cached histories are the starts.
    """
    optimal = registry.make_controller("optimal", b.tuned, b.base)
    law = registry.make_controller(WARM_START_LAW, b.tuned, b.base)
    return OptimalGradient(law, GradientSettings(), ReferenceCache(), optimal, optimal.mpc)
