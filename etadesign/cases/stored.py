r"""A case as its file's stored solution leaves it: units held at a reactive limit made PQ.

A solved case saved by a power-flow program (PowerWorld's, for the ACTIVSg cases) stores the
state in which some units sit at a reactive limit: their bus voltage is no longer the set
point.  :func:`with_stored_q_limits` recovers that state from the stored voltages alone and
gives the case in which those units are fixed injections at their limits, so that a power
flow of it can be compared with the stored voltages bus by bus.

Rule: a PV bus whose stored :math:`|V|` differs from its set point by more than ``v_tol`` and
whose stored reactive generation :math:`Q_g = \Im(V (Y_{bus} V)^*) + Q_{load}` (shunts inside
:math:`Y_{bus}`) lies within ``q_tol`` of the sum of its units' ``q_min`` or ``q_max`` is at
that limit: the bus becomes PQ and each unit there a negative load :math:`p + \jmath q_{lim}`
(its scheduled P and its limit).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..network.case import Case, Load
from ..network.io_common import CaseFile
from ..network.ybus import build_ybus

__all__ = ["with_stored_q_limits"]


def with_stored_q_limits(case_file: CaseFile, v_tol: float = 1e-5, q_tol: float = 1e-3
                         ) -> tuple[Case, list[str]]:
    """The case with the units the stored solution holds at a Q limit made PQ at that limit.

    Parameters
    ----------
    case_file : CaseFile
        A case read from a file with its stored solution.
    v_tol : float
        A PV bus whose stored |V| differs from its set point by more than this (pu) is at a
        limit if its stored Q_g is within ``q_tol`` (pu) of the sum of its units' limits;
        otherwise it stays PV (listed in one note).
    q_tol : float
        See ``v_tol``.

    Returns
    -------
    (Case, list of str)
        The case, and one note per bus changed (bus, units, the limit, the stored Q_g).

    Raises
    ------
    ValueError
        ``v_tol`` not finite and > 0, or a bus off its set point whose units have an infinite
        limit on the side its Q lies on.
    """
    for nm, val in (("v_tol", v_tol), ("q_tol", q_tol)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ValueError(f"with_stored_q_limits: field {nm!r} = {val!r}; accepted: a "
                             "finite number > 0")
    case = case_file.case
    ybus = build_ybus(case)
    ybus = ybus[0] if isinstance(ybus, tuple) else ybus
    nb = case.bus_numbers
    v = np.array([case_file.stored_vm[n] * np.exp(1j * np.deg2rad(case_file.stored_va_deg[n]))
                  for n in nb])
    s_inj = v * np.conj(ybus @ v)
    q_load = dict.fromkeys(nb, 0.0)
    for ld in case.loads:
        q_load[ld.bus] += ld.q
    units: dict[int, list] = {}
    for g in case.generators:
        units.setdefault(g.bus, []).append(g)
    pinned: dict[int, list[tuple[str, float, float]]] = {}
    notes = []
    off = []
    for b in case.buses:
        if b.kind != "pv" or abs(case_file.stored_vm[b.number] - b.v_set) <= v_tol:
            continue
        gs = units[b.number]
        qg = float(s_inj[case.bus_index[b.number]].imag) + q_load[b.number]
        lo, hi = sum(g.q_min for g in gs), sum(g.q_max for g in gs)
        side = "q_min" if abs(qg - lo) <= abs(qg - hi) else "q_max"
        lims = [getattr(g, side) for g in gs]
        if not abs(sum(lims) - qg) <= q_tol:
            off.append(b.number)
            continue
        if not all(math.isfinite(x) for x in lims):
            raise ValueError(f"with_stored_q_limits: bus {b.number} is off its set point "
                             f"(stored |V| {case_file.stored_vm[b.number]:.7g}, set "
                             f"{b.v_set:.7g}) but its units' {side} is not finite")
        pinned[b.number] = [(g.name, g.p, q) for g, q in zip(gs, lims, strict=True)]
        notes.append(f"bus {b.number}: {', '.join(g.name for g in gs)} at {side} "
                     f"({sum(lims):.6g} pu; stored Q_g {qg:.6g} pu): PQ")
    if off:
        notes.append(f"{len(off)} PV bus(es) off their set point by more than {v_tol:g} pu "
                     f"with Q_g inside the limits, kept PV: {off}")
    if not pinned:
        return case, notes
    gone = {nm for units_ in pinned.values() for nm, _, _ in units_}
    buses = [replace(b, kind="pq", v_set=case_file.stored_vm[b.number]) if b.number in pinned
             else b for b in case.buses]
    loads = list(case.loads) + [Load(bus, -p, -q, name=f"{nm} at its Q limit")
                                for bus, units_ in pinned.items() for nm, p, q in units_]
    return replace(case, buses=buses, loads=loads,
                   generators=[g for g in case.generators if g.name not in gone]), notes
