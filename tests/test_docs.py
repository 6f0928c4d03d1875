"""The documentation: the site builds with warnings as errors, its examples run as written.

The site build (MkDocs with mkdocstrings, ``mkdocs.yml``) fails on a broken
link or anchor, a missing figure under ``results/``, and an API page or
cross-reference whose module or object no longer exists, so those fail the
test suite. It writes only into a temporary folder. The README keeps its
two set-up commands, and ``.ci/run`` runs the second verbatim.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
INSTALL = 'python -m pip install -c constraints.txt -e ".[all]" && '
#: A fenced block: the opening fence with its info string, the body, the closing fence.
FENCE = re.compile(r"^```([^\n`]*)\n(.*?)^```[ \t]*$", re.M | re.S)


def fenced_blocks(text: str) -> list[tuple[str, list[str]]]:
    """Each fenced block's language and its lines that are neither blank nor comments."""
    out = []
    for m in FENCE.finditer(text):
        lines = [ln.strip() for ln in m.group(2).splitlines()]
        out.append((m.group(1).strip(), [ln for ln in lines if ln and not ln.startswith("#")]))
    return out


#: Pages whose Python examples run here, one interpreter per page (a page's
#: blocks share it), with what each page's text says they give.
EXAMPLES = {
    "quickstart.md": "round(float(abs(traj.steady(0.5).midspan).max()), 4) == 0.0333",
    "devices.md": 'info["damping"] == 0.05 and 10.6 < info["stiffness"] < 38.5',
}
#: Blocks of those pages left out (a text the block contains), and why.
SKIPPED_BLOCKS = {
    "quickstart.md": {
        ".learn(10_000)": "10k PPO steps cost a minute of CPU; tests/test_env_episodes.py "
        "and tests/test_vector.py train SB3 on the env and the vector env",
    },
}
#: Pages whose Python examples are not run here, and why.
NOT_RUN = {
    "cluster.md": "needs ray[rllib], outside the cluster extra; "
    "tests/test_tune.py::test_rllib_builds_the_env_in_its_workers runs the recipe where it is",
}


@pytest.mark.docs
def test_site_builds_strict_into_a_temporary_folder(tmp_path) -> None:
    pytest.importorskip("mkdocs", reason="the docs extra (part of all) builds the site")
    pytest.importorskip("material", reason="the docs extra: mkdocs-material")
    pytest.importorskip("mkdocstrings_handlers.python", reason="the docs extra: mkdocstrings")
    site = tmp_path / "site"
    had_site = (REPO / "site").exists()
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}  # Material's banner, not a warning
    # Not --quiet: it hides the warnings from the count that --strict fails on.
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict",
           "--config-file", str(REPO / "mkdocs.yml"), "--site-dir", str(site)]  # fmt: skip
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    warnings = [ln for ln in proc.stderr.splitlines() if ln.startswith(("WARNING", "ERROR"))]
    assert proc.returncode == 0 and not warnings, "\n".join(warnings) or proc.stderr[-3000:]
    assert (site / "index.html").is_file() and (site / "api" / "vivenv" / "index.html").is_file()
    # The API pages hold the docstrings, and the figures of results/ came along.
    assert "BeamTMDEnv" in (site / "api" / "envs" / "index.html").read_text()
    assert (site / "repo" / "results" / "robustness" / "heatmap.png").is_file()
    assert (REPO / "site").exists() == had_site  # nothing written into the repository


def test_readme_has_exactly_the_two_setup_command_blocks() -> None:
    blocks = fenced_blocks(README.read_text())
    assert [lang for lang, _ in blocks] == ["bash", "bash"], blocks
    (main_job,), (suite,) = (lines for _, lines in blocks)
    assert main_job == INSTALL + "python -m agents.evaluate"
    assert suite == INSTALL + "python -m pytest"


def test_ci_runs_the_readme_test_command_verbatim() -> None:
    (_, (suite,)) = fenced_blocks(README.read_text())[1]
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    assert suite in ci, f"{suite!r} is not a line of .ci/run"


def test_readme_links_point_at_files_that_exist() -> None:
    text = README.read_text()
    targets = re.findall(r"\]\(([^)\s#]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t)]
    assert len(local) >= 10  # the docs pages and the figures
    missing = [t for t in local if not (REPO / t).exists()]
    assert not missing, missing


def test_every_page_with_python_examples_is_run_or_says_why() -> None:
    pages = {p.name for p in (REPO / "docs").rglob("*.md") if "```python" in p.read_text()}
    assert pages == set(EXAMPLES) | set(NOT_RUN)


@pytest.mark.docs
@pytest.mark.parametrize("page", sorted(EXAMPLES))
def test_python_examples_run_as_written(page: str, tmp_path) -> None:
    skip = SKIPPED_BLOCKS.get(page, {})
    every = [body for _, body in _python_blocks((REPO / "docs" / page).read_text())]
    blocks = [b for b in every if not any(s in b for s in skip)]
    assert blocks and len(every) - len(blocks) == len(skip), page  # each skip still matches
    script = "\n\n".join(blocks) + f"\n\nassert {EXAMPLES[page]}, {page!r}\n"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)}  # fmt: skip
    # -W error: an example that warns (Gymnasium's "out of date" on a make) fails.
    done = subprocess.run([sys.executable, "-W", "error", "-c", script], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stderr == ""  # nothing printed beside the results either
    assert list(tmp_path.iterdir()) == []  # the examples write nothing


def _python_blocks(text: str) -> list[tuple[str, str]]:
    return [(m.group(1).strip(), m.group(2)) for m in FENCE.finditer(text)
            if m.group(1).strip() == "python"]  # fmt: skip
