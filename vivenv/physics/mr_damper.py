"""Magnetorheological (MR) damper: the modified Bouc-Wen model of Spencer et al. (1997).

Spencer, Dyke, Sain & Carlson (1997), "Phenomenological model for
magnetorheological dampers", J. Eng. Mech. 123(3), 230-238. Piston
displacement ``x``, internal displacement ``y``, evolutionary variable ``z``,
filtered command ``u``, command voltage ``v``::

    F  = c1 y' + k1 (x - x0)
    y' = [alpha z + c0 x' + k0 (x - y)] / (c0 + c1)
    z' = -gamma |x' - y'| z |z|^(n-1) - beta (x' - y') |z|^n + A (x' - y')
    alpha = alpha_a + alpha_b u,   c0 = c0a + c0b u,   c1 = c1a + c1b u
    u' = -eta (u - v)

Layers (``docs/model.md``, section 9): the parameters (``MRDamperParams``,
dimensional SI or in the beam's units; ``vivenv.physics.mr_params``,
re-exported here), one compiled right-hand side
(``mr_rates``, scalar arguments, for inlining into a compiled step), the
paper's sinusoidal test (``simulate_sinusoid``: fixed-step RK4 in numba, or
``scipy.integrate.solve_ivp`` as the reference) and the loop measures
(peak force, energy per cycle, equivalent viscous damping). The scaling to
the beam's units is ``vivenv.physics.mr_scaling`` (``dimensionless_mr``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import validation as V
from .mr_params import (
    KERNEL_FIELDS,
    SPENCER_1997,
    SPENCER_TEST_AMPLITUDE,
    SPENCER_TEST_FREQUENCY_HZ,
    SPENCER_TEST_VOLTAGES,
    MRDamperParams,
)

__all__ = [
    "KERNEL_FIELDS", "MAX_STEPS", "RK4_STABILITY", "SAFETY", "SPENCER_1997",
    "SPENCER_TEST_AMPLITUDE", "SPENCER_TEST_FREQUENCY_HZ", "SPENCER_TEST_VOLTAGES",
    "Loop", "MRDamperParams", "default_step", "mr_advance", "mr_rates",
    "simulate_sinusoid", "substeps",
]  # fmt: skip

#: RK4's stability interval on the negative real axis, |h lambda| < 2.785.
RK4_STABILITY = 2.785
#: Fraction of the RK4 stability limit used by the default step.
SAFETY = 0.5
#: Largest number of RK4 steps of one sinusoidal test.
MAX_STEPS = 20_000_000


@njit(cache=True)
def mr_rates(z, y, u, x, xd, v, c0a, c0b, k0, c1a, c1b, k1, x0, alpha_a, alpha_b,
             gamma, beta, A, n, eta, eta_fall):  # fmt: skip
    """Rates ``(z', y', u')`` and force ``F`` of the modified Bouc-Wen damper.

    Scalars only, no allocation: meant to be inlined into a compiled step.
    ``x, xd``: piston displacement and velocity; ``v``: command; the
    parameters in the order of ``KERNEL_FIELDS``. ``F`` is the force the
    damper exerts on the piston's driver (positive opposing ``x' > 0`` in
    the post-yield regime); the power it absorbs is ``F * xd``. The command
    filter's rate is ``eta`` while ``v >= u`` and ``eta_fall`` below (equal
    for the published model: the same arithmetic either way).
    """
    alpha = alpha_a + alpha_b * u
    c0 = c0a + c0b * u
    c1 = c1a + c1b * u
    yd = (alpha * z + c0 * xd + k0 * (x - y)) / (c0 + c1)
    d = xd - yd
    az = abs(z)
    if n == 2.0:
        azn1 = az
    else:
        azn1 = az ** (n - 1.0)
    zd = -gamma * abs(d) * z * azn1 - beta * d * az * azn1 + A * d
    ud = -(eta if v >= u else eta_fall) * (u - v)
    return zd, yd, ud, c1 * yd + k1 * (x - x0)


@njit(cache=True)
def _hermite(s, h, x0, xd0, x1, xd1):
    """Cubic Hermite interpolant on a step ``h`` at ``s`` in [0, 1]: value and rate."""
    x = ((2.0 * s - 3.0) * s * s + 1.0) * x0 + ((s - 2.0) * s + 1.0) * s * h * xd0 \
        + (3.0 - 2.0 * s) * s * s * x1 + (s - 1.0) * s * s * h * xd1  # fmt: skip
    xd = 6.0 * (s - 1.0) * s * (x0 - x1) / h + ((3.0 * s - 4.0) * s + 1.0) * xd0 \
        + (3.0 * s - 2.0) * s * xd1  # fmt: skip
    return x, xd


@njit(cache=True)
def mr_advance(z, y, u, x0, xd0, x1, xd1, v, h, n_sub, c0a, c0b, k0, c1a, c1b, k1, x0s,
               alpha_a, alpha_b, gamma, beta, A, n, eta, eta_fall):  # fmt: skip
    """Advance the damper over one step ``h`` of a host integrator, in ``n_sub`` RK4 sub-steps.

    The stroke is the cubic Hermite interpolant of its values and rates at
    the ends of the step (``x0, xd0`` and ``x1, xd1``); the command ``v`` is
    held. Returns ``(z, y, u, f_mean, work)``: the new state, the mean force
    over the step (the host's impulse is ``h * f_mean``) and the work done
    on the damper, both by the sub-steps' RK4 (Simpson) weights. Needs
    ``h / n_sub`` inside RK4's stability limit (``substeps``). ``x0s`` is
    the kernel parameter ``x0``. Scalars only, no allocation.
    """
    p = (c0a, c0b, k0, c1a, c1b, k1, x0s, alpha_a, alpha_b, gamma, beta, A, n, eta, eta_fall)
    hs = h / n_sub
    impulse = 0.0
    work = 0.0
    for i in range(n_sub):
        xa, xda = _hermite(i / n_sub, h, x0, xd0, x1, xd1)
        xm, xdm = _hermite((i + 0.5) / n_sub, h, x0, xd0, x1, xd1)
        xe, xde = _hermite((i + 1.0) / n_sub, h, x0, xd0, x1, xd1)
        z1, y1, u1, f1 = mr_rates(z, y, u, xa, xda, v, *p)
        z2, y2, u2, f2 = mr_rates(z + 0.5 * hs * z1, y + 0.5 * hs * y1, u + 0.5 * hs * u1,
                                  xm, xdm, v, *p)  # fmt: skip
        z3, y3, u3, f3 = mr_rates(z + 0.5 * hs * z2, y + 0.5 * hs * y2, u + 0.5 * hs * u2,
                                  xm, xdm, v, *p)  # fmt: skip
        z4, y4, u4, f4 = mr_rates(z + hs * z3, y + hs * y3, u + hs * u3, xe, xde, v, *p)
        z += hs / 6.0 * (z1 + 2.0 * z2 + 2.0 * z3 + z4)
        y += hs / 6.0 * (y1 + 2.0 * y2 + 2.0 * y3 + y4)
        u += hs / 6.0 * (u1 + 2.0 * u2 + 2.0 * u3 + u4)
        impulse += hs / 6.0 * (f1 + 2.0 * f2 + 2.0 * f3 + f4)
        work += hs / 6.0 * (f1 * xda + 2.0 * (f2 + f3) * xdm + f4 * xde)
    return z, y, u, impulse / h, work


def substeps(params: MRDamperParams, h: float, velocity: float) -> int:
    """Sub-steps of ``mr_advance`` for a host step ``h`` at stroke speed ``velocity``.

    ``ceil(h * stiffness_rate / (SAFETY * RK4_STABILITY))``: the estimated
    stiffness at that speed and full command, half RK4's stability interval.
    """
    rate = params.stiffness_rate(abs(velocity), params.v_max)
    return max(1, math.ceil(h * rate / (SAFETY * RK4_STABILITY)))


@njit(cache=True)
def _rk4_sinusoid(amplitude, omega, v, h, n_steps, every, z0, y0, u0, p, out):
    """RK4 under ``x = amplitude sin(omega t)``; writes every ``every``-th state.

    ``p``: the 15 kernel parameters; ``out`` (n_steps // every + 1, 5):
    rows ``(t, z, y, u, F)``. Returns the index of the first non-finite
    step (0 if none).
    """
    c0a, c0b, k0, c1a, c1b, k1, x0 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    aa, ab, gam, bet, A, n, eta, etf = p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14]
    z, y, u = z0, y0, u0
    row = 0
    for i in range(n_steps + 1):
        t = i * h
        x = amplitude * math.sin(omega * t)
        xd = amplitude * omega * math.cos(omega * t)
        k1z, k1y, k1u, f = mr_rates(z, y, u, x, xd, v, c0a, c0b, k0, c1a, c1b, k1, x0,
                                    aa, ab, gam, bet, A, n, eta, etf)  # fmt: skip
        if i % every == 0:
            out[row, 0], out[row, 1], out[row, 2], out[row, 3], out[row, 4] = t, z, y, u, f
            row += 1
        if i == n_steps:
            break
        tm, te = t + 0.5 * h, t + h
        xm, xdm = amplitude * math.sin(omega * tm), amplitude * omega * math.cos(omega * tm)
        xe, xde = amplitude * math.sin(omega * te), amplitude * omega * math.cos(omega * te)
        k2z, k2y, k2u, _ = mr_rates(z + 0.5 * h * k1z, y + 0.5 * h * k1y, u + 0.5 * h * k1u,
                                    xm, xdm, v, c0a, c0b, k0, c1a, c1b, k1, x0,
                                    aa, ab, gam, bet, A, n, eta, etf)  # fmt: skip
        k3z, k3y, k3u, _ = mr_rates(z + 0.5 * h * k2z, y + 0.5 * h * k2y, u + 0.5 * h * k2u,
                                    xm, xdm, v, c0a, c0b, k0, c1a, c1b, k1, x0,
                                    aa, ab, gam, bet, A, n, eta, etf)  # fmt: skip
        k4z, k4y, k4u, _ = mr_rates(z + h * k3z, y + h * k3y, u + h * k3u,
                                    xe, xde, v, c0a, c0b, k0, c1a, c1b, k1, x0,
                                    aa, ab, gam, bet, A, n, eta, etf)  # fmt: skip
        z += h / 6.0 * (k1z + 2.0 * k2z + 2.0 * k3z + k4z)
        y += h / 6.0 * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
        u += h / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u)
        if not (math.isfinite(z) and math.isfinite(y) and math.isfinite(u)):
            return i + 1
    return 0


@dataclass(frozen=True)
class Loop:
    """One steady cycle of the sinusoidal test, closed (first sample repeated at the end).

    Attributes
    ----------
    t, x, velocity, force, z, y, u : ndarray, shape (samples + 1,)
        Time, piston displacement ``A sin(omega t)`` and velocity, damper
        force, and the internal states, in the units of the parameters.
    amplitude, omega, command : float
        Stroke amplitude, angular frequency, constant command [V].
    """

    t: np.ndarray
    x: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    z: np.ndarray
    y: np.ndarray
    u: np.ndarray
    amplitude: float
    omega: float
    command: float

    @property
    def force_max(self) -> float:
        return float(np.max(self.force))

    @property
    def force_min(self) -> float:
        return float(np.min(self.force))

    @property
    def peak_force(self) -> float:
        """``max |F|`` over the cycle."""
        return float(np.max(np.abs(self.force)))

    @property
    def energy(self) -> float:
        """Energy dissipated per cycle, ``closed integral of F dx = integral F x' dt``.

        Trapezoid rule on the closed, evenly sampled cycle: the periodic
        rectangle rule, exact to rounding for a band-limited integrand.
        """
        return float(np.trapezoid(self.force * self.velocity, self.t))

    @property
    def equivalent_damping(self) -> float:
        """Viscous ``c`` dissipating the same energy: ``E / (pi omega A**2)``."""
        return self.energy / (math.pi * self.omega * self.amplitude**2)


def default_step(params: MRDamperParams, amplitude: float, omega: float, command: float) -> float:
    """RK4 step: ``SAFETY`` times the stability limit at the test's peak piston speed."""
    rate = params.stiffness_rate(amplitude * omega, max(command, 0.0))
    return SAFETY * RK4_STABILITY / rate


def simulate_sinusoid(
    params: MRDamperParams,
    amplitude: float,
    omega: float,
    command: float,
    *,
    cycles: int = 3,
    samples: int = 400,
    method: str = "rk4",
    h: float | None = None,
    u0: float | None = None,
    rtol: float = 1e-10,
) -> Loop:
    """The paper's test: prescribed ``x = amplitude sin(omega t)`` at a constant command.

    Starts at rest (``z = y = 0``) with the filtered command at ``u0``
    (default ``command``: the constant-voltage tests hold the voltage long
    before the record), runs ``cycles`` periods and returns the last one,
    sampled at ``samples`` points per period.

    Parameters
    ----------
    method : str
        ``"rk4"``: fixed-step classical RK4 in numba (``h``, default
        ``default_step``, rounded down to a whole number of steps per
        sample). ``"Radau"``, ``"LSODA"``, ``"BDF"`` or ``"DOP853"``:
        ``scipy.integrate.solve_ivp`` at relative tolerance ``rtol`` (absolute
        tolerances ``rtol`` times ``z_saturation``, ``amplitude`` and ``v_max``).
    """
    amplitude = V.positive("amplitude", amplitude)
    omega = V.positive("omega", omega)
    command = V.in_range("command", command, 0.0, params.v_max)
    cycles = V.integer("cycles", cycles, 1, 10_000)
    samples = V.integer("samples", samples, 8, 100_000)
    u_start = command if u0 is None else V.in_range("u0", u0, 0.0, params.v_max)
    period = 2.0 * math.pi / omega
    if method == "rk4":
        h = default_step(params, amplitude, omega, command) if h is None else V.positive("h", h)
        every = max(1, math.ceil(period / samples / h))
        h = period / (samples * every)
        n_steps = cycles * samples * every
        if n_steps > MAX_STEPS:
            raise ValueError(f"h={h!r} needs {n_steps} steps, more than {MAX_STEPS}")
        out = np.empty((n_steps // every + 1, 5))
        p = np.array(params.kernel_args())
        status = _rk4_sinusoid(amplitude, omega, command, h, n_steps, every,
                               0.0, 0.0, u_start, p, out)  # fmt: skip
        if status:
            raise FloatingPointError(f"RK4 diverged at step {status} with h={h!r}")
        rows = out[-(samples + 1) :]
        t, z, y, u, force = rows.T
    else:
        t, z, y, u, force = _solve_ivp(params, amplitude, omega, command, cycles, samples,
                                       method, rtol, u_start)  # fmt: skip
    x = amplitude * np.sin(omega * t)
    xd = amplitude * omega * np.cos(omega * t)
    return Loop(t.copy(), x, xd, force.copy(), z.copy(), y.copy(), u.copy(),
                amplitude, omega, command)  # fmt: skip


def _solve_ivp(params, amplitude, omega, command, cycles, samples, method, rtol, u_start):
    from scipy.integrate import solve_ivp

    V.choice("method", method, ("rk4", "Radau", "LSODA", "BDF", "DOP853"))
    args = params.kernel_args()
    fn = mr_rates.py_func  # the same formula, without numba dispatch from Python

    def rhs(t, s):
        x = amplitude * math.sin(omega * t)
        xd = amplitude * omega * math.cos(omega * t)
        zd, yd, ud, _ = fn(s[0], s[1], s[2], x, xd, command, *args)
        return [zd, yd, ud]

    period = 2.0 * math.pi / omega
    t_eval = (cycles - 1) * period + np.linspace(0.0, period, samples + 1)
    atol = rtol * np.array([params.z_saturation, amplitude, params.v_max])
    sol = solve_ivp(rhs, (0.0, cycles * period), [0.0, 0.0, u_start], method=method,
                    t_eval=t_eval, rtol=rtol, atol=atol)  # fmt: skip
    if not sol.success:
        raise FloatingPointError(f"solve_ivp ({method}) failed: {sol.message}")
    z, y, u = sol.y
    x = amplitude * np.sin(omega * t_eval)
    xd = amplitude * omega * np.cos(omega * t_eval)
    force = np.array([fn(z[i], y[i], u[i], x[i], xd[i], command, *args)[3]
                      for i in range(t_eval.size)])  # fmt: skip
    return t_eval, z, y, u, force
