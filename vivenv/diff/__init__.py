"""vivenv.diff: a differentiable JAX twin of the model (optional extra ``diff``).

The numba kernels (``vivenv.physics.kernels``, ``vivenv.envs.row_step``) stay
the reference; this package restates their arithmetic as pure JAX functions in
float64 (``twin``), held to them by ``tests/test_diff_parity.py``, and builds
on it what needs exact gradients:

- ``window_cost(venv, i, actions, skip, grad=True)``: the window cost a
  semi-active ``BeamTMDVecEnv`` copy would score under an action history, and
  its gradient (reverse mode through ``lax.scan``, one checkpoint per control
  step);
- ``BeamTMDGymnax``: the semi-active env as a gymnax environment.

Importing this package turns on JAX's float64 mode (``jax_enable_x64``): the
twin is float64 like the kernels. Unless JAX already has one, it also gives
JAX a persistent compilation cache in the user's cache folder
(``$VIVENV_CACHE_DIR/jax``, else ``~/.cache/vivenv/jax``; ``VIVENV_JAX_CACHE=0``
turns it off), as numba's ``cache=True`` keeps the kernels: the twin's
programs compile once per machine. ``import vivenv`` does not import this
package (nor jax).
"""

from __future__ import annotations

import os

try:
    import jax as _jax
except ImportError as err:  # pragma: no cover - the optional extra is missing
    raise ImportError(
        "vivenv.diff needs jax: python -m pip install -c constraints.txt -e '.[diff]'"
    ) from err

_jax.config.update("jax_enable_x64", True)


def _jax_cache_dir() -> str:
    folder = os.environ.get("VIVENV_CACHE_DIR")
    if not folder:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join("~", ".cache")
        folder = os.path.join(os.path.expanduser(base), "vivenv")
    return os.path.join(folder, "jax")


if os.environ.get("VIVENV_JAX_CACHE", "1") != "0" and not _jax.config.jax_compilation_cache_dir:
    _jax.config.update("jax_compilation_cache_dir", _jax_cache_dir())
    _jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

from .twin import StepSpec, TwinModel, interval, rollout, step_spec, twin_model  # noqa: E402
from .window import window_cost  # noqa: E402

__all__ = [
    "BeamTMDGymnax",
    "StepSpec",
    "TwinModel",
    "interval",
    "rollout",
    "step_spec",
    "twin_model",
    "window_cost",
]


def __getattr__(name: str):
    # gymnax (and flax) load only when the functional env is asked for
    if name in ("BeamTMDGymnax", "EnvParams", "EnvState"):
        from . import gymnax_env

        return getattr(gymnax_env, name)
    raise AttributeError(f"module 'vivenv.diff' has no attribute {name!r}")
