"""Absorber designs: Den Hartog's closed forms and numerically tuned baselines.

The numerical optimum depends on the evaluation (grid, episodes, warm-up,
environment defaults, model parameters) and on the physics code, so it is
cached in a small JSON together with everything it was computed for,
including a fingerprint of what the physics does (``physics_fingerprint``:
a hash of short fixed trajectories of the environment step), and recomputed
when any of that differs. A refactor that keeps every bit keeps the cache;
any change of the dynamics, the integrator or the step invalidates it.

Cache files. The committed ``agents/tuned_baselines.json`` (``DEFAULT_CACHE``,
the default evaluation) is read-only data, looked up first; new entries go
to the user's cache, ``$VIVENV_CACHE_DIR/tuned_baselines.json`` if that
variable is set, else ``platformdirs.user_cache_dir("vivenv")`` (``user_cache``),
or to a file the caller names (``agents.evaluate --tuning-cache``). Nothing
is written inside the package unless a caller names the committed file
itself (to refresh it after a physics change).

Devices. The seed's absorber (``beta = 0.3, k = 100``) is tuned to
``sqrt(k / beta) = 18.3``, twice the beam's first frequency (8.79), so it
mostly adds mass and its damping barely matters. The semi-active and active
controllers therefore drive the Den Hartog-tuned absorber (same mass,
``k`` from the optimal frequency ratio), and the constant-c optimum
("best-passive") is computed on that same device; "best-passive-kc" frees
``k`` too.

The MR damper (``device="mr"``, ``agents.mr_laws``): its laws' constants
(best constant command, continuous groundhook gains; ``MR_TUNERS``) are
tuned on the same design conditions, in cache entries of their own: the key
adds ``device`` and ``mr_fingerprint`` (the MR env step's hash), so the
viscous entries, and the committed file, are untouched.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from vivenv import SimulationDiverged, SystemParams
from vivenv.physics.tmd import tuned_device

from .controllers import (
    Groundhook,
    ScheduledDamping,
    ScheduledGroundhook,
    VelocityFeedback,
    passive,
)
from .rollout import EvalSettings, mean_rms, rollout

#: The committed tuned baselines: read-only data, looked up before the user's cache.
DEFAULT_CACHE = Path(__file__).with_name("tuned_baselines.json")
#: Environment variable naming the folder of the user's cache (overrides platformdirs).
CACHE_ENV_VAR = "VIVENV_CACHE_DIR"
CACHE_FILE = "tuned_baselines.json"
#: Settings remembered in the cache (the oldest are dropped first).
MAX_CACHE_ENTRIES = 8
#: Bump when the tuning procedure or the scoring (``agents.rollout``) changes, to
#: invalidate cached results. 2: failed episodes score inf. 3: the damping search
#: ends at 18 (the step limit), the scheduled laws.
TUNING_VERSION = 3
#: log-space search intervals (natural log) and scan points per scalar search.
#: The upper damping bound keeps the absorber's relative-motion decay rate within
#: the explicit stability range of the environment's default step
#: (``vivenv.envs.config.absorber_step_limit``: 18.1 on the Den Hartog device; a
#: larger c is refused by the env), the top of ``vivenv/BeamTMD-v1``'s range.
LOG_C_RANGE = (math.log(0.05), math.log(18.0))
LOG_GAIN_RANGE = (math.log(0.05), math.log(200.0))
N_SCAN = 7
NM_OPTIONS = {"xatol": 0.02, "fatol": 1e-7, "maxfev": 40}
#: Mixing angle of the hybrid groundhook law, degrees (0: velocity, 90: displacement).
HYBRID_ANGLE_RANGE = (0.0, 90.0)
#: Per-speed search of the scheduled laws: a scan of ``N_SCHEDULE_SCAN`` values shared
#: by every speed, then ``SCHEDULE_REFINE`` rounds of ``N_SCHEDULE_LOCAL`` values per
#: speed within one grid spacing of its best, the spacing shrinking by 3 each round.
N_SCHEDULE_SCAN = 13
N_SCHEDULE_LOCAL = 7
SCHEDULE_REFINE = 2


# Den Hartog's closed forms live in the core package (vivenv.physics.tmd).


# ------------------------------------------------------------------ numerics
def _search(
    f: Callable[[float], float], lo: float, hi: float, log_scale: bool = True
) -> tuple[float, float]:
    """Minimise ``f`` over ``[exp(lo), exp(hi)]`` (or ``[lo, hi]``): a scan, then Brent.

    The coarse scan guards against the local minima that switching laws produce.
    """
    to_x = math.exp if log_scale else float
    grid = np.linspace(lo, hi, N_SCAN)
    values = [f(to_x(s)) for s in grid]
    i = int(np.argmin(values))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, N_SCAN - 1)]
    res = minimize_scalar(lambda s: f(to_x(s)), bounds=(a, b), method="bounded",
                          options={"xatol": 0.02})  # fmt: skip
    if res.fun < values[i]:
        return to_x(float(res.x)), float(res.fun)
    return to_x(float(grid[i])), float(values[i])


def _score(controller: Any, settings: EvalSettings) -> float:
    try:
        return mean_rms(rollout(controller, settings))
    except SimulationDiverged:  # a candidate outside the integrator's range is no optimum
        return math.inf


def _best_c(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    c, val = _search(lambda c: _score(passive("p", dev.replace(c=c)), s), *LOG_C_RANGE)
    return {"k": dev.k, "c": c, "mean_rms": val}


def _best_kc(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    def f(x: np.ndarray) -> float:
        return _score(passive("p", dev.replace(k=math.exp(x[0]), c=math.exp(x[1]))), s)

    start = [math.log(dev.k), math.log(done["best-passive"]["c"])]
    res = minimize(f, start, method="Nelder-Mead", options=NM_OPTIONS)
    k, c = (math.exp(v) for v in res.x)
    return {"k": k, "c": c, "mean_rms": float(res.fun)}


def _gain(make: Callable[[float], Any]) -> Callable[..., dict[str, Any]]:
    def tune(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
        g, val = _search(lambda g: _score(make(dev, g), s), *LOG_GAIN_RANGE)
        return {"gain": g, "mean_rms": val}

    return tune


def _hybrid(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    deg, val = _search(lambda a: _score(Groundhook("hybrid", False, dev, angle=a), s),
                       *HYBRID_ANGLE_RANGE, log_scale=False)  # fmt: skip
    return {"angle": deg, "mean_rms": val}


def _per_speed(
    make: Callable[[np.ndarray], Any], lo: float, hi: float, s: EvalSettings
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the RMS at every speed of ``s`` separately over a value in [lo, hi].

    ``make(values)`` is a controller using ``values[j]`` at speed ``s.grid[j]``.
    Every candidate table is one batched rollout over the whole grid, on the
    evaluation's own seeds, so the speeds are scored on common random numbers.
    Returns the best value and its RMS per speed.
    """

    def score(values: np.ndarray) -> np.ndarray:
        try:
            return np.array([r["rms"] for r in rollout(make(values), s)])
        except SimulationDiverged:
            return np.full(len(values), math.inf)

    n = len(s.grid)
    grid = np.linspace(lo, hi, N_SCHEDULE_SCAN)
    scores = np.array([score(np.full(n, g)) for g in grid])
    best = grid[np.argmin(scores, axis=0)]
    best_rms = scores.min(axis=0)
    step = grid[1] - grid[0]
    for _ in range(SCHEDULE_REFINE):
        for d in np.linspace(-step, step, N_SCHEDULE_LOCAL):
            if d == 0.0:
                continue
            values = np.clip(best + d, lo, hi)
            rms = score(values)
            better = rms < best_rms
            best = np.where(better, values, best)
            best_rms = np.where(better, rms, best_rms)
        step /= 3.0
    return best, best_rms


def _scheduled_c(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    speeds = list(s.grid)
    log_c, rms = _per_speed(lambda v: ScheduledDamping(dev, speeds, np.exp(v)), *LOG_C_RANGE, s)
    return {"speeds": speeds, "c": np.exp(log_c).tolist(), "rms": rms.tolist(),
            "mean_rms": float(np.mean(rms))}  # fmt: skip


def _scheduled_angle(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    speeds = list(s.grid)
    angle, rms = _per_speed(lambda v: ScheduledGroundhook(dev, speeds, v), *HYBRID_ANGLE_RANGE, s)
    return {"speeds": speeds, "angle": angle.tolist(), "rms": rms.tolist(),
            "mean_rms": float(np.mean(rms))}  # fmt: skip


#: Name -> tuner(device, settings, already tuned) -> constants; in dependency order.
TUNERS: dict[str, Callable[..., dict[str, Any]]] = {
    "best-passive": _best_c,
    "best-passive-kc": _best_kc,
    "groundhook-velocity-continuous": _gain(lambda d, g: Groundhook("velocity", True, d, g)),
    "groundhook-displacement-continuous": _gain(
        lambda d, g: Groundhook("displacement", True, d, g)
    ),
    "groundhook-hybrid": _hybrid,
    "velocity-feedback": _gain(lambda d, g: VelocityFeedback(d, g)),
    "passive-scheduled": _scheduled_c,
    "groundhook-hybrid-scheduled": _scheduled_angle,
}


def _kc_tuner(name: str) -> Callable[..., dict[str, Any]]:
    def tune(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
        from .kc_laws import TUNERS as KC_TUNERS

        return KC_TUNERS[name](dev, s, done)

    return tune


# The variable-stiffness laws (agents.kc_laws), imported only when tuned.
TUNERS.update({n: _kc_tuner(n) for n in ("passive-kc-scheduled", "kc-retuning")})
# --- The MR damper's laws (agents.mr_laws, device="mr"): same searches, own cache entries.
def _mr_constant(dev: SystemParams, s: EvalSettings, done: dict[str, Any]) -> dict[str, Any]:
    from vivenv.physics.mr_scaling import default_scaling

    from .mr_laws import ConstantCommand

    v_max = default_scaling().params.v_max
    v, val = _search(lambda v: _score(ConstantCommand("p", dev, v), s), 0.0, v_max,
                     log_scale=False)  # fmt: skip
    return {"v": v, "mean_rms": val}


def _mr_gain(signal: str) -> Callable[..., dict[str, Any]]:
    def make(dev: SystemParams, g: float) -> Any:
        from .mr_laws import MRGroundhook

        return MRGroundhook(signal, True, dev, g)

    return _gain(make)


#: The MR laws' tuners (``optimise_baselines(..., device="mr")``), keyed as the registry.
MR_TUNERS: dict[str, Callable[..., dict[str, Any]]] = {
    "mr-best-constant": _mr_constant,
    "mr-groundhook-velocity-continuous": _mr_gain("velocity"),
    "mr-groundhook-displacement-continuous": _mr_gain("displacement"),
}


def tuners(device: str = "viscous") -> dict[str, Callable[..., dict[str, Any]]]:
    """The tuners of ``device``'s laws: ``TUNERS`` (viscous) or ``MR_TUNERS`` ("mr")."""
    if device not in ("viscous", "mr"):
        raise ValueError(f"device must be 'viscous' or 'mr', got {device!r}")
    return TUNERS if device == "viscous" else MR_TUNERS


def optimise_baselines(
    settings: EvalSettings,
    base: SystemParams | None = None,
    log: Callable[[str], None] = print,
    done: dict[str, Any] | None = None,
    device: str = "viscous",
) -> dict[str, Any]:
    """Numerically tuned constants of the baselines (see the module docstring).

    Entries already in ``done`` are kept; the others are computed.
    ``device="mr"``: the MR laws' constants (``MR_TUNERS``).
    """
    dev = tuned_device(base)
    out = dict(done or {})
    for name, tuner in tuners(device).items():
        if name not in out:
            out[name] = tuner(dev, settings, out)
            log(f"{name}: {out[name]}")
    return out


# --------------------------------------------------------------------- cache
def _env_defaults() -> dict[str, Any]:
    from vivenv.envs.beam_tmd import BeamTMDEnv

    sig = inspect.signature(BeamTMDEnv.__init__)
    names = ("control_dt", "c_min", "c_max", "F_max", "eta_ref", "dt", "observation")
    return {n: sig.parameters[n].default for n in names if n in sig.parameters}


def _physics(params: SystemParams) -> dict[str, Any]:
    """The fields with defaults resolved (``gamma=None`` means ``mu * r``)."""
    out = params.to_dict()
    if hasattr(params, "gamma_value"):
        out["gamma"] = params.gamma_value
    return out


@functools.lru_cache(maxsize=1)
def physics_fingerprint() -> str:
    """SHA-256 of what the physics does, not of how its code reads.

    Four fixed scenarios of the batched environment step, 60 control steps
    each, random actions from a fixed seed: semi-active control of the Den
    Hartog absorber at three flow speeds across lock-in, the same under
    active control, the seed's stiff absorber with the stretching
    nonlinearity and the full observation, and the bare beam with a uniform
    wake. Observations, rewards and the applied damping / force are hashed
    bit for bit. About 0.1 s once the kernels are compiled.
    """
    from vivenv.vector import BeamTMDVecEnv

    speeds = [0.8, 1.0, 1.3]
    scenarios = (
        dict(params=tuned_device(SystemParams())),
        dict(params=tuned_device(SystemParams()), control="active"),
        dict(params=SystemParams(nonlinearity="stretching"), observation="full"),
        dict(params=SystemParams(wake="uniform"), absorber="none"),
    )
    h = hashlib.sha256()
    for kwargs in scenarios:
        venv = BeamTMDVecEnv(3, seed=7, flow_speed=speeds, warmup=2.0, **kwargs)
        _hash_steps(h, venv, 60, ("damping", "force"))
    return h.hexdigest()


def _hash_steps(h: Any, venv: Any, n_steps: int, keys: tuple[str, ...]) -> None:
    """Feed ``h`` the reset and ``n_steps`` steps of random actions (seed 11): the
    observations, rewards and the ``info`` entries ``keys`` of every copy, bit for bit."""
    rng = np.random.default_rng(11)
    h.update(venv.reset().tobytes())
    for _ in range(n_steps):
        obs, rew, _, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, 1)).astype(np.float32))
        h.update(obs.tobytes())
        h.update(rew.tobytes())
        h.update(np.array([[i[k] for k in keys] for i in infos]).tobytes())


@functools.lru_cache(maxsize=1)
def mr_fingerprint() -> str:
    """SHA-256 of the MR damper's env step (``physics_fingerprint``'s idea, ``device="mr"``).

    Three copies across lock-in, 40 control steps of random commands; the
    observations, rewards and damper forces hashed bit for bit.
    """
    from vivenv.vector import BeamTMDVecEnv

    h = hashlib.sha256()
    venv = BeamTMDVecEnv(3, seed=7, flow_speed=[0.8, 1.0, 1.3], warmup=2.0, device="mr",
                         params=tuned_device(SystemParams()))  # fmt: skip
    _hash_steps(h, venv, 40, ("damper_force",))
    return h.hexdigest()


def cache_key(
    settings: EvalSettings, base: SystemParams | None = None, device: str = "viscous"
) -> dict[str, Any]:
    """Everything the tuned values depend on (JSON round-tripped, so comparable).

    ``device="mr"`` adds the device and ``mr_fingerprint`` (a viscous key is
    as it always was, so the committed entries stay valid).
    """
    key = {
        "version": TUNING_VERSION,
        "physics_fingerprint": physics_fingerprint(),
        "settings": settings.to_dict(),
        "params": _physics(base or SystemParams()),
        "env_defaults": _env_defaults(),
    }
    tuners(device)  # validates the name
    if device != "viscous":
        key["device"] = device
        key["mr_fingerprint"] = mr_fingerprint()
    return json.loads(json.dumps(key, sort_keys=True, default=str))


def user_cache() -> Path:
    """The writable cache file: under ``$VIVENV_CACHE_DIR``, else the user's cache folder."""
    folder = os.environ.get(CACHE_ENV_VAR)
    if not folder:
        try:
            from platformdirs import user_cache_dir

            folder = user_cache_dir("vivenv")
        except ImportError:  # platformdirs comes with the rl extra; keep a sane fallback
            base = os.environ.get("XDG_CACHE_HOME") or os.path.join("~", ".cache")
            folder = os.path.join(os.path.expanduser(base), "vivenv")
    return Path(folder) / CACHE_FILE


def read_entries(
    path: Path | str, log: Callable[[str], None] = print, what: str = "tuning cache"
) -> list[dict[str, Any]]:
    """The entries of the cache file ``path`` ([] if absent; a warning naming ``what``
    if unreadable)."""
    path = Path(path)
    if not path.is_file():
        return []
    try:
        entries = json.loads(path.read_text()).get("entries", [])
        if not isinstance(entries, list):
            raise ValueError("'entries' is not a list")
        return [e for e in entries if isinstance(e, dict)]
    except (OSError, ValueError, AttributeError) as err:
        log(f"warning: ignoring the unreadable {what} {path}: {err}")
        return []


def lookup(
    settings: EvalSettings,
    base: SystemParams | None = None,
    files: tuple[Path, ...] | None = None,
    log: Callable[[str], None] = print,
    device: str = "viscous",
) -> dict[str, Any]:
    """The cached values for ``settings`` (possibly incomplete; {} if none), reading only.

    ``files``: where to look, first hit wins (default: the committed file,
    then the user's cache).
    """
    key = cache_key(settings, base, device)
    for path in files if files is not None else (DEFAULT_CACHE, user_cache()):
        entry = next((e for e in read_entries(path, log) if e.get("key") == key), None)
        if entry is not None and set(tuners(device)) <= set(entry.get("values", {})):
            return dict(entry["values"])
    return {}


def load_or_optimise(
    settings: EvalSettings,
    base: SystemParams | None = None,
    cache: Path | str | None = None,
    log: Callable[[str], None] = print,
    read_only: tuple[Path, ...] = (DEFAULT_CACHE,),
    device: str = "viscous",
) -> dict[str, Any]:
    """Tuned baselines for ``settings``: from ``read_only`` or ``cache``, else computed.

    New values are written to ``cache`` only (default ``user_cache()``),
    atomically, so concurrent runs never see half a file. ``device="mr"``:
    the MR laws' constants, in entries of their own (``cache_key``).
    """
    from .files import atomic_write_text

    cache = Path(cache) if cache is not None else user_cache()
    key = cache_key(settings, base, device)
    found = lookup(settings, base, (*read_only, cache), log=log, device=device)
    if found:
        return found
    entries = read_entries(cache, log)
    entry = next((e for e in entries if e.get("key") == key), None)
    done = dict(entry["values"]) if entry else {}
    for path in read_only:  # an incomplete committed entry: tune only what it lacks
        old = next((e for e in read_entries(path, log) if e.get("key") == key), None)
        done = {**(old or {}).get("values", {}), **done}
    log(f"tuning baselines for these settings ({cache} lacks them); this takes a few minutes")
    extra = {} if device == "viscous" else {"device": device}
    values = optimise_baselines(settings, base, log=log, done=done, **extra)
    # Forget entries of other code (they cannot be hit again) and the oldest other
    # settings, but never the default evaluation's.
    code = ("version", "physics_fingerprint")
    others = [e for e in entries if e.get("key") != key
              and all((e.get("key") or {}).get(c) == key[c] for c in code)]  # fmt: skip
    default = cache_key(EvalSettings(), base, device)
    keep = [e for e in others if e.get("key") == default]
    rest = [e for e in others if e.get("key") != default]
    room = max(MAX_CACHE_ENTRIES - 1 - len(keep), 0)
    entries = keep + rest[max(len(rest) - room, 0) :]
    entries.append({"key": key, "values": values})
    try:
        cache.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(cache, json.dumps({"entries": entries}, indent=1, sort_keys=True) + "\n")
    except OSError as err:  # e.g. a read-only home: the values are still returned
        log(f"could not write the tuning cache {cache}: {err}")
    return values
