"""Convergence of the tightened reference (``optimal-gradient``) per flow speed.

``optimal-gradient`` (``agents.references.gradient``) is run on the
evaluation's own episodes (the nominal grid's copies, seeded as
``agents.evaluation.rollout`` seeds them, from the same true states after
the warm-up) at chosen speeds, from the main job's starts (the law's
closed-loop history, ``optimal``'s and ``mpc``'s, through their caches: the
committed histories make them free), with a larger budget than the
default. Per speed and episode it records every start's RMS, the RMS of the
best history after every evaluation (the trail), the start that won the
screening, the RMS at the default budget's evaluation count and at the
end, and the improvement rate over the last 10 evaluations (what more
budget still buys). The search is deterministic and does not depend on its
budget until the budget ends, so the trail at the default count must equal
the committed histories of the main job (checked: ``committed_match``).

What more starts buy: at ``starts_speeds`` the runner-up of the screening
is continued alone for ``starts_evaluations`` evaluations, compared with the
winner after as many evaluations of its own search. The third start, more
starts of other kinds (random, perturbed) and the winner continued with
another optimiser are not measured.

Run: ``python -m experiments.reference_convergence [--quick] [--out DIR]``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot

NAME = "reference_convergence"
#: The default budget of ``optimal-gradient`` (``GradientSettings().evaluations``).
DEFAULT_BUDGET = 28


@dataclass
class Args(ExperimentArgs):
    """Arguments of the reference-convergence study."""

    speeds: tuple = arg((0.5, 0.6, 0.7, 0.8, 1.0, 1.4), "flow speeds (of the grid; both episodes)")
    evaluations: int = arg(
        54, "evaluations of the winning start per episode, its screening included"
    )
    default_evaluations: int = arg(
        DEFAULT_BUDGET, "the default budget's evaluations of the winning start (marked, checked)"
    )
    starts_speeds: tuple = arg((0.6, 0.7), "speeds where the runner-up start is continued too")
    starts_evaluations: int = arg(
        30, "evaluations of the runner-up and the winner compared (0: off)"
    )
    QUICK = {
        "speeds": (0.8, 1.2),
        "evaluations": 6,
        "default_evaluations": 4,
        "starts_speeds": (0.8,),
        "starts_evaluations": 4,
    }


def grid_settings(quick: bool) -> Any:
    """The evaluation whose episodes are run: the main job's, or a toy one for ``--quick``."""
    from agents.evaluation.rollout import EvalSettings

    if quick:
        return EvalSettings(speeds=(0.8, 1.2), episodes=1, warmup=2.0, n_steps=40, skip=20)
    return EvalSettings()


def gradient_options(args: Args) -> Any:
    """``GradientSettings`` of the run: the default ones with the budget of ``args``."""
    from agents.references.gradient import GradientSettings

    toy = {"lead": 10, "block": 8} if args.quick else {}
    return GradientSettings(evaluations=args.evaluations, **toy)


def check(args: Args, settings: Any) -> str | None:
    """The first problem with ``args`` (one line), or None."""
    grid = [round(u, 6) for u in settings.grid]
    for name in ("speeds", "starts_speeds"):
        bad = [u for u in getattr(args, name) if round(u, 6) not in grid]
        if bad:
            return f"{name}: {bad[0]!r} is not a speed of the grid (allowed: {grid})"
    if not set(args.starts_speeds) <= set(args.speeds):
        return f"starts_speeds must be among speeds {args.speeds}, got {args.starts_speeds}"
    if not 3 <= args.default_evaluations <= args.evaluations:
        return (f"default_evaluations must be in [3, evaluations = {args.evaluations}], "
                f"got {args.default_evaluations}")  # fmt: skip
    if not 0 <= args.starts_evaluations <= args.evaluations:
        return (f"starts_evaluations must be in [0, evaluations = {args.evaluations}], "
                f"got {args.starts_evaluations}")  # fmt: skip
    return None


def episodes(settings: Any, env_kwargs: dict[str, Any]) -> tuple[Any, list[dict[str, Any]]]:
    """The evaluated env of ``settings`` (built as ``rollout`` builds it) and its states.

    Every copy of the grid is built (copy ``i`` seeded ``seed + i``), so the
    states are the evaluation's and the references' cache keys are the main job's.
    """
    from vivenv.vector import BeamTMDVecEnv

    speeds = np.repeat(np.asarray(settings.grid, float), settings.episodes)
    kwargs = settings.condition.env_kwargs({**settings.env_kwargs, **env_kwargs})
    kwargs["warmup"] = settings.warmup
    venv = BeamTMDVecEnv(len(speeds), seed=settings.seed, flow_speed=list(speeds),
                         max_episode_steps=settings.n_steps + 1, **kwargs)  # fmt: skip
    venv.reset()
    return venv, [venv.get_state(i) for i in range(len(speeds))]


def committed_costs(og: Any, venv: Any, states: list, settings: Any) -> np.ndarray | None:
    """Window costs of ``optimal-gradient``'s cached histories (None: not cached; never run)."""
    from agents.references.lockstep import WindowCost

    og.bind(venv)
    og.attach(venv, range(len(states)), settings)
    hist = og.cache.get(og.cache_key(states), (len(states), settings.n_steps))
    if hist is None:
        return None
    wc = WindowCost(venv, settings, 0, 1, 1e-5)
    try:
        return wc.value(states, hist)
    finally:
        wc.close()


def best_after(res: Any, start_best: np.ndarray, k_max: int) -> np.ndarray:
    """Best cost per episode after ``k`` evaluations of the episode, ``k = 0 .. k_max``.

    From the per-batch trail: after ``k`` the best of the batches that had used at
    most ``k`` evaluations (during the screening a batch takes one per start).
    """
    out = np.repeat(start_best[:, None], k_max + 1, axis=1)
    for cost, used in zip(res.trail_cost, res.trail_evals, strict=True):
        for e, (c, u) in enumerate(zip(cost, used, strict=True)):
            out[e, u:] = np.minimum(out[e, u:], c)
    return out


def runner_up(res: Any, screen: int) -> np.ndarray:
    """Per episode, the start ranked second by the screening (best of its first evaluations)."""
    E, S = res.start_cost.shape
    screened = np.array([min([res.start_cost.flat[p], *res.values[p][:screen]])
                         for p in range(E * S)]).reshape(E, S)  # fmt: skip
    return np.argsort(screened, axis=1, kind="stable")[:, 1]


def continue_alone(states: list, venv: Any, settings: Any, o: Any, hist: np.ndarray,
                   scale: np.ndarray, m: int) -> list[list[float]]:  # fmt: skip
    """``m`` evaluations of L-BFGS-B from each history of ``hist`` (E, n) alone: the costs.

    The search of ``optimal_gradient`` from that start (same scale, bounds,
    memory, first step), without the screening that stopped it.
    """
    from agents.references.gradient import _replay_starts
    from agents.references.lockstep import Lockstep, WindowCost

    start = max(0, settings.skip - o.lead)
    full, prefix, at_start = _replay_starts(states, venv, settings, hist[:, None], start)
    wc = WindowCost(venv, settings, start, o.block, o.step)

    def evaluate(go: list[int], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f, g = wc.value_and_grad([at_start[p] for p in go], x)
        return f + prefix[go], g

    def limit(used: np.ndarray, best: np.ndarray, running: np.ndarray) -> np.ndarray:
        return np.full(len(hist), m)

    try:
        ls = Lockstep(hist[:, start:], full, scale, evaluate, limit, o.memory,
                      unit=o.first_step).run()  # fmt: skip
    finally:
        wc.close()
    return ls.values


def running_min(first: float, values: Sequence[float], k: int) -> float:
    """The best of ``first`` and the first ``k`` values."""
    return float(min([first, *values[:k]]))


def rate_last(trail: np.ndarray, end: int, window: int = 10) -> float:
    """Per cent of RMS gained per evaluation over the last ``window`` evaluations up to ``end``."""
    a = trail[max(end - window, 0)]
    return float(100.0 * (a - trail[end]) / a / max(min(window, end), 1))


def search(args: Args, settings: Any, log: Any) -> dict[str, Any]:
    """The starts (through their caches), the long search, the runner-ups: raw results."""
    from agents.evaluation.rollout import EvalSettings
    from agents.evaluation.tuning import lookup
    from agents.references import WARM_START_LAW
    from agents.references.base import run_offline
    from agents.references.gradient import law_history, optimise_gradient
    from agents.registry import make_controller

    tuned = lookup(EvalSettings(), log=log)
    optimal = make_controller("optimal", tuned)
    refs = (optimal, optimal.mpc)
    if args.quick:  # toy episodes: nothing to find in, nor to add to, the caches
        for r in refs:
            r.cache = None
    venv, states = episodes(settings, optimal.env_kwargs)
    try:
        given = {r.name: run_offline(r, states, venv, settings) for r in refs}
        hits = {r.name: [r.cache.hits, r.cache.misses] for r in refs if r.cache is not None}
        og = make_controller("optimal-gradient", tuned)
        committed = None if args.quick else committed_costs(og, venv, states, settings)
        grid = [round(u, 6) for u in settings.grid]
        rows = [grid.index(round(u, 6)) * settings.episodes + j
                for u in args.speeds for j in range(settings.episodes)]  # fmt: skip
        sub = [states[i] for i in rows]
        o = gradient_options(args)
        law = make_controller(WARM_START_LAW, tuned)
        starts = {k: v[rows] for k, v in given.items()}
        res = optimise_gradient(sub, venv, law, settings, o, starts, log)
        starts = {"law": law_history(sub, venv, law, settings.n_steps), **starts}
        alone = runner_ups(args, settings, venv, sub, o, res, starts)
    finally:
        venv.close()
    return {"rows": rows, "res": res, "hits": hits, "alone": alone, "o": o,
            "committed": None if committed is None else committed[rows]}  # fmt: skip


def runner_ups(args: Args, settings: Any, venv: Any, sub: list, o: Any, res: Any,
               starts: dict[str, np.ndarray]) -> dict[str, Any] | None:  # fmt: skip
    """The runner-up start of the episodes at ``starts_speeds`` continued alone."""
    if args.starts_evaluations == 0:
        return None
    us = np.repeat(args.speeds, settings.episodes)
    pick = [e for e in range(len(sub)) if np.isclose(us[e], args.starts_speeds).any()]
    second = [res.starts[s] for s in runner_up(res, o.screen)[pick]]
    hist = np.stack([starts[name][e] for name, e in zip(second, pick, strict=True)])
    scale = res.start_cost[pick].min(axis=1)
    values = continue_alone([sub[e] for e in pick], venv, settings, o, hist, scale,
                            args.starts_evaluations)  # fmt: skip
    return {"episodes": pick, "second": second, "values": values}


def episode_table(args: Args, settings: Any, raw: dict[str, Any]) -> tuple[list, list]:
    """Per episode (summary rows) and per episode and evaluation (trail rows)."""
    res, o = raw["res"], raw["o"]
    E, S = res.start_cost.shape
    window = settings.n_steps - settings.skip
    rms = lambda c: np.sqrt(np.asarray(c, float) / window)  # noqa: E731 - the window's RMS
    end = res.trail_evals[-1] if len(res.trail_evals) else np.zeros(E, int)
    k_max = int(end.max())
    trail = rms(best_after(res, res.start_cost.min(axis=1), k_max))
    ref = rms(res.start_cost[:, res.starts.index("optimal")])
    default = args.default_evaluations + (S - 1) * o.screen
    us = np.repeat(args.speeds, settings.episodes)
    summary, long = [], []
    for e in range(E):
        d, f = min(default, int(end[e])), int(end[e])
        row = {"u": us[e], "episode": e % settings.episodes}
        row.update({f"rms_{n}": float(rms(res.start_cost[e, s])) for s, n in enumerate(res.starts)})
        row.update({
            "picked": res.picked[e], "evaluations": f, "rms_default": float(trail[e, d]),
            "rms_end": float(trail[e, f]),
            "default_vs_optimal_pct": 100.0 * (trail[e, d] / ref[e] - 1.0),
            "end_vs_optimal_pct": 100.0 * (trail[e, f] / ref[e] - 1.0),
            "end_vs_default_pct": 100.0 * (trail[e, f] / trail[e, d] - 1.0),
            "rate_last10_pct_per_eval": rate_last(trail[e], f),
        })  # fmt: skip
        if raw["committed"] is not None:
            row["committed_rms"] = float(rms(raw["committed"][e]))
            row["committed_match"] = float(abs(row["committed_rms"] / trail[e, d] - 1.0))
        summary.append(row)
        long += [{"u": us[e], "episode": row["episode"], "evaluations": k, "rms": trail[e, k],
                  "rms_vs_optimal": trail[e, k] / ref[e]} for k in range(f + 1)]  # fmt: skip
    return summary, long


def starts_table(settings: Any, raw: dict[str, Any], summary: list) -> list[dict[str, Any]]:
    """The runner-ups alone against the winners' own searches, at equal evaluations."""
    res, alone, o = raw["res"], raw["alone"], raw["o"]
    if alone is None:
        return []
    S = res.start_cost.shape[1]
    window = settings.n_steps - settings.skip
    out = []
    for q, e in enumerate(alone["episodes"]):
        w, r = res.starts.index(res.picked[e]), res.starts.index(alone["second"][q])
        mine, first = alone["values"][q], res.start_cost[e, r]
        own = res.values[e * S + w]
        m = min(len(mine), len(own))
        out.append({
            "u": summary[e]["u"], "episode": summary[e]["episode"], "winner": res.picked[e],
            "runner_up": alone["second"][q], "evaluations": m,
            "rms_winner": np.sqrt(running_min(res.start_cost[e, w], own, m) / window),
            "rms_runner_up": np.sqrt(running_min(first, mine, m) / window),
            # The search alone is the screened one: its first evaluations are the same.
            "screen_identical": int(mine[: o.screen] == res.values[e * S + r][: o.screen]),
        })  # fmt: skip
        out[-1]["runner_up_vs_winner_pct"] = 100.0 * (out[-1]["rms_runner_up"]
                                                      / out[-1]["rms_winner"] - 1.0)  # fmt: skip
    return out


def per_speed(summary: list, starts: list) -> dict[str, dict[str, Any]]:
    """Means over the episodes of each speed (the table of ``params.json``)."""
    keys = ("rms_optimal", "rms_default", "rms_end", "default_vs_optimal_pct",
            "end_vs_optimal_pct", "end_vs_default_pct", "rate_last10_pct_per_eval")  # fmt: skip
    out: dict[str, dict[str, Any]] = {}
    for u in dict.fromkeys(r["u"] for r in summary):
        sel = [r for r in summary if r["u"] == u]
        row = {k: float(np.mean([r[k] for r in sel])) for k in keys}
        row["picked"] = [r["picked"] for r in sel]
        row["evaluations"] = [r["evaluations"] for r in sel]
        if "committed_match" in sel[0]:
            row["committed_match_max"] = max(r["committed_match"] for r in sel)
        mine = [r for r in starts if r["u"] == u]
        if mine:
            row["runner_up_vs_winner_pct"] = [r["runner_up_vs_winner_pct"] for r in mine]
        out[f"u={u:g}"] = row
    return out


def plot(run: Run, args: Args, long: list, default: int) -> None:
    plt = pyplot()
    n = len(args.speeds)
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, u in zip(axes.flat, args.speeds, strict=False):
        for ep in sorted({r["episode"] for r in long if r["u"] == u}):
            sel = [r for r in long if r["u"] == u and r["episode"] == ep]
            ax.plot([r["evaluations"] for r in sel], [r["rms_vs_optimal"] for r in sel],
                    f"C{ep}-", lw=1.4, label=f"episode {ep}")  # fmt: skip
        ax.axvline(default, color="0.4", ls=":", lw=1.0, label=f"default budget ({default})")
        ax.axhline(1.0, color="0.7", lw=0.8)
        ax.set(title=f"u = {u:g}", xlabel="evaluations per episode", ylabel="RMS / optimal's")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle("optimal-gradient: best RMS found vs evaluations (relative to optimal)")
    fig.tight_layout()
    run.figure(fig, "convergence.png")


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    settings = grid_settings(args.quick)
    problem = check(args, settings)
    if problem is not None:  # a usage error: one line, exit 2, nothing written
        print(f"{NAME}: {problem}", file=sys.stderr)
        raise SystemExit(2)
    with Run(NAME, args) as run:
        raw = search(args, settings, lambda line: print(line, flush=True))
        summary, long = episode_table(args, settings, raw)
        starts = starts_table(settings, raw, summary)
        default = args.default_evaluations + (len(raw["res"].starts) - 1) * raw["o"].screen
        run.csv("convergence.csv", long)
        run.csv("episodes.csv", summary)
        if starts:
            run.csv("starts.csv", starts)
        plot(run, args, long, default)
        res = raw["res"]
        run.params = {"settings": settings.to_dict(), "gradient": asdict(raw["o"]),
                      "starts": list(res.starts), "default_evaluations_per_episode": default,
                      "cache_hits_misses": raw["hits"]}  # fmt: skip
        run.results = {"per_speed": per_speed(summary, starts), "env_steps": res.env_steps,
                       "search_seconds": res.seconds,
                       "interrupted": int(res.interrupted),
                       "cpu_seconds": time.process_time()}  # fmt: skip
    return run


if __name__ == "__main__":
    main()
