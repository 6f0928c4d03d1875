"""Identify an MR damper's parameters on a measured record by least squares.

``fit`` adjusts the parameters of a model (``mr_params.MODELS``) so that
``mr_replay.replay`` of the record matches its measured force, starting from
the published values (``SPENCER_1997``) with ``scipy.optimize.least_squares``
(trust-region reflective, bounds). The residual is the force error over the
RMS of the measured force and the square root of the sample count, so the
cost is half the squared NRMSE. The model is simulated from the window's
start at rest and the first ``skip`` seconds are left out of the residual
(the start-up transient).

Parametrisation (``docs/model.md`` 9.7): every parameter in units of its
starting value; the ones that must be nonnegative bounded below by 0 (``c1a``,
``gamma`` and the filter rates by a small positive floor, since the model
divides by ``c0 + c1`` and saturates ``z`` at ``(A/(gamma+beta))**(1/n)``);
``beta`` as ``beta / gamma`` in [-1, 1], so ``gamma >= |beta|`` (a
dissipative element) holds by construction. ``A`` and ``n`` stay at the
published values: ``A`` is a gauge (``z -> s z`` with ``A -> A/s``,
``alpha -> s alpha``, ``gamma, beta -> s**(n-1) gamma, beta`` leaves the
force unchanged) and a free ``n`` did not lower the NRMSE on the shared
record. Two delays can be fitted alongside: the displacement channel's
behind the force (``mr_replay.shifted``) and the damper's dead time after a
command (``mr_replay.command_schedule``). The Jacobian is by forward differences with each
evaluation's RK4 sub-step counts held at those of the current point, so it
is the derivative of one smooth map.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .. import validation as V
from .mr_params import MODELS, SPENCER_1997, MRDamperParams
from .mr_replay import (
    MAX_LAG,
    SKIP_S,
    Record,
    check_force_varies,
    replay,
    score,
    shifted,
    substep_counts,
)

#: Parameters each model fits; the others (``A``, ``n``, ``v_max``) are held.
FREE = {
    "bouc-wen": ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "x0", "alpha_a", "alpha_b",
                 "gamma", "beta", "eta"),
    "bouc-wen-asym": ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "x0", "alpha_a", "alpha_b",
                      "gamma", "beta", "eta", "eta_fall"),
}  # fmt: skip
#: Bounded below by a small positive floor (times the starting value), not by 0.
_FLOORED = ("c1a", "gamma", "eta", "eta_fall")
_FLOOR = 1e-6
#: Real-valued (no sign bound).
_REAL = ("x0",)
#: Scale of the delays in the fit's variables [s].
_LAG_SCALE = 1e-3
#: Forward-difference step in the fit's (normalised) variables.
_FD_STEP = 1e-6
#: Residual entry of a trial point whose replay fails (an NRMSE of 10).
_FAILED = 10.0


@dataclass(frozen=True)
class FitResult:
    """What ``fit`` found.

    Attributes
    ----------
    params : MRDamperParams
        The identified damper (SI).
    lag, command_lag : float
        The record's channel delays [s] (fitted, or as given).
    nrmse, nrmse_start : float
        NRMSE over the scored part of the window: identified and at the start.
    samples : int
        Samples in the residual.
    nfev, njev : int
        Residual and Jacobian evaluations.
    seconds : float
        Wall time of the fit.
    message : str
        ``least_squares``' stopping reason.
    """

    params: MRDamperParams
    lag: float
    command_lag: float
    nrmse: float
    nrmse_start: float
    samples: int
    nfev: int
    njev: int
    seconds: float
    message: str


def start_params(model: str, start: MRDamperParams | None = None) -> MRDamperParams:
    """The fit's start: ``start``, or the published damper (``eta_fall = eta``: asym model)."""
    V.choice("model", model, MODELS)
    p = SPENCER_1997 if start is None else start
    if model == "bouc-wen-asym" and p.eta_fall is None:
        return p.replace(eta_fall=p.eta)
    if model == "bouc-wen" and p.eta_fall is not None:
        raise ValueError(f"start is a {p.model!r} damper, not a 'bouc-wen' one")
    return p


class _Problem:
    """The residual map from the normalised variables ``theta`` (module docstring)."""

    def __init__(self, record: Record, model: str, start: MRDamperParams, skip: float,
                 lags: dict[str, float], fit_lags: bool) -> None:  # fmt: skip
        self.record, self.start, self.names = record, start, FREE[model]
        self.lag_start = lags
        self.fixed_lags = {} if fit_lags else dict(lags)
        self.free_lags = list(lags) if fit_lags else []
        margin = MAX_LAG if self.free_lags else None
        part = shifted(record, lags["lag"], margin=margin, keep_start=True)
        self.mask = part.t >= part.t[0] + skip
        if np.count_nonzero(self.mask) < 2:
            raise ValueError(f"skip={skip!r} s leaves no samples of the window to fit")
        check_force_varies(part.f[self.mask], "fitted")
        self.margin = margin
        self.scale = np.array([self._scale(n) for n in self.names] + [_LAG_SCALE] * len(
            self.free_lags))  # fmt: skip
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray | None, Record] | None = None

    def _scale(self, name: str) -> float:
        value = abs(getattr(self.start, name))
        if name == "beta":
            return 1.0  # beta / gamma
        return value if value > 0.0 else abs(getattr(SPENCER_1997, name))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for n in self.names:
            # beta / gamma > -1: gamma + beta > 0 keeps z's saturation finite
            lo.append(_FLOOR - 1.0 if n == "beta" else -np.inf if n in _REAL else
                      _FLOOR if n in _FLOORED else 0.0)  # fmt: skip
            hi.append(1.0 if n == "beta" else np.inf)
        # a dead time cannot be negative: the damper does not respond before the command
        lo += [(0.0 if k == "command_lag" else -MAX_LAG) / _LAG_SCALE for k in self.free_lags]
        hi += [MAX_LAG / _LAG_SCALE] * len(self.free_lags)
        return np.array(lo), np.array(hi)

    def theta0(self) -> np.ndarray:
        p = self.start
        th = [p.beta / p.gamma if n == "beta" else getattr(p, n) for n in self.names]
        th += [self.lag_start[k] for k in self.free_lags]
        return np.clip(np.array(th) / self.scale, *self.bounds())

    def decode(self, theta: np.ndarray) -> tuple[MRDamperParams, dict[str, float]]:
        v = theta * self.scale
        k = len(self.names)
        fields = dict(zip(self.names, (float(a) for a in v[:k]), strict=True))
        if "beta" in fields:
            fields["beta"] = fields["beta"] * fields["gamma"]
        lags = {**self.fixed_lags, **dict(zip(self.free_lags, map(float, v[k:]), strict=True))}
        return self.start.replace(**fields), lags

    def _part(self, lags: dict[str, float]) -> Record:
        return shifted(self.record, lags["lag"], margin=self.margin, keep_start=True)

    def residual(self, theta: np.ndarray, counts: np.ndarray | None = None) -> np.ndarray:
        params, lags = self.decode(theta)
        part = self._part(lags)
        m = self.mask
        norm = math.sqrt(np.mean(part.f[m] ** 2) * np.count_nonzero(m))
        try:
            if counts is None:
                counts = substep_counts(params, part.t, part.xd)
            force = replay(params, part, counts=counts, command_lag=lags["command_lag"])
        except (FloatingPointError, ValueError):
            return np.full(np.count_nonzero(m), _FAILED / math.sqrt(np.count_nonzero(m)))
        r = (force[m] - part.f[m]) / norm
        self._cache = (theta.copy(), r, counts, part)
        return r

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        if self._cache is None or not np.array_equal(self._cache[0], theta):
            self.residual(theta)
        th, r0, counts, _ = self._cache
        lo, hi = self.bounds()
        jac = np.empty((r0.size, theta.size))
        for j in range(theta.size):
            step = _FD_STEP * max(1.0, abs(th[j]))
            step = -step if th[j] + step > hi[j] else step
            t1 = th.copy()
            t1[j] += step
            jac[:, j] = (self.residual(t1, counts) - r0) / step
        self._cache = (th, r0, counts, self._cache[3])
        return jac

    @property
    def last_residual(self) -> np.ndarray:
        """The residual at the point of the last ``jacobian``."""
        return self._cache[1]


def fit(
    record: Record,
    model: str = "bouc-wen",
    *,
    start: MRDamperParams | None = None,
    skip: float = SKIP_S,
    lag: float = 0.0,
    command_lag: float = 0.0,
    fit_lags: bool = False,
    max_nfev: int = 200,
    tol: float = 1e-8,
    log: Callable[[str], None] | None = None,
) -> FitResult:
    """Identify ``model``'s parameters on ``record`` (its whole length: window it first).

    ``lag`` / ``command_lag``: the stroke channel's delay and the command's
    dead time (``mr_replay.shifted``, ``mr_replay.replay``), held, or with
    ``fit_lags`` the start of their fit (within ``MAX_LAG``; the dead time >= 0).
    ``tol``: ``least_squares``' ``ftol``, ``xtol`` and ``gtol``. ``log``
    receives one line per Jacobian.
    """
    from scipy.optimize import least_squares

    skip = V.nonnegative("skip", skip)
    max_nfev = V.integer("max_nfev", max_nfev, 1, 100_000)
    tol = V.positive("tol", tol)
    lags = {"lag": V.in_range("lag", lag, -MAX_LAG, MAX_LAG),
            "command_lag": V.in_range("command_lag", command_lag, 0.0, MAX_LAG)}  # fmt: skip
    prob = _Problem(record, model, start_params(model, start), skip, lags,
                    V.boolean("fit_lags", fit_lags))  # fmt: skip
    t0 = time.perf_counter()
    theta0 = prob.theta0()
    start_nrmse = float(np.linalg.norm(prob.residual(theta0)))
    calls = [0]

    def jac(theta: np.ndarray) -> np.ndarray:
        calls[0] += 1
        out = prob.jacobian(theta)
        if log is not None:
            log(f"jacobian {calls[0]}: nrmse {np.linalg.norm(prob.last_residual):.5f}")
        return out

    sol = least_squares(prob.residual, theta0, jac=jac, bounds=prob.bounds(), method="trf",
                        x_scale=1.0, ftol=tol, xtol=tol, gtol=tol, max_nfev=max_nfev)  # fmt: skip
    params, lags = prob.decode(sol.x)
    part = prob._part(lags)
    force = replay(params, part, command_lag=lags["command_lag"])
    got = score(force[prob.mask], part.f[prob.mask])
    return FitResult(params=params, lag=lags.get("lag", 0.0),
                     command_lag=lags.get("command_lag", 0.0), nrmse=got["nrmse"],
                     nrmse_start=start_nrmse, samples=got["samples"], nfev=int(sol.nfev),
                     njev=int(sol.njev or calls[0]), seconds=time.perf_counter() - t0,
                     message=str(sol.message))  # fmt: skip
