"""SRF-PLL and rho loop against analytical behaviour; cf_filter against the exact CF."""

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from blocks.estimators import cf_filter, cf_pll, rho_pll, srf_pll
from blocks.outer import OMEGA_O


def _drive(sys, t, v, x0):
    """Integrate the block with the exact input v(t) (complex), not a sampled one.

    (python-control interpolates sampled inputs linearly; the 250 1/s loop of
    the rho estimator would see the interpolation kinks.)
    """
    def f(tt, x):
        vv = v(tt)
        return sys._rhs(tt, x, np.array([vv.real, vv.imag]))

    sol = solve_ivp(f, (t[0], t[-1]), x0, method="LSODA", t_eval=t, rtol=1e-11, atol=1e-13)
    assert sol.success
    y = np.array([sys._out(tt, sol.y[:, i], np.array([v(tt).real, v(tt).imag]))
                  for i, tt in enumerate(sol.t)]).T
    return dict(zip(sys.output_labels, y, strict=True))


def test_srf_pll_zero_steady_state_error_to_frequency_step():
    pll = srf_pll()
    dw = 2 * np.pi * 0.5                      # +0.5 Hz step at t = 0
    t = np.linspace(0, 8, 4001)
    y = _drive(pll, t, lambda tt: np.exp(1j * dw * tt), [0.0, 0.0])
    assert y["omega"][-1] - OMEGA_O == pytest.approx(dw, rel=1e-6)
    # phase error vanishes too (type-2 loop)
    assert np.sin(dw * t[-1] - y["theta"][-1]) == pytest.approx(0.0, abs=1e-6)


def test_srf_pll_linearisation_equals_closed_loop_transfer_function():
    pll = srf_pll(Kp_w=0.05, Ki_w=0.1)
    # input: phase of v = (cos a, sin a) around a = 0;  d v_q / d a = 1
    lin = ct.linearize(pll, [0.0, 0.0], [1.0, 0.0])
    w = np.logspace(-1, 2, 7)
    s = 1j * w
    H = OMEGA_O * (0.05 * s + 0.1) / (s**2 + OMEGA_O * 0.05 * s + OMEGA_O * 0.1)
    # output 'omega' responds to the phase a as s * H (frequency = d a / dt)
    G = lin(s)[0, 1, :]
    np.testing.assert_allclose(G, s * H, rtol=1e-5)


def test_rho_loop_tracks_exponential_magnitude():
    rho = -0.8
    t = np.linspace(0, 14, 7001)        # slow pole -2.02 1/s: e^{-28} left of the transient
    y = _drive(rho_pll(), t, lambda tt: np.exp(rho * tt) + 0j, [0.0, 0.0])
    assert y["rho"][-1] == pytest.approx(rho, rel=1e-6)


def test_cf_filter_on_exponential_equals_its_transfer_function():
    """v = e^{lam t}, lam = rho + j dw: after the transient the estimate is lam/(1 + lam T_m).

    (The filtered derivative of an exponential is exact up to the filter's
    own frequency response; it tends to the exact CF as lam T_m -> 0.)
    """
    rho, dw, T_m = 0.3, 2.0, 1e-3
    lam = rho + 1j * dw
    t = np.linspace(0, 0.06, 2001)           # 60 time constants
    y = _drive(cf_filter(T_m=T_m), t, lambda tt: np.exp(lam * tt), [1.0, 0.0])
    est = lam / (1 + lam * T_m)
    assert y["rho"][-1] == pytest.approx(est.real, rel=1e-6)
    assert y["omega"][-1] - OMEGA_O == pytest.approx(est.imag, rel=1e-6)


def test_cf_pll_same_ports_as_cf_filter():
    assert cf_pll().input_labels == cf_filter().input_labels
    assert cf_pll().output_labels == cf_filter().output_labels


@pytest.mark.parametrize("make", [cf_filter, cf_pll, srf_pll, rho_pll])
def test_estimators_finite_at_zero_voltage(make):
    """python-control's first sweeps feed zeros: outputs must stay finite."""
    blk = make()
    dx, y = blk.evaluate(np.zeros(blk.nstates), [0.0, 0.0])
    assert np.all(np.isfinite(dx)) and np.all(np.isfinite(y))
