"""Replay a measured MR-damper record through the model: predicted against measured force.

A record is sampled time ``t``, piston displacement ``x`` (and optionally its
velocity), the command ``v`` and the measured force ``f`` (``mr_record``:
``read_record`` reads a CSV or CSV.gz, ``Record`` holds the arrays in SI;
both re-exported here). ``replay`` drives
the damper with the record's stroke and command and returns the model's force
at the samples:

- the stroke between two samples is the cubic Hermite interpolant of the
  displacements and velocities at its ends (the velocity column, or
  ``numpy.gradient`` of the displacement when the record has none), as the
  environment interpolates the absorber's stroke (``mr_damper.mr_advance``);
- the command is held from one sample to the next (zero-order hold): the
  record's command is a switched voltage, and holding it keeps a switch a
  step rather than a ramp one sample long;
- the damper's states take RK4 sub-steps, as many per sample interval as the
  stiffness bound at the interval's larger speed asks for (the env's rule,
  ``kernels_mr.n_substeps``: each interval is stable by construction), and
  at least ``MIN_SUBSTEPS``: at the record's low speeds the bound allows one
  step per sample, stable but 0.8 % of the RMS force off at a velocity
  reversal under full command (the kink of ``|x' - y'|``); four hold the
  error within 0.15-0.3 % (0.02-0.03 % RMS) of an independent integration;
- the damper starts at rest (``z = 0``, ``y = x[0]``: its internal spring
  relaxed) with the filtered command at ``v[0]``. That start is not the
  record's, so the first moments are a transient (``SKIP_S``).

``score`` compares two forces (NRMSE: the RMS of the error over the RMS of
the measured force). Nothing here imports gymnasium (``docs/model.md`` 9.7).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from numba import njit

from .. import validation as V
from .._numba_cache import drop_stale
from .mr_damper import RK4_STABILITY, SAFETY, _hermite, mr_advance, mr_rates
from .mr_params import MRDamperParams
from .mr_record import (  # noqa: F401 (re-exported: the record is half of a replay)
    DEFAULT_COLUMNS,
    FORCE_UNITS,
    GRID_TOLERANCE,
    LENGTH_UNITS,
    MIN_DURATION,
    TIME_GRIDS,
    Record,
    check_arrays,
    check_force_varies,
    read_record,
    record_from_arrays,
    uniform_time,
)

_HERE = Path(__file__).resolve().parent
# _replay inlines mr_damper's kernels: numba keys its cache on this file only
drop_stale(_HERE, "mr_replay.*.nb[ic]", [_HERE / "mr_damper.py"])

#: Start-up transient left out of scores and fits by default [s]: the model
#: starts at rest, the record does not (``docs/model.md`` 9.7: the published
#: damper's NRMSE over the first 0.5 s and after it differ by 2e-4).
SKIP_S = 0.5
#: Largest channel delay accepted (``shifted``, ``command_schedule``) [s]: 15
#: samples of the shared record.
MAX_LAG = 0.005
#: Fewest RK4 sub-steps per sample interval (accuracy, module docstring).
MIN_SUBSTEPS = 4
#: Largest number of RK4 sub-steps in one sample interval (beyond it the
#: record's speed or the parameters are far outside a damper's range).
MAX_SUBSTEPS = 4000


def rates_bound(params: MRDamperParams) -> tuple[float, float, float]:
    """``(relax, yield, filter)``: the stiffness bound's terms (``kernels_mr.kernel_params``)."""
    alpha, c0, c1 = params.coefficients(params.v_max)
    relax = params.n * (params.gamma + abs(params.beta)) * params.z_saturation ** (params.n - 1.0)
    return relax, alpha * params.A / (c0 + c1), params.filter_rate


def substep_counts(params: MRDamperParams, t: np.ndarray, xd: np.ndarray) -> np.ndarray:
    """RK4 sub-steps per sample interval: the env's rule (module docstring)."""
    relax, yld, filt = rates_bound(params)
    speed = np.maximum(np.abs(xd[:-1]), np.abs(xd[1:]))
    rate = np.maximum(relax * speed + yld, filt)
    n = np.ceil(np.diff(t) * rate / (SAFETY * RK4_STABILITY))
    if np.any(n > MAX_SUBSTEPS):
        raise ValueError(f"the record needs up to {int(n.max())} RK4 sub-steps per sample "
                         f"(> {MAX_SUBSTEPS}): parameters or speeds out of range")  # fmt: skip
    return np.maximum(n, MIN_SUBSTEPS).astype(np.int64)


@njit(cache=True)
def _replay(t, x, xd, va, vb, split, p, counts, z, y, u, out):
    """Force at every sample (module docstring); returns 0 or 1 + the first bad sample.

    Interval ``i`` holds command ``va[i]`` up to fraction ``split[i]`` of it and
    ``vb[i]`` after (``split = 1``: no change inside, ``command_schedule``); a
    split interval is two ``mr_advance`` calls along the same cubic, each with
    the interval's sub-step count.
    """
    c0a, c0b, k0, c1a, c1b, k1, x0 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    aa, ab, gam, bet, A, n, eta, etf = p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14]
    out[0] = mr_rates(z, y, u, x[0], xd[0], va[0], c0a, c0b, k0, c1a, c1b, k1, x0, aa, ab,
                      gam, bet, A, n, eta, etf)[3]  # fmt: skip
    for i in range(t.size - 1):
        h = t[i + 1] - t[i]
        xa, xda, v = x[i], xd[i], va[i]
        if split[i] < 1.0:
            s = split[i]
            xm, xdm = _hermite(s, h, x[i], xd[i], x[i + 1], xd[i + 1])
            z, y, u, _, _ = mr_advance(z, y, u, xa, xda, xm, xdm, v, s * h, counts[i], c0a,
                                       c0b, k0, c1a, c1b, k1, x0, aa, ab, gam, bet, A, n,
                                       eta, etf)  # fmt: skip
            xa, xda, v, h = xm, xdm, vb[i], (1.0 - s) * h
        z, y, u, _, _ = mr_advance(z, y, u, xa, xda, x[i + 1], xd[i + 1], v, h, counts[i],
                                   c0a, c0b, k0, c1a, c1b, k1, x0, aa, ab, gam, bet, A, n,
                                   eta, etf)  # fmt: skip
        f = mr_rates(z, y, u, x[i + 1], xd[i + 1], v, c0a, c0b, k0, c1a, c1b, k1, x0,
                     aa, ab, gam, bet, A, n, eta, etf)[3]  # fmt: skip
        if not math.isfinite(f):
            return i + 2
        out[i + 1] = f
    return 0


def command_schedule(t: np.ndarray, v: np.ndarray, delay: float = 0.0):
    """The held command of each interval when it acts ``delay`` seconds late.

    Returns ``(va, vb, split)``: interval ``i`` holds ``va[i]`` up to fraction
    ``split[i]`` of it, then ``vb[i]`` (``split = 1``: no change inside).
    Without delay that is the zero-order hold, ``va = v[:-1]``. A delay moves
    each change of the command from sample ``k`` to ``t[k] + delay``; the
    command before the record's start is ``v[0]``. At most one change per
    interval is honoured (always so on an even grid).
    """
    delay = V.in_range("command_lag", delay, 0.0, MAX_LAG)
    n = t.size - 1
    if delay == 0.0:
        return v[:-1], v[:-1], np.ones(n)
    k = np.clip(np.searchsorted(t, t[:-1] - delay, side="right") - 1, 0, n)
    va = v[k]
    nxt = np.minimum(k + 1, n)
    when = t[nxt] + delay  # the next change of the delayed command
    inside = (when < t[1:]) & (nxt > k)
    split = np.where(inside, (when - t[:-1]) / np.diff(t), 1.0)
    return va, np.where(inside, v[nxt], va), np.clip(split, 0.0, 1.0)


def replay(
    params: MRDamperParams,
    record: Record,
    *,
    command_lag: float = 0.0,
    counts: np.ndarray | None = None,
    state: tuple[float, float, float] | None = None,
) -> np.ndarray:
    """The model's force [N] at the record's samples (module docstring).

    ``params`` in SI. ``command_lag``: the damper responds that long after
    the recorded command (a dead time, ``command_schedule``). ``counts``:
    sub-steps per interval (default ``substep_counts``; the fit holds them
    fixed while it differentiates). ``state``: ``(z, y, u)`` at the first
    sample (default at rest, ``(0, x[0], v[0])``). FloatingPointError if the
    model's force stops being finite.
    """
    if params.units != "SI":
        raise ValueError(f"params must be in SI units, got units={params.units!r}")
    if counts is None:
        counts = substep_counts(params, record.t, record.xd)
    z, y, u = (0.0, float(record.x[0]), float(record.v[0])) if state is None else state
    va, vb, split = command_schedule(record.t, record.v, command_lag)
    out = np.empty(record.t.size)
    bad = _replay(record.t, record.x, record.xd, va, vb, split, np.array(params.kernel_args()),
                  counts, z, y, u, out)  # fmt: skip
    if bad:
        raise FloatingPointError(f"the model's force is not finite at sample {bad - 1}")
    return out


def score(model: np.ndarray, measured: np.ndarray) -> dict[str, float | int]:
    """``nrmse`` (RMS error / RMS measured), ``peak_error_N`` (largest ``|error|``),
    ``correlation`` (Pearson), ``rms_error_N``, ``rms_measured_N`` and ``samples``."""
    check_force_varies(measured, "scored")
    err = model - measured
    rms = float(np.sqrt(np.mean(measured**2)))
    return {
        "nrmse": float(np.sqrt(np.mean(err**2))) / rms,
        "peak_error_N": float(np.max(np.abs(err))),
        "correlation": float(np.corrcoef(model, measured)[0, 1]),
        "rms_error_N": float(np.sqrt(np.mean(err**2))),
        "rms_measured_N": rms,
        "samples": int(measured.size),
    }


def shifted(record: Record, lag: float, margin: float | None = None,
            keep_start: bool = False) -> Record:  # fmt: skip
    """The record with its stroke channels read ``lag`` seconds later, ``x(t + lag)``.

    ``lag > 0``: the displacement channel lags the force by ``lag`` (a
    sensor's delay, ``docs/model.md`` 9.7). Displacement and velocity are each
    interpolated linearly: the record's velocity is a smoothed derivative, not
    the slope of its displacement samples, and an interpolant that couples
    them (Hermite) adds the difference back at every fractional shift.
    Samples whose shifted time leaves the record are dropped (``margin``,
    default ``|lag|``, at each end); ``keep_start`` keeps the first ones
    instead, with the first sample's stroke (inside the start-up transient
    that fits and scores skip), so the replay starts where the record does.
    """
    lag = V.in_range("lag", lag, -MAX_LAG, MAX_LAG)
    margin = abs(lag) if margin is None else margin
    if margin == 0.0:
        return record
    lo = record.t[0] + (0.0 if keep_start else margin)
    keep = np.flatnonzero((record.t >= lo) & (record.t <= record.t[-1] - margin))
    if keep.size < 2 or record.t[keep[-1]] - record.t[keep[0]] < MIN_DURATION:
        raise ValueError(f"lag {lag!r} s leaves less than {MIN_DURATION} s of the record")
    part = record.rows(int(keep[0]), int(keep[-1]) + 1)
    if lag == 0.0:
        return part
    when = part.t + lag
    return replace(part, x=np.interp(when, record.t, record.x),
                   xd=np.interp(when, record.t, record.xd))  # fmt: skip
