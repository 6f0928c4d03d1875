"""Trained policies: algorithm names, run-directory layout and loading.

A run directory holds::

    model.zip          the SB3 model (final, or the best one when copied)
    vecnormalize.pkl   the VecNormalize statistics it was trained with
    config.yaml        the resolved configuration (``agents.train``)
    command.txt        the exact command line
    seed.txt           the seed
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vivenv import SystemParams

MODEL_FILE = "model.zip"
BEST_MODEL_FILE = "best_model.zip"
VECNORM_FILE = "vecnormalize.pkl"
CONFIG_FILE = "config.yaml"
COMMAND_FILE = "command.txt"
SEED_FILE = "seed.txt"


def algorithms() -> dict[str, type]:
    """Algorithm name -> SB3 class (an explicit map: config strings are never evaluated)."""
    from stable_baselines3 import PPO, SAC, TD3

    return {"ppo": PPO, "sac": SAC, "td3": TD3}


def activation(name: str) -> type:
    """Activation-function name -> torch class."""
    from torch import nn

    table = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU}
    if name not in table:
        raise ValueError(f"unknown activation_fn {name!r}; choose one of {sorted(table)}")
    return table[name]


def env_kwargs_from_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """``BeamTMDEnv`` keyword arguments of a resolved config (``params`` as SystemParams)."""
    kwargs = dict(cfg.get("env_kwargs") or {})
    if isinstance(kwargs.get("params"), dict):
        kwargs["params"] = SystemParams(**kwargs["params"])
    return kwargs


def read_config(run_dir: Path | str) -> dict[str, Any]:
    path = Path(run_dir) / CONFIG_FILE
    if not path.is_file():
        raise ValueError(f"run directory {str(run_dir)!r} has no {CONFIG_FILE}")
    return yaml.safe_load(path.read_text())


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
    """

    def __init__(self, model: Any, vecnorm: Any, env_kwargs: dict[str, Any], name: str) -> None:
        self.model, self.vecnorm, self.name = model, vecnorm, name
        # Evaluation decides warm-up and flow speeds; keep only the device and sensors.
        drop = {"warmup", "flow_speed", "render_mode"}
        self.env_kwargs = {k: v for k, v in env_kwargs.items() if k not in drop}

    @classmethod
    def load(cls, run_dir: Path | str, name: str | None = None) -> PolicyController:
        """Load ``model.zip``, ``vecnormalize.pkl`` and ``config.yaml`` from ``run_dir``."""
        run_dir = Path(run_dir)
        # The best model saved during training sits in <run>/best/ without a config.
        cfg_dir = run_dir if (run_dir / CONFIG_FILE).is_file() else run_dir.parent
        cfg = read_config(cfg_dir if (cfg_dir / CONFIG_FILE).is_file() else run_dir)
        algo = cfg.get("algo")
        table = algorithms()
        if algo not in table:
            raise ValueError(f"run config algo must be one of {sorted(table)}, got {algo!r}")
        files = [run_dir / f for f in (MODEL_FILE, BEST_MODEL_FILE) if (run_dir / f).is_file()]
        if not files:
            raise ValueError(f"run directory {str(run_dir)!r} has no {MODEL_FILE}")
        model = table[algo].load(files[0], device="cpu")
        vecnorm = None
        if (run_dir / VECNORM_FILE).is_file():
            with open(run_dir / VECNORM_FILE, "rb") as fh:
                vecnorm = pickle.load(fh)
        default_name = run_dir.name if cfg_dir == run_dir else f"{cfg_dir.name}/{run_dir.name}"
        return cls(model, vecnorm, env_kwargs_from_config(cfg), name or default_name)

    def bind(self, env: Any) -> PolicyController:
        n_env = int(np.prod(env.observation_space.shape))
        n_model = int(np.prod(self.model.observation_space.shape))
        if n_env != n_model:
            raise ValueError(
                f"{self.name}: policy expects {n_model} observations, the env gives {n_env}"
            )
        return self

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if self.vecnorm is not None and self.vecnorm.norm_obs:
            obs = self.vecnorm.normalize_obs(obs)
        return self.model.predict(obs, state, episode_start, deterministic)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "law": "trained policy", "algo": type(self.model).__name__}
