"""Classical controllers with stable-baselines3's ``predict`` interface.

Every controller is a small object with

- ``env_kwargs``: the ``BeamTMDEnv`` keyword overrides it needs (the device:
  ``params``, ``absorber``, ``control``), from which the evaluator builds
  its environment;
- ``bind(env)``: reads the sensor layout (``obs_names``, ``obs_scale``) and the
  action ranges of the environment (a ``gymnasium.Env`` or an SB3 ``VecEnv``);
- ``predict(obs, state=None, episode_start=None, deterministic=True)``:
  ``obs`` of shape ``(n_obs,)`` or ``(B, n_obs)`` gives ``(action, None)`` with
  ``action`` of shape ``(1,)`` or ``(B, 1)``, like an SB3 policy.

Passive absorbers run on the active environment with zero force, so their
damping is exactly ``params.c`` (it may lie outside the semi-active range).
Sign conventions (``vivenv.physics.model``): the stroke rate ``v_rel = zeta' - eta'``
is the absorber's velocity relative to the beam, the damper force on the
beam is ``c v_rel`` and an actuator force ``F`` acts ``+F`` on the mass and
``-F`` on the beam.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.envs.config import V1_KWARGS, EnvConfig
from vivenv.envs.config import damping_to_action as config_damping_to_action

#: Sensors the classical laws read (names of ``BeamTMDEnv.obs_names``).
REQUIRED_SENSORS = ("eta", "eta_dot", "stroke_rate")
GROUNDHOOK_SIGNALS = ("velocity", "displacement", "hybrid")


@dataclass(frozen=True)
class EnvInfo:
    """What a controller needs to know about the environment it acts on.

    Attributes
    ----------
    obs_names : tuple of str
        Names of the observation entries.
    obs_scale : ndarray, shape (n_obs,)
        ``obs * obs_scale`` are the physical (dimensionless-model) values.
    c_min, c_max : float
        Semi-active damping range: action -1 gives ``c_min``, +1 gives ``c_max``.
    F_max : float
        Active force bound: action +-1 gives force +-``F_max``.
    omega_1 : float
        First natural frequency of the bare beam in fluid.
    control : str
        "semi-active" (the action sets ``c``) or "active" (the action sets ``F``).
    control_dt : float
        Control interval (dimensionless time).
    """

    obs_names: tuple[str, ...]
    obs_scale: np.ndarray
    c_min: float
    c_max: float
    F_max: float
    omega_1: float
    control: str
    control_dt: float
    config: EnvConfig

    def index(self, name: str) -> int:
        if name not in self.obs_names:
            raise ValueError(f"observation has no sensor {name!r}; it has {self.obs_names}")
        return self.obs_names.index(name)


def env_info(env: Any) -> EnvInfo:
    """Read an ``EnvInfo`` from a (wrapped) ``BeamTMDEnv`` or an SB3 ``VecEnv``."""
    if hasattr(env, "get_attr") and hasattr(env, "num_envs"):

        def get(name: str) -> Any:
            return env.get_attr(name, [0])[0]

    else:

        def get(name: str) -> Any:
            return getattr(env.unwrapped, name)

    # The ranges live on the env's validated config (``BeamTMDEnv.config``).
    cfg = get("config")
    return EnvInfo(
        obs_names=tuple(get("obs_names")),
        obs_scale=np.asarray(get("obs_scale"), dtype=float),
        c_min=float(cfg.c_min),
        c_max=float(cfg.c_max),
        F_max=float(cfg.F_max),
        omega_1=float(cfg.params.omega_1),
        control=str(cfg.control),
        control_dt=float(cfg.control_dt),
        config=cfg,
    )


def damping_to_action(c: np.ndarray, info: EnvInfo) -> np.ndarray:
    """Actions giving the damping ``c`` on the env of ``info`` (its map; clipped)."""
    return np.asarray(config_damping_to_action(info.config, np.asarray(c, float)))


class Controller:
    """Base class: handles binding and the SB3 ``predict`` shapes.

    Subclasses implement ``_act(phys)`` mapping physical observations
    ``(B, n_obs)`` to actions ``(B,)``.
    """

    name = "controller"
    #: ``BeamTMDEnv`` keyword overrides this controller needs.
    env_kwargs: dict[str, Any]

    def __init__(self, env_kwargs: dict[str, Any] | None = None) -> None:
        self.env_kwargs = dict(env_kwargs or {})
        self.info: EnvInfo | None = None

    def bind(self, env: Any) -> Controller:
        """Read the sensor layout and ranges of ``env``; returns ``self``."""
        self.info = env_info(env)
        for sensor in self._sensors():
            self.info.index(sensor)
        return self

    def _sensors(self) -> tuple[str, ...]:
        return ()

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions for one observation ``(n_obs,)`` or a batch ``(B, n_obs)``."""
        if self.info is None:
            raise RuntimeError(f"{self.name}: call bind(env) before predict()")
        obs = np.asarray(observation, dtype=float)
        if obs.ndim not in (1, 2) or obs.shape[-1] != len(self.info.obs_names):
            raise ValueError(
                f"observation must have shape (n_obs,) or (B, n_obs) with "
                f"n_obs={len(self.info.obs_names)}, got {obs.shape}"
            )
        batch = np.atleast_2d(obs) * self.info.obs_scale
        # (B,) for one action entry, (B, 2) for semi-active-kc (agents.kc_laws)
        action = self._act(batch).astype(np.float32).reshape(batch.shape[0], -1)
        return (action[0] if obs.ndim == 1 else action), None

    def _act(self, phys: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _col(self, phys: np.ndarray, name: str) -> np.ndarray:
        assert self.info is not None
        return phys[:, self.info.index(name)]

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description (law and its constants)."""
        return {"name": self.name}


class ZeroAction(Controller):
    """Constant zero action: the bare beam or a passive absorber.

    With ``absorber="none"`` the action has no effect; with
    ``control="active"`` zero force leaves the absorber passive with its
    own damping ``params.c``.
    """

    def __init__(self, name: str, env_kwargs: dict[str, Any]) -> None:
        super().__init__(env_kwargs)
        self.name = name

    def _act(self, phys: np.ndarray) -> np.ndarray:
        return np.zeros(phys.shape[0])

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "law": "passive"}
        params = self.env_kwargs.get("params")
        if isinstance(params, SystemParams):
            out.update(beta=params.beta, k=params.k, c=params.c)
        if self.env_kwargs.get("absorber") == "none":
            out["law"] = "no absorber"
        return out


def passive(name: str, params: SystemParams) -> ZeroAction:
    """A passive TMD with ``params``' ``beta, k, c`` (active env, zero force)."""
    return ZeroAction(name, {"params": params, "control": "active"})


def no_absorber(params: SystemParams | None = None) -> ZeroAction:
    """The bare beam."""
    return ZeroAction("none", {"params": params or SystemParams(), "absorber": "none"})


class Groundhook(Controller):
    """Semi-active groundhook law on a variable damper.

    The ideal groundhook force on the beam is ``-g x`` with ``x`` the
    structure's velocity (``signal="velocity"``) or ``omega_1`` times its
    displacement (``"displacement"``, so ``g`` keeps damping units), or a
    mix of the two, ``x = cos(a) eta' + sin(a) omega_1 eta`` (``"hybrid"``,
    a phase-shifted switching signal; not one of the classical laws). A damper
    can only give ``c v_rel``, so:

    - on-off: ``c = c_high`` when ``v_rel * x <= 0`` (the damper force then
      opposes ``x``), else ``c_low``;
    - continuous: ``c = clip(-g x / v_rel, c_low, c_high)``, the damping that
      reproduces the ideal force where it can (``c_low`` where the sign is wrong).

    Parameters
    ----------
    signal : {"velocity", "displacement"}
    continuous : bool
    gain : float
        ``g`` of the continuous law (damping units, dimensionless), > 0.
    angle : float
        Mixing angle ``a`` of the hybrid signal, degrees.
    c_low, c_high : float, optional
        Damping levels; default to the environment's ``c_min`` and ``c_max``.
    params : SystemParams
        The device (beam and absorber) the law drives.
    """

    def __init__(
        self,
        signal: str,
        continuous: bool,
        params: SystemParams,
        gain: float = 1.0,
        c_low: float | None = None,
        c_high: float | None = None,
        angle: float = 45.0,
    ) -> None:
        if signal not in GROUNDHOOK_SIGNALS:
            raise ValueError(f"signal must be one of {GROUNDHOOK_SIGNALS}, got {signal!r}")
        if not np.isfinite(gain) or gain <= 0:
            raise ValueError(f"gain must be finite and > 0, got {gain!r}")
        super().__init__({"params": params, "control": "semi-active"})
        # The design's frequency, not the plant's: a mismatched plant is not known.
        self.omega_1 = float(params.omega_1)
        self.signal, self.continuous, self.gain = signal, bool(continuous), float(gain)
        self.c_low, self.c_high = c_low, c_high
        self.angle = float(angle)
        if not np.isfinite(self.angle):
            raise ValueError(f"angle must be finite, got {angle!r}")
        self.name = f"groundhook-{signal}" + ("-continuous" if continuous else "")

    def _sensors(self) -> tuple[str, ...]:
        return REQUIRED_SENSORS

    def levels(self) -> tuple[float, float]:
        assert self.info is not None
        lo = self.info.c_min if self.c_low is None else self.c_low
        hi = self.info.c_max if self.c_high is None else self.c_high
        return lo, hi

    def damping(self, phys: np.ndarray) -> np.ndarray:
        """Commanded damping ``c`` for physical observations ``(B, n_obs)``."""
        assert self.info is not None
        v_rel = self._col(phys, "stroke_rate")
        vel = self._col(phys, "eta_dot")
        disp = self.omega_1 * self._col(phys, "eta")
        if self.signal == "velocity":
            x = vel
        elif self.signal == "displacement":
            x = disp
        else:
            a = np.radians(self._angle(phys))
            x = np.cos(a) * vel + np.sin(a) * disp
        lo, hi = self.levels()
        if not self.continuous:
            return np.where(v_rel * x <= 0.0, hi, lo)
        with np.errstate(divide="ignore", invalid="ignore"):
            wanted = -self.gain * x / v_rel
        # v_rel = 0: the damper exerts no force whatever c is; stay ready (high)
        # if a force is wanted.
        wanted = np.where(v_rel == 0.0, np.where(x == 0.0, lo, hi), wanted)
        return np.clip(np.where(v_rel * x <= 0.0, wanted, lo), lo, hi)

    def _angle(self, phys: np.ndarray) -> float | np.ndarray:
        return self.angle

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        return damping_to_action(self.damping(phys), self.info)

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "law": "groundhook", "signal": self.signal,
                               "continuous": self.continuous}  # fmt: skip
        if self.continuous:
            out["gain"] = self.gain
        if self.signal == "hybrid":
            out["angle_deg"] = self.angle
        if self.info is not None:
            out["c_low"], out["c_high"] = self.levels()
        return out


class VelocityFeedback(Controller):
    """Active absorber: actuator force ``F = g eta'`` on the mass (``-g eta'`` on the beam).

    The beam sees a skyhook damper of coefficient ``g`` at the absorber
    position, reacted against the absorber mass; ``F`` saturates at
    ``F_max``. The absorber keeps its passive damping ``params.c``.
    """

    name = "velocity-feedback"

    def __init__(self, params: SystemParams, gain: float) -> None:
        if not np.isfinite(gain) or gain < 0:
            raise ValueError(f"gain must be finite and >= 0, got {gain!r}")
        super().__init__({"params": params, "control": "active"})
        self.gain = float(gain)

    def _sensors(self) -> tuple[str, ...]:
        return ("eta_dot",)

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        force = self.gain * self._col(phys, "eta_dot")
        return np.clip(force / self.info.F_max, -1.0, 1.0)

    def describe(self) -> dict[str, Any]:
        p = self.env_kwargs["params"]
        return {"name": self.name, "law": "velocity feedback", "gain": self.gain,
                "k": p.k, "c": p.c}  # fmt: skip


# ----------------------------------------------------------- scheduled laws
def _schedule(speeds: Any, values: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(speeds, dtype=float)
    v = np.asarray(values, dtype=float)
    if u.ndim != 1 or u.size < 1 or v.shape != u.shape:
        raise ValueError(f"{what}: need one value per speed, got {u.shape} speeds, {v.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v)) and np.all(np.diff(u) > 0)):
        raise ValueError(f"{what}: speeds must be finite and increasing, values finite")
    return u, v


#: What the scheduled laws need from the environment: the measured flow speed
#: (an anemometer) and the semi-active range of ``vivenv/BeamTMD-v1``.
SCHEDULED_ENV = {"control": "semi-active", "include_flow_speed": True, **V1_KWARGS}


class ScheduledDamping(Controller):
    """``passive-scheduled``: a constant-damping design looked up from the measured flow speed.

    ``c(u) = exp(interp(u, speeds, log c_i))``: the damping ``c_i`` tuned for
    each speed ``u_i`` of the design grid (a passive TMD per speed),
    interpolated linearly in ``log c`` between them and held at the end
    values outside the grid (``numpy.interp``). ``u`` is read from the
    observation (``include_flow_speed=True``); it runs on the semi-active
    device of ``vivenv/BeamTMD-v1`` (``c`` in [0.05, 18], log map), whose
    range covers the best constant damping at every speed tried.
    """

    def __init__(self, params: SystemParams, speeds: Any, c: Any,
                 name: str = "passive-scheduled") -> None:  # fmt: skip
        self.speeds, c_arr = _schedule(speeds, c, name)
        if np.any(c_arr <= 0):
            raise ValueError(f"{name}: damping values must be > 0, got {c_arr.tolist()}")
        self.c = c_arr
        self._log_c = np.log(c_arr)
        super().__init__({"params": params, **SCHEDULED_ENV})
        self.name = name

    def _sensors(self) -> tuple[str, ...]:
        return ("u",)

    def damping(self, phys: np.ndarray) -> np.ndarray:
        return np.exp(np.interp(self._col(phys, "u"), self.speeds, self._log_c))

    def _act(self, phys: np.ndarray) -> np.ndarray:
        assert self.info is not None
        return damping_to_action(self.damping(phys), self.info)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "scheduled constant damping",
                "speeds": self.speeds.tolist(), "c": self.c.tolist()}  # fmt: skip


class ScheduledGroundhook(Groundhook):
    """``groundhook-hybrid-scheduled``: the hybrid on-off law, its angle looked up from ``u``.

    ``a(u) = interp(u, speeds, a_i)`` (degrees, linear, held outside the
    grid), ``a_i`` tuned per design speed; on the ``vivenv/BeamTMD-v1`` damper.
    """

    def __init__(self, params: SystemParams, speeds: Any, angles: Any,
                 name: str = "groundhook-hybrid-scheduled") -> None:  # fmt: skip
        self.speeds, self.angles = _schedule(speeds, angles, name)
        super().__init__("hybrid", False, params, angle=float(self.angles[0]))
        self.env_kwargs.update(SCHEDULED_ENV)
        self.name = name

    def _sensors(self) -> tuple[str, ...]:
        return (*REQUIRED_SENSORS, "u")

    def _angle(self, phys: np.ndarray) -> np.ndarray:
        return np.interp(self._col(phys, "u"), self.speeds, self.angles)

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out.pop("angle_deg", None)
        out.update(name=self.name, speeds=self.speeds.tolist(), angle_deg=self.angles.tolist())
        return out
