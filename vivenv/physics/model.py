"""Galerkin assembly: from ``SystemParams`` to the arrays the kernels use.

The beam deflection is ``eta(xi, tau) = sum_n phi_n(xi) y_n(tau)`` with
``phi_n = sqrt(2) sin(n pi xi)``. The wake is either a set of van der Pol
oscillators at collocation points (``"distributed"``) or one spatially
uniform variable (``"uniform"``). See ``docs/model.md`` section 3.

State layout (a flat float64 vector of length ``2 N + 2 + 2 N_w``)::

    [ y_1..y_N | y_1'..y_N' | zeta | zeta' | q_1..q_Nw | p_1..p_Nw ]

``zeta`` and ``zeta'`` stay at zero when there is no absorber. The wake is
carried by ``q_j`` and its momentum ``p_j = q_j' - delta_w eta_t(xi_j)``
(so the right-hand side needs no beam acceleration); ``wake_rate`` gives
``q_j'``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from .params import SystemParams

NL_CODES = {"none": 0, "local": 1, "stretching": 2}

# Indices into the scalar array ``Assembled.scalars`` (shared with _kernels).
S_INV_MASS, S_R, S_GAMMA, S_BETA, S_K, S_NL, S_TMD, S_DELTA_W, S_LAM, S_CD, S_CL, S_W0 = range(12)
N_SCALARS = 12
# Rows of ``Assembled.modal``.
M_OMEGA_SQ, M_LIN_DAMP, M_PHI_TMD, M_PHI_MID, M_KN2 = range(5)


def mode_shapes(n_modes: int, xi: np.ndarray) -> np.ndarray:
    """``phi_n(xi) = sqrt(2) sin(n pi xi)``, shape ``(len(xi), n_modes)``."""
    n = np.arange(1, n_modes + 1)
    return np.sqrt(2.0) * np.sin(np.pi * np.outer(np.atleast_1d(xi), n))


def mode_slopes(n_modes: int, xi: np.ndarray) -> np.ndarray:
    """``phi_n'(xi) = sqrt(2) n pi cos(n pi xi)``, shape ``(len(xi), n_modes)``."""
    n = np.arange(1, n_modes + 1)
    return np.sqrt(2.0) * np.pi * n * np.cos(np.pi * np.outer(np.atleast_1d(xi), n))


def wake_points(params: SystemParams) -> np.ndarray:
    """Span positions of the wake variables (midpoints of equal cells)."""
    if params.wake == "uniform":
        return np.array([0.5])
    nw = params.n_wake
    return (np.arange(nw) + 0.5) / nw


class KernelModel(NamedTuple):
    """What the compiled kernels read of one system: its arrays and state offsets.

    A named tuple, so numba passes it as one typed argument and the kernels
    address everything by name; built once per system by
    ``Assembled.kernel`` from the same slices every other layer uses.
    """

    modal: np.ndarray  # (5, N), rows M_*
    P: np.ndarray  # (Nw, N)
    L: np.ndarray  # (N, Nw)
    D1: np.ndarray  # (M, N)
    wq: np.ndarray  # (M,)
    sc: np.ndarray  # (N_SCALARS,), entries S_*
    n_modes: int  # N
    n_wake: int  # Nw
    i_v: int  # first modal velocity, N
    i_z: int  # absorber displacement, 2N (its velocity at i_z + 1)
    i_q: int  # first wake variable, 2N + 2
    i_p: int  # first wake momentum, 2N + 2 + Nw


def state_offsets(n_modes: int, n_wake: int) -> tuple[int, int, int, int]:
    """Start of the modal velocities, absorber, wake variables and wake momenta.

    The one definition of the state layout (module docstring); ``Assembled``'s
    slices and ``KernelModel``'s offsets both come from here.
    """
    i_v = n_modes
    i_z = 2 * n_modes
    i_q = i_z + 2
    return i_v, i_z, i_q, i_q + n_wake


def kernel_model(modal, P, L, D1, wq, sc) -> KernelModel:
    """A ``KernelModel`` of these arrays (``N = modal.shape[1]``, ``Nw = P.shape[0]``)."""
    N, Nw = modal.shape[1], P.shape[0]
    i_v, i_z, i_q, i_p = state_offsets(N, Nw)
    return KernelModel(modal, P, L, D1, wq, sc, N, Nw, i_v, i_z, i_q, i_p)


@dataclass(frozen=True)
class Assembled:
    """Arrays of one discretised system (read-only by convention).

    Attributes
    ----------
    modal : ndarray, shape (5, N)
        Rows: ``Omega_n**2``, linear modal damping ``mu Omega_n**2``,
        ``phi_n(xi_tmd)``, ``phi_n(1/2)``, ``(n pi)**2``.
    P : ndarray, shape (Nw, N)
        Beam acceleration at wake variable j: ``eta_tt_j = P[j] @ y''``.
    L : ndarray, shape (N, Nw)
        Lift projection: modal force ``int q phi_n = L[n] @ q``.
    D1 : ndarray, shape (M, N)
        Mode slopes at the ``M = 2N + 1`` midpoint quadrature nodes, which
        integrate the cubic axial-force terms exactly.
    wq : ndarray, shape (M,)
        Quadrature weights.
    scalars : ndarray, shape (12,)
        See the ``S_*`` indices.
    """

    params: SystemParams
    modal: np.ndarray
    P: np.ndarray
    L: np.ndarray
    D1: np.ndarray
    wq: np.ndarray
    scalars: np.ndarray

    @property
    def n_modes(self) -> int:
        return self.modal.shape[1]

    @property
    def n_wake(self) -> int:
        return self.P.shape[0]

    @property
    def n_state(self) -> int:
        return 2 * self.n_modes + 2 + 2 * self.n_wake

    # Slices into the state vector.
    @property
    def sl_y(self) -> slice:
        return slice(0, self.n_modes)

    @property
    def sl_v(self) -> slice:
        return slice(self.kernel.i_v, self.kernel.i_z)

    @property
    def i_z(self) -> int:
        return self.kernel.i_z

    @property
    def sl_q(self) -> slice:
        return slice(self.kernel.i_q, self.kernel.i_p)

    @property
    def sl_qd(self) -> slice:
        return slice(self.kernel.i_p, self.n_state)

    @cached_property
    def kernel(self) -> KernelModel:
        """The kernels' view of this system (``KernelModel``).

        Every array C-contiguous: numba compiles a kernel once per layout of
        its arguments, and ``L`` (``phi_w.T / Nw``) is Fortran-ordered for a
        distributed wake but both-contiguous, typed C, for the uniform one, so
        every kernel compiled twice in one job (the fingerprint's uniform-wake
        scenario). The same numbers, read in the same order: bit for bit the
        same arithmetic, and the lift loop (``L[n, j]`` over ``j``) now runs
        along memory.
        """
        L = np.ascontiguousarray(self.L)
        return kernel_model(self.modal, self.P, L, self.D1, self.wq, self.scalars)


def assemble(params: SystemParams) -> Assembled:
    """Build the modal arrays of ``params``."""
    N = params.n_modes
    n = np.arange(1, N + 1, dtype=float)
    kn2 = (np.pi * n) ** 2
    omega_sq = kn2**2
    modal = np.empty((5, N))
    modal[M_OMEGA_SQ] = omega_sq
    modal[M_LIN_DAMP] = params.mu * omega_sq
    modal[M_PHI_TMD] = mode_shapes(N, np.array([params.xi_tmd]))[0]
    modal[M_PHI_MID] = mode_shapes(N, np.array([0.5]))[0]
    modal[M_KN2] = kn2

    if params.wake == "uniform":
        # One wake variable, Galerkin-projected on the constant: it sees the
        # span-averaged acceleration and loads every mode by int(phi_n).
        mean_phi = np.sqrt(2.0) * (1.0 - np.cos(np.pi * n)) / (np.pi * n)
        P = mean_phi[None, :].copy()
        L = mean_phi[:, None].copy()
    else:
        xw = wake_points(params)
        phi_w = mode_shapes(N, xw)  # (Nw, N)
        P = phi_w
        L = phi_w.T / len(xw)  # midpoint rule on equal cells

    M = 2 * N + 1
    xq = (np.arange(M) + 0.5) / M
    D1 = mode_slopes(N, xq)
    wq = np.full(M, 1.0 / M)

    scalars = np.zeros(N_SCALARS)
    scalars[S_INV_MASS] = 1.0 / (1.0 + params.m_a)
    scalars[S_R] = params.r
    scalars[S_GAMMA] = params.gamma_value
    scalars[S_BETA] = params.beta
    scalars[S_K] = params.k
    scalars[S_NL] = NL_CODES[params.nonlinearity]
    scalars[S_TMD] = 1.0 if params.absorber == "tmd" else 0.0
    scalars[S_DELTA_W] = params.delta_w
    scalars[S_LAM] = params.lam
    scalars[S_CD] = params.c_D
    scalars[S_CL] = params.c_L
    scalars[S_W0] = params.Omega_0s
    return Assembled(params, modal, P, L, D1, wq, scalars)


def midspan_displacement(asm: Assembled, states: np.ndarray) -> np.ndarray:
    """``eta(1/2)`` of one state ``(n,)`` or many ``(..., n)``."""
    return states[..., asm.sl_y] @ asm.modal[M_PHI_MID]


def wake_rate(asm: Assembled, states: np.ndarray) -> np.ndarray:
    """``q_j' = p_j + delta_w eta_t(xi_j)``, shape ``(..., Nw)``."""
    v = states[..., asm.sl_v]
    return states[..., asm.sl_qd] + asm.params.delta_w * (v @ asm.P.T)


def stroke(asm: Assembled, states: np.ndarray) -> np.ndarray:
    """Absorber stroke ``zeta - eta(xi_tmd)`` (zero without absorber)."""
    if asm.params.absorber == "none":
        return np.zeros(states.shape[:-1])
    return states[..., asm.i_z] - states[..., asm.sl_y] @ asm.modal[M_PHI_TMD]


def mechanical_energy(asm: Assembled, state: np.ndarray) -> float:
    """Kinetic + elastic (+ nonlinear axial) energy of beam and absorber.

    Conserved by the undamped, unforced system (``mu = gamma = c = c_D = 0``,
    no lift), for both the local and the stretching nonlinearity:

    - local: ``V_nl = r/8 int eta_x**4``;
    - stretching: ``V_nl = r/8 (int eta_x**2)**2``.
    """
    p = asm.params
    y, v = state[asm.sl_y], state[asm.sl_v]
    m = 1.0 + p.m_a
    e = 0.5 * m * v @ v + 0.5 * asm.modal[M_OMEGA_SQ] @ (y * y)
    if p.nonlinearity == "local":
        ex = asm.D1 @ y
        e += p.r / 8.0 * asm.wq @ ex**4
    elif p.nonlinearity == "stretching":
        s = asm.modal[M_KN2] @ (y * y)
        e += p.r / 8.0 * s * s
    if p.absorber == "tmd":
        z, zd = state[asm.i_z], state[asm.i_z + 1]
        e += 0.5 * p.beta * zd * zd + 0.5 * p.k * (z - asm.modal[M_PHI_TMD] @ y) ** 2
    return float(e)
