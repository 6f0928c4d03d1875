"""The batched env step with the MR damper (``device="mr"``): ``BatchState`` for that device.

``MRBatchState`` is ``batch.BatchState`` with the damper's states
``(z, y, u_f)`` beside each copy's model state and a compiled row step
(``step_rows_mr``) that calls ``physics.kernels_mr.advance_mr`` instead of
``physics.kernels.advance``; everything else (reset draws, observation,
reward, status, penalties) is the viscous step's own code
(``row_step.measure_row`` ...). Differences, all documented in
``BeamTMDEnv``:

- the action sets the command ``v = v_max (a + 1) / 2`` (``config.command_of_action``);
- the warm-up runs the MR damper at command 0 (the passive-off device),
  and the episode starts from that command (action -1);
- the observation ends with ``damper_force`` (the instantaneous damper
  force at the interval's end, over the scaling's force capacity);
- ``info`` adds ``command``, ``damper_force``, ``filtered_command`` and
  ``mean_damper_force``; ``damping`` and ``force`` are 0 (no dashpot, no
  actuator); ``power`` is the mean power the damper absorbed.

Copies are always stepped row by row, in order (not in SoA tiles, not in
threads): the batched and single envs agree bit for bit because both run
this one function on their rows.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from .._numba_cache import drop_stale
from ..physics import kernels as K
from ..physics import kernels_mr as KM
from ..physics.mr_scaling import default_scaling
from . import batch as BT
from . import config as C
from . import row_step as RS

_HERE = Path(__file__).resolve().parent
_PHYS = _HERE.parent / "physics"
drop_stale(_HERE, "batch_mr.*.nb[ic]",
           [_PHYS / "kernels.py", _PHYS / "kernels_mr.py", _PHYS / "mr_damper.py",
            _PHYS / "model.py", _HERE / "row_step.py", _HERE / "actions.py"])  # fmt: skip
drop_stale(_PHYS, "kernels_mr.*.nb[ic]",
           [_PHYS / "kernels.py", _PHYS / "mr_damper.py", _PHYS / "model.py"])  # fmt: skip

#: Columns of the per-row MR outputs (``MRBatchState.maux``).
MX_COMMAND, MX_FORCE, MX_FILTERED, MX_MEAN_FORCE = range(4)
N_MX = 4

_command_of_action = njit(cache=True)(C.command_of_action)


@njit(cache=True)
def _measure(b, m, k, buf, a, fd, u):
    """``row_step.measure_row`` with the damper force ``fd`` (on the mass ``-fd``), then the
    ``damper_force`` observation (the last entry); False if an entry left float32."""
    ok = RS.measure_row(b, m, k, buf, a, 0.0, -fd, u)
    buf.aux[b, RS.AX_FORCE] = 0.0  # no actuator: the damper force is reported apart
    j = buf.obs.shape[1] - 1
    ok &= RS._put(buf.obs[b], j, fd * buf.inv_scale[j])
    return ok


@njit(cache=True)
def _step_row(b, m, k, buf, MR, MR0, XS, OUT, MAUX, p):
    """``row_step.step_row`` with the MR damper (module docstring)."""
    a = buf.act[b]
    if not math.isfinite(a):
        buf.status[b] = RS.STATUS_BAD_ACTION
        return
    a = min(max(a, -1.0), 1.0)
    v = _command_of_action(a, p[KM.P_V_MAX])
    x, x0, mr, mr0 = buf.X[b], buf.X0[b], MR[b], MR0[b]
    st = buf.stats[b]
    for i in range(x.shape[0]):
        x0[i] = x[i]
    for i in range(KM.N_MR):
        mr0[i] = mr[i]
    u = buf.U[b]
    out = OUT[b]
    s = KM.advance_mr(x, mr, k.n_sub, k.dt, m, u, v, p, buf.WS[b], XS[b], st, out)
    fd = 0.0
    if s == 0:
        fd = KM.damper_force(x, mr, v, m, p)
        if not _measure(b, m, k, buf, a, fd, u):
            s = k.n_sub  # finite in float64, not in the float32 observation
    e2 = k.eta_ref * k.eta_ref
    cost = 0.0
    if s == 0:
        cost = st[K.ST_MEAN_ETA2] / e2
        if not cost <= RS.MAX_COST:
            s = k.n_sub
    if s != 0:
        for i in range(x.shape[0]):
            x[i] = x0[i]
        for i in range(KM.N_MR):
            mr[i] = mr0[i]
        fd = KM.damper_force(x, mr, v, m, p)
        _measure(b, m, k, buf, a, fd, u)
        cost = min(buf.aux[b, RS.AX_ETA] ** 2 / e2, RS.MAX_COST)
    r = buf.aux[b]
    r[RS.AX_POWER] = st[K.ST_MEAN_POWER] if s == 0 else 0.0
    r[RS.AX_MAX_STROKE] = st[K.ST_MAX_STROKE] if s == 0 else 0.0
    r[RS.AX_ACT_POWER] = 0.0
    if s == 0 and st[K.ST_MAX_STROKE] > k.stroke_limit:
        s = RS.STATUS_STROKE
    if s != 0:
        cost += k.penalty
    buf.status[b] = s
    buf.rew[b] = -cost
    q = MAUX[b]
    q[MX_COMMAND] = v
    q[MX_FORCE] = fd
    q[MX_FILTERED] = mr[KM.MR_U]
    q[MX_MEAN_FORCE] = out[KM.OUT_MEAN_FORCE] if s == 0 else fd


@njit(cache=True)
def step_rows_mr(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale, no_record,
                 modal, P, L, D1, wq, sc, kc, MR, MR0, XS, OUT, MAUX, p):  # fmt: skip
    """Every row in order; returns ``row_step._step_all``'s flags (1 bad action, 2 a status)."""
    buf = RS.Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                     no_record)  # fmt: skip
    m = RS._kernel_model(modal, P, L, D1, wq, sc)
    flags = 0
    for b in range(X.shape[0]):
        _step_row(b, m, kc[0], buf, MR, MR0, XS, OUT, MAUX, p)
        flags |= RS._count(b, buf)
    return flags


@njit(cache=True)
def measure_reset_mr(b, a, X, X0, act, U, steps, WS, stats, status, obs, rew, aux,
                     inv_scale, no_record, modal, P, L, D1, wq, sc, kc, MR, MR0, XS, OUT,
                     MAUX, p):  # fmt: skip
    """The reset observation of row ``b`` at action ``a`` (power terms zero)."""
    buf = RS.Buffers(X, X0, act, U, steps, WS, stats, status, obs, rew, aux, inv_scale,
                     no_record)  # fmt: skip
    m = RS._kernel_model(modal, P, L, D1, wq, sc)
    v = _command_of_action(a, p[KM.P_V_MAX])
    fd = KM.damper_force(X[b], MR[b], v, m, p)
    _measure(b, m, kc[0], buf, a, fd, U[b])
    r = aux[b]
    r[RS.AX_POWER] = 0.0
    r[RS.AX_ACT_POWER] = 0.0
    r[RS.AX_MAX_STROKE] = 0.0
    q = MAUX[b]
    q[MX_COMMAND] = v
    q[MX_FORCE] = fd
    q[MX_FILTERED] = MR[b, KM.MR_U]
    q[MX_MEAN_FORCE] = fd


@njit(cache=True)
def warm_up_mr(x, mr, n, h, modal, P, L, D1, wq, sc, u, v, p, ws, xs, stats, out):
    """``kernels_mr.advance_mr`` of one row for the warm-up; its status."""
    m = RS._kernel_model(modal, P, L, D1, wq, sc)
    return KM.advance_mr(x, mr, n, h, m, u, v, p, ws, xs, stats, out)


class MRBatchState(BT.BatchState):
    """``BatchState`` with the MR damper (module docstring); same interface.

    Extra attributes: ``mr_params`` (the damper in beam units,
    ``mr_scaling.default_scaling().params``), ``MR`` (B, 3) the damper states
    ``(z, y, u_f)`` and ``maux`` (B, 4) its outputs (``MX_*``).
    """

    def __init__(self, config: C.EnvConfig, n: int, speeds: np.ndarray) -> None:
        super().__init__(config, n, speeds)
        self.soa = False  # the MR step is row by row (module docstring)
        self.tiles = None
        self.mr_params = default_scaling().params
        self.p = KM.kernel_params(self.mr_params)
        ns = self.sim.asm.n_state
        self.MR = np.zeros((n, KM.N_MR))
        self.maux = np.zeros((n, N_MX))
        self.mr_args = (self.MR, np.zeros_like(self.MR), np.zeros((n, ns)), np.zeros((n, 2)),
                        self.maux, self.p)  # fmt: skip

    def reset_row(self, i: int, rng: np.random.Generator, options: dict | None) -> dict[str, Any]:
        super().reset_row(i, rng, options)  # draws, warms up (``_warm_up`` below), sets the action
        measure_reset_mr(i, float(self.buf.act[i]), *self.args, *self.mr_args)
        info = self.info(i)
        if self.warmup_diverged[i]:
            info["warmup_diverged"] = True
        return info

    def _warm_up(self, i: int, u: float, c: float) -> bool:
        """Warm up copy ``i`` with the damper at the initial command (``c`` is not used)."""
        x, mr = self.buf.X[i], self.MR[i]
        mr[:] = 0.0  # at rest, coil off
        x_start = x.copy()
        v = C.command_of_action(C.initial_action(self.config), self.mr_params.v_max)
        left = self.config.n_warmup
        ws, xs = self.buf.WS[i], self.mr_args[2][i]
        stats, out = np.zeros(K.N_STATS), np.zeros(2)
        while left > 0:
            n = min(left, BT.WARMUP_CHUNK)
            if warm_up_mr(x, mr, n, self.config.dt, *self.model[:6], u, v, self.p, ws, xs,
                          stats, out):  # fmt: skip
                x[:] = x_start
                mr[:] = 0.0
                return False
            left -= n
        return True

    def step(self, parallel: bool = False) -> int:
        """``BatchState.step`` with the MR row step (``parallel`` is accepted and ignored)."""
        return self._finish_step(step_rows_mr(*self.args, *self.mr_args))

    def get_row(self, i: int) -> dict[str, Any]:
        """``BatchState.get_row`` plus the damper states ``mr`` and outputs ``mr_aux``."""
        snap = super().get_row(i)
        snap["mr"] = self.MR[i].copy()
        snap["mr_aux"] = self.maux[i].copy()
        return snap

    def set_row(self, i: int, state: dict[str, Any]) -> None:
        """``BatchState.set_row``; the snapshot must hold ``mr`` and ``mr_aux`` (an MR env's)."""
        if isinstance(state, dict) and not {"mr", "mr_aux"} <= set(state):
            raise ValueError("state lacks 'mr' / 'mr_aux': pass what get_state() of a "
                             "device='mr' env returned")  # fmt: skip
        if isinstance(state, dict):
            mr = np.asarray(state["mr"], dtype=np.float64)
            if mr.shape != (KM.N_MR,) or not np.all(np.isfinite(mr)):
                raise ValueError(f"state['mr'] must be {KM.N_MR} finite numbers, got {mr!r}")
            if not 0.0 <= mr[KM.MR_U] <= self.mr_params.v_max:
                raise ValueError(f"state['mr'][2] (filtered command) must be in "
                                 f"[0, {self.mr_params.v_max}], got {mr[KM.MR_U]!r}")  # fmt: skip
            if np.shape(state["mr_aux"]) != (N_MX,):
                raise ValueError(f"state['mr_aux'] must have shape ({N_MX},)")
        super().set_row(i, state)
        self.MR[i] = mr
        self.maux[i] = state["mr_aux"]

    def info(self, i: int) -> dict[str, Any]:
        info = super().info(i)
        q = self.maux[i].tolist()
        info["command"] = q[MX_COMMAND]
        info["damper_force"] = q[MX_FORCE]
        info["filtered_command"] = q[MX_FILTERED]
        info["mean_damper_force"] = q[MX_MEAN_FORCE]
        return info


def make_batch(config: C.EnvConfig, n: int, speeds: np.ndarray) -> BT.BatchState:
    """The batch state of ``config``'s device: ``BatchState`` or ``MRBatchState``."""
    return (MRBatchState if config.device == "mr" else BT.BatchState)(config, n, speeds)
