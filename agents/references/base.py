"""Reference controllers: what control could do with the true model and the true state.

Not deployable controllers: both read the simulator's exact state (all
modes, the wake, the absorber) and plan on an exact copy of the plant
(``agents.planning``). They bound from above the best RMS a semi-active
controller can reach on the evaluation (every search is local), so the
evaluation can report each controller's optimality gap.

- ``optimal``: per episode, the whole damping history optimised offline
  from the true state right after the evaluation's warm-up, for the RMS
  over the evaluation's window (``OptimalSettings``): warm start from the
  actions a feedback law (``groundhook-hybrid-scheduled``) takes in that
  episode, then forward sweeps of block-coordinate hill climbing, each
  block's candidates evaluated exactly (to the episode's end, the later
  actions fixed) on batched copies restored from the block's start state. It
  never does worse than its warm start (the current history is always a
  candidate), and it is replayed open loop: the model is exact, so the
  evaluated episode is the optimised one bit for bit.
- ``mpc``: receding horizon (``MPCSettings``): at each control step, from the
  true state of every copy, ``samples`` plans of ``horizon`` actions (the
  previous best shifted, Gaussian perturbations of it, and the law itself)
  are simulated in parallel, each followed by ``tail`` steps of the law; the
  first action of the best is applied. Before its horizon reaches the
  window it acts as the law (nothing to optimise).

Both run on the semi-active damper of ``vivenv/BeamTMD-v1`` (``c`` in [0.05, 18],
log map, the widest any controller here uses) and the Den Hartog device.
The histories are cached (``agents.reference_cache``): a repeated evaluation
replays them.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .controllers import SCHEDULED_ENV, Controller
from .planning import Planner, plant_only, window_weight
from .reference_cache import ReferenceCache

#: The laws the references start from / fall back on (``registry`` names).
WARM_START_LAW = "groundhook-hybrid-scheduled"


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


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")


class Reference(Controller):
    """Base: a controller that reads the true state of the env it acts on.

    ``agents.rollout`` calls ``attach(venv, rows, settings)`` after ``bind``:
    the reference then reads ``venv.get_state(i)`` of its ``rows`` and knows
    the evaluation's window (``settings.skip``, ``settings.n_steps``).
    """

    #: Marks references for the evaluation (table, optimality gap).
    reference = True
    kind = "reference"

    def __init__(self, law: Controller, options: Any, cache: ReferenceCache | None) -> None:
        if hasattr(law, "reset"):  # its copies in the planner would share one filter state
            raise ValueError(f"the law of a reference must be memoryless, got {law.name!r}")
        super().__init__({"params": law.env_kwargs["params"], **SCHEDULED_ENV})
        self.law, self.options, self.cache = law, options, cache
        self.venv: Any = None
        self.history: np.ndarray | None = None
        self.elapsed = 0.0  # planning wall time of the last episode batch

    def bind(self, env: Any) -> Reference:
        super().bind(env)
        self.law.bind(env)
        return self

    def attach(self, venv: Any, rows: Any, settings: Any) -> None:
        """Act on copies ``rows`` of ``venv`` under the evaluation ``settings``."""
        if not plant_only(settings.condition):
            raise ValueError(
                f"{self.name} is a reference on the true plant: it takes "
                "plant changes (--set) only, not noise, lag, ramps or turbulence"
            )
        self.venv, self.rows = venv, [int(i) for i in rows]
        self.settings = settings
        self.history = None

    def true_states(self) -> list[dict[str, Any]]:
        if self.venv is None:
            raise RuntimeError(f"{self.name}: attach(venv, rows, settings) before predict()")
        return [self.venv.get_state(i) for i in self.rows]

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        states = self.true_states()
        t = int(states[0]["steps"])
        if any(int(s["steps"]) != t for s in states):
            raise RuntimeError(f"{self.name}: its copies are not in step (reset together)")
        if t == 0:
            self.history = self._cached(states)
        if self.history is None:
            action = self._act_live(states, t)
        else:
            action = self.history[:, t]
        self._record(t, action)
        return np.asarray(action, np.float32).reshape(-1, 1), None

    def _record(self, t: int, action: np.ndarray) -> None:
        """Remember live actions; store the finished episode's history."""

    def _cached(self, states: list[dict[str, Any]]) -> np.ndarray | None:
        if self.cache is None:
            return None
        return self.cache.get(self.cache_key(states), (len(states), self.settings.n_steps))

    def cache_key(self, states: list[dict[str, Any]]) -> dict[str, Any]:
        return ReferenceCache.key(self.name, self.settings, asdict(self.options),
                                  self.law.describe(), self.venv, states)  # fmt: skip

    def _act_live(self, states: list[dict[str, Any]], t: int) -> np.ndarray:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        out = {"name": self.name, "law": self.kind, "reference": True,
               "warm_start": [self.law.name], **asdict(self.options)}  # fmt: skip
        if getattr(self, "mpc", None) is not None:
            out["warm_start"].append(self.mpc.name)
            out["mpc"] = asdict(self.mpc.options)
        return out


def run_offline(
    ref: Reference, states: list[dict[str, Any]], venv: Any, settings: Any
) -> np.ndarray:
    """The actions ``ref`` takes from ``states`` over an episode, on a copy of the plant."""
    truth = Planner(venv, len(states))
    try:
        truth.restore(states)
        ref.bind(truth.env)
        ref.attach(truth.env, range(len(states)), settings)
        obs, out = truth.obs, np.zeros((len(states), settings.n_steps), np.float32)
        for t in range(settings.n_steps):
            a, _ = ref.predict(obs)
            out[:, t] = a.reshape(-1)
            obs, _, _, _ = truth.env.step(a)
        return out
    finally:
        truth.close()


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
