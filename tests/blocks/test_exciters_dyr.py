"""IEEEX1 and SEXS exciters: steady states against their closed forms, structure, data, errors."""

import numpy as np
import pytest
from scipy.optimize import brentq

from blocks.exciters import (
    ieee_t1_exciter,
    ieeex1_exciter,
    ieeex1_field_voltage,
    ieeex1_setpoint,
    ieeex1_values,
    sexs_exciter,
    sexs_setpoint,
    sexs_values,
)
from blocks.saturation import saturation_coefficients
from etadesign.network.io_dyr import RECORD_TYPES

X1 = dict(T_R=0.02, K_A=50.0, T_A=0.06, T_B=1.5, T_C=0.5, V_R_max=8.0, V_R_min=-8.0, K_E=-0.05,
          T_E=0.46, K_F=0.06, T_F=1.0, E_1=2.8, S_E1=0.04, E_2=3.73, S_E2=0.33)


@pytest.fixture(scope="module")
def x1():
    return ieeex1_exciter(name="x", **X1)


def _closed_form_e_fd(v_r, p, lo=1e-6):
    """Root of K_E E + B (E - A)^2 [E > A] = V_R in (lo, 50) with PSS/E's (A, B)."""
    a, b = saturation_coefficients(p["E_1"], p["S_E1"], p["E_2"], p["S_E2"])

    def g(e):
        return p["K_E"] * e + (b * (e - a) ** 2 if e > a else 0.0) - v_r

    return brentq(g, lo, 50.0, xtol=1e-15, rtol=1e-15)


@pytest.mark.parametrize("v_t,v_ref", [(1.0, 1.04), (1.03, 1.09), (0.98, 1.02)])
def test_ieeex1_steady_state_field_voltage_is_its_closed_form(x1, v_t, v_ref):
    x1.set_parameters(V_ref=v_ref)
    xs = x1.initial_state([v_t])
    v_r = X1["K_A"] * (v_ref - v_t)
    assert xs[0] == pytest.approx(_closed_form_e_fd(v_r, X1), rel=1e-12)
    assert xs[x1.spec.states.index("V_R")] == pytest.approx(v_r, rel=1e-14)
    dx, y = x1.evaluate(xs, [v_t])
    assert np.max(np.abs(dx)) < 1e-10
    assert y[0] == xs[0]


@pytest.mark.parametrize("e_fd", [2.5, 3.0, 3.5])
def test_ieeex1_setpoint_inverts_the_steady_state(x1, e_fd):
    vref = ieeex1_setpoint(e_fd, 1.01, x1.values)
    assert ieeex1_field_voltage(X1["K_A"] * (vref - 1.01), x1.values) == pytest.approx(e_fd,
                                                                                     rel=1e-12)


def test_ieeex1_self_excited_field_below_its_knee_is_refused(x1):
    """K_E < 0 and no saturation at E_fd = 0.8: the field loop is unstable there."""
    with pytest.raises(ValueError, match="'K_E'"):
        ieeex1_setpoint(0.8, 1.0, x1.values)
    # the steady state for a small V_R is the root on the rising, saturated branch
    knee = saturation_coefficients(2.8, 0.04, 3.73, 0.33)[0]
    e = ieeex1_field_voltage(-0.04, x1.values)
    assert e > knee
    assert e == pytest.approx(_closed_form_e_fd(-0.04, X1, lo=knee + 0.2), rel=1e-12)


def test_ieeex1_without_transducer_lead_lag_and_saturation_is_ieee_t1():
    """The field and rate-feedback equations are shared; the rest reduces to IEEE-T1's."""
    common = dict(K_A=30.0, T_A=0.1, K_E=1.0, T_E=0.4, K_F=0.05, T_F=0.8, V_ref=1.05)
    a = ieeex1_exciter(transducer=False, lead_lag=False, T_R=0.0, T_B=0.0, T_C=0.0, **common)
    b = ieee_t1_exciter(A_sat=0.0, **common)
    assert a.spec.states == b.spec.states
    rng = np.random.default_rng(11)
    for _ in range(5):
        xs, u = rng.uniform(-2, 3, 3), [rng.uniform(0.9, 1.1)]
        assert np.allclose(a.evaluate(xs, u)[0], b.evaluate(xs, u)[0], rtol=1e-14, atol=1e-14)


def test_ieeex1_structure_and_errors():
    with pytest.raises(ValueError, match="'T_R'"):
        ieeex1_exciter(T_R=0.0)
    with pytest.raises(ValueError, match=r"\['T_B', 'T_C'\]"):
        ieeex1_exciter(lead_lag=False, T_B=0.0, T_C=1.0)
    with pytest.raises(ValueError, match="'S_E2'"):
        ieeex1_exciter(E_1=2.0, S_E1=0.3, E_2=3.0, S_E2=0.1)
    with pytest.raises(ValueError, match="'V_R_max'"):
        ieeex1_setpoint(3.5, 1.0, {**ieeex1_exciter().values, **X1, "V_R_max": 0.5})
    with pytest.raises(ValueError, match="'V_R_min'.*exceeds"):
        ieeex1_exciter(V_R_min=2.0, V_R_max=1.0)
    assert "V_m" not in ieeex1_exciter(transducer=False, T_R=0.0).spec.states


def test_ieeex1_dyr_record_maps_to_the_block():
    rec = RECORD_TYPES["IEEEX1"](bus=1, id="1", path="x", line=3, tr=0.0, ka=50.0, ta=0.06,
                                 tb=0.0, tc=0.0, vrmax=1.0, vrmin=-1.0, ke=-0.0465, te=0.44,
                                 kf=0.08, tf1=1.0, switch=0.0, e1=3.1, se_e1=0.33, e2=2.3,
                                 se_e2=0.1)
    vals = ieeex1_values(rec)
    assert vals["transducer"] is False and vals["lead_lag"] is False
    with pytest.raises(ValueError, match="'E_1'"):        # the record lists E1 > E2
        ieeex1_exciter(**vals)
    ok = ieeex1_exciter(**{**vals, "E_1": 2.3, "S_E1": 0.1, "E_2": 3.1, "S_E2": 0.33})
    assert ok.spec.states == ("E_fd", "R_f", "V_R")
    bad = RECORD_TYPES["IEEEX1"](**{**{f: getattr(rec, f) for f in
                                       ("bus", "id", "path", "line")}, **rec.params(),
                                    "switch": 1.0})
    with pytest.raises(ValueError, match="'switch'"):
        ieeex1_values(bad)


@pytest.mark.parametrize("v_t,v_ref", [(1.0, 1.02), (1.04, 1.06)])
def test_sexs_steady_state_is_k_times_the_error(v_t, v_ref):
    s = sexs_exciter(name="s", T_A_T_B=0.1, T_B=10.0, K=100.0, T_E=0.05, V_ref=v_ref)
    xs = s.initial_state([v_t])
    assert xs[0] == pytest.approx(100.0 * (v_ref - v_t), rel=1e-12)
    assert np.max(np.abs(s.evaluate(xs, [v_t])[0])) < 1e-10
    assert sexs_setpoint(xs[0], v_t, s.values) == pytest.approx(v_ref, rel=1e-14)


def test_sexs_limits_and_data():
    rec = RECORD_TYPES["SEXS"](bus=1, id="1", path="x", line=1, ta_tb=0.1, tb=10.0, k=100.0,
                               te=0.1, emin=0.0, emax=3.0)
    s = sexs_exciter(**sexs_values(rec))
    with pytest.raises(ValueError, match="'E_max'"):
        sexs_setpoint(3.5, 1.0, s.values)
    with pytest.raises(ValueError, match="'T_E'"):
        sexs_exciter(T_E=0.0)
    # at the upper limit a rising rate is held (non-windup)
    s.set_parameters(V_ref=1.5)
    dx, _ = s.evaluate([3.0, 0.5], [1.0])
    assert dx[0] == 0.0


# --------------------------------------------------------------------------- self-excited fields
T1_SAT = dict(A_sat=0.0039, B_sat=1.555)


def _g(k_e, e):
    """IEEE-T1's field characteristic (K_E + A e^{B E}) E at rest."""
    return (k_e + T1_SAT["A_sat"] * np.exp(T1_SAT["B_sat"] * e)) * e


@pytest.mark.parametrize("k_e,e_fd", [(-0.2, 1.08), (-1.0, 1.79), (-0.05, 0.6), (-0.0392, 0.01)])
def test_ieee_t1_falling_branch_rests_at_its_analytic_steady_state(k_e, e_fd):
    """K_E below -S_E(E_fd)(1 + B E_fd): the steady state on the falling branch (branch = -1)
    is the operating E_fd, with V_R = (K_E + S_E(E_fd)) E_fd < 0 and R_f = K_F/T_F E_fd."""
    from blocks.exciters import field_branch, field_slope, ieee_t1_setpoint, k_e_lower_bound
    vals = ieee_t1_exciter.spec().resolve({"K_E": k_e, "branch": -1.0, **T1_SAT})
    assert k_e < k_e_lower_bound(vals, e_fd)
    assert field_branch(field_slope(vals, e_fd)) == -1.0
    v_t = 1.02
    v_ref = ieee_t1_setpoint(e_fd, v_t, vals)
    exc = ieee_t1_exciter(K_E=k_e, branch=-1.0, V_ref=v_ref, **T1_SAT)
    x = exc.initial_state([v_t])
    # V_R = K_A (V_ref - v_t) carries the rounding of V_ref: relative 2 eps v_t K_A / |V_R|
    rel = 1e-12 + 2 * np.finfo(float).eps * v_t * exc.values["K_A"] / abs(_g(k_e, e_fd))
    assert x[0] == pytest.approx(e_fd, rel=rel)
    assert x[2] == pytest.approx(_g(k_e, e_fd), rel=rel) and x[2] < 0
    assert x[1] == pytest.approx(exc.values["K_F"] / exc.values["T_F"] * e_fd, rel=1e-12)
    assert np.max(np.abs(exc.evaluate(x, [v_t])[0])) < 1e-12
    # the same V_R on the rising branch (the default) is the other root, right of the knee
    rising = ieee_t1_exciter(K_E=k_e, V_ref=v_ref, **T1_SAT).initial_state([v_t])[0]
    assert rising > e_fd and _g(k_e, rising) == pytest.approx(x[2], rel=1e-10)
    assert field_slope(vals, rising) > 0


def test_ieee_t1_branch_refusals_name_the_parameter_and_the_range():
    from blocks.exciters import field_branch, field_slope, ieee_t1_setpoint, k_e_lower_bound
    vals = ieee_t1_exciter.spec().resolve({"K_E": -0.2, "branch": -1.0, **T1_SAT})
    bound = k_e_lower_bound(vals, 2.5)
    with pytest.raises(ValueError) as err:         # E_fd = 2.5 is on the rising branch
        ieee_t1_setpoint(2.5, 1.0, vals)
    assert "'K_E' = -0.2 with branch = -1" in str(err.value)
    assert f"(-inf, {bound:.6g})" in str(err.value)
    with pytest.raises(ValueError, match="below the bound, on the falling branch, give branch"):
        ieee_t1_setpoint(1.08, 1.0, {**vals, "branch": 1.0})
    with pytest.raises(ValueError, match="'branch' = 0.5; accepted: \\+1"):
        ieee_t1_exciter(branch=0.5)
    # at the knee g'(E) = 0 the steady state is a double root: no branch
    knee_k_e = k_e_lower_bound(vals, 1.3)
    with pytest.raises(ValueError, match="double root"):
        field_branch(field_slope({**vals, "K_E": knee_k_e}, 1.3))
    # a V_R below the knee's minimum of g has no falling-branch root
    exc = ieee_t1_exciter(K_E=-0.2, branch=-1.0, V_ref=1.0 - 1.0 / 20.0, **T1_SAT)
    with pytest.raises(ValueError, match="'K_E' = -0.2 with branch = -1: no steady state"):
        exc.initial_state([1.0])


def test_ieeex1_falling_branch_below_the_knee_is_v_r_over_k_e(x1):
    """Below the saturation knee IEEEX1's field characteristic is K_E E: with K_E < 0 the
    falling-branch steady state is E_fd = V_R/K_E exactly (V_R < 0)."""
    from blocks.exciters import ieeex1_field_slope
    vals = {**x1.values, "branch": -1.0}
    e_fd, v_t = 0.8, 1.0
    assert ieeex1_field_slope(vals, e_fd) == X1["K_E"]
    v_ref = ieeex1_setpoint(e_fd, v_t, vals)
    assert X1["K_A"] * (v_ref - v_t) == pytest.approx(X1["K_E"] * e_fd, rel=1e-14)
    assert ieeex1_field_voltage(X1["K_E"] * e_fd, vals, branch=-1.0) == pytest.approx(
        e_fd, rel=1e-14)
    exc = ieeex1_exciter(name="xf", **{**X1, "branch": -1.0, "V_ref": v_ref})
    xs = exc.initial_state([v_t])
    assert xs[0] == pytest.approx(e_fd, rel=1e-14)
    assert np.max(np.abs(exc.evaluate(xs, [v_t])[0])) < 1e-12
    with pytest.raises(ValueError, match="does not fall at E_fd = 3.5"):
        ieeex1_setpoint(3.5, v_t, vals)


def test_falling_branch_is_held_by_the_regulator():
    """The falling-branch field alone is unstable (dE_fd'/dE_fd = -g'/T_E > 0 with V_R
    fixed); closed through a machine whose terminal voltage rises with the field,
    v_t = v_0 + k (E_fd - E_0), the regulator makes it stable when K_A k > |g'| (and a
    weak regulator leaves it unstable): the steady state is well posed as part of a loop."""
    from blocks.exciters import field_slope, ieee_t1_setpoint
    k_e, e0, v0, k = -0.2, 1.08, 1.0, 0.3
    vals = ieee_t1_exciter.spec().resolve({"K_E": k_e, "branch": -1.0, **T1_SAT})
    slope = field_slope(vals, e0)
    assert slope < 0

    def rightmost(k_a):
        v_ref = ieee_t1_setpoint(e0, v0, {**vals, "K_A": k_a})
        exc = ieee_t1_exciter(K_E=k_e, branch=-1.0, K_A=k_a, V_ref=v_ref, **T1_SAT)
        x0 = exc.initial_state([v0])

        def f(x):
            return exc.evaluate(x, [v0 + k * (x[0] - e0)])[0]

        h = 1e-7
        jac = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(3)])
        # the E_fd row alone (V_R held): the field's own pole
        assert jac[0, 0] == pytest.approx(-slope / exc.values["T_E"], rel=1e-6)
        return np.max(np.linalg.eigvals(jac).real)

    assert rightmost(20.0) < -0.1          # K_A k = 6 >> |g'| = 0.13
    assert rightmost(0.1) > 0              # K_A k = 0.03 < |g'|
