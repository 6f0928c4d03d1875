"""Randomisation wrappers: the plant's parameters drawn afresh at every reset."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ._common import require_env

# Tag of the RandomParams generator's seed sequence, keeping its stream
# independent of the environment's own (seeded with the same integer).
_PARAMS_STREAM = 0x9A5


def params_rng(seed: int) -> np.random.Generator:
    """The ``RandomParams`` generator of an episode reset with ``seed`` (independent stream)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(_PARAMS_STREAM,)))


class ParamRanges:
    """Plants drawn uniformly from ranges of ``SystemParams`` fields (domain randomisation).

    ``ranges = {"k": (0.7, 1.3), "beta": (0.2, 0.45)}``: with ``relative=True``
    the range multiplies the ``design`` value, else it gives the value itself.
    Fields are drawn in sorted name order. Both ends of every range are checked
    to give a valid plant at construction (ValueError naming the range).
    Shared by ``RandomParams`` (one env) and ``BeamTMDVecEnv(randomize_params=...)``
    (per copy), so both draw the same plants from the same generator.
    """

    def __init__(self, design: Any, ranges: dict[str, Sequence[float]], relative: bool = True):
        from ..physics.params import SystemParams

        fields = {f for f, v in SystemParams().to_dict().items() if isinstance(v, float)}
        if not isinstance(ranges, dict) or not ranges:
            raise ValueError(f"ranges must be a non-empty dict name -> (low, high), got {ranges!r}")
        self.ranges: dict[str, tuple[float, float]] = {}
        for name in sorted(ranges):
            if name not in fields:
                raise ValueError(f"ranges: {name!r} is not a float field of SystemParams "
                                 f"({', '.join(sorted(fields))})")  # fmt: skip
            try:
                lo, hi = (float(v) for v in ranges[name])
            except (TypeError, ValueError):
                raise ValueError(
                    f"ranges[{name!r}] must be (low, high), got {ranges[name]!r}"
                ) from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi) or (relative and lo <= 0):
                raise ValueError(
                    f"ranges[{name!r}] must be finite with low <= high"
                    f"{' and low > 0' if relative else ''}, got {ranges[name]!r}"
                )
            self.ranges[name] = (lo, hi)
        self.relative = bool(relative)
        self.design = design
        # Both ends of every range must give a valid plant: fail now, not mid-training.
        for end in (0, 1):
            self.plant({n: r[end] for n, r in self.ranges.items()})

    def plant(self, draw: dict[str, float]) -> Any:
        """The design with the drawn factors (or values) applied."""
        changes = {n: v * getattr(self.design, n) if self.relative else v for n, v in draw.items()}
        try:
            return self.design.replace(**changes)
        except ValueError as err:
            raise ValueError(f"RandomParams: invalid plant {changes}: {err}") from None

    def draw(self, rng: np.random.Generator) -> Any:
        """A plant drawn from ``rng`` (one uniform per field, sorted by name)."""
        return self.plant({n: float(rng.uniform(lo, hi)) for n, (lo, hi) in self.ranges.items()})

    def values(self, plant: Any) -> dict[str, float]:
        """The randomised fields of ``plant`` (``info["params"]``)."""
        return {n: getattr(plant, n) for n in self.ranges}


class RandomParams(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Domain randomisation: plant parameters drawn afresh at every reset.

    Each named ``SystemParams`` field is drawn uniformly from its range,
    ``ranges = {"k": (0.7, 1.3), "beta": (0.2, 0.45)}``: with
    ``relative=True`` (default) the range multiplies the env's own value
    (its ``params`` at construction), else it gives the value itself
    (``ParamRanges``). The draws come from a generator of the wrapper seeded
    at ``reset(seed=s)`` from ``s`` on a stream of its own (``params_rng``),
    so the env's own draws (flow speed, wake state) are those of an unwrapped
    env with the same seed, and ``reset(seed=s)`` reproduces the episode. If
    the drawn plant needs a smaller integration step than the env's ``dt``
    (``absorber_step_limit``), the env picks one (``dt=None``) for that
    episode. ``info["params"]`` holds the draw. The plant changes through
    ``BeamTMDEnv.set_params``.

    ``BeamTMDVecEnv(n, randomize_params={"ranges": ..., "relative": ...})``
    does the same per copy: its copy ``i`` seeded ``seed + i`` equals this
    wrapper around an env reset with ``seed + i``, bit for bit.

    Parameters
    ----------
    env : gymnasium.Env
        A (wrapped) ``BeamTMDEnv``.
    ranges : dict of str to (low, high)
        ``0 < low <= high`` (relative) or valid values of the field.
    relative : bool
    """

    def __init__(
        self, env: gym.Env, ranges: dict[str, Sequence[float]], relative: bool = True
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, ranges=ranges, relative=relative)
        require_env(env)
        sampler = ParamRanges(env.unwrapped.params, ranges, relative)
        super().__init__(env)
        self.sampler = sampler
        self.ranges, self.relative, self.design = sampler.ranges, sampler.relative, sampler.design
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        if seed is not None:
            self._rng = params_rng(seed)
        plant = self.sampler.draw(self._rng)
        # a drawn absorber may need a smaller step than the env's: let it pick one
        self.env.unwrapped.set_params(plant, auto_dt=True)
        obs, info = self.env.reset(seed=seed, options=options)
        info["params"] = self.sampler.values(plant)
        return obs, info
