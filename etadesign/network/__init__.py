"""Network data, bus admittance matrix and power flow.

* :mod:`~etadesign.network.case` -- validated case data (:class:`Case`, :class:`Bus`,
  :class:`Branch`, :class:`Load`, :class:`Generator`, :class:`Shunt`);
* :mod:`~etadesign.network.ybus` -- :func:`build_ybus` and the branch blocks ``Yf``, ``Yt``;
* :mod:`~etadesign.network.powerflow` -- Newton–Raphson :func:`solve_power_flow`;
* :mod:`~etadesign.network.rx` -- :func:`with_line_rx`, the lines' X/R changed at constant |Z|;
* :mod:`~etadesign.network.io_psse`, :mod:`~etadesign.network.io_matpower`,
  :mod:`~etadesign.network.io_dyr` -- :func:`read_raw` (PSS/E RAW 32/33), :func:`read_matpower`
  (MATPOWER ``.m``) into a :class:`CaseFile`, and :func:`read_dyr` (PSS/E dynamic data);
* :mod:`~etadesign.network.siting` -- ``site_ibrs``: generators of a case replaced by IBRs on
  terminal buses of their own behind step-up transformers (named, or a share of generation).
"""

from .case import BUS_KINDS, Branch, Bus, BusKind, Case, Generator, Load, Shunt
from .io_common import CaseFile
from .io_dyr import DynamicData, read_dyr
from .io_matpower import read_matpower
from .io_psse import read_raw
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
    "CaseFile",
    "DynamicData",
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
    "read_dyr",
    "read_matpower",
    "read_raw",
    "solve_power_flow",
    "with_line_rx",
]
