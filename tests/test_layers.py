"""The import rules of ``engine/`` and ``service/`` (docs/architecture.md), read from source.

Every ``.py`` file is parsed with :mod:`ast` (nothing is imported), and each ``import x``
and ``from x import y`` -- relative ones, ones inside functions and under
``TYPE_CHECKING`` included -- is resolved to a module of the project: ``from a import b``
means the module ``a.b`` when that file exists, else the package ``a``. On that graph:
no import circles, imports only down :data:`LAYERS`, the engine never imports the
service, and the client (outside the stack) imports only the service's base.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("engine", "service")

#: Bottom first. A module may import modules of its own unit and of lower layers; never
#: a unit of a higher layer, nor another unit of its own layer. A unit is a module or a
#: package with everything in it; a top-level package name stands for its __init__ only.
LAYERS: list[tuple[str, ...]] = [
    ("engine.errors", "engine.kinematics"),
    ("engine.primitives",),
    ("engine.stochastic",),
    ("engine.matching",),
    ("engine.segmentation",),
    ("engine.warmup",),
    ("engine",),
    ("service.version", "service.settings", "service.problems"),
    ("service.ingest",),
    ("service.store",),
    ("service.jobs",),
    ("service.outputs",),
    ("service.api",),
    ("service.cli_commands",),
    ("service.cli", "service"),
]
#: The service's base: what the client may import.
BASE = ("service.version", "service.settings", "service.problems")
#: A separate program beside the stack: it talks to the server over HTTP only.
CLIENT = "service.client"
#: The only modules of engine/ and service/ that may import the client (``dmpseg upload``).
CLIENT_USERS = ("service.cli",)

Graph = Mapping[str, Iterable[str]]


def _in(module: str, unit: str) -> bool:
    """Whether ``module`` is the unit or inside it (a top-level name: its __init__ only)."""
    if "." not in unit:
        return module == unit
    return module == unit or module.startswith(unit + ".")


def module_names(root: Path, packages: Iterable[str]) -> dict[str, Path]:
    """Dotted name -> file of every module under the given top-level packages."""
    names = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            parts = path.relative_to(root).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            names[".".join(parts)] = path
    return names


def _imported(node: ast.Import | ast.ImportFrom, module: str, is_package: bool) -> list[str]:
    """Dotted names an import can mean: ``import``'s names; for ``from b import n, ...``
    the candidate modules ``b.n``, ... followed by ``b`` (relative ``b`` made absolute)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    base = node.module or ""
    if node.level:
        package = module.split(".") if is_package else module.split(".")[:-1]
        package = package[: len(package) - (node.level - 1)]
        base = ".".join([*package, base] if base else package)
    return [f"{base}.{alias.name}" if base else alias.name for alias in node.names] + [base]


def _resolve(name: str, modules: Mapping[str, Path]) -> str | None:
    """The longest prefix of ``name`` that is a project module (None: not ours)."""
    parts = name.split(".")
    for k in range(len(parts), 0, -1):
        candidate = ".".join(parts[:k])
        if candidate in modules:
            return candidate
    return None


def module_graph(root: Path, packages: Iterable[str]) -> dict[str, set[str]]:
    """Module -> the project modules it imports, from the source of every file."""
    modules = module_names(root, packages)
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        is_package = path.name == "__init__.py"
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                names = [_resolve(n, modules) for n in _imported(node, module, is_package)]
                edges.update(n for n in names if n)
            elif isinstance(node, ast.ImportFrom):
                *members, base = _imported(node, module, is_package)
                for member in members:
                    target = member if member in modules else _resolve(base, modules)
                    if target:
                        edges.add(target)
        edges.discard(module)
        graph[module] = edges
    return graph


def find_cycles(graph: Graph) -> list[list[str]]:
    """One circle (``[a, b, ..., a]``) per strongly connected group of modules."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1 or v in graph.get(v, ()):
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return [_circle_in(sorted(group), graph) for group in groups]


def _circle_in(group: list[str], graph: Graph) -> list[str]:
    """A path from the group's first module back to itself, inside the group."""
    members = set(group)
    start = group[0]
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph.get(v, ())):
                if w == start:
                    return [*paths[v], start]
                if w in members and w not in paths:
                    paths[w] = [*paths[v], w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"no circle through {start}")  # pragma: no cover


def layer_of(module: str, layers: list[tuple[str, ...]]) -> tuple[int, str] | None:
    """(layer index, unit) of a module: the most specific unit that holds it."""
    best = None
    for rank, units in enumerate(layers):
        for unit in units:
            if _in(module, unit) and (best is None or len(unit) > len(best[1])):
                best = (rank, unit)
    return best


def upward_imports(graph: Graph, layers: list[tuple[str, ...]]) -> list[str]:
    """Imports from a unit to another unit of the same or a higher layer."""
    bad = []
    for module, targets in sorted(graph.items()):
        here = layer_of(module, layers)
        for target in sorted(targets):
            there = layer_of(target, layers)
            if here is None or there is None or here[1] == there[1]:
                continue
            if there[0] >= here[0]:
                way = "sideways" if there[0] == here[0] else "up"
                bad.append(f"{module} -> {target} ({way}: {here[1]} -> {there[1]})")
    return bad


def client_violations(graph: Graph) -> list[str]:
    """Client modules importing past the base, and non-CLI modules importing the client."""
    bad = []
    for module, targets in sorted(graph.items()):
        inside = _in(module, CLIENT)
        for target in sorted(targets):
            if inside and not _in(target, CLIENT) and not any(_in(target, b) for b in BASE):
                bad.append(f"{module} -> {target} (the client imports only {', '.join(BASE)})")
            if not inside and _in(target, CLIENT) and module not in CLIENT_USERS:
                bad.append(f"{module} -> {target} (only {', '.join(CLIENT_USERS)} may)")
    return bad


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return module_graph(ROOT, PACKAGES)


def test_the_graph_holds_imports_of_every_kind(graph):
    """Module-level, in-function, TYPE_CHECKING and package-relative imports are all read."""
    assert len(graph) > 100
    assert "engine.primitives.dmp" in graph["engine.primitives.rollout"]  # from pkg import mod
    assert "service.jobs.pool" in graph["service.api.app"]  # inside build_executor
    assert "service.jobs.progress" in graph["service.jobs.executor"]  # under TYPE_CHECKING
    assert "service.store" in graph["service.jobs.runner"]  # a package's __init__


def test_no_module_imports_another_in_a_circle(graph):
    """No import circle between modules of engine/ or service/."""
    cycles = find_cycles(graph)
    assert cycles == [], "\n".join(" -> ".join(c) for c in cycles)


def test_every_module_belongs_to_a_layer(graph):
    """Each module outside the client sits in exactly one unit of LAYERS."""
    units = [u for layer in LAYERS for u in layer]
    assert len(units) == len(set(units))
    unplaced = [m for m in graph if not _in(m, CLIENT) and layer_of(m, LAYERS) is None]
    assert unplaced == []


def test_imports_point_only_down_the_layers(graph):
    """No module imports a unit of its own layer or of a higher one."""
    bad = upward_imports(graph, LAYERS)
    assert bad == [], "\n".join(bad)


def test_engine_never_imports_the_service(graph):
    """The engine is a library below the service: no engine module imports service."""
    top = {m: m.split(".")[0] for m in graph}
    bad = [
        f"{m} -> {t}"
        for m, targets in sorted(graph.items())
        if top[m] == "engine"
        for t in sorted(targets)
        if top.get(t) == "service"
    ]
    assert bad == []


def test_client_imports_no_server_layer(graph):
    """The client imports only the service's base; only the CLI imports the client."""
    assert any(_in(m, CLIENT) for m in graph)
    bad = client_violations(graph)
    assert bad == [], "\n".join(bad)


def test_checker_catches_a_planted_upward_import_and_cycle():
    """On a synthetic graph the checks report an upward import, a sideways one and a circle."""
    layers = [("low",), ("mid", "side"), ("top",)]
    graph = {
        "low": {"top"},  # up
        "mid": {"low", "side"},  # down, sideways
        "side": set(),
        "top": {"mid.a"},
        "mid.a": {"mid.b"},
        "mid.b": {"mid.a"},  # a circle inside one unit: allowed by the layers, not as a circle
    }
    assert upward_imports(graph, layers) == [
        "low -> top (up: low -> top)",
        "mid -> side (sideways: mid -> side)",
    ]
    assert find_cycles(graph) == [["mid.a", "mid.b", "mid.a"]]
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c", "a"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_checker_reads_relative_and_hidden_imports(tmp_path):
    """The source reader resolves relative, in-function and TYPE_CHECKING imports."""
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "base.py").write_text("import os\n")
    (pkg / "sub" / "__init__.py").write_text("from .. import base\n")
    (pkg / "sub" / "mod.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "from . import other\n"
        "if TYPE_CHECKING:\n    from pkg.base import thing\n"
        "def f():\n    import pkg.sub\n"
    )
    (pkg / "sub" / "other.py").write_text("from ..sub.mod import f\n")
    graph = module_graph(tmp_path, ["pkg"])
    assert graph == {
        "pkg": set(),
        "pkg.base": set(),
        "pkg.sub": {"pkg.base"},
        "pkg.sub.mod": {"pkg.sub.other", "pkg.base", "pkg.sub"},
        "pkg.sub.other": {"pkg.sub.mod"},
    }
    assert find_cycles(graph) == [["pkg.sub.mod", "pkg.sub.other", "pkg.sub.mod"]]
