"""Evaluation conditions: plant mismatch, sensor noise, actuator lag, flow ramps, turbulence.

A ``Condition`` says how the evaluated system differs from the one every
controller was designed (tuned, trained) for. ``agents.evaluation.rollout`` applies it
to its batched environment through ``BatchConditions``; ``wrap_env`` applies
the same condition to a single ``BeamTMDEnv`` with the Gymnasium wrappers of
``vivenv.wrappers``. Both draw from the same seeded streams, so copy ``i`` of
an evaluation seeded ``seed`` is the single env reset with ``seed + i`` bit
for bit (``tests/test_conditions.py``). Scales (also in ``docs/evaluation.md``):

- ``params``: plant parameters changed, ``("k", "x", 0.7)`` (k times 0.7) or
  ``("beta", "=", 0.1)`` (beta set to 0.1), applied to each controller's own
  device (``SystemParams``), after the controller was designed. The wake
  coefficients (``delta_w``, ``lam``, ``c_L``, ``Omega_0s``, ``c_D``) and the two
  model-form options ``wake`` (``"uniform"``: one wake oscillator) and
  ``nonlinearity`` (``"stretching"``: mid-plane stretching) are plant
  parameters too; the options only take ``=`` and a name. The
  integration step is then chosen by the env (``dt=None``): a lighter or
  stiffer-damped absorber may need a smaller step (``absorber_step_limit``);
  where the default step is stable, ``dt=None`` picks it.
- ``noise``: std of Gaussian noise added to every measured observation entry
  (not ``action`` nor ``u``), in the observation's own units: ``eta`` in units
  of ``eta_ref`` = 0.0234 (the locked-in bare beam's RMS), rates in units of
  ``eta_ref omega_1`` ... (``vivenv.wrappers.SensorNoise``). White, i.i.d. per
  control step and channel.
- ``lag``: time constant ``tau`` of a first-order lag between the commanded
  and the applied action (dimensionless time; ``vivenv.wrappers.ActuatorLag``).
- ``ramp``: ``(lo, hi, duration)``: the episode warms up at ``lo``, the flow
  speed ramps linearly to ``hi`` over ``duration`` time units from the first
  control step and back to ``lo`` over the next ``duration``, then stays at
  ``lo`` (``FlowSchedule(..., back=True)``). The speed grid is replaced by
  ``(lo,)``.
- ``turbulence``: intensity ``I`` of a flow-speed fluctuation
  ``u(t) = U (1 + I x(t))`` (clipped at 0), ``x`` an Ornstein-Uhlenbeck
  process of unit variance and correlation time ``turbulence_time``
  (``vivenv.wrappers.FlowTurbulence``): exponential autocorrelation
  ``exp(-|s| / T)``, two-sided Lorentzian spectrum ``2 T / (1 + (omega T)**2)``, exact
  update per control step ``x_{k+1} = a x_k + sqrt(1 - a**2) N(0, 1)``,
  ``a = exp(-control_dt / T)``, ``x_0 ~ N(0, 1)``. The warm-up runs at ``U``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.physics.params import NONLINEARITIES, WAKE_MODELS

#: Default correlation time of the turbulence (dimensionless time): about three
#: shedding periods at u = 1 (``2 pi / Omega_0s`` = 0.71), 80 control steps.
TURBULENCE_TIME = 2.0
#: Plant parameters a condition may change by a number (numeric ``SystemParams`` fields).
NUMERIC_FIELDS = ("mu", "r", "c_L", "c_D", "Omega_0s", "lam", "delta_w", "beta", "k", "c",
                  "xi_tmd", "m_a")  # fmt: skip
#: Model-form options a condition may set (``=`` only), with their allowed values.
OPTION_FIELDS = {"wake": WAKE_MODELS, "nonlinearity": NONLINEARITIES}
PLANT_FIELDS = (*NUMERIC_FIELDS, *OPTION_FIELDS)
#: ``--set mr_params=FILE``: the MR damper (``EvalSettings.mr_params``), not a plant change.
MR_PARAMS = "mr_params"
#: ``--set stiffness_recovery=ETA``: the energy store of the feasible spring
#: (``vivenv.envs.stiffness``), a device setting, not a plant change.
STIFFNESS_RECOVERY = "stiffness_recovery"
OPS = ("=", "x")


@dataclass(frozen=True)
class Condition:
    """How the evaluated system differs from the design (see the module docstring).

    Attributes
    ----------
    params : tuple of (name, op, value)
        Plant changes: op ``"x"`` multiplies the design value, ``"="`` sets it;
        ``wake`` and ``nonlinearity`` take ``"="`` and one of their names.
    noise : float
        Sensor-noise std in observation units (``eta_ref`` for ``eta``), >= 0.
    lag : float
        Actuator time constant (dimensionless time), >= 0.
    ramp : (lo, hi, duration) or None
        Flow ramp up and back down (speeds >= 0, duration > 0 time units).
    turbulence : float
        Turbulence intensity ``I`` (std of ``u / U - 1``), in [0, 1].
    turbulence_time : float
        Correlation time ``T`` of the turbulence (dimensionless time), > 0.
    """

    params: tuple[tuple[str, str, float | str], ...] = ()
    noise: float = 0.0
    lag: float = 0.0
    ramp: tuple[float, float, float] | None = None
    turbulence: float = 0.0
    turbulence_time: float = TURBULENCE_TIME

    def __post_init__(self) -> None:
        for item in self.params:
            _check_change(item)
        _check("noise", self.noise, 0.0, 1.0e3)
        _check("lag", self.lag, 0.0, 1.0e3)
        _check("turbulence", self.turbulence, 0.0, 1.0)
        if not math.isfinite(self.turbulence_time) or self.turbulence_time <= 0:
            raise ValueError(
                f"turbulence_time must be finite and > 0, got {self.turbulence_time!r}"
            )
        if self.ramp is not None:
            lo, hi, duration = self.ramp
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo and 0 <= hi):
                raise ValueError(f"ramp speeds must be finite and >= 0, got {self.ramp!r}")
            if not math.isfinite(duration) or duration <= 0:
                raise ValueError(f"ramp duration must be finite and > 0, got {self.ramp!r}")
        self.plant(SystemParams())  # an invalid plant (e.g. beta <= 0) fails here

    @property
    def nominal(self) -> bool:
        return self == Condition()

    def plant(self, design: SystemParams) -> SystemParams:
        """The evaluated plant: ``design`` with the changes of ``params`` applied."""
        changes = {name: value * getattr(design, name) if op == "x" else value
                   for name, op, value in self.params}  # fmt: skip
        return design.replace(**changes) if changes else design

    def env_kwargs(self, kwargs: dict[str, Any]) -> dict[str, Any]:
        """``BeamTMDEnv`` keyword arguments of the plant, from those of a controller."""
        if not self.params:
            return dict(kwargs)
        design = kwargs.get("params") or SystemParams()
        return {**kwargs, "params": self.plant(design), "dt": None}

    def speeds(self, speeds: Sequence[float]) -> tuple[float, ...]:
        """The flow-speed grid under this condition (a ramp starts every episode at ``lo``)."""
        return (float(self.ramp[0]),) if self.ramp is not None else tuple(speeds)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["params"] = [list(p) for p in self.params]
        return out

    def describe(self) -> str:
        """Short human-readable form, e.g. ``k x0.7, noise 0.1``."""
        parts = [f"{n} x{v:g}" if op == "x" else f"{n}={v:g}" if n in NUMERIC_FIELDS
                 else f"{n}={v}" for n, op, v in self.params]  # fmt: skip
        if self.noise:
            parts.append(f"noise {self.noise:g}")
        if self.lag:
            parts.append(f"lag {self.lag:g}")
        if self.ramp is not None:
            parts.append("ramp {:g}:{:g}:{:g}".format(*self.ramp))
        if self.turbulence:
            parts.append(f"turbulence {self.turbulence:g} (T={self.turbulence_time:g})")
        return ", ".join(parts) or "nominal"


def _check_change(item: Any) -> None:
    """ValueError unless ``item`` is a valid ``(name, op, value)`` plant change."""
    if len(item) != 3 or item[0] not in PLANT_FIELDS or item[1] not in OPS:
        raise ValueError(f"plant change must be (name, '='|'x', value) with name in "
                         f"{PLANT_FIELDS}, got {item!r}")  # fmt: skip
    name, op, value = item
    if name in OPTION_FIELDS:
        if op != "=" or value not in OPTION_FIELDS[name]:
            raise ValueError(f"plant change {name} must be ({name!r}, '=', one of "
                             f"{OPTION_FIELDS[name]}), got {item!r}")  # fmt: skip
    elif isinstance(value, (bool, str)) or not math.isfinite(value):
        raise ValueError(f"plant change {name} must be a finite number, got {value!r}")


def _check(name: str, value: float, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} must be in [{lo:g}, {hi:g}], got {value!r}")


def parse_set(text: str) -> tuple[str, str, float | str]:
    """``NAME=VALUE`` or ``NAME=xFACTOR`` -> ``(name, op, value)``; ValueError if malformed.

    ``wake=NAME`` and ``nonlinearity=NAME`` take one of their option names;
    ``stiffness_recovery=ETA`` a number in [0, 1] (a device setting).
    """
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if sep and name == MR_PARAMS:  # the MR damper: checked by settings_of, not a plant change
        if not value:
            raise ValueError(f"{MR_PARAMS}: needs a parameter file or a packaged name")
        return name, "=", value
    if sep and name == STIFFNESS_RECOVERY:
        try:
            eta = float(value)
        except ValueError:
            raise ValueError(f"{name}: not a number: {value!r}") from None
        if not 0.0 <= eta <= 1.0:
            raise ValueError(f"{name}: must be in [0, 1], got {value!r}")
        return name, "=", eta
    if not sep or name not in PLANT_FIELDS:
        raise ValueError(f"expected NAME=VALUE or NAME=xFACTOR with NAME one of "
                         f"{', '.join(PLANT_FIELDS)}, got {text!r}")  # fmt: skip
    if name in OPTION_FIELDS:
        if value not in OPTION_FIELDS[name]:
            raise ValueError(f"{name}: must be one of {', '.join(OPTION_FIELDS[name])}, "
                             f"got {value!r}")  # fmt: skip
        return name, "=", value
    op = "x" if value[:1] in ("x", "*") else "="
    try:
        number = float(value[1:] if op == "x" else value)
    except ValueError:
        raise ValueError(f"{name}: not a number: {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return name, op, number


def parse_ramp(text: str) -> tuple[float, float, float]:
    """``LO:HI:DURATION`` -> floats; ValueError if malformed."""
    parts = text.split(":")
    try:
        lo, hi, duration = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"expected LO:HI:DURATION (three numbers), got {text!r}") from None
    return lo, hi, duration


# ------------------------------------------------------------- single env
def wrap_env(env: Any, condition: Condition) -> Any:
    """``env`` (a ``BeamTMDEnv``, possibly wrapped) under ``condition``'s wrappers.

    The plant change is not a wrapper: build ``env`` with
    ``condition.env_kwargs(kwargs)``. Order (inner to outer): flow schedule,
    turbulence, actuator lag, sensor noise.
    """
    from vivenv.wrappers import ActuatorLag, FlowSchedule, FlowTurbulence, SensorNoise

    if condition.ramp is not None:
        lo, hi, duration = condition.ramp
        env = FlowSchedule(env, start=lo, stop=hi, duration=duration, back=True)
    if condition.turbulence:
        env = FlowTurbulence(env, condition.turbulence, condition.turbulence_time)
    if condition.lag:
        env = ActuatorLag(env, condition.lag)
    if condition.noise:
        env = SensorNoise(env, condition.noise)
    return env


# ------------------------------------------------------------- batched env
class BatchConditions:
    """``condition`` applied to a ``BeamTMDVecEnv`` whose copy ``i`` is seeded ``seed + i``.

    Call ``observe`` on every observation the env returns, ``before_step(k)``
    before step ``k`` (0-based) and ``act`` on the actions. The arithmetic is
    the wrappers' own, element by element, so the results agree bit for bit.
    """

    def __init__(self, condition: Condition, venv: Any, seed: int) -> None:
        from vivenv.envs.config import initial_action
        from vivenv.wrappers import NOISELESS, FlowSchedule, noise_rng, turbulence_rng

        self.c, self.venv = condition, venv
        B, cfg = venv.num_envs, venv.config
        self.base = venv.flow_speeds
        dt = float(cfg.control_dt)
        self.schedule = None
        if condition.ramp is not None:
            lo, hi, duration = condition.ramp
            self.schedule = FlowSchedule.profile(lo, hi, round(duration / dt), back=True)
        if condition.noise:
            std = np.full(len(venv.obs_names), condition.noise, dtype=np.float64)
            std[[i for i, n in enumerate(venv.obs_names) if n in NOISELESS]] = 0.0
            self.std = std.astype(np.float32)
            self.noise_rngs = [noise_rng(seed + i) for i in range(B)]
        if condition.turbulence:
            self.turb_rngs = [turbulence_rng(seed + i) for i in range(B)]
            self.a = math.exp(-dt / condition.turbulence_time)
            self.b = math.sqrt(1.0 - self.a * self.a)
            self.x = np.array([r.standard_normal() for r in self.turb_rngs])
        if condition.lag:
            self.alpha = -math.expm1(-dt / condition.lag)
            self.applied = np.full(B, float(initial_action(cfg)))

    def observe(self, obs: np.ndarray) -> np.ndarray:
        if not self.c.noise:
            return obs
        noise = np.stack([r.standard_normal(obs.shape[1:], dtype=np.float32)
                          for r in self.noise_rngs])  # fmt: skip
        return obs + self.std * noise

    def before_step(self, k: int) -> None:
        if self.schedule is None and not self.c.turbulence:
            return
        u = np.full(self.venv.num_envs, self.schedule(k)) if self.schedule else self.base.copy()
        if self.c.turbulence:
            u = np.maximum(u * (1.0 + self.c.turbulence * self.x), 0.0)
            z = np.array([r.standard_normal() for r in self.turb_rngs])
            self.x = self.a * self.x + self.b * z
        if not self.c.turbulence:
            self.venv.set_flow_speed(float(u[0]))
            return
        for i, ui in enumerate(u.tolist()):
            self.venv.set_flow_speed(ui, [i])

    def act(self, action: np.ndarray) -> np.ndarray:
        if not self.c.lag:
            return action
        a = np.asarray(action, dtype=np.float64).reshape(len(self.applied), -1)
        cmd = np.clip(a[:, 0], -1.0, 1.0)
        self.applied = self.applied + self.alpha * (cmd - self.applied)
        if a.shape[1] == 1:
            return self.applied.astype(np.float32).reshape(-1, 1)
        # semi-active-kc: the damper lags; the spring has its own rate limit (k_rate)
        return np.column_stack([self.applied, a[:, 1]]).astype(np.float32)
