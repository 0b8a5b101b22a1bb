"""The remote eta-control variant: i_eta = +K_eta Y dv_h, the gain bound 1/Re(Y Z_hh).

* sympy: the lag pair (1 + s T_d)(1 + s T_m) = g has a root at s = 0 exactly when g = 1
  (real g), and for complex g crosses the imaginary axis where
  K Re c + T_d T_m/(T_d + T_m)^2 K^2 (Im c)^2 = 1 (g = K c).
* The bound's driving-point impedance equals the plant's own network solution.
* On a stiff (H -> inf), reactive Thevenin plant with the voltage PI off and a fixed frame the
  eigenvalues change sign at X_t/(X_t + X_k) (to 1e-3).
* With a finite-inertia grid the remote law is a negative synchronising coefficient: a real
  unstable root for every K > 0 (of the order of sqrt(omega_o K |v_h|^2/(2 H X_t))), gone
  with a stiff grid.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import sympy as sp

from blocks.outer import OMEGA_O
from etadesign.analysis.linear import jacobians
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.plants.remote_eta import (
    RemoteEtaGainWarning,
    driving_point_impedance,
    remote_eta_gain_bound,
)


def _remote(K, plant, **cfg):
    return build_closed_loop(plant, IBRConfig(control="eta", eta={"K_eta": K},
                                              eta_options={"target": 1}, **cfg), meters=False)


def _rightmost(cl) -> complex:
    ev = np.linalg.eigvals(jacobians(cl.sys, cl.x0, cl.u0)[0])
    ev = ev[np.abs(ev) > 1e-3]                  # structural zero roots
    return complex(ev[np.argmax(ev.real)])


def test_lag_pair_boundary_symbolically():
    s, w = sp.symbols("s omega", real=True)
    Td, Tm, K, a, b = sp.symbols("T_d T_m K a b", positive=True)
    g = sp.Symbol("g", real=True)
    p = sp.expand((1 + s * Td) * (1 + s * Tm) - g)
    # real g: Hurwitz (all coefficients of the quadratic positive) iff g < 1
    coeffs = sp.Poly(p, s).all_coeffs()
    assert coeffs[:2] == [Td * Tm, Td + Tm] and sp.simplify(coeffs[2] - (1 - g)) == 0
    # complex g = K (a + j b): the root on the imaginary axis s = j w
    pj = sp.expand((1 + sp.I * w * Td) * (1 + sp.I * w * Tm) - K * (a + sp.I * b))
    re, im = sp.re(pj), sp.im(pj)
    w_c = sp.solve(im, w)[0]
    assert sp.simplify(w_c - K * b / (Td + Tm)) == 0
    boundary = sp.simplify(re.subs(w, w_c))
    assert sp.simplify(boundary - (1 - K * a - Td * Tm / (Td + Tm) ** 2 * K**2 * b**2)) == 0


def test_driving_point_impedance_is_the_plant_network_solution():
    """The plant's current-to-voltage map at frozen states (fixed frame: the injection is the
    network-frame current) is Z_hh."""
    for plant in (thevenin_plant(frame="fixed"),):
        u0 = np.zeros(plant.ninputs)
        idx = [plant.input_labels.index(n) for n in ("i_d", "i_q")]
        op = plant.operating_point
        u0[idx] = op.i.real, op.i.imag
        x0 = np.array([op.delta, 1.0, op.p_m])
        out = [plant.output_labels.index(n) for n in ("v_h_d", "v_h_q")]
        M = np.zeros((2, 2))
        for j, i in enumerate(idx):
            e = np.zeros_like(u0)
            e[i] = 1e-6
            M[:, j] = (plant.output(0.0, x0, u0 + e)[out] - plant.output(0.0, x0, u0 - e)[out]) \
                / 2e-6
        z = complex(M[0, 0], M[1, 0])
        assert np.allclose(M, [[z.real, -z.imag], [z.imag, z.real]], atol=1e-8)  # complex-linear
        assert z == pytest.approx(driving_point_impedance(plant), rel=1e-8)
    v = thevenin_plant().values
    x_k = driving_point_impedance(thevenin_plant()).imag - v["X_t"]
    assert remote_eta_gain_bound(thevenin_plant()) == pytest.approx(
        v["X_t"] / (v["X_t"] + x_k), rel=1e-12)


def test_eigenvalues_change_sign_at_the_bound_on_a_stiff_reactive_plant():
    params = {"H": 1e9, "P_L": 0.0, "R_th": 0.0, "frame": "fixed"}
    bound = remote_eta_gain_bound(thevenin_plant(**params))
    assert bound == pytest.approx(0.2758, abs=1e-4)
    no_vpi = {"vpi": {"K_p": 0.0, "K_i": 0.0}}
    with warnings.catch_warnings():
        warnings.simplefilter("error", RemoteEtaGainWarning)   # below the bound: no warning
        below = _rightmost(_remote(0.999 * bound, thevenin_plant(**params), **no_vpi))
    with pytest.warns(RemoteEtaGainWarning, match=r"'K_eta' = 0\.27\d+ .*0\.2758"):
        above = _rightmost(_remote(1.001 * bound, thevenin_plant(**params), **no_vpi))
    assert below.real < 0 < above.real


def test_finite_inertia_grid_is_destabilised_for_any_gain():
    """Below the bound a real root stays in the right half-plane while the grid has finite
    inertia, and leaves it for a stiff grid (H -> inf): the angle mechanism, not the bound.
    Its size is of the order of sqrt(omega_o K |v_h|^2 / (2 H X_t)) (3.43 against 3.45 1/s
    at K = 0.1)."""
    v = thevenin_plant().values
    for K in (0.02, 0.1):
        r = _rightmost(_remote(K, thevenin_plant(frame="fixed")))
        assert abs(r.imag) < 1e-9 and r.real > 0.1
    r = _rightmost(_remote(0.1, thevenin_plant(frame="fixed")))
    pred = math.sqrt(OMEGA_O * 0.1 * v["V0"] ** 2 / (2 * v["H"] * v["X_t"]))
    assert r.real == pytest.approx(pred, rel=0.02)
    assert _rightmost(_remote(0.1, thevenin_plant(frame="fixed", H=1e9))).real < 0


def test_local_variant_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RemoteEtaGainWarning)
        build_closed_loop(thevenin_plant(), IBRConfig(control="eta", eta={"K_eta": 5.0}),
                          meters=False)


def test_wscc9_bound_from_the_network():
    """9-bus: X_t/(X_t + X_k) = 0.2545 at bus 2 (machines behind x''), the network's own
    solution: the plant's current-to-voltage map at frozen states in a fixed frame."""
    from etadesign.plants import wscc9_plant

    plant = wscc9_plant(frame="fixed")
    assert remote_eta_gain_bound(plant) == pytest.approx(0.2545, abs=5e-4)
    u0 = plant.u0.copy()
    idx = [plant.input_labels.index(n) for n in ("i_d", "i_q")]
    out = [plant.output_labels.index(n) for n in ("v_h_d", "v_h_q")]
    M = np.zeros((2, 2))
    for j, i in enumerate(idx):
        e = np.zeros_like(u0)
        e[i] = 1e-6
        M[:, j] = (plant.evaluate(plant.x0, u0 + e)[1][out]
                   - plant.evaluate(plant.x0, u0 - e)[1][out]) / 2e-6
    z_lin = complex((M[0, 0] + M[1, 1]) / 2, (M[1, 0] - M[0, 1]) / 2)   # complex-linear part
    # the saliency of the two-axis machines adds a small anti-linear part
    assert z_lin == pytest.approx(driving_point_impedance(plant), rel=2e-2)
    with pytest.warns(RemoteEtaGainWarning, match="'K_eta' = 0.3"):
        _remote(0.3, wscc9_plant())
