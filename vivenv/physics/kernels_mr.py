"""Compiled step of the beam with an MR damper in the absorber (``docs/model.md`` 9.6).

Operator splitting. Over one integration step ``h`` the beam, wake and
absorber take the ETDRK4 step of ``physics.kernels`` with the damper force
held constant (an actuator force ``Fa = -F``: ``-F`` on the absorber mass,
``+F`` on the beam, no dashpot), and the damper's own states ``(z, y, u_f)``
take RK4 sub-steps (``mr_damper.mr_advance``) along the cubic Hermite
interpolant of the stroke between the step's ends. The coupling is a
predictor-corrector (``passes=2``, the default):

1. predictor: the ETDRK4 step with the damper's instantaneous force at the
   start of the step held;
2. the damper advances along the predicted stroke; its mean force over the
   step is ``F_bar`` (the impulse ``h F_bar``);
3. corrector: the ETDRK4 step again from the start, with ``F_bar`` held.

The beam feels exactly the impulse the damper produced along the predicted
motion. ``passes=1`` stops after step 2 (the beam keeps the predictor's
state: the force lags by up to one step). The sub-step count comes from the
stiffness bound at the step's larger end speed (``mr_damper.substeps``'s
formula), so each step is a function of its own state (bit for bit
reproducible). Nothing allocates per step.

Parameters ``p`` (float64 array, ``P_ROWS``): the 15 ``mr_damper.KERNEL_FIELDS``,
then the relaxation coefficient and yield rate of ``stiffness_rate``
(``P_RELAX``, ``P_YIELD``), the sub-step cap ``P_MAX_SUB``, ``passes``
(``P_PASSES``) and the largest command ``P_V_MAX``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import kernels as K
from .model import M_PHI_MID, M_PHI_TMD
from .mr_damper import RK4_STABILITY, SAFETY, MRDamperParams, mr_advance, mr_rates

N_KERNEL = 15  # len(KERNEL_FIELDS)
P_RELAX, P_YIELD, P_MAX_SUB, P_PASSES, P_V_MAX = 15, 16, 17, 18, 19
P_ROWS = 20
#: Damper states: Bouc-Wen ``z``, internal displacement ``y``, filtered command ``u_f``.
MR_Z, MR_Y, MR_U = range(3)
N_MR = 3
#: Largest number of RK4 sub-steps of the damper per integration step (a
#: larger count means a stroke speed far beyond any bounded motion: the step
#: is then taken with the cap and, if it diverges, reported as such).
MAX_SUBSTEPS = 4000
#: Extra outputs of ``advance_mr`` (``out``): mean damper force, work absorbed.
OUT_MEAN_FORCE, OUT_WORK = range(2)


def kernel_params(params: MRDamperParams, passes: int = 2) -> np.ndarray:
    """The ``p`` array of ``advance_mr`` for ``params`` (beam units)."""
    if passes not in (1, 2):
        raise ValueError(f"passes must be 1 or 2, got {passes!r}")
    alpha, c0, c1 = params.coefficients(params.v_max)
    relax = params.n * (params.gamma + abs(params.beta)) * params.z_saturation ** (params.n - 1.0)
    p = np.zeros(P_ROWS)
    p[:N_KERNEL] = params.kernel_args()
    p[P_RELAX] = relax
    p[P_YIELD] = alpha * params.A / (c0 + c1)
    p[P_MAX_SUB] = MAX_SUBSTEPS
    p[P_PASSES] = passes
    p[P_V_MAX] = params.v_max
    return p


@njit(cache=True)
def n_substeps(h, speed, p):
    """``mr_damper.substeps`` in compiled code: RK4 sub-steps for a step ``h`` at ``speed``."""
    # the command filter's rates eta, eta_fall (p[13], p[14]) bound it too (106: below the
    # yield rate for the published damper)
    rate = max(p[P_RELAX] * abs(speed) + p[P_YIELD], max(p[13], p[14]))
    n = math.ceil(h * rate / (SAFETY * RK4_STABILITY))
    return int(min(max(n, 1.0), p[P_MAX_SUB]))


@njit(cache=True)
def stroke_of(x, m):
    """``(stroke, stroke rate)`` of state ``x``: ``zeta - eta(xi_d)`` and its rate."""
    N = m.n_modes
    eta_d = 0.0
    etad_d = 0.0
    for n in range(N):
        eta_d += m.modal[M_PHI_TMD, n] * x[n]
        etad_d += m.modal[M_PHI_TMD, n] * x[N + n]
    return x[m.i_z] - eta_d, x[m.i_z + 1] - etad_d


@njit(cache=True)
def damper_force(x, mr, v, m, p):
    """Instantaneous damper force ``F`` at beam state ``x``, damper state ``mr``, command ``v``."""
    s, sd = stroke_of(x, m)
    _, _, _, f = mr_rates(mr[MR_Z], mr[MR_Y], mr[MR_U], s, sd, v, p[0], p[1], p[2],
                          p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12],
                          p[13], p[14])  # fmt: skip
    return f


@njit(cache=True)
def mr_host_step(x, mr, h, m, u, v, p, ws, xs, S_tol, out):
    """One integration step ``h`` of beam and damper, in place (module docstring).

    ``xs``: scratch of ``n_state``. Writes the mean force and the work
    absorbed over the step into ``out``.
    """
    ns = x.shape[0]
    s0, sd0 = stroke_of(x, m)
    z, y, uf = mr[MR_Z], mr[MR_Y], mr[MR_U]
    _, _, _, f0 = mr_rates(z, y, uf, s0, sd0, v, p[0], p[1], p[2], p[3], p[4], p[5], p[6],
                           p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14])  # fmt: skip
    two = p[P_PASSES] > 1.5
    if two:
        for i in range(ns):
            xs[i] = x[i]
    K.prepare_blocks(x, m, h, ws, S_tol)
    K.etd_step(x, h, m, u, 0.0, -f0, ws)
    s1, sd1 = stroke_of(x, m)
    n_sub = n_substeps(h, max(abs(sd0), abs(sd1)), p)
    z, y, uf, fbar, work = mr_advance(z, y, uf, s0, sd0, s1, sd1, v, h, n_sub, p[0], p[1],
                                      p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10],
                                      p[11], p[12], p[13], p[14])  # fmt: skip
    if two:
        for i in range(ns):
            x[i] = xs[i]
        K.prepare_blocks(x, m, h, ws, S_tol)
        K.etd_step(x, h, m, u, 0.0, -fbar, ws)
    mr[MR_Z], mr[MR_Y], mr[MR_U] = z, y, uf
    out[OUT_MEAN_FORCE] = fbar
    out[OUT_WORK] = work


@njit(cache=True)
def advance_mr(x, mr, n_sub, h, m, u, v, p, ws, xs, stats, out):
    """``kernels.advance`` with the MR damper: ``n_sub`` steps of ``h``, command ``v`` held.

    ``stats`` as ``kernels.advance`` (``ST_MEAN_POWER``: the mean power the
    damper absorbs, from its work; ``ST_MEAN_FORCE_POWER``: 0, no actuator);
    ``out``: ``OUT_MEAN_FORCE`` the mean damper force over the interval,
    ``OUT_WORK`` the work it absorbed. Returns 0, or the 1-based index of the
    step after which the beam or damper state stopped being finite.
    """
    modal = m.modal
    N = m.n_modes
    ns = x.shape[0]
    for i in range(K.N_STATS):
        stats[i] = 0.0
    S_tol = K.refresh_tolerance(m, h)
    fsum = 0.0
    wsum = 0.0
    for step in range(n_sub):
        mr_host_step(x, mr, h, m, u, v, p, ws, xs, S_tol, out)
        ok = math.isfinite(mr[MR_Z]) and math.isfinite(mr[MR_Y]) and math.isfinite(mr[MR_U])
        for i in range(ns):
            if not math.isfinite(x[i]):
                ok = False
                break
        if not ok:
            return step + 1
        fsum += out[OUT_MEAN_FORCE]
        wsum += out[OUT_WORK]
        eta = 0.0
        for n in range(N):
            eta += modal[M_PHI_MID, n] * x[n]
        stats[K.ST_MEAN_ETA2] += eta * eta
        if abs(eta) > stats[K.ST_MAX_ETA]:
            stats[K.ST_MAX_ETA] = abs(eta)
        st, _ = stroke_of(x, m)
        if abs(st) > stats[K.ST_MAX_STROKE]:
            stats[K.ST_MAX_STROKE] = abs(st)
    if n_sub > 0:
        stats[K.ST_MEAN_ETA2] /= n_sub
        stats[K.ST_MEAN_POWER] = wsum / (n_sub * h)
        out[OUT_MEAN_FORCE] = fsum / n_sub
        out[OUT_WORK] = wsum
    return 0
