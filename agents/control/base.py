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
from vivenv.envs.config import EnvConfig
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
        # (B,) for one action entry, (B, 2) for semi-active-kc (agents.control.stiffness)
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


# ---------------------------------------------------------------- builders
# Entry points of the controller table (``agents.registry``): ``build(b, **kwargs)``,
# ``b`` an ``agents.registry.Build`` (the plant, the design device, the constants).
def build_none(b: Any) -> ZeroAction:
    """``none``: the bare beam of the plant ``b.base``."""
    return no_absorber(b.base)


def build_passive(b: Any, design: bool = False, tuned: tuple[str, ...] = ()) -> ZeroAction:
    """A passive TMD: the plant's absorber, or (``design``) the design device with the
    tuned constants ``tuned`` (``c``, ``k``) in place of its own."""
    if not design:
        return passive(b.name, b.base)
    params = b.device.replace(**{k: b.constants[k] for k in tuned}) if tuned else b.device
    return passive(b.name, params)
