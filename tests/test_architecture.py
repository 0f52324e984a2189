"""The package's import structure (docs/architecture.md): no import runs up the declared order
of its folders, and no two modules import each other, directly or round a circle.

Every ``import`` and ``from ... import`` in ``src/quadmrac`` counts, at module level or inside
a function (a lazy import still ties the two modules), relative or absolute. A module may
import modules of its own room (folder) and of the rooms below it, never of a room above or
beside it at the same level.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "quadmrac"

# The declared order, lowest first (docs/architecture.md). Each entry is one level; a level
# holds one room or several that must not import each other. A room is a folder (a
# subpackage) or a top-level module. A room listed here need not exist yet (``sensing``).
LEVELS = (
    ("quadmrac", "quadmrac.io", "quadmrac.ticks", "quadmrac.profiles", "quadmrac.robust_settings",
     "quadmrac.budget", "quadmrac.sensor_settings", "quadmrac.numba_cache",
     "quadmrac.interrupts"),  # the base
    ("quadmrac.model",),       # the vehicle: parameters, plant, quaternions
    ("quadmrac.world",),       # what it flies in: scenarios, paths, disturbances, environment
    ("quadmrac.sensing",),     # what it measures (estimators)
    ("quadmrac.control",),     # the laws, the stacks, the networks they fly with
    ("quadmrac.linear",),      # the plant and laws linearised
    ("quadmrac.sim",),         # one flight and batches of flights
    ("quadmrac.learning",),    # training the networks (flies sim)
    ("quadmrac.analysis",),    # metrics, figures, experiments, the report
    ("quadmrac.fly", "quadmrac.info"),  # one flight written out; what the package knows
    ("quadmrac.campaign",),    # many flights on Dask
    ("quadmrac.gym", "quadmrac.interop"),  # the package seen from outside
    ("quadmrac.cli",),         # the command: parses arguments, calls the bodies
)
ROOT = "quadmrac"  # the package's __init__ (the version, lazy public names): anyone may import it


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES.get(name, Path()).name == "__init__.py"


def imports_of(name: str) -> set[str]:
    """The package's modules that module ``name`` imports (anywhere in its body)."""
    path = MODULES[name]
    package = name if _is_package(name) else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from pkg import sub``: the submodule, when it is one; else the module itself
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in MODULES else mod for a in node.names]
        else:
            continue
        for t in targets:
            if t == ROOT or t.startswith(ROOT + "."):
                while t not in MODULES:  # ``import quadmrac.x.y`` of a name inside a module
                    t = t.rpartition(".")[0]
                if t != name:
                    out.add(t)
    return out


GRAPH = {name: imports_of(name) for name in MODULES}


def room_of(name: str) -> str:
    rooms = [r for level in LEVELS for r in level if name == r or name.startswith(r + ".")]
    return max(rooms, key=len)  # the longest match: ``quadmrac.io`` before ``quadmrac``


def level_of(room: str) -> int:
    return next(i for i, level in enumerate(LEVELS) if room in level)


def test_every_module_is_in_a_declared_room():
    unplaced = [m for m in MODULES if room_of(m) == ROOT and m != ROOT]
    assert not unplaced, (f"modules in no declared room (add them to LEVELS here and to "
                          f"docs/architecture.md): {unplaced}")


def test_no_import_runs_up_or_sideways():
    bad = []
    for name, targets in GRAPH.items():
        room = room_of(name)
        for t in sorted(targets):
            troom = room_of(t)
            if troom in (room, ROOT):
                continue
            if level_of(troom) >= level_of(room):
                bad.append(f"{name} ({room}) imports {t} ({troom})")
    assert not bad, "imports against the declared order:\n" + "\n".join(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    assert _cycles(GRAPH) == []


def test_the_walker_sees_relative_absolute_and_lazy_imports():
    # relative, module level: control/lqr.py flies mrac's layout helpers
    assert "quadmrac.control.mrac" in GRAPH["quadmrac.control.lqr"]
    # relative, inside a function: sim/prepare.py loads the shipped networks lazily
    assert "quadmrac.control.weights" in GRAPH["quadmrac.sim.prepare"]
    # ``from .. import x`` of a package attribute: the package itself
    assert "quadmrac" in GRAPH["quadmrac.cli"]
    # the cycle finder finds a circle of three
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("room", sorted({r for level in LEVELS for r in level} - {ROOT}))
def test_declared_rooms_are_folders_or_modules(room):
    rel = Path(*room.split(".")[1:])
    assert (PACKAGE / rel).is_dir() or (PACKAGE / rel).with_suffix(".py").is_file(), room
