"""The tuners of the baselines: numerical searches for each law's constants.

A tuner is ``tuner(device, settings, done) -> constants``: it searches on the
design device (``vivenv.physics.tmd.tuned_device``) under ``settings`` (the
design set, ``agents.evaluation.tuning.design_settings``; the evaluated
episodes only for an oracle, ``agents.evaluate --retune``; common random
numbers across candidates), may
start from the constants already tuned (``done``, in table order), and
returns the constants ``make_controller`` builds the law with, plus the
score it reached (``mean_rms``). The controller table names each law's
tuner (``ControllerSpec.tuner``, an entry point into this module);
``agents.evaluation.tuning`` runs them and caches what they find.

Searches: a coarse scan then Brent (``_search``) for one constant,
Nelder-Mead for two, per-speed scans with refinement for the scheduled
tables (``_per_speed``). The variable-stiffness laws (``agents.control.stiffness``)
search the env's spring and damping ranges; the MR laws (``agents.control.mr``) the
command range and the continuous gains.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from vivenv import SimulationDiverged, SystemParams
from vivenv.envs.config import V1_KWARGS
from vivenv.envs.stiffness import K_MAX, K_MIN
from vivenv.physics.mr_params import resolve_params
from vivenv.physics.mr_scaling import scaling_of

from ..control.base import passive
from ..control.groundhook import Groundhook, ScheduledDamping, ScheduledGroundhook, VelocityFeedback
from ..control.mr import ConstantCommand, MRGroundhook
from ..control.resetting import FeasibleRetuningKC, ResettingKC
from ..control.stiffness import WINDOW, RetuningKC, ScheduledKC
from .rollout import EvalSettings, mean_rms, rollout

#: log-space search intervals (natural log) and scan points per scalar search.
#: The upper damping bound keeps the absorber's relative-motion decay rate within
#: the explicit stability range of the environment's default step
#: (``vivenv.envs.config.absorber_step_limit``: 18.1 on the Den Hartog device; a
#: larger c is refused by the env), the top of ``vivenv/BeamTMD-v1``'s range.
LOG_C_RANGE = (math.log(0.05), math.log(18.0))
LOG_GAIN_RANGE = (math.log(0.05), math.log(200.0))
N_SCAN = 7
NM_OPTIONS = {"xatol": 0.02, "fatol": 1e-7, "maxfev": 40}
#: Mixing angle of the hybrid groundhook law, degrees (0: velocity, 90: displacement).
HYBRID_ANGLE_RANGE = (0.0, 90.0)
#: Per-speed search of the scheduled laws: a scan of ``N_SCHEDULE_SCAN`` values shared
#: by every speed, then ``SCHEDULE_REFINE`` rounds of ``N_SCHEDULE_LOCAL`` values per
#: speed within one grid spacing of its best, the spacing shrinking by 3 each round.
N_SCHEDULE_SCAN = 13
N_SCHEDULE_LOCAL = 7
SCHEDULE_REFINE = 2


# ------------------------------------------------------------------ numerics
def _search(
    f: Callable[[float], float], lo: float, hi: float, log_scale: bool = True
) -> tuple[float, float]:
    """Minimise ``f`` over ``[exp(lo), exp(hi)]`` (or ``[lo, hi]``): a scan, then Brent.

    The coarse scan guards against the local minima that switching laws produce.
    """
    to_x = math.exp if log_scale else float
    grid = np.linspace(lo, hi, N_SCAN)
    values = [f(to_x(s)) for s in grid]
    i = int(np.argmin(values))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, N_SCAN - 1)]
    res = minimize_scalar(lambda s: f(to_x(s)), bounds=(a, b), method="bounded",
                          options={"xatol": 0.02})  # fmt: skip
    if res.fun < values[i]:
        return to_x(float(res.x)), float(res.fun)
    return to_x(float(grid[i])), float(values[i])


def _score(controller: Any, settings: EvalSettings) -> float:
    try:
        return mean_rms(rollout(controller, settings))
    except SimulationDiverged:  # a candidate outside the integrator's range is no optimum
        return math.inf


def best_c(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    c, val = _search(lambda c: _score(passive("p", dev.replace(c=c)), s), *LOG_C_RANGE)
    return {"k": dev.k, "c": c, "mean_rms": val}


def best_kc(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    def f(x: np.ndarray) -> float:
        return _score(passive("p", dev.replace(k=math.exp(x[0]), c=math.exp(x[1]))), s)

    start = [math.log(dev.k), math.log(done["best-passive"]["c"])]
    res = minimize(f, start, method="Nelder-Mead", options=NM_OPTIONS)
    k, c = (math.exp(v) for v in res.x)
    return {"k": k, "c": c, "mean_rms": float(res.fun)}


def _gain(make: Callable[[float], Any]) -> Callable[..., dict[str, Any]]:
    def tune(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
        g, val = _search(lambda g: _score(make(dev, g), s), *LOG_GAIN_RANGE)
        return {"gain": g, "mean_rms": val}

    return tune


def hybrid_angle(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    deg, val = _search(lambda a: _score(Groundhook("hybrid", False, dev, angle=a), s),
                       *HYBRID_ANGLE_RANGE, log_scale=False)  # fmt: skip
    return {"angle": deg, "mean_rms": val}


def _per_speed(
    make: Callable[[np.ndarray], Any], lo: float, hi: float, s: EvalSettings
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the RMS at every speed of ``s`` separately over a value in [lo, hi].

    ``make(values)`` is a controller using ``values[j]`` at speed ``s.grid[j]``.
    Every candidate table is one batched rollout over the whole grid, on the
    seeds of ``s`` (the design set's), so the speeds are scored on common random numbers.
    Returns the best value and its RMS per speed.
    """

    def score(values: np.ndarray) -> np.ndarray:
        try:
            return np.array([r["rms"] for r in rollout(make(values), s)])
        except SimulationDiverged:
            return np.full(len(values), math.inf)

    n = len(s.grid)
    grid = np.linspace(lo, hi, N_SCHEDULE_SCAN)
    scores = np.array([score(np.full(n, g)) for g in grid])
    best = grid[np.argmin(scores, axis=0)]
    best_rms = scores.min(axis=0)
    step = grid[1] - grid[0]
    for _ in range(SCHEDULE_REFINE):
        for d in np.linspace(-step, step, N_SCHEDULE_LOCAL):
            if d == 0.0:
                continue
            values = np.clip(best + d, lo, hi)
            rms = score(values)
            better = rms < best_rms
            best = np.where(better, values, best)
            best_rms = np.where(better, rms, best_rms)
        step /= 3.0
    return best, best_rms


def scheduled_c(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    speeds = list(s.grid)
    log_c, rms = _per_speed(lambda v: ScheduledDamping(dev, speeds, np.exp(v)), *LOG_C_RANGE, s)
    return {"speeds": speeds, "c": np.exp(log_c).tolist(), "rms": rms.tolist(),
            "mean_rms": float(np.mean(rms))}  # fmt: skip


def scheduled_angle(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    speeds = list(s.grid)
    angle, rms = _per_speed(lambda v: ScheduledGroundhook(dev, speeds, v), *HYBRID_ANGLE_RANGE, s)
    return {"speeds": speeds, "angle": angle.tolist(), "rms": rms.tolist(),
            "mean_rms": float(np.mean(rms))}  # fmt: skip


groundhook_velocity_gain = _gain(lambda d, g: Groundhook("velocity", True, d, g))
groundhook_displacement_gain = _gain(lambda d, g: Groundhook("displacement", True, d, g))
velocity_feedback_gain = _gain(lambda d, g: VelocityFeedback(d, g))


# ------------------------------------------------------- variable stiffness
#: Search ranges (natural log) of the variable-stiffness tuners: the env's spring and
#: damping ranges; coarse grid per axis of the per-speed (k, c) search, refinement rounds.
KC_LOG_K_RANGE = (math.log(K_MIN), math.log(K_MAX))
KC_LOG_C_RANGE = (math.log(V1_KWARGS["c_min"]), math.log(V1_KWARGS["c_max"]))
KC_GRID = 7
KC_REFINE = 2
KC_RATIO_RANGE = (0.4, 2.5)
KC_ANGLES = (0.0, 22.5, 45.0, 67.5, 90.0)


def _rms_per_speed(make: Any, s: Any) -> np.ndarray:
    try:
        return np.array([r["rms"] for r in rollout(make, s)])
    except SimulationDiverged:
        return np.full(len(s.grid), math.inf)


def scheduled_kc(dev: SystemParams, s: Any, done: dict[str, Any]) -> dict[str, Any]:
    """Per design speed the best constant (k, c): a shared log grid, then local refinement.

    Every candidate table is one batched rollout over the grid on the
    seeds of ``s`` (common random numbers across candidates).
    """
    speeds = list(s.grid)
    n = len(speeds)

    def score(lk: np.ndarray, lc: np.ndarray) -> np.ndarray:
        return _rms_per_speed(ScheduledKC(dev, speeds, np.exp(lk), np.exp(lc)), s)

    gk = np.linspace(*KC_LOG_K_RANGE, KC_GRID)
    gc = np.linspace(*KC_LOG_C_RANGE, KC_GRID)
    best_k, best_c, best = np.zeros(n), np.zeros(n), np.full(n, math.inf)
    for lk in gk:
        for lc in gc:
            rms = score(np.full(n, lk), np.full(n, lc))
            better = rms < best
            best_k[better], best_c[better], best[better] = lk, lc, rms[better]
    dk, dc = gk[1] - gk[0], gc[1] - gc[0]
    for _ in range(KC_REFINE):
        dk, dc = dk / 2, dc / 2
        for sk in (-1, 0, 1):
            for scc in (-1, 0, 1):
                if sk == scc == 0:
                    continue
                lk = np.clip(best_k + sk * dk, *KC_LOG_K_RANGE)
                lc = np.clip(best_c + scc * dc, *KC_LOG_C_RANGE)
                rms = score(lk, lc)
                better = rms < best
                best_k = np.where(better, lk, best_k)
                best_c = np.where(better, lc, best_c)
                best = np.where(better, rms, best)
    return {"speeds": speeds, "k": np.exp(best_k).tolist(), "c": np.exp(best_c).tolist(),
            "rms": best.tolist(), "mean_rms": float(np.mean(best))}  # fmt: skip


def retuning_kc(dev: SystemParams, s: Any, done: dict[str, Any]) -> dict[str, Any]:
    """(ratio, angle) of ``RetuningKC``: a grid scan, then Nelder-Mead from its best."""

    def f(ratio: float, angle: float) -> float:
        if not (KC_RATIO_RANGE[0] <= ratio <= KC_RATIO_RANGE[1] and 0.0 <= angle <= 90.0):
            return math.inf
        return float(np.mean(_rms_per_speed(RetuningKC(dev, ratio, angle), s)))

    ratios = np.geomspace(*KC_RATIO_RANGE, KC_GRID)
    scan = [(f(r, a), r, a) for r in ratios for a in KC_ANGLES]
    val, r0, a0 = min(scan)
    res = minimize(lambda x: f(math.exp(x[0]), x[1]), [math.log(r0), a0], method="Nelder-Mead",
                   options={"xatol": 0.01, "fatol": 1e-7, "maxfev": 30,
                            "initial_simplex": [[math.log(r0), a0], [math.log(r0) + 0.1, a0],
                                                [math.log(r0), a0 + 10.0]]})  # fmt: skip
    if res.fun < val:
        r0, a0, val = math.exp(float(res.x[0])), float(res.x[1]), float(res.fun)
    return {"ratio": r0, "angle": a0, "window": WINDOW, "mean_rms": val}


#: Scans of the feasible-spring laws (``agents.control.resetting``).
RESET_K0 = (8.0, 12.0, 18.0, 27.0, 40.0)
RESET_DEPTHS = (0.3, 0.6, 0.9)
FEASIBLE_DEPTHS = (0.02, 0.1)
FEASIBLE_GATES = (0.25, 0.5, 1.0)


def resetting_kc(dev: SystemParams, s: Any, done: dict[str, Any]) -> dict[str, Any]:
    """(k0, depth, c) of ``ResettingKC``: a (k0, depth) scan at best-passive-kc's c,
    then Nelder-Mead on (log k0, depth, log c) from its best."""
    c0 = float(done.get("best-passive-kc", {}).get("c", 2.0))

    def f(x: np.ndarray) -> float:
        k0, depth, c = math.exp(x[0]), float(x[1]), math.exp(x[2])
        if not (K_MIN <= k0 <= K_MAX and 0.0 <= depth <= 0.95
                and KC_LOG_C_RANGE[0] <= x[2] <= KC_LOG_C_RANGE[1]):  # fmt: skip
            return math.inf
        return float(np.mean(_rms_per_speed(ResettingKC(dev, k0, depth, c), s)))

    scan = [(f(np.array([math.log(k), d, math.log(c0)])), k, d)
            for k in RESET_K0 for d in RESET_DEPTHS]  # fmt: skip
    val, k0, d0 = min(scan)
    x0 = np.array([math.log(k0), d0, math.log(c0)])
    simplex = [x0, x0 + [0.15, 0, 0], x0 + [0, -0.1, 0], x0 + [0, 0, 0.5]]
    res = minimize(f, x0, method="Nelder-Mead",
                   options={"xatol": 0.01, "fatol": 1e-7, "maxfev": 24,
                            "initial_simplex": simplex})  # fmt: skip
    x = res.x if res.fun < val else x0
    return {"k0": math.exp(float(x[0])), "depth": float(x[1]), "c": math.exp(float(x[2])),
            "mean_rms": float(min(res.fun, val))}  # fmt: skip


def retuning_kc_feasible(dev: SystemParams, s: Any, done: dict[str, Any]) -> dict[str, Any]:
    """(depth, gate) of ``FeasibleRetuningKC`` on a grid, at kc-retuning's (ratio, angle)."""
    base = done["kc-retuning"] if "kc-retuning" in done else retuning_kc(dev, s, done)
    ratio, angle = float(base["ratio"]), float(base["angle"])

    def f(depth: float, gate: float) -> float:
        law = FeasibleRetuningKC(dev, ratio, angle, depth, gate, base.get("window", WINDOW))
        return float(np.mean(_rms_per_speed(law, s)))

    val, depth, gate = min((f(d, g), d, g) for d in FEASIBLE_DEPTHS for g in FEASIBLE_GATES)
    return {"ratio": ratio, "angle": angle, "window": base.get("window", WINDOW),
            "depth": depth, "gate": gate, "mean_rms": val}  # fmt: skip


# ---------------------------------------------------------------- MR damper
def mr_constant(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    v_max = scaling_of(resolve_params(s.mr_params)).params.v_max
    v, val = _search(lambda v: _score(ConstantCommand("p", dev, v), s), 0.0, v_max,
                     log_scale=False)  # fmt: skip
    return {"v": v, "mean_rms": val}


def _mr_gain(signal: str) -> Callable[..., dict[str, Any]]:
    def make(dev: SystemParams, g: float) -> Any:
        return MRGroundhook(signal, True, dev, g)

    return _gain(make)


mr_groundhook_velocity_gain = _mr_gain("velocity")
mr_groundhook_displacement_gain = _mr_gain("displacement")
