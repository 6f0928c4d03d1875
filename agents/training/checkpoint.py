"""Training checkpoints that survive SIGINT, SIGTERM and SIGKILL.

A run directory's ``checkpoints/`` folder holds::

    latest.json          {"dir": "step_000004096", "num_timesteps": 4096, ...}
    step_000004096/      the checkpoint latest.json names
        model.zip            the SB3 model (weights, optimiser, step count)
        vecnormalize.pkl     the VecNormalize statistics
        replay_buffer.pkl    the replay buffer (off-policy algorithms: SAC, TD3)
        rng.pkl              Python, numpy and torch global RNG states
        state.json           step count, configured total, why it was saved

A checkpoint is written into a temporary folder, flushed to disk, renamed to
``step_<n>``, and only then does ``latest.json`` (itself written to a
temporary file and renamed) point at it; the previous checkpoint is removed
last. A kill at any moment therefore leaves ``latest.json`` naming a complete
checkpoint (the new one or the previous one).

Checkpoints are taken at the start of a rollout (after the previous
rollout's gradient updates), where the step count, the weights and the
buffers agree; the interval ``checkpoint_freq`` (timesteps) is thus rounded
up to whole rollouts. On SIGINT/SIGTERM the current rollout is abandoned and
the state at its start is saved, so a resumed PPO run reaches exactly the
step count of an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..common.files import TMP_PREFIX, atomic_write_text, fsync_dir, fsync_tree
from ..control.policy import MODEL_FILE, VECNORM_FILE

CHECKPOINT_DIR = "checkpoints"
LATEST_FILE = "latest.json"
REPLAY_FILE = "replay_buffer.pkl"
RNG_FILE = "rng.pkl"
STATE_FILE = "state.json"


# ------------------------------------------------------------ atomic files
def save_model_atomic(model: Any, path: Path) -> None:
    """``model.save`` to a temporary name in the same folder, then a rename."""
    tmp = path.with_name(f"{TMP_PREFIX}{os.getpid()}-{path.name}")  # keeps the .zip suffix
    model.save(tmp)
    os.replace(tmp, path)


def save_vecnormalize_atomic(env: Any, path: Path) -> None:
    tmp = path.with_name(f"{TMP_PREFIX}{os.getpid()}-{path.name}")
    env.save(str(tmp))
    os.replace(tmp, path)


# -------------------------------------------------------------- rng state
def rng_state() -> dict[str, Any]:
    import torch

    return {"python": random.getstate(), "numpy": np.random.get_state(),
            "torch": torch.get_rng_state()}  # fmt: skip


def set_rng_state(state: dict[str, Any]) -> None:
    import torch

    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


# ---------------------------------------------------------- save and load
def checkpoint_root(run_dir: Path) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR


def latest(run_dir: Path) -> dict[str, Any] | None:
    """The ``latest.json`` record of ``run_dir`` (with ``path``), or None without one.

    Raises ValueError if it is unreadable or names a missing checkpoint.
    """
    root = checkpoint_root(run_dir)
    path = root / LATEST_FILE
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
        folder = root / record["dir"]
        steps = int(record["num_timesteps"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path} is unreadable ({err}); the checkpoint cannot be used") from None
    if not (folder / MODEL_FILE).is_file():
        raise ValueError(f"{path} names {folder}, which has no {MODEL_FILE}")
    return {**record, "num_timesteps": steps, "path": folder}


def save(run_dir: Path, model: Any, env: Any, extra: dict[str, Any]) -> Path:
    """Write a checkpoint of ``model`` (and its VecNormalize ``env``); return its folder."""
    root = checkpoint_root(run_dir)
    root.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    name = f"step_{steps:012d}"
    tmp = root / f"{TMP_PREFIX}{name}.{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    model.save(tmp / MODEL_FILE)
    env.save(str(tmp / VECNORM_FILE))
    if getattr(model, "replay_buffer", None) is not None:  # off-policy: SAC, TD3
        model.save_replay_buffer(tmp / REPLAY_FILE)
    (tmp / RNG_FILE).write_bytes(pickle.dumps(rng_state()))
    state = {"num_timesteps": steps, "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), **extra}
    (tmp / STATE_FILE).write_text(json.dumps(state, indent=1) + "\n")
    fsync_tree(tmp)
    final = root / name
    previous = _latest_dir_name(root)
    if final.exists():  # a leftover of a kill between the rename and latest.json
        if previous == name:
            raise RuntimeError(f"checkpoint {final} is the latest one; refusing to replace it")
        shutil.rmtree(final)
    os.rename(tmp, final)
    fsync_dir(root)
    atomic_write_text(root / LATEST_FILE, json.dumps({"dir": name, **state}, indent=1) + "\n")
    for old in root.iterdir():  # only now is the previous checkpoint no longer needed
        if old.name not in (name, LATEST_FILE) and (old.name.startswith(("step_", TMP_PREFIX))):
            shutil.rmtree(old) if old.is_dir() else old.unlink()
    return final


def _latest_dir_name(root: Path) -> str | None:
    try:
        return json.loads((root / LATEST_FILE).read_text())["dir"]
    except (OSError, ValueError, KeyError, TypeError):
        return None


def load_vecnormalize(folder: Path, venv: Any) -> Any:
    """The checkpoint's VecNormalize statistics around ``venv``, in training mode."""
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(folder) / VECNORM_FILE
    with _naming(path):
        env = VecNormalize.load(str(path), venv)
    env.training = True
    return env


class _naming:
    """Re-raise any error of reading ``path`` as a ValueError that names the file."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: Any, err: Any, tb: Any) -> bool:
        if err is not None and isinstance(err, Exception):
            raise ValueError(f"{self.path} is damaged: {type(err).__name__}: {err}") from err
        return False


def load(folder: Path, algo_cls: type, env: Any) -> Any:
    """The model of checkpoint ``folder`` bound to ``env``, with its buffers and RNG states.

    ``env``: the training env wrapped by ``load_vecnormalize``.
    """
    with _naming(Path(folder) / MODEL_FILE):
        model = algo_cls.load(Path(folder) / MODEL_FILE, env=env, device="cpu")
    if (Path(folder) / REPLAY_FILE).is_file():
        with _naming(Path(folder) / REPLAY_FILE):
            model.load_replay_buffer(Path(folder) / REPLAY_FILE)
    # The saved observation belongs to an episode that is gone: start new episodes.
    model._last_obs = None
    rng = Path(folder) / RNG_FILE
    if rng.is_file():
        set_rng_state(pickle.loads(rng.read_bytes()))
    return model


# ---------------------------------------------------------------- signals
class SignalGuard:
    """Within the ``with`` block SIGINT and SIGTERM only set ``signum``.

    The training loop polls ``signum`` and stops at a consistent point; a
    second signal raises ``KeyboardInterrupt`` at once. Outside the main
    thread (e.g. a Ray Tune worker) no handler is installed and ``signum``
    stays None.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum

    def __enter__(self) -> SignalGuard:
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)
        self._old = {}

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum is not None else ""


def checkpoint_callback(run_dir: Path, env: Any, every: int, guard: SignalGuard,
                        extra: dict[str, Any], last_saved: int) -> Any:  # fmt: skip
    """An SB3 callback: checkpoints every ``every`` timesteps; stops when ``guard`` fires."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpointer(BaseCallback):
        """See the module docstring for where in the loop it saves."""

        def __init__(self) -> None:
            super().__init__()
            self.last_saved = last_saved
            self.consistent = last_saved
            self.eval_callback: Any = None

        def _on_rollout_start(self) -> None:
            self.consistent = int(self.model.num_timesteps)
            due = every > 0 and self.consistent - self.last_saved >= every
            if due and guard.signum is None:
                self.save("interval")

        def _on_step(self) -> bool:
            return guard.signum is None

        def save(self, reason: str) -> None:
            ev = self.eval_callback
            best = None if ev is None else float(ev.best_mean_reward)
            best = best if best is not None and np.isfinite(best) else None  # JSON has no inf
            info = {**extra, "reason": reason, "best_mean_reward": best}
            save(run_dir, self.model, env, info)
            self.last_saved = int(self.model.num_timesteps)

        def save_consistent(self, reason: str) -> bool:
            """Save the state at the start of the abandoned rollout; False if nothing is new."""
            if self.consistent <= self.last_saved and self.last_saved > 0:
                return False
            self.model.num_timesteps = self.consistent
            self.save(reason)
            return True

    return Checkpointer()
