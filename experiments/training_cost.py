"""Training cost of PPO configurations: throughput against what it buys, over seeds.

Reads training run directories (``python -m agents.train`` with an evaluation
callback: ``eval/evaluations.npz`` and ``train_stats.json``), grouped into
configurations by ``--runs LABEL=GLOB`` (one per configuration, the seeds
matched by the glob), and writes to ``--out``:

- ``training_cost.json``: per configuration the runs, their end-to-end
  throughput (env-steps per wall and per CPU second, ``train_stats.json``),
  the ratio of the median throughput to the first configuration's, the
  evaluation return at every evaluation (mean and per seed), the final
  return's mean and standard deviation over seeds, and the scheduled law's
  return on the same evaluation episodes (``law_eval_return``, per run; its
  mean over the runs is drawn);
- ``learning_curves.png``: the evaluation return against env-steps and
  against CPU seconds (each evaluation's CPU time estimated as its env-steps
  over the run's mean env-steps per CPU second), seeds thin, means thick.

The evaluation return is the callback's: deterministic policy, one episode
per evaluation speed (``eval.speeds`` of the config), higher is better.

Run (the committed figures, from runs trained by ``python -m agents.train --seed S
--total-timesteps 300000 -s eval.freq=50000`` with each case's ``--n-envs`` / ``-p``,
``benchmarks/bench_train.py``'s cases): ``python -m experiments.training_cost --runs
'before=RUNS/before_s*' 'default=RUNS/default_s*' ... --out results/learning/training_cost``.
"""

from __future__ import annotations

import argparse
import glob
import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np

#: The hyperparameters recorded per run (from its ``config.yaml``).
SETUP_KEYS = ("n_steps", "batch_size", "n_epochs", "learning_rate")


def read_run(run: Path) -> dict[str, Any]:
    """One run's evaluations and training statistics (ValueError if a file is missing)."""
    npz, stats = run / "eval" / "evaluations.npz", run / "train_stats.json"
    for path in (npz, stats):
        if not path.is_file():
            raise ValueError(f"run {run} has no {path.relative_to(run)}: not a finished run "
                             f"with an evaluation callback")  # fmt: skip
    with np.load(npz) as d:
        steps, ret = d["timesteps"].astype(int), d["results"].mean(axis=1)
    t = json.loads(stats.read_text())
    command, config = run / "command.txt", run / "config.yaml"
    setup = {}
    if config.is_file():  # what the command line leaves to the defaults of its day
        import yaml

        cfg = yaml.safe_load(config.read_text())
        hp = cfg.get("hyperparams") or {}
        setup = {"n_envs": cfg.get("n_envs"), **{k: hp.get(k) for k in SETUP_KEYS}}
    return {"run": run.name, "timesteps": steps.tolist(), "eval_return": ret.tolist(),
            "command": command.read_text().strip() if command.is_file() else None,
            "setup": setup,
            **{k: t.get(k) for k in ("env_steps", "wall_s", "cpu_s", "env_steps_per_s",
                                     "env_steps_per_cpu_s", "law_eval_return",
                                     "reached_law")}}  # fmt: skip


def config_entry(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """A configuration's figures over its seeds (evaluations at the steps all runs share)."""
    n = min(len(r["eval_return"]) for r in runs)
    curves = np.array([r["eval_return"][:n] for r in runs])
    final = curves[:, -1]
    return {
        "runs": runs,
        "env_steps_per_s": statistics.median(r["env_steps_per_s"] for r in runs),
        "env_steps_per_cpu_s": statistics.median(r["env_steps_per_cpu_s"] for r in runs),
        "timesteps": runs[0]["timesteps"][:n],
        "eval_return_mean": curves.mean(axis=0).tolist(),
        "final_return_mean": float(final.mean()),
        "final_return_std": float(final.std(ddof=1)) if len(final) > 1 else 0.0,
        "reached_law": sum(r["reached_law"] is not None for r in runs),
    }


def figure(configs: dict[str, dict[str, Any]], law: float | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for i, (label, c) in enumerate(configs.items()):
        color = f"C{i}"
        for r in c["runs"]:
            x = np.asarray(r["timesteps"])
            axes[0].plot(x, r["eval_return"], color=color, lw=0.6, alpha=0.5)
            axes[1].plot(x / r["env_steps_per_cpu_s"], r["eval_return"], color=color, lw=0.6,
                         alpha=0.5)  # fmt: skip
        x = np.asarray(c["timesteps"])
        name = f"{label} ({c['env_steps_per_cpu_s']:,.0f} steps/CPU-s, {c['ratio_cpu']:.2f}x)"
        axes[0].plot(x, c["eval_return_mean"], color=color, lw=2, label=name)
        axes[1].plot(x / c["env_steps_per_cpu_s"], c["eval_return_mean"], color=color, lw=2)
    for ax in axes:
        if law is not None:
            ax.axhline(law, color="k", ls="--", lw=1, label="scheduled law")
    axes[0].set(xlabel="env-steps", ylabel="evaluation return (higher is better)")
    axes[1].set(xlabel="CPU seconds (estimated from the run's mean throughput)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def parse_runs(items: list[str]) -> dict[str, list[Path]]:
    out: dict[str, list[Path]] = {}
    for item in items:
        label, sep, pattern = item.partition("=")
        if not sep or not label or not pattern:
            raise ValueError(f"--runs takes LABEL=GLOB, got {item!r}")
        runs = [Path(p) for p in sorted(glob.glob(pattern))]
        if not runs:
            raise ValueError(f"--runs {label}: no run directory matches {pattern!r}")
        out[label] = runs
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", nargs="+", required=True, help="LABEL=GLOB, the first is the base")
    p.add_argument("--out", default="runs/experiments/training_cost",
                   help="output folder (--out results/... rewrites a committed one)")  # fmt: skip
    args = p.parse_args(argv)
    try:
        groups = {label: [read_run(r) for r in runs]
                  for label, runs in parse_runs(args.runs).items()}  # fmt: skip
    except ValueError as err:
        p.error(str(err))
    configs = {label: config_entry(runs) for label, runs in groups.items()}
    base = next(iter(configs.values()))
    for c in configs.values():
        c["ratio_wall"] = c["env_steps_per_s"] / base["env_steps_per_s"]
        c["ratio_cpu"] = c["env_steps_per_cpu_s"] / base["env_steps_per_cpu_s"]
    # the law's return differs by seed (each seed evaluates its own episodes): its mean is drawn
    laws = [r["law_eval_return"] for runs in groups.values() for r in runs]
    law = float(np.mean(laws)) if None not in laws else None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = {"law_eval_return": law, "configs": configs}
    (out / "training_cost.json").write_text(json.dumps(record, indent=1) + "\n")
    figure(configs, law, out / "learning_curves.png")
    for label, c in configs.items():
        print(f"{label:>12}: {c['env_steps_per_cpu_s']:8,.0f} env-steps/CPU-s "
              f"({c['ratio_cpu']:.2f}x), {c['env_steps_per_s']:7,.0f}/s wall "
              f"({c['ratio_wall']:.2f}x); final return {c['final_return_mean']:.1f} "
              f"+- {c['final_return_std']:.1f} over {len(c['runs'])} seeds "
              f"(law {law:.1f}); reached the law in {c['reached_law']}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
