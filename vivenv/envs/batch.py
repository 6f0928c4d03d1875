"""Batch state shared by ``BeamTMDEnv`` (one copy) and ``BeamTMDVecEnv`` (B copies).

``BatchState`` holds B copies of one configured system: their states, flow
speeds, step counters and the buffers of the compiled step; it draws and
warms up new episodes (``reset_row``), steps every copy in one compiled call
(``step``) and builds the per-copy ``info``. The two environments adapt it
to the Gymnasium and stable-baselines3 APIs and add nothing to the physics,
so copy ``i`` of a vector env seeded ``seed + i`` is ``BeamTMDEnv`` seeded
``seed + i``, bit for bit.

The compiled step itself is a floor below: the row step (``row_step``: its
kernel contract, ``Buffers``, the ``AX_*`` columns and status codes, all
re-exported here) and, from ``batch_soa.MIN_COPIES`` copies on, the same
arithmetic in structure-of-arrays tiles (``batch_soa``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import validation as V
from ..physics import kernels as K
from ..physics.integrate import SimulationDiverged, Simulator
from ..physics.model import KernelModel
from . import batch_soa
from . import config as C
from . import stiffness as S
from .row_step import (  # noqa: F401  (re-exported: the kernel's names, as before the split)
    AX_ACT_POWER,
    AX_ACTION,
    AX_DAMPING,
    AX_ETA,
    AX_ETA_DDOT,
    AX_ETA_DOT,
    AX_FORCE,
    AX_K_ACTION,
    AX_K_CMD,
    AX_K_WORK,
    AX_K_WORK_IN,
    AX_K_WORK_OUT,
    AX_K_WORK_TOTAL,
    AX_MAX_STROKE,
    AX_POWER,
    AX_STIFFNESS,
    AX_STROKE,
    AX_STROKE_RATE,
    MAX_COST,
    N_AUX,
    STATUS_BAD_ACTION,
    STATUS_STROKE,
    STEP_CONFIG,
    Buffers,
    measure_reset,
    measure_row,
    step_config,
    step_row,
    step_rows,
    step_rows_parallel,
)

#: Warm-up integration steps per compiled call: Ctrl-C is seen between chunks.
WARMUP_CHUNK = 4000
#: ``info["termination_reason"]`` of a non-zero status.
REASONS = {STATUS_STROKE: "stroke_limit"}


class BatchState:
    """``n`` copies of one configured system and the step that advances them together.

    Parameters
    ----------
    config : EnvConfig
        The validated settings (``config.make_config``), shared by every copy.
    n : int
        Number of copies.
    speeds : ndarray, shape (n,)
        Initial flow speed of each copy (validated by the caller).

    Attributes
    ----------
    sim : Simulator
        The system (``sim.asm``) and the warm-up integrator.
    obs_names, obs_scale :
        The observation layout (``config.observation_layout``).
    steps : ndarray, shape (n,), int64
        Steps since each copy's reset.
    """

    def __init__(self, config: C.EnvConfig, n: int, speeds: np.ndarray) -> None:
        self.config = config
        self.sim = Simulator(config.params, dt=config.dt)
        asm = self.sim.asm
        self.model: KernelModel = asm.kernel
        self.obs_names, self.obs_scale = C.observation_layout(config, asm)
        self.kc = step_config(config)
        X = np.zeros((n, asm.n_state))
        self.buf = Buffers(
            X=X,
            X0=np.zeros_like(X),
            act=np.zeros(n),
            U=np.array(speeds, dtype=np.float64),
            steps=np.zeros(n, dtype=np.int64),
            WS=np.zeros((n,) + K.workspace(asm.n_state, asm.n_modes, asm.D1.shape[0]).shape),
            stats=np.zeros((n, K.N_STATS)),
            status=np.zeros(n, dtype=np.int64),
            obs=np.zeros((n, len(self.obs_names)), dtype=np.float32),
            rew=np.zeros(n),
            aux=np.zeros((n, N_AUX)),
            inv_scale=1.0 / self.obs_scale,
            no_record=np.zeros((1, 1)),
        )
        self.steps = self.buf.steps
        self.started = np.zeros(n, dtype=bool)
        # A warm-up that diverged: the next step of that copy ends its episode.
        self.warmup_diverged = np.zeros(n, dtype=bool)
        self._pending = False  # any warmup_diverged
        self.args = (*self.buf, *self.model[:6], self.kc)
        # Many copies step in structure-of-arrays tiles (``batch_soa``), bit for
        # bit the row step; the rows above stay the state the envs read.
        self.soa = n >= batch_soa.MIN_COPIES
        if self.soa:
            self.tiles = batch_soa.tile_workspaces(asm, n)

    @property
    def n(self) -> int:
        return self.buf.X.shape[0]

    def use_tiles(self, width: int = batch_soa.TILE_WIDTH) -> None:
        """Step in structure-of-arrays tiles whatever the number of copies.

        Bit for bit the row step (``tests/test_soa.py``); for a caller whose few
        copies would otherwise compile the row step only for themselves (the
        physics fingerprint, in a job whose batches all step in tiles).
        """
        self.soa, self.tiles = True, batch_soa.tile_workspaces(self.sim.asm, self.n, width)

    # ------------------------------------------------------------- episodes
    def reset_row(self, i: int, rng: np.random.Generator, options: dict | None) -> dict[str, Any]:
        """Draw and warm up a new episode of copy ``i``; write its observation; its info."""
        cfg, buf = self.config, self.buf
        u, x0 = C.draw_reset(rng, cfg, self.sim.asm, float(buf.U[i]), options)
        buf.U[i] = u
        buf.X[i] = x0
        c, F = C.passive_controls(cfg)
        self.warmup_diverged[i] = not self._warm_up(i, u, c)
        self._pending |= bool(self.warmup_diverged[i])
        a = C.initial_action(cfg)
        buf.act[i] = a
        if cfg.control == "semi-active-kc":  # the device's own spring, as in the warm-up
            ka = S.stiffness_to_action(cfg, cfg.params.k)
            buf.aux[i, [AX_K_CMD, AX_STIFFNESS, AX_K_ACTION]] = ka, cfg.params.k, ka
            buf.aux[i, [AX_K_WORK, AX_K_WORK_TOTAL, AX_K_WORK_IN, AX_K_WORK_OUT]] = 0.0
        self.steps[i] = 0
        self.started[i] = True
        measure_reset(i, a, c, F, u, *self.args)
        info = self.info(i)
        if self.warmup_diverged[i]:
            info["warmup_diverged"] = True
        return info

    def _warm_up(self, i: int, u: float, c: float) -> bool:
        """Warm up copy ``i`` in chunks; False (state put back) if it diverged."""
        x = self.buf.X[i]
        x_start = x.copy()
        left = self.config.n_warmup
        while left > 0:
            n = min(left, WARMUP_CHUNK)
            try:
                self.sim.advance(x, n, u, c=c, Fa=0.0)
            except SimulationDiverged:
                x[:] = x_start
                return False
            left -= n
        return True

    def step(self, parallel: bool = False) -> int:
        """Advance every copy by one interval with the actions in ``buf.act``.

        Returns 0 if every copy stepped normally, else non-zero (read
        ``buf.status``). A copy whose warm-up diverged reports divergence
        (status 1) on this step. A non-finite action raises ValueError and
        leaves its copy untouched (the vector env checks actions first, so
        only the single env relies on this).
        """
        # One tile cannot be shared among threads: the threaded row step can.
        if self.soa and (not parallel or self.tiles.shape[0] > 1):
            kernel = batch_soa.step_tiles_parallel if parallel else batch_soa.step_tiles
            flags = kernel(*self.args, self.tiles)
        else:
            flags = (step_rows_parallel if parallel else step_rows)(*self.args)
        return self._finish_step(flags)

    def _finish_step(self, flags: int) -> int:
        """After a compiled step: refuse bad actions (their copies untouched), and end the
        episodes of copies whose warm-up diverged; the step's flags."""
        buf = self.buf
        if flags & 1:
            bad = buf.status == STATUS_BAD_ACTION
            buf.act[bad] = buf.aux[bad, AX_ACTION]  # those states were not touched
            buf.aux[bad, AX_K_CMD] = buf.aux[bad, AX_K_ACTION]
            raise ValueError(f"action must be finite, got {buf.act[bad]!r}")
        if self._pending:
            hit = self.warmup_diverged & (buf.status == 0)
            buf.status[hit] = 1
            self.warmup_diverged[:] = False
            self._pending = False
            flags |= 2 * bool(hit.any())
        return flags

    def put_kc_actions(self, a: np.ndarray) -> None:
        """Hold the semi-active-kc actions ``(a_c, a_k)``, shape ``(n, 2)`` (or ``(2,)``)."""
        a = np.asarray(a, dtype=np.float64).reshape(self.n, 2)
        self.buf.act[:] = a[:, 0]
        self.buf.aux[:, AX_K_CMD] = a[:, 1]

    def get_row(self, i: int) -> dict[str, Any]:
        """Everything copy ``i``'s future depends on, as copies (``set_row`` restores it).

        The model state, flow speed, last applied action, observation and
        auxiliary outputs of the last step, step count and status. The
        workspace is not part of it: each integration step depends on its own
        state only (the block cache is keyed by the state), so a restored copy
        continues bit for bit.
        """
        buf = self.buf
        return {
            "x": buf.X[i].copy(),
            "flow_speed": float(buf.U[i]),
            "action": float(buf.act[i]),
            "obs": buf.obs[i].copy(),
            "aux": buf.aux[i].copy(),
            "steps": int(buf.steps[i]),
            "status": int(buf.status[i]),
            "warmup_diverged": bool(self.warmup_diverged[i]),
        }

    def set_row(self, i: int, state: dict[str, Any]) -> None:
        """Restore copy ``i`` from ``get_row`` output (of this or an equal system)."""
        if not isinstance(state, dict):
            raise TypeError(f"state must be a dict from get_state(), got {type(state).__name__}")
        missing = {"x", "flow_speed", "action", "obs", "aux", "steps", "status"} - set(state)
        if missing:
            raise ValueError(f"state lacks {sorted(missing)}; pass what get_state() returned")
        buf = self.buf
        x = np.asarray(state["x"], dtype=np.float64)
        if x.shape != buf.X[i].shape or not np.all(np.isfinite(x)):
            raise ValueError(f"state['x'] must be {buf.X.shape[1]} finite numbers, got {x.shape}")
        for name, row in (("obs", buf.obs[i]), ("aux", buf.aux[i])):
            if np.shape(state[name]) != row.shape:
                raise ValueError(f"state[{name!r}] must have shape {row.shape} (same env settings)")
        buf.X[i] = x
        buf.U[i] = V.nonnegative("state['flow_speed']", state["flow_speed"])
        buf.act[i] = V.in_range("state['action']", state["action"], -1.0, 1.0)
        buf.obs[i] = state["obs"]
        buf.aux[i] = state["aux"]
        buf.steps[i] = V.integer("state['steps']", state["steps"], 0)
        buf.status[i] = V.integer("state['status']", state["status"])
        self.warmup_diverged[i] = bool(state.get("warmup_diverged", False))
        self._pending = bool(self.warmup_diverged.any())
        self.started[i] = True

    def apply_default_penalty(self, i: int, horizon: int) -> None:
        """Charge copy ``i`` the default failure penalty (``config.remaining_steps_penalty``)."""
        if self.config.failure_penalty is None:
            self.buf.rew[i] -= C.remaining_steps_penalty(int(self.steps[i]), horizon)

    def info(self, i: int) -> dict[str, Any]:
        """The ``info`` dict of copy ``i`` after its last reset or step."""
        buf = self.buf
        r = buf.aux[i].tolist()
        k = buf.steps.item(i)
        info = {
            "eta_mid": r[AX_ETA],
            "damping": r[AX_DAMPING],
            "force": r[AX_FORCE],
            "power": r[AX_POWER],
            "actuator_power": r[AX_ACT_POWER],
            "stroke": r[AX_STROKE],
            "flow_speed": buf.U.item(i),
            "time": k * self.config.control_dt,
        }
        if self.config.control == "semi-active-kc":
            info["stiffness"] = r[AX_STIFFNESS]
            info["stiffness_work"] = r[AX_K_WORK]
            info["stiffness_work_total"] = r[AX_K_WORK_TOTAL]
            info["stiffness_work_in"] = r[AX_K_WORK_IN]
            info["stiffness_work_out"] = -r[AX_K_WORK_OUT]  # signed as stiffness_work
        s = buf.status.item(i)
        if s != 0 and k > 0:
            info["termination_reason"] = REASONS.get(s, "diverged")
        return info

    def frame_args(self, i: int) -> tuple:
        """Arguments of ``BeamRenderer.frame`` for copy ``i``."""
        a = self.buf.aux[i]
        t = int(self.steps[i]) * self.config.control_dt
        return self.buf.X[i], float(self.buf.U[i]), a[AX_DAMPING], a[AX_FORCE], t
