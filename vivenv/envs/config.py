"""The environments' settings: ``EnvConfig``, its validation and the integration step limits.

``BeamTMDEnv`` (one system) and ``BeamTMDVecEnv`` (many copies) use this one
implementation: the keyword arguments are validated into an ``EnvConfig``
(``make_config``), whose integration step keeps within the absorber's
stability limit (``absorber_step_limit``). The pieces that read a config
live a floor below, in modules that do not import this one: the action maps
(``actions``), the observation layout (``observation``), the reset draws
(``reset``) and the variable spring (``stiffness``); their public names are
re-exported here, so ``vivenv.envs.config.action_to_damping`` and the like
keep working. The per-step control mapping, reward and observation are
computed by the compiled step (``vivenv.envs.row_step``). The model never
imports gymnasium; this module does not either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .. import validation as V
from ..physics.params import ABSORBERS, SystemParams
from ..physics.presets import preset
from . import stiffness as S
from .actions import (  # noqa: F401  (re-exported: the maps' historical home)
    DAMPING_MAPS,
    action_of_damping,
    action_to_command,
    action_to_damping,
    action_to_force,
    command_of_action,
    command_to_action,
    damping_of_action,
    damping_to_action,
    force_to_action,
    initial_action,
)
from .observation import (  # noqa: F401  (re-exported)
    SENSOR_NAMES,
    WAKE_SCALE,
    observation_bounds,
    observation_layout,
)
from .reset import (  # noqa: F401  (re-exported)
    RESET_OPTIONS,
    WAKE_AMPLITUDE_RANGE,
    draw_reset,
    passive_controls,
)

CONTROL_MODES = ("semi-active", "active", "semi-active-kc")
#: The absorber's damper (``device``): the ideal variable dashpot, or the
#: modified Bouc-Wen MR damper of ``vivenv.physics.mr_damper`` in the beam's
#: units (``mr_scaling.default_scaling``; ``docs/model.md`` 9.6).
DEVICES = ("viscous", "mr")
#: With ``device="mr"`` the damper's pre-yield dashpot ``c1`` (18.1 at full
#: command) is coupled explicitly, once per integration step: the step is
#: kept below the RK4 limit of a dashpot this many times ``c1``
#: (``absorber_step_limit``; 0.00625 by default, four steps per interval).
MR_COUPLING_FACTOR = 2.0


class EnvIds(NamedTuple):
    """The registered environment ids (``import vivenv`` registers them)."""

    #: the semi-active damper ``c`` in [0.05, 5], linear in the action (results/main)
    default: str = "vivenv/BeamTMD-v0"
    #: the wide damper of ``V1_KWARGS``: ``c`` in [0.05, 18] on a log map
    wide: str = "vivenv/BeamTMDWide-v0"
    #: the wide damper's former id, an alias of the same spec (committed runs name it)
    wide_alias: str = "vivenv/BeamTMD-v1"


ENV_IDS = EnvIds()
#: What ``vivenv/BeamTMDWide-v0`` (alias ``vivenv/BeamTMD-v1``) changes against
#: ``vivenv/BeamTMD-v0``: a semi-active range that
#: covers the best constant damping at every flow speed of the robustness
#: suite on the Den Hartog spring (u = 0.35-2.2: from c ~ 0.03 at u = 0.8 to
#: the top of the range at u >= 1.4, where a stiffer damper keeps gaining),
#: spread evenly in ratio (log map). The top, 18, is what the explicit
#: absorber term allows at the default step (``absorber_step_limit``).
V1_KWARGS = {"c_min": 0.05, "c_max": 18.0, "damping_map": "log"}
#: RK4's stability bound on a real negative eigenvalue times the step.
RK4_REAL_BOUND = 2.785
#: A given ``dt`` is refused only this far above ``absorber_step_limit``: the
#: bound is sufficient, not necessary (measured divergence sets in at 1.13-1.4
#: times it, ``docs/model.md`` 5.5); in between, a divergence is still caught
#: and reported by the step. ``dt=None`` keeps within the bound itself.
STEP_LIMIT_MARGIN = 1.25
OBSERVATION_MODES = ("sensors", "full")

#: Reward scale: the rms of ``eta(1/2)`` of the bare beam (default preset,
#: ``absorber="none"``) at the peak of its lock-in range. Measured with
#: ``Simulator(SystemParams(absorber="none")).simulate(300.0, u)`` from the
#: default initial state, steady half, on u = 0.90, 0.95, ..., 1.45: the rms
#: peaks at u = 1.20-1.25 at 0.0234 (max |eta| 0.0334, so rms = max / 1.43,
#: close to the harmonic max / sqrt(2)); the same three digits with
#: dt = 5e-3 (ETDRK4) and dt = 0.025/13 (the earlier Lawson RK4). A
#: locked-in bare beam therefore scores about -1 per step
#: (``tests/test_env.py``); at the default u = 1.0 (rms 0.0192) about -0.67.
ETA_REF = 0.0234

DEFAULT_CONTROL_DT = 0.025
#: Default integration step of the environments: two ETDRK4 steps per
#: control interval. With a damper switching between c_min and c_max the
#: midspan response differs from a 40-steps-per-interval reference by
#: 6.6e-4 of its amplitude over 30 time units (2.6e-4 at ``DEFAULT_DT`` =
#: 5e-3), far below the model's own uncertainty, for 2.5 times the speed.
ENV_DT = 0.0125
#: Limits on one control interval: ``control_dt`` in time units and the
#: number of integration steps it takes (a larger interval is not a control
#: problem any more, and one step would block for minutes).
MAX_CONTROL_DT = 100.0
MAX_SUB_STEPS = 100_000
#: Episode length of the registered ``vivenv/BeamTMD-v0`` (its TimeLimit).
DEFAULT_MAX_EPISODE_STEPS = 1000
#: Default failure penalty per step not played: twice the per-step cost of
#: the locked-in bare beam (about 1 with the default ``ETA_REF``).
FAILURE_COST_PER_STEP = 2.0
# A control interval is a whole number of steps dt if the ratio is within this.
_WHOLE_TOL = 1e-9


@dataclass(frozen=True)
class EnvConfig:
    """Validated environment settings (see ``BeamTMDEnv`` for their meaning).

    ``params.absorber`` already carries the ``absorber`` override; ``dt`` is
    the integration step actually used and ``n_sub = control_dt / dt``.
    ``failure_penalty=None`` is the default penalty that grows with the steps
    not played (``remaining_steps_penalty``).
    """

    params: SystemParams
    control: str
    flow_speed: float
    control_dt: float
    observation: str
    include_flow_speed: bool
    c_min: float
    c_max: float
    damping_map: str
    F_max: float
    stroke_limit: float | None
    eta_ref: float
    effort_weight: float
    dt: float
    n_sub: int
    warmup: float
    failure_penalty: float | None
    # The variable spring of control="semi-active-kc" (``vivenv.envs.stiffness``).
    k_min: float = S.K_MIN
    k_max: float = S.K_MAX
    stiffness_map: str = "log"
    k_rate: float | None = S.K_RATE
    device: str = "viscous"
    stiffness_passive: bool = False
    stiffness_recovery: float = 1.0
    # device="mr": the damper in SI (``physics.mr_params.MRDamperParams``); None otherwise.
    mr_params: Any = None

    @property
    def tmd(self) -> bool:
        return self.params.absorber == "tmd"

    @property
    def n_warmup(self) -> int:
        """Warm-up steps: ``warmup / dt`` rounded up (1e-9 tolerance), so >= ``warmup`` passes."""
        ratio = self.warmup / self.dt
        return max(0, math.ceil(ratio - _WHOLE_TOL * max(ratio, 1.0)))


def _resolve_params(params: SystemParams | str | None, absorber: str) -> SystemParams:
    V.choice("absorber", absorber, ABSORBERS)
    if params is None:
        params = SystemParams()
    elif isinstance(params, str):
        params = preset(params)
    elif not isinstance(params, SystemParams):
        raise TypeError(f"params must be a SystemParams, a preset name or None, got {params!r}")
    return params if params.absorber == absorber else params.replace(absorber=absorber)


def absorber_step_limit(params: SystemParams, c_top: float) -> float:
    """Largest integration step the explicit absorber damping ``c_top`` allows.

    The dashpot acts on the relative velocity, whose Jacobian has the rate
    ``c (1/beta + Phi/m)``, ``Phi = sum_n phi_n(xi_tmd)**2``, ``m = 1 + m_a``
    (``docs/model.md`` §5.5); RK4 needs ``dt`` times it below 2.785. The bound
    is conservative (measured divergence sets in 10-40 % above it). ``inf``
    without absorber or damping.
    """
    if params.absorber != "tmd" or c_top <= 0.0:
        return math.inf
    n = np.arange(1, params.n_modes + 1)
    phi = 2.0 * float(np.sum(np.sin(n * math.pi * params.xi_tmd) ** 2))
    return RK4_REAL_BOUND / (c_top * (1.0 / params.beta + phi / (1.0 + params.m_a)))


def _resolve_dt(control_dt: float, dt: float | None, h_max: float = math.inf) -> tuple[float, int]:
    """Integration step and sub-steps per control interval.

    ``dt=None`` picks the largest step not above ``ENV_DT`` nor the absorber
    limit ``h_max`` that divides ``control_dt``; a given ``dt`` above
    ``h_max`` is an error.
    """
    if dt is None:
        n_sub = max(1, math.ceil(control_dt / min(ENV_DT, h_max) - _WHOLE_TOL))
        return control_dt / n_sub, n_sub
    dt = V.positive("dt", dt)
    if dt > STEP_LIMIT_MARGIN * h_max:
        raise ValueError(
            f"dt={dt!r} is far above the stability limit {h_max:.4g} of the absorber damping "
            f"(docs/model.md 5.5); use dt <= {h_max:.4g}, dt=None, or a smaller c_max"
        )
    ratio = control_dt / dt
    n_sub = round(ratio)
    if n_sub < 1 or abs(ratio - n_sub) > _WHOLE_TOL * ratio:
        raise ValueError(
            f"control_dt={control_dt!r} must be a whole number of integration steps "
            f"dt={dt!r} (ratio {ratio:.9g}); pass dt=None to choose it automatically"
        )
    return control_dt / n_sub, n_sub


def make_config(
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
    k_min: float = S.K_MIN,
    k_max: float = S.K_MAX,
    stiffness_map: str = "log",
    k_rate: float | None = S.K_RATE,
    device: str = "viscous",
    stiffness_passive: bool = False,
    stiffness_recovery: float = 1.0,
    mr_model: str | None = None,
    mr_params: Any = None,
) -> EnvConfig:
    """Validate the environment's keyword arguments (ValueError / TypeError)."""
    p = _resolve_params(params, absorber)
    V.choice("device", device, DEVICES)
    mr_si = _mr_damper(device, mr_model, mr_params)
    V.choice("control", control, CONTROL_MODES)
    V.choice("observation", observation, OBSERVATION_MODES)
    if not isinstance(include_flow_speed, (bool, np.bool_)):
        raise TypeError(f"include_flow_speed must be a bool, got {include_flow_speed!r}")
    c_min = V.nonnegative("c_min", c_min)
    c_max = V.positive("c_max", c_max)
    if c_max <= c_min:
        raise ValueError(f"c_max must be > c_min={c_min!r}, got {c_max!r}")
    V.choice("damping_map", damping_map, DAMPING_MAPS)
    if damping_map == "log" and c_min <= 0.0:
        raise ValueError(f"damping_map='log' needs c_min > 0, got c_min={c_min!r}")
    if stroke_limit is not None:
        stroke_limit = V.positive("stroke_limit", stroke_limit)
    control_dt = V.positive("control_dt", control_dt)
    if control_dt > MAX_CONTROL_DT:
        raise ValueError(f"control_dt must be <= {MAX_CONTROL_DT} time units, got {control_dt!r}")
    c_top = max(p.c, c_max if control in ("semi-active", "semi-active-kc") else 0.0)
    h_max = absorber_step_limit(p, c_top)
    kc = S.validate(k_min, k_max, stiffness_map, k_rate)
    stiffness_passive = S.check_passive(stiffness_passive, control)
    stiffness_recovery = S.check_recovery(stiffness_recovery, stiffness_passive)
    if control == "semi-active-kc":
        h_k = S.spring_step_limit(p, max(kc[1], p.k), c_min, c_top)
        if h_k < h_max and isinstance(dt, (int, float)) and dt > STEP_LIMIT_MARGIN * h_k:
            raise ValueError(
                f"dt={dt!r} is far above the stability limit {h_k:.4g} of the absorber spring "
                f"k_max={kc[1]!r} (docs/model.md 5.5); use dt <= {h_k:.4g}, dt=None, or a "
                f"smaller k_max"
            )
        h_max = min(h_max, h_k)
    if device == "mr":
        h_max, dt = _mr_step_limit(p, control, dt, mr_si)
    dt_used, n_sub = _resolve_dt(control_dt, dt, h_max)
    if n_sub > MAX_SUB_STEPS:
        raise ValueError(
            f"control_dt={control_dt!r} takes {n_sub} integration steps of dt={dt_used!r}, "
            f"more than {MAX_SUB_STEPS}; use a smaller control_dt or a larger dt"
        )
    if failure_penalty is not None:
        failure_penalty = V.nonnegative("failure_penalty", failure_penalty)
    return EnvConfig(
        params=p,
        control=control,
        flow_speed=V.nonnegative("flow_speed", flow_speed),
        control_dt=control_dt,
        observation=observation,
        include_flow_speed=bool(include_flow_speed),
        c_min=c_min,
        c_max=c_max,
        damping_map=damping_map,
        F_max=V.positive("F_max", F_max),
        stroke_limit=stroke_limit,
        eta_ref=V.positive("eta_ref", eta_ref),
        effort_weight=V.nonnegative("effort_weight", effort_weight),
        dt=dt_used,
        n_sub=n_sub,
        warmup=V.nonnegative("warmup", warmup, V.MAX_WARMUP),
        failure_penalty=failure_penalty,
        k_min=kc[0],
        k_max=kc[1],
        stiffness_map=kc[2],
        k_rate=kc[3],
        device=device,
        stiffness_passive=stiffness_passive,
        stiffness_recovery=stiffness_recovery,
        mr_params=mr_si,
    )


def _mr_damper(device: str, model: str | None, spec: Any) -> Any:
    """The MR damper (SI) of ``mr_model`` / ``mr_params`` (``mr_params.resolve_params``)."""
    from ..physics.mr_params import MODELS, resolve_params

    if device != "mr":
        if model is not None or spec is not None:
            raise ValueError(f"mr_model / mr_params need device='mr', got device={device!r}")
        return None
    damper = resolve_params(spec)
    if model is not None and V.choice("mr_model", model, MODELS) != damper.model:
        raise ValueError(f"mr_model={model!r} but mr_params is a {damper.model!r} damper")
    return damper


def _mr_step_limit(
    p: SystemParams, control: str, dt: float | None, damper: Any = None
) -> tuple[float, float | None]:
    """Step limit of the MR damper's explicit coupling, and the step to resolve.

    The default ``dt`` (``ENV_DT``) means the device's own default: the
    largest step within the limit that divides ``control_dt`` (``dt=None``).
    """
    from ..physics.mr_scaling import scaling_of

    if control != "semi-active":
        raise ValueError(f"device='mr' needs control='semi-active', got control={control!r}")
    if p.absorber != "tmd":
        raise ValueError(f"device='mr' needs an absorber, got absorber={p.absorber!r}")
    mr = scaling_of(damper).params
    c1_top = mr.coefficients(mr.v_max)[2]
    return absorber_step_limit(p, MR_COUPLING_FACTOR * c1_top), (None if dt == ENV_DT else dt)


def remaining_steps_penalty(steps: int, max_episode_steps: int) -> float:
    """The default failure penalty after ``steps`` steps of an episode.

    ``FAILURE_COST_PER_STEP * (max_episode_steps - steps)``, at least 0: a
    terminating step forfeits twice the bare beam's locked-in cost for every
    step it leaves unplayed, so ending an episode early never pays against
    continuing at up to twice that cost per step.
    """
    return FAILURE_COST_PER_STEP * max(int(max_episode_steps) - int(steps), 0)


def config_for_plant(
    params: SystemParams | str, flow_speed: float, settings: dict[str, Any], auto_dt: bool
) -> EnvConfig:
    """``make_config(params=params, flow_speed=flow_speed, **settings)`` for a changed plant.

    ``auto_dt=True``: if the env's ``dt`` is too large for the new plant's absorber
    (``absorber_step_limit``), make_config picks a stable one (``dt=None``) instead of
    raising. Used by ``BeamTMDEnv.set_params`` and the per-copy plants of
    ``BeamTMDVecEnv(randomize_params=...)``, so both build the same configuration.
    """
    try:
        return make_config(params=params, flow_speed=flow_speed, **settings)
    except ValueError as err:
        # make_config's own step-limit check decides; only then pick a stable step
        if not (auto_dt and "stability limit" in str(err)):
            raise
        return make_config(params=params, flow_speed=flow_speed, **{**settings, "dt": None})
