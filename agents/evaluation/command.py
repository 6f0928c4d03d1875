"""Compare absorbers over a flow-speed grid across lock-in.

Run without arguments for the main comparison (every classical controller
and the committed trained policy on the default grid, results in
``results/main/``)::

    python -m agents.evaluate
    python -m agents.evaluate --controllers none best-passive runs/ppo_BeamTMD-v0_s0 \\
        --speeds 0.5:1.6:12 --episodes 2 --out results/mine

Per controller and speed: peak and RMS midspan amplitude over the steady
part, maximum absorber stroke, damper energy, and the amplitude reduction
ratio (the seed's Eq. 28, ``ARR = (A0 - A) / A0 * 100``) against the bare
beam and against the best constant-c passive TMD. The headline figure is
``mean_rms``, the RMS amplitude averaged over the grid; beside it
``worst_rms`` (the largest per-speed RMS) and ``n_worse_than_none`` (speeds
where the controller leaves more RMS amplitude than no absorber), since a
good average can hide a speed made worse. A controller with a failed episode
(stroke limit, divergence) scores ``inf`` at that speed and on average.

Protocol (defaults): every episode starts from rest with a random wake
perturbation, runs a passive warm-up of 25 time units with the device's own
damping ``params.c`` (about 35 first-mode periods: a developed, usually
locked-in state), then 1000 control steps of 0.025 (25 time units); the
first 400 steps (10 time units) are the controller's transient and are
discarded, the last 600 (15 time units, ~21 periods) are the "steady part".
Two episodes per speed (seeds ``seed + i``). Amplitudes are sampled at the
control instants (~29 per period).

Conditions (``agents.conditions``, ``docs/evaluation.md``): ``--set NAME=VALUE``
or ``NAME=xFACTOR`` (repeatable) changes the plant, ``--noise STD`` (in
units of the observation: ``eta_ref`` for ``eta``), ``--lag TAU``, ``--ramp
LO:HI:DURATION`` (up and back down; the grid becomes ``LO``) and
``--turbulence I`` (``--turbulence-time T``) change the measurement, the
actuator and the flow. Every controller keeps the constants it was tuned
with on the nominal system; ``--retune`` adds the tuned baselines tuned on
the evaluated condition itself, named ``NAME (oracle)``.
``--suite robustness`` runs the fixed conditions of ``agents.suite``
(``--quick``: a small version). ``--damper v1`` evaluates the semi-active
laws on ``vivenv/BeamTMD-v1``'s damper (``c`` in [0.05, 18], log map; the
suite's); a trained policy always runs on the damper it was trained with.

Statistics (``agents.stats``): per controller, the interquartile mean of the
per-episode RMS divided by the best passive design's on the same episode,
its 95 % stratified-bootstrap interval (strata: the speeds) and the
probability of improvement over ``--baseline``. Several run directories of
one configuration (``-c runs/ppo_s0 runs/ppo_s1``, a glob such as
``'runs/ppo_*'``, or their parent folder) are pooled over seeds and episodes
into one entry named after them (``ppo_BeamTMD-v0 (5 seeds)``).

Every argument, the output folder, the tuning cache and each run directory
(its model loaded and checked against the evaluation's environment) are
checked before the evaluation starts; see ``agents.cli`` for the exit codes.
The tuned baselines come from the committed ``agents/tuned_baselines.json``
or the user's cache (``agents.tuning``); ``--tuning-cache`` names another
file (e.g. under ``--out``).
"""

from __future__ import annotations

import csv
import glob
import json
import math
import os
import re
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from vivenv.envs.config import V1_KWARGS
from vivenv.validation import MAX_SPEEDS, MAX_WARMUP, parse_speeds

from . import stats
from .cli import OneLineParser, UsageError, checked, float_type, int_type, one_line, run_main
from .conditions import Condition, parse_ramp, parse_set
from .files import atomic_write_text
from .planning import plant_only
from .policy import CONFIG_FILE, MODEL_FILE, PolicyController, read_config
from .registry import (
    CLASSICAL,
    KNOWN,
    MR_CONTROLLERS,
    MR_NEEDS_TUNING,
    NEEDS_TUNING,
    REFERENCES,
    VISCOUS_COUNTERPART,
    make_controller,
)
from .rollout import DEFAULT_SPEEDS, EvalSettings, mean_rms, rollout, worst_rms
from .suite import SUITES
from .tuning import load_or_optimise, tuned_device, user_cache

POLICY_DIR = Path(__file__).with_name("policies")
#: The committed trained policy that the main comparison includes.
DEFAULT_POLICY = POLICY_DIR / "ppo-semi-active"
#: Every committed policy the default evaluation includes (semi-active, active, variable k).
COMMITTED_POLICIES = (DEFAULT_POLICY, POLICY_DIR / "ppo-active", POLICY_DIR / "ppo-kc")
#: The committed policies trained on the MR damper (``--device mr``), and the viscous
#: policy each is the counterpart of in the two-device table.
MR_POLICIES = {POLICY_DIR / "ppo-mr": DEFAULT_POLICY, POLICY_DIR / "sac-mr": None}
DEVICES = ("viscous", "mr")
#: The references of the ARR columns.
REF_NONE, REF_BEST = "none", "best-passive"
#: Bounds of the size inputs (the batch holds speeds x episodes copies).
MAX_EPISODES = 1000
MAX_N_STEPS = 10**6
MAX_SEED = 2**32 - 1
CSV_FIELDS = ("controller", "u", "rms", "rms_std", "peak", "stroke", "energy", "power",
              "arr_rms_vs_none", "arr_peak_vs_none", "arr_rms_vs_best_passive",
              "arr_peak_vs_best_passive", "optimality_gap", "failed")  # fmt: skip
#: Semi-active dampers ``--damper`` selects: env kwargs of v0 and v1.
DAMPERS = {"v0": {}, "v1": dict(V1_KWARGS)}
ORACLE = " (oracle)"


@dataclass
class EvaluateArgs:
    """Command-line arguments of ``agents.evaluate``."""

    controllers: list[str] = field(default_factory=list)
    """Controller names or run directories (default: all classical + the committed policy)."""
    speeds: tuple[float, ...] = DEFAULT_SPEEDS
    """Flow-speed grid."""
    episodes: int = 2
    """Episodes per speed."""
    seed: int = 0
    """Base seed of the initial wake perturbations."""
    warmup: float = EvalSettings.warmup
    """Passive warm-up before control starts (time units)."""
    n_steps: int = EvalSettings.n_steps
    """Control steps per episode."""
    skip: int = EvalSettings.skip
    """Leading control steps discarded as transient."""
    out: Path | None = None
    """Output folder (JSON, CSV, plot); default ``results/main``, with ``suite``
    ``results/<suite>`` (``results/<suite>-quick``)."""
    tuning_cache: Path | None = None
    """Writable JSON cache of the tuned baselines (default ``tuning.user_cache()``); the
    committed ``agents/tuned_baselines.json`` is read first in any case."""
    plot: bool = True
    """Write the plot."""
    sets: list[str] = field(default_factory=list)
    """Plant changes ``NAME=VALUE`` / ``NAME=xFACTOR`` (the design stays nominal)."""
    noise: float = 0.0
    """Sensor-noise std, in observation units (``eta_ref`` for ``eta``)."""
    lag: float = 0.0
    """Actuator lag time constant (dimensionless time)."""
    ramp: str | None = None
    """Flow ramp ``LO:HI:DURATION``, up and back down."""
    turbulence: float = 0.0
    """Turbulence intensity of the flow speed (OU process)."""
    turbulence_time: float = 2.0
    """Correlation time of the turbulence (dimensionless time)."""
    retune: bool = False
    """Also evaluate the tuned baselines tuned on the evaluated condition ("(oracle)")."""
    suite: str | None = None
    """Run a fixed suite of conditions (``robustness``) instead of one condition."""
    quick: bool = False
    """With ``suite``: the small version (seconds)."""
    damper: str | None = None
    """Semi-active damper of the classical laws: v0 (default) or v1 (the suite's)."""
    device: str = "viscous"
    """``mr``: compare the MR damper's laws (``agents.mr_laws``) with their viscous
    counterparts (default output ``results/mr``)."""
    baseline: str = REF_BEST
    """Controller the probability of improvement is measured against."""
    debug: bool = False
    """Show the traceback of an error."""


def arr(a0: float, a: float) -> float:
    """The seed's amplitude reduction ratio (Eq. 28), in per cent."""
    return float((a0 - a) / a0 * 100.0) if a0 > 0 else float("nan")


def default_controllers(references: bool = True, device: str = "viscous") -> list[str]:
    """Every classical law (and reference, unless told not) and the committed policies;
    with ``device="mr"``, ``mr_controllers()``."""
    if device == "mr":
        return mr_controllers()
    names = [n for n in CLASSICAL if references or n not in REFERENCES]
    for policy in COMMITTED_POLICIES:
        if (policy / "model.zip").is_file():
            names.append(str(policy))
        else:
            print(f"note: no committed policy at {policy}; left out")
    return names


def mr_controllers() -> list[str]:
    """``--device mr``'s default: the references, every MR law with its viscous
    counterpart, and the committed MR policies with theirs."""
    names = ["none", "den-hartog", "mr-passive-off", "mr-passive-on"]
    for name in MR_CONTROLLERS:
        if name in VISCOUS_COUNTERPART:
            names.append(VISCOUS_COUNTERPART[name])
        names.append(name)
    for policy, counterpart in MR_POLICIES.items():
        if (policy / MODEL_FILE).is_file():
            names += [str(counterpart)] if counterpart is not None else []
            names.append(str(policy))
        else:
            print(f"note: no committed policy at {policy}; left out")
    return list(dict.fromkeys(names))


def device_table(controllers: dict[str, Any]) -> list[dict[str, Any]]:
    """Each MR law beside its viscous counterpart: how much of the advantage survives.

    ``advantage``: the mean-RMS reduction against the best passive TMD, per cent
    (``arr_vs_best_passive``); ``survives``: the MR law's advantage over the
    viscous law's (1: all of it; negative: the MR law is worse than the passive TMD).
    """
    pairs = dict(VISCOUS_COUNTERPART)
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
    from .controllers import ZeroAction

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
            "failed": int(sum(r["failed"] for r in rows)),
            "control": (classes or {}).get(name, "semi-active"),
            "controller": info[name],
            "rows": rows,
        }
    add_optimality_gap(out)
    return out


def load_controllers(names: list[str], settings: EvalSettings) -> dict[str, Any]:
    """The controllers of ``names`` that need no tuning, loaded and checked; UsageError if not.

    Run directories are loaded (model, statistics, config) and bound to the
    evaluation's environment here, so a bad one fails before any work.
    Names that need tuned constants map to None (built by ``run_all``).
    """
    from vivenv.vector import BeamTMDVecEnv

    out: dict[str, Any] = {}
    for name in names:
        if name in REFERENCES and not plant_only(settings.condition):
            raise UsageError(f"argument --controllers: {name!r} is a reference on the true "
                             f"plant: it takes plant changes (--set) only, not noise, lag, "
                             f"ramps or turbulence ({settings.condition.describe()})")  # fmt: skip
        if name in NEEDS_TUNING or name in MR_NEEDS_TUNING:
            out[name] = None
            continue
        if name not in KNOWN and not Path(name).is_dir():
            raise UsageError(f"argument --controllers: unknown controller {name!r}: not one of "
                             f"{', '.join(KNOWN)} nor a run directory")  # fmt: skip
        try:
            c = make_controller(name)
            if isinstance(c, PolicyController):
                c.env_kwargs = {**trained_damper(name), **c.env_kwargs}
                kwargs = {**settings.env_kwargs, **c.env_kwargs}
                probe = BeamTMDVecEnv(1, max_episode_steps=settings.n_steps, **kwargs)
                try:
                    c.bind(probe)
                finally:
                    probe.close()
        except Exception as err:  # a corrupt zip raises anything from zipfile to pickle
            raise UsageError(f"argument --controllers: cannot use {name!r}: "
                             f"{type(err).__name__}: {one_line(err)}") from None  # fmt: skip
        out[name] = c
    return out


def trained_damper(run_dir: str) -> dict[str, Any]:
    """The damping range and map of the env a run was trained on (its env id's defaults).

    A policy must act on the damper it learnt: ``settings.env_kwargs`` (e.g.
    ``--damper v1``) would otherwise widen its range under it.
    """
    import gymnasium as gym

    from vivenv.envs.config import make_config

    path = Path(run_dir)
    cfg = read_config(path if (path / CONFIG_FILE).is_file() else path.parent)
    env_id = str(cfg.get("env_id") or "vivenv/BeamTMD-v0")
    registered = dict(gym.spec(env_id).kwargs) if env_id in gym.registry else {}
    env_kwargs = {**registered, **(cfg.get("env_kwargs") or {})}
    d = make_config()
    return {k: env_kwargs.get(k, getattr(d, k)) for k in ("c_min", "c_max", "damping_map")}


def expand_controllers(names: list[str]) -> list[str]:
    """``names`` with globs expanded and a folder of run directories replaced by them."""
    out: list[str] = []
    for name in names:
        if name not in KNOWN and any(ch in name for ch in "*?["):
            hits = sorted(glob.glob(name))
            if not hits:
                raise UsageError(f"argument --controllers: {name!r} matches no run directory")
            out += expand_controllers(hits)
            continue
        p = Path(name)
        if name not in KNOWN and p.is_dir() and not (p / MODEL_FILE).is_file():
            runs = sorted(str(q) for q in p.iterdir() if (q / MODEL_FILE).is_file())
            if runs:
                out += runs
                continue
        out.append(name)
    return out


def _config_key(run_dir: str) -> str:
    cfg = {k: v for k, v in read_config(run_dir).items() if k != "seed"}
    return json.dumps(cfg, sort_keys=True, default=str)


def group_runs(names: list[str]) -> dict[str, list[str]]:
    """Run directories of one configuration (configs equal but for the seed), by label.

    Only groups of two or more runs; the label is the first run's name without
    its ``_s<seed>`` suffix and with the number of seeds.
    """
    groups: dict[str, list[str]] = {}
    for name in names:
        if name in KNOWN or not (Path(name) / CONFIG_FILE).is_file():
            continue
        groups.setdefault(_config_key(name), []).append(name)
    out = {}
    for runs in groups.values():
        if len(runs) > 1:
            stem = re.sub(r"_s\d+$", "", Path(runs[0]).name)
            out[f"{stem} ({len(runs)} seeds)"] = runs
    return out


def wanted(names: list[str]) -> list[str]:
    """``names`` without repeats, after the ARR references they lack."""
    unique = list(dict.fromkeys(names))
    return [r for r in (REF_NONE, REF_BEST) if r not in unique] + unique


def run_all(
    names: list[str],
    settings: EvalSettings,
    cache: Path | None = None,
    ready: dict[str, Any] | None = None,
    retune: bool = False,
    design: EvalSettings | None = None,
    tuned: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Evaluate every controller in ``names`` (plus the two ARR references).

    ``ready``: the output of ``load_controllers`` if the caller checked them already.
    The tuned baselines are tuned on ``design`` (default: ``settings`` under the
    nominal condition) or given as ``tuned``; ``retune`` adds them tuned on
    ``settings`` itself, named ``NAME (oracle)``.
    """
    from rich.progress import Progress

    wanted_names = wanted(names)
    ready = ready if ready is not None else load_controllers(wanted_names, settings)
    needs = [n for n in wanted_names if n in NEEDS_TUNING]
    needs_mr = [n for n in wanted_names if n in MR_NEEDS_TUNING]
    design = design if design is not None else replace(settings, condition=Condition())
    if tuned is None:
        tuned = load_or_optimise(design, cache=cache) if needs else {}
        if needs_mr:  # the MR laws' constants: entries of their own (agents.tuning)
            tuned = {**tuned, **load_or_optimise(design, cache=cache, device="mr")}
    controllers = [ready[n] if ready[n] is not None else make_controller(n, tuned)
                   for n in wanted_names]  # fmt: skip
    if retune and needs:
        oracle = load_or_optimise(settings, cache=cache)
        for n in (n for n in needs if n not in REFERENCES):  # they know the plant anyway
            c = make_controller(n, oracle)
            c.name = n + ORACLE
            controllers.append(c)
    device = tuned_device()
    for c in controllers:
        params = c.env_kwargs.get("params")
        if isinstance(c, PolicyController) and params != device:
            print(f"warning: {c.name} was trained on a different system than the current "
                  f"default device; the comparison is not like for like")  # fmt: skip
    results: dict[str, list[dict[str, Any]]] = {}
    info: dict[str, Any] = {}
    with Progress() as bar:
        task = bar.add_task("evaluating", total=len(controllers) * settings.n_steps)
        for c in controllers:
            bar.update(task, description=f"{c.name:>36s}")
            results[c.name] = rollout(c, settings, lambda n: bar.advance(task, n))
            info[c.name] = c.describe()
    classes = {c.name: control_class(c) for c in controllers}
    out = {"controllers": summarise(results, info, classes), "tuned": tuned}
    if retune and needs:
        out["tuned_oracle"] = oracle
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
    """``agents.stats.summary`` per controller and per group of runs (seeds pooled)."""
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
                "RMS force", "failed"):  # fmt: skip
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
                  f"{e['mean_energy']:.3g}", f"{e['mean_force_rms']:.3g}",
                  f"{e['failed']}")  # fmt: skip
    console = Console()
    if not console.is_terminal:  # a log file: do not squeeze the table into 80 columns
        console = Console(width=160)
    console.print(t)


def parse_args(argv: list[str] | None = None) -> EvaluateArgs:
    d = EvaluateArgs()
    p = OneLineParser(prog="vivenv-evaluate", description=__doc__.split("\n")[0])
    p.add_argument("--controllers", "-c", nargs="+", default=[],
                   help=f"names ({', '.join(CLASSICAL)}) or run directories")  # fmt: skip
    p.add_argument("--speeds", type=checked(parse_speeds), default=d.speeds,
                   help="lo:hi:n or u1,u2,...")  # fmt: skip
    p.add_argument("--episodes", type=int_type(1, MAX_EPISODES), default=d.episodes,
                   help="episodes per speed")  # fmt: skip
    p.add_argument("--seed", type=int_type(0, MAX_SEED), default=d.seed,
                   help="copy i is seeded seed + i")  # fmt: skip
    p.add_argument("--warmup", type=float_type(0.0, MAX_WARMUP), default=d.warmup,
                   help="passive warm-up before control (time units)")  # fmt: skip
    p.add_argument("--n-steps", type=int_type(1, MAX_N_STEPS), default=d.n_steps,
                   help="control steps per episode")  # fmt: skip
    p.add_argument("--skip", type=int_type(0, MAX_N_STEPS), default=d.skip,
                   help="leading steps discarded")  # fmt: skip
    p.add_argument("--out", type=Path, default=d.out,
                   help="output folder (default results/main, or results/SUITE)")
    p.add_argument("--tuning-cache", type=Path, default=d.tuning_cache,
                   help="writable JSON cache of the tuned baselines (default: the user's "
                   "cache folder; $VIVENV_CACHE_DIR overrides it)")  # fmt: skip
    p.add_argument("--no-plot", dest="plot", action="store_false")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   type=checked(parse_set), help="plant change, NAME=VALUE or NAME=xFACTOR "
                   "(repeatable); the controllers keep their nominal design")  # fmt: skip
    p.add_argument("--noise", type=float_type(0.0, 1.0e3), default=d.noise,
                   help="sensor-noise std in observation units (eta_ref for eta)")  # fmt: skip
    p.add_argument("--lag", type=float_type(0.0, 1.0e3), default=d.lag,
                   help="actuator lag time constant")  # fmt: skip
    p.add_argument("--ramp", type=checked(parse_ramp), default=d.ramp, metavar="LO:HI:DURATION",
                   help="flow ramp up to HI and back to LO, DURATION time units each way")
    p.add_argument("--turbulence", type=float_type(0.0, 1.0), default=d.turbulence,
                   help="turbulence intensity (OU process, unit variance)")  # fmt: skip
    p.add_argument("--turbulence-time", type=float_type(1e-3, 1e3), default=d.turbulence_time,
                   help="correlation time of the turbulence")  # fmt: skip
    p.add_argument("--retune", action="store_true",
                   help="also tune the baselines on the evaluated condition (oracle)")
    p.add_argument("--suite", choices=SUITES, help="run a fixed suite of conditions")
    p.add_argument("--quick", action="store_true", help="with --suite: the small version")
    p.add_argument("--damper", choices=sorted(DAMPERS),
                   help="semi-active damper of the classical laws (default v0; v1 with --suite)")
    p.add_argument("--device", choices=DEVICES, default=d.device,
                   help="mr: the MR damper's laws beside their viscous counterparts")  # fmt: skip
    p.add_argument("--baseline", default=d.baseline,
                   help="controller of the probability of improvement (default best-passive)")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    args = EvaluateArgs(**vars(p.parse_args(argv)))
    if args.quick and args.suite is None:
        raise UsageError("argument --quick: only with --suite")
    if args.suite is not None:
        given = [o for o, v in (("--set", args.sets), ("--noise", args.noise),
                 ("--lag", args.lag), ("--ramp", args.ramp), ("--turbulence", args.turbulence),
                 ("--retune", args.retune)) if v]  # fmt: skip
        if given:
            raise UsageError(f"argument --suite: the suite fixes its conditions; drop "
                             f"{', '.join(given)}")  # fmt: skip
    if args.baseline not in CLASSICAL:
        raise UsageError(f"argument --baseline: must be one of {', '.join(CLASSICAL)}, "
                         f"got {args.baseline!r}")  # fmt: skip
    if args.skip >= args.n_steps:
        raise UsageError(f"argument --skip: must be < --n-steps ({args.n_steps}), got {args.skip}")
    copies = len(args.speeds) * args.episodes
    if copies > MAX_SPEEDS:
        raise UsageError(f"arguments --speeds/--episodes: {len(args.speeds)} speeds x "
                         f"{args.episodes} episodes = {copies} copies, at most {MAX_SPEEDS}")
    if args.device == "mr" and args.suite is not None:
        raise UsageError("argument --device: mr is not available with --suite")
    if args.out is None:
        name = "main" if args.suite is None else args.suite + ("-quick" if args.quick else "")
        name = "mr" if args.device == "mr" else name
        args.out = Path("results") / name
    check_writable_dir("--out", args.out)
    if args.tuning_cache is not None:
        check_cache_file(args.tuning_cache)
    return args


def check_writable_dir(option: str, path: Path) -> None:
    """UsageError unless ``path`` is (or can be created as) a writable folder; writes nothing."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"argument {option}: {str(path)!r} exists and is not a directory")
    parent = next((q for q in (path, *path.parents) if q.exists()), Path("."))
    if not parent.is_dir():
        raise UsageError(f"argument {option}: cannot create {str(path)!r}: {str(parent)!r} "
                         f"is not a directory")  # fmt: skip
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"argument {option}: {str(parent)!r} is not writable")


def check_cache_file(path: Path) -> None:
    """UsageError unless ``path`` is a readable cache file or can be created."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"argument --tuning-cache: {str(path)!r} is a directory, not a file")
    check_writable_dir("--tuning-cache", path.parent)
    if path.is_file():
        try:
            data = json.loads(path.read_text())
            if not isinstance(data, dict) or not isinstance(data.get("entries", []), list):
                raise ValueError("expected {'entries': [...]}")
        except (OSError, ValueError) as err:
            raise UsageError(f"argument --tuning-cache: {str(path)!r} is not a tuning cache "
                             f"({one_line(err)})") from None  # fmt: skip


def settings_of(args: EvaluateArgs) -> EvalSettings:
    try:
        cond = Condition(params=tuple(args.sets), noise=args.noise, lag=args.lag,
                         ramp=args.ramp, turbulence=args.turbulence,
                         turbulence_time=args.turbulence_time)  # fmt: skip
        return EvalSettings(speeds=tuple(args.speeds), episodes=args.episodes, seed=args.seed,
                            warmup=args.warmup, n_steps=args.n_steps, skip=args.skip,
                            env_kwargs=dict(DAMPERS[args.damper or "v0"]),
                            condition=cond)  # fmt: skip
    except ValueError as err:
        raise UsageError(one_line(err)) from None


def run(argv: list[str] | None = None) -> dict[str, Any]:
    """``agents.evaluate`` for programs: the report; raises instead of exiting."""
    args = parse_args(argv)
    if args.suite is not None:
        from .suite import run_suite

        return run_suite(args)
    settings = settings_of(args)
    names = expand_controllers(args.controllers) or default_controllers(device=args.device)
    ready = load_controllers(wanted(names), settings)
    if args.baseline not in ready:
        ready.update(load_controllers([args.baseline], settings))
        names = [*names, args.baseline]
    try:  # the first write, before any work: a folder that cannot be made fails now
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UsageError(f"argument --out: cannot create {str(args.out)!r}: "
                         f"{one_line(err)}") from None  # fmt: skip
    t0 = time.perf_counter()
    cache = args.tuning_cache if args.tuning_cache is not None else user_cache()
    report = run_all(names, settings, cache, ready, retune=args.retune)
    report["settings"] = settings.to_dict()
    groups = {label: [ready[r].name for r in runs] for label, runs in group_runs(names).items()}
    report["statistics"] = report_statistics(report["controllers"], groups, args.baseline,
                                             args.seed)  # fmt: skip
    if args.device == "mr":
        report["devices"] = device_table(report["controllers"])
    # The run time is printed, not saved: the same evaluation of the same code then
    # writes the same bytes, and regenerating results/main leaves git status clean.
    write_outputs(report, args.out, args.plot)
    elapsed = time.perf_counter() - t0
    print_table(report)
    print_statistics(report["statistics"])
    if report.get("devices"):
        print_device_table(report["devices"])
    print(f"wrote {args.out}/results.json, results.csv" + (", comparison.png" if args.plot else "")
          + f" in {elapsed:.0f} s")  # fmt: skip
    return report


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``vivenv-evaluate`` / ``python -m agents.evaluate``: the exit status."""
    return run_main("vivenv-evaluate", run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
