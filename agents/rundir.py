"""Run directories: creation and the files that make a run reproducible.

``agents.train`` writes, beside the model, ``config.yaml`` (the resolved
configuration), ``command.txt`` (the command that reproduces it, from the
repository root), ``seed.txt`` and ``versions.json`` (git commit and package
versions). See ``agents.policy`` for the layout.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import yaml

from .policy import (
    COMMAND_FILE,
    CONFIG_FILE,
    MODEL_FILE,
    SEED_FILE,
    VECNORM_FILE,
    VERSIONS_FILE,
)

#: The repository root: ``command.txt`` is written relative to it.
REPO_ROOT = Path(__file__).resolve().parents[1]
#: Distributions whose versions ``versions.json`` records (besides Python).
VERSIONED = ("vivenv", "numpy", "numba", "gymnasium", "stable-baselines3", "torch")
#: What a previous run leaves in its directory; ``--force`` removes these, nothing else.
RUN_OUTPUTS = (MODEL_FILE, VECNORM_FILE, CONFIG_FILE, COMMAND_FILE, SEED_FILE, VERSIONS_FILE,
               "best", "checkpoints", "eval", "tb")  # fmt: skip


def repo_relative(path: Path | str) -> str | None:
    """``path`` relative to the repository root (POSIX), or None if outside it."""
    try:
        return Path(path).resolve().relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return None


def repo_path(path: Path | str) -> str:
    """``path`` relative to the repository root if inside it, else absolute."""
    return repo_relative(path) or str(Path(path).resolve())


def git_commit(root: Path = REPO_ROOT) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the checkout at ``root``; ``(None, None)`` without git.

    ``dirty``: tracked files differ from the commit. ``GIT_OPTIONAL_LOCKS=0``
    keeps ``git status`` from writing the index, so this reads only.
    """
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}

    def git(*cmd: str) -> str:
        done = subprocess.run(["git", *cmd], cwd=root, env=env, capture_output=True, text=True,
                              timeout=20, check=True)  # fmt: skip
        return done.stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = bool(git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None, None
    return (commit, dirty) if re.fullmatch(r"[0-9a-f]{40}", commit) else (None, None)


def software_versions() -> dict[str, Any]:
    """Git commit and the versions of Python and ``VERSIONED`` (None if not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    commit, dirty = git_commit()
    out: dict[str, Any] = {"git_commit": commit, "git_dirty": dirty,
                           "python": platform.python_version()}  # fmt: skip
    for name in VERSIONED:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    out["recorded"] = "at training time"
    return out


def prepare_run_dir(run_dir: Path, force: bool = False) -> None:
    """Create ``run_dir``; refuse a non-empty one unless ``force`` (then clear ``RUN_OUTPUTS``)."""
    if run_dir.is_dir() and any(run_dir.iterdir()):
        if not force:
            raise FileExistsError(f"run directory {str(run_dir)!r} exists and is not empty; "
                                  f"choose another --run-name or pass --force")  # fmt: skip
        for name in RUN_OUTPUTS:
            path = run_dir / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
    run_dir.mkdir(parents=True, exist_ok=True)


def write_run_files(run_dir: Path, cfg: dict[str, Any], command: str) -> None:
    """Config, command, seed and software versions: enough to reproduce the run."""
    (run_dir / CONFIG_FILE).write_text(yaml.safe_dump(cfg, sort_keys=False))
    (run_dir / COMMAND_FILE).write_text(command + "\n")
    (run_dir / SEED_FILE).write_text(f"{cfg['seed']}\n")
    (run_dir / VERSIONS_FILE).write_text(json.dumps(software_versions(), indent=1) + "\n")
