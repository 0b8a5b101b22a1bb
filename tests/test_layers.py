"""Import rules of the code base, checked on its source (every import, function-level ones too).

Layer map, bottom to top.  A module imports its own layer and the layers below it, never one
above (at module level or inside a function, and in ``if TYPE_CHECKING:`` blocks):

==  ====================  ===================================================================
 0  blocks                ``blocks`` (the equations; never imports ``etadesign``)
 1  network, devices      ``etadesign.network``, ``etadesign.cases``, ``etadesign.metrics``
 2  plants                ``etadesign.plants``
 3  assemblies            ``etadesign.ibr`` (the closed loop)
 4  engine                ``etadesign.fast``
 5  simulation            ``etadesign.simulate``, ``etadesign.simulation``,
                          ``etadesign.scenario``, ``etadesign.export``
 6  analysis              ``etadesign.analysis``, ``etadesign.symbolic``
 7  studies               ``etadesign.studies``, ``etadesign.design``, ``etadesign.sweep``
 8  report                ``etadesign.report``
 9  cli                   ``etadesign.cli``, ``etadesign.commands``
==  ====================  ===================================================================

The package root ``etadesign/__init__.py`` is outside the layers: it holds ``__version__`` and
the curated API as lazy attributes (resolved on first use by its ``__getattr__``; it imports
no module of the package at module level).  Inside the package a module imports a name from
the module that defines it: ``from etadesign import X`` is for ``__version__`` only.

Every module of ``etadesign`` is on the map (a new module needs its layer here).

No import cycle between modules: the graph of every import that runs (function-level ones
included, ``if TYPE_CHECKING:`` blocks left out) has no strongly connected component of two
or more modules.  A function-level import is fine for start-up time (a lazy import of the
same or a lower layer); it no longer hides a cycle or an upward import.

No module takes a private name (``_x``; dunders such as ``__version__`` excepted) from another
module of the project: what is shared is public and documented there.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCES = sorted(p for pkg in ("blocks", "etadesign") for p in ROOT.joinpath(pkg).rglob("*.py"))
PROJECT = ("blocks", "etadesign")

#: The layer map of the module docstring: layer -> module prefixes, bottom to top.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("blocks", ("blocks",)),
    ("network, devices", ("etadesign.network", "etadesign.cases", "etadesign.metrics")),
    ("plants", ("etadesign.plants",)),
    ("assemblies", ("etadesign.ibr",)),
    ("engine", ("etadesign.fast",)),
    ("simulation", ("etadesign.simulate", "etadesign.simulation", "etadesign.scenario",
                    "etadesign.export")),
    ("analysis", ("etadesign.analysis", "etadesign.symbolic")),
    ("studies", ("etadesign.studies", "etadesign.design", "etadesign.sweep")),
    ("report", ("etadesign.report",)),
    ("cli", ("etadesign.cli", "etadesign.commands")),
)

#: Upward imports still present, each with its reason and where it is to go.  The test fails
#: for an upward import not listed here and for an entry no longer needed.
UPWARD_EXCEPTIONS: dict[tuple[str, str], str] = {
    ("etadesign.ibr", "etadesign.fast"):
        "ClosedLoop.fused() caches the compiled right-hand side on the closed loop (used "
        "across the package and its tests); to become a function of the engine "
        "(etadesign.fast) taking the closed loop",
    ("etadesign.ibr", "etadesign.fast.compile"):
        "ClosedLoop.parameters() lists the engine's ParameterInfo records (and its type "
        "hint); to move with fused() into the engine",
}


class Import(NamedTuple):
    line: int
    module: str          # the imported module (absolute)
    name: str | None     # the imported name (None for ``import module``)
    runs: bool           # False inside ``if TYPE_CHECKING:``
    in_function: bool


def module_name(path: str) -> str:
    """``etadesign/report/__init__.py`` -> ``etadesign.report``."""
    parts = path.removesuffix(".py").split("/")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


@functools.cache
def _parse(source: str) -> ast.Module:
    return ast.parse(source)


@functools.cache
def imports(source: str, module: str = "", is_package: bool = False) -> tuple[Import, ...]:
    """Every import in ``source``, relative ones resolved against ``module``."""
    out: list[Import] = []

    def visit(node: ast.AST, runs: bool, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                out.extend(Import(child.lineno, a.name, None, runs, in_function)
                           for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    pkg = module.split(".")[:None if is_package else -1]
                    pkg = pkg[:len(pkg) - child.level + 1]
                    base = ".".join([*pkg, *([child.module] if child.module else [])])
                out.extend(Import(child.lineno, base, a.name, runs, in_function)
                           for a in child.names)
            if isinstance(child, ast.If) and _type_checking(child.test):
                for stmt in child.body:
                    visit(ast.Module(body=[stmt], type_ignores=[]), False, in_function)
                for stmt in child.orelse:
                    visit(ast.Module(body=[stmt], type_ignores=[]), runs, in_function)
                continue
            visit(child, runs, in_function or isinstance(
                child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(_parse(source), True, False)
    return tuple(out)


def _project(mod: str) -> bool:
    return mod.split(".")[0] in PROJECT


def edges(sources: Mapping[str, str]) -> list[tuple[str, str, Import]]:
    """(importer, imported module, import) for every import between two project modules.

    ``sources``: path (``etadesign/x.py``) -> text.  ``from a.b import c`` imports the module
    ``a.b.c`` when there is one, else the module ``a.b``.
    """
    modules = {module_name(p) for p in sources}
    out = []
    for path, text in sources.items():
        me = module_name(path)
        for imp in imports(text, me, path.endswith("__init__.py")):
            if not _project(imp.module):
                continue
            sub = f"{imp.module}.{imp.name}" if imp.name else None
            target = sub if sub in modules else imp.module
            if target != me:
                out.append((me, target, imp))
    return out


def layer_of(mod: str) -> int | None:
    for i, (_, prefixes) in enumerate(LAYERS):
        if any(mod == p or mod.startswith(p + ".") for p in prefixes):
            return i
    return None


def unmapped(sources: Mapping[str, str]) -> list[str]:
    """The modules of the project outside the layer map (the package root excepted)."""
    return sorted(m for m in map(module_name, sources) if m != "etadesign" and layer_of(m) is None)


def upward_imports(sources: Mapping[str, str]) -> list[tuple[str, str, int]]:
    """(importer, imported, line) of every import of a higher layer."""
    bad = []
    for me, target, imp in edges(sources):
        lo, lt = layer_of(me), layer_of(target)
        if lo is not None and lt is not None and lt > lo:
            bad.append((me, target, imp.line))
    return sorted(bad)


def root_imports(sources: Mapping[str, str]) -> list[str]:
    """Imports of the curated API from the package root inside the package, and any
    module-level import of the package by its root."""
    bad = []
    for path, text in sources.items():
        me = module_name(path)
        for imp in imports(text, me, path.endswith("__init__.py")):
            if me == "etadesign" and _project(imp.module) and not imp.in_function:
                bad.append(f"{path}, line {imp.line}: the package root imports {imp.module}")
            elif (me != "etadesign" and imp.module == "etadesign" and imp.name
                  and imp.name != "__version__"
                  and module_name(f"etadesign/{imp.name}.py") not in map(module_name, sources)
                  and f"etadesign/{imp.name}/__init__.py" not in sources):
                bad.append(f"{path}, line {imp.line}: {imp.name} from the package root")
    return bad


def cycles(sources: Mapping[str, str]) -> list[list[str]]:
    """Strongly connected components (two or more modules) of the imports that run."""
    graph: dict[str, set[str]] = {module_name(p): set() for p in sources}
    for me, target, imp in edges(sources):
        if imp.runs and target in graph:
            graph[me].add(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def connect(v: str) -> None:          # Tarjan, iterative over each node's successors
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        work = [(v, iter(sorted(graph[v])))]
        while work:
            node, succ = work[-1]
            nxt = next(succ, None)
            if nxt is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == node:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
            elif nxt not in index:
                index[nxt] = low[nxt] = len(index)
                stack.append(nxt)
                on_stack.add(nxt)
                work.append((nxt, iter(sorted(graph[nxt]))))
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return sorted(found)


def private_imports(source: str) -> list[str]:
    return [f"line {i.line}: {i.name} from {i.module}" for i in imports(source)
            if _project(i.module) and i.name and i.name.startswith("_")
            and not i.name.startswith("__")]


def _tree() -> dict[str, str]:
    """The project's sources as they are now (listed at the time of the check)."""
    paths = (p for pkg in PROJECT for p in ROOT.joinpath(pkg).rglob("*.py"))
    return {p.relative_to(ROOT).as_posix(): p.read_text() for p in sorted(paths)}


@pytest.fixture(scope="module")
def tree() -> dict[str, str]:
    return _tree()


def test_the_sources_are_found(tree):
    assert {"blocks/core.py", "etadesign/simulate.py", "etadesign/cli.py",
            "etadesign/studies/__init__.py", "etadesign/report/writer.py"} <= set(tree)


# ------------------------------------------------------------------- each check can fail
SYNTHETIC = {
    "blocks/core.py": "import numpy as np\n",
    "blocks/bad.py": "def f():\n    from etadesign.ibr import build_closed_loop\n",
    "etadesign/__init__.py": "__version__ = '0'\n",
    "etadesign/ibr.py": ("from typing import TYPE_CHECKING\nfrom blocks.core import np\n"
                         "if TYPE_CHECKING:\n    from etadesign.fast.compile import Info\n"),
    "etadesign/fast/__init__.py": "",
    "etadesign/fast/compile.py": "from etadesign.ibr import build_closed_loop\n",
    "etadesign/plants/__init__.py": "from etadesign.plants.a import f\n",
    "etadesign/plants/a.py": ("from etadesign import __version__\n"
                              "def f():\n    from etadesign.studies import g\n"
                              "    from .b import h\n"),
    "etadesign/plants/b.py": "def h():\n    from etadesign.plants.a import f\n",
    "etadesign/studies/__init__.py": "from etadesign.studies.s import g\n",
    "etadesign/studies/s.py": ("from etadesign import simulate\nfrom etadesign.report import r\n"
                               "def g():\n    from etadesign.ibr import _private, ok\n"),
    "etadesign/report/__init__.py": "def r():\n    from etadesign.studies import g\n",
    "etadesign/newlayer.py": "",
}


def test_each_check_can_fail():
    """On a made-up tree every rule finds its violation, function-level imports included."""
    src = SYNTHETIC
    assert unmapped(src) == ["etadesign.newlayer"]
    assert upward_imports(src) == [
        ("blocks.bad", "etadesign.ibr", 2),             # function-level, from the bottom
        ("etadesign.ibr", "etadesign.fast.compile", 4),  # a type-only import counts here
        ("etadesign.plants.a", "etadesign.studies", 3),
        ("etadesign.studies.s", "etadesign.report", 2)]
    # cycles: through function-level and relative imports; not through TYPE_CHECKING
    assert cycles(src) == [["etadesign.plants.a", "etadesign.plants.b"],
                           ["etadesign.report", "etadesign.studies", "etadesign.studies.s"]]
    assert root_imports(src) == ["etadesign/studies/s.py, line 1: simulate from the package root"]
    assert private_imports(src["etadesign/studies/s.py"]) == ["line 4: _private from etadesign.ibr"]
    clean = {k: v for k, v in src.items() if k in ("blocks/core.py", "etadesign/__init__.py",
                                                  "etadesign/plants/__init__.py")}
    clean["etadesign/plants/a.py"] = "from blocks.core import np\ndef f():\n    pass\n"
    assert (unmapped(clean), upward_imports(clean), cycles(clean), root_imports(clean)) == \
        ([], [], [], [])


def test_the_root_importing_the_package_at_module_level_is_found():
    src = {"etadesign/__init__.py": "from etadesign.ibr import IBRConfig\n",
           "etadesign/ibr.py": ""}
    assert root_imports(src) == ["etadesign/__init__.py, line 1: the package root imports "
                                 "etadesign.ibr"]


# ------------------------------------------------------------------- the code base
@pytest.mark.parametrize("path", [p for p in SOURCES if p.relative_to(ROOT).parts[0] == "blocks"],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_blocks_never_import_etadesign(path):
    bad = [(i.line, i.module) for i in imports(path.read_text())
           if i.module == "etadesign" or i.module.startswith("etadesign.")]
    assert not bad, f"{path.relative_to(ROOT)} imports etadesign at {bad}"


def test_no_private_name_crosses_a_module(tree):
    bad = [f"{path}, {b}" for path, text in tree.items() for b in private_imports(text)]
    assert not bad, "\n".join(bad)


def test_every_module_is_on_the_layer_map(tree):
    assert unmapped(tree) == []


def test_no_module_imports_a_higher_layer(tree):
    found = upward_imports(tree)
    bad = [f"{me} (layer {LAYERS[layer_of(me)][0]}) imports {t} (layer "
           f"{LAYERS[layer_of(t)][0]}) at line {ln}"
           for me, t, ln in found if (me, t) not in UPWARD_EXCEPTIONS]
    assert not bad, "\n".join(bad)
    stale = sorted(set(UPWARD_EXCEPTIONS) - {(me, t) for me, t, _ in found})
    assert not stale, f"no longer needed, remove from UPWARD_EXCEPTIONS: {stale}"


def test_no_import_cycle(tree):
    assert cycles(tree) == []


def test_the_package_root_stays_lazy(tree):
    assert root_imports(tree) == []
