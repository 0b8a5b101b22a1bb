"""Robustness: the structured bound, the small-gain guarantee and the stable intervals
against closed forms; the admittance error as a parameter of the eta law.

* :math:`M = [[0, a], [b, 0]]` with two scalar blocks: :math:`\\sigma_{max} = \\max(a, b)`
  while the scaled bound :math:`\\min_D\\sigma_{max}(DMD^{-1}) = \\sqrt{ab}` (exact: the
  spectral radius, and mu of two complex scalars);
* :math:`\\dot x = (-a + d)\\,x`, :math:`d \\in [-h, h]`: :math:`M(s) = h/(s + a)`, the
  box may be scaled by :math:`a/h` with stability guaranteed, and that is exact (stable
  iff :math:`d < a`); the grid starts at 0.1 rad/s, where :math:`|M| = h/\\sqrt{a^2 +
  0.01}`: relative error 5e-5 for a = 10.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from etadesign.design import RequirementError, Requirements
from etadesign.design.model import LoopModel, MatrixModel, loop_model
from etadesign.design.robust import (
    one_at_a_time,
    small_gain,
    structured_singular_value_bound,
    worst_case,
)


def test_scaling_bound_of_an_antidiagonal_matrix():
    a, b = 9.0, 0.25
    M = np.array([[0.0, a], [b, 0.0]])
    assert np.linalg.norm(M, 2) == pytest.approx(a)
    assert structured_singular_value_bound(M, [1, 1]) == pytest.approx(np.sqrt(a * b),
                                                                       rel=1e-3)
    assert structured_singular_value_bound(M, [2]) == pytest.approx(a)


def _first_order(a: float) -> MatrixModel:
    return MatrixModel(a0=lambda v: np.array([[-a + v["d"]]]), a1=lambda v: np.zeros((1, 1)),
                       nominal_values={"d": 0.0})


def test_small_gain_scale_is_exact_for_a_first_order_loop():
    a, h = 10.0, 4.0
    sg = small_gain(_first_order(a), Requirements(), {}, {"d": (-h, h)})
    assert sg["guaranteed"]
    assert sg["guaranteed_box_scale"] == pytest.approx(a / h, rel=1e-4)


def test_stable_interval_of_one_uncertainty():
    a = 10.0
    res = one_at_a_time(_first_order(a), Requirements(), {}, {"d": (-4.0, 21.0)})["d"]
    assert res["stable_from"] == -4.0 and not res["whole_range_stable"]
    assert res["stable_to"] == pytest.approx(a, rel=2e-3)
    assert res["rightmost_real_at_high"] == pytest.approx(-a + 21.0)


def test_admittance_error_enters_the_eta_law_as_its_admittance():
    """Y_mag_error e and Y_angle_error_deg theta set eta.Y = Y0 (1 + e) e^{j theta}."""
    y0 = 1 / 0.0625j
    m = LoopModel(case="thevenin", placement="remote", cl=None, ol=None,
                  fused_cl=SimpleNamespace(param_values={"est_k.omega_o": 2 * np.pi * 60}),
                  fused_ol=None, cz=np.zeros((0, 0)), y_nominal=y0)
    got = m.loop_values({"Y_mag_error": 0.3, "Y_angle_error_deg": -10.0, "omega_bias": 0.5,
                         "eta.K_eta": 0.2})
    assert got["eta.Y"] == pytest.approx(y0 * 1.3 * np.exp(-1j * np.radians(10.0)), rel=1e-14)
    assert got["est_k.omega_o"] == pytest.approx(2 * np.pi * 60 + 0.5, rel=1e-15)
    assert got["eta.K_eta"] == 0.2
    assert "eta.Y" not in m.loop_values({"eta.K_eta": 0.2})


@pytest.mark.slow
def test_an_admittance_error_moves_the_equilibrium_to_another_equilibrium():
    m = loop_model("thevenin", "remote")
    fcl, _, x = m.state({"Y_mag_error": 0.3})
    assert np.max(np.abs(fcl.rhs(x, m.cl.u0))) < 1e-9
    # the wash-out takes the law's offset j omega_o e i_hk (about 180 for e = 0.3); Newton's
    # least-squares steps leave ~1e-8 along the free direction of the two integrators
    moved = np.abs(x - m.cl.x0) > 1e-6
    assert moved.any()
    assert all(m.cl.state_labels[i].startswith("eta_w") for i in np.flatnonzero(moved))
    with pytest.raises(RequirementError, match="not a real run-time parameter"):
        m.check_names(["Y_error"], "robustness")


def test_the_optimised_worst_case_finds_an_interior_worst_point():
    """Rightmost root -0.1 - (d1 - 0.37)^2 - (d2 + 0.21)^2: worst at (0.37, -0.21), between
    the grid's points (-1, 0, 1); the optimiser finds it to 1e-6."""
    def a0(v):
        return np.array([[-0.1 - (v["d1"] - 0.37) ** 2 - (v["d2"] + 0.21) ** 2]])

    m = MatrixModel(a0=a0, a1=lambda v: np.zeros((1, 1)), nominal_values={"d1": 0, "d2": 0})
    res = worst_case(m, Requirements(), {}, {"d1": (-1.0, 1.0), "d2": (-1.0, 1.0)}, 3, False)
    w = res["worst"]["rightmost_real"]
    assert w["grid"]["value"] == pytest.approx(-0.1 - 0.37**2 - 0.21**2)
    assert w["optimised"]["value"] == pytest.approx(-0.1, abs=1e-6)
    assert w["optimised"]["point"]["d1"] == pytest.approx(0.37, abs=1e-3)
    assert res["stable_everywhere_on_grid"]
