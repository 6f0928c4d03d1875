"""Committed policies by name: ``-c best-semi-active`` from any folder and from a wheel.

Every folder of ``agents/policies/`` is a controller name ``agents.evaluate``
accepts and lists in ``--help``; a run directory still works by path; a name
that is neither gets one line listing the table and the committed policies.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from agents import registry
from agents.evaluation.command import main, parse_args
from agents.evaluation.comparison import expand_controllers
from agents.evaluation.lineup import COMMITTED_POLICIES

REPO = Path(__file__).resolve().parents[1]
COMMITTED = sorted(p.name for p in (REPO / "agents" / "policies").iterdir() if p.is_dir())


def test_every_folder_of_agents_policies_is_a_name() -> None:
    assert len(COMMITTED) >= 5 and registry.policy_names() == tuple(COMMITTED)
    assert {p.name for p in COMMITTED_POLICIES} <= set(COMMITTED)  # the main job's, too
    for name in COMMITTED:
        assert not registry.known(name)  # no table name is shadowed
        assert expand_controllers([name]) == [str(registry.POLICY_DIR / name)]
    assert registry.committed_policy("best-passive") is None  # the table's name stays the table's


def test_help_lists_every_committed_policy(capsys, monkeypatch) -> None:
    monkeypatch.setenv("COLUMNS", "100000")  # argparse wraps at hyphens otherwise
    with pytest.raises(SystemExit) as done:
        parse_args(["--help"])
    assert done.value.code == 0
    listed = re.search(r"committed policies \(([^)]*)\)", capsys.readouterr().out)
    assert listed is not None and listed.group(1).split(", ") == COMMITTED


def test_a_name_that_is_neither_gets_one_line_listing_both(capsys, monkeypatch, tmp_path) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["-c", "best-semi-activ", "--no-plot", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "'best-semi-activ'" in err
    assert "groundhook-hybrid-scheduled" in err and "committed policy (best-semi-active, " in err
    assert list(tmp_path.iterdir()) == []


def test_a_committed_name_loads_from_another_folder_and_a_run_dir_by_path(
    monkeypatch, tmp_path
) -> None:
    monkeypatch.chdir(tmp_path)  # no agents/policies/ here
    by_name = registry.make_controller("ppo-semi-active")
    assert by_name.name == "ppo-semi-active"
    shutil.copytree(registry.POLICY_DIR / "ppo-semi-active", tmp_path / "my-run")
    by_path = registry.make_controller("my-run")  # a path relative to the working folder
    assert by_path.name == "my-run"
    assert expand_controllers(["my-run"]) == ["my-run"]
    obs = np.linspace(-0.5, 0.5, by_name.model.observation_space.shape[0], dtype=np.float32)
    a, _ = by_name.model.predict(obs, deterministic=True)
    b, _ = by_path.model.predict(obs, deterministic=True)
    assert a.shape == (1,) and (a == b).all()  # the same policy either way


def test_a_committed_name_loads_from_an_installed_wheel(tmp_path) -> None:
    src = tmp_path / "src"
    skip = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc", "*.deps")
    for part in ("agents", "vivenv"):
        shutil.copytree(REPO / part, src / part, ignore=skip)
    for part in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / part, src / part)
    pip = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    build = subprocess.run([*pip, "-w", str(tmp_path / "dist"), str(src)],
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = (tmp_path / "dist").glob("vivenv-*.whl")
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)  # a pure wheel unpacked is what pip installs
    # The folder the name resolves to, and the policy loaded from it (torch, no simulation).
    code = (
        "from agents import registry; print(registry.POLICY_DIR); "
        "print(registry.make_controller('best-semi-active').name)"
    )
    run = tmp_path / "elsewhere"
    run.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    done = subprocess.run([sys.executable, "-c", code], cwd=run, env=env,
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    where, name = done.stdout.split()
    assert Path(where) == (site / "agents" / "policies").resolve() and name == "best-semi-active"
