"""Convergence of ``optimal-adjoint`` per flow speed: the reference on the exact gradient.

The sibling of ``experiments.reference_convergence`` (which follows
``optimal-gradient``'s finite-difference search): ``optimal-adjoint``
(``agents.references.adjoint``) is run, as the main job runs it, on the main
job's own episodes (the nominal grid, both episodes per speed, the same true
states after the warm-up), from every start (the law's closed-loop history,
``optimal``'s, ``mpc``'s, ``optimal-gradient``'s committed history, random
bang-bang histories). Per episode it records every start's RMS, the RMS each
start's search reached (the screened ones after their screening), the start
that won, whether the continuing search converged and after how many
evaluations, and the trail (best RMS after every batch); then the optimised
histories are replayed through the numba env by the evaluation's own
``rollout`` (the twin's cost and the replayed RMS must agree) beside
``optimal-gradient``'s and ``optimal``'s committed histories and the law.

The histories go to ``histories.json`` in the output folder (a reference
cache file: the main job's entries are copied from it into
``agents/references/reference_histories.json``); an interrupted run keeps its
journal there and resumes from it with the same ``--out``.

Run: ``python -m experiments.adjoint_convergence [--quick] [--out DIR]``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot

NAME = "adjoint_convergence"


@dataclass
class Args(ExperimentArgs):
    """Arguments of the adjoint-convergence study."""

    screen: int = arg(12, "evaluations of every start before the best continues")
    evaluations: int = arg(300, "most evaluations of the continuing search per episode")
    QUICK = {"screen": 3, "evaluations": 30}


def settings_of(quick: bool) -> Any:
    from agents.evaluation.rollout import EvalSettings

    if quick:
        return EvalSettings(speeds=(0.8, 1.2), episodes=1, warmup=2.0, n_steps=40, skip=20)
    return EvalSettings()


def reference(args: Args, run: Run, tuned: dict, log: Any) -> Any:
    """``optimal-adjoint`` as the table builds it, caching into the output folder."""
    from agents.references.adjoint import AdjointSettings
    from agents.references.cache import ReferenceCache
    from agents.registry import make_controller

    c = make_controller("optimal-adjoint", tuned)
    c.options = AdjointSettings(screen=args.screen, evaluations=args.evaluations)
    c.cache = ReferenceCache(run.out / "histories.json", read_only=())
    c.log = log
    if args.quick:  # toy episodes: nothing in, nor to add to, the committed caches
        for r in (c.optimal, c.mpc, c.gradient):
            r.cache = None
        c.gradient = None
    return c


def replays(names: Sequence[str], tuned: dict, settings: Any) -> dict[str, np.ndarray]:
    """Per-episode RMS of other controllers on the same episodes (cached references: replays)."""
    from agents.evaluation.rollout import rollout
    from agents.registry import make_controller

    return {n: episode_rms(rollout(make_controller(n, tuned), settings)) for n in names}


def episode_rms(rows: Sequence[dict]) -> np.ndarray:
    """Every episode's RMS, in the order of the evaluated copies (speed-major)."""
    return np.concatenate([r["rms_episodes"] for r in rows])


def tables(settings: Any, res: Any, rms: np.ndarray, others: dict[str, np.ndarray]):
    window = settings.n_steps - settings.skip
    speeds = np.repeat(np.asarray(settings.grid, float), settings.episodes)
    per_episode, trail = [], []
    for e, u in enumerate(speeds):
        row = {"u": float(u), "episode": e % settings.episodes, "rms": float(rms[e]),
               "rms_twin": math.sqrt(float(res.cost[e]) / window), "picked": res.picked[e],
               "converged": int(res.converged[e]), "evaluations": int(res.evals[e])}  # fmt: skip
        for k, name in enumerate(res.starts):
            row[f"start_{name}"] = math.sqrt(float(res.start_cost[e, k]) / window)
            row[f"search_{name}"] = math.sqrt(float(res.search_cost[e, k]) / window)
        for name, v in others.items():
            row[name] = float(v[e])
        per_episode.append(row)
        for b in range(len(res.trail_cost)):
            trail.append({"u": float(u), "episode": e % settings.episodes, "batch": b + 1,
                          "evaluations": int(res.trail_evals[b, e]),
                          "rms": math.sqrt(float(res.trail_cost[b, e]) / window)})  # fmt: skip
    return per_episode, trail


def per_speed(per_episode: list[dict], starts: Sequence[str], others: Sequence[str]) -> dict:
    out = {}
    for u in sorted({r["u"] for r in per_episode}):
        sel = [r for r in per_episode if r["u"] == u]
        rms = np.mean([r["rms"] for r in sel])
        searched = np.array([[r[f"search_{s}"] for s in starts] for r in sel])
        entry = {"rms": float(rms),
                 "spread_over_starts": float(np.mean(searched.max(1) / searched.min(1) - 1)),
                 "converged": int(sum(r["converged"] for r in sel)),
                 "evaluations": [r["evaluations"] for r in sel]}  # fmt: skip
        for name in others:
            ref = np.mean([r[name] for r in sel])
            entry[f"change_vs_{name}"] = float(rms / ref - 1.0)
        out[f"{u:g}"] = entry
    return out


def plot(run: Run, trail: list[dict], per_episode: list[dict], base: str | None) -> None:
    plt = pyplot()
    speeds = sorted({r["u"] for r in trail})
    cols = min(len(speeds), 4)
    rows = (len(speeds) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 2.8 * rows), squeeze=False)
    for ax, u in zip(axes.flat, speeds, strict=False):
        for ep in sorted({r["episode"] for r in trail if r["u"] == u}):
            sel = [r for r in trail if r["u"] == u and r["episode"] == ep]
            row = next(r for r in per_episode if r["u"] == u and r["episode"] == ep)
            ref = row[base] if base else sel[0]["rms"]
            ax.plot([r["evaluations"] for r in sel], [r["rms"] / ref for r in sel],
                    f"C{ep}-", lw=1.3, label=f"episode {ep}")  # fmt: skip
        ax.axhline(1.0, color="0.6", lw=0.8)
        lo = min(min(line.get_ydata()) for line in ax.get_lines()[:-1])
        ax.set_ylim(min(lo, 0.99) - 0.002, 1.002)  # flat panels stay readable: no 1e-12 offsets
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set(title=f"u = {u:g}", xlabel="evaluations (all starts)",
               ylabel=f"RMS / {base or 'first'}'s")  # fmt: skip
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(speeds) :]:
        ax.set_visible(False)
    fig.suptitle("optimal-adjoint: best RMS found vs evaluations of the episode's searches")
    fig.tight_layout()
    run.figure(fig, "convergence.png")


def main(argv: Sequence[str] | None = None) -> Run:
    from agents.evaluation.rollout import EvalSettings, rollout
    from agents.evaluation.tuning import lookup

    args = parse_args(Args, argv, __doc__)
    settings = settings_of(args.quick)
    if not 1 <= args.screen <= args.evaluations:
        raise SystemExit(f"{NAME}: screen must be in [1, evaluations = {args.evaluations}], "
                         f"got {args.screen}")  # fmt: skip
    with Run(NAME, args) as run:
        log = lambda line: print(line, flush=True)  # noqa: E731
        tuned = lookup(EvalSettings(), log=log)
        c = reference(args, run, tuned, log)
        rms = episode_rms(rollout(c, settings))
        res = c.result
        if res is None:
            raise SystemExit(f"{NAME}: {run.out / 'histories.json'} already holds these "
                             "histories; use another --out")  # fmt: skip
        np.savez(run.out / "result.npz", rms=rms, **{k: np.asarray(v) for k, v in
                                                      asdict(res).items()})  # fmt: skip
        names = [] if args.quick else ["optimal-gradient", "optimal",
                                        "groundhook-hybrid-scheduled"]  # fmt: skip
        others = replays(names, tuned, settings)
        per_episode, trail = tables(settings, res, rms, others)
        run.csv("episodes.csv", per_episode)
        run.csv("trail.csv", trail)
        plot(run, trail, per_episode, "optimal-gradient" if others else None)
        twin_vs_numba = max(abs(r["rms_twin"] / r["rms"] - 1.0) for r in per_episode)
        run.params = {"settings": settings.to_dict(), "adjoint": asdict(c.options),
                      "starts": list(res.starts)}  # fmt: skip
        run.results = {"per_speed": per_speed(per_episode, res.starts, names),
                       "mean_rms": float(np.mean(rms)),
                       **{f"mean_rms_{n}": float(np.mean(v)) for n, v in others.items()},
                       "twin_vs_numba_rms": twin_vs_numba, "converged": int(res.converged.sum()),
                       "episodes": len(rms), "twin_steps": res.env_steps,
                       "search_seconds": res.seconds, "interrupted": int(res.interrupted),
                       "cpu_seconds": time.process_time()}  # fmt: skip
    return run


if __name__ == "__main__":
    main()
