"""Window cost, its finite-difference gradient, and L-BFGS-B run for many problems in lockstep.

The machinery of ``agents.references.gradient`` (``optimal-gradient``):

- ``WindowCost``: for ``Q`` problems at once (an episode's true state at the
  first optimised step ``start`` and a damping history ``x`` from there to the
  episode's end), the evaluation's window cost (sum of ``eta_mid**2`` over
  ``[skip, n_steps)``, what ``agents.rollout`` scores) and its gradient by
  forward differences. For the steps ``t0 .. t0 + B - 1`` of one block, ``B``
  planning copies per problem are restored (``Planner.restore``) from the
  nominal trajectory's state at ``t0`` and run to the episode's end under the
  nominal actions with one of them moved by ``h``: ``B (n_steps - t0)``
  env-steps per block and problem, all problems in one batch.
- ``Lockstep``: one ``scipy.optimize.minimize(method="L-BFGS-B")`` per problem,
  each in a thread whose objective blocks until the coordinator (the calling
  thread) has gathered the points every running problem asks for and
  evaluated them together in one ``WindowCost`` batch. Results do not depend
  on the batching (every copy is simulated on its own), so the search is
  deterministic. Its ``journal`` (every point evaluated, per search, with its
  cost and gradient; ``save_journal`` / ``load_journal``) lets a killed run
  resume bit for bit: the journal's answers are replayed to the searches.
"""

from __future__ import annotations

import os
import threading
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .planning import Planner, window_weight


class WindowCost:
    """The window cost of histories from ``start`` and its forward-difference gradient.

    Parameters
    ----------
    venv : BeamTMDVecEnv
        The evaluated env (its configuration is copied by the planners).
    settings : EvalSettings
        ``skip`` and ``n_steps`` (the scored window).
    start : int
        First optimised step; a problem's state is the one before it.
    block : int
        Perturbed steps per batch and problem (``B``).
    step : float
        Finite-difference step ``h`` in action units; backward where ``x + h > 1``.
        The perturbed action is rounded to float32 (what the env applies) and
        the rounded difference divides.
    """

    def __init__(self, venv: Any, settings: Any, start: int, block: int, step: float) -> None:
        self.venv, self.start, self.block, self.step = venv, start, block, step
        self.n, self.skip = settings.n_steps, settings.skip
        self.T = self.n - start
        self.planners: dict[int, Planner] = {}
        self.env_steps = 0  # simulated by this object so far

    def _planner(self, size: int) -> Planner:
        if size not in self.planners:
            self.planners[size] = Planner(self.venv, size)
        return self.planners[size]

    def close(self) -> None:
        for p in self.planners.values():
            p.close()
        self.planners.clear()

    def value(self, states: list[dict[str, Any]], x: np.ndarray) -> np.ndarray:
        """Window cost per problem, ``x`` of shape ``(Q, T)`` (cast to float32)."""
        return self._nominal(states, x, keep=False)[0].sum(axis=1)

    def _nominal(
        self, states: list[dict[str, Any]], x: np.ndarray, keep: bool = True
    ) -> tuple[np.ndarray, list[list[dict[str, Any]]]]:
        """Per-step costs ``(Q, T)`` and (if ``keep``) the states at every block start."""
        Q, B = len(states), self.block
        x = np.asarray(x, np.float32)
        plan = self._planner(Q)
        plan.restore(states)
        cost, snaps = np.zeros((Q, self.T)), []
        for b0 in range(self.start, self.n, B):
            m = min(B, self.n - b0)
            i = b0 - self.start
            tr = plan.run(
                m,
                x[:, i : i + m],
                window_weight(b0, m, self.skip, self.n),
                capture_at=0 if keep else None,
            )
            cost[:, i : i + m] = tr.cost
            if keep:
                assert tr.states is not None
                snaps.append(tr.states)
        self.env_steps += Q * self.T
        return cost, snaps

    def value_and_grad(
        self, states: list[dict[str, Any]], x: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Window cost ``(Q,)`` and its gradient ``(Q, T)`` with respect to ``x``."""
        Q, B, T = len(states), self.block, self.T
        x = np.asarray(x, np.float32)
        cost, snaps = self._nominal(states, x)
        grad = np.zeros((Q, T))
        plan = self._planner(Q * B)
        for k, b0 in enumerate(range(self.start, self.n, B)):
            i, m, rest = b0 - self.start, min(B, self.n - b0), self.n - b0
            plan.restore([s for s in snaps[k] for _ in range(B)])
            acts = np.repeat(x[:, None, i:], B, axis=1)  # (Q, B, rest): copy j moves step i + j
            j = np.arange(m)
            base = acts[:, j, j]
            moved = perturbed(base, self.step)
            acts[:, j, j] = moved
            tr = plan.run(
                rest, acts.reshape(Q * B, rest), window_weight(b0, rest, self.skip, self.n)
            )
            # Per step, not totals: the steps before the moved one cancel exactly.
            diff = (tr.cost.reshape(Q, B, rest)[:, :m] - cost[:, None, i:]).sum(axis=2)
            grad[:, i : i + m] = diff / (moved.astype(float) - base.astype(float))
            self.env_steps += Q * B * rest
        return cost.sum(axis=1), grad


def perturbed(a: np.ndarray, h: float) -> np.ndarray:
    """float32 ``a + h``, or ``a - h`` where that would leave [-1, 1] (never equal to ``a``)."""
    a = np.asarray(a, np.float32)
    up = a.astype(float) + h <= 1.0
    return np.where(up, a + np.float32(h), a - np.float32(h)).astype(np.float32)


class _Stop(Exception):
    """Raised inside a problem's objective to end its search."""


class Lockstep:
    """L-BFGS-B on ``P`` problems at once, their evaluations batched (module docstring).

    Parameters
    ----------
    x0 : ndarray, shape (P, T)
        Starting points (in the bounds [-1, 1]).
    f0 : ndarray, shape (P,)
        Their costs (the best so far until a lower one is evaluated).
    scale : ndarray, shape (P,)
        Positive cost scales: each search minimises ``cost / scale`` (L-BFGS-B's
        tolerances are absolute; the window costs are ~1e-5).
    evaluate : callable
        ``evaluate(problems, x)`` -> ``(f, g)`` for a list of problem indices and
        their points ``(Q, T)``.
    limit : callable
        ``limit(used, best, running)`` -> evaluations each problem may use in
        total (``(P,)`` int; called before every batch with the counts, the best
        costs and a mask of the searches still running, so a schedule can stop
        some problems and extend others).
    memory : int
        L-BFGS-B ``maxcor``.
    unit : float
        The searches run on ``x / unit``: L-BFGS-B's first step (before any
        curvature is known) has 2-norm ``unit`` in action units; later steps do
        not depend on it.
    progress : callable, optional
        Called after every batch with this object (``used``, ``best``, ``batches``,
        and ``trail``: the best costs and counts after every batch).
    replay : list of list of (x, f, g), optional
        A ``journal`` of an earlier run of the same problems (per search, every
        point evaluated with its cost and gradient): its answers are given
        again, without evaluating, while the searches ask the same points, so
        a resumed run is the uninterrupted one bit for bit. A point that differs
        from the journal's raises RuntimeError.
    """

    def __init__(
        self,
        x0: np.ndarray,
        f0: np.ndarray,
        scale: np.ndarray,
        evaluate: Callable[[list[int], np.ndarray], tuple[np.ndarray, np.ndarray]],
        limit: Callable[[np.ndarray, np.ndarray], np.ndarray],
        memory: int = 10,
        progress: Callable[[Lockstep], None] | None = None,
        unit: float = 1.0,
        replay: list[list[tuple[np.ndarray, float, np.ndarray]]] | None = None,
    ) -> None:
        self.P = len(x0)
        self.best_x = np.asarray(x0, np.float32).copy()
        self.best = np.asarray(f0, float).copy()
        self.scale = np.asarray(scale, float)
        self.evaluate, self.limit, self.memory, self.progress = evaluate, limit, memory, progress
        self.unit = float(unit)
        self.journal: list[list[tuple[np.ndarray, float, np.ndarray]]] = [
            [] for _ in range(self.P)
        ]  # every point evaluated, per search, with its cost and gradient
        self.replay = replay
        self.replayed = 0  # evaluations answered from ``replay``
        self.used = np.zeros(self.P, int)
        self.batches = 0
        self.searches = 0  # searches evaluated in the last batch
        self.trail: list[tuple[np.ndarray, np.ndarray]] = []  # (best, used) after each batch
        self.interrupted = False
        self._cv = threading.Condition()
        self._asks: dict[int, np.ndarray] = {}
        self._answers: dict[int, tuple[float, np.ndarray] | None] = {}
        self._done: set[int] = set()
        self._errors: list[BaseException] = []
        self._stopping = False

    # ------------------------------------------------------------ worker side
    def _ask(self, p: int, x: np.ndarray) -> tuple[float, np.ndarray]:
        with self._cv:
            self._asks[p] = np.asarray(x, float).copy()
            self._cv.notify_all()
            while p not in self._answers and not self._stopping:
                self._cv.wait()
            answer = self._answers.pop(p, None)
        if answer is None:
            raise _Stop
        return answer

    def _work(self, p: int) -> None:
        from scipy.optimize import minimize

        u = self.unit

        def fun(y: np.ndarray) -> tuple[float, np.ndarray]:  # x = u y
            f, g = self._ask(p, u * y)
            return f, u * g

        opts = {
            "maxcor": self.memory,
            "maxiter": 10**9,
            "maxfun": 10**9,
            "ftol": 0.0,
            "gtol": 0.0,
        }  # the budget stops the search
        try:
            before = np.inf
            while self.best[p] < before:  # restart (memory cleared) while a run still helps
                before = self.best[p]
                minimize(
                    fun,
                    self.best_x[p].astype(float) / u,
                    jac=True,
                    method="L-BFGS-B",
                    bounds=[(-1.0 / u, 1.0 / u)] * self.best_x.shape[1],
                    options=opts,
                )
        except _Stop:
            pass
        except BaseException as err:  # surfaced by run()
            self._errors.append(err)
        finally:
            with self._cv:
                self._done.add(p)
                self._cv.notify_all()

    # ------------------------------------------------------------ coordinator side
    def _gather(self) -> dict[int, np.ndarray]:
        """Wait until every running problem asks or ends; take the asks."""
        with self._cv:
            while not all(p in self._asks or p in self._done for p in range(self.P)):
                self._cv.wait(timeout=0.5)  # a timeout keeps Ctrl-C responsive
            asks, self._asks = self._asks, {}
        return asks

    def _answer(self, answers: dict[int, tuple[float, np.ndarray] | None]) -> None:
        with self._cv:
            self._answers.update(answers)
            self._cv.notify_all()

    def run(self) -> Lockstep:
        """Search until every problem has used its evaluations (or stopped improving).

        A KeyboardInterrupt ends the search; ``best_x`` / ``best`` keep the best
        points so far and ``interrupted`` is set.
        """
        threads = [
            threading.Thread(target=self._work, args=(p,), daemon=True) for p in range(self.P)
        ]
        for t in threads:
            t.start()
        try:
            while len(self._done) < self.P:
                asks = self._gather()
                if not asks:
                    continue
                self._answer(self._batch(asks))
        except KeyboardInterrupt:
            self.interrupted = True
        finally:  # stop every search still running (also those asked, not yet answered)
            with self._cv:
                self._stopping = True
                self._cv.notify_all()
            for t in threads:
                t.join()
        if self._errors:
            raise self._errors[0]
        return self

    def _batch(self, asks: dict[int, np.ndarray]) -> dict[int, tuple[float, np.ndarray] | None]:
        with self._cv:
            running = np.array([p not in self._done for p in range(self.P)])
        limit = np.asarray(self.limit(self.used.copy(), self.best.copy(), running))
        out: dict[int, tuple[float, np.ndarray] | None] = {
            p: None for p in asks if self.used[p] >= limit[p]
        }
        go = sorted(p for p in asks if p not in out)
        if not go:
            return out
        x = np.stack([asks[p] for p in go]).astype(np.float32)
        f, g = self._answers_for(go, x)
        for q, p in enumerate(go):
            self.used[p] += 1
            self.journal[p].append((x[q], float(f[q]), g[q]))
            if f[q] < self.best[p]:
                self.best[p], self.best_x[p] = f[q], x[q]
            out[p] = _scaled(f[q], g[q], self.scale[p])
        self.batches += 1
        self.searches = len(go)
        self.trail.append((self.best.copy(), self.used.copy()))
        if self.progress is not None:
            self.progress(self)
        return out

    def _answers_for(self, go: list[int], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Costs and gradients at ``x``: from ``replay`` where it has them, else evaluated."""
        f, g = np.empty(len(go)), np.empty(x.shape)
        live = []
        for q, p in enumerate(go):
            k = self.used[p]
            if self.replay is None or k >= len(self.replay[p]):
                live.append(q)
                continue
            xr, f[q], g[q] = self.replay[p][k]
            if not np.array_equal(xr, x[q]):
                raise RuntimeError(f"search {p} asks another point than the journal's "
                                   f"at its evaluation {k + 1}")  # fmt: skip
            self.replayed += 1
        if live:
            f[live], g[live] = self.evaluate([go[q] for q in live], x[live])
        return f, g

    @property
    def values(self) -> list[list[float]]:
        """Every cost evaluated, per search."""
        return [[f for _, f, _ in j] for j in self.journal]


#: Scaled cost returned for a failed history (stroke limit, divergence): far above
#: any history near the start (scaled cost ~1), so the line search backs off.
FAILED = 1e6


def _scaled(f: float, g: np.ndarray, scale: float) -> tuple[float, np.ndarray]:
    if not np.isfinite(f):
        return FAILED, np.zeros_like(g)
    return float(f / scale), np.where(np.isfinite(g), g / scale, 0.0)


Journal = list[list[tuple[np.ndarray, float, np.ndarray]]]


def save_journal(path: Path, journal: Journal) -> None:
    """Write ``Lockstep.journal`` to ``path`` (npz, atomically: a kill leaves the old one)."""
    arrays: dict[str, np.ndarray] = {"searches": np.array(len(journal))}
    for p, j in enumerate(journal):
        arrays[f"x{p}"] = np.array([x for x, _, _ in j], np.float32)
        arrays[f"f{p}"] = np.array([f for _, f, _ in j], float)
        arrays[f"g{p}"] = np.array([g for _, _, g in j], float)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    os.replace(tmp, path)


def load_journal(path: Path, searches: int, T: int) -> Journal | None:
    """The journal in ``path`` if it has ``searches`` searches of ``T`` actions, else None."""
    try:
        with np.load(path) as z:
            if int(z["searches"]) != searches:
                return None
            out: Journal = []
            for p in range(searches):
                x, f, g = z[f"x{p}"], z[f"f{p}"], z[f"g{p}"]
                if len(x) and (x.shape[1] != T or g.shape != x.shape or len(f) != len(x)):
                    return None
                out.append([(x[k], float(f[k]), g[k]) for k in range(len(x))])
            return out
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
