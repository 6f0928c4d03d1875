"""Replay a measured MR-damper record through the model: predicted against measured force.

A record is sampled time ``t``, piston displacement ``x`` (and optionally its
velocity), the command ``v`` and the measured force ``f`` (``read_record``
reads a CSV or CSV.gz; ``Record`` holds the arrays in SI). ``replay`` drives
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

import gzip
import hashlib
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numba import njit

from .. import validation as V
from .mr_damper import RK4_STABILITY, SAFETY, mr_advance, mr_rates
from .mr_params import MRDamperParams

#: Column names of the shared record (``../shared/data/mr-damper/README.md``).
DEFAULT_COLUMNS = {"time": "time_s", "displacement": "displacement_cm",
                   "velocity": "velocity_cm_per_s", "command": "command_V",
                   "force": "force_N"}  # fmt: skip
#: Metres per length unit, by the unit's name (also read from a column's suffix).
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
#: Newtons per force unit.
FORCE_UNITS = {"N": 1.0, "kN": 1000.0}
#: Shortest record (and window) accepted [s].
MIN_DURATION = 0.1
#: Start-up transient left out of scores and fits by default [s]: the model
#: starts at rest, the record does not (``docs/model.md`` 9.7: the published
#: damper's NRMSE over the first 0.5 s and after it differ by 2e-4).
SKIP_S = 0.5
#: ``read_record``'s time grids, and how far (in mean sample steps) the stamps
#: may lie from the even grid for ``"auto"`` to take it.
TIME_GRIDS = ("auto", "uniform", "stamps")
GRID_TOLERANCE = 0.4
#: Largest channel delay accepted (``shifted``, ``command_schedule``) [s]: 15
#: samples of the shared record.
MAX_LAG = 0.005
#: Fewest RK4 sub-steps per sample interval (accuracy, module docstring).
MIN_SUBSTEPS = 4
#: Largest number of RK4 sub-steps in one sample interval (beyond it the
#: record's speed or the parameters are far outside a damper's range).
MAX_SUBSTEPS = 4000


@dataclass(frozen=True)
class Record:
    """A measured record in SI: time [s], displacement [m], velocity [m/s], command [V], force [N].

    Attributes
    ----------
    t, x, xd, v, f : ndarray, shape (samples,)
    path : str
        Where it was read from ("" for arrays).
    sha256 : str
        SHA-256 of the file's bytes as stored ("" for arrays).
    velocity_source : str
        ``"column"`` (the record's velocity) or ``"gradient"`` (of ``x``).
    time_source : str
        ``"stamps"`` (the time column) or ``"uniform"`` (``uniform_time``).
    """

    t: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    v: np.ndarray
    f: np.ndarray
    path: str = ""
    sha256: str = ""
    velocity_source: str = "column"
    time_source: str = "stamps"

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def window(self, t0: float | None, t1: float | None) -> Record:
        """The samples with ``t0 <= t <= t1`` (None: the record's end); ValueError outside it."""
        lo = self.t[0] if t0 is None else V.real("window start", t0)
        hi = self.t[-1] if t1 is None else V.real("window end", t1)
        if not self.t[0] <= lo < hi <= self.t[-1]:
            raise ValueError(f"window {lo:g}:{hi:g} s must lie inside the record "
                             f"{self.t[0]:g}:{self.t[-1]:g} s with start < end")  # fmt: skip
        i0, i1 = np.searchsorted(self.t, lo), np.searchsorted(self.t, hi, side="right")
        if self.t[i1 - 1] - self.t[i0] < MIN_DURATION:
            raise ValueError(f"window {lo:g}:{hi:g} s is shorter than {MIN_DURATION} s")
        return self.rows(i0, i1)

    def rows(self, i0: int, i1: int) -> Record:
        """Samples ``i0:i1``."""
        s = slice(i0, i1)
        return replace(self, t=self.t[s], x=self.x[s], xd=self.xd[s], v=self.v[s], f=self.f[s])


def check_arrays(t, x, v, f, xd=None) -> tuple[np.ndarray, ...]:
    """The arrays as float64, validated: ValueError naming the first problem.

    Equal lengths, finite values, strictly increasing time, at least
    ``MIN_DURATION`` long. ``xd=None``: ``numpy.gradient(x, t)``.
    """
    names = ("time", "displacement", "command", "force", "velocity")
    arrays = [np.asarray(a, dtype=np.float64) for a in (t, x, v, f)]
    if xd is not None:
        arrays.append(np.asarray(xd, dtype=np.float64))
    for name, a in zip(names, arrays, strict=False):
        if a.ndim != 1 or a.size != arrays[0].size:
            raise ValueError(f"{name} must be 1-D with as many samples as time, "
                             f"got shape {a.shape}")  # fmt: skip
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ValueError(f"{name} has {bad.size} non-finite value(s), the first at "
                             f"sample {bad[0]} ({a[bad[0]]!r})")  # fmt: skip
    t = arrays[0]
    if t.size < 2:
        raise ValueError(f"the record needs at least 2 samples, got {t.size}")
    step = np.diff(t)
    if np.any(step <= 0.0):
        i = int(np.flatnonzero(step <= 0.0)[0])
        raise ValueError(f"time must increase strictly: sample {i + 1} ({t[i + 1]!r} s) "
                         f"does not follow {t[i]!r} s")  # fmt: skip
    if t[-1] - t[0] < MIN_DURATION:
        raise ValueError(f"the record lasts {t[-1] - t[0]:g} s, less than {MIN_DURATION} s")
    if xd is None:
        arrays.append(np.gradient(arrays[1], t))
    return tuple(arrays)


def record_from_arrays(t, x, v, f, xd=None, **meta: str) -> Record:
    """A ``Record`` (SI arrays) after ``check_arrays``."""
    t, x, v, f, xd_ = check_arrays(t, x, v, f, xd)
    source = "column" if xd is not None else "gradient"
    return Record(t, x, xd_, v, f, velocity_source=meta.pop("velocity_source", source), **meta)


def _unit_of(column: str, units: dict[str, float], given: str | None, what: str) -> float:
    """Scale of a column: the given unit, else the one its name ends with (``_cm``, ...)."""
    if given is not None:
        return units[V.choice(f"{what} unit", given, tuple(units))]
    head = column.split("_per_")[0]
    for name in sorted(units, key=len, reverse=True):
        if head.endswith("_" + name) or head == name:
            return units[name]
    raise ValueError(f"cannot tell the {what} unit of column {column!r} from its name; "
                     f"give it ({', '.join(units)})")  # fmt: skip


def read_record(
    path: str | Path,
    *,
    columns: dict[str, str | None] | None = None,
    length_unit: str | None = None,
    force_unit: str | None = None,
    time_grid: str = "auto",
) -> Record:
    """Read a CSV or CSV.gz record (header row, comma separated) into SI.

    ``columns`` overrides ``DEFAULT_COLUMNS`` (``"velocity": None``: the record
    has none, use the gradient of the displacement). Units come from
    ``length_unit`` / ``force_unit`` or the column names' suffixes.
    ``time_grid`` (``uniform_time``): ``"stamps"`` uses the time column as
    written, ``"uniform"`` the even grid between its first and last stamps,
    ``"auto"`` the even grid if every stamp lies within ``GRID_TOLERANCE``
    sample steps of it (stamps rounded when written), else the stamps. Every
    problem (unreadable file, missing column, non-finite value, time not
    increasing, record too short) is a ValueError with one line.
    """
    V.choice("time_grid", time_grid, TIME_GRIDS)
    cols = {**DEFAULT_COLUMNS, **(columns or {})}
    raw, text = _read_bytes(path)
    lines = text.decode("utf-8", errors="replace").splitlines()
    if not lines:
        raise ValueError(f"record {str(path)!r} is empty")
    header = [h.strip() for h in lines[0].split(",")]
    wanted = {k: c for k, c in cols.items() if c is not None}
    missing = [c for c in wanted.values() if c not in header]
    if missing:
        raise ValueError(f"record {str(path)!r} has no column(s) {missing}; it has {header}")
    try:
        data = np.loadtxt(lines[1:], delimiter=",", ndmin=2,
                          usecols=[header.index(c) for c in wanted.values()])  # fmt: skip
    except ValueError as err:
        raise ValueError(f"record {str(path)!r}: {str(err).splitlines()[0]}") from None
    if data.shape[0] < 2:
        raise ValueError(f"record {str(path)!r} has {data.shape[0]} data row(s), needs >= 2")
    got = dict(zip(wanted, data.T, strict=True))
    length = _unit_of(cols["displacement"], LENGTH_UNITS, length_unit, "length")
    force = _unit_of(cols["force"], FORCE_UNITS, force_unit, "force")
    xd = got["velocity"] * length if "velocity" in got else None
    try:
        rec = record_from_arrays(got["time"], got["displacement"] * length, got["command"],
                                 got["force"] * force, xd, path=str(path),
                                 sha256=hashlib.sha256(raw).hexdigest())  # fmt: skip
    except ValueError as err:
        raise ValueError(f"record {str(path)!r}: {err}") from None
    return uniform_time(rec, time_grid)


def uniform_time(record: Record, time_grid: str = "auto") -> Record:
    """The record on the even time grid between its first and last stamps (``read_record``).

    Why: a time column written with a fixed number of digits (the shared
    record's: 0.3 and 0.4 ms steps of a 0.3328 ms sampling) puts a rounding
    error of up to a sixth of a step into every interval length, which the
    stroke's interpolant and the damper's step then carry.
    """
    V.choice("time_grid", time_grid, TIME_GRIDS)
    t = record.t
    grid = t[0] + np.arange(t.size) * ((t[-1] - t[0]) / (t.size - 1))
    grid[-1] = t[-1]
    if time_grid == "stamps":
        return record
    off = float(np.max(np.abs(t - grid))) / ((t[-1] - t[0]) / (t.size - 1))
    if time_grid == "auto" and off > GRID_TOLERANCE:
        return record
    xd = record.xd
    if record.velocity_source == "gradient":
        xd = np.gradient(record.x, grid)
    return replace(record, t=grid, xd=xd, time_source="uniform")


def _read_bytes(path: str | Path) -> tuple[bytes, bytes]:
    """The file's bytes as stored (hashed) and as text (gunzipped if gzip)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as err:
        raise ValueError(f"cannot read record {str(path)!r}: {err.strerror or err}") from None
    if raw[:2] != b"\x1f\x8b":
        return raw, raw
    try:
        return raw, gzip.decompress(raw)
    except (EOFError, OSError) as err:
        raise ValueError(f"record {str(path)!r} is not a readable gzip file: {err}") from None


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
def _hermite_point(s, h, x0, xd0, x1, xd1):
    """The stroke's cubic Hermite interpolant at fraction ``s`` of a step ``h``."""
    x = ((2.0 * s - 3.0) * s * s + 1.0) * x0 + ((s - 2.0) * s + 1.0) * s * h * xd0 \
        + (3.0 - 2.0 * s) * s * s * x1 + (s - 1.0) * s * s * h * xd1  # fmt: skip
    xd = 6.0 * (s - 1.0) * s * (x0 - x1) / h + ((3.0 * s - 4.0) * s + 1.0) * xd0 \
        + (3.0 * s - 2.0) * s * xd1  # fmt: skip
    return x, xd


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
            xm, xdm = _hermite_point(s, h, x[i], xd[i], x[i + 1], xd[i + 1])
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
