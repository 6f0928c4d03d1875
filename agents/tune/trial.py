"""One ``agents.tune`` trial: an ``agents.train`` run, scored at each checkpoint.

Training runs in a child process of the trial, so that scoring a checkpoint
(which builds a policy and so draws from torch's global generator) cannot
change the training's random numbers: a seed's run is the same whether or
not it was scored on the way, and its ``command.txt`` reproduces it.

The score is the evaluation's mean RMS of ``eta(1/2)`` (``agents.evaluation.rollout``)
of the saved policy; checkpoints are those ``agents.train`` writes every
``checkpoint_freq`` timesteps (``agents.training.checkpoint``).
"""

from __future__ import annotations

import pickle
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..control.policy import MODEL_FILE, VECNORM_FILE
from ..evaluation.rollout import EvalSettings
from ..training import checkpoint
from ..training.command import command_line, resolve

if TYPE_CHECKING:
    from .plan import Plan

#: Seconds between looks for a new checkpoint while a trial trains.
POLL_S = 1.0


def score_policy(
    cfg: dict[str, Any], model: Path, vecnorm: Path, evaluation: EvalSettings
) -> float:
    """Mean RMS of ``eta(1/2)`` of a saved policy over ``evaluation``
    (``agents.evaluation.rollout``)."""
    from ..control.policy import PolicyController
    from ..evaluation.rollout import mean_rms, rollout

    # from_config: the residual law, frame stack and recurrent state as in agents.evaluate
    # (the bare model of a residual run would be scored as the whole damper command)
    controller = PolicyController.from_config(cfg, model, vecnorm, model.stem)
    return mean_rms(rollout(controller, evaluation))


def _checkpoints(run_dir: Path, seen: set[int]) -> list[tuple[int, Path, Path]]:
    """The run's latest checkpoint (``agents.training.checkpoint``) if it is new, else nothing.

    ``agents.train`` keeps one checkpoint, written atomically and named by
    ``latest.json``; a checkpoint replaced while it is scored raises OSError in
    the caller, which then waits for the next one.
    """
    try:
        record = checkpoint.latest(run_dir)
    except ValueError:  # between the rename and latest.json: look again
        return []
    if record is None or record["num_timesteps"] in seen:
        return []
    folder = record["path"]
    return [(record["num_timesteps"], folder / MODEL_FILE, folder / VECNORM_FILE)]


def _train_child(cfg: dict[str, Any], run_dir: str, errors: Any) -> None:
    """Body of the training process: ``agents.training.command.train``, errors sent back as text."""
    import ctypes
    import signal

    try:  # Linux: die with the trial (e.g. when ASHA stops it), not train on orphaned
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    from ..training.command import train

    try:
        train(cfg, Path(run_dir), progress_bar=False)
    except BaseException as exc:  # noqa: BLE001 - reported by the trial
        errors.send(f"{type(exc).__name__}: {exc}")
        raise SystemExit(1) from None


def _cpu_s() -> float:
    import resource

    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run_trial(config: dict[str, Any], plan: Plan) -> None:
    """Ray Tune function trainable: train one run, report its score at each checkpoint.

    Training runs in a child process, so that scoring a checkpoint (which
    builds a policy and so draws from torch's global generator) cannot
    change the training's random numbers: a seed's run is the same whether
    or not it was scored on the way, and ``command.txt`` reproduces it.
    """
    import multiprocessing

    import ray
    from ray import tune

    from ..training.rundir import prepare_run_dir, write_run_files

    seed = int(config.get("seed", plan.seed))
    values = {k: d.decode(config[k]) for k, d in plan.dims.items()}
    algo = resolve(replace(plan.base, seed=seed))["algo"]
    name = f"{algo}_s{seed}" if not plan.dims else f"{algo}_{tune.get_context().get_trial_id()}"
    targs = plan.train_args(seed, values, name)
    cfg = resolve(targs)
    run_dir = plan.run_root / name
    prepare_run_dir(run_dir, force=True)  # a retried trial starts over
    write_run_files(run_dir, cfg, command_line(targs, name))
    info = {"node_id": ray.get_runtime_context().get_node_id(), "run_dir": str(run_dir),
            "seed": seed}  # fmt: skip
    ctx = multiprocessing.get_context("spawn")
    errors, child_end = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_train_child, args=(cfg, str(run_dir), child_end), daemon=True)
    t0, cpu0 = time.perf_counter(), _cpu_s()
    child.start()
    seen: set[int] = set()
    total = int(cfg["total_timesteps"])
    try:
        while child.is_alive():
            child.join(POLL_S)
            for steps, model, vecnorm in _checkpoints(run_dir, seen):
                seen.add(steps)
                if steps >= total:  # the final report scores the final model instead
                    continue
                try:
                    score = score_policy(cfg, model, vecnorm, plan.evaluation)
                except (OSError, EOFError, ValueError, pickle.UnpicklingError):
                    seen.discard(steps)  # still being written: next time
                    continue
                tune.report({"score": score, "timesteps": steps, "final": False, **info})
    finally:
        if child.is_alive():  # stopped by the scheduler, or an error here
            child.kill()
            child.join()
    if child.exitcode != 0:
        why = errors.recv() if errors.poll() else f"exit code {child.exitcode}"
        raise RuntimeError(f"training {run_dir.name} failed: {why}")
    score = score_policy(cfg, run_dir / MODEL_FILE, run_dir / VECNORM_FILE, plan.evaluation)
    tune.report({"score": score, "timesteps": total, "final": True,
                 "train_s": time.perf_counter() - t0, "cpu_s": _cpu_s() - cpu0,
                 **info})  # fmt: skip
