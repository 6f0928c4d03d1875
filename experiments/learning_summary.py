"""Learning controllers against the scheduled law: per-speed RMS and seed statistics.

Reads the JSON that ``python -m agents.evaluate`` writes (``--json``: the
nominal grid with the law, the references, the best passive design and the
trained runs, several seeds of one config pooled by the evaluation) and the
``train_stats.json`` of the training runs (``--runs``), and writes to ``--out``:

- ``summary.json``: per controller the grid-mean RMS and the per-speed RMS;
  per pooled config the mean over seeds, the seeds' means, the evaluation's
  IQM (normalised by the best passive design per episode) with its
  stratified-bootstrap interval and P(improvement) over ``--baseline``; the
  issue's targets checked (mean <= 95 % of the law's, P(improvement) >= 0.9,
  below best passive at every speed, gap to the reference); the training cost;
- ``per_speed.csv`` (controller, u, rms) and ``seeds.csv`` (run, mean RMS,
  ratio to the law, training throughput, CPU-s to reach the law);
- ``per_speed_rms.png``: per-speed RMS of the law, the learners, the
  reference and the best passive design, and the seeds' grid means.

Run: ``python -m experiments.learning_summary --json results/learning/eval/results.json
--runs '/tmp/learn/runs/ppo-residual_s*' --out results/learning``.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
from pathlib import Path
from typing import Any

import numpy as np

LAW = "groundhook-hybrid-scheduled"
#: Per speed, the lowest RMS of the references in the evaluation (``optimal``, ``optimal-gradient``,
#: ``mpc``): the gaps are against it, as the evaluation's own ``optimality_gap``.
REFERENCE = "best-reference"
PASSIVE = "best-passive"


def best_reference(ctrl: dict[str, Any]) -> dict[str, Any] | None:
    """Per speed the minimum RMS over the references of ``ctrl``, as a controller entry."""
    refs = [n for n, e in ctrl.items() if (e.get("controller") or {}).get("reference")]
    if not refs:
        return None
    u = per_speed(ctrl[refs[0]])[0]
    best = np.min([per_speed(ctrl[n])[1] for n in refs], axis=0)
    return {"mean_rms": float(np.mean(best)), "of": refs,
            "rows": [{"u": s, "rms": float(v)} for s, v in zip(u, best, strict=True)]}  # fmt: skip


def per_speed(entry: dict[str, Any]) -> tuple[list[float], list[float]]:
    rows = entry["rows"]
    return [r["u"] for r in rows], [r["rms"] for r in rows]


def pool(ctrl: dict[str, Any], runs: list[str]) -> dict[str, Any]:
    """A config's entry: per-speed RMS and grid mean averaged over its seeds."""
    rms = np.mean([per_speed(ctrl[r])[1] for r in runs], axis=0)
    u = per_speed(ctrl[runs[0]])[0]
    return {"mean_rms": float(np.mean([ctrl[r]["mean_rms"] for r in runs])),
            "rows": [{"u": s, "rms": float(v)} for s, v in zip(u, rms, strict=True)]}  # fmt: skip


def targets(name: str, ctrl: dict[str, Any], stats: dict[str, Any], law: str) -> dict[str, Any]:
    """The issue's targets for ``name``, measured (``met`` per target)."""
    mean = ctrl[name]["mean_rms"]
    u, rms = per_speed(ctrl[name])
    _, passive = per_speed(ctrl[PASSIVE])
    _, ref = per_speed(ctrl[REFERENCE])
    below = [r < p for r, p in zip(rms, passive, strict=True)]
    gaps = [r / o for r, o in zip(rms, ref, strict=True)]
    poi = stats.get(name, {}).get("prob_improvement")
    return {
        "mean_over_law": mean / ctrl[law]["mean_rms"],
        "mean_5pct_below_law": mean <= 0.95 * ctrl[law]["mean_rms"],
        "prob_improvement_over_law": poi,
        "poi_at_least_0.9": poi is not None and poi >= 0.9,
        "below_best_passive_at": {str(s): b for s, b in zip(u, below, strict=True)},
        "below_best_passive_everywhere": all(below),
        "gap_mean_vs_reference": mean / ctrl[REFERENCE]["mean_rms"],
        "gap_per_speed_vs_reference": {str(s): g for s, g in zip(u, gaps, strict=True)},
        "reference": REFERENCE,
        "reference_of": ctrl[REFERENCE].get("of"),
    }


def suite_vs_law(path: Path, policy: str, laws: tuple[str, ...]) -> dict[str, Any]:
    """``policy``'s change of mean RMS per condition of a robustness-suite CSV
    (``agents.evaluate --suite robustness``), against the first law and against the better of
    ``laws`` per condition: the mean over conditions with a 95 % bootstrap interval."""
    from scipy import stats as sps

    rms: dict[tuple[str, str], float] = {}
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            rms[r["condition"], r["controller"]] = float(r["mean_rms"])
    conds = list(dict.fromkeys(c for c, _ in rms))
    out: dict[str, Any] = {"conditions": len(conds), "policy": policy}
    for label, ref in (("vs " + laws[0], lambda c: rms[c, laws[0]]),
                       ("vs the better of " + " / ".join(laws),
                        lambda c: min(rms[c, n] for n in laws))):  # fmt: skip
        v = np.array([100 * (rms[c, policy] / ref(c) - 1) for c in conds])
        ci = sps.bootstrap((v,), np.mean, n_resamples=5000, method="percentile",
                           random_state=np.random.default_rng(0)).confidence_interval  # fmt: skip
        out[label] = {"mean_pct": float(v.mean()), "ci_pct": [float(ci.low), float(ci.high)],
                      "better_in": int((v < 0).sum()), "worst_pct": float(v.max()),
                      "worst": conds[int(v.argmax())],
                      "per_condition_pct": dict(zip(conds, v.tolist(), strict=True))}  # fmt: skip
    return out


def train_cost(pattern: str) -> list[dict[str, Any]]:
    out = []
    for run in sorted(glob.glob(pattern)):
        path = Path(run) / "train_stats.json"
        if path.is_file():
            out.append({"run": Path(run).name, **json.loads(path.read_text())})
    return out


def figure(
    ctrl: dict[str, Any], pooled: dict[str, list[str]], law: str, extra: list[str], path: Path
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    show = [PASSIVE, law, REFERENCE, *pooled, *[n for n in ctrl if n in extra]]
    colors = plt.get_cmap("tab20").colors  # more lines than tab10 has colours
    fixed = {PASSIVE: ("k", ":"), law: ("k", "--"), REFERENCE: ("g", "-.")}
    for i, name in enumerate(n for n in dict.fromkeys(show) if n in ctrl):
        u, rms = per_speed(ctrl[name])
        color, ls = fixed.get(name, (colors[(2 * i) % 20 + (i // 10) % 2], "-"))
        ax.plot(u, np.asarray(rms) * 1e3, marker="o", ms=3, color=color, ls=ls, label=name)
    ax.set(xlabel="flow speed u", ylabel="steady RMS midspan amplitude x 1e3",
           title="nominal grid")  # fmt: skip
    ax.legend(fontsize=7)
    x = 0
    for label, runs in pooled.items():
        means = [ctrl[r]["mean_rms"] * 1e3 for r in runs if r in ctrl]
        bx.scatter(np.full(len(means), x), means, label=f"{label} seeds")
        x += 1
    bx.axhline(ctrl[law]["mean_rms"] * 1e3, color="k", ls="--", label=law)
    bx.axhline(0.95 * ctrl[law]["mean_rms"] * 1e3, color="k", ls=":", label="5 % below the law")
    bx.axhline(ctrl[REFERENCE]["mean_rms"] * 1e3, color="g", ls="-.", label=REFERENCE)
    bx.set(xticks=range(len(pooled)), ylabel="grid-mean RMS x 1e3", title="seeds")
    bx.set_xticklabels([k.split(" (")[0] for k in pooled], rotation=30, ha="right", fontsize=8)
    bx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--json", required=True, help="agents.evaluate results.json")
    p.add_argument("--runs", default="", help="glob of the training run directories")
    p.add_argument("--suite", default="", help="suite.csv of agents.evaluate --suite robustness "
                   "with --suite-policy and the scheduled laws")  # fmt: skip
    p.add_argument("--suite-policy", default="best-semi-active")
    p.add_argument("--baseline", default=LAW)
    p.add_argument("--show", nargs="*", default=["ppo-semi-active", "ppo-v1-dr-nou"],
                   help="other controllers of the JSON to draw")  # fmt: skip
    p.add_argument(
        "--out",
        default="runs/experiments/learning_summary",
        help="output folder (--out results/learning rewrites the committed one)",
    )
    args = p.parse_args(argv)
    data = json.loads(Path(args.json).read_text())
    ctrl, stats = data["controllers"], data.get("statistics", {})
    ref = best_reference(ctrl)
    if ref is not None:
        ctrl = {**ctrl, REFERENCE: ref}
    for need in (args.baseline, PASSIVE):
        if need not in ctrl:
            p.error(f"--json has no controller {need!r}")
    if REFERENCE not in ctrl:
        p.error("--json has no reference (optimal, optimal-gradient or mpc)")
    pooled = {n: s["controllers"] for n, s in stats.items() if len(s.get("controllers", [])) > 1}
    ctrl = {**ctrl, **{label: pool(ctrl, runs) for label, runs in pooled.items()}}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    law_mean = ctrl[args.baseline]["mean_rms"]
    summary: dict[str, Any] = {
        "source": args.json, "settings": data["settings"], "baseline": args.baseline,
        "controllers": {}, "configs": {},
    }  # fmt: skip
    for name, c in ctrl.items():
        u, rms = per_speed(c)
        summary["controllers"][name] = {"mean_rms": c["mean_rms"], "speeds": u, "rms": rms,
                                        "statistics": stats.get(name)}  # fmt: skip
    for label, runs in pooled.items():
        means = [ctrl[r]["mean_rms"] for r in runs]
        summary["configs"][label] = {
            "runs": runs, "seed_mean_rms": means, "mean_over_seeds": float(np.mean(means)),
            "std_over_seeds": float(np.std(means, ddof=1)) if len(means) > 1 else 0.0,
            "statistics": stats[label], "targets": targets(label, ctrl, stats, args.baseline),
        }  # fmt: skip
    cost = train_cost(args.runs) if args.runs else []
    summary["training"] = cost
    if args.suite:
        laws = (args.baseline, "passive-scheduled")
        summary["suite"] = suite_vs_law(Path(args.suite), args.suite_policy, laws)
        for label, v in summary["suite"].items():
            if isinstance(v, dict):
                print(f"suite ({summary['suite']['conditions']} conditions), {args.suite_policy} "
                      f"{label}: {v['mean_pct']:+.1f} % [{v['ci_pct'][0]:+.1f}, "
                      f"{v['ci_pct'][1]:+.1f}], better in {v['better_in']}, worst "
                      f"{v['worst_pct']:+.1f} % ({v['worst']})")  # fmt: skip
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    with open(out / "per_speed.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["controller", "u", "rms"])
        for name, c in summary["controllers"].items():
            w.writerows([name, s, r] for s, r in zip(c["speeds"], c["rms"], strict=True))
    by_run = {c["run"]: c for c in cost}
    with open(out / "seeds.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["config", "run", "mean_rms", "over_law", "env_steps", "env_steps_per_cpu_s",
                    "cpu_s", "reached_law_cpu_s"])  # fmt: skip
        for label, runs in pooled.items():
            for r in runs:
                t = by_run.get(Path(r).name, {})
                reached = (t.get("reached_law") or {}).get("cpu_s")
                mean = ctrl[r]["mean_rms"]
                w.writerow([label, Path(r).name, mean, mean / law_mean, t.get("env_steps"),
                            t.get("env_steps_per_cpu_s"), t.get("cpu_s"), reached])  # fmt: skip
    figure(ctrl, pooled, args.baseline, args.show, out / "per_speed_rms.png")
    for label, c in summary["configs"].items():
        t = c["targets"]
        print(f"{label}: mean over seeds {c['mean_over_seeds']:.5f} (law {law_mean:.5f}, "
              f"{t['mean_over_law']:.3f}x), P(improvement) {t['prob_improvement_over_law']}, "
              f"below best passive everywhere: {t['below_best_passive_everywhere']}, "
              f"gap vs {REFERENCE} {t['gap_mean_vs_reference']:.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
