"""The synchronising frame PLL: linearised poles against s^2 + w_b K_p V s + w_b K_i V = 0,
lock (the controller-frame voltage on its d axis) and zero phase error to a frequency step."""

import cmath
import math

import control as ct
import numpy as np
import pytest
import sympy as sp

from blocks.outer import OMEGA_O
from blocks.pll import frame_pll


def _poles(blk, v):
    x0 = blk.initial_state([v.real, v.imag])
    tr = blk.trace
    at = dict(zip(tr.x, x0, strict=True)) | {tr.u[0]: v.real, tr.u[1]: v.imag}
    A = np.array(sp.Matrix(tr.f).jacobian(tr.x).xreplace(at), dtype=float)
    return np.sort_complex(np.linalg.eigvals(A)), x0


@pytest.mark.parametrize("omega_b", [OMEGA_O, 1.0])
@pytest.mark.parametrize("V", [1.0, 0.6, 1.1])
@pytest.mark.parametrize("normalised", [False, True])
def test_linearised_poles_are_the_closed_form(omega_b, V, normalised):
    blk = frame_pll(omega_b=omega_b, normalised=normalised)       # the paper's 0.2, 1
    v = V * cmath.exp(0.7j)
    lam, _ = _poles(blk, v)
    g = 1.0 if normalised else V
    expected = np.sort_complex(np.roots([1.0, omega_b * 0.2 * g, omega_b * 1.0 * g]))
    np.testing.assert_allclose(lam, expected, rtol=1e-12)


def test_default_poles_at_unit_voltage():
    lam, _ = _poles(frame_pll(), 1.0 + 0j)
    np.testing.assert_allclose(np.sort(lam.real), [-70.01, -5.385], rtol=2e-3)
    np.testing.assert_allclose(lam.imag, 0.0, atol=1e-12)


def test_locked_frame_is_the_voltage_angle():
    blk = frame_pll()
    v = 1.02 * cmath.exp(-2.5j)
    x0 = blk.initial_state([v.real, v.imag])
    dx, y = blk.evaluate(x0, [v.real, v.imag])
    out = dict(zip(blk.output_labels, y, strict=True))
    assert np.max(np.abs(dx)) < 1e-12        # omega_b K_p times rounding of v_c_q
    assert out["theta"] == pytest.approx(cmath.phase(v), abs=1e-15)
    assert complex(out["v_c_d"], out["v_c_q"]) == pytest.approx(abs(v), abs=1e-15)
    assert complex(out["cos"], out["sin"]) == pytest.approx(v / abs(v), abs=1e-15)
    assert out["omega"] == pytest.approx(OMEGA_O, abs=1e-12)


def test_frequency_step_is_tracked_with_zero_phase_error():
    """Type 2: a voltage turning at +0.5 Hz off the frame is followed in angle and frequency."""
    blk = frame_pll()
    dw = 2 * math.pi * 0.5
    t = np.linspace(0.0, 3.0, 3001)
    theta_v = 0.3 + dw * t
    U = np.vstack([np.cos(theta_v), np.sin(theta_v)])
    x0 = blk.initial_state(U[:, 0])
    r = ct.input_output_response(blk, t, U, x0, solve_ivp_method="LSODA",
                                 solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-11})
    out = dict(zip(blk.output_labels, r.outputs, strict=True))
    # slowest pole -5.4 1/s: after 3 s the transient is below e^-16
    assert out["omega"][-1] == pytest.approx(OMEGA_O + dw, abs=1e-4)
    assert math.remainder(out["theta"][-1] - theta_v[-1], 2 * math.pi) == pytest.approx(
        0.0, abs=1e-5)


def test_bad_options_and_gains_are_refused():
    with pytest.raises(TypeError, match=r"option 'normalised' = 1 must be a bool"):
        frame_pll(normalised=1)
    with pytest.raises(ValueError, match=r"'K_p' = 0.0 is outside the accepted range"):
        frame_pll(K_p=0.0)
