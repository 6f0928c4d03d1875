"""``optimal-adjoint``: each episode's whole damping history optimised on the exact gradient.

A reference as ``optimal-gradient`` (``agents.references.gradient``), with the
gradient of the differentiable twin (``vivenv.diff``: reverse mode through the
discrete step, the numba arithmetic restated in JAX and held to it by tests)
instead of finite differences, so a search can run to convergence:

- per episode, from the true state right after the evaluation's warm-up, all
  ``n_steps`` actions are optimised for the evaluation's window cost (sum of
  ``eta_mid**2`` over ``[skip, n_steps)``), bounds [-1, 1], by
  ``scipy.optimize.minimize(method="L-BFGS-B")`` (``lockstep.Lockstep``: every
  search of every episode in one batched twin call per round, ``vmap`` over
  the copies);
- starts: the scheduled hybrid law's closed-loop history, ``optimal``'s and
  ``mpc``'s (through their caches), ``optimal-gradient``'s where its history is
  cached (computing it would cost more than this whole search), and seeded
  random bang-bang histories, at least five starts in all;
- every start is searched for ``screen`` evaluations, then the best one per
  episode continues until it converges (its best cost moved by less than
  ``rtol`` relative over the last ``window`` evaluations, or its projected
  gradient fell below ``gtol`` of the start's) or its ``evaluations`` are used;
- the best history evaluated is kept (never worse than the best start), and
  the evaluation replays it open loop through the numba env: the twin's cost
  and the replayed one agree within 1e-9 (tests/test_diff_parity.py).

Histories are cached as every reference's (``ReferenceCache``); an interrupted
run keeps a journal beside the cache and resumes from it bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import registry
from ..control.base import Controller
from . import WARM_START_LAW
from .base import Reference, _check_int, run_offline
from .cache import ReferenceCache
from .gradient import OptimalGradient, law_history
from .lockstep import Lockstep, load_journal, save_journal
from .planning import Planner

#: Bump when the search code here changes its results (part of the cache key).
ADJOINT_VERSION = 1
#: Seconds between two writes of the journal (each write is the whole journal).
JOURNAL_EVERY = 60.0


@dataclass(frozen=True)
class AdjointSettings:
    """L-BFGS-B on the exact gradient over the whole history (``optimal-adjoint``).

    Attributes
    ----------
    screen : int
        Evaluations (cost and gradient) of every start before only the best per
        episode continues.
    evaluations : int
        Most evaluations of an episode's continuing search, its screening included.
    window, rtol : int, float
        Converged: the best cost moved by less than ``rtol`` (relative) over the
        last ``window`` evaluations.
    gtol : float
        Converged too: the projected gradient's norm below ``gtol`` times the start's.
    random_starts : int
        Random bang-bang starts per episode (``bang_bang``), seeded by ``seed``
        and the episode's index.
    dwell : int
        Mean number of steps between the bang-bang starts' switches.
    memory : int
        L-BFGS-B's number of correction pairs (``maxcor``).
    first_step : float
        2-norm of L-BFGS-B's first step in action units.
    """

    screen: int = 12
    evaluations: int = 300
    window: int = 20
    rtol: float = 1e-5
    gtol: float = 1e-6
    random_starts: int = 2
    dwell: int = 20
    seed: int = 0
    memory: int = 10
    first_step: float = 0.1

    def __post_init__(self) -> None:
        for name in ("screen", "evaluations", "window", "memory", "dwell"):
            _check_int(name, getattr(self, name), 1)
        _check_int("random_starts", self.random_starts, 0)
        _check_int("seed", self.seed, 0)
        if self.screen > self.evaluations:
            raise ValueError(
                f"screen must be <= evaluations ({self.evaluations}), got {self.screen}"
            )
        for name in ("rtol", "gtol", "first_step"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")


@dataclass
class AdjointResult:
    """What ``optimise_adjoint`` found (per episode ``e``, start ``s``; search ``e * S + s``).

    ``history`` (E, n) float32 and ``cost`` (E,): the best per episode;
    ``start_cost`` (E, S) the starts' costs and ``search_cost`` (E, S) the best each
    search reached (the screened ones after ``screen`` evaluations); ``picked`` the
    start of each episode's best; ``converged`` (E,) whether the continuing search
    met a convergence test (else its budget ended it); ``evals`` (E,) its
    evaluations; ``trail_cost`` / ``trail_evals`` (batches, E) the best cost per
    episode and the evaluations it had used after every batch; ``env_steps``
    (twin control steps, forward and backward counted once) and ``seconds``.
    """

    history: np.ndarray
    cost: np.ndarray
    starts: tuple[str, ...]
    start_cost: np.ndarray
    search_cost: np.ndarray
    picked: tuple[str, ...]
    converged: np.ndarray
    evals: np.ndarray
    trail_cost: np.ndarray
    trail_evals: np.ndarray
    interrupted: bool
    env_steps: int
    seconds: float


def bang_bang(n: int, dwell: int, rng: np.random.Generator) -> np.ndarray:
    """A history of -1 / +1 held for geometric dwell times of mean ``dwell`` steps."""
    out = np.empty(n, np.float32)
    level, k = float(rng.choice([-1.0, 1.0])), 0
    while k < n:
        m = int(rng.geometric(1.0 / dwell))
        out[k : k + m] = level
        level, k = -level, k + m
    return out


def cached_history(
    ref: Reference, states: list[dict[str, Any]], venv: Any, settings: Any
) -> np.ndarray | None:
    """``ref``'s cached history for ``states`` (E, n), or None; never computes one."""
    truth = Planner(venv, len(states))
    try:
        truth.restore(states)
        ref.bind(truth.env)
        ref.attach(truth.env, range(len(states)), settings)
        return ref._cached(ref.true_states())
    finally:
        truth.close()


class OptimalAdjoint(OptimalGradient):
    """``optimal-adjoint`` (module docstring): ``optimal-gradient``'s frame, another search.

    Parameters
    ----------
    law : Controller
        The warm-start law (memoryless); its closed-loop history is a start.
    options : AdjointSettings
    cache : ReferenceCache or None
    optimal, mpc : Reference, optional
        Their histories are starts (run through their own caches).
    gradient : Reference, optional
        ``optimal-gradient``: its history is a start where it is cached.
    """

    name = kind = "optimal-adjoint"
    version = ADJOINT_VERSION

    def __init__(self, law: Controller, options: AdjointSettings, cache: ReferenceCache | None,
                 optimal: Reference | None = None, mpc: Reference | None = None,
                 gradient: Reference | None = None) -> None:  # fmt: skip
        super().__init__(law, options, cache, optimal, mpc)  # type: ignore[arg-type]
        self.gradient = gradient

    def _start_refs(self) -> list[Reference]:
        return [r for r in (self.optimal, self.mpc, self.gradient) if r is not None]

    def _starts(self, states: list[dict[str, Any]]) -> dict[str, np.ndarray]:
        given = {r.name: run_offline(r, states, self.venv, self.settings)
                 for r in (self.optimal, self.mpc) if r is not None}  # fmt: skip
        if self.gradient is not None:
            h = cached_history(self.gradient, states, self.venv, self.settings)
            if h is not None:
                given[self.gradient.name] = h
            elif self.log is not None:
                self.log("optimal-adjoint: optimal-gradient has no cached history here; "
                         "one more random start instead")  # fmt: skip
        return given

    def _journal(self, key: dict[str, Any]) -> Path:
        return journal_path(self.cache.path, key)  # type: ignore[union-attr]

    def _search(self, states: list[dict[str, Any]], given: dict[str, np.ndarray],
                journal: Path | None) -> AdjointResult:  # fmt: skip
        if self.log is not None and journal is not None:
            self.log(f"optimal-adjoint: {len(states)} episodes, journal {journal}")
        return optimise_adjoint(states, self.venv, self.law, self.settings, self.options,
                                given, self.log, journal)  # fmt: skip


def journal_path(cache_file: Path, key: dict[str, Any]) -> Path:
    """Where the run of cache ``key`` keeps its journal: beside the cache file.

    The budget (``evaluations``) is left out of the name: the search does not
    depend on it until it ends, so a run with a larger (or smaller) budget
    resumes from the journal of another, bit for bit up to where they part.
    """
    key = json.loads(json.dumps(key))
    key.get("options", {}).pop("evaluations", None)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
    return cache_file.with_name(f"optimal-adjoint-journal-{digest}.npz")


class _Twin:
    """The window cost and exact gradient of the episodes' histories (``vivenv.diff``)."""

    def __init__(self, venv: Any, states: list[dict[str, Any]], skip: int) -> None:
        from vivenv.diff.window import batch_cost

        self.batch_cost = batch_cost
        self.cfg = venv.get_attr("config", [0])[0]
        if self.cfg.control != "semi-active" or self.cfg.device != "viscous":
            raise ValueError(
                "optimal-adjoint needs the semi-active viscous damper, got "
                f"control={self.cfg.control!r}, device={self.cfg.device!r}"
            )
        self.x0 = np.stack([np.asarray(s["x"], np.float64) for s in states])
        self.u = np.array([float(s["flow_speed"]) for s in states])
        self.skip = skip
        self.env_steps = 0

    def __call__(self, episodes: list[int], x: np.ndarray, grad: bool = True):
        f, g, ok = self.batch_cost(self.cfg, self.x0[episodes], self.u[episodes], x,
                                   self.skip, grad)  # fmt: skip
        self.env_steps += x.size
        f = np.where(ok, f, np.inf)  # a diverged history: Lockstep's FAILED
        return f, g


def _projected_norm(x: np.ndarray, g: np.ndarray) -> float:
    """Norm of the projected gradient ``x - clip(x - g, -1, 1)`` on the box [-1, 1]."""
    return float(np.linalg.norm(x - np.clip(x - g, -1.0, 1.0)))


def optimise_adjoint(
    states: list[dict[str, Any]],
    venv: Any,
    law: Controller,
    settings: Any,
    o: AdjointSettings,
    starts: dict[str, np.ndarray] | None = None,
    log: Callable[[str], None] | None = None,
    journal: Path | None = None,
) -> AdjointResult:
    """Optimise the whole history of every episode of ``states`` (module docstring).

    ``starts``: named histories (E, n_steps) besides the law's; random bang-bang
    ones are added up to ``o.random_starts`` plus one for every start short of
    five. The other arguments as ``gradient.optimise_gradient``.
    """
    t_begin = time.perf_counter()
    n, E = settings.n_steps, len(states)
    given = {"law": law_history(states, venv, law, n), **(starts or {})}
    n_random = max(o.random_starts, 5 - len(given))
    for r in range(n_random):
        given[f"bang-bang-{r}"] = np.stack(
            [bang_bang(n, o.dwell, np.random.default_rng([o.seed, e, r])) for e in range(E)]
        )
    names = tuple(given)
    S = len(names)
    hist = np.stack([np.asarray(given[k], np.float32) for k in names], axis=1)  # (E, S, n)
    twin = _Twin(venv, states, settings.skip)
    ep = [e for e in range(E) for _ in range(S)]
    start_cost, g0, _ = twin.batch_cost(twin.cfg, twin.x0[ep], twin.u[ep],
                                        hist.reshape(E * S, n), twin.skip)  # fmt: skip
    g0_norm = np.array([_projected_norm(h, g) for h, g in zip(hist.reshape(E * S, n), g0,
                                                                strict=True)])  # fmt: skip
    trails: list[list[float]] = [[] for _ in range(E * S)]
    pg = np.full(E * S, np.inf)

    def evaluate(go: list[int], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, g = twin([ep[p] for p in go], x)
        for q, p in enumerate(go):
            pg[p] = _projected_norm(x[q].astype(float), g[q])
        return f, g

    converged = np.zeros(E * S, dtype=bool)
    schedule = _schedule(E, S, o, trails, pg, g0_norm, converged)
    replay = None if journal is None else load_journal(journal, E * S, n)
    if replay is not None and log is not None:
        log(f"optimal-adjoint: resuming from {journal} ({sum(map(len, replay))} evaluations)")

    saved = [time.perf_counter()]

    def report(ls: Lockstep) -> None:
        for p in range(E * S):
            if len(trails[p]) < ls.used[p]:
                trails[p].append(float(ls.best[p]))
        # the whole journal is rewritten: at most every JOURNAL_EVERY seconds
        live = ls.used.sum() > ls.replayed
        if journal is not None and live and time.perf_counter() - saved[0] > JOURNAL_EVERY:
            save_journal(journal, ls.journal)
            saved[0] = time.perf_counter()
        if log is None or ls.batches % 10:
            return
        best = ls.best.reshape(E, S).min(axis=1)
        ratio = np.sqrt(best / start_cost.reshape(E, S).min(axis=1))
        log(f"optimal-adjoint: batch {ls.batches:4d}  searches {ls.searches:3d}  "
            f"evaluations/episode {ls.used.reshape(E, S).sum(axis=1).mean():6.1f}  "
            f"RMS best/start mean {ratio.mean():.4f} min {ratio.min():.4f}  "
            f"converged {int(converged.sum())}  "
            f"{time.perf_counter() - t_begin:7.0f} s")  # fmt: skip

    ls = Lockstep(hist.reshape(E * S, n), start_cost, np.repeat(start_cost.reshape(E, S).min(1), S),
                  evaluate, schedule, o.memory, report, unit=o.first_step,
                  replay=replay).run()  # fmt: skip
    best = ls.best.reshape(E, S)
    pick = np.argmin(best, axis=1)
    flat = np.arange(E) * S + pick
    out = ls.best_x[flat].astype(np.float32)
    trail_cost = np.array([b.reshape(E, S).min(axis=1) for b, _ in ls.trail]).reshape(-1, E)
    trail_evals = np.array([u.reshape(E, S).sum(axis=1) for _, u in ls.trail]).reshape(-1, E)
    return AdjointResult(
        out, best[np.arange(E), pick], names, start_cost.reshape(E, S), best,
        tuple(names[k] for k in pick.tolist()), converged[flat], ls.used[flat], trail_cost,
        trail_evals, ls.interrupted, twin.env_steps, time.perf_counter() - t_begin,
    )  # fmt: skip


def _schedule(E: int, S: int, o: AdjointSettings, trails: list[list[float]], pg: np.ndarray,
              g0_norm: np.ndarray, converged: np.ndarray) -> Callable[..., np.ndarray]:  # fmt: skip
    """Evaluations allowed per search: ``screen`` per start, then the best one to convergence."""
    limit = np.full(E * S, o.screen if S > 1 else o.evaluations)
    decided = np.zeros(E, dtype=bool) if S > 1 else np.ones(E, dtype=bool)

    def schedule(used: np.ndarray, best: np.ndarray, running: np.ndarray) -> np.ndarray:
        for e in np.flatnonzero(~decided):
            s = slice(e * S, (e + 1) * S)
            if np.all((used[s] >= o.screen) | ~running[s]):
                limit[e * S + int(np.argmin(best[s]))] = o.evaluations
                decided[e] = True
        for p in np.flatnonzero(limit > o.screen):
            t = trails[p]
            flat = len(t) > o.window and (t[-o.window - 1] - t[-1]) <= o.rtol * abs(t[-1])
            small = pg[p] <= o.gtol * g0_norm[p]
            if flat or small:
                converged[p] = True
                limit[p] = min(limit[p], used[p])
        return limit.copy()

    return schedule


def build(b: Any) -> OptimalAdjoint:
    """Entry point of the table: starts from the law, ``optimal``, ``mpc``, ``optimal-gradient``."""
    optimal = registry.make_controller("optimal", b.tuned, b.base)
    gradient = registry.make_controller("optimal-gradient", b.tuned, b.base)
    law = registry.make_controller(WARM_START_LAW, b.tuned, b.base)
    return OptimalAdjoint(law, AdjointSettings(), ReferenceCache(), optimal, optimal.mpc,
                          gradient)  # fmt: skip
