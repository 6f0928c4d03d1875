"""Checks of a resolved training configuration, before anything is built or written.

``check_config`` raises ``UsageError`` naming the entry, quoting the value
and saying what is allowed. What it cannot judge without building (the
environment keywords, the network and normalisation arguments, the values
SB3 checks itself) ``agents.train`` checks by building the environment and
the model before it writes the run directory.
"""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Callable
from typing import Any

from vivenv import validation as V

from ..common.cli import UsageError
from .asymmetric import check as _check_asymmetric

#: Upper bounds of the size inputs: a typo must not start a week-long run.
MAX_N_ENVS = 1024
MAX_TOTAL_TIMESTEPS = 10**10
MAX_EPISODE_STEPS = 10**7
MAX_SEED = 2**32 - 1
#: The environment class every trainable id must construct (``make_vec_env``
#: builds it directly, so another registered env would be trained on silently).
ENTRY_POINT = "vivenv.envs.beam_tmd:BeamTMDEnv"
VEC_ENVS = ("batched", "dummy")
#: Top-level entries of a resolved config.
KNOWN_KEYS = frozenset({
    "algo", "env_id", "seed", "n_envs", "total_timesteps", "policy", "policy_kwargs",
    "hyperparams", "normalize", "device", "env_kwargs", "flow_speed_range", "reward",
    "max_episode_steps", "vec_env", "eval", "checkpoint_freq", "env_spec", "randomize_params",
    "randomize_lag", "frame_stack", "residual",
})  # fmt: skip
#: Most observations a policy may stack (``frame_stack``: SB3's ``VecFrameStack``).
MAX_FRAME_STACK = 16
REQUIRED_KEYS = ("algo", "env_id", "seed", "n_envs", "total_timesteps", "max_episode_steps",
                 "flow_speed_range")  # fmt: skip
#: Constructor arguments that ``agents.train`` sets itself or that take Python objects.
RESERVED_HYPERPARAMS = frozenset({"policy", "env", "seed", "device", "tensorboard_log",
                                  "verbose", "policy_kwargs", "_init_setup_model", "action_noise",
                                  "replay_buffer_class", "rollout_buffer_class"})  # fmt: skip
#: Ranges of the common hyperparameters: (low, high, integer); SB3 checks few of them.
HYPERPARAM_RANGES: dict[str, tuple[float, float, bool]] = {
    "gamma": (0.0, 1.0, False), "gae_lambda": (0.0, 1.0, False), "tau": (0.0, 1.0, False),
    "n_steps": (1, 10**7, True), "batch_size": (1, 10**7, True), "n_epochs": (1, 10**4, True),
    "buffer_size": (1, 10**8, True), "learning_starts": (0, MAX_TOTAL_TIMESTEPS, True),
    "max_grad_norm": (0.0, math.inf, False), "ent_coef": (0.0, math.inf, False),
    "vf_coef": (0.0, math.inf, False), "action_noise_std": (0.0, math.inf, False),
    "learning_rate": (0.0, math.inf, False), "clip_range": (0.0, math.inf, False),
}  # fmt: skip
#: Hyperparameters that also take a string (``agents.training.session.algo_kwargs``, SB3's "auto").
STRING_OK = frozenset({"learning_rate", "clip_range", "ent_coef", "target_entropy"})
#: Hyperparameters of ours, mapped in ``agents.training.session.algo_kwargs``, by the
#: table's columns: an off-policy learner takes a Gaussian action noise (its std).
EXTRA_HYPERPARAMS = {"off_policy": {"action_noise_std"}}


def extra_hyperparams(algo: str) -> set[str]:
    """Our hyperparameters that ``algo`` takes (``EXTRA_HYPERPARAMS`` by its table row)."""
    from ..control.algorithms import get

    row = get(algo)
    return set().union(*(names for column, names in EXTRA_HYPERPARAMS.items()
                         if getattr(row, column)))  # fmt: skip


def trainable_env_ids() -> list[str]:
    """Registered Gymnasium ids whose entry point is the beam environment."""
    import gymnasium as gym

    import vivenv  # noqa: F401  (registers the ids)

    return sorted(i for i, spec in gym.registry.items() if spec.entry_point == ENTRY_POINT)


def hyperparameter_names(algo: str) -> set[str]:
    """The keyword arguments ``-p`` may set for ``algo``."""
    from ..control.algorithms import get

    params = inspect.signature(get(algo).load_class().__init__).parameters
    return (set(params) - RESERVED_HYPERPARAMS - {"self"}) | extra_hyperparams(algo)


def _entry(name: str, check: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    try:
        return check(*args, **kwargs)
    except (TypeError, ValueError) as err:
        raise UsageError(f"config entry {err}") from None


def _mapping(cfg: dict[str, Any], key: str) -> dict[str, Any]:
    value = cfg.get(key)
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise UsageError(f"config entry {key} must be a mapping, got {value!r}")
    return value


def check_config(cfg: Any) -> None:
    """Raise ``UsageError`` for the first wrong entry of a resolved config."""
    from ..control import algorithms

    if not isinstance(cfg, dict):
        raise UsageError(f"a config must be a mapping, got {type(cfg).__name__}")
    unknown = sorted(set(cfg) - KNOWN_KEYS, key=str)
    if unknown:
        known = ", ".join(sorted(KNOWN_KEYS))
        raise UsageError(f"unknown config entry {unknown[0]!r}; known: {known}")
    missing = [k for k in REQUIRED_KEYS if k not in cfg]
    if missing:
        raise UsageError(f"config has no {missing[0]!r} entry (set it in the YAML file or "
                         f"with -s {missing[0]}=...)")  # fmt: skip
    _check_randomize(cfg)
    if cfg.get("randomize_lag") is not None:
        from .wrappers import check_lag_range

        try:
            check_lag_range(cfg["randomize_lag"])
        except ValueError as err:
            raise UsageError(f"config entry {err}") from None
    algo = _entry("algo", V.choice, "algo", cfg["algo"], algorithms.names())
    ids = trainable_env_ids()
    if cfg["env_id"] not in ids:
        raise UsageError(f"env_id must be a registered vivenv environment id "
                         f"({', '.join(ids)}), got {cfg['env_id']!r}")  # fmt: skip
    _entry("seed", V.integer, "seed", cfg["seed"], 0, MAX_SEED)
    _entry("n_envs", V.integer, "n_envs", cfg["n_envs"], 1, MAX_N_ENVS)
    if cfg.get("frame_stack") is not None:
        _entry("frame_stack", V.integer, "frame_stack", cfg["frame_stack"], 1, MAX_FRAME_STACK)
    _entry("total_timesteps", V.integer, "total_timesteps", cfg["total_timesteps"], 1,
           MAX_TOTAL_TIMESTEPS)  # fmt: skip
    _entry("max_episode_steps", V.integer, "max_episode_steps", cfg["max_episode_steps"], 1,
           MAX_EPISODE_STEPS)  # fmt: skip
    if cfg.get("checkpoint_freq") is not None:
        _entry("checkpoint_freq", V.integer, "checkpoint_freq", cfg["checkpoint_freq"], 0)
    low, high = _entry("flow_speed_range", V.flow_range, cfg["flow_speed_range"])
    if high > V.MAX_FLOW_SPEED:
        raise UsageError(f"config entry flow_speed_range must lie in [0, {V.MAX_FLOW_SPEED:g}], "
                         f"got {cfg['flow_speed_range']!r}")  # fmt: skip
    _entry("reward", V.choice, "reward", cfg.get("reward", "env"), ("env", "amplitude"))
    _entry("vec_env", V.choice, "vec_env", cfg.get("vec_env", "batched"), VEC_ENVS)
    policies = algorithms.get(algo).policies
    policy = cfg.get("policy", policies[0])
    known = tuple(dict.fromkeys(p for a in algorithms.TABLE.values() for p in a.policies))
    _entry("policy", V.choice, "policy", policy, known)  # a name no algorithm has
    _check_asymmetric(cfg)  # its own message for a privileged env or another algorithm
    _entry("policy", V.choice, "policy", policy, policies)  # a name of another algorithm
    for key in ("policy_kwargs", "normalize"):
        _mapping(cfg, key)
    env_kwargs = _mapping(cfg, "env_kwargs")
    if "warmup" in env_kwargs:  # the env checks the rest; a huge warm-up would just hang
        _entry("env_kwargs.warmup", V.nonnegative, "env_kwargs.warmup", env_kwargs["warmup"],
               V.MAX_WARMUP)  # fmt: skip
    _check_eval(_mapping(cfg, "eval"))
    _check_hyperparams(algo, _mapping(cfg, "hyperparams"))


def _check_eval(ev: dict[str, Any]) -> None:
    unknown = sorted(set(ev) - {"freq", "speeds"}, key=str)
    if unknown:
        raise UsageError(f"unknown config entry eval.{unknown[0]}; known: eval.freq, eval.speeds")
    if ev.get("freq") is not None:
        _entry("eval.freq", V.integer, "eval.freq", ev["freq"], 0)
    if ev.get("speeds"):
        speeds = _entry("eval.speeds", V.flow_values, ev["speeds"], "eval.speeds")
        if max(speeds) > V.MAX_FLOW_SPEED or len(speeds) > V.MAX_SPEEDS:
            raise UsageError(f"config entry eval.speeds must hold at most {V.MAX_SPEEDS} speeds "
                             f"in [0, {V.MAX_FLOW_SPEED:g}], got {ev['speeds']!r}")  # fmt: skip


def _check_hyperparams(algo: str, hp: dict[str, Any]) -> None:
    import difflib

    from ..control.algorithms import get

    allowed = hyperparameter_names(algo)
    defaults = {k: p.default for k, p in
                inspect.signature(get(algo).load_class().__init__).parameters.items()}  # fmt: skip
    for key, value in hp.items():
        if key in RESERVED_HYPERPARAMS:
            raise UsageError(f"hyperparameter {key!r} is set by agents.train, not with -p "
                             f"(network: -s policy_kwargs.<key>=...)")  # fmt: skip
        if key not in allowed:
            near = difflib.get_close_matches(str(key), sorted(allowed), n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            raise UsageError(f"unknown {algo} hyperparameter {key!r} (-p {key}=...); {hint}"
                             f"allowed: {', '.join(sorted(allowed))}")  # fmt: skip
        _check_value(key, value, defaults.get(key))


def _check_value(key: str, value: Any, default: Any) -> None:
    """Type from the SB3 default (a number stays a number), range from ``HYPERPARAM_RANGES``."""
    where = f"hyperparameter {key} (-p {key}=...)"
    if isinstance(value, str) and key in STRING_OK:
        return
    if isinstance(default, bool) and not isinstance(value, bool):
        raise UsageError(f"{where} must be true or false, got {value!r}")
    number = isinstance(default, numbers.Real) and not isinstance(default, bool)
    if key in HYPERPARAM_RANGES or number:
        if key == "train_freq" and isinstance(value, (list, tuple)):
            return  # (frequency, "step" | "episode")
        low, high, integral = HYPERPARAM_RANGES.get(key, (-math.inf, math.inf, False))
        integral = integral or isinstance(default, int) and not isinstance(default, bool)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            kind = "an int" if integral else "a number"
            raise UsageError(f"{where} must be {kind}, got {value!r}")
        if integral and not isinstance(value, numbers.Integral):
            raise UsageError(f"{where} must be an int, got {value!r}")
        if not math.isfinite(value) or not low <= value <= high:
            raise UsageError(f"{where} must lie in [{low:g}, {high:g}], got {value!r}")


def _check_randomize(cfg: dict[str, Any]) -> None:
    """``randomize_params: {ranges: {NAME: [low, high]}, relative: bool}`` (domain randomisation).

    The plant is drawn per episode by ``vivenv.wrappers.RandomParams``
    (``vec_env: dummy``) or per copy by ``BeamTMDVecEnv(randomize_params=...)``
    (``vec_env: batched``; the two agree bit for bit); the ranges themselves
    are checked when the env is built.
    """
    spec = cfg.get("randomize_params")
    if spec is None:
        return
    if not isinstance(spec, dict) or not isinstance(spec.get("ranges"), dict):
        raise UsageError(f"config entry randomize_params must be a mapping with 'ranges' "
                         f"(NAME: [low, high]), got {spec!r}")  # fmt: skip
    extra = sorted(set(spec) - {"ranges", "relative"})
    if extra:
        raise UsageError(f"config entry randomize_params: unknown key {extra[0]!r}; "
                         f"allowed: ranges, relative")  # fmt: skip
