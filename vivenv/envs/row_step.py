"""The compiled row step shared by every batched state: one control interval of row ``b``.

The compiled step (``step_rows``) advances each row by one control interval
(``physics.kernels.advance``), measures the sensors and writes the scaled
observation, the reward and the auxiliary outputs. ``step_rows_parallel``
distributes the rows over threads (``prange``) and gives the same result bit
for bit: every row has its own workspace and nothing is reduced across rows.
``batch.BatchState`` drives these kernels; the tiled step (``batch_soa``) and
the MR step (``batch_mr``) reuse their pieces (``Buffers``, ``measure_row``,
``controls``, ``spring`` ...). This module imports neither of them, so they all
build on it from above.

Kernel contract (stricter than the env API, which validates first): the
system is a ``physics.model.KernelModel``; the settings a one-element array
of ``STEP_CONFIG`` (named fields); the buffers a ``Buffers`` named tuple of
float64 C-contiguous arrays ``X, X0`` (B, n_state), ``act, U, rew`` (B,),
``status, steps`` (B,) int64 (steps since reset, counted by the step),
``WS`` (B, rows, w), ``stats`` (B, N_STATS), ``obs``
(B, n_obs) float32, ``aux`` (B, N_AUX) with columns ``AX_*``,
``inv_scale`` (n_obs,). Status per row: 0 ok, ``STATUS_BAD_ACTION`` (state
untouched), ``STATUS_STROKE``, or n > 0 (diverged after sub-step n: the
state became non-finite, or the observation or reward left the float32 /
``MAX_COST`` range; the state is rolled back to the start of the interval
and the observation is clipped finite).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .._numba_cache import drop_stale
from ..physics import kernels as K
from ..physics.model import M_PHI_MID, M_PHI_TMD, KernelModel, state_offsets
from . import actions as A
from . import stiffness as S

# These kernels inline physics.kernels, physics.model, actions.damping_of_action and
# stiffness.feasible_spring.
_HERE = Path(__file__).resolve().parent
drop_stale(_HERE, "row_step.*.nb[ic]",
           [_HERE.parent / "physics" / "kernels.py", _HERE.parent / "physics" / "model.py",
            _HERE / "actions.py", _HERE / "stiffness.py"])  # fmt: skip

#: Settings the compiled step reads, one record per environment (``step_config``).
STEP_CONFIG = np.dtype(
    [
        ("active", np.bool_),  # control == "active"
        ("tmd", np.bool_),  # the system carries an absorber
        ("full", np.bool_),  # observation == "full"
        ("with_u", np.bool_),  # the flow speed is observed
        ("n_sub", np.int64),  # integration steps per control interval
        ("dt", np.float64),
        ("c_min", np.float64),
        ("c_max", np.float64),
        ("log_map", np.bool_),  # damping_map == "log"
        ("F_max", np.float64),
        ("c_passive", np.float64),  # damping held under active control
        ("effort", np.float64),
        ("eta_ref", np.float64),
        ("stroke_limit", np.float64),  # inf: none
        ("penalty", np.float64),  # fixed failure penalty (0: the envs add the default)
        # the variable spring (control == "semi-active-kc", ``vivenv.envs.stiffness``)
        ("var_k", np.bool_),
        ("k_min", np.float64),
        ("k_max", np.float64),
        ("k_log_map", np.bool_),
        ("k_step", np.float64),  # largest change per interval (inf: no rate limit)
        ("k_passive", np.float64),  # the spring of the other modes: params.k
        ("k_feasible", np.bool_),  # stiffness_passive: the spring never supplies net energy
        ("k_recovery", np.float64),  # stiffness_recovery: share of a softening's energy kept
    ]
)
#: Columns of the per-row auxiliary output.
(AX_ETA, AX_ETA_DOT, AX_ETA_DDOT, AX_STROKE, AX_STROKE_RATE, AX_DAMPING, AX_FORCE, AX_POWER,
 AX_MAX_STROKE, AX_ACT_POWER, AX_ACTION) = range(11)  # fmt: skip
N_AUX = 11
#: Columns of the variable spring: the commanded stiffness action (an input, written by
#: the envs before a step), the applied spring and its action, the work of its change
#: at the interval's start and that work summed since the reset; its positive steps
#: summed (the gross work in) and its negative steps' magnitudes summed (the gross work
#: out), since the reset. Zero in other modes.
(AX_K_CMD, AX_STIFFNESS, AX_K_ACTION, AX_K_WORK, AX_K_WORK_TOTAL, AX_K_WORK_IN,
 AX_K_WORK_OUT) = range(N_AUX, N_AUX + 7)  # fmt: skip
N_AUX += 7
#: Row status codes besides 0 (ok) and n > 0 (diverged after sub-step n).
STATUS_BAD_ACTION = -1
STATUS_STROKE = -2
#: Largest per-step cost: beyond it (|eta| ~ 1e13 spans) the step counts as diverged.
MAX_COST = 1.0e30
_F32_MAX = float(np.finfo(np.float32).max)


class Buffers(NamedTuple):
    """The arrays one compiled step reads and writes (see the module docstring)."""

    X: np.ndarray
    X0: np.ndarray
    act: np.ndarray
    U: np.ndarray
    steps: np.ndarray
    WS: np.ndarray
    stats: np.ndarray
    status: np.ndarray
    obs: np.ndarray
    rew: np.ndarray
    aux: np.ndarray
    inv_scale: np.ndarray
    no_record: np.ndarray


def step_config(cfg) -> np.ndarray:
    """The ``STEP_CONFIG`` record of ``cfg`` (a ``config.EnvConfig``; a one-element array)."""
    kc = np.zeros(1, dtype=STEP_CONFIG)
    kc["active"] = cfg.control == "active"
    kc["tmd"] = cfg.tmd
    kc["full"] = cfg.observation == "full"
    kc["with_u"] = cfg.include_flow_speed
    kc["n_sub"] = cfg.n_sub
    kc["dt"] = cfg.dt
    kc["c_min"], kc["c_max"], kc["F_max"] = cfg.c_min, cfg.c_max, cfg.F_max
    kc["log_map"] = cfg.damping_map == "log"
    kc["c_passive"] = cfg.params.c
    kc["effort"] = cfg.effort_weight
    kc["eta_ref"] = cfg.eta_ref
    kc["stroke_limit"] = np.inf if cfg.stroke_limit is None else cfg.stroke_limit
    # The default penalty depends on the step count: the envs add it themselves.
    kc["penalty"] = 0.0 if cfg.failure_penalty is None else cfg.failure_penalty
    kc["var_k"] = cfg.control == "semi-active-kc"
    kc["k_min"], kc["k_max"] = cfg.k_min, cfg.k_max
    kc["k_log_map"] = cfg.stiffness_map == "log"
    kc["k_step"] = S.k_step(cfg)
    kc["k_passive"] = cfg.params.k
    kc["k_feasible"] = cfg.stiffness_passive
    kc["k_recovery"] = cfg.stiffness_recovery
    return kc


@njit(cache=True)
def measure_row(b, m, k, buf, a, c, F, u):
    """Sensors of row ``b`` with controls ``(c, F)`` held, and its observation.

    ``eta_ddot`` is the exact acceleration ``f(x)`` at the current state (an
    accelerometer reading), so it includes the damper force of ``c``. Returns
    False if an observation entry is not a finite float32 (it is then clipped).
    """
    x = buf.X[b]
    ws = buf.WS[b]
    modal = m.modal
    N = m.n_modes
    dx = ws[K.WS_A]  # a stage row, free between steps (full_rhs uses others)
    ks = buf.aux[b, AX_STIFFNESS] if k.var_k else k.k_passive
    K.full_rhs(x, dx, m, u, c, F, ws, ks)
    eta = 0.0
    eta_dot = 0.0
    eta_ddot = 0.0
    eta_d = 0.0
    eta_dot_d = 0.0
    for n in range(N):
        eta += modal[M_PHI_MID, n] * x[n]
        eta_dot += modal[M_PHI_MID, n] * x[m.i_v + n]
        eta_ddot += modal[M_PHI_MID, n] * dx[m.i_v + n]
        eta_d += modal[M_PHI_TMD, n] * x[n]
        eta_dot_d += modal[M_PHI_TMD, n] * x[m.i_v + n]
    r = buf.aux[b]
    r[AX_ETA] = eta
    r[AX_ETA_DOT] = eta_dot
    r[AX_ETA_DDOT] = eta_ddot
    if k.tmd:
        r[AX_STROKE] = x[m.i_z] - eta_d
        r[AX_STROKE_RATE] = x[m.i_z + 1] - eta_dot_d
    else:
        r[AX_STROKE] = 0.0
        r[AX_STROKE_RATE] = 0.0
    r[AX_DAMPING] = c
    r[AX_FORCE] = F
    r[AX_ACTION] = a
    o = buf.obs[b]
    s = buf.inv_scale
    ok = True
    for j in range(5):
        ok &= _put(o, j, r[j] * s[j])
    o[5] = a
    j = 6
    if k.full:
        for i in range(x.shape[0]):
            ok &= _put(o, j, x[i] * s[j])
            j += 1
    if k.with_u:
        ok &= _put(o, j, u * s[j])
        j += 1
    if k.var_k:
        o[j] = r[AX_K_ACTION]
    return ok


@njit(cache=True)
def _put(o, j, v):
    """``o[j] = v`` if ``v`` is a finite float32; else a clipped value, and False."""
    if abs(v) <= _F32_MAX:
        o[j] = v
        return True
    o[j] = 0.0 if math.isnan(v) else math.copysign(_F32_MAX, v)
    return False


_damping_of_action = njit(cache=True)(A.damping_of_action)
_feasible_spring = njit(cache=True)(S.feasible_spring)
_lossy_spring = njit(cache=True)(S.lossy_spring)
_action_of_damping = njit(cache=True)(A.action_of_damping)


@njit(cache=True)
def finite_action(b, k, buf):
    """Row ``b``'s action (and commanded stiffness action) are finite."""
    return math.isfinite(buf.act[b]) and (not k.var_k or math.isfinite(buf.aux[b, AX_K_CMD]))


@njit(cache=True)
def spring(b, k, buf):
    """The spring held over row ``b``'s next interval; updates its ``AX_K_*`` columns.

    The commanded action (clipped) maps to a target on ``[k_min, k_max]``; the
    applied spring moves towards it by at most ``k_step``. The change at the
    interval's start, at stroke ``s = aux[AX_STROKE]``, does the work
    ``0.5 (k_new - k_old) s**2`` on the absorber. With ``k_feasible``
    (``stiffness_passive``) a stiffening is cut to what the energy taken out
    by earlier softenings pays for (``stiffness.feasible_spring``); with
    ``k_recovery < 1`` (``stiffness_recovery``) for only that share of it
    (``stiffness.lossy_spring``: ``AX_K_WORK_IN <= k_recovery * AX_K_WORK_OUT``).
    """
    if not k.var_k:
        return k.k_passive
    r = buf.aux[b]
    ka = min(max(r[AX_K_CMD], -1.0), 1.0)
    target = _damping_of_action(ka, k.k_min, k.k_max, k.k_log_map)
    prev = r[AX_STIFFNESS]
    ks = min(max(target, prev - k.k_step), prev + k.k_step)
    s = r[AX_STROKE]
    if k.k_feasible and ks > prev:
        if k.k_recovery < 1.0:
            ks = _lossy_spring(prev, ks, s, r[AX_K_WORK_IN], r[AX_K_WORK_OUT], k.k_recovery)
        else:
            ks = _feasible_spring(prev, ks, s, r[AX_K_WORK_TOTAL])
    if ks != target:
        ka = _action_of_damping(ks, k.k_min, k.k_max, k.k_log_map)
        ka = min(max(ka, -1.0), 1.0)
    work = 0.5 * (ks - prev) * s * s
    r[AX_STIFFNESS] = ks
    r[AX_K_ACTION] = ka
    r[AX_K_WORK] = work
    r[AX_K_WORK_TOTAL] += work
    if work > 0.0:
        r[AX_K_WORK_IN] += work
    elif work < 0.0:
        r[AX_K_WORK_OUT] -= work
    return ks


@njit(cache=True)
def controls(a, k):
    """Clipped action -> held damping ``c`` and actuator force ``F``."""
    if not k.tmd:
        return 0.0, 0.0  # bare beam: the action has no effect
    if k.active:
        return k.c_passive, a * k.F_max
    return _damping_of_action(a, k.c_min, k.c_max, k.log_map), 0.0


@njit(cache=True)
def step_row(b, m, kc, buf):
    """One control interval of row ``b`` (see the module docstring)."""
    k = kc[0]
    a = buf.act[b]
    if not finite_action(b, k, buf):
        buf.status[b] = STATUS_BAD_ACTION
        return
    a = min(max(a, -1.0), 1.0)
    c, F = controls(a, k)
    ks = spring(b, k, buf)
    x = buf.X[b]
    x0 = buf.X0[b]
    st = buf.stats[b]
    for i in range(x.shape[0]):
        x0[i] = x[i]
    u = buf.U[b]
    s = K.advance(x, k.n_sub, k.dt, m, u, c, F, buf.WS[b], st, buf.no_record, 0, ks)
    if s == 0 and not measure_row(b, m, k, buf, a, c, F, u):
        s = k.n_sub  # finite in float64, not in the float32 observation
    e2 = k.eta_ref * k.eta_ref
    cost = 0.0
    if s == 0:
        cost = st[K.ST_MEAN_ETA2] / e2
        if not cost <= MAX_COST:
            s = k.n_sub
    if s != 0:
        for i in range(x.shape[0]):
            x[i] = x0[i]
        measure_row(b, m, k, buf, a, c, F, u)
        # A diverged interval has no valid mean: charge the rolled-back state.
        cost = min(buf.aux[b, AX_ETA] ** 2 / e2, MAX_COST)
    r = buf.aux[b]
    r[AX_POWER] = st[K.ST_MEAN_POWER] if s == 0 else 0.0
    r[AX_MAX_STROKE] = st[K.ST_MAX_STROKE] if s == 0 else 0.0
    r[AX_ACT_POWER] = st[K.ST_MEAN_FORCE_POWER] if s == 0 else 0.0
    if k.active and k.tmd:
        cost += k.effort * a * a
    if s == 0 and st[K.ST_MAX_STROKE] > k.stroke_limit:
        s = STATUS_STROKE
    if s != 0:
        cost += k.penalty
    buf.status[b] = s
    buf.rew[b] = -cost


@njit(cache=True)
def _step_all(m, kc, buf):
    """``step_row`` for every row in order; flags: 1 a bad action, 2 a non-zero status."""
    flags = 0
    for b in range(buf.X.shape[0]):
        step_row(b, m, kc, buf)
        flags |= _count(b, buf)
    return flags


@njit(cache=True)
def _count(b, buf):
    s = buf.status[b]
    if s == STATUS_BAD_ACTION:
        return 1
    buf.steps[b] += 1
    return 0 if s == 0 else 2


# The compiled entry points take the arrays of ``Buffers`` and ``KernelModel``
# flattened, then ``kc`` (``BatchState.args``): numba dispatches a call on
# flat arrays about 4 us faster than on named tuples (it types each tuple
# element in Python), so the named structures are rebuilt here, at no cost
# (``_kernel_model`` derives sizes and offsets from the array shapes), and
# everything below them uses names. The argument order is the field order.
_state_offsets = njit(cache=True)(state_offsets)


@njit(cache=True)
def _kernel_model(modal, P, L, D1, wq, sc):
    """``physics.model.kernel_model`` in compiled code (the same offsets function)."""
    N, Nw = modal.shape[1], P.shape[0]
    i_v, i_z, i_q, i_p = _state_offsets(N, Nw)
    return KernelModel(modal, P, L, D1, wq, sc, N, Nw, i_v, i_z, i_q, i_p)


@njit(cache=True)
def step_rows(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record,
              modal, P, L, D1, wq, sc, kc):  # fmt: skip
    """Every row, in order (see the module docstring); returns ``_step_all``'s flags."""
    buf = Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    return _step_all(_kernel_model(modal, P, L, D1, wq, sc), kc, buf)


@njit(cache=True, parallel=True)
def step_rows_parallel(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                       no_record, modal, P, L, D1, wq, sc, kc):  # fmt: skip
    """``step_rows`` with the rows distributed over numba threads."""
    for b in prange(X.shape[0]):
        # named tuples may not cross into the parfor body: rebuild them per row
        _step_row_flat(b, X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                       no_record, modal, P, L, D1, wq, sc, kc)  # fmt: skip
    flags = 0
    buf = Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    for b in range(X.shape[0]):
        flags |= _count(b, buf)
    return flags


@njit(cache=True)
def _step_row_flat(b, X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                   no_record, modal, P, L, D1, wq, sc, kc):  # fmt: skip
    buf = Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    step_row(b, _kernel_model(modal, P, L, D1, wq, sc), kc, buf)


@njit(cache=True)
def measure_reset(b, a, c, F, u, X, X0, act, U, steps, WS, stats, status, obs, rew, aux,
                  inv_scale, no_record, modal, P, L, D1, wq, sc, kc):  # fmt: skip
    """``measure_row`` of row ``b`` for the reset observation (power terms zero)."""
    buf = Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record)
    measure_row(b, _kernel_model(modal, P, L, D1, wq, sc), kc[0], buf, a, c, F, u)
    r = aux[b]
    r[AX_POWER] = 0.0
    r[AX_ACT_POWER] = 0.0
    r[AX_MAX_STROKE] = 0.0
