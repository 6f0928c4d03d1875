"""What every wrapper family shares: the argument check and the search of a wrapper chain."""

from __future__ import annotations

from typing import Any

import gymnasium as gym


def require_env(env: Any) -> None:
    """TypeError unless ``env`` is a ``gymnasium.Env`` (every wrapper checks its argument)."""
    if not isinstance(env, gym.Env):
        raise TypeError(f"env must be a gymnasium.Env, got {env!r}")


def find_wrapper(env: gym.Env, cls: type | tuple[type, ...]) -> gym.Env | None:
    """The outermost wrapper of type ``cls`` in the chain of ``env``, or None."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, cls):
            return env
        env = env.env
    return None
