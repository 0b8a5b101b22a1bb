"""Tests for etadesign.analysis.delay against independent reference solutions.

References used: the Lambert W representation of the roots of the scalar
equation, diagonalisation (commuting A0, A1), the argument principle for
root counts, hand-derived Padé polynomials and hand-computed frequency
responses.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq
from scipy.special import lambertw

from etadesign.analysis import (
    PadeConvergence,
    delay_eigenvalues,
    delay_frequency_response,
    pade_convergence,
    pade_delay_eigenvalues,
    stability_boundary_scalar,
)

# An unresolved discretisation is reported with a UserWarning: treat it as a failure.
pytestmark = pytest.mark.filterwarnings("error::UserWarning")

# ---------------------------------------------------------------------------
# independent references
# ---------------------------------------------------------------------------


def lambert_roots(a: float, b: float, tau: float, K: int) -> np.ndarray:
    """All roots s = a + W_k(b tau e^{-a tau}) / tau, k = -K..K, sorted by -Re."""
    k = np.arange(-K, K + 1)
    s = a + lambertw(b * tau * np.exp(-a * tau), k) / tau
    return s[np.argsort(-s.real, kind="stable")]


def char_matrix(s: complex, A0: np.ndarray, delays) -> np.ndarray:
    A0 = np.atleast_2d(np.asarray(A0, dtype=complex))
    D = s * np.eye(A0.shape[0]) - A0
    for Ai, tau in delays:
        D = D - np.atleast_2d(Ai) * np.exp(-s * tau)
    return D


def hadamard_ratio(s: complex, A0, delays) -> float:
    """|det D| / prod of column norms: 0 for singular D, 1 for orthogonal columns."""
    D = char_matrix(s, A0, delays)
    return abs(np.linalg.det(D)) / np.prod(np.linalg.norm(D, axis=0))


def winding_number(A0, delays, re_lo: float, re_hi: float, im_hi: float, m: int = 20000):
    """Number of zeros of det D(s) inside the rectangle, from the phase change of
    det D along its boundary. Also returns the largest phase increment."""
    A0 = np.atleast_2d(np.asarray(A0, dtype=float))
    t = np.linspace(0.0, 1.0, m, endpoint=False)
    corners = [re_lo - 1j * im_hi, re_hi - 1j * im_hi, re_hi + 1j * im_hi, re_lo + 1j * im_hi]
    path = np.concatenate(
        [corners[i] + t * (corners[(i + 1) % 4] - corners[i]) for i in range(4)]
        + [np.array([corners[0]])]
    )
    n = A0.shape[0]
    D = path[:, None, None] * np.eye(n) - A0
    for Ai, tau in delays:
        D = D - np.exp(-path * tau)[:, None, None] * np.atleast_2d(Ai)
    det = np.linalg.det(D)
    dphi = np.angle(det[1:] / det[:-1])
    return round(float(np.sum(dphi)) / (2 * np.pi)), float(np.max(np.abs(dphi)))


def assert_same_roots(computed: np.ndarray, exact: np.ndarray, atol: float) -> float:
    """Every computed root is an exact root, and no exact root right of the
    leftmost computed root is missing. Returns the largest error."""
    err = np.array([np.min(np.abs(exact - s)) for s in computed])
    assert np.all(err <= atol), (err.max(), computed[np.argmax(err)])
    must = exact[exact.real > computed[-1].real + 1e-9]
    miss = np.array([np.min(np.abs(computed - s)) for s in must])
    assert np.all(miss <= atol), must[np.argmax(miss)]
    return float(err.max())


def rightmost_real(a: float, b: float, tau: float) -> float:
    return float(delay_eigenvalues(a, [(b, tau)], n_roots=1)[0].real)


# ---------------------------------------------------------------------------
# scalar equation vs Lambert W
# ---------------------------------------------------------------------------

SCALAR_CASES = [
    (-1.0, -2.0, 1.0, 10),
    (0.5, -2.0, 0.3, 20),
    (-1.0, 0.5, 2.0, 9),  # b > 0: one real root, then complex pairs
    (-3.0, -1.0, 1.0, 30),
    (1.0, -3.0, 0.1, 10),
    (0.0, -1.0, 0.2, 6),  # two real rightmost roots (b tau e^{-a tau} > -1/e)
    (-100.0, -200.0, 1e-3, 12),  # fast dynamics, small delay
    (0.0, -1.0, 25.0, 15),  # long delay: many roots near the axis
]


@pytest.mark.parametrize(("a", "b", "tau", "n_roots"), SCALAR_CASES)
def test_scalar_matches_lambert_w(a, b, tau, n_roots):
    roots = delay_eigenvalues(a, [(b, tau)], n_roots=n_roots)
    assert n_roots <= roots.size <= n_roots + 1
    assert np.all(np.diff(roots.real) <= 0)
    exact = lambert_roots(a, b, tau, K=n_roots + 10)
    assert_same_roots(roots, exact, atol=1e-8)
    # conjugate pairs are both present
    for s in roots[np.abs(roots.imag) > 0]:
        assert np.any(roots == s.conjugate())


@pytest.mark.parametrize("n_nodes", [40, 80])
def test_scalar_explicit_nodes(n_nodes):
    roots = delay_eigenvalues(-1.0, [(-2.0, 1.0)], n_roots=8, n_nodes=n_nodes)
    assert_same_roots(roots, lambert_roots(-1.0, -2.0, 1.0, 20), atol=1e-8)


def test_newton_refines_coarse_discretisation():
    # with 8 nodes the discretisation eigenvalues are off by up to 6e-2 for the
    # second pair; Newton on the characteristic equation recovers all four roots
    roots = delay_eigenvalues(-1.0, [(-2.0, 1.0)], n_roots=4, n_nodes=8)
    assert roots.size == 4
    assert assert_same_roots(roots, lambert_roots(-1.0, -2.0, 1.0, 20), atol=1e-8) < 1e-12


def test_too_few_nodes_warns():
    with pytest.warns(UserWarning, match=r"found \d+ of n_roots=20"):
        roots = delay_eigenvalues(-1.0, [(-2.0, 1.0)], n_roots=20, n_nodes=4)
    assert 0 < roots.size < 20
    assert_same_roots(roots[:2], lambert_roots(-1.0, -2.0, 1.0, 20), atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(
    a=st.floats(-3.0, 3.0),
    b=st.floats(-4.0, 4.0).filter(lambda v: abs(v) > 0.1),
    tau=st.floats(0.05, 3.0),
    n_roots=st.integers(1, 12),
)
def test_scalar_matches_lambert_w_property(a, b, tau, n_roots):
    z = b * tau * math.exp(-a * tau)
    assume(abs(z + 1.0 / math.e) > 1e-3)  # away from the double real root
    roots = delay_eigenvalues(a, [(b, tau)], n_roots=n_roots)
    assert roots.size >= n_roots
    assert_same_roots(roots, lambert_roots(a, b, tau, K=n_roots + 10), atol=1e-8)


def test_double_root_found():
    # b tau e^{-a tau} = -1/e: s = a - 1/tau is a (defective) double root
    a, tau = 0.3, 0.5
    b = -math.exp(a * tau - 1.0) / tau
    roots = delay_eigenvalues(a, [(b, tau)], n_roots=3)
    assert abs(roots[0] - (a - 1.0 / tau)) < 1e-6
    assert roots.size == 3  # merged: distinct roots, then a conjugate pair


# ---------------------------------------------------------------------------
# matrix systems
# ---------------------------------------------------------------------------


def test_commuting_matrices_give_union_of_scalar_roots():
    rng = np.random.default_rng(7)
    V = np.eye(3) + 0.4 * rng.standard_normal((3, 3))
    a = np.array([-1.0, 0.5, -2.0])
    b = np.array([-2.0, -1.5, 1.0])
    tau = 0.7
    Vi = np.linalg.inv(V)
    A0 = V @ np.diag(a) @ Vi
    A1 = V @ np.diag(b) @ Vi
    roots = delay_eigenvalues(A0, [(A1, tau)], n_roots=15)
    exact = np.concatenate([lambert_roots(ai, bi, tau, 30) for ai, bi in zip(a, b, strict=True)])
    exact = exact[np.argsort(-exact.real, kind="stable")]
    assert roots.size >= 15
    assert_same_roots(roots, exact, atol=1e-8)


def _random_system(n: int, seed: int, n_delays: int = 1):
    rng = np.random.default_rng(seed)
    A0 = rng.standard_normal((n, n)) - 1.0 * np.eye(n)
    delays = [
        (0.8 * rng.standard_normal((n, n)), float(tau))
        for tau in rng.uniform(0.2, 1.5, n_delays)
    ]
    return A0, delays


def _check_residual_and_completeness(A0, delays, roots):
    n = np.atleast_2d(A0).shape[0]
    for s in roots:
        if n > 1:  # (for n = 1 the ratio is identically 1)
            assert hadamard_ratio(s, A0, delays) < 1e-10, s
        D = char_matrix(s, A0, delays)
        scale = abs(s) + np.linalg.norm(A0, 2) + sum(
            np.linalg.norm(Ai, 2) * abs(np.exp(-s * tau)) for Ai, tau in delays
        )
        assert np.linalg.svd(D, compute_uv=False)[-1] / scale < 1e-12, s
    # argument principle: count roots right of a line between two root real parts
    re = roots.real
    gaps = re[:-1] - re[1:]
    j = int(np.argmax(gaps[: max(1, 2 * len(gaps) // 3)]))
    gamma = 0.5 * (re[j] + re[j + 1])
    expected = int(np.sum(re > gamma))
    bound = (
        np.linalg.norm(A0, 2)
        + sum(np.linalg.norm(Ai, 2) * np.exp(-gamma * tau) for Ai, tau in delays)
        + 1.0
    )
    count, max_step = winding_number(A0, delays, gamma, bound, bound)
    assert max_step < 1.0  # the contour is resolved
    assert count == expected


@pytest.mark.parametrize(("n", "seed"), [(2, 0), (3, 1), (3, 2)])
def test_matrix_roots_are_roots_and_complete(n, seed):
    A0, delays = _random_system(n, seed)
    roots = delay_eigenvalues(A0, delays, n_roots=12)
    assert roots.size >= 12
    assert np.all(np.diff(roots.real) <= 0)
    _check_residual_and_completeness(A0, delays, roots)


@pytest.mark.parametrize(("n", "seed"), [(1, 3), (2, 4), (3, 5)])
def test_several_delays(n, seed):
    A0, delays = _random_system(n, seed, n_delays=3)
    roots = delay_eigenvalues(A0, delays, n_roots=10)
    assert roots.size >= 10
    _check_residual_and_completeness(A0, delays, roots)


def test_low_rank_delay_gives_scalar_roots_and_undelayed_eigenvalues():
    """A1 of rank 1 commuting with A0: the roots are those of s = a1 + b1 e^{-s tau} and
    the undelayed eigenvalues a2, a3; the reduced generator (size n + N) finds them."""
    rng = np.random.default_rng(3)
    V = np.eye(3) + 0.4 * rng.standard_normal((3, 3))
    Vi = np.linalg.inv(V)
    a, b1, tau = np.array([-1.0, -0.3, -2.5]), -2.0, 0.9
    A0 = V @ np.diag(a) @ Vi
    A1 = V @ np.diag([b1, 0.0, 0.0]) @ Vi
    exact = np.concatenate([lambert_roots(a[0], b1, tau, 30), a[1:]])
    exact = exact[np.argsort(-exact.real, kind="stable")]
    roots = delay_eigenvalues(A0, [(A1, tau)], n_roots=12)
    assert roots.size >= 12
    assert_same_roots(roots, exact, atol=1e-8)
    full = delay_eigenvalues(A0, [(A1, tau)], n_roots=12, reduced=False)
    np.testing.assert_allclose(roots, full, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize(("n", "rank", "seed"), [(5, 1, 21), (6, 2, 22)])
def test_reduced_generator_equals_full_on_low_rank_delays(n, rank, seed):
    """Two delays whose matrices share an r-dimensional row space: the same roots
    from the generator on the history of w = R x as from the full one, and they are
    roots and complete."""
    rng = np.random.default_rng(seed)
    A0 = rng.standard_normal((n, n)) - np.eye(n)
    R = rng.standard_normal((rank, n))
    delays = [(0.8 * rng.standard_normal((n, rank)) @ R, 0.4),
              (0.5 * rng.standard_normal((n, rank)) @ R, 1.1)]
    roots = delay_eigenvalues(A0, delays, n_roots=10)
    full = delay_eigenvalues(A0, delays, n_roots=10, reduced=False)
    assert roots.size == full.size >= 10
    np.testing.assert_allclose(roots, full, rtol=1e-10, atol=1e-10)
    _check_residual_and_completeness(A0, delays, roots)


def test_equal_delays_merge_and_zero_delay_folds():
    A0, delays = _random_system(2, 11, n_delays=1)
    (A1, tau) = delays[0]
    B = np.array([[0.3, -0.2], [0.1, 0.4]])
    split = delay_eigenvalues(A0, [(A1 - B, tau), (B, tau)], n_roots=8)
    merged = delay_eigenvalues(A0, [(A1, tau)], n_roots=8)
    np.testing.assert_allclose(split, merged, atol=1e-10)
    folded = delay_eigenvalues(A0 - B, [(A1, tau), (B, 0.0)], n_roots=8)
    np.testing.assert_allclose(folded, merged, atol=1e-10)


def test_no_delay_gives_eigenvalues():
    A0 = np.array([[0.0, 1.0, 0.0], [-4.0, -0.2, 1.0], [0.0, 0.0, -3.0]])
    eig = np.linalg.eigvals(A0)
    eig = eig[np.lexsort((-eig.imag, -eig.real))]
    for delays in ([], None, [(np.eye(3) * 0.0, 1.0)]):
        np.testing.assert_allclose(delay_eigenvalues(A0, delays), eig, atol=1e-12)
    B = np.diag([0.1, 0.2, -0.3])
    eig = np.linalg.eigvals(A0 + B)
    np.testing.assert_allclose(
        np.sort_complex(delay_eigenvalues(A0, [(B, 0.0)], n_roots=3)), np.sort_complex(eig)
    )


# ---------------------------------------------------------------------------
# scalar stability boundary
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("a", "b"), [(0.0, -1.0), (-1.0, -2.0), (0.5, -1.0), (-0.5, -3.0)])
def test_stability_boundary_sign_change(a, b):
    tau_star = stability_boundary_scalar(a, b)
    assert 0.0 < tau_star < math.inf
    assert rightmost_real(a, b, 0.99 * tau_star) < 0.0
    assert rightmost_real(a, b, 1.01 * tau_star) > 0.0
    # at tau* there is a root on the imaginary axis
    w = math.sqrt(b * b - a * a)
    s = 1j * w
    assert abs(s - a - b * np.exp(-s * tau_star)) < 1e-12 * (abs(a) + abs(b) + w)


def test_stability_boundary_known_value():
    # x' = -x(t - tau): tau* = pi/2
    assert stability_boundary_scalar(0.0, -1.0) == pytest.approx(math.pi / 2, rel=1e-15)


@pytest.mark.parametrize(("a", "b"), [(-2.0, 1.0), (-2.0, -1.0), (-1.0, -1.0), (-1.0, 0.0)])
def test_delay_independent_stability(a, b):
    assert stability_boundary_scalar(a, b) == math.inf
    for tau in (0.1, 1.0, 10.0):
        assert rightmost_real(a, b, tau) < 0.0


@pytest.mark.parametrize(("a", "b"), [(1.0, -0.5), (0.2, 0.3), (-1.0, 1.0), (2.0, -2.0)])
def test_unstable_at_zero_delay(a, b):
    # a + b >= 0: not asymptotically stable for any delay.  a + b = 0 puts a root at s = 0,
    # double where a tau = 1 ((2, -2) at tau = 0.5): a double root is found to sqrt(eps)
    # relative (about 1e-8), a simple one to rounding
    assert stability_boundary_scalar(a, b) == 0.0
    for tau in (0.05, 0.5, 3.0):
        double = a + b == 0.0 and a * tau == 1.0
        assert rightmost_real(a, b, tau) > (-3e-8 if double else -1e-10)


# ---------------------------------------------------------------------------
# Padé models
# ---------------------------------------------------------------------------


def test_pade_order_one_by_hand():
    # e^{-s tau} ~ (1 - s tau/2)/(1 + s tau/2):
    # (tau/2) s^2 + (1 - a tau/2 + b tau/2) s - (a + b) = 0
    a, b, tau = -1.0, -2.0, 0.8
    expected = np.roots([tau / 2, 1 - a * tau / 2 + b * tau / 2, -(a + b)])
    got = pade_delay_eigenvalues(a, [(b, tau)], 1)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(expected), atol=1e-12)


def test_pade_state_dimension_uses_rank():
    A0 = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 0.0], [0.0, 1.0, -2.0]])
    A1 = np.outer([0.0, 1.0, 0.0], [-1.0, -0.5, 0.2])  # rank one
    A2 = np.diag([0.1, -0.2, 0.0])  # rank two
    lam = pade_delay_eigenvalues(A0, [(A1, 0.8), (A2, 0.3)], 4)
    assert lam.size == 3 + 4 * (1 + 2)
    assert np.all(np.diff(lam.real) <= 0)


def test_pade_roots_satisfy_rational_equation():
    # scalar: roots of (s - a) q(s) - b p(s) with p/q = control.pade
    a, b, tau, m = 0.2, -1.5, 0.7, 5
    num, den = control.pade(tau, m)
    poly = np.polysub(np.polymul([1.0, -a], den), b * np.asarray(num))
    got = pade_delay_eigenvalues(a, [(b, tau)], m)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(np.roots(poly)), atol=1e-9)


@pytest.mark.parametrize(
    ("A0", "delays"),
    [
        (-1.0, [(-2.0, 1.0)]),
        (np.array([[0.0, 1.0], [-4.0, -0.4]]), [(np.array([[0.0, 0.0], [-1.0, -0.5]]), 0.8)]),
        (
            np.array([[-1.0, 2.0], [0.0, -3.0]]),
            [(np.array([[0.5, 0.0], [1.0, -1.0]]), 0.3), (np.array([[-1.0, 0.2], [0, 0.4]]), 1.7)],
        ),
    ],
)
def test_pade_converges_to_exact_roots(A0, delays):
    result = pade_convergence(A0, delays, orders=range(1, 9), n_compare=2)
    assert isinstance(result, PadeConvergence)
    np.testing.assert_array_equal(result.orders, np.arange(1, 9))
    err = result.errors
    assert err[0] > 1e-3  # order 1 is visibly wrong
    assert err[-1] < 1e-4
    # monotone until round-off level
    for e_prev, e_next in zip(err[:-1], err[1:], strict=True):
        assert e_next < e_prev or e_next < 1e-11
    exact = delay_eigenvalues(A0, delays, n_roots=2)
    np.testing.assert_allclose(result.exact, exact)


# ---------------------------------------------------------------------------
# frequency response with exact delay
# ---------------------------------------------------------------------------


def test_delay_frequency_response_by_hand():
    G = control.tf([1.0], [1.0, 1.0])
    tau = 0.25
    w = np.logspace(-2, 2, 200)
    F = delay_frequency_response(G, tau, w)
    assert isinstance(F, control.FrequencyResponseData)
    expected = np.exp(-1j * w * tau) / (1j * w + 1.0)
    np.testing.assert_allclose(F.omega, w)
    np.testing.assert_allclose(F.frdata[0, 0], expected, rtol=1e-13)
    # from FRD input, on its own grid
    F2 = delay_frequency_response(control.frd(G, w), tau, None)
    np.testing.assert_allclose(F2.frdata[0, 0], expected, rtol=1e-13)
    # delays add up
    F3 = delay_frequency_response(delay_frequency_response(G, 0.1, w), 0.15, None)
    np.testing.assert_allclose(F3.frdata[0, 0], expected, rtol=1e-12)


def test_delay_frequency_response_mimo():
    G = control.ss([[-1.0, 0.0], [0.0, -2.0]], np.eye(2), [[1.0, 1.0], [0.0, 1.0]], 0)
    w = np.array([0.1, 1.0, 10.0])
    F = delay_frequency_response(G, 0.5, w)
    assert F.frdata.shape == (2, 2, 3)
    for k, wk in enumerate(w):
        H = np.array([[1 / (1j * wk + 1), 1 / (1j * wk + 2)], [0, 1 / (1j * wk + 2)]])
        np.testing.assert_allclose(F.frdata[:, :, k], H * np.exp(-0.5j * wk), atol=1e-14)


def test_delay_frequency_response_margins():
    # L(s) = 2 e^{-s tau}/(s + 1): crossover |L| = 1 at w = sqrt(3); phase
    # crossover w tau + atan(w) = pi
    tau = 0.3
    w = np.linspace(0.01, 10.0, 1000)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(
        delay_frequency_response(control.tf([2.0], [1.0, 1.0]), tau, w)
    )
    w180 = brentq(lambda x: x * tau + math.atan(x) - math.pi, 0.1, 100.0)
    assert wpc == pytest.approx(w180, rel=1e-6)
    assert gm == pytest.approx(math.sqrt(1 + w180**2) / 2, rel=1e-6)
    assert wgc == pytest.approx(math.sqrt(3.0), rel=1e-6)
    assert pm == pytest.approx(180 - math.degrees(math.sqrt(3) * tau + math.atan(math.sqrt(3))))


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------

I2 = np.eye(2)

BAD_DELAY_EIG = [
    (dict(A0=np.ones((2, 3)), delays=[]), ValueError, r"A0.*square.*\(2, 3\)"),
    (dict(A0=[1.0, 2.0], delays=[]), ValueError, r"A0.*square.*\(2,\)"),
    (dict(A0=[[1.0, np.nan], [0, 1]], delays=[]), ValueError, r"A0.*finite.*nan"),
    (dict(A0=[[1.0, np.inf], [0, 1]], delays=[]), ValueError, r"A0.*finite.*inf"),
    (dict(A0=[["a", "b"], ["c", "d"]], delays=[]), TypeError, r"A0.*numeric"),
    (dict(A0=I2, delays=[(np.eye(3), 1.0)]), ValueError, r"delays\[0\]\[0\].*\(2, 2\).*\(3, 3\)"),
    (dict(A0=I2, delays=[(I2, 1.0), ([[0, np.nan], [0, 0]], 1.0)]), ValueError,
     r"delays\[1\]\[0\].*finite.*nan"),
    (dict(A0=I2, delays=[(I2, -0.5)]), ValueError, r"delays\[0\]\[1\].*>= 0.*-0\.5"),
    (dict(A0=I2, delays=[(I2, float("nan"))]), ValueError, r"delays\[0\]\[1\].*>= 0.*nan"),
    (dict(A0=I2, delays=[(I2, float("inf"))]), ValueError, r"delays\[0\]\[1\].*finite.*inf"),
    (dict(A0=I2, delays=[(I2, 1j)]), TypeError, r"delays\[0\]\[1\].*real.*1j"),
    (dict(A0=I2, delays=[(I2, "1")]), TypeError, r"delays\[0\]\[1\].*real"),
    (dict(A0=I2, delays=[(I2, 1.0, 2.0)]), TypeError, r"delays\[0\].*pair"),
    (dict(A0=I2, delays=5), TypeError, r"delays.*sequence.*5"),
    (dict(A0=I2, delays=[(I2, 1.0)], n_roots=0), ValueError, r"n_roots.*>= 1.*0"),
    (dict(A0=I2, delays=[(I2, 1.0)], n_roots=-3), ValueError, r"n_roots.*>= 1.*-3"),
    (dict(A0=I2, delays=[(I2, 1.0)], n_roots=2.5), TypeError, r"n_roots.*integer.*2\.5"),
    (dict(A0=I2, delays=[(I2, 1.0)], n_nodes=1), ValueError, r"n_nodes.*>= 3.*1"),
    (dict(A0=I2, delays=[(I2, 1.0)], tol=0.0), ValueError, r"tol.*\(0, 1\).*0\.0"),
    (dict(A0=I2, delays=[(I2, 1.0)], tol=float("nan")), ValueError, r"tol.*\(0, 1\).*nan"),
    (dict(A0=I2, delays=[(I2, 1.0)], max_newton=0), ValueError, r"max_newton.*>= 1.*0"),
    (dict(A0=I2, delays=[(I2, 1.0)], reduced="yes"), TypeError, r"reduced.*True or False"),
]


@pytest.mark.parametrize(("kwargs", "exc", "pattern"), BAD_DELAY_EIG)
def test_delay_eigenvalues_bad_input(kwargs, exc, pattern):
    with pytest.raises(exc, match=pattern):
        delay_eigenvalues(**kwargs)


def test_pade_bad_input():
    with pytest.raises(ValueError, match=r"order.*>= 1.*0"):
        pade_delay_eigenvalues(I2, [(I2, 1.0)], 0)
    with pytest.raises(ValueError, match=r"delays\[0\]\[1\].*-1"):
        pade_delay_eigenvalues(I2, [(I2, -1.0)], 3)
    with pytest.raises(ValueError, match=r"n_compare.*>= 1.*0"):
        pade_convergence(I2, [(I2, 1.0)], n_compare=0)
    with pytest.raises(ValueError, match=r"orders.*>= 1.*0"):
        pade_convergence(I2, [(I2, 1.0)], orders=[0, 1])


def test_frequency_response_and_boundary_bad_input():
    G = control.tf([1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"tau.*>= 0.*-1"):
        delay_frequency_response(G, -1.0, [1.0])
    with pytest.raises(ValueError, match=r"omega.*None"):
        delay_frequency_response(G, 1.0, None)
    with pytest.raises(ValueError, match=r"omega.*finite"):
        delay_frequency_response(G, 1.0, [1.0, np.nan])
    with pytest.raises(TypeError, match=r"sys_or_fresp.*ndarray"):
        delay_frequency_response(np.ones(3), 1.0, [1.0])
    with pytest.raises(ValueError, match=r"\ba\b.*finite.*nan"):
        stability_boundary_scalar(float("nan"), -1.0)
    with pytest.raises(TypeError, match=r"\bb\b.*real.*1j"):
        stability_boundary_scalar(0.0, 1j)
