"""Exact linearisation (compiled forward-mode Jacobians) against its oracles.

Oracles:

* the symbolic layer's chain-rule linearisation (exact, another code path);
* closed forms of blocks (wash-out, lag, a PI loop around a lag) and of the
  output map of an interconnection;
* second-order central differences of python-control's own evaluation
  (``method="central-difference"``, step 1e-6 max(1, |x_j|)).  Their error
  is the truncation h^2 |f'''|/6 plus the rounding eps |f|/h of each
  difference, about 1e-10 to 3e-9 of a row's largest entry on these loops
  (measured); the tolerance 1e-7 of the row's largest entry of [A B] (or
  [C D]) is 30x the worst measured oracle error, while a wrong or missing
  term (an implicit-function correction of the network voltages, a dropped
  feedthrough) is of the order of the entries themselves.
"""

from __future__ import annotations

import math
import warnings

import control as ct
import numpy as np
import pytest

from blocks.filters import lag, pi_controller, washout
from etadesign.analysis.linear import (
    METHODS,
    delayed_model,
    jacobians,
    linearise,
    open_loop_at,
)
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

#: Row-wise relative agreement of the exact matrices with central differences (module doc).
RTOL_ROW = 1e-7

ETA_CURRENT = ["eta.i_eta_d", "eta.i_eta_q"]
V_K = ["plant.v_k_d", "plant.v_k_q"]


def _thevenin(control: str, **cfg):
    source = "voltage" if control == "regfm_a1" else "current"
    return build_closed_loop(thevenin_plant(source=source), IBRConfig(control=control, **cfg),
                             meters=False)


def row_error(exact: np.ndarray, oracle: np.ndarray) -> float:
    """max_ij |exact_ij - oracle_ij| / max_j |exact_ij| (rows of zeros compared absolutely)."""
    scale = np.max(np.abs(exact), axis=1, keepdims=True)
    return float(np.max(np.abs(exact - oracle) / np.where(scale > 0, scale, 1.0), initial=0.0))


def assert_matches_oracle(sys, x0, u0) -> None:
    A, B, C, D = jacobians(sys, x0, u0)
    Ac, Bc, Cc, Dc = jacobians(sys, x0, u0, method="central-difference")
    assert row_error(np.hstack([A, B]), np.hstack([Ac, Bc])) <= RTOL_ROW
    assert row_error(np.hstack([C, D]), np.hstack([Cc, Dc])) <= RTOL_ROW
    # a zero row of the oracle is no evidence: the loops have real dynamics in every row
    assert np.all(np.max(np.abs(A), axis=1) > 0)


@pytest.fixture(scope="module")
def eta_loop():
    return _thevenin("eta")


# --------------------------------------------------------------------------- closed forms
def test_single_block_closed_form():
    """Wash-out y = K sT/(1+sT) u: A = -1/T, B = 1/T, C = -K, D = K."""
    T, K = 2.0, 3.0
    lin = linearise(washout(T=T, K=K), [0.7], [0.2])
    np.testing.assert_allclose([lin.A[0, 0], lin.B[0, 0], lin.C[0, 0], lin.D[0, 0]],
                               [-1 / T, 1 / T, -K, K], rtol=1e-15)
    assert lin.state_labels == ["x"] and lin.input_labels == ["u"]


def test_interconnection_output_map_and_feedthrough():
    """Lag into wash-out, outputs the wash-out's output and the lag's input (an output-map
    entry on a subsystem input, hence D): y1 = K2 (x1 - x2), y2 = u."""
    T1, K1, T2, K2 = 0.5, 2.0, 4.0, 3.0
    sys = ct.interconnect([lag(name="a", T=T1, K=K1), washout(name="b", T=T2, K=K2)],
                          connections=[["b.u", "a.y"]], inplist=["a.u"], outlist=["b.y", "a.u"],
                          inputs=["u"], outputs=["y1", "y2"])
    A, B, C, D = jacobians(sys, [0.3, -0.1], [0.4])
    np.testing.assert_allclose(A, [[-1 / T1, 0.0], [1 / T2, -1 / T2]], rtol=1e-15)
    np.testing.assert_allclose(B, [[K1 / T1], [0.0]], rtol=1e-15)
    np.testing.assert_allclose(C, [[K2, -K2], [0.0, 0.0]], rtol=1e-15)
    np.testing.assert_allclose(D, [[0.0], [1.0]], rtol=1e-15)


def test_pi_around_a_lag_closed_form():
    """PI Kp + Ki/s around K/(1 + sT) in negative feedback, e = r - y:
    T s^2 + (1 + K Kp) s + K Ki = 0, and y/r = K (Kp s + Ki) / (T s^2 + (1 + K Kp) s + K Ki)."""
    Kp, Ki, K, T = 2.0, 5.0, 1.5, 0.8
    sys = ct.interconnect(
        [pi_controller(name="c", Kp=Kp, Ki=Ki), lag(name="p", T=T, K=K)],
        connections=[["p.u", "c.y"], ["c.e", "-p.y"]], inplist=["c.e"], outlist=["p.y"],
        inputs=["r"], outputs=["y"])
    lin = linearise(sys, np.zeros(sys.nstates), [0.0])
    den = [T, 1 + K * Kp, K * Ki]
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(lin.A)),
                               np.sort_complex(np.roots(den)), rtol=1e-13)
    s = 0.7j
    np.testing.assert_allclose(complex(lin(s)), K * (Kp * s + Ki) / np.polyval(den, s),
                               rtol=1e-13)


# --------------------------------------------------------------------------- closed loops
@pytest.mark.parametrize("control", ["eta", "standard", "regfm_a1"])
def test_thevenin_loops_equal_central_differences(control):
    cl = _thevenin(control)
    assert_matches_oracle(cl.sys, cl.x0, cl.u0)


@pytest.mark.parametrize("control", ["eta", "regfm_a1"])
def test_thevenin_loops_equal_the_symbolic_chain_rule(control):
    """An exact oracle from another code path: the symbolic layer's linearisation (each
    block's partial derivatives in sympy, chained along the interconnection's maps).
    Both are exact, so they agree to rounding (measured 3e-15 of a row's largest entry)."""
    from etadesign.symbolic.smallsignal import SymbolicInterconnect

    cl = _thevenin(control)
    ref = SymbolicInterconnect(cl.sys).linearize(cl.x0, cl.u0,
                                                 outputs=[p for p, _ in cl.ext_outputs])
    A, B, C, D = jacobians(cl)
    assert row_error(np.hstack([A, B]), np.hstack([ref.A, ref.B])) <= 1e-13
    assert row_error(np.hstack([C, D]), np.hstack([ref.C, ref.D])) <= 1e-13


def test_closed_loop_argument_and_names(eta_loop, monkeypatch):
    import etadesign.fast

    cl = eta_loop
    lin = linearise(cl)
    A, B, C, D = jacobians(cl.sys, cl.x0, cl.u0)
    for M, N in ((lin.A, A), (lin.B, B), (lin.C, C), (lin.D, D)):
        np.testing.assert_array_equal(M, N)
    assert lin.state_labels == list(cl.sys.state_labels)
    assert lin.output_labels == list(cl.sys.output_labels)
    assert lin.input_labels == list(cl.sys.input_labels)
    # the compiled model is kept: a second call compiles nothing and gives the same numbers
    def refuse(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(etadesign.fast, "compile_system", refuse)
    for M, N in zip(jacobians(cl), (A, B, C, D), strict=True):
        np.testing.assert_array_equal(M, N)


def test_pade_delayed_loop_equals_central_differences():
    cl = _thevenin("eta", delay=0.05)
    assert any(n.startswith("delay_") for n in cl.sys.state_labels)
    assert_matches_oracle(cl.sys, cl.x0, cl.u0)


def test_opened_loop_equals_central_differences_and_closes_again(eta_loop):
    cl = eta_loop
    ol = open_loop_at(cl, ETA_CURRENT)
    A, Bw, Cz, Dzw = ol.matrices()
    Ac, Bc, Cc, Dc = ol.matrices(method="central-difference")
    assert row_error(np.hstack([A, Bw]), np.hstack([Ac, Bc])) <= RTOL_ROW
    assert row_error(np.hstack([Cz, Dzw]), np.hstack([Cc, Dc])) <= RTOL_ROW
    # w = z closes the loop: A + B_w (I - D_zw)^-1 C_z is the closed loop's A, to rounding
    A_cl = jacobians(cl)[0]
    closed = A + Bw @ np.linalg.solve(np.eye(len(ETA_CURRENT)) - Dzw, Cz)
    np.testing.assert_allclose(closed, A_cl, rtol=0, atol=1e-12 * np.max(np.abs(A_cl)))
    # the opened outputs z are the eta block's own output at the equilibrium
    z = cl.outputs(cl.x0)
    np.testing.assert_allclose(ol.u0[ol.w], [z["i_eta_d"], z["i_eta_q"]], atol=1e-15)


def test_delayed_model_is_the_opened_loop(eta_loop):
    cl = eta_loop
    m = delayed_model(cl, V_K, 0.05)
    ol = open_loop_at(cl, V_K)
    A, Bw, Cz, Dzw = ol.matrices()
    np.testing.assert_array_equal(m.A0, A)
    np.testing.assert_array_equal(m.A1, Bw @ Cz)
    assert np.max(np.abs(Dzw)) == 0.0               # retarded, not neutral: exactly
    mc = delayed_model(cl, V_K, 0.05, method="central-difference")
    assert row_error(np.hstack([m.A0, m.A1]), np.hstack([mc.A0, mc.A1])) <= RTOL_ROW


def test_parameter_change_is_seen():
    """Block.set_parameters replaces the block's trace: the model is compiled again."""
    blk = lag(name="p", T=2.0, K=1.0)
    sys = ct.interconnect([blk], inplist=["p.u"], outlist=["p.y"], inputs=["u"], outputs=["y"])
    assert jacobians(sys, [0.0], [0.0])[1][0, 0] == pytest.approx(0.5, rel=1e-15)
    blk.set_parameters(K=3.0)
    assert jacobians(sys, [0.0], [0.0])[1][0, 0] == pytest.approx(1.5, rel=1e-15)


# --------------------------------------------------------------------------- the oracle's reach
def test_central_difference_takes_any_python_control_system():
    """A linear python-control subsystem is not a traced block: the compiler refuses it,
    the oracle differentiates it (exactly, up to rounding, for a linear system)."""
    G = ct.ss([[-2.0]], [[1.0]], [[3.0]], [[0.5]], name="g", inputs="u", outputs="y",
              states="x")
    sys = ct.interconnect([G], inplist=["g.u"], outlist=["g.y"], inputs=["u"], outputs=["y"])
    with pytest.raises(TypeError, match="central-difference"):
        jacobians(sys, [0.0], [0.0])
    A, B, C, D = jacobians(sys, [0.1], [0.2], method="central-difference")
    np.testing.assert_allclose(np.hstack([A, B, C, D]).ravel(), [-2.0, 1.0, 3.0, 0.5],
                               rtol=1e-9)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("call", "exc", "name"),
    [
        (lambda cl: jacobians(cl, method="forward"), ValueError, "method"),
        (lambda cl: linearise(cl, method=None), ValueError, "method"),
        (lambda cl: jacobians(cl, method="central-difference", eps=0.0), ValueError, "eps"),
        (lambda cl: jacobians(cl, method="central-difference", eps=math.nan), ValueError, "eps"),
        (lambda cl: jacobians(cl.sys, cl.x0[:-1], cl.u0), ValueError, "x0"),
        (lambda cl: jacobians(cl.sys, cl.x0, [math.inf, 0.0]), ValueError, "u0"),
        (lambda cl: jacobians(cl.sys, cl.x0), TypeError, "u0"),
        (lambda cl: jacobians(cl.sys, ["a"] * cl.nstates, cl.u0), TypeError, "x0"),
        (lambda cl: jacobians("sys", [0.0], [0.0]), TypeError, "sys"),
        (lambda cl: open_loop_at(cl, ETA_CURRENT).matrices(method="exakt"), ValueError,
         "method"),
        (lambda cl: delayed_model(cl, V_K, 0.0, method=1), ValueError, "method"),
    ],
)
def test_bad_input_names_the_parameter(eta_loop, call, exc, name):
    with pytest.raises(exc, match=name):
        call(eta_loop)
    assert METHODS == ("exact", "central-difference")


def test_system_without_inputs():
    """control.ss cannot hold a system without inputs: linearise says so, jacobians works."""
    sys = ct.interconnect([lag(name="p", T=0.5)], inplist=[], outlist=["p.y"], outputs=["y"],
                          check_unused=False)
    with pytest.raises(ValueError, match="no inputs"):
        linearise(sys, [1.0], [])
    A, B, C, D = jacobians(sys, [1.0], [])
    assert A[0, 0] == -2.0 and C[0, 0] == 1.0 and B.shape == (1, 0) and D.shape == (1, 0)


def test_discrete_time_system_refused_by_the_exact_method():
    sys = ct.nlsys(lambda t, x, u, p: 0.5 * x, lambda t, x, u, p: x, states=1, inputs=1,
                   outputs=1, dt=0.1, name="d")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="discrete-time"):
            jacobians(sys, [1.0], [0.0])


# --------------------------------------------------------------------------- 9-bus
@pytest.mark.slow
def test_wscc9_eta_loop_equals_central_differences():
    """The full-network plant: port voltages algebraic, Jacobians by the implicit function
    theorem; against central differences of python-control's network solution."""
    from etadesign.plants import wscc9_plant

    cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"), meters=False)
    assert_matches_oracle(cl.sys, cl.x0, cl.u0)
    ol = open_loop_at(cl, V_K)
    A, Bw, Cz, Dzw = ol.matrices()
    Ac, Bc, Cc, Dc = ol.matrices(method="central-difference")
    assert row_error(np.hstack([A, Bw]), np.hstack([Ac, Bc])) <= RTOL_ROW
    assert row_error(np.hstack([Cz, Dzw]), np.hstack([Cc, Dc])) <= RTOL_ROW
