"""The twin's exact gradient against the numba env's forward rollout, in one run.

Cases (default system, semi-active v1 range, a smooth action history, after a
seeded reset and 25 time units of warm-up):

- one copy: the numba env stepped ``--steps`` times (``BeamTMDVecEnv(1)``) against
  ``vivenv.diff.window_cost`` of the same window, value only and value + gradient;
- ``--copies`` copies: the batched numba env (one ``BeamTMDVecEnv(B)`` stepped
  ``--steps`` times, and the same copies stepped one after another, serially)
  against one batched ``window_cost`` call (value + gradient of every copy).

Warm figures (every program compiled first; the compile / first-call time is
printed apart). Each time is the best of ``--repeat`` runs, per wall-clock and
per CPU second of this process. Targets (issue 23): value and gradient of one
copy's 1000-step window in <= 20x the numba rollout, of 64 copies in <= 10x the
batched numba rollout. Prints; asserts nothing (the machine may be shared).

Run: ``python benchmarks/bench_diff.py [--steps 1000] [--copies 64] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import vivenv.diff as D
from vivenv.envs.config import V1_KWARGS
from vivenv.vector import BeamTMDVecEnv


def clocks() -> np.ndarray:
    return np.array([time.perf_counter(), time.process_time()])


def best(fn, repeat: int) -> np.ndarray:
    """Best (wall, CPU) seconds of ``repeat`` calls of ``fn``."""
    out = np.full(2, np.inf)
    for _ in range(repeat):
        t0 = clocks()
        fn()
        out = np.minimum(out, clocks() - t0)
    return out


def history(n: int, copies: int) -> np.ndarray:
    t = np.arange(n) * 0.025
    return np.stack([0.6 * np.sin(2 * np.pi * t / 7.0 + k) for k in range(copies)])


def env(copies: int, speeds: np.ndarray) -> BeamTMDVecEnv:
    venv = BeamTMDVecEnv(copies, flow_speed=list(speeds), warmup=25.0, **V1_KWARGS)
    venv.seed(0)
    venv.reset()
    return venv


def numba_rollout(venv: BeamTMDVecEnv, acts: np.ndarray) -> None:
    snaps = [venv.get_state(i) for i in range(venv.num_envs)]
    for k in range(acts.shape[1]):
        venv.step(acts[:, k : k + 1])
    for i, s in enumerate(snaps):
        venv.set_state(i, s)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--copies", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip", type=int, default=400)
    args = ap.parse_args(argv)
    n, B, r = args.steps, args.copies, args.repeat
    skip = min(args.skip, n - 1)
    rows = []

    one = env(1, np.array([1.0]))
    a1 = history(n, 1)
    t0 = clocks()
    D.window_cost(one, 0, a1[0], skip, grad=False)
    D.window_cost(one, 0, a1[0], skip)
    first1 = clocks() - t0
    base1 = best(lambda: numba_rollout(one, a1), r)
    rows.append(("1 copy: numba env rollout", base1, base1))
    rows.append(
        (
            "1 copy: twin value",
            best(lambda: D.window_cost(one, 0, a1[0], skip, grad=False), r),
            base1,
        )
    )
    rows.append(("1 copy: twin value + gradient",
                 best(lambda: D.window_cost(one, 0, a1[0], skip), r), base1))  # fmt: skip

    speeds = np.linspace(0.5, 1.6, B)
    many = env(B, speeds)
    aB = history(n, B)
    idx = list(range(B))
    t0 = clocks()
    D.window_cost(many, idx, aB, skip)
    firstB = clocks() - t0
    baseB = best(lambda: numba_rollout(many, aB), r)
    singles = [env(1, speeds[i : i + 1]) for i in range(B)]
    serial = best(lambda: [numba_rollout(e, aB[i : i + 1]) for i, e in enumerate(singles)], 1)
    rows.append((f"{B} copies: numba batched rollout", baseB, baseB))
    rows.append((f"{B} copies: numba, one copy after another", serial, baseB))
    rows.append((f"{B} copies: twin value + gradient, one call",
                 best(lambda: D.window_cost(many, idx, aB, skip), r), baseB))  # fmt: skip

    print(f"{n} control steps per copy, warm (best of {r}); ratio against the numba rollout "
          "of the same copies")  # fmt: skip
    print(f"{'case':48s} {'wall s':>9s} {'CPU s':>9s} {'x numba (wall)':>15s} {'(CPU)':>7s}")
    for name, t, base in rows:
        ratio = t / base
        print(f"{name:48s} {t[0]:9.4f} {t[1]:9.4f} {ratio[0]:15.1f} {ratio[1]:7.1f}")
    print(f"first calls (compile or persistent-cache load): 1 copy {first1[0]:.1f} s wall, "
          f"{B} copies {firstB[0]:.1f} s wall")  # fmt: skip
    print(
        "targets: 1 copy value + gradient <= 20x; "
        f"{B} copies in one call <= 10x the batched numba rollout"
    )


if __name__ == "__main__":
    main()
