"""Seed Fig. 4: midspan response with and without the absorber at u = 0, 0.5, 1.

A fourth speed, u = 1.2, is added by default: just above the bare beam's
lock-in, where the seed's absorber (which lowers the first frequency) helps.

Default system (``vivenv.SystemParams()``: l/D = 7, m* = 3, C_M = 1, lock-in
near u = 1) with the seed's absorber ``c = 0.5, k = 100, beta = 0.3``.

- ``u > 0``: beam and absorber start at rest, every wake variable at
  ``q = 0.1`` (``Simulator.initial_state()``); the flow does the rest.
- ``u = 0``: there is no flow (no lift, no fluid damping; the added mass
  stays), so the response is a free vibration from an initial condition:
  the first beam mode deflected to ``eta(1/2) = eta0`` at rest, the absorber
  mass at rest on the deflected beam (``zeta = eta(1/2)``, no spring force).

The amplitude reduction ratio is the seed's Eq. 28,
``ARR = (max|eta0| - max|eta|) / max|eta0| * 100``, with the maxima taken
over the last ``measure_fraction`` of the record (the steady state for
u > 0; for the free decay at u = 0, the maximum after the first part,
since at t = 0 both runs start from the same deflection).

Run: ``python -m experiments.fig4_time_response [--quick] [--out DIR]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot, system_record
from vivenv import Simulator, SystemParams

NAME = "fig4_time_response"


@dataclass
class Args(ExperimentArgs):
    """Arguments of the Fig. 4 reproduction."""

    speeds: tuple = arg((0.0, 0.5, 1.0, 1.2), "flow speeds u (the seed's three, and 1.2)")
    duration: float = arg(200.0, "simulated time per run (dimensionless)")
    free_duration: float = arg(20.0, "simulated time of the u = 0 free vibration")
    measure_fraction: float = arg(0.5, "last fraction of the record used for the maxima")
    eta0: float = arg(0.02, "initial midspan deflection (first mode) of the u = 0 run")
    k: float = arg(100.0, "absorber stiffness")
    c: float = arg(0.5, "absorber damping")
    beta: float = arg(0.3, "absorber mass ratio")
    QUICK = {"duration": 12.0, "free_duration": 6.0}


def first_mode_state(sim: Simulator, eta0: float) -> np.ndarray:
    """Beam at rest in its first mode with ``eta(1/2) = eta0``, absorber riding on it."""
    a = sim.asm
    x = np.zeros(sim.n_state)
    x[0] = eta0 / math.sqrt(2.0)  # phi_1(1/2) = sqrt(2)
    if sim.params.absorber == "tmd":
        x[a.i_z] = math.sqrt(2.0) * math.sin(math.pi * a.params.xi_tmd) * x[0]
    return x


def response(params: SystemParams, u: float, args: Args):
    """Trajectory of one run (initial condition as in the module docstring)."""
    sim = Simulator(params)
    if u == 0.0:
        return sim.simulate(
            args.free_duration, 0.0, x0=first_mode_state(sim, args.eta0), sample_dt=0.01
        )
    return sim.simulate(args.duration, u, sample_dt=0.02)


def arr(bare: float, tmd: float) -> float:
    """Seed Eq. 28, in percent."""
    return 100.0 * (bare - tmd) / bare


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    tmd = SystemParams(k=args.k, c=args.c, beta=args.beta)
    bare = tmd.replace(absorber="none")
    plt = pyplot()
    with Run(NAME, args) as run:
        fig, axes = plt.subplots(len(args.speeds), 1, figsize=(9, 2.6 * len(args.speeds)))
        rows, series = [], {}
        for ax, u in zip(np.atleast_1d(axes), args.speeds, strict=True):
            tb, tt = response(bare, u, args), response(tmd, u, args)
            eb = tb.steady(args.measure_fraction).midspan
            et = tt.steady(args.measure_fraction).midspan
            mb, mt = np.abs(eb).max(), np.abs(et).max()
            rms_b, rms_t = np.sqrt(np.mean(eb**2)), np.sqrt(np.mean(et**2))
            rows.append(
                {
                    "u": u,
                    "max_bare": mb,
                    "max_tmd": mt,
                    "ARR_pct": arr(mb, mt),
                    "rms_bare": rms_b,
                    "rms_tmd": rms_t,
                    "ARR_rms_pct": arr(rms_b, rms_t),
                }
            )
            series[u] = (tb, tt)
            ax.plot(tb.t, tb.midspan, lw=0.6, color="0.45", label="without absorber")
            ax.plot(tt.t, tt.midspan, lw=0.6, color="C3", label="with absorber")
            t_meas = tb.t[-1] * (1.0 - args.measure_fraction)
            ax.axvspan(t_meas, tb.t[-1], color="C0", alpha=0.06, lw=0)
            ax.set(ylabel="eta(1/2)", title=f"u = {u:g}: ARR = {rows[-1]['ARR_pct']:.0f} %")
            ax.legend(fontsize=7, loc="upper right")
        np.atleast_1d(axes)[-1].set_xlabel("tau")
        fig.tight_layout()
        run.figure(fig, "fig4_time_response.png")
        run.csv("arr.csv", rows)
        for u, (tb, tt) in series.items():
            run.columns(f"midspan_u{u:g}.csv", t=tb.t, eta_bare=tb.midspan, eta_tmd=tt.midspan)
        run.params = {
            "system_tmd": system_record(tmd),
            "system_bare": system_record(bare),
            "initial_condition_u0": f"first mode, eta(1/2) = {args.eta0}, at rest; "
            "absorber at rest on the beam",
            "initial_condition_u>0": "beam and absorber at rest, q = 0.1, q' = 0",
        }
        run.results = {f"ARR_u{r['u']:g}_pct": r["ARR_pct"] for r in rows}
    return run


if __name__ == "__main__":
    main()
