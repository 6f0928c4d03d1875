"""Training that survives SIGINT, SIGTERM and SIGKILL: checkpoints and ``--resume``."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_agents_cli import env_for_subprocess

from agents.common.cli import Interrupted, UsageError
from agents.training import checkpoint as ckpt
from agents.training import command as train

#: PPO rollouts of 2 x 64 steps; the total is a whole number of rollouts, so a
#: resumed run must end exactly there.
TOTAL = 2048
PPO = (f"--algo ppo --seed 4 --total-timesteps {TOTAL} --n-envs 2 --checkpoint-freq 256 "
       "-p n_steps=64 batch_size=64 n_epochs=1 -s max_episode_steps=32 env_kwargs.warmup=0.2 "
       "policy_kwargs.net_arch=[8] eval.freq=0 --no-progress")  # fmt: skip


def steps_of(model_zip: Path, algo: str = "ppo") -> int:
    from agents.control import algorithms

    return int(algorithms.get(algo).load_class().load(model_zip, device="cpu").num_timesteps)


def weights(model_zip: Path) -> np.ndarray:
    from stable_baselines3 import PPO as PPOClass

    model = PPOClass.load(model_zip, device="cpu")
    return np.concatenate([p.detach().numpy().ravel() for p in model.policy.parameters()])


def interrupt_after_first_checkpoint(monkeypatch, signum: int = signal.SIGINT) -> None:
    """Send ``signum`` to this process right after the first checkpoint is written."""
    original = ckpt.save

    def save(*args, **kwargs):
        folder = original(*args, **kwargs)
        os.kill(os.getpid(), signum)
        monkeypatch.setattr(ckpt, "save", original)
        return folder

    monkeypatch.setattr(ckpt, "save", save)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_saves_a_checkpoint_and_resume_reaches_the_total(
    tmp_path, monkeypatch, capsys, signum: int
) -> None:
    argv = [*shlex.split(PPO), "--run-root", str(tmp_path), "--run-name", "r"]
    run = tmp_path / "r"
    # What the process had (default_int_handler, or SIG_IGN when started in the background)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    interrupt_after_first_checkpoint(monkeypatch, signum)
    with pytest.raises(Interrupted, match=f"interrupted by {signal.Signals(signum).name}: "
                       f"checkpoint at step \\d+ of {TOTAL} .* resume with: python -m "
                       f"agents.train --resume {run}") as info:  # fmt: skip
        train.run(argv)
    assert info.value.code == 128 + signum
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before  # restored
    assert not (run / "model.zip").exists()
    record = ckpt.latest(run)
    assert 256 <= record["num_timesteps"] < TOTAL
    assert record["num_timesteps"] % 128 == 0  # the start of a rollout
    with pytest.raises(UsageError, match="holds an unfinished run\\); resume it with --resume"):
        train.run(argv)
    copy = tmp_path / "copy"
    shutil.copytree(run, copy)
    assert train.run(["--resume", str(run), "--no-progress"]) == run
    assert steps_of(run / "model.zip") == TOTAL
    state = json.loads((ckpt.latest(run)["path"] / ckpt.STATE_FILE).read_text())
    assert state["resumed_from"] == record["num_timesteps"]
    # The same checkpoint resumes to the same model.
    train.run(["--resume", str(copy), "--no-progress"])
    assert np.array_equal(weights(run / "model.zip"), weights(copy / "model.zip"))
    capsys.readouterr()
    assert train.main(["--resume", str(run)]) == 0
    assert "is complete" in capsys.readouterr().out


def test_resume_without_a_checkpoint_starts_from_the_beginning(tmp_path, monkeypatch) -> None:
    # A kill before the first checkpoint leaves the config only.
    argv = [*shlex.split(PPO.replace(f"{TOTAL}", "256")), "--run-root", str(tmp_path),
            "--run-name", "r"]  # fmt: skip
    monkeypatch.setattr(train.Session, "run", lambda self, *a, **k: None)
    train.run(argv)
    monkeypatch.undo()
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [
        "command.txt",
        "config.yaml",
        "seed.txt",
        "versions.json",
    ]
    train.run(["--resume", str(tmp_path / "r"), "--no-progress"])
    assert steps_of(tmp_path / "r" / "model.zip") == 256


def test_off_policy_checkpoint_keeps_the_replay_buffer(tmp_path, monkeypatch) -> None:
    argv = ["--algo", "sac", "--seed", "1", "--total-timesteps", "192", "--n-envs", "2",
            "--checkpoint-freq", "64", "-p", "buffer_size=1000", "learning_starts=32",
            "batch_size=32", "train_freq=8", "gradient_steps=1", "-s", "max_episode_steps=32",
            "env_kwargs.warmup=0.2", "policy_kwargs.net_arch=[8]", "eval.freq=0",
            "--run-root", str(tmp_path), "--run-name", "sac", "--no-progress"]  # fmt: skip
    interrupt_after_first_checkpoint(monkeypatch)
    with pytest.raises(Interrupted):
        train.run(argv)
    run = tmp_path / "sac"
    record = ckpt.latest(run)
    assert (record["path"] / ckpt.REPLAY_FILE).is_file()
    from stable_baselines3 import SAC

    from agents.training.session import Session

    session = Session(train.read_config(run), checkpoint=record["path"])
    # One row per step of the 2 copies (the transition of the stopping step may be missing).
    assert session.model.replay_buffer.size() * 2 >= record["num_timesteps"] - 2
    session.close()
    train.run(["--resume", str(run), "--no-progress"])
    assert SAC.load(run / "model.zip", device="cpu").num_timesteps == 192


def test_a_kill_while_writing_a_checkpoint_keeps_the_previous_one(tmp_path) -> None:
    class Model:
        num_timesteps = 128
        replay_buffer = None

        def save(self, path):
            Path(path).write_bytes(b"model %d" % self.num_timesteps)

    class Env:
        fail = False

        def save(self, path):
            if self.fail:
                raise KeyboardInterrupt  # the process dies half-way through the folder
            Path(path).write_bytes(b"stats")

    model, env = Model(), Env()
    first = ckpt.save(tmp_path, model, env, {})
    model.num_timesteps, env.fail = 256, True
    with pytest.raises(KeyboardInterrupt):
        ckpt.save(tmp_path, model, env, {})
    record = ckpt.latest(tmp_path)
    assert record["path"] == first and record["num_timesteps"] == 128
    assert (first / "model.zip").read_bytes() == b"model 128"
    env.fail = False
    second = ckpt.save(tmp_path, model, env, {})
    assert sorted(p.name for p in ckpt.checkpoint_root(tmp_path).iterdir()) == [
        "latest.json",
        second.name,
    ]  # the old checkpoint and the half-written one are gone


def test_force_moves_an_interrupted_run_aside(tmp_path, capsys) -> None:
    run = tmp_path / "r"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "latest.json").write_text("{}")
    argv = [*shlex.split(PPO.replace(f"{TOTAL}", "128")), "--run-root", str(tmp_path),
            "--run-name", "r", "--force"]  # fmt: skip
    train.run(argv)
    out = capsys.readouterr().out
    assert f"moved the previous contents of {run} to {tmp_path / 'r.old1'}" in out
    assert (tmp_path / "r.old1" / "checkpoints" / "latest.json").read_text() == "{}"


@pytest.mark.parametrize("damage, match", [
    ("truncate", "checkpoint .* does not build: ValueError: .*step_000000000128/model.zip is "
     "damaged"),
    ("garbage-stats", "does not build: ValueError: .*vecnormalize.pkl is damaged: Unpickling"),
    ("latest-json", "latest.json is unreadable"),
    ("missing-folder", "latest.json names .*step_000000000128, which has no model.zip"),
])  # fmt: skip
def test_resume_from_a_damaged_checkpoint_is_a_usage_error(tmp_path, capsys, damage, match):
    import yaml

    run = tmp_path / "r"
    folder = ckpt.checkpoint_root(run) / "step_000000000128"
    folder.mkdir(parents=True)
    cfg = train.resolve(train.parse_args(shlex.split(PPO)))
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    model = Path(train.__file__).parents[1] / "policies" / "ppo-semi-active" / "model.zip"
    (folder / "model.zip").write_bytes(model.read_bytes()[: 400 if damage == "truncate" else None])
    stats = model.with_name("vecnormalize.pkl").read_bytes()
    (folder / "vecnormalize.pkl").write_bytes(b"garbage" if damage == "garbage-stats" else stats)
    latest = {"dir": folder.name, "num_timesteps": 128}
    (folder.parent / "latest.json").write_text("{bad" if damage == "latest-json"
                                               else json.dumps(latest))  # fmt: skip
    if damage == "missing-folder":
        shutil.rmtree(folder)
    assert train.main(["--resume", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err


# ------------------------------------------------------- real processes
def _start(tmp_path: Path, name: str) -> tuple[subprocess.Popen, Path]:
    argv = [sys.executable, "-m", "agents.train", *shlex.split(PPO), "--run-root", str(tmp_path),
            "--run-name", name]  # fmt: skip
    proc = subprocess.Popen(argv, env=env_for_subprocess(tmp_path / "cache"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    return proc, tmp_path / name


def _wait_for_checkpoint(proc: subprocess.Popen, run: Path, timeout: float = 120.0) -> int:
    latest = run / ckpt.CHECKPOINT_DIR / ckpt.LATEST_FILE
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if latest.is_file():
            return json.loads(latest.read_text())["num_timesteps"]
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    proc.kill()
    pytest.fail("no checkpoint appeared")


def _resume(run: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-m", "agents.train", "--resume", str(run), "--no-progress"]
    return subprocess.run(argv, env=env_for_subprocess(tmp_path / "cache"), capture_output=True,
                          text=True, timeout=300)  # fmt: skip


@pytest.mark.slow  # ~15 s each; the in-process tests above are the fast variant
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_a_training_process_killed_after_a_checkpoint_resumes_to_the_total(
    tmp_path, signum: int
) -> None:
    proc, run = _start(tmp_path, "r")
    _wait_for_checkpoint(proc, run)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    if signum == signal.SIGINT:
        assert proc.returncode == 130, err
        assert err.strip().splitlines() == [
            line for line in err.strip().splitlines() if line.startswith("vivenv-train: ")
        ]
        assert f"resume with: python -m agents.train --resume {run}" in err
    else:
        assert proc.returncode == -signal.SIGKILL
    assert not (run / "model.zip").exists()
    saved = ckpt.latest(run)["num_timesteps"]
    assert saved >= 256
    done = _resume(run, tmp_path)
    assert done.returncode == 0, done.stderr
    assert f"resuming {run} at step {saved} of {TOTAL}" in done.stdout
    assert steps_of(run / "model.zip") == TOTAL
