"""GENROU / GENSAL: saturation law, equilibria, the two-axis limit, Norton form, bases, data."""

import cmath
import math

import numpy as np
import pytest
import sympy as sp

from blocks.genrou import (
    genrou_initial_conditions,
    genrou_machine,
    gensal_initial_conditions,
    gensal_machine,
    machine_values_from_dyr,
)
from blocks.machines import two_axis_initial_conditions, two_axis_machine
from blocks.saturation import saturation, saturation_coefficients, saturation_product

# A round-rotor unit on its own base (typical PSS/E GENROU data)
ROUND = dict(H=4.0, D=0.5, x_d=1.8, x_q=1.7, x_d_prime=0.3, x_q_prime=0.55,
             x_d_double_prime=0.25, x_l=0.15, T_d0_prime=6.0, T_d0_double_prime=0.05,
             T_q0_prime=0.8, T_q0_double_prime=0.07, S_10=0.05, S_12=0.3, R_s=0.003)
SALIENT = dict(H=3.5, D=0.0, x_d=1.0, x_q=0.6, x_d_prime=0.3, x_d_double_prime=0.2,
               x_l=0.12, T_d0_prime=5.0, T_d0_double_prime=0.05, T_q0_double_prime=0.1,
               S_10=0.1, S_12=0.45, R_s=0.002)
# terminal conditions (v, P + jQ): over- and under-excited, low load, motoring
TERMINALS = [(1.02 * cmath.exp(0.3j), 0.9 + 0.35j), (0.97 * cmath.exp(-0.2j), 0.6 - 0.25j),
             (1.05, 0.05 + 0.0j), (1.0 * cmath.exp(1.0j), -0.3 + 0.1j)]
TOL = 1e-10


@pytest.fixture(scope="module")
def genrou():
    return genrou_machine(name="g", **ROUND)


@pytest.fixture(scope="module")
def gensal():
    return gensal_machine(name="s", **SALIENT)


def _vec(blk, d, names):
    return [d[n] for n in names]


# --------------------------------------------------------------------------- saturation
@pytest.mark.parametrize("s10,s12", [(0.05, 0.3), (0.1, 0.45), (0.0, 0.2), (0.02, 0.05)])
def test_saturation_passes_through_its_two_points_and_is_the_pss_e_quadratic(s10, s12):
    assert saturation(1.0, 1.0, s10, 1.2, s12) == pytest.approx(s10, abs=1e-15)
    assert saturation(1.2, 1.0, s10, 1.2, s12) == pytest.approx(s12, rel=1e-13)
    a, b = saturation_coefficients(1.0, s10, 1.2, s12)
    for x in np.linspace(0.3, 2.0, 35):
        ref = b * (x - a) ** 2 / x if x > a else 0.0
        assert saturation(x, 1.0, s10, 1.2, s12) == pytest.approx(ref, rel=1e-12, abs=1e-15)


def test_saturation_zero_without_data_and_below_its_knee():
    assert saturation_coefficients(1.0, 0.0, 1.2, 0.0) == (0.0, 0.0)
    assert all(saturation(x, 1.0, 0.0, 1.2, 0.0) == 0.0 for x in (0.5, 1.0, 1.5))
    a, _ = saturation_coefficients(1.0, 0.05, 1.2, 0.3)
    assert 0.8 < a < 1.0
    assert saturation(a * 0.99, 1.0, 0.05, 1.2, 0.3) == 0.0
    # the symbolic form is the numeric one
    x = sp.Symbol("x", positive=True)
    from blocks import ops
    expr = saturation_product(x, 1.0, 0.05, 1.2, 0.3, ops)
    for xv in (0.7, 1.0, 1.3):
        assert float(expr.subs(x, xv)) == pytest.approx(saturation_product(xv, 1.0, 0.05, 1.2,
                                                                           0.3), rel=1e-14)


# --------------------------------------------------------------------------- equilibria
@pytest.mark.parametrize("v,s", TERMINALS)
def test_genrou_equilibrium_from_terminal_conditions(genrou, v, s):
    st, ins = genrou_initial_conditions(genrou.values, v, s)
    dx, y = genrou.evaluate(_vec(genrou, st, genrou.spec.states),
                            _vec(genrou, ins, genrou.spec.inputs))
    assert np.max(np.abs(dx)) < TOL
    out = dict(zip(genrou.spec.outputs, y, strict=True))
    i = (s / v).conjugate()
    assert complex(out["i_d"], out["i_q"]) == pytest.approx(i, abs=1e-12)
    assert complex(out["P"], out["Q"]) == pytest.approx(s, abs=1e-12)
    assert out["v_t"] == pytest.approx(abs(v), abs=1e-12)
    assert out["XadIfd"] == pytest.approx(ins["E_fd"], abs=1e-12)
    assert out["T_E"] == pytest.approx(ins["T_M"], abs=1e-12)
    # saturation is active at these fluxes: the field voltage exceeds the unsaturated one
    if out["psi_pp"] > 0.95:
        nosat = genrou_machine(name="n", **{**ROUND, "S_10": 0.0, "S_12": 0.0})
        assert genrou_initial_conditions(nosat.values, v, s)[1]["E_fd"] < ins["E_fd"]


@pytest.mark.parametrize("v,s", TERMINALS)
def test_gensal_equilibrium_from_terminal_conditions(gensal, v, s):
    st, ins = gensal_initial_conditions(gensal.values, v, s)
    dx, y = gensal.evaluate(_vec(gensal, st, gensal.spec.states),
                            _vec(gensal, ins, gensal.spec.inputs))
    assert np.max(np.abs(dx)) < TOL
    out = dict(zip(gensal.spec.outputs, y, strict=True))
    assert complex(out["P"], out["Q"]) == pytest.approx(s, abs=1e-12)
    assert out["XadIfd"] == pytest.approx(ins["E_fd"], abs=1e-12)


# --------------------------------------------------------------------------- two-axis limit
def _two_axis_pair(xpp):
    vals = {**ROUND, "S_10": 0.0, "S_12": 0.0, "x_d_double_prime": xpp}
    g = genrou_machine(name="g", **vals)
    keep = ("H", "D", "x_d", "x_q", "x_d_prime", "x_q_prime", "T_d0_prime", "T_q0_prime", "R_s")
    return g, two_axis_machine(name="t", **{k: vals[k] for k in keep}), vals


def test_genrou_on_its_slow_manifold_is_the_two_axis_model():
    """T''_d0, T''_q0 -> 0: psi_kd, psi_kq at their quasi-steady values; no saturation.

    Then psi''_d = E'_q - (x'_d - x'')I_d and psi''_q = E'_d + (x'_q - x'')I_q, the stator
    and field equations become the two-axis ones with x'_d != x'_q: currents, torque and the
    rates of delta, omega, E'_q, E'_d agree exactly and the damper states are at rest.
    """
    g, t, vals = _two_axis_pair(0.25)
    rng = np.random.default_rng(7)
    for _ in range(5):
        delta, omega = rng.uniform(-1, 1), 1 + rng.uniform(-0.02, 0.02)
        e_q, e_d = rng.uniform(0.6, 1.3), rng.uniform(-0.5, 0.5)
        u = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0, 1), rng.uniform(1, 3)]
        dxt, yt = t.evaluate([delta, omega, e_q, e_d], u)
        ot = dict(zip(t.spec.outputs, yt, strict=True))
        psi_kd = e_q - (vals["x_d_prime"] - vals["x_l"]) * ot["i_rd"]
        psi_kq = e_d + (vals["x_q_prime"] - vals["x_l"]) * ot["i_rq"]
        dxg, yg = g.evaluate([delta, omega, e_q, e_d, psi_kd, psi_kq], u)
        og = dict(zip(g.spec.outputs, yg, strict=True))
        for k in ("i_d", "i_q", "P", "Q", "T_E", "i_rd", "i_rq"):
            assert og[k] == pytest.approx(ot[k], abs=1e-12), k
        assert np.allclose(dxg[:4], dxt, rtol=0, atol=1e-11)
        assert np.allclose(dxg[4:], 0.0, atol=1e-11)


def test_genrou_with_x_pp_equal_to_x_p_is_the_two_axis_model_at_any_damper_flux():
    """x'' = x'_d = x'_q: gamma_d1 = gamma_q1 = 1, the damper fluxes drop out of the rest."""
    vals = {**ROUND, "S_10": 0.0, "S_12": 0.0, "x_d_prime": 0.3, "x_q_prime": 0.3,
            "x_d_double_prime": 0.3}
    g = genrou_machine(name="g", **vals)
    keep = ("H", "D", "x_d", "x_q", "x_d_prime", "x_q_prime", "T_d0_prime", "T_q0_prime", "R_s")
    t = two_axis_machine(name="t", **{k: vals[k] for k in keep})
    rng = np.random.default_rng(3)
    for _ in range(5):
        xs = [rng.uniform(-1, 1), 1 + rng.uniform(-0.02, 0.02), rng.uniform(0.6, 1.3),
              rng.uniform(-0.5, 0.5)]
        u = [rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0, 1), rng.uniform(1, 3)]
        dxt, yt = t.evaluate(xs, u)
        dxg, yg = g.evaluate(xs + list(rng.uniform(-1, 1, 2)), u)
        assert np.allclose(dxg[:4], dxt, rtol=0, atol=1e-12)
        for k in ("i_d", "i_q", "T_E"):
            assert yg[g.spec.outputs.index(k)] == pytest.approx(yt[t.spec.outputs.index(k)],
                                                                abs=1e-12)


# --------------------------------------------------------------------------- Norton form
@pytest.mark.parametrize("fac,vals", [(genrou_machine, ROUND), (gensal_machine, SALIENT)])
def test_stator_current_is_affine_in_the_voltage_with_the_subtransient_admittance(fac, vals):
    blk = fac(name="m", **vals)
    tr = blk.trace
    vd, vq, t_m, e_fd = tr.u
    outs = list(blk.spec.outputs)
    i_d, i_q = tr.g[outs.index("i_d")], tr.g[outs.index("i_q")]
    y = 1 / complex(vals["R_s"], vals["x_d_double_prime"])
    jac = [[sp.diff(e, v) for v in (vd, vq)] for e in (i_d, i_q)]
    x0 = {s: 0.37 * (k + 1) for k, s in enumerate(tr.x)}
    # -Y as a real 2x2 matrix: [[-Re, Im], [-Im, -Re]]; no rotor-angle (saliency) term
    ref = [[-y.real, y.imag], [-y.imag, -y.real]]
    for r in range(2):
        for c in range(2):
            e = jac[r][c]
            for v in (vd, vq):
                assert sp.simplify(sp.diff(e, v)) == 0
            assert float(e.subs(x0)) == pytest.approx(ref[r][c], rel=1e-12)
        assert sp.diff(tr.g[outs.index("i_d") + r], t_m) == 0
        assert sp.diff(tr.g[outs.index("i_d") + r], e_fd) == 0


# --------------------------------------------------------------------------- bases and data
def test_machine_base_conversion_scales_currents_and_keeps_the_rates():
    """A 250 MVA unit on its base at (P, Q)/k and on 100 MVA at (P, Q): the same machine."""
    from etadesign.network.io_dyr import RECORD_TYPES

    rec = RECORD_TYPES["GENROU"](bus=1, id="1", path="x", line=1, tpdo=6.0, tppdo=0.05,
                                 tpqo=0.8, tppqo=0.07, h=4.0, d=0.5, xd=1.8, xq=1.7, xpd=0.3,
                                 xpq=0.55, xppd=0.25, xl=0.15, s10=0.05, s12=0.3)
    mach = machine_values_from_dyr(rec, 100.0, 100.0, r_s=0.003)
    sysb = machine_values_from_dyr(rec, 250.0, 100.0, r_s=0.003)
    k = 2.5
    assert sysb["x_d"] == pytest.approx(1.8 / k) and sysb["H"] == pytest.approx(4.0 * k)
    assert sysb["R_s"] == pytest.approx(0.003 / k) and sysb["T_d0_prime"] == 6.0
    assert sysb["S_12"] == 0.3
    gm, gs = genrou_machine(name="m", **mach), genrou_machine(name="s", **sysb)
    v, s = 1.03 * cmath.exp(0.2j), 2.0 + 0.6j
    stm, inm = genrou_initial_conditions(gm.values, v, s / k)
    sts, ins = genrou_initial_conditions(gs.values, v, s)
    for n in gm.spec.states:
        assert sts[n] == pytest.approx(stm[n], abs=1e-12)
    assert ins["E_fd"] == pytest.approx(inm["E_fd"], abs=1e-12)
    assert ins["T_M"] == pytest.approx(k * inm["T_M"], abs=1e-12)
    # away from rest: the rates agree and the currents scale by k
    xp = np.array([sts[n] for n in gs.spec.states]) + np.array([0.1, 0.01, 0.05, -0.03, 0.02,
                                                                 0.04])
    dxm, ym = gm.evaluate(xp, [v.real, v.imag, inm["T_M"], inm["E_fd"]])
    dxs, ys = gs.evaluate(xp, [v.real, v.imag, ins["T_M"], ins["E_fd"]])
    assert np.allclose(dxs, dxm, rtol=1e-12, atol=1e-12)
    j = gs.spec.outputs.index("i_d")
    assert ys[j] == pytest.approx(k * ym[j], rel=1e-12)


def test_an_ieee39_machine_through_the_parser_initialises_at_the_power_flow():
    from etadesign.cases import load_case
    from etadesign.network import solve_power_flow

    lc = load_case("ieee39")
    pf = solve_power_flow(lc.case)
    bus, uid = lc.case_file.units["G34"]
    (rec,) = lc.dynamic.for_machine(bus, uid)
    assert type(rec).__name__ == "GENROU"
    vals = machine_values_from_dyr(rec, lc.case_file.mbase_mva["G34"], lc.case.base_mva)
    blk = genrou_machine(name="G34", **vals)
    v = complex(pf.v[pf.bus_index[bus]])
    s = complex(pf.gen_p["G34"], pf.gen_q["G34"])
    st, ins = genrou_initial_conditions(blk.values, v, s)
    dx, y = blk.evaluate([st[n] for n in blk.spec.states], [ins[n] for n in blk.spec.inputs])
    assert np.max(np.abs(dx)) < TOL
    out = dict(zip(blk.spec.outputs, y, strict=True))
    assert complex(out["P"], out["Q"]) == pytest.approx(s, abs=1e-10)
    assert out["psi_pp"] > 1.0 and 0 < ins["E_fd"] < 10
    # G30's T'q0 = 0 (no q-axis transient circuit): GENROU refuses it by name
    (r30,) = lc.dynamic.for_machine(*lc.case_file.units["G30"])
    with pytest.raises(ValueError, match="'T_q0_prime'"):
        genrou_machine(**machine_values_from_dyr(r30, 100.0))


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("change,name", [
    ({"x_d_double_prime": 0.35}, "'x_d_double_prime'"),      # x'' > x'_d
    ({"x_d_double_prime": 0.29, "x_d_prime": 0.3, "x_q_prime": 0.28}, "'x_d_double_prime'"),
    ({"T_d0_double_prime": 0.0}, "'T_d0_double_prime'"),
    ({"T_q0_double_prime": -0.1}, "'T_q0_double_prime'"),
    ({"x_d_prime": 2.0}, "'x_d_prime'"),                    # x'_d > x_d
    ({"x_l": 0.3}, "'x_l'"),                                 # x_l = x'_d
    ({"S_12": 0.04}, "'S_12'"),                              # 1.2 S(1.2) <= S(1.0)
    ({"H": 0.0}, "'H'"),
])
def test_genrou_bad_parameters_are_named(change, name):
    with pytest.raises(ValueError, match=name):
        genrou_machine(**{**ROUND, **change})


def test_gensal_bad_parameters_are_named():
    with pytest.raises(ValueError, match="'x_d_double_prime'"):
        gensal_machine(**{**SALIENT, "x_q": 0.15})
    with pytest.raises(TypeError, match="x_q_prime"):
        gensal_machine(**{**SALIENT, "x_q_prime": 0.4})
    with pytest.raises(ValueError, match="'machine_values_from_dyr'|model"):
        machine_values_from_dyr(type("GENCLS", (), {"params": lambda self: {}})(), 100.0)
    with pytest.raises(ValueError, match="terminal voltage"):
        gensal_initial_conditions(gensal_machine(**SALIENT).values, 0.0, 1.0)
    assert math.isfinite(gensal_initial_conditions(gensal_machine(**SALIENT).values, 1.0,
                                                   0.5)[1]["E_fd"])


# --------------------------------------------------------------------------- time domain
def _smib_torque(blk, x0, u_mech, e_fd, v_inf, x_e, t_end=1.0):
    """Machine on an infinite bus behind jx_e; T_E(t) after a step of E_fd (Radau)."""
    from scipy.integrate import solve_ivp

    outs = blk.spec.outputs
    j_id, j_te = outs.index("i_d"), outs.index("T_E")

    def current(x, v):
        y = blk.evaluate(x, [v.real, v.imag, u_mech, e_fd])[1]
        return np.array([y[j_id], y[j_id + 1]])

    def port(x):
        # the stator is affine in v: i = i0 + G v exactly, read from three evaluations; then
        # v = v_inf + j x_e i(v) is a 2x2 real linear system
        i0 = current(x, 0j)
        g = np.column_stack([current(x, 1 + 0j) - i0, current(x, 1j) - i0])
        rot = np.array([[0.0, -x_e], [x_e, 0.0]])                  # multiplication by j x_e
        vv = np.linalg.solve(np.eye(2) - rot @ g, [v_inf.real, v_inf.imag] + rot @ i0)
        return complex(vv[0], vv[1])

    def rhs(t, x):
        v = port(x)
        return blk.evaluate(x, [v.real, v.imag, u_mech, e_fd])[0]

    ts = np.linspace(0.0, t_end, 51)
    sol = solve_ivp(rhs, (0.0, t_end), x0, method="Radau", t_eval=ts, rtol=1e-9, atol=1e-11)
    assert sol.success
    te = []
    for x in sol.y.T:
        v = port(x)
        te.append(blk.evaluate(x, [v.real, v.imag, u_mech, e_fd])[1][j_te])
    return np.array(te)


def test_genrou_torque_response_tends_to_the_two_axis_one_as_t_pp_vanishes():
    """E_fd step on a machine behind x_e = 0.3: |T_E - T_E,two-axis| = O(T''), stated at 1 s.

    The subtransient circuits add fast modes (about -1/T'') and shift the slow ones by O(T''):
    the largest torque difference over the first second falls ten times with T''
    (T'' = 1e-2, 1e-3, 1e-4 s: 2.0e-4, 2.1e-5, 2.1e-6 pu).
    """
    base = {**ROUND, "S_10": 0.0, "S_12": 0.0, "R_s": 0.0}
    keep = ("H", "D", "x_d", "x_q", "x_d_prime", "x_q_prime", "T_d0_prime", "T_q0_prime", "R_s")
    t = two_axis_machine(name="t", **{k: base[k] for k in keep})
    v_t, s = 1.0 * cmath.exp(0.25j), 0.8 + 0.2j
    x_e = 0.3
    v_inf = v_t - 1j * x_e * (s / v_t).conjugate()
    st, ins = two_axis_initial_conditions(t.values, v_t, s)
    ref = _smib_torque(t, [st[n] for n in t.spec.states], ins["T_M"], 1.1 * ins["E_fd"], v_inf,
                       x_e)
    errs = []
    for tpp in (1e-2, 1e-3):
        g = genrou_machine(name="g", **{**base, "T_d0_double_prime": tpp,
                                        "T_q0_double_prime": tpp})
        sg, ig = genrou_initial_conditions(g.values, v_t, s)
        assert ig["E_fd"] == pytest.approx(ins["E_fd"], rel=1e-12)   # same steady state
        te = _smib_torque(g, [sg[n] for n in g.spec.states], ig["T_M"], 1.1 * ig["E_fd"],
                          v_inf, x_e)
        errs.append(np.max(np.abs(te - ref)))
    # measured: 2.0e-4 and 2.1e-5 pu against a torque swing of 5e-3 pu
    assert errs[1] < 0.01 * np.max(np.abs(ref - ref[0]))
    assert 8.0 < errs[0] / errs[1] < 12.0


# --------------------------------------------------------------------------- ranges
@pytest.mark.parametrize("fac,param", [
    (genrou_machine, "T_d0_prime"), (genrou_machine, "T_q0_double_prime"),
    (genrou_machine, "x_d_double_prime"), (genrou_machine, "H"),
    (gensal_machine, "T_q0_double_prime"), (gensal_machine, "x_q"),
])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_positive_parameters_reject_out_of_range_values(fac, param, bad):
    with pytest.raises(ValueError) as err:
        fac(**{param: bad})
    msg = str(err.value)
    assert repr(param) in msg and "range" in msg and repr(bad) in msg
