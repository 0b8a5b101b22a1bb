"""Fixed bus shunts and several generators at one bus in the power flow."""

from __future__ import annotations

import numpy as np
import pytest

from etadesign.network import Branch, Bus, Case, Generator, Load, Shunt, solve_power_flow

LOADS = (Load(2, 0.8, 0.3),)


def _case(shunts=(), units=None, loads=LOADS):
    buses = [Bus(1, "slack", v_set=1.02), Bus(2, "pq"), Bus(3, "pv", v_set=1.01)]
    branches = [Branch(1, 2, r=0.02, x=0.2, b_half=0.05), Branch(2, 3, r=0.01, x=0.1),
                Branch(1, 3, r=0.03, x=0.25, b_half=0.02)]
    gens = [Generator(1, "G1", 0.0, 1.02), *(units or [Generator(3, "G3", 0.4, 1.01)])]
    return Case("three", buses, branches, loads, gens, shunts=shunts)


def test_shunt_consumes_g_minus_jb_times_v2_and_power_balances():
    """Conservation: generation = loads + shunt consumption (g - jb)|V|^2 + branch losses."""
    sh = (Shunt(2, 0.05, 0.4), Shunt(2, 0.0, -0.1), Shunt(3, 0.0, 0.2))
    res = solve_power_flow(_case(shunts=sh))
    vm = res.vm_by_bus
    s_shunt = sum(complex(s.g, -s.b) * vm[s.bus] ** 2 for s in sh)
    s_gen = sum(complex(res.gen_p[n], res.gen_q[n]) for n in res.gen_p)
    losses = complex(np.sum(res.branch_s_from + res.branch_s_to))
    assert s_gen == pytest.approx(0.8 + 0.3j + s_shunt + losses, abs=1e-10)
    # a capacitor raises the voltage it is connected to
    assert vm[2] > solve_power_flow(_case()).vm_by_bus[2]


def test_two_units_share_the_bus_reactive_power_by_range():
    units = [Generator(3, "G3_1", 0.3, 1.01, q_min=-0.1, q_max=0.5),
             Generator(3, "G3_2", 0.1, 1.01, q_min=-0.3, q_max=0.1)]
    one = solve_power_flow(_case())
    two = solve_power_flow(_case(units=units))
    np.testing.assert_allclose(two.vm, one.vm, atol=1e-12)       # same bus injection
    q = one.gen_q["G3"]
    assert two.gen_q["G3_1"] + two.gen_q["G3_2"] == pytest.approx(q, abs=1e-12)
    # MATPOWER's rule: Q_i = Qmin_i + (Q - sum Qmin) * range_i / sum range (ranges 0.6, 0.4)
    assert two.gen_q["G3_1"] == pytest.approx(-0.1 + (q + 0.4) * 0.6, abs=1e-12)
    assert (two.gen_p["G3_1"], two.gen_p["G3_2"]) == pytest.approx((0.3, 0.1))


def test_two_slack_units_first_takes_the_balance():
    case = _case()
    gens = [Generator(1, "G1_1", 0.0, 1.02), Generator(1, "G1_2", 0.25, 1.02),
            *case.generators[1:]]
    two = solve_power_flow(Case("s", case.buses, case.branches, case.loads, gens))
    one = solve_power_flow(case)
    assert two.gen_p["G1_2"] == 0.25
    assert two.gen_p["G1_1"] == pytest.approx(one.slack_p - 0.25, abs=1e-12)
    assert two.slack_p == pytest.approx(one.slack_p, abs=1e-12)


def test_q_limits_of_a_shared_bus_are_the_sums():
    """With a demand beyond both units' maxima, the bus goes PQ at Qmax_1 + Qmax_2."""
    units = [Generator(3, "G3_1", 0.3, 1.01, q_min=-0.1, q_max=0.05),
             Generator(3, "G3_2", 0.1, 1.01, q_min=-0.3, q_max=0.02)]
    heavy = (Load(2, 0.8, 0.9),)
    free = solve_power_flow(_case(units=units, loads=heavy))
    assert free.gen_q["G3_1"] + free.gen_q["G3_2"] > 0.07
    res = solve_power_flow(_case(units=units, loads=heavy), enforce_q_limits=True)
    assert res.pv_to_pq == (3,)
    assert res.gen_q["G3_1"] == pytest.approx(0.05, abs=1e-9)
    assert res.gen_q["G3_2"] == pytest.approx(0.02, abs=1e-9)
    assert res.vm_by_bus[3] < 1.01
