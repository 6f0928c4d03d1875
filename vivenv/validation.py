"""Input validation shared by every layer: one rule per kind of input.

Each check takes the parameter's ``name`` and its ``value``, returns the value
converted (``float`` / ``int`` / tuple) and raises ``TypeError`` for a wrong
type or ``ValueError`` for a wrong value, with a one-line message that names
the parameter, quotes the value and says what is allowed, e.g.
``"dt must be > 0, got -1.0"``. Any real number is accepted as a real number
(Python ``int``/``float``, numpy integer and floating scalars such as
``np.float32``); ``bool`` is not. The checks import only numpy, so the
physics layer, the environments, ``agents`` and the command lines all use
this module.

Size and time inputs have documented upper bounds (``MAX_*`` below) so that a
typo cannot start an hours-long loop or a terabyte allocation.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

#: Largest number of Galerkin modes: the right-hand side costs O(N * Nw) and
#: the converged response needs N ~ 10 (``docs/model.md``, convergence).
MAX_N_MODES = 256
#: Largest number of wake collocation points (32 converge to 0.05 %).
MAX_N_WAKE = 4096
#: Longest simulated time of one call (dimensionless; the first-mode period
#: is about 0.7, so this is over 10^6 periods).
MAX_DURATION = 1.0e6
#: Longest environment warm-up (dimensionless time units).
MAX_WARMUP = 1.0e4
#: Most points of one flow-speed grid.
MAX_SPEEDS = 10_000
#: Highest flow speed of a grid: lock-in sits at u ~ 1; far above it the
#: shedding frequency outruns the integration step.
MAX_FLOW_SPEED = 100.0


def shown(value: Any) -> str:
    """``repr(value)``, with a numpy scalar shown as its number (``0.01``, not
    ``np.float64(0.01)``): what the messages quote."""
    return repr(value.item() if isinstance(value, np.generic) else value)


def real(name: str, value: Any) -> float:
    """``value`` as a finite float (TypeError for non-numbers and bools)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {shown(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {shown(value)}")
    return v


def _upper(name: str, v: float, value: Any, maximum: float | None) -> float:
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum:g}, got {shown(value)}")
    return v


def positive(name: str, value: Any, maximum: float | None = None) -> float:
    """A finite float ``> 0`` (and ``<= maximum`` if given)."""
    v = real(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {shown(value)}")
    return _upper(name, v, value, maximum)


def nonnegative(name: str, value: Any, maximum: float | None = None) -> float:
    """A finite float ``>= 0`` (and ``<= maximum`` if given)."""
    v = real(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {shown(value)}")
    return _upper(name, v, value, maximum)


def in_range(name: str, value: Any, low: float, high: float, *, open_low: bool = False,
             open_high: bool = False) -> float:  # fmt: skip
    """A finite float in ``[low, high]`` (either end open on request)."""
    v = real(name, value)
    below = v <= low if open_low else v < low
    above = v >= high if open_high else v > high
    if below or above:
        lo, hi = ("(" if open_low else "["), (")" if open_high else "]")
        raise ValueError(f"{name} must lie in {lo}{low:g}, {high:g}{hi}, got {shown(value)}")
    return v


def integer(name: str, value: Any, minimum: int | None = None, maximum: int | None = None) -> int:
    """An ``int`` (numpy integers accepted, bools and floats not) within the bounds."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {shown(value)}")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {shown(value)}")
    if maximum is not None and v > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {shown(value)}")
    return v


def boolean(name: str, value: Any) -> bool:
    """A ``bool`` (numpy bools accepted)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {shown(value)}")
    return bool(value)


def choice(name: str, value: Any, allowed: Sequence[str]) -> str:
    """One of the strings ``allowed``."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {shown(value)}")
    return value


def flow_speed(name: str, value: Any) -> float:
    """A flow speed: finite, ``>= 0``."""
    return nonnegative(name, value)


def flow_range(value: Any, name: str = "flow_speed_range") -> tuple[float, float]:
    """A ``(low, high)`` flow-speed range with ``0 <= low <= high``."""
    try:
        low, high = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high), got {shown(value)}") from None
    low = nonnegative(f"{name} low", low)
    high = nonnegative(f"{name} high", high)
    if high < low:
        raise ValueError(f"{name} must have low <= high, got {shown(value)}")
    return low, high


def flow_values(value: Any, name: str = "flow_speed_values") -> tuple[float, ...]:
    """A non-empty sequence of flow speeds ``>= 0``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name} must be a non-empty sequence, got {shown(value)}")
    if len(value) == 0:
        raise ValueError(f"{name} must be a non-empty sequence, got {shown(value)}")
    return tuple(nonnegative(f"{name} entry", v) for v in value)


def parse_speeds(
    text: str, name: str = "speeds", max_count: int = MAX_SPEEDS, max_speed: float = MAX_FLOW_SPEED
) -> tuple[float, ...]:
    """A flow-speed grid from ``"lo:hi:n"`` (``n`` points, ends included) or ``"u1,u2,..."``.

    Values are rounded to 6 decimals (grid points print and hash exactly);
    each must be finite and in ``[0, max_speed]``, at most ``max_count`` of them.
    """
    usage = f"{name} must be 'lo:hi:n' or 'u1,u2,...'"
    if not isinstance(text, str):
        raise TypeError(f"{usage}, got {text!r}")
    try:
        if ":" in text:
            lo, hi, n = text.split(":")
            count = int(n)
            if count < 1:
                raise ValueError(f"{name}: the count n must be >= 1, got {text!r}")
            if count > max_count:
                raise ValueError(f"{name}: the count n must be <= {max_count}, got {text!r}")
            lo_v, hi_v = float(lo), float(hi)
            if not (math.isfinite(lo_v) and math.isfinite(hi_v)):
                raise ValueError(f"{name} must be finite and in [0, {max_speed:g}], got {text!r}")
            values = np.linspace(lo_v, hi_v, count)
        else:
            values = np.array([float(s) for s in text.split(",") if s.strip()])
    except ValueError as err:
        if str(err).startswith(f"{name}:") or str(err).startswith(f"{name} must be finite"):
            raise
        raise ValueError(f"{usage}, got {text!r}") from None
    if values.size == 0:
        raise ValueError(f"{usage}, got {text!r}")
    if values.size > max_count:
        raise ValueError(f"{name} may hold at most {max_count} values, got {values.size}")
    if not np.all(np.isfinite(values)) or np.any(values < 0) or np.any(values > max_speed):
        raise ValueError(f"{name} must be finite and in [0, {max_speed:g}], got {text!r}")
    return tuple(float(u) for u in np.round(values, 6))
