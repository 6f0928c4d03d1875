"""Cost of the ``mpc`` reference per control step, at its default settings.

Times ``agents.references.mpc.MPC`` live (no cache) on the evaluation's default
system (the Den Hartog device on the ``vivenv/BeamTMD-v1`` damper, the
scheduled hybrid groundhook law as the tail), planning at every step
(``skip = 0``: the whole episode is the window), for one episode at
``u = 1`` and for the main evaluation's batch (12 speeds x 2 episodes,
planned together). Prints the wall time per control step of the batch and
per episode (batch time / episodes) after a few warm-up steps, with the
settings, and the RMS against the law's over the same steps. Asserts
nothing (the machine may be shared); the documented target is <= 50 ms per
control step of one episode.

Run: ``python benchmarks/bench_mpc.py [--steps 60]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import asdict

from agents.evaluation.rollout import DEFAULT_SPEEDS, EvalSettings, mean_rms, rollout
from agents.evaluation.tuning import lookup
from agents.references import WARM_START_LAW
from agents.references.mpc import MPC, MPCSettings
from agents.registry import make_controller

WARMUP_STEPS = 5


def measure(speeds: tuple[float, ...], episodes: int, steps: int, tuned: dict) -> None:
    settings = EvalSettings(speeds=speeds, episodes=episodes, n_steps=steps, skip=0)
    law = make_controller(WARM_START_LAW, tuned)
    mpc = MPC(law, MPCSettings(), cache=None)
    t0 = time.perf_counter()
    rows = rollout(mpc, settings)
    wall = time.perf_counter() - t0
    per_step = statistics.median(mpc.step_times[WARMUP_STEPS:])
    n = len(speeds) * episodes
    print(f"{n:3d} episode(s): {1e3 * per_step:7.1f} ms per control step of the batch, "
          f"{1e3 * per_step / n:6.1f} ms per episode-step (median over {steps - WARMUP_STEPS} "
          f"steps; rollout {wall:.1f} s); mean RMS {mean_rms(rows):.6f}, "
          f"law {mean_rms(rollout(law, settings)):.6f}")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=60, help="control steps timed per case")
    args = p.parse_args()
    tuned = lookup(EvalSettings(), log=lambda _: None)
    if WARM_START_LAW not in tuned:
        raise SystemExit(
            "the committed tuned baselines are missing (agents/evaluation/tuned_baselines.json)"
        )
    print(f"mpc defaults: {asdict(MPCSettings())}")
    measure((1.0,), 1, args.steps, tuned)
    measure(DEFAULT_SPEEDS, 2, args.steps, tuned)


if __name__ == "__main__":
    main()
