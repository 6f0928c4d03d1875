"""``vivenv damper replay|fit``: the MR damper model against a measured force record.

``replay FILE`` drives the damper model with a record's stroke and command
and compares its force with the measured one (``vivenv.physics.mr_replay``);
``fit FILE --out P.json`` identifies the parameters on the record
(``vivenv.physics.mr_identify``) and writes them as a parameter file that
``replay --params``, the environment (``mr_params=``) and ``agents.evaluate``
read. Every input is checked before anything is written; a bad one ends the
command with exit code 2 and one line (``vivenv.cli.main``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: The 2-s window of the figure starts here by default [fraction of the record].
PLOT_AT = 0.6
PLOT_SECONDS = 2.0


def add_subcommands(damper: argparse.ArgumentParser, parser_class: type) -> None:
    """Register ``replay`` and ``fit`` under the ``damper`` parser."""
    sub = damper.add_subparsers(dest="damper_command", parser_class=parser_class,
                                metavar="{replay,fit}")  # fmt: skip
    sp = sub.add_parser("replay", help="the model's force against a measured record")
    _record_options(sp)
    sp.add_argument("--params", help="parameter file of 'vivenv damper fit', or a packaged "
                    "name (spencer-1997, identified-bouc-wen, identified-bouc-wen-asym); "
                    "default: the published damper")  # fmt: skip
    sp.add_argument("--lag", default="0", help="delay of the displacement channel behind "
                    "the force [s], or 'params': the one fitted with --params")  # fmt: skip
    sp.add_argument("--command-lag", default="0", help="the damper's dead time after a "
                    "command [s], or 'params'")  # fmt: skip
    sp.add_argument("--out", help="folder for the predicted force (CSV) and the figure")
    sp.add_argument("--plot-window", help="T0:T1 of the figure's loops (default 2 s from 60 %%)")
    sp.set_defaults(func=cmd_replay)
    sp = sub.add_parser("fit", help="identify the damper's parameters on a measured record")
    _record_options(sp)
    sp.add_argument("--out", required=True, help="parameter file to write (JSON)")
    sp.add_argument(
        "--fit-lags",
        action="store_true",
        help="fit the two delays too (--lag, --command-lag: their start)",
    )
    sp.add_argument("--lag", type=float, default=0.0, help="displacement channel delay [s]")
    sp.add_argument("--command-lag", type=float, default=0.0, help="dead time [s]")
    sp.add_argument("--start", help="parameter file or packaged name to start from "
                    "(default: the published damper)")  # fmt: skip
    sp.add_argument("--max-evals", type=int, default=200, help="most residual evaluations")
    sp.add_argument("--tol", type=float, default=1e-6, help="least_squares ftol/xtol/gtol")
    sp.set_defaults(func=cmd_fit)


def _record_options(sp: argparse.ArgumentParser) -> None:
    from .physics.mr_params import MODELS
    from .physics.mr_replay import DEFAULT_COLUMNS, SKIP_S, TIME_GRIDS

    sp.add_argument("file", help="record: CSV or CSV.gz with a header row")
    sp.add_argument("--model", choices=MODELS, help="damper model (default: the params' own)")
    sp.add_argument("--window", help="T0:T1 [s]: the part of the record to use (default all)")
    sp.add_argument("--skip", type=float, default=SKIP_S,
                    help="start-up transient left out of the score [s]")  # fmt: skip
    for key, col in DEFAULT_COLUMNS.items():
        extra = " ('none': from the displacement)" if key == "velocity" else ""
        sp.add_argument(f"--{key}-col", default=col, help=f"{key} column{extra}")
    sp.add_argument(
        "--length-unit",
        choices=("m", "cm", "mm"),
        help="unit of displacement and velocity (default: from the column name)",
    )
    sp.add_argument("--force-unit", choices=("N", "kN"), help="default: from the column name")
    sp.add_argument(
        "--time-grid",
        choices=TIME_GRIDS,
        default="auto",
        help="even grid for rounded time stamps (mr_replay.uniform_time)",
    )
    sp.add_argument("--json", action="store_true", help="machine-readable output")


def _span(text: str | None, what: str) -> tuple[float | None, float | None]:
    if text is None:
        return None, None
    lo, sep, hi = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return (float(lo) if lo.strip() else None), (float(hi) if hi.strip() else None)
    except ValueError:
        raise ValueError(f"{what} must be T0:T1 in seconds, got {text!r}") from None


def _load_record(args: argparse.Namespace):
    """The record's window, and the window itself (validated)."""
    from . import validation as V
    from .physics import mr_replay as R

    V.nonnegative("skip", args.skip)
    cols = {k: getattr(args, f"{k}_col") for k in R.DEFAULT_COLUMNS}
    if str(cols["velocity"]).lower() == "none":
        cols["velocity"] = None
    rec = R.read_record(args.file, columns=cols, length_unit=args.length_unit,
                        force_unit=args.force_unit, time_grid=args.time_grid)  # fmt: skip
    t0, t1 = _span(args.window, "--window")
    part = rec.window(t0, t1) if args.window is not None else rec
    if part.duration <= args.skip:
        raise ValueError(f"--skip {args.skip:g} s leaves nothing of the {part.duration:g} s used")
    since = part.t[0] + args.skip  # before any replay or fit: the samples both score
    try:
        R.check_force_varies(part.f[part.t >= since], f"from {since:g} s", column=cols["force"])
    except ValueError as err:
        raise ValueError(f"record {str(args.file)!r}: {err}") from None
    return rec, part


def _params(spec: str | None, model: str | None):
    from .physics import mr_identify as I
    from .physics.mr_params import load_params

    params, fit = load_params(spec)
    if spec is None and model is not None:
        params = I.start_params(model)
    elif model is not None and params.model != model:
        raise ValueError(f"--model {model} but {spec} holds a {params.model!r} damper")
    return params, fit


def _lag(text: str, fit: dict[str, Any], key: str, what: str) -> float:
    from . import validation as V
    from .physics.mr_replay import MAX_LAG

    if text == "params":
        if key not in fit:
            raise ValueError(f"{what} params: the parameter file records no {key}")
        return float(fit[key])
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what} must be seconds or 'params', got {text!r}") from None
    low = 0.0 if key == "command_lag_s" else -MAX_LAG  # a dead time is not negative
    return V.in_range(what.lstrip("-").replace("-", "_"), value, low, MAX_LAG)


def replay_record(params, part, lag: float, command_lag: float, skip: float):
    """``(shifted part, model force, scored mask)`` of one replay (the CLI's and the gallery's)."""
    from .physics import mr_replay as R
    from .physics.integrate import SimulationDiverged

    moved = R.shifted(part, lag)
    try:
        force = R.replay(params, moved, command_lag=command_lag)
    except FloatingPointError as err:
        raise SimulationDiverged(str(err)) from None
    return moved, force, moved.t >= part.t[0] + skip


def cmd_replay(args: argparse.Namespace) -> None:
    from .physics import mr_replay as R

    params, fit = _params(args.params, args.model)
    lag = _lag(args.lag, fit, "lag_s", "--lag")
    command_lag = _lag(args.command_lag, fit, "command_lag_s", "--command-lag")
    rec, part = _load_record(args)
    plot = _plot_span(part, _span(args.plot_window, "--plot-window"))
    out = _out_folder(args.out)
    started = time.perf_counter()
    moved, force, m = replay_record(params, part, lag, command_lag, args.skip)
    seconds = time.perf_counter() - started
    res: dict[str, Any] = R.score(force[m], moved.f[m])
    res.update(model=params.model, params=args.params or "spencer-1997", record=str(args.file),
               record_sha256=rec.sha256, time_grid=rec.time_source,
               velocity=rec.velocity_source, window_s=[float(part.t[0]), float(part.t[-1])],
               skip_s=args.skip, lag_s=lag, command_lag_s=command_lag,
               replay_seconds=seconds)  # fmt: skip
    lines = [
        f"record {args.file}: {rec.t.size} samples, {rec.duration:.3f} s (time {rec.time_source},"
        f" velocity {rec.velocity_source}); used {part.t[0]:g}-{part.t[-1]:g} s",
        f"model {params.model} ({res['params']}); lag {lag:g} s, dead time {command_lag:g} s;"
        f" scored from {part.t[0] + args.skip:g} s ({res['samples']} samples)",
        f"  NRMSE {res['nrmse']:.4f}   peak error {res['peak_error_N']:.1f} N   "
        f"correlation {res['correlation']:.4f}   (replay {seconds:.2f} s)",
    ]
    if out is not None:
        written = write_replay(out, moved, force, plot, res)
        lines.append(f"wrote {', '.join(str(p) for p in written)}")
        res["written"] = [str(p) for p in written]
    _print(res, args.json, lines)


def _plot_span(rec, given: tuple[float | None, float | None]) -> tuple[float, float]:
    """The figure's window: ``given``, or ``PLOT_SECONDS`` from ``PLOT_AT`` of the record."""
    t0 = rec.t[0] + PLOT_AT * rec.duration if given[0] is None else given[0]
    t1 = min(t0 + PLOT_SECONDS, rec.t[-1]) if given[1] is None else given[1]
    if np.count_nonzero((rec.t >= t0) & (rec.t <= t1)) < 2:
        raise ValueError(f"--plot-window {t0:g}:{t1:g} s holds no samples of the record")
    return float(t0), float(t1)


def _out_folder(text: str | None) -> Path | None:
    if text is None:
        return None
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {text!r} exists and is not a folder")
    return out


def write_replay(out: Path, rec, force: np.ndarray, plot, res: dict[str, Any]) -> list[Path]:
    """``replay_force.csv`` (time, measured, model) and ``replay.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    csv = out / "replay_force.csv"
    table = np.column_stack([rec.t, rec.x, rec.xd, rec.f, force])
    np.savetxt(
        csv,
        table,
        delimiter=",",
        fmt="%.9g",
        comments="",
        header="time_s,displacement_m,velocity_m_per_s,measured_force_N,model_force_N",
    )
    written = [csv]
    try:
        written.append(plot_replay(out / "replay.png", rec, force, plot, res))
    except ImportError:
        print("vivenv damper: matplotlib missing, no figure (pip install vivenv[plot])",
              file=sys.stderr)  # fmt: skip
    return written


def plot_replay(path: Path, rec, force: np.ndarray, window, res: dict[str, Any],
                title: str | None = None) -> Path:  # fmt: skip
    """Measured vs model force over a 2-s window, and its force-displacement/velocity loops."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0, t1 = _plot_span(rec, (None, None) if window is None else window)
    w = (rec.t >= t0) & (rec.t <= t1)
    fig = plt.figure(figsize=(11, 7.5), layout="constrained")
    top = fig.add_subplot(2, 1, 1)
    top.plot(rec.t[w], rec.f[w], lw=0.9, label="measured")
    top.plot(rec.t[w], force[w], lw=0.9, label=f"model ({res['model']})")
    top.set(xlabel="time [s]", ylabel="force [N]")
    top.legend(loc="upper right")
    top.set_title(title or f"{Path(res['record']).name}: NRMSE {res['nrmse']:.3f}, "
                  f"correlation {res['correlation']:.3f} (whole scored record)")  # fmt: skip
    for k, (arr, label) in enumerate(((rec.x * 100, "displacement [cm]"),
                                      (rec.xd * 100, "velocity [cm/s]"))):  # fmt: skip
        ax = fig.add_subplot(2, 2, 3 + k)
        ax.plot(arr[w], rec.f[w], ".", ms=1.2, label="measured")
        ax.plot(arr[w], force[w], ".", ms=1.2, label="model")
        ax.set(xlabel=label, ylabel="force [N]", title=f"{t0:g}-{t1:g} s")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cmd_fit(args: argparse.Namespace) -> None:
    from .physics import mr_identify as I
    from .physics.integrate import SimulationDiverged
    from .physics.mr_params import write_params

    out = Path(args.out)
    if out.is_dir() or not out.parent.is_dir():
        raise ValueError(f"--out {args.out!r} must be a file in an existing folder")
    model = args.model or "bouc-wen"
    start, _ = _params(args.start, None)
    start = I.start_params(model, start)
    rec, part = _load_record(args)
    try:
        res = I.fit(part, model, start=start, skip=args.skip, lag=args.lag,
                    command_lag=args.command_lag, fit_lags=args.fit_lags,
                    max_nfev=args.max_evals, tol=args.tol)  # fmt: skip
    except FloatingPointError as err:
        raise SimulationDiverged(str(err)) from None
    fit = {
        "nrmse": res.nrmse, "nrmse_start": res.nrmse_start, "samples": res.samples,
        "record": Path(args.file).name, "record_sha256": rec.sha256,
        "window_s": [float(part.t[0]), float(part.t[-1])], "skip_s": args.skip,
        "lag_s": res.lag, "command_lag_s": res.command_lag, "fit_lags": args.fit_lags,
        "time_grid": rec.time_source, "velocity": rec.velocity_source,
        "start": args.start or "spencer-1997", "free": list(I.FREE[model]),
        "held": {"A": res.params.A, "n": res.params.n, "v_max": res.params.v_max},
        "nfev": res.nfev, "njev": res.njev, "seconds": round(res.seconds, 1),
        "tol": args.tol, "message": res.message, "command": fit_command(args, model),
    }  # fmt: skip
    write_params(out, res.params, fit)
    lines = [f"fitted {model} on {args.file} ({part.t[0]:g}-{part.t[-1]:g} s, scored from "
             f"{part.t[0] + args.skip:g} s): NRMSE {res.nrmse_start:.4f} -> {res.nrmse:.4f}",
             f"  lag {res.lag:.6g} s, dead time {res.command_lag:.6g} s; {res.nfev} evaluations,"
             f" {res.seconds:.1f} s ({res.message})", f"wrote {out}"]  # fmt: skip
    _print({**fit, "out": str(out), "model": model}, args.json, lines)


def fit_command(args: argparse.Namespace, model: str) -> str:
    """The ``vivenv damper fit`` command line that repeats this fit (recorded in the file)."""
    from .physics.mr_replay import DEFAULT_COLUMNS

    parts = ["vivenv damper fit", args.file, "--out", args.out, "--model", model]
    if args.window is not None:
        parts += ["--window", args.window]
    parts += ["--skip", repr(args.skip), "--lag", repr(args.lag), "--command-lag",
              repr(args.command_lag)]  # fmt: skip
    parts += ["--fit-lags"] if args.fit_lags else []
    parts += ["--start", args.start] if args.start else []
    parts += ["--max-evals", str(args.max_evals), "--tol", repr(args.tol)]
    for key, col in DEFAULT_COLUMNS.items():
        if getattr(args, f"{key}_col") != col:
            parts += [f"--{key}-col", getattr(args, f"{key}_col")]
    for opt in ("length_unit", "force_unit"):
        if getattr(args, opt) is not None:
            parts += [f"--{opt.replace('_', '-')}", getattr(args, opt)]
    if args.time_grid != "auto":
        parts += ["--time-grid", args.time_grid]
    return " ".join(parts)


def _print(res: dict[str, Any], as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(res, default=str))
    else:
        print("\n".join(lines))
