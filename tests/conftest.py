"""Suite-wide settings: a headless matplotlib, and Ray's tests kept on one xdist worker.

The suite runs on every core through pytest-xdist (``-n auto --dist
loadgroup`` in ``pyproject.toml``; ``-n 0`` runs it in one process). Each
worker is a process of its own with its own numba kernels, loaded from the
shared on-disk cache (``__pycache__``) once one worker has compiled them.
"""

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

#: Test modules that start Ray (local instances and a two-node cluster on
#: 127.0.0.1). One worker runs all of them, one after another, as a serial
#: run would: ``ray.init`` without an address joins the latest cluster that
#: ``ray start`` left on the machine, so two workers' instances could meet.
RAY_MODULES = frozenset({"test_cluster.py", "test_tune.py"})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in RAY_MODULES:
            item.add_marker(pytest.mark.xdist_group("ray"))
