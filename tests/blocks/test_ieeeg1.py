"""IEEEG1 steam turbine-governor and the TGOV1 DYR map: steady state, droop, limits, bases."""

import numpy as np
import pytest

from blocks.governors import ieeeg1, ieeeg1_setpoint, ieeeg1_values, tgov1, tgov1_values_from_dyr
from etadesign.network.io_dyr import RECORD_TYPES

G1 = dict(K=20.0, T_1=0.2, T_2=0.05, T_3=0.1, U_o=0.5, U_c=-0.5, P_max=1.0, P_min=0.0,
          T_4=0.3, T_5=7.0, T_6=0.6, T_7=0.4, K_1=0.2, K_2=0.1, K_3=0.3, K_4=0.05, K_5=0.25,
          K_6=0.0, K_7=0.1, K_8=0.0)


def _record(**kw):
    base = dict(jbus=0, m=0, k=20.0, t1=0.0, t2=0.0, t3=0.1, uo=0.1, uc=-0.2, pmax=1.0,
                pmin=0.0, t4=0.3, k1=0.3, k2=0.0, t5=7.0, k3=0.4, k4=0.0, t6=0.6, k5=0.3,
                k6=0.0, t7=0.0, k7=0.0, k8=0.0)
    return RECORD_TYPES["IEEEG1"](bus=5, id="1", path="x", line=2, **{**base, **kw})


@pytest.fixture(scope="module")
def gov():
    return ieeeg1(name="g", **G1)


@pytest.mark.parametrize("p_m", [0.2, 0.55, 0.9])
def test_steady_state_power_equals_the_reference(gov, p_m):
    p_ref = ieeeg1_setpoint(p_m, gov.values)
    assert p_ref == pytest.approx(p_m, rel=1e-14)      # the fractions K_1..K_8 sum to 1
    xs = gov.initial_state([1.0, p_ref])
    dx, y = gov.evaluate(xs, [1.0, p_ref])
    assert np.max(np.abs(dx)) < 1e-10
    assert y[0] == pytest.approx(p_ref, rel=1e-14)


@pytest.mark.parametrize("dw", [-0.004, 0.002, 0.01])
def test_steady_state_droop_is_one_over_r(gov, dw):
    """At rest at speed 1 + dw, P_m = P_ref - K dw: dP_m/d omega = -K = -1/R."""
    p_ref = 0.5
    xs = gov.initial_state([1.0 + dw, p_ref])
    dx, y = gov.evaluate(xs, [1.0 + dw, p_ref])
    assert np.max(np.abs(dx)) < 1e-10
    assert (y[0] - p_ref) / dw == pytest.approx(-G1["K"], rel=1e-12)


def test_valve_rate_and_position_limits(gov):
    xs = gov.initial_state([1.0, 0.5])
    j = gov.spec.states.index("GV")
    # a large reference step: the valve opens at U_o, closes at U_c
    assert gov.evaluate(xs, [1.0, 0.9])[0][j] == pytest.approx(G1["U_o"])
    assert gov.evaluate(xs, [1.0, 0.1])[0][j] == pytest.approx(G1["U_c"])
    # at P_max a rising valve is held (non-windup)
    xs2 = xs.copy()
    xs2[j] = G1["P_max"]
    assert gov.evaluate(xs2, [1.0, 1.5])[0][j] == 0.0
    assert gov.evaluate(xs2, [1.0, 0.5])[0][j] < 0.0
    with pytest.raises(ValueError, match="'P_max'"):
        ieeeg1_setpoint(1.2, gov.values)


def test_dyr_record_on_the_machine_base_maps_to_the_system_base():
    vals = ieeeg1_values(_record(), mbase_mva=250.0, sbase_mva=100.0)
    assert vals["lead_lag"] is False and vals["stages"] == (True, True, True, False)
    assert vals["K"] == pytest.approx(50.0)          # 1/R_sys = (1/R) S_mbase/S_sbase
    assert vals["P_max"] == pytest.approx(2.5) and vals["U_c"] == pytest.approx(-0.5)
    g = ieeeg1(**vals)
    assert g.spec.states == ("GV", "x_4", "x_5", "x_6")
    p_ref = ieeeg1_setpoint(2.0, g.values)
    xs = g.initial_state([1.0, p_ref])
    assert g.evaluate(xs, [1.0, p_ref])[1][0] == pytest.approx(2.0, rel=1e-14)
    with pytest.raises(ValueError, match="'jbus'"):
        ieeeg1_values(_record(jbus=7), 100.0)


@pytest.mark.parametrize("change,name", [
    ({"U_c": 0.1}, "'U_c'"), ({"T_3": 0.0}, "'T_3'"), ({"T_1": 0.0}, "'T_1'"),
    ({"P_min": 2.0}, "'P_min'"), ({"stages": (True, True, True, False)}, "'T_7'"),
    ({"K": -1.0}, "'K'"),
])
def test_bad_parameters_are_named(change, name):
    with pytest.raises(ValueError, match=name):
        ieeeg1(**{**G1, **change})


def test_tgov1_dyr_mapping_in_pss_e_order():
    rec = RECORD_TYPES["TGOV1"](bus=1, id="1", path="x", line=1, r=0.05, t1=0.5, vmax=1.0,
                                vmin=0.0, t2=3.0, t3=10.0, dt=0.1)
    vals = tgov1_values_from_dyr(rec, mbase_mva=200.0)
    assert vals == pytest.approx({"R": 0.025, "T_1": 0.5, "T_2": 3.0, "T_3": 10.0,
                                  "V_max": 2.0, "V_min": 0.0, "D_t": 0.2})
    g = tgov1(**vals)
    xs = g.initial_state([1.01, 1.0])
    # droop on the system base: 1/R_sys = 40 pu power per pu speed
    assert g.evaluate(xs, [1.01, 1.0])[1][0] == pytest.approx(1.0 - 0.01 / 0.025 - 0.2 * 0.01)
