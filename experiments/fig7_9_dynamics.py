"""Seed Figs. 7-9: periodic, quasi-periodic and chaotic steady responses.

Three points of the bare-beam curve of Fig. 6 (``experiments.fig6_frequency_response``,
points A, B, C). At each, the beam starts from rest with the wake near
``q = 0.1`` (a seeded 10 % perturbation per span point, see
``initial_wake``), runs ``transient`` time units, and is then recorded. For each
point the figure shows the steady time response, the phase portrait
``(eta, eta')`` at midspan, the Poincare section (each maximum of
``eta(1/2)``: the section ``eta'(1/2) = 0`` of this autonomous system,
plotted as the maximum against the midspan wake variable) and the spectrum.

Each response is classified by numbers, not by eye
(``experiments._dynamics``):

- the largest Lyapunov exponent (Benettin, two trajectories, renormalised
  every ``renorm``; slope over the second half of the run). Greater than
  ``LLE_CHAOS``: chaotic;
- otherwise the number of distinct Poincare points (relative tolerance
  ``SECTION_RTOL``): at most ``MAX_PERIOD`` is a period-p limit cycle, more
  is quasi-periodic (a torus: points filling a closed curve, LLE ~ 0).

Run: ``python -m experiments.fig7_9_dynamics [--quick] [--out DIR]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot
from experiments._dynamics import (
    distinct_points,
    largest_lyapunov,
    midspan_velocity,
    midspan_wake_index,
    poincare_section,
    spectral_peaks,
    spectrum,
)
from vivenv import Simulator, SystemParams
from vivenv.sweep import parallel_map

NAME = "fig7_9_dynamics"
#: Exponent above which a response counts as chaotic: about twenty times the
#: |exponent| measured on the periodic and quasi-periodic points (<= 1.2e-3,
#: the estimator's noise for an exponent that is exactly 0 on a limit cycle
#: or torus of this autonomous flow), a third of the chaotic point's (0.06).
LLE_CHAOS = 0.02
#: Relative tolerance of "the same Poincare point".
SECTION_RTOL = 2e-3
#: Largest number of distinct section points still called periodic (period-p).
MAX_PERIOD = 8
LETTERS = "ABCDEFGHIJ"
#: Spectral peaks counted above this fraction of the largest.
PEAK_REL = 0.01


@dataclass
class Args(ExperimentArgs):
    """Arguments of the Figs. 7-9 reproduction."""

    omegas: tuple = arg((10.0, 13.0, 24.0), "shedding frequencies Omega_s of points A, B, C")
    transient: float = arg(300.0, "discarded time before recording")
    record: float = arg(300.0, "recorded steady time")
    sample_dt: float = arg(0.01, "recording interval")
    lyapunov_time: float = arg(800.0, "length of the Lyapunov run")
    renorm: float = arg(1.0, "renormalisation interval of the Lyapunov run")
    show: float = arg(40.0, "time window drawn in the time-response panels")
    seed: int = arg(0, "seed of the initial wake perturbation")
    QUICK = {"transient": 5.0, "record": 10.0, "lyapunov_time": 6.0, "show": 5.0}


def classify(lle: float, n_distinct: int) -> str:
    """The rule of the module docstring."""
    if lle > LLE_CHAOS:
        return "chaotic"
    return f"periodic (period {n_distinct})" if n_distinct <= MAX_PERIOD else "quasi-periodic"


def initial_wake(sim: Simulator, seed: int) -> np.ndarray:
    """Wake start ``q_j = 0.1 (1 + 0.1 xi_j)``, ``xi_j`` standard normal (seeded).

    A spatially uniform start is exactly symmetric about midspan, and the
    antisymmetric modes then grow from round-off only: where the symmetric
    state is unstable (around Omega_s = 24) that takes ~400 time units and
    the "steady" record would still be a transient.
    """
    rng = np.random.default_rng(seed)
    return 0.1 * (1.0 + 0.1 * rng.standard_normal(sim.asm.n_wake))


def analyse(job: tuple[float, Args]) -> dict:
    """Record and classify the steady response at one ``Omega_s``."""
    omega, args = job
    p = SystemParams(absorber="none")
    u = omega / p.Omega_0s
    sim = Simulator(p)
    x = sim.initial_state(initial_wake(sim, args.seed))
    sim.advance(x, int(round(args.transient / sim.dt)), u)
    tr = sim.simulate(args.record, u, x0=x, sample_dt=args.sample_dt)
    eta, eta_dot = tr.midspan, midspan_velocity(sim, tr.states)
    q = tr.states[:, midspan_wake_index(sim)]
    sec = poincare_section(tr.t, eta, eta_dot, q)
    n_distinct = distinct_points(np.c_[sec.eta, sec.q], SECTION_RTOL)
    om, amp = spectrum(tr.t, eta)
    peaks = spectral_peaks(om, amp, PEAK_REL)
    lles = [
        largest_lyapunov(
            sim, tr.states[-1].copy(), u, duration=args.lyapunov_time, renorm=args.renorm, seed=s
        )
        for s in (0, 1)
    ]
    lle = float(np.mean([v for v, _ in lles]))
    return {
        "Omega_s": omega,
        "u": u,
        "t": tr.t,
        "eta": eta,
        "eta_dot": eta_dot,
        "section": sec,
        "omega": om,
        "amp": amp,
        "peaks": peaks,
        "n_distinct": n_distinct,
        "n_section": len(sec.t),
        "lle": lle,
        "lle_seeds": [v for v, _ in lles],
        "growth": lles[0][1],
        "class": classify(lle, n_distinct),
        # Midspan sees only the symmetric modes; mode 2 has a node there.
        "modal_rms": np.sqrt(np.mean(tr.states[:, :3] ** 2, axis=0)),
    }


def _section_limits(ax, x: np.ndarray, y: np.ndarray) -> None:
    """Axis spans of at least the "same point" tolerance, so a periodic orbit looks like one.

    Without this, matplotlib zooms into the ~1e-7 interpolation scatter of
    a single Poincare point and draws it as a curve.
    """
    from matplotlib.ticker import MaxNLocator

    for values, setter, axis in ((x, ax.set_xlim, ax.xaxis), (y, ax.set_ylim, ax.yaxis)):
        lo, hi = float(np.min(values)), float(np.max(values))
        half = max(0.55 * (hi - lo), SECTION_RTOL * max(abs(lo), abs(hi)))
        mid = 0.5 * (lo + hi)
        setter(mid - half, mid + half)
        axis.set_major_locator(MaxNLocator(4))


def plot(run: Run, args: Args, points: list[dict]) -> None:
    plt = pyplot()
    from matplotlib.ticker import MaxNLocator

    for i, pt in enumerate(points):
        letter, fig_no = chr(ord("A") + i), 7 + i
        fig, ax = plt.subplots(2, 3, figsize=(13, 7))
        t, eta = pt["t"], pt["eta"]
        show = t >= t[-1] - args.show
        ax[0, 0].plot(t[show], eta[show], lw=0.7)
        ax[0, 0].set(xlabel="tau (after the transient)", ylabel="eta(1/2)", title="time response")
        ax[0, 1].plot(eta, pt["eta_dot"], lw=0.2)
        ax[0, 1].set(xlabel="eta(1/2)", ylabel="eta'(1/2)", title="phase portrait")
        ax[0, 1].xaxis.set_major_locator(MaxNLocator(5))
        sec = pt["section"]
        ax[0, 2].plot(sec.eta, sec.q, ".", ms=3)
        ax[0, 2].set(
            xlabel="eta(1/2) at its maxima",
            ylabel="midspan wake q",
            title=f"Poincare section: {pt['n_distinct']} distinct of {pt['n_section']}",
        )
        _section_limits(ax[0, 2], sec.eta, sec.q)
        ax[1, 0].semilogy(pt["omega"], pt["amp"] + 1e-12, lw=0.7)
        ax[1, 0].set(
            xlim=(0, 4 * pt["Omega_s"]),
            xlabel="angular frequency",
            ylabel="amplitude",
            title=f"spectrum: {len(pt['peaks'])} peaks > {PEAK_REL:g} of max",
        )
        ax[1, 0].axvline(pt["Omega_s"], color="k", ls=":", lw=0.8)
        g = pt["growth"]
        ax[1, 1].plot(g[:, 0], g[:, 1], lw=0.8)
        ax[1, 1].set(
            xlabel="tau", ylabel="accumulated ln(d / d0)", title=f"Benettin: LLE = {pt['lle']:.4f}"
        )
        ax[1, 2].plot(sec.eta[:-1], sec.eta[1:], ".", ms=3)
        ax[1, 2].set(xlabel="max n", ylabel="max n+1", title="return map of the maxima")
        _section_limits(ax[1, 2], sec.eta, sec.eta)
        fig.suptitle(
            f"Fig. {fig_no}, point {letter}: Omega_s = {pt['Omega_s']:g} "
            f"(u = {pt['u']:.3f}), no absorber: {pt['class']}"
        )
        fig.tight_layout()
        run.figure(fig, f"fig{fig_no}_point_{letter}.png")
        run.columns(f"fig{fig_no}_section_{letter}.csv", t=sec.t, eta_max=sec.eta, q_mid=sec.q)


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    with Run(NAME, args) as run:
        points = parallel_map(analyse, [(om, args) for om in args.omegas], args.n_workers())
        plot(run, args, points)
        rows = [
            {
                "point": letter,
                "Omega_s": pt["Omega_s"],
                "u": pt["u"],
                "lyapunov": pt["lle"],
                "lyapunov_seed0": pt["lle_seeds"][0],
                "lyapunov_seed1": pt["lle_seeds"][1],
                "poincare_distinct": pt["n_distinct"],
                "poincare_total": pt["n_section"],
                "spectral_peaks": len(pt["peaks"]),
                "dominant_frequency": pt["omega"][int(np.argmax(pt["amp"]))],
                "max_eta": float(np.abs(pt["eta"]).max()),
                "rms_y1": pt["modal_rms"][0],
                "rms_y2": pt["modal_rms"][1],
                "rms_y3": pt["modal_rms"][2],
                "class": pt["class"],
            }
            for letter, pt in zip(LETTERS, points, strict=False)
        ]
        run.csv("classification.csv", rows)
        run.results = {r["point"]: {k: v for k, v in r.items() if k != "point"} for r in rows}
        run.params = {
            "system": SystemParams(absorber="none").to_dict(),
            "thresholds": {
                "LLE_CHAOS": LLE_CHAOS,
                "SECTION_RTOL": SECTION_RTOL,
                "MAX_PERIOD": MAX_PERIOD,
                "PEAK_REL": PEAK_REL,
            },
        }
    return run


if __name__ == "__main__":
    main()
