"""A measured MR-damper record: reading it (CSV or CSV.gz) into SI arrays, and checking them.

``read_record`` reads a header row and comma-separated columns (names and
units selectable, ``DEFAULT_COLUMNS`` those of the shared record), checks
the values (``check_arrays``: one line naming the first problem) and puts
rounded time stamps back on their even grid (``uniform_time``). ``Record``
holds the arrays in SI with where they came from (path, SHA-256 of the
file's bytes). ``vivenv.physics.mr_replay`` drives the damper with them.
"""

from __future__ import annotations

import gzip
import hashlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .. import validation as V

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
#: ``read_record``'s time grids, and how far (in mean sample steps) the stamps
#: may lie from the even grid for ``"auto"`` to take it.
TIME_GRIDS = ("auto", "uniform", "stamps")
GRID_TOLERANCE = 0.4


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
                             f"sample {bad[0]} ({V.shown(a[bad[0]])})")  # fmt: skip
    t = arrays[0]
    if t.size < 2:
        raise ValueError(f"the record needs at least 2 samples, got {t.size}")
    step = np.diff(t)
    if np.any(step <= 0.0):
        i = int(np.flatnonzero(step <= 0.0)[0])
        raise ValueError(f"time must increase strictly: sample {i + 1} ({V.shown(t[i + 1])} s) "
                         f"does not follow {V.shown(t[i])} s")  # fmt: skip
    if t[-1] - t[0] < MIN_DURATION:
        raise ValueError(f"the record lasts {t[-1] - t[0]:g} s, less than {MIN_DURATION} s")
    if xd is None:
        arrays.append(np.gradient(arrays[1], t))
    return tuple(arrays)


def check_force_varies(f: np.ndarray, where: str, column: str | None = None) -> None:
    """ValueError (one line naming the force channel) if the force samples ``f`` are constant.

    A constant force (a disconnected load cell records zeros) has no RMS or
    variance to score a model against (NRMSE, correlation) and nothing to fit;
    ``where`` says which samples (``"scored from 10 s"``), ``column`` names the
    record's column.
    """
    f = np.asarray(f, dtype=np.float64)
    if f.size and float(np.ptp(f)) == 0.0:
        name = f"force channel ({column})" if column else "force channel"
        raise ValueError(f"the {name} is constant, {f[0]:g} N at all {f.size} samples {where}: "
                         f"scoring and fitting need a measured force that varies "
                         f"(a disconnected load cell?)")  # fmt: skip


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
