"""Lag, wash-out and PI against their closed forms."""

import control as ct
import numpy as np
import pytest

from blocks.filters import lag, pi_controller, washout


def _step(sys, t, u=1.0, x0=None):
    U = np.full((1, t.size), u)
    x0 = np.zeros(sys.nstates) if x0 is None else x0
    r = ct.input_output_response(sys, t, U, x0, solve_ivp_method="LSODA",
                                 solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
    return r.outputs


@pytest.mark.parametrize("T,K", [(0.5, 1.0), (2.0, -3.0), (1e-3, 0.7)])
def test_lag_step_response_closed_form(T, K):
    t = np.linspace(0, 5 * T, 200)
    y = _step(lag(T=T, K=K), t)
    np.testing.assert_allclose(y, K * (1 - np.exp(-t / T)), atol=1e-8)


@pytest.mark.parametrize("T,K", [(0.5, 1.0), (50.0, 2.0)])
def test_washout_step_response_closed_form(T, K):
    t = np.linspace(0, 3 * T, 200)
    y = _step(washout(T=T, K=K), t)
    np.testing.assert_allclose(y, K * np.exp(-t / T), atol=1e-8)


def test_washout_transfer_function():
    sys = ct.linearize(washout(T=2.0), [0.0], [0.0])
    w = np.logspace(-2, 2, 9)
    expected = 2.0 * 1j * w / (1 + 2.0 * 1j * w)
    np.testing.assert_allclose(sys(1j * w).ravel(), expected, rtol=1e-6)


def test_pi_back_calculation_stops_windup():
    """Under a saturated output the integrator settles only with back-calculation."""
    t = np.linspace(0, 20, 400)
    no_aw = pi_controller(Kp=1.0, Ki=2.0, Kaw=0.0, y_max=1.0)
    with_aw = pi_controller(Kp=1.0, Ki=2.0, Kaw=10.0, y_max=1.0)
    U = np.full((1, t.size), 0.5)
    kw = {"solve_ivp_method": "LSODA", "solve_ivp_kwargs": {"rtol": 1e-10, "atol": 1e-12}}
    r0 = ct.input_output_response(no_aw, t, U, [0.0], return_x=True, **kw)
    r1 = ct.input_output_response(with_aw, t, U, [0.0], return_x=True, **kw)
    # without anti-windup the state grows as Ki e t
    np.testing.assert_allclose(r0.states[0, -1], 2.0 * 0.5 * 20, rtol=1e-6)
    # with it the state settles where Ki e = Kaw (ybar - y):  xi = y_max - Kp e + Ki e / Kaw
    assert r1.states[0, -1] == pytest.approx(1.0 - 0.5 + 2.0 * 0.5 / 10.0, rel=1e-6)
    assert np.all(r1.outputs <= 1.0 + 1e-12)


def test_pi_unsaturated_is_linear_pi():
    sys = ct.linearize(pi_controller(Kp=3.0, Ki=4.0), [0.0], [0.0])
    w = np.array([0.1, 1.0, 10.0])
    np.testing.assert_allclose(sys(1j * w).ravel(), 3.0 + 4.0 / (1j * w), rtol=1e-6)
