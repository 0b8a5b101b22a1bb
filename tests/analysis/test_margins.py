"""Tests for etadesign.analysis.margins against closed-form margins.

Textbook loops (unity negative feedback):

* L = K/(s(s+a)): |L(jw)| = 1 at w_c^2 = (sqrt(a^4 + 4K^2) - a^2)/2, phase
  -90deg - atan(w_c/a), so PM = atan(a/w_c); no phase crossover (GM = inf).
* L = K/(s+1)^3: phase -180deg at 3 atan(w) = pi, w = sqrt(3), where
  |L| = K/8, so GM = 8/K; w_c = sqrt(K^(2/3) - 1), PM = pi - 3 atan(w_c).
* L = K e^{-s tau}/(s+1): w_c = sqrt(K^2 - 1), PM = pi - atan(w_c) - w_c tau,
  DM = PM/w_c; the phase crossover solves atan(w) + w tau = pi, where
  GM = sqrt(1 + w^2)/K.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
from matplotlib.figure import Figure
from scipy.optimize import brentq

from etadesign.analysis import (
    CharacteristicLoci,
    Margins,
    characteristic_loci,
    json_safe,
    mimo_margins,
    plot_loci,
    siso_margins,
)

REL = 1e-6


def rel(x: float) -> object:
    return pytest.approx(x, rel=REL)


# ---------------------------------------------------------------------------
# SISO closed forms
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("K", "a"), [(4.0, 2.0), (0.5, 1.0), (100.0, 3.0)])
def test_integrator_lag_loop(K, a):
    m = siso_margins(control.tf([K], [1.0, a, 0.0]))
    wc = math.sqrt((math.sqrt(a**4 + 4 * K * K) - a * a) / 2)
    pm = math.atan(a / wc)
    assert m.gain_margin == math.inf and m.gain_margin_db == math.inf
    assert math.isnan(m.phase_crossover_frequency) and m.gain_margins == ()
    assert m.gain_crossover_frequency == rel(wc)
    assert m.phase_margin_deg == rel(math.degrees(pm))
    assert m.phase_margin == rel(pm)
    assert m.delay_margin == rel(pm / wc)
    assert m.delay_margin_frequency == rel(wc)


@pytest.mark.parametrize("K", [2.0, 4.0, 6.0])
def test_third_order_lag_loop(K):
    m = siso_margins(control.tf([K], [1.0, 3.0, 3.0, 1.0]))
    assert m.gain_margin == rel(8.0 / K)
    assert m.gain_margin_db == rel(20 * math.log10(8.0 / K))
    assert m.phase_crossover_frequency == rel(math.sqrt(3.0))
    wc = math.sqrt(K ** (2.0 / 3.0) - 1.0)
    pm = math.pi - 3.0 * math.atan(wc)
    assert m.gain_crossover_frequency == rel(wc)
    assert m.phase_margin_deg == rel(math.degrees(pm))
    assert m.delay_margin == rel(pm / wc)


@pytest.mark.parametrize(("K", "tau"), [(2.0, 0.3), (5.0, 0.1), (1.5, 1.0)])
def test_delayed_first_order_loop(K, tau):
    L = control.tf([K], [1.0, 1.0])
    m = siso_margins(L, delay=tau)
    wc = math.sqrt(K * K - 1.0)
    pm = math.pi - math.atan(wc) - wc * tau
    assert m.delay == tau
    assert m.gain_crossover_frequency == rel(wc)
    assert m.phase_margin_deg == rel(math.degrees(pm))
    assert m.delay_margin == rel(pm / wc)
    wp = brentq(lambda w: math.atan(w) + w * tau - math.pi, 1e-9, math.pi / tau)
    assert m.phase_crossover_frequency == rel(wp)
    assert m.gain_margin == rel(math.sqrt(1.0 + wp * wp) / K)
    # delay margins add up: the undelayed loop's margin minus the delay
    assert m.delay_margin == rel(siso_margins(L).delay_margin - tau)
    # the delay margin is the stability boundary: just inside it the loop is stable with a
    # vanishing margin, just outside it is unstable (exactly on it the root sits on the axis to
    # rounding, and a marginal loop gets no margins)
    inside = siso_margins(L, delay=tau + m.delay_margin * (1.0 - 1e-7))
    assert inside.closed_loop_stable is True
    assert 0.0 < inside.phase_margin_deg < 1e-4
    assert inside.delay_margin == pytest.approx(m.delay_margin * 1e-7, rel=1e-3)
    outside = siso_margins(L, delay=tau + m.delay_margin * (1.0 + 1e-7))
    assert outside.closed_loop_stable is False
    assert math.isnan(outside.phase_margin_deg)


def test_delay_on_frequency_response_data():
    K, tau = 2.0, 0.3
    F = control.frd(control.tf([K], [1.0, 1.0]), np.linspace(0.01, 50.0, 2000))
    m = siso_margins(F, delay=tau)
    wc = math.sqrt(K * K - 1.0)
    pm = math.pi - math.atan(wc) - wc * tau
    assert m.phase_margin_deg == rel(math.degrees(pm))
    assert m.delay_margin == rel(pm / wc)
    wp = brentq(lambda w: math.atan(w) + w * tau - math.pi, 1e-9, math.pi / tau)
    assert m.gain_margin == rel(math.sqrt(1.0 + wp * wp) / K)


def test_explicit_grid_and_state_space_agree_with_default():
    L = control.ss(control.tf([4.0], [1.0, 3.0, 3.0, 1.0]))
    tau = 0.2
    ref = siso_margins(L, delay=tau)
    on_grid = siso_margins(L, delay=tau, omega=np.logspace(-2, 2, 3000))
    for attr in ("gain_margin", "phase_margin_deg", "delay_margin"):
        assert getattr(on_grid, attr) == rel(getattr(ref, attr))
    # undelayed, but searched on a grid: same as the polynomial method
    grid = siso_margins(L, omega=np.logspace(-2, 2, 500))
    poly = siso_margins(L)
    assert grid.gain_margin == rel(poly.gain_margin)
    assert grid.phase_margin_deg == rel(poly.phase_margin_deg)


def test_discrete_time_loop_matches_polynomial_method():
    Ld = control.c2d(control.tf([4.0], [1.0, 3.0, 3.0, 1.0]), 0.05)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(Ld, method="poly")
    m = siso_margins(Ld)
    assert m.gain_margin == rel(gm) and m.phase_crossover_frequency == rel(wpc)
    assert m.phase_margin_deg == rel(pm) and m.gain_crossover_frequency == rel(wgc)
    # a delay of k samples is z^-k: the same loop with 2 samples of delay
    z = control.tf([1.0, 0.0], [1.0], 0.05)
    m2 = siso_margins(Ld / z**2)
    assert siso_margins(Ld, delay=0.1).gain_margin == rel(m2.gain_margin)
    assert siso_margins(Ld, delay=0.1).phase_margin_deg == rel(m2.phase_margin_deg)


def test_stability_margin_closed_form():
    # L = K/(s+1): |1 + L(jw)|^2 = ((1 + K)^2 + w^2)/(1 + w^2), decreasing to 1 at w -> inf
    K = 3.0
    m = siso_margins(control.tf([K], [1.0, 1.0]))
    assert m.gain_margin == math.inf and m.phase_margin_deg == rel(
        180 - math.degrees(math.atan(math.sqrt(K * K - 1)))
    )
    # L = 4/(s+1)^3 (no delay): compare with a dense search
    L = control.tf([4.0], [1.0, 3.0, 3.0, 1.0])
    w = np.linspace(0.0, 5.0, 200001)
    ref = np.min(np.abs(1 + L(1j * w)))
    assert siso_margins(L).stability_margin == pytest.approx(ref, rel=1e-8)
    assert siso_margins(L, delay=1e-12).stability_margin == pytest.approx(ref, rel=1e-8)


def test_margins_as_dict_is_json_safe():
    m = siso_margins(control.tf([4.0], [1.0, 2.0, 0.0]))
    d = m.as_dict()
    text = json.dumps(d, allow_nan=False)
    assert d["gain_margin"] is None and d["phase_crossover_frequency"] is None
    assert d["phase_margin_deg"] == pytest.approx(m.phase_margin_deg)
    assert json.loads(text)["gain_crossover_loci"] == [0]
    assert set(d) >= {"gain_margin_db", "delay_margin", "delay", "method"}
    assert json_safe({"a": (np.float64(np.inf), np.int64(2), 1 + 2j, np.array([np.nan]))}) == {
        "a": [None, 2, [1.0, 2.0], [None]]
    }
    with pytest.raises(TypeError, match="json_safe"):
        json_safe(object())


# ---------------------------------------------------------------------------
# characteristic loci
# ---------------------------------------------------------------------------

L1 = control.tf([4.0], [1.0, 3.0, 3.0, 1.0])  # GM 2, PM 27.14 deg
L2 = control.tf([3.0], [1.0, 2.0, 0.0])  # GM inf, PM 57.6 deg


def diagonal_loop() -> control.StateSpace:
    return control.append(control.ss(L1), control.ss(L2))


def unitary() -> np.ndarray:
    th = 0.7
    return np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]) * np.exp(0.3j)


@pytest.mark.parametrize("tau", [0.0, 0.2])
def test_diagonal_loop_margins_are_worst_siso_margins(tau):
    mm = mimo_margins(diagonal_loop(), delay=tau)
    m1, m2 = siso_margins(L1, delay=tau), siso_margins(L2, delay=tau)
    assert mm.method == "characteristic loci"
    assert mm.gain_margin == rel(min(m1.gain_margin, m2.gain_margin))
    assert mm.phase_margin_deg == rel(min(m1.phase_margin_deg, m2.phase_margin_deg))
    assert mm.delay_margin == rel(min(m1.delay_margin, m2.delay_margin))
    assert mm.stability_margin == rel(min(m1.stability_margin, m2.stability_margin))
    # every crossover of each entry is found
    assert sorted(mm.gain_crossover_frequencies) == pytest.approx(
        sorted(m1.gain_crossover_frequencies + m2.gain_crossover_frequencies), rel=REL
    )


def test_loci_are_continuous_and_equal_the_diagonal_entries():
    w = np.logspace(-2, 2, 400)
    loci = characteristic_loci(diagonal_loop(), w)
    assert isinstance(loci, CharacteristicLoci) and loci.n_loci == 2
    entries = [L1(1j * w), L2(1j * w)]
    for row in loci.loci:  # each locus is one entry over the whole band
        errs = [np.max(np.abs(row - e) / np.abs(e)) for e in entries]
        assert min(errs) < 1e-12
    assert {int(np.argmin([np.max(np.abs(r - e)) for e in entries])) for r in loci.loci} == {0, 1}


def test_unitary_similarity_leaves_loci_and_margins_unchanged():
    U = unitary()
    w = np.logspace(-2, 2, 400)

    def rotated(s):
        return U @ np.diag([L1(s), L2(s)]) @ U.conj().T

    ref = characteristic_loci(diagonal_loop(), w)
    rot = characteristic_loci(rotated, w)
    np.testing.assert_allclose(rot.loci, ref.loci, rtol=1e-10, atol=1e-12)
    m_ref, m_rot = mimo_margins(diagonal_loop(), omega=w), mimo_margins(rotated, omega=w)
    for attr in ("gain_margin", "phase_margin_deg", "delay_margin", "stability_margin"):
        assert getattr(m_rot, attr) == rel(getattr(m_ref, attr))
    # a real rotation applied to the state-space model
    R = np.real(U / np.exp(0.3j))
    sys = control.ss([], [], [], R) * diagonal_loop() * control.ss([], [], [], R.T)
    np.testing.assert_allclose(characteristic_loci(sys, w).loci, ref.loci, rtol=1e-10, atol=1e-12)


def test_tracking_through_crossing_magnitudes():
    """Entries whose moduli cross (4/(s+1)^3 starts larger, 1/s ends larger), seen
    through a non-unitary similarity so that the eigenvalue order is scrambled."""
    T = np.array([[1.0, 2.0], [0.5, -1.0]])
    Ti = np.linalg.inv(T)
    a = control.tf([4.0], [1.0, 3.0, 3.0, 1.0])
    b = control.tf([1.0], [1.0, 0.0])

    def G(s):
        return T @ np.diag([a(s), b(s)]) @ Ti

    w = np.logspace(-2, 2, 600)
    loci = characteristic_loci(G, w)
    for row in loci.loci:
        errs = [np.max(np.abs(row - e(1j * w)) / np.abs(e(1j * w))) for e in (a, b)]
        assert min(errs) < 1e-10


def test_siso_loop_through_mimo_margins():
    L = control.tf([2.0], [1.0, 1.0])
    for tau in (0.0, 0.3):
        m, mm = siso_margins(L, delay=tau), mimo_margins(L, delay=tau)
        assert mm.phase_margin_deg == rel(m.phase_margin_deg)
        assert mm.delay_margin == rel(m.delay_margin)
        assert mm.gain_margin == (rel(m.gain_margin) if tau else math.inf)


def test_mimo_on_frequency_response_data():
    w = np.logspace(-2, 2, 4000)
    F = control.frd(diagonal_loop(), w)
    mm = mimo_margins(F)
    m1 = siso_margins(L1)
    assert mm.gain_margin == pytest.approx(m1.gain_margin, rel=1e-4)
    assert mm.phase_margin_deg == pytest.approx(m1.phase_margin_deg, rel=1e-4)


def test_plot_loci_returns_labelled_figure():
    loci = characteristic_loci(diagonal_loop(), np.logspace(-1, 1, 50))
    fig = plot_loci(loci, title="loci")
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "Re" and ax.get_ylabel() == "Im"
    with pytest.raises(ValueError, match="labels"):
        plot_loci(loci, labels=["one"])


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("call", "exc", "name"),
    [
        (lambda: siso_margins(np.array([1.0])), TypeError, "L"),
        (lambda: siso_margins(diagonal_loop()), ValueError, "L must be SISO"),
        (lambda: siso_margins(L1, delay=-0.1), ValueError, "delay"),
        (lambda: siso_margins(L1, delay="0.1"), TypeError, "delay"),
        (lambda: siso_margins(L1, delay=math.inf), ValueError, "delay"),
        (lambda: siso_margins(L1, delay=0.1, omega=[1.0]), ValueError, "omega"),
        (lambda: siso_margins(L1, delay=0.1, omega=[-1.0, 1.0]), ValueError, "omega"),
        (lambda: siso_margins(L1, delay=0.1, omega="abc"), TypeError, "omega"),
        (
            lambda: mimo_margins(control.ss(-np.eye(2), np.ones((2, 1)), np.eye(2), 0)),
            ValueError,
            "G must be square",
        ),
        (lambda: mimo_margins("G"), TypeError, "G"),
        (lambda: mimo_margins(lambda s: np.ones((2, 3)), omega=[1.0, 2.0]), ValueError, "square"),
        (lambda: mimo_margins(lambda s: np.eye(2)), ValueError, "omega"),
        (lambda: mimo_margins(diagonal_loop(), delay=-1.0), ValueError, "delay"),
        (lambda: characteristic_loci(diagonal_loop(), [1.0, 2.0], delay=-1.0), ValueError, "delay"),
        (lambda: characteristic_loci(diagonal_loop(), [[1.0, 2.0]]), ValueError, "omega"),
        (lambda: characteristic_loci(3.0, [1.0, 2.0]), TypeError, "G"),
        (lambda: plot_loci(np.zeros(3)), TypeError, "loci"),
        (lambda: siso_margins(L2, delay=0.1, omega=[0.0, 1.0]), ValueError, "choose omega"),
        (lambda: mimo_margins(L2, omega=[0.0, 1.0]), ValueError, "choose omega"),
    ],
)
def test_bad_input_names_the_parameter(call, exc, name):
    with pytest.raises(exc, match=name):
        call()


def test_margins_type():
    m = siso_margins(L1)
    assert isinstance(m, Margins) and m.method == "siso"
    assert m.phase_crossover_loci == (0,) and m.delay == 0.0
