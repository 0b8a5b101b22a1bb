"""Network data, bus admittance matrix and power flow.

* :mod:`~etadesign.network.case` -- validated case data (:class:`Case`, :class:`Bus`,
  :class:`Branch`, :class:`Load`, :class:`Generator`, :class:`Shunt`);
* :mod:`~etadesign.network.ybus` -- :func:`build_ybus` and the branch blocks ``Yf``, ``Yt``;
* :mod:`~etadesign.network.powerflow` -- Newton–Raphson :func:`solve_power_flow`;
* :mod:`~etadesign.network.rx` -- :func:`with_line_rx`, the lines' X/R changed at constant |Z|.
"""

from .case import BUS_KINDS, Branch, Bus, BusKind, Case, Generator, Load, Shunt
from .powerflow import (
    PowerFlowError,
    PowerFlowResult,
    power_flow_jacobian,
    power_flow_to_dict,
    power_mismatch,
    solve_power_flow,
)
from .rx import check_x_over_r, is_transformer, with_line_rx
from .ybus import BranchAdmittances, branch_admittances, build_branch_ybus, build_ybus

__all__ = [
    "BUS_KINDS",
    "Branch",
    "BranchAdmittances",
    "Bus",
    "BusKind",
    "Case",
    "Generator",
    "Load",
    "PowerFlowError",
    "PowerFlowResult",
    "Shunt",
    "branch_admittances",
    "build_branch_ybus",
    "build_ybus",
    "check_x_over_r",
    "is_transformer",
    "power_flow_jacobian",
    "power_flow_to_dict",
    "power_mismatch",
    "solve_power_flow",
    "with_line_rx",
]
