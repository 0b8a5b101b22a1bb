"""The curated API of the package root: lazy names, each the object of its defining module."""

from __future__ import annotations

import importlib
import subprocess
import sys
import types

import pytest

import etadesign


def test_import_etadesign_loads_nothing_else():
    """``import etadesign`` imports no module of the package and none of the heavy libraries
    (the curated names come on first use), in a fresh interpreter."""
    probe = ("import sys, etadesign\n"
             "print(sorted(m for m in sys.modules if m.split('.')[0] in "
             "('blocks', 'numpy', 'scipy', 'control', 'sympy', 'matplotlib', 'numba') "
             "or m.startswith('etadesign.')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_all_lists_the_curated_names():
    assert etadesign.__all__ == ["__version__", *etadesign.API]
    assert len(set(etadesign.__all__)) == len(etadesign.__all__)
    assert set(etadesign.__all__) <= set(dir(etadesign))


@pytest.mark.parametrize("name", list(etadesign.API))
def test_each_name_is_the_object_its_module_defines(name):
    module = importlib.import_module(etadesign.API[name])
    assert name in module.__all__                      # public where it is defined
    assert getattr(etadesign, name) is getattr(module, name)


def test_the_curated_simulate_is_the_function_not_the_module():
    """The import system binds a submodule on its package; the curated name wins."""
    sim = importlib.import_module("etadesign.simulate")
    from etadesign import simulate

    assert simulate is sim.simulate and callable(simulate)
    assert etadesign.simulate is sim.simulate
    etadesign.simulate = types.ModuleType("etadesign.simulate")    # what the import does
    assert etadesign.simulate is sim.simulate
    etadesign.other_attribute = 1                      # any other attribute is set as usual
    assert etadesign.other_attribute == 1
    del etadesign.other_attribute


def test_an_unknown_name_is_refused_by_name():
    with pytest.raises(AttributeError, match="no attribute 'simulte'"):
        etadesign.simulte  # noqa: B018
    with pytest.raises(ImportError, match="simulte"):
        exec("from etadesign import simulte", {})


def test_the_studies_package_is_lazy_too():
    """``import etadesign.studies`` loads none of its modules (``from etadesign.studies import
    status_note``, the command line's, loads the comparison alone); every name of
    ``__all__`` is its module's."""
    probe = ("import sys\nimport etadesign.studies\n"
             "print(sorted(m for m in sys.modules if m.startswith('etadesign.')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "['etadesign.studies']"
    studies = importlib.import_module("etadesign.studies")
    assert studies.__all__ == list(studies.NAMES)
    for name, module in studies.NAMES.items():
        mod = importlib.import_module(module)
        assert name in mod.__all__ and getattr(studies, name) is getattr(mod, name), name
    with pytest.raises(AttributeError, match="'etadesign.studies' has no attribute 'nope'"):
        studies.nope  # noqa: B018
