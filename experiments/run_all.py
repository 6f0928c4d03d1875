"""Run every experiment, one after the other, and print the wall times.

Run: ``python -m experiments.run_all [--quick] [--only NAME ...] [--out ROOT]``.
Each experiment writes to ``ROOT/<name>/`` (default: its own default,
``runs/experiments/<name>/``); ``--out results`` regenerates the committed results.
Any other option is passed to every script (e.g. ``--workers 2``).
"""

from __future__ import annotations

import argparse
import importlib
import time
from collections.abc import Sequence

EXPERIMENTS = (
    "table1_frequencies",
    "fig4_time_response",
    "fig5_stiffness",
    "fig6_frequency_response",
    "fig7_9_dynamics",
    "lock_in_map",
    "convergence",
    "passive_vs_adaptive",
    "mr_damper_loops",
    "mr_replay",
    "variable_stiffness",
    "uncertainty",
    "reference_convergence",
    "adjoint_convergence",
    "stiffness_recovery",
)


def main(argv: Sequence[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", nargs="+", choices=EXPERIMENTS, default=list(EXPERIMENTS))
    parser.add_argument("--out", default="", help="root folder: each experiment writes ROOT/NAME")
    args, passthrough = parser.parse_known_args(argv)
    walls = {}
    for name in args.only:
        t0 = time.perf_counter()
        out = ["--out", f"{args.out.rstrip('/')}/{name}"] if args.out else []
        importlib.import_module(f"experiments.{name}").main([*passthrough, *out])
        walls[name] = time.perf_counter() - t0
    for name, wall in walls.items():
        print(f"{name:28s} {wall:8.1f} s")
    return walls


if __name__ == "__main__":
    main()
