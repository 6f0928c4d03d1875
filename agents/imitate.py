"""``python -m agents.imitate``: behaviour cloning / DAgger from a controller.

The loop is ``agents.training.imitation``.

Writes a standard run directory (``model.zip``, ``vecnormalize.pkl``,
``config.yaml``, ``command.txt``, ``seed.txt``, ``versions.json``, and
``imitation.json``: the rounds' samples, imitation error and late RMS),
loadable by ``PolicyController`` and ``python -m agents.evaluate -c <run>``.
Every argument is checked, and the teacher built, before anything is
written; exit codes as ``agents.common.cli``.

Example: ``python -m agents.imitate --method dagger --teacher mpc --seed 0
--out runs/dagger-mpc-s0``.
"""

from __future__ import annotations

import json
import shlex
from dataclasses import asdict
from pathlib import Path
from typing import Any

from .common.cli import OneLineParser, UsageError, float_type, int_type, run_main
from .training.imitation import METHODS, ImitationSettings

ENV_ID = "vivenv/BeamTMD-v1"
SUMMARY_FILE = "imitation.json"


def parser() -> OneLineParser:
    d = ImitationSettings()
    p = OneLineParser(prog="python -m agents.imitate", description=__doc__.split("\n")[0])
    p.add_argument("--method", default=d.method, help=f"one of {', '.join(METHODS)}")
    p.add_argument("--teacher", default=d.teacher, help="a controller name of the table")
    p.add_argument("--device", default="viscous", help="viscous or mr (the teacher's damper)")
    p.add_argument("--out", required=True, help="run directory to create (must be new or empty)")
    p.add_argument("--seed", type=int_type(0), default=d.seed)
    p.add_argument("--iterations", type=int_type(1), default=d.iterations)
    p.add_argument("--copies", type=int_type(1, 64), default=d.copies)
    p.add_argument("--steps", type=int_type(1), default=d.steps, help="steps per episode")
    p.add_argument("--speed-range", default="0.5:1.6", help="lo:hi of the episodes' flow speeds")
    p.add_argument("--warmup", type=float_type(0.0), default=d.warmup)
    p.add_argument("--frame-stack", type=int_type(1, 64), default=d.frame_stack)
    p.add_argument("--beta", type=float_type(0.0, 1.0), default=d.beta,
                   help="teacher share of round 1 (dagger)")  # fmt: skip
    p.add_argument("--epochs", type=int_type(1), default=d.epochs)
    p.add_argument("--batch-size", type=int_type(1), default=d.batch_size)
    p.add_argument("--learning-rate", type=float_type(1e-12), default=d.learning_rate)
    p.add_argument("--config", default=None,
                   help="YAML mapping of these options (underscores), below the command line; "
                        "e.g. agents/configs/dagger-mpc.yaml")  # fmt: skip
    p.add_argument("--force", action="store_true", help="move a non-empty --out aside")
    p.add_argument("--debug", action="store_true", help="tracebacks on errors")
    return p


def parse(argv: list[str]) -> Any:
    """The arguments, with the ``--config`` file's entries as the defaults."""
    p = parser()
    first = p.parse_args(argv)
    if first.config is None:
        return first
    import yaml

    try:
        entries = yaml.safe_load(Path(first.config).read_text())
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as err:
        raise UsageError(f"argument --config: cannot read {first.config!r}: "
                         f"{str(err).splitlines()[0]}") from None  # fmt: skip
    if not isinstance(entries, dict):
        raise UsageError(f"argument --config: {first.config!r} must hold a mapping")
    known = {a.dest for a in p._actions} - {"help", "config", "out", "force", "debug"}
    unknown = sorted(set(entries) - known)
    if unknown:
        raise UsageError(f"argument --config: unknown entries {unknown} in {first.config!r}; "
                         f"allowed: {', '.join(sorted(known))}")  # fmt: skip
    # Typed like the command line: every entry goes through its option's parser.
    text = [x for k, v in entries.items() for x in (f"--{k.replace('_', '-')}", str(v))]
    defaults = vars(p.parse_args([*text, "--out", first.out]))
    p.set_defaults(**{k: defaults[k] for k in entries})
    return p.parse_args(argv)


def _speed_range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in text.split(":"))
    except ValueError:
        raise UsageError(f"argument --speed-range: must be lo:hi, got {text!r}") from None
    return lo, hi


def settings_of(args: Any) -> ImitationSettings:
    try:
        return ImitationSettings(
            method=args.method, teacher=args.teacher, iterations=args.iterations,
            copies=args.copies, steps=args.steps, speed_range=_speed_range(args.speed_range),
            warmup=args.warmup, frame_stack=args.frame_stack, beta=args.beta,
            epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.learning_rate,
            seed=args.seed,
        )  # fmt: skip
    except ValueError as err:
        name = str(err).split(" ")[0].replace("_", "-")
        raise UsageError(f"argument --{name}: {err}") from None


def build_teacher(name: str, device: str) -> Any:
    """The teacher controller, or UsageError if it cannot label the env of ``device``."""
    from . import registry
    from .evaluation.rollout import EvalSettings
    from .evaluation.tuning import lookup

    if device not in registry.DEVICES:
        raise UsageError(f"argument --device: must be one of {', '.join(registry.DEVICES)}, "
                         f"got {device!r}")  # fmt: skip
    if not registry.known(name):
        raise UsageError(f"argument --teacher: {registry.unknown_message(name)}")
    spec = registry.spec(name)
    if spec.device != device:
        raise UsageError(f"argument --teacher: {name!r} drives the {spec.device} damper, not the "
                         f"{device} env (--device {device}); choose one of "
                         f"{', '.join(registry.names(device))}")  # fmt: skip
    tuned = lookup(EvalSettings(), log=lambda _: None, device=device)
    try:
        teacher = registry.make_controller(name, tuned)
    except ValueError as err:
        raise UsageError(f"argument --teacher: {err}") from None
    if hasattr(teacher, "reset"):
        raise UsageError(f"argument --teacher: {name!r} keeps a filter state; a teacher must be "
                         f"memoryless or a reference")  # fmt: skip
    return teacher


def run_config(s: ImitationSettings, teacher: Any, device: str) -> dict[str, Any]:
    """The run's ``config.yaml``: what ``PolicyController.load`` and a PPO fine-tuning read."""
    from vivenv.vector import BeamTMDVecEnv

    from .control.policy import ENV_SPEC_KEY, env_spec

    env_kwargs = dict(teacher.env_kwargs)
    env_kwargs["params"] = asdict(env_kwargs["params"])
    probe = BeamTMDVecEnv(1, **teacher.env_kwargs)
    try:
        spec = env_spec(probe)
    finally:
        probe.close()
    return {
        "algo": "ppo", "env_id": ENV_ID, "seed": s.seed, "policy": "MlpPolicy",
        "policy_kwargs": {"net_arch": list(s.net_arch), "activation_fn": "tanh",
                          "log_std_init": s.log_std_init},
        "normalize": {"norm_obs": True, "norm_reward": False, "clip_obs": 10.0},
        "env_kwargs": env_kwargs, "flow_speed_range": list(s.speed_range),
        "max_episode_steps": s.steps, "frame_stack": s.frame_stack,
        "imitation": {**asdict(s), "device": device, "speed_range": list(s.speed_range),
                      "net_arch": list(s.net_arch)},
        ENV_SPEC_KEY: spec,
    }  # fmt: skip


def run(argv: list[str] | None = None) -> Path:
    """``agents.imitate`` for programs: the run directory; raises instead of exiting."""
    from .training.imitation import train
    from .training.rundir import check_run_dir, prepare_run_dir, write_run_files

    args = parse(list(argv or []))
    s = settings_of(args)
    teacher = build_teacher(args.teacher, args.device)
    out = Path(args.out)
    check_run_dir(out, args.force)
    cfg = run_config(s, teacher, args.device)
    prepare_run_dir(out, args.force)
    argv_text = " ".join(shlex.quote(a) for a in (argv or []))
    write_run_files(out, cfg, f"python -m agents.imitate {argv_text}".strip())
    summary = train(s, teacher, out)
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {out}")
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m agents.imitate``: the exit status."""
    return run_main("python -m agents.imitate", run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
