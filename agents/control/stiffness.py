"""Classical laws for the variable-stiffness absorber (``control="semi-active-kc"``).

Both drive the Den Hartog-tuned absorber mass (``beta = 0.3``) on the
``vivenv/BeamTMD-v1`` damper (``c`` in [0.05, 18], log map) with the spring
of ``vivenv.envs.stiffness`` (``k`` in [5, 150], log map, rate limit
``k_rate = 20`` per time unit, the environment's defaults). Actions are
``(a_c, a_k)``.

- ``passive-kc-scheduled`` (``ScheduledKC``): the best constant ``(k, c)`` of
  each design speed, looked up from the measured flow speed (an
  anemometer), interpolated in ``log k``, ``log c``; a passive TMD retuned
  per speed.
- ``kc-retuning`` (``RetuningKC``): no flow measurement. The dominant
  frequency of the midspan response is estimated over a short sliding
  window, ``w = sqrt(<eta'^2> / <eta^2>)`` (exponential windows of time
  constant ``window``; exact for a harmonic response), and the spring is set
  to Den Hartog's tuning of the absorber to that frequency,
  ``k = beta (ratio w)**2`` (``ratio = 1 / (1 + mu)`` by Den Hartog; tuned
  here), with the hybrid groundhook on-off law for the damping on top
  (``agents.control.groundhook.Groundhook``, angle tuned).

Their tuners (``agents.evaluation.tuners.scheduled_kc``, ``retuning_kc``)
search on the design conditions (the evaluation's nominal grid and seeds), as
the other tuned baselines.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.envs.config import V1_KWARGS
from vivenv.envs.stiffness import stiffness_to_action

from .base import REQUIRED_SENSORS, Controller, damping_to_action
from .groundhook import Groundhook, _schedule

#: The environment of the laws: the v1 damper with the variable spring.
KC_ENV = {"control": "semi-active-kc", **V1_KWARGS}
#: Time constant of the frequency estimate's windows (about 3 first-mode periods).
WINDOW = 2.0


def _kc_actions(info: Any, k: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.column_stack([damping_to_action(c, info), stiffness_to_action(info.config, k)])


class ScheduledKC(Controller):
    """``passive-kc-scheduled``: the best constant ``(k_i, c_i)`` per design speed, from u.

    ``k(u) = exp(interp(u, speeds, log k_i))``, ``c(u)`` likewise (held at
    the end values outside the grid).
    """

    def __init__(self, params: SystemParams, speeds: Any, k: Any, c: Any,
                 name: str = "passive-kc-scheduled") -> None:  # fmt: skip
        self.speeds, k_arr = _schedule(speeds, k, name)
        _, c_arr = _schedule(speeds, c, name)
        if np.any(k_arr <= 0) or np.any(c_arr <= 0):
            raise ValueError(f"{name}: k and c must be > 0, got {k_arr.tolist()}, {c_arr.tolist()}")
        self.k, self.c = k_arr, c_arr
        super().__init__({"params": params, "include_flow_speed": True, **KC_ENV})
        self.name = name

    def _sensors(self) -> tuple[str, ...]:
        return ("u",)

    def _act(self, phys: np.ndarray) -> np.ndarray:
        u = self._col(phys, "u")
        k = np.exp(np.interp(u, self.speeds, np.log(self.k)))
        c = np.exp(np.interp(u, self.speeds, np.log(self.c)))
        return _kc_actions(self.info, k, c)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "scheduled constant (k, c)",
                "speeds": self.speeds.tolist(), "k": self.k.tolist(),
                "c": self.c.tolist()}  # fmt: skip


class RetuningKC(Controller):
    """``kc-retuning``: Den Hartog's spring for the measured response frequency, groundhook c.

    Parameters
    ----------
    params : SystemParams
        The device (its ``beta`` sets ``k = beta (ratio w)**2``).
    ratio : float
        Absorber frequency over the estimated response frequency, > 0.
    angle : float
        Mixing angle of the hybrid groundhook damping law, degrees.
    window : float
        Time constant of the sliding (exponential) windows, > 0.

    The estimate is per batch row and restarts at ``bind`` or where
    ``episode_start`` is set, from the design frequency ``omega_1``.
    """

    def __init__(self, params: SystemParams, ratio: float, angle: float,
                 window: float = WINDOW, name: str = "kc-retuning") -> None:  # fmt: skip
        for what, v in (("ratio", ratio), ("window", window)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: {what} must be finite and > 0, got {v!r}")
        super().__init__({"params": params, **KC_ENV})
        self.beta, self.ratio, self.window = float(params.beta), float(ratio), float(window)
        self.damper = Groundhook("hybrid", False, params, angle=angle)
        self.angle = self.damper.angle
        self.name = name
        self._e2: np.ndarray | None = None
        self._v2: np.ndarray | None = None

    def bind(self, env: Any) -> RetuningKC:
        super().bind(env)
        self.damper.bind(env)
        self.alpha = -math.expm1(-self.info.control_dt / self.window)
        self._e2 = None
        return self

    def _sensors(self) -> tuple[str, ...]:
        return REQUIRED_SENSORS

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and self._e2 is not None:
            self._e2[np.asarray(episode_start, bool).reshape(-1)] = np.nan
        return super().predict(observation, state, episode_start, deterministic)

    def frequency(self, phys: np.ndarray) -> np.ndarray:
        """Update the windows with ``phys`` and return the estimated frequency per row."""
        eta, vel = self._col(phys, "eta"), self._col(phys, "eta_dot")
        w1 = self.damper.omega_1
        if self._e2 is None or self._e2.shape != eta.shape:
            self._e2 = np.full(eta.shape, np.nan)
            self._v2 = np.full(eta.shape, np.nan)
        new = np.isnan(self._e2)  # start from the design frequency, at this amplitude
        self._e2[new] = eta[new] ** 2 + (vel[new] / w1) ** 2
        self._v2[new] = w1 * w1 * self._e2[new]
        self._e2 += self.alpha * (eta * eta - self._e2)
        self._v2 += self.alpha * (vel * vel - self._v2)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = np.sqrt(self._v2 / self._e2)
        return np.where(np.isfinite(w), w, w1)

    def _act(self, phys: np.ndarray) -> np.ndarray:
        k = self.beta * (self.ratio * self.frequency(phys)) ** 2
        return _kc_actions(self.info, k, self.damper.damping(phys))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "Den Hartog retuning to the response frequency + "
                "hybrid groundhook", "ratio": self.ratio, "angle_deg": self.angle,
                "window": self.window}  # fmt: skip


# ---------------------------------------------------------------- builders
def build_scheduled(b: Any) -> Controller:
    """``passive-kc-scheduled`` from its tuned table (``agents.registry.Build``)."""
    t = b.constants
    return ScheduledKC(b.device, t["speeds"], t["k"], t["c"])


def build_retuning(b: Any) -> Controller:
    """``kc-retuning`` from its tuned ratio and angle (``agents.registry.Build``)."""
    t = b.constants
    return RetuningKC(b.device, t["ratio"], t["angle"], t.get("window", WINDOW))
