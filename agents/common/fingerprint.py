"""Fingerprints of what the physics does: hashes of short fixed trajectories.

A cache of results computed with the simulator (the tuned baselines,
``agents.evaluation.tuning``; the reference histories,
``agents.references.cache``) keys on these, so a refactor that keeps every
bit keeps the cache and any change of the dynamics, the integrator or the
step invalidates it.
"""

from __future__ import annotations

import functools
import hashlib
from typing import Any

import numpy as np

from vivenv import SystemParams
from vivenv.physics.tmd import tuned_device


@functools.lru_cache(maxsize=1)
def physics_fingerprint() -> str:
    """SHA-256 of what the physics does, not of how its code reads.

    Four fixed scenarios of the batched environment step, 60 control steps
    each, random actions from a fixed seed: semi-active control of the Den
    Hartog absorber at three flow speeds across lock-in, the same under
    active control, the seed's stiff absorber with the stretching
    nonlinearity and the full observation, and the bare beam with a uniform
    wake. Observations, rewards and the applied damping / force are hashed
    bit for bit. About 0.1 s once the kernels are compiled.
    """
    from vivenv.vector import BeamTMDVecEnv

    speeds = [0.8, 1.0, 1.3]
    scenarios = (
        dict(params=tuned_device(SystemParams())),
        dict(params=tuned_device(SystemParams()), control="active"),
        dict(params=SystemParams(nonlinearity="stretching"), observation="full"),
        dict(params=SystemParams(wake="uniform"), absorber="none"),
    )
    h = hashlib.sha256()
    for kwargs in scenarios:
        venv = BeamTMDVecEnv(3, seed=7, flow_speed=speeds, warmup=2.0, **kwargs)
        # In tiles, as the evaluation's batches step (the same bits as rows): a job that
        # only evaluates then never compiles the row step for these three copies alone.
        venv._batch.use_tiles()
        _hash_steps(h, venv, 60, ("damping", "force"))
    return h.hexdigest()


def _hash_steps(h: Any, venv: Any, n_steps: int, keys: tuple[str, ...]) -> None:
    """Feed ``h`` the reset and ``n_steps`` steps of random actions (seed 11): the
    observations, rewards and the ``info`` entries ``keys`` of every copy, bit for bit."""
    rng = np.random.default_rng(11)
    h.update(venv.reset().tobytes())
    for _ in range(n_steps):
        obs, rew, _, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 1)).astype(np.float32))
        h.update(obs.tobytes())
        h.update(rew.tobytes())
        h.update(np.array([[i[k] for k in keys] for i in infos]).tobytes())


@functools.lru_cache(maxsize=1)
def mr_fingerprint() -> str:
    """SHA-256 of the MR damper's env step (``physics_fingerprint``'s idea, ``device="mr"``).

    Three copies across lock-in, 40 control steps of random commands; the
    observations, rewards and damper forces hashed bit for bit.
    """
    from vivenv.vector import BeamTMDVecEnv

    h = hashlib.sha256()
    venv = BeamTMDVecEnv(3, seed=7, flow_speed=[0.8, 1.0, 1.3], warmup=2.0, device="mr",
                         params=tuned_device(SystemParams()))  # fmt: skip
    _hash_steps(h, venv, 40, ("damper_force",))
    return h.hexdigest()
