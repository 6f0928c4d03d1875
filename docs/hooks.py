"""MkDocs hook: pages may link to repository files outside ``docs/`` (figures, data).

A page links to a repository file the way GitHub resolves it, relative to
the page (``../results/lock_in_map/lock_in_map.png`` from ``docs/gallery.md``).
MkDocs sees only ``docs_dir``, so this hook adds each such file to the site
under ``repo/`` (copied into the site directory at build time, never into the
source tree) and rewrites the page's link to it. A link to a missing file, to
a folder, or to a Markdown file outside ``docs/`` is a warning, so that
``mkdocs build --strict`` fails on it.
"""

from __future__ import annotations

import logging
import posixpath
import re
from pathlib import Path

from mkdocs.structure.files import File, Files

log = logging.getLogger("mkdocs.hooks.repo_files")

#: The target of a Markdown link or image, up to a closing bracket, a space or an anchor.
LINK = re.compile(r"\]\((?P<target>[^)\s#]+)(?P<rest>[^)]*)\)")
PREFIX = "repo"
_rewrites: dict[str, dict[str, str]] = {}


def _outside_target(page_uri: str, target: str) -> str | None:
    """The repository path of ``target`` if it leaves ``docs/``, else None."""
    if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("/"):
        return None  # a URL or a site-absolute path
    path = posixpath.normpath(posixpath.join("docs", posixpath.dirname(page_uri), target))
    if path.startswith("docs/") or path.startswith("../"):
        return None  # inside docs (MkDocs checks it) or outside the repository
    return path


def on_files(files: Files, config) -> Files:
    """Add every repository file a page links to; remember each page's link rewrites."""
    repo = Path(config.config_file_path).resolve().parent
    _rewrites.clear()
    added: set[str] = set()
    for page in [f for f in files if f.is_documentation_page()]:
        text = Path(page.abs_src_path).read_text(encoding="utf-8")
        for m in LINK.finditer(text):
            target = m.group("target")
            rel = _outside_target(page.src_uri, target)
            if rel is None:
                continue
            src = repo / rel
            if rel.endswith(".md") or not src.is_file():
                why = "a Markdown file outside docs/" if src.is_file() else "missing or a folder"
                log.warning("%s links to '%s' (%s)", page.src_uri, target, why)
                continue
            uri = f"{PREFIX}/{rel}"
            if uri not in added:
                files.append(File.generated(config, uri, abs_src_path=str(src)))
                added.add(uri)
            new = posixpath.relpath(uri, posixpath.dirname(page.src_uri) or ".")
            _rewrites.setdefault(page.src_uri, {})[target] = new
    return files


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Point the page's links to repository files at their copies in the site."""
    table = _rewrites.get(page.file.src_uri)
    if not table:
        return markdown

    def swap(m: re.Match) -> str:
        target = m.group("target")
        return f"]({table.get(target, target)}{m.group('rest')})"

    return LINK.sub(swap, markdown)
