"""Write a validated case as a PSS/E RAW (revision 33) file, for ANDES to read the same network.

Used by ``tests/data/andes/make_ieee39_eig.sh`` and ``tests/analysis/test_system_modes.py``:
MATPOWER's ``case39.m`` (the toolkit's built-in ieee39) as RAW, every unit with MBASE = 100 MVA
(the base of the shipped ``ieee39.dyr``), loads constant power (converted to impedances by both
programs in the time domain), lines with their total charging ``B = 2 b_half``, a branch with
``tap != 1`` or a phase shift as a two-winding transformer (CW = CZ = CM = 1, ``WINDV1 = tap``,
``WINDV2 = 1``, so the toolkit reads back ``tap = t1/t2``, ``z = Z t2^2`` unchanged).  Bus areas
as given.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["write_raw"]


def write_raw(case: Any, path: str | Path, areas: Mapping[int, int] | None = None,
              solution: tuple[Mapping[int, float], Mapping[int, float]] | None = None) -> Path:
    """Write ``case`` (:class:`etadesign.network.Case`) to ``path`` as RAW rev 33."""
    areas = dict(areas or {})
    kind = {"pq": 1, "pv": 2, "slack": 3}
    vm, va = solution if solution is not None else ({}, {})
    sb = case.base_mva
    out = [f"0, {sb:.2f}, 33, 0, 1, {case.f_hz:.2f}     / written by raw_from_case.py",
           str(case.name)[:60], "RAW rev 33"]
    for b in case.buses:
        ide = kind[b.kind]
        out.append(f"{b.number},'B{b.number}', {b.base_kv or 1.0:.4f},{ide},"
                   f"{areas.get(b.number, 1)},1,1,{vm.get(b.number, b.v_set):.10f},"
                   f"{va.get(b.number, b.angle_set_deg):.10f},"
                   "1.1,0.9,1.1,0.9")
    out.append("0 / END OF BUS DATA, BEGIN LOAD DATA")
    for i, ld in enumerate(case.loads):
        out.append(f"{ld.bus},'{i % 9 + 1}',1,{areas.get(ld.bus, 1)},1,{ld.p * sb:.10f},"
                   f"{ld.q * sb:.10f},0,0,0,0,1,1,0")
    out.append("0 / END OF LOAD DATA, BEGIN FIXED SHUNT DATA")
    for i, sh in enumerate(case.shunts):
        out.append(f"{sh.bus},'{i % 9 + 1}',1,{sh.g * sb:.10f},{sh.b * sb:.10f}")
    out.append("0 / END OF FIXED SHUNT DATA, BEGIN GENERATOR DATA")
    for g in case.generators:
        qt = g.q_max * sb if g.q_max != float("inf") else 9999.0
        qb = g.q_min * sb if g.q_min != -float("inf") else -9999.0
        out.append(f"{g.bus},'1',{g.p * sb:.10f},0,{qt:.6f},{qb:.6f},{g.v_set:.10f},0,100.0,"
                   "0,1,0,0,1,1,100,9999,-9999,1,1,0,1,0,1,0,1,0,1,0,1.0")
    out.append("0 / END OF GENERATOR DATA, BEGIN BRANCH DATA")
    xf = []
    for k, br in enumerate(case.branches):
        if br.tap != 1.0 or br.phase_deg != 0.0:
            xf.append(br)
            continue
        out.append(f"{br.from_bus},{br.to_bus},'{k % 9 + 1}',{br.r:.10f},{br.x:.10f},"
                   f"{2 * br.b_half:.10f},0,0,0,0,0,0,0,1,1,0,1,1")
    out.append("0 / END OF BRANCH DATA, BEGIN TRANSFORMER DATA")
    for k, br in enumerate(xf):
        if br.b_half != 0.0:
            raise ValueError(f"write_raw: transformer {br.from_bus}-{br.to_bus} has line "
                             "charging, which a RAW transformer cannot hold")
        out += [f"{br.from_bus},{br.to_bus},0,'{k % 9 + 1}',1,1,1,0,0,2,'T{k}',1,1,1",
                f"{br.r:.10f},{br.x:.10f},{sb:.2f}",
                f"{br.tap:.10f},0,{br.phase_deg:.10f},0,0,0,0,0,1.1,0.9,1.1,0.9,33,0,0,0,0",
                "1.0,0"]
    out.append("0 / END OF TRANSFORMER DATA, BEGIN AREA DATA")
    for tail in ("AREA", "TWO-TERMINAL DC", "VSC DC LINE", "IMPEDANCE CORRECTION",
                 "MULTI-TERMINAL DC", "MULTI-SECTION LINE", "ZONE", "INTER-AREA TRANSFER",
                 "OWNER", "FACTS DEVICE", "SWITCHED SHUNT", "GNE DEVICE", "INDUCTION MACHINE"):
        out.append(f"0 / END OF {tail} DATA")
    out.append("Q")
    p = Path(path)
    p.write_text("\n".join(out) + "\n")
    return p
