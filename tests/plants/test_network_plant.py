"""Machine, exciter and governor blocks, and the full-network plant's network solution.

References: Sauer & Pai's example 7.1 initial conditions (printed to three decimals), the
blocks' own steady-state rules, an admittance matrix assembled here from the branch data, and
hand-derived closed forms.
"""

from __future__ import annotations

import cmath
import math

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
from etadesign.network import solve_power_flow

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
