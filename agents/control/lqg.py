"""Optimal classical laws: LQR, Kalman filter, LQG, clipped-optimal semi-active control.

Design model. ``vivenv.physics.statespace.linearise`` about rest, reduced to
the states the absorber and the midspan sensors reach (``StateSpace.reduced``:
22 states by default: 5 odd modes, absorber, 5 wake amplitudes and momenta),
with one change: the wake's linear damping is its describing-function value
at amplitude ``WAKE_AMPLITUDE = 2.2``, ``lam Omega_0s u (A_q**2/4 - 1)``,
instead of the rest value ``-lam Omega_0s u``. Why: about rest every wake
combination grows at ``lam Omega_0s u / 2`` (1.32 at u = 1), and those that
load modes 3, 5, ... (9 and 25 times stiffer than the shedding frequency) are
practically uncontrollable from the absorber: the Riccati equation then has
no stabilising solution in floating point (gains of 1e7-1e8 that still leave
the loop unstable, or no finite solution at all). At ``A_q = 2`` (the free
wake's limit cycle, where the saturated van der Pol term balances on average)
they are neutral and the regulator leaves them on the unit circle; at 2.2
they are slightly damped and the design is well posed (gains ~55). The
coupled-mode flutter of lock-in survives: the active design plant is still
unstable (largest eigenvalue per interval 1.0009, 1.014, 1.018 at u = 0.6,
1.0, 1.4) and the regulator stabilises it.

Discrete, not continuous. The environment holds the action over each
control interval ``control_dt``, so the design is on the zero-order-hold
discretisation at ``control_dt`` (``zoh``), with the env's own reward as
the cost, sampled exactly (``sampled_cost``, Van Loan 1978): per interval

    J_k = (1/dt) int_interval (eta(1/2) / eta_ref)**2 dt + effort_weight (F_k / F_max)**2,

i.e. ``-reward`` of ``vivenv.envs.beam_tmd`` (the mean over the integration
steps is this integral's Riemann sum). A continuous design
(``solve_continuous_are``) would ignore the hold, 1/29 of a period here.

Kalman filter. The observer sees only what the env observes: ``eta,
eta_dot, eta_ddot, stroke, stroke_rate`` (physical units, ``obs * obs_scale``)
and the last applied ``action`` (the input of the previous interval). The
measurement at step k is ``y_k = C x_k + D u_{k-1}`` (the acceleration is
the exact ``f(x)`` with the held control). Noise model (design constants,
chosen on the nominal system, not tuned on the evaluation grid):

- process noise: white noise on the wake momenta ``p`` of intensity
  ``(WAKE_NOISE * Omega_0s u)**2`` per wake direction (what the linear wake
  misses: the van der Pol saturation, which at the limit cycle is as large as
  the linear terms), and on the modal velocities of intensity
  ``STRUCTURE_NOISE**2`` (the axial nonlinearity, in force units);
- measurement noise: white, standard deviation ``SENSOR_NOISE`` times each
  channel's observation scale (the env's sensors are exact: this only keeps
  the filter gain finite).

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

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from vivenv import SystemParams
from vivenv.envs.config import action_to_damping
from vivenv.physics.statespace import SENSORS, StateSpace, linearise

from .base import Controller, damping_to_action

#: Nominal design speed of the unscheduled laws: the lock-in speed of the default beam.
NOMINAL_SPEED = 1.0
#: Wake amplitude of the describing-function linearisation of the design (module docstring).
WAKE_AMPLITUDE = 2.2
#: Wake process noise: intensity ``(WAKE_NOISE Omega_0s u)**2`` on each wake momentum.
WAKE_NOISE = 2.0
#: Modal-velocity process noise: intensity ``STRUCTURE_NOISE**2`` (modal force units).
STRUCTURE_NOISE = 1.0e-2
#: Sensor noise, as a fraction of each channel's observation scale.
SENSOR_NOISE = 1.0e-2
#: Damping levels of the continuous semi-active law (even in log c, ends included).
DAMPING_LEVELS = 65
#: Designs kept per controller (one per observed flow speed / held damping).
MAX_CACHE = 4096
SEMI_LAWS = ("clipped", "continuous")


# ------------------------------------------------------------------ numerics
def zoh(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation: ``x_{k+1} = Ad x_k + Bd u_k``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def _gramian(F: np.ndarray, Q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(int_0^dt e^{F^T s} Q e^{F s} ds, e^{F dt})``, stable for stiff ``F``.

    Van Loan's block exponential on a step ``h = dt / 2**j`` small enough
    that ``|F| h <= 1/2`` (on the whole interval ``e^{-F^T dt}`` reaches
    e^90 for the Kelvin-Voigt modes and the formula loses every digit), then
    ``j`` exact doublings ``Z(2h) = Z(h) + e^{F^T h} Z(h) e^{F h}``.
    """
    n = F.shape[0]
    norm = np.abs(F).sum(axis=1).max() * dt
    j = max(0, int(np.ceil(np.log2(max(norm, 1e-300) / 0.5))))
    h = dt / 2**j
    E = expm(np.block([[-F.T, Q], [np.zeros((n, n)), F]]) * h)
    Phi = E[n:, n:]
    Z = Phi.T @ E[:n, n:]
    for _ in range(j):
        Z = Z + Phi.T @ Z @ Phi
        Phi = Phi @ Phi
    return 0.5 * (Z + Z.T), Phi


def sampled_cost(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over one held interval of ``x(t)^T Q x(t)``, as a quadratic form in ``(x_k, u_k)``.

    ``(1/dt) int_0^dt x^T Q x dt = x_k^T Qd x_k + 2 x_k^T Sd u_k + u_k^T Rd u_k``
    with ``x' = A x + B u_k`` (Van Loan 1978, on ``F = [[A, B], [0, 0]]``,
    ``Qa = diag(Q, 0)``; ``_gramian``).

    Returns
    -------
    Qd (n, n), Sd (n, m), Rd (m, m)
    """
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = A, B
    Qa = np.zeros((n + m, n + m))
    Qa[:n, :n] = Q
    Z = _gramian(F, Qa, dt)[0] / dt
    return Z[:n, :n], Z[:n, n:], Z[n:, n:]


def sampled_noise(A: np.ndarray, W: np.ndarray, dt: float) -> np.ndarray:
    """Covariance over one interval of white noise of intensity ``W``.

    ``int_0^dt e^{A s} W e^{A^T s} ds`` (``_gramian``).
    """
    return _gramian(A.T, W, dt)[0]


def lqr(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Continuous LQR: ``u = -K x`` minimising ``int x^T Q x + u^T R u``; returns ``(K, P)``."""
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P), P


def dlqr(
    Ad: np.ndarray, Bd: np.ndarray, Qd: np.ndarray, Rd: np.ndarray, Sd: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR: ``u_k = -K x_k`` minimising ``sum x^T Qd x + 2 x^T Sd u + u^T Rd u``."""
    Sd = np.zeros(Bd.shape) if Sd is None else Sd
    P = solve_discrete_are(Ad, Bd, Qd, Rd, s=Sd)
    K = np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad + Sd.T)
    return K, P


def kalman_prior(Ad: np.ndarray, C: np.ndarray, Qw: np.ndarray, Rv: np.ndarray) -> np.ndarray:
    """Stationary prior (predicted) covariance of the discrete Kalman filter."""
    P = solve_discrete_are(Ad.T, C.T, Qw, Rv)
    return 0.5 * (P + P.T)


# ------------------------------------------------------------------ designs
@dataclass(frozen=True)
class Design:
    """An LQG design at one flow speed (reduced, discrete).

    Attributes
    ----------
    ss : StateSpace
        The reduced continuous model, with the design's damping in ``A``.
    K : ndarray, shape (1, n)
        Regulator gain: the force ``-K x`` (the actuator force ``F`` for an
        active design, the damper force ``f_d`` for a semi-active one).
    P : ndarray, shape (n, n)
        Regulator Riccati solution (cost-to-go ``x^T P x``).
    P0 : ndarray, shape (n, n)
        Stationary prior covariance of the Kalman filter (the episode's start).
    Wc : ndarray, shape (n, n)
        Process-noise intensity (continuous).
    Rv : ndarray, shape (5, 5)
        Measurement-noise covariance.
    dt : float
    """

    ss: StateSpace
    K: np.ndarray
    P: np.ndarray
    P0: np.ndarray
    Wc: np.ndarray
    Rv: np.ndarray
    dt: float


def design(
    params: SystemParams,
    u: float,
    *,
    active: bool,
    dt: float,
    eta_ref: float,
    force_weight: float,
    obs_scale: np.ndarray,
    c: float | None = None,
    wake_amplitude: float = WAKE_AMPLITUDE,
) -> Design:
    """LQR gain and Kalman prior at flow speed ``u`` (module docstring).

    Parameters
    ----------
    active : bool
        True: input ``F``, plant with damping ``c`` (default ``params.c``).
        False: input the damper force, plant without dashpot (``c = 0``).
    force_weight : float
        Weight of ``force**2`` per interval (``effort_weight / F_max**2``).
    obs_scale : ndarray, shape (5,)
        Scales of the five sensor channels (measurement noise).
    """
    c_plant = (params.c if c is None else c) if active else 0.0
    ss = linearise(params, u, c=c_plant, wake_amplitude=wake_amplitude).reduced()
    B = ss.B_F if active else ss.B_c
    Ad, Bd = zoh(ss.A, B, dt)
    c_eta, _ = ss.output("eta")
    Qd, Sd, Rd = sampled_cost(ss.A, B, np.outer(c_eta, c_eta) / eta_ref**2, dt)
    K, P = dlqr(Ad, Bd, Qd, Rd + force_weight, Sd)
    Wc = _process_noise(ss)
    Rv = np.diag((SENSOR_NOISE * np.asarray(obs_scale, float)) ** 2)
    Ad0 = ss.with_damping(params.c).A if not active else ss.A
    P0 = kalman_prior(expm(Ad0 * dt), ss.C, sampled_noise(Ad0, Wc, dt), Rv)
    return Design(ss, K, P, P0, Wc, Rv, dt)


def _process_noise(ss: StateSpace) -> np.ndarray:
    """Continuous intensity (module docstring) in the reduced coordinates ``ss.T``."""
    from vivenv.physics.model import assemble

    a = assemble(ss.params)
    diag = np.zeros(ss.T.shape[0])
    diag[a.sl_qd] = (WAKE_NOISE * ss.params.Omega_0s * ss.u) ** 2
    diag[a.sl_v] = STRUCTURE_NOISE**2
    return ss.T.T @ (diag[:, None] * ss.T)


# -------------------------------------------------------------- controllers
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
