"""Cost per control step of ``mpc-observer`` and the error of its state estimate.

1. Timing (``bench_mpc.py`` style): ``MPCObserver`` live on one episode at
   ``u = 1``, planning from step 5 on; the median wall and CPU (process)
   time per control step after the first steps (warm: numba loaded), and
   the filter's share (the steps before planning). The documented target is
   <= 20 ms per control step of one episode on one core; on a shared machine
   the CPU time is the fairer figure.
2. Estimator error per speed: the ensemble filter of ``mpc-observer``
   (default ``FilterSettings``) riding along an episode per speed of the
   nominal grid (the scheduled hybrid law acting, the evaluation's warm-up),
   the true state read by this script (never by the filter): the RMS of the
   error over the evaluation's window divided by the RMS of the true value,
   for the wake variables ``q`` and the modal displacements ``y``.

Asserts nothing. Run: ``python benchmarks/bench_mpc_observer.py [--steps 60] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np

from agents.evaluation.rollout import DEFAULT_SPEEDS, EvalSettings, rollout
from agents.evaluation.tuning import lookup
from agents.references import WARM_START_LAW
from agents.references.estimator import EnsembleFilter, FilterSettings
from agents.references.mpc import MPCSettings
from agents.references.mpc_observer import MPCObserver
from agents.registry import make_controller
from vivenv.vector import BeamTMDVecEnv

WARM = 10


class _Timed(MPCObserver):
    """Adds the CPU time of every step."""

    def predict(self, *args, **kwargs):  # noqa: ANN002, ANN003, ANN201
        t0 = time.process_time()
        out = super().predict(*args, **kwargs)
        self.cpu_times.append(time.process_time() - t0)
        return out


def timing(tuned: dict, steps: int) -> dict:
    law = make_controller(WARM_START_LAW, tuned)
    c = _Timed(law, MPCSettings(), FilterSettings(), settle=5)
    c.cpu_times = []
    rollout(c, EvalSettings(speeds=(1.0,), episodes=1, n_steps=steps, skip=0))
    out = {"wall_ms": 1e3 * statistics.median(c.step_times[WARM:]),
           "cpu_ms": 1e3 * statistics.median(c.cpu_times[WARM:]),
           "filter_only_cpu_ms": 1e3 * statistics.median(c.cpu_times[1:5])}  # fmt: skip
    print(f"mpc-observer, 1 episode: {out['wall_ms']:.1f} ms wall, {out['cpu_ms']:.1f} ms CPU "
          f"per control step (median of {steps - WARM}); filter alone "
          f"{out['filter_only_cpu_ms']:.1f} ms CPU")  # fmt: skip
    return out


def estimator_error(tuned: dict, settings: EvalSettings) -> dict:
    law = make_controller(WARM_START_LAW, tuned)
    speeds = list(settings.speeds)
    env = BeamTMDVecEnv(len(speeds), seed=settings.seed, flow_speed=speeds,
                        warmup=settings.warmup, max_episode_steps=settings.n_steps + 1,
                        **law.env_kwargs)  # fmt: skip
    law.bind(env)
    obs = env.reset()
    f = EnsembleFilter(env, len(speeds), FilterSettings())
    f.start(obs)
    sq_err, sq = 0.0, 0.0
    for t in range(settings.n_steps):
        a, _ = law.predict(obs)
        obs, _, _, _ = env.step(a)
        f.step(obs)
        if t >= settings.skip:
            x = np.stack([env.get_state(i)["x"] for i in range(len(speeds))])
            sq_err = sq_err + (f.mean() - x) ** 2
            sq = sq + x**2
    f.close()
    env.close()
    q, y = slice(f.i_q, f.i_p), slice(0, f.n_modes)
    out = {}
    for i, u in enumerate(speeds):
        out[f"{u:g}"] = {"q": float(np.sqrt(sq_err[i, q].sum() / sq[i, q].sum())),
                         "y": float(np.sqrt(sq_err[i, y].sum() / sq[i, y].sum()))}  # fmt: skip
        print(f"u = {u:.2f}: RMS error / RMS, wake q {out[f'{u:g}']['q']:.3f}, "
              f"modes y {out[f'{u:g}']['y']:.3f}")  # fmt: skip
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=60, help="control steps timed")
    p.add_argument("--out", type=Path, default=None, help="folder for bench_mpc_observer.json")
    args = p.parse_args()
    tuned = lookup(EvalSettings(), log=lambda _: None)
    if WARM_START_LAW not in tuned:
        raise SystemExit("the committed tuned baselines are missing")
    result = {"timing": timing(tuned, args.steps),
              "estimator_error": estimator_error(tuned, EvalSettings(speeds=DEFAULT_SPEEDS)),
              "filter": FilterSettings().__dict__}  # fmt: skip
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_mpc_observer.json").write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
