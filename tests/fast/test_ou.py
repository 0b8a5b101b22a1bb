"""Ornstein-Uhlenbeck input noise of the Euler-Maruyama integrators against its closed forms.

The process (:mod:`etadesign.fast.ou`), rate alpha, stationary deviation sigma, step h,
a = exp(-alpha h), started from 0, has Var xi_n = sigma^2 (1 - a^(2n)) and, once stationary,
corr(xi_n, xi_(n+k)) = a^k.  The paths are the ones the integrator feeds to the model (its
sampled inputs), from fixed seeds; every tolerance is four standard errors of the estimate
for its sample size (stated at each check), so a wrong coefficient (for instance the
Euler-discretised a = 1 - alpha h, b = sigma sqrt(2 alpha h)) fails.
"""

from __future__ import annotations

import math
from functools import cache

import control as ct
import numpy as np
import pytest

from blocks.filters import lag
from etadesign.fast import compile_system
from etadesign.fast.integrate import NoiseSpec, euler_maruyama
from etadesign.fast.ou import check_rate, ou_coefficients

H = 1e-3
SIGMA = 0.05
RATE = 20.0                                     # the method's fastest noise speed, 1/s


@cache
def _lag():
    sys = ct.interconnect([lag(name="f", T=0.01)], inplist=["f.u"], inputs=["u"],
                          outlist=["f.y"], outputs=["y"])
    return compile_system(sys)


def _noise(rate: float) -> NoiseSpec:
    return NoiseSpec(input_sigma={"u": SIGMA}, input_tau=1.0 / rate if rate else math.inf)


def test_variance_from_rest_follows_the_closed_form():
    """Ensemble of 3000 paths (seeds 0..2999): sample variance at n against sigma^2(1-a^2n).

    The sample variance of M normal values has relative standard error sqrt(2/(M-1))
    (0.026 here); tolerance 4 of them."""
    fs = _lag()
    m, n_steps = 3000, 60
    u = np.array([euler_maruyama(fs, [0.0], _noise(RATE), H, n_steps, seed=s).u[0]
                  for s in range(m)])
    a = math.exp(-RATE * H)
    tol = 4 * math.sqrt(2 / (m - 1))
    assert np.all(u[:, 0] == 0.0)
    for n in (1, 5, 20, 60):
        expected = SIGMA ** 2 * (1 - a ** (2 * n))
        assert np.var(u[:, n], ddof=1) / expected == pytest.approx(1.0, abs=tol), n
        # the mean: zero within 4 standard errors sqrt(Var/M)
        assert abs(np.mean(u[:, n])) < 4 * math.sqrt(expected / m)
    # the Euler-discretised process would be off by ~2 % in variance: visible only with
    # far more paths; the one-step variance b^2 = sigma^2 (1 - a^2) is checked exactly
    assert np.var(u[:, 1], ddof=1) == pytest.approx(SIGMA ** 2 * (1 - a * a), rel=tol)


def test_stationary_autocorrelation_follows_the_closed_form():
    """One path of 400 000 steps (seed 7), the first 10/alpha s dropped: corr at lag k
    against a^k.  Standard error of r_k by Bartlett's formula for an AR(1) series,
    sqrt([(1 + a^2)(1 - a^2k)/(1 - a^2) - 2k a^2k]/N); of the variance,
    sigma^2 sqrt(2 (1 + a^2)/((1 - a^2) N)).  Tolerances 4 of them."""
    fs = _lag()
    n_steps = 400_000
    u = euler_maruyama(fs, [0.0], _noise(RATE), H, n_steps, seed=7).u[0]
    u = u[int(10 / (RATE * H)):]
    n = u.size
    a = math.exp(-RATE * H)
    se_var = SIGMA ** 2 * math.sqrt(2 * (1 + a * a) / ((1 - a * a) * n))
    assert abs(np.var(u) - SIGMA ** 2) < 4 * se_var
    assert abs(np.mean(u)) < 4 * SIGMA * math.sqrt((1 + a) / ((1 - a) * n))
    c = u - np.mean(u)
    c0 = np.dot(c, c) / n
    for k in (1, 10, 50, 100, 200):
        r = np.dot(c[:-k], c[k:]) / n / c0
        se = math.sqrt(((1 + a * a) * (1 - a ** (2 * k)) / (1 - a * a)
                        - 2 * k * a ** (2 * k)) / n)
        assert abs(r - a ** k) < 4 * se, (k, r, a ** k, se)


def test_noise_speed_zero_is_the_deterministic_run():
    """Rate 0 (input_tau = inf): the input never leaves its mean, the run is the noise-free
    one exactly, whatever the seed."""
    fs = _lag()
    det = euler_maruyama(fs, [0.1], np.zeros(1), H, 500, seed=0)
    for seed in (1, 2):
        tr = euler_maruyama(fs, [0.1], _noise(0.0), H, 500, seed=seed)
        np.testing.assert_array_equal(tr.u, 0.0)
        np.testing.assert_array_equal(tr.x, det.x)


def test_same_seed_same_path_other_seed_another():
    fs = _lag()
    one = euler_maruyama(fs, [0.0], _noise(2.0), H, 300, seed=4).u
    np.testing.assert_array_equal(one, euler_maruyama(fs, [0.0], _noise(2.0), H, 300,
                                                      seed=4).u)
    assert np.max(np.abs(one - euler_maruyama(fs, [0.0], _noise(2.0), H, 300, seed=5).u)) > 0


@pytest.mark.parametrize("kw, match", [
    (dict(rate=-1.0, sigma=0.1, dt=H), "'rate'"),
    (dict(rate=math.inf, sigma=0.1, dt=H), "'rate'"),
    (dict(rate=1.0, sigma=-0.1, dt=H), "'sigma'"),
    (dict(rate=1.0, sigma=0.1, dt=0.0), "'dt'"),
])
def test_bad_coefficients_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        ou_coefficients(**kw)


def test_rate_check():
    assert check_rate("f", "speed", 3) == 3.0
    with pytest.raises(ValueError, match=r"'speed' = -1 .*\[0, inf\)"):
        check_rate("f", "speed", -1)
    with pytest.raises(TypeError, match="'speed'"):
        check_rate("f", "speed", True)


def test_bad_tau_and_network_tol_are_refused():
    fs = _lag()
    with pytest.raises(ValueError, match="input_tau"):
        euler_maruyama(fs, [0.0], NoiseSpec(input_sigma={"u": 0.1}, input_tau=0.0), H, 5)
    with pytest.raises(ValueError, match="network_tol"):
        euler_maruyama(fs, [0.0], _noise(1.0), H, 5, network_tol=-1.0)
