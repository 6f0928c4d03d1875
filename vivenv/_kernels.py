"""Compiled kernels: right-hand side and the exponential (Lawson) RK4 step.

Contract (stricter than the public API, which validates first): arrays are
C-contiguous float64 of the shapes documented in ``model.Assembled``; the
state vector is updated in place; nothing here allocates per sub-step.

Integrator. Each beam mode's linear 2x2 block
``[[0, 1], [-(Omega_n**2 + s_n) / m, -(mu Omega_n**2 + g_n) / m]]`` is
integrated exactly (integrating factor), where ``s_n`` and ``g_n`` are the
nonlinear axial stiffness and damping frozen at the start of each sub-step.
Within one sub-step that is an exact rewriting of the ODE, so the scheme is
classical RK4 on the transformed variable (order 4) while neither the
Kelvin-Voigt damping (~ n**4) nor the large-amplitude axial stiffness
(~ n**2 eta_x**2) limits the step. Everything else is explicit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .model import (
    M_KN2,
    M_LIN_DAMP,
    M_OMEGA_SQ,
    M_PHI_MID,
    M_PHI_TMD,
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
    S_TMD,
    S_W0,
)

# Statistics accumulated by ``advance`` (indices into its ``stats`` output).
ST_MEAN_ETA2, ST_MAX_ETA, ST_MEAN_POWER, ST_MAX_STROKE, ST_MEAN_FORCE_POWER = range(5)
N_STATS = 5
# Below this |theta h| the hyperbolic 2x2 exponential uses its series.
_SERIES_TOL = 1.0e-4


@njit(cache=True)
def expm2(a11, a12, a21, a22, h, out, n):
    """Write ``exp(h A)`` of the 2x2 matrix ``A`` into ``out[0:4, n]``.

    Closed form; stable for strongly overdamped blocks, whose fast
    eigenvalue underflows instead of overflowing.
    """
    t = 0.5 * (a11 + a22)
    det = a11 * a22 - a12 * a21
    disc = t * t - det
    if disc < 0.0:
        w = math.sqrt(-disc)
        et = math.exp(t * h)
        cs = et * math.cos(w * h)
        sn = et * math.sin(w * h) / w
        out[0, n] = cs + sn * (a11 - t)
        out[1, n] = sn * a12
        out[2, n] = sn * a21
        out[3, n] = cs + sn * (a22 - t)
        return
    th = math.sqrt(disc)
    if th * h < _SERIES_TOL:
        et = math.exp(t * h)
        x2 = (th * h) ** 2
        cs = et * (1.0 + x2 / 2.0)
        sn = et * h * (1.0 + x2 / 6.0)
        out[0, n] = cs + sn * (a11 - t)
        out[1, n] = sn * a12
        out[2, n] = sn * a21
        out[3, n] = cs + sn * (a22 - t)
        return
    # Real eigenvalues: sa has the larger magnitude, sb = det / sa is exact.
    sa = t + th if t >= 0.0 else t - th
    sb = det / sa
    ea = math.exp(sa * h)
    eb = math.exp(sb * h)
    inv = 1.0 / (sa - sb)
    out[0, n] = (ea * (a11 - sb) - eb * (a11 - sa)) * inv
    out[1, n] = (ea - eb) * a12 * inv
    out[2, n] = (ea - eb) * a21 * inv
    out[3, n] = (ea * (a22 - sb) - eb * (a22 - sa)) * inv


@njit(cache=True)
def frozen_axial(x, modal, D1, wq, sc, N, s_add, g_add):
    """Diagonal estimate of the nonlinear axial stiffness / damping at ``x``.

    local: ``3 r/2 eta_x**2`` and ``gamma eta_x**2`` seen by mode n as
    ``(n pi)**2 int eta_x**2`` (the diagonal of the linearisation for large
    n); stretching: ``r/2 (n pi)**2 int eta_x**2`` (exact diagonal part).
    """
    nl = int(sc[S_NL])
    if nl == 0:
        for n in range(N):
            s_add[n] = 0.0
            g_add[n] = 0.0
        return
    S = 0.0
    for n in range(N):
        S += modal[M_KN2, n] * x[n] * x[n]
    if nl == 1:
        ks, kg = 1.5 * sc[S_R] * S, sc[S_GAMMA] * S
    else:
        ks, kg = 0.5 * sc[S_R] * S, 0.0
    for n in range(N):
        s_add[n] = ks * modal[M_KN2, n]
        g_add[n] = kg * modal[M_KN2, n]


@njit(cache=True)
def block_exponentials(modal, inv_m, s_add, g_add, h, E, Eh, N):
    """``exp(h A_n)`` and ``exp(h/2 A_n)`` of every mode's linear block."""
    for n in range(N):
        a21 = -(modal[M_OMEGA_SQ, n] + s_add[n]) * inv_m
        a22 = -(modal[M_LIN_DAMP, n] + g_add[n]) * inv_m
        expm2(0.0, 1.0, a21, a22, h, E, n)
        expm2(0.0, 1.0, a21, a22, 0.5 * h, Eh, n)


@njit(cache=True)
def explicit_rhs(x, dx, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, s_add, g_add, acc, work):
    """The part of ``x'`` not carried by the exact linear blocks.

    ``dx[0:N]`` is zero (carried by the blocks); ``dx[N:2N]`` is the modal
    force over the inertia plus the frozen axial terms; the absorber and
    wake entries are their full derivatives (of ``q`` and of the wake
    momentum ``p = q' - delta_w eta_t``). ``acc`` receives the full modal
    accelerations ``y''``.
    ``work`` needs ``max(M, N)`` entries.
    """
    inv_m = sc[S_INV_MASS]
    zi = 2 * N
    qi = 2 * N + 2
    # Beam kinematics at the absorber.
    eta_d = 0.0
    etad_d = 0.0
    for n in range(N):
        eta_d += modal[M_PHI_TMD, n] * x[n]
        etad_d += modal[M_PHI_TMD, n] * x[N + n]
    R = 0.0
    if sc[S_TMD] > 0.0:
        R = c * (x[zi + 1] - etad_d) + sc[S_K] * (x[zi] - eta_d)
        dx[zi] = x[zi + 1]
        dx[zi + 1] = (Fa - R) / sc[S_BETA]
        point = R - Fa  # +F_a on the mass, -F_a on the beam
    else:
        dx[zi] = 0.0
        dx[zi + 1] = 0.0
        point = 0.0
    fluid = sc[S_CD] * u
    lift = sc[S_CL] * u * u
    nl = int(sc[S_NL])
    for n in range(N):
        f = -fluid * x[N + n] + point * modal[M_PHI_TMD, n]
        s = 0.0
        for j in range(Nw):
            s += L[n, j] * x[qi + j]
        f += lift * s
        work[n] = f
    if nl == 1:
        M = D1.shape[0]
        r2 = 0.5 * sc[S_R]
        gam = sc[S_GAMMA]
        for i in range(M):
            ex = 0.0
            ext = 0.0
            for n in range(N):
                ex += D1[i, n] * x[n]
                ext += D1[i, n] * x[N + n]
            b = wq[i] * ex * ex * (r2 * ex + gam * ext)
            for n in range(N):
                work[n] -= D1[i, n] * b
    elif nl == 2:
        S = 0.0
        St = 0.0
        for n in range(N):
            S += modal[M_KN2, n] * x[n] * x[n]
            St += modal[M_KN2, n] * x[n] * x[N + n]
        coef = 0.5 * sc[S_R] * S + sc[S_GAMMA] * St
        for n in range(N):
            work[n] -= coef * modal[M_KN2, n] * x[n]
    for n in range(N):
        fn = work[n] * inv_m
        dx[n] = 0.0
        # The frozen axial terms sit in the exact block with a minus sign, so
        # the explicit part hands them back: f(x) - A x.
        dx[N + n] = fn + (s_add[n] * x[n] + g_add[n] * x[N + n]) * inv_m
        acc[n] = fn - (modal[M_OMEGA_SQ, n] * x[n] + modal[M_LIN_DAMP, n] * x[N + n]) * inv_m
    # Wake: van der Pol oscillators with acceleration coupling, integrated in
    # the momentum p_j = q_j' - delta_w eta_t(xi_j). Then
    #   q_j' = p_j + delta_w eta_t(xi_j),  p_j' = -lam Ws (q_j**2 - 1) q_j' - Ws**2 q_j,
    # which needs beam velocities only: feeding the stiff modal accelerations
    # (~ Omega_n**2 y_n at the stage values) into an explicit equation would
    # cost the scheme its accuracy.
    Ws = sc[S_W0] * u
    wdamp = sc[S_LAM] * Ws
    dw = sc[S_DELTA_W]
    for j in range(Nw):
        q = x[qi + j]
        vj = 0.0
        for n in range(N):
            vj += P[j, n] * x[N + n]
        qd = x[qi + Nw + j] + dw * vj
        dx[qi + j] = qd
        dx[qi + Nw + j] = -wdamp * (q * q - 1.0) * qd - Ws * Ws * q


@njit(cache=True)
def apply_blocks(E, src, dst, N, n_state):
    """``dst = blockdiag(E) @ src`` (identity outside the beam modes)."""
    for n in range(N):
        y = src[n]
        v = src[N + n]
        dst[n] = E[0, n] * y + E[1, n] * v
        dst[N + n] = E[2, n] * y + E[3, n] * v
    for i in range(2 * N, n_state):
        dst[i] = src[i]


@njit(cache=True)
def lawson_step(x, h, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, ws):
    """One Lawson RK4 step of size ``h``, in place. ``ws``: workspace rows."""
    ns = x.shape[0]
    k1, k2, k3, k4, tmp, tmp2 = ws[0], ws[1], ws[2], ws[3], ws[4], ws[5]
    acc, work, s_add, g_add = ws[6], ws[7], ws[8], ws[9]
    E = ws[10:14]
    Eh = ws[14:18]
    frozen_axial(x, modal, D1, wq, sc, N, s_add, g_add)
    block_exponentials(modal, sc[S_INV_MASS], s_add, g_add, h, E, Eh, N)
    explicit_rhs(x, k1, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, s_add, g_add, acc, work)
    for i in range(ns):
        tmp[i] = x[i] + 0.5 * h * k1[i]
    apply_blocks(Eh, tmp, tmp2, N, ns)  # a = Eh (x + h/2 k1)
    explicit_rhs(tmp2, k2, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, s_add, g_add, acc, work)
    apply_blocks(Eh, x, tmp, N, ns)  # tmp = Eh x (reused below)
    for i in range(ns):
        tmp2[i] = tmp[i] + 0.5 * h * k2[i]
    explicit_rhs(tmp2, k3, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, s_add, g_add, acc, work)
    # c-stage: E x + h Eh k3 = Eh (Eh x + h k3)
    for i in range(ns):
        tmp2[i] = tmp[i] + h * k3[i]
    apply_blocks(Eh, tmp2, k4, N, ns)
    for i in range(ns):
        tmp2[i] = k4[i]
    explicit_rhs(tmp2, k4, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, s_add, g_add, acc, work)
    # x_new = E x + h/6 (E k1 + 2 Eh (k2 + k3) + k4) = Eh (Eh (x + h/6 k1) + h/3 (k2 + k3)) + h/6 k4
    for i in range(ns):
        tmp[i] = x[i] + h / 6.0 * k1[i]
    apply_blocks(Eh, tmp, tmp2, N, ns)
    for i in range(ns):
        tmp2[i] += h / 3.0 * (k2[i] + k3[i])
    apply_blocks(Eh, tmp2, x, N, ns)
    for i in range(ns):
        x[i] += h / 6.0 * k4[i]


def workspace(n_state: int, n_modes: int, n_quad: int) -> np.ndarray:
    """Scratch rows for ``lawson_step``: 18 rows of ``max(n_state, n_quad)``."""
    return np.zeros((18, max(n_state, n_quad, n_modes)))


@njit(cache=True)
def advance(x, n_sub, h, modal, P, L, D1, wq, sc, u, c, Fa, ws, stats, rec, rec_every):
    """Advance ``x`` by ``n_sub`` steps of ``h`` with controls held.

    Accumulates into ``stats`` (see ``ST_*``; means over the sub-step ends)
    and, if ``rec_every > 0``, writes ``x`` into ``rec[k]`` after every
    ``rec_every``-th sub-step. Returns 0, or the 1-based index of the
    sub-step after which the state stopped being finite.
    """
    N = modal.shape[1]
    Nw = P.shape[0]
    ns = x.shape[0]
    zi = 2 * N
    for i in range(N_STATS):
        stats[i] = 0.0
    tmd = sc[S_TMD] > 0.0
    k = 0
    for step in range(n_sub):
        lawson_step(x, h, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, ws)
        ok = True
        for i in range(ns):
            if not math.isfinite(x[i]):
                ok = False
                break
        if not ok:
            return step + 1
        eta = 0.0
        for n in range(N):
            eta += modal[M_PHI_MID, n] * x[n]
        stats[ST_MEAN_ETA2] += eta * eta
        if abs(eta) > stats[ST_MAX_ETA]:
            stats[ST_MAX_ETA] = abs(eta)
        if tmd:
            eta_d = 0.0
            etad_d = 0.0
            for n in range(N):
                eta_d += modal[M_PHI_TMD, n] * x[n]
                etad_d += modal[M_PHI_TMD, n] * x[N + n]
            rel_v = x[zi + 1] - etad_d
            stats[ST_MEAN_POWER] += c * rel_v * rel_v
            stats[ST_MEAN_FORCE_POWER] += Fa * rel_v
            st = abs(x[zi] - eta_d)
            if st > stats[ST_MAX_STROKE]:
                stats[ST_MAX_STROKE] = st
        if rec_every > 0 and (step + 1) % rec_every == 0:
            for i in range(ns):
                rec[k, i] = x[i]
            k += 1
    if n_sub > 0:
        stats[ST_MEAN_ETA2] /= n_sub
        stats[ST_MEAN_POWER] /= n_sub
        stats[ST_MEAN_FORCE_POWER] /= n_sub
    return 0


@njit(cache=True)
def advance_batch(X, n_sub, h, modal, P, L, D1, wq, sc, u, c, Fa, ws, stats, status):
    """``advance`` for every row of ``X`` with per-row ``u``, ``c``, ``Fa``.

    A row that diverged keeps its status and is left as it was at failure;
    the other rows go on.
    """
    dummy = np.zeros((1, 1))
    for b in range(X.shape[0]):
        status[b] = advance(
            X[b], n_sub, h, modal, P, L, D1, wq, sc, u[b], c[b], Fa[b], ws, stats[b], dummy, 0
        )


@njit(cache=True)
def full_rhs(x, dx, modal, P, L, D1, wq, sc, u, c, Fa, ws):
    """The complete ``x' = f(x)`` (for ``solve_ivp`` and tests)."""
    N = modal.shape[1]
    Nw = P.shape[0]
    acc, work, s_add, g_add = ws[6], ws[7], ws[8], ws[9]
    for n in range(N):
        s_add[n] = 0.0
        g_add[n] = 0.0
    explicit_rhs(x, dx, modal, P, L, D1, wq, sc, N, Nw, u, c, Fa, s_add, g_add, acc, work)
    for n in range(N):
        dx[n] = x[N + n]
        dx[N + n] = acc[n]
