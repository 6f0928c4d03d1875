"""Compile the numba kernels into their on-disk cache before the tests start.

``python tests/_warmup.py JOB ...`` runs the named jobs: each touches one
family of compiled code through the public API (a step of the env, the
vector env, the simulator ...), so that numba compiles it and writes it to
``__pycache__`` (``cache=True``). ``conftest.py`` runs the jobs in as many
processes as the suite has workers, split by their measured cost, so that a
fresh clone compiles each kernel once, on every core, instead of once per
worker; the workers then load the kernels from the cache. Nothing here
checks a result: the tests do.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

#: Warm-up jobs by name; the cost (CPU seconds to compile from a cold cache,
#: measured on the project's machine) only decides how the jobs are split.
JOBS: dict[str, tuple[float, Callable[[], None]]] = {}


def job(cost: float) -> Callable[[Callable[[], None]], Callable[[], None]]:
    def register(fn: Callable[[], None]) -> Callable[[], None]:
        JOBS[fn.__name__] = (cost, fn)
        return fn

    return register


def _env_steps(n: int = 2, **kwargs) -> None:
    import gymnasium as gym

    import vivenv  # noqa: F401 - registers the ids

    env = gym.make(kwargs.pop("id", "vivenv/BeamTMD-v0"), warmup=0.2, **kwargs)
    env.reset(seed=0)
    for _ in range(n):
        env.step(env.action_space.sample())
    env.close()


def _vec_steps(n_envs: int, n: int = 2, **kwargs) -> None:
    import numpy as np

    from vivenv.vector import BeamTMDVecEnv

    venv = BeamTMDVecEnv(n_envs, seed=0, warmup=0.2, **kwargs)
    venv.reset()
    dim = venv.action_space.shape[0]
    for _ in range(n):
        venv.step(np.zeros((n_envs, dim), np.float32))
    venv.close()


@job(10)
def simulator() -> None:
    from vivenv import Simulator, SystemParams

    Simulator(SystemParams()).simulate(duration=0.5, u=1.0)
    Simulator(SystemParams(absorber="none")).simulate(duration=0.5, u=1.0)


@job(14)
def env_rows() -> None:
    _env_steps()
    _env_steps(control="active")
    _env_steps(id="vivenv/BeamTMD-v1", control="semi-active-kc")
    _vec_steps(4)


@job(24)
def vec_tiles() -> None:
    _vec_steps(64)


@job(12)
def vec_threads() -> None:
    _vec_steps(64, parallel=True)


@job(15)
def mr_device() -> None:
    _env_steps(device="mr")
    _vec_steps(4, device="mr")


@job(18)
def fingerprints() -> None:
    from agents.common.fingerprint import mr_fingerprint, physics_fingerprint

    physics_fingerprint()
    mr_fingerprint()


def split(n: int) -> list[list[str]]:
    """The jobs in ``n`` groups of about equal cost (largest first, to the lightest group)."""
    groups: list[list[str]] = [[] for _ in range(max(n, 1))]
    load = [0.0] * len(groups)
    for name, (cost, _) in sorted(JOBS.items(), key=lambda kv: -kv[1][0]):
        i = load.index(min(load))
        groups[i].append(name)
        load[i] += cost
    return [g for g in groups if g]


def main(names: list[str]) -> int:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's packages
    for name in names:
        t0 = time.process_time()
        JOBS[name][1]()
        print(f"{name} {time.process_time() - t0:.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
