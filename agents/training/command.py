"""Train an SB3 agent on ``vivenv/BeamTMD-v0`` with randomised flow speed.

Examples
--------
::

    python -m agents.train --algo ppo --seed 0
    python -m agents.train --algo sac --total-timesteps 50000 -p learning_rate=1e-3
    python -m agents.train --from-run agents/policies/ppo-semi-active   # reproduce a run
    python -m agents.train --from-run agents/policies/ppo-semi-active --seed 1  # vary it
    python -m agents.train --algo ppo --seeds 0 1 2 3 4   # five seeds, one run dir each

Hyperparameters live in ``agents/configs/<algo>.yaml``, keyed by environment
id with a ``default`` entry (the env entry is merged over it). Every run
directory receives the model, the VecNormalize statistics, the resolved
config, the command that reproduces it (from the repository root), the seed
and the software versions (see ``agents.control.policy``). An existing non-empty run
directory is refused unless ``--force``.

``--from-run`` starts from the resolved config of a run; ``--seed``,
``--total-timesteps``, ``--n-envs``, ``-p`` and ``-s`` apply on top of it
(the new ``command.txt`` records them), while ``--algo``, ``--env-id``,
``--config-dir`` and ``-s device=...`` are refused: the run fixes them.

Faults. Every argument, the YAML files and the config they resolve to are
checked, and the environments and the model are built, before the run
directory is written (``agents.common.cli`` lists the exit codes). Training saves a
checkpoint every ``checkpoint_freq`` timesteps (config entry, or
``--checkpoint-freq``; 0: only on a signal) and on SIGINT/SIGTERM, then
exits 130/143 naming the command that continues it::

    python -m agents.train --resume runs/ppo_BeamTMD-v0_s0

``--resume`` continues from the last checkpoint (``agents.training.checkpoint``) to
the configured total; a run killed outright loses at most one checkpoint
interval. ``--force`` moves an existing run directory aside (to
``<run>.old<k>``, printed) instead of deleting anything.
"""

from __future__ import annotations

import copy
import dataclasses
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from vivenv import SystemParams
from vivenv.physics.tmd import tuned_device

from ..common.cli import OneLineParser, UsageError, int_type, one_line, run_main
from ..control import algorithms
from ..control.policy import ENV_SPEC_KEY, MODEL_FILE, env_spec_from_config, read_config
from ..control.residual import RESIDUAL_KEY, resolve_entry
from . import checkpoint as ckpt
from .checks import MAX_N_ENVS, MAX_SEED, MAX_TOTAL_TIMESTEPS, check_config
from .rundir import check_run_dir, prepare_run_dir, repo_path, repo_relative, write_run_files
from .session import REWARDS, Session, algo_kwargs, make_vec_env  # noqa: F401  (public names)

CONFIG_DIR = Path(__file__).parents[1] / "configs"
DEFAULT_ALGO = "ppo"
DEFAULT_ENV_ID = "vivenv/BeamTMD-v0"
DEFAULT_RUN_ROOT = Path("runs")
DEVICES = {"den-hartog": tuned_device, "seed": lambda: SystemParams()}
#: A decimal number as YAML 1.2 writes it (``1e-3``, ``.5``, ``-2E+4``).
_FLOAT = re.compile(r"[-+]?(\.\d+|\d+(\.\d*)?)([eE][-+]?\d+)?")
#: Config keys with an option of their own (``-s key=...`` would be overwritten).
OWN_OPTIONS = {"algo": "--algo", "env_id": "--env-id", "seed": "--seed"}


@dataclass
class TrainArgs:
    """Command-line arguments of ``agents.train``."""

    algo: str | None = None
    """Algorithm name (``agents.control.algorithms``; default ppo). Not with ``from_run``."""
    env_id: str | None = None
    """Key of the hyperparameter entry in the YAML file (default ``DEFAULT_ENV_ID``).
    Not with ``from_run``."""
    seed: int | None = None
    """Seeds numpy, torch, the environments and the run name (default 0, or the
    seed of ``from_run``)."""
    seeds: list[int] | None = None
    """Train one run per seed, one after the other (run directories named by seed;
    ``agents.evaluate -c`` pools them). Not with ``seed``."""
    total_timesteps: int | None = None
    """Overrides the config's total_timesteps."""
    n_envs: int | None = None
    """Overrides the config's number of parallel copies."""
    hyperparams: list[str] = field(default_factory=list)
    """Overrides ``key=value`` of the algorithm's arguments (YAML values)."""
    settings: list[str] = field(default_factory=list)
    """Overrides ``dotted.key=value`` of the config itself (e.g. ``reward=amplitude``,
    ``env_kwargs.warmup=5``)."""
    config_dir: Path | None = None
    """Folder of the per-algorithm YAML files (default ``agents/configs``). Not with
    ``from_run``."""
    run_root: Path = DEFAULT_RUN_ROOT
    """Parent folder of run directories."""
    run_name: str | None = None
    """Run directory name (default ``<algo>_<env>_s<seed>``, or ``<run>_rerun``)."""
    from_run: Path | None = None
    """Start from the resolved config of this run directory (overrides apply on top)."""
    progress_bar: bool = True
    """Show a progress bar."""
    force: bool = False
    """Move an existing non-empty run directory aside (``<run>.old<k>``) and start afresh."""
    checkpoint_freq: int | None = None
    """Overrides the config's checkpoint interval (timesteps; 0: only on SIGINT/SIGTERM)."""
    resume: Path | None = None
    """Continue this run directory from its last checkpoint (no other options)."""
    debug: bool = False
    """Show the traceback of an error."""


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` merged into a copy of ``base`` (nested dicts merged, others replaced)."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_config(algo: str, env_id: str, config_dir: Path | str = CONFIG_DIR) -> dict[str, Any]:
    """The ``default`` entry of ``<algo>.yaml`` with the ``env_id`` entry merged over it."""
    path = Path(config_dir) / f"{algo}.yaml"
    if not path.is_file():
        raise ValueError(f"no hyperparameter file for algo {algo!r}: {path} does not exist")
    table = read_yaml(path) or {}
    if not isinstance(table, dict) or not isinstance(table.get("default"), dict):
        raise ValueError(f"{path} has no 'default' mapping")
    entry = table.get(env_id) or {}
    if not isinstance(entry, dict):
        raise ValueError(f"{path}: the entry {env_id!r} must be a mapping, got {entry!r}")
    return deep_merge(table["default"], entry)


def read_yaml(path: Path) -> Any:
    """The YAML document in ``path``; ValueError (one line, with the position) if malformed."""
    try:
        return yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(err, "problem", None) or one_line(err)
        raise ValueError(f"{path} is not valid YAML{where}: {problem}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"cannot read {path}: {one_line(err)}") from None


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["a=1", "b=[64, 64]"]`` -> ``{"a": 1, "b": [64, 64]}`` (values parsed as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"hyperparameter override must be key=value, got {item!r}")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ValueError(f"override {item!r}: the value is not valid YAML") from None
        out[key.strip()] = _numbers(parsed)
    return out


def _numbers(value: Any) -> Any:
    """YAML 1.1 reads ``1e-3`` (no dot) as a string; on the command line it means a number."""
    if isinstance(value, str) and _FLOAT.fullmatch(value.strip()):
        return float(value)
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    if isinstance(value, dict):
        return {k: _numbers(v) for k, v in value.items()}
    return value


def resolve(args: TrainArgs) -> dict[str, Any]:
    """The complete, self-contained configuration of a run.

    Raises ValueError for options that would be ignored: ``-s`` of a key
    with its own option, and with ``from_run`` the ones the run fixes; and
    (``UsageError``, a ValueError) for a config ``agents.training.checks.check_config``
    rejects.
    """
    settings = parse_overrides(args.settings)
    for key, option in OWN_OPTIONS.items():
        if key in settings:
            raise ValueError(f"set {key!r} with {option}, not with -s {key}=...")
    cfg = _from_run(args, settings) if args.from_run is not None else _fresh(args, settings)
    check_config(cfg)
    try:
        cfg[ENV_SPEC_KEY] = env_spec_from_config({**cfg, ENV_SPEC_KEY: None})
    except (TypeError, ValueError) as err:  # the environment rejects an env_kwargs entry
        raise ValueError(f"config entry env_kwargs: {one_line(err)}") from None
    if cfg.get(RESIDUAL_KEY) is not None:  # law checked against the env, constants recorded
        cfg[RESIDUAL_KEY] = resolve_entry(cfg)
    return cfg


def _fresh(args: TrainArgs, settings: dict[str, Any]) -> dict[str, Any]:
    algo, env_id = args.algo or DEFAULT_ALGO, args.env_id or DEFAULT_ENV_ID
    cfg = load_config(algo, env_id, args.config_dir or CONFIG_DIR)
    _apply_overrides(cfg, args, settings)
    cfg.update(algo=algo, env_id=env_id, seed=0 if args.seed is None else args.seed)
    device = cfg.pop("device", "den-hartog")
    if not isinstance(device, str) or device not in DEVICES:
        raise ValueError(f"device must be one of {sorted(DEVICES)}, got {device!r}")
    env_kwargs = cfg.get("env_kwargs") or {}
    params = env_kwargs.get("params") if isinstance(env_kwargs, dict) else None
    if not isinstance(env_kwargs, dict) or not isinstance(params or {}, dict):
        raise ValueError(f"env_kwargs must be a mapping with a 'params' mapping, "
                         f"got {env_kwargs!r}")  # fmt: skip
    env_kwargs = dict(env_kwargs)
    env_kwargs["params"] = DEVICES[device]().replace(**(params or {})).to_dict()
    cfg["env_kwargs"] = env_kwargs
    cfg["device"] = device
    return cfg


def _from_run(args: TrainArgs, settings: dict[str, Any]) -> dict[str, Any]:
    fixed = {"--algo": args.algo, "--env-id": args.env_id, "--config-dir": args.config_dir}
    given = [option for option, value in fixed.items() if value is not None]
    if given:
        raise ValueError(f"--from-run takes the algorithm, env id and config from the run; "
                         f"drop {', '.join(given)}")  # fmt: skip
    if "device" in settings:
        raise ValueError("with --from-run the device is resolved already: "
                         "set env_kwargs.params.<field>=... instead of -s device=...")  # fmt: skip
    cfg = read_config(args.from_run)
    if not isinstance(cfg, dict):
        raise ValueError(f"{args.from_run}/config.yaml must be a mapping, got {cfg!r}")
    cfg.pop(ENV_SPEC_KEY, None)  # recomputed: the overrides may change it
    _apply_overrides(cfg, args, settings)
    if args.seed is not None:
        cfg["seed"] = args.seed
    env_kwargs = cfg.get("env_kwargs") or {}
    if isinstance(env_kwargs.get("params"), dict):  # validate overridden fields
        env_kwargs["params"] = SystemParams(**env_kwargs["params"]).to_dict()
    return cfg


def _apply_overrides(cfg: dict[str, Any], args: TrainArgs, settings: dict[str, Any]) -> None:
    """``-s``, ``-p``, ``--total-timesteps`` and ``--n-envs``, in place."""
    for dotted, value in settings.items():
        *path, last = dotted.split(".")
        node = cfg
        for key in path:
            if node.get(key) is None:  # absent, or an empty YAML section
                node[key] = {}
            node = node[key]
            if not isinstance(node, dict):
                raise ValueError(f"config key {dotted!r}: {key!r} is not a section")
        node[last] = value
    if not isinstance(cfg.get("hyperparams") or {}, dict):
        raise ValueError(f"config entry hyperparams must be a mapping, got {cfg['hyperparams']!r}")
    cfg["hyperparams"] = deep_merge(cfg.get("hyperparams") or {}, parse_overrides(args.hyperparams))
    if args.total_timesteps is not None:
        cfg["total_timesteps"] = args.total_timesteps
    if args.n_envs is not None:
        cfg["n_envs"] = args.n_envs
    if args.checkpoint_freq is not None:
        cfg["checkpoint_freq"] = args.checkpoint_freq


def command_line(args: TrainArgs, run_name: str) -> str:
    """The command that reproduces the run from the repository root.

    Built from the parsed options, not copied from ``sys.argv``: no
    interpreter path, paths relative to the repository, and a run root
    outside it (e.g. a temporary folder) left to the default.
    """
    parts = ["python", "-m", "agents.train"]
    if args.from_run is not None:
        parts += ["--from-run", repo_path(args.from_run)]
    else:
        parts += ["--algo", args.algo or DEFAULT_ALGO]
        if args.env_id not in (None, DEFAULT_ENV_ID):
            parts += ["--env-id", str(args.env_id)]
        if args.config_dir is not None and Path(args.config_dir).resolve() != CONFIG_DIR.resolve():
            parts += ["--config-dir", repo_path(args.config_dir)]
    if args.seed is not None or args.from_run is None:
        parts += ["--seed", str(args.seed or 0)]
    for option, value in (("--total-timesteps", args.total_timesteps), ("--n-envs", args.n_envs),
                          ("--checkpoint-freq", args.checkpoint_freq)):  # fmt: skip
        if value is not None:
            parts += [option, str(value)]
    if args.hyperparams:
        parts += ["-p", *args.hyperparams]
    if args.settings:
        parts += ["-s", *args.settings]
    root = repo_relative(args.run_root)
    if root is not None and root != DEFAULT_RUN_ROOT.as_posix():
        parts += ["--run-root", root]
    parts += ["--run-name", run_name]
    if not args.progress_bar:
        parts.append("--no-progress")
    return shlex.join(parts)


def train(
    cfg: dict[str, Any], run_dir: Path, progress_bar: bool = True, *, resume: bool = False
) -> Path:
    """Train according to the resolved ``cfg``; write model and statistics into ``run_dir``.

    Checkpoints go to ``run_dir/checkpoints`` (``agents.training.checkpoint``).
    ``resume``: continue from the last checkpoint there (from scratch if there
    is none). Raises ``agents.common.cli.Interrupted`` after SIGINT/SIGTERM (the
    checkpoint is saved; in the main thread only).
    """
    record = ckpt.latest(Path(run_dir)) if resume else None
    session = Session(cfg, checkpoint=record["path"] if record else None)
    return session.run(Path(run_dir), progress_bar=progress_bar)


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    p = OneLineParser(prog="vivenv-train", description=__doc__.split("\n")[0])
    p.add_argument("--algo", choices=algorithms.names(),
                   help=f"default {DEFAULT_ALGO}")  # fmt: skip
    p.add_argument("--env-id", help=f"default {DEFAULT_ENV_ID}")
    p.add_argument("--seed", type=int_type(0, MAX_SEED),
                   help="default 0, or the seed of --from-run")  # fmt: skip
    p.add_argument("--seeds", type=int_type(0, MAX_SEED), nargs="+",
                   help="train one run per seed (one run directory each)")  # fmt: skip
    p.add_argument("--total-timesteps", type=int_type(1, MAX_TOTAL_TIMESTEPS))
    p.add_argument("--n-envs", type=int_type(1, MAX_N_ENVS))
    p.add_argument("--checkpoint-freq", type=int_type(0, MAX_TOTAL_TIMESTEPS),
                   help="checkpoint interval in timesteps (0: only on SIGINT/SIGTERM)")  # fmt: skip
    # "extend": a repeated -p / -s adds to the earlier ones (a plain nargs
    # list would keep only the last occurrence, silently)
    p.add_argument("-p", "--hyperparams", nargs="*", action="extend", default=[],
                   metavar="KEY=VALUE", help="algorithm arguments")  # fmt: skip
    p.add_argument("-s", "--set", dest="settings", nargs="*", action="extend", default=[],
                   metavar="DOTTED.KEY=VALUE", help="config entries")  # fmt: skip
    p.add_argument("--config-dir", type=Path, help="default agents/configs")
    p.add_argument("--run-root", type=Path, default=DEFAULT_RUN_ROOT)
    p.add_argument("--run-name")
    p.add_argument("--from-run", type=Path, help="start from the config of this run directory "
                   "(overrides apply on top)")  # fmt: skip
    p.add_argument("--resume", type=Path, metavar="RUN_DIR",
                   help="continue this run from its last checkpoint")  # fmt: skip
    p.add_argument("--no-progress", dest="progress_bar", action="store_false")
    p.add_argument(
        "--force",
        action="store_true",
        help="move an existing non-empty run directory aside (nothing is deleted)",
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    args = TrainArgs(**vars(p.parse_args(argv)))
    if args.seeds is not None:
        if args.seed is not None or args.resume is not None:
            raise UsageError("argument --seeds: not with --seed or --resume")
        if len(set(args.seeds)) != len(args.seeds):
            raise UsageError(f"argument --seeds: repeated seed in {args.seeds}")
    if args.run_name is not None and (args.run_name in ("", ".", "..") or "/" in args.run_name):
        raise UsageError(f"argument --run-name: must be a plain folder name, got {args.run_name!r}")
    return args


def run_name(args: TrainArgs, cfg: dict[str, Any]) -> str:
    if args.run_name is not None:
        return args.run_name
    if args.from_run is not None:
        return f"{Path(args.from_run).name}_rerun"
    return f"{cfg['algo']}_{str(cfg['env_id']).split('/')[-1]}_s{cfg['seed']}"


def _build(cfg: dict[str, Any], checkpoint: Path | None = None) -> Session:
    """The training session; a config that does not build is a usage error."""
    # A damaged checkpoint raises anything from zipfile to pickle: all of it means that file.
    errors = (ValueError, TypeError, KeyError, AssertionError) if checkpoint is None else Exception
    try:
        return Session(cfg, checkpoint=checkpoint)
    except errors as err:
        what = f"checkpoint {checkpoint}" if checkpoint is not None else "the config"
        raise UsageError(f"{what} does not build: {type(err).__name__}: {one_line(err)}") from None


def run(argv: list[str] | None = None) -> Path:
    """``agents.train`` for programs: the run directory; raises instead of exiting."""
    args = parse_args(argv)
    if args.resume is not None:
        return _resume(args)
    if args.seeds is not None:
        return _run_seeds(args)[-1]
    cfg = _resolve_usage(args)
    run_dir = args.run_root / run_name(args, cfg)
    check_run_dir(run_dir, args.force)
    _train_one(args, cfg, run_dir)
    print(f"run directory: {run_dir}")
    return run_dir


def _train_one(args: TrainArgs, cfg: dict[str, Any], run_dir: Path) -> None:
    """Build the session, prepare ``run_dir`` (old contents moved aside), write its files, train."""
    session = _build(cfg)
    moved = prepare_run_dir(run_dir, args.force)
    if moved is not None:
        print(f"moved the previous contents of {run_dir} to {moved}")
    write_run_files(run_dir, cfg, command_line(args, run_dir.name))
    session.run(run_dir, progress_bar=args.progress_bar)


def _resolve_usage(args: TrainArgs) -> dict[str, Any]:
    """``resolve``, with any error of the arguments or config as one ``UsageError`` line."""
    try:
        return resolve(args)
    except (ValueError, TypeError, AttributeError) as err:
        raise UsageError(one_line(err)) from None


def _run_seeds(args: TrainArgs) -> list[Path]:
    """One run per seed of ``args.seeds``; every config and run directory checked first."""
    plan = []
    for seed in args.seeds or []:
        one = dataclasses.replace(args, seed=seed, seeds=None)
        if args.run_name is not None:
            one.run_name = f"{args.run_name}_s{seed}"
        elif args.from_run is not None:
            one.run_name = f"{Path(args.from_run).name}_rerun_s{seed}"
        cfg = _resolve_usage(one)
        run_dir = one.run_root / run_name(one, cfg)
        check_run_dir(run_dir, one.force)
        plan.append((one, cfg, run_dir))
    _build(plan[0][1])  # the environments and the model build (the same for every seed)
    done = []
    for one, cfg, run_dir in plan:
        _train_one(one, cfg, run_dir)
        print(f"run directory: {run_dir} (seed {one.seed})")
        done.append(run_dir)
    return done


def _resume(args: TrainArgs) -> Path:
    defaults = TrainArgs()
    given = [f"--{f.replace('_', '-')}" for f in ("algo", "env_id", "seed", "total_timesteps",
             "n_envs", "checkpoint_freq", "config_dir", "run_root", "run_name", "from_run",
             "force") if getattr(args, f) != getattr(defaults, f)]  # fmt: skip
    given += ["-p"] * bool(args.hyperparams) + ["-s"] * bool(args.settings)
    if given:
        raise UsageError(f"--resume takes everything from the run; drop {', '.join(given)}")
    run_dir = Path(args.resume)
    if not run_dir.is_dir():
        raise UsageError(f"argument --resume: run directory {str(run_dir)!r} does not exist")
    try:
        cfg = read_config(run_dir)
        check_config(cfg)
        if (run_dir / MODEL_FILE).is_file():
            print(f"run {run_dir} is complete ({MODEL_FILE} exists); nothing to resume")
            return run_dir
        record = ckpt.latest(run_dir)
    except (ValueError, TypeError, yaml.YAMLError) as err:
        raise UsageError(f"argument --resume: {one_line(err)}") from None
    total = int(cfg["total_timesteps"])
    check_run_dir(run_dir, force=True)  # writable
    session = _build(cfg, record["path"] if record else None)
    start = session.done
    print(f"resuming {run_dir} at step {start} of {total}"
          + ("" if record else " (no checkpoint: from the start)"))  # fmt: skip
    session.run(run_dir, progress_bar=args.progress_bar)
    print(f"run directory: {run_dir}")
    return run_dir


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``vivenv-train`` / ``python -m agents.train``: the exit status."""
    return run_main("vivenv-train", run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
