"""Gymnasium environment: vortex-induced vibration of a beam with a controllable damper."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .. import validation as V
from ..physics.params import SystemParams
from . import config as _core
from . import privileged as _privileged
from . import stiffness as _stiffness
from .batch import AX_ACTION
from .batch_mr import make_batch
from .config import DEFAULT_CONTROL_DT, DEFAULT_MAX_EPISODE_STEPS, ENV_DT, ETA_REF
from .render import BeamRenderer, HumanViewer
from .stiffness import K_MAX, K_MIN, K_RATE, n_actions

RENDER_MODES = ("human", "rgb_array")


def _generator(bit_state: dict[str, Any]) -> np.random.Generator:
    """A generator in the saved ``bit_generator.state`` (any numpy bit generator)."""
    try:
        bitgen = getattr(np.random, bit_state["bit_generator"])()
        bitgen.state = bit_state
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ValueError(f"state['rng'] is not a numpy bit-generator state: {err}") from None
    return np.random.Generator(bitgen)


class ActionMaps:
    """Action <-> damping / force conversions of an env holding an ``EnvConfig``.

    Shared by ``BeamTMDEnv`` and ``vivenv.vector.BeamTMDVecEnv`` (whose copies
    all use one config); the maps themselves live in ``vivenv.envs.config``.
    """

    config: _core.EnvConfig

    def action_to_damping(self, a: float) -> float:
        """Semi-active damping ``c`` of action ``a`` (clipped to [-1, 1])."""
        return _core.action_to_damping(self.config, a)

    def damping_to_action(self, c: float) -> float:
        """Action giving damping ``c`` (clipped to [-1, 1])."""
        return _core.damping_to_action(self.config, c)

    def action_to_force(self, a: float) -> float:
        """Active force ``F = a F_max`` of action ``a`` (clipped to [-1, 1])."""
        return _core.action_to_force(self.config, a)

    def force_to_action(self, F: float) -> float:
        """Action giving force ``F`` (clipped to [-1, 1])."""
        return _core.force_to_action(self.config, F)

    def action_to_stiffness(self, a: float) -> float:
        """Spring ``k`` of stiffness action ``a`` (semi-active-kc; clipped to [-1, 1])."""
        return _stiffness.action_to_stiffness(self.config, a)

    def stiffness_to_action(self, k: float) -> float:
        """Stiffness action giving spring ``k`` (clipped to [-1, 1])."""
        return _stiffness.stiffness_to_action(self.config, k)

    def action_to_command(self, a: float) -> float:
        """MR command ``v = v_max (a + 1) / 2`` [V] of action ``a`` (``device="mr"``)."""
        return _core.action_to_command(self.config, a)

    def command_to_action(self, v: float) -> float:
        """Action giving the MR command ``v`` [V] (clipped to [-1, 1])."""
        return _core.command_to_action(self.config, v)


class BeamTMDEnv(ActionMaps, gym.Env):
    r"""Suppress the vortex-induced vibration of a beam with a tuned mass damper.

    ## Description

    A simply supported viscoelastic Euler-Bernoulli beam in a cross flow of
    dimensionless speed ``u`` is driven by a van der Pol wake oscillator
    (Facchinetti et al. 2004, acceleration coupling); near lock-in
    (shedding frequency ``Omega_0s u`` close to the first natural frequency
    ``omega_1 = pi**2 / sqrt(1 + m_a)``) it vibrates at a few per cent of
    its span. A tuned mass damper (TMD) at ``xi_tmd`` is controlled:
    ``control="semi-active"`` sets its damping ``c`` (a variable damper, as an
    MR damper: it can only dissipate); ``control="active"`` adds an actuator
    force ``F`` between beam and mass with the damping fixed at ``params.c``.
    The model (Galerkin sine modes, von Karman axial force, Kelvin-Voigt
    damping, wake at collocation points) is ``vivenv.physics.model``; one step
    advances it by ``control_dt`` with the controls held, in one call into
    compiled code. Everything is dimensionless (lengths in spans, time in
    ``T = l**2 sqrt(rho A / E I)``).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``; values outside are clipped.

    | Num | Action | Min | Max | semi-active                         | active        |
    |-----|--------|-----|-----|-------------------------------------|---------------|
    | 0   | a      | -1  | 1   | ``c = c_min + t (c_max - c_min)`` (a) | ``F = a F_max`` |

    (a) ``t = (a + 1)/2``; with ``damping_map="log"``: ``c = c_min (c_max/c_min)**t``.

    ``F`` acts +F on the absorber mass and -F on the beam. With
    ``absorber="none"`` the action is accepted and has no effect.

    ``control="semi-active-kc"`` (a variable-stiffness absorber,
    ``vivenv.envs.stiffness``, ``docs/model.md`` 1.6): ``Box(-1, 1, (2,))``,
    ``(a_c, a_k)``; ``a_c`` sets ``c`` as semi-active, ``a_k`` the spring
    ``k`` on ``[k_min, k_max]`` by the same map (``stiffness_map``, log by
    default), the applied ``k`` moving at most ``k_rate * control_dt`` per
    step. The observation gains a last entry ``k_action`` (the applied ``k``
    as an action) and ``info`` the keys ``stiffness`` (applied ``k``),
    ``stiffness_work`` (``0.5 (k_new - k_old) stroke**2`` at the start of
    the interval: work done on the absorber by changing its spring) and
    ``stiffness_work_total`` (summed since the reset).
    ``stiffness_passive=True`` makes the spring energy-feasible: softenings
    always apply, a stiffening only as far as the energy earlier softenings
    took out pays for it, so ``stiffness_work_total <= 0`` after every step
    (``vivenv.envs.stiffness.feasible_spring``); False (default) is the ideal
    spring, which may feed energy in. ``stiffness_recovery=eta`` (in [0, 1],
    default 1, needs ``stiffness_passive=True``) keeps only ``eta`` of what a
    softening releases: a softening credits the budget with ``eta`` times its
    energy, a stiffening debits it fully, so the gross sums since the reset
    ``info["stiffness_work_in"] <= -eta * info["stiffness_work_out"]`` (the
    sums of the positive and of the negative ``stiffness_work``) after every
    step; with ``eta = 0`` the spring can only soften.

    ## Observation Space

    ``Box(float32)``; each entry is a physical quantity divided by a fixed
    scale (``obs * env.obs_scale`` gives it back; names in ``env.obs_names``;
    ``omega_1 = params.omega_1``). The physical channels are bounded only by
    float32's range (``+-3.4e38``, ``observation.UNBOUNDED``: no amplitude
    bound can be guaranteed, e.g. under active forcing); ``action`` lies in
    [-1, 1] and ``u`` in [0, 3.4e38].

    | Num  | Name        | Quantity                              | Scale                  |
    |------|-------------|---------------------------------------|------------------------|
    | 0    | eta         | midspan displacement ``eta(1/2)``     | ``eta_ref``            |
    | 1    | eta_dot     | midspan velocity                      | ``eta_ref omega_1``    |
    | 2    | eta_ddot    | midspan acceleration (a)              | ``eta_ref omega_1**2`` |
    | 3    | stroke      | ``zeta - eta(xi_tmd)`` (b)            | ``eta_ref``            |
    | 4    | stroke_rate | its rate (b)                          | ``eta_ref omega_1``    |
    | 5    | action      | last applied, clipped action (c)      | 1                      |
    | 6 .. | y_n         | modal displacements, n = 1..N (d)     | ``eta_ref``            |
    |      | y_dot_n     | modal velocities (d)                  | ``eta_ref omega_1``    |
    |      | zeta        | absorber displacement (d)             | ``eta_ref``            |
    |      | zeta_dot    | absorber velocity (d)                 | ``eta_ref omega_1``    |
    |      | q_j         | wake variables, j = 1..Nw (d)         | 2 (free limit cycle)   |
    |      | q_dot_j     | their rates (d)                       | ``2 omega_1``          |
    | last | u           | flow speed (e)                        | 1                      |

    (a) the exact ``f(x)`` at the interval end, with the damper force of the
    held control (an accelerometer reading). (b) 0 without absorber. (c) at
    reset: the passive ``params.c`` as an action (semi-active) or 0 (active).
    (d) ``observation="full"`` only (6 + 2N + 2 + 2Nw entries: 92 by
    default, N = 10 modes and Nw = 32 wake points). (e)
    ``include_flow_speed=True`` only.

    **Privileged information (training only).** ``privileged=True`` makes
    the observation a ``Dict``: ``"obs"``, the Box above (the same array bit
    for bit), and ``"privileged"``, the true model state (the state vector,
    for ``device="mr"`` also the damper states ``(z, y, u_f)``, then ``u``;
    unscaled float32; names in ``env.privileged_names``), exactly
    ``get_state()``'s ``x`` (``mr``) and ``flow_speed``. A deployed
    controller cannot measure it (the wake, the modal state): use it for
    critics and teachers, never as a policy's input
    (``vivenv.envs.privileged``). Nothing else changes.

    ## Rewards

    ``r = -mean_interval[(eta(1/2) / eta_ref)**2] - effort_weight (F / F_max)**2``,
    the mean over the integration steps of the control interval; the effort
    term only with ``control="active"`` and an absorber. ``eta_ref`` defaults
    to 0.0234, the rms midspan displacement of the locked-in bare beam (see
    ``vivenv.envs.config.ETA_REF``), so the uncontrolled bare beam at the peak of
    lock-in scores about -1 per step.

    A terminating step also pays a failure penalty: every reward is negative,
    so without one, failing on purpose pays (a stroke limit broken at step 18
    returns about -2 against -577 for ``a = 0``). The default
    ``failure_penalty=None`` subtracts ``2 (T - k)`` at step ``k`` of ``T``:
    twice a locked-in bare beam's per-step cost for every step not played, so
    failing never pays against continuing at up to twice that cost. ``T`` is
    ``self.spec.max_episode_steps``, else the registered id's, else 1000; a
    ``max_episode_steps`` given to ``gym.make`` stays in its TimeLimit, unseen
    (for another length pass a float, e.g. ``2.0 * T``: a fixed penalty).

    ## Starting State

    Beam and absorber at rest; every wake variable at ``q = A cos(phi)``,
    ``q' = -A Omega_0s u sin(phi)`` with ``A ~ U(0.05, 0.15)``,
    ``phi ~ U(0, 2 pi)`` drawn from ``self.np_random``; then ``warmup`` time
    units (rounded up to whole steps ``dt``) are simulated with the passive
    damping ``params.c`` and no force. The default ``warmup=0`` starts from
    rest: the vibration builds up over the first 150-350 steps (to 90 % at
    u = 1; 15-35 % of an episode), a transient that is part of the default
    task. For training use ``warmup=25.0`` (as ``agents`` evaluate), which
    starts every episode from the developed vibration.
    ``reset(options=...)`` accepts ``flow_speed`` (set u), ``flow_speed_range``
    ``(low, high)`` or ``flow_speed_values`` (draw u from ``np_random`` before
    the state; used by ``vivenv.wrappers.RandomFlowSpeed``) and ``state`` (an
    explicit initial state vector). A flow speed set by ``set_flow_speed`` or
    a reset option persists until changed.

    ## Episode End

    Termination only on real failure, with ``info["termination_reason"]``:
    ``"stroke_limit"`` (``|stroke|`` exceeded ``stroke_limit``: checked at
    every integration step, dt, i.e. at the ``control_dt / dt`` sub-step ends
    of the interval, 2 by default; a peak between them goes unseen) or
    ``"diverged"`` (the integration became non-finite; the state is rolled
    back to the start of the interval). Truncation after
    ``max_episode_steps=1000`` steps (25 time units) by gymnasium's TimeLimit.
    ``info`` holds ``eta_mid``, ``damping`` (c applied), ``force`` (F
    applied), ``power`` (mean power dissipated by the damper over the
    interval), ``actuator_power``, ``stroke``, ``flow_speed`` and ``time``
    (since the first observation).

    ## Arguments

    All keyword-only: ``params`` (``SystemParams``, preset name or None),
    ``control`` ("semi-active" | "active" | "semi-active-kc"), ``absorber`` ("tmd" | "none",
    overrides ``params.absorber``), ``flow_speed`` (1.0), ``control_dt``
    (0.025; a whole number of integration steps, at most 100 time units and
    1e5 steps), ``observation`` ("sensors" | "full"), ``include_flow_speed``
    (False), ``c_min`` (0.05), ``c_max`` (5.0), ``damping_map`` ("linear" |
    "log"), ``F_max`` (0.5),
    ``stroke_limit`` (None), ``eta_ref`` (0.0234), ``effort_weight`` (0.1),
    ``dt`` (integration step, ``ENV_DT`` = 0.0125: two ETDRK4 steps per
    control interval, within 7e-4 of a fine reference with a switching
    damper, see ``vivenv.envs.config.ENV_DT``; ``control_dt`` must be a whole
    number of it, else ValueError; a step above the stability limit of the
    explicit absorber damping, ``config.absorber_step_limit``, is refused
    too; None picks the largest step within both that divides
    ``control_dt``), ``warmup`` (0.0, at most 1e4),
    ``failure_penalty`` (None, see Rewards), ``k_min`` (5), ``k_max`` (150),
    ``stiffness_map`` ("log"), ``k_rate`` (20 per time unit; None: no limit;
    these four act with ``control="semi-active-kc"`` only), ``stiffness_passive``
    (False; True needs ``control="semi-active-kc"``), ``privileged`` (False;
    see Observation Space), ``render_mode`` (None |
    "rgb_array": a 240 x 480 x 3 uint8 frame of the deflected beam, drawn
    ``exaggeration`` times its true displacement (factor printed in the
    frame, 3 by default), the absorber, ``u``, ``c`` or ``F`` and ``t`` |
    "human": the same frame in a matplotlib window).

    ``device`` ("viscous" | "mr"): the absorber's damper. "viscous" (default)
    is the ideal variable dashpot above. "mr" is the modified Bouc-Wen MR
    damper of ``vivenv.physics.mr_damper`` in the beam's units
    (``mr_scaling.default_scaling()``: full command 5.0 equivalent damping
    at the reference stroke, time constant 0.38 control intervals); it needs
    ``control="semi-active"`` and an absorber. The action sets the coil
    command ``v = v_max (a + 1) / 2``, ``v_max = 2.25`` V
    (``action_to_command``); the damper force replaces the dashpot term
    (the spring ``k`` stays); the damper's states ``(z, y, u_f)`` are
    integrated with the model (``vivenv.physics.kernels_mr``: operator
    splitting, ``docs/model.md`` 9.6) and are part of ``get_state``. The
    default ``dt`` then means the device's own, 0.00625 (four steps per
    interval); the warm-up runs at command 0 and the episode starts there
    (action -1). The observation gains a last entry ``damper_force`` (the
    measured force over the device's force capacity); ``info`` adds
    ``command``, ``damper_force``, ``filtered_command`` and
    ``mean_damper_force`` (``damping`` and ``force`` are 0). Batched copies
    are stepped row by row (not in SoA tiles). ``mr_params`` (None: the
    published damper, Spencer et al. 1997) takes another damper: a
    parameter file of ``vivenv damper fit`` (SI), a packaged name
    (``"identified-bouc-wen"``, ``"identified-bouc-wen-asym"``: identified
    on a measured record, ``docs/model.md`` 9.7) or an SI ``MRDamperParams``;
    it is scaled to the beam as the published one is (``mr_scaling``).
    ``mr_model`` ("bouc-wen" | "bouc-wen-asym"), if given, must be the
    model of that damper.

    In fresh processes (e.g. SB3's ``SubprocVecEnv`` workers) use the id
    ``"vivenv:vivenv/BeamTMD-v0"``: gymnasium then imports vivenv, which
    registers the environment.

    >>> import gymnasium as gym
    >>> import vivenv
    >>> env = gym.make("vivenv/BeamTMD-v0", flow_speed=1.2, control="semi-active")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> obs.shape, env.unwrapped.obs_names[0]
    ((6,), 'eta')

    ## Version History

    * v0: initial version (``c`` in [0.05, 5], linear map).
    * v1: the semi-active range ``c`` in [0.05, 18] on a log map
      (``vivenv.envs.config.V1_KWARGS``): it covers the best constant
      damping at every flow speed from u = 0.35 to 2.2 on the Den Hartog
      spring (0.03 at u = 0.8 up to the top of the range above u = 1.4;
      c = 5 was 25 % short there); 18 is the largest the explicit absorber
      term allows at the default step (``config.absorber_step_limit``). A
      single real MR damper spans a ratio of 10-100, not 360
      (``vivenv.physics.mr_damper`` models one). Everything else as v0.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": round(1 / DEFAULT_CONTROL_DT)}

    def __init__(
        self,
        *,
        params: SystemParams | str | None = None,
        control: str = "semi-active",
        absorber: str = "tmd",
        flow_speed: float = 1.0,
        control_dt: float = DEFAULT_CONTROL_DT,
        observation: str = "sensors",
        include_flow_speed: bool = False,
        c_min: float = 0.05,
        c_max: float = 5.0,
        damping_map: str = "linear",
        F_max: float = 0.5,
        stroke_limit: float | None = None,
        eta_ref: float = ETA_REF,
        effort_weight: float = 0.1,
        dt: float | None = ENV_DT,
        warmup: float = 0.0,
        failure_penalty: float | None = None,
        render_mode: str | None = None,
        k_min: float = K_MIN,
        k_max: float = K_MAX,
        stiffness_map: str = "log",
        k_rate: float | None = K_RATE,
        device: str = "viscous",
        privileged: bool = False,
        stiffness_passive: bool = False,
        stiffness_recovery: float = 1.0,
        mr_model: str | None = None,
        mr_params: Any = None,
    ) -> None:
        self.privileged = _privileged.check(privileged)
        self._settings = dict(
            control=control, absorber=absorber, control_dt=control_dt, observation=observation,
            include_flow_speed=include_flow_speed, c_min=c_min, c_max=c_max,
            damping_map=damping_map, F_max=F_max, stroke_limit=stroke_limit, eta_ref=eta_ref,
            effort_weight=effort_weight, dt=dt, warmup=warmup, failure_penalty=failure_penalty,
        )  # fmt: skip
        self._settings.update(k_min=k_min, k_max=k_max, stiffness_map=stiffness_map, k_rate=k_rate)
        if device != "viscous":  # only then: the settings of a viscous env stay as they were
            self._settings["device"] = device
        if stiffness_passive is not False:  # likewise: the default settings are unchanged
            self._settings["stiffness_passive"] = stiffness_passive
        if type(stiffness_recovery) not in (int, float) or stiffness_recovery != 1.0:  # likewise
            self._settings["stiffness_recovery"] = stiffness_recovery
        if mr_model is not None or mr_params is not None:  # device="mr": the damper
            self._settings.update(mr_model=mr_model, mr_params=mr_params)
        cfg = _core.make_config(params=params, flow_speed=flow_speed, **self._settings)
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}"
            )
        self.config = cfg
        self.params = cfg.params
        self._batch = make_batch(cfg, 1, np.array([cfg.flow_speed]))
        self.sim = self._batch.sim
        self.control_dt = cfg.control_dt
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / cfg.control_dt}
        self.obs_names: tuple[str, ...] = self._batch.obs_names
        self.obs_scale: np.ndarray = self._batch.obs_scale
        low, high = _core.observation_bounds(self.obs_names)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n_actions(cfg),), dtype=np.float32)
        if self.privileged:  # training only: the true state beside the observation
            self.privileged_names = _privileged.names(self._batch)
            self.observation_space = _privileged.space(self.observation_space,
                                                       self.privileged_names)  # fmt: skip
        self._renderer: BeamRenderer | None = None
        self._viewer: HumanViewer | None = None
        self._started = False

    # ------------------------------------------------------------- flow speed
    @property
    def flow_speed(self) -> float:
        """Current dimensionless flow speed ``u``."""
        return float(self._batch.buf.U[0])

    def set_flow_speed(self, u: float) -> None:
        """Set ``u`` (>= 0) from the next step on; it persists across resets."""
        self._batch.buf.U[0] = V.nonnegative("flow_speed", u)

    # ------------------------------------------------------------- state
    @property
    def state(self) -> np.ndarray:
        """A copy of the model state, shape ``(n_state,)`` (layout in ``vivenv.physics.model``)."""
        return self._batch.buf.X[0].copy()

    @property
    def time(self) -> float:
        """Time since the first observation of the episode."""
        return int(self._batch.steps[0]) * self.control_dt

    @property
    def last_action(self) -> float:
        """The last applied (clipped) action, as in the ``action`` observation."""
        return float(self._batch.buf.aux[0, AX_ACTION])

    def set_params(self, params: SystemParams | str, *, auto_dt: bool = False) -> None:
        """Change the plant (e.g. domain randomisation); takes effect at the next reset.

        Every other setting stays; the configuration is validated again (the
        step limit of the absorber damping may pick another ``dt`` if ``dt``
        was None; ``auto_dt=True`` lets it pick one when the env's ``dt`` is
        too large for the new plant, instead of raising). The observation
        layout must stay the same (with ``observation="full"``, ``n_modes``,
        ``n_wake`` and ``wake`` are fixed); its scales follow ``omega_1`` of
        the new plant.
        """
        cfg = _core.config_for_plant(params, self.flow_speed, self._settings, auto_dt)
        batch = make_batch(cfg, 1, np.array([self.flow_speed]))
        if batch.obs_names != self.obs_names:
            raise ValueError(
                f"set_params must keep the observation layout ({len(self.obs_names)} entries), "
                f"got {len(batch.obs_names)}: keep n_modes, n_wake and wake"
            )
        self.config, self.params, self._batch = cfg, cfg.params, batch
        self.sim = batch.sim
        self.obs_scale = batch.obs_scale
        self._renderer = None
        self._started = False

    def get_state(self) -> dict[str, Any]:
        """A snapshot that ``set_state`` restores exactly (copies; picklable).

        The model state, flow speed, last action, observation, step count and
        the random generator's state (which later resets draw from). A
        restored env continues bit for bit as the original would have,
        whatever its ``warmup``: nothing is re-simulated.
        """
        snap = self._batch.get_row(0)
        snap["rng"] = self.np_random.bit_generator.state
        return snap

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a ``get_state`` snapshot (of an env with the same settings)."""
        self._batch.set_row(0, state)
        if state.get("rng") is not None:
            self.np_random = _generator(state["rng"])
        self._started = True

    # ------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray | dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        info = self._batch.reset_row(0, self.np_random, options)
        self._started = True
        if self.render_mode == "human":
            self.render()
        obs = self._batch.buf.obs[0].copy()
        return (self._with_privileged(obs) if self.privileged else obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        batch = self._batch
        if not self._started:
            raise RuntimeError("reset() must be called before step()")
        if action is None or isinstance(action, (str, bytes)):
            raise TypeError(f"action must be an array of shape {self.action_space.shape}, "
                            f"got {action!r}")  # fmt: skip
        try:
            if self.config.control == "semi-active-kc":
                batch.put_kc_actions(np.asarray(action, dtype=np.float64).reshape(2))
            else:
                batch.buf.act[:] = action
        except (TypeError, ValueError) as err:
            shape = self.action_space.shape
            raise ValueError(f"action must be an array of shape {shape}, got {action!r}") from err
        try:
            status = batch.step() and int(batch.buf.status[0])
        except ValueError:
            raise ValueError(f"action must be finite, got {action!r}") from None
        if status:
            batch.apply_default_penalty(0, self._episode_steps())
        info = batch.info(0)
        if self.render_mode == "human":
            self.render()
        obs = batch.buf.obs[0].copy()
        if self.privileged:
            obs = self._with_privileged(obs)
        return obs, float(batch.buf.rew[0]), bool(status), False, info

    def _with_privileged(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """The ``privileged=True`` observation: ``obs`` and the true state (``get_state``'s)."""
        true_state = _privileged.vector(self._batch, 0)
        return {_privileged.OBS_KEY: obs, _privileged.PRIVILEGED_KEY: true_state}

    def _episode_steps(self) -> int:
        """Episode length ``T`` of the default failure penalty (see Rewards)."""
        # gym.make (Gymnasium 1.x) sets a spec without max_episode_steps: ask the registry.
        T = None if self.spec is None else self.spec.max_episode_steps
        if T is None and self.spec is not None and self.spec.id in gym.registry:
            T = gym.registry[self.spec.id].max_episode_steps
        return DEFAULT_MAX_EPISODE_STEPS if T is None else int(T)

    def render(self) -> np.ndarray | None:
        """An ``(240, 480, 3)`` uint8 frame (``"rgb_array"``) or a window (``"human"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = BeamRenderer(self.sim.asm, self.config.eta_ref)
        frame = self._renderer.frame(*self._batch.frame_args(0), self.config.control)
        if self.render_mode == "rgb_array":
            return frame
        if self._viewer is None:
            self._viewer = HumanViewer(self.metadata["render_fps"])
        self._viewer.show(frame)
        return None

    def close(self) -> None:
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_viewer"] = None  # a matplotlib window does not pickle
        return state
