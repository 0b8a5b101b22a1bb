"""Loops opened at signals, delayed models from the interconnection, the delay-gain boundary."""

import numpy as np
import pytest

from etadesign.analysis.delay import stability_boundary_scalar
from etadesign.analysis.delay_gain import (
    GainFamily,
    gain_family,
    growth_rate,
    rightmost_root,
    simulate_dde,
    stable_gain_limit,
)
from etadesign.analysis.linear import delayed_model, jacobians, open_loop_at
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

V_K = ["plant.v_k_d", "plant.v_k_q"]


def _eta_loop(K=1.0):
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta", eta={"K_eta": K}),
                             meters=False)


@pytest.fixture(scope="module")
def family():
    return gain_family(_eta_loop, V_K)


def test_opened_and_closed_again_gives_the_closed_loop_eigenvalues():
    cl = _eta_loop()
    A, *_ = jacobians(cl.sys, cl.x0, cl.u0)
    model = delayed_model(cl, V_K, 0.0)
    ev_cl = np.sort_complex(np.linalg.eigvals(A))
    ev_re = np.sort_complex(np.linalg.eigvals(model.A0 + model.A1))
    big = np.abs(ev_cl) > 1e-3      # the structural zeros are defective: compare the rest
    np.testing.assert_allclose(ev_re[big], ev_cl[big], rtol=1e-6)
    assert model.state_labels == list(cl.sys.state_labels)


def test_loop_transfer_return_difference_identity():
    """det(I + L(s)) = det(sI - A_cl) / det(sI - A) at test points s (L = -G_zw)."""
    ol = open_loop_at(_eta_loop(), V_K)
    A, Bw, Cz, Dzw = ol.matrices()
    L = ol.loop_transfer()
    n = A.shape[0]
    for s in (3.0 + 20j, -5.0 + 300j, 50.0 + 1j):
        lhs = np.linalg.slogdet(np.eye(2) + L(s))
        num = np.linalg.slogdet(s * np.eye(n) - (A + Bw @ Cz))
        den = np.linalg.slogdet(s * np.eye(n) - A)
        assert lhs[1] == pytest.approx(num[1] - den[1], abs=1e-7)
        assert lhs[0] == pytest.approx(num[0] / den[0], abs=1e-7)


def test_bad_signal_and_delay_rejected():
    cl = _eta_loop()
    with pytest.raises(ValueError, match="feeds no connection"):
        open_loop_at(cl, ["plant.no_such_signal"])
    with pytest.raises(ValueError, match="not fed"):
        open_loop_at(cl, V_K, destinations=["droop.omega"])
    with pytest.raises(ValueError, match="'tau'"):
        delayed_model(cl, V_K, -0.01)


def test_family_is_affine_in_the_gain(family):
    assert family.affinity_error < 1e-8


@pytest.mark.parametrize("method", ["bisection", "brent"])
@pytest.mark.parametrize("a,tau", [(-1.0, 0.5), (-2.0, 0.1)])
def test_scalar_boundary_against_closed_form(a, tau, method):
    """x' = a x - K x(t - tau): K* solves tau = arccos(a/K)/sqrt(K^2 - a^2)."""
    fam = GainFamily((np.array([[a]]), np.zeros((1, 1))), (np.zeros((1, 1)), -np.eye(1)), ["x"])
    k_star = stable_gain_limit(fam, tau, k_max=100.0, rtol=1e-6, zero_tol=0.0, method=method)
    assert stability_boundary_scalar(a, -k_star * 0.999) == pytest.approx(np.inf) or \
        stability_boundary_scalar(a, -k_star * 0.999) > tau
    assert stability_boundary_scalar(a, -k_star * 1.001) < tau


def test_dde_simulation_growth_equals_rightmost_root():
    A0, A1, tau = np.array([[-1.0]]), np.array([[-3.0]]), 0.8
    r = rightmost_root(A0, A1, tau, zero_tol=0.0)
    t, X = simulate_dde(A0, A1, tau, np.array([1.0]), 20.0, dt=1e-3)
    assert growth_rate(t, X) == pytest.approx(r.real, rel=2e-2)


def test_thevenin_boundary_spot_check_in_time_domain(family):
    """10 % inside the boundary decays, 10 % outside grows (exact delay, not Pade)."""
    tau = 0.01
    k_star = stable_gain_limit(family, tau, k_max=1.0, n_scan=6, rtol=1e-2)
    print(f"K_eta limit at tau = {tau * 1e3:g} ms: {k_star:.4f}")
    assert 0.01 < k_star < 1.0
    rates = []
    for f in (0.9, 1.1):
        A0, A1 = family.at(f * k_star)
        null = np.linalg.svd(A0 + A1)[2][-2:]        # the structural zero directions
        x0 = np.random.default_rng(1).normal(size=A0.shape[0]) * 1e-3
        t, X = simulate_dde(A0, A1, tau, x0, 3.0)
        Xp = X - (X @ null.T) @ null
        rates.append(growth_rate(t, Xp))
    print(f"growth rates at 0.9 K*, 1.1 K*: {rates}")
    assert rates[0] < 0 < rates[1]


def test_unknown_gain_limit_method_rejected(family):
    with pytest.raises(ValueError, match="'method' = 'newton'"):
        stable_gain_limit(family, 0.01, method="newton")


def test_brent_and_bisection_agree_on_the_thevenin_boundary(family):
    """Both bracket K*(10 ms) to rtol/2: they agree to rtol."""
    k = [stable_gain_limit(family, 0.01, k_max=1.0, n_scan=6, rtol=1e-2, method=m)
         for m in ("bisection", "brent")]
    assert k[1] == pytest.approx(k[0], rel=1e-2)


def test_reduced_and_full_generator_give_the_same_thevenin_root(family):
    """The delayed v_k has rank 2 in a 15-state loop: the rightmost root from the history
    of the two delayed signals equals the full collocation's."""
    from etadesign.analysis.delay import delay_eigenvalues

    A0, A1 = family.at(0.2)
    roots = [delay_eigenvalues(A0, [(A1, 0.05)], n_roots=8, n_nodes=24, reduced=r)
             for r in (True, False)]
    right = [r[np.abs(r) >= 1e-3][0] for r in roots]
    assert np.linalg.matrix_rank(A1) == 2 < A0.shape[0]
    assert right[0] == pytest.approx(right[1], rel=1e-10)
    assert right[0].real == pytest.approx(47.45, abs=0.01)     # the broken cancellation
