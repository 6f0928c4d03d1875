"""The observation's layout: the names and scales of its entries and the Box bounds.

``observation_layout`` is the one description of what an observation holds
(the sensors, the ``"full"`` state, the flow speed, the spring action, the MR
damper force); the compiled step writes the entries in this order
(``vivenv.envs.row_step.measure_row``). ``cfg`` is a ``config.EnvConfig``
(read by attribute; this module sits below ``config``, which re-exports its
names).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..physics.model import Assembled

#: Scale of the wake variables in the "full" observation: the free van der
#: Pol limit cycle has amplitude 2.
WAKE_SCALE = 2.0
SENSOR_NAMES = ("eta", "eta_dot", "eta_ddot", "stroke", "stroke_rate", "action")


def state_names(asm: Assembled) -> list[str]:
    """Names of the model state's entries, in the layout of ``physics.model.state_offsets``."""
    N, Nw = asm.n_modes, asm.n_wake
    names = [f"y_{n + 1}" for n in range(N)] + [f"y_dot_{n + 1}" for n in range(N)]
    names += ["zeta", "zeta_dot"]
    return names + [f"q_{j + 1}" for j in range(Nw)] + [f"q_dot_{j + 1}" for j in range(Nw)]


def observation_layout(cfg, asm: Assembled) -> tuple[tuple[str, ...], np.ndarray]:
    """Names and scales of the observation entries (``obs * scale`` = physical).

    Returns
    -------
    names : tuple of str
    scale : ndarray, shape (n_obs,), float64
    """
    e, w1 = cfg.eta_ref, cfg.params.omega_1
    names = list(SENSOR_NAMES)
    scale = [e, e * w1, e * w1 * w1, e, e * w1, 1.0]
    if cfg.observation == "full":
        N, Nw = asm.n_modes, asm.n_wake
        names += state_names(asm)
        scale += [e] * N + [e * w1] * N + [e, e * w1]
        scale += [WAKE_SCALE] * Nw + [WAKE_SCALE * w1] * Nw
    if cfg.include_flow_speed:
        names.append("u")
        scale.append(1.0)
    if cfg.control == "semi-active-kc":
        names.append("k_action")  # the applied spring as an action (it is state under k_rate)
        scale.append(1.0)
    if cfg.device == "mr":
        from ..physics.mr_scaling import scaling_of

        names.append("damper_force")  # measured MR force (a load cell), last
        scale.append(scaling_of(cfg.mr_params).force_capacity)
    return tuple(names), np.array(scale, dtype=np.float64)


#: The bound of an unbounded (physical) channel: the largest finite float32,
#: so every finite observation lies in the Box (no amplitude bound can be
#: guaranteed, e.g. under active forcing), and Gymnasium's checker, which
#: warns on an infinite bound, has none to warn about.
UNBOUNDED = float(np.finfo(np.float32).max)


def observation_bounds(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds: ``action``, ``k_action`` in [-1, 1], ``u`` >= 0, the rest +-``UNBOUNDED``."""
    low = np.full(len(names), -UNBOUNDED, dtype=np.float32)
    high = np.full(len(names), UNBOUNDED, dtype=np.float32)
    i = names.index("action")
    low[i], high[i] = -1.0, 1.0
    if "k_action" in names:
        i = names.index("k_action")
        low[i], high[i] = -1.0, 1.0
    if "u" in names:
        low[names.index("u")] = 0.0
    return low, high
