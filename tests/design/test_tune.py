"""Tuning against requirements: closed-form optima, sensitivities, refusals.

Known optima (the tuner must find them to the stated tolerance):

* scalar retarded loop :math:`\\dot x = -K x(t-\\tau)`: stable iff :math:`K\\tau < \\pi/2`, so
  maximising K with a delay margin :math:`\\tau_{req}` gives :math:`K^* = \\pi/(2\\tau_{req})`,
  with a gain margin :math:`g_m` on K as well :math:`K^* = \\pi/(2 g_m \\tau_{req})`, and
  with K multiplied by an uncertain :math:`b \\in [b_0, b_1]` (corners)
  :math:`K^* = \\pi/(2 b_1 \\tau_{req})`;
* second-order loop :math:`\\ddot y + c\\dot y + K y = 0`: :math:`\\zeta = c/(2\\sqrt K)`, so
  maximising K with :math:`\\zeta \\ge \\zeta_{min}` gives :math:`K^* = c^2/(4\\zeta_{min}^2)`.

The margin SIGMA_MIN = 1e-4 1/s on the roots moves these optima by less than 1e-4
relative; the tolerance is 1e-3 relative.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from etadesign.design import RequirementError, Requirements
from etadesign.design.model import MatrixModel
from etadesign.design.spectral import (
    continued_root,
    delayed_em_damping,
    delayed_rightmost,
    em_damping,
    spectral_abscissa,
)
from etadesign.design.tune import optimise, tune


def _scalar(b_name: str | None = None) -> MatrixModel:
    return MatrixModel(a0=lambda v: np.zeros((1, 1)),
                       a1=lambda v: np.array([[-v["K"] * (v[b_name] if b_name else 1.0)]]),
                       objective=lambda v: 1.0 / v["K"], gain_name="K")


def _second_order(c: float) -> MatrixModel:
    return MatrixModel(a0=lambda v: np.array([[0.0, 1.0], [-v["K"], -c]]),
                       a1=lambda v: np.zeros((2, 2)), objective=lambda v: 1.0 / v["K"],
                       gain_name="K")


def test_delay_margin_optimum_of_the_scalar_loop():
    tau = 0.1
    best = optimise(_scalar(), Requirements(delay_margin=tau), ["K"], {"K": (0.1, 100.0)},
                    {"K": 1.0}, starts=1)[0]
    assert best.feasible
    assert best.values["K"] == pytest.approx(math.pi / (2 * tau), rel=1e-3)


def test_gain_margin_and_corners_tighten_the_scalar_optimum():
    tau, g = 0.1, 2.0
    best = optimise(_scalar(), Requirements(delay_margin=tau, gain_margin=g), ["K"],
                    {"K": (0.1, 100.0)}, {"K": 1.0}, starts=1)[0]
    assert best.values["K"] == pytest.approx(math.pi / (2 * g * tau), rel=1e-3)
    best = optimise(_scalar("b"), Requirements(delay_margin=tau, corners={"b": (0.5, 3.0)}),
                    ["K"], {"K": (0.1, 100.0)}, {"K": 1.0}, starts=1, fixed={"b": 1.0})[0]
    assert best.values["K"] == pytest.approx(math.pi / (2 * 3.0 * tau), rel=1e-3)


def test_damping_optimum_of_the_second_order_loop():
    c, zeta = 0.5, 0.05          # K* = 25, omega_n = 5 rad/s = 0.80 Hz (in the band)
    best = optimise(_second_order(c), Requirements(zeta_min=zeta), ["K"], {"K": (0.1, 100.0)},
                    {"K": 1.0}, starts=3)[0]
    assert best.feasible
    assert best.values["K"] == pytest.approx(c**2 / (4 * zeta**2), rel=1e-3)
    assert best.constraints["damping"] == pytest.approx(0.0, abs=1e-6)


def _family(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    B, C, D, E = (rng.standard_normal((5, 5)) for _ in range(4))
    A0 = B - 3 * np.eye(5) + p[0] * C + p[1] ** 2 * D
    A1 = 0.5 * E + p[0] * p[1] * np.diag([1, 0, 0, 0, 1.0])
    return A0, A1


def _dfamily(p: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    h = 1e-6
    d0, d1 = [], []
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        (a, b), (c, d) = _family(p + e), _family(p - e)
        d0.append((a - c) / (2 * h))
        d1.append((b - d) / (2 * h))
    return d0, d1


@pytest.mark.parametrize("tau", [0.0, 0.3])
def test_root_sensitivities_match_differences_of_the_roots(tau):
    """w^H dA v / w^H v (and its delayed form) against central differences of the roots."""
    p = np.array([0.3, 0.7])
    A0, A1 = _family(p)
    d0, d1 = _dfamily(p)
    got = delayed_rightmost(A0, A1, tau, d0, d1).grad
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        hi = delayed_rightmost(*_family(p + e), tau, d0, d1).value
        lo = delayed_rightmost(*_family(p - e), tau, d0, d1).value
        assert got[j] == pytest.approx((hi - lo) / (2 * h), rel=1e-5, abs=1e-8)


def test_damping_sensitivity_matches_differences():
    c, K = 0.5, 10.0
    A = np.array([[0.0, 1.0], [-K, -c]])
    dA = [np.array([[0.0, 0.0], [-1.0, 0.0]])]
    d = em_damping(A, dA, (0.1, 3.0))
    assert d.value == pytest.approx(c / (2 * math.sqrt(K)), rel=1e-12)
    # d zeta / dK = -c / (4 K^1.5)
    assert d.grad[0] == pytest.approx(-c / (4 * K**1.5), rel=1e-9)
    assert spectral_abscissa(A, dA).value == pytest.approx(-c / 2, rel=1e-12)


def test_continued_root_is_a_root_of_the_delayed_loop():
    c, K, tau = 0.5, 25.0, 0.05
    A0 = np.array([[0.0, 1.0], [0.0, -c]])
    A1 = np.array([[0.0, 0.0], [-K, 0.0]])       # y'' + c y' + K y(t - tau) = 0
    lam = np.linalg.eigvals(A0 + A1)
    s = continued_root(A0, A1, tau, lam[lam.imag > 0][0])
    assert abs(s**2 + c * s + K * np.exp(-s * tau)) < 1e-9 * abs(s) ** 2
    d = delayed_em_damping(A0, A1, tau, [np.zeros((2, 2))], [np.zeros((2, 2))], (0.1, 3.0))
    assert d.value == pytest.approx(-s.real / abs(s), rel=1e-9)


@pytest.mark.parametrize("kwargs, field", [
    ({"zeta_min": -0.1}, "zeta_min"), ({"zeta_min": 1.0}, "zeta_min"),
    ({"delay_margin": 0.0}, "delay_margin"), ({"delay_margin": float("nan")}, "delay_margin"),
    ({"placement": "everywhere"}, "placement"), ({"gain_margin": 0.9}, "gain_margin"),
    ({"i_max": -1.0}, "i_max"), ({"corners": {"eta.T_wo": (5.0, 1.0)}}, "corners"),
    ({"corners": {"x": 1.0}}, "corners"), ({"em_band": (3.0, 0.1)}, "em_band"),
    ({"zeta_min": "5 %"}, "zeta_min"), ({"damping_with_delay": 1}, "damping_with_delay"),
])
def test_bad_requirements_are_refused_by_name(kwargs, field):
    with pytest.raises(RequirementError, match=field):
        Requirements(**kwargs)


def test_bad_tuning_arguments_are_refused_before_any_model_is_built():
    with pytest.raises(RequirementError, match="case"):
        tune("ieee14")
    with pytest.raises(RequirementError, match="requirements"):
        tune("thevenin", {"zeta_min": 0.05})
    with pytest.raises(RequirementError, match="no search range"):
        tune("thevenin", params=("eta.omega_dq",))
    with pytest.raises(RequirementError, match="objective"):
        tune("thevenin", objective="nadir")
    with pytest.raises(RequirementError, match="starts"):
        optimise(_scalar(), Requirements(), ["K"], {"K": (0.1, 10.0)}, {"K": 1.0}, starts=0)
    with pytest.raises(RequirementError, match="bounds"):
        optimise(_scalar(), Requirements(), ["K"], {"K": (0.0, 10.0)}, {"K": 1.0})


def test_the_placements_are_those_of_the_delay_gain_map():
    from etadesign.design import PLACEMENTS
    from etadesign.studies.design import MAP_PLACEMENTS

    assert PLACEMENTS == tuple(MAP_PLACEMENTS)
