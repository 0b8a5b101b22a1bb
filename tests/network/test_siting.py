"""Generators replaced by IBRs behind step-up transformers (etadesign.network.siting).

References: the original cases' power flows (a lossless transformer with the grid bus held
must leave every original bus exactly where it was), the one-branch closed form
v_h = v_k + Z (S_0/v_k)^*, Q_h = Q_0 + X|i|^2, the branch equation of the solved transformer,
the O(X_t) limit of the terminal rule, and the share rules recomputed here from the units'
outputs.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from etadesign.cases import load_case
from etadesign.network import siting as siting_module
from etadesign.network import solve_power_flow
from etadesign.network.siting import (
    StepUpTransformer,
    ibr_parameters,
    ibr_summary,
    select_by_share,
    site_ibrs,
)

LOSSLESS = StepUpTransformer(x_over_r=math.inf)


@pytest.fixture(scope="module")
def ieee39():
    return load_case("ieee39")


@pytest.fixture(scope="module")
def npcc140():
    return load_case("npcc140")


@pytest.fixture(scope="module")
def pf39(ieee39):
    return solve_power_flow(ieee39.case, tol=1e-12)


@pytest.fixture(scope="module")
def pf140(npcc140):
    return solve_power_flow(npcc140.case, tol=1e-12)


def _max_dv(pf, pf0, buses):
    return max(abs(pf.voltage(n) - pf0.voltage(n)) for n in buses)


def _share_reference(case, pf0, share, nearest):
    """The rule written out here: units off the slack bus, largest output first."""
    total = sum(pf0.gen_p.values())
    units = sorted((g for g in case.generators if g.bus != case.slack_bus.number),
                   key=lambda g: -pf0.gen_p[g.name])
    acc, chosen = 0.0, []
    for g in units:
        if acc / total >= share:
            break
        chosen.append(g.name)
        acc += pf0.gen_p[g.name]
    if nearest and len(chosen) > 1:
        less = acc - pf0.gen_p[chosen[-1]]
        if abs(less / total - share) <= abs(acc / total - share):
            chosen.pop()
            acc = less
    return set(chosen), acc / total


# --------------------------------------------------------------------------- share rules
def test_share_rule_ieee39(ieee39, pf39):
    s = site_ibrs(ieee39.case_file, share=0.3)
    assert s.names == ("G32", "G38", "G39")          # 6.5 + 8.3 + 10.0 pu of 62.98 pu
    ref, achieved = _share_reference(ieee39.case, pf39, 0.3, nearest=False)
    assert set(s.names) == ref
    assert s.share_achieved == pytest.approx(achieved, rel=1e-12)
    assert s.share_achieved == pytest.approx(24.8 / 62.978711, rel=1e-6)    # 39.38 %
    assert s.rule == "largest" and s.share == 0.3
    near = site_ibrs(ieee39.case_file, share=0.3, rule="nearest")
    assert near.names == ("G38", "G39")
    assert near.share_achieved == pytest.approx(18.3 / 62.978711, rel=1e-6)  # 29.06 %
    assert set(near.names) == _share_reference(ieee39.case, pf39, 0.3, nearest=True)[0]


def test_share_rule_npcc140(npcc140, pf140):
    s = site_ibrs(npcc140.case_file, share=0.3)
    assert s.names == ("G55", "G79", "G101", "G86", "G133", "G135")
    ref, achieved = _share_reference(npcc140.case, pf140, 0.3, nearest=False)
    assert set(s.names) == ref
    assert s.share_achieved == pytest.approx(achieved, rel=1e-12)
    assert s.share_achieved == pytest.approx(0.31832, abs=1e-5)
    assert s.total_generation == pytest.approx(sum(pf140.gen_p.values()), rel=1e-12)
    near = select_by_share(npcc140.case, 0.3, "nearest")
    assert near == ("G55", "G101", "G86", "G133", "G135")                 # 28.28 %
    assert set(near) == _share_reference(npcc140.case, pf140, 0.3, nearest=True)[0]
    # every unit off the slack bus: the largest share there is
    s_max = 1 - pf140.gen_p["G78"] / sum(pf140.gen_p.values())
    assert len(select_by_share(npcc140.case, s_max)) == 48
    with pytest.raises(ValueError, match=r"'share' = 1\.0; accepted: 0 < share <= 0\.98"):
        select_by_share(npcc140.case, 1.0)


# --------------------------------------------------------------------------- power flow
def test_lossless_grid_rule_reproduces_the_original_and_the_one_branch_closed_form(
        ieee39, pf39):
    """R_t = 0, grid bus held: every original bus keeps its voltage (to rounding), whatever
    X_t; the terminal voltage and Q follow from the transformer alone."""
    names = ("G30", "G32", "G38", "G39")
    s = site_ibrs(ieee39.case_file, ibr=names, transformer=LOSSLESS, regulate="grid")
    pf = solve_power_flow(s.case, tol=1e-12)
    assert _max_dv(pf, pf39, ieee39.case.bus_numbers) < 1e-10
    assert pf.slack_p == pytest.approx(pf39.slack_p, abs=1e-9)
    for row in ibr_summary(s, pf):
        ibr = s.ibr(row["name"])
        g = ieee39.case.generator(row["name"])
        s0 = complex(pf39.gen_p[g.name], pf39.gen_q[g.name])
        vk = pf39.voltage(g.bus)
        x = ibr.transformer.x
        assert x == pytest.approx(0.1 * 100.0 / max(100.0, 100.0 * abs(s0)), rel=1e-12)
        i = (s0 / vk).conjugate()
        vh = vk + 1j * x * i
        assert abs(pf.voltage(ibr.terminal_bus) - vh) < 1e-10
        assert row["p_pu"] == pytest.approx(g.p, abs=1e-10)
        assert row["q_pu"] == pytest.approx(s0.imag + x * abs(i) ** 2, abs=1e-9)
        assert (row["p_grid_pu"], row["q_grid_pu"]) == pytest.approx((s0.real, s0.imag),
                                                                     abs=1e-9)
        assert row["grid_vm_pu"] == pytest.approx(g.v_set, abs=1e-12)
        assert row["bus"] == g.bus and row["terminal_bus"] == 100 + g.bus
        assert ibr.remote_buses == (g.bus,) and ibr.regulated_bus == g.bus


def test_slack_unit_replaced_moves_the_slack(ieee39, pf39):
    """G31 (the slack) and G30 replaced: G31 keeps its original output as its set point, the
    slack moves to bus 39 (G39, the largest machine left) at its original angle, and with the
    lossless grid rule every original bus keeps its voltage, angle included."""
    s = site_ibrs(ieee39.case_file, ibr="G30,G31", transformer=LOSSLESS, regulate="grid")
    assert s.slack_bus == 39 and s.case.bus(31).kind == "pq"
    assert s.case.bus(39).angle_set_deg == pytest.approx(pf39.va_deg_by_bus[39], abs=1e-12)
    assert s.ibr("G31").p == pytest.approx(pf39.gen_p["G31"], abs=1e-12)     # 6.779 pu
    pf = solve_power_flow(s.case, tol=1e-12)
    assert _max_dv(pf, pf39, ieee39.case.bus_numbers) < 1e-10
    assert pf.gen_p["G39"] == pytest.approx(10.0, abs=1e-9)
    assert any("slack moves from bus 31 to bus 39" in n for n in s.notes)
    term = site_ibrs(ieee39.case_file, ibr=["G31"])
    pf = solve_power_flow(term.case, tol=1e-10)
    assert pf.gen_p["G31"] == pytest.approx(pf39.gen_p["G31"], abs=1e-9)
    assert pf.vm_by_bus[131] == pytest.approx(ieee39.case.bus(31).v_set, abs=1e-12)


def test_default_transformer_grid_rule(ieee39, pf39):
    """X_t = 0.1 pu, X/R = 40 on the rating: the grid bus at the unit's set point, P at the
    terminal, the solved transformer obeys its branch equation; the slack covers R|i|^2."""
    s = site_ibrs(ieee39.case_file, ibr="G30,G38", regulate="grid")
    pf = solve_power_flow(s.case, tol=1e-12)
    loss = 0.0
    for row in ibr_summary(s, pf):
        ibr = s.ibr(row["name"])
        tr = ibr.transformer
        z = complex(tr.r, tr.x)
        assert tr.x / tr.r == pytest.approx(40.0, rel=1e-12)
        assert (tr.tap, tr.phase_deg, tr.b_half) == (1.0, 0.0, 0.0)
        vh, vk = pf.voltage(ibr.terminal_bus), pf.voltage(ibr.unit_bus)
        i = (vh - vk) / z
        sh = vh * i.conjugate()
        assert (row["p_pu"], row["q_pu"]) == pytest.approx((sh.real, sh.imag), abs=1e-9)
        assert row["p_pu"] == pytest.approx(ieee39.case.generator(ibr.name).p, abs=1e-10)
        assert row["grid_vm_pu"] == pytest.approx(ibr.v_set, abs=1e-10)
        assert row["p_pu"] - row["p_grid_pu"] == pytest.approx(tr.r * abs(i) ** 2, abs=1e-9)
        assert row["vm_pu"] == pytest.approx(s.case.bus(ibr.terminal_bus).v_set, abs=1e-12)
        loss += tr.r * abs(i) ** 2
        # on the rating S_T = |S_0|: R|i|^2 = (0.1/40)(S_base/S_T)|S_0|^2/|v_k|^2
        s0 = abs(complex(pf39.gen_p[ibr.name], pf39.gen_q[ibr.name]))
        assert tr.r * abs(i) ** 2 == pytest.approx(0.0025 * s0 / abs(vk) ** 2, rel=0.02)
    # the rest of the grid moves only by what the losses (2.6e-2 pu) displace
    assert loss == pytest.approx(0.0263, abs=1e-4)
    assert 0 < _max_dv(pf, pf39, ieee39.case.bus_numbers) < 5e-3
    assert s.setpoint_iterations >= 2


def test_terminal_rule_tends_to_the_original_as_x_t_vanishes(ieee39, pf39):
    names = ("G30", "G32", "G38")
    dev = []
    for x in (1e-2, 1e-3, 1e-4):
        s = site_ibrs(ieee39.case_file, ibr=names, regulate="terminal",
                      transformer=StepUpTransformer(x_pu=x, x_over_r=math.inf))
        pf = solve_power_flow(s.case, tol=1e-9)
        for ibr in s.ibrs:
            assert pf.vm_by_bus[ibr.terminal_bus] == pytest.approx(ibr.v_set, abs=1e-14)
            assert ibr.regulated_bus == ibr.terminal_bus
            assert s.case.bus(ibr.unit_bus).kind == "pq"
        dev.append(_max_dv(pf, pf39, ieee39.case.bus_numbers))
    # O(X_t): each tenfold step divides the deviation by 10 (within 20 %)
    assert 4e-3 < dev[0] < 6e-3
    assert dev[1] / dev[0] == pytest.approx(0.1, rel=0.2)
    assert dev[2] / dev[1] == pytest.approx(0.1, rel=0.2)


def test_units_sharing_a_bus(npcc140, pf140):
    """G54_16 and G54_17 share bus 54. Terminal rule: G54_16's terminal 1054 and bus 54 (still
    G54_17's) both at the set point. Grid rule: alone, G54_16 delivers its share of Q at bus 54
    (G54_17 holds the voltage); both, the first holds bus 54 and the second delivers its Q."""
    term = site_ibrs(npcc140.case_file, ibr=["G54_16"])
    assert term.regulate == "terminal" and term.case.bus(54).kind == "pv"
    pf = solve_power_flow(term.case, tol=1e-12)
    v_set = npcc140.case.bus(54).v_set
    assert (pf.vm_by_bus[1054], pf.vm_by_bus[54]) == pytest.approx((v_set, v_set), abs=1e-14)
    assert pf.gen_p["G54_16"] == pytest.approx(npcc140.case.generator("G54_16").p, abs=1e-10)
    one = site_ibrs(npcc140.case_file, ibr=["G54_16"], regulate="grid")
    ibr = one.ibr("G54_16")
    assert ibr.terminal_bus == 1054 and ibr.target == "q"
    assert one.case.bus(54).kind == "pv"
    pf = solve_power_flow(one.case, tol=1e-12)
    row = ibr_summary(one, pf)[0]
    assert row["q_grid_pu"] == pytest.approx(pf140.gen_q["G54_16"], abs=1e-9)
    assert row["grid_vm_pu"] == pytest.approx(npcc140.case.bus(54).v_set, abs=1e-12)
    both = site_ibrs(npcc140.case_file, ibr=["G54_17", "G54_16"], transformer=LOSSLESS,
                     regulate="grid")
    assert [(b.name, b.terminal_bus, b.target) for b in both.ibrs] == [
        ("G54_16", 1054, "v"), ("G54_17", 2054, "q")]
    assert both.case.bus(54).kind == "pq"
    pf = solve_power_flow(both.case, tol=1e-12)
    assert _max_dv(pf, pf140, npcc140.case.bus_numbers) < 1e-9
    rows = {r["name"]: r for r in ibr_summary(both, pf)}
    assert rows["G54_17"]["q_grid_pu"] == pytest.approx(pf140.gen_q["G54_17"], abs=1e-9)


def test_npcc140_share_sited_power_flow(npcc140, pf140):
    s = site_ibrs(npcc140.case_file, share=0.3, regulate="grid")
    pf = solve_power_flow(s.case, tol=1e-10)
    assert len(s.case.buses) == 146 and len(s.case.branches) == len(npcc140.case.branches) + 6
    for row in ibr_summary(s, pf):
        assert row["grid_vm_pu"] == pytest.approx(s.ibr(row["name"]).v_set, abs=1e-9)
        assert row["terminal_bus"] == 1000 + row["bus"]
    # rating: the machine base where it covers the output (G26: 1000 MVA for 8 + j0.32 pu)
    g26 = site_ibrs(npcc140.case_file, ibr=["G26"]).ibr("G26")
    assert g26.rating_mva == 1000.0 and g26.transformer.x == pytest.approx(0.01, rel=1e-12)
    cf = s.case_file
    assert cf.case is s.case and dict(cf.units) == dict(npcc140.case_file.units)
    assert npcc140.dynamic.check_against(cf)          # the dynamic records still map


def test_rating_and_per_unit_transformers(ieee39, pf39):
    s = site_ibrs(ieee39.case, ibr=("G30", "G39"),
                  transformer={"G30": StepUpTransformer(x_pu=0.15, x_over_r=20.0,
                                                        rating_mva=500.0)})
    g30, g39 = s.ibr("G30"), s.ibr("G39")
    assert (g30.rating_mva, g30.transformer.x, g30.transformer.r) == pytest.approx(
        (500.0, 0.03, 0.0015), rel=1e-12)
    s39 = abs(complex(pf39.gen_p["G39"], pf39.gen_q["G39"])) * 100.0
    assert g39.rating_mva == pytest.approx(s39, rel=1e-12)     # a Case has no machine base
    assert g39.transformer.x == pytest.approx(0.1 * 100.0 / s39, rel=1e-12)
    assert s.case_file is None


def test_without_transformer_the_unit_bus_is_the_ibr_bus(ieee39, npcc140):
    s = site_ibrs(ieee39.case_file, ibr=["G30"], transformer=None)
    assert s.case is ieee39.case
    assert s.ibr("G30").terminal_bus == 30 and s.ibr("G30").remote_buses == (2,)
    m = site_ibrs(npcc140.case_file, ibr=["G101"], transformer=None).ibr("G101")
    expect = []
    for br in npcc140.case.branches:
        if 101 in (br.from_bus, br.to_bus):
            far = br.to_bus if br.from_bus == 101 else br.from_bus
            if far not in expect:
                expect.append(far)
    assert m.remote_buses == tuple(expect) and len(expect) > 1     # the multi-branch law
    with pytest.raises(ValueError, match=r"\['G54_16'\] share their bus"):
        site_ibrs(npcc140.case_file, ibr=["G54_16"], transformer=None)


# --------------------------------------------------------------------------- errors
@pytest.fixture
def no_power_flow(monkeypatch):
    """Validation comes before any power flow: one here fails the test."""
    def refuse(*a, **k):
        raise AssertionError("a power flow ran before the input was checked")
    monkeypatch.setattr(siting_module, "solve_power_flow", refuse)


@pytest.mark.parametrize(("kw", "match"), [
    ({"ibr": ["G30", "G3"]}, r"names \['G3'\], not generators of case .*accepted: \['G30'"),
    ({"ibr": "G30,G30"}, r"names \['G30'\] more than once"),
    ({"ibr": [f"G{b}" for b in range(30, 40)]}, r"names all 10 generators of case 'case39'; "
                                                 "accepted: a set that leaves at least one"),
    ({"ibr": []}, r"names no generator"),
    ({"ibr": 30}, r"field 'ibr' = 30"),
    ({"share": 0.0}, r"'share' = 0\.0; accepted: a share 0 < share <= 1"),
    ({"share": 1.5}, r"'share' = 1\.5; accepted"),
    ({"share": float("nan")}, r"'share' = nan"),
    ({"share": True}, r"'share' = True"),
    ({"ibr": ["G30"], "share": 0.3}, r"exactly one of them"),
    ({}, r"exactly one of them"),
    ({"share": 0.3, "rule": "area"}, r"'rule' = 'area'; accepted: one of \['largest'"),
    ({"ibr": ["G30"], "regulate": "remote"}, r"'regulate' = 'remote'; accepted"),
    ({"ibr": ["G30"], "transformer": {"G32": StepUpTransformer()}},
     r"'transformer' names \['G32'\], not among the units chosen"),
    ({"ibr": ["G30"], "transformer": 0.1}, r"'transformer' = 0\.1; accepted"),
    ({"ibr": ["G30"], "pf_tol": 0.0}, r"'pf_tol' = 0\.0"),
])
def test_bad_input_is_refused_before_any_work(ieee39, no_power_flow, kw, match):
    with pytest.raises(ValueError, match=match):
        site_ibrs(ieee39.case_file, **kw)


def test_share_above_what_the_non_slack_units_give(ieee39):
    with pytest.raises(ValueError, match=r"'share' = 0\.95; accepted: 0 < share <= 0\.89.*"
                                         r"\['G31'\], stay machines"):
        site_ibrs(ieee39.case_file, share=0.95)
    with pytest.raises(TypeError, match="a Case or a CaseFile"):
        site_ibrs(ieee39, ibr=["G30"])


@pytest.mark.parametrize(("kw", "match"), [
    ({"x_pu": 0.0}, r"'x_pu' = 0\.0; accepted: a finite reactance > 0"),
    ({"x_pu": math.inf}, r"'x_pu' = inf"),
    ({"x_over_r": -1.0}, r"'x_over_r' = -1\.0; accepted: X/R > 0"),
    ({"rating_mva": 0.0}, r"'rating_mva' = 0\.0"),
])
def test_transformer_fields(kw, match):
    with pytest.raises(ValueError, match=match):
        StepUpTransformer(**kw)


# --------------------------------------------------------------------------- parameters
def test_per_ibr_parameters():
    got = ibr_parameters(["G30", "G32"], {"eta.K_eta": 0.5, "G32.eta.K_eta": 2.0,
                                         "G30.limiter.i_max": 1.9})
    assert got == {"G30": {"eta.K_eta": 0.5, "limiter.i_max": 1.9},
                   "G32": {"eta.K_eta": 2.0}}
    assert ibr_parameters(["G30"], None) == {"G30": {}}
    with pytest.raises(ValueError, match=r"'G33' is not an IBR; accepted: .*\['G30', 'G32'\]"):
        ibr_parameters(["G30", "G32"], {"G33.eta.K_eta": 1.0})
    with pytest.raises(ValueError, match=r"accepted: 'G30.<block>.<param>'"):
        ibr_parameters(["G30"], {"G30.K_eta": 1.0})


# --------------------------------------------------------------------------- any set
@settings(max_examples=12, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sets(st.sampled_from([f"G{b}" for b in range(30, 40)]), min_size=1, max_size=9))
def test_any_set_of_units(ieee39, pf39, names):
    """Any set leaving a machine: the lossless grid rule reproduces every original bus, and
    the default transformer with the terminal rule puts each IBR at its unit's P and |V|."""
    names = sorted(names)
    exact = site_ibrs(ieee39.case_file, ibr=names, transformer=LOSSLESS, regulate="grid")
    pf = solve_power_flow(exact.case, tol=1e-12)
    assert _max_dv(pf, pf39, ieee39.case.bus_numbers) < 1e-9
    s = site_ibrs(ieee39.case_file, ibr=names)
    pf = solve_power_flow(s.case, tol=1e-10)
    for row in ibr_summary(s, pf):
        assert row["p_pu"] == pytest.approx(pf39.gen_p[row["name"]], abs=1e-9)
        assert row["vm_pu"] == pytest.approx(ieee39.case.generator(row["name"]).v_set,
                                             abs=1e-12)
    assert len(s.case.buses) == 39 + len(names)
