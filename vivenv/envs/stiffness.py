"""The variable-stiffness absorber (``control="semi-active-kc"``): ranges, map, step limit.

A two-dimensional action ``(a_c, a_k)`` in [-1, 1]^2 sets the absorber's
damping ``c`` (``actions.damping_of_action`` on ``[c_min, c_max]``) and its
spring ``k`` on ``[k_min, k_max]``, each held over a control interval. The
spring map is ``damping_of_action``'s formula on the stiffness range
(``stiffness_map="log"`` by default: equal ratios per action step, i.e.
equal steps of the absorber frequency's logarithm). An optional rate limit
``k_rate`` (stiffness units per time unit) bounds the change per interval
to ``k_rate * control_dt``: the applied spring moves towards the commanded
one by at most that much. The applied spring starts each episode (and its
warm-up) at the device's own ``params.k``.

A spring changed at fixed relative displacement ``s`` changes the absorber's
potential energy by ``0.5 (k_new - k_old) s**2``: work done on the absorber
by the device that changes the spring (positive: energy put in). The compiled
step reports it per interval and summed since the reset
(``info["stiffness_work"]``, ``info["stiffness_work_total"]``).

Defaults and devices (``docs/model.md`` 1.6): ``[5, 150]`` spans the Den
Hartog spring of the default absorber mass (10.6), the best constant spring
(22.9) and the seed's stiff absorber (100) with margin, a ratio of 30 (the
absorber frequency over a ratio of 5.5). Variable-geometry and
variable-preload springs (e.g. a motor-driven diamond spring, Nagarajaiah's
SAIVS device) retune over seconds, many vibration periods; ``k_rate = 20``
crosses the range from 10.6 to 100 in 4.5 time units (6 first-mode periods).
``k_rate=None`` is an idealised spring that jumps within one interval.

Energy-feasible spring (``stiffness_passive=True``, ``docs/model.md`` 1.6):
the device never has supplied net energy to the absorber. Under a
zero-order hold the spring changes at an interval's start at stroke ``s``;
a softening (``dk < 0``) takes ``0.5 |dk| s**2`` out of the absorber and is
always applied; a stiffening puts ``0.5 dk s**2`` in, which is exactly zero
only at ``s = 0`` (a sampled stroke never is), so it is applied only to the
extent the energy taken out by the episode's earlier softenings pays for it
(``feasible_spring``): the running sum ``info["stiffness_work_total"]``
stays <= 0 after every step, exactly in floating point. A resetting /
switching law (soften at the peak stroke, stiffen near the zero crossing)
loses little to this rule; a law that stiffens at large stroke is cut.

Recovery efficiency (``stiffness_recovery=eta`` in [0, 1], with
``stiffness_passive=True``; default 1): the store keeps only ``eta`` of what
a softening releases (a resetting device dumps it, ``eta = 0``; a
regenerative one recovers a fraction). A softening credits the budget with
``eta`` times the energy it takes out, a stiffening debits it fully, so the
gross work in and out since the reset (``info["stiffness_work_in"]``,
``info["stiffness_work_out"]``: the sums of the positive steps and of the
negative steps, in step order) keep ``in <= eta * |out|`` after every step,
exactly in floating point (``lossy_spring``). ``eta = 1`` is the rule above
bit for bit (its running net sum <= 0 exactly; ``in <= out`` up to
rounding). With ``eta = 0`` the budget stays empty: the spring can only
soften (or change at a stroke of exactly zero, which costs nothing); a
stiffening is possible only where an earlier softening at ``eta > 0`` has
filled the budget, which within one environment (``eta`` fixed at
construction, the sums reset with each episode) never happens.
"""

from __future__ import annotations

import math

import numpy as np

from .. import validation as V
from ..physics.params import SystemParams
from .actions import action_of_damping, damping_of_action

#: Maps of the stiffness action (as ``actions.DAMPING_MAPS``).
STIFFNESS_MAPS = ("linear", "log")
K_MIN = 5.0
K_MAX = 150.0
#: Default rate limit on the applied spring, stiffness units per time unit.
K_RATE = 20.0
#: Step-limit scan of ``spring_step_limit``: damping values between c_min and c_max.
_N_DAMPING = 65


def check_recovery(stiffness_recovery, stiffness_passive) -> float:
    """Checked ``stiffness_recovery``: a number in [0, 1]; < 1 needs ``stiffness_passive``."""
    if isinstance(stiffness_recovery, (bool, np.bool_)) or not isinstance(
        stiffness_recovery, (int, float, np.integer, np.floating)
    ):
        raise TypeError(
            f"stiffness_recovery must be a number in [0, 1], got {stiffness_recovery!r}"
        )
    eta = float(stiffness_recovery)
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"stiffness_recovery must be in [0, 1], got {stiffness_recovery!r}")
    if eta != 1.0 and not stiffness_passive:
        raise ValueError(
            f"stiffness_recovery={stiffness_recovery!r} needs stiffness_passive=True (the "
            f"energy-feasible spring); the ideal spring has no energy store"
        )
    return eta


def check_passive(stiffness_passive, control) -> bool:
    """Checked ``stiffness_passive``: a bool, True only with ``control="semi-active-kc"``."""
    if not isinstance(stiffness_passive, (bool, np.bool_)):
        raise TypeError(f"stiffness_passive must be a bool, got {stiffness_passive!r}")
    if stiffness_passive and control != "semi-active-kc":
        raise ValueError(
            f"stiffness_passive=True needs control='semi-active-kc' (a variable spring), "
            f"got control={control!r}"
        )
    return bool(stiffness_passive)


def validate(k_min, k_max, stiffness_map, k_rate) -> tuple[float, float, str, float | None]:
    """Checked ``(k_min, k_max, stiffness_map, k_rate)`` (ValueError / TypeError)."""
    k_min = V.positive("k_min", k_min)
    k_max = V.positive("k_max", k_max)
    if k_max <= k_min:
        raise ValueError(f"k_max must be > k_min={k_min!r}, got {k_max!r}")
    V.choice("stiffness_map", stiffness_map, STIFFNESS_MAPS)
    if k_rate is not None:
        k_rate = V.positive("k_rate", k_rate)
    return k_min, k_max, stiffness_map, k_rate


def rk4_limit(lam: np.ndarray) -> float:
    """Largest ``h`` with ``h lam`` in RK4's stability region for every ``lam`` (complex).

    Along each ray ``h lam`` the first ``h`` where ``|R(h lam)| > 1``
    (``R(z) = 1 + z + z**2/2 + z**3/6 + z**4/24``), found by a geometric
    scan and bisection; ``inf`` if ``lam`` is all zero.
    """
    lam = np.asarray(lam, dtype=complex).ravel()
    lam = lam[lam != 0]
    if lam.size == 0:
        return math.inf

    def unstable(h: np.ndarray) -> np.ndarray:
        z = h[:, None] * lam[None, :]
        return np.abs(1 + z + z * z / 2 + z**3 / 6 + z**4 / 24) > 1.0 + 1e-12

    scale = 1.0 / np.abs(lam).max()
    h = scale * np.geomspace(1e-3, 10.0, 2000)
    bad = unstable(h).any(axis=1)
    if not bad.any():
        return math.inf
    j = int(np.argmax(bad))
    lo, hi = (h[j - 1] if j else 0.0), h[j]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if unstable(np.array([mid])).any():
            hi = mid
        else:
            lo = mid
    return float(lo)


def spring_step_limit(params: SystemParams, k_max: float, c_min: float, c_max: float) -> float:
    """Largest RK4 step the absorber block allows for any ``k <= k_max``, ``c`` in the range.

    The relative motion ``s`` of the absorber obeys ``s'' = -a (k s + c s')``
    plus beam terms, ``a = 1/beta + Phi/m`` (``config.absorber_step_limit``):
    eigenvalues ``a (-c +- sqrt(c**2 - 4 k / a)) / 2``. Checked at ``k_max``
    (complex pair: the stiffest spring is the fastest) and at ``k -> 0``
    (real: ``-c a``, the damping bound), ``c`` on a log grid of the range.
    """
    if params.absorber != "tmd":
        return math.inf
    n = np.arange(1, params.n_modes + 1)
    phi = 2.0 * float(np.sum(np.sin(n * math.pi * params.xi_tmd) ** 2))
    a = 1.0 / params.beta + phi / (1.0 + params.m_a)
    c = np.geomspace(max(c_min, 1e-9), max(c_max, 1e-9), _N_DAMPING)
    c = np.concatenate([c, [0.0]])
    lam = []
    for k in (k_max, 0.0):
        root = np.sqrt((a * c) ** 2 - 4.0 * a * k + 0j)
        lam += [(-a * c + root) / 2, (-a * c - root) / 2]
    return rk4_limit(np.concatenate(lam))


def stiffness_of_action(a, k_min, k_max, log_map):
    """Spring of a stiffness action ``a`` in [-1, 1] (``actions.damping_of_action``'s map)."""
    return damping_of_action(a, k_min, k_max, log_map)


def action_of_stiffness(k, k_min, k_max, log_map):
    """Inverse of ``stiffness_of_action`` (not clipped)."""
    return action_of_damping(k, k_min, k_max, log_map)


def action_to_stiffness(cfg, a):
    """Spring of the stiffness action ``a`` of ``cfg`` (clipped to [-1, 1]; scalar or array)."""
    a = np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0)
    k = stiffness_of_action(a, cfg.k_min, cfg.k_max, cfg.stiffness_map == "log")
    return float(k) if k.ndim == 0 else k


def stiffness_to_action(cfg, k):
    """Stiffness action giving the spring ``k`` on ``cfg`` (clipped to [-1, 1])."""
    k = np.maximum(np.asarray(k, dtype=np.float64), 1e-300)
    a = action_of_stiffness(k, cfg.k_min, cfg.k_max, cfg.stiffness_map == "log")
    a = np.clip(a, -1.0, 1.0)
    return float(a) if a.ndim == 0 else a


def feasible_spring(prev, ks, s, work_total):
    """The stiffening ``prev -> ks`` (``ks > prev``) cut to what the energy store pays for.

    ``work_total`` (<= 0) is the spring work summed since the reset, so
    ``-work_total`` is the energy earlier softenings took out. Returns ``ks``
    if ``0.5 (ks - prev) s**2 <= -work_total``, else the spring whose work
    uses the store up to a ``1e-12`` margin, else ``prev``: the returned
    spring's work, computed as ``row_step.spring`` computes it, keeps
    ``work_total + work <= 0`` (checked, not assumed: rounding of
    ``prev + dk - prev`` is caught and falls back to ``prev``).
    Compiled into the row step; plain floats in, a float out.
    """
    s2 = s * s
    if 0.5 * (ks - prev) * s * s + work_total <= 0.0:
        return ks
    if s2 == 0.0 or not work_total < 0.0:
        return prev
    cut = prev + (-2.0 * work_total / s2) * (1.0 - 1e-12)
    if cut < ks and 0.5 * (cut - prev) * s * s + work_total <= 0.0:
        return cut
    return prev


def lossy_spring(prev, ks, s, work_in, work_out, eta):
    """``feasible_spring`` for a store that keeps only ``eta`` (< 1) of each softening.

    ``work_in`` / ``work_out`` (>= 0) are the gross spring work in and out
    since the reset, with ``work_in <= eta * work_out``. Returns ``ks`` if its
    work ``0.5 (ks - prev) s**2`` (computed as ``row_step.spring`` computes
    it) keeps ``work_in + work <= eta * work_out``, else the spring that uses
    the budget up to a ``1e-12`` margin, else ``prev``; checked, not assumed,
    so the inequality holds exactly in floating point.
    Compiled into the row step; plain floats in, a float out.
    """
    s2 = s * s
    cap = eta * work_out
    if work_in + 0.5 * (ks - prev) * s * s <= cap:
        return ks
    budget = cap - work_in
    if s2 == 0.0 or not budget > 0.0:
        return prev
    cut = prev + (2.0 * budget / s2) * (1.0 - 1e-12)
    if cut < ks and work_in + 0.5 * (cut - prev) * s * s <= cap:
        return cut
    return prev


def k_step(cfg) -> float:
    """Largest change of the applied spring per control interval (inf: no rate limit)."""
    return math.inf if cfg.k_rate is None else cfg.k_rate * cfg.control_dt


def n_actions(cfg) -> int:
    """Entries of the action: 2 (damping, stiffness) for ``semi-active-kc``, else 1."""
    return 2 if cfg.control == "semi-active-kc" else 1
