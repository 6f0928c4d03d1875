"""Privileged information for training: the true model state beside the observation.

With ``privileged=True`` (``BeamTMDEnv`` and ``BeamTMDVecEnv``) the
observation becomes a ``gymnasium.spaces.Dict``::

    {"obs": <the default Box observation>, "privileged": <the true state>}

``"obs"`` is the default observation, the same array bit for bit. ``"privileged"``
is the model state vector (``physics.model`` layout: modal displacements and
velocities, absorber, wake), then with ``device="mr"`` the damper states
``(z, y, u_f)``, then the flow speed ``u``, unscaled, as float32. It is read
through the state access the snapshots use (``BatchState.get_row``, as
``get_state``), so it is exactly ``get_state()``'s ``x`` (``mr``) and
``flow_speed`` rounded to float32.

Training only. A deployed controller sees the sensors, not the wake or the
modal state, so a policy must not act on ``"privileged"``: it is for critics
(asymmetric actor-critic), teachers (imitation of a state-feedback expert)
and diagnostics. The option changes nothing else: the default observation,
the physics and the seeding are bit for bit those of ``privileged=False``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from .observation import UNBOUNDED, state_names

OBS_KEY = "obs"
PRIVILEGED_KEY = "privileged"
#: Names of the MR damper's states in the privileged vector (``kernels_mr.MR_*`` order).
MR_STATE_NAMES = ("mr_z", "mr_y", "mr_u_f")


def check(value: Any) -> bool:
    """The ``privileged`` option: ``True`` or ``False`` (ValueError otherwise)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"privileged must be True or False, got {value!r}")
    return bool(value)


def names(batch: Any) -> tuple[str, ...]:
    """Entries of the privileged vector of ``batch`` (a ``BatchState`` or its per-copy twin)."""
    out = state_names(batch.sim.asm)
    if batch.config.device == "mr":
        out += list(MR_STATE_NAMES)
    return (*out, "u")


def space(obs_space: spaces.Box, entry_names: tuple[str, ...]) -> spaces.Dict:
    """The ``Dict`` observation space: the default ``obs_space`` and the privileged Box."""
    low = np.full(len(entry_names), -UNBOUNDED, dtype=np.float32)
    low[entry_names.index("u")] = 0.0
    high = np.full(len(entry_names), UNBOUNDED, dtype=np.float32)
    box = spaces.Box(low, high, dtype=np.float32)
    return spaces.Dict({OBS_KEY: obs_space, PRIVILEGED_KEY: box})


def vector(batch: Any, i: int) -> np.ndarray:
    """Copy ``i``'s privileged vector, from its snapshot (``batch.get_row``)."""
    snap = batch.get_row(i)
    parts = [snap["x"], snap.get("mr", np.empty(0)), [snap["flow_speed"]]]
    return np.concatenate(parts).astype(np.float32)
