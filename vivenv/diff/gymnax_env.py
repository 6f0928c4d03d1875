"""``BeamTMDGymnax``: the semi-active env as a gymnax environment (pure JAX, ``jit`` / ``vmap``).

The env's physics is the twin's (``vivenv.diff.twin.interval``: the numba step's
arithmetic, held to it by ``tests/test_diff_parity.py``); around it this module
restates what ``vivenv.envs.row_step.step_row`` and ``vivenv.envs.batch`` do
around the kernel, so an episode of ``BeamTMDGymnax(**kw)`` is an episode of
``gym.make("vivenv/BeamTMD-v0", **kw)`` (``tests/test_diff_gymnax.py``: the
same ``eta_mid`` within 1e-9 of its largest value over 1000 steps from the same
state and actions, the same float32 observations and rewards):

- the observation: the five sensors at the interval's end (``eta_ddot`` the
  exact acceleration with the held damping), the applied action, then the
  ``"full"`` state and ``u`` if asked, each times ``1 / scale`` of
  ``envs.observation.observation_layout``, cast to float32;
- the reward ``-mean_eta2 / eta_ref**2`` (mean over the sub-step ends; the
  semi-active env has no effort term), float32 as ``BeamTMDVecEnv``'s;
- the reset: ``u`` (fixed, or uniform in a range), the wake at amplitude
  ``U(0.05, 0.15)`` and phase ``U(0, 2 pi)``, beam and absorber at rest
  (``envs.reset.draw_reset``), then ``warmup`` time units with the passive
  damping ``params.c`` (``envs.batch.BatchState.reset_row``); the draws use
  the JAX key, so they are not numpy's numbers (the same distributions);
- the episode end: truncation after ``max_episode_steps`` (``EnvParams``);
  termination on divergence, as ``step_row``'s: the state became non-finite,
  left the twin's table of frozen levels (``twin.LEVELS``: an amplitude of
  the order of the span, where the numba step diverges too), the
  observation left float32 or the cost ``row_step.MAX_COST``: the state is
  rolled back to the interval's start, observed there (never a NaN), and
  the step costs ``min(eta**2 / eta_ref**2, MAX_COST)`` plus the failure
  penalty (``failure_penalty``, default ``2 (T - k)`` at step ``k`` of ``T``,
  ``config.remaining_steps_penalty``). A warm-up that diverged ends the
  episode at its first step, as the numba env's. A non-finite action,
  which the numba env refuses with a ValueError, cannot raise under
  ``jit``: it ends the episode the same way, state untouched, the last
  action kept.

Everything that changes lives in ``EnvState``, everything a learner may vary
under ``vmap`` (the flow speed, its range, the episode length) in
``EnvParams``; the env object holds only the validated settings and the
twin's constant arrays. ``state_from_snapshot`` builds an ``EnvState`` from a
numba env's ``get_state()``; ``reset_to`` starts (and warms up) from a given
model state. gymnax's auto-reset ``step`` computes every copy's reset at
every step (with ``warmup > 0``, the whole warm-up); ``step_batch`` is
``vmap(step)`` with the resets computed only on steps where one is due.
"""

from __future__ import annotations

import functools
import inspect
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from gymnax.environments import environment, spaces

from .. import validation as V
from ..envs import config as C
from ..envs.row_step import AX_ACTION, AX_DAMPING, MAX_COST, N_AUX
from ..physics.model import M_PHI_MID, assemble
from . import twin as T

#: Largest finite float32: an observation entry beyond it marks a divergence.
_F32_MAX = float(np.finfo(np.float32).max)
#: Keyword arguments of ``BeamTMDVecEnv`` / ``gym.make`` the functional env refuses, and why.
_REFUSED = {
    "n_envs": "vmap the env's functions over copies instead",
    "seed": "the JAX key passed to reset seeds an episode",
    "parallel": "jit and vmap decide the parallelism",
    "randomize_params": "per-copy plants are not supported",
}


@struct.dataclass
class EnvState(environment.EnvState):
    """Everything an episode's future depends on (a pytree; ``time``: steps since reset).

    ``x``: the model state (float64, ``physics.model.state_offsets`` layout);
    ``flow_speed``: ``u`` of the episode; ``action``: the last applied,
    clipped action (the observation's ``action``); ``damping``: the damping
    held over the last interval (at reset the passive ``params.c``), which
    the observed acceleration includes; ``warmup_diverged``: the reset's
    warm-up diverged (the next step terminates); ``diverged``: the last step
    diverged and was rolled back (``is_terminal``).
    """

    x: jax.Array
    flow_speed: jax.Array
    action: jax.Array
    damping: jax.Array
    warmup_diverged: jax.Array
    diverged: jax.Array


@struct.dataclass
class EnvParams(environment.EnvParams):
    """What may vary per copy under ``vmap`` (a pytree).

    ``max_steps_in_episode``: truncation (the Gymnasium env's
    ``max_episode_steps``, 1000); ``flow_speed``: ``u`` of every episode,
    unless ``flow_speed_low`` and ``flow_speed_high`` are both set (not NaN):
    then each reset draws ``u ~ U(flow_speed_low, flow_speed_high)`` with its
    key (as ``BeamTMDVecEnv(flow_speed_range=...)``).
    """

    max_steps_in_episode: int = C.DEFAULT_MAX_EPISODE_STEPS
    flow_speed: float = 1.0
    flow_speed_low: float = math.nan
    flow_speed_high: float = math.nan


def _config(kwargs: dict[str, Any]) -> C.EnvConfig:
    """``make_config`` of the env keyword arguments, refusing what the twin does not model."""
    allowed = set(inspect.signature(C.make_config).parameters)
    for name, value in kwargs.items():
        if name in _REFUSED:
            raise ValueError(f"{name}={value!r} is not an argument of BeamTMDGymnax: "
                             f"{_REFUSED[name]}")  # fmt: skip
        if name == "privileged" and value is not False:
            raise ValueError(f"privileged={value!r} is not supported by BeamTMDGymnax: "
                             "the state is EnvState.x")  # fmt: skip
        if name == "render_mode" and value is not None:
            raise ValueError(f"render_mode={value!r} is not supported by BeamTMDGymnax: "
                             "only None")  # fmt: skip
        if name not in allowed | {"privileged", "render_mode"}:
            known = sorted(allowed | {"flow_speed_range", "max_episode_steps"})
            raise ValueError(f"{name!r} is not a keyword argument of the env; allowed: {known}")
    kw = {k: v for k, v in kwargs.items() if k not in ("privileged", "render_mode")}
    control = kw.get("control", "semi-active")
    if control != "semi-active":
        raise ValueError(f"control={control!r} is not supported by BeamTMDGymnax "
                         "(the twin models the semi-active damper): use 'semi-active'")  # fmt: skip
    device = kw.get("device", "viscous")
    if device != "viscous":
        raise ValueError(f"device={device!r} is not supported by BeamTMDGymnax "
                         "(the twin models the viscous damper): use 'viscous'")  # fmt: skip
    if kw.get("stroke_limit") is not None:
        raise ValueError(f"stroke_limit={kw['stroke_limit']!r} is not supported by "
                         "BeamTMDGymnax (the twin does not track the stroke between "
                         "sub-steps): use None")  # fmt: skip
    return C.make_config(**kw)


class BeamTMDGymnax(environment.Environment):
    """The semi-active beam-TMD env as a gymnax environment (module docstring).

    Parameters
    ----------
    flow_speed_range : (low, high), optional
        Each reset draws ``u ~ U(low, high)`` (``EnvParams.flow_speed_low``,
        ``flow_speed_high`` of ``default_params``).
    max_episode_steps : int
        Truncation (``EnvParams.max_steps_in_episode``), 1000 by default.
    **env_kwargs
        The keyword arguments of ``gym.make("vivenv/BeamTMD-v0", ...)`` /
        ``BeamTMDVecEnv`` (validated by ``envs.config.make_config``):
        ``flow_speed``, ``params``, ``observation``, ``include_flow_speed``,
        ``c_min``, ``c_max``, ``damping_map`` (``V1_KWARGS`` for v1),
        ``warmup``, ``dt``, ``eta_ref``, ``failure_penalty`` ... Only
        ``control="semi-active"`` with ``device="viscous"`` and no
        ``stroke_limit``; a refused or unknown argument is a one-line
        ValueError.

    Examples
    --------
    >>> import jax
    >>> from vivenv.diff import BeamTMDGymnax
    >>> env = BeamTMDGymnax(flow_speed_range=(0.8, 1.4))
    >>> obs, state = env.reset(jax.random.key(0))
    >>> obs.shape, obs.dtype
    ((6,), dtype('float32'))
    """

    _supports_transition_gradients = True

    def __init__(
        self,
        *,
        flow_speed_range: tuple[float, float] | None = None,
        max_episode_steps: int = C.DEFAULT_MAX_EPISODE_STEPS,
        **env_kwargs: Any,
    ) -> None:
        super().__init__()
        cfg = _config(env_kwargs)
        self.config = cfg
        self.flow_speed_range = None if flow_speed_range is None else V.flow_range(flow_speed_range)
        self.max_episode_steps = V.integer("max_episode_steps", max_episode_steps, 1)
        self.spec = T.step_spec(cfg)
        self.model = T.twin_model(cfg.params, self.spec)
        asm = assemble(cfg.params)
        self.n_state = asm.n_state
        self._sl_q, self._sl_qd = asm.sl_q, asm.sl_qd
        self.obs_names, self.obs_scale = C.observation_layout(cfg, asm)
        self.control_dt = cfg.control_dt
        self._inv_scale = 1.0 / self.obs_scale  # as the numba step: value * (1 / scale)
        self._c_passive, _ = C.passive_controls(cfg)
        self._a_reset = float(C.initial_action(cfg))
        self._n_warmup = cfg.n_warmup
        self._penalty = cfg.failure_penalty

    # ------------------------------------------------------------- gymnax API
    @property
    def default_params(self) -> EnvParams:
        low, high = self.flow_speed_range or (math.nan, math.nan)
        return EnvParams(max_steps_in_episode=self.max_episode_steps,
                         flow_speed=self.config.flow_speed, flow_speed_low=low,
                         flow_speed_high=high)  # fmt: skip

    @property
    def name(self) -> str:
        return "BeamTMDGymnax"

    @property
    def num_actions(self) -> int:
        return 1

    def action_space(self, params: EnvParams | None = None) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (1,), jnp.float32)

    def observation_space(self, params: EnvParams | None = None) -> spaces.Box:
        low, high = C.observation_bounds(self.obs_names)
        return spaces.Box(jnp.asarray(low), jnp.asarray(high), (len(self.obs_names),),
                          jnp.float32)  # fmt: skip

    def reset_env(self, key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
        """A new episode: ``u``, the wake's amplitude and phase drawn with ``key``, warm-up."""
        k_u, k_amp, k_phase = jax.random.split(key, 3)
        low = jnp.asarray(params.flow_speed_low, jnp.float64)
        high = jnp.asarray(params.flow_speed_high, jnp.float64)
        ranged = ~(jnp.isnan(low) | jnp.isnan(high))
        low, high = jnp.where(ranged, low, 0.0), jnp.where(ranged, high, 0.0)
        drawn = jax.random.uniform(k_u, (), jnp.float64, low, high)
        u = jnp.where(ranged, drawn, jnp.asarray(params.flow_speed, jnp.float64))
        amp = jax.random.uniform(k_amp, (), jnp.float64, *C.WAKE_AMPLITUDE_RANGE)
        phase = jax.random.uniform(k_phase, (), jnp.float64, 0.0, 2.0 * math.pi)
        x0 = jnp.zeros(self.n_state)
        x0 = x0.at[self._sl_q].set(amp * jnp.cos(phase))
        x0 = x0.at[self._sl_qd].set(-amp * self.config.params.Omega_0s * u * jnp.sin(phase))
        return self.reset_to(x0, u)

    def step_env(
        self, key: jax.Array, state: EnvState, action: Any, params: EnvParams
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, dict[str, jax.Array]]:
        """One control interval (``row_step.step_row``); no reset, no time limit."""
        tm, spec = self.model, self.spec
        raw = jnp.asarray(action, jnp.float64).reshape(())
        good_action = jnp.isfinite(raw)
        a = jnp.where(good_action, jnp.clip(raw, -1.0, 1.0), state.action)
        u = state.flow_speed
        x_new, out = T.interval(tm, spec, state.x, u, a)
        c = T.damping_of_action(spec, a) if spec.tmd else jnp.zeros(())
        e2 = self.config.eta_ref**2
        cost = out.mean_eta2 / e2
        v_new, obs_ok = self._measure(x_new, u, c, a)
        ok = out.finite & obs_ok & (cost <= MAX_COST) & good_action
        x = jnp.where(ok, x_new, state.x)
        v_back, _ = self._measure(state.x, u, c, a)
        v = jnp.where(ok, v_new, v_back)
        eta = tm.modal[M_PHI_MID] @ x[: spec.n_modes]
        cost = jnp.where(ok, cost, jnp.minimum(eta * eta / e2, MAX_COST))
        terminated = ~ok | state.warmup_diverged
        time = state.time + 1
        if self._penalty is None:  # config.remaining_steps_penalty
            T_max = jnp.asarray(params.max_steps_in_episode)
            penalty = C.FAILURE_COST_PER_STEP * jnp.maximum(T_max - time, 0)
        else:
            penalty = self._penalty
        cost = cost + jnp.where(terminated, penalty, 0.0)
        new = state.replace(x=x, action=a, damping=c, time=time,
                            warmup_diverged=jnp.zeros((), bool), diverged=terminated)  # fmt: skip
        info = {
            "eta_mid": eta,
            "damping": c,
            "power": jnp.where(ok, out.power, 0.0),
            "flow_speed": u,
            "diverged": ~ok,
        }
        obs, new = self._apply_transition_gradient_policy(self._obs32(v), new)
        return obs, new, (-cost).astype(jnp.float32), terminated, info

    @functools.partial(jax.jit, static_argnames=("self",))
    def step_batch(
        self, keys: jax.Array, state: EnvState, action: Any, params: EnvParams | None = None
    ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
        """``jax.vmap(env.step)`` over a batch, computing the resets only when one is due.

        ``keys`` (B,), ``state`` and ``action`` (B, 1) batched; ``params``
        shared or batched. The result is ``vmap(env.step)``'s (same keys, same
        numbers), but gymnax's ``step`` computes a reset for every copy at
        every step, which with ``warmup > 0`` integrates the warm-up each
        step; here the batch computes its resets (all copies, kept where an
        episode ended) only on steps where some episode ended
        (``lax.cond`` on the batch, outside any ``vmap``).
        """
        params = self.default_params if params is None else params
        B = keys.shape[0]
        params = jax.tree.map(lambda p: jnp.broadcast_to(jnp.asarray(p), (B,)), params)
        k_step, k_reset = jax.vmap(jax.random.split, out_axes=1)(keys)
        obs_st, st, reward, terminated, info = jax.vmap(self.step_env)(k_step, state, action,
                                                                      params)  # fmt: skip
        truncated = jax.vmap(self.is_truncated)(st, params)
        done = terminated | truncated

        def with_resets(_):
            obs_re, st_re = jax.vmap(self.reset_env)(k_reset, params)

            def pick(new, old):
                return jnp.where(done.reshape((B,) + (1,) * (new.ndim - 1)), new, old)

            return jax.tree.map(pick, (obs_re, st_re), (obs_st, st))

        obs, st_out = jax.lax.cond(jnp.any(done), with_resets, lambda _: (obs_st, st), None)
        info = {**info, "terminated": terminated, "truncated": truncated,
                "final_observation": obs_st}  # fmt: skip
        return obs, st_out, reward, terminated, truncated, info

    def get_obs(self, state: EnvState, params: EnvParams | None = None, key: Any = None):
        """The float32 observation of ``state`` (what reset and step return with it)."""
        v, _ = self._measure(state.x, state.flow_speed, state.damping, state.action)
        return self._obs32(v)

    def is_terminated(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """The last step diverged (rolled back): the episode is over (not the time limit)."""
        return state.diverged

    def is_terminal(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """``is_terminated`` (gymnax's legacy name)."""
        return state.diverged

    # ------------------------------------------------------------- starting states
    def reset_to(self, x0: Any, flow_speed: Any) -> tuple[jax.Array, EnvState]:
        """``(obs, state)`` of an episode from model state ``x0`` at ``u = flow_speed``.

        As the numba env's ``reset(options={"state": x0, "flow_speed": u})``:
        ``warmup`` time units with the passive damping follow (jittable; the
        warm-up is a ``lax.scan`` of ``config.n_warmup`` integration steps).
        """
        x0 = jnp.asarray(x0, jnp.float64)
        u = jnp.asarray(flow_speed, jnp.float64)
        c = jnp.asarray(self._c_passive, jnp.float64)
        x, ok = x0, jnp.ones((), bool)
        if self._n_warmup > 0:

            def sub_step(carry, _):
                x, ok = carry
                x, in_table = T.etd_step(self.model, self.spec, x, u, c, 0.0)
                return (x, ok & in_table), None

            (x, ok), _ = jax.lax.scan(sub_step, (x0, ok), None, length=self._n_warmup)
            ok = ok & jnp.all(jnp.isfinite(x))
            x = jnp.where(ok, x, x0)  # a diverged warm-up is put back (batch._warm_up)
        state = EnvState(time=jnp.zeros((), jnp.int32), x=x, flow_speed=u,
                         action=jnp.asarray(self._a_reset, jnp.float64), damping=c,
                         warmup_diverged=~ok, diverged=jnp.zeros((), bool))  # fmt: skip
        return self.get_obs(state), state

    def state_from_snapshot(self, snapshot: dict[str, Any]) -> EnvState:
        """The ``EnvState`` of a numba env's ``get_state()`` snapshot (same settings).

        ``BeamTMDEnv.get_state()`` or ``BeamTMDVecEnv.get_state(i)``: the model
        state, flow speed, the applied (clipped) action and damping of its
        last step or reset (``aux``), step count and a pending warm-up
        divergence; the random generator's state has no
        counterpart (the JAX key replaces it).
        """
        x = np.asarray(snapshot["x"], dtype=np.float64)
        if x.shape != (self.n_state,) or not np.all(np.isfinite(x)):
            raise ValueError(f"snapshot['x'] must be {self.n_state} finite numbers, got "
                             f"shape {x.shape}")  # fmt: skip
        aux = np.asarray(snapshot["aux"], dtype=np.float64)
        if aux.shape != (N_AUX,):
            raise ValueError(f"snapshot['aux'] must have shape ({N_AUX},), got {aux.shape}: "
                             "pass what get_state() returned")  # fmt: skip
        u = V.nonnegative("snapshot['flow_speed']", snapshot["flow_speed"])
        return EnvState(
            time=jnp.asarray(V.integer("snapshot['steps']", snapshot["steps"], 0), jnp.int32),
            x=jnp.asarray(x),
            flow_speed=jnp.asarray(u, jnp.float64),
            action=jnp.asarray(aux[AX_ACTION], jnp.float64),  # applied, clipped (measure_row)
            damping=jnp.asarray(aux[AX_DAMPING], jnp.float64),
            warmup_diverged=jnp.asarray(bool(snapshot.get("warmup_diverged", False))),
            diverged=jnp.asarray(int(snapshot.get("status", 0)) != 0 and snapshot["steps"] > 0),
        )

    # ------------------------------------------------------------- measurement
    def _measure(self, x, u, c, a):
        """The observation in float64 (``row_step.measure_row``) and whether it fits float32."""
        s = self._inv_scale
        parts = [T.sensors(self.model, self.spec, x, u, c) * s[:5], a[None]]
        j = 6
        if self.config.observation == "full":
            parts.append(x * s[j : j + self.n_state])
            j += self.n_state
        if self.config.include_flow_speed:
            parts.append((u * s[j])[None])
        obs = jnp.concatenate(parts)
        checked = jnp.abs(jnp.concatenate([obs[:5], obs[6:]]))
        return obs, jnp.all(checked <= _F32_MAX)

    @staticmethod
    def _obs32(v):
        """``v`` as float32, entries beyond its range clipped, NaN as 0 (``row_step._put``)."""
        v = jnp.where(jnp.isnan(v), 0.0, jnp.clip(v, -_F32_MAX, _F32_MAX))
        return v.astype(jnp.float32)
