"""Optimal classical laws: LQG and clipped-optimal semi-active control.

The design (linearised model, discrete cost, Riccati gains, the Kalman
filter's noise model) is ``agents.control.lqg_design``; this module is the
controller that runs it on the environment's observations.

The filter is the time-varying (Riccati) Kalman filter, one estimate and
covariance per batch row, in current-estimator form (update with ``y_k``,
then act); it starts each episode from the estimate 0 with the stationary
prior covariance. Rows reset when ``episode_start`` says so, on ``bind``,
when the batch size changes, or when a row's observed flow speed changes.

Flow speed. ``lqg`` / ``clipped-optimal`` design at the nominal lock-in speed
``u = 1`` (the classical baseline); ``lqg-scheduled`` /
``clipped-optimal-scheduled`` read the flow speed from the observation
(``include_flow_speed=True``) and design at the observed speed (cached).

Semi-active (Dyke et al. 1996). The desired damper force ``f_c`` is the
LQG force of a design on the plant without the dashpot (``c = 0``) with the
damper force as an ideal force input (+f_d on the beam, -f_d on the mass),
same cost with ``F`` the damper force. The measured damper force is
``f = c_prev * stroke_rate`` (the damping held over the last interval times
the measured stroke rate). Clipped-optimal: ``c = c_max`` if
``(f_c - f) f > 0``, else ``c_min`` (``H((f_c - f) f)``; at ``f = 0`` on
if ``f_c`` is wanted). The modified continuous form: ``c = clip(f_c /
stroke_rate, c_min, c_max)`` where ``f_c stroke_rate > 0`` (the damper can
give the desired force, or as much of it as its range allows), else
``c_min``. The filter models the dashpot exactly: over an interval with
``c`` held the plant is ``A + c B_c C_rate`` (``StateSpace.with_damping``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.envs.config import action_to_damping
from vivenv.physics.statespace import SENSORS

from .base import Controller, damping_to_action
from .lqg_design import (
    SENSOR_NOISE,
    STRUCTURE_NOISE,
    WAKE_NOISE,
    Design,
    design,
    sampled_noise,
    zoh,
)

#: Nominal design speed of the unscheduled laws: the lock-in speed of the default beam.
NOMINAL_SPEED = 1.0
#: Damping levels of the continuous semi-active law (even in log c, ends included).
DAMPING_LEVELS = 65
#: Designs kept per controller (one per observed flow speed / held damping).
MAX_CACHE = 4096
SEMI_LAWS = ("clipped", "continuous")


class LQG(Controller):
    """LQG control of the absorber: active force, or semi-active clipped-optimal.

    Parameters
    ----------
    params : SystemParams
        The device (beam and absorber) the law drives.
    mode : {"active", "clipped", "continuous"}
        ``"active"``: the LQG force ``F``, clipped to ``F_max``; ``"clipped"``
        and ``"continuous"``: semi-active (module docstring).
    scheduled : bool
        Design at the observed flow speed (needs ``include_flow_speed``,
        which this controller requests) instead of ``u_design``.
    u_design : float
        Design speed of the unscheduled law.
    force_weight : float, optional
        Weight of ``force**2`` per interval; default the env's
        ``effort_weight / F_max**2`` (the active reward's effort term).

    The controller is stateful (one Kalman estimate per batch row). A row
    starts afresh on its first call after ``bind`` or ``reset()``, when the
    batch size or its observed flow speed changes, and where ``predict``'s
    ``episode_start`` is True (as SB3's ``evaluate_policy`` passes it). A
    loop over episodes of one env that passes none must call ``reset()``.
    """

    def __init__(
        self,
        params: SystemParams,
        mode: str = "active",
        scheduled: bool = False,
        u_design: float = NOMINAL_SPEED,
        force_weight: float | None = None,
    ) -> None:
        if mode not in ("active", *SEMI_LAWS):
            raise ValueError(f"mode must be 'active', 'clipped' or 'continuous', got {mode!r}")
        if not np.isfinite(u_design) or u_design <= 0:
            raise ValueError(f"u_design must be finite and > 0, got {u_design!r}")
        if force_weight is not None and not (np.isfinite(force_weight) and force_weight > 0):
            raise ValueError(f"force_weight must be finite and > 0, got {force_weight!r}")
        control = "active" if mode == "active" else "semi-active"
        kwargs: dict[str, Any] = {"params": params, "control": control}
        if scheduled:
            kwargs["include_flow_speed"] = True
        super().__init__(kwargs)
        self.params, self.mode, self.scheduled = params, mode, bool(scheduled)
        self.u_design, self.force_weight = float(u_design), force_weight
        base = "lqg" if mode == "active" else "clipped-optimal"
        self.name = base + ("-continuous" if mode == "continuous" else "")
        self.name += "-scheduled" if scheduled else ""
        self._designs: dict[float, Design] = {}
        self._steps: dict[tuple[float, float], tuple[np.ndarray, ...]] = {}
        self.reset()

    # ----------------------------------------------------------- interface
    def _sensors(self) -> tuple[str, ...]:
        return (*SENSORS, "action") + (("u",) if self.scheduled else ())

    def bind(self, env: Any) -> LQG:
        super().bind(env)
        cfg = self.info.config
        if cfg.control != self.env_kwargs["control"]:
            raise ValueError(f"{self.name} needs control={self.env_kwargs['control']!r}, "
                             f"the env has {cfg.control!r}")  # fmt: skip
        self._designs.clear()
        self._steps.clear()
        self.reset()
        return self

    def reset(self) -> None:
        """Forget every estimate: the next ``predict`` starts every row afresh."""
        self._x: np.ndarray | None = None
        self._cov: np.ndarray | None = None
        self._u = np.full(0, np.nan)
        self._episode_start: np.ndarray | None = None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """As ``Controller.predict``; rows with ``episode_start`` restart their estimate."""
        self._episode_start = None if episode_start is None else np.asarray(episode_start, bool)
        return super().predict(observation, state, episode_start, deterministic)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "law": "LQG" if self.mode == "active" else
                               f"clipped-optimal ({self.mode})", "scheduled": self.scheduled,
                               "discrete": "zero-order hold at control_dt",
                               "wake_noise": WAKE_NOISE, "structure_noise": STRUCTURE_NOISE,
                               "sensor_noise": SENSOR_NOISE, "k": self.params.k,
                               "c": self.params.c}  # fmt: skip
        if not self.scheduled:
            out["u_design"] = self.u_design
        if self.info is not None:
            out["force_weight"] = self._force_weight()
        return out

    # ------------------------------------------------------------- designs
    def _force_weight(self) -> float:
        assert self.info is not None
        if self.force_weight is not None:
            return self.force_weight
        cfg = self.info.config
        return cfg.effort_weight / cfg.F_max**2

    def design_at(self, u: float) -> Design:
        """The (cached) design at flow speed ``u``."""
        assert self.info is not None
        d = self._designs.get(u)
        if d is None:
            if len(self._designs) >= MAX_CACHE:
                self._designs.clear()
                self._steps.clear()
            cfg = self.info.config
            scale = self.info.obs_scale[[self.info.index(s) for s in SENSORS]]
            d = design(self.params, u, active=self.mode == "active", dt=cfg.control_dt,
                       eta_ref=cfg.eta_ref, force_weight=self._force_weight(),
                       obs_scale=scale)  # fmt: skip
            self._designs[u] = d
        return d

    def _step_model(self, u: float, c: float) -> tuple[np.ndarray, ...]:
        """``(Ad, Bd, C, D, Qw)`` of one interval at speed ``u`` with damping ``c`` held.

        Active: ``c`` is the plant's own (``Bd`` for ``F``); semi-active: the
        dashpot ``c`` is in ``A`` and ``C`` and there is no other input.
        """
        key = (u, c)
        m = self._steps.get(key)
        if m is None:
            d = self.design_at(u)
            ss = d.ss if self.mode == "active" else d.ss.with_damping(c)
            B = ss.B_F if self.mode == "active" else np.zeros_like(ss.B_F)
            Ad, Bd = zoh(ss.A, B, d.dt)
            D = ss.D[:, 1:] if self.mode == "active" else np.zeros_like(ss.D[:, 1:])
            m = (Ad, Bd, ss.C, D, sampled_noise(ss.A, d.Wc, d.dt))
            self._steps[key] = m
        return m

    # ---------------------------------------------------------------- step
    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        cfg = self.info.config
        n = phys.shape[0]
        y = phys[:, [self.info.index(s) for s in SENSORS]]
        a_prev = self._col(phys, "action")
        u = self._col(phys, "u") if self.scheduled else np.full(n, self.u_design)
        fresh = self._fresh_rows(n, u)
        if self.mode == "active":
            held = cfg.params.c * np.ones(n)
            inp = a_prev * cfg.F_max
        else:
            held = np.asarray(action_to_damping(cfg, a_prev), float).reshape(n)
            inp = np.zeros(n)
        assert self._x is not None and self._cov is not None
        force = np.empty(n)
        for i in range(n):
            d = self.design_at(float(u[i]))
            Ad, Bd, C, D, Qw = self._step_model(float(u[i]), float(held[i]))
            x = self._kalman_row(i, d, (Ad, Bd, C, D, Qw), bool(fresh[i]), inp[i], y[i], inp[i])
            force[i] = -(d.K @ x)[0]
        if self.mode == "active":
            return np.clip(force / cfg.F_max, -1.0, 1.0)
        return damping_to_action(self._semi_active(force, held, self._col(phys, "stroke_rate")),
                                 self.info)  # fmt: skip

    def _kalman_row(self, i: int, d: Design, model: tuple, fresh: bool, inp: float,
                    y: np.ndarray, feed: float) -> np.ndarray:  # fmt: skip
        """One Kalman predict/update of row ``i`` (its estimate and covariance stored);
        the new estimate. ``model`` = (Ad, Bd, C, D, Qw); ``inp`` drives the prediction,
        ``feed`` is the input's direct feedthrough into the measurement ``y``."""
        Ad, Bd, C, D, Qw = model
        if fresh:
            x, P = np.zeros(d.ss.n), d.P0
        else:
            x = Ad @ self._x[i] + Bd[:, 0] * inp
            P = Ad @ self._cov[i] @ Ad.T + Qw
        S = C @ P @ C.T + d.Rv
        G = np.linalg.solve(S, C @ P).T  # Kalman gain P C^T S^-1
        x = x + G @ (y - C @ x - D[:, 0] * feed)
        P = P - G @ C @ P
        self._x[i], self._cov[i] = x, 0.5 * (P + P.T)
        return x

    def _semi_active(self, f_c: np.ndarray, c_prev: np.ndarray, v_rel: np.ndarray) -> np.ndarray:
        """Damping of the clipped-optimal law (``mode``) for desired forces ``f_c``."""
        assert self.info is not None
        lo, hi = self.info.c_min, self.info.c_max
        f = c_prev * v_rel
        if self.mode == "clipped":
            # at f = 0 (no stroke rate or no damping) switch on if a force is wanted
            on = np.where(f == 0.0, f_c * v_rel > 0.0, (f_c - f) * f > 0.0)
            return np.where(on, hi, lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(f_c * v_rel > 0.0, f_c / v_rel, lo)
        c = np.clip(np.nan_to_num(c, nan=lo, posinf=hi), lo, hi)
        # Snap to DAMPING_LEVELS levels (even in log c if c_min > 0): the
        # filter's interval models (one matrix exponential per held c) then
        # stay a small cache.
        k = DAMPING_LEVELS - 1
        if lo > 0.0:
            return lo * (hi / lo) ** (np.round(np.log(c / lo) / np.log(hi / lo) * k) / k)
        return lo + (hi - lo) * np.round((c - lo) / (hi - lo) * k) / k

    def _fresh_rows(self, n: int, u: np.ndarray) -> np.ndarray:
        """Rows whose estimate starts now; (re)allocates the per-row buffers."""
        d = self.design_at(float(u[0]))
        if self._x is None or self._x.shape != (n, d.ss.n):
            self._x = np.zeros((n, d.ss.n))
            self._cov = np.zeros((n, d.ss.n, d.ss.n))
            self._u = np.full(n, np.nan)
        fresh = ~(self._u == u)  # NaN: never started
        start = self._episode_start
        if start is not None and start.shape == (n,):
            fresh |= start
        self._u = u.copy()
        self._episode_start = None
        return fresh


def build(b: Any, mode: str = "active", scheduled: bool = False) -> LQG:
    """Entry point of the table (``agents.registry``): the LQG law on the design device."""
    return LQG(b.device, mode, scheduled)
