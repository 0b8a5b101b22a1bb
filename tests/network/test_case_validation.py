"""Bad case data raises ValueError naming the item, the field, its value and the accepted range."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from etadesign.cases import WSCC9_EXCITER, WSCC9_MACHINES, wscc9
from etadesign.network import Branch, Bus, Case, Generator, Load, Shunt

BASE = wscc9(original=True)
NAN, INF = math.nan, math.inf


def _swap(items, index, **changes):
    items = list(items)
    items[index] = replace(items[index], **changes)
    return items


def _branch(name):
    return next(i for i, br in enumerate(BASE.branches) if br.name == name)


def _gen(name):
    return next(i for i, g in enumerate(BASE.generators) if g.name == name)


BAD = {
    # references between items
    "branch to unknown bus": (
        lambda: replace(BASE, branches=[*BASE.branches, Branch(4, 10, 0.01, 0.1)]),
        ["Branch", "'to_bus'", "10", "existing bus"]),
    "branch from unknown bus": (
        lambda: replace(BASE, branches=[*BASE.branches, Branch(12, 4, 0.01, 0.1)]),
        ["'from_bus'", "12", "existing bus"]),
    "load at unknown bus": (
        lambda: replace(BASE, loads=[*BASE.loads, Load(42, 0.1, 0.0)]),
        ["Load", "'bus'", "42", "existing bus"]),
    "generator at unknown bus": (
        lambda: replace(BASE, generators=[*BASE.generators, Generator(11, "G4", 0.5, 1.0)]),
        ["'G4'", "'bus'", "11", "existing bus"]),
    "duplicate bus number": (
        lambda: replace(BASE, buses=[*BASE.buses, Bus(5, "pq", base_kv=230.0)]),
        ["Bus 5", "'number'", "5", "not used by another bus"]),
    "islanded bus": (
        lambda: replace(BASE, buses=[*BASE.buses, Bus(10, "pq")]),
        ["Bus 10", "'number'", "islanded", "connected"]),
    "two islands": (
        lambda: replace(BASE, branches=[br for br in BASE.branches
                                        if br.name not in ("L5-7", "L6-9")]),
        ["'branches'", "2 islands", "[1, 4, 5, 6]", "one connected network"]),
    "no slack": (
        lambda: replace(BASE, buses=_swap(BASE.buses, 0, kind="pv")),
        ["'kind'", "'slack'", "0 buses", "exactly one slack"]),
    "two slacks": (
        lambda: replace(BASE, buses=_swap(BASE.buses, 1, kind="slack")),
        ["'kind'", "2 buses", "[1, 2]", "exactly one slack"]),
    "pv bus without generator": (
        lambda: replace(BASE, generators=BASE.generators[:2]),
        ["Bus 3", "'kind'", "'pv'", "'pq' for a bus without a generator"]),
    "generator on a pq bus": (
        lambda: replace(BASE, generators=[*BASE.generators, Generator(5, "G5", 0.1, 1.0)]),
        ["'G5'", "'bus'", "5", "'pq'"]),
    "two generators on a bus holding different voltages": (
        lambda: replace(BASE, generators=[*BASE.generators, Generator(3, "G3b", 0.1, 1.03)]),
        ["'G3b'", "'v_set'", "1.03", "1.025"]),
    "shunt at an unknown bus": (
        lambda: replace(BASE, shunts=[Shunt(99, 0.0, 0.1)]),
        ["Shunt at bus 99", "'bus'", "99", "existing bus"]),
    "duplicate generator name": (
        lambda: replace(BASE, generators=_swap(BASE.generators, _gen("G3"), name="G2")),
        ["'name'", "'G2'", "not used by another generator"]),
    "generator v_set disagrees with bus": (
        lambda: replace(BASE, generators=_swap(BASE.generators, _gen("G2"), v_set=1.03)),
        ["'G2'", "'v_set'", "1.03", "1.025"]),
    "case base_mva zero": (lambda: replace(BASE, base_mva=0.0), ["'base_mva'", "0.0", "> 0"]),
    "case f_hz nan": (lambda: replace(BASE, f_hz=NAN), ["'f_hz'", "nan", "> 0"]),
    "no buses": (lambda: Case("empty", [], []), ["'buses'", "at least one bus"]),
    "non-bus item": (lambda: replace(BASE, buses=[*BASE.buses, (10, "pq")]),
                     ["'buses'", "(10, 'pq')", "Bus instance"]),
    # branch fields
    "zero impedance": (
        lambda: replace(BASE, branches=_swap(BASE.branches, _branch("L4-5"), r=0.0, x=0.0)),
        ["'L4-5'", "'r' = 0.0", "'x' = 0.0", "|r + jx| > 0"]),
    "zero tap": (lambda: Branch(1, 4, 0.0, 0.0576, tap=0.0), ["'tap'", "0.0", "tap > 0"]),
    "negative tap": (lambda: Branch(1, 4, 0.0, 0.0576, tap=-1.0), ["'tap'", "-1.0", "tap > 0"]),
    "nan r": (lambda: Branch(4, 5, NAN, 0.085, name="L4-5"), ["'L4-5'", "'r'", "nan", "finite"]),
    "inf x": (lambda: Branch(4, 5, 0.01, INF), ["'x'", "inf", "finite"]),
    "nan b_half": (lambda: Branch(4, 5, 0.01, 0.085, b_half=NAN), ["'b_half'", "nan"]),
    "inf phase": (lambda: Branch(4, 5, 0.01, 0.085, phase_deg=-INF), ["'phase_deg'", "-inf"]),
    "self loop": (lambda: Branch(4, 4, 0.01, 0.085), ["'to_bus'", "4", "other than from_bus"]),
    "string r": (lambda: Branch(4, 5, "0.01", 0.085), ["'r'", "'0.01'", "real number"]),
    # bus fields
    "negative base_kv": (lambda: Bus(4, "pq", base_kv=-230.0), ["Bus 4", "'base_kv'", "-230.0",
                                                               "base_kv > 0"]),
    "inf base_kv": (lambda: Bus(4, "pq", base_kv=INF), ["'base_kv'", "inf"]),
    "zero v_set": (lambda: Bus(4, "pq", v_set=0.0), ["'v_set'", "0.0", "v_set > 0"]),
    "nan v_set": (lambda: Bus(4, "pq", v_set=NAN), ["'v_set'", "nan"]),
    "nan angle": (lambda: Bus(4, "pq", angle_set_deg=NAN), ["'angle_set_deg'", "nan"]),
    "bad kind": (lambda: Bus(4, "PV"), ["'kind'", "'PV'", "'slack', 'pv', 'pq'"]),
    "zero bus number": (lambda: Bus(0, "pq"), ["'number'", "0", "integer >= 1"]),
    "float bus number": (lambda: Bus(1.5, "pq"), ["'number'", "1.5", "integer"]),
    "bool bus number": (lambda: Bus(True, "pq"), ["'number'", "True", "integer"]),
    # load and generator fields
    "nan load p": (lambda: Load(5, NAN, 0.5), ["Load", "'p'", "nan", "finite"]),
    "inf load q": (lambda: Load(5, 1.25, INF), ["'q'", "inf", "finite"]),
    "load bus zero": (lambda: Load(0, 1.0, 0.0), ["'bus'", "0", "integer >= 1"]),
    "nan generator p": (lambda: Generator(2, "G2", NAN, 1.025), ["'G2'", "'p'", "nan"]),
    "negative generator v_set": (lambda: Generator(2, "G2", 1.63, -1.0), ["'v_set'", "-1.0"]),
    "nan q_max": (lambda: Generator(2, "G2", 1.63, 1.025, q_max=NAN), ["'q_max'", "nan"]),
    "q_min above q_max": (lambda: Generator(2, "G2", 1.63, 1.025, q_min=0.5, q_max=0.2),
                          ["'q_max'", "0.2", "q_max >= q_min = 0.5"]),
    "q_min +inf": (lambda: Generator(2, "G2", 1.63, 1.025, q_min=INF), ["'q_min'", "inf"]),
    "empty generator name": (lambda: Generator(2, "", 1.63, 1.025), ["'name'", "''",
                                                                     "non-empty"]),
}


@pytest.mark.parametrize("label", sorted(BAD))
def test_bad_data_raises_with_field_value_and_range(label):
    make, fragments = BAD[label]
    with pytest.raises(ValueError) as info:
        make()
    message = str(info.value)
    assert "accepted" in message
    for fragment in fragments:
        assert fragment in message, f"{fragment!r} missing from {message!r}"


def test_wscc9_is_valid_and_connected():
    for original in (True, False):
        case = wscc9(original=original)
        assert case.bus_numbers == tuple(range(1, 10))
        assert case.slack_bus.number == 1
        assert len(case.branches) == 9 and len(case.loads) == 3
    assert [g.name for g in wscc9().generators] == ["G1", "IBR", "G3"]
    assert [g.name for g in wscc9(original=True).generators] == ["G1", "G2", "G3"]


def test_valid_edge_cases_are_accepted():
    # unlimited Q, parallel branches, series capacitor (x < 0), several loads per bus
    case = Case(
        "edge",
        [Bus(1, "slack"), Bus(2, "pq"), Bus(7, "pq")],
        [Branch(1, 2, 0.01, 0.1), Branch(1, 2, 0.01, 0.1), Branch(2, 7, 0.0, -0.02),
         Branch(1, 7, 0.02, 0.2)],
        [Load(2, 0.1, 0.0), Load(2, -0.05, 0.02)],
        [Generator(1, "S", 0.0, 1.0)],
    )
    assert case.bus(7).number == 7 and case.bus_index == {1: 0, 2: 1, 7: 2}
    assert case.generator("S").q_max == math.inf


def test_case_is_immutable_and_replace_revalidates():
    with pytest.raises(AttributeError):
        BASE.base_mva = 50.0  # type: ignore[misc]
    assert isinstance(BASE.buses, tuple)
    scaled = replace(BASE, base_mva=200.0)
    assert scaled.base_mva == 200.0 and BASE.base_mva == 100.0


def test_machine_and_exciter_tables():
    assert set(WSCC9_MACHINES) == {"G1", "G2", "G3"}
    g1, g3 = WSCC9_MACHINES["G1"], WSCC9_MACHINES["G3"]
    assert (g1.bus, g1.h, g1.x_d, g1.x_d_prime, g1.t_d0_prime) == (1, 23.64, 0.146, 0.0608, 8.96)
    assert (g3.x_q, g3.x_q_prime, g3.t_q0_prime) == (1.2578, 0.25, 0.6)
    for m in WSCC9_MACHINES.values():
        assert m.x_d > m.x_d_prime > 0 and m.x_q >= m.x_q_prime > 0
    with pytest.raises(TypeError):
        WSCC9_MACHINES["G4"] = g1  # type: ignore[index]
    assert WSCC9_EXCITER.saturation(0.0) == 0.0039
    assert WSCC9_EXCITER.saturation(1.0) == pytest.approx(0.0039 * math.exp(1.555))
    assert (WSCC9_EXCITER.k_a, WSCC9_EXCITER.t_a, WSCC9_EXCITER.k_e) == (20.0, 0.2, 1.0)
