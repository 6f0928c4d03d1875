"""Run directories: creation and the files that make a run reproducible.

``agents.train`` writes, beside the model, ``config.yaml`` (the resolved
configuration), ``command.txt`` (the command that reproduces it, from the
repository root), ``seed.txt`` and ``versions.json`` (git commit and package
versions). See ``agents.control.policy`` for the layout.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
from pathlib import Path
from typing import Any

import yaml

from ..common.cli import UsageError
from ..control.policy import COMMAND_FILE, CONFIG_FILE, MODEL_FILE, SEED_FILE, VERSIONS_FILE

#: The repository root: ``command.txt`` is written relative to it.
REPO_ROOT = Path(__file__).resolve().parents[2]
#: Distributions whose versions ``versions.json`` records (besides Python).
VERSIONED = ("vivenv", "numpy", "numba", "gymnasium", "stable-baselines3", "torch")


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


def check_run_dir(run_dir: Path, force: bool = False) -> None:
    """Raise ``UsageError`` if ``prepare_run_dir(run_dir, force)`` would fail; writes nothing."""
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"run directory {str(run_dir)!r} exists and is not a directory")
    if run_dir.is_dir() and any(run_dir.iterdir()) and not force:
        from .checkpoint import LATEST_FILE, checkpoint_root

        unfinished = (not (run_dir / MODEL_FILE).is_file()
                      and (checkpoint_root(run_dir) / LATEST_FILE).is_file())  # fmt: skip
        hint = f"resume it with --resume {run_dir}, " if unfinished else ""
        what = "an unfinished run" if unfinished else "a previous run"
        raise UsageError(f"run directory {str(run_dir)!r} is not empty (it holds {what}); "
                         f"{hint}choose another --run-name, or pass --force to move it "
                         f"aside")  # fmt: skip
    parent = next((p for p in (run_dir, *run_dir.parents) if p.exists()), Path("."))
    if not parent.is_dir():
        raise UsageError(f"cannot create run directory {str(run_dir)!r}: {str(parent)!r} "
                         f"is not a directory")  # fmt: skip
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"cannot create run directory {str(run_dir)!r}: {str(parent)!r} "
                         f"is not writable")  # fmt: skip


def aside_name(run_dir: Path) -> Path:
    """The first free ``<run>.old<k>`` beside ``run_dir``."""
    k = 1
    while (target := run_dir.with_name(f"{run_dir.name}.old{k}")).exists():
        k += 1
    return target


def prepare_run_dir(run_dir: Path, force: bool = False) -> Path | None:
    """Create ``run_dir``; a non-empty one is refused, or with ``force`` moved aside.

    Nothing is deleted: ``force`` renames the previous run to ``<run>.old<k>``
    and returns that path (None if there was nothing to move).
    """
    run_dir = Path(run_dir)
    check_run_dir(run_dir, force)
    moved = None
    if run_dir.is_dir() and any(run_dir.iterdir()):
        moved = aside_name(run_dir)
        os.rename(run_dir, moved)
    run_dir.mkdir(parents=True, exist_ok=True)
    return moved


def write_run_files(run_dir: Path, cfg: dict[str, Any], command: str) -> None:
    """Config, command, seed and software versions: enough to reproduce the run."""
    from ..common.files import atomic_write_text

    atomic_write_text(run_dir / CONFIG_FILE, yaml.safe_dump(cfg, sort_keys=False))
    atomic_write_text(run_dir / COMMAND_FILE, command + "\n")
    atomic_write_text(run_dir / SEED_FILE, f"{cfg['seed']}\n")
    atomic_write_text(run_dir / VERSIONS_FILE, json.dumps(software_versions(), indent=1) + "\n")
