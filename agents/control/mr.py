"""Semi-active laws for the MR damper (``device="mr"``): the structural-control baselines.

Every law here sets the coil command ``v`` in [0, v_max] (the env's action
``a = 2 v / v_max - 1``, ``vivenv.envs.config.command_to_action``) and reads
the measured damper force ``f`` (the ``damper_force`` sensor, a load cell:
``+f`` on the beam, ``-f`` on the absorber mass, so ``f = c v_rel`` for a
dashpot). The laws:

- ``ConstantCommand``: a fixed command (passive-off ``v = 0``, passive-on
  ``v = v_max``, or the best constant, tuned on the design grid);
- ``MRGroundhook``: the groundhook laws of ``agents.control.groundhook.Groundhook``
  mapped to a command. On-off: ``v_max`` when ``v_rel x <= 0`` (a damper
  force, whose sign follows ``v_rel`` post-yield, then opposes the
  structure's signal ``x``), else 0. Continuous: the ideal force ``g |x|``
  as a fraction of the damper's force capacity ``f_cap``,
  ``v = v_max clip(g |x| / f_cap, 0, 1)`` where the sign allows, else 0
  (``g`` tuned on the design grid);
- ``MaxDissipation``: the maximum-energy-dissipation law with the beam's
  mechanical energy as the Lyapunov function. The damper's contribution to
  its rate is ``f eta'(xi_d)``; the law turns the coil on when that is
  negative, ``v = v_max H(-f eta'(xi_d))``. The absorber sits at midspan,
  so ``eta'(xi_d)`` is the measured ``eta_dot`` (other positions refused);
- ``MRClippedOptimal``: the LQG designs of ``agents.control.lqg`` (the desired
  damper force ``f_c`` of the semi-active design, on the plant without
  dashpot with the damper force as an ideal input) with a Kalman filter
  whose input is the *measured* damper force (over each interval the mean
  of the force measured at its two ends; the accelerometer's feedthrough
  with the force at the measurement). Three laws on that estimate ``x``:

  * ``"clipped"``, Dyke et al. (1996): ``v = v_max H((f_c - f) f)``;
  * ``"continuous"``, the modified clipped-optimal law (Yoshida & Dyke
    2004): ``v = v_max clip(|f_c| / f_cap, 0, 1) H((f_c - f) f)``;
  * ``"lyapunov"``: ``v = v_max H(-x^T P B f)`` (Jansen & Dyke 2000), with
    the regulator's cost-to-go ``x^T P x`` as the Lyapunov function (the
    plant at lock-in is unstable, so ``A^T P + P A = -Q`` has no
    positive solution; the Riccati ``P`` of the same design is one of the
    closed loop) and ``B`` the damper force's input.

At ``f = 0`` the clipped laws switch on if a force is wanted (``f_c v_rel >
0``), as ``agents.control.lqg`` does. ``f_cap`` is the scaling's force capacity
(``mr_scaling.default_scaling().force_capacity``, 0.568).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.envs.config import command_to_action
from vivenv.physics.mr_scaling import default_scaling
from vivenv.physics.statespace import SENSORS

from .base import Controller
from .lqg import LQG
from .lqg_design import sampled_noise, zoh

MR_MODES = ("clipped", "continuous", "lyapunov")


def _mr_kwargs(params: SystemParams) -> dict[str, Any]:
    return {"params": params, "control": "semi-active", "device": "mr"}


def _check_mr(controller: Controller) -> None:
    assert controller.info is not None
    if controller.info.config.device != "mr":
        raise ValueError(f"{controller.name} needs device='mr', the env has "
                         f"device={controller.info.config.device!r}")  # fmt: skip


class MRLaw(Controller):
    """Base of the MR laws: binds to a ``device="mr"`` env, maps commands to actions."""

    def __init__(self, params: SystemParams) -> None:
        super().__init__(_mr_kwargs(params))
        self.params = params
        scaling = default_scaling()
        self.v_max = scaling.params.v_max
        self.f_cap = scaling.force_capacity

    def bind(self, env: Any) -> MRLaw:
        super().bind(env)
        _check_mr(self)
        return self

    def _sensors(self) -> tuple[str, ...]:
        return ("damper_force",)

    def command(self, phys: np.ndarray) -> np.ndarray:
        """The command ``v`` [V] for physical observations ``(B, n_obs)``."""
        raise NotImplementedError

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        v = np.clip(self.command(phys), 0.0, self.v_max)
        return np.asarray(command_to_action(self.info.config, v), float).reshape(-1)


class ConstantCommand(MRLaw):
    """A fixed command ``v`` [V]: the MR damper used as a passive device."""

    def __init__(self, name: str, params: SystemParams, v: float) -> None:
        super().__init__(params)
        if not (np.isfinite(v) and 0.0 <= v <= self.v_max):
            raise ValueError(f"v must be in [0, {self.v_max}], got {v!r}")
        self.name, self.v = name, float(v)

    def command(self, phys: np.ndarray) -> np.ndarray:
        return np.full(phys.shape[0], self.v)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "constant command", "v": self.v, "device": "mr"}


class MRGroundhook(MRLaw):
    """Groundhook on the MR damper (module docstring); ``gain`` only for ``continuous``."""

    def __init__(self, signal: str, continuous: bool, params: SystemParams,
                 gain: float = 1.0) -> None:  # fmt: skip
        if signal not in ("velocity", "displacement"):
            raise ValueError(f"signal must be 'velocity' or 'displacement', got {signal!r}")
        if not np.isfinite(gain) or gain <= 0:
            raise ValueError(f"gain must be finite and > 0, got {gain!r}")
        super().__init__(params)
        self.signal, self.continuous, self.gain = signal, bool(continuous), float(gain)
        self.omega_1 = float(params.omega_1)
        self.name = f"mr-groundhook-{signal}" + ("-continuous" if continuous else "")

    def _sensors(self) -> tuple[str, ...]:
        return ("eta", "eta_dot", "stroke_rate", "damper_force")

    def command(self, phys: np.ndarray) -> np.ndarray:
        v_rel = self._col(phys, "stroke_rate")
        if self.signal == "velocity":
            x = self._col(phys, "eta_dot")
        else:
            x = self.omega_1 * self._col(phys, "eta")
        ok = v_rel * x <= 0.0
        if not self.continuous:
            return np.where(ok, self.v_max, 0.0)
        level = np.clip(self.gain * np.abs(x) / self.f_cap, 0.0, 1.0)
        return np.where(ok, self.v_max * level, 0.0)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "law": "groundhook", "signal": self.signal,
                               "continuous": self.continuous, "device": "mr"}  # fmt: skip
        if self.continuous:
            out["gain"], out["f_cap"] = self.gain, self.f_cap
        return out


class MaxDissipation(MRLaw):
    """Maximum energy dissipation from the beam: ``v = v_max H(-f eta')`` (module docstring)."""

    def __init__(self, params: SystemParams) -> None:
        if params.xi_tmd != 0.5:
            raise ValueError(f"mr-energy reads eta_dot at midspan: needs xi_tmd=0.5, "
                             f"got {params.xi_tmd!r}")  # fmt: skip
        super().__init__(params)
        self.name = "mr-energy"

    def _sensors(self) -> tuple[str, ...]:
        return ("eta_dot", "stroke_rate", "damper_force")

    def command(self, phys: np.ndarray) -> np.ndarray:
        f = self._col(phys, "damper_force")
        vel = self._col(phys, "eta_dot")
        # f = 0 (no stroke, no force): switch on if a damper force would oppose eta'
        on = np.where(f == 0.0, self._col(phys, "stroke_rate") * vel < 0.0, f * vel < 0.0)
        return np.where(on, self.v_max, 0.0)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "maximum energy dissipation (beam energy)",
                "device": "mr"}  # fmt: skip


class MRClippedOptimal(LQG):
    """Clipped-optimal, modified clipped-optimal and Lyapunov laws on the MR damper.

    ``mode`` in ``MR_MODES`` (module docstring). The LQG design is
    ``agents.control.lqg.design`` at ``u_design`` (semi-active: plant without
    dashpot, damper force input); the filter is driven by the measured force.
    """

    def __init__(self, params: SystemParams, mode: str = "clipped",
                 u_design: float = 1.0) -> None:  # fmt: skip
        if mode not in MR_MODES:
            raise ValueError(f"mode must be one of {MR_MODES}, got {mode!r}")
        super().__init__(params, "clipped", False, u_design)
        self.env_kwargs["device"] = "mr"
        self.mr_mode = mode
        self.name = {"clipped": "mr-clipped-optimal",
                     "continuous": "mr-clipped-optimal-continuous",
                     "lyapunov": "mr-lyapunov"}[mode]  # fmt: skip
        scaling = default_scaling()
        self.v_max, self.f_cap = scaling.params.v_max, scaling.force_capacity
        self._mr_steps: dict[float, tuple[np.ndarray, ...]] = {}

    def _sensors(self) -> tuple[str, ...]:
        return (*SENSORS, "action", "damper_force")

    def bind(self, env: Any) -> MRClippedOptimal:
        super().bind(env)
        _check_mr(self)
        self._mr_steps.clear()
        return self

    def reset(self) -> None:
        super().reset()
        self._f_prev: np.ndarray | None = None

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out.update(name=self.name, law=f"{self.mr_mode} (MR damper, measured force)",
                   device="mr", f_cap=self.f_cap)  # fmt: skip
        return out

    def _mr_model(self, u: float) -> tuple[np.ndarray, ...]:
        """``(Ad, Bd, C, D, Qw)`` of one interval with the damper force as a held input."""
        m = self._mr_steps.get(u)
        if m is None:
            d = self.design_at(u)
            Ad, Bd = zoh(d.ss.A, d.ss.B_c, d.dt)
            m = (Ad, Bd, d.ss.C, d.ss.D[:, :1], sampled_noise(d.ss.A, d.Wc, d.dt))
            self._mr_steps[u] = m
        return m

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        n = phys.shape[0]
        y = phys[:, [self.info.index(s) for s in SENSORS]]
        f = self._col(phys, "damper_force")
        u = np.full(n, self.u_design)
        fresh = self._fresh_rows(n, u)
        prev = self._f_prev if self._f_prev is not None and self._f_prev.shape == (n,) else f
        inp = 0.5 * (np.where(fresh, f, prev) + f)  # mean force over the last interval
        assert self._x is not None and self._cov is not None
        f_c = np.empty(n)
        lyap = np.empty(n)
        d = self.design_at(self.u_design)
        Ad, Bd, C, D, Qw = self._mr_model(self.u_design)
        PB = d.P @ d.ss.B_c[:, 0]
        for i in range(n):
            x = self._kalman_row(i, d, (Ad, Bd, C, D, Qw), bool(fresh[i]), inp[i], y[i], f[i])
            f_c[i] = -(d.K @ x)[0]
            lyap[i] = x @ PB
        self._f_prev = f.copy()
        if self.mr_mode == "lyapunov":
            on = lyap * f < 0.0
            v = np.where(on, self.v_max, 0.0)
        else:
            v_rel = self._col(phys, "stroke_rate")
            on = np.where(f == 0.0, f_c * v_rel > 0.0, (f_c - f) * f > 0.0)
            level = 1.0
            if self.mr_mode == "continuous":
                level = np.clip(np.abs(f_c) / self.f_cap, 0.0, 1.0)
            v = np.where(on, self.v_max * level, 0.0)
        return np.asarray(command_to_action(self.info.config, v), float).reshape(n)


__all__ = ["ConstantCommand", "MRClippedOptimal", "MRGroundhook", "MRLaw", "MaxDissipation"]


# ---------------------------------------------------------------- builders
def build_constant(b: Any, command: str = "tuned") -> ConstantCommand:
    """A constant command: "off" (0), "on" (``v_max``) or "tuned" (the best constant)."""
    v = {"off": 0.0, "on": default_scaling().params.v_max}.get(command)
    return ConstantCommand(b.name, b.device, b.constants["v"] if v is None else v)


def build_groundhook(b: Any, signal: str, continuous: bool = False) -> MRGroundhook:
    """An MR groundhook law; the continuous ones take their tuned gain."""
    if continuous:
        return MRGroundhook(signal, True, b.device, b.constants["gain"])
    return MRGroundhook(signal, False, b.device)


def build_max_dissipation(b: Any) -> MaxDissipation:
    """``mr-energy``."""
    return MaxDissipation(b.device)


def build_clipped_optimal(b: Any, mode: str = "clipped") -> MRClippedOptimal:
    """The MR clipped-optimal family (``mode``: clipped, continuous, lyapunov)."""
    return MRClippedOptimal(b.device, mode)
