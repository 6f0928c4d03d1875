"""The robustness suite: a fixed set of evaluation conditions (``--suite robustness``;
``--suite model-form``: its wake-model conditions only, beside ``nominal``).

Every controller is designed once, on the design set of the suite's damper
(``agents.evaluation.tuning.design_settings``: the default flow-speed grid
0.5-1.6, two episodes per speed on the design seeds 100000-100023, the
default protocol, on the ``vivenv/BeamTMD-v1`` damper: ``c`` in [0.05, 18]
on a log map, which covers the best constant damping at every speed of the
suite), and evaluated unchanged under each condition of ``SUITE``, on the
scored episodes (seeds ``--seed`` + i, 0-23 by default: never the design's).
A trained policy runs on the environment it was trained on (its run's
damping range).
``docs/evaluation.md`` lists the conditions and their scales.

Outputs (under ``--out``): ``results.json`` (``{"conditions": {NAME:
{"controllers": {...}, ...}}}``, each inner table as ``agents.evaluate``'s),
``suite.csv`` (one line per condition and controller) and ``heatmap.png``
(controllers x conditions, the change of the mean RMS against the best
passive design in that condition, per cent).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from vivenv.envs.config import V1_KWARGS

from ..common.cli import UsageError, one_line
from ..common.files import atomic_write_text
from . import lineup, stats
from .comparison import (
    DAMPERS,
    expand_controllers,
    group_runs,
    load_controllers,
    run_all,
    settings_of,
)
from .conditions import Condition
from .lineup import default_controllers
from .report import episode_scores, print_statistics, report_statistics
from .rollout import EvalSettings, change_vs
from .tuning import design_settings, load_or_optimise, user_cache

SUITES = ("robustness", "model-form")
#: Held-out flow speeds: between and beyond the design grid's (0.5, 0.6, ..., 1.6).
HELD_OUT_SPEEDS = (0.35, 0.45, 0.55, 0.85, 1.15, 1.45, 1.7, 1.9, 2.2)
#: Ramp conditions: longer episodes (2000 steps, 50 time units), four episodes.
RAMP_STEPS, RAMP_SKIP, RAMP_EPISODES = 2000, 200, 4
LONG_STEPS = 4000
CSV_FIELDS = ("condition", "description", "controller", "mean_rms", "worst_rms",
              "change_vs_best_passive_pct", "n_worse_than_none", "failed")  # fmt: skip


@dataclass(frozen=True)
class SuiteEntry:
    """One condition of the suite: the condition and the protocol changes it needs."""

    name: str
    condition: Condition = Condition()
    overrides: dict[str, Any] = field(default_factory=dict)

    def settings(self, nominal: EvalSettings) -> EvalSettings:
        """The suite's nominal evaluation under this condition."""
        return replace(nominal, condition=self.condition, **self.overrides)

    def describe(self) -> str:
        """The condition and the protocol changes, e.g. ``n_steps=4000``."""
        parts = [] if self.condition.nominal else [self.condition.describe()]
        for key, value in self.overrides.items():
            shown = ",".join(f"{v:g}" for v in value) if isinstance(value, tuple) else value
            parts.append(f"{key}={shown}")
        return "; ".join(parts) or "nominal"


def _p(name: str, op: str, value: float | str) -> Condition:
    return Condition(params=((name, op, value),))


def robustness_suite() -> list[SuiteEntry]:
    """The conditions of ``--suite robustness`` (see ``docs/evaluation.md``)."""
    ramp = {"n_steps": RAMP_STEPS, "skip": RAMP_SKIP, "episodes": RAMP_EPISODES}
    leg = (RAMP_STEPS - RAMP_SKIP) / 2 * 0.025  # up and back down within the steady part
    entries = [SuiteEntry("nominal"),
               SuiteEntry("held-out speeds", overrides={"speeds": HELD_OUT_SPEEDS})]  # fmt: skip
    entries += [SuiteEntry(f"k x{f:g}", _p("k", "x", f)) for f in (0.7, 0.85, 1.15, 1.3)]
    entries += [SuiteEntry(f"beta={b:g}", _p("beta", "=", b)) for b in (0.1, 0.2, 0.45, 0.6)]
    entries += [SuiteEntry(f"mu x{f:g}", _p("mu", "x", f)) for f in (0.5, 2.0)]
    entries += [SuiteEntry(f"m_a x{f:g}", _p("m_a", "x", f)) for f in (0.5, 2.0)]
    entries += [SuiteEntry(f"noise {s:g}", Condition(noise=s)) for s in (0.05, 0.2)]
    entries += [SuiteEntry(f"lag {t:g}", Condition(lag=t)) for t in (0.05, 0.125)]
    entries += [
        SuiteEntry("ramp 0.7:1.5", Condition(ramp=(0.7, 1.5, leg)), ramp),
        SuiteEntry("ramp 0.5:2.0", Condition(ramp=(0.5, 2.0, leg)), ramp),
    ]
    entries += [SuiteEntry(f"turbulence {i:g}", Condition(turbulence=i)) for i in (0.05, 0.15)]
    entries += [
        SuiteEntry("long episodes", overrides={"n_steps": LONG_STEPS}),
        SuiteEntry(
            "combined",
            Condition(
                params=(("beta", "=", 0.2), ("k", "x", 0.9)), noise=0.1, lag=0.125, turbulence=0.05
            ),
        ),  # fmt: skip
    ]
    return entries + model_form_suite()


def model_form_suite() -> list[SuiteEntry]:
    """The wake-model conditions (``--suite model-form`` adds ``nominal``).

    The fluid model changes, every controller stays designed on the nominal one.
    Ranges and sources in ``docs/evaluation.md``: the coupling ``A``
    (``delta_w = A l / D``) and the wake damping ``eps`` (``lam``) x0.5 and x2,
    ``C_L0`` (``c_L``) and the Strouhal number (``Omega_0s``) +-25 %, ``C_D``
    (``c_D``) +-50 %, the single uniform wake oscillator and the mid-plane
    (stretching) axial nonlinearity instead of the local one.
    """
    out = []
    for label, name, factors in (("A", "delta_w", (0.5, 2.0)), ("eps", "lam", (0.5, 2.0)),
                                 ("C_L0", "c_L", (0.75, 1.25)),
                                 ("St", "Omega_0s", (0.75, 1.25)),
                                 ("C_D", "c_D", (0.5, 1.5))):  # fmt: skip
        out += [SuiteEntry(f"{label} x{f:g}", _p(name, "x", f)) for f in factors]
    out += [
        SuiteEntry("one wake oscillator", _p("wake", "=", "uniform")),
        SuiteEntry("mid-plane stretching", _p("nonlinearity", "=", "stretching")),
    ]
    return out


def quick_suite() -> list[SuiteEntry]:
    """A small version for tests (seconds): a few conditions on ``QUICK_NOMINAL``."""
    return [
        SuiteEntry("nominal"),
        SuiteEntry("held-out speeds", overrides={"speeds": (1.8,)}),
        SuiteEntry("k x0.7", _p("k", "x", 0.7)),
        SuiteEntry("beta=0.1", _p("beta", "=", 0.1)),
        SuiteEntry("noise 0.2", Condition(noise=0.2)),
        SuiteEntry("lag 0.125", Condition(lag=0.125)),
        SuiteEntry("ramp 0.8:1.3", Condition(ramp=(0.8, 1.3, 0.5)), {"n_steps": 60}),
        SuiteEntry("turbulence 0.15", Condition(turbulence=0.15)),
        SuiteEntry("long episodes", overrides={"n_steps": 80}),
        SuiteEntry(
            "combined",
            Condition(params=(("beta", "=", 0.2),), noise=0.1, lag=0.125, turbulence=0.05),
        ),  # fmt: skip
        SuiteEntry("one wake oscillator", _p("wake", "=", "uniform")),
    ]


def quick_model_form_suite() -> list[SuiteEntry]:
    """A small ``--suite model-form --quick``: nominal, one coefficient, one model form."""
    return [
        SuiteEntry("nominal"),
        SuiteEntry("A x2", _p("delta_w", "x", 2.0)),
        SuiteEntry("mid-plane stretching", _p("nonlinearity", "=", "stretching")),
    ]


#: The suite's nominal evaluation (every condition changes it) and its small version.
NOMINAL = EvalSettings(env_kwargs=dict(V1_KWARGS))
QUICK_NOMINAL = EvalSettings(speeds=(0.8, 1.3), episodes=1, warmup=2.0, n_steps=40, skip=20,
                             env_kwargs=dict(V1_KWARGS))  # fmt: skip
#: The design set the suite's controllers are tuned on (the quick suite's too).
DESIGN = design_settings(NOMINAL)


def entries(quick: bool = False, suite: str = "robustness") -> list[SuiteEntry]:
    """The conditions of ``suite`` (one of ``SUITES``), ``quick``: its small version."""
    if suite == "model-form":
        return quick_model_form_suite() if quick else [SuiteEntry("nominal"),
                                                       *model_form_suite()]  # fmt: skip
    return quick_suite() if quick else robustness_suite()


def write_suite(report: dict[str, Any], out: Path, plot: bool = True) -> list[str]:
    """``results.json``, ``suite.csv`` and (``plot``) ``heatmap.png`` under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "results.json", json.dumps(report, indent=1) + "\n")
    with open(out / "suite.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for cname, c in report["conditions"].items():
            ref = c["controllers"]["best-passive"]
            for name, e in c["controllers"].items():
                w.writerow({"condition": cname, "description": c["description"],
                            "controller": name, "mean_rms": e["mean_rms"],
                            "worst_rms": e["worst_rms"],
                            "change_vs_best_passive_pct": change_vs(e, ref),
                            "n_worse_than_none": e["n_worse_than_none"],
                            "failed": e["failed"]})  # fmt: skip
    files = ["results.json", "suite.csv"]
    if plot:
        from .plotting import plot_heatmap

        plot_heatmap(report, out / "heatmap.png")
        files.append("heatmap.png")
    return files


def print_suite(report: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    conds = report["conditions"]
    names = list(next(iter(conds.values()))["controllers"])
    t = Table(title="mean RMS change vs best-passive in each condition, % (negative: better)")
    t.add_column("condition", no_wrap=True)
    for n in names:
        t.add_column(n, justify="right")
    for cname, c in conds.items():
        ref = c["controllers"]["best-passive"]
        t.add_row(cname, *(f"{change_vs(c['controllers'][n], ref):+.1f}" for n in names))
    console = Console()
    if not console.is_terminal:
        console = Console(width=max(160, 14 * len(names) + 20))
    console.print(t)


def run_suite(args: Any) -> dict[str, Any]:
    """``agents.evaluate --suite``: every condition, the controllers designed once, on the
    design set of the damper (``DESIGN`` for v1)."""
    import time

    base = QUICK_NOMINAL if args.quick else NOMINAL
    damper = DAMPERS[args.damper or "v1"]
    nominal = replace(base, seed=args.seed, env_kwargs=dict(damper))
    if not args.quick:  # the protocol options apply to the full suite's evaluation
        nominal = settings_of(args)
        nominal = replace(nominal, env_kwargs=dict(damper), condition=Condition())
    design = design_settings(nominal)
    suite = entries(args.quick, args.suite)
    # The references need the true plant; the suite's conditions are mostly not plants.
    names = expand_controllers(args.controllers) or default_controllers(references=False)
    if args.baseline not in names:
        names = [*names, args.baseline]
    wanted = lineup.wanted(names)
    ready = {}
    for entry in suite:  # every condition's env must accept every controller: check first
        ready = load_controllers(wanted, entry.settings(nominal))
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"argument --out: cannot create {str(args.out)!r}: "
                            f"{one_line(err)}") from None  # fmt: skip
    t0 = time.perf_counter()
    cache = args.tuning_cache if args.tuning_cache is not None else user_cache()
    tuned = load_or_optimise(design, cache=cache)
    groups = {label: [ready[r].name for r in runs]
              for label, runs in group_runs(names).items()}  # fmt: skip
    report: dict[str, Any] = {
        "suite": args.suite + (" (quick)" if args.quick else ""),
        "design": design.to_dict(),
        "nominal": nominal.to_dict(),
        "tuned": tuned,
        "conditions": {},
    }
    n_res = 200 if args.quick else 1000
    for entry in suite:
        s = entry.settings(nominal)
        print(f"condition {entry.name}: {entry.describe()}")
        part = run_all(names, s, cache, ready, design=design, tuned=tuned)
        report["conditions"][entry.name] = {
            "description": entry.describe(),
            "settings": s.to_dict(),
            "controllers": part["controllers"],
            "statistics": report_statistics(
                part["controllers"], groups, args.baseline, args.seed, n_res
            ),  # fmt: skip
        }
    report["statistics"] = suite_statistics(report, groups, args.baseline, args.seed, n_res)
    files = write_suite(report, args.out, args.plot)
    print_suite(report)
    print_statistics(report["statistics"])
    print(f"wrote {', '.join(f'{args.out}/{f}' for f in files)} in "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    return report


def suite_statistics(
    report: dict[str, Any], groups: dict[str, list[str]], baseline: str, seed: int, n: int
) -> dict[str, Any]:
    """The statistics pooled over the whole suite: tasks are (condition, speed) pairs."""
    conds = report["conditions"]
    first = next(iter(conds.values()))["controllers"]
    entries_ = {name: [name] for name in first} | groups

    def scores(names: list[str]) -> dict[tuple[str, float], list[float]]:
        out = {}
        for cname, c in conds.items():
            for u, v in episode_scores(c["controllers"], names).items():
                out[(cname, u)] = v
        return out

    base = scores([baseline])
    return {
        label: {
            **stats.summary(scores(names), base, seed, n),
            "baseline": baseline,
            "controllers": names,
        }  # fmt: skip
        for label, names in entries_.items()
    }
