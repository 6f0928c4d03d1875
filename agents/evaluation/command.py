"""Compare absorbers over a flow-speed grid across lock-in.

Run without arguments for the main comparison (every classical controller
and the committed trained policy on the default grid, results in the
untracked ``runs/evaluate/main/``, named on the last line printed;
``--out results/main`` rewrites the committed results, only when asked)::

    python -m agents.evaluate
    python -m agents.evaluate --out results/main
    python -m agents.evaluate --controllers none best-passive runs/ppo_BeamTMD-v0_s0 \\
        --speeds 0.5:1.6:12 --episodes 2 --out runs/mine
    python -m agents.evaluate -c groundhook-hybrid-scheduled best-semi-active

A controller is a name of the table (``agents.registry``), the name of a
committed policy (a folder of ``agents/policies/``: ``best-semi-active``,
``ppo-kc``...; found from any working directory, and in an installed wheel)
or a path to a run directory; a bare name is the table's or the committed
policy's before it is a folder of the working directory (``./NAME`` for that).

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

Conditions (``agents.evaluation.conditions``, ``docs/evaluation.md``): ``--set NAME=VALUE``
or ``NAME=xFACTOR`` (repeatable) changes the plant, ``--noise STD`` (in
units of the observation: ``eta_ref`` for ``eta``), ``--lag TAU``, ``--ramp
LO:HI:DURATION`` (up and back down; the grid becomes ``LO``) and
``--turbulence I`` (``--turbulence-time T``) change the measurement, the
actuator and the flow.

Design once, evaluate anywhere (``agents.evaluation.tuning.design_settings``):
every tuned law keeps the constants of its design set (the nominal grid, the
design seeds 100000-100023, the default protocol, the nominal plant, the
evaluated damper), whatever the speeds, seeds, protocol and condition
evaluated; a scheduled law off its design grid interpolates its table and
holds its ends, as deployed. The default evaluation scores seeds 0-23, which
the design never saw. ``--retune`` adds the laws tuned on the evaluated
episodes and condition themselves, an oracle, named ``NAME (oracle)``
(``"oracle": true`` in ``results.json``). The references start from the law
tuned on the evaluated episodes (nominal plant).
``--suite robustness`` runs the fixed conditions of ``agents.evaluation.suite``
(``--quick``: a small version). ``--damper v1`` evaluates the semi-active
laws on the wide damper of ``vivenv/BeamTMDWide-v0`` (formerly registered as
``vivenv/BeamTMD-v1``, still an alias; ``c`` in [0.05, 18], log map; the
suite's); a trained policy always runs on the damper it was trained with.
``--stiffness-passive`` runs the variable-spring controllers on the
energy-feasible spring (``vivenv.envs.stiffness``), with their constants;
``--set stiffness_recovery=ETA`` (in [0, 1]) gives every controller on that
spring a store that keeps only ``ETA`` of what a softening releases (the
ideal spring has no store and is unchanged). Every variable-spring
controller reports the gross spring work in and out over the steady part
(``spring_work_in`` >= 0, ``spring_work_out`` <= 0) beside the damper's energy.

Statistics (``agents.evaluation.stats``): per controller, the interquartile mean of the
per-episode RMS divided by the best passive design's on the same episode,
its 95 % stratified-bootstrap interval (strata: the speeds) and the
probability of improvement over ``--baseline``. Several run directories of
one configuration (``-c runs/ppo_s0 runs/ppo_s1``, a glob such as
``'runs/ppo_*'``, or their parent folder) are pooled over seeds and episodes
into one entry named after them (``ppo_BeamTMD-v0 (5 seeds)``).

Every argument, the output folder, the tuning cache and each run directory
(its model loaded and checked against the evaluation's environment) are
checked before the evaluation starts; see ``agents.common.cli`` for the exit codes.
The designs come from the committed ``agents/evaluation/tuned_baselines.json``
(the default evaluation's, v0 and v1 dampers: nothing is tuned) or the user's
cache (``agents.evaluation.tuning``); ``--tuning-cache`` names another file
(e.g. under ``--out``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vivenv.validation import MAX_SPEEDS, MAX_WARMUP, parse_speeds

from .. import registry
from ..common.cli import (
    OneLineParser,
    UsageError,
    checked,
    float_type,
    int_type,
    one_line,
    run_main,
)
from .comparison import (
    DAMPERS,
    expand_controllers,
    group_runs,
    load_controllers,
    run_all,
    settings_of,
    stiffness_recovery_of,
)
from .conditions import parse_ramp, parse_set
from .lineup import REF_BEST, default_controllers, wanted
from .report import (
    device_table,
    print_device_table,
    print_statistics,
    print_table,
    report_statistics,
    write_outputs,
)
from .rollout import DEFAULT_SPEEDS, EvalSettings
from .suite import SUITES, run_suite
from .tuning import user_cache

DEVICES = ("viscous", "mr")
#: Bounds of the size inputs (the batch holds speeds x episodes copies).
MAX_EPISODES = 1000
MAX_N_STEPS = 10**6
MAX_SEED = 2**32 - 1
#: Default output root, relative to the working directory: untracked (``/runs/`` is
#: git-ignored), so the main job never rewrites committed files unless ``--out`` says so.
DEFAULT_OUT_ROOT = Path("runs") / "evaluate"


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
    """Output folder (JSON, CSV, plot); default ``runs/evaluate/main`` (git-ignored), with
    ``suite`` ``runs/evaluate/<suite>`` (``<suite>-quick``), with ``device="mr"``
    ``runs/evaluate/mr``. The committed ``results/...`` are rewritten only when named."""
    tuning_cache: Path | None = None
    """Writable JSON cache of the tuned baselines (default ``tuning.user_cache()``); the
    committed ``agents/evaluation/tuned_baselines.json`` is read first in any case."""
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
    """Also evaluate the tuned laws re-tuned on the evaluated episodes and condition
    (an oracle: rows ``NAME (oracle)``)."""
    suite: str | None = None
    """Run a fixed suite of conditions (``robustness``) instead of one condition."""
    quick: bool = False
    """With ``suite``: the small version (seconds)."""
    damper: str | None = None
    """Semi-active damper of the classical laws: v0 (default) or v1 (the suite's)."""
    device: str = "viscous"
    """``mr``: compare the MR damper's laws (``agents.control.mr``) with their viscous
    counterparts (default output ``runs/evaluate/mr``)."""
    baseline: str = REF_BEST
    """Controller the probability of improvement is measured against."""
    stiffness_passive: bool = False
    """Run the variable-spring controllers on the energy-feasible spring
    (``stiffness_passive=True``, ``vivenv.envs.stiffness``); the others have none."""
    debug: bool = False
    """Show the traceback of an error."""


def parse_args(argv: list[str] | None = None) -> EvaluateArgs:
    d = EvaluateArgs()
    p = OneLineParser(prog="vivenv-evaluate", description=__doc__.split("\n")[0])
    p.add_argument(
        "--controllers",
        "-c",
        nargs="+",
        default=[],
        help=f"names ({', '.join(registry.names())}), committed policies "
        f"({', '.join(registry.policy_names())}) or run directories",
    )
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
    p.add_argument(
        "--out",
        type=Path,
        default=d.out,
        help=f"output folder (default {DEFAULT_OUT_ROOT}/main, or .../SUITE; "
        "--out results/main rewrites the committed results)",
    )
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
    p.add_argument(
        "--ramp",
        type=checked(parse_ramp),
        default=d.ramp,
        metavar="LO:HI:DURATION",
        help="flow ramp up to HI and back to LO, DURATION time units each way",
    )
    p.add_argument("--turbulence", type=float_type(0.0, 1.0), default=d.turbulence,
                   help="turbulence intensity (OU process, unit variance)")  # fmt: skip
    p.add_argument("--turbulence-time", type=float_type(1e-3, 1e3), default=d.turbulence_time,
                   help="correlation time of the turbulence")  # fmt: skip
    p.add_argument(
        "--retune",
        action="store_true",
        help="also evaluate the laws re-tuned on the evaluated episodes and condition "
        "(an oracle, rows NAME (oracle)); without it every law keeps its design",
    )
    p.add_argument("--suite", choices=SUITES, help="run a fixed suite of conditions")
    p.add_argument("--quick", action="store_true", help="with --suite: the small version")
    p.add_argument(
        "--damper",
        choices=sorted(DAMPERS),
        help="semi-active damper of the classical laws (default v0; v1 with --suite)",
    )
    p.add_argument("--device", choices=DEVICES, default=d.device,
                   help="mr: the MR damper's laws beside their viscous counterparts")  # fmt: skip
    p.add_argument(
        "--baseline",
        default=d.baseline,
        help="controller of the probability of improvement (default best-passive)",
    )
    p.add_argument(
        "--stiffness-passive",
        action="store_true",
        help="the variable-spring controllers on the energy-feasible spring",
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    args = EvaluateArgs(**vars(p.parse_args(argv)))
    if args.quick and args.suite is None:
        raise UsageError("argument --quick: only with --suite")
    if args.suite is not None:
        given = [o for o, v in (("--set", args.sets), ("--noise", args.noise),
                 ("--lag", args.lag), ("--ramp", args.ramp), ("--turbulence", args.turbulence),
                 ("--retune", args.retune), ("--stiffness-passive", args.stiffness_passive))
                 if v]  # fmt: skip
        if given:
            raise UsageError(f"argument --suite: the suite fixes its conditions; drop "
                             f"{', '.join(given)}")  # fmt: skip
    viscous = registry.names("viscous")
    if args.baseline not in viscous:
        raise UsageError(f"argument --baseline: must be one of {', '.join(viscous)}, "
                         f"got {args.baseline!r}")  # fmt: skip
    if args.skip >= args.n_steps:
        raise UsageError(f"argument --skip: must be < --n-steps ({args.n_steps}), got {args.skip}")
    copies = len(args.speeds) * args.episodes
    if copies > MAX_SPEEDS:
        raise UsageError(
            f"arguments --speeds/--episodes: {len(args.speeds)} speeds x "
            f"{args.episodes} episodes = {copies} copies, at most {MAX_SPEEDS}"
        )
    if args.device == "mr" and args.suite is not None:
        raise UsageError("argument --device: mr is not available with --suite")
    if args.out is None:
        name = "main" if args.suite is None else args.suite + ("-quick" if args.quick else "")
        name = "mr" if args.device == "mr" else name
        args.out = DEFAULT_OUT_ROOT / name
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


def run(argv: list[str] | None = None) -> dict[str, Any]:
    """``agents.evaluate`` for programs: the report; raises instead of exiting."""
    args = parse_args(argv)
    if args.suite is not None:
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
    eta = stiffness_recovery_of(args.sets)
    report = run_all(names, settings, cache, ready, retune=args.retune,
                     stiffness_passive=args.stiffness_passive,
                     stiffness_recovery=eta)  # fmt: skip
    report["settings"] = settings.to_dict()
    if args.stiffness_passive:
        report["settings"]["stiffness_passive"] = True
    if eta != 1.0:
        report["settings"]["stiffness_recovery"] = eta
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
