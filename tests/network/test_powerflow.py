"""Power flow, bus admittance matrix and Jacobian against references derived independently.

References: the published WSCC 9-bus power flow (Anderson & Fouad; Sauer & Pai, example 7.1),
closed-form two-bus solutions, a dense admittance matrix built here from the physical
ideal-transformer + π model, and finite differences of the mismatch.
"""

from __future__ import annotations

import cmath
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from etadesign.cases import wscc9
from etadesign.cases.wscc9 import WSCC9_PUBLISHED_GENERATION, WSCC9_PUBLISHED_VOLTAGES
from etadesign.network import (
    Branch,
    Bus,
    Case,
    Generator,
    Load,
    PowerFlowError,
    build_branch_ybus,
    build_ybus,
    power_flow_jacobian,
    power_flow_to_dict,
    power_mismatch,
    solve_power_flow,
)

# Published WSCC 9-bus power flow (DESIGN.md section 3): bus -> (|V| pu, angle deg).
PUBLISHED_V = {
    1: (1.040, 0.0), 2: (1.025, 9.3), 3: (1.025, 4.7), 4: (1.026, -2.2), 5: (0.996, -4.0),
    6: (1.013, -3.7), 7: (1.026, 3.7), 8: (1.016, 0.7), 9: (1.032, 2.0),
}
PUBLISHED_GEN = {"G1": (0.716, 0.27), "G2": (1.63, 0.067), "G3": (0.85, -0.109)}

# The table is rounded to 3 decimals in |V| and 0.1 degree in angle: a correct solution may
# differ from it by up to half a unit in the last digit.
TOL_VM = 5e-4  # pu
TOL_VA = 0.05  # degrees
# Generation is given to 3 decimals (2 for G1's Q, 0.27): 2e-3 pu covers that rounding.
TOL_GEN = 2e-3  # pu


@pytest.fixture(scope="module")
def pf_original():
    return solve_power_flow(wscc9(original=True))


@pytest.fixture(scope="module")
def pf_ibr():
    return solve_power_flow(wscc9())


# ---------------------------------------------------------------------------------------------
# independent references
# ---------------------------------------------------------------------------------------------
def reference_ybus(case: Case) -> np.ndarray:
    """Dense Ybus from the physical model, one branch at a time.

    The from-bus voltage is ``t`` times the internal node voltage (ideal transformer, complex
    ratio t = tap e^{j phase}); the π section (series y_s, shunt j b_half at both ends) sits
    between the internal node and the to bus; the ideal transformer conserves power, so the
    from-side current is the internal current divided by conj(t). The two columns of each
    branch's 2x2 block are the end currents for unit voltage at one end, zero at the other.
    """
    idx = case.bus_index
    y = np.zeros((len(idx), len(idx)), dtype=complex)
    for br in case.branches:
        ys = 1.0 / complex(br.r, br.x)
        t = br.tap * cmath.exp(1j * math.radians(br.phase_deg))

        def currents(vf, vt, ys=ys, t=t, bh=br.b_half):
            v_int = vf / t
            i_int = ys * (v_int - vt) + 1j * bh * v_int  # leaving the internal node
            i_f = i_int / t.conjugate()
            i_t = ys * (vt - v_int) + 1j * bh * vt
            return i_f, i_t

        f, k = idx[br.from_bus], idx[br.to_bus]
        for col, (vf, vt) in ((f, (1.0, 0.0)), (k, (0.0, 1.0))):
            i_f, i_t = currents(vf, vt)
            y[f, col] += i_f
            y[k, col] += i_t
    return y


def specified_injections(case: Case, result) -> np.ndarray:
    """S_gen - S_load per bus from the case data; slack P/Q and PV Q from the result."""
    idx = case.bus_index
    s = np.zeros(len(idx), dtype=complex)
    for ld in case.loads:
        s[idx[ld.bus]] -= complex(ld.p, ld.q)
    for g in case.generators:
        kind = case.bus(g.bus).kind
        p = result.gen_p[g.name] if kind == "slack" else g.p
        s[idx[g.bus]] += complex(p, result.gen_q[g.name])
    return s


def tapped_case() -> Case:
    """A 4-bus meshed case with an off-nominal tap, a phase shifter and line charging."""
    buses = [
        Bus(1, "slack", v_set=1.02, angle_set_deg=5.0),
        Bus(2, "pv", v_set=1.01),
        Bus(3, "pq"),
        Bus(4, "pq"),
    ]
    branches = [
        Branch(1, 3, r=0.002, x=0.06, tap=1.05, name="T1-3"),
        Branch(2, 4, r=0.001, x=0.05, tap=0.97, phase_deg=-4.0, name="T2-4"),
        Branch(3, 4, r=0.02, x=0.15, b_half=0.12, name="L3-4"),
        Branch(1, 4, r=0.03, x=0.2, b_half=0.1, name="L1-4"),
        Branch(3, 4, r=0.025, x=0.18, b_half=0.1, name="L3-4b"),  # parallel line
    ]
    loads = [Load(3, 0.9, 0.3), Load(4, 0.6, 0.25), Load(4, 0.1, -0.05)]
    gens = [Generator(1, "S", 0.0, 1.02), Generator(2, "P", 0.7, 1.01)]
    return Case("tapped", buses, branches, loads, gens)


# ---------------------------------------------------------------------------------------------
# WSCC 9-bus against the published table
# ---------------------------------------------------------------------------------------------
def test_published_table_constants_match_design():
    assert dict(WSCC9_PUBLISHED_VOLTAGES) == PUBLISHED_V
    assert dict(WSCC9_PUBLISHED_GENERATION) == PUBLISHED_GEN


@pytest.mark.parametrize("bus", sorted(PUBLISHED_V))
def test_wscc9_voltages_match_published(pf_original, bus):
    vm_pub, va_pub = PUBLISHED_V[bus]
    assert abs(pf_original.vm_by_bus[bus] - vm_pub) <= TOL_VM
    assert abs(pf_original.va_deg_by_bus[bus] - va_pub) <= TOL_VA


@pytest.mark.parametrize("name", sorted(PUBLISHED_GEN))
def test_wscc9_generation_matches_published(pf_original, name):
    p_pub, q_pub = PUBLISHED_GEN[name]
    assert abs(pf_original.gen_p[name] - p_pub) <= TOL_GEN
    assert abs(pf_original.gen_q[name] - q_pub) <= TOL_GEN


def test_wscc9_converges_quickly(pf_original):
    assert pf_original.converged
    assert 2 <= pf_original.iterations <= 6
    assert pf_original.mismatch < 1e-10
    assert pf_original.slack_p == pytest.approx(pf_original.gen_p["G1"])
    assert pf_original.slack_q == pytest.approx(pf_original.gen_q["G1"])


def test_wscc9_ibr_variant_same_operating_point(pf_original, pf_ibr):
    assert set(pf_ibr.gen_p) == {"G1", "IBR", "G3"}
    np.testing.assert_allclose(pf_ibr.v, pf_original.v, rtol=0, atol=1e-12)
    assert pf_ibr.gen_q["IBR"] == pytest.approx(pf_original.gen_q["G2"], abs=1e-12)


def test_wscc9_data_conventions():
    case = wscc9()
    assert [b.base_kv for b in case.buses] == [16.5, 18.0, 13.8] + [230.0] * 6
    assert case.base_mva == 100.0 and case.f_hz == 60.0
    assert {b.number: b.kind for b in case.buses}[1] == "slack"
    # total line charging of line 4-5 is 0.176 pu, stored as 0.088 per end
    line45 = next(br for br in case.branches if (br.from_bus, br.to_bus) == (4, 5))
    assert line45.b_half == 0.088


# ---------------------------------------------------------------------------------------------
# admittance matrix
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: wscc9(original=True), tapped_case])
def test_ybus_matches_physical_model(make):
    case = make()
    ybus, index = build_ybus(case)
    assert index == {n: i for i, n in enumerate(case.bus_numbers)}
    np.testing.assert_allclose(ybus.toarray(), reference_ybus(case), rtol=0, atol=1e-12)


def test_ybus_untapped_is_symmetric_and_rows_sum_to_charging():
    case = wscc9()
    y = build_ybus(case)[0].toarray()
    np.testing.assert_allclose(y, y.T, atol=1e-14)
    charging = np.zeros(9)
    idx = case.bus_index
    for br in case.branches:
        charging[idx[br.from_bus]] += br.b_half
        charging[idx[br.to_bus]] += br.b_half
    np.testing.assert_allclose(y.sum(axis=1), 1j * charging, atol=1e-12)


def test_phase_shifter_makes_ybus_asymmetric():
    y = build_ybus(tapped_case())[0].toarray()
    assert abs(y[1, 3] - y[3, 1]) > 1e-3


@settings(max_examples=40, deadline=None)
@given(
    r=st.floats(0.0, 0.1),
    x=st.floats(0.01, 0.5),
    b_half=st.floats(0.0, 0.3),
    tap=st.floats(0.8, 1.2),
    phase=st.floats(-30.0, 30.0),
)
def test_ybus_random_branch(r, x, b_half, tap, phase):
    case = Case(
        "two",
        [Bus(1, "slack"), Bus(2, "pq")],
        [Branch(1, 2, r, x, b_half=b_half, tap=tap, phase_deg=phase)],
        generators=[Generator(1, "S", 0.0, 1.0)],
    )
    np.testing.assert_allclose(build_ybus(case)[0].toarray(), reference_ybus(case), atol=1e-10)


def test_branch_blocks_reassemble_ybus_and_give_consistent_flows():
    case = tapped_case()
    ybus, index = build_ybus(case)
    yf, yt = build_branch_ybus(case)
    nl, nb = len(case.branches), len(index)
    cf = np.zeros((nl, nb))
    ct = np.zeros((nl, nb))
    for k, br in enumerate(case.branches):
        cf[k, index[br.from_bus]] = 1.0
        ct[k, index[br.to_bus]] = 1.0
    np.testing.assert_allclose(cf.T @ yf.toarray() + ct.T @ yt.toarray(), ybus.toarray(),
                               atol=1e-12)

    res = solve_power_flow(case)
    # each bus's injection is the sum of the flows leaving it into its branches
    s_from_branches = cf.T @ res.branch_s_from + ct.T @ res.branch_s_to
    np.testing.assert_allclose(s_from_branches, res.s_bus, atol=1e-10)
    # branch loss = total generation - total load
    loss = np.sum(res.branch_s_from + res.branch_s_to)
    total_gen = sum(complex(res.gen_p[g], res.gen_q[g]) for g in res.gen_p)
    total_load = sum(complex(ld.p, ld.q) for ld in case.loads)
    assert abs(loss - (total_gen - total_load)) < 1e-10
    # series losses of every branch are non-negative (r >= 0)
    assert np.all(res.branch_s_from.real + res.branch_s_to.real > -1e-12)


# ---------------------------------------------------------------------------------------------
# Kirchhoff at every bus
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [lambda: wscc9(original=True), wscc9, tapped_case])
def test_kirchhoff_injections_at_every_bus(make):
    case = make()
    res = solve_power_flow(case)
    y = reference_ybus(case)
    v = np.asarray(res.v)
    s = v * np.conj(y @ v)
    s_spec = specified_injections(case, res)
    np.testing.assert_allclose(s, s_spec, rtol=0, atol=1e-9)
    for b in case.buses:
        i = case.bus_index[b.number]
        if b.kind != "pq":
            assert res.vm[i] == pytest.approx(b.v_set, abs=1e-12)
        if b.kind == "slack":
            assert res.va_deg[i] == pytest.approx(b.angle_set_deg, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# Jacobian against finite differences
# ---------------------------------------------------------------------------------------------
def _problem(case: Case):
    ybus, index = build_ybus(case)
    kinds = np.array([b.kind for b in case.buses])
    pv, pq = np.flatnonzero(kinds == "pv"), np.flatnonzero(kinds == "pq")
    s_spec = np.zeros(len(index), dtype=complex)
    for ld in case.loads:
        s_spec[index[ld.bus]] -= complex(ld.p, ld.q)
    for g in case.generators:
        s_spec[index[g.bus]] += g.p
    return ybus, pv, pq, s_spec


@pytest.mark.parametrize("make", [wscc9, tapped_case])
@pytest.mark.parametrize("seed", [0, 1])
def test_jacobian_equals_finite_differences(make, seed):
    case = make()
    ybus, pv, pq, s_spec = _problem(case)
    pvpq = np.concatenate([pv, pq])
    rng = np.random.default_rng(seed)
    nb = ybus.shape[0]
    vm0 = 1.0 + 0.05 * rng.standard_normal(nb)
    va0 = 0.2 * rng.standard_normal(nb)

    def v_of(x):
        va, vm = va0.copy(), vm0.copy()
        va[pvpq] = x[: pvpq.size]
        vm[pq] = x[pvpq.size:]
        return vm * np.exp(1j * va)

    x0 = np.concatenate([va0[pvpq], vm0[pq]])
    jac = power_flow_jacobian(ybus, v_of(x0), pvpq, pq).toarray()
    h = 1e-6
    fd = np.empty_like(jac)
    for k in range(x0.size):
        e = np.zeros_like(x0)
        e[k] = h
        fd[:, k] = (power_mismatch(ybus, v_of(x0 + e), s_spec, pvpq, pq)
                    - power_mismatch(ybus, v_of(x0 - e), s_spec, pvpq, pq)) / (2 * h)
    assert jac.shape == (pvpq.size + pq.size,) * 2
    np.testing.assert_allclose(jac, fd, rtol=1e-6, atol=1e-6 * np.abs(jac).max())


# ---------------------------------------------------------------------------------------------
# closed-form two-bus solutions
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("e", "alpha_deg", "r", "x", "p", "q"),
    [
        (1.0, 0.0, 0.01, 0.1, 0.8, 0.3),
        (1.05, 12.0, 0.05, 0.2, 1.5, -0.2),
        (0.98, -7.0, 0.0, 0.3, 0.5, 0.5),
        (1.0, 0.0, 0.1, 0.1, 1.0, 0.0),  # R = X
    ],
)
def test_two_bus_pq_closed_form(e, alpha_deg, r, x, p, q):
    """Slack E∠α feeds a constant-power load S = P + jQ through z = r + jx.

    E = V2 + z S*/V2*  =>  E V2* = |V2|² + z S*, whose squared magnitude gives
    |V2|⁴ + (2(rP + xQ) − E²)|V2|² + |z|²|S|² = 0 (upper root) and
    arg V2 = α − arg(|V2|² + z S*).
    """
    z = complex(r, x)
    s = complex(p, q)
    c = e**2 - 2.0 * (r * p + x * q)
    vm2 = math.sqrt((c + math.sqrt(c**2 - 4.0 * abs(z) ** 2 * abs(s) ** 2)) / 2.0)
    va2 = math.radians(alpha_deg) - cmath.phase(vm2**2 + z * s.conjugate())
    case = Case(
        "2-bus PQ",
        [Bus(1, "slack", v_set=e, angle_set_deg=alpha_deg), Bus(2, "pq")],
        [Branch(1, 2, r, x)],
        [Load(2, p, q)],
        [Generator(1, "S", 0.0, e)],
    )
    res = solve_power_flow(case)
    assert res.vm_by_bus[2] == pytest.approx(vm2, abs=1e-10)
    assert math.radians(res.va_deg_by_bus[2]) == pytest.approx(va2, abs=1e-10)
    i_line = (res.voltage(1) - res.voltage(2)) / z
    assert complex(res.slack_p, res.slack_q) == pytest.approx(res.voltage(1) * i_line.conjugate(),
                                                              abs=1e-10)


@pytest.mark.parametrize(("e", "vs", "x", "p"), [(1.0, 1.0, 0.2, 1.0), (1.04, 1.02, 0.5, 0.9)])
def test_two_bus_pv_lossless_closed_form(e, vs, x, p):
    """P = E Vs sin δ / x; Q2 = (Vs² − E Vs cos δ)/x; Q1 = (E² − E Vs cos δ)/x."""
    delta = math.asin(p * x / (e * vs))
    case = Case(
        "2-bus PV",
        [Bus(1, "slack", v_set=e), Bus(2, "pv", v_set=vs)],
        [Branch(1, 2, 0.0, x)],
        generators=[Generator(1, "S", 0.0, e), Generator(2, "P", p, vs)],
    )
    res = solve_power_flow(case)
    assert math.radians(res.va_deg_by_bus[2]) == pytest.approx(delta, abs=1e-10)
    assert res.gen_q["P"] == pytest.approx((vs**2 - e * vs * math.cos(delta)) / x, abs=1e-10)
    assert res.slack_p == pytest.approx(-p, abs=1e-10)
    assert res.slack_q == pytest.approx((e**2 - e * vs * math.cos(delta)) / x, abs=1e-10)


@pytest.mark.parametrize(("tap", "phase"), [(1.1, 0.0), (0.9, 0.0), (1.0, 30.0), (1.05, -10.0)])
def test_unloaded_transformer_ratio_on_from_side(tap, phase):
    """No load, no charging: the to-bus voltage is V1 / (tap e^{j phase})."""
    case = Case(
        "tap",
        [Bus(1, "slack", v_set=1.0), Bus(2, "pq")],
        [Branch(1, 2, 0.01, 0.1, tap=tap, phase_deg=phase)],
        generators=[Generator(1, "S", 0.0, 1.0)],
    )
    res = solve_power_flow(case)
    expected = 1.0 / (tap * cmath.exp(1j * math.radians(phase)))
    assert res.voltage(2) == pytest.approx(expected, abs=1e-10)


def test_single_bus_case():
    case = Case("one", [Bus(1, "slack", v_set=1.0)], [], [Load(1, 0.5, 0.1)],
                [Generator(1, "S", 0.0, 1.0)])
    res = solve_power_flow(case)
    assert res.iterations == 0
    assert res.gen_p["S"] == pytest.approx(0.5) and res.gen_q["S"] == pytest.approx(0.1)


# ---------------------------------------------------------------------------------------------
# non-convergence and arguments
# ---------------------------------------------------------------------------------------------
def test_infeasible_load_raises_power_flow_error():
    case = wscc9()
    heavy = replace(case, loads=[replace(ld, p=100 * ld.p, q=100 * ld.q) for ld in case.loads])
    with pytest.raises(PowerFlowError) as info:
        solve_power_flow(heavy, max_iter=30)
    err = info.value
    assert isinstance(err, RuntimeError)
    assert 1 <= err.iterations <= 30
    assert not err.mismatch <= 1e-10  # large or nan, never converged
    assert str(err.iterations) in str(err)


def test_iteration_limit_raises_with_count_and_mismatch():
    with pytest.raises(PowerFlowError, match=r"did not converge in 1 iterations") as info:
        solve_power_flow(wscc9(), max_iter=1)
    assert info.value.iterations == 1
    assert info.value.mismatch > 1e-10
    assert f"{info.value.mismatch:.3e}" in str(info.value)


@pytest.mark.parametrize(("kw", "field"), [({"tol": 0.0}, "tol"), ({"tol": float("nan")}, "tol"),
                                            ({"max_iter": 0}, "max_iter")])
def test_bad_solver_arguments(kw, field):
    with pytest.raises(ValueError, match=field):
        solve_power_flow(wscc9(), **kw)


# ---------------------------------------------------------------------------------------------
# Q limits
# ---------------------------------------------------------------------------------------------
def _with_g2_limits(q_min, q_max):
    case = wscc9(original=True)
    gens = [replace(g, q_min=q_min, q_max=q_max) if g.name == "G2" else g
            for g in case.generators]
    return replace(case, generators=gens)


def test_q_limit_switches_pv_to_pq(pf_original):
    case = _with_g2_limits(-1.0, 0.03)  # the unconstrained solution needs Q2 = 0.067
    free = solve_power_flow(case)
    assert free.pv_to_pq == () and free.gen_q["G2"] > 0.03
    res = solve_power_flow(case, enforce_q_limits=True)
    assert res.pv_to_pq == (2,)
    assert res.gen_q["G2"] == pytest.approx(0.03, abs=1e-9)
    assert res.gen_p["G2"] == pytest.approx(1.63, abs=1e-9)
    assert res.vm_by_bus[2] < 1.025 - 1e-4  # less Q -> lower terminal voltage
    s = np.asarray(res.v) * np.conj(reference_ybus(case) @ np.asarray(res.v))
    np.testing.assert_allclose(s, specified_injections(case, res), atol=1e-9)


def test_q_limit_lower_bound_and_inactive_limits(pf_original):
    low = solve_power_flow(_with_g2_limits(0.1, 1.0), enforce_q_limits=True)
    assert low.pv_to_pq == (2,) and low.gen_q["G2"] == pytest.approx(0.1, abs=1e-9)
    assert low.vm_by_bus[2] > 1.025
    loose = solve_power_flow(_with_g2_limits(-1.0, 1.0), enforce_q_limits=True)
    assert loose.pv_to_pq == ()
    np.testing.assert_allclose(loose.v, pf_original.v, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# result object and JSON summary
# ---------------------------------------------------------------------------------------------
def test_result_arrays_are_read_only(pf_ibr):
    with pytest.raises(ValueError):
        pf_ibr.v[0] = 0.0


def test_power_flow_to_dict_is_json_ready(pf_ibr):
    d = json.loads(json.dumps(power_flow_to_dict(pf_ibr)))
    assert d["converged"] is True
    assert d["iterations"] == pf_ibr.iterations
    assert d["max_mismatch_pu"] == pytest.approx(pf_ibr.mismatch)
    assert [b["bus"] for b in d["buses"]] == list(range(1, 10))
    for b in d["buses"]:
        assert b["vm_pu"] == pytest.approx(pf_ibr.vm_by_bus[b["bus"]], abs=0)
        assert b["va_deg"] == pytest.approx(pf_ibr.va_deg_by_bus[b["bus"]], abs=0)
    assert [(g["name"], g["bus"]) for g in d["generators"]] == [("G1", 1), ("IBR", 2), ("G3", 3)]
    ibr = d["generators"][1]
    assert (ibr["p_pu"], ibr["q_pu"]) == (pf_ibr.gen_p["IBR"], pf_ibr.gen_q["IBR"])
    assert len(d["branches"]) == 9
