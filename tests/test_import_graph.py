"""The project's import graph: no circles, and every import points down the layers.

Every ``.py`` file under ``vivenv/``, ``agents/``, ``experiments/`` and
``benchmarks/`` (not ``tests/``) is parsed with ``ast``; each ``import`` and
``from ... import`` statement anywhere in it (module level, inside functions,
under ``if TYPE_CHECKING:``) that names a project module is an edge. Relative
imports are resolved against the importing module's package; ``from p import
x`` is an edge to the module ``p.x`` if there is one, else to ``p``; an
absolute import in a folder without ``__init__.py`` (a script folder, e.g.
``benchmarks/``) also finds its sibling files. ``importlib.import_module`` of
a computed name is not followed.

Layers, lowest first (``LAYERS``): ``vivenv.validation`` (and the
``_numba_cache`` helper) <- ``vivenv.physics`` <- ``vivenv.envs`` <- the
top-level ``vivenv`` modules (vector, wrappers, cli, sweep, raytasks) <-
``agents`` <- ``experiments`` / ``benchmarks``. A module may import its own
layer or lower ones, never a higher one.

Package ``__init__`` files. Python runs a package's ``__init__`` before any
of its submodules, so ``import vivenv.physics.kernels`` also runs
``vivenv/__init__.py``; these implicit parent imports are left out of the
graph (every module would otherwise hang from the top of its package). A
package's ``__init__`` is the module named by the package and takes that
name's layer: ``vivenv/__init__.py`` (which re-exports the physics and
registers the environment ids, reading ``vivenv.envs.config.V1_KWARGS``) is
top-level ``vivenv`` (layer 3), so its registration import is an ordinary
downward edge; no file is exempt from either rule. What the implicit parent
imports pull in at run time is checked by running ``import vivenv`` in a
subprocess (no torch, ray, optuna).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable, Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCANNED = ("vivenv", "agents", "experiments", "benchmarks")
#: (module prefix, layer): the longest matching prefix decides.
LAYERS = (
    ("vivenv.validation", 0),
    ("vivenv._numba_cache", 0),
    ("vivenv.physics", 1),
    ("vivenv.envs", 2),
    ("vivenv", 3),
    ("agents", 4),
    ("experiments", 5),
    ("benchmarks", 5),
)
HEAVY = ("torch", "ray", "optuna", "jax")

Graph = dict[str, set[str]]


# ----------------------------------------------------------------- building
def discover(root: Path, folders: Iterable[str] = SCANNED) -> dict[str, Path]:
    """Module name -> file of every ``.py`` under ``root/folder`` (``__init__`` = the package)."""
    found = {}
    for folder in folders:
        for path in sorted((root / folder).rglob("*.py")):
            if "__pycache__" in path.parts:
                continue
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _resolve(target: str, known: Mapping[str, Path]) -> str | None:
    """The longest known module that ``target`` (a dotted name) is or lies inside."""
    parts = target.split(".")
    for n in range(len(parts), 0, -1):
        name = ".".join(parts[:n])
        if name in known:
            return name
    return None


def imports_of(name: str, path: Path, known: Mapping[str, Path]) -> tuple[set[str], set[str]]:
    """Project modules and external top-level packages that the file of ``name`` imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    script_dir = not (path.parent / "__init__.py").exists()
    project, external = set(), set()

    def add(target: str) -> None:
        hit = _resolve(target, known)
        if hit is None and script_dir:  # a sibling of a script folder
            hit = _resolve(f"{package}.{target}", known)
        if hit is not None:
            if hit != name:
                project.add(hit)
        else:
            external.add(target.split(".")[0])

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for alias in node.names:
                full = f"{mod}.{alias.name}"
                if full in known or (script_dir and f"{package}.{full}" in known):
                    add(full)
                else:
                    add(mod)
    return project, external


def build_graph(root: Path = ROOT, folders: Iterable[str] = SCANNED) -> tuple[Graph, Graph]:
    """``(graph, external)``: project edges and external packages of every module."""
    known = discover(root, folders)
    graph, external = {}, {}
    for name, path in known.items():
        graph[name], external[name] = imports_of(name, path, known)
    return graph, external


# ----------------------------------------------------------------- checking
def strongly_connected(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """Tarjan's components of more than one module (or a module importing itself), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def cycle_in(graph: Mapping[str, set[str]], component: list[str]) -> list[str]:
    """One closed path through the first module of ``component`` (``[a, b, ..., a]``)."""
    members = set(component)
    start = component[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:  # breadth first: the shortest way back to start
        nxt = []
        for v in frontier:
            for w in sorted(graph.get(v, set()) & members):
                if w == start:
                    return paths[v] + [start]
                if w not in paths:
                    paths[w] = paths[v] + [w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"{component} is not a strongly connected component")


def describe_cycles(graph: Mapping[str, set[str]]) -> str:
    """Every circle as ``a -> b -> a``, one per line (empty: none); a larger knot of
    mutually importing modules also names all its members."""
    lines = []
    for comp in strongly_connected(graph):
        path = cycle_in(graph, comp)
        extra = f"  (knot of {len(comp)}: {', '.join(comp)})" if len(comp) > len(path) - 1 else ""
        lines.append(" -> ".join(path) + extra)
    return "\n".join(lines)


def layer(name: str) -> int | None:
    """Layer of module ``name`` (``LAYERS``); None outside the layered packages."""
    best = None
    for prefix, lay in LAYERS:
        if (name == prefix or name.startswith(prefix + ".")) and (
            best is None or len(prefix) > len(best[0])
        ):
            best = (prefix, lay)
    return None if best is None else best[1]


def upward_edges(graph: Mapping[str, set[str]]) -> list[tuple[str, str]]:
    """Edges ``(a, b)`` where ``b`` is on a higher layer than ``a``."""
    bad = []
    for a, targets in sorted(graph.items()):
        la = layer(a)
        for b in sorted(targets):
            lb = layer(b)
            if la is not None and lb is not None and lb > la:
                bad.append((a, b))
    return bad


def reachable(graph: Mapping[str, set[str]], start: str) -> set[str]:
    """Modules ``start`` imports, directly or through others (``start`` included)."""
    seen, todo = {start}, [start]
    while todo:
        for w in graph.get(todo.pop(), ()):
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


# ----------------------------------------------------------------- the project
def test_the_graph_covers_the_project() -> None:
    graph, _ = build_graph()
    for name in ("vivenv", "vivenv.physics.kernels", "vivenv.envs.batch", "vivenv.wrappers",
                 "agents.evaluate", "experiments.run_all", "benchmarks.bench_env"):  # fmt: skip
        assert name in graph
    assert "vivenv.physics.kernels" in graph["vivenv.envs.row_step"]
    assert "benchmarks._baseline" in graph["benchmarks.bench_env"]  # a script folder's sibling
    assert "vivenv.envs.config" in graph["vivenv"]  # the registration's V1_KWARGS


def test_no_import_circle() -> None:
    graph, _ = build_graph()
    circles = describe_cycles(graph)
    assert not circles, f"import circles:\n{circles}"


def test_imports_point_down_the_layers() -> None:
    graph, _ = build_graph()
    for name in graph:
        assert layer(name) is not None, f"{name} has no layer in LAYERS"
    bad = upward_edges(graph)
    lines = [f"{a} (layer {layer(a)}) imports {b} (layer {layer(b)})" for a, b in bad]
    assert not bad, "imports from a lower layer to a higher one:\n" + "\n".join(lines)


def test_physics_never_imports_gymnasium() -> None:
    graph, external = build_graph()
    physics = [n for n in graph if layer(n) in (0, 1)]
    assert "vivenv.physics.kernels" in physics
    for name in physics:
        for dep in reachable(graph, name):
            assert "gymnasium" not in external[dep], f"{name} reaches gymnasium through {dep}"
            assert layer(dep) in (0, 1), f"{name} reaches {dep}"


def test_import_vivenv_loads_no_heavy_package() -> None:
    code = (
        "import sys, vivenv, vivenv.envs, vivenv.physics; "
        f"hit = sorted({set(HEAVY)!r} & set(sys.modules)); "
        "assert not hit, f'import vivenv loaded {hit}'"
    )
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]


# ----------------------------------------------------------------- the checker itself
def _write(root: Path, files: Mapping[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def test_checker_finds_a_circle_in_a_synthetic_graph() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}, "f": set()}
    assert strongly_connected(graph) == [["a", "b", "c"], ["e"]]
    assert describe_cycles(graph).splitlines() == ["a -> b -> c -> a", "e -> e"]
    assert describe_cycles({"a": {"b"}, "b": set()}) == ""
    knot = {"a": {"b", "c"}, "b": {"a"}, "c": {"a"}}
    assert describe_cycles(knot) == "a -> b -> a  (knot of 3: a, b, c)"


def test_checker_parses_relative_function_level_and_script_imports(tmp_path) -> None:
    _write(
        tmp_path,
        {
            "vivenv/__init__.py": "from .envs.config import X\n",
            "vivenv/envs/__init__.py": "",
            "vivenv/envs/config.py": "from . import stiffness as S\nX = 1\n",
            # the circle closes inside a function, by a relative import
            "vivenv/envs/stiffness.py": "def f():\n    from .config import X\n    return X\n",
            "vivenv/physics/__init__.py": "",
            "vivenv/physics/kernels.py": "import numpy\nimport vivenv.envs.config as c\n",
            "benchmarks/_helper.py": "import gymnasium\n",
            "benchmarks/bench.py": "import sys\nfrom _helper import thing\nfrom vivenv import X\n",
        },
    )
    graph, external = build_graph(tmp_path, ("vivenv", "benchmarks"))
    assert graph["vivenv.envs.stiffness"] == {"vivenv.envs.config"}
    assert graph["vivenv.envs.config"] == {"vivenv.envs.stiffness"}
    assert graph["vivenv"] == {"vivenv.envs.config"}
    assert graph["benchmarks.bench"] == {"benchmarks._helper", "vivenv"}
    assert external["vivenv.physics.kernels"] == {"numpy"}
    assert describe_cycles(graph) == (
        "vivenv.envs.config -> vivenv.envs.stiffness -> vivenv.envs.config"
    )
    assert upward_edges(graph) == [("vivenv.physics.kernels", "vivenv.envs.config")]
    assert reachable(graph, "benchmarks.bench") >= {"vivenv.envs.stiffness"}
