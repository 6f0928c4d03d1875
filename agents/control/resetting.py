"""Variable-stiffness laws for the energy-feasible spring (``stiffness_passive=True``).

On the feasible device (``vivenv.envs.stiffness``: softenings always apply, a
stiffening only as far as the energy earlier softenings took out pays for
it) a spring change at stroke ``s`` costs or yields ``0.5 dk s**2``: a law
should stiffen where ``s`` is small (just after the stroke's zero crossing)
and soften where it is large (at the peak stroke). Both laws here do.

- ``kc-resetting`` (``ResettingKC``): the classical switching ("resetting")
  stiffness law of semi-active variable-stiffness devices (Yang, Bobrow and
  Jabbari's resetting semi-active stiffness damper; the switching law of
  Nagarajaiah's SAIVS device): the stiff spring ``k0 (1 + depth)`` while the
  stroke moves away from zero (``s s' > 0``), the soft one ``k0 (1 - depth)``
  while it returns. The switch to stiff falls at the zero crossing, the
  switch to soft at the peak: every cycle takes energy out of the absorber
  (the spring acts as a damper). A switching device (a valve, not a motor):
  ``k_rate=None``, the spring changes within one interval. Constant
  damping ``c``; no flow measurement.
- ``kc-retuning-feasible`` (``FeasibleRetuningKC``): ``kc-retuning``'s
  target spring (Den Hartog's tuning to the measured response frequency,
  its tuned ratio and groundhook angle) on the feasible device, its changes
  timed: a softening is commanded at once; a stiffening only in the first
  part of a swing (``s s' >= 0`` and ``|s| <= gate * A``, ``A`` the running
  stroke amplitude), where it is cheap; to pay for it, the spring is
  softened by the fraction ``depth`` at the peak (the first interval with
  ``s s' < 0`` after a rise), where softening yields most. Otherwise the
  spring is held.

Tuned on the design grid (``agents.evaluation.tuners.resetting_kc``,
``retuning_kc_feasible``) on their own (feasible) device.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.envs.stiffness import action_to_stiffness

from .base import Controller
from .stiffness import KC_ENV, RetuningKC, _kc_actions

#: The feasible device of the laws: ``KC_ENV`` (rate limit 20) with the energy rule.
FEASIBLE_KC_ENV = {**KC_ENV, "stiffness_passive": True}
#: The resetting law's switching device: no rate limit.
RESETTING_ENV = {**FEASIBLE_KC_ENV, "k_rate": None}
#: Default stiffening gate of ``FeasibleRetuningKC``: |s| up to half the amplitude.
GATE = 0.5
_SENSORS = ("stroke", "stroke_rate", "k_action")


def _check(name: str, what: str, v: float, lo: float, hi: float) -> float:
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name}: {what} must be in [{lo}, {hi}], got {v!r}")
    return float(v)


class ResettingKC(Controller):
    """``kc-resetting``: stiff while the stroke grows, soft while it returns.

    Parameters
    ----------
    params : SystemParams
        The device (mass ratio, damper placement).
    k0 : float
        Centre spring, > 0.
    depth : float
        Switching depth in [0, 0.95]: springs ``k0 (1 +- depth)``.
    c : float
        Constant damping, > 0.
    """

    def __init__(self, params: SystemParams, k0: float, depth: float, c: float,
                 name: str = "kc-resetting") -> None:  # fmt: skip
        self.k0 = _check(name, "k0", k0, 1e-9, math.inf)
        self.depth = _check(name, "depth", depth, 0.0, 0.95)
        self.c = _check(name, "c", c, 1e-9, math.inf)
        super().__init__({"params": params, **RESETTING_ENV})
        self.name = name

    def _sensors(self) -> tuple[str, ...]:
        return _SENSORS[:2]

    def _act(self, phys: np.ndarray) -> np.ndarray:
        out = self._col(phys, "stroke") * self._col(phys, "stroke_rate") > 0.0
        k = self.k0 * np.where(out, 1.0 + self.depth, 1.0 - self.depth)
        return _kc_actions(self.info, k, np.full(phys.shape[0], self.c))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "switching (resetting) stiffness: k0 (1 + depth) "
                "while |stroke| grows, k0 (1 - depth) while it returns; constant c",
                "k0": self.k0, "depth": self.depth, "c": self.c}  # fmt: skip


class FeasibleRetuningKC(RetuningKC):
    """``kc-retuning-feasible``: ``RetuningKC``'s target spring, its changes timed.

    Parameters as ``RetuningKC``, plus ``depth`` (in [0, 0.5]: the softening
    that pays for a stiffening, a fraction of the applied spring) and
    ``gate`` (in (0, 1]: stiffen only while ``|s| <= gate * A``). The stroke
    amplitude ``A = sqrt(2 <s**2>)`` uses the frequency estimate's window.
    """

    def __init__(self, params: SystemParams, ratio: float, angle: float, depth: float,
                 gate: float = GATE, window: float | None = None,
                 name: str = "kc-retuning-feasible") -> None:  # fmt: skip
        kw = {} if window is None else {"window": window}
        super().__init__(params, ratio, angle, name=name, **kw)
        self.env_kwargs = {"params": params, **FEASIBLE_KC_ENV}
        self.depth = _check(name, "depth", depth, 0.0, 0.5)
        self.gate = _check(name, "gate", gate, 1e-9, 1.0)
        self._s2: np.ndarray | None = None
        self._rising: np.ndarray | None = None

    def bind(self, env: Any) -> FeasibleRetuningKC:
        super().bind(env)
        self._s2 = self._rising = None
        return self

    def _sensors(self) -> tuple[str, ...]:
        return (*super()._sensors(), *_SENSORS)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if episode_start is not None and self._s2 is not None:
            self._s2[np.asarray(episode_start, bool).reshape(-1)] = np.nan
        return super().predict(observation, state, episode_start, deterministic)

    def amplitude(self, s: np.ndarray) -> np.ndarray:
        """Update the stroke window with ``s``; the running amplitude per row."""
        if self._s2 is None or self._s2.shape != s.shape:
            self._s2 = np.full(s.shape, np.nan)
            self._rising = np.zeros(s.shape, bool)
        new = np.isnan(self._s2)
        self._s2[new] = s[new] ** 2
        self._rising[new] = False
        self._s2 += self.alpha * (s * s - self._s2)
        return np.sqrt(2.0 * self._s2)

    def _act(self, phys: np.ndarray) -> np.ndarray:
        target = self.beta * (self.ratio * self.frequency(phys)) ** 2
        s, v = self._col(phys, "stroke"), self._col(phys, "stroke_rate")
        amp = self.amplitude(s)
        k = action_to_stiffness(self.info.config, self._col(phys, "k_action"))
        cheap = (s * v >= 0.0) & (np.abs(s) <= self.gate * amp)
        harvest = (s * v < 0.0) & self._rising  # the first interval after the peak
        self._rising = s * v >= 0.0
        cmd = np.where(
            target <= k,
            target,
            np.where(cheap, target, np.where(harvest, k * (1.0 - self.depth), k)),
        )
        return _kc_actions(self.info, cmd, self.damper.damping(phys))  # fmt: skip

    def describe(self) -> dict[str, Any]:
        return {
            **super().describe(),
            "name": self.name,
            "depth": self.depth,
            "gate": self.gate,
            "timing": "soften at once; stiffen only early in a swing "
            "(|s| <= gate A); soften by depth at the peak stroke, to pay for it",
        }


# ---------------------------------------------------------------- builders
def build_resetting(b: Any) -> Controller:
    """``kc-resetting`` from its tuned constants (``agents.registry.Build``)."""
    t = b.constants
    return ResettingKC(b.device, t["k0"], t["depth"], t["c"])


def build_retuning_feasible(b: Any) -> Controller:
    """``kc-retuning-feasible`` from its tuned constants (``agents.registry.Build``)."""
    t = b.constants
    return FeasibleRetuningKC(b.device, t["ratio"], t["angle"], t["depth"],
                              t.get("gate", GATE), t.get("window"))  # fmt: skip
