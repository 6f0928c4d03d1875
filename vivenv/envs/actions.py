"""The action maps: a normalised action in [-1, 1] to the absorber's damping, force or command.

The formulas (``damping_of_action`` and its inverse) are one implementation:
the compiled step compiles them (``vivenv.envs.row_step``), the variable
spring reuses them on its stiffness range (``vivenv.envs.stiffness``), and the
Python maps and ``agents`` call them. This module sits below ``config`` and
``stiffness`` (both import it; it imports neither): the ``cfg`` arguments are
``config.EnvConfig`` records, read by attribute only. ``config`` re-exports
every name here, so ``vivenv.envs.config.action_to_damping`` keeps working.
"""

from __future__ import annotations

import numpy as np

#: Maps of the semi-active action to the damping (``damping_of_action``).
DAMPING_MAPS = ("linear", "log")


def damping_of_action(a, c_min, c_max, log_map):
    """The semi-active map of an action ``a`` already in [-1, 1] (scalar or array).

    ``t = (a + 1) / 2``; linear: ``c = c_min + t (c_max - c_min)``; log:
    ``c = c_min (c_max / c_min)**t`` (equal ratios per action step, as an MR
    damper's range is quoted). The one implementation: the compiled step
    compiles this function, the Python maps and ``agents`` call it.
    """
    t = (a + 1.0) * 0.5
    if log_map:
        return c_min * np.exp(t * np.log(c_max / c_min))
    return c_min + t * (c_max - c_min)


def action_of_damping(c, c_min, c_max, log_map):
    """Inverse of ``damping_of_action`` (not clipped; scalar or array)."""
    if log_map:
        return 2.0 * np.log(c / c_min) / np.log(c_max / c_min) - 1.0
    return 2.0 * (c - c_min) / (c_max - c_min) - 1.0


def action_to_damping(cfg, a):
    """Semi-active damping of action ``a`` on ``cfg`` (clipped to [-1, 1]; scalar or array)."""
    a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    c = damping_of_action(a, cfg.c_min, cfg.c_max, cfg.damping_map == "log")
    return float(c) if c.ndim == 0 else c


def damping_to_action(cfg, c):
    """Action giving damping ``c`` on ``cfg`` (clipped to [-1, 1]; scalar or array)."""
    c = np.asarray(c, dtype=np.float64)
    if cfg.damping_map == "log":
        c = np.maximum(c, cfg.c_min)  # the log of c <= 0 is the bottom of the range
    a = np.clip(action_of_damping(c, cfg.c_min, cfg.c_max, cfg.damping_map == "log"), -1.0, 1.0)
    return float(a) if a.ndim == 0 else a


def action_to_force(cfg, a: float) -> float:
    """Active map ``F = a F_max``, ``a`` clipped to [-1, 1]."""
    return min(max(float(a), -1.0), 1.0) * cfg.F_max


def force_to_action(cfg, F: float) -> float:
    """Inverse of ``action_to_force``, clipped to [-1, 1]."""
    return min(max(float(F) / cfg.F_max, -1.0), 1.0)


def command_of_action(a, v_max):
    """The MR command ``v = v_max (a + 1) / 2`` of an action ``a`` already in [-1, 1]."""
    return v_max * (a + 1.0) * 0.5


def action_to_command(cfg, a):
    """MR command [V] of action ``a`` (clipped to [-1, 1]; scalar or array; ``device="mr"``)."""
    from ..physics.mr_scaling import default_scaling

    a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    v = command_of_action(a, default_scaling().params.v_max)
    return float(v) if v.ndim == 0 else v


def command_to_action(cfg, v):
    """Action giving MR command ``v`` [V] (clipped to [-1, 1]; scalar or array)."""
    from ..physics.mr_scaling import default_scaling

    v_max = default_scaling().params.v_max
    a = np.clip(2.0 * np.asarray(v, dtype=np.float64) / v_max - 1.0, -1.0, 1.0)
    return float(a) if a.ndim == 0 else a


def initial_action(cfg) -> float:
    """The action equivalent of the passive absorber used before the first step."""
    if cfg.device == "mr":
        return -1.0  # command 0: the MR damper's passive-off state (warm-up command)
    return damping_to_action(cfg, cfg.params.c) if cfg.control != "active" else 0.0
