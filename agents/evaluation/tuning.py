"""Absorber designs: Den Hartog's closed forms and numerically tuned baselines.

Design once, evaluate anywhere. Every tuned law is designed on a fixed
*design set* (``design_settings``): the nominal grid (``DEFAULT_SPEEDS``),
two episodes per speed seeded ``DESIGN_SEED + i`` (100000-100023, disjoint
from the seeds any evaluation of this project scores: the default 0-23, the
held-out selection episodes from 1000, the training evaluation's from 10000),
the default protocol and the nominal plant, on the evaluated damper (its
range and map, or the MR damper's parameters: the device, not a condition).
An evaluation under any speeds, seeds, protocol or condition uses those
constants unchanged: a scheduled law off its design grid interpolates its
table and holds its ends (``numpy.interp``), exactly as deployed. Tuning on
the evaluated episodes themselves is an oracle, only on request
(``agents.evaluate --retune``: rows ``NAME (oracle)``); the references warm
start from that oracle tuning of the nominal condition (they optimise each
scored episode on the true state anyway; their committed histories are keyed
on it).

The numerical optimum depends on the settings it is tuned on (grid, episodes,
seeds, warm-up, environment defaults, model parameters) and on the physics
code, so it is cached in a small JSON together with everything it was
computed for, including a fingerprint of what the physics does
(``physics_fingerprint``: a hash of short fixed trajectories of the
environment step), and recomputed when any of that differs. A refactor that
keeps every bit keeps the cache; any change of the dynamics, the integrator
or the step invalidates it.

Cache files. The committed ``agents/evaluation/tuned_baselines.json`` (``DEFAULT_CACHE``:
the design of the default evaluation on the v0 and v1 dampers, and the oracle
tuning on the default evaluation's own episodes that the references start
from) is read-only data, looked up first; new entries go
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

The MR damper (``device="mr"``, ``agents.control.mr``): its laws' constants
(best constant command, continuous groundhook gains; ``MR_TUNERS``) are
tuned on the same design conditions, in cache entries of their own: the key
adds ``device`` and ``mr_fingerprint`` (the MR env step's hash), so the
viscous entries, and the committed file, are untouched.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

from vivenv import SystemParams
from vivenv.physics.tmd import tuned_device

from .. import registry
from ..common.cache import CACHE_ENV_VAR, CACHE_FILE, read_entries, user_cache
from ..common.files import atomic_write_text
from ..common.fingerprint import mr_fingerprint, physics_fingerprint
from .rollout import DEFAULT_SPEEDS, EvalSettings

#: Re-exported from ``agents.common``: the cache folder and the physics fingerprints.
__all__ = ["CACHE_ENV_VAR", "CACHE_FILE", "DEFAULT_CACHE", "DESIGN_SEED", "MR_TUNERS", "TUNERS",
           "cache_key", "design_settings", "load_design", "load_or_optimise", "lookup",
           "overlaps_design", "mr_fingerprint", "optimise_baselines",
           "physics_fingerprint", "read_entries", "tuned_device", "tuners",
           "user_cache"]  # fmt: skip

#: The committed tuned baselines: read-only data, looked up before the user's cache.
DEFAULT_CACHE = Path(__file__).with_name("tuned_baselines.json")
#: Settings remembered in the cache (the oldest are dropped first).
MAX_CACHE_ENTRIES = 8
#: Bump when the tuning procedure or the scoring (``agents.evaluation.rollout``) changes, to
#: invalidate cached results. 2: failed episodes score inf. 3: the damping search
#: ends at 18 (the step limit), the scheduled laws.
TUNING_VERSION = 3
#: Base seed of the design episodes (``design_settings``): copy ``i`` of the design set is
#: seeded ``DESIGN_SEED + i``, 100000-100023 on the nominal grid.
DESIGN_SEED = 100_000


class TableTuners(Mapping):
    """The tuners of one device's laws, read from the controller table when used.

    Name -> tuner, in table order (the order they run in: a tuner may start from
    the constants of the laws before it); a law is here when its spec names a
    ``tuner`` (``agents.registry.ControllerSpec``). The entry point is imported
    when the tuner is looked up, so listing the names imports nothing.
    """

    def __init__(self, device: str) -> None:
        self.device = device

    def _names(self) -> list[str]:
        return [s.name for s in registry.specs(device=self.device) if s.tuner is not None]

    def __getitem__(self, name: str) -> Callable[..., dict[str, Any]]:
        if name not in self._names():
            raise KeyError(name)
        return registry.resolve(registry.spec(name).tuner)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())


#: Name -> tuner(device, settings, already tuned) -> constants (``agents.evaluation.tuners``),
#: in dependency order: the viscous laws of the controller table that name a tuner.
TUNERS: Mapping[str, Callable[..., dict[str, Any]]] = TableTuners("viscous")
#: The MR laws' tuners (``optimise_baselines(..., device="mr")``).
MR_TUNERS: Mapping[str, Callable[..., dict[str, Any]]] = TableTuners("mr")


def tuners(device: str = "viscous") -> Mapping[str, Callable[..., dict[str, Any]]]:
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


# -------------------------------------------------------------------- design
def design_settings(settings: EvalSettings | None = None) -> EvalSettings:
    """The design set of the tuned laws an evaluation under ``settings`` uses.

    The nominal grid, two episodes per speed on the design seeds (``DESIGN_SEED``),
    the default protocol, the nominal condition; from ``settings`` only the
    device: its damper (``env_kwargs``) and MR damper (``mr_params``). Whatever
    speeds, seeds, protocol or condition ``settings`` evaluates, the design is the same.
    """
    s = settings if settings is not None else EvalSettings()
    return EvalSettings(seed=DESIGN_SEED, env_kwargs=dict(s.env_kwargs), mr_params=s.mr_params)


def _seeds(settings: EvalSettings) -> range:
    return range(settings.seed, settings.seed + len(settings.grid) * settings.episodes)


def overlaps_design(settings: EvalSettings) -> bool:
    """Whether ``settings`` scores an episode seed of its design set (then the tuned laws
    are scored on episodes they were designed on)."""
    a, b = _seeds(settings), _seeds(design_settings(settings))
    return a.start < b.stop and b.start < a.stop


def load_design(
    settings: EvalSettings | None = None,
    cache: Path | str | None = None,
    log: Callable[[str], None] = print,
    device: str = "viscous",
) -> dict[str, Any]:
    """The tuned constants of the design set of ``settings`` (``design_settings``):
    committed, cached, or tuned now (minutes) and cached (``load_or_optimise``)."""
    return load_or_optimise(design_settings(settings), cache=cache, log=log, device=device)


def _kept(key: dict[str, Any], base: SystemParams | None, device: str) -> bool:
    """Entries never dropped from the user's cache: the default evaluation's and designs."""
    settings = key.get("settings") or {}
    design = (settings.get("seed") == DESIGN_SEED
              and settings.get("speeds") == list(DEFAULT_SPEEDS))  # fmt: skip
    return design or key == cache_key(EvalSettings(), base, device)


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
    # settings, but never the default evaluation's nor a design set's.
    code = ("version", "physics_fingerprint")
    others = [e for e in entries if e.get("key") != key
              and all((e.get("key") or {}).get(c) == key[c] for c in code)]  # fmt: skip
    keep = [e for e in others if _kept(e.get("key") or {}, base, device)]
    rest = [e for e in others if not _kept(e.get("key") or {}, base, device)]
    room = max(MAX_CACHE_ENTRIES - 1 - len(keep), 0)
    entries = keep + rest[max(len(rest) - room, 0) :]
    entries.append({"key": key, "values": values})
    try:
        cache.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(cache, json.dumps({"entries": entries}, indent=1, sort_keys=True) + "\n")
    except OSError as err:  # e.g. a read-only home: the values are still returned
        log(f"could not write the tuning cache {cache}: {err}")
    return values
