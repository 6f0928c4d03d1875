"""The plan of a tuning run: what every trial needs, checked once and sent to the workers."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..evaluation.rollout import EvalSettings
from ..training.command import TrainArgs
from .space import Dim, yaml_text


@dataclass(frozen=True)
class Plan:
    """Everything a trial needs, checked and picklable (sent to every worker)."""

    base: TrainArgs
    dims: dict[str, Dim]
    routes: dict[str, str]  # key -> "p" (algorithm argument) or "s" (config key)
    seed: int
    report_every: int
    evaluation: EvalSettings
    run_root: Path

    def train_args(self, seed: int, values: dict[str, Any], name: str) -> TrainArgs:
        """The ``agents.train`` arguments of one trial (``values`` keyed like ``dims``)."""
        items = {k: f"{self.dims[k].key}={yaml_text(v)}" for k, v in values.items()}
        p = [item for k, item in items.items() if self.routes[k] == "p"]
        s = [item for k, item in items.items() if self.routes[k] == "s"]
        return replace(self.base, seed=seed, hyperparams=[*self.base.hyperparams, *p],
                       settings=[*self.base.settings, *s, f"checkpoint_freq={self.report_every}"],
                       run_root=self.run_root, run_name=name, progress_bar=False)  # fmt: skip
