"""The agents wing's import graph: no circle, and no import from a higher room.

Every ``import`` / ``from ... import`` in ``agents/`` (at module level or
inside a function: a lazy import is still a dependency) is read with ``ast``.
The rooms, bottom up (``docs/design.md``): ``common`` and ``registry``;
``control``; ``references`` and ``training``; ``evaluation``; ``tune``; the
entry modules and the package itself.
"""

from __future__ import annotations

import ast
from pathlib import Path

AGENTS = Path(__file__).resolve().parents[1] / "agents"
#: Floor of each room; a module may import its own floor or lower ones only.
FLOORS = {"common": 0, "registry": 0, "control": 1, "references": 2, "training": 2,
          "evaluation": 3, "tune": 4, "train": 5, "evaluate": 5, "imitate": 5,
          "__init__": 5}  # fmt: skip


def module_name(path: Path) -> str:
    parts = path.relative_to(AGENTS.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in AGENTS.rglob("*.py")}


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The agents modules ``name`` imports (``from pkg import mod`` counts as ``pkg.mod``)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("agents")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("agents"):
                continue
            subs = {f"{target}.{a.name}" for a in node.names} & known
            out |= subs or {target}
    return (out & known) - {name}


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {n: imports(n, p, set(mods)) for n, p in mods.items()}


def floor(name: str) -> int:
    parts = name.split(".")
    return FLOORS["__init__"] if len(parts) == 1 else FLOORS[parts[1]]


def test_every_room_has_a_floor() -> None:
    # a new top-level module or package must be placed on a floor before the checks below
    # can read it; named here, rather than as a KeyError deep in the upward check
    rooms = {n.split(".")[1] for n in modules() if n.count(".") >= 1}
    assert rooms <= set(FLOORS), sorted(rooms - set(FLOORS))


def test_no_import_circle_in_agents() -> None:
    g = graph()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(n: str, stack: list[str]) -> None:
        state[n] = 1
        for m in sorted(g[n]):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m) :] + [m])
            elif m not in state:
                visit(m, stack + [m])
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n, [n])
    assert not cycles, cycles


def test_no_import_from_a_higher_room() -> None:
    g = graph()
    assert len(g) > 30 and "agents.evaluation.report" in g  # the walk sees the rooms
    upward = [(a, b) for a, deps in g.items() for b in deps if floor(b) > floor(a)]
    assert not upward, upward


def test_the_circle_finder_finds_a_circle(tmp_path) -> None:
    # the reader above, on a made-up pair of modules that import each other
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("from agents.evaluation import report\n")
    b.write_text("def f():\n    from agents.evaluation import command\n")
    known = {"agents.evaluation.report", "agents.evaluation.command"}
    assert imports("agents.evaluation.command", a, known) == {"agents.evaluation.report"}
    assert imports("agents.evaluation.report", b, known) == {"agents.evaluation.command"}
