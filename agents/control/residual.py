"""Residual policies: a classical law's action plus a bounded learned correction.

``action = clip(law_action + bound * clip(policy_action, -1, 1), -1, 1)``
(``residual_action``): the law (``groundhook-hybrid-scheduled`` by default)
reads the raw observation, the policy its normalised observation (history),
and with a policy that outputs 0 the controller *is* the law, bit for bit.
Training starts there: the policy's action head is zero-initialised
(``agents.training.session``), so the initial mean correction is exactly 0.

A run's config carries the entry::

    residual:
      law: groundhook-hybrid-scheduled
      bound: 0.5
      constants: {speeds: [...], angle: [...]}   # filled in by agents.train

``constants`` are the law's tuned constants at training time (the committed
tuning, ``agents.evaluation.tuning``), recorded so that evaluation rebuilds
exactly the law the policy was trained around, whatever the tuning cache
holds later. The training side is ``agents.training.wrappers.ResidualAction``
(a VecEnv wrapper); the evaluation side is ``agents.control.policy.ResidualPolicy``
(built by ``PolicyController.load`` from the run's config).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import registry

#: The config entry and its keys.
RESIDUAL_KEY = "residual"
RESIDUAL_KEYS = ("law", "bound", "constants")
DEFAULT_LAW = "groundhook-hybrid-scheduled"
#: Where the law's constants come from when the config does not give them (a
#: higher room, named by string as the controller table names its tuners).
TUNED_LOOKUP = "agents.evaluation.tuning:lookup"
EVAL_SETTINGS = "agents.evaluation.rollout:EvalSettings"
#: What a law's environment must agree on with the training environment.
ENV_KEYS = ("control", "c_min", "c_max", "damping_map")


def residual_action(law_action: Any, policy_action: Any, bound: float) -> np.ndarray:
    """``clip(law + bound * clip(policy, -1, 1), -1, 1)`` as float32, shaped like ``law``."""
    law = np.asarray(law_action, dtype=np.float32)
    pol = np.clip(np.asarray(policy_action, dtype=np.float32).reshape(law.shape), -1.0, 1.0)
    return np.clip(law + np.float32(bound) * pol, -1.0, 1.0).astype(np.float32)


def check_bound(bound: Any) -> float:
    """``bound`` as a float in (0, 1], else ValueError naming it."""
    try:
        value = float(bound)
    except (TypeError, ValueError):
        raise ValueError(f"residual.bound must be a number in (0, 1], got {bound!r}") from None
    if isinstance(bound, bool) or not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise ValueError(f"residual.bound must be a number in (0, 1], got {bound!r}")
    return value


def check_entry(entry: Any) -> dict[str, Any]:
    """The residual entry with its law and bound checked (constants may be absent)."""
    if not isinstance(entry, dict):
        raise ValueError(f"residual must be a mapping {{law: ..., bound: ...}}, got {entry!r}")
    unknown = sorted(set(entry) - set(RESIDUAL_KEYS), key=str)
    if unknown:
        raise ValueError(
            f"unknown residual entry {unknown[0]!r}; known: {', '.join(RESIDUAL_KEYS)}"
        )
    law = entry.get("law", DEFAULT_LAW)
    if not isinstance(law, str) or not registry.known(law):
        classical = ", ".join(registry.names("viscous"))
        raise ValueError(
            f"residual.law must be a controller of the table ({classical}), got {law!r}"
        )
    spec = registry.spec(law)
    if spec.reference or spec.control_class == "passive" or spec.device != "viscous":
        raise ValueError(f"residual.law must be a deployable viscous law that sets the action, "
                         f"got {law!r}")  # fmt: skip
    out = {"law": law, "bound": check_bound(entry.get("bound", 0.5))}
    constants = entry.get("constants")
    if constants is not None and not isinstance(constants, dict):
        raise ValueError(f"residual.constants must be a mapping, got {constants!r}")
    if constants is not None:
        out["constants"] = constants
    return out


def tuned_constants(law: str) -> dict[str, Any]:
    """The law's constants in the committed tuning of the default evaluation ({} if none).

    That entry is tuned on the default evaluation's own episodes (the references' warm
    start, ``agents.evaluation.tuning``), not the design set: the committed residual
    policies were trained around it, and their ``command.txt`` must keep resolving to
    their ``config.yaml``. A residual run meant for the design-once comparison names
    its law's ``constants`` (e.g. ``tuning.load_design()``'s) in its config.
    """
    if not registry.spec(law).needs_tuning:
        return {}
    lookup = registry.resolve(TUNED_LOOKUP)
    settings = registry.resolve(EVAL_SETTINGS)()
    values = lookup(settings, log=lambda msg: None)
    name = registry.spec(law).tuned_name
    if name not in values:
        raise ValueError(f"residual.law {law!r}: no tuned constants for the default evaluation "
                         f"(run python -m agents.evaluate once to tune them)")  # fmt: skip
    return dict(values[name])


def build_law(entry: dict[str, Any]) -> Any:
    """The law of a checked entry, on the design device, with the entry's constants."""
    law = entry["law"]
    tuned = {registry.spec(law).tuned_name: entry.get("constants") or {}}
    try:
        return registry.make_controller(law, tuned=tuned)
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"residual.law {law!r} does not build from residual.constants: "
                         f"{type(err).__name__}: {err}") from None  # fmt: skip


def check_law_env(law: Any, spec: dict[str, Any]) -> None:
    """ValueError unless ``law`` can act on an env of ``env_spec`` ``spec`` (sensors, damper)."""
    from vivenv.envs.beam_tmd import BeamTMDEnv

    env = BeamTMDEnv(**law.env_kwargs)  # the law's own environment
    try:
        mine = {key: getattr(env.config, key) for key in ENV_KEYS}
    finally:
        env.close()
    for key in ENV_KEYS:
        if key in spec and not _same(mine[key], spec[key]):
            raise ValueError(
                f"residual.law {law.name!r} cannot act on this env: its {key} is "
                f"{mine[key]!r}, the env's {spec[key]!r} (set env_id or env_kwargs "
                f"to the law's damper)"
            )
    missing = [s for s in law._sensors() if s not in spec["obs_names"]]
    if missing:
        hint = " (env_kwargs.include_flow_speed=true)" if "u" in missing else ""
        raise ValueError(
            f"residual.law {law.name!r} cannot act on this env: it reads the "
            f"sensor(s) {missing}, the env observes {spec['obs_names']}{hint}"
        )


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-9)
    return a == b


def resolve_entry(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """The resolved residual entry of ``cfg`` (constants filled in), or None; ValueError if bad.

    ``cfg`` must hold its ``env_spec`` already (``agents.training.command.resolve``).
    """
    if cfg.get(RESIDUAL_KEY) is None:
        return None
    entry = check_entry(cfg[RESIDUAL_KEY])
    if "constants" not in entry:
        entry["constants"] = tuned_constants(entry["law"])
    check_law_env(build_law(entry), cfg["env_spec"])
    return entry
