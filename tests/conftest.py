"""Suite-wide settings: headless plots, one OpenMP thread, kernels compiled first, Ray apart.

The suite runs on every core through pytest-xdist (``-n logical --dist
loadgroup`` in ``pyproject.toml``; ``-n 0`` runs it in one process). Each
worker is a process with its own numba kernels, loaded from the on-disk cache
in ``__pycache__``. On a cold cache (a fresh clone, as CI starts from) every
worker would compile every kernel it needs; instead the whole-suite run first
compiles each family once, the families split over the cores
(``tests/_warmup.py``), and the workers load them. The warm-up is skipped
when the sources are unchanged since the last one, when the run names test
files, and with ``VIVENV_TEST_WARMUP=0``.

A test that starts Ray (a local instance, or the two-node cluster of
``tests/_raycluster.py``) carries ``@pytest.mark.xdist_group("ray")``: one
worker runs all of them, one after another, as a serial run would, so that
two Ray instances never start side by side (``ray.init`` without an address
may join a cluster it finds on the machine, and the cluster tests count the
nodes and CPUs their trials ran on).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# One OpenMP thread per process (torch's and the BLAS's; numba keeps its own
# NUMBA_NUM_THREADS): the workers already fill the cores, and a tiny network's
# forward pass on two spinning threads ran 6x slower on the loaded machine
# (the zoo test: 68 CPU-seconds with them, 10 without). Set before torch loads;
# the subprocesses the tests start inherit it.
os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
WARMUP = Path(__file__).with_name("_warmup.py")
#: What the warm-up compiled from: it reruns when one of these changes.
WARMUP_SOURCES = ("vivenv", "agents/common")
STAMP = Path(__file__).with_name("__pycache__") / "vivenv_warmup.stamp"


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config, "workerinput") or not _whole_suite(config):
        return  # an xdist worker (the controller warmed up), or a run of chosen tests
    if os.environ.get("VIVENV_TEST_WARMUP", "1") == "0":
        return
    stamp = _sources_stamp()
    if STAMP.is_file() and STAMP.read_text() == stamp:
        return
    sys.path.insert(0, str(WARMUP.parent))
    try:
        from _warmup import split
    finally:
        sys.path.remove(str(WARMUP.parent))
    workers = config.getoption("numprocesses", None) or 0
    n = max(1, min(int(workers) or os.cpu_count() or 1, os.cpu_count() or 1))
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    groups = split(n)
    procs = [subprocess.Popen([sys.executable, str(WARMUP), *group], cwd=REPO, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for group in groups]  # fmt: skip
    errors = [p.communicate()[1] for p in procs]  # waits for every process
    failed = [(g, err) for g, p, err in zip(groups, procs, errors, strict=True) if p.returncode]
    if failed:  # only slower: the tests compile what they need themselves
        last = failed[0][1].strip().splitlines()[-1:] or ["no output"]
        config.issue_config_time_warning(
            pytest.PytestWarning(f"kernel warm-up {failed[0][0]} failed: {last[0]}"), 2
        )
        return
    STAMP.parent.mkdir(exist_ok=True)
    STAMP.write_text(stamp)


def _whole_suite(config: pytest.Config) -> bool:
    """No test file or test named on the command line (the README's ``python -m pytest``)."""
    return not any(".py" in str(a) for a in config.args)


def _sources_stamp() -> str:
    """Size and mtime of every source the warm-up compiles, and the interpreter."""
    import numba

    h = hashlib.sha256(f"{sys.version} {numba.__version__}".encode())
    for top in WARMUP_SOURCES:
        for path in sorted((REPO / top).rglob("*.py")):
            st = path.stat()
            h.update(f"{path.relative_to(REPO)} {st.st_size} {st.st_mtime_ns}\n".encode())
    return h.hexdigest()
