"""Cache of the reference controllers' action histories (``agents.references``).

An entry maps a key to the actions of every evaluated copy over the
episode (float32, zlib-compressed, base64 in JSON). The key holds
everything the history depends on: the reference and its optimiser
settings, the evaluation settings (speeds, episodes, seeds, warm-up,
window, condition), the env's configuration (plant parameters, damper),
the warm-start law and its constants, ``physics_fingerprint`` (what the
physics code does), ``REFERENCE_VERSION`` (the search code), and a SHA-256
of the true states the episodes start from (so a replay can only meet the
episodes it was computed on).

Files, as the tuning cache (``agents.evaluation.tuning``): the committed
``agents/references/reference_histories.json`` (the default evaluation's entries) is
read-only and looked up first; new entries go to
``reference_histories.json`` beside the user's tuning cache
(``$VIVENV_CACHE_DIR`` or the platformdirs cache folder).
"""

from __future__ import annotations

import base64
import hashlib
import json
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from ..common.cache import read_entries, user_cache
from ..common.files import atomic_write_text
from ..common.fingerprint import physics_fingerprint

#: The committed histories of the default evaluation: read-only data.
DEFAULT_FILE = Path(__file__).with_name("reference_histories.json")
CACHE_FILE = "reference_histories.json"
#: Bump when the search code of ``agents.references`` changes its results.
REFERENCE_VERSION = 1
#: Entries kept in the user's file (the oldest go first).
MAX_ENTRIES = 16


def encode(actions: np.ndarray) -> str:
    """float32 actions as base64 of their zlib-compressed bytes."""
    raw = np.ascontiguousarray(actions, dtype="<f4").tobytes()
    return base64.b64encode(zlib.compress(raw, 9)).decode("ascii")


def decode(text: str, shape: tuple[int, int]) -> np.ndarray:
    """Inverse of ``encode``; ValueError if the data does not have ``shape``."""
    raw = zlib.decompress(base64.b64decode(text.encode("ascii")))
    a = np.frombuffer(raw, dtype="<f4")
    if a.size != shape[0] * shape[1]:
        raise ValueError(f"cached history has {a.size} actions, expected {shape}")
    return a.reshape(shape).astype(np.float32)


def states_digest(states: list[dict[str, Any]]) -> str:
    """SHA-256 of the copies' model states, flow speeds, last actions and observations."""
    h = hashlib.sha256()
    for s in states:
        h.update(np.asarray(s["x"], "<f8").tobytes())
        h.update(np.asarray([s["flow_speed"], s["action"]], "<f8").tobytes())
        h.update(np.asarray(s["obs"], "<f4").tobytes())
    return h.hexdigest()


#: Env options added after histories were cached, at the value that leaves the plant as it was:
#: an env at that value is the env the entry was computed on, so the key leaves them out
#: (the committed histories stay valid; any other value is part of the key).
NEUTRAL_ENV_OPTIONS = {"stiffness_passive": False, "stiffness_recovery": 1.0, "mr_params": None,
                       "mr_model": None}  # fmt: skip


def _env_key(env: dict[str, Any]) -> dict[str, Any]:
    """``env`` without the options of ``NEUTRAL_ENV_OPTIONS`` that sit at their neutral value."""
    return {k: v for k, v in env.items()
            if not (k in NEUTRAL_ENV_OPTIONS and v == NEUTRAL_ENV_OPTIONS[k])}  # fmt: skip


class ReferenceCache:
    """Read ``read_only`` files, then ``path``; write to ``path`` only.

    Parameters
    ----------
    path : Path, optional
        The writable file (default: ``reference_histories.json`` beside
        ``agents.common.cache.user_cache()``).
    read_only : tuple of Path
        Looked up first, never written (default: the committed file).
    """

    def __init__(self, path: Path | str | None = None,
                 read_only: tuple[Path, ...] = (DEFAULT_FILE,)) -> None:  # fmt: skip
        self.path = Path(path) if path is not None else user_cache().parent / CACHE_FILE
        self.read_only = tuple(Path(p) for p in read_only)
        self.hits = self.misses = 0

    @staticmethod
    def key(name: str, settings: Any, options: dict[str, Any], law: dict[str, Any],
            venv: Any, states: list[dict[str, Any]]) -> dict[str, Any]:  # fmt: skip
        """Everything a reference's history depends on (JSON round-tripped, comparable)."""
        from .planning import config_kwargs

        key = {
            "reference": name,
            "version": REFERENCE_VERSION,
            "physics_fingerprint": physics_fingerprint(),
            "settings": settings.to_dict(),
            "options": options,
            "law": law,
            "env": _env_key(config_kwargs(venv.get_attr("config", [0])[0])),
            "initial_states": states_digest(states),
        }
        return json.loads(json.dumps(key, sort_keys=True, default=str))

    @staticmethod
    def _entries(path: Path) -> list[dict[str, Any]]:
        return read_entries(path, what="reference cache")

    def get(self, key: dict[str, Any], shape: tuple[int, int]) -> np.ndarray | None:
        """The cached history for ``key`` (shape ``shape``), or None."""
        for path in (*self.read_only, self.path):
            for e in self._entries(path):
                if e.get("key") == key:
                    try:
                        out = decode(str(e["actions"]), shape)
                    except (KeyError, ValueError, zlib.error) as err:
                        print(f"warning: ignoring a corrupt entry of {path}: {err}")
                        continue
                    self.hits += 1
                    return out
        self.misses += 1
        return None

    def put(self, key: dict[str, Any], actions: np.ndarray, cost: np.ndarray | None) -> None:
        """Store ``actions`` for ``key`` in the writable file (atomically)."""
        entry: dict[str, Any] = {"key": key, "shape": list(actions.shape),
                                 "actions": encode(actions)}  # fmt: skip
        if cost is not None:
            entry["window_cost"] = [float(c) for c in cost]
        others = [e for e in self._entries(self.path) if e.get("key") != key]
        entries = [*others[max(len(others) - MAX_ENTRIES + 1, 0) :], entry]
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(self.path, json.dumps({"entries": entries}, indent=1,
                                                    sort_keys=True) + "\n")  # fmt: skip
        except OSError as err:  # a read-only home: the history is still used
            print(f"could not write the reference cache {self.path}: {err}")
