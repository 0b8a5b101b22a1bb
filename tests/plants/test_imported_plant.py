"""The all-machine plant of an imported case (IEEE 39-bus, GENROU data): equilibrium, the
device choice per unit, a generator trip against closed forms.

References: the DYR data themselves (models, inertia on the system base), the blocks' steady
states (max |dx/dt| at the power flow), an independent network solution at the instant after
a trip (the machines as subtransient Norton sources E'' behind x'', the loads as their
admittances, the admittance matrix of the branch data), the swing equation summed over the
machines (CoI RoCoF = -dP f0 / (2 H_sys)) and a single-frequency model of the system
(inertia, droops and TGOV1 lags) for the nadir.
"""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from etadesign.cases.builtin import load_case
from etadesign.network import solve_power_flow
from etadesign.network.io_dyr import RECORD_TYPES, DynamicData
from etadesign.network.ybus import build_ybus
from etadesign.plants.imported import imported_plant

EQ_TOL = 1e-8
F0 = 60.0
#: Typical-governor ratings: 1000 MVA (above each unit's output), G39 its MATPOWER Pmax.
RATINGS = {f"G{b}": (1100.0 if b == 39 else 1000.0) for b in range(30, 40)}


@pytest.fixture(scope="module")
def ieee39():
    return load_case("ieee39")


@pytest.fixture(scope="module")
def plant_dyr(ieee39):
    return imported_plant(ieee39.case_file, ieee39.dynamic)


def _with_records(dyn: DynamicData, replace_unit: tuple[int, str] | None, *records
                  ) -> DynamicData:
    kept = tuple(r for r in dyn.records
                 if replace_unit is None or (r.bus, r.id) != replace_unit)
    return DynamicData(path=dyn.path, records=kept + tuple(records))


def _record(model: str, bus: int, **params):
    return RECORD_TYPES[model](bus=bus, id="1", path="test.dyr", line=1, **params)


# --------------------------------------------------------------------------- equilibrium
def test_ieee39_dyr_machines_at_rest(ieee39, plant_dyr):
    p = plant_dyr
    assert p.residual < EQ_TOL
    dx = p.evaluate(p.x0)[0]
    assert np.max(np.abs(dx)) < EQ_TOL
    models = {nm: p.devices[nm].spec.name for nm in p.machines}
    assert models == {**{f"G{b}": "genrou" for b in range(31, 40)}, "G30": "gensal"}
    # 9 GENROU (6 states) + G30 as GENSAL (5), no exciter or governor records
    assert p.nstates == 9 * 6 + 5
    assert any("G30" in n and "GENSAL" in n for n in p.notes)
    # inertia on the system base: MBASE = 100 MVA, so H as written in the DYR file
    h_dyr = {f"G{r.bus}": r.h for r in ieee39.dynamic.of_model("GENROU")}
    assert {nm: p.devices[nm].values["H"] for nm in p.machines} == h_dyr
    # the network solution reproduces the power flow's generation
    y = p.outputs_dict()
    pf = p.operating_point.generation
    for nm in p.machines:
        assert y[f"P_{nm}"] == pytest.approx(pf[nm].real, abs=1e-9)
        assert y[f"Q_{nm}"] == pytest.approx(pf[nm].imag, abs=1e-9)
        assert y[f"omega_{nm}"] == 1.0


def test_ieee39_typical_controls_at_rest(ieee39):
    p = imported_plant(ieee39.case_file, ieee39.dynamic, exciters="typical",
                       governors="typical", governor_rating_mva=RATINGS, agc=True)
    assert p.residual < EQ_TOL
    assert p.nstates == 59 + 10 * 2 + 10 * 2 + 1        # SEXS 2, TGOV1 2, AGC 1
    # AGC bias: the sum of 1/R on the system base (R = 0.05 on each rating)
    assert p.devices["agc"].values["B"] == pytest.approx(sum(r / 100 / 0.05
                                                             for r in RATINGS.values()))


def _mixed_dynamic(ieee39) -> DynamicData:
    """G30 as GENCLS; IEEEX1 without transducer and IEEEG1 with two stages and no lead-lag
    on G32; SEXS and TGOV1 on G33; the other units GENROU alone."""
    return _with_records(
        ieee39.dynamic, (30, "1"),
        _record("GENCLS", 30, h=42.0, d=0.0),
        _record("IEEEX1", 32, tr=0.0, ka=40.0, ta=0.02, tb=1.0, tc=0.5, vrmax=10.0,
                vrmin=-10.0, ke=1.0, te=0.4, kf=0.03, tf1=1.0, switch=0, e1=3.0, se_e1=0.1,
                e2=4.0, se_e2=0.3),
        _record("IEEEG1", 32, jbus=0, m=0, k=20.0, t1=0.0, t2=0.0, t3=0.1, uo=1.0, uc=-1.0,
                pmax=8.0, pmin=0.0, t4=0.3, k1=0.3, k2=0.0, t5=7.0, k3=0.7, k4=0.0, t6=0.0,
                k5=0.0, k6=0.0, t7=0.0, k7=0.0, k8=0.0),
        _record("SEXS", 33, ta_tb=0.1, tb=10.0, k=100.0, te=0.05, emin=-5.0, emax=5.0),
        _record("TGOV1", 33, r=0.05, t1=0.5, vmax=10.0, vmin=0.0, t2=3.0, t3=10.0, dt=0.0))


def test_dyr_exciter_governor_and_gencls_per_unit(ieee39):
    """Each unit's own records: at rest, the state counts of the chosen structures, the AGC
    bias the sum of IEEEG1's K and TGOV1's 1/R (system base)."""
    dyn = _mixed_dynamic(ieee39)
    with pytest.raises(ValueError, match="G30.*gencls_x_d_prime"):
        imported_plant(ieee39.case_file, dyn)
    p = imported_plant(ieee39.case_file, dyn, gencls_x_d_prime={"G30": 0.031}, agc=True)
    assert p.residual < EQ_TOL
    assert p.devices["G30"].spec.name == "machine"               # classical
    assert p.devices["G30"].values["x_d_prime"] == 0.031
    assert p.devices["G32_exc"].spec.states == ("E_fd", "R_f", "V_R", "x_ll")
    assert p.devices["G32_gov"].spec.states == ("GV", "x_4", "x_5")
    assert p.devices["G33_exc"].spec.states == ("E_fd", "x_ll")
    assert p.devices["G33_gov"].spec.states == ("x_v", "x_t")
    assert p.devices["agc"].values["B"] == pytest.approx(20.0 + 1 / 0.05)
    # the governor holds the unit's power: GV = P_m / sum K_i at omega = 1 (sum K_i = 1)
    assert p.x0[p.state_labels.index("G32_gov_GV")] == pytest.approx(6.5, abs=1e-12)


@pytest.mark.slow
def test_dae_form_equals_plant_with_mixed_devices(ieee39):
    """The fused form's DAE (port voltages algebraic) over the device traces equals the
    plant's own evaluation at a perturbed state, before and after a trip (relative 1e-10)."""
    import sympy as sp

    p = imported_plant(ieee39.case_file, _mixed_dynamic(ieee39),
                       gencls_x_d_prime={"G30": 0.031}, agc=True)
    tr = p.algebraic_trace()
    fn = sp.lambdify([tr.x, tr.u, tr.z, tr.p, tr.ok], [list(tr.f), list(tr.g), list(tr.h)],
                     modules="numpy", cse=True)
    rng = np.random.default_rng(7)
    x = p.x0 * (1 + 0.01 * rng.standard_normal(p.x0.size))
    try:
        for event in (None, "G33"):
            if event:
                p.trip_generator(event)
            z = tr.z_values(x, p.u0)
            f, g, h = (np.array(a, float) for a in fn(x, p.u0, z, tr.p_values(), 1.0))
            dx, y = p.evaluate(x)
            assert np.max(np.abs(h)) < 1e-12
            assert np.max(np.abs(f - dx)) < 1e-10 * np.max(np.abs(dx))
            assert np.max(np.abs(g - y)) < 1e-10 * np.max(np.abs(y))
    finally:
        p.reset()


def test_unit_replaced_by_the_ibr(ieee39):
    """ibr="G30": no machine at bus 30, the IBR injects the unit's power flow output there,
    and the eta closed loop starts at rest."""
    from etadesign.ibr import IBRConfig, build_closed_loop

    p = imported_plant(ieee39.case_file, ieee39.dynamic, ibr="G30")
    assert p.residual < EQ_TOL
    assert p.has_ibr and p.h == 30 and "G30" not in p.machines
    op = p.operating_point
    gen = op.generation["G30"]
    assert (op.P, op.Q) == pytest.approx((gen.real, gen.imag), abs=1e-12)
    assert abs(op.v_h * op.i.conjugate() - gen) < 1e-12
    cl = build_closed_loop(p, IBRConfig(control="eta"))
    assert cl.residual < EQ_TOL
    with pytest.raises(ValueError, match="'ibr' = 'G3'"):
        imported_plant(ieee39.case_file, ieee39.dynamic, ibr="G3")
    with pytest.raises(ValueError, match="'ibr_bus' = 31"):
        imported_plant(ieee39.case_file, ieee39.dynamic, ibr="G30", ibr_bus=31)


def test_option_errors(ieee39):
    cf, dyn = ieee39.case_file, ieee39.dynamic
    with pytest.raises(ValueError, match="'governors' = 'tgov1'"):
        imported_plant(cf, dyn, governors="tgov1")
    with pytest.raises(ValueError, match="'exciters' = True"):
        imported_plant(cf, dyn, exciters=True)
    with pytest.raises(TypeError, match="case_file"):
        imported_plant(ieee39.case, dyn)
    with pytest.raises(ValueError, match="agc"):
        imported_plant(cf, dyn, agc=True)
    # typical governors on the 100 MVA machine base cannot hold G30's 250 MW
    with pytest.raises(ValueError, match="G30.*V_min, V_max"):
        imported_plant(cf, dyn, governors="typical")
    with pytest.raises(ValueError, match="G99"):
        imported_plant(cf, dyn, governor_rating_mva={"G99": 100.0})


# --------------------------------------------------------------------------- trip
def _norton_powers(case, pf, xpp: dict[str, float], out: str | None) -> dict[str, float]:
    """Machine powers with the subtransient EMFs frozen, unit ``out`` disconnected.

    Independent of the plant: E'' = V + j x'' I from the power flow, loads as
    S0*/|V0|^2, the branch admittance matrix, and KCL solved for every bus voltage."""
    ybus, index = build_ybus(case)
    Y = ybus.toarray().astype(complex)
    for ld in case.loads:
        k = index[ld.bus]
        Y[k, k] += complex(ld.p, ld.q).conjugate() / abs(pf.v[k]) ** 2
    inj = np.zeros(len(index), dtype=complex)
    emf = {}
    for g in case.generators:
        k = index[g.bus]
        v = pf.v[k]
        i = (complex(pf.gen_p[g.name], pf.gen_q[g.name]) / v).conjugate()
        emf[g.name] = v + 1j * xpp[g.name] * i
        if g.name == out:
            continue
        Y[k, k] += 1 / (1j * xpp[g.name])
        inj[k] += emf[g.name] / (1j * xpp[g.name])
    v = np.linalg.solve(Y, inj)
    res = {}
    for g in case.generators:
        if g.name == out:
            continue
        vk = v[index[g.bus]]
        i = (emf[g.name] - vk) / (1j * xpp[g.name])
        res[g.name] = (vk * i.conjugate()).real
    return res


def test_trip_initial_rocof_against_network_closed_form(ieee39, plant_dyr):
    """Right after G39 trips: every machine's dw/dt = -(P_e(0+) - P_e(0-))/(2H) with P_e(0+)
    from the independent Norton solution, and the CoI RoCoF = -dP f0/(2 H_sys)."""
    p = plant_dyr
    case = ieee39.case
    pf = solve_power_flow(case, tol=1e-12)
    xpp = {nm: p.devices[nm].values["x_d_double_prime"] for nm in p.machines}
    p0 = _norton_powers(case, pf, xpp, None)
    p1 = _norton_powers(case, pf, xpp, "G39")
    for nm in p.machines:
        assert p0[nm] == pytest.approx(pf.gen_p[nm], abs=1e-9)        # E'' reproduces the PF
    try:
        p.trip_generator("G39")
        dx = p.evaluate(p.x0)[0]
    finally:
        p.reset()
    h_sys = 0.0
    dp = 0.0
    num = 0.0
    for nm in p.machines:
        if nm == "G39":
            continue
        h = p.devices[nm].values["H"]
        got = dx[p.state_labels.index(f"{nm}_omega")]
        assert got == pytest.approx(-(p1[nm] - p0[nm]) / (2 * h), rel=1e-9, abs=1e-12)
        h_sys += h
        dp += p1[nm] - p0[nm]
        num += h * got
    rocof = F0 * num / h_sys                                            # Hz/s
    assert rocof == pytest.approx(-dp * F0 / (2 * h_sys), rel=1e-9)
    assert rocof < 0
    # the remaining machines pick up only part of the lost 10 pu at once: the voltage dip
    # lowers the constant-impedance loads (a third here)
    assert 0.2 < dp / pf.gen_p["G39"] < 0.6


@pytest.mark.slow
def test_trip_g39_fast_engine_rocof_and_nadir(ieee39):
    """10 s after tripping G39 (1000 MW) on the fast engine, typical SEXS and TGOV1: the
    initial CoI RoCoF is the closed form's (0.5 %), the nadir is negative and lies between the
    single-frequency model's nadirs for the initial deficit and for the whole lost power."""
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.scenario import GeneratorTrip, Scenario
    from etadesign.simulate import simulate

    p = imported_plant(ieee39.case_file, ieee39.dynamic, exciters="typical",
                       governors="typical", governor_rating_mva=RATINGS)
    pf = p.operating_point.power_flow
    xpp = {nm: p.devices[nm].values["x_d_double_prime"] for nm in p.machines}
    p0 = _norton_powers(ieee39.case, pf, xpp, None)
    p1 = _norton_powers(ieee39.case, pf, xpp, "G39")
    rest = [nm for nm in p.machines if nm != "G39"]
    h_sys = sum(p.devices[nm].values["H"] for nm in rest)
    dp0 = sum(p1[nm] - p0[nm] for nm in rest)
    dp_lost = pf.gen_p["G39"]
    cl = build_closed_loop(p, IBRConfig(control="none"))
    t_trip = 1.0
    r = simulate(cl, Scenario(events=[GeneratorTrip(t=t_trip, name="G39")], t_final=10.0),
                 engine="fast")
    t = r.time
    f = F0 * r.outputs[r.output_labels.index("omega_coi")]
    k = int(np.searchsorted(t, t_trip + 1e-9))
    rocof = (f[k] - f[k - 1]) / (t[k] - t[k - 1])           # first 0.1 ms after the trip
    assert rocof == pytest.approx(-dp0 * F0 / (2 * h_sys), rel=5e-3)
    nadir = float(np.min(f) - F0)
    assert nadir < 0

    # single-frequency model: 2 H_sys s dw = -dP - sum_i (1/R_i)(1 + sT_2)/((1 + sT_1)(1 + sT_3)) dw
    gov = p.devices[rest[0] + "_gov"].values
    gain = sum(1 / p.devices[nm + "_gov"].values["R"] for nm in rest)
    s = ct.tf("s")
    sfr = 1 / (2 * h_sys * s + gain * (1 + s * gov["T_2"])
               / ((1 + s * gov["T_1"]) * (1 + s * gov["T_3"])))
    tt = np.linspace(0, 9.0, 9001)
    low = -F0 * dp0 * float(np.max(ct.step_response(sfr, tt).outputs))
    high = -F0 * dp_lost * float(np.max(ct.step_response(sfr, tt).outputs))
    assert high < nadir < low
