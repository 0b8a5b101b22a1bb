"""Import rules of the code base, checked on its source (every import, module-level or not).

* ``blocks`` is the bottom layer: it never imports ``etadesign``.
* No module takes a private name (``_x``; dunders such as ``__version__`` excepted) from
  another module of the project: what is shared is public and documented there.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCES = sorted(p for pkg in ("blocks", "etadesign") for p in ROOT.joinpath(pkg).rglob("*.py"))


def _imports(source: str) -> list[tuple[int, str, str | None]]:
    """(line, module, name) of every import in ``source`` (name None for ``import module``)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out += [(node.lineno, node.module, a.name) for a in node.names]
    return out


def test_the_sources_are_found():
    names = {p.relative_to(ROOT).as_posix() for p in SOURCES}
    assert {"blocks/core.py", "etadesign/simulate.py", "etadesign/cli.py"} <= names


def _private_imports(source: str) -> list[str]:
    return [f"line {ln}: {name} from {mod}" for ln, mod, name in _imports(source)
            if mod.split(".")[0] in ("blocks", "etadesign") and name
            and name.startswith("_") and not name.startswith("__")]


def test_the_checks_can_fail():
    """Imports inside functions count too; dunders and third-party privates do not."""
    src = ("import numpy as np\nfrom etadesign import __version__\n"
           "def f():\n    from etadesign.simulate import _x, simulate\n"
           "    from scipy.optimize import _minimize\n")
    assert _private_imports(src) == ["line 4: _x from etadesign.simulate"]
    assert (4, "etadesign.simulate", "simulate") in _imports(src)


@pytest.mark.parametrize("path", [p for p in SOURCES if p.relative_to(ROOT).parts[0] == "blocks"],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_blocks_never_import_etadesign(path):
    bad = [(ln, mod) for ln, mod, _ in _imports(path.read_text())
           if mod == "etadesign" or mod.startswith("etadesign.")]
    assert not bad, f"{path.relative_to(ROOT)} imports etadesign at {bad}"


def test_no_private_name_crosses_a_module():
    bad = [f"{path.relative_to(ROOT)}, {b}" for path in SOURCES
           for b in _private_imports(path.read_text())]
    assert not bad, "\n".join(bad)
