"""The LQG design: linearised model, sampled cost and noise, Riccati gains, Kalman prior.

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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_discrete_are

from vivenv import SystemParams
from vivenv.physics.statespace import StateSpace, linearise

#: Wake amplitude of the describing-function linearisation of the design (module docstring).
WAKE_AMPLITUDE = 2.2
#: Wake process noise: intensity ``(WAKE_NOISE Omega_0s u)**2`` on each wake momentum.
WAKE_NOISE = 2.0
#: Modal-velocity process noise: intensity ``STRUCTURE_NOISE**2`` (modal force units).
STRUCTURE_NOISE = 1.0e-2
#: Sensor noise, as a fraction of each channel's observation scale.
SENSOR_NOISE = 1.0e-2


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
