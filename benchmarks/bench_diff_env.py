"""Functional-env throughput: ``BeamTMDGymnax`` under ``jit(vmap)`` beside ``BeamTMDVecEnv``.

Measures on the default system (u = 1, semi-active v0, random actions in
[-1, 1], auto-reset on, as learners step), for B = 1, 64, 1024 copies in one
run:

- the numba batched env, ``BeamTMDVecEnv(B).step`` (serial kernel, the
  default; SoA tiles from ``batch_soa.MIN_COPIES`` copies on);
- the gymnax env's auto-reset ``step`` under ``jit(vmap)``, called once per
  env step from Python (``per call``: what a Python training loop pays,
  dispatch included);
- the same ``vmap(step)`` inside one jitted ``lax.scan`` of ``--scan`` steps
  per call (``in scan``: how PureJaxRL-style learners run it);

each warm (the compile, or the load from JAX's persistent cache, is timed
and printed apart), in env-steps (copies x steps) per wall-clock second and
per CPU second of this process (``process_time``, summed over threads: XLA
may use both cores, numba's serial kernel one). Prints; asserts nothing
(the machine may be shared).

The gymnax ``step`` computes a reset for every copy at every step and keeps
it where an episode ended (``jax.lax.select``): with ``warmup > 0`` that
reset integrates the warm-up each step. The default here is ``warmup=0`` on
both sides; ``--warmup 25 --batch-step`` measures the scan with
``env.step_batch`` (per call and in the scan), which computes the resets
only on steps where an episode ended (the numba env warms up only then
too). ``--warmup 25`` without it is slow: every step integrates every
copy's warm-up.

Run: ``python benchmarks/bench_diff_env.py [--seconds 2] [--scan 50] [--batches 1 64 1024]
[--warmup T] [--batch-step]`` (``--quick``: 0.5 s per case, 20 steps per scan).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from vivenv.diff import BeamTMDGymnax  # turns on float64 in JAX (before any array is made)
from vivenv.vector import BeamTMDVecEnv


def clocks() -> np.ndarray:
    return np.array([time.perf_counter(), time.process_time()])


def rates(count: float, start: np.ndarray) -> tuple[float, float]:
    """(per wall second, per CPU second of this process)."""
    wall, cpu = clocks() - start
    return count / wall, count / cpu


def numba_rate(B: int, seconds: float, warmup: float) -> tuple[float, float]:
    venv = BeamTMDVecEnv(B, seed=0, warmup=warmup)
    venv.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (8, B, 1)).astype(np.float32)
    venv.step(actions[0])  # warm (numba compiles or loads its cache)
    n, t0 = 0, clocks()
    while time.perf_counter() - t0[0] < seconds or n < 3:
        venv.step(actions[n % 8])
        n += 1
    return rates(n * B, t0)


def gymnax_per_call(
    env, B: int, seconds: float, batch_step: bool
) -> tuple[float, tuple[float, float]]:
    """(compile seconds, rates) of ``jit(vmap(env.step))`` (or ``step_batch``) once per step."""
    params = env.default_params
    # separate arrays, made before the clock starts: indexing one would be an op per call
    keys = list(jax.random.split(jax.random.key(0), (8, B)))
    actions = list(jax.random.uniform(jax.random.key(1), (8, B, 1), jnp.float32, -1.0, 1.0))
    _, state = jax.jit(jax.vmap(env.reset, (0, None)))(keys[0], params)
    step = env.step_batch if batch_step else jax.jit(jax.vmap(env.step, (0, 0, 0, None)))
    t = time.perf_counter()
    jax.block_until_ready(step(keys[0], state, actions[0], params))
    compile_s = time.perf_counter() - t
    n, t0 = 0, clocks()
    while time.perf_counter() - t0[0] < seconds or n < 3:
        _, state, *_ = step(keys[n % 8], state, actions[n % 8], params)
        n += 1
    jax.block_until_ready(state)
    return compile_s, rates(n * B, t0)


def gymnax_in_scan(
    env, B: int, seconds: float, length: int, batch_step: bool
) -> tuple[float, tuple[float, float]]:
    """(compile seconds, rates) of ``length`` steps of ``vmap(env.step)`` in one jitted scan.

    ``batch_step``: ``env.step_batch`` instead (the resets computed only when one is due).
    """
    params = env.default_params
    step = env.step_batch if batch_step else jax.vmap(env.step, (0, 0, 0, None))

    @jax.jit
    def run(key, state):
        def body(carry, _):
            key, state = carry
            key, k_a, k_s = jax.random.split(key, 3)
            a = jax.random.uniform(k_a, (B, 1), jnp.float32, -1.0, 1.0)
            _, state, reward, *_ = step(jax.random.split(k_s, B), state, a, params)
            return (key, state), reward

        (key, state), rewards = jax.lax.scan(body, (key, state), None, length=length)
        return key, state, rewards.sum()

    _, state = jax.jit(jax.vmap(env.reset, (0, None)))(jax.random.split(jax.random.key(0), B),
                                                        params)  # fmt: skip
    key = jax.random.key(2)
    t = time.perf_counter()
    key, state, _ = jax.block_until_ready(run(key, state))
    compile_s = time.perf_counter() - t
    n, t0 = 0, clocks()
    while time.perf_counter() - t0[0] < seconds or n < 2:
        key, state, _ = run(key, state)
        n += 1
    jax.block_until_ready(state)
    return compile_s, rates(n * length * B, t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per case")
    parser.add_argument("--scan", type=int, default=50, help="env steps per jitted scan call")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024], metavar="B")
    parser.add_argument("--quick", action="store_true", help="0.5 s per case, 20-step scans")
    parser.add_argument("--warmup", type=float, default=0.0, help="warm-up time of both envs")
    parser.add_argument(
        "--batch-step",
        action="store_true",
        help="scan env.step_batch (resets only when due) instead of vmap(env.step)",
    )
    args = parser.parse_args()
    start = time.perf_counter()
    if args.quick:
        args.seconds, args.scan = 0.5, 20
    print(f"cores: {os.cpu_count()}, load average: {os.getloadavg()[0]:.2f}; jax {jax.__version__} "
          f"on {jax.devices()[0].platform}")  # fmt: skip
    t = time.perf_counter()
    env = BeamTMDGymnax(warmup=args.warmup)
    print(
        f"BeamTMDGymnax() built in {time.perf_counter() - t:.2f} s (the twin's level table); "
        f"{env.config.n_sub} integration steps per env step, warmup {env.config.warmup:g}"
    )
    rows = []
    for B in args.batches:
        numba = numba_rate(B, args.seconds, args.warmup)
        c_call, per_call = gymnax_per_call(env, B, args.seconds, args.batch_step)
        c_scan, in_scan = gymnax_in_scan(env, B, args.seconds, args.scan, args.batch_step)
        rows.append((B, numba, per_call, in_scan))
        print(f"  B={B}: compile (or cache load) {c_call:.1f} s per call, {c_scan:.1f} s "
              f"scan of {args.scan}", flush=True)  # fmt: skip
    print("\nenv-steps per second, wall (per CPU-second in brackets)")
    if args.batch_step:
        call, scan = "gymnax step_batch per call", "step_batch in scan"
    else:
        call, scan = "gymnax jit(vmap) per call", "gymnax in scan"
    ratio = "scan/numba wall (CPU)"
    print(f"{'B':>5s} {'numba BeamTMDVecEnv':>26s} {call:>28s} {scan:>26s} {ratio:>22s}")
    for B, numba, per_call, in_scan in rows:
        print(f"{B:>5d} {numba[0]:12,.0f} ({numba[1]:11,.0f}) {per_call[0]:14,.0f} "
              f"({per_call[1]:11,.0f}) {in_scan[0]:12,.0f} ({in_scan[1]:11,.0f}) "
              f"{in_scan[0] / numba[0]:13.2f}x ({in_scan[1] / numba[1]:.2f}x)")  # fmt: skip
    print(f"\nwhole run {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
