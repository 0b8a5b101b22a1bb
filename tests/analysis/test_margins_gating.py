"""Margins gated on closed-loop stability; PM, crossover and delay margin of one crossover.

Closed forms (unity negative feedback):

* L = K e^{-s tau}/(s+1): closed loop x' = -x - K x(t - tau), stable iff tau is below
  tau* = arccos(-1/K)/sqrt(K^2 - 1) (``stability_boundary_scalar``), which is also the delay
  margin of the undelayed loop, PM/w_c with w_c = sqrt(K^2 - 1), PM = pi - atan(w_c).
* L = K/(s(s+a)): w_c^2 = (sqrt(a^4 + 4K^2) - a^2)/2, PM = atan(a/w_c), DM = PM/w_c.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest

from etadesign.analysis.delay import stability_boundary_scalar
from etadesign.analysis.margins import closed_loop_rightmost_root, mimo_margins, siso_margins


def _lag(K: float, a: float) -> tuple[float, float]:
    """(w_c, PM) of K/(s(s+a))."""
    wc = math.sqrt((math.sqrt(a**4 + 4 * K * K) - a * a) / 2)
    return wc, math.atan(a / wc)


@pytest.mark.parametrize("K", [2.0, 4.0])
def test_unstable_delayed_loop_has_no_margins(K):
    """Beyond tau* the loop is unstable: every margin is nan (None in JSON), none a number.

    The old reading took the negative PM modulo 2 pi and reported a large delay margin."""
    L = control.tf([K], [1.0, 1.0])
    tau_star = stability_boundary_scalar(-1.0, -K)
    wc = math.sqrt(K * K - 1)
    assert tau_star == pytest.approx((math.pi - math.atan(wc)) / wc, rel=1e-12)
    stable = siso_margins(L, delay=0.9 * tau_star)
    assert stable.closed_loop_stable is True and stable.rightmost_root.real < 0
    assert stable.delay_margin == pytest.approx(0.1 * tau_star, rel=1e-6)
    m = siso_margins(L, delay=1.2 * tau_star)
    assert m.closed_loop_stable is False
    # the root is a root of s + 1 + K e^{-s tau}, in the right half-plane
    s = m.rightmost_root
    assert s.real > 0 and abs(s + 1 + K * np.exp(-s * 1.2 * tau_star)) < 1e-9 * abs(s)
    for name in ("gain_margin", "gain_margin_db", "phase_margin_deg", "delay_margin",
                 "stability_margin", "gain_crossover_frequency", "phase_crossover_frequency",
                 "delay_margin_frequency", "delay_margin_at_crossover",
                 "delay_margin_phase_margin_deg"):
        assert math.isnan(getattr(m, name)), name
    assert all(math.isnan(v) for v in m.phase_margins_deg + m.delay_margins)
    assert m.gain_crossover_frequencies[0] == pytest.approx(wc, rel=1e-9)  # geometry kept
    d = m.as_dict()
    json.dumps(d, allow_nan=False)
    assert d["delay_margin"] is None and d["phase_margin_deg"] is None
    assert d["closed_loop_stable"] is False and d["rightmost_root"][0] > 0
    mm = mimo_margins(L, delay=1.2 * tau_star)
    assert mm.closed_loop_stable is False and math.isnan(mm.delay_margin)


def test_pm_crossover_and_critical_dm_crossover_reported_separately():
    """Two loops: a small PM at a low crossover, a smaller DM at a high crossover."""
    La, Lb = control.tf([1.0], [1.0, 0.1, 0.0]), control.tf([1e4], [1.0, 100.0, 0.0])
    wa, pa = _lag(1.0, 0.1)
    wb, pb = _lag(1e4, 100.0)
    assert pa < pb and pb / wb < pa / wa            # the premise of the case
    m = mimo_margins(control.append(control.ss(La), control.ss(Lb)))
    assert m.closed_loop_stable is True
    assert m.phase_margin_deg == pytest.approx(math.degrees(pa), rel=1e-6)
    assert m.gain_crossover_frequency == pytest.approx(wa, rel=1e-6)
    assert m.delay_margin_at_crossover == pytest.approx(pa / wa, rel=1e-6)
    assert m.delay_margin == pytest.approx(pb / wb, rel=1e-6)
    assert m.delay_margin_frequency == pytest.approx(wb, rel=1e-6)
    assert m.delay_margin_phase_margin_deg == pytest.approx(math.degrees(pb), rel=1e-6)
    # the critical DM is where the exact delayed closed loop loses stability
    G = control.append(control.ss(La), control.ss(Lb))
    assert closed_loop_rightmost_root(G, 0.98 * m.delay_margin).real < 0
    assert closed_loop_rightmost_root(G, 1.02 * m.delay_margin).real > 0


def test_verdict_without_delay_and_given_root():
    L = control.tf([4.0], [1.0, 3.0, 3.0, 1.0])        # stable iff K < 8
    assert siso_margins(L).closed_loop_stable is True
    bad = siso_margins(control.tf([10.0], [1.0, 3.0, 3.0, 1.0]))
    assert bad.closed_loop_stable is False and math.isnan(bad.gain_margin)
    # the root of (s+1)^3 + 10 = 0 with positive real part: s = -1 + 10^(1/3) e^{j pi/3}
    r = -1 + 10 ** (1 / 3) * complex(math.cos(math.pi / 3), math.sin(math.pi / 3))
    assert bad.rightmost_root.real == pytest.approx(r.real, rel=1e-9)
    assert abs(bad.rightmost_root.imag) == pytest.approx(r.imag, rel=1e-9)
    # frequency data cannot be closed: not checked, unless the root is given
    F = control.frd(L, np.logspace(-2, 2, 2000))
    assert siso_margins(F).closed_loop_stable is None
    g = siso_margins(F, rightmost_root=complex(0.3, 2.0))
    assert g.closed_loop_stable is False and math.isnan(g.phase_margin_deg)
    with pytest.raises(TypeError, match="rightmost_root"):
        siso_margins(F, rightmost_root="0.3")
    with pytest.raises(ValueError, match="zero_tol"):
        siso_margins(L, zero_tol=-1.0)


def test_structural_zero_root_left_out_by_zero_tol():
    """An uncontrollable integrator (a structural zero root) decides nothing once excluded."""
    A = np.array([[0.0, 0.0], [0.0, -1.0]])
    G = control.ss(A, [[0.0], [1.0]], [[1.0, 2.0]], 0.0)      # L = 2/(s+1) plus the zero
    assert closed_loop_rightmost_root(G) == pytest.approx(0.0, abs=1e-12)
    assert closed_loop_rightmost_root(G, zero_tol=1e-6) == pytest.approx(-3.0)
    assert siso_margins(G, zero_tol=1e-6, omega=np.logspace(-2, 2, 400)).closed_loop_stable
