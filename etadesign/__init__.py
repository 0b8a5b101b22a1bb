"""etadesign: design and verification of complex-frequency (eta) control of IBRs.

The curated API, one import away::

    from etadesign import IBRConfig, Scenario, LoadStep, build_closed_loop, simulate
    from etadesign import thevenin_plant

    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    resp = simulate(cl, Scenario(events=(LoadStep(t=1.0, dP=0.1),), t_final=10.0))

Each name is imported from the module that defines it on first use (module ``__getattr__``),
so ``import etadesign`` itself loads nothing (the command line starts as fast as before);
``__all__`` lists the names.  The layers, bottom to top: ``blocks`` (the equations),
``etadesign.network``/``cases``/``metrics``, ``etadesign.plants``, ``etadesign.ibr`` (the
closed loop), ``etadesign.fast`` (the compiled engine), ``etadesign.simulate``/``scenario``,
``etadesign.analysis``/``symbolic``, ``etadesign.studies`` (compute only),
``etadesign.report`` (render only), ``etadesign.cli``.

``etadesign.simulate`` is the function :func:`etadesign.simulate.simulate` (the curated name
wins over the module of the same name); its module is reached as before with ``from
etadesign.simulate import ...`` or ``importlib.import_module("etadesign.simulate")``.
"""

from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.1.0"

#: The curated API: name -> the module that defines it.
API: dict[str, str] = {
    # plants
    "thevenin_plant": "etadesign.plants",
    "wscc9_plant": "etadesign.plants",
    "network_plant": "etadesign.plants",
    "imported_plant": "etadesign.plants",
    # the closed loop
    "IBRConfig": "etadesign.ibr",
    "ClosedLoop": "etadesign.ibr",
    "build_closed_loop": "etadesign.ibr",
    # scenarios and simulation
    "Scenario": "etadesign.scenario",
    "LoadStep": "etadesign.scenario",
    "LoadChange": "etadesign.scenario",
    "Fault": "etadesign.scenario",
    "BranchTrip": "etadesign.scenario",
    "GeneratorTrip": "etadesign.scenario",
    "SetpointChange": "etadesign.scenario",
    "load_step_scenario": "etadesign.scenario",
    "simulate": "etadesign.simulate",
    "SimulationResult": "etadesign.simulate",
    "SimulationError": "etadesign.simulate",
    "SimulationWarning": "etadesign.simulate",
    # linear analysis
    "linearise": "etadesign.analysis.linear",
    "jacobians": "etadesign.analysis.linear",
    "open_loop_at": "etadesign.analysis.linear",
    "mimo_margins": "etadesign.analysis.margins",
    "mode_table": "etadesign.analysis.modes",
    # studies and the report
    "compare_controls": "etadesign.studies",
    "wscc9_study": "etadesign.studies",
    "design_study": "etadesign.studies",
    "delay_study": "etadesign.studies",
    "simulate_delayed": "etadesign.studies",
    "rx_study": "etadesign.studies",
    "write_report": "etadesign.report",
}

__all__ = ["__version__", *API]


def __getattr__(name: str) -> object:
    """The curated name ``name``, imported from its module on first use."""
    module = API.get(name)
    if module is None:
        raise AttributeError(f"module 'etadesign' has no attribute {name!r}; the curated API "
                             f"is etadesign.__all__")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *API})


class _Root(types.ModuleType):
    """The package root: a curated name is not replaced by the submodule of that name, which
    the import system otherwise binds on the package when the submodule is first imported."""

    def __setattr__(self, name: str, value: object) -> None:
        if name in API and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Root
