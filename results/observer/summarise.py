"""Summarise the observer and imitation runs into ``results/observer/summary.json``.

Reads the evaluation JSONs (``python -m agents.evaluate ... --out DIR``): the
grid evaluation with ``mpc``, ``mpc-observer`` and the scheduled law (``--grid``),
and one evaluation per DAgger seed (``--seeds``), and the committed main
evaluation for the baseline's episodes. Scores are RMS per episode divided by
``best-passive``'s RMS at that speed (lower is better), tasks are the speeds;
IQM with its stratified-bootstrap interval and P(improvement over
``groundhook-hybrid-scheduled``) are ``agents.evaluation.stats.summary``.

Run: ``python results/observer/summarise.py --grid DIR --seeds DIR [DIR ...]``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.evaluation.stats import summary

HERE = Path(__file__).parent
MAIN = HERE.parent / "main"
BASELINE = "groundhook-hybrid-scheduled"


def controllers(path: Path) -> dict:
    return json.loads((path / "results.json").read_text())["controllers"]


def scores(entry: dict, passive: dict) -> dict[float, list[float]]:
    ref = {r["u"]: r["rms"] for r in passive["rows"]}
    return {r["u"]: [x / ref[r["u"]] for x in r["rms_episodes"]] for r in entry["rows"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--grid", type=Path, required=True)
    p.add_argument("--seeds", type=Path, nargs="*", default=[])
    args = p.parse_args()
    main_c = controllers(MAIN)
    passive = main_c["best-passive"]
    base = scores(main_c[BASELINE], passive)
    grid = controllers(args.grid)
    out: dict = {"grid": {}, "seeds": {}}
    for name in ("mpc", "mpc-observer", BASELINE, "optimal"):
        if name in grid:
            e = grid[name]
            out["grid"][name] = {"mean_rms": e["mean_rms"],
                                 "rms": {f"{r['u']:g}": r["rms"] for r in e["rows"]},
                                 "stats": summary(scores(e, passive), base)}  # fmt: skip
    pooled: dict[float, list[float]] = {}
    for d in args.seeds:
        trained = [(k, v) for k, v in controllers(d).items() if k not in ("none", "best-passive")]
        name, e = trained[0]
        out["seeds"][name] = {"mean_rms": e["mean_rms"],
                              "rms": {f"{r['u']:g}": r["rms"] for r in e["rows"]}}  # fmt: skip
        for u, xs in scores(e, passive).items():
            pooled.setdefault(u, []).extend(xs)
    if pooled:
        out["dagger"] = {"n_seeds": len(args.seeds),
                         "mean_rms_per_seed": [v["mean_rms"] for v in out["seeds"].values()],
                         "stats": summary(pooled, base)}  # fmt: skip
    text = json.dumps(out, indent=1, default=float)
    (HERE / "summary.json").write_text(text + "\n")
    for name, v in out["grid"].items():
        print(f"{name:30s} mean RMS {1e3 * v['mean_rms']:.3f}e-3  IQM {v['stats']['iqm']:.3f}")
    if pooled:
        d = out["dagger"]
        print(f"dagger x{d['n_seeds']}: mean RMS per seed "
              f"{[round(1e3 * x, 3) for x in d['mean_rms_per_seed']]}e-3, IQM "
              f"{d['stats']['iqm']:.3f} [{d['stats']['ci_low']:.3f}, {d['stats']['ci_high']:.3f}], "
              f"P(improvement over {BASELINE}) {d['stats']['prob_improvement']:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
