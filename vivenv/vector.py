"""Batched environment: many copies of ``BeamTMDEnv`` stepped in one compiled call.

``BeamTMDVecEnv`` is a stable-baselines3 ``VecEnv`` (importing this module
imports stable_baselines3; ``import vivenv`` does not). Its copies share the
system and settings; each has its own flow speed, random generator, step
counter and episode. Configuration, reset draws, the control mapping, the
reward and the observation are the single environment's own code
(``vivenv.envs.config``, ``vivenv.envs.batch``), so copy ``i`` seeded ``seed + i``
reproduces ``BeamTMDEnv`` reset with ``seed + i`` bit for bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from . import validation as V
from .envs import config as _core
from .envs import privileged as _privileged
from .envs.batch import BatchState
from .envs.batch_mr import make_batch
from .envs.batch_percopy import PerCopyBatch
from .envs.beam_tmd import ActionMaps, _generator
from .envs.render import BeamRenderer
from .envs.stiffness import n_actions
from .wrappers import ParamRanges, params_rng

# Methods whose result does not depend on the copy (env_method forwards them).
_SHARED_METHODS = ("action_to_damping", "damping_to_action", "action_to_force", "force_to_action",
                   "action_to_command", "command_to_action")  # fmt: skip


class BeamTMDVecEnv(ActionMaps, VecEnv):
    """``n_envs`` copies of ``BeamTMDEnv`` advanced together.

    Parameters
    ----------
    n_envs : int
        Number of copies ``B``.
    seed : int, optional
        Copy ``i`` is seeded ``seed + i`` at the first ``reset()`` (as
        ``VecEnv.seed``); None draws fresh entropy per copy.
    flow_speed : float or sequence of float
        Flow speed of every copy, or one per copy (length ``B``).
    flow_speed_range : (low, high), optional
        If given, each copy draws its ``u ~ U(low, high)`` from its own
        generator at each of its resets (as ``vivenv.wrappers.RandomFlowSpeed``).
    max_episode_steps : int
        Episode length: a copy is truncated (``info["TimeLimit.truncated"]``)
        and reset after this many steps. The default failure penalty
        (``failure_penalty=None``) counts the steps not played up to it:
        a copy terminating at step ``k`` pays ``2 (max_episode_steps - k)``.
    parallel : bool
        Distribute the copies over numba threads (``prange``). Results are
        identical either way. Off by default: it pays only on idle cores
        (``benchmarks/bench_env.py``); on a loaded machine GNU OpenMP's
        spinning threads make it far slower (set
        ``NUMBA_THREADING_LAYER=workqueue`` there).
    randomize_params : dict, optional
        Domain randomisation per copy: ``{"ranges": {NAME: (low, high)},
        "relative": True}`` as ``vivenv.wrappers.RandomParams``. Each copy
        draws its plant at each of its resets from a generator of its own
        (seeded ``seed + i`` on the wrappers' parameter stream), so copy ``i``
        equals ``RandomParams`` around a ``BeamTMDEnv`` reset with ``seed + i``
        bit for bit. Copies then step one compiled call each
        (``vivenv.envs.batch_percopy``); ``info["params"]`` at reset and
        ``get_attr("params")`` give each copy's plant.
    **env_kwargs
        The keyword arguments of ``BeamTMDEnv`` (``control``, ``absorber``,
        ``observation`` ...); ``render_mode`` may be None or ``"rgb_array"``.
        ``privileged=True`` (training only, ``vivenv.envs.privileged``): the
        observation is a dict ``{"obs": (B, n_obs), "privileged": (B, n)}``
        of the default observations and each copy's true state, as the
        single env's (``terminal_observation`` too).

    Notes
    -----
    SB3 auto-reset: a finished copy is reset inside ``step_wait``; its last
    observation is in ``info["terminal_observation"]``, the new episode's
    reset info in ``reset_infos``. Rewards are float32, as in ``DummyVecEnv``.
    Wrap it in ``VecMonitor`` for episode statistics.

    Examples
    --------
    >>> from vivenv.vector import BeamTMDVecEnv
    >>> venv = BeamTMDVecEnv(4, seed=0, flow_speed_range=(0.8, 1.4))
    >>> obs = venv.reset()
    >>> obs, rewards, dones, infos = venv.step(np.zeros((4, 1), dtype=np.float32))
    >>> obs.shape
    (4, 6)
    """

    def __init__(
        self,
        n_envs: int,
        seed: int | None = None,
        flow_speed: float | Sequence[float] = 1.0,
        flow_speed_range: tuple[float, float] | None = None,
        max_episode_steps: int = 1000,
        parallel: bool = False,
        randomize_params: dict[str, Any] | None = None,
        **env_kwargs: Any,
    ) -> None:
        B = V.integer("n_envs", n_envs, 1)
        self.privileged = _privileged.check(env_kwargs.pop("privileged", False))
        render_mode = env_kwargs.pop("render_mode", None)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        speeds = self._per_copy_speeds(flow_speed, B)
        self.config = _core.make_config(flow_speed=speeds[0], **env_kwargs)
        self.flow_speed_range = None if flow_speed_range is None else V.flow_range(flow_speed_range)
        self.max_episode_steps = V.integer("max_episode_steps", max_episode_steps, 1)
        self.parallel = V.boolean("parallel", parallel)
        self.params = self.config.params
        self._sampler = self._param_ranges(randomize_params)
        if self._sampler is None:
            self._batch: BatchState | PerCopyBatch = make_batch(self.config, B, speeds)
        else:
            settings = {k: v for k, v in env_kwargs.items() if k != "params"}
            self._batch = PerCopyBatch(self.config, B, speeds, settings)
        self._param_rngs: list[np.random.Generator | None] = [None] * B
        self.sim = self._batch.sim
        self.control_dt = self.config.control_dt
        self.render_mode = render_mode
        self.obs_names, self.obs_scale = self._batch.obs_names, self._batch.obs_scale
        low, high = _core.observation_bounds(self.obs_names)
        self._rngs: list[np.random.Generator | None] = [None] * B
        self._reset_done = False
        self._renderer: BeamRenderer | None = None
        obs_space: spaces.Space = spaces.Box(low, high, dtype=np.float32)
        if self.privileged:  # training only: each copy's true state beside its observation
            self.privileged_names = _privileged.names(self._batch)
            obs_space = _privileged.space(obs_space, self.privileged_names)
            self._true = np.zeros((B, len(self.privileged_names)), dtype=np.float32)
        super().__init__(
            B, obs_space, spaces.Box(-1.0, 1.0, (n_actions(self.config),), dtype=np.float32)
        )
        if seed is not None:
            self.seed(seed)

    @staticmethod
    def _per_copy_speeds(flow_speed: float | Sequence[float], B: int) -> np.ndarray:
        if np.ndim(flow_speed) == 0:
            return np.full(B, V.nonnegative("flow_speed", flow_speed))
        speeds = [V.nonnegative("flow_speed", u) for u in flow_speed]  # type: ignore[union-attr]
        if len(speeds) != B:
            raise ValueError(f"flow_speed needs one value per copy ({B}), got {len(speeds)}")
        return np.array(speeds)

    def _param_ranges(self, spec: dict[str, Any] | None) -> ParamRanges | None:
        if spec is None:
            return None
        if not isinstance(spec, dict) or "ranges" not in spec or set(spec) - {"ranges", "relative"}:
            raise ValueError("randomize_params must be a dict with 'ranges' (NAME: (low, high)) "
                             f"and optionally 'relative', got {spec!r}")  # fmt: skip
        return ParamRanges(self.config.params, spec["ranges"], spec.get("relative", True))

    def seed(self, seed: int | None = None) -> Sequence[None | int]:
        """Seed copy ``i`` with ``seed + i`` at the next ``reset()`` (SB3 semantics)."""
        if seed is not None:
            seed = V.integer("seed", seed, 0)
        return super().seed(seed)

    # ------------------------------------------------------------- flow speed
    @property
    def flow_speeds(self) -> np.ndarray:
        """Current flow speed of every copy, shape ``(B,)`` (a copy)."""
        return self._batch.buf.U.copy()

    def set_flow_speed(self, u: float, indices: VecEnvIndices = None) -> None:
        """Set the flow speed of the copies ``indices`` (all by default)."""
        u = V.nonnegative("flow_speed", u)
        for i in self._get_indices(indices):
            self._batch.buf.U[i] = u

    # ------------------------------------------------------------- state access
    def get_state(self, index: int) -> dict[str, Any]:
        """Snapshot of copy ``index`` (see ``BeamTMDEnv.get_state``; same format)."""
        i = self._index(index)
        snap = self._batch.get_row(i)
        rng = self._rngs[i]
        snap["rng"] = None if rng is None else rng.bit_generator.state
        if self._sampler is not None:  # the plant is in snap["params"]; later draws here
            prng = self._param_rngs[i]
            snap["params_rng"] = None if prng is None else prng.bit_generator.state
        return snap

    def set_state(self, index: int, state: dict[str, Any]) -> None:
        """Restore copy ``index`` from a snapshot of any copy or of a ``BeamTMDEnv``."""
        i = self._index(index)
        self._batch.set_row(i, state)
        if state.get("rng") is not None:
            self._rngs[i] = _generator(state["rng"])
        if self._sampler is not None and state.get("params_rng") is not None:
            self._param_rngs[i] = _generator(state["params_rng"])

    def _index(self, index: Any) -> int:
        return V.integer("index", index, 0, self.num_envs - 1)

    # ------------------------------------------------------------- episodes
    def _reset_copy(self, i: int, seed: int | None = None, options: dict | None = None) -> None:
        """Start a new episode of copy ``i`` (writes its observation row and reset info)."""
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)
        opts = dict(options or {})
        if self.flow_speed_range is not None and opts.get("flow_speed") is None:
            opts.setdefault("flow_speed_range", self.flow_speed_range)
        plant = None
        if self._sampler is not None:  # as RandomParams: the plant first, on its own stream
            if seed is not None:
                self._param_rngs[i] = params_rng(seed)
            elif self._param_rngs[i] is None:
                self._param_rngs[i] = np.random.default_rng()
            plant = self._sampler.draw(self._param_rngs[i])
            self._batch.set_plant(i, plant)  # type: ignore[union-attr]
        self.reset_infos[i] = self._batch.reset_row(i, self._rngs[i], opts)
        if plant is not None:
            self.reset_infos[i]["params"] = self._sampler.values(plant)  # type: ignore[union-attr]

    def reset(self) -> VecEnvObs:
        for i in range(self.num_envs):
            self._reset_copy(i, self._seeds[i], self._options[i])
        self._reset_seeds()
        self._reset_options()
        return self._observations(range(self.num_envs))

    def step_async(self, actions: np.ndarray) -> None:
        """Check ``actions`` (shape ``(B, 1)`` or ``(B,)``, finite) and hold them.

        Raises before anything is stored, so a bad batch leaves every copy as
        it was (no copy is advanced without the others).
        """
        B = self.num_envs
        if not self._reset_done:
            if not self._batch.started.all():
                raise RuntimeError("reset() must be called before step()")
            self._reset_done = True  # checked once: copies never become unstarted
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(
                f"actions must be an array of shape ({B}, 1), got {actions!r}"
            ) from None
        if self.config.control == "semi-active-kc":
            return self._step_async_kc(a)
        if a.shape not in ((B, 1), (B,)):
            raise ValueError(f"actions must have shape ({B}, 1) or ({B},), got {a.shape}")
        a = a.reshape(B)
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(
                f"actions must be finite; copy {int(bad[0])} got {float(a[bad[0]])!r}"
                + (f" (non-finite copies: {bad.tolist()})" if bad.size > 1 else "")
            )
        self._batch.buf.act[:] = a

    def _step_async_kc(self, a: np.ndarray) -> None:
        """``step_async`` of ``control="semi-active-kc"``: actions ``(B, 2)``, (c, k)."""
        B = self.num_envs
        if a.shape != (B, 2):
            raise ValueError(f"actions must have shape ({B}, 2) (c, k), got {a.shape}")
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        if bad.size:
            raise ValueError(
                f"actions must be finite; copy {int(bad[0])} got {a[bad[0]].tolist()!r}"
            )
        self._batch.put_kc_actions(a)

    def step_wait(self) -> VecEnvStepReturn:
        batch = self._batch
        batch.step(self.parallel)  # step_async let only finite actions through
        terminated = batch.buf.status != 0
        truncated = batch.steps >= self.max_episode_steps
        dones = terminated | truncated
        for i in np.flatnonzero(terminated):
            batch.apply_default_penalty(int(i), self.max_episode_steps)
        infos = [batch.info(i) for i in range(self.num_envs)]
        for info, trunc in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            info["TimeLimit.truncated"] = trunc
        rewards = batch.buf.rew.astype(np.float32)
        if self.privileged:
            return self._step_wait_privileged(rewards, dones, infos)
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = batch.buf.obs[i].copy()
            self._reset_copy(int(i))
        return batch.buf.obs.copy(), rewards, dones, infos

    def _step_wait_privileged(self, rewards, dones, infos) -> VecEnvStepReturn:
        """``step_wait``'s auto-reset with dict observations (``privileged=True``)."""
        obs = self._observations(range(self.num_envs))
        for i in np.flatnonzero(dones):
            i = int(i)
            infos[i]["terminal_observation"] = {k: v[i].copy() for k, v in obs.items()}
            self._reset_copy(i)
        return self._observations(np.flatnonzero(dones)), rewards, dones, infos

    def _observations(self, fresh: Any) -> VecEnvObs:
        """The observations of every copy; with ``privileged`` the copies ``fresh`` re-read."""
        obs = self._batch.buf.obs.copy()
        if not self.privileged:
            return obs
        for i in fresh:
            self._true[i] = _privileged.vector(self._batch, int(i))
        return {_privileged.OBS_KEY: obs, _privileged.PRIVILEGED_KEY: self._true.copy()}

    # ------------------------------------------------------------- VecEnv API
    def close(self) -> None:
        self._renderer = None

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        if self._renderer is None:
            self._renderer = BeamRenderer(self.sim.asm, self.config.eta_ref)
        control = self.config.control
        return [
            self._renderer.frame(*self._batch.frame_args(i), control) for i in range(self.num_envs)
        ]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = list(self._get_indices(indices))
        if attr_name == "flow_speed":
            return [float(self._batch.buf.U[i]) for i in idx]
        if attr_name == "np_random":
            return [self._rngs[i] for i in idx]
        if attr_name == "params" and isinstance(self._batch, PerCopyBatch):
            return [self._batch.plants[i] for i in idx]
        if attr_name in ("render_mode", "config", "params", "obs_names", "obs_scale",
                         "control_dt", "observation_space", "action_space", "sim"):  # fmt: skip
            return [getattr(self, attr_name)] * len(idx)
        raise AttributeError(f"BeamTMDVecEnv copies have no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if attr_name != "flow_speed":
            raise AttributeError(f"only 'flow_speed' can be set per copy, not {attr_name!r}")
        self.set_flow_speed(value, indices)

    def env_method(
        self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs
    ) -> list[Any]:
        idx = list(self._get_indices(indices))
        if method_name == "set_flow_speed":
            self.set_flow_speed(*method_args, indices=idx, **method_kwargs)
            return [None] * len(idx)
        if method_name in _SHARED_METHODS:
            return [getattr(self, method_name)(*method_args, **method_kwargs) for _ in idx]
        raise AttributeError(f"BeamTMDVecEnv copies have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))
