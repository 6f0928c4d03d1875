"""Training leaves nothing behind: no SB3 folder in the temp directory, no file in the checkout.

SB3's ``learn()`` without a tensorboard log configures its logger with
``configure(None)``, which makes an empty ``SB3-<date>`` folder in the system
temp directory on every call. A training (``agents.train``) and a bare
``Session(cfg).model.learn()`` (what ``benchmarks/bench_train.py`` runs) run
here in one interpreter whose ``TMPDIR`` is an empty folder; afterwards it
holds at most the compiler caches torch keeps for itself.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TINY = ["--total-timesteps", "64", "--n-envs", "2", "--no-progress",
        "-p", "n_steps=32", "batch_size=32", "n_epochs=1",
        "-s", "max_episode_steps=20", "env_kwargs.warmup=0.2", "policy_kwargs.net_arch=[8]",
        "eval.freq=0"]  # fmt: skip
#: What torch may leave in the temp directory (its inductor compiler cache).
TORCH_OWN = re.compile(r"torchinductor_.+")


def _untracked() -> str | None:
    git = ["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=all"]
    done = subprocess.run(git, capture_output=True, text=True)
    return done.stdout if done.returncode == 0 else None  # None: not a git checkout


def test_a_tiny_training_leaves_nothing_in_the_temp_dir_nor_the_checkout(tmp_path) -> None:
    temp, runs = tmp_path / "tmp", tmp_path / "runs"
    temp.mkdir()
    code = textwrap.dedent(f"""
        import sys
        from agents.training.command import main, parse_args, resolve
        from agents.training.session import Session

        argv = {TINY!r}
        assert main([*argv, "--run-root", sys.argv[1], "--run-name", "tiny"]) == 0
        session = Session(resolve(parse_args(argv)))
        session.model.learn(64)  # no tensorboard log: SB3's default logger
        session.close()
    """)
    before = _untracked()
    env = {**os.environ, "TMPDIR": str(temp)}
    done = subprocess.run([sys.executable, "-c", code, str(runs)], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert (runs / "tiny" / "model.zip").is_file() and any((runs / "tiny" / "tb").iterdir())
    left = sorted(p.name for p in temp.iterdir() if not TORCH_OWN.fullmatch(p.name))
    assert left == []
    assert _untracked() == before
