"""Actuation wrappers: the applied action lags the commanded one."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from .. import validation as V
from ._common import require_env


class ActuatorLag(gym.ActionWrapper, gym.utils.RecordConstructorArgs):
    """First-order lag between the commanded and the applied action.

    A real variable damper (or actuator) responds in finite time. With the
    command held over each control interval, the applied action follows
    ``tau a' = a_cmd - a`` sampled at the interval ends:
    ``a_k = a_{k-1} + (1 - exp(-control_dt / tau)) (a_cmd,k - a_{k-1})``,
    and is held during interval k. ``tau = 0`` is no lag. At reset the lag
    starts from the base env's initial applied action (its ``last_action``);
    the ``action`` observation shows the applied (lagged) action.

    Parameters
    ----------
    env : gymnasium.Env
    tau : float
        Time constant (dimensionless time, >= 0).
    """

    def __init__(self, env: gym.Env, tau: float) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, tau=tau)
        require_env(env)
        self.tau = V.nonnegative("tau", tau)
        super().__init__(env)
        dt = self.env.get_wrapper_attr("control_dt")
        self.alpha = 1.0 if self.tau == 0.0 else -math.expm1(-dt / self.tau)
        self._applied = 0.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        result = self.env.reset(seed=seed, options=options)
        self._applied = float(self.env.get_wrapper_attr("last_action"))
        return result

    def action(self, action: Any) -> np.ndarray:
        # Validate as the base env does, before the lag state changes.
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be an array of shape (1,), got {action!r}") from None
        if a.size != 1:
            raise ValueError(f"action must be an array of shape (1,), got {action!r}")
        cmd = float(a.reshape(-1)[0])
        if not math.isfinite(cmd):
            raise ValueError(f"action must be finite, got {action!r}")
        cmd = min(max(cmd, -1.0), 1.0)
        self._applied += self.alpha * (cmd - self._applied)
        return np.array([self._applied], dtype=np.float32)
