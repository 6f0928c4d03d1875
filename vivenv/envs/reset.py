"""The start of an episode: the flow speed and initial state drawn at a reset.

``draw_reset`` is the one implementation of the reset draws (fixed order,
one generator), shared by ``BeamTMDEnv`` and every copy of
``BeamTMDVecEnv``, so equal seeds give equal episodes. ``cfg`` is a
``config.EnvConfig`` (read by attribute; this module sits below ``config``,
which re-exports its names).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import validation as V
from ..physics.model import Assembled

#: Range of the random initial wake amplitude (the beam starts at rest).
WAKE_AMPLITUDE_RANGE = (0.05, 0.15)
RESET_OPTIONS = ("flow_speed", "flow_speed_range", "flow_speed_values", "state")


def passive_controls(cfg) -> tuple[float, float]:
    """``(c, F)`` held during warm-up and seen by the reset measurement."""
    return (cfg.params.c if cfg.tmd else 0.0), 0.0


def _flow_from_options(rng: np.random.Generator, options: Mapping[str, Any], u: float) -> float:
    if options.get("flow_speed") is not None:
        return V.nonnegative("flow_speed", options["flow_speed"])
    if options.get("flow_speed_range") is not None:
        low, high = V.flow_range(options["flow_speed_range"])
        return float(rng.uniform(low, high))
    if options.get("flow_speed_values") is not None:
        values = V.flow_values(options["flow_speed_values"])
        return float(values[rng.integers(len(values))])
    return u


def draw_reset(
    rng: np.random.Generator,
    cfg,
    asm: Assembled,
    u: float,
    options: Mapping[str, Any] | None,
) -> tuple[float, np.ndarray]:
    """Flow speed and initial state of a new episode, drawn from ``rng``.

    Draw order (fixed, so equal seeds give equal episodes): the flow speed
    if ``options`` asks for a random one, then the wake amplitude
    ``A ~ U(WAKE_AMPLITUDE_RANGE)`` and phase ``phi ~ U(0, 2 pi)``. The beam
    and absorber start at rest; every wake variable starts at
    ``q = A cos(phi)``, ``q' = -A Omega_0s u sin(phi)`` (a point on the free
    wake's small-amplitude oscillation). ``options["state"]`` replaces the
    random state by a given one (no state draws).

    Returns
    -------
    u : float
    x0 : ndarray, shape (n_state,)
    """
    options = {} if options is None else options
    if not isinstance(options, Mapping):
        raise TypeError(f"options must be a dict or None, got {options!r}")
    unknown = set(options) - set(RESET_OPTIONS)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: {RESET_OPTIONS}")
    u = _flow_from_options(rng, options, u)
    if options.get("state") is not None:
        x0 = np.array(options["state"], dtype=np.float64)
        if x0.shape != (asm.n_state,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"options['state'] must be {asm.n_state} finite numbers, got {x0!r}")
        return u, x0
    amp = rng.uniform(*WAKE_AMPLITUDE_RANGE)
    phase = rng.uniform(0.0, 2.0 * math.pi)
    x0 = np.zeros(asm.n_state)
    x0[asm.sl_q] = amp * math.cos(phase)
    x0[asm.sl_qd] = -amp * cfg.params.Omega_0s * u * math.sin(phase)
    return u, x0
