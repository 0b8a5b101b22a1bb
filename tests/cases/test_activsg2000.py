"""The synthetic Texas 2000-bus case (MATPOWER's case_ACTIVSg2000.m): its power flow against
the file's stored solution, and the classical-machine rule.

Reference: the stored (PowerWorld) voltages of the file.  164 PV buses sit off their set
points because their units are at a reactive limit there (every such unit's stored Qg equals
its Qmin or Qmax); with them made PQ at that limit (``with_stored_q_limits``) the Newton
solution agrees with the stored voltages within 6.7e-5 pu and 0.047 deg, the size the stored
solution's own residual allows (its largest power mismatch is 5.7e-4 pu, PowerWorld's
tolerance).
"""

from __future__ import annotations

import numpy as np
import pytest

from etadesign.cases.builtin import (
    CLASSICAL_RULE,
    builtin_path,
    case_format,
    classical_machine_data,
    load_case,
)
from etadesign.cases.stored import with_stored_q_limits
from etadesign.network import solve_power_flow
from etadesign.network.ybus import build_ybus


@pytest.fixture(scope="module")
def tx2000():
    return load_case("activsg2000")


def test_file_counts(tx2000):
    c = tx2000.case
    assert case_format(builtin_path("activsg2000")) == "matpower"
    assert (len(c.buses), len(c.branches), len(c.generators)) == (2000, 3206, 432)
    assert tx2000.dynamic is None


def test_power_flow_against_the_stored_solution(tx2000):
    cf = tx2000.case_file
    case, notes = with_stored_q_limits(cf)
    pinned = [n for n in notes if "at q_m" in n]
    assert len(pinned) == 164
    pf = solve_power_flow(case, tol=1e-10)
    dv = max(abs(pf.vm_by_bus[n] - v) for n, v in cf.stored_vm.items())
    da = max(abs(pf.va_deg_by_bus[n] - v) for n, v in cf.stored_va_deg.items())
    assert dv < 1e-4 and da < 0.05
    # the bound is the stored solution's own residual, not the solver's
    ybus, _ = build_ybus(case)
    nb = case.bus_numbers
    v = np.array([cf.stored_vm[n] * np.exp(1j * np.deg2rad(cf.stored_va_deg[n])) for n in nb])
    s = v * np.conj(ybus @ v)
    spec = np.zeros(len(nb), complex)
    for ld in case.loads:
        spec[case.bus_index[ld.bus]] -= complex(ld.p, ld.q)
    for g in case.generators:
        spec[case.bus_index[g.bus]] += g.p
    kind = np.array([b.kind for b in case.buses])
    p_mis = np.abs((s - spec).real)[kind != "slack"].max()
    assert 1e-4 < p_mis < 1e-3
    # without the limits the set points of those units hold instead: 0.035 pu off
    pf0 = solve_power_flow(cf.case, tol=1e-10)
    assert max(abs(pf0.vm_by_bus[n] - v) for n, v in cf.stored_vm.items()) > 0.03


def test_classical_rule_on_each_units_base(tx2000):
    cf = tx2000.case_file
    data = classical_machine_data(cf)
    assert set(data) == {g.name for g in cf.case.generators}
    for nm, d in data.items():
        k = cf.mbase_mva[nm] / 100.0
        assert d == pytest.approx({"H": CLASSICAL_RULE["H_s"] * k,
                                   "x_d_prime": CLASSICAL_RULE["x_d_prime_pu"] / k, "D": 0.0})
    with pytest.raises(ValueError, match="field 'h_s' = 0; accepted: a finite number > 0"):
        classical_machine_data(cf, h_s=0)
    with pytest.raises(ValueError, match="field 'd_pu' = -1"):
        classical_machine_data(cf, d_pu=-1)
    with pytest.raises(ValueError, match="field 'v_tol'"):
        with_stored_q_limits(cf, v_tol=0)
    with pytest.raises(ValueError, match="field 'q_tol'"):
        with_stored_q_limits(cf, q_tol=float("nan"))
