"""The NPCC 140-bus, 48-machine case from PST data: the device mapping, the all-machine plant at
rest and a generator trip's initial RoCoF against closed forms.

References: PST's own definitions (machine base -> system base, the DC1 saturation fit of
``exc_dc12``), the blocks' steady states (max |dx/dt| at the power flow), an independent
network solution at the instant after a trip (every machine a Norton source E' behind
j x'_d: the classical ones by definition, the two-axis ones because x'_d = x'_q in every row
of the file; loads as their admittances at the power-flow voltage; the branch data's
admittance matrix) and the swing equation summed over the machines (CoI RoCoF =
-dP f0 / (2 H_sys)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from etadesign.cases.builtin import load_case
from etadesign.network import solve_power_flow
from etadesign.network.io_pst import PstRecord
from etadesign.network.ybus import build_ybus
from etadesign.plants.imported import (
    imported_plant,
    pst_devices,
    pst_exciter_values,
    pst_governor_values,
    pst_machine_values,
    pst_saturation,
)

F0 = 60.0


@pytest.fixture(scope="module")
def npcc():
    return load_case("npcc140")


def _rec(model: str, **values) -> PstRecord:
    return PstRecord(model, 1, "1", "x.m", 1, values)


# --------------------------------------------------------------------------- mapping
def test_machine_values_on_the_system_base(npcc):
    by = npcc.dynamic.check_against(npcc.case_file)
    g26 = pst_machine_values(by["G26"][0])               # machine 8, 1000 MVA base
    assert g26.model == "two-axis"
    assert g26.values == pytest.approx({"H": 34.2, "D": 34.2, "x_d_prime": 0.058, "R_s": 0.0,
                                        "x_d": 0.21, "x_q": 0.205, "x_q_prime": 0.058,
                                        "T_d0_prime": 4.79, "T_q0_prime": 0.035})
    g78 = pst_machine_values(by["G78"][0])               # the swing bus's equivalent
    assert g78.model == "classical"
    assert g78.values == pytest.approx({"H": 1000.0, "D": 1000.0, "x_d_prime": 1e-4,
                                        "R_s": 0.0})


def test_dc1_saturation_and_exciter_mapping():
    v = dict(type=1, machine=1, T_R=0.0, K_A=62.0, T_A=0.05, T_B=0.0, T_C=0.0, V_R_max=1.0,
             V_R_min=-1.0, K_E=-0.05, T_E=0.405, E_1=2.0, S_E1=0.0016, E_2=3.0, S_E2=1.73,
             K_F=0.114, T_F=0.5)
    a, b = pst_saturation(_rec("DC1", **v))
    assert a * math.exp(b * 2.0) == pytest.approx(0.0016, rel=1e-12)
    assert a * math.exp(b * 3.0) == pytest.approx(1.73 * 3.0 / 2.0, rel=1e-12)  # PST's fit
    ex = pst_exciter_values(_rec("DC1", **v))
    assert ex.model == "ieee-t1"
    assert ex.values == pytest.approx({"K_A": 62.0, "T_A": 0.05, "V_R_max": 1.0,
                                       "V_R_min": -1.0, "K_E": -0.05, "T_E": 0.405,
                                       "K_F": 0.114, "T_F": 0.5, "A_sat": a, "B_sat": b})
    ex2 = pst_exciter_values(_rec("DC1", **{**v, "T_R": 0.02, "T_B": 1.0, "T_C": 0.5}))
    assert ex2.model == "ieeex1" and ex2.values["transducer"] and ex2.values["lead_lag"]
    assert ex2.values["S_E2"] == pytest.approx(1.73 * 1.5)
    assert pst_saturation(_rec("DC1", **{**v, "E_2": 0.0, "S_E1": 1e-3, "S_E2": 1.5})) == \
        (1e-3, 1.5)
    with pytest.raises(ValueError, match="exc_con line 1: E_1 = 2.0, S_E1 = 0.0"):
        pst_saturation(_rec("DC1", **{**v, "S_E1": 0.0}))


def test_device_choice_per_unit(npcc):
    case, mach, exc, gov, notes = pst_devices(npcc.case_file, npcc.dynamic)
    assert "G46" not in mach and case.bus(46).kind == "pq"       # output as a negative load
    assert [ld for ld in case.loads if ld.bus == 46 and ld.p < 0]
    assert sum(m.model == "two-axis" for m in mach.values()) == 27
    assert sum(m.model == "classical" for m in mach.values()) == 21
    used = sorted(nm for nm, e in exc.items() if e is not None)
    assert len(used) == 24 and not any("DC1 exciter" in n for n in notes)   # none held
    # self-excited fields below the knee rest on the falling branch (branch = -1), noted
    falling = sorted(nm for nm, e in exc.items() if e is not None
                     and e.values.get("branch") == -1.0)
    assert len(falling) == 12 and all(exc[nm].values["K_E"] < 0 for nm in falling)
    assert sorted(n.split(":")[0] for n in notes if "falling branch" in n) == falling
    assert all(e.model == "ieee-t1" for e in exc.values() if e is not None)
    assert all(g is None for g in gov.values())
    assert any("tg_con data (24 governors) are disabled" in n for n in notes)
    _, _, exc_none, _, _ = pst_devices(npcc.case_file, npcc.dynamic, exciters="none")
    assert all(e is None for e in exc_none.values())
    _, _, _, gov_t, _ = pst_devices(npcc.case_file, npcc.dynamic, governors="typical")
    assert sum(g is not None for g in gov_t.values()) == 48


def test_governor_rule_and_the_disabled_tg_con(npcc):
    """PST's tg (lag T_c, lead-lags T_3/T_s and T_4/T_5) as IEEEG1: the same transfer from
    speed to power, (1 + sT_3)(1 + sT_4) / ((1 + sT_c)(1 + sT_s)(1 + sT_5)) K; hydro rows
    (T_4 < 0) are not mapped."""
    v = dict(type=1, machine=8, w_ref=1.0, inv_R=16.56, T_max=0.865, T_c=0.38, T_s=0.10,
             T_3=0.0, T_4=1.68, T_5=6.0)
    g = pst_governor_values(_rec("TG", **v), mbase_mva=1000.0)
    assert g.model == "ieeeg1"
    gv = g.values
    assert (gv["K"], gv["P_max"], gv["P_min"]) == pytest.approx((165.6, 8.65, 0.0))
    assert (gv["T_1"], gv["T_2"], gv["T_3"], gv["T_5"]) == (0.10, 0.0, 0.38, 6.0)
    assert gv["stages"] == (False, True, False, False) and gv["lead_lag"]
    # transfer at s = j w: K (1 + s T2)/(1 + s T1) / (1 + s T3) (K1 + K3 / (1 + s T5))
    for w in (0.05, 0.7, 9.0):
        s = 1j * w
        g1 = (gv["K"] * (1 + s * gv["T_2"]) / (1 + s * gv["T_1"]) / (1 + s * gv["T_3"])
              * (gv["K_1"] + gv["K_3"] / (1 + s * gv["T_5"])))
        pst = (165.6 / ((1 + s * 0.38) * (1 + s * 0.10)) * (1 + s * 1.68) / (1 + s * 6.0))
        assert g1 == pytest.approx(pst, rel=1e-12)
    with pytest.raises(ValueError, match="T_4 = -0.16, T_5 = 0.08 give a turbine fraction"):
        pst_governor_values(_rec("TG", **{**v, "T_4": -0.16, "T_5": 0.08}), 100.0)
    _, _, _, gov, notes = pst_devices(npcc.case_file, npcc.dynamic, pst_governors=True)
    assert sum(x is not None for x in gov.values()) == 19
    assert sorted(n.split(":")[0] for n in notes if "constant mechanical torque" in n) == \
        ["G47", "G48", "G54_16", "G54_17", "G55"]
    with pytest.raises(ValueError, match="'pst_governors' = True is for PST dynamic data"):
        imported_plant(load_case("ieee39").case_file, load_case("ieee39").dynamic,
                       pst_governors=True)


# --------------------------------------------------------------------------- plant
@pytest.fixture(scope="module")
def plant(npcc):
    return imported_plant(npcc.case_file, npcc.dynamic)


def _norton_powers(case, pf, xdp: dict[str, float], tripped: str | None) -> dict[str, float]:
    """Machine powers right after ``tripped`` leaves: E' behind j x'_d held, constant-
    impedance loads, the admittance matrix of the branch data and shunts."""
    ybus, index = build_ybus(case)
    y = ybus.toarray().astype(complex)
    for ld in case.loads:
        k = index[ld.bus]
        y[k, k] += complex(ld.p, -ld.q) / abs(pf.v[k]) ** 2
    inj = np.zeros(len(case.buses), complex)
    emf = {}
    for g in case.generators:
        k = index[g.bus]
        i = (complex(pf.gen_p[g.name], pf.gen_q[g.name]) / pf.v[k]).conjugate()
        emf[g.name] = pf.v[k] + 1j * xdp[g.name] * i
        if g.name != tripped:
            y[k, k] += 1 / (1j * xdp[g.name])
            inj[k] += emf[g.name] / (1j * xdp[g.name])
    v = np.linalg.solve(y, inj)
    out = {}
    for g in case.generators:
        if g.name != tripped:
            i = (emf[g.name] - v[index[g.bus]]) / (1j * xdp[g.name])
            out[g.name] = float((emf[g.name] * i.conjugate()).real)
    return out


@pytest.mark.slow
def test_plant_at_rest(plant):
    assert plant.residual < 1e-8
    assert len(plant.machines) == 48
    assert sum(1 for d in plant.devices if d.endswith("_exc")) == 24


@pytest.mark.slow
def test_plant_with_the_files_governors_at_rest(npcc):
    p = imported_plant(npcc.case_file, npcc.dynamic, pst_governors=True)
    assert p.residual < 1e-8
    assert sum(1 for d in p.devices if d.endswith("_gov")) == 19


@pytest.mark.slow
def test_trip_initial_rocof_against_the_closed_form(npcc, plant):
    """Right after G26 (machine 8, 800 MW) trips: every machine's dw/dt = -(P_e(0+) -
    P_e(0-))/(2H) with P_e(0+) from the independent Norton solution, and the CoI RoCoF is
    -dP f0/(2 H_sys)."""
    p = plant
    case = pst_devices(npcc.case_file, npcc.dynamic)[0]      # G46 as a load, as in the plant
    pf = solve_power_flow(case, tol=1e-12)
    xdp = {nm: p.devices[nm].values["x_d_prime"] for nm in p.machines}
    p0 = _norton_powers(case, pf, xdp, None)
    p1 = _norton_powers(case, pf, xdp, "G26")
    for nm in p.machines:
        assert p0[nm] == pytest.approx(pf.gen_p[nm], abs=1e-9)
    dx = p.evaluate(p.x0, network=p.with_generator_tripped(p.nominal_network, "G26"))[0]
    h_sys = dp = num = 0.0
    for nm in p.machines:
        if nm == "G26":
            continue
        h = p.devices[nm].values["H"]
        got = dx[p.state_labels.index(f"{nm}_omega")]
        assert got == pytest.approx(-(p1[nm] - p0[nm]) / (2 * h), rel=1e-8, abs=1e-12)
        h_sys += h
        dp += p1[nm] - p0[nm]
        num += h * got
    rocof = F0 * num / h_sys
    assert rocof == pytest.approx(-dp * F0 / (2 * h_sys), rel=1e-9)
    assert rocof < 0
    # the remaining machines take up most of the lost 8 pu at once; the rest is the
    # constant-impedance loads' drop with the voltage
    assert 0.5 < dp / pf.gen_p["G26"] < 1.0
