"""The batched env step in structure-of-arrays layout (``BatchState.step`` for many copies).

``step_tiles`` is ``row_step.step_rows`` computed tile by tile: the copies
``t W .. t W + W - 1`` are transposed into the tile workspace ``T[t]``
(``physics.kernels_soa``: a state block ``(n_state, W)``, copies innermost),
advanced together by ``kernels_soa.advance_soa``, measured together
(``full_rhs_soa``, ``sensors_soa``), transposed back, and finished copy by
copy with the observation, reward, auxiliary outputs and status of
``row_step.step_row``. Every copy sees the
arithmetic of the row step in the same order, so the result is the row
step's bit for bit (``tests/test_soa.py``).

Row storage (``Buffers.X`` ...) stays the primary state: a tile is filled
from it at the start of each step and written back at the end (about 2
``n_state`` loads and stores per copy, against ~30,000 flops of the
step), so ``reset_row``, ``info``, rendering and the row step for small
batches read and write the same arrays as before. A copy whose interval
diverged (non-finite state, or an observation or reward outside the float32
/ ``MAX_COST`` range) is rolled back from ``X0`` as in ``step_row`` and
measured by ``row_step.measure_row`` itself; a copy with a non-finite action is
not touched at all (its tile is then written back lane by lane).

Compile time (cold numba cache, this machine): ~18 s for ``step_tiles``, ~16 s
more for ``step_tiles_parallel``; then loaded from the on-disk cache.

Kernel contract: the flat arguments of ``row_step.step_rows`` followed by the
tile workspaces ``T``, shape ``(ceil(B / W), kernels_soa.TS_ROWS, R, W)``.
"""

from __future__ import annotations

import math
from pathlib import Path

from numba import njit, prange

from .._numba_cache import drop_stale
from ..physics import kernels as K
from ..physics import kernels_soa as KS
from . import row_step as RS

# These kernels (and kernels_soa's) inline kernels, kernels_soa, model, row_step and actions.
_HERE = Path(__file__).resolve().parent
_DEPS = [_HERE.parent / "physics" / n for n in ("kernels.py", "kernels_soa.py", "model.py")]
_DEPS += [_HERE / "row_step.py", _HERE / "actions.py"]
drop_stale(_HERE, "batch_soa.*.nb[ic]", _DEPS)
drop_stale(_HERE.parent / "physics", "kernels_soa.*.nb[ic]", _DEPS)

#: Copies per tile. Measured at B = 256 (N = 10, Nw = 32), env-steps per CPU-second
#: over the row step: 0.86x at 4, 1.4x at 8, 2.3x at 16, 2.7x at 32, 2.8-2.9x at 64,
#: 2.3x at 128, 2.1x at 256: short tiles pay the loop overhead, long ones spill L2.
TILE_WIDTH = 64
#: Smallest batch stepped in tiles. Measured (env-steps per CPU-second, tiles over
#: rows): 0.54x at B = 2, 0.83x at 4, 1.24x at 8, 1.7x at 12, 1.6x at 16, 2.0x at 32.
MIN_COPIES = 8


def tile_workspaces(asm, n: int, width: int = TILE_WIDTH):
    """Tile workspaces for ``n`` copies of the system ``asm`` in tiles of ``min(width, n)``."""
    w = min(width, n)
    return KS.tile_workspace(-(-n // w), w, asm.n_state, asm.n_modes, asm.D1.shape[0])


@njit(cache=True)
def _f32(v):
    """``row_step.{a}``'s value and verdict for ``v`` (scalars only: a call passing arrays
    costs a reference-count round trip per array, which per copy outweighs the work)."""
    if abs(v) <= RS._F32_MAX:
        return v, True
    return (0.0 if math.isnan(v) else math.copysign(RS._F32_MAX, v)), False


@njit(cache=True)
def _load_tile(b0, nw, k, buf, T):
    """Controls and states of copies ``b0 ..`` into tile ``T``; ``row_step.{a}``'s first half."""
    x, v = T[KS.TS_X], T[KS.TS_VEC]
    ns = buf.X.shape[1]
    for w in range(nw):
        b = b0 + w
        a = buf.act[b]
        if not RS.finite_action(b, k, buf):
            buf.status[b] = RS.STATUS_BAD_ACTION
            v[KS.V_LIVE, w] = 0.0
            continue
        a = min(max(a, -1.0), 1.0)
        c, F = RS.controls(a, k)
        v[KS.V_K, w] = RS.spring(b, k, buf)
        v[KS.V_ACT, w] = a
        v[KS.V_C, w] = c
        v[KS.V_F, w] = F
        v[KS.V_U, w] = buf.U[b]
        v[KS.V_LIVE, w] = 1.0
        xb, x0 = buf.X[b], buf.X0[b]
        for i in range(ns):
            x0[i] = xb[i]
    X = buf.X
    for i in range(ns):  # a bad-action copy's lane is filled too, and never read
        xi = x[i]
        for w in range(nw):
            xi[w] = X[b0 + w, i]


@njit(cache=True)
def _store_tile(b0, nw, buf, T):
    """Every lane with a finite action back into its row (a failed copy is restored later)."""
    x, v = T[KS.TS_X], T[KS.TS_VEC]
    X = buf.X
    for w in range(nw):
        if v[KS.V_LIVE, w] == 0.0 and v[KS.V_STATUS, w] == 0.0:  # a bad action: untouched
            for ww in range(nw):
                if v[KS.V_LIVE, ww] != 0.0 or v[KS.V_STATUS, ww] != 0.0:
                    xr, xs = X[b0 + ww], x[:, ww]
                    for i in range(X.shape[1]):
                        xr[i] = xs[i]
            return
    for i in range(X.shape[1]):
        xi = x[i]
        for w in range(nw):
            X[b0 + w, i] = xi[w]


@njit(cache=True)
def _finish_tile(b0, nw, m, k, buf, x, v):
    """``row_step.{a}``'s second half for each copy of the tile: measure, reward, status.

    The measurement is ``row_step.{a}`` read from the tile (state ``x``,
    sensor sums in ``v``), inline: no per-copy call takes an array.
    """
    aux, obs, s, stats, X, X0 = buf.aux, buf.obs, buf.inv_scale, buf.stats, buf.X, buf.X0
    ns = X.shape[1]
    e2 = k.eta_ref * k.eta_ref
    for w in range(nw):
        if v[KS.V_LIVE, w] == 0.0 and v[KS.V_STATUS, w] == 0.0:
            continue  # a bad action: untouched
        b = b0 + w
        a, c, F, u = v[KS.V_ACT, w], v[KS.V_C, w], v[KS.V_F, w], v[KS.V_U, w]
        st = int(v[KS.V_STATUS, w])
        for i in range(K.N_STATS):
            stats[b, i] = v[KS.V_STATS + i, w]
        if st == 0:
            aux[b, RS.AX_ETA] = v[KS.V_ETA_MID, w]
            aux[b, RS.AX_ETA_DOT] = v[KS.V_ETA_DOT, w]
            aux[b, RS.AX_ETA_DDOT] = v[KS.V_ETA_DDOT, w]
            if k.tmd:
                aux[b, RS.AX_STROKE] = x[m.i_z, w] - v[KS.V_ETA_T, w]
                aux[b, RS.AX_STROKE_RATE] = x[m.i_z + 1, w] - v[KS.V_ETA_DOT_T, w]
            else:
                aux[b, RS.AX_STROKE] = 0.0
                aux[b, RS.AX_STROKE_RATE] = 0.0
            aux[b, RS.AX_DAMPING] = c
            aux[b, RS.AX_FORCE] = F
            aux[b, RS.AX_ACTION] = a
            ok = True
            for j in range(5):
                val, fine = _f32(aux[b, j] * s[j])
                obs[b, j] = val
                ok &= fine
            obs[b, 5] = a
            j = 6
            if k.full:
                for i in range(ns):
                    val, fine = _f32(x[i, w] * s[j])
                    obs[b, j] = val
                    ok &= fine
                    j += 1
            if k.with_u:
                val, fine = _f32(u * s[j])
                obs[b, j] = val
                ok &= fine
                j += 1
            if k.var_k:
                obs[b, j] = aux[b, RS.AX_K_ACTION]
            if not ok:
                st = k.n_sub  # finite in float64, not in the float32 observation
        cost = 0.0
        if st == 0:
            cost = stats[b, K.ST_MEAN_ETA2] / e2
            if not cost <= RS.MAX_COST:
                st = k.n_sub
        if st != 0:  # roll back, as step_row
            for i in range(ns):
                X[b, i] = X0[b, i]
            RS.measure_row(b, m, k, buf, a, c, F, u)
            cost = min(aux[b, RS.AX_ETA] ** 2 / e2, RS.MAX_COST)
        aux[b, RS.AX_POWER] = stats[b, K.ST_MEAN_POWER] if st == 0 else 0.0
        aux[b, RS.AX_MAX_STROKE] = stats[b, K.ST_MAX_STROKE] if st == 0 else 0.0
        aux[b, RS.AX_ACT_POWER] = stats[b, K.ST_MEAN_FORCE_POWER] if st == 0 else 0.0
        if k.active and k.tmd:
            cost += k.effort * a * a
        if st == 0 and stats[b, K.ST_MAX_STROKE] > k.stroke_limit:
            st = RS.STATUS_STROKE
        if st != 0:
            cost += k.penalty
        buf.status[b] = st
        buf.rew[b] = -cost


@njit(cache=True)
def step_tile(t, m, kc, buf, T):
    """One control interval of the copies of tile ``t`` (``row_step.{a}`` for each)."""
    k = kc[0]
    W = T.shape[2]
    b0 = t * W
    nw = min(W, buf.X.shape[0] - b0)
    _load_tile(b0, nw, k, buf, T)
    KS.advance_soa(T, k.n_sub, k.dt, m, buf.X.shape[1], buf.WS, b0, nw)
    KS.full_rhs_soa(T, m, nw)
    KS.sensors_soa(T, m, nw)
    _store_tile(b0, nw, buf, T)
    _finish_tile(b0, nw, m, k, buf, T[KS.TS_X], T[KS.TS_VEC])


@njit(cache=True)
def step_tiles(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record,
               modal, P, L, D1, wq, sc, kc, T):  # fmt: skip
    """``row_step.{a}`` in tiles: every copy, tile after tile; the same flags."""
    buf = RS.Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    m = RS._kernel_model(modal, P, L, D1, wq, sc)
    for t in range(T.shape[0]):
        step_tile(t, m, kc, buf, T[t])
    flags = 0
    for b in range(X.shape[0]):
        flags |= RS._count(b, buf)
    return flags


@njit(cache=True)
def _step_tile_flat(t, X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                    no_record, modal, P, L, D1, wq, sc, kc, T):  # fmt: skip
    buf = RS.Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    step_tile(t, RS._kernel_model(modal, P, L, D1, wq, sc), kc, buf, T[t])


@njit(cache=True, parallel=True)
def step_tiles_parallel(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                        no_record, modal, P, L, D1, wq, sc, kc, T):  # fmt: skip
    """``step_tiles`` with the tiles distributed over numba threads (same result)."""
    for t in prange(T.shape[0]):
        _step_tile_flat(t, X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                        no_record, modal, P, L, D1, wq, sc, kc, T)  # fmt: skip
    flags = 0
    buf = RS.Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    for b in range(X.shape[0]):
        flags |= RS._count(b, buf)
    return flags
