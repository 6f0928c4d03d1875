"""Shared pieces of the experiment scripts.

Every experiment has a small dataclass of arguments (one docstring-like
``help`` per field) turned into a command line by ``parse_args``; ``--quick``
applies the class's ``QUICK`` overrides (a run of seconds, used by the test
suite) and ``--out DIR`` says where the outputs go (``runs/experiments/<name>/`` by
default, ``runs/experiments/quick/<name>/`` for quick runs: an untracked folder, so
running an experiment never rewrites the committed ``results/<name>/``; regenerating
those is ``--out results/<name>``).

``--backend ray [--address auto|HOST:PORT]`` sends the sweeps to Ray
(``vivenv.sweep.configure``; ``docs/cluster.md``). The numbers are the same
on both backends, so these two options are not part of the arguments that
``params.json`` records.

``Run`` collects the outputs: PNG figures (matplotlib, headless), CSV
tables and one ``params.json`` with the arguments, the command that
reproduces them, the system parameters, the headline numbers and the wall
time.

Non-finite numbers are written as they are, so that a check can see them:
``nan`` / ``inf`` / ``-inf`` in CSV cells and ``NaN`` / ``Infinity`` in
``params.json`` (Python's ``json`` reads them back). An empty CSV cell is a
value that does not exist (``None``), e.g. a number the seed does not print.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import platform
import shlex
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

# Headless before pyplot is imported anywhere (CI has no display).
os.environ.setdefault("MPLBACKEND", "Agg")

REPO_ROOT = Path(__file__).resolve().parents[1]
#: The committed results (read by the tests; written only with ``--out results/<name>``).
RESULTS = REPO_ROOT / "results"
#: Where a run goes without ``--out`` (git ignores ``runs/``).
OUTPUTS = REPO_ROOT / "runs" / "experiments"

A = TypeVar("A", bound="ExperimentArgs")


def arg(default: Any, help: str) -> Any:  # noqa: A002 - argparse's word
    """A dataclass field with a command-line help text."""
    return field(default=default, metadata={"help": help})


@dataclass
class ExperimentArgs:
    """Arguments every experiment has."""

    quick: bool = arg(False, "seconds-long run with coarse settings (used by the tests)")
    out: str = arg(
        "",
        "output folder (default runs/experiments/<experiment>/; "
        "--out results/<experiment> rewrites the committed results)",
    )
    workers: int = arg(0, "worker processes for sweeps (0: $VIVENV_WORKERS or min(2, cores))")

    #: Field values applied by ``--quick`` (explicit options still win).
    QUICK: ClassVar[dict[str, Any]] = {}

    def n_workers(self) -> int | None:
        """``workers`` for ``vivenv.sweep`` (None: its default); quick runs stay in-process."""
        if self.quick and self.workers == 0:
            return 1
        return self.workers or None


def _parser(cls: type[ExperimentArgs], description: str | None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=description)
    for f in dataclasses.fields(cls):
        default = f.default
        flag = "--" + f.name.replace("_", "-")
        text = f.metadata.get("help", "")
        # SUPPRESS: only options actually given reach the namespace, so
        # parse_args can tell them apart from the QUICK overrides.
        common = dict(dest=f.name, help=f"{text} (default {default!r})", default=argparse.SUPPRESS)
        if isinstance(default, bool):
            parser.add_argument(flag, action="store_true", **common)
        elif isinstance(default, tuple):
            kind = type(default[0]) if default else float
            parser.add_argument(flag, nargs="+", type=kind, **common)
        else:
            parser.add_argument(flag, type=type(default), **common)
    parser.add_argument("--backend", choices=("process", "ray"), default=argparse.SUPPRESS,
                        help="where sweeps run: a local process pool or Ray tasks "
                        "(default process)")  # fmt: skip
    parser.add_argument("--address", default=argparse.SUPPRESS,
                        help="Ray cluster for --backend ray: auto or HOST:PORT "
                        "(default a local Ray instance)")  # fmt: skip
    return parser


def parse_args(
    cls: type[A], argv: Sequence[str] | None = None, description: str | None = None
) -> A:
    """Parse ``argv`` into ``cls``: defaults, then ``QUICK`` if ``--quick``, then the options."""
    parser = _parser(cls, description)
    given = vars(parser.parse_args(argv))
    backend, address = given.pop("backend", "process"), given.pop("address", None)
    from vivenv import sweep

    try:  # every sweep of the script below this call uses the backend
        sweep.configure(backend, address)
    except ValueError as exc:
        parser.error(str(exc))
    values: dict[str, Any] = {}
    if given.get("quick"):
        values.update(cls.QUICK)
    values.update({k: tuple(v) if isinstance(v, list) else v for k, v in given.items()})
    return cls(**values)


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable(dataclasses.asdict(value))
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return float(value)  # NaN / inf stay visible (json writes NaN / Infinity)
    if isinstance(value, np.integer):
        return int(value)
    return value


class Run:
    """Output folder, writers and timing of one experiment run."""

    def __init__(self, name: str, args: ExperimentArgs) -> None:
        self.name = name
        self.args = args
        default = OUTPUTS / ("quick" if args.quick else "") / name
        self.out = Path(args.out) if args.out else default
        self.out.mkdir(parents=True, exist_ok=True)
        self.params: dict[str, Any] = {}
        self.results: dict[str, Any] = {}
        self.files: list[str] = []
        self._t0 = time.perf_counter()

    def path(self, filename: str) -> Path:
        self.files.append(filename)
        return self.out / filename

    def figure(self, fig: Any, filename: str) -> Path:
        """Save a matplotlib figure as PNG and close it."""
        path = self.path(filename)
        # Quick runs are smoke tests: low resolution keeps them to seconds.
        fig.savefig(path, dpi=50 if self.args.quick else 130, bbox_inches="tight")
        pyplot().close(fig)
        return path

    def csv(self, filename: str, rows: Sequence[Mapping[str, Any]]) -> Path:
        """Write a list of dicts (same keys) as CSV; None is an empty cell, NaN ``nan``."""
        path = self.path(filename)
        with open(path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            for row in rows:
                writer.writerow({k: _cell(v) for k, v in row.items()})
        return path

    def columns(self, filename: str, **columns: Sequence[Any]) -> Path:
        """Write equal-length columns as CSV."""
        names = list(columns)
        n = len(columns[names[0]])
        return self.csv(filename, [{k: columns[k][i] for k in names} for i in range(n)])

    def finish(self) -> float:
        """Write ``params.json`` (arguments, parameters, results, wall time)."""
        wall = time.perf_counter() - self._t0
        meta = {
            "experiment": self.name,
            "command": command(self.name, self.args),
            "args": {k: v for k, v in dataclasses.asdict(self.args).items()},
            "params": self.params,
            "results": self.results,
            "files": sorted(set(self.files)),
            "wall_time_s": round(wall, 2),
            "python": platform.python_version(),
            "cores": os.cpu_count(),
        }
        with open(self.out / "params.json", "w") as fh:
            json.dump(_jsonable(meta), fh, indent=2)
        return wall

    def __enter__(self) -> Run:
        return self

    def __exit__(self, exc_type, *_: Any) -> None:
        if exc_type is None:
            wall = self.finish()
            print(f"{self.name}: wrote {self.out} in {wall:.1f} s")


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.8g}"  # nan, inf and -inf as such
    return value


def _token(value: Any) -> str:
    return repr(value) if isinstance(value, float) else str(value)


def command(name: str, args: ExperimentArgs) -> str:
    """The command line that reproduces ``args``: ``python -m experiments.<name> ...``.

    Built from the parsed arguments, not from ``sys.argv`` (which is
    ``run_all``'s when run from there): ``--quick`` if set, then every
    option whose value differs from the default (from the ``QUICK`` value
    in a quick run).
    """
    cls = type(args)
    base = {f.name: f.default for f in dataclasses.fields(cls)}
    if args.quick:
        base.update(cls.QUICK)
    parts = ["python", "-m", f"experiments.{name}"] + (["--quick"] if args.quick else [])
    for f in dataclasses.fields(cls):
        value = getattr(args, f.name)
        if f.name == "quick" or value == base[f.name]:
            continue
        flag = "--" + f.name.replace("_", "-")
        if isinstance(value, bool):
            parts += [flag] if value else []
        elif isinstance(value, tuple):
            parts += [flag, *map(_token, value)]
        else:
            parts += [flag, _token(value)]
    return shlex.join(parts)


def system_record(params: Any) -> dict[str, Any]:
    """``params.to_dict()`` with ``gamma`` resolved (``gamma_value``: ``mu r`` when unset).

    ``params.json`` stores the value the model used, not the ``None`` that
    means "derive it".
    """
    return {**params.to_dict(), "gamma": params.gamma_value}
