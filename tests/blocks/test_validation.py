"""Every factory rejects invalid parameters with a message naming name, value and range."""

import math

import numpy as np
import pytest

from blocks.converter import inner_current_loop
from blocks.estimators import cf_filter, cf_pll, rho_pll, srf_pll
from blocks.eta import eta_control
from blocks.filters import lag, pi_controller, washout
from blocks.limiter import circle_limiter
from blocks.outer import frequency_droop, voltage_pi
from blocks.regfm import regfm_a1
from blocks.signals import complex_sum, pade_delay, rotation
from etadesign.ibr import IBRConfig
from etadesign.plants import thevenin_plant
from etadesign.scenario import LoadStep, Scenario

# (factory, a positive-only parameter)
POSITIVE = [
    (lag, "T"), (washout, "T"), (inner_current_loop, "T_d"), (inner_current_loop, "T_q"),
    (frequency_droop, "R"), (frequency_droop, "T_f"), (circle_limiter, "i_max"),
    (cf_filter, "T_m"), (srf_pll, "Kp_w"), (rho_pll, "Ki_r"), (cf_pll, "Kp_r"),
    (eta_control, "T_wo"), (regfm_a1, "T_omega"), (regfm_a1, "m_p"), (voltage_pi, "v_ref"),
    (thevenin_plant, "X_t"), (thevenin_plant, "H"), (thevenin_plant, "R_g"),
]
ALL = [lag, washout, pi_controller, inner_current_loop, frequency_droop, voltage_pi,
       circle_limiter, cf_filter, srf_pll, rho_pll, cf_pll, eta_control, regfm_a1]


@pytest.mark.parametrize("factory,param", POSITIVE)
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_rejects_out_of_range(factory, param, bad):
    with pytest.raises(ValueError) as err:
        factory(**{param: bad})
    msg = str(err.value)
    assert repr(param) in msg and "range" in msg and repr(bad) in msg


@pytest.mark.parametrize("factory,param", POSITIVE)
@pytest.mark.parametrize("bad", ["1.0", None, True, [1.0]])
def test_rejects_wrong_type(factory, param, bad):
    with pytest.raises(TypeError) as err:
        factory(**{param: bad})
    assert repr(param) in str(err.value)


@pytest.mark.parametrize("factory", ALL + [thevenin_plant])
def test_rejects_unknown_parameter(factory):
    with pytest.raises(TypeError, match="unknown parameter"):
        factory(not_a_parameter=1.0)


def test_complex_admittance_validated():
    with pytest.raises(ValueError, match="'Y'.*nonzero"):
        eta_control(Y=0j)
    with pytest.raises(ValueError, match="'Y'.*not finite"):
        eta_control(Y=complex(math.nan, 1.0))
    with pytest.raises(TypeError, match="'K_eta'.*complex"):
        eta_control(K_eta=1 + 1j)


@pytest.mark.parametrize("kwargs,exc,text", [
    ({"n_branches": 0}, ValueError, "n_branches"),
    ({"n_branches": 1.5}, TypeError, "n_branches"),
    ({"target": 2}, ValueError, "target"),
    ({"admittance": "guessed"}, ValueError, "admittance"),
])
def test_eta_structural_options_validated(kwargs, exc, text):
    with pytest.raises(exc, match=text):
        eta_control(**kwargs)


def test_other_options_validated():
    with pytest.raises(ValueError, match="backcalc"):
        circle_limiter(backcalc="both")
    with pytest.raises(ValueError, match="direction"):
        rotation(direction="sideways")
    with pytest.raises(ValueError, match="n_terms"):
        complex_sum(n_terms=0)
    with pytest.raises(ValueError, match="'tau'"):
        pade_delay(tau=-0.05)
    with pytest.raises(ValueError, match="order"):
        pade_delay(tau=0.05, order=0)
    with pytest.raises(ValueError, match="frame"):
        thevenin_plant(frame="rotating")
    with pytest.raises(ValueError, match="control"):
        IBRConfig(control="droopy")
    with pytest.raises(ValueError, match="'delay'"):
        IBRConfig(delay=-0.01)
    with pytest.raises(ValueError, match="'t'"):
        LoadStep(t=-1.0, dP=0.5)
    with pytest.raises(ValueError, match="'dP'"):
        LoadStep(t=1.0, dP=math.nan)
    with pytest.raises(ValueError, match="t_final"):
        Scenario(events=(LoadStep(t=1.0, dP=0.5),), t_final=0.5)


def test_positional_parameters_refused():
    with pytest.raises(TypeError, match="keyword"):
        lag(1.0)


# --------------------------------------------------------------------------- cross-parameter rules
@pytest.mark.parametrize("make,kwargs,text", [
    ("two_axis", {"x_d": 0.1, "x_d_prime": 0.2}, "'x_d_prime' = 0.2 exceeds 'x_d' = 0.1"),
    ("two_axis", {"x_q": 0.1, "x_q_prime": 0.2}, "'x_q_prime' = 0.2 exceeds 'x_q' = 0.1"),
    ("pi", {"y_min": 1.0, "y_max": -1.0}, "'y_min' = 1.0 exceeds 'y_max' = -1.0"),
    ("tgov1", {"V_min": 1.0, "V_max": 0.5}, "'V_min' = 1.0 exceeds 'V_max' = 0.5"),
    ("exciter", {"V_R_min": 2.0, "V_R_max": 1.0}, "'V_R_min' = 2.0 exceeds 'V_R_max' = 1.0"),
    ("agc", {"alpha_1": 0.7, "alpha_2": 0.7}, r"sum to 1\.4.*summing to 1"),
    ("agc", {"alpha_1": 0.2, "alpha_2": 0.2}, r"sum to 0\.4"),
])
def test_cross_parameter_rules(make, kwargs, text):
    from blocks.exciters import ieee_t1_exciter
    from blocks.governors import agc, tgov1
    from blocks.machines import two_axis_machine
    factories = {"two_axis": two_axis_machine, "pi": pi_controller, "tgov1": tgov1,
                 "exciter": ieee_t1_exciter, "agc": agc}
    with pytest.raises(ValueError, match=text):
        factories[make](**kwargs)


def test_cross_parameter_rules_accept_the_boundary_and_apply_to_set_parameters():
    from blocks.governors import agc
    from blocks.machines import two_axis_machine
    m = two_axis_machine(x_q=0.0969, x_q_prime=0.0969)     # G1 of the 9-bus: x_q = x'_q
    assert m.values["x_q_prime"] == m.values["x_q"]
    assert agc(n_units=3).values["alpha_3"] == pytest.approx(1 / 3)
    a = agc(alpha_1=0.25, alpha_2=0.75)
    with pytest.raises(ValueError, match="sum to"):
        a.set_parameters(alpha_1=0.5)
    assert a.values["alpha_1"] == 0.25                     # unchanged after the refusal


# --------------------------------------------------------------------------- exciter initialisation
def _round_trip(k_e, e_fd, v_t=1.025):
    from blocks.exciters import ieee_t1_exciter, ieee_t1_setpoint
    full = ieee_t1_exciter.spec().resolve({"K_E": k_e})
    exc = ieee_t1_exciter(K_E=k_e, V_ref=ieee_t1_setpoint(e_fd, v_t, full))
    x = exc.initial_state([v_t])
    return x, exc


@pytest.mark.parametrize("k_e,e_fd", [
    (1.0, 1.08), (0.0, 2.5), (-0.0039, 1.08), (-0.01, 1.79), (-0.2, 2.5), (-0.9, 2.5),
    (1e6, 1.79), (1.0, -0.5),
])
def test_exciter_initialisation_recovers_the_field_voltage(k_e, e_fd):
    """Inside the accepted range the steady state is the operating E_fd, to 1e-12.

    K_E = -0.0039 (and any K_E with K_E + A_sat near 0) overflowed exp in the Newton start,
    and K_E = 0 at E_fd = 2.5 returned E_fd = 58 silently: both are now exact.
    """
    x, exc = _round_trip(k_e, e_fd)
    assert x[0] == pytest.approx(e_fd, abs=1e-12)
    # at rest: dV_R/dt cancels terms of size V_R, hence the residual relative to V_R
    assert np.max(np.abs(exc.evaluate(x, [1.025])[0])) < 1e-9 * max(1.0, abs(x[2]))


@pytest.mark.parametrize("k_e,e_fd", [(-0.2, 1.08), (-1.0, 1.79), (-0.01, -0.5)])
def test_exciter_k_e_below_the_bound_is_named(k_e, e_fd):
    from blocks.exciters import k_e_lower_bound
    bound = k_e_lower_bound({"A_sat": 0.0039, "B_sat": 1.555}, e_fd)
    # the bound: the slope K_E + S_E(E_fd)(1 + B E_fd) of the field characteristic vanishes
    s_e = 0.0039 * math.exp(1.555 * e_fd)
    assert bound == pytest.approx(-s_e * (1 + 1.555 * e_fd), rel=1e-14)
    with pytest.raises(ValueError) as err:
        _round_trip(k_e, e_fd)
    msg = str(err.value)
    assert "'K_E'" in msg and repr(k_e) in msg and f"({bound:.6g}, inf)" in msg


# --------------------------------------------------------------------------- IBRConfig
@pytest.mark.parametrize("kwargs,exc,text", [
    ({"delay": True}, TypeError, "'delay' = True"),
    ({"delay": "0.05"}, TypeError, "'delay'"),
    ({"delay": math.inf}, ValueError, "'delay'.*range"),
    ({"delay_order": 0}, ValueError, "delay_order"),
    ({"delay_order": 2.5}, TypeError, "delay_order"),
    ({"droop": 5}, TypeError, "'droop' = 5 has type int; expected a mapping"),
    ({"limiter": [("i_max", 2.0)]}, TypeError, "'limiter'"),
    ({"eta": {1: 2.0}}, TypeError, "'eta'"),
])
def test_ibr_config_types(kwargs, exc, text):
    with pytest.raises(exc, match=text):
        IBRConfig(**kwargs)


def test_ibr_config_accepts_numpy_reals():
    assert IBRConfig(delay=np.float32(0.05)).delay == pytest.approx(0.05, rel=1e-7)
    assert IBRConfig(delay=np.int64(0)).delay == 0.0


def test_current_limit_below_the_operating_current_is_named():
    from etadesign.ibr import build_closed_loop
    plant = thevenin_plant()
    i_op = abs(plant.operating_point.i)
    assert 1.5 < i_op < 1.7
    with pytest.raises(ValueError) as err:
        build_closed_loop(plant, IBRConfig(control="standard", limiter={"i_max": 1.0}))
    msg = str(err.value)
    assert "'i_max' = 1.0" in msg and f"{i_op:.6g}" in msg
    with pytest.raises(ValueError, match="'I_max'"):
        build_closed_loop(thevenin_plant(source="voltage", I_max=1.0),
                          IBRConfig(control="regfm_a1"))


def test_build_closed_loop_refuses_a_config_of_another_type():
    from etadesign.ibr import build_closed_loop
    with pytest.raises(TypeError, match="'config'.*IBRConfig"):
        build_closed_loop(thevenin_plant(), {"control": "eta"})
