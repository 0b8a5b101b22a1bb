"""The network residual's sparse nodal form (:mod:`etadesign.plants.network_trace`).

Checked here: the form's size grows linearly with the network (every bus's residual reads
only its own and its neighbours' voltages; operation counts of chains of 8, 16 and 32 buses);
the parameters are the values of Y on a fixed pattern, so every kind of event is a change of
values of one form (Y read back from the parameters equals the bus admittance matrix of
:func:`etadesign.network.ybus.build_ybus` plus the state's shunts); the sparse Newton path of
the python-control evaluation (Kirchhoff's law at the solution, 1e-10); and the row scale that
keeps a bolted fault solvable to the 1e-12 tolerance.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
import scipy.sparse as sps
import sympy as sp

import etadesign.plants.network as network_module
from etadesign.network import Branch, Bus, Case, Generator, Load, Shunt
from etadesign.network.ybus import build_ybus
from etadesign.plants import network_plant, wscc9_plant
from etadesign.plants.network_trace import newton_solve

KCL_TOL = 1e-10                  # pu current, relative to the largest injection


def _chain(n: int, tie: float | None = None):
    """n buses: a classical machine at 1, the IBR at 2 (to 3), a chain 1-3-4-...-n closed
    by a branch n-1, loads at every other bus, a bus shunt and a parallel branch; ``tie``:
    a branch 4-5 of that reactance beside the chain's (its power flow, which rounding keeps
    above 1e-12 pu, to 1e-9 pu)."""
    buses = [Bus(1, "slack", v_set=1.02), Bus(2, "pv", v_set=1.0)]
    buses += [Bus(b, "pq") for b in range(3, n + 1)]
    branches = [Branch(2, 3, 0.0, 0.06), Branch(1, 3, 0.01, 0.08, b_half=0.02),
                Branch(1, 3, 0.01, 0.08, b_half=0.02)]
    branches += [Branch(b, b + 1, 0.01, 0.05, b_half=0.01) for b in range(3, n)]
    branches += [Branch(n, 1, 0.02, 0.1)]
    if tie is not None:
        branches += [Branch(4, 5, 0.0, tie)]
    loads = [Load(b, 0.6 / (n // 2), 0.2 / (n // 2)) for b in range(4, n + 1, 2)]
    case = Case(name=f"chain{n}", buses=buses, branches=branches, loads=loads,
                generators=(Generator(1, "G1", 0.0, 1.02), Generator(2, "IBR", 0.3, 1.0)),
                shunts=(Shunt(n, 0.0, 0.05),))
    return network_plant(case, {"G1": {"H": 5.0, "x_d_prime": 0.2, "D": 0.0}},
                         machine="classical", governors=False, ibr_bus=2, ibr_adjacent_bus=3,
                         load_input_bus=4, name=f"chain{n}",
                         pf_tol=1e-12 if tie is None else 1e-9)


@pytest.fixture(scope="module")
def chains():
    return {n: _chain(n) for n in (8, 16, 32)}


def _neighbours(case) -> dict[int, set[int]]:
    idx = case.bus_index
    nb = {r: {r} for r in idx.values()}
    for br in case.branches:
        f, t = idx[br.from_bus], idx[br.to_bus]
        nb[f].add(t)
        nb[t].add(f)
    return nb


def test_each_bus_residual_reads_only_its_neighbours_and_the_size_is_linear(chains):
    ops = {}
    for n, plant in chains.items():
        tr = plant.algebraic_trace()
        assert len(tr.z) == len(tr.h) == 2 * n          # every bus voltage, nothing else
        zrow = {s: j // 2 for j, s in enumerate(tr.z)}
        near = _neighbours(plant.case)
        for i, e in enumerate(tr.h):
            rows = {zrow[s] for s in e.free_symbols if s in zrow}
            assert rows <= near[i // 2], (n, i // 2, rows - near[i // 2])
        ops[n] = sum(sp.count_ops(e) for e in tr.h)
        # p: 2 per pattern entry (n diagonals + 2 per distinct branch pair), n row scales,
        # 4 branch coefficients, 2 flags
        pairs = {frozenset((b.from_bus, b.to_bus)) for b in plant.case.branches}
        assert len(tr.p) == 2 * (n + 2 * len(pairs)) + n + 4 + 2
    # the same cost per added bus from 8 to 16 and from 16 to 32 buses (a form dense in the
    # buses would double it)
    per_bus = [(ops[16] - ops[8]) / 8, (ops[32] - ops[16]) / 16]
    assert per_bus[1] == pytest.approx(per_bus[0], rel=0.05), ops


def _kcl(plant, sol, u) -> float:
    """max |Y v + y_sh v + y_in v - i_dev| / max |i_dev| at a network solution."""
    idx = plant.case.bus_index
    v = sol.v
    mis = plant.ybus @ v
    for bus, y in plant.shunt_admittance().items():
        mis[idx[bus]] += y * v[idx[bus]]
    mis[idx[plant.load_input_bus]] += complex(u[-2], u[-1]) * v[idx[plant.load_input_bus]]
    inj = np.zeros_like(v)
    for nm, i in sol.machine_currents.items():
        inj[idx[plant.case.generator(nm).bus]] += i
    if plant.has_ibr:
        inj[idx[plant.h]] += sol.ibr_current
    return float(np.max(np.abs(mis - inj)) / np.max(np.abs(inj)))


def test_large_network_is_solved_with_a_sparse_jacobian(chains):
    plant = chains[32]
    num = plant._numeric()
    tr = plant.algebraic_trace()
    args = (plant.x0.tolist(), plant.u0.tolist(), plant._z_op.tolist(), tr.p_values().tolist())
    jac = num.h_z(*args)
    assert sps.issparse(jac) and jac.shape == (64, 64)
    assert jac.nnz <= 4 * plant.ybus.nnz + 8             # 2x2 blocks on the pattern of Y
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = plant.x0 + np.r_[rng.uniform(-0.2, 0.2), rng.uniform(-1e-3, 1e-3)]
        u = plant.u0 + np.r_[rng.uniform(-0.2, 0.2, 2), rng.uniform(0.0, 0.3, 2)]
        sol = plant.network_solution(x, u)
        assert sol.converged and sol.iterations > 0
        assert _kcl(plant, sol, u) < KCL_TOL


def test_newton_solve_takes_a_sparse_jacobian():
    """Dense and sparse Jacobians give the same iterates; a singular one stops the
    iteration without an exception."""
    n = 40
    A = sps.diags([np.full(n - 1, -1.0), np.full(n, 3.0), np.full(n - 1, -1.0)], [-1, 0, 1],
                  format="csc")
    b = np.linspace(0.5, 1.5, n)

    def h(z):
        return A @ z + 0.1 * z ** 3 - b

    def hz_sparse(z):
        return A + sps.diags(0.3 * z ** 2)

    z_d, it_d, e_d = newton_solve(h, lambda z: hz_sparse(z).toarray(), np.zeros(n))
    z_s, it_s, e_s = newton_solve(h, hz_sparse, np.zeros(n))
    assert it_d == it_s > 2 and e_s <= 1e-12 and e_d <= 1e-12
    assert np.max(np.abs(z_s - z_d)) < 1e-14
    z0 = np.ones(n)
    z, it, err = newton_solve(h, lambda z: sps.csc_matrix((n, n)), z0)
    assert it == 0 and np.array_equal(z, z0) and err == float(np.max(np.abs(h(z0))))


def _y_from_parameters(plant, p: np.ndarray) -> np.ndarray:
    """Y as the DAE form reads it: the values of its parameters G_<i>_<j>, B_<i>_<j>."""
    n = len(plant.bus_numbers)
    Y = np.zeros((n, n), dtype=complex)
    for sym, val in zip(plant.algebraic_trace().p, p, strict=True):
        m = re.fullmatch(rf"{plant.name}_p_([GB])_(\d+)_(\d+)", sym.name)
        if m:
            Y[int(m[2]), int(m[3])] += val if m[1] == "G" else 1j * val
    return Y


@pytest.fixture(scope="module")
def wscc9():
    return wscc9_plant()


def test_every_event_is_a_change_of_the_parameter_values(wscc9):
    """Fault (at a bus without a load), branch trip, load change, machine trip: one form,
    and Y read from its parameters is Y_bus of the branches in service plus the shunts."""
    plant = wscc9
    tr = plant.algebraic_trace()
    s0 = plant.nominal_network
    states = {"nominal": s0, "fault": plant.with_fault(s0, 4, 0.0, 0.05),
              "trip": plant.with_branch_tripped(s0, 6, 9),
              "load": plant.with_load_change(s0, 8, scale=1.3),
              "machine": plant.with_generator_tripped(s0, "G3")}
    case = plant.case
    for name, st in states.items():
        p = plant.network_parameters(st)
        assert p.size == len(tr.p), name
        sub = replace(case, branches=[b for b, on in zip(case.branches, st.branches,
                                                         strict=True) if on])
        ref = build_ybus(sub)[0].toarray()
        for bus, y in plant.shunt_admittance(st).items():
            ref[case.bus_index[bus], case.bus_index[bus]] += y
        assert np.max(np.abs(_y_from_parameters(plant, p) - ref)) < 1e-13, name
        assert plant.algebraic_trace() is tr
    # the machine trip is its flag: Y is unchanged (the machine admittance is not folded)
    assert np.array_equal(plant.network_parameters(states["machine"])[:2 * 27],
                          plant.network_parameters(s0)[:2 * 27])


@pytest.mark.parametrize("scaled", [True, False])
def test_a_bus_tie_is_solved_to_the_tolerance_through_the_row_scale(monkeypatch, scaled):
    """A 1e-5 pu tie between buses 4 and 5 (row sums of |Y| 2e5 pu; activsg2000 has rows of
    6400 pu): the scaled rows meet max|h| <= 1e-12 and Kirchhoff's law; unscaled, the
    rounding of 2e5 pu x 1e-16 cannot."""
    if not scaled:
        monkeypatch.setattr(network_module, "Y_ROW_SCALE", 1e30)
    plant = _chain(8, tie=1e-5)
    x = plant.x0 + np.r_[0.05, 0.0]
    u = plant.u0 + np.r_[0.1, -0.05, 0.2, 0.0]
    sol = plant.network_solution(x, u)
    if scaled:
        assert sol.converged and sol.residual <= 1e-12
        assert _kcl(plant, sol, u) < KCL_TOL
    else:
        assert not sol.converged and sol.residual > 1e-12
