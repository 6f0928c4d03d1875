"""Reference controllers: what control could do with the true model and the true state.

Not deployable controllers: both read the simulator's exact state (all
modes, the wake, the absorber) and plan on an exact copy of the plant
(``agents.references.planning``). They bound from above the best RMS a semi-active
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
The histories are cached (``agents.references.cache``): a repeated evaluation
replays them.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from ..control.base import Controller
from ..control.groundhook import SCHEDULED_ENV
from .cache import ReferenceCache
from .planning import Planner, plant_only


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")


class Reference(Controller):
    """Base: a controller that reads the true state of the env it acts on.

    ``agents.evaluation.rollout`` calls ``attach(venv, rows, settings)`` after ``bind``:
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
