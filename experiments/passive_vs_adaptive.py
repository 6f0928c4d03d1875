"""Passive vs adaptive absorbers: the agents' evaluation as a figure.

Reads the JSON written by ``python -m agents.evaluate`` (default
``results/main/evaluation.json``: ``{"controllers": {NAME: {"mean_rms": ...,
"rows": [{"u", "rms", "peak", "stroke", ...}, ...]}}}``) and draws the
steady RMS and peak midspan amplitude against the flow speed for every
controller in it: no absorber, the seed's TMD ("passive"), Den Hartog's
tuning, the best constant-damping TMD, the groundhook laws, velocity
feedback and the trained policy, plus the grid-mean RMS per controller.

If the JSON does not exist the script rolls the controllers out itself
(``own_evaluation``): every one that needs no new tuning or training, on
the agents' default evaluation settings (about 2 s per controller).
``--quick`` without ``--json`` never reads the committed JSON: it always
rolls out its own seconds-long smoke test (the untuned laws, two speeds,
20 control steps), so the test suite exercises the rollout, the figure
and the tables rather than replotting the committed evaluation. The
source recorded in ``params.json`` is a path relative to the repository
root (or as given, for a file outside it).

Run: ``python -m experiments.passive_vs_adaptive [--json PATH] [--quick] [--out DIR]``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from experiments._common import REPO_ROOT, ExperimentArgs, Run, arg, parse_args, pyplot

NAME = "passive_vs_adaptive"
#: Where ``agents.evaluate`` writes by default (the first that exists is used).
DEFAULT_JSONS = ("results/main/evaluation.json", "results/main/results.json")
#: Classical laws with no tuned constants: what the quick fallback can run.
UNTUNED = ("none", "passive", "den-hartog", "groundhook-velocity", "groundhook-displacement")


@dataclass
class Args(ExperimentArgs):
    """Arguments of the passive-vs-adaptive figure."""

    json: str = arg(
        "",
        "agents.evaluate JSON, relative to the repo root or absolute "
        f"(default: the first of {', '.join(DEFAULT_JSONS)} that exists)",
    )


def _style(name: str) -> dict[str, Any]:
    """Colour by family: bare black, passive blues/oranges, semi-active greens, policy red."""
    fixed = {
        "none": {"color": "k", "lw": 2.0},
        "passive": {"color": "C0", "ls": "--"},
        "den-hartog": {"color": "C9", "ls": "--"},
        "best-passive": {"color": "C1", "ls": "--"},
        "best-passive-kc": {"color": "C5", "ls": "--"},
        "groundhook-velocity": {"color": "C2", "ls": "-."},
        "groundhook-displacement": {"color": "C8", "ls": "-."},
        "groundhook-velocity-continuous": {"color": "C2", "ls": ":"},
        "groundhook-displacement-continuous": {"color": "C8", "ls": ":"},
        "groundhook-hybrid": {"color": "C6", "ls": "-.", "lw": 1.6},
        "velocity-feedback": {"color": "C4", "ls": ":"},
    }
    return fixed.get(name, {"color": "C3", "lw": 2.0})  # a trained policy


def cached_tuning(settings: Any) -> dict[str, Any]:
    """The agents' tuned constants for ``settings`` if their cache has them (read only)."""
    from agents.evaluation.tuning import DEFAULT_CACHE, cache_key

    if not DEFAULT_CACHE.is_file():
        return {}
    key = cache_key(settings)
    for entry in json.loads(DEFAULT_CACHE.read_text()).get("entries", []):
        if entry.get("key") == key:
            return entry["values"]
    return {}


def own_evaluation(quick: bool) -> dict[str, Any]:
    """Roll out every controller that can run without new tuning or training.

    The untuned classical laws always; the tuned ones if the agents' tuning
    cache holds constants for these settings; the committed policy if it
    exists. ``quick``: a seconds-long smoke test (two speeds, 20 control
    steps), not a result. Never writes into ``agents/``.
    """
    from agents.evaluation.lineup import DEFAULT_POLICY
    from agents.evaluation.rollout import EvalSettings, mean_rms, rollout
    from agents.registry import CLASSICAL, make_controller

    if quick:
        settings = EvalSettings(speeds=(0.9, 1.1), episodes=1, warmup=2.0, n_steps=20, skip=5)
    else:
        settings = EvalSettings()
    tuned = cached_tuning(settings)
    names = [n for n in CLASSICAL if n in UNTUNED or n in tuned]
    if (DEFAULT_POLICY / "model.zip").is_file() and not quick:
        names.append(str(DEFAULT_POLICY))
    out = {}
    for name in names:
        rows = rollout(make_controller(name, tuned), settings)
        out[name] = {"mean_rms": mean_rms(rows), "rows": rows}
    source = "own rollout (no evaluation JSON)" + (", quick smoke test" if quick else "")
    return {"controllers": out, "settings": settings.to_dict(), "source": source}


def _source(path: Path) -> str:
    """``path`` relative to the repository root if it lies inside it (no absolute paths)."""
    try:
        return path.resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return str(path)


def load_report(args: Args) -> tuple[dict[str, Any], str]:
    """The evaluation to draw and where it came from (see the module docstring)."""
    candidates = (args.json,) if args.json else () if args.quick else DEFAULT_JSONS
    for name in candidates:
        path = Path(name) if Path(name).is_absolute() else REPO_ROOT / name
        if path.is_file():
            return json.loads(path.read_text()), _source(path)
    if args.json:
        raise ValueError(f"json: no such file {args.json!r}")
    report = own_evaluation(args.quick)
    return report, report["source"]


def short(name: str) -> str:
    """Run directories (the trained policy) by their last path component."""
    return Path(name).name if "/" in name else name


def plot(run: Run, report: dict[str, Any]) -> None:
    plt = pyplot()
    entries = report["controllers"]
    fig, (ax_rms, ax_peak, ax_bar) = plt.subplots(
        1, 3, figsize=(16, 5), gridspec_kw={"width_ratios": [2, 2, 1.2]}
    )
    for name, e in entries.items():
        u = [r["u"] for r in e["rows"]]
        st = {"marker": "o", "ms": 3, "label": short(name), **_style(name)}
        ax_rms.plot(u, [r["rms"] for r in e["rows"]], **st)
        ax_peak.plot(u, [r["peak"] for r in e["rows"]], **st)
    for ax, what in ((ax_rms, "RMS"), (ax_peak, "peak")):
        ax.set(xlabel="flow speed u", ylabel=f"steady {what} of eta(1/2)", yscale="log")
        ax.grid(True, which="both", alpha=0.3)
    ax_rms.legend(fontsize=7)
    names = sorted(entries, key=lambda n: entries[n]["mean_rms"])
    ax_bar.barh(
        [short(n) for n in names],
        [entries[n]["mean_rms"] for n in names],
        color=[_style(n)["color"] for n in names],
    )
    ax_bar.invert_yaxis()
    ax_bar.set_xlabel("RMS averaged over the u grid")
    ax_bar.tick_params(axis="y", labelsize=7)
    fig.tight_layout()
    run.figure(fig, "passive_vs_adaptive.png")


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    with Run(NAME, args) as run:
        report, source = load_report(args)
        plot(run, report)
        rows = [
            {"controller": short(name), **{k: r.get(k) for k in ("u", "rms", "peak", "stroke")}}
            for name, e in report["controllers"].items()
            for r in e["rows"]
        ]
        run.csv("passive_vs_adaptive.csv", rows)
        entries = report["controllers"]
        none = entries.get("none", {}).get("mean_rms", np.nan)
        run.results = {
            short(n): {
                "mean_rms": e["mean_rms"],
                "reduction_vs_none_pct": 100.0 * (1.0 - e["mean_rms"] / none),
            }
            for n, e in entries.items()
        }
        run.params = {"source": source, "settings": report.get("settings", {})}
    return run


if __name__ == "__main__":
    main()
