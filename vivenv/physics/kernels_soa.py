"""Compiled kernels in structure-of-arrays layout: many copies, one system.

The arithmetic of ``kernels.py`` (right-hand side, ETDRK4 step, block
preparation, ``advance``) for a *tile* of W copies held column-wise: a state
block is ``(n_state, W)`` and every innermost loop runs over the copies, so
the compiler vectorises across copies instead of across the short modal
sums. For each copy the operations are the same, in the same order and with
the same rounding as the row kernels (no fastmath, no FMA contraction), so a
copy advanced here is bit-for-bit the copy advanced by ``kernels.advance``
(tested, ``tests/test_soa.py``). A change to the arithmetic of one file must
be made in the other.

Tile workspace ``T`` (one per tile), shape ``(TS_ROWS, R, W)`` with
``R = tile_rows(n_state, N, M)``: rows ``TS_X`` (the state), the stage
blocks ``TS_N1 .. TS_WORK`` as in ``kernels.WS_*``, ``TS_DX`` (the full
right-hand side of a measurement), ``TS_S_ADD``, ``TS_G_ADD`` (frozen axial
terms, first N rows), ``TS_ZERO`` (2 blocks of zeros for ``full_rhs_soa``),
``TS_VEC`` (per-copy scalars: row ``V_*`` of that block is one value per
copy), ``TS_BLOCK`` (2 blocks) and ``TS_COEF`` (12 blocks), each copy's
modal blocks and ETDRK4 coefficients in the layout of ``kernels.WS_BLOCK``,
``WS_COEF`` with a trailing copy axis.

Block cache: the coefficients of a copy are a function of its frozen axial
level only (``kernels.prepare_blocks``). Each copy keeps its level in
``V_LEVEL``/``V_VALID``; when the level changes the coefficients are rebuilt
by the row code itself into that copy's row workspace ``WS[b]`` (which then
holds a valid row cache too) and transposed into the tile.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import kernels as K
from .flops import (  # noqa: F401  (re-exported: the cost model of these kernels)
    flops_per_env_step,
    flops_per_etd_step,
    flops_per_rhs,
)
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
    S_LAM,
    S_NL,
    S_R,
    S_TMD,
    S_W0,
)

# Blocks of the tile workspace.
(TS_X, TS_N1, TS_NA, TS_NB, TS_NC, TS_A, TS_B, TS_ACC, TS_WORK, TS_DX, TS_S_ADD, TS_G_ADD,
 TS_ZERO, TS_ZERO2, TS_VEC) = range(15)  # fmt: skip
TS_BLOCK = 15
TS_COEF = 17
TS_ROWS = 29
# Rows of the per-copy scalars block ``T[TS_VEC]``: the held controls, the
# per-copy status of ``advance_soa`` (0, or the 1-based failing sub-step),
# whether the copy is integrated at all (``V_LIVE``), the block cache key,
# the statistics ``kernels.ST_*`` at ``V_STATS + ST_*``, and scratch.
(V_U, V_C, V_F, V_ACT, V_STATUS, V_LIVE, V_LEVEL, V_VALID, V_ETA_D, V_ETAD_D, V_POINT,
 V_FLUID, V_LIFT, V_S, V_EX, V_EXT, V_BB, V_S2, V_ST, V_COEF2, V_WS, V_WDAMP, V_VJ,
 V_ETA, V_FINITE, V_ETA_MID, V_ETA_DOT, V_ETA_DDOT, V_ETA_T, V_ETA_DOT_T) = range(30)  # fmt: skip
V_STATS = 30
N_VEC = V_STATS + K.N_STATS
#: The absorber spring held by each copy (a variable spring; else the system's own).
V_K = N_VEC
N_VEC = V_K + 1
# ETDRK4 function values outside the beam blocks: the row kernels' own.
_ETD_SCALAR = K._ETD_SCALAR


def tile_rows(n_state: int, n_modes: int, n_quad: int) -> int:
    """Rows ``R`` of each block of a tile workspace."""
    return max(n_state, n_modes, n_quad, N_VEC)


def tile_workspace(n_tiles: int, width: int, n_state: int, n_modes: int, n_quad: int) -> np.ndarray:
    """Zeroed tile workspaces, shape ``(n_tiles, TS_ROWS, R, width)`` (module docstring)."""
    return np.zeros((n_tiles, TS_ROWS, tile_rows(n_state, n_modes, n_quad), width))


@njit(cache=True)
def explicit_rhs_soa(x, dx, m, u, c, Fa, s_add, g_add, acc, work, v, nw):
    """``kernels.explicit_rhs`` for copies ``0 .. nw-1`` of the blocks ``(R, W)``.

    ``u, c, Fa`` are per-copy rows ``(W,)``; ``v`` the per-copy scalars block,
    whose row ``V_K`` holds each copy's spring.
    """
    modal, P, L, D1, wq, sc = m.modal, m.P, m.L, m.D1, m.wq, m.sc
    N, Nw, zi, qi, pi = m.n_modes, m.n_wake, m.i_z, m.i_q, m.i_p
    inv_m = sc[S_INV_MASS]
    eta_d, etad_d, point = v[V_ETA_D], v[V_ETAD_D], v[V_POINT]
    for w in range(nw):
        eta_d[w] = 0.0
        etad_d[w] = 0.0
    for n in range(N):
        p = modal[M_PHI_TMD, n]
        xn, xv = x[n], x[N + n]
        for w in range(nw):
            eta_d[w] += p * xn[w]
            etad_d[w] += p * xv[w]
    if sc[S_TMD] > 0.0:
        kk, beta = v[V_K], sc[S_BETA]
        xz, xzd, dz, dzd = x[zi], x[zi + 1], dx[zi], dx[zi + 1]
        for w in range(nw):
            R = c[w] * (xzd[w] - etad_d[w]) + kk[w] * (xz[w] - eta_d[w])
            dz[w] = xzd[w]
            dzd[w] = (Fa[w] - R) / beta
            point[w] = R - Fa[w]
    else:
        for w in range(nw):
            dx[zi, w] = 0.0
            dx[zi + 1, w] = 0.0
            point[w] = 0.0
    fluid, lift, s = v[V_FLUID], v[V_LIFT], v[V_S]
    cd, cl = sc[S_CD], sc[S_CL]
    for w in range(nw):
        fluid[w] = cd * u[w]
        lift[w] = cl * u[w] * u[w]
    nl = int(sc[S_NL])
    for n in range(N):
        pn = modal[M_PHI_TMD, n]
        xv, wn = x[N + n], work[n]
        for w in range(nw):
            s[w] = 0.0
        for j in range(Nw):
            lj = L[n, j]
            xq = x[qi + j]
            for w in range(nw):
                s[w] += lj * xq[w]
        for w in range(nw):
            f = -fluid[w] * xv[w] + point[w] * pn
            wn[w] = f + lift[w] * s[w]
    if nl == 1:
        M = D1.shape[0]
        r2 = 0.5 * sc[S_R]
        gam = sc[S_GAMMA]
        ex, ext, bb = v[V_EX], v[V_EXT], v[V_BB]
        for i in range(M):
            for w in range(nw):
                ex[w] = 0.0
                ext[w] = 0.0
            for n in range(N):
                d = D1[i, n]
                xn, xv = x[n], x[N + n]
                for w in range(nw):
                    ex[w] += d * xn[w]
                    ext[w] += d * xv[w]
            wi = wq[i]
            for w in range(nw):
                bb[w] = wi * ex[w] * ex[w] * (r2 * ex[w] + gam * ext[w])
            for n in range(N):
                d = D1[i, n]
                wn = work[n]
                for w in range(nw):
                    wn[w] -= d * bb[w]
    elif nl == 2:
        S, St, coef = v[V_S2], v[V_ST], v[V_COEF2]
        for w in range(nw):
            S[w] = 0.0
            St[w] = 0.0
        for n in range(N):
            k2 = modal[M_KN2, n]
            xn, xv = x[n], x[N + n]
            for w in range(nw):
                S[w] += k2 * xn[w] * xn[w]
                St[w] += k2 * xn[w] * xv[w]
        hr, gam = 0.5 * sc[S_R], sc[S_GAMMA]
        for w in range(nw):
            coef[w] = hr * S[w] + gam * St[w]
        for n in range(N):
            k2 = modal[M_KN2, n]
            xn, wn = x[n], work[n]
            for w in range(nw):
                wn[w] -= coef[w] * k2 * xn[w]
    for n in range(N):
        om, ld = modal[M_OMEGA_SQ, n], modal[M_LIN_DAMP, n]
        xn, xv, wn = x[n], x[N + n], work[n]
        sa, ga, an = s_add[n], g_add[n], acc[n]
        dn, dv = dx[n], dx[N + n]
        for w in range(nw):
            fn = wn[w] * inv_m
            dn[w] = 0.0
            dv[w] = fn + (sa[w] * xn[w] + ga[w] * xv[w]) * inv_m
            an[w] = fn - (om * xn[w] + ld * xv[w]) * inv_m
    Ws, wdamp, vj = v[V_WS], v[V_WDAMP], v[V_VJ]
    w0, lam, dw = sc[S_W0], sc[S_LAM], sc[S_DELTA_W]
    for w in range(nw):
        Ws[w] = w0 * u[w]
        wdamp[w] = lam * Ws[w]
    for j in range(Nw):
        for w in range(nw):
            vj[w] = 0.0
        for n in range(N):
            pjn = P[j, n]
            xv = x[N + n]
            for w in range(nw):
                vj[w] += pjn * xv[w]
        xq, xp, dq, dp = x[qi + j], x[pi + j], dx[qi + j], dx[pi + j]
        for w in range(nw):
            q = xq[w]
            qd = xp[w] + dw * vj[w]
            dq[w] = qd
            dp[w] = -wdamp[w] * (q * q - 1.0) * qd - Ws[w] * Ws[w] * q


@njit(cache=True)
def apply_fn_soa(i, A, C, h, src, dst, N, n_state, add, nw):
    """``kernels.apply_fn`` on blocks: ``dst (+)= f_i(hA) src`` for each copy."""
    c0r, c1r = C[2 * i], C[2 * i + 1]
    a0, a1 = A[0], A[1]
    for n in range(N):
        y, vv = src[n], src[N + n]
        c0n, c1n, a0n, a1n = c0r[n], c1r[n], a0[n], a1[n]
        dy, dv = dst[n], dst[N + n]
        if add:
            for w in range(nw):
                c0, c1 = c0n[w], c1n[w]
                dy[w] += c0 * y[w] + c1 * vv[w]
                dv[w] += c0 * vv[w] + c1 * (a0n[w] * y[w] + a1n[w] * vv[w])
        else:
            for w in range(nw):
                c0, c1 = c0n[w], c1n[w]
                dy[w] = c0 * y[w] + c1 * vv[w]
                dv[w] = c0 * vv[w] + c1 * (a0n[w] * y[w] + a1n[w] * vv[w])
    s = _ETD_SCALAR[i] * (h if i >= K.ETD_QH else 1.0)
    for k in range(2 * N, n_state):
        sk, dk = src[k], dst[k]
        if add:
            for w in range(nw):
                dk[w] += s * sk[w]
        else:
            for w in range(nw):
                dk[w] = s * sk[w]


@njit(cache=True)
def etd_step_soa(T, h, m, ns, nw):
    """``kernels.etd_step`` for the copies of tile ``T``, in place on ``T[TS_X]``."""
    N = m.n_modes
    x, n1, na, nb, nc, a, b = T[TS_X], T[TS_N1], T[TS_NA], T[TS_NB], T[TS_NC], T[TS_A], T[TS_B]
    acc, work, s_add, g_add, v = T[TS_ACC], T[TS_WORK], T[TS_S_ADD], T[TS_G_ADD], T[TS_VEC]
    A = T[TS_BLOCK : TS_BLOCK + 2]
    C = T[TS_COEF : TS_COEF + 12]
    u, c, Fa = v[V_U], v[V_C], v[V_F]
    explicit_rhs_soa(x, n1, m, u, c, Fa, s_add, g_add, acc, work, v, nw)
    apply_fn_soa(K.ETD_EH, A, C, h, x, a, N, ns, False, nw)
    apply_fn_soa(K.ETD_QH, A, C, h, n1, a, N, ns, True, nw)
    explicit_rhs_soa(a, na, m, u, c, Fa, s_add, g_add, acc, work, v, nw)
    apply_fn_soa(K.ETD_EH, A, C, h, x, b, N, ns, False, nw)
    apply_fn_soa(K.ETD_QH, A, C, h, na, b, N, ns, True, nw)
    explicit_rhs_soa(b, nb, m, u, c, Fa, s_add, g_add, acc, work, v, nw)
    for i in range(ns):
        nci, nbi, n1i = nc[i], nb[i], n1[i]
        for w in range(nw):
            nci[w] = 2.0 * nbi[w] - n1i[w]
    apply_fn_soa(K.ETD_EH, A, C, h, a, b, N, ns, False, nw)
    apply_fn_soa(K.ETD_QH, A, C, h, nc, b, N, ns, True, nw)
    for i in range(ns):
        nai, nbi = na[i], nb[i]
        for w in range(nw):
            nai[w] += nbi[w]
    explicit_rhs_soa(b, nc, m, u, c, Fa, s_add, g_add, acc, work, v, nw)
    apply_fn_soa(K.ETD_E, A, C, h, x, a, N, ns, False, nw)
    apply_fn_soa(K.ETD_F1, A, C, h, n1, a, N, ns, True, nw)
    for i in range(ns):
        nai = na[i]
        for w in range(nw):
            nai[w] *= 2.0
    apply_fn_soa(K.ETD_F2, A, C, h, na, a, N, ns, True, nw)
    apply_fn_soa(K.ETD_F3, A, C, h, nc, a, N, ns, True, nw)
    for i in range(ns):
        xi, ai = x[i], a[i]
        for w in range(nw):
            xi[w] = ai[w]


@njit(cache=True)
def _rebuild_copy(level, S_tol, m, h, ws, T, w):
    """``kernels.prepare_blocks``'s rebuild at ``level`` into ``ws``, then into lane ``w``."""
    modal, sc, N = m.modal, m.sc, m.n_modes
    s_add, g_add = ws[K.WS_S_ADD], ws[K.WS_G_ADD]
    K.frozen_axial(level * S_tol, modal, sc, N, s_add, g_add)
    A = ws[K.WS_BLOCK : K.WS_BLOCK + 2]
    C = ws[K.WS_COEF : K.WS_COEF + 12]
    K.block_coefficients(modal, sc[S_INV_MASS], s_add, g_add, h, A, C, N)
    meta = ws[K.WS_META]
    meta[0] = level
    meta[1] = 1.0 if math.isfinite(level) else 0.0
    for n in range(N):
        T[TS_S_ADD, n, w] = s_add[n]
        T[TS_G_ADD, n, w] = g_add[n]
        for r in range(2):
            T[TS_BLOCK + r, n, w] = A[r, n]
        for r in range(12):
            T[TS_COEF + r, n, w] = C[r, n]


@njit(cache=True)
def prepare_blocks_soa(T, m, h, S_tol, WS, b0, nw):
    """``kernels.prepare_blocks`` for each live copy of tile ``T`` (copies ``b0 + w``)."""
    modal, N = m.modal, m.n_modes
    x, v = T[TS_X], T[TS_VEC]
    S = v[V_S2]
    for w in range(nw):
        S[w] = 0.0
    nonlinear = int(m.sc[S_NL]) != 0
    if nonlinear:
        for n in range(N):  # kernels.axial_measure, copy by copy in the same order
            k2 = modal[M_KN2, n]
            xn = x[n]
            for w in range(nw):
                S[w] += k2 * xn[w] * xn[w]
    live, lev, valid = v[V_LIVE], v[V_LEVEL], v[V_VALID]
    for w in range(nw):
        if live[w] == 0.0:
            continue
        level = 0.0
        if nonlinear:
            level = math.floor(S[w] / S_tol + 0.5)
        if valid[w] == 1.0 and lev[w] == level:
            continue
        _rebuild_copy(level, S_tol, m, h, WS[b0 + w], T, w)
        lev[w] = level
        valid[w] = 1.0 if math.isfinite(level) else 0.0


@njit(cache=True)
def advance_soa(T, n_sub, h, m, ns, WS, b0, nw):
    """``kernels.advance`` (no recording) for the live copies of tile ``T``.

    Controls per copy in ``T[TS_VEC]`` rows ``V_U, V_C, V_F, V_K``; writes the
    statistics at ``V_STATS + ST_*`` and the status at ``V_STATUS`` (0, or
    the 1-based sub-step after which the copy stopped being finite). A copy
    that fails stops accumulating (as ``advance`` returns); its state goes
    on being computed but is meaningless. Copies with ``V_LIVE = 0`` are not
    looked at.
    """
    modal, N, zi = m.modal, m.n_modes, m.i_z
    x, v = T[TS_X], T[TS_VEC]
    live, status, c, Fa = v[V_LIVE], v[V_STATUS], v[V_C], v[V_F]
    for k in range(K.N_STATS):
        st = v[V_STATS + k]
        for w in range(nw):
            st[w] = 0.0
    for w in range(nw):
        status[w] = 0.0
    tmd = m.sc[S_TMD] > 0.0
    S_tol = K.refresh_tolerance(m, h)
    eta, eta_d, etad_d = v[V_ETA], v[V_ETA_D], v[V_ETAD_D]
    st_e2, st_max = v[V_STATS + K.ST_MEAN_ETA2], v[V_STATS + K.ST_MAX_ETA]
    st_pw, st_fp = v[V_STATS + K.ST_MEAN_POWER], v[V_STATS + K.ST_MEAN_FORCE_POWER]
    st_stroke = v[V_STATS + K.ST_MAX_STROKE]
    for step in range(n_sub):
        prepare_blocks_soa(T, m, h, S_tol, WS, b0, nw)
        etd_step_soa(T, h, m, ns, nw)
        for w in range(nw):
            eta[w] = 0.0
            eta_d[w] = 0.0
            etad_d[w] = 0.0
        for n in range(N):
            pm, pt = modal[M_PHI_MID, n], modal[M_PHI_TMD, n]
            xn, xv = x[n], x[N + n]
            for w in range(nw):
                eta[w] += pm * xn[w]
                eta_d[w] += pt * xn[w]
                etad_d[w] += pt * xv[w]
        # x - x is 0 for a finite x and NaN otherwise: the sum is 0 iff all are finite
        fin = v[V_FINITE]
        for w in range(nw):
            fin[w] = 0.0
        for i in range(ns):
            xi = x[i]
            for w in range(nw):
                fin[w] += xi[w] - xi[w]
        for w in range(nw):
            if live[w] == 0.0:
                continue
            if fin[w] != 0.0:
                status[w] = step + 1.0
                live[w] = 0.0
                continue
            e = eta[w]
            st_e2[w] += e * e
            if abs(e) > st_max[w]:
                st_max[w] = abs(e)
            if tmd:
                rel_v = x[zi + 1, w] - etad_d[w]
                st_pw[w] += c[w] * rel_v * rel_v
                st_fp[w] += Fa[w] * rel_v
                stroke = abs(x[zi, w] - eta_d[w])
                if stroke > st_stroke[w]:
                    st_stroke[w] = stroke
    if n_sub > 0:
        for w in range(nw):
            if status[w] == 0.0:
                st_e2[w] /= n_sub
                st_pw[w] /= n_sub
                st_fp[w] /= n_sub


@njit(cache=True)
def full_rhs_soa(T, m, nw):
    """``kernels.full_rhs`` of the tile's states into ``T[TS_DX]``."""
    N = m.n_modes
    x, dx, acc, v = T[TS_X], T[TS_DX], T[TS_ACC], T[TS_VEC]
    explicit_rhs_soa(x, dx, m, v[V_U], v[V_C], v[V_F], T[TS_ZERO], T[TS_ZERO2], acc, T[TS_WORK],
                     v, nw)  # fmt: skip
    for n in range(N):
        xv, dn, dv, an = x[N + n], dx[n], dx[N + n], acc[n]
        for w in range(nw):
            dn[w] = xv[w]
            dv[w] = an[w]


@njit(cache=True)
def sensors_soa(T, m, nw):
    """The sensor sums of ``row_step.measure_row`` for each copy, from ``T[TS_X]`` and ``T[TS_DX]``.

    Rows ``V_ETA_MID, V_ETA_DOT, V_ETA_DDOT`` (midspan) and ``V_ETA_T, V_ETA_DOT_T``
    (at the absorber), each summed over the modes in order as the row code.
    """
    modal, N, i_v = m.modal, m.n_modes, m.i_v
    x, dx, v = T[TS_X], T[TS_DX], T[TS_VEC]
    e, ed, edd, et, edt = v[V_ETA_MID], v[V_ETA_DOT], v[V_ETA_DDOT], v[V_ETA_T], v[V_ETA_DOT_T]
    for w in range(nw):
        e[w] = 0.0
        ed[w] = 0.0
        edd[w] = 0.0
        et[w] = 0.0
        edt[w] = 0.0
    for n in range(N):
        pm, pt = modal[M_PHI_MID, n], modal[M_PHI_TMD, n]
        xn, xv, dv = x[n], x[i_v + n], dx[i_v + n]
        for w in range(nw):
            e[w] += pm * xn[w]
            ed[w] += pm * xv[w]
            edd[w] += pm * dv[w]
            et[w] += pt * xn[w]
            edt[w] += pt * xv[w]
