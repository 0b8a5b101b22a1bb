"""DYR records to blocks: a machine with its exciter and governor at rest at a power flow."""

import numpy as np
import pytest

from blocks.dyr import DYR_BLOCKS, block_from_dyr
from blocks.exciters import ieeex1_setpoint, sexs_setpoint
from blocks.genrou import genrou_initial_conditions, gensal_initial_conditions
from blocks.governors import ieeeg1_setpoint
from etadesign.network.io_dyr import DYR_MODELS, RECORD_TYPES

PARAMS = {
    "GENSAL": dict(tpdo=5.0, tppdo=0.05, tppqo=0.1, h=3.5, d=0.0, xd=1.0, xq=0.6, xpd=0.3,
                   xppd=0.2, xl=0.12, s10=0.1, s12=0.45),
    "IEEEX1": dict(tr=0.02, ka=50.0, ta=0.06, tb=1.5, tc=0.5, vrmax=8.0, vrmin=-8.0, ke=-0.05,
                   te=0.46, kf=0.06, tf1=1.0, switch=0.0, e1=2.8, se_e1=0.04, e2=3.73,
                   se_e2=0.33),
    "IEEET1": dict(tr=0.0, ka=40.0, ta=0.05, vrmax=9.0, vrmin=-9.0, ke=1.0, te=0.5, kf=0.05,
                   tf=1.0, switch=0.0, e1=2.5, se_e1=0.05, e2=3.4, se_e2=0.3),
    "SEXS": dict(ta_tb=0.1, tb=10.0, k=100.0, te=0.1, emin=0.0, emax=5.0),
    "IEEEG1": dict(jbus=0, m=0, k=20.0, t1=0.0, t2=0.0, t3=0.1, uo=0.1, uc=-0.2, pmax=1.0,
                   pmin=0.0, t4=0.3, k1=0.3, k2=0.0, t5=7.0, k3=0.4, k4=0.0, t6=0.6, k5=0.3,
                   k6=0.0, t7=0.0, k7=0.0, k8=0.0),
}


def _rec(model, **kw):
    return RECORD_TYPES[model](bus=34, id="1", path="x", line=1, **{**PARAMS[model], **kw})


def test_every_block_model_is_a_model_of_the_reader():
    assert set(DYR_BLOCKS) <= set(DYR_MODELS)
    with pytest.raises(ValueError, match="'GENCLS'"):
        block_from_dyr(RECORD_TYPES["GENCLS"](bus=1, id="1", path="x", line=1, h=3.0, d=0.0),
                       100.0)


@pytest.mark.parametrize("exc", ["IEEEX1", "IEEET1", "SEXS"])
def test_ieee39_machine_with_exciter_and_governor_at_rest(exc):
    """G34 of ieee39 (GENROU, DYR) with an exciter and IEEEG1 on a 600 MVA base, at the flow."""
    from etadesign.cases import load_case
    from etadesign.network import solve_power_flow

    lc = load_case("ieee39")
    pf = solve_power_flow(lc.case)
    (gen,) = lc.dynamic.for_machine(34, "1")
    fm, vm = block_from_dyr(gen, lc.case_file.mbase_mva["G34"], lc.case.base_mva)
    mach = fm(name="G34", **vm)
    v = complex(pf.v[pf.bus_index[34]])
    st, ins = genrou_initial_conditions(mach.values, v, complex(pf.gen_p["G34"],
                                                                pf.gen_q["G34"]))
    fe, ve = block_from_dyr(_rec(exc), 100.0)
    opts = {k: ve.pop(k) for k in ("transducer", "lead_lag") if k in ve}
    setpoint = sexs_setpoint if exc == "SEXS" else ieeex1_setpoint
    v_ref = setpoint(ins["E_fd"], abs(v), fe.spec(**opts).resolve(ve))
    ex = fe(name="exc", **opts, **ve, V_ref=v_ref)
    fg, vg = block_from_dyr(_rec("IEEEG1"), 600.0, lc.case.base_mva)
    gov = fg(name="gov", **vg)
    p_ref = ieeeg1_setpoint(ins["T_M"], gov.values)
    xe = ex.initial_state([abs(v)])
    xg = gov.initial_state([1.0, p_ref])
    _, ye = ex.evaluate(xe, [abs(v)])
    _, yg = gov.evaluate(xg, [1.0, p_ref])
    assert ye[0] == pytest.approx(ins["E_fd"], rel=1e-12)
    assert yg[0] == pytest.approx(ins["T_M"], rel=1e-12)
    dxm, _ = mach.evaluate([st[n] for n in mach.spec.states],
                           [v.real, v.imag, yg[0], ye[0]])
    dx = np.concatenate([dxm, ex.evaluate(xe, [abs(v)])[0], gov.evaluate(xg, [1.0, p_ref])[0]])
    assert np.max(np.abs(dx)) < 1e-10


def test_gensal_record_initialises():
    fm, vm = block_from_dyr(_rec("GENSAL"), 200.0)
    assert vm["x_d"] == pytest.approx(0.5) and vm["H"] == pytest.approx(7.0)
    m = fm(**vm)
    st, ins = gensal_initial_conditions(m.values, 1.02, 1.5 + 0.4j)
    dx, _ = m.evaluate([st[n] for n in m.spec.states], [ins[n] for n in m.spec.inputs])
    assert np.max(np.abs(dx)) < 1e-10
