"""The MR damper against measured force: published vs identified, on fitted and held-out data.

The shared record (``../shared/data/mr-damper/``: the prototype damper of
Spencer et al. 1997 under a random stroke and a switched command, 24.6 s at
3 kHz) is split in time: each model (``mr_params.MODELS``) is identified on
the first ``split`` of it (``vivenv damper fit``, from the published values,
with and without the record's two delays fitted) and scored on both parts
(``vivenv.physics.mr_replay``): NRMSE, correlation and peak error of the
model force against the measured one, beside the published damper's. The
gallery figure shows the best model on the held-out part. The identified
files with the delays fitted are the package's ``identified-*`` damper sets
(``vivenv/physics/data``; made by the command in each file); the run checks
that it reproduces them bit for bit.

Run: ``python -m experiments.mr_replay [--quick] [--out DIR]``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from experiments._common import REPO_ROOT, ExperimentArgs, Run, arg, parse_args, pyplot
from vivenv.physics import mr_replay as R
from vivenv.physics.mr_params import MODELS, PACKAGED, SPENCER_1997, MRDamperParams, read_params

NAME = "mr_replay"
#: Where the shared record is looked for: this variable, else ``shared/`` beside
#: the repository or one of its parents (``find_record``).
RECORD_ENV = "VIVENV_MR_RECORD"
RECORD_PATH = Path("shared") / "data" / "mr-damper" / "white-noise-50hz.csv.gz"
EXCERPT = Path("tests") / "data" / "mr_excerpt.csv"
DELAYS = ("none", "fitted")


def find_record() -> Path | None:
    """The shared record: ``$VIVENV_MR_RECORD``, else ``../shared/...`` of the repository
    (or of a parent folder, for a worktree); None if absent."""
    env = os.environ.get(RECORD_ENV)
    if env:
        return Path(env) if Path(env).is_file() else None
    for folder in REPO_ROOT.parents:
        if (folder / RECORD_PATH).is_file():
            return folder / RECORD_PATH
    return None


@dataclass
class Args(ExperimentArgs):
    """Arguments of the identification experiment."""

    record: str = arg("", "record file (default: find_record(), the shared record)")
    split: float = arg(0.6, "fraction of the record (in time) that the fits see")
    skip: float = arg(R.SKIP_S, "start-up transient left out of fits and scores [s]")
    models: tuple = arg(MODELS, "damper models")
    delays: tuple = arg(DELAYS, "record delays: 'none' (held at 0) and/or 'fitted'")
    max_evals: int = arg(200, "most residual evaluations per fit")
    tol: float = arg(1e-6, "least_squares tolerance")

    QUICK: ClassVar[dict[str, Any]] = {"record": str(EXCERPT), "skip": 0.02, "max_evals": 2,
                                       "models": ("bouc-wen-asym",)}  # fmt: skip


def record_path(args: Args) -> Path:
    if args.record:
        path = Path(args.record)
        return path if path.is_absolute() else REPO_ROOT / path
    found = find_record()
    if found is None:
        raise SystemExit(f"mr_replay: no record; set ${RECORD_ENV} or --record FILE")
    return found


def run_fit(rec_file: Path, out: Path, model: str, delays: str, window: str, args: Args) -> None:
    """``vivenv damper fit`` (the command line itself, as a user runs it)."""
    from vivenv.cli import main as cli

    # relative paths: the command recorded in the file names no folder of this machine
    argv = ["damper", "fit", _relative(rec_file), "--out", _relative(out), "--model", model,
            "--window", window, "--skip", repr(args.skip), "--max-evals", str(args.max_evals),
            "--tol", repr(args.tol)]  # fmt: skip
    if delays == "fitted":
        argv.append("--fit-lags")
    code = cli(argv)
    if code != 0:
        raise RuntimeError(f"vivenv {' '.join(argv)} exited {code}")


def _relative(path: Path) -> str:
    return os.path.relpath(path, Path.cwd())


def scores(rec: R.Record, params: MRDamperParams, fit: dict[str, Any], split_t: float,
           skip: float) -> tuple[dict[str, Any], np.ndarray, R.Record]:  # fmt: skip
    """NRMSE etc. on the fitted part and the held-out part (one run over the whole record)."""
    lag, dead = fit.get("lag_s", 0.0), fit.get("command_lag_s", 0.0)
    moved = R.shifted(rec, lag, margin=R.MAX_LAG, keep_start=True)  # the fit's, every damper
    force = R.replay(params, moved, command_lag=dead)
    fitted = (moved.t >= rec.t[0] + skip) & (moved.t <= split_t)
    held = moved.t > split_t
    a, b = R.score(force[fitted], moved.f[fitted]), R.score(force[held], moved.f[held])
    row = {"nrmse_fitted": a["nrmse"], "nrmse_heldout": b["nrmse"],
           "correlation_heldout": b["correlation"], "peak_error_heldout_N": b["peak_error_N"],
           "lag_ms": 1e3 * lag, "dead_time_ms": 1e3 * dead}  # fmt: skip
    return row, force, moved


def packaged_check(files: dict) -> dict[str, bool]:
    """Whether the run reproduces the package's identified files (same params, bit for bit)."""
    out = {}
    for name, file in PACKAGED.items():
        key = (name.removeprefix("identified-"), "fitted")
        if file is None or key not in files:
            continue
        mine, _ = read_params(files[key])
        theirs, _ = read_params(Path(R.__file__).parent / "data" / file)
        out[name] = mine == theirs
    return out


def plot(run: Run, rec: R.Record, best: tuple, published: np.ndarray, split_t: float,
         rows: list[dict]) -> None:  # fmt: skip
    """Gallery figure: held-out window, loops, and the NRMSE table as bars."""
    (model, delays), force, moved = best
    plt = pyplot()
    fig = plt.figure(figsize=(12, 10), layout="constrained")
    grid = fig.add_gridspec(3, 3, height_ratios=(1.0, 1.1, 0.8))
    t0 = split_t + 0.25 * (moved.t[-1] - split_t)
    w = (moved.t >= t0) & (moved.t <= t0 + 0.5)
    ax = fig.add_subplot(grid[0, :])
    ax.plot(moved.t[w], moved.f[w], "k", lw=1.1, label="measured")
    ax.plot(moved.t[w], published[w], lw=0.9, label="published (Spencer et al. 1997)")
    ax.plot(moved.t[w], force[w], lw=0.9, label=f"identified {model}, delays {delays}")
    ax.set(xlabel="time [s]", ylabel="force [N]", title="held-out part of the record (not fitted)")
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    w2 = (moved.t >= t0) & (moved.t <= t0 + 2.0)
    for k, (arr, label) in enumerate(((moved.x * 100, "displacement [cm]"),
                                      (moved.xd * 100, "velocity [cm/s]"))):  # fmt: skip
        a = fig.add_subplot(grid[1, k])
        a.plot(arr[w2], moved.f[w2], ".", ms=0.6, color="k", label="measured")
        a.plot(arr[w2], force[w2], ".", ms=0.6, color="C1", label="identified")
        a.set(xlabel=label, ylabel="force [N]", title=f"loops, {t0:.1f}-{t0 + 2:.1f} s")
        a.legend(fontsize=7, markerscale=8, loc="upper left")
    bars = fig.add_subplot(grid[1, 2])
    labels = [f"{r['model']}, {r['source']}\ndelays {r['delays']}" for r in rows]
    y = np.arange(len(rows))
    bars.barh(y - 0.2, [r["nrmse_fitted"] for r in rows], 0.4, label="fitted part")
    bars.barh(y + 0.2, [r["nrmse_heldout"] for r in rows], 0.4, label="held-out part")
    bars.set_yticks(y, labels, fontsize=7)
    bars.invert_yaxis()
    bars.set(xlabel="NRMSE (RMS error / RMS force)")
    bars.legend(fontsize=7)
    ax3 = fig.add_subplot(grid[2, :])
    err_p, err_b = published - moved.f, force - moved.f
    ax3.plot(moved.t[w], err_p[w], lw=0.8, label="published - measured")
    ax3.plot(moved.t[w], err_b[w], lw=0.8, label="identified - measured")
    ax3.set(xlabel="time [s]", ylabel="error [N]")
    ax3.legend(fontsize=8)
    fig.suptitle(f"MR damper replay of {Path(rec.path).name}: fitted on the first "
                 f"{split_t - rec.t[0]:.2f} s, scored on the rest")  # fmt: skip
    run.figure(fig, "mr_replay.png")


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, description=__doc__.splitlines()[0])
    rec_file = record_path(args)
    rec = R.read_record(rec_file)
    split_t = float(rec.t[0] + args.split * rec.duration)
    window = f"{rec.t[0]:.6g}:{split_t:.5f}"
    with Run(NAME, args) as run:
        rows, files, forces = [], {}, {}
        pub, f_pub, moved = scores(rec, SPENCER_1997, {}, split_t, args.skip)
        rows.append({"model": "bouc-wen", "source": "published", "delays": "none", **pub,
                     "fit_seconds": 0.0, "nfev": 0})  # fmt: skip
        (run.out / "params").mkdir(exist_ok=True)
        for model in args.models:
            for delays in args.delays:
                out = run.out / "params" / f"{model}_{delays}.json"
                run.files.append(f"params/{out.name}")
                run_fit(rec_file, out, model, delays, window, args)
                params, fit = read_params(out)
                row, force, moved = scores(rec, params, fit, split_t, args.skip)
                rows.append({"model": model, "source": "identified", "delays": delays, **row,
                             "fit_seconds": fit["seconds"], "nfev": fit["nfev"]})  # fmt: skip
                files[(model, delays)], forces[(model, delays)] = out, (force, moved)
        run.csv("identification.csv", rows)
        best = min(rows[1:], key=lambda r: r["nrmse_heldout"])
        key = (best["model"], best["delays"])
        plot(run, rec, (key, *forces[key]), f_pub, split_t, rows)
        run.params = {"record": Path(rec.path).name, "record_sha256": rec.sha256,
                      "split_s": split_t, "window": window}  # fmt: skip
        run.results = {"table": rows, "best": best}
        if not args.quick:  # the package's files were made on the full record
            run.results["packaged_reproduced"] = packaged_check(files)
    return run


if __name__ == "__main__":
    main()
