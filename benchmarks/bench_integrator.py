"""Integrator throughput: simulated time per wall-clock second, warm.

Compares, on the default system at u = 1 (a lock-in point):

- vivenv's ETDRK4 at the default step (exact 2x2 modal blocks);
- a plain explicit RK4 on the same compiled right-hand side, at the largest
  step that stays stable (found by bisection: Kelvin-Voigt sets it);
- scipy ``solve_ivp`` (DOP853, and Radau) on the same RHS over a range of
  tolerances, and the speed-up at matched accuracy: against the loosest
  tolerance whose error is no larger than the default step's.

Also reports each path's error against a tight DOP853 reference and the
compile time of the first call (kept out of the throughput figures).

Run: ``python benchmarks/bench_integrator.py [--duration 20] [--modes 10 20]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from numba import njit

from vivenv import DEFAULT_DT, Simulator, SystemParams, reference_solve
from vivenv.physics import kernels as K


@njit(cache=True)
def rk4_run(x, n, h, m, u, c, ws, k1, k2, k3, k4, tmp):
    """Classical explicit RK4 on the full right-hand side (for comparison)."""
    for _ in range(n):
        K.full_rhs(x, k1, m, u, c, 0.0, ws)
        for i in range(x.size):
            tmp[i] = x[i] + 0.5 * h * k1[i]
        K.full_rhs(tmp, k2, m, u, c, 0.0, ws)
        for i in range(x.size):
            tmp[i] = x[i] + 0.5 * h * k2[i]
        K.full_rhs(tmp, k3, m, u, c, 0.0, ws)
        for i in range(x.size):
            tmp[i] = x[i] + h * k3[i]
        K.full_rhs(tmp, k4, m, u, c, 0.0, ws)
        for i in range(x.size):
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        if not np.isfinite(x[0]):
            return False
    return True


def plain_rk4(sim: Simulator, x0: np.ndarray, duration: float, h: float, u: float):
    a = sim.asm
    x = x0.copy()
    bufs = [np.zeros_like(x) for _ in range(5)]
    n = int(round(duration / h))
    ok = rk4_run(x, n, h, a.kernel, u, sim.params.c, sim._ws, *bufs)
    return x, ok and bool(np.all(np.isfinite(x)))


def stable_rk4_step(sim: Simulator, x0: np.ndarray, u: float) -> float:
    """Largest RK4 step (to 2 %) that stays bounded over 2 time units."""
    lo, hi = 1e-6, DEFAULT_DT
    while hi / lo > 1.02:
        mid = np.sqrt(lo * hi)
        x, ok = plain_rk4(sim, x0, 2.0, mid, u)
        ok = ok and np.max(np.abs(x)) < 1e3
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def timed(fn, repeat=3):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def bench(n_modes: int, duration: float, u: float = 1.0) -> None:
    p = SystemParams(n_modes=n_modes)
    sim = Simulator(p)
    x0 = sim.initial_state()
    x0[0] = 0.02  # a developed-looking start, so all paths see the nonlinearity
    t_c0 = time.perf_counter()
    sim.advance(x0.copy(), 10, u)
    plain_rk4(sim, x0, 10 * 1e-5, 1e-5, u)
    compile_s = time.perf_counter() - t_c0
    print(
        f"\nn_modes = {n_modes}, u = {u}, {duration:g} time units "
        f"(compile/first call {compile_s:.2f} s, cached on disk afterwards)"
    )
    t_eval = np.array([duration])
    ref = reference_solve(p, duration, u, x0, t_eval, rtol=1e-11, atol=1e-13,
                          method="DOP853" if n_modes <= 10 else "Radau")  # fmt: skip
    y_ref = ref.states[-1]
    # error of the modal displacements (what the beam shape is made of)
    scale = np.max(np.abs(y_ref[:n_modes]))

    def err(x):
        return np.max(np.abs(x[:n_modes] - y_ref[:n_modes])) / scale

    n = int(round(duration / sim.dt))
    t_e, x_e = timed(lambda: _etd(sim, x0, n, u))
    h_rk = stable_rk4_step(sim, x0, u) * 0.9
    t_r, (x_r, _) = timed(lambda: plain_rk4(sim, x0, duration, h_rk, u))
    rows = [
        ("ETDRK4 (vivenv)", sim.dt, t_e, err(x_e)),
        ("plain RK4, 0.9 x stable step", h_rk, t_r, err(x_r)),
    ]
    e_fast = err(x_e)
    matched = {}
    for method in ("DOP853", "Radau"):
        if method == "DOP853" and n_modes > 10:
            continue  # explicit: the Kelvin-Voigt stiffness makes it crawl
        for rtol in (1e-3, 1e-4, 1e-5, 1e-6):
            t_s, sol = timed(lambda m=method, r=rtol: reference_solve(
                p, duration, u, x0, t_eval, rtol=r, atol=r * 1e-3, method=m), repeat=1)  # fmt: skip
            e_s = err(sol.states[-1])
            rows.append((f"solve_ivp {method} rtol {rtol:g}", float("nan"), t_s, e_s))
            if e_s <= e_fast and method not in matched:
                matched[method] = (rtol, t_s)
    print(f"{'path':34s} {'step':>10s} {'wall s':>9s} {'sim-time/s':>11s} {'speed-up':>9s} "
          f"{'rel. error':>11s}")  # fmt: skip
    for name, h, t, e in rows:
        print(f"{name:34s} {h:10.2e} {t:9.4f} {duration / t:11.1f} {t / t_e:8.1f}x {e:11.2e}")
    for method, (rtol, t_s) in matched.items():
        print(
            f"at matched accuracy (error <= {e_fast:.1e}): solve_ivp {method} needs rtol "
            f"{rtol:g}, {t_s / t_e:.0f}x the ETDRK4 time"
        )


def _etd(sim, x0, n, u):
    x = x0.copy()
    sim.advance(x, n, u)
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--modes", type=int, nargs="+", default=[10, 20])
    args = ap.parse_args()
    for n in args.modes:
        bench(n, args.duration)


if __name__ == "__main__":
    main()
