"""The twin's arithmetic: the beam-wake-absorber step of ``physics.kernels`` as pure JAX.

Everything here is a pure function of arrays (``TwinModel``, a pytree) and a
static ``StepSpec``; nothing is held in objects, so ``jit``, ``vmap`` (over
copies and flow speeds) and reverse-mode ``grad`` apply to all of it.

The arithmetic is that of the numba kernels, which stay the reference
(``tests/test_diff_parity.py`` holds the twin to them): ETDRK4 (Cox &
Matthews) on each beam mode's 2x2 block with the axial stiffness and damping
frozen at a quantised level of ``S = sum (n pi)**2 y_n**2``, classical RK4
weights on the absorber and wake states (``A = 0`` there), the same
sub-steps per control interval, the same midspan observable.

Discrete choices, made as the numba step makes them, and differentiated on
the branch taken (``docs/design.md``, "The differentiable twin"):

- the frozen level ``round(S / S_tol)`` is computed from the state and held
  under ``stop_gradient``: the block coefficients are a constant of the
  sub-step (the numba step caches them per level; the twin reads them from a
  table of every level, made once with the same functions);
- the Taylor-or-recursion choice of the phi-functions (``|z| < 0.2``) and the
  split of nearly equal eigenvalues are branches of those constant
  coefficients;
- the action is clipped to [-1, 1] (``jnp.clip``: gradient 1 inside, 0 on a
  clipped side) before the damping map.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..physics.model import (
    M_KN2,
    M_LIN_DAMP,
    M_OMEGA_SQ,
    M_PHI_MID,
    M_PHI_TMD,
    NL_CODES,
    S_BETA,
    S_CD,
    S_CL,
    S_DELTA_W,
    S_GAMMA,
    S_INV_MASS,
    S_K,
    S_LAM,
    S_NL,
    S_R,
    S_W0,
    assemble,
    state_offsets,
)

# The numba kernels' constants, restated (the twin imports no kernel internals;
# tests/test_diff_parity.py checks they are equal to physics.kernels').
SERIES_TOL = 0.2
DEGENERATE_SPLIT = 1.0e-4
REFRESH_MARGIN = 0.25
SERIES_TERMS = 12
#: Rows of the ETDRK4 functions, as ``kernels.ETD_*``.
ETD_E, ETD_EH, ETD_QH, ETD_F1, ETD_F2, ETD_F3 = range(6)
_ETD_SCALAR = (1.0, 1.0, 0.5, 1.0 / 6.0, 1.0 / 6.0, 1.0 / 6.0)


class TwinModel(NamedTuple):
    """The arrays of one system and step size as JAX arrays (a pytree).

    ``modal`` (5, N), ``P`` (Nw, N), ``L`` (N, Nw), ``D1`` (M, N), ``wq`` (M,),
    ``sc`` (12,): the fields of ``physics.model.KernelModel``. ``G`` (M + Nw + 2,
    N) stacks ``D1``, ``P`` and the mode shapes at the absorber and midspan,
    ``H`` (N, M + Nw) is ``[D1.T, L]``: each right-hand side is two products.
    ``blocks`` (LEVELS, 2, N), ``coef`` (LEVELS, 6, 2, N) and ``frozen`` (LEVELS,
    2, N): the beam blocks, their ETDRK4 coefficients and the frozen axial
    stiffness / damping of every level of the frozen measure (the numba step's
    block cache, made once for all levels).
    """

    modal: jax.Array
    P: jax.Array
    L: jax.Array
    D1: jax.Array
    wq: jax.Array
    sc: jax.Array
    G: jax.Array
    H: jax.Array
    blocks: jax.Array
    coef: jax.Array
    frozen: jax.Array


#: Levels of the frozen axial measure tabulated (``S`` up to ``LEVELS * S_tol``: 7.1
#: for the default system, an amplitude of the order of the span); a state past the
#: table counts as diverged (``Interval.finite``).
LEVELS = 4096


class StepSpec(NamedTuple):
    """The static settings of one control interval (hashable: a ``jit`` static argument).

    ``nl``: nonlinearity code (``model.NL_CODES``); ``tmd``: an absorber;
    ``n_sub`` integration steps of ``dt`` per interval; the damping map
    ``c_min``, ``c_max``, ``log_map`` (``envs.actions.damping_of_action``);
    ``S_tol``: the frozen level's quantum (``kernels.refresh_tolerance``).
    """

    n_modes: int
    n_wake: int
    nl: int
    tmd: bool
    n_sub: int
    dt: float
    c_min: float
    c_max: float
    log_map: bool
    S_tol: float


@functools.lru_cache(maxsize=16)
def twin_model(params, spec: StepSpec) -> TwinModel:
    """The ``TwinModel`` of ``params`` (a ``SystemParams``) for the step of ``spec``.

    Cached per ``(params, spec)``: the level table is made once per system and step.
    """
    asm = assemble(params)
    modal, P, L, D1, wq, sc = (jnp.asarray(a, dtype=jnp.float64) for a in
                               (asm.modal, asm.P, asm.L, asm.D1, asm.wq, asm.scalars))  # fmt: skip
    G = jnp.concatenate([D1, P, modal[M_PHI_TMD][None], modal[M_PHI_MID][None]])
    H = jnp.concatenate([D1.T, L], axis=1)
    blocks, coef, frozen = _level_table(modal, sc, spec)
    return TwinModel(modal, P, L, D1, wq, sc, G, H, blocks, coef, frozen)


def refresh_tolerance(params, h: float) -> float:
    """``kernels.refresh_tolerance`` in Python: the largest drift of ``S`` kept frozen."""
    asm = assemble(params)
    sc = asm.scalars
    nl = int(sc[S_NL])
    a_s = 1.5 * sc[S_R] if nl == 1 else 0.5 * sc[S_R]
    a_g = sc[S_GAMMA] if nl == 1 else 0.0
    top = asm.modal[M_KN2, asm.n_modes - 1] * sc[S_INV_MASS]
    tol = 1.0e300
    if a_s * top > 0.0:
        tol = min(tol, REFRESH_MARGIN / (a_s * top * h * h))
    if a_g * top > 0.0:
        tol = min(tol, REFRESH_MARGIN / (a_g * top * h))
    return float(tol)


def step_spec(cfg) -> StepSpec:
    """The ``StepSpec`` of an env's ``EnvConfig`` (semi-active, viscous damper)."""
    p = cfg.params
    return StepSpec(
        n_modes=p.n_modes,
        n_wake=1 if p.wake == "uniform" else p.n_wake,
        nl=NL_CODES[p.nonlinearity],
        tmd=p.absorber == "tmd",
        n_sub=int(cfg.n_sub),
        dt=float(cfg.dt),
        c_min=float(cfg.c_min),
        c_max=float(cfg.c_max),
        log_map=cfg.damping_map == "log",
        S_tol=refresh_tolerance(p, float(cfg.dt)),
    )


# ------------------------------------------------------------ ETDRK4 blocks
def _phis(z, xp=jnp):
    """``(phi_0 .. phi_3)(z)`` of complex ``z`` (``kernels.phis``: series below 0.2).

    ``xp``: ``jax.numpy`` or ``numpy`` (the level table is made in numpy, once).
    """
    small = xp.abs(z) < SERIES_TOL
    term = xp.ones_like(z)
    p0 = p1 = p2 = p3 = xp.zeros_like(z)
    for j in range(SERIES_TERMS):
        p0 = p0 + term
        p1 = p1 + term / (j + 1)
        p2 = p2 + term / ((j + 1) * (j + 2))
        p3 = p3 + term / ((j + 1) * (j + 2) * (j + 3))
        term = term * z / (j + 1.0)
    zs = xp.where(small, 1.0 + 0j, z)  # keeps the unused branch finite
    d0 = xp.exp(zs)
    d1 = (d0 - 1.0) / zs
    d2 = (d1 - 1.0) / zs
    d3 = (d2 - 0.5) / zs
    return tuple(xp.where(small, s, d) for s, d in ((p0, d0), (p1, d1), (p2, d2), (p3, d3)))


def _etd_values(lam, h, xp=jnp):
    """The six scalar ETDRK4 functions of ``h lam`` (order of ``ETD_*``)."""
    e0, f1, f2, f3 = _phis(h * lam, xp)
    eh, q1, _, _ = _phis(0.5 * h * lam, xp)
    return (e0, eh, 0.5 * h * q1, h * (f1 - 3.0 * f2 + 4.0 * f3), h * (f2 - 2.0 * f3),
            h * (-f2 + 4.0 * f3))  # fmt: skip


def etd_coefficients(a21, a22, h, xp=jnp):
    """``(c0, c1)`` per function and mode, shape (6, 2, ...): ``f_i(hA) = c0 I + c1 A``.

    The block is ``[[0, 1], [a21, a22]]`` per mode (``kernels.etd_block``).
    """
    t = 0.5 * a22
    disc = (t * t + a21).astype(xp.complex128)
    root = xp.sqrt(disc)
    l1, l2 = t + root, t - root
    degenerate = xp.abs(l1 - l2) * h < DEGENERATE_SPLIT
    d = DEGENERATE_SPLIT / h
    l1 = xp.where(degenerate, t + d + 0j, l1)
    l2 = xp.where(degenerate, t - d + 0j, l2)
    v1 = _etd_values(l1, h, xp)
    v2 = _etd_values(l2, h, xp)
    pair = (disc.real < 0.0) & ~degenerate  # complex-conjugate pair: f(l2) = conj f(l1)
    inv = 1.0 / (l1 - l2)
    out = []
    for a, b in zip(v1, v2, strict=True):
        b = xp.where(pair, xp.conj(a), b)
        out.append(xp.stack([((l1 * b - l2 * a) * inv).real, ((a - b) * inv).real]))
    return xp.stack(out)


def _level_table(modal, sc, spec: StepSpec):
    """Blocks, coefficients and frozen terms of every level (``kernels.prepare_blocks``).

    Made in numpy (the same functions as the twin's, ``xp=numpy``): no compile.
    """
    modal, sc = np.asarray(modal), np.asarray(sc)
    S_f = (np.arange(LEVELS, dtype=np.float64) * spec.S_tol)[:, None]
    if spec.nl == 1:
        ks, kg = 1.5 * sc[S_R] * S_f, sc[S_GAMMA] * S_f
    elif spec.nl == 2:
        ks, kg = 0.5 * sc[S_R] * S_f, 0.0 * S_f
    else:
        ks, kg = 0.0 * S_f, 0.0 * S_f
    s_add, g_add = ks * modal[M_KN2], kg * modal[M_KN2]
    inv_m = sc[S_INV_MASS]
    a21 = -(modal[M_OMEGA_SQ] + s_add) * inv_m
    a22 = -(modal[M_LIN_DAMP] + g_add) * inv_m
    with np.errstate(all="ignore"):  # the unused branch of a where
        coef = etd_coefficients(a21, a22, spec.dt, np)
    return (jnp.asarray(np.stack([a21, a22], 1)), jnp.asarray(np.moveaxis(coef, 2, 0)),
            jnp.asarray(np.stack([s_add, g_add], 1)))  # fmt: skip


def level_of(tm: TwinModel, spec: StepSpec, x):
    """The frozen level ``round(S / S_tol)`` of ``x`` (an integer, no gradient)."""
    if spec.nl == 0:
        return jnp.zeros((), dtype=jnp.int32)
    y = jax.lax.stop_gradient(x[: spec.n_modes])
    S = jnp.sum(tm.modal[M_KN2] * y * y)
    return jnp.floor(S / spec.S_tol + 0.5).astype(jnp.int32)


# ------------------------------------------------------------ right-hand side
def explicit_rhs(tm: TwinModel, spec: StepSpec, x, u, c, Fa, s_add, g_add):
    """The part of ``x'`` not carried by the exact blocks, and the modal accelerations.

    ``kernels.explicit_rhs`` of one state ``x`` (n_state,): returns ``(dx, acc)``.
    The products with ``D1``, ``P``, ``L`` and the mode shapes are the two of
    ``G`` and ``H`` (the same sums in another order).
    """
    modal, sc = tm.modal, tm.sc
    N, Nw = spec.n_modes, spec.n_wake
    M = tm.D1.shape[0]
    _, i_z, i_q, i_p = state_offsets(N, Nw)
    y, v = x[:N], x[N : 2 * N]
    q, p = x[i_q:i_p], x[i_p:]
    inv_m = sc[S_INV_MASS]
    gy = tm.G @ jnp.stack([y, v], axis=1)  # (M + Nw + 2, 2)
    eta_d, etad_d = gy[M + Nw, 0], gy[M + Nw, 1]
    if spec.tmd:
        R = c * (x[i_z + 1] - etad_d) + sc[S_K] * (x[i_z] - eta_d)
        dz = jnp.stack([x[i_z + 1], (Fa - R) / sc[S_BETA]])
        point = R - Fa
    else:
        dz = jnp.zeros(2)
        point = 0.0
    lift = sc[S_CL] * u * u * q
    if spec.nl == 1:
        ex, ext = gy[:M, 0], gy[:M, 1]
        b = tm.wq * ex * ex * (0.5 * sc[S_R] * ex + sc[S_GAMMA] * ext)
        proj = tm.H @ jnp.concatenate([-b, lift])
    else:
        proj = tm.L @ lift
    f = -sc[S_CD] * u * v + point * modal[M_PHI_TMD] + proj
    if spec.nl == 2:
        S = modal[M_KN2] @ (y * y)
        St = modal[M_KN2] @ (y * v)
        f = f - (0.5 * sc[S_R] * S + sc[S_GAMMA] * St) * modal[M_KN2] * y
    fn = f * inv_m
    dv = fn + (s_add * y + g_add * v) * inv_m
    acc = fn - (modal[M_OMEGA_SQ] * y + modal[M_LIN_DAMP] * v) * inv_m
    Ws = sc[S_W0] * u
    qd = p + sc[S_DELTA_W] * gy[M : M + Nw, 1]
    dp = -sc[S_LAM] * Ws * (q * q - 1.0) * qd - Ws * Ws * q
    return jnp.concatenate([jnp.zeros(N), dv, dz, qd, dp]), acc


def _apply(i, A, C, h, src, N):
    """``f_i(hA) src``: the beam blocks by their coefficients, the rest by ``f_i(0)``."""
    c0, c1 = C[i, 0], C[i, 1]
    y, v = src[:N], src[N : 2 * N]
    ry = c0 * y + c1 * v
    rv = c0 * v + c1 * (A[0] * y + A[1] * v)
    s = _ETD_SCALAR[i] * (h if i >= ETD_QH else 1.0)
    return jnp.concatenate([ry, rv, s * src[2 * N :]])


def etd_step(tm: TwinModel, spec: StepSpec, x, u, c, Fa):
    """One ETDRK4 step of ``dt`` from ``x`` (``kernels.prepare_blocks`` + ``etd_step``).

    Returns ``(x_new, in_table)``: ``in_table`` is False past the tabulated levels.
    """
    N, h = spec.n_modes, spec.dt
    lev = level_of(tm, spec, x)
    in_table = (lev >= 0) & (lev < LEVELS)
    lev = jnp.clip(lev, 0, LEVELS - 1)
    A, C = tm.blocks[lev], tm.coef[lev]
    s_add, g_add = tm.frozen[lev, 0], tm.frozen[lev, 1]

    def rhs(z):
        return explicit_rhs(tm, spec, z, u, c, Fa, s_add, g_add)[0]

    n1 = rhs(x)
    a = _apply(ETD_EH, A, C, h, x, N) + _apply(ETD_QH, A, C, h, n1, N)
    na = rhs(a)
    b = _apply(ETD_EH, A, C, h, x, N) + _apply(ETD_QH, A, C, h, na, N)
    nb = rhs(b)
    cc = _apply(ETD_EH, A, C, h, a, N) + _apply(ETD_QH, A, C, h, 2.0 * nb - n1, N)
    nc = rhs(cc)
    x = _apply(ETD_E, A, C, h, x, N) + _apply(ETD_F1, A, C, h, n1, N)
    x = x + _apply(ETD_F2, A, C, h, 2.0 * (na + nb), N) + _apply(ETD_F3, A, C, h, nc, N)
    return x, in_table


def damping_of_action(spec: StepSpec, a):
    """``envs.actions.damping_of_action`` of the clipped action (``jnp.clip``)."""
    t = (jnp.clip(a, -1.0, 1.0) + 1.0) * 0.5
    if spec.log_map:
        return spec.c_min * jnp.exp(t * math.log(spec.c_max / spec.c_min))
    return spec.c_min + t * (spec.c_max - spec.c_min)


class Interval(NamedTuple):
    """What one control interval gives besides the new state (``row_step.step_row``)."""

    eta_mid: jax.Array  # eta(1/2) at the interval's end (info["eta_mid"])
    mean_eta2: jax.Array  # mean of eta(1/2)**2 over the sub-step ends (the reward's)
    power: jax.Array  # mean damper power c (zeta' - eta_t(xi_d))**2
    finite: jax.Array  # the state stayed finite


def interval(tm: TwinModel, spec: StepSpec, x, u, a):
    """One control interval of the semi-active env: ``(x_new, Interval)``.

    ``a`` is the env's action (clipped here), held over ``spec.n_sub`` steps.
    """
    N = spec.n_modes
    c = damping_of_action(spec, a)
    i_z = 2 * N
    m2 = jnp.zeros(())
    pw = jnp.zeros(())

    def sub_step(carry, _):
        x, m2, pw, ok = carry
        x, in_table = etd_step(tm, spec, x, u, c, 0.0)
        eta = tm.modal[M_PHI_MID] @ x[:N]
        if spec.tmd:
            rel = x[i_z + 1] - tm.modal[M_PHI_TMD] @ x[N : 2 * N]
            pw = pw + c * rel * rel
        return (x, m2 + eta * eta, pw, ok & in_table), eta

    init = (x, m2, pw, jnp.ones((), dtype=bool))
    (x, m2, pw, ok), etas = jax.lax.scan(sub_step, init, None, length=spec.n_sub, unroll=True)
    eta = etas[-1]
    finite = ok & jnp.all(jnp.isfinite(x))
    return x, Interval(eta, m2 / spec.n_sub, pw / spec.n_sub, finite)


def sensors(tm: TwinModel, spec: StepSpec, x, u, c):
    """``(eta, eta_dot, eta_ddot, stroke, stroke_rate)`` at ``x`` with the damping ``c`` held.

    ``row_step.measure_row``: ``eta_ddot`` is the exact acceleration ``f(x)``.
    """
    N = spec.n_modes
    zero = jnp.zeros(N)
    _, acc = explicit_rhs(tm, spec, x, u, c, 0.0, zero, zero)
    phi_m, phi_d = tm.modal[M_PHI_MID], tm.modal[M_PHI_TMD]
    y, v = x[:N], x[N : 2 * N]
    if spec.tmd:
        st, sr = x[2 * N] - phi_d @ y, x[2 * N + 1] - phi_d @ v
    else:
        st = sr = jnp.zeros(())
    return jnp.stack([phi_m @ y, phi_m @ v, phi_m @ acc, st, sr])


def rollout(tm: TwinModel, spec: StepSpec, x0, u, actions, checkpoint: bool = True):
    """``len(actions)`` control intervals from ``x0`` at flow speed ``u`` (``lax.scan``).

    Returns ``(x_end, Interval)`` with per-step fields of length ``n``. With
    ``checkpoint`` every interval is rematerialised in the backward pass
    (``jax.checkpoint``), so a reverse-mode gradient keeps only one state per
    control step.
    """

    def body(x, a):
        return interval(tm, spec, x, u, a)

    if checkpoint:
        body = jax.checkpoint(body)
    return jax.lax.scan(body, x0, actions)
