"""The algorithm table: every learner agents.train, agents.tune and agents.evaluate know.

One row per algorithm name: where its class lives (imported only when asked
for: SB3 and sb3-contrib pull in torch) and what sets it apart from the
others, namely whether it learns off-policy (a replay buffer, a checkpoint
with ``replay_buffer.pkl``) and whether its policy is recurrent (an LSTM
state carried from step to step, reset at each episode start). The CLI
choices, the config checks and the policy loader all read this table, so an
algorithm is added in one place.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class Algorithm:
    """One learner of the table.

    Attributes
    ----------
    name : str
        The config's ``algo`` entry and the CLI's ``--algo`` value.
    module, cls : str
        Where the class lives (``importlib``; config strings are never evaluated).
    off_policy : bool
        Learns from a replay buffer (SAC, TD3, TQC).
    recurrent : bool
        The policy keeps a hidden state (``predict(obs, state, episode_start)``).
    policies : tuple of str
        The policy names its constructor accepts in a config (``policy``).
    """

    name: str
    module: str
    cls: str
    off_policy: bool = False
    recurrent: bool = False
    policies: tuple[str, ...] = ("MlpPolicy",)

    def load_class(self) -> type:
        """The SB3 class (imports its package)."""
        return getattr(importlib.import_module(self.module), self.cls)


TABLE: dict[str, Algorithm] = {
    a.name: a
    for a in (
        # AsymmetricPolicy: agents.control.asymmetric (critic on the privileged state)
        Algorithm("ppo", "stable_baselines3", "PPO", policies=("MlpPolicy", "AsymmetricPolicy")),
        Algorithm("sac", "stable_baselines3", "SAC", off_policy=True),
        Algorithm("td3", "stable_baselines3", "TD3", off_policy=True),
        Algorithm("tqc", "sb3_contrib", "TQC", off_policy=True),
        Algorithm(
            "recurrent-ppo",
            "sb3_contrib",
            "RecurrentPPO",
            recurrent=True,
            policies=("MlpLstmPolicy",),
        ),  # fmt: skip
    )
}


def names() -> list[str]:
    """The algorithm names, sorted (the CLI choices)."""
    return sorted(TABLE)


def get(name: str) -> Algorithm:
    """The table row of ``name``; ValueError (one line, the allowed names) if unknown."""
    if name not in TABLE:
        raise ValueError(f"algo must be one of {names()}, got {name!r}")
    return TABLE[name]
