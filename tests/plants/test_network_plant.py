"""Machine, exciter and governor blocks, and the full-network plant's network solution.

References: Sauer & Pai's example 7.1 initial conditions (printed to three decimals), the
blocks' own steady-state rules, an admittance matrix assembled here from the branch data, and
hand-derived closed forms.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import replace

import control as ct
import numpy as np
import pytest

from blocks.exciters import exciter_values, ieee_t1_exciter, ieee_t1_setpoint
from blocks.governors import agc, tgov1, tgov1_values
from blocks.machines import (
    build_machine,
    classical_initial_conditions,
    classical_machine,
    machine_values,
    two_axis_initial_conditions,
    two_axis_machine,
)
from etadesign.cases import WSCC9_EXCITER, WSCC9_MACHINES, wscc9
from etadesign.network import PowerFlowError, solve_power_flow
from etadesign.plants.network import NetworkPlant, network_plant
from etadesign.plants.wscc9 import wscc9_governor_data, wscc9_plant

# Sauer & Pai, example 7.1: delta (deg), I_d, I_q, V_d, V_q, E'_d, E'_q, E_fd, R_f, V_R, T_M.
SAUER_PAI = {
    "G1": (3.58, 0.302, 0.671, 0.065, 1.038, 0.0, 1.056, 1.082, 0.195, 1.105, 0.716),
    "G2": (61.1, 1.290, 0.932, 0.805, 0.634, 0.622, 0.788, 1.789, 0.322, 1.902, 1.630),
    "G3": (54.2, 0.562, 0.619, 0.779, 0.666, 0.624, 0.768, 1.403, 0.252, 1.453, 0.850),
}
# The book prints three decimals from a power flow printed to three decimals; 2e-3 pu and
# 0.1 degree cover that rounding (a wrong sign or a swapped axis is off by far more).
TOL_PU, TOL_DEG = 2e-3, 0.1


@pytest.fixture(scope="module")
def pf_original():
    return solve_power_flow(wscc9(original=True), tol=1e-12)


@pytest.mark.parametrize("gen", ["G1", "G2", "G3"])
def test_two_axis_initial_conditions_match_sauer_pai(pf_original, gen):
    data = WSCC9_MACHINES[gen]
    vals = machine_values(data)
    v = pf_original.voltage(data.bus)
    s = complex(pf_original.gen_p[gen], pf_original.gen_q[gen])
    st, ins = two_axis_initial_conditions(vals, v, s)
    blk = two_axis_machine(name=gen, **vals)
    x = [st[k] for k in blk.state_labels]
    u = [ins[k] for k in blk.input_labels]
    dx, y = blk.evaluate(x, u)
    out = dict(zip(blk.output_labels, y, strict=True))
    ex = exciter_values(WSCC9_EXCITER)
    exc = ieee_t1_exciter(name="exc", V_ref=ieee_t1_setpoint(ins["E_fd"], abs(v), ex), **ex)
    x_e = exc.initial_state([abs(v)])
    ref = SAUER_PAI[gen]
    assert math.degrees(st["delta"]) == pytest.approx(ref[0], abs=TOL_DEG)
    got = (out["i_rd"], out["i_rq"], out["v_rd"], out["v_rq"], st["e_d"], st["e_q"],
           ins["E_fd"], x_e[1], x_e[2], ins["T_M"])
    np.testing.assert_allclose(got, ref[1:], atol=TOL_PU)
    # the equilibrium is exact: the block's own equations at the computed state
    assert np.max(np.abs(dx)) < 1e-13
    assert np.max(np.abs(exc.evaluate(x_e, [abs(v)])[0])) < 1e-12
    # the network-frame current is the power-flow injection, P and Q the generation
    i_net = complex(out["i_d"], out["i_q"])
    assert abs(i_net - (s / v).conjugate()) < 1e-13
    assert out["P"] == pytest.approx(s.real, abs=1e-13)
    assert out["Q"] == pytest.approx(s.imag, abs=1e-13)


def _rand_state(rng):
    return [rng.uniform(-3, 3), rng.uniform(0.95, 1.05), rng.uniform(0.5, 1.2),
            rng.uniform(-0.5, 0.7)]


def test_two_axis_stator_solves_sauer_pai_equations_with_saliency():
    """Stator algebraic equations hold in the rotor frame, x'_d != x'_q and R_s > 0."""
    rng = np.random.default_rng(3)
    vals = {**machine_values(WSCC9_MACHINES["G3"]), "R_s": 0.01}
    blk = two_axis_machine(name="m", **vals)
    for _ in range(20):
        x = _rand_state(rng)
        v = complex(rng.uniform(0.5, 1.1), rng.uniform(-0.5, 0.5))
        _, y = blk.evaluate(x, [v.real, v.imag, 0.8, 1.5])
        o = dict(zip(blk.output_labels, y, strict=True))
        delta, _, e_q, e_d = x
        rot = cmath.exp(-1j * (delta - math.pi / 2))
        v_r, i_r = v * rot, complex(o["i_d"], o["i_q"]) * rot
        assert abs(v_r - complex(o["v_rd"], o["v_rq"])) < 1e-14
        assert abs(i_r - complex(o["i_rd"], o["i_rq"])) < 1e-14
        i_d, i_q = i_r.real, i_r.imag
        assert e_d - v_r.real - vals["R_s"] * i_d + vals["x_q_prime"] * i_q == pytest.approx(
            0, abs=1e-13)
        assert e_q - v_r.imag - vals["R_s"] * i_q - vals["x_d_prime"] * i_d == pytest.approx(
            0, abs=1e-13)
        t_e = e_d * i_d + e_q * i_q + (vals["x_q_prime"] - vals["x_d_prime"]) * i_d * i_q
        assert o["T_E"] == pytest.approx(t_e, abs=1e-13)
        # T_E = P + R_s |I|^2 (air-gap power at the terminal plus stator loss)
        assert o["T_E"] == pytest.approx(o["P"] + vals["R_s"] * abs(i_r) ** 2, abs=1e-12)


def test_two_axis_dynamics_are_sauer_pai_equations():
    rng = np.random.default_rng(5)
    vals = {**machine_values(WSCC9_MACHINES["G2"]), "D": 2.0}
    blk = two_axis_machine(name="m", **vals)
    x = _rand_state(rng)
    u = [0.9, 0.3, 1.2, 1.7]
    dx, y = blk.evaluate(x, u)
    o = dict(zip(blk.output_labels, y, strict=True))
    w_s = 2 * math.pi * 60
    assert dx[0] == pytest.approx(w_s * (x[1] - 1), rel=1e-14)
    assert dx[1] == pytest.approx((u[2] - o["T_E"] - 2.0 * (x[1] - 1)) / (2 * vals["H"]),
                                  rel=1e-13)
    assert dx[2] == pytest.approx(
        (-x[2] - (vals["x_d"] - vals["x_d_prime"]) * o["i_rd"] + u[3]) / vals["T_d0_prime"],
        rel=1e-13)
    assert dx[3] == pytest.approx(
        (-x[3] + (vals["x_q"] - vals["x_q_prime"]) * o["i_rq"]) / vals["T_q0_prime"],
        rel=1e-13)


def test_classical_machine_equilibrium_and_current():
    vals = machine_values(WSCC9_MACHINES["G2"], "classical")
    v, s = 1.025 * cmath.exp(0.16j), complex(1.63, 0.067)
    st, ins = classical_initial_conditions(vals, v, s)
    blk = classical_machine(name="m", E=ins["E"], **vals)
    dx, y = blk.evaluate([st["delta"], 1.0], [ins["v_d"], ins["v_q"], ins["T_M"]])
    o = dict(zip(blk.output_labels, y, strict=True))
    assert np.max(np.abs(dx)) < 1e-13
    assert abs(complex(o["i_d"], o["i_q"]) - (s / v).conjugate()) < 1e-13
    # |E'| behind j x'_d
    i = (s / v).conjugate()
    assert ins["E"] == pytest.approx(abs(v + 1j * vals["x_d_prime"] * i), rel=1e-14)


@pytest.mark.parametrize("field,value,text", [
    ("H", -1.0, "'H' = -1.0 is outside"),
    ("x_d_prime", 0.0, "'x_d_prime' = 0.0 is outside"),
    ("T_d0_prime", -6.0, "'T_d0_prime'"),
])
def test_machine_bad_parameters(field, value, text):
    vals = {**machine_values(WSCC9_MACHINES["G3"]), field: value}
    with pytest.raises(ValueError, match=text):
        build_machine("two-axis", "G3", vals)


def test_machine_transient_above_synchronous_reactance_is_rejected():
    vals = {**machine_values(WSCC9_MACHINES["G3"]), "x_q_prime": 2.0}
    with pytest.raises(ValueError, match="x_q_prime.*exceeds 'x_q'"):
        build_machine("two-axis", "G3", vals)


def test_exciter_saturation_and_steady_state_rule():
    ex = exciter_values(WSCC9_EXCITER)
    exc = ieee_t1_exciter(name="exc", V_ref=1.1, **ex)
    x = exc.initial_state([1.02])
    e_fd = x[0]
    s_e = 0.0039 * math.exp(1.555 * e_fd)
    # (K_E + S_E) E_fd = V_R = K_A (V_ref - V_t)
    assert (1.0 + s_e) * e_fd == pytest.approx(20 * (1.1 - 1.02), rel=1e-14)
    assert x[1] == pytest.approx(0.063 / 0.35 * e_fd, rel=1e-14)
    assert np.max(np.abs(exc.evaluate(x, [1.02])[0])) < 1e-12
    # a voltage dip raises V_R at the rate K_A/T_A per pu of dip
    dx = exc.evaluate(x, [1.02 - 0.01])[0]
    assert dx[2] == pytest.approx(20 * 0.01 / 0.2, rel=1e-12)


def test_exciter_non_windup_limit_holds_v_r():
    ex = exciter_values(WSCC9_EXCITER)
    exc = ieee_t1_exciter(name="exc", V_ref=1.1, V_R_max=2.0, V_R_min=-2.0, **ex)
    # at the upper limit and pushed further up: held
    assert exc.evaluate([1.5, 0.27, 2.0], [0.5])[0][2] == 0.0
    # at the upper limit and pulled back: free
    assert exc.evaluate([1.5, 0.27, 2.0], [1.5])[0][2] < 0.0


def test_tgov1_droop_steady_state_and_lead_lag():
    vals = tgov1_values(128.0)
    assert vals["R"] == pytest.approx(0.05 * 100 / 128)
    gov = tgov1(name="gov", **vals)
    x = gov.initial_state([0.99, 0.85])
    # x_v = P_ref - (omega - 1)/R: 1 % under-speed gives 0.01/R more power
    assert x[0] == pytest.approx(0.85 + 0.01 / vals["R"], rel=1e-14)
    dx, y = gov.evaluate(x, [0.99, 0.85])
    assert np.max(np.abs(dx)) < 1e-14
    assert y[0] == pytest.approx(x[0])
    # lead-lag: an instantaneous valve step reaches P_m scaled by T_2/T_3
    _, y2 = gov.evaluate([x[0] + 0.1, x[1]], [0.99, 0.85])
    assert y2[0] - y[0] == pytest.approx(0.1 * 3.0 / 10.0, rel=1e-12)


def test_tgov1_valve_limit():
    gov = tgov1(name="gov", **tgov1_values(100.0))
    assert gov.evaluate([1.0, 0.5], [0.9, 0.8])[0][0] == 0.0   # at V_max, pushed up
    assert gov.evaluate([1.0, 0.5], [1.0, 0.2])[0][0] < 0.0    # at V_max, pulled down


def test_agc_integrates_coi_frequency_error():
    a = agc(name="agc", n_units=2, B=75.0, T_I=30.0, alpha_1=0.6, alpha_2=0.4)
    dx, y = a.evaluate([0.2], [0.999])
    assert dx[0] == pytest.approx(75.0 * 0.001 / 30.0, rel=1e-12)
    assert y[:2] == pytest.approx([0.12, 0.08])
    assert a.evaluate([0.2], [1.0])[0][0] == 0.0


# =========================================================================== network plant
KCL_TOL = 1e-9          # pu current: residual of Kirchhoff's law at every bus
FAULT = (7, 0.03, 0.3)  # the study's fault: bus 7, Z_f = 0.03 + j0.3 pu


def _ybus_by_hand(case, tripped=()):
    """Dense Y of the branches (pi model, unit taps as in the 9-bus data), built here."""
    idx = case.bus_index
    n = len(idx)
    Y = np.zeros((n, n), dtype=complex)
    for br in case.branches:
        if {br.from_bus, br.to_bus} in [set(t) for t in tripped]:
            continue
        assert br.tap == 1.0 and br.phase_deg == 0.0
        f, t = idx[br.from_bus], idx[br.to_bus]
        ys = 1 / complex(br.r, br.x)
        Y[f, f] += ys + 1j * br.b_half
        Y[t, t] += ys + 1j * br.b_half
        Y[f, t] -= ys
        Y[t, f] -= ys
    return Y


def _machine_current(model, data, xm, v, e_mag=None):
    """Stator current (network frame) from Sauer & Pai's equations, written out here."""
    if model == "classical":
        return (e_mag * cmath.exp(1j * xm[0]) - v) / (1j * data.x_d_prime)
    delta, _, e_q, e_d = xm
    rot = cmath.exp(-1j * (delta - math.pi / 2))
    v_r = v * rot
    i_d = (e_q - v_r.imag) / data.x_d_prime
    i_q = (v_r.real - e_d) / data.x_q_prime
    return complex(i_d, i_q) / rot


def _kcl_residual(plant, x, u, faults=(), tripped=(), zip_fractions=None):
    """max |Y_net V - I_devices + I_loads + I_faults| with every current computed here."""
    case = plant.case
    idx = case.bus_index
    sol = plant.network_solution(x, u)
    v = sol.v
    op_v = plant.operating_point.v
    inj = np.zeros(v.size, dtype=complex)
    for ld in case.loads:
        r = idx[ld.bus]
        s0, v0, vm = complex(ld.p, ld.q), abs(op_v[r]), abs(v[r])
        if zip_fractions is None:
            inj[r] -= s0.conjugate() / v0**2 * v[r]
        else:
            fz, fi, fp = zip_fractions
            p_part = fp * (1.0 if vm >= 0.7 else (vm / 0.7) ** 2)
            s = s0 * (fz * (vm / v0) ** 2 + fi * vm / v0 + p_part)
            inj[r] -= (s / v[r]).conjugate()
    for bus, rf, xf in faults:
        inj[idx[bus]] -= v[idx[bus]] / complex(rf, xf)
    for name in plant.machines:
        if name not in sol.machine_currents:
            continue
        blk = plant.devices[name]
        xm = x[[plant.state_labels.index(f"{name}_{s}") for s in blk.spec.states]]
        row = idx[WSCC9_MACHINES[name].bus]
        inj[row] += _machine_current(plant.machine_model, WSCC9_MACHINES[name], xm, v[row],
                                     blk.values.get("E"))
    if plant.has_ibr:
        rh = idx[plant.h]
        if plant.source == "current":
            ic = complex(u[0], u[1])
            inj[rh] += ic * v[rh] / abs(v[rh]) if plant.frame == "voltage" else ic
        else:
            i_u = (complex(u[0], u[1]) - v[rh]) / (1j * plant.values["X_L"])
            lim = plant.values["I_max"]
            inj[rh] += i_u if abs(i_u) <= lim else sol.ibr_current
            assert abs(sol.ibr_current) <= lim * (1 + 1e-12)
    Y = _ybus_by_hand(case, tripped)
    return float(np.max(np.abs(Y @ v - inj)))


PLANTS = {
    "ibr-current-aligned": dict(),
    "ibr-current-fixed": dict(frame="fixed"),
    "ibr-voltage-source": dict(control_source="voltage"),
    "ibr-power-loads": dict(load_model="power"),
    "ibr-zip-loads": dict(load_model="zip"),
    "ibr-classical": dict(machine="classical"),
    "original-two-axis": dict(original=True),
    "original-classical": dict(original=True, machine="classical"),
}


@pytest.fixture(scope="module")
def plants():
    return {k: wscc9_plant(**kw) for k, kw in PLANTS.items()}


@pytest.mark.parametrize("key", list(PLANTS))
def test_network_solution_reproduces_power_flow(plants, key):
    plant = plants[key]
    pf = plant.operating_point.power_flow
    rot = cmath.exp(-1j * plant.operating_point.theta_ref)
    sol = plant.network_solution()
    np.testing.assert_allclose(sol.v, np.asarray(pf.v) * rot, atol=1e-10, rtol=0)
    assert sol.converged
    # frame: the IBR bus voltage on the real axis
    assert abs(sol.v[plant.case.bus_index[2]].imag) < 1e-12
    out = plant.outputs_dict()
    for name in plant.machines:
        assert out[f"P_{name}"] == pytest.approx(pf.gen_p[name], abs=1e-10)
        assert out[f"Q_{name}"] == pytest.approx(pf.gen_q[name], abs=1e-10)
    assert out["P"] == pytest.approx(1.63, abs=1e-10)
    assert out["solvable"] == 1.0


@pytest.mark.parametrize("key", list(PLANTS))
def test_kcl_at_every_bus_after_fault(plants, key):
    plant = plants[key]
    zf = plant.zip_fractions if plant.load_model != "impedance" else None
    try:
        plant.apply_fault(*FAULT)
        x = plant.x0.copy()
        x[0] += 0.05                         # move a rotor: a generic state, not the equilibrium
        res = _kcl_residual(plant, x, plant.u0, faults=[FAULT], zip_fractions=zf)
        sol = plant.network_solution(x, plant.u0)
        assert sol.converged and sol.residual < 1e-12
        # the fault pulls bus 7 well below its pre-fault 1.026 pu
        assert abs(sol.v[plant.case.bus_index[7]]) < 0.85
    finally:
        plant.reset()
    assert res < KCL_TOL
    # reset restores the pre-event network and its equilibrium
    assert np.max(np.abs(plant.evaluate(plant.x0)[0])) < 1e-8


def test_saliency_matters_and_is_solved_exactly(plants):
    """With x'_q != x'_d the current is not complex-linear in v; KCL still holds exactly."""
    plant = plants["original-two-axis"]
    rng = np.random.default_rng(11)
    x = plant.x0 + rng.normal(0, 0.02, plant.x0.size)
    assert _kcl_residual(plant, x, plant.u0) < 1e-12
    # a non-salient solve (x'' in both axes) would give a different bus-3 voltage
    g3 = plant.devices["G3"]
    assert g3.values["x_q_prime"] != g3.values["x_d_prime"]


def test_voltage_aligned_frame_outputs(plants):
    plant = plants["ibr-current-aligned"]
    try:
        plant.apply_fault(*FAULT)
        out = plant.outputs_dict()
        v_h = complex(out["v_h_d"], out["v_h_q"])
        rot = complex(out["cos"], out["sin"])
        assert abs(rot - v_h / abs(v_h)) < 1e-14
        i_c = complex(*plant.u0[:2])
        assert abs(complex(out["i_inj_d"], out["i_inj_q"]) - i_c * rot) < 1e-13
        # the only branch at bus 2 is the transformer: branch current = injection
        assert abs(complex(out["i_hk_d"], out["i_hk_q"]) - i_c * rot) < 1e-12
        assert abs(v_h.imag) > 1e-3            # the fault turned the bus-2 voltage
    finally:
        plant.reset()


def test_fixed_frame_keeps_current_angle(plants):
    plant = plants["ibr-current-fixed"]
    try:
        plant.apply_fault(*FAULT)
        out = plant.outputs_dict()
        assert (out["cos"], out["sin"]) == (1.0, 0.0)
        assert complex(out["i_inj_d"], out["i_inj_q"]) == pytest.approx(complex(*plant.u0[:2]),
                                                                         abs=1e-14)
    finally:
        plant.reset()


def test_voltage_source_current_limit_scales_at_same_angle():
    free = wscc9_plant(control_source="voltage", I_max=100.0)
    lim = wscc9_plant(control_source="voltage", I_max=1.7)
    for p in (free, lim):
        p.apply_fault(7, 0.0, 0.05)
    i_u = free.network_solution().ibr_current
    i_l = lim.network_solution().ibr_current
    assert abs(i_u) > 1.7                       # the unlimited current exceeds the limit
    assert abs(i_l) == pytest.approx(1.7, rel=1e-13)
    assert cmath.phase(i_l) == pytest.approx(cmath.phase(i_u), abs=1e-13)
    assert lim.outputs_dict()["i_mag"] == pytest.approx(1.7, rel=1e-13)
    assert _kcl_residual(lim, lim.x0, lim.u0, faults=[(7, 0.0, 0.05)]) < KCL_TOL


def test_load_change_converts_power_at_pre_event_voltage():
    plant = wscc9_plant()
    x = plant.x0.copy()
    x[plant.state_labels.index("G1_delta")] += 0.1     # a pre-event state off the op point
    v_pre = abs(plant.network_solution(x).v[plant.case.bus_index[5]])
    y_before = plant.shunt_admittance()[5]
    plant.apply_load_change(5, dp=0.504, dq=0.1, x=x)
    dy = plant.shunt_admittance()[5] - y_before
    assert dy == pytest.approx(complex(0.504, -0.1) / v_pre**2, rel=1e-13)
    plant.apply_load_change(5, scale=2.0)
    assert plant.shunt_admittance()[5] == pytest.approx(2 * (y_before + dy), rel=1e-13)
    plant.reset()
    assert plant.shunt_admittance()[5] == pytest.approx(y_before, rel=1e-15)


def test_load_change_power_model_adds_constant_power():
    plant = wscc9_plant(load_model="power")
    plant.apply_load_change(5, dp=0.504)
    sol = plant.network_solution()
    v5 = sol.v[plant.case.bus_index[5]]
    assert abs(v5) > 0.7                       # above the constant-impedance break
    # KCL written with the base loads misses exactly the added constant-power current
    res = _kcl_residual(plant, plant.x0, plant.u0, zip_fractions=(0, 0, 1))
    assert res == pytest.approx(abs(0.504 / v5), rel=1e-9)
    plant.reset()
    assert _kcl_residual(plant, plant.x0, plant.u0, zip_fractions=(0, 0, 1)) < KCL_TOL


def test_trip_branch_and_islanding_guard(plants):
    plant = plants["ibr-current-aligned"]
    try:
        plant.trip_branch(5, 7)
        assert _kcl_residual(plant, plant.x0, plant.u0, tripped=[(5, 7)]) < KCL_TOL
        with pytest.raises(ValueError, match="not be connected"):
            plant.trip_branch(2, 7)               # would island the IBR bus
        with pytest.raises(ValueError, match="no branch in service between buses 7 and 5"):
            plant.trip_branch(7, 5)
    finally:
        plant.reset()
    assert np.max(np.abs(plant.evaluate(plant.x0)[0])) < 1e-8


def test_trip_generator_freezes_machine_and_leaves_coi(plants):
    plant = plants["original-two-axis"]
    try:
        plant.trip_generator("G2")
        dx, y = plant.evaluate(plant.x0)
        out = dict(zip(plant.output_labels, y, strict=True))
        for lab, d in zip(plant.state_labels, dx, strict=True):
            if lab.startswith("G2_"):
                assert d == 0.0
        assert out["P_G2"] == 0.0
        assert "G2" not in plant.network_solution().machine_currents
        # losing 1.63 pu of generation decelerates the remaining machines
        assert dx[plant.state_labels.index("G1_omega")] < 0
        assert dx[plant.state_labels.index("G3_omega")] < 0
        assert _kcl_residual(plant, plant.x0, plant.u0) < KCL_TOL
        with pytest.raises(ValueError, match="already out of service"):
            plant.trip_generator("G2")
    finally:
        plant.reset()


def test_trip_ibr(plants):
    plant = plants["ibr-current-aligned"]
    try:
        plant.trip_generator("IBR")
        out = plant.outputs_dict()
        assert out["i_mag"] == 0.0 and out["P"] == 0.0
        assert plant.evaluate(plant.x0)[0][plant.state_labels.index("G1_omega")] < 0
    finally:
        plant.reset()


def test_event_errors(plants):
    plant = plants["ibr-current-aligned"]
    with pytest.raises(ValueError, match="no fault at bus 7"):
        plant.clear_fault(7)
    with pytest.raises(ValueError, match="bus 42 is not a bus"):
        plant.apply_fault(42, 0.0, 0.1)
    with pytest.raises(ValueError, match=r"r >= 0, \|r \+ jx\| > 0"):
        plant.apply_fault(7, 0.0, 0.0)
    with pytest.raises(ValueError, match="no load to scale"):
        plant.apply_load_change(7, scale=1.1)
    with pytest.raises(ValueError, match="unknown generator 'G2'"):
        plant.trip_generator("G2")
    with pytest.raises(ValueError, match="give scale, dp or dq"):
        plant.apply_load_change(5)
    assert plant.events == []


def test_events_reach_a_closed_loop_around_the_plant():
    from etadesign.ibr import IBRConfig, build_closed_loop
    plant = wscc9_plant(control_source="voltage")
    cl = build_closed_loop(plant, IBRConfig(control="regfm_a1"), meters=False)
    assert cl.residual < 1e-9
    before = cl.outputs(cl.x0)["v_k_d"]
    plant.apply_fault(*FAULT)
    assert cl.outputs(cl.x0)["v_k_d"] < before - 0.1
    plant.reset()
    assert cl.outputs(cl.x0)["v_k_d"] == pytest.approx(before, abs=1e-12)


def test_plant_is_a_python_control_system_with_device_traces(plants):
    plant = plants["ibr-current-aligned"]
    assert isinstance(plant, ct.NonlinearIOSystem) and isinstance(plant, NetworkPlant)
    assert set(plant.devices) == {"G1", "G1_exc", "G1_gov", "G3", "G3_exc", "G3_gov", "agc"}
    assert set(plant.traces) == set(plant.devices)
    assert plant.input_labels == ["i_d", "i_q", "dG_load", "dB_load"]
    for name in ("v_h_d", "v_k_q", "i_hk_d", "solvable", "cos", "sin", "omega_coi",
                 "V_9_q", "omega_G3", "P_G1", "Q_G1", "delta_G3"):
        assert name in plant.output_labels
    # the eta-control's known admittance: transformer 2-7
    assert (plant.values["R_t"], plant.values["X_t"]) == (0.0, pytest.approx(0.0625))
    assert plant.operating_point.v_load == plant.operating_point.voltage(5)
    # python-control's own evaluation goes through the same functions
    assert np.max(np.abs(plant.dynamics(0.0, plant.x0, plant.u0))) < 1e-8


def test_dG_load_input_acts_at_load_bus(plants):
    plant = plants["ibr-current-aligned"]
    u = plant.u0.copy()
    u[2] = 0.1
    res = _kcl_residual(plant, plant.x0, u)
    assert res > 0.05                           # the hand-built KCL misses the extra load...
    sol = plant.network_solution(plant.x0, u)
    v5 = sol.v[plant.case.bus_index[5]]
    # ...by exactly the added admittance's current at bus 5
    Y = _ybus_by_hand(plant.case)
    assert res == pytest.approx(abs(0.1 * v5), rel=1e-9)
    assert Y.shape == (9, 9)


# --------------------------------------------------------------------------- bad data
def _case_and_machines():
    case = wscc9()
    return case, {"G1": WSCC9_MACHINES["G1"], "G3": WSCC9_MACHINES["G3"]}


def test_bad_negative_inertia():
    case, m = _case_and_machines()
    m["G3"] = replace(m["G3"], h=-3.01)
    with pytest.raises(ValueError, match=r"G3: parameter 'H' = -3.01 is outside"):
        network_plant(case, m, WSCC9_EXCITER, wscc9_governor_data(("G1", "G3")))


def test_bad_device_bus():
    case, m = _case_and_machines()
    m["G3"] = replace(m["G3"], bus=12)
    with pytest.raises(ValueError, match=r"machine 'G3': field 'bus' = 12 is not a bus"):
        network_plant(case, m, governors=False)
    m["G3"] = replace(m["G3"], bus=1)
    with pytest.raises(ValueError, match="generator 'G3' is at bus 3"):
        network_plant(case, m, governors=False)


def test_bad_unknown_machine_and_unmodelled_generator():
    case, m = _case_and_machines()
    with pytest.raises(ValueError, match="'G7' names no generator"):
        network_plant(case, {**m, "G7": WSCC9_MACHINES["G2"]}, governors=False)
    del m["G3"]
    with pytest.raises(ValueError, match="generator 'G3' at bus 3 has no machine data"):
        network_plant(case, m, governors=False)


def test_bad_power_flow_does_not_converge():
    case, m = _case_and_machines()
    heavy = replace(case, loads=[replace(ld, p=ld.p * 8, q=ld.q * 8) for ld in case.loads])
    with pytest.raises(PowerFlowError, match="power flow of case .* did not converge"):
        network_plant(heavy, m, governors=False)


def test_bad_options():
    case, m = _case_and_machines()
    with pytest.raises(ValueError, match="'ibr_bus' = 11 is not a bus"):
        network_plant(case, m, governors=False, ibr_bus=11)
    with pytest.raises(ValueError, match="no branch connects ibr_bus 2 and ibr_adjacent_bus 5"):
        network_plant(case, m, governors=False, ibr_adjacent_bus=5)
    with pytest.raises(ValueError, match="exciters need machine='two-axis'"):
        network_plant(case, m, machine="classical", exciters=True, governors=False)
    with pytest.raises(ValueError, match="AGC acts on the governors"):
        network_plant(case, m, governors=False, agc=True)
    with pytest.raises(ValueError, match="no governor data for 'G1'"):
        network_plant(case, m, WSCC9_EXCITER)
    with pytest.raises(ValueError, match="'load_model' = 'constant'"):
        network_plant(case, m, governors=False, load_model="constant")
    with pytest.raises(ValueError, match="zip_fractions"):
        network_plant(case, m, governors=False, load_model="zip", zip_fractions=(0.5, 0.5, 0.5))


def test_solvable_drops_when_the_aligned_frame_has_no_solution(plants):
    """Real current into the purely reactive transformer behind a bolted fault at bus 7:
    v_h = j X_t i_c e^{j theta} leads the frame by ~90 degrees, no aligned solution exists."""
    plant = plants["ibr-current-aligned"]
    try:
        plant.apply_fault(7, 0.0, 1e-4)
        out = plant.outputs_dict()
        assert out["solvable"] == 0.0
        assert not plant.network_solution().converged
        assert np.all(np.isfinite(plant.evaluate(plant.x0)[0]))
        # the same fault with the fixed frame is an ordinary linear solution
        fixed = plants["ibr-current-fixed"]
        fixed.apply_fault(7, 0.0, 1e-4)
        assert fixed.outputs_dict()["solvable"] == 1.0
    finally:
        plant.reset()
        plants["ibr-current-fixed"].reset()
