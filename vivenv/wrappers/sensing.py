"""Sensing wrappers: noise on the observation."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ._common import require_env

#: Entries of the observation that SensorNoise leaves exact by default.
NOISELESS = ("action", "u")
# Tag of the SensorNoise generator's seed sequence, keeping its stream
# independent of the environment's own (seeded with the same integer).
_NOISE_STREAM = 0x5E5
#: Largest sensor-noise standard deviation: the observation is in units of the
#: reference amplitude, so 1000 is noise a thousand times the locked-in motion.
MAX_NOISE_STD = 1.0e3


def noise_rng(seed: int) -> np.random.Generator:
    """The ``SensorNoise`` generator of an episode reset with ``seed`` (independent stream)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_NOISE_STREAM,)))


class SensorNoise(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Add Gaussian noise to the measured observation entries.

    ``obs + std * N(0, 1)`` on every entry except those named in
    ``NOISELESS`` (``action`` and ``u``, which the controller knows). The
    observation is dimensionless (``eta`` in units of ``eta_ref``, ...), so
    ``std=0.05`` is 5 % of the reference amplitude. The noise generator is
    seeded at ``reset(seed=s)`` from ``s`` (an independent stream: the
    physics is the same with and without noise) and is otherwise fresh.
    On a ``privileged=True`` env it adds the noise to the ``"obs"`` entry
    only: the true state stays exact (it is the teacher's, not a sensor's).

    Parameters
    ----------
    env : gymnasium.Env
    std : float or array_like
        Standard deviation, one value or one per observation entry (>= 0).
    """

    def __init__(self, env: gym.Env, std: float | Sequence[float]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, std=std)
        require_env(env)
        super().__init__(env)
        space = self.observation_space
        #: The Dict entry that holds the sensors (``privileged=True``), or None.
        self._key = "obs" if isinstance(space, gym.spaces.Dict) and "obs" in space.spaces else None
        shape = (space[self._key] if self._key else space).shape
        try:
            arr = np.broadcast_to(np.asarray(std, dtype=np.float64), shape).copy()
        except (TypeError, ValueError):
            raise ValueError(f"std must be a number or {shape} numbers, got {std!r}") from None
        if not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > MAX_NOISE_STD):
            raise ValueError(f"std must be finite and in [0, {MAX_NOISE_STD:g}], got {std!r}")
        names = self.env.get_wrapper_attr("obs_names")
        if shape != (len(names),):
            raise ValueError(
                f"SensorNoise needs the flat BeamTMDEnv observation ({len(names)},), got shape "
                f"{shape} (apply it before frame stacking)"
            )
        arr[[i for i, n in enumerate(names) if n in NOISELESS]] = 0.0
        self.std = arr.astype(np.float32)
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._rng = noise_rng(seed)
        return super().reset(seed=seed, options=options)

    def observation(self, observation: Any) -> Any:
        if self._key is not None:
            return {**observation, self._key: self._noisy(observation[self._key])}
        return self._noisy(observation)

    def _noisy(self, observation: np.ndarray) -> np.ndarray:
        noise = self._rng.standard_normal(observation.shape, dtype=np.float32)
        return observation + self.std * noise
