"""Seed Fig. 5: response with and without the absorber for several stiffnesses k.

The seed's values: ``beta = 0.2``, ``c = 0.5``, Kelvin-Voigt ``mu = 5e-3``
and ``gamma = mu r`` (the default preset's), at ``u = 0`` (the seed's text):
a free vibration from the first beam mode deflected to ``eta(1/2) = eta0``,
absorber at rest on the beam (``experiments.fig4_time_response``). The
reduction is the seed's Eq. 28 on the maximum over the last
``measure_fraction`` of the record.

Past the seed, the same reduction is computed on a fine grid of ``k`` both
for that free decay and for the flow-induced steady response at lock-in
(``u = u_flow``, beam and absorber from rest, wake at ``q = 0.1``), and the
Den Hartog tuning for the first mode (effective mass ratio
``m = beta phi_1(1/2)**2 / (1 + m_a)``, ``k = beta (Omega_1 / (1 + m))**2``)
is marked.

Run: ``python -m experiments.fig5_stiffness [--quick] [--out DIR]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot, system_record
from experiments.fig4_time_response import arr, first_mode_state
from vivenv import Simulator, SystemParams
from vivenv.sweep import parallel_map

NAME = "fig5_stiffness"


@dataclass
class Args(ExperimentArgs):
    """Arguments of the Fig. 5 reproduction."""

    panel_k: tuple = arg((1.0, 10.0, 100.0, 500.0), "stiffnesses shown as time responses")
    k_min: float = arg(0.5, "smallest k of the reduction curve")
    k_max: float = arg(1000.0, "largest k of the reduction curve")
    n_k: int = arg(41, "points of the reduction curve (log-spaced)")
    beta: float = arg(0.2, "absorber mass ratio")
    c: float = arg(0.5, "absorber damping")
    mu: float = arg(5e-3, "Kelvin-Voigt coefficient (gamma = mu r)")
    eta0: float = arg(0.02, "initial midspan deflection (first mode) of the free vibration")
    free_duration: float = arg(20.0, "length of the free vibration record")
    u_flow: float = arg(1.0, "flow speed of the flow-induced reduction curve")
    flow_duration: float = arg(200.0, "length of each flow run")
    measure_fraction: float = arg(0.5, "last fraction of the record used for the maxima")
    QUICK = {"n_k": 4, "free_duration": 5.0, "flow_duration": 10.0}


def system(args: Args, k: float | None = None) -> SystemParams:
    base = SystemParams()
    p = base.replace(beta=args.beta, c=args.c, mu=args.mu)
    return p.replace(absorber="none") if k is None else p.replace(k=float(k))


def peak(params: SystemParams, args: Args, flow: bool) -> float:
    """max |eta(1/2)| over the measuring window of one run."""
    sim = Simulator(params)
    if flow:
        tr = sim.simulate(args.flow_duration, args.u_flow, sample_dt=0.02)
    else:
        x0 = first_mode_state(sim, args.eta0)
        tr = sim.simulate(args.free_duration, 0.0, x0=x0, sample_dt=0.01)
    return float(np.abs(tr.steady(args.measure_fraction).midspan).max())


def _peak_task(job: tuple[SystemParams, Args, bool]) -> float:
    return peak(*job)


def den_hartog_k(args: Args) -> float:
    p = system(args, 1.0)
    m = args.beta * 2.0 * math.sin(math.pi * p.xi_tmd) ** 2 / (1.0 + p.m_a)
    return args.beta * (p.omega_1 / (1.0 + m)) ** 2


def panels(run: Run, args: Args) -> list[dict]:
    plt = pyplot()
    n = len(args.panel_k)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.1 * n), sharex=True)
    bare = Simulator(system(args))
    tb = bare.simulate(
        args.free_duration, 0.0, x0=first_mode_state(bare, args.eta0), sample_dt=0.01
    )
    mb = np.abs(tb.steady(args.measure_fraction).midspan).max()
    rows, cols = [], {"t": tb.t, "eta_bare": tb.midspan}
    for ax, k in zip(np.atleast_1d(axes), args.panel_k, strict=True):
        sim = Simulator(system(args, k))
        tt = sim.simulate(
            args.free_duration, 0.0, x0=first_mode_state(sim, args.eta0), sample_dt=0.01
        )
        mt = np.abs(tt.steady(args.measure_fraction).midspan).max()
        rows.append(
            {
                "k": k,
                "Omega_abs": math.sqrt(k / args.beta),
                "max_bare": mb,
                "max_tmd": mt,
                "ARR_pct": arr(mb, mt),
            }
        )
        cols[f"eta_k{k:g}"] = tt.midspan
        ax.plot(tb.t, tb.midspan, lw=0.7, color="0.5", label="without absorber")
        ax.plot(tt.t, tt.midspan, lw=0.7, color="C3", label="with absorber")
        ax.set(ylabel="eta(1/2)", title=f"k = {k:g}: ARR = {rows[-1]['ARR_pct']:.0f} %")
        ax.legend(fontsize=7, loc="upper right")
    np.atleast_1d(axes)[-1].set_xlabel("tau")
    fig.tight_layout()
    run.figure(fig, "fig5_time_responses.png")
    run.columns("fig5_time_responses.csv", **cols)
    return rows


def reduction_curve(run: Run, args: Args) -> dict:
    ks = np.geomspace(args.k_min, args.k_max, args.n_k)
    jobs = [(system(args), args, False), (system(args), args, True)]
    jobs += [(system(args, k), args, flow) for k in ks for flow in (False, True)]
    peaks = np.array(parallel_map(_peak_task, jobs, args.n_workers()))
    bare_free, bare_flow = peaks[:2]
    free, flow = peaks[2::2], peaks[3::2]
    curve = {
        "k": ks,
        "max_free": free,
        "max_flow": flow,
        "ARR_free_pct": arr(bare_free, free),
        "ARR_flow_pct": arr(bare_flow, flow),
    }
    run.columns("fig5_reduction_vs_k.csv", **curve)
    k_dh = den_hartog_k(args)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogx(ks, curve["ARR_free_pct"], "o-", ms=3, label="u = 0, free vibration")
    ax.semilogx(ks, curve["ARR_flow_pct"], "s-", ms=3, label=f"u = {args.u_flow:g}, VIV steady")
    ax.axvline(k_dh, color="k", ls="--", lw=0.8, label=f"Den Hartog k = {k_dh:.1f}")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set(
        xlabel="absorber stiffness k",
        ylabel="amplitude reduction ARR (%)",
        title=f"beta = {args.beta:g}, c = {args.c:g}, mu = {args.mu:g}",
    )
    ax.legend(fontsize=8)
    run.figure(fig, "fig5_reduction_vs_k.png")
    best = {
        name: float(ks[int(np.nanargmax(curve[f"ARR_{name}_pct"]))]) for name in ("free", "flow")
    }
    return {
        "k_den_hartog": k_dh,
        "bare_free": bare_free,
        "bare_flow": bare_flow,
        "best_k_free": best["free"],
        "best_ARR_free_pct": float(np.nanmax(curve["ARR_free_pct"])),
        "best_k_flow": best["flow"],
        "best_ARR_flow_pct": float(np.nanmax(curve["ARR_flow_pct"])),
    }


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    with Run(NAME, args) as run:
        rows = panels(run, args)
        run.csv("fig5_arr.csv", rows)
        run.results = reduction_curve(run, args)
        run.results["ARR_per_k_pct"] = {f"{r['k']:g}": r["ARR_pct"] for r in rows}
        run.params = {
            "system (k varies)": system_record(system(args, 1.0)),
            "initial_condition": f"u = 0: first mode, eta(1/2) = {args.eta0}, at rest; "
            f"u = {args.u_flow:g}: at rest, q = 0.1",
        }
    return run


if __name__ == "__main__":
    main()
