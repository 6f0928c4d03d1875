"""Convergence of the steady lock-in amplitude in n_modes, n_wake and dt.

At a lock-in point (``u = u_lock``) the steady peak and RMS of
``eta(1/2)`` are computed for the bare beam and for the seed's absorber
while one discretisation parameter varies and the others stay at their
defaults (``n_modes = 10``, ``n_wake = 16`` distributed wake points,
``dt = vivenv.DEFAULT_DT``). The spatially uniform wake (one variable, the
seed's "13 equations") is shown beside the distributed one. Errors are
relative to the finest setting of each family.

Run: ``python -m experiments.convergence [--quick] [--out DIR]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot, system_record
from vivenv import DEFAULT_DT, Simulator, SystemParams
from vivenv.sweep import parallel_map

NAME = "convergence"


@dataclass
class Args(ExperimentArgs):
    """Arguments of the convergence study."""

    u_lock: float = arg(1.0, "flow speed of the lock-in point")
    modes: tuple = arg((1, 3, 5, 7, 10, 14, 20), "n_modes values")
    wakes: tuple = arg((2, 4, 8, 16, 32, 64, 128), "n_wake values (distributed wake)")
    dts: tuple = arg((0.01, 0.005, 0.0025, 0.00125), "time steps")
    duration: float = arg(300.0, "length of each run")
    measure: float = arg(100.0, "last part of each run that is measured")
    QUICK = {
        "modes": (1, 3),
        "wakes": (2, 4),
        "dts": (0.01, 0.005),
        "duration": 4.0,
        "measure": 2.0,
    }


def steady(job: tuple[SystemParams, float, float, float, float]) -> tuple[float, float]:
    """(peak, RMS) of ``eta(1/2)`` over the last ``measure`` of one run from rest."""
    params, dt, u, duration, measure = job
    sim = Simulator(params, dt)
    x = sim.initial_state()
    sim.advance(x, int(round((duration - measure) / dt)), u)
    stats = sim.advance(x, int(round(measure / dt)), u)
    return float(stats[1]), float(np.sqrt(stats[0]))


def families(args: Args) -> dict[str, list[tuple[float, SystemParams, float]]]:
    """Per family: (value, params, dt), for both systems."""
    out: dict[str, list] = {}
    for sys_name, base in (
        ("no absorber", SystemParams(absorber="none")),
        ("seed TMD", SystemParams()),
    ):
        out[f"{sys_name} | n_modes"] = [
            (n, base.replace(n_modes=int(n)), DEFAULT_DT) for n in args.modes
        ]
        out[f"{sys_name} | n_wake"] = [
            (n, base.replace(n_wake=int(n)), DEFAULT_DT) for n in args.wakes
        ]
        out[f"{sys_name} | dt"] = [(dt, base, float(dt)) for dt in args.dts]
        out[f"{sys_name} | uniform wake"] = [(1, base.replace(wake="uniform"), DEFAULT_DT)]
    return out


def plot(run: Run, rows: list[dict]) -> None:
    plt = pyplot()
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    d = SystemParams()
    defaults = {"n_modes": d.n_modes, "n_wake": d.n_wake, "dt": DEFAULT_DT}
    for ax, family in zip(axes, ("n_modes", "n_wake", "dt"), strict=True):
        for sys_name, col in (("no absorber", "0.3"), ("seed TMD", "C3")):
            sel = [r for r in rows if r["system"] == sys_name and r["family"] == family]
            x = np.array([r["value"] for r in sel])
            for key, style in (("err_peak", "o-"), ("err_rms", "s--")):
                err = np.array([r[key] for r in sel])
                ok = np.isfinite(err) & (err > 0)
                ax.loglog(x[ok], err[ok], style, color=col, ms=3, label=f"{sys_name}, {key[4:]}")
        ax.axvline(defaults[family], color="C0", ls=":", lw=1.0, label="default")
        ax.set(xlabel=family, ylabel="relative error vs finest", title=f"convergence in {family}")
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        xs = sorted({r["value"] for r in rows if r["family"] == family})
        ax.set_xticks(xs, [f"{v:g}" for v in xs], fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    run.figure(fig, "convergence.png")


def error_rows(fams: dict[str, list], values: list[tuple[float, float]]) -> list[dict]:
    """One row per run with its relative error against the finest run of its family."""
    it = iter(values)
    rows = []
    for key, runs in fams.items():
        sys_name, family = key.split(" | ")
        res = [(v, *next(it)) for v, _, _ in runs]
        pick = min if family == "dt" else max
        finest = pick(res, key=lambda r: r[0])
        for v, peak, rms in res:
            rows.append({"system": sys_name, "family": family, "value": v, "peak": peak,
                         "rms": rms, "err_peak": abs(peak / finest[1] - 1.0),
                         "err_rms": abs(rms / finest[2] - 1.0)})  # fmt: skip
    # The uniform wake is compared with the finest distributed wake.
    for r in rows:
        if r["family"] == "uniform wake":
            same = [q for q in rows if q["system"] == r["system"] and q["family"] == "n_wake"]
            ref = max(same, key=lambda q: q["value"])
            r["err_peak"] = abs(r["peak"] / ref["peak"] - 1.0)
            r["err_rms"] = abs(r["rms"] / ref["rms"] - 1.0)
    return rows


def headline(rows: list[dict]) -> dict[str, dict]:
    """The rows at the default discretisation, and the uniform wake."""
    d = SystemParams()
    defaults = {"n_modes": d.n_modes, "n_wake": d.n_wake, "dt": DEFAULT_DT}
    return {
        f"{r['system']} | {r['family']} = {r['value']:g}": {
            "peak": r["peak"], "err_peak_vs_finest": r["err_peak"],
            "err_rms_vs_finest": r["err_rms"]}
        for r in rows
        if r["family"] == "uniform wake" or defaults.get(r["family"]) == r["value"]
    }  # fmt: skip


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    with Run(NAME, args) as run:
        fams = families(args)
        jobs = [(p, dt, args.u_lock, args.duration, args.measure)
                for runs in fams.values() for _, p, dt in runs]  # fmt: skip
        rows = error_rows(fams, parallel_map(steady, jobs, args.n_workers()))
        run.csv("convergence.csv", rows)
        plot(run, rows)
        run.results = headline(rows)
        run.params = {"no absorber": system_record(SystemParams(absorber="none")),
                      "seed TMD": system_record(SystemParams()), "u": args.u_lock}  # fmt: skip
    return run


if __name__ == "__main__":
    main()
