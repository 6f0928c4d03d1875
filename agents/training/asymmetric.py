"""Training with an asymmetric actor-critic: the config's ``policy`` name and its checks.

``policy: AsymmetricPolicy`` (``agents.control.asymmetric``) with
``env_kwargs.privileged: true`` trains a PPO actor on the sensors and its
critic on the sensors and the true model state. VecNormalize normalises both
entries (the state's scales span orders of magnitude: modal displacements,
velocities, wake variables, the flow speed). The two go together: a plain
policy on a privileged env would act on the true state, and the asymmetric
one has nothing to give its critic without it. Frame stacking is refused:
the privileged state is Markov (stacking it gives the critic nothing) and
the deployed controller would have to stack a dict it does not have.
"""

from __future__ import annotations

from typing import Any

from ..common.cli import UsageError

#: The config's ``policy`` name of ``agents.control.asymmetric.AsymmetricPolicy``.
ASYMMETRIC = "AsymmetricPolicy"
#: Algorithms with a state-value critic the privileged state can feed.
ALGOS = ("ppo",)


def policy_for(name: str) -> Any:
    """The ``policy`` argument of the SB3 constructor for the config name ``name``.

    An explicit map (config strings are never evaluated): ``AsymmetricPolicy``
    is the class, the other names (per algorithm in ``agents.control.algorithms``)
    are SB3's own strings.
    """
    if name == ASYMMETRIC:
        from ..control.asymmetric import AsymmetricPolicy

        return AsymmetricPolicy
    return name


def check(cfg: dict[str, Any]) -> None:
    """``UsageError`` unless ``policy`` and ``env_kwargs.privileged`` fit together."""
    env_kwargs = cfg.get("env_kwargs") or {}
    privileged = env_kwargs.get("privileged", False) if isinstance(env_kwargs, dict) else False
    if not isinstance(privileged, bool):
        raise UsageError(f"config entry env_kwargs.privileged must be true or false, "
                         f"got {privileged!r}")  # fmt: skip
    policy = cfg.get("policy", "MlpPolicy")
    if policy != ASYMMETRIC:
        if privileged:
            raise UsageError(f"config entry env_kwargs.privileged: true needs policy {ASYMMETRIC} "
                             f"(policy {policy!r} would act on the true state)")  # fmt: skip
        return
    if cfg.get("algo") not in ALGOS:
        raise UsageError(f"config entry policy {ASYMMETRIC} needs algo one of {ALGOS}, "
                         f"got {cfg.get('algo')!r}")  # fmt: skip
    if not privileged:
        raise UsageError(f"config entry policy {ASYMMETRIC} needs env_kwargs.privileged: true "
                         f"(its critic reads the true state), got {privileged!r}")  # fmt: skip
    if int(cfg.get("frame_stack") or 1) != 1:
        raise UsageError(f"config entry frame_stack must be 1 with policy {ASYMMETRIC} (the "
                         f"privileged state is Markov), got {cfg['frame_stack']!r}")  # fmt: skip
    from ..control.asymmetric import FIXED_KWARGS

    pk = cfg.get("policy_kwargs") or {}
    given = [k for k in FIXED_KWARGS if isinstance(pk, dict) and k in pk]
    if given:
        raise UsageError(f"config entry policy_kwargs.{given[0]}: {ASYMMETRIC} sets it itself")
