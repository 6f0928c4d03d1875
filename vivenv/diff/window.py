"""``window_cost``: the window cost of an action history from an env copy's state, and its gradient.

The cost is what ``agents`` score an episode by, ``sum(eta_mid[k]**2 for k >=
skip)`` over the control steps ``k = 0 .. n-1`` that stepping the copy with
``actions`` would give (``info["eta_mid"]`` after step ``k``). The env is
only read (``get_state``); the twin (``vivenv.diff.twin``) rolls the history
out, and ``jax.value_and_grad`` differentiates it exactly (discretise, then
differentiate: the gradient of the discrete step, not of the ODE).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..physics.integrate import SimulationDiverged
from .twin import StepSpec, TwinModel, rollout, step_spec, twin_model


def _cost(tm: TwinModel, spec: StepSpec, x0, u, actions, skip):
    _, out = rollout(tm, spec, x0, u, actions)
    w = (jnp.arange(actions.shape[0]) >= skip).astype(jnp.float64)
    return jnp.sum(w * out.eta_mid**2), jnp.all(out.finite)


@functools.partial(jax.jit, static_argnums=(1,))
def _value(tm, spec, x0, u, actions, skip):
    return jax.vmap(_cost, (None, None, 0, 0, 0, None))(tm, spec, x0, u, actions, skip)


@functools.partial(jax.jit, static_argnums=(1,))
def _value_and_grad(tm, spec, x0, u, actions, skip):
    f = jax.value_and_grad(_cost, argnums=4, has_aux=True)
    (cost, ok), g = jax.vmap(f, (None, None, 0, 0, 0, None))(tm, spec, x0, u, actions, skip)
    return cost, ok, g


def _check_env(venv: Any):
    cfg = getattr(venv, "config", None)
    if cfg is None or not hasattr(venv, "get_state"):
        raise ValueError(f"venv must be a vivenv BeamTMDVecEnv, got {type(venv).__name__}")
    if cfg.control != "semi-active" or cfg.device != "viscous":
        raise ValueError(
            f"venv must be a semi-active env with the viscous damper, got control="
            f"{cfg.control!r}, device={cfg.device!r}"
        )
    return cfg


def _copies(venv: Any, i: Any) -> tuple[list[int], bool]:
    single = isinstance(i, (int, np.integer)) and not isinstance(i, bool)
    idx = [i] if single else i
    if not isinstance(idx, (Sequence, np.ndarray)) or isinstance(idx, (str, bytes)):
        raise ValueError(f"i must be a copy index or a sequence of them, got {i!r}")
    out = []
    for j in idx:
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)):
            raise ValueError(f"i must hold integer copy indices, got {j!r}")
        if not 0 <= j < venv.num_envs:
            raise ValueError(f"i={int(j)} is out of range: the env has {venv.num_envs} copies")
        out.append(int(j))
    if not out:
        raise ValueError("i must name at least one copy, got an empty sequence")
    return out, single


def _actions(actions: Any, n_copies: int, single: bool) -> tuple[np.ndarray, tuple[int, ...]]:
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"actions must be an array of numbers, got {actions!r}") from None
    shape = a.shape
    if single:
        ok = a.ndim == 1 or (a.ndim == 2 and shape[1] == 1)
        want = "(n,) or (n, 1)"
    else:
        ok = shape[:1] == (n_copies,) and (a.ndim == 2 or (a.ndim == 3 and shape[2] == 1))
        want = f"({n_copies}, n)"
    if not ok or a.size == 0:
        raise ValueError(f"actions must have shape {want}, got {shape}")
    a = a.reshape(n_copies, -1)
    if not np.all(np.isfinite(a)):
        raise ValueError("actions must be finite")
    if np.any(np.abs(a) > 1.0):
        worst = float(a.flat[np.argmax(np.abs(a))])
        raise ValueError(f"actions must lie in [-1, 1] (the env's action units), got {worst!r}")
    return a, shape


def window_cost(venv: Any, i: Any, actions: Any, skip: int = 0, grad: bool = True):
    """The window cost of ``actions`` from copy ``i``'s current state, and its gradient.

    Parameters
    ----------
    venv : BeamTMDVecEnv
        A semi-active env with the viscous damper (v0 or v1 range, any flow
        speed); only read (``get_state``), never stepped.
    i : int or sequence of int
        The copy, or several copies evaluated in one batched call.
    actions : array, shape (n,) or (n, 1); (len(i), n) for several copies
        The action history in the env's units, each in [-1, 1].
    skip : int
        First scored step: the cost is ``sum(eta_mid[k]**2 for k >= skip)``.
    grad : bool
        Also return the gradient with respect to ``actions``.

    Returns
    -------
    cost : float, or ndarray (len(i),)
    grad : ndarray of the shape of ``actions``, or None if ``grad=False``

    Raises
    ------
    ValueError
        On a bad argument (one line naming it).
    SimulationDiverged
        If the history makes the state non-finite (never returned as a cost).
    """
    _check_env(venv)
    idx, single = _copies(venv, i)
    a, shape = _actions(actions, len(idx), single)
    n = a.shape[1]
    if isinstance(skip, bool) or not isinstance(skip, (int, np.integer)) or not 0 <= skip < n:
        raise ValueError(f"skip must be an integer in [0, {n - 1}], got {skip!r}")
    if not isinstance(grad, (bool, np.bool_)):
        raise ValueError(f"grad must be a bool, got {grad!r}")
    states = [venv.get_state(j) for j in idx]
    cfgs = [_copy_config(venv, j) for j in idx]
    if any(c != cfgs[0] for c in cfgs[1:]):
        raise ValueError("i must name copies of one plant (per-copy plants are not batched)")
    x0 = np.stack([s["x"] for s in states])
    u = np.array([float(s["flow_speed"]) for s in states])
    cost, g, ok = _evaluate(cfgs[0], x0, u, a, int(skip), bool(grad))
    if not ok.all():
        bad = [idx[k] for k in np.flatnonzero(~ok)]
        raise SimulationDiverged(f"the action history makes copy {bad[0]}'s state non-finite")
    if g is not None:
        g = g.reshape(shape)
    return (float(cost[0]) if single else cost), g


def _evaluate(cfg, x0, u, a, skip: int, grad: bool):
    """The compiled cost (and gradient) of every row: ``(cost, grad or None, finite)``."""
    spec = step_spec(cfg)
    tm = twin_model(cfg.params, spec)
    args = (tm, spec, jnp.asarray(x0), jnp.asarray(u), jnp.asarray(a), skip)
    if grad:
        cost, ok, g = _value_and_grad(*args)
        g = np.asarray(g)
    else:
        (cost, ok), g = _value(*args), None
    return np.asarray(cost), g, np.asarray(ok)


#: Batch sizes ``batch_cost`` compiles for (a batch is padded up to the next; past the
#: last, to a multiple of it): a search whose batch shrinks as problems end compiles a
#: few programs, not one per size.
BUCKETS = (8, 16, 32, 48, 64, 96, 128, 160, 192, 256, 384, 512)


def batch_cost(cfg, x0, u, actions, skip: int, grad: bool = True):
    """``window_cost`` on arrays: copies' states ``x0`` (Q, n_state), speeds ``u`` (Q,).

    For callers that already hold the states (the references): no validation
    beyond the shapes; ``actions`` (Q, n) in [-1, 1]; the batch is padded to a
    size of ``BUCKETS``. Returns ``(cost (Q,), grad (Q, n) or None, finite (Q,))``.
    """
    x0, u = np.asarray(x0, np.float64), np.asarray(u, np.float64)
    a = np.asarray(actions, np.float64)
    Q = a.shape[0]
    top = BUCKETS[-1]
    size = next((b for b in BUCKETS if b >= Q), -(-Q // top) * top)
    pad = size - Q
    if pad:
        x0 = np.concatenate([x0, np.repeat(x0[:1], pad, 0)])
        u = np.concatenate([u, np.repeat(u[:1], pad)])
        a = np.concatenate([a, np.repeat(a[:1], pad, 0)])
    cost, g, ok = _evaluate(cfg, x0, u, a, int(skip), grad)
    return cost[:Q], (None if g is None else g[:Q]), ok[:Q]


def _copy_config(venv: Any, j: int):
    """Copy ``j``'s ``EnvConfig``: its own under per-copy plants (``batch_percopy``)."""
    rows = getattr(getattr(venv, "_batch", None), "rows", None)
    return venv.config if rows is None else rows[j].config
