"""The evaluation's report: summaries, optimality gap, statistics, tables and files.

``summarise`` turns the per-speed rows of ``agents.evaluation.rollout`` into
the per-controller entries of ``results.json`` (ARR columns against the bare
beam and the best passive TMD, worst speed, failures, the optimality gap
against the references); ``report_statistics`` adds the interquartile means
and bootstrap intervals (``agents.evaluation.stats``); ``device_table`` pairs
each MR law with its viscous counterpart. ``write_outputs`` writes
``results.json``, ``results.csv`` and the figure (``agents.evaluation.plotting``);
the ``print_*`` functions draw the tables on the terminal.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .. import registry
from ..common.files import atomic_write_text
from ..control.base import ZeroAction
from . import stats
from .lineup import MR_POLICIES, REF_BEST, REF_NONE
from .rollout import mean_rms, worst_rms

CSV_FIELDS = ("controller", "u", "rms", "rms_std", "peak", "stroke", "energy", "power",
              "supplied_energy", "spring_work_in", "spring_work_out", "arr_rms_vs_none",
              "arr_peak_vs_none", "arr_rms_vs_best_passive", "arr_peak_vs_best_passive",
              "optimality_gap", "failed")  # fmt: skip


def arr(a0: float, a: float) -> float:
    """The seed's amplitude reduction ratio (Eq. 28), in per cent."""
    return float((a0 - a) / a0 * 100.0) if a0 > 0 else float("nan")


def device_table(controllers: dict[str, Any]) -> list[dict[str, Any]]:
    """Each MR law beside its viscous counterpart: how much of the advantage survives.

    ``advantage``: the mean-RMS reduction against the best passive TMD, per cent
    (``arr_vs_best_passive``); ``survives``: the MR law's advantage over the
    viscous law's (1: all of it; negative: the MR law is worse than the passive TMD).
    """
    pairs = {s.name: s.counterpart for s in registry.specs("mr") if s.counterpart}
    for policy, counterpart in MR_POLICIES.items():
        if counterpart is not None:
            pairs[policy.name] = counterpart.name
    by_short = {Path(n).name: n for n in controllers}
    rows = []
    for mr, visc in pairs.items():
        if mr not in by_short or visc not in by_short:
            continue
        a_v = controllers[by_short[visc]]["arr_vs_best_passive"]
        a_m = controllers[by_short[mr]]["arr_vs_best_passive"]
        rows.append({"viscous": visc, "mr": mr,
                     "mean_rms_viscous": controllers[by_short[visc]]["mean_rms"],
                     "mean_rms_mr": controllers[by_short[mr]]["mean_rms"],
                     "advantage_viscous": a_v, "advantage_mr": a_m,
                     "survives": a_m / a_v if a_v > 0 else float("nan")})  # fmt: skip
    return rows


def print_device_table(rows: list[dict[str, Any]]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title="advantage over the best passive TMD (mean-RMS reduction, %), "
              "viscous damper vs MR damper")  # fmt: skip
    for col in ("viscous law", "mean RMS", "advantage %", "MR law", "mean RMS ",
                "advantage % ", "survives"):  # fmt: skip
        t.add_column(col, justify="left" if "law" in col else "right")
    for r in rows:
        t.add_row(r["viscous"], f"{r['mean_rms_viscous']:.5f}", f"{r['advantage_viscous']:.1f}",
                  r["mr"], f"{r['mean_rms_mr']:.5f}", f"{r['advantage_mr']:.1f}",
                  f"{r['survives']:.2f}")  # fmt: skip
    console = Console()
    if not console.is_terminal:
        console = Console(width=160)
    console.print(t)


def control_class(controller: Any) -> str:
    """What a controller drives: "active" (a force), "semi-active-kc" (spring and damping),
    "mr" (an MR damper's command) or "semi-active" (the viscous damping).

    Passive absorbers (zero force) count as semi-active: a constant damping is one
    of the histories a semi-active reference can play. Only "semi-active"
    controllers get an optimality gap: the references vary the viscous damping on
    the Den Hartog spring, which bounds neither a variable spring nor another device.
    """
    kw = getattr(controller, "env_kwargs", {})
    if kw.get("device", "viscous") == "mr":
        return "mr"
    if kw.get("control") == "semi-active-kc":
        return "semi-active-kc"
    active = kw.get("control") == "active"
    return "active" if active and not isinstance(controller, ZeroAction) else "semi-active"


def add_optimality_gap(out: dict[str, Any]) -> None:
    """Per row and on the mean: RMS over the best reference's (``optimality_gap``).

    The references are semi-active; the gap of an active controller, or of any
    controller when no reference was run, is left out (not zero). The mean's
    gap divides ``mean_rms`` by the mean over the speeds of the best reference RMS.
    """
    refs = [e["rows"] for e in out.values() if e["controller"].get("reference")]
    if not refs:
        return
    best = [min(rows[j]["rms"] for rows in refs) for j in range(len(refs[0]))]
    best_mean = float(np.mean(best))
    for entry in out.values():
        if entry["control"] != "semi-active":
            continue
        for row, b in zip(entry["rows"], best, strict=True):
            row["optimality_gap"] = float(row["rms"] / b) if b > 0 else math.nan
        entry["optimality_gap"] = entry["mean_rms"] / best_mean if best_mean > 0 else math.nan


def summarise(
    results: dict[str, list[dict[str, Any]]],
    info: dict[str, Any],
    classes: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Add the ARR columns, the optimality gap and per-controller summaries.

    ``classes``: "active" / "semi-active" per controller (``control_class``;
    default semi-active), which references a controller is measured against.
    """
    none, best = results[REF_NONE], results[REF_BEST]
    out: dict[str, Any] = {}
    for name, rows in results.items():
        for row, r0, rb in zip(rows, none, best, strict=True):
            row["arr_rms_vs_none"] = arr(r0["rms"], row["rms"])
            row["arr_peak_vs_none"] = arr(r0["peak"], row["peak"])
            row["arr_rms_vs_best_passive"] = arr(rb["rms"], row["rms"])
            row["arr_peak_vs_best_passive"] = arr(rb["peak"], row["peak"])
        m = mean_rms(rows)
        worse = sum(r["rms"] > r0["rms"] for r, r0 in zip(rows, none, strict=True))
        out[name] = {
            "mean_rms": m,
            "worst_rms": worst_rms(rows),
            "n_worse_than_none": int(worse),
            "mean_peak": float(np.mean([r["peak"] for r in rows])),
            "arr_vs_none": arr(mean_rms(none), m),
            "arr_vs_best_passive": arr(mean_rms(best), m),
            "max_stroke": float(max(r["stroke"] for r in rows)),
            "mean_energy": float(np.mean([r["energy"] for r in rows])),
            "mean_force_rms": float(np.mean([r.get("force_rms", 0.0) for r in rows])),
            # net energy the device put in over the steady part (0 for a damper)
            "mean_supplied_energy": float(np.mean([r.get("supplied_energy", 0.0) for r in rows])),
            # a variable spring's gross work in (>= 0) and out (<= 0) over the steady part
            **(
                {
                    f"mean_{k}": float(np.mean([r[k] for r in rows]))
                    for k in ("spring_work_in", "spring_work_out")
                }
                if rows and "spring_work_in" in rows[0]
                else {}
            ),
            "failed": int(sum(r["failed"] for r in rows)),
            "control": (classes or {}).get(name, "semi-active"),
            "controller": info[name],
            "rows": rows,
        }
    add_optimality_gap(out)
    return out


def episode_scores(controllers: dict[str, Any], names: list[str]) -> dict[float, list[float]]:
    """Per speed: the per-episode RMS of ``names`` (pooled) over best-passive's same episode.

    Episode ``e`` of every controller starts from the same state (seed ``seed + i``),
    so the ratio pairs them on common random numbers; below 1 is better.
    """
    best = controllers[REF_BEST]["rows"]
    out: dict[float, list[float]] = {}
    for j, ref in enumerate(best):
        scores = []
        for name in names:
            row = controllers[name]["rows"][j]
            for x, r in zip(row["rms_episodes"], ref["rms_episodes"], strict=True):
                scores.append(x / r if r > 0 else math.inf)
        out[ref["u"]] = scores
    return out


def report_statistics(
    controllers: dict[str, Any],
    groups: dict[str, list[str]],
    baseline: str,
    seed: int = 0,
    n_resamples: int = stats.N_RESAMPLES,
) -> dict[str, Any]:
    """``agents.evaluation.stats.summary`` per controller and per group of runs (seeds pooled)."""
    base = episode_scores(controllers, [baseline])
    entries = {name: [name] for name in controllers} | groups
    out = {}
    for label, names in entries.items():
        summary = stats.summary(episode_scores(controllers, names), base, seed, n_resamples)
        out[label] = {**summary, "baseline": baseline, "controllers": names}
    return out


def print_statistics(table: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    base = next(iter(table.values()))["baseline"]
    t = Table(title="per-episode RMS / best-passive's: IQM over seeds x episodes, 95 % "
              "stratified-bootstrap interval; P(improvement) over " + base)  # fmt: skip
    for col in ("controller", "IQM", "95 % CI", f"P(better than {base})", "95 % CI ", "scores"):
        t.add_column(col, justify="left" if col == "controller" else "right")
    for name, e in table.items():
        t.add_row(name, f"{e['iqm']:.3f}", f"[{e['ci_low']:.3f}, {e['ci_high']:.3f}]",
                  f"{e['prob_improvement']:.2f}",
                  f"[{e['poi_ci_low']:.2f}, {e['poi_ci_high']:.2f}]",
                  str(e["n_scores"]))  # fmt: skip
    console = Console()
    if not console.is_terminal:
        console = Console(width=160)
    console.print(t)


def write_outputs(report: dict[str, Any], out: Path, plot: bool = True) -> None:
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(report, indent=1) + "\n")
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS, extrasaction="ignore")
        w.writeheader()
        for name, entry in report["controllers"].items():
            for row in entry["rows"]:
                w.writerow({"controller": name, **row})
    if plot:
        from .plotting import plot_report

        plot_report(report, out / "comparison.png")


def print_table(report: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title="over the flow-speed grid (steady part); inf: an episode failed; (ref): "
              "a reference (true model and state, not deployable); gap: mean RMS over the "
              "best reference's (semi-active only)")  # fmt: skip
    for col in ("controller", "mean RMS", "worst RMS", "speeds worse than none", "mean peak",
                "ARR vs none %", "ARR vs best passive %", "gap", "max stroke", "damper energy",
                "supplied energy", "spring work in", "spring work out", "RMS force",
                "failed"):  # fmt: skip
        if col == "controller":
            t.add_column(col, no_wrap=True)
        else:
            t.add_column(col, justify="right")
    for name, e in report["controllers"].items():
        worse = f"{e['n_worse_than_none']}/{len(e['rows'])}"
        label = name + (" (ref)" if e["controller"].get("reference") else "")
        gap = f"{e['optimality_gap']:.3f}" if "optimality_gap" in e else "-"
        t.add_row(label, f"{e['mean_rms']:.5f}", f"{e['worst_rms']:.5f}", worse,
                  f"{e['mean_peak']:.5f}", f"{e['arr_vs_none']:.1f}",
                  f"{e['arr_vs_best_passive']:.1f}", gap, f"{e['max_stroke']:.4f}",
                  f"{e['mean_energy']:.3g}", f"{e.get('mean_supplied_energy', 0.0):.3g}",
                  *(f"{e[k]:.3g}" if k in e else "-"
                    for k in ("mean_spring_work_in", "mean_spring_work_out")),
                  f"{e['mean_force_rms']:.3g}",
                  f"{e['failed']}")  # fmt: skip
    console = Console()
    if not console.is_terminal:  # a log file: do not squeeze the table into 80 columns
        console = Console(width=215)  # 15 columns: no header wraps
    console.print(t)
