"""Trials of ``agents.train`` configurations on Ray Tune: several seeds, or a search.

Modules: ``space`` (the search space: ``KEY=KIND:ARGS``), ``plan`` (what every
trial needs), ``trial`` (one trial on a Ray worker: train, score the
checkpoints), ``command`` (the command line, the Ray Tune run, the summary).
``python -m agents.tune`` and ``vivenv-tune`` run ``main``.
"""

from __future__ import annotations


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``vivenv-tune`` / ``python -m agents.tune``: the exit status."""
    from .command import main as command_main

    return command_main(argv)
