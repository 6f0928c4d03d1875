"""One comparison: the controllers loaded and checked, tuned, rolled out, summarised.

``load_controllers`` checks every name before any work (a name of the
controller table, or a run directory whose model is loaded and bound to the
evaluation's environment); ``expand_controllers`` and ``group_runs`` expand
globs and folders of run directories and pool the seeds of one
configuration; ``run_all`` builds the laws with the constants of their design
set (``agents.evaluation.tuning.design_settings``), rolls every controller out on the same
episodes and returns the report (``agents.evaluation.report``). Used by the
evaluate command and by the robustness suite.
"""

from __future__ import annotations

import glob
import json
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

from vivenv.envs.config import V1_KWARGS

from .. import registry
from ..common.cli import UsageError, one_line
from ..control.policy import CONFIG_FILE, MODEL_FILE, PolicyController, read_config
from ..references.planning import plant_only
from ..registry import make_controller
from .conditions import MR_PARAMS, STIFFNESS_RECOVERY, Condition
from .lineup import wanted
from .report import control_class, summarise
from .rollout import EvalSettings, rollout
from .tuning import design_settings, load_or_optimise, overlaps_design, tuned_device

#: Semi-active dampers ``--damper`` selects: env kwargs of v0 and v1.
DAMPERS = {"v0": {}, "v1": dict(V1_KWARGS)}
ORACLE = " (oracle)"


def load_controllers(names: list[str], settings: EvalSettings) -> dict[str, Any]:
    """The controllers of ``names`` that need no tuning, loaded and checked; UsageError if not.

    Run directories are loaded (model, statistics, config) and bound to the
    evaluation's environment here, so a bad one fails before any work.
    Names that need tuned constants map to None (built by ``run_all``).
    """
    from vivenv.vector import BeamTMDVecEnv

    out: dict[str, Any] = {}
    for name in names:
        spec = registry.spec(name) if registry.known(name) else None
        if spec is not None and spec.reference and not plant_only(settings.condition):
            raise UsageError(f"argument --controllers: {name!r} is a reference on the true "
                             f"plant: it takes plant changes (--set) only, not noise, lag, "
                             f"ramps or turbulence ({settings.condition.describe()})")  # fmt: skip
        if spec is not None and spec.needs_tuning:
            out[name] = None
            continue
        if spec is None and not Path(name).is_dir():
            raise UsageError(f"argument --controllers: {registry.unknown_message(name)}")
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
    """``names`` with committed policies' names replaced by their folders, globs expanded and
    a folder of run directories replaced by them."""
    out: list[str] = []
    for name in names:
        committed = registry.committed_policy(name)
        if committed is not None:  # a committed policy by name: its folder, as the default lists it
            out.append(str(committed))
            continue
        if not registry.known(name) and any(ch in name for ch in "*?["):
            hits = sorted(glob.glob(name))
            if not hits:
                raise UsageError(f"argument --controllers: {name!r} matches no run directory")
            out += expand_controllers(hits)
            continue
        p = Path(name)
        if not registry.known(name) and p.is_dir() and not (p / MODEL_FILE).is_file():
            runs = sorted(str(q) for q in p.iterdir() if (q / MODEL_FILE).is_file())
            if runs:
                out += runs
                continue
        out.append(name)
    return out


def _config_key(run_dir: str) -> str:
    """The run's config without its seed: the top-level ``seed`` and a section's copy of it
    (``imitation.seed`` of ``python -m agents.imitate`` runs)."""
    cfg = read_config(run_dir)
    seed = cfg.get("seed")
    out = {}
    for k, v in cfg.items():
        if k == "seed":
            continue
        if isinstance(v, dict) and "seed" in v and v["seed"] == seed:
            v = {kk: vv for kk, vv in v.items() if kk != "seed"}
        out[k] = v
    return json.dumps(out, sort_keys=True, default=str)


def group_runs(names: list[str]) -> dict[str, list[str]]:
    """Run directories of one configuration (configs equal but for the seed), by label.

    Only groups of two or more runs; the label is the first run's name without
    its ``_s<seed>`` suffix and with the number of seeds.
    """
    groups: dict[str, list[str]] = {}
    for name in names:
        if registry.known(name) or not (Path(name) / CONFIG_FILE).is_file():
            continue
        groups.setdefault(_config_key(name), []).append(name)
    out = {}
    for runs in groups.values():
        if len(runs) > 1:
            stem = re.sub(r"_s\d+$", "", Path(runs[0]).name)
            out[f"{stem} ({len(runs)} seeds)"] = runs
    return out


def run_all(
    names: list[str],
    settings: EvalSettings,
    cache: Path | None = None,
    ready: dict[str, Any] | None = None,
    retune: bool = False,
    design: EvalSettings | None = None,
    tuned: dict[str, Any] | None = None,
    stiffness_passive: bool = False,
    stiffness_recovery: float = 1.0,
) -> dict[str, Any]:
    """Evaluate every controller in ``names`` (plus the two ARR references).

    ``stiffness_passive``: every variable-spring controller (``control_class``
    "semi-active-kc") runs on the energy-feasible spring, with the constants
    (or weights) it has; the laws made for it run on it anyway.
    ``stiffness_recovery``: every controller on the energy-feasible spring
    keeps only this share of a softening's energy (``vivenv.envs.stiffness``;
    1: the lossless store), with the design it has; the ideal spring has no
    store and is unchanged.

    ``ready``: the output of ``load_controllers`` if the caller checked them already.
    The tuned laws are designed on ``design`` (default: the design set of
    ``settings``, ``agents.evaluation.tuning.design_settings``: whatever
    ``settings`` evaluates, the same constants) or given as ``tuned``;
    ``retune`` adds them tuned on ``settings`` itself, the evaluated episodes
    and condition, named ``NAME (oracle)`` (``"oracle": true`` in their entry).
    The references (true model and state) start from the warm-start law tuned
    on the evaluated episodes under the nominal condition (``tuned_references``
    in the report): they are oracles anyway, and their cached histories are
    keyed on it.
    """
    from rich.progress import Progress

    wanted_names = wanted(names)
    ready = ready if ready is not None else load_controllers(wanted_names, settings)
    table = [registry.spec(n) for n in wanted_names if registry.known(n)]
    needs = [s.name for s in table if s.needs_tuning and s.device == "viscous"]
    needs_mr = [s.name for s in table if s.needs_tuning and s.device == "mr"]
    design = design if design is not None else design_settings(settings)
    laws = [n for n in needs if not registry.spec(n).reference]
    if overlaps_design(settings) and (laws or needs_mr):
        print(
            f"warning: the evaluated seeds ({settings.seed}...) overlap the design's "
            f"({design.seed}...): the tuned laws are scored on episodes they were designed on"
        )
    if tuned is None:  # the viscous laws know no MR damper: their key is the published one's
        tuned = load_or_optimise(replace(design, mr_params=None), cache=cache) if laws else {}
        if needs_mr:  # the MR laws' constants: entries of their own (agents.evaluation.tuning)
            tuned = {**tuned, **load_or_optimise(design, cache=cache, device="mr")}
    refs = [n for n in needs if registry.spec(n).reference]
    # The references' warm start: the law tuned on the evaluated episodes (nominal plant).
    ref_tuned = (load_or_optimise(replace(settings, condition=Condition(), mr_params=None),
                                  cache=cache) if refs else {})  # fmt: skip
    controllers = [ready[n] if ready[n] is not None
                   else make_controller(n, ref_tuned if n in refs else tuned)
                   for n in wanted_names]  # fmt: skip
    if retune and laws:
        oracle = load_or_optimise(settings, cache=cache)
        for n in laws:  # the references know the plant already
            c = make_controller(n, oracle)
            c.name = n + ORACLE
            controllers.append(c)
    if stiffness_passive:
        for c in (c for c in controllers if control_class(c) == "semi-active-kc"):
            c.env_kwargs = {**c.env_kwargs, "stiffness_passive": True}
    if stiffness_recovery != 1.0:
        for c in (c for c in controllers if c.env_kwargs.get("stiffness_passive")):
            c.env_kwargs = {**c.env_kwargs, STIFFNESS_RECOVERY: stiffness_recovery}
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
    out = {"controllers": summarise(results, info, classes), "design": design.to_dict(),
           "tuned": tuned}  # fmt: skip
    for name, entry in out["controllers"].items():
        if name.endswith(ORACLE):  # tuned on the episodes it is scored on
            entry["oracle"] = True
    if refs:
        warm = {registry.spec(n).tuned_name for n in refs}
        out["tuned_references"] = {n: ref_tuned[n] for n in sorted(warm)}
    if retune and laws:
        out["tuned_oracle"] = oracle
    return out


def stiffness_recovery_of(sets: Any) -> float:
    """The ``--set stiffness_recovery=ETA`` of the command's ``sets`` (1 if absent); UsageError."""
    given = [v for n, _, v in sets if n == STIFFNESS_RECOVERY]
    if len(given) > 1:
        raise UsageError(f"argument --set: {STIFFNESS_RECOVERY} given {len(given)} times")
    return float(given[0]) if given else 1.0


def settings_of(args: Any) -> EvalSettings:
    """The evaluation settings of the command's arguments (``EvaluateArgs``); UsageError."""
    damper = [v for n, _, v in args.sets if n == MR_PARAMS]
    plant = tuple(s for s in args.sets if s[0] not in (MR_PARAMS, STIFFNESS_RECOVERY))
    stiffness_recovery_of(args.sets)  # given twice: fails here
    if damper and getattr(args, "device", "viscous") != "mr":
        raise UsageError(f"argument --set: {MR_PARAMS} needs --device mr")
    if len(damper) > 1:
        raise UsageError(f"argument --set: {MR_PARAMS} given {len(damper)} times")
    try:
        if damper:  # a bad file fails here, in one line, before any work
            from vivenv.physics.mr_params import resolve_params

            resolve_params(damper[0])
        cond = Condition(params=plant, noise=args.noise, lag=args.lag,
                         ramp=args.ramp, turbulence=args.turbulence,
                         turbulence_time=args.turbulence_time)  # fmt: skip
        return EvalSettings(speeds=tuple(args.speeds), episodes=args.episodes, seed=args.seed,
                            warmup=args.warmup, n_steps=args.n_steps, skip=args.skip,
                            env_kwargs=dict(DAMPERS[args.damper or "v0"]),
                            condition=cond, mr_params=damper[0] if damper else None)  # fmt: skip
    except ValueError as err:
        raise UsageError(one_line(err)) from None
