"""IEEEX1 and SEXS exciters: steady states against their closed forms, structure, data, errors."""

import numpy as np
import pytest
from scipy.optimize import brentq

from blocks.exciters import (
    ieee_t1_exciter,
    ieeex1_exciter,
    ieeex1_field_voltage,
    ieeex1_setpoint,
    ieeex1_values,
    sexs_exciter,
    sexs_setpoint,
    sexs_values,
)
from blocks.saturation import saturation_coefficients
from etadesign.network.io_dyr import RECORD_TYPES

X1 = dict(T_R=0.02, K_A=50.0, T_A=0.06, T_B=1.5, T_C=0.5, V_R_max=8.0, V_R_min=-8.0, K_E=-0.05,
          T_E=0.46, K_F=0.06, T_F=1.0, E_1=2.8, S_E1=0.04, E_2=3.73, S_E2=0.33)


@pytest.fixture(scope="module")
def x1():
    return ieeex1_exciter(name="x", **X1)


def _closed_form_e_fd(v_r, p, lo=1e-6):
    """Root of K_E E + B (E - A)^2 [E > A] = V_R in (lo, 50) with PSS/E's (A, B)."""
    a, b = saturation_coefficients(p["E_1"], p["S_E1"], p["E_2"], p["S_E2"])

    def g(e):
        return p["K_E"] * e + (b * (e - a) ** 2 if e > a else 0.0) - v_r

    return brentq(g, lo, 50.0, xtol=1e-15, rtol=1e-15)


@pytest.mark.parametrize("v_t,v_ref", [(1.0, 1.04), (1.03, 1.09), (0.98, 1.02)])
def test_ieeex1_steady_state_field_voltage_is_its_closed_form(x1, v_t, v_ref):
    x1.set_parameters(V_ref=v_ref)
    xs = x1.initial_state([v_t])
    v_r = X1["K_A"] * (v_ref - v_t)
    assert xs[0] == pytest.approx(_closed_form_e_fd(v_r, X1), rel=1e-12)
    assert xs[x1.spec.states.index("V_R")] == pytest.approx(v_r, rel=1e-14)
    dx, y = x1.evaluate(xs, [v_t])
    assert np.max(np.abs(dx)) < 1e-10
    assert y[0] == xs[0]


@pytest.mark.parametrize("e_fd", [2.5, 3.0, 3.5])
def test_ieeex1_setpoint_inverts_the_steady_state(x1, e_fd):
    vref = ieeex1_setpoint(e_fd, 1.01, x1.values)
    assert ieeex1_field_voltage(X1["K_A"] * (vref - 1.01), x1.values) == pytest.approx(e_fd,
                                                                                     rel=1e-12)


def test_ieeex1_self_excited_field_below_its_knee_is_refused(x1):
    """K_E < 0 and no saturation at E_fd = 0.8: the field loop is unstable there."""
    with pytest.raises(ValueError, match="'K_E'"):
        ieeex1_setpoint(0.8, 1.0, x1.values)
    # the steady state for a small V_R is the root on the rising, saturated branch
    knee = saturation_coefficients(2.8, 0.04, 3.73, 0.33)[0]
    e = ieeex1_field_voltage(-0.04, x1.values)
    assert e > knee
    assert e == pytest.approx(_closed_form_e_fd(-0.04, X1, lo=knee + 0.2), rel=1e-12)


def test_ieeex1_without_transducer_lead_lag_and_saturation_is_ieee_t1():
    """The field and rate-feedback equations are shared; the rest reduces to IEEE-T1's."""
    common = dict(K_A=30.0, T_A=0.1, K_E=1.0, T_E=0.4, K_F=0.05, T_F=0.8, V_ref=1.05)
    a = ieeex1_exciter(transducer=False, lead_lag=False, T_R=0.0, T_B=0.0, T_C=0.0, **common)
    b = ieee_t1_exciter(A_sat=0.0, **common)
    assert a.spec.states == b.spec.states
    rng = np.random.default_rng(11)
    for _ in range(5):
        xs, u = rng.uniform(-2, 3, 3), [rng.uniform(0.9, 1.1)]
        assert np.allclose(a.evaluate(xs, u)[0], b.evaluate(xs, u)[0], rtol=1e-14, atol=1e-14)


def test_ieeex1_structure_and_errors():
    with pytest.raises(ValueError, match="'T_R'"):
        ieeex1_exciter(T_R=0.0)
    with pytest.raises(ValueError, match=r"\['T_B', 'T_C'\]"):
        ieeex1_exciter(lead_lag=False, T_B=0.0, T_C=1.0)
    with pytest.raises(ValueError, match="'S_E2'"):
        ieeex1_exciter(E_1=2.0, S_E1=0.3, E_2=3.0, S_E2=0.1)
    with pytest.raises(ValueError, match="'V_R_max'"):
        ieeex1_setpoint(3.5, 1.0, {**ieeex1_exciter().values, **X1, "V_R_max": 0.5})
    with pytest.raises(ValueError, match="'V_R_min'.*exceeds"):
        ieeex1_exciter(V_R_min=2.0, V_R_max=1.0)
    assert "V_m" not in ieeex1_exciter(transducer=False, T_R=0.0).spec.states


def test_ieeex1_dyr_record_maps_to_the_block():
    rec = RECORD_TYPES["IEEEX1"](bus=1, id="1", path="x", line=3, tr=0.0, ka=50.0, ta=0.06,
                                 tb=0.0, tc=0.0, vrmax=1.0, vrmin=-1.0, ke=-0.0465, te=0.44,
                                 kf=0.08, tf1=1.0, switch=0.0, e1=3.1, se_e1=0.33, e2=2.3,
                                 se_e2=0.1)
    vals = ieeex1_values(rec)
    assert vals["transducer"] is False and vals["lead_lag"] is False
    with pytest.raises(ValueError, match="'E_1'"):        # the record lists E1 > E2
        ieeex1_exciter(**vals)
    ok = ieeex1_exciter(**{**vals, "E_1": 2.3, "S_E1": 0.1, "E_2": 3.1, "S_E2": 0.33})
    assert ok.spec.states == ("E_fd", "R_f", "V_R")
    bad = RECORD_TYPES["IEEEX1"](**{**{f: getattr(rec, f) for f in
                                       ("bus", "id", "path", "line")}, **rec.params(),
                                    "switch": 1.0})
    with pytest.raises(ValueError, match="'switch'"):
        ieeex1_values(bad)


@pytest.mark.parametrize("v_t,v_ref", [(1.0, 1.02), (1.04, 1.06)])
def test_sexs_steady_state_is_k_times_the_error(v_t, v_ref):
    s = sexs_exciter(name="s", T_A_T_B=0.1, T_B=10.0, K=100.0, T_E=0.05, V_ref=v_ref)
    xs = s.initial_state([v_t])
    assert xs[0] == pytest.approx(100.0 * (v_ref - v_t), rel=1e-12)
    assert np.max(np.abs(s.evaluate(xs, [v_t])[0])) < 1e-10
    assert sexs_setpoint(xs[0], v_t, s.values) == pytest.approx(v_ref, rel=1e-14)


def test_sexs_limits_and_data():
    rec = RECORD_TYPES["SEXS"](bus=1, id="1", path="x", line=1, ta_tb=0.1, tb=10.0, k=100.0,
                               te=0.1, emin=0.0, emax=3.0)
    s = sexs_exciter(**sexs_values(rec))
    with pytest.raises(ValueError, match="'E_max'"):
        sexs_setpoint(3.5, 1.0, s.values)
    with pytest.raises(ValueError, match="'T_E'"):
        sexs_exciter(T_E=0.0)
    # at the upper limit a rising rate is held (non-windup)
    s.set_parameters(V_ref=1.5)
    dx, _ = s.evaluate([3.0, 0.5], [1.0])
    assert dx[0] == 0.0
