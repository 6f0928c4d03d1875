"""Trials of ``agents.train`` configurations on Ray Tune: several seeds, or a search.

Examples
--------
::

    python -m agents.tune --seeds 0 1 2 --total-timesteps 200000
    python -m agents.tune --search --n-trials 20 --total-timesteps 200000 \\
        --space learning_rate=loguniform:1e-4:1e-3 n_steps=choice:256,512
    python -m agents.tune --address auto --search --space-file space.yaml   # on a cluster

Every trial is one ``agents.train`` run (``resolve`` + ``train``) and writes
the standard run directory under ``<out>/runs/``; ``<out>/summary.csv``
(printed too) lists per trial its values, seed, score and status, and
``<out>/best_config.yaml`` is the resolved config of the best trial (train it
again with ``python -m agents.train --from-run <out>/runs/<best>``, or its
seeds with ``python -m agents.tune --from-run ... --seeds 0 1 2``).

Objective. ``score`` is the evaluation's mean RMS of ``eta(1/2)``
(``agents.evaluation.rollout.mean_rms``, lower is better; inf if an episode failed) of
the trained policy on a small grid (``--eval-speeds``, ``--eval-episodes``,
``--eval-steps``, ``--eval-warmup``; the last 60 % of the steps are
measured), the same for every trial. Not the training reward: the reward is
an interval-wise proxy that weights the speeds differently. Each checkpoint
(every ``--report-every`` timesteps) is scored the same way while training
goes on; with ``--search`` the ASHA scheduler compares trials on these
intermediate scores and stops the poor ones early (status ``pruned``), and
Optuna (TPE) proposes the next values from the final scores.

Space. ``KEY=KIND:ARGS`` with KIND ``uniform:LO:HI``, ``loguniform:LO:HI``,
``int:LO:HI`` (inclusive), ``logint:LO:HI`` or ``choice:V1,V2,...`` (YAML
values; a comma inside brackets stays in its value). KEY is an algorithm
argument (``learning_rate``, ``hyperparams.gamma``) or a dotted config key
(``policy_kwargs.net_arch``, ``env_kwargs.warmup``). ``--space-file`` is a
YAML mapping of KEY to such a string, or to a list (a choice).

Cluster. Without ``--address`` a local Ray instance uses ``--num-cpus``
(default: every core); ``--address auto | HOST:PORT`` joins a running
cluster. Each trial reserves ``--cpus-per-trial`` CPUs. Ray's trial logs go
to ``<out>/ray``. Exit status: 0 success, 1 a failure (a trial failed, Ray
could not start), 2 a usage error (nothing started). See ``docs/cluster.md``.
"""

from __future__ import annotations

import argparse
import csv
import logging
import math
import re
import signal
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..control import algorithms
from ..evaluation.rollout import EvalSettings
from ..training.command import DEFAULT_RUN_ROOT, TrainArgs, resolve
from .plan import Plan
from .space import KINDS, Dim, UsageError, parse_dim, parse_space, yaml_text
from .trial import score_policy

__all__ = ["KINDS", "Dim", "Plan", "TuneArgs", "UsageError", "main", "make_plan", "parse_dim",
           "parse_space", "score_policy"]  # fmt: skip

#: Seed of the evaluation episodes: the same for every trial (common random numbers).
EVAL_SEED = 1000
#: Share of the evaluation steps discarded as the controller's transient.
EVAL_SKIP = 0.4
SUMMARY_FILE, BEST_FILE = "summary.csv", "best_config.yaml"


@dataclass
class TuneArgs:
    """Command-line arguments of ``agents.tune``."""

    algo: str | None = None
    """SB3 algorithm (default ppo). Not with ``from_run``."""
    env_id: str | None = None
    """Hyperparameter entry of the YAML file (default ``vivenv/BeamTMD-v0``)."""
    config_dir: Path | None = None
    """Folder of the per-algorithm YAML files (default ``agents/configs``)."""
    from_run: Path | None = None
    """Start every trial from the resolved config of this run directory."""
    seeds: list[int] = field(default_factory=lambda: [0])
    """Training seeds: one trial each (several only without ``search``)."""
    search: bool = False
    """Optuna search over ``space`` with ASHA pruning, ``n_trials`` trials."""
    space: list[str] = field(default_factory=list)
    """Search dimensions ``KEY=KIND:ARGS``."""
    space_file: Path | None = None
    """YAML mapping of search dimensions."""
    n_trials: int = 8
    """Trials of the search."""
    total_timesteps: int | None = None
    """Training budget per trial (default the config's)."""
    n_envs: int | None = None
    """Parallel env copies per trial (default the config's)."""
    hyperparams: list[str] = field(default_factory=list)
    """Fixed algorithm overrides ``key=value`` for every trial."""
    settings: list[str] = field(default_factory=list)
    """Fixed config overrides ``dotted.key=value`` for every trial."""
    report_every: int | None = None
    """Timesteps between scored checkpoints (default a quarter of the budget)."""
    eval_speeds: tuple[float, ...] = (0.6, 0.9, 1.2, 1.5)
    """Flow speeds of the score's evaluation."""
    eval_episodes: int = 1
    """Episodes per speed of the score's evaluation."""
    eval_steps: int = 400
    """Control steps per evaluation episode (the last 60 % measured)."""
    eval_warmup: float = 10.0
    """Passive warm-up before each evaluation episode (time units)."""
    out: Path | None = None
    """Output folder (default ``runs/tune/<algo>-<seeds|search>-<time>``)."""
    address: str | None = None
    """Ray cluster to join: ``auto`` or ``HOST:PORT`` (default: a local instance)."""
    num_cpus: int | None = None
    """CPUs of the local instance (default every core); not with ``address``."""
    cpus_per_trial: float = 1.0
    """CPUs each trial reserves."""
    max_concurrent: int | None = None
    """Trials running at once (default as many as the CPUs allow)."""


def _route(key: str, cfg: dict[str, Any]) -> tuple[str, str]:
    """(``"p"`` or ``"s"``, key): an algorithm argument, or a config key."""
    if key.startswith("hyperparams."):
        return "p", key.removeprefix("hyperparams.")
    if key in (cfg.get("hyperparams") or {}):
        return "p", key
    if "." in key or key in cfg:
        if key.split(".")[0] in ("algo", "env_id", "seed", "env_spec"):
            raise UsageError(f"space key {key!r} cannot be searched")
        return "s", key
    import inspect

    if key in inspect.signature(algorithms.get(cfg["algo"]).load_class().__init__).parameters:
        return "p", key
    raise UsageError(f"space key {key!r} is neither an argument of {cfg['algo']} "
                     f"nor a key of the config")  # fmt: skip


_ADDRESS = re.compile(r"^(auto|ray://\S+|[\w.\-]+:\d{1,5})$")


def make_plan(args: TuneArgs) -> Plan:
    """Check every option and resolve one sample config; raises ``UsageError``."""
    if not args.seeds or len(set(args.seeds)) != len(args.seeds):
        raise UsageError(f"--seeds must be distinct integers, got {args.seeds}")
    dims = parse_space(args.space, args.space_file)
    if args.search and not dims:
        raise UsageError("--search needs a space (--space KEY=KIND:ARGS or --space-file)")
    if dims and not args.search:
        raise UsageError("--space / --space-file need --search (or drop them for a seed run)")
    if args.search and len(args.seeds) > 1:
        raise UsageError(
            "--search trains one seed per trial; give one --seeds value, then "
            "train the best config's seeds (--from-run RUN --seeds ...)"
        )
    for name in ("n_trials", "eval_episodes", "eval_steps"):
        if getattr(args, name) < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1")
    for name in ("total_timesteps", "report_every", "num_cpus", "max_concurrent", "n_envs"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise UsageError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    if not args.cpus_per_trial > 0:
        raise UsageError(f"--cpus-per-trial must be > 0, got {args.cpus_per_trial}")
    if args.address is not None and not _ADDRESS.match(args.address):
        raise UsageError(f"--address must be 'auto' or HOST:PORT, got {args.address!r}")
    if args.address is not None and args.num_cpus is not None:
        raise UsageError("--num-cpus sizes a local Ray instance; drop it with --address")
    out = args.out or default_out(args)
    if out.exists() and any(out.iterdir()):
        raise UsageError(f"--out {str(out)!r} exists and is not empty")
    # Absolute: Ray's workers run in their own folders, where a relative path misses.
    config_dir, from_run = (None if p is None else Path(p).resolve()
                            for p in (args.config_dir, args.from_run))  # fmt: skip
    base = TrainArgs(algo=args.algo, env_id=args.env_id, config_dir=config_dir,
                     from_run=from_run, total_timesteps=args.total_timesteps,
                     n_envs=args.n_envs, hyperparams=list(args.hyperparams),
                     settings=list(args.settings))  # fmt: skip
    try:
        evaluation = EvalSettings(speeds=tuple(args.eval_speeds), episodes=args.eval_episodes,
                                  seed=EVAL_SEED, warmup=args.eval_warmup,
                                  n_steps=args.eval_steps,
                                  skip=int(EVAL_SKIP * args.eval_steps))  # fmt: skip
        cfg = resolve(replace(base, seed=args.seeds[0]))
        routes = {k: _route(k, cfg) for k in dims}
        dims = {k: replace(d, key=routes[k][1]) for k, d in dims.items()}
        plan = Plan(base, dims, {k: r[0] for k, r in routes.items()}, args.seeds[0],
                    args.report_every or max(int(cfg["total_timesteps"]) // 4, 1), evaluation,
                    out.resolve() / "runs")  # fmt: skip
        resolve(plan.train_args(args.seeds[0], {k: d.example() for k, d in dims.items()}, "x"))
    except UsageError:
        raise
    except (ValueError, TypeError, OSError) as exc:  # bad config, override or value
        raise UsageError(str(exc)) from None
    return plan


def default_out(args: TuneArgs) -> Path:
    mode = "search" if args.search else "seeds"
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return DEFAULT_RUN_ROOT / "tune" / f"{args.algo or 'run'}-{mode}-{stamp}"


# ------------------------------------------------------------------ the driver
def _progress_callback(n_trials: int) -> Any:
    from ray import tune

    class Progress(tune.Callback):
        """One line per scored checkpoint and per finished trial."""

        def __init__(self) -> None:
            self.done = 0

        def on_trial_result(self, iteration, trials, trial, result, **info) -> None:
            if not result.get("final"):
                print(f"  {trial.trial_id} seed {result['seed']}: {result['timesteps']} steps, "
                      f"score {result['score']:.5f}", flush=True)  # fmt: skip

        def on_trial_complete(self, iteration, trials, trial, **info) -> None:
            self.done += 1
            last = trial.last_result or {}
            state = "done" if last.get("final") else "pruned"
            print(f"[{self.done}/{n_trials}] {trial.trial_id} {state}: "
                  f"score {last.get('score', float('nan')):.5f}", flush=True)  # fmt: skip

        def on_trial_error(self, iteration, trials, trial, **info) -> None:
            self.done += 1
            print(f"[{self.done}/{n_trials}] {trial.trial_id} failed; traceback in "
                  f"{Path(trial.path) / 'error.txt'}", flush=True)  # fmt: skip

    return Progress()


def run_tune(plan: Plan, args: TuneArgs, out: Path) -> list[dict[str, Any]]:
    """Run the trials on Ray (already initialised); one summary row per trial."""
    from ray import tune

    search = bool(plan.dims)
    n = args.n_trials if search else len(args.seeds)
    space = {k: d.sampler() for k, d in plan.dims.items()} if search else {
        "seed": tune.grid_search(list(args.seeds))}  # fmt: skip
    kw: dict[str, Any] = {}
    if search:
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.optuna import OptunaSearch

        total = int(resolve(replace(plan.base, seed=plan.seed))["total_timesteps"])
        kw["search_alg"] = OptunaSearch(seed=plan.seed)
        kw["scheduler"] = ASHAScheduler(time_attr="timesteps", max_t=total,
                                        grace_period=min(plan.report_every, total),
                                        reduction_factor=2)  # fmt: skip
    from .trial import run_trial

    trainable = tune.with_resources(tune.with_parameters(run_trial, plan=plan),
                                    {"cpu": args.cpus_per_trial})  # fmt: skip
    tuner = tune.Tuner(
        trainable,
        param_space=space,
        tune_config=tune.TuneConfig(metric="score", mode="min", num_samples=n if search else 1,
                                    max_concurrent_trials=args.max_concurrent,
                                    reuse_actors=False, **kw),
        run_config=tune.RunConfig(name="ray", storage_path=str(out.resolve()), verbose=0,
                                  callbacks=[_progress_callback(n)]),
    )  # fmt: skip
    # A failed trial is one line here and one in the summary, not Ray's traceback.
    tune_log = logging.getLogger("ray.tune")
    level = tune_log.level
    tune_log.setLevel(logging.CRITICAL)
    # Tune installs its own SIGINT/SIGTERM handlers and leaves them behind:
    # put the caller's back (a later agents.train in this process relies on them).
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        results = tuner.fit()
    finally:
        tune_log.setLevel(level)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    return result_rows(results, plan)


def result_rows(results: Any, plan: Plan) -> list[dict[str, Any]]:
    """One row per trial of a Tune ``ResultGrid`` (best first); a trial an interrupt kept
    from starting is ``not started``, not an error."""
    rows = []
    for r in results:
        m = r.metrics or {}
        config = r.config or {}  # None for a trial an interrupt (Ctrl-C) kept from starting
        status = (
            "failed"
            if r.error
            else ("ok" if m.get("final") else "pruned" if config else "not started")
        )
        row = {"trial": m.get("trial_id", ""), "status": status,
               "seed": m.get("seed", config.get("seed", plan.seed)),
               **{k: plan.dims[k].decode(config[k]) if k in config else "" for k in plan.dims},
               "score": m.get("score", math.nan), "timesteps": m.get("timesteps", 0),
               "train_s": round(m.get("train_s", math.nan), 1),
               "cpu_s": round(m.get("cpu_s", math.nan), 1),
               "node_id": m.get("node_id", ""), "run_dir": m.get("run_dir", ""),
               "error": str(r.error).strip().splitlines()[-1] if r.error else ""}  # fmt: skip
        rows.append(row)
    order = {"ok": 0, "pruned": 1, "failed": 2, "not started": 3}

    def rank(r: dict[str, Any]) -> tuple[int, float]:
        return order[r["status"]], r["score"] if math.isfinite(r["score"]) else math.inf

    return sorted(rows, key=rank)


def write_summary(rows: list[dict[str, Any]], out: Path) -> Path | None:
    """``summary.csv`` and, if a trial finished, ``best_config.yaml``; returns the best run."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / SUMMARY_FILE, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows({k: yaml_text(v) if isinstance(v, list) else v for k, v in r.items()}
                    for r in rows)  # fmt: skip
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return None
    best = Path(ok[0]["run_dir"])
    (out / BEST_FILE).write_text(f"# best trial {ok[0]['trial']}, score {ok[0]['score']:.6g} "
                                 f"(run directory {best})\n"
                                 + (best / "config.yaml").read_text())  # fmt: skip
    return best


def print_summary(rows: list[dict[str, Any]], keys: list[str]) -> None:
    head = ["trial", "seed", *keys, "score", "status"]
    table = [[str(r[k]) if not isinstance(r[k], float) else f"{r[k]:.6g}" for k in head]
             for r in rows]  # fmt: skip
    widths = [max(len(h), *(len(t[i]) for t in table)) for i, h in enumerate(head)]
    for line in [head, *table]:
        print("  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)))
    ok = [r["score"] for r in rows if r["status"] == "ok"]
    if len(ok) > 1:
        import numpy as np

        print(f"score over {len(ok)} finished trials: mean {np.mean(ok):.5f}, "
              f"std {np.std(ok, ddof=1):.5f}, best {min(ok):.5f}")  # fmt: skip


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        raise UsageError(message)


def parse_args(argv: list[str] | None = None) -> TuneArgs:
    d = TuneArgs()
    p = _Parser(prog="python -m agents.tune", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=algorithms.names(), help="default ppo")
    p.add_argument("--env-id")
    p.add_argument("--config-dir", type=Path)
    p.add_argument("--from-run", type=Path, help="start from the config of this run directory")
    p.add_argument("--seeds", type=int, nargs="+", default=d.seeds)
    p.add_argument("--search", action="store_true", help="Optuna search with ASHA pruning")
    p.add_argument("--space", nargs="+", default=[], metavar="KEY=KIND:ARGS")
    p.add_argument("--space-file", type=Path)
    p.add_argument("--n-trials", type=int, default=d.n_trials)
    p.add_argument("--total-timesteps", type=int)
    p.add_argument("--n-envs", type=int)
    p.add_argument("-p", "--hyperparams", nargs="+", default=[], metavar="KEY=VALUE")
    p.add_argument("-s", "--set", dest="settings", nargs="+", default=[],
                   metavar="DOTTED.KEY=VALUE")  # fmt: skip
    p.add_argument("--report-every", type=int, help="timesteps between scored checkpoints")
    p.add_argument("--eval-speeds", type=_speeds, default=d.eval_speeds, help="lo:hi:n or list")
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes)
    p.add_argument("--eval-steps", type=int, default=d.eval_steps)
    p.add_argument("--eval-warmup", type=float, default=d.eval_warmup)
    p.add_argument("--out", type=Path)
    p.add_argument("--address", help="auto or HOST:PORT of a running Ray cluster")
    p.add_argument("--num-cpus", type=int, help="CPUs of a local Ray instance")
    p.add_argument("--cpus-per-trial", type=float, default=d.cpus_per_trial)
    p.add_argument("--max-concurrent", type=int)
    return TuneArgs(**vars(p.parse_args(argv)))


def _speeds(text: str) -> tuple[float, ...]:
    from vivenv.validation import parse_speeds

    return tuple(parse_speeds(text))


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m agents.tune``; returns the exit status."""
    try:
        args = parse_args(sys.argv[1:] if argv is None else list(argv))
        plan = make_plan(args)
    except UsageError as exc:
        print(f"agents.tune: error: {exc}", file=sys.stderr)
        return 2
    out = plan.run_root.parent
    try:
        import ray

        from vivenv.raytasks import ray_init
    except ImportError as exc:
        print(f"agents.tune: error: {exc} (install the cluster extra: "
              f"pip install -e '.[cluster]')", file=sys.stderr)  # fmt: skip
        return 1
    t0 = time.perf_counter()
    try:
        # The workers' output (SB3's evaluation lines, tracebacks) stays in Ray's logs;
        # a failed trial's traceback is in <out>/ray/<trial>/error.txt.
        ray_init(args.address, num_cpus=args.num_cpus, log_to_driver=False)
        print(f"Ray: {ray.cluster_resources().get('CPU', 0):g} CPUs on "
              f"{len([n for n in ray.nodes() if n['Alive']])} node(s); writing {out}")  # fmt: skip
        rows = run_tune(plan, args, out)
    except Exception as exc:  # noqa: BLE001 - Ray's failures, reported in one line
        print(f"agents.tune: failed: {type(exc).__name__}: {str(exc).strip().splitlines()[0]}",
              file=sys.stderr)  # fmt: skip
        return 1
    finally:
        if args.address is None:
            ray.shutdown()
    best = write_summary(rows, out)
    print_summary(rows, list(plan.dims))
    print(f"wrote {out / SUMMARY_FILE}" + (f", {out / BEST_FILE} (best: {best})" if best else "")
          + f" in {time.perf_counter() - t0:.0f} s")  # fmt: skip
    failed = [r for r in rows if r["status"] == "failed"]
    if failed or best is None:
        reason = failed[0]["error"] if failed else "no trial finished"
        print(f"agents.tune: failed: {len(failed)} of {len(rows)} trials failed: {reason}",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
