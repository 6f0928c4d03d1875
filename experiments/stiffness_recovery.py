"""The energy-feasible variable spring with a lossy store: mean RMS against the recovery eta.

On the energy-feasible spring (``stiffness_passive=True``) a softening
releases ``0.5 |dk| s**2``; ``stiffness_recovery=eta`` keeps only ``eta`` of
it for later stiffenings (``vivenv.envs.stiffness``: a resetting device dumps
it, ``eta = 0``; a regenerative one recovers a fraction; ``eta = 1`` is the
lossless store the committed results assume). Every controller made for that
spring is evaluated at each ``eta`` on the nominal grid of ``agents.evaluate``
(12 speeds u = 0.5-1.6, 2 episodes, 25 time units of warm-up, 600 scored
steps) with the constants or weights it has: ``kc-retuning-feasible``,
``kc-resetting``, the committed ``ppo-kc-passive`` (trained at eta = 1) and,
if committed, ``ppo-kc-passive-eta05`` (trained at eta = 0.5). The best
passive design (``best-passive``) and the best fixed-spring law
(``groundhook-hybrid-scheduled``) have no variable spring: one run each, the
horizontal lines of the figure.

Outputs: ``recovery.png`` (mean RMS against eta per controller; the gross
spring work in and out over the scored window against eta),
``recovery.csv`` (per controller and eta: mean / worst RMS, change against
the best passive design, spring work in / out, damper energy, supplied
energy, max stroke), ``per_speed.csv`` (the RMS per speed) and
``references.csv``.

The tuned constants come from the committed tuning cache
(``agents/evaluation/tuned_baselines.json``); ``--quick``: one speed, a
short episode, two values of eta.

Run: ``python -m experiments.stiffness_recovery [--quick] [--out DIR]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from experiments._common import REPO_ROOT, ExperimentArgs, Run, arg, parse_args, pyplot

NAME = "stiffness_recovery"
POLICIES = REPO_ROOT / "agents" / "policies"
LAWS = ("kc-retuning-feasible", "kc-resetting")
#: The committed policies on the feasible spring (the second only if committed).
POLICY_NAMES = ("ppo-kc-passive", "ppo-kc-passive-eta05")
REFERENCES = ("best-passive", "groundhook-hybrid-scheduled")
STYLE = {
    "kc-retuning-feasible": {"color": "C0", "marker": "s"},
    "kc-resetting": {"color": "C2", "marker": "^"},
    "ppo-kc-passive": {"color": "C3", "marker": "o"},
    "ppo-kc-passive-eta05": {"color": "C1", "marker": "D"},
}


@dataclass
class Args(ExperimentArgs):
    """Arguments of the recovery sweep."""

    etas: tuple[float, ...] = arg((1.0, 0.7, 0.5, 0.2), "recovery efficiencies eta")
    speeds: tuple[float, ...] = arg(
        tuple(float(u) for u in np.round(np.linspace(0.5, 1.6, 12), 6)), "flow speeds"
    )
    episodes: int = arg(2, "episodes per speed")
    warmup: float = arg(25.0, "time units of passive warm-up before control")
    n_steps: int = arg(1000, "control steps per episode")
    skip: int = arg(400, "leading steps not scored")
    seed: int = arg(0, "copy i is seeded seed + i")

    QUICK: ClassVar[dict[str, Any]] = {"etas": (1.0, 0.2), "speeds": (1.0,), "episodes": 1,
                                       "warmup": 1.0, "n_steps": 60, "skip": 20}  # fmt: skip


def controllers() -> tuple[list[Any], list[Any]]:
    """The feasible-spring controllers and the references (tuned from the committed cache)."""
    from agents.evaluation.rollout import EvalSettings
    from agents.evaluation.tuning import DEFAULT_CACHE, lookup
    from agents.registry import make_controller

    tuned = lookup(EvalSettings(), files=(DEFAULT_CACHE,), log=lambda _: None)
    feasible = [make_controller(n, tuned) for n in LAWS]
    for name in POLICY_NAMES:
        if (POLICIES / name / "model.zip").is_file():
            c = make_controller(str(POLICIES / name))
            c.name = name
            feasible.append(c)
    refs = [make_controller(n, tuned) for n in REFERENCES if n == "best-passive" or n in tuned]
    return feasible, refs


def _summary(rows: list[dict[str, Any]]) -> dict[str, float]:
    from agents.evaluation.rollout import mean_rms, worst_rms

    out = {"mean_rms": mean_rms(rows), "worst_rms": worst_rms(rows),
           "max_stroke": max(r["stroke"] for r in rows),
           "damper_energy": float(np.mean([r["energy"] for r in rows])),
           "supplied_energy": float(np.mean([r["supplied_energy"] for r in rows])),
           "failed": int(sum(r["failed"] for r in rows))}  # fmt: skip
    for key in ("spring_work_in", "spring_work_out"):
        if key in rows[0]:
            out[key] = float(np.mean([r[key] for r in rows]))
    return out


def _figure(table: list[dict[str, Any]], refs: dict[str, dict[str, float]]) -> Any:
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    names = list(dict.fromkeys(r["controller"] for r in table))
    for name in names:
        rows = sorted((r for r in table if r["controller"] == name), key=lambda r: r["eta"])
        eta = [r["eta"] for r in rows]
        st = STYLE.get(name, {"color": "C4", "marker": "x"})
        ax[0].plot(eta, [r["mean_rms"] for r in rows], label=name, **st)
        ax[1].plot(eta, [r["spring_work_in"] for r in rows], ls="-", **st)
        ax[1].plot(eta, [-r["spring_work_out"] for r in rows], ls="--", mfc="none", **st)
    for (name, e), ls in zip(refs.items(), ("--", ":"), strict=False):
        ax[0].axhline(e["mean_rms"], color="0.4", ls=ls, lw=1.0, label=f"{name} (no spring)")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("recovery efficiency eta")
    ax[0].set_ylabel("mean RMS of eta(1/2) over the grid")
    ax[0].legend(fontsize=8)
    ax[1].set_yscale("log")
    ax[1].set_xlabel("recovery efficiency eta")
    ax[1].set_ylabel("spring work over the scored window\n(solid: in; dashed: |out|)")
    for x in ax:
        x.grid(alpha=0.3, which="both")
    fig.suptitle("Energy-feasible variable spring with a store that keeps eta of each softening")
    fig.tight_layout()
    return fig


def main(argv: Sequence[str] | None = None) -> Run:
    from agents.evaluation.rollout import EvalSettings, rollout

    a = parse_args(Args, argv, __doc__.split("\n")[0])
    settings = EvalSettings(speeds=tuple(a.speeds), episodes=a.episodes, seed=a.seed,
                            warmup=a.warmup, n_steps=a.n_steps, skip=a.skip)  # fmt: skip
    with Run(NAME, a) as run:
        feasible, ref_controllers = controllers()
        refs = {c.name: _summary(rollout(c, settings)) for c in ref_controllers}
        best = refs["best-passive"]["mean_rms"]
        table, per_speed = [], []
        for c in feasible:
            design = dict(c.env_kwargs)
            assert design.get("stiffness_passive") is True, c.name
            for eta in a.etas:
                c.env_kwargs = {**design, "stiffness_recovery": float(eta)}
                rows = rollout(c, settings)
                s = _summary(rows)
                change = 100.0 * (s["mean_rms"] / best - 1.0)
                table.append({"controller": c.name, "eta": float(eta), **s,
                              "change_vs_best_passive_pct": change})  # fmt: skip
                per_speed += [{"controller": c.name, "eta": float(eta), "u": r["u"],
                               "rms": r["rms"]} for r in rows]  # fmt: skip
            c.env_kwargs = design
        run.figure(_figure(table, refs), "recovery.png")
        run.csv("recovery.csv", table)
        run.csv("per_speed.csv", per_speed)
        run.csv("references.csv", [{"controller": n, **e} for n, e in refs.items()])
        run.params = {"speeds": list(a.speeds), "episodes": a.episodes, "warmup": a.warmup,
                      "n_steps": a.n_steps, "skip": a.skip, "seed": a.seed}  # fmt: skip
        run.results = {
            "references": {n: e["mean_rms"] for n, e in refs.items()},
            "mean_rms": {c: {f"{r['eta']:g}": r["mean_rms"] for r in table if r["controller"] == c}
                         for c in dict.fromkeys(r["controller"] for r in table)},
            "change_vs_best_passive_pct": {
                c: {f"{r['eta']:g}": r["change_vs_best_passive_pct"] for r in table
                    if r["controller"] == c}
                for c in dict.fromkeys(r["controller"] for r in table)
            },
        }  # fmt: skip
    return run


if __name__ == "__main__":
    main()
