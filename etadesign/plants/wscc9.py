r"""The WSCC 9-bus dynamic cases: the original three-machine system and the eta-control study's.

::

        G2 / IBR                               G3
        2 ---T2-7--- 7 ---- 8 ---- 9 ---T3-9--- 3
                     |    load C   |
                     5             6
                  load A        load B
                       \         /
                            4
                            |  T1-4
                            1  G1

* ``original=True``: G1, G2, G3 (Sauer & Pai, example 7.1; Anderson & Fouad), all
  synchronous machines.
* ``original=False`` (the study's system): G2 replaced by the IBR at bus 2 behind the
  transformer 2-7 (P = 1.63 pu, |V| = 1.025 pu at the power-flow stage, so the power flow is
  the published one), two-axis G1 and G3.

Machines: :data:`etadesign.cases.WSCC9_MACHINES` (D = 0: the data give no damping).
Exciters: IEEE Type-1, :data:`etadesign.cases.WSCC9_EXCITER`, on every machine of the two-axis
model.  Governors: TGOV1 with typical data on each machine's rating
(:data:`WSCC9_RATINGS_MVA`, Anderson & Fouad), converted to 100 MVA; AGC: integral on the
CoI frequency, participation in proportion to the ratings (see :mod:`blocks.governors` for
every value and its source).  Loads: constant impedance from the power-flow voltages unless
``load_model`` says otherwise.  The ``dG_load``, ``dB_load`` inputs act at bus 5, the bus of
the study's load step.  Network frame: the bus-2 voltage on the real axis at the operating
point, for both systems.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from blocks.governors import tgov1_values
from etadesign.cases import WSCC9_EXCITER, WSCC9_MACHINES, wscc9
from etadesign.network import check_x_over_r, with_line_rx
from etadesign.plants.network import NetworkPlant, network_plant

__all__ = ["wscc9_plant", "WSCC9_RATINGS_MVA", "wscc9_governor_data", "WSCC9_LOAD_STEP_BUS"]

#: Machine ratings (MVA), Anderson & Fouad table 2.1.  The 100 MVA inertia constants of
#: ``WSCC9_MACHINES`` are H_rated * rating / 100 with H_rated = 9.55, 3.33, 2.35 s.
WSCC9_RATINGS_MVA: Mapping[str, float] = MappingProxyType({"G1": 247.5, "G2": 192.0,
                                                           "G3": 128.0})

#: Bus of the study's load step (and of the plant's ``dG_load``/``dB_load`` inputs).
WSCC9_LOAD_STEP_BUS = 5


def wscc9_governor_data(names: tuple[str, ...] = ("G1", "G2", "G3"),
                        **overrides: float) -> dict[str, dict[str, float]]:
    """TGOV1 parameters (system base) of the named 9-bus machines; overrides on the rating."""
    return {n: tgov1_values(WSCC9_RATINGS_MVA[n], 100.0, **overrides) for n in names}


def wscc9_plant(original: bool = False, control_source: str = "current", *,
                machine: str = "two-axis", exciters: bool | None = None,
                governors: bool = True, agc: bool | None = None, frame: str = "voltage",
                load_model: str = "impedance", x_over_r: float | str | None = None,
                name: str = "plant", **options: Any) -> NetworkPlant:
    """The WSCC 9-bus full-network plant.

    Parameters
    ----------
    original : bool
        The original three-machine system (no IBR; inputs ``dG_load``, ``dB_load`` only) or,
        by default, the study's system with the IBR at bus 2.
    control_source : {"current", "voltage"}
        IBR interface: current source (Standard, eta-control) or voltage source behind
        X_L = 0.15 pu (REGFM_A1).
    machine : {"two-axis", "classical"}
        Machine model.
    exciters : bool, optional
        IEEE Type-1 exciters (default: with the two-axis model).
    governors : bool
        TGOV1 governors.
    agc : bool, optional
        AGC on the governors (default: with the governors).
    frame : {"voltage", "fixed"}
        Control frame of the current-source IBR.
    load_model : {"impedance", "power", "zip"}
        Dynamic load model.
    x_over_r : float or "base", optional
        X/R ratio of every transmission line at unchanged |R + jX| and charging
        (:func:`etadesign.network.with_line_rx`; the transformers, pure reactances, are kept).
        ``None`` or ``"base"``: the case's own data (X >> R).  The power flow is solved for the
        modified network.
    name : str
        System name.
    **options
        Further keywords of :func:`etadesign.plants.network_plant` (``X_L``, ``I_max``,
        ``zip_fractions``, ``agc_data``, ``load_input_bus``).

    Returns
    -------
    NetworkPlant

    Raises
    ------
    ValueError
        Bad options; ``x_over_r`` not ``"base"`` or a finite real number > 0.
    PowerFlowError
        If the power flow of the (modified) case does not converge.
    """
    case = wscc9(original=original)
    if x_over_r is not None:
        case = with_line_rx(case, check_x_over_r(x_over_r, "wscc9_plant"))
    names = ("G1", "G2", "G3") if original else ("G1", "G3")
    machines = {n: WSCC9_MACHINES[n] for n in names}
    gov = wscc9_governor_data(names) if governors else None
    agc_data = dict(options.pop("agc_data", {}) or {})
    agc_data.setdefault("participation", {n: WSCC9_RATINGS_MVA[n] for n in names})
    options.setdefault("load_input_bus", WSCC9_LOAD_STEP_BUS)
    return network_plant(case, machines, WSCC9_EXCITER, gov, agc_data, frame=frame,
                         source=control_source, machine=machine, exciters=exciters,
                         governors=governors, agc=agc, load_model=load_model,
                         ibr_bus=2, ibr_adjacent_bus=7, name=name, **options)
