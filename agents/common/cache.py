"""The user's cache folder and the entries of a JSON cache file.

Caches of computed results (``agents.evaluation.tuning``,
``agents.references.cache``) live in ``$VIVENV_CACHE_DIR`` if that variable
is set, else ``platformdirs.user_cache_dir("vivenv")``; nothing is written
inside the package.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: Environment variable naming the folder of the user's cache (overrides platformdirs).
CACHE_ENV_VAR = "VIVENV_CACHE_DIR"
CACHE_FILE = "tuned_baselines.json"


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
