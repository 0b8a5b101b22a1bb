"""Kalman CF estimator against the Riccati solutions, filterpy and the analytic ramp lag."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter
from scipy.integrate import solve_ivp

from blocks.kalman import (
    DiscreteKalmanCF,
    bandwidth_tuning,
    cf_kalman,
    discrete_model,
    discrete_steady_state_gain,
    measurement_density,
    process_model,
    steady_state_gain,
)
from blocks.outer import OMEGA_O

CASES = [{}, {"q_rho": 3.0, "q_omega": 70.0, "r": 2e-6},
         {"q_ell": 40.0, "q_theta": 0.5, "q_rho": 1e3, "q_omega": 2e4, "r": 1e-5}]


def _care_gain(**values):
    m = process_model(**values)
    P = sla.solve_continuous_are(m.A.T, m.C.T, m.Q, m.R)
    return P @ m.C.T @ np.linalg.inv(m.R)


@pytest.mark.parametrize("values", CASES)
def test_steady_state_gain_is_the_continuous_riccati_solution(values):
    np.testing.assert_allclose(steady_state_gain(**values), _care_gain(**values),
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("values", CASES)
def test_block_is_the_observer_with_that_gain(values):
    """Jacobians of the traced equations at v = 1: A_blk = T(A - K C)T^-1, B_blk = T K.

    (d ln v / d(v_d, v_q) = I at v = 1; the Jacobians are differentiated from the
    block's own trace, exactly.)
    """
    blk = cf_kalman(**values)
    x0 = blk.initial_state([1.0, 0.0])
    np.testing.assert_array_equal(x0, [0.0, 0.0, 0.0, 0.0])
    tr = blk.trace
    at = {**dict(zip(tr.x, x0, strict=True)), **dict(zip(tr.u, [1.0, 0.0], strict=True))}
    f, g = sp.Matrix(tr.f), sp.Matrix(tr.g)
    A, B, C, D = (np.array(M.subs(at).evalf(), dtype=float) for M in
                  (f.jacobian(tr.x), f.jacobian(tr.u), g.jacobian(tr.x), g.jacobian(tr.u)))
    m, K = process_model(**values), _care_gain(**values)
    T = np.diag([1, 1, 1 / OMEGA_O, 1 / OMEGA_O])       # the block's rates in pu of omega_o
    np.testing.assert_allclose(A, T @ (m.A - K @ m.C) @ np.linalg.inv(T), rtol=1e-9,
                               atol=1e-9)
    np.testing.assert_allclose(B, T @ K, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(C[:2], np.linalg.inv(T)[2:], rtol=1e-15)
    np.testing.assert_array_equal(D[:2], 0.0)     # the estimate has no feedthrough


def _chirp(t, l0=0.02, rho0=0.5, a_rho=3.0, th0=0.3, dw0=2.0, a_w=10.0):
    """Exponential chirp: ln v = l0 + rho0 t + a_rho t^2/2 + j (th0 + dw0 t + a_w t^2/2)."""
    return np.exp(l0 + rho0 * t + 0.5 * a_rho * t**2 + 1j * (th0 + dw0 * t + 0.5 * a_w * t**2))


def _filterpy_run(T_s, v, values):
    """filterpy's KalmanFilter on the model built from filterpy's own white-noise helper."""
    p = cf_kalman.spec().resolve(values)
    kf = KalmanFilter(dim_x=4, dim_z=2)
    kf.F = np.block([[np.eye(2), T_s * np.eye(2)], [np.zeros((2, 2)), np.eye(2)]])
    kf.H = np.hstack([np.eye(2), np.zeros((2, 2))])
    Q = np.zeros((4, 4))
    for lvl, q_lvl, q in ((0, "q_ell", "q_rho"), (1, "q_theta", "q_omega")):
        idx = [lvl, lvl + 2]
        Q[np.ix_(idx, idx)] = Q_continuous_white_noise(dim=2, dt=T_s, spectral_density=p[q])
        Q[lvl, lvl] += p[q_lvl] * T_s
    kf.Q = Q
    kf.R = p["r"] / T_s * np.eye(2)
    kf.x = np.array([math.log(abs(v[0])), np.angle(v[0]), 0.0, 0.0])
    kf.P = 10.0 * np.eye(4)
    z = np.column_stack([np.log(np.abs(v)), np.unwrap(np.angle(v))])
    xs = []
    for zk in z:
        kf.predict()
        kf.update(zk)
        xs.append(kf.x.copy())
    return np.array(xs), kf


@pytest.mark.parametrize("values", CASES)
def test_discrete_filter_equals_filterpy_on_the_same_samples(values):
    T_s = 1e-3
    t = np.arange(1500) * T_s
    rng = np.random.default_rng(7)
    v = _chirp(t) + 0.01 * (rng.standard_normal(t.size) + 1j * rng.standard_normal(t.size))
    run = DiscreteKalmanCF(T_s, **values).run(v, P0=10.0 * np.eye(4))
    ref, kf = _filterpy_run(T_s, v, values)
    np.testing.assert_allclose(run.x, ref, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(run.K, kf.K, rtol=1e-9, atol=1e-9)
    # the exact discretisation (Van Loan) is filterpy's closed-form Q for this model
    np.testing.assert_allclose(discrete_model(T_s, **values)[2], kf.Q, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("values", CASES)
def test_discrete_gain_converges_to_the_discrete_riccati_solution(values):
    T_s = 1e-3
    K_are, _ = discrete_steady_state_gain(T_s, **values)
    run = DiscreteKalmanCF(T_s, **values).run(np.ones(4000, complex), P0=np.eye(4))
    np.testing.assert_allclose(run.K, K_are, rtol=1e-9, atol=1e-12)
    # K_d / T_s tends to the continuous gain as T_s -> 0 (first order in omega_n T_s)
    wn = max((cf_kalman.spec().resolve(values)[q] / cf_kalman.spec().resolve(values)["r"])
             ** 0.25 for q in ("q_rho", "q_omega"))
    T_small = 1e-4 / wn
    K_small, _ = discrete_steady_state_gain(T_small, **values)
    np.testing.assert_allclose(K_small / T_small, steady_state_gain(**values), rtol=5e-4)


def test_block_ramp_lag_is_k1_over_k2_on_an_exponential_chirp():
    """Constant-gain observer on a rate ramp: error a k1/k2 on the rate, a/k2 on the level."""
    values = {"q_rho": 1e4, "q_omega": 4e4, "r": 1e-6}       # omega_n 316 and 447 rad/s
    blk = cf_kalman(**values)
    K = steady_state_gain(**values)
    a_rho, a_w = 3.0, 10.0

    def f(tt, x):
        vv = _chirp(tt)
        return blk._rhs(tt, x, np.array([vv.real, vv.imag]))

    v0 = _chirp(0.0)
    sol = solve_ivp(f, (0.0, 0.12), blk.initial_state([v0.real, v0.imag]), method="LSODA",
                    rtol=1e-11, atol=1e-13, dense_output=True)
    assert sol.success
    T = 0.12                                # 38 time constants of the slower pair (1/(0.707*316))
    x = sol.sol(T) * np.array([1, 1, OMEGA_O, OMEGA_O])     # the model's state
    k1r, k2r, k1w, k2w = K[0, 0], K[2, 0], K[1, 1], K[3, 1]
    rho_true, dw_true = 0.5 + a_rho * T, 2.0 + a_w * T
    assert rho_true - x[2] == pytest.approx(a_rho * k1r / k2r, rel=1e-6)
    assert dw_true - x[3] == pytest.approx(a_w * k1w / k2w, rel=1e-6)
    lv = np.log(_chirp(T))
    assert lv.real - x[0] == pytest.approx(a_rho / k2r, rel=1e-6)
    assert (lv.imag - x[1]) == pytest.approx(a_w / k2w, rel=1e-6)
    y = dict(zip(blk.output_labels, blk._out(T, sol.sol(T),
                                             np.array([_chirp(T).real, _chirp(T).imag])),
                 strict=True))
    assert y["omega"] - OMEGA_O == pytest.approx(x[3], abs=1e-9)
    assert y["rho"] == pytest.approx(x[2], rel=1e-14)


def test_discrete_ramp_error_is_the_fixed_point_of_the_error_recursion():
    """Sampled filter, noise-free chirp: eps = (I - (I-KH)F)^-1 (I-KH) d, d the ramp's step."""
    T_s, a_rho, a_w = 1e-3, 3.0, 10.0
    values = {"q_rho": 1e3, "q_omega": 1e3}
    F, H, _, _ = discrete_model(T_s, **values)
    K, P = discrete_steady_state_gain(T_s, **values)
    t = np.arange(1, 3001) * T_s
    run = DiscreteKalmanCF(T_s, **values).run(_chirp(t), x0=[0.02, 0.3, 0.5, 2.0], P0=P)
    IKH = np.eye(4) - K @ H
    d = np.array([a_rho * T_s**2 / 2, a_w * T_s**2 / 2, a_rho * T_s, a_w * T_s])
    eps = np.linalg.solve(np.eye(4) - IKH @ F, IKH @ d)
    tt = t[-1]
    truth = np.array([0.02 + 0.5 * tt + a_rho * tt**2 / 2, 0.3 + 2.0 * tt + a_w * tt**2 / 2,
                      0.5 + a_rho * tt, 2.0 + a_w * tt])
    np.testing.assert_allclose(truth - run.x[-1], eps, rtol=1e-7)
    # and it tends to the continuous lag a k1/k2 as T_s -> 0: here within 15 %
    Kc = steady_state_gain(**values)
    assert eps[2] == pytest.approx(a_rho * Kc[0, 0] / Kc[2, 0], rel=0.15)


def test_zero_steady_error_to_a_constant_cf_and_finite_at_zero_voltage():
    blk = cf_kalman()
    lam = -0.4 + 3.0j
    v = lambda tt: np.exp(lam * tt)  # noqa: E731
    sol = solve_ivp(lambda tt, x: blk._rhs(tt, x, np.array([v(tt).real, v(tt).imag])),
                    (0, 0.05), blk.initial_state([1.0, 0.0]), method="LSODA", rtol=1e-11,
                    atol=1e-13)
    assert OMEGA_O * sol.y[2, -1] == pytest.approx(lam.real, rel=1e-7)
    assert OMEGA_O * sol.y[3, -1] == pytest.approx(lam.imag, rel=1e-7)
    dx, y = blk.evaluate(np.zeros(4), np.zeros(2))
    assert np.all(np.isfinite(dx)) and np.all(np.isfinite(y))
    x0 = blk.initial_state([0.0, 0.0])             # the rest point at zero voltage: finite
    assert np.all(np.isfinite(x0))
    # rest to rounding: k1 |ell| = 1414 * 27.6 = 3.9e4 cancels in the first row
    np.testing.assert_allclose(blk.evaluate(x0, np.zeros(2))[0], 0.0, atol=1e-15 * 4e5)


def test_theta_innovation_is_wrap_free():
    """A state half a turn plus behind the true angle still pulls the shorter way."""
    blk = cf_kalman()
    k1 = steady_state_gain()[1, 1]
    for th_true, th_hat in ((3.1, -3.1), (-3.1, 3.1), (0.2, 2 * np.pi + 0.1)):
        v = np.exp(1j * th_true)
        dx, _ = blk.evaluate([0.0, th_hat, 0.0, 0.0], [v.real, v.imag])
        err = (th_true - th_hat + np.pi) % (2 * np.pi) - np.pi
        assert dx[1] == pytest.approx(k1 * err, rel=1e-12)


def test_measurement_density_and_refusals():
    assert measurement_density(0.01, 1e-3) == pytest.approx(1e-7, rel=1e-15)
    assert measurement_density(0.02, 1e-3, v_mag=2.0) == pytest.approx(1e-7, rel=1e-15)
    with pytest.raises(ValueError, match=r"'q_rho' = -1.*\(0, inf\)"):
        cf_kalman(q_rho=-1.0)
    with pytest.raises(ValueError, match=r"'r' = 0.0"):
        steady_state_gain(r=0.0)
    with pytest.raises(TypeError, match="unknown parameter"):
        process_model(q=1.0)
    with pytest.raises(ValueError, match=r"'T_s' = 0"):
        DiscreteKalmanCF(0)
    with pytest.raises(ValueError, match="'sigma'"):
        measurement_density(-0.1, 1e-3)
    with pytest.raises(ValueError, match="'v'"):
        DiscreteKalmanCF(1e-3).run([1.0, 0.0])


def test_bandwidth_tuning_places_the_error_poles():
    p = bandwidth_tuning(250.0, r=3e-6, omega_n_rho=40.0)
    K = steady_state_gain(**p)
    np.testing.assert_allclose([K[1, 1], K[3, 1]], [math.sqrt(2) * 250.0, 250.0**2],
                               rtol=1e-12)
    np.testing.assert_allclose([K[0, 0], K[2, 0]], [math.sqrt(2) * 40.0, 40.0**2], rtol=1e-12)
    with pytest.raises(ValueError, match="'omega_n' = 0"):
        bandwidth_tuning(0)
