"""Search spaces of ``agents.tune``: ``KEY=KIND:ARGS`` strings to Ray Tune samplers.

KIND is ``uniform:LO:HI``, ``loguniform:LO:HI``, ``int:LO:HI`` (inclusive),
``logint:LO:HI`` or ``choice:V1,V2,...`` (YAML values; a comma inside
brackets stays in its value). A choice is sampled as the YAML text of its
values (Optuna's categorical distribution takes plain values only) and
decoded in the trial. Ray is imported only by ``Dim.sampler``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

KINDS = ("uniform", "loguniform", "int", "logint", "choice")


class UsageError(ValueError):
    """A bad option: exit status 2, nothing started."""


@dataclass(frozen=True)
class Dim:
    """One search dimension: ``kind`` with bounds, or choices as YAML strings."""

    key: str
    kind: str
    low: float = 0.0
    high: float = 0.0
    choices: tuple[str, ...] = ()

    def sampler(self) -> Any:
        from ray import tune

        if self.kind == "choice":  # strings: Optuna's categorical wants plain values
            return tune.choice(list(self.choices))
        if self.kind in ("int", "logint"):
            make = tune.randint if self.kind == "int" else tune.lograndint
            return make(int(self.low), int(self.high) + 1)
        return (tune.uniform if self.kind == "uniform" else tune.loguniform)(self.low, self.high)

    def decode(self, value: Any) -> Any:
        if self.kind == "choice":
            return yaml.safe_load(value)
        return int(value) if self.kind in ("int", "logint") else float(value)

    def example(self) -> Any:
        return self.decode(self.choices[0] if self.kind == "choice" else self.low)


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets: ``"[64, 64],[128]"`` -> two items."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch in "[{"
        depth -= ch in "]}"
        if ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    return [p.strip() for p in parts + [text[start:]] if p.strip()]


def parse_dim(key: str, spec: Any) -> Dim:
    """``Dim`` of ``KEY=spec`` (a ``KIND:ARGS`` string, or a list: a choice)."""
    if isinstance(spec, list):
        if not spec:
            raise UsageError(f"space {key!r}: empty choice list")
        return Dim(key, "choice", choices=tuple(yaml_text(v) for v in spec))
    kind, _, rest = str(spec).partition(":")
    if kind not in KINDS:
        raise UsageError(f"space {key}={spec!r}: kind must be one of {KINDS}")
    if kind == "choice":
        choices = tuple(_split_top(rest))
        if not choices:
            raise UsageError(f"space {key}={spec!r}: choice needs values")
        return Dim(key, kind, choices=choices)
    bounds = rest.split(":")
    try:
        low, high = (float(b) for b in bounds)
    except ValueError:
        raise UsageError(f"space {key}={spec!r}: expected {kind}:LOW:HIGH") from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise UsageError(f"space {key}={spec!r}: need finite LOW < HIGH")
    if kind.startswith("log") and low <= 0:
        raise UsageError(f"space {key}={spec!r}: {kind} needs LOW > 0")
    if kind in ("int", "logint") and not (low.is_integer() and high.is_integer()):
        raise UsageError(f"space {key}={spec!r}: {kind} needs integer bounds")
    return Dim(key, kind, low, high)


def yaml_text(value: Any) -> str:
    return yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()


def parse_space(specs: list[str], space_file: Path | None) -> dict[str, Dim]:
    """The search space of ``--space`` items and ``--space-file`` (items win)."""
    table: dict[str, Any] = {}
    if space_file is not None:
        if not Path(space_file).is_file():
            raise UsageError(f"--space-file {str(space_file)!r} does not exist")
        loaded = yaml.safe_load(Path(space_file).read_text()) or {}
        if not isinstance(loaded, dict):
            raise UsageError(f"--space-file {str(space_file)!r} must be a YAML mapping")
        table.update({str(k): v for k, v in loaded.items()})
    for item in specs:
        key, sep, spec = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--space expects KEY=KIND:ARGS, got {item!r}")
        table[key.strip()] = spec.strip()
    return {key: parse_dim(key, spec) for key, spec in table.items()}
