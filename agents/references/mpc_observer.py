"""``mpc-observer``: the ``mpc`` planner driven by a state estimate (deployable in principle).

The receding-horizon sampling planner of ``mpc`` (``agents.references.mpc``,
the same settings) plans from the ensemble Kalman filter's estimate
(``agents.references.estimator``) instead of the true state: the filter sees
only the sensors, the applied damping and the measured flow speed, and
starts without knowledge of the wake's phase. It needs the model (a copy of
the env's configuration with the design plant, ``DesignModel``), never the
true state: it never calls ``get_state`` of the env it acts on, so it is a controller like any other
(``reference = False``: it gets an optimality gap and takes every evaluation
condition; sensor noise, lag or a varying flow then degrade its model).

Differences from ``mpc`` that a deployed controller imposes: it does not
know the evaluation's window, so every planned step counts (``skip = 0``,
the horizon never cut at an episode's end), and for the first ``settle``
steps, while the filter converges, the law acts.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .. import registry
from ..control.base import Controller
from ..control.groundhook import SCHEDULED_ENV
from . import WARM_START_LAW
from .base import _check_int
from .estimator import EnsembleFilter, FilterSettings
from .mpc import MPCSettings, mpc_step


class DesignModel:
    """The evaluated env as the controller's model sees it: its configuration with the
    design plant (the controller's own ``params``) in place of the true one.

    Under a plant change (``--set``) or a model-form condition the evaluated
    env differs from the design; a deployed observer only has the design
    model. Only ``get_attr`` (what ``Planner`` and the filter read) is served.
    """

    def __init__(self, env: Any, params: Any) -> None:
        self.env, self.params = env, params

    def get_attr(self, name: str, indices: Any = None) -> list[Any]:
        values = self.env.get_attr(name, indices)
        if name == "config":
            return [dataclasses.replace(v, params=self.params) for v in values]
        return values


@dataclass(frozen=True)
class _Window:
    """What ``mpc_step`` reads of the evaluation settings: a window that never ends."""

    skip: int = 0
    n_steps: int = 2**62


class MPCObserver(Controller):
    """``mpc-observer`` (module docstring).

    Parameters
    ----------
    law : Controller
        The memoryless feedback law (the planner's tail, the first steps' controller).
    options : MPCSettings
    filter_settings : FilterSettings
    settle : int
        Control steps the law acts while the filter converges.
    record : bool
        Keep the estimate of every step (``estimates``, for the estimator's error).
    """

    name = "mpc-observer"
    reference = False

    def __init__(self, law: Controller, options: MPCSettings, filter_settings: FilterSettings,
                 settle: int = 40, record: bool = False) -> None:  # fmt: skip
        if hasattr(law, "reset"):
            raise ValueError(f"the law of mpc-observer must be memoryless, got {law.name!r}")
        _check_int("settle", settle, 0)
        super().__init__({"params": law.env_kwargs["params"], **SCHEDULED_ENV})
        self.law, self.options, self.filter_settings = law, options, filter_settings
        self.settle, self.record = settle, record
        self.venv: Any = None
        self.filter: EnsembleFilter | None = None
        self.planner: Any = None
        self.settings = _Window()
        self.t = 0
        self.step_times: list[float] = []
        self.estimates: list[np.ndarray] = []

    def bind(self, env: Any) -> MPCObserver:
        super().bind(env)
        self.law.bind(env)
        self.venv = DesignModel(env, self.env_kwargs["params"])  # the model, never the plant
        self._close()
        return self

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:  # fmt: skip
        if self.venv is None:
            raise RuntimeError(f"{self.name}: call bind(env) before predict()")
        obs = np.atleast_2d(np.asarray(observation, np.float32))
        t0 = time.perf_counter()
        restart = episode_start is not None and bool(np.all(episode_start))
        if self.filter is None or restart or self.filter.n != len(obs):
            self._start(obs)
        else:
            self.filter.step(obs)
            self.t += 1
        if self.record:
            self.estimates.append(self.filter.mean())
        if self.t < self.settle:
            a, _ = self.law.predict(obs, deterministic=True)
            action = np.asarray(a, np.float32).reshape(-1)
        else:
            action = mpc_step(self, self.filter.estimates(obs), self.t)
        self.step_times.append(time.perf_counter() - t0)
        action = action.reshape(-1, 1)
        return (action[0] if np.ndim(observation) == 1 else action), None

    def _start(self, obs: np.ndarray) -> None:
        self._close()
        o = self.options
        self.filter = EnsembleFilter(self.venv, len(obs), self.filter_settings)
        self.filter.start(obs)
        self.plans = np.zeros((len(obs), o.horizon), np.float32)
        self.have_plan = np.zeros(len(obs), dtype=bool)
        self.t, self.step_times, self.estimates = 0, [], []

    def _close(self) -> None:
        for part in (self.filter, self.planner):
            if part is not None:
                part.close()
        self.filter = self.planner = None

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "mpc-observer", "reference": False,
                "warm_start": [self.law.name], "settle": self.settle, **asdict(self.options),
                "filter": asdict(self.filter_settings)}  # fmt: skip


def build(b: Any) -> MPCObserver:
    """Entry point of the table (``agents.registry``): from the tuned warm-start law."""
    law = registry.make_controller(WARM_START_LAW, b.tuned, b.base)
    return MPCObserver(law, MPCSettings(), FilterSettings())
