"""Numbers that classify a steady response: Poincare points, spectrum, Lyapunov.

The beam-wake system is autonomous (the wake is self-excited), so a periodic
response is a limit cycle whose period is not known beforehand and is not
the shedding period ``2 pi / Omega_s``. The Poincare section used here is
therefore the classical one for flows: the surface ``eta'(1/2) = 0`` crossed
downwards (each maximum of the midspan deflection), found by interpolation
on the recorded samples. A period-p limit cycle gives p distinct points, a
quasi-periodic (torus) response a closed curve, chaos a scattered set; the
largest Lyapunov exponent (Benettin) is ~0 for the first two and > 0 for
chaos, and is the number that decides "chaotic".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vivenv import _kernels as K
from vivenv.integrate import Simulator
from vivenv.model import M_PHI_MID


@dataclass(frozen=True)
class Section:
    """Downward crossings of ``eta'(1/2) = 0`` (the maxima of ``eta(1/2)``).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Crossing times.
    eta : ndarray, shape (n,)
        ``eta(1/2)`` at the crossings (the local maxima).
    q : ndarray, shape (n,)
        Wake variable nearest midspan at the crossings.
    """

    t: np.ndarray
    eta: np.ndarray
    q: np.ndarray


def poincare_section(t: np.ndarray, eta: np.ndarray, eta_dot: np.ndarray, q: np.ndarray) -> Section:
    """Maxima of ``eta``: sign changes of ``eta_dot`` refined by a parabola.

    The parabola through the three samples around each sign change gives
    the time and value of the maximum to ``O((omega dt)**3)`` (linear
    interpolation of ``eta_dot`` would leave ``O((omega dt)**2)``, about
    1e-3 relative at ``dt = 0.01``, enough to split one periodic point into
    several); ``q`` is read off the same parabola form.
    """
    i = np.nonzero((eta_dot[:-1] > 0.0) & (eta_dot[1:] <= 0.0))[0]
    # The sample nearest the maximum is the centre of the three-point stencil.
    j = np.where(eta[i + 1] > eta[i], i + 1, i)
    j = j[(j >= 1) & (j <= len(eta) - 2)]
    e0, e1, e2 = eta[j - 1], eta[j], eta[j + 1]
    curv = e0 - 2.0 * e1 + e2
    s = np.where(curv != 0.0, 0.5 * (e0 - e2) / np.where(curv != 0.0, curv, 1.0), 0.0)
    s = np.clip(s, -1.0, 1.0)

    def quad(y: np.ndarray) -> np.ndarray:
        y0, y1, y2 = y[j - 1], y[j], y[j + 1]
        return y1 + 0.5 * s * (y2 - y0) + 0.5 * s * s * (y2 - 2.0 * y1 + y0)

    dt = t[1] - t[0] if len(t) > 1 else 0.0
    return Section(t[j] + s * dt, quad(eta), quad(q))


def distinct_points(points: np.ndarray, rel_tol: float = 1e-3) -> int:
    """Number of clusters of ``points`` (shape (n, d)) at a relative tolerance.

    Two points are the same when every coordinate differs by less than
    ``rel_tol`` times that coordinate's overall scale (max |value|).
    Greedy clustering: fine for the few-hundred-point sections used here.
    """
    pts = np.atleast_2d(np.asarray(points, float))
    if pts.shape[0] == 0:
        return 0
    scale = np.maximum(np.max(np.abs(pts), axis=0), 1e-300)
    z = pts / scale
    centres: list[np.ndarray] = []
    for p in z:
        if not any(np.all(np.abs(p - c) < rel_tol) for c in centres):
            centres.append(p)
    return len(centres)


def spectrum(t: np.ndarray, signal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum (Hann window): angular frequencies, amplitudes."""
    s = np.asarray(signal, float) - np.mean(signal)
    dt = float(t[1] - t[0])
    win = np.hanning(len(s))
    amp = 2.0 * np.abs(np.fft.rfft(s * win)) / np.sum(win)
    return 2.0 * math.pi * np.fft.rfftfreq(len(s), dt), amp


def spectral_peaks(omega: np.ndarray, amp: np.ndarray, rel_height: float = 0.01) -> np.ndarray:
    """Angular frequencies of local maxima above ``rel_height`` of the largest."""
    a = amp[1:-1]
    is_peak = (a > amp[:-2]) & (a >= amp[2:]) & (a > rel_height * np.max(amp))
    return omega[1:-1][is_peak]


def largest_lyapunov(
    sim: Simulator,
    x0: np.ndarray,
    u: float,
    *,
    duration: float,
    renorm: float = 1.0,
    d0: float = 1e-8,
    seed: int = 0,
) -> tuple[float, np.ndarray]:
    """Largest Lyapunov exponent by two nearby trajectories (Benettin et al.).

    Both trajectories advance together in one ``advance_batch`` call per
    renormalisation interval; the separation is rescaled to ``d0`` after
    each interval and the log growth accumulated.

    Returns
    -------
    float
        The exponent: slope of the accumulated log growth against time over
        the second half of the run (the first half lets the separation align
        with the most unstable direction, whose transient would otherwise
        bias a plain ``total / time`` by ``O(1 / duration)``).
    ndarray, shape (n_intervals, 2)
        Time and accumulated log growth after each interval.
    """
    if duration <= 0 or renorm <= 0:
        raise ValueError(f"duration and renorm must be > 0, got {duration!r}, {renorm!r}")
    a = sim.asm
    rng = np.random.default_rng(seed)
    v = rng.standard_normal(a.n_state)
    X = np.vstack([x0, x0 + d0 * v / np.linalg.norm(v)])
    ws = K.workspace(a.n_state, a.n_modes, a.D1.shape[0])
    stats = np.zeros((2, K.N_STATS))
    status = np.zeros(2, dtype=np.int64)
    uu, cc, ff = np.full(2, float(u)), np.full(2, sim.params.c), np.zeros(2)
    n_sub = max(1, int(round(renorm / sim.dt)))
    n_int = max(1, int(round(duration / renorm)))
    total = 0.0
    growth = np.empty((n_int, 2))
    for i in range(n_int):
        K.advance_batch(
            X,
            n_sub,
            sim.dt,
            a.modal,
            a.P,
            a.L,
            a.D1,
            a.wq,
            a.scalars,
            uu,
            cc,
            ff,
            ws,
            stats,
            status,
        )
        if np.any(status):
            raise FloatingPointError(f"Lyapunov run diverged at u={u}")
        d = X[1] - X[0]
        dist = float(np.linalg.norm(d))
        total += math.log(dist / d0)
        X[1] = X[0] + d * (d0 / dist)
        growth[i] = (i + 1) * n_sub * sim.dt, total
    half = growth[n_int // 2 :]
    slope = np.polyfit(half[:, 0], half[:, 1], 1)[0] if len(half) > 1 else total / duration
    return float(slope), growth


def midspan_velocity(sim: Simulator, states: np.ndarray) -> np.ndarray:
    """``eta_t(1/2)`` of recorded states, shape ``(n_rec,)``."""
    return states[:, sim.asm.sl_v] @ sim.asm.modal[M_PHI_MID]


def midspan_wake_index(sim: Simulator) -> int:
    """State index of the wake variable nearest midspan."""
    nw = sim.asm.n_wake
    return sim.asm.sl_q.start + min(nw // 2, nw - 1)
