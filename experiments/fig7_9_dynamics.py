"""Seed Figs. 7-9: periodic, quasi-periodic and chaotic steady responses.

Three points of the bare-beam curve of Fig. 6 (``experiments.fig6_frequency_response``,
points A, B, C). At each, the beam starts from rest with the wake near
``q = 0.1`` (a seeded 10 % perturbation per span point, see
``initial_wake``), runs ``transient`` time units, and is then recorded. For each
point the figure shows the steady time response, the phase portrait
``(eta, eta')`` at midspan, the Poincare section (each maximum of
``eta(1/2)``: the section ``eta'(1/2) = 0`` of this autonomous system,
plotted as the maximum against the midspan wake variable), the spectrum,
the Lyapunov run and the return map of the maxima.

The points: A (``Omega_s = 10``) in lock-in; B (11), just past the peak,
where the wake points next to the supports have unlocked from the beam and
oscillate at their own frequency, so the response is a two-frequency torus
whose section is a closed curve (further down the falling side, e.g. at
13, more span points unlock one by one and the section fills an area: a
torus of more than two frequencies); C (24), chaotic.

Each response is classified by numbers, not by eye
(``experiments._dynamics``):

- the largest Lyapunov exponent (Benettin, two trajectories, renormalised
  every ``renorm``, slope over the second half of the run; mean of two
  seeds);
- the 0-1 test for chaos (Gottwald-Melbourne ``K``) on the sequence of
  section maxima, which does not use the exponent: ``K ~ 0`` regular,
  ``K ~ 1`` chaotic. It is not applied to a one-point section (a period-1
  cycle), whose only variation is interpolation round-off;
- the recurrence of the section: the smallest lag ``p <= MAX_PERIOD`` after
  which every section point comes back to within ``RECURRENCE_RTOL``.

The rule (``classify``): chaotic if the exponent exceeds ``LLE_CHAOS`` and
``K > K_CHAOS``; otherwise periodic (period p) if the section recurs;
otherwise quasi-periodic if ``K < K_REGULAR``; anything else, e.g. the
exponent and ``K`` disagreeing, is "undetermined". The spectrum's second
frequency (the strongest peak off the harmonics of the dominant one) and
its ratio to the first are reported for the torus; the distinct section
points in each half of the record show that the record is settled (a
drifting transient gives different counts).

Run: ``python -m experiments.fig7_9_dynamics [--quick] [--out DIR]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from experiments._common import ExperimentArgs, Run, arg, parse_args, pyplot, system_record
from experiments._dynamics import (
    base_frequencies,
    distinct_points,
    largest_lyapunov,
    midspan_velocity,
    midspan_wake_index,
    poincare_section,
    section_period,
    spectral_peaks,
    spectrum,
    zero_one_test,
)
from vivenv import Simulator, SystemParams
from vivenv.sweep import parallel_map

NAME = "fig7_9_dynamics"
#: Exponent above which a response can count as chaotic: 2000 times the
#: |exponent| measured on the periodic and quasi-periodic points (~1e-5, the
#: estimator's noise for an exponent that is exactly 0 on a limit cycle or
#: torus of this autonomous flow), a fifth of the chaotic point's (0.1).
LLE_CHAOS = 0.02
#: 0-1 test: below ``K_REGULAR`` regular, above ``K_CHAOS`` chaotic.
K_REGULAR = 0.1
K_CHAOS = 0.9
#: Relative tolerance of "the same Poincare point" when counting distinct points.
SECTION_RTOL = 2e-3
#: Relative tolerance of the recurrence test: 20 times the round-off scatter
#: of point A's one-point section (5e-6, in the wake coordinate). A torus
#: comes back this close only after thousands of crossings.
RECURRENCE_RTOL = 1e-4
#: Longest section period looked for.
MAX_PERIOD = 32
LETTERS = "ABCDEFGHIJ"
#: Spectral peaks counted above this fraction of the largest.
PEAK_REL = 0.01
#: Second-frequency search: peaks above this fraction of the largest.
SECOND_PEAK_REL = 1e-3
#: Fewest section points the 0-1 test is run on.
ZERO_ONE_MIN = 100
#: Columns of classification.csv that are empty where the number does not
#: exist: ``zero_one_K`` for a one-point section, ``section_period`` for a
#: section that does not recur, ``second_frequency`` and ``frequency_ratio``
#: where no peak off the harmonics of the first reaches ``SECOND_PEAK_REL``
#: and for a chaotic response (a broadband spectrum has no second frequency).
EMPTY_COLUMNS = {
    "classification.csv": ("zero_one_K", "section_period", "second_frequency", "frequency_ratio")
}


@dataclass
class Args(ExperimentArgs):
    """Arguments of the Figs. 7-9 reproduction."""

    omegas: tuple = arg((10.0, 11.0, 24.0), "shedding frequencies Omega_s of points A, B, C")
    transient: float = arg(2000.0, "discarded time before recording")
    record: float = arg(2000.0, "recorded steady time")
    sample_dt: float = arg(0.005, "recording interval (the integrator step: see poincare_section)")
    lyapunov_time: float = arg(3000.0, "length of the Lyapunov run")
    renorm: float = arg(1.0, "renormalisation interval of the Lyapunov run")
    show: float = arg(40.0, "time window drawn in the time-response panels")
    seed: int = arg(0, "seed of the initial wake perturbation")
    QUICK = {"transient": 5.0, "record": 70.0, "lyapunov_time": 6.0, "show": 5.0}


def classify(lle: float, k01: float | None, period: int | None) -> str:
    """The rule of the module docstring (``k01`` None: test not applied)."""
    if lle > LLE_CHAOS:
        return "chaotic" if k01 is not None and k01 > K_CHAOS else "undetermined"
    if period is not None:
        return f"periodic (period {period})"
    if k01 is not None and k01 < K_REGULAR:
        return "quasi-periodic"
    return "undetermined"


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
    points = np.c_[sec.eta, sec.q]
    half = len(sec.t) // 2
    n_distinct = distinct_points(points, SECTION_RTOL)
    period = section_period(points, RECURRENCE_RTOL, MAX_PERIOD)
    k01 = zero_one_test(sec.eta) if n_distinct > 1 and len(sec.t) >= ZERO_ONE_MIN else None
    om, amp = spectrum(tr.t, eta)
    f1, f2 = base_frequencies(om, amp, SECOND_PEAK_REL)
    lles = [
        largest_lyapunov(
            sim, tr.states[-1].copy(), u, duration=args.lyapunov_time, renorm=args.renorm, seed=s
        )
        for s in (0, 1)
    ]
    lle = float(np.mean([v for v, _ in lles]))
    cls = classify(lle, k01, period)
    if cls == "chaotic":
        f2 = None  # a broadband spectrum has no second frequency
    return {
        "Omega_s": omega,
        "u": u,
        "t": tr.t,
        "eta": eta,
        "eta_dot": eta_dot,
        "section": sec,
        "omega": om,
        "amp": amp,
        "peaks": spectral_peaks(om, amp, PEAK_REL),
        "f1": f1,
        "f2": f2,
        "n_distinct": n_distinct,
        "n_distinct_halves": (
            distinct_points(points[:half], SECTION_RTOL),
            distinct_points(points[half:], SECTION_RTOL),
        ),
        "n_section": len(sec.t),
        "period": period,
        "k01": k01,
        "lle": lle,
        "lle_seeds": [v for v, _ in lles],
        "growth": lles[0][1],
        "class": cls,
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
            title=f"spectrum: {len(pt['peaks'])} peaks > {PEAK_REL:g} of max"
            + ("" if pt["f2"] is None else f", f2 / f1 = {pt['f2'] / pt['f1']:.4f}"),
        )
        ax[1, 0].axvline(pt["Omega_s"], color="k", ls=":", lw=0.8)
        g = pt["growth"]
        ax[1, 1].plot(g[:, 0], g[:, 1], lw=0.8)
        ax[1, 1].set(
            xlabel="tau", ylabel="accumulated ln(d / d0)", title=f"Benettin: LLE = {pt['lle']:.2g}"
        )
        ax[1, 2].plot(sec.eta[:-1], sec.eta[1:], ".", ms=3)
        k01 = "not applied" if pt["k01"] is None else f"{pt['k01']:.3f}"
        ax[1, 2].set(xlabel="max n", ylabel="max n+1", title=f"return map; 0-1 test K = {k01}")
        _section_limits(ax[1, 2], sec.eta, sec.eta)
        fig.suptitle(
            f"Fig. {fig_no}, point {letter}: Omega_s = {pt['Omega_s']:g} "
            f"(u = {pt['u']:.3f}), no absorber: {pt['class']}"
        )
        fig.tight_layout()
        run.figure(fig, f"fig{fig_no}_point_{letter}.png")
        run.columns(f"fig{fig_no}_section_{letter}.csv", t=sec.t, eta_max=sec.eta, q_mid=sec.q)


def row(letter: str, pt: dict) -> dict:
    """One line of classification.csv (None: the number does not exist, see EMPTY_COLUMNS)."""
    f2 = pt["f2"]
    return {
        "point": letter,
        "Omega_s": pt["Omega_s"],
        "u": pt["u"],
        "lyapunov": pt["lle"],
        "lyapunov_seed0": pt["lle_seeds"][0],
        "lyapunov_seed1": pt["lle_seeds"][1],
        "zero_one_K": pt["k01"],
        "section_period": pt["period"],
        "poincare_distinct": pt["n_distinct"],
        "poincare_distinct_first_half": pt["n_distinct_halves"][0],
        "poincare_distinct_second_half": pt["n_distinct_halves"][1],
        "poincare_total": pt["n_section"],
        "spectral_peaks": len(pt["peaks"]),
        "dominant_frequency": pt["f1"],
        "second_frequency": f2,
        "frequency_ratio": None if f2 is None else f2 / pt["f1"],
        "max_eta": float(np.abs(pt["eta"]).max()),
        "rms_y1": pt["modal_rms"][0],
        "rms_y2": pt["modal_rms"][1],
        "rms_y3": pt["modal_rms"][2],
        "class": pt["class"],
    }


def main(argv: Sequence[str] | None = None) -> Run:
    args = parse_args(Args, argv, __doc__)
    with Run(NAME, args) as run:
        points = parallel_map(analyse, [(om, args) for om in args.omegas], args.n_workers())
        plot(run, args, points)
        rows = [row(letter, pt) for letter, pt in zip(LETTERS, points, strict=False)]
        run.csv("classification.csv", rows)
        # A number that does not exist (None, an empty cell) is left out of the results.
        run.results = {
            r["point"]: {k: v for k, v in r.items() if k != "point" and v is not None} for r in rows
        }
        run.params = {
            "system": system_record(SystemParams(absorber="none")),
            "thresholds": {
                "LLE_CHAOS": LLE_CHAOS,
                "K_REGULAR": K_REGULAR,
                "K_CHAOS": K_CHAOS,
                "SECTION_RTOL": SECTION_RTOL,
                "RECURRENCE_RTOL": RECURRENCE_RTOL,
                "MAX_PERIOD": MAX_PERIOD,
                "PEAK_REL": PEAK_REL,
                "SECOND_PEAK_REL": SECOND_PEAK_REL,
            },
        }
    return run


if __name__ == "__main__":
    main()
