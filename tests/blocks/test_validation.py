"""Every factory rejects invalid parameters with a message naming name, value and range."""

import math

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
