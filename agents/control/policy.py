"""Trained policies: algorithm names, run-directory layout and loading.

A run directory holds::

    model.zip          the SB3 model (final, or the best one when copied)
    vecnormalize.pkl   the VecNormalize statistics it was trained with
    config.yaml        the resolved configuration (``agents.train``), with the
                       environment it implies (``env_spec``)
    command.txt        the command that reproduces it, run from the repository root
    seed.txt           the seed
    versions.json      git commit and package versions it was trained with
    checkpoints/       the last checkpoint of the training (``agents.training.checkpoint``),
                       which ``python -m agents.train --resume`` continues from

``model.zip`` is written last: a run directory without it is unfinished.
"""

from __future__ import annotations

import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from gymnasium import spaces

from vivenv import SystemParams

from . import algorithms as algorithms_table
from .residual import build_law, check_bound, check_entry, residual_action

MODEL_FILE = "model.zip"
BEST_MODEL_FILE = "best_model.zip"
VECNORM_FILE = "vecnormalize.pkl"
CONFIG_FILE = "config.yaml"
COMMAND_FILE = "command.txt"
SEED_FILE = "seed.txt"
VERSIONS_FILE = "versions.json"
#: Config entry recording the environment a policy acts on (``env_spec``).
ENV_SPEC_KEY = "env_spec"


def activation(name: str) -> type:
    """Activation-function name -> torch class."""
    from torch import nn

    table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
    if name not in table:
        raise ValueError(f"unknown activation_fn {name!r}; choose one of {sorted(table)}")
    return table[name]


def env_kwargs_from_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """``BeamTMDEnv`` keyword arguments of a resolved config (``params`` as SystemParams).

    The env id's registered settings come first (``vivenv/BeamTMD-v1``'s damper
    range), as ``gym.make`` applies them; the config's ``env_kwargs`` override.
    """
    import gymnasium as gym

    import vivenv  # noqa: F401  (registers the ids)

    registered = {}
    if cfg.get("env_id") in gym.registry:
        registered = dict(gym.registry[cfg["env_id"]].kwargs or {})
    kwargs = {**registered, **(cfg.get("env_kwargs") or {})}
    if isinstance(kwargs.get("params"), dict):
        kwargs["params"] = SystemParams(**kwargs["params"])
    return kwargs


#: What a variable-stiffness policy also relies on (``control="semi-active-kc"``).
KC_SPEC = ("k_min", "k_max", "stiffness_map", "k_rate")


def env_spec(env: Any) -> dict[str, Any]:
    """What a policy relies on in ``env`` (a ``BeamTMDEnv`` or an SB3 ``VecEnv``).

    Observation names (their order and meaning), control mode, control
    interval and action ranges: a policy trained on one of these is wrong on
    another even if the observation shape agrees.
    """
    from .base import env_info

    info = env_info(env)
    spec = {
        "obs_names": list(info.obs_names),
        "control": info.control,
        "control_dt": info.control_dt,
        "c_min": info.c_min,
        "c_max": info.c_max,
        "damping_map": info.config.damping_map,
        "F_max": info.F_max,
    }
    if info.control == "semi-active-kc":
        spec.update({k: getattr(info.config, k) for k in KC_SPEC})
    return spec


def env_spec_from_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """The ``env_spec`` of a run: recorded in its config, else derived from ``env_kwargs``.

    Runs older than the ``env_spec`` entry get it from today's environment
    defaults, which is right as long as those did not change since training.
    """
    if cfg.get(ENV_SPEC_KEY):
        return dict(cfg[ENV_SPEC_KEY])
    from vivenv.envs.beam_tmd import BeamTMDEnv

    drop = {"warmup", "flow_speed", "render_mode"}
    kwargs = {k: v for k, v in env_kwargs_from_config(cfg).items() if k not in drop}
    env = BeamTMDEnv(**kwargs)
    try:
        return env_spec(env)
    finally:
        env.close()


def spec_mismatches(expected: dict[str, Any], actual: dict[str, Any]) -> list[str]:
    """Human-readable differences between two ``env_spec`` (empty if they agree).

    The damping range counts only for semi-active control, the force bound
    only for active control.
    """
    kc = expected["control"] == "semi-active-kc"
    ranges = ("c_min", "c_max") if expected["control"] == "semi-active" or kc else ("F_max",)
    if kc:
        ranges += ("damping_map", *KC_SPEC)
    if expected["control"] == "semi-active":
        # runs recorded before the log map existed trained on the linear one
        expected = {"damping_map": "linear", **expected}
        ranges += ("damping_map",)
    keys = ("obs_names", "control", "control_dt", *ranges)
    return [f"{k}: env has {actual[k]!r}, the run was trained with {expected[k]!r}"
            for k in keys if not _same(actual[k], expected[k])]  # fmt: skip


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-9)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return list(a) == list(b)  # YAML gives lists where the env has tuples
    return a == b


def _model_obs_size(space: Any) -> int:
    """Sensor entries the model takes (an asymmetric policy's dict: its ``obs`` entry)."""
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape))
    from .asymmetric import actor_obs_size

    return actor_obs_size(space)


def read_config(run_dir: Path | str) -> dict[str, Any]:
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise ValueError(f"run directory {str(run_dir)!r} has no {CONFIG_FILE}")
    try:
        cfg = yaml.safe_load(path.read_text())
    except (yaml.YAMLError, OSError, UnicodeDecodeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"{path} is not a readable YAML file: {first}") from None
    if not isinstance(cfg, dict):
        raise ValueError(f"{path} must hold a mapping, got {type(cfg).__name__}")
    return cfg


class PolicyController:
    """A trained SB3 policy with its observation normalisation.

    Parameters
    ----------
    model
        The SB3 model (``predict`` on normalised observations).
    vecnorm
        The unpickled ``VecNormalize`` (only its statistics are used), or None.
    env_kwargs : dict
        Environment overrides from the run's config (the device it was trained on).
    name : str
    env_spec : dict, optional
        The environment the policy was trained on (``env_spec``); ``bind``
        rejects an environment that differs. None checks only the shape.
    """

    def __init__(
        self,
        model: Any,
        vecnorm: Any,
        env_kwargs: dict[str, Any],
        name: str,
        env_spec: dict[str, Any] | None = None,
        n_stack: int = 1,
        recurrent: bool = False,
    ) -> None:
        self.model, self.vecnorm, self.name = model, vecnorm, name
        self.env_spec = env_spec
        #: A recurrent policy (RecurrentPPO) keeps its LSTM state here, one row per
        #: evaluated copy, between ``predict`` calls; None before the first step after
        #: ``bind`` (a new rollout: every copy starts an episode).
        self.recurrent = bool(recurrent)
        self._lstm: Any = None
        #: Observations stacked as SB3's ``VecFrameStack`` (config ``frame_stack``):
        #: zeros before the episode's first, the newest last; restarted by ``bind``.
        self.n_stack = int(n_stack)
        self._stack: np.ndarray | None = None
        # Evaluation decides warm-up and flow speeds; keep only the device and sensors
        # (never the true state: a deployed controller has none, ``_model_input``).
        drop = {"warmup", "flow_speed", "render_mode", "privileged"}
        self.env_kwargs = {k: v for k, v in env_kwargs.items() if k not in drop}

    @classmethod
    def load(cls, run_dir: Path | str, name: str | None = None) -> PolicyController:
        """Load ``model.zip``, ``vecnormalize.pkl`` and ``config.yaml`` from ``run_dir``."""
        run_dir = Path(run_dir)
        # The best model saved during training sits in <run>/best/ without a config.
        cfg_dir = run_dir if (run_dir / CONFIG_FILE).is_file() else run_dir.parent
        cfg = read_config(cfg_dir if (cfg_dir / CONFIG_FILE).is_file() else run_dir)
        algo = cfg.get("algo")
        if algo not in algorithms_table.TABLE:
            raise ValueError(f"run config algo must be one of {algorithms_table.names()}, "
                             f"got {algo!r}")  # fmt: skip
        files = [run_dir / f for f in (MODEL_FILE, BEST_MODEL_FILE) if (run_dir / f).is_file()]
        if not files:
            raise ValueError(f"run directory {str(run_dir)!r} has no {MODEL_FILE}")
        vecnorm = run_dir / VECNORM_FILE
        default_name = run_dir.name if cfg_dir == run_dir else f"{cfg_dir.name}/{run_dir.name}"
        return cls.from_config(cfg, files[0], vecnorm if vecnorm.is_file() else None,
                               name or default_name)  # fmt: skip

    @classmethod
    def from_config(
        cls, cfg: dict[str, Any], model_file: Path, vecnorm_file: Path | None, name: str
    ) -> PolicyController:
        """The controller of a saved model trained with the resolved ``cfg``.

        The algorithm's class from the table, the normalisation statistics
        (``vecnorm_file``; None: none), the frame stack, the LSTM state of a
        recurrent policy and, for a residual run, the law around it: what
        ``load`` does for a run directory, for any model file (a checkpoint).
        """
        row = algorithms_table.get(cfg.get("algo"))
        model = row.load_class().load(model_file, device="cpu")
        vecnorm = None
        if vecnorm_file is not None:
            with open(vecnorm_file, "rb") as fh:
                vecnorm = pickle.load(fh)
        policy = PolicyController(model, vecnorm, env_kwargs_from_config(cfg), name,
                                  env_spec_from_config(cfg), int(cfg.get("frame_stack") or 1),
                                  recurrent=row.recurrent)  # fmt: skip
        if cfg.get("residual") is None:
            return policy
        return ResidualPolicy.from_entry(policy, cfg["residual"])

    def bind(self, env: Any) -> PolicyController:
        """Check that ``env`` is the environment the policy was trained on; returns ``self``.

        Raises ValueError naming the mismatch: observation count, names,
        control mode, control interval or action range (``c`` or ``F``).
        """
        self._stack = None  # a new rollout: the history starts afresh
        self._lstm = None  # and so does the recurrent state
        n_env = int(np.prod(env.observation_space.shape)) * self.n_stack
        n_model = _model_obs_size(self.model.observation_space)
        if n_env != n_model:
            raise ValueError(
                f"{self.name}: policy expects {n_model} observations, the env gives {n_env}"
            )
        if self.env_spec is not None:
            problems = spec_mismatches(self.env_spec, env_spec(env))
            if problems:
                raise ValueError(f"{self.name}: env does not match the run: " + "; ".join(problems))
        return self

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if self.n_stack > 1:
            obs = self._stacked(obs, episode_start)
        obs = self._model_input(obs)
        if self.recurrent and state is None:  # the caller leaves the state to us
            return self._recurrent_predict(obs, episode_start, deterministic)
        return self.model.predict(obs, state, episode_start, deterministic)

    def _model_input(self, obs: np.ndarray) -> Any:
        """The (stacked) sensor observation as the model takes it, normalised.

        An asymmetric policy's model takes a dict with the true state, which a
        deployed controller does not have: it gets NaN there, read only by the
        critic (``agents.control.asymmetric``).
        """
        if not isinstance(self.model.observation_space, spaces.Box):
            from .asymmetric import deployed_observation

            obs = deployed_observation(self.model.observation_space, obs)
        if self.vecnorm is not None and self.vecnorm.norm_obs:
            obs = self.vecnorm.normalize_obs(obs)
        return obs

    def _recurrent_predict(
        self, obs: np.ndarray, episode_start: np.ndarray | None, deterministic: bool
    ) -> tuple[np.ndarray, Any]:
        """One step of a recurrent policy with the state it kept, one row per copy.

        ``episode_start`` (one flag per copy) zeroes the state of the copies that
        begin an episode, as in training; without it, every copy starts an episode
        on the first step after ``bind`` and none later (the evaluation plays one
        episode per copy and rollout). The copies go through the network one at a
        time: torch rounds a product over a batch differently from one over a
        single row (by ~1e-10), and a copy's actions must not depend on the
        copies it is evaluated with.
        """
        rows = obs.reshape(-1, obs.shape[-1])
        n = rows.shape[0]
        if self._lstm is not None and self._lstm[0].shape[1] != n:
            raise ValueError(f"{self.name}: {n} copies, the recurrent state holds "
                             f"{self._lstm[0].shape[1]}; bind the new env first")  # fmt: skip
        if episode_start is None:
            episode_start = np.full(n, self._lstm is None)
        starts = np.asarray(episode_start, dtype=bool).reshape(n)
        actions, states = [], []
        for i in range(n):
            state = None if self._lstm is None else tuple(s[:, i : i + 1] for s in self._lstm)
            action, state = self.model.predict(rows[i : i + 1], state, starts[i : i + 1],
                                               deterministic)  # fmt: skip
            actions.append(action)
            states.append(state)
        self._lstm = tuple(np.concatenate(parts, axis=1) for parts in zip(*states, strict=True))
        action = np.concatenate(actions, axis=0)
        return action.reshape(*obs.shape[:-1], action.shape[-1]), self._lstm

    def _stacked(self, obs: np.ndarray, episode_start: np.ndarray | None) -> np.ndarray:
        """``VecFrameStack``'s arithmetic: shift out the oldest frame, put ``obs`` last."""
        obs2 = obs.reshape(-1, obs.shape[-1])
        n, d = obs2.shape
        if self._stack is None or self._stack.shape != (n, d * self.n_stack):
            self._stack = np.zeros((n, d * self.n_stack), dtype=np.float32)
        elif episode_start is not None:
            self._stack[np.asarray(episode_start, bool).reshape(n)] = 0.0
        self._stack = np.roll(self._stack, -d, axis=1)
        self._stack[:, -d:] = obs2
        return self._stack.copy().reshape(*obs.shape[:-1], d * self.n_stack)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "trained policy", "algo": type(self.model).__name__}


class ResidualPolicy(PolicyController):
    """A trained correction around a law: ``residual_action(law(obs), policy(obs), bound)``.

    ``agents.control.residual`` has the arithmetic and the law; ``load`` builds
    this for a run whose config has a ``residual`` entry.

    Parameters
    ----------
    policy : PolicyController
        The trained correction (its normalisation and frame stack).
    law : Controller
        The law, built from the run's residual entry (``build_law``).
    bound : float
        In (0, 1].
    """

    def __init__(self, policy: PolicyController, law: Any, bound: float) -> None:
        super().__init__(policy.model, policy.vecnorm, {}, policy.name, policy.env_spec,
                         policy.n_stack, policy.recurrent)  # fmt: skip
        self.env_kwargs = dict(policy.env_kwargs)
        self.law, self.bound = law, check_bound(bound)

    @classmethod
    def from_entry(cls, policy: PolicyController, entry: dict[str, Any]) -> ResidualPolicy:
        entry = check_entry(entry)
        return cls(policy, build_law(entry), entry["bound"])

    def bind(self, env: Any) -> ResidualPolicy:
        super().bind(env)
        self.law.bind(env)
        return self

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        correction, state = super().predict(observation, state, episode_start, deterministic)
        law, _ = self.law.predict(observation)
        return residual_action(law, correction, self.bound), state

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "law": f"residual around {self.law.name}",
                "bound": self.bound}  # fmt: skip
