"""The estimator comparison against the analytic lag/bias, the exact ZOH noise and the loops."""

import math

import numpy as np
import pytest

from blocks.estimators import cf_pll
from blocks.kalman import bandwidth_tuning, steady_state_gain
from etadesign.analysis.linear import jacobians, linearise
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.studies.estimators import (
    compare_estimators,
    eta_loop_figures,
    kalman_matched_to_pll,
    kalman_stability_threshold,
    make_estimator,
)


@pytest.fixture(scope="module")
def comparison():
    return compare_estimators(("kalman", "pll"), t_noise=2.0, t_noise_skip=0.05,
                              substeps=2, seed=3)


def test_kalman_lag_and_bias_are_the_constant_gain_observer_s(comparison):
    row = comparison.row("kalman")
    K = steady_state_gain()
    assert row.lag_rho_s == pytest.approx(K[0, 0] / K[2, 0], rel=1e-6)
    assert row.lag_omega_s == pytest.approx(K[1, 1] / K[3, 1], rel=1e-6)
    assert row.lag_omega_analytic_s == pytest.approx(math.sqrt(2) / 1000.0, rel=1e-12)
    # type 2 in ln v: no steady error to a constant CF offset (rho0, domega0)
    assert abs(row.bias_rho) < 1e-8 and abs(row.bias_omega) < 1e-8
    assert row.bandwidth_omega_rad_s == pytest.approx(1000.0, rel=1e-6)   # omega_n, zeta 0.707


def test_pll_has_no_steady_lag_nor_bias(comparison):
    """The PLL's estimate is its loop filter's output, the derivative of its phase."""
    row = comparison.row("pll")
    for v in (row.lag_rho_s, row.lag_omega_s):
        assert abs(v) < 1e-6
    assert abs(row.bias_rho) < 1e-8 and abs(row.bias_omega) < 1e-8


@pytest.mark.parametrize("kind", ["kalman", "pll"])
def test_noise_std_of_the_nonlinear_block_matches_the_exact_zoh_value(comparison, kind):
    """2000 samples, correlation time <= 4 ms: the std's sampling error is below 2 %;
    tolerance 8 % (RK4 with 2 steps per sample adds well under 1 %)."""
    row = comparison.row(kind)
    assert row.noise_std_rho == pytest.approx(row.noise_std_rho_linear, rel=0.08)
    assert row.noise_std_omega == pytest.approx(row.noise_std_omega_linear, rel=0.08)


def test_pll_omega_noise_is_at_least_its_proportional_feedthrough(comparison):
    """omega_hat = omega_o (K_P e + xi): the feedthrough alone has std omega_o K_P sigma."""
    p = cf_pll.spec().resolve({})
    floor = p["omega_o"] * p["Kp_w"] * comparison.sigma
    lin = comparison.row("pll").noise_std_omega_linear
    assert floor <= lin < 1.05 * floor


def test_exact_zoh_noise_tends_to_the_continuous_h2_value():
    """Kalman pair, q_x = 0: the rate estimate's response to ln v noise is k2 s/(s^2 + k1 s +
    k2), whose H2 norm^2 is k2^2/(2 k1) = omega_n^3/(2 sqrt 2); ZOH noise of variance
    sigma^2 per sample has density sigma^2 T_s.  At omega_n T_s = 0.01 the sampled value is
    within (omega_n T_s)^2/8 = 1.25e-5 of it (relative)."""
    wn, T_s, sigma = 100.0, 1e-4, 0.01
    res = compare_estimators(("kalman",), kalman=bandwidth_tuning(wn), T_s=T_s, sigma=sigma,
                             t_noise=0.05, t_noise_skip=0.0, t_settle=0.2, substeps=1)
    row = res.rows[0]
    want = math.sqrt(sigma**2 * T_s * wn**3 / (2 * math.sqrt(2)))
    assert row.noise_std_rho_linear == pytest.approx(want, rel=5e-5)
    assert row.noise_std_omega_linear == pytest.approx(want, rel=5e-5)
    assert row.label == "Kalman (ω_n = 100 rad/s)"
    with pytest.raises(ValueError, match="'q_rho' = -1"):
        compare_estimators(("kalman",), kalman={"q_rho": -1.0})


def test_kalman_matched_to_pll_has_the_pll_poles():
    blk = make_estimator("kalman_pll", noise_density=1e-7)
    A = jacobians(blk, blk.initial_state([1.0, 0.0]), np.array([1.0, 0.0]),
                  method="central-difference")[0]
    p = cf_pll.spec().resolve({})
    want = np.concatenate([np.roots([1, p["omega_o"] * p["Kp_w"], p["omega_o"] * p["Ki_w"]]),
                           np.roots([1, p["Kp_r"], p["Ki_r"]])])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real), np.sort(want.real),
                               rtol=1e-6)
    with pytest.raises(ValueError, match="damped below"):
        kalman_matched_to_pll(1e-7, Kp_w=0.001)
    with pytest.raises(ValueError, match="'r' = 0"):
        kalman_matched_to_pll(0)


def test_refusals():
    with pytest.raises(ValueError, match="'kinds' has 'ekf'"):
        compare_estimators(("ekf",))
    with pytest.raises(ValueError, match="'sigma' = -1"):
        compare_estimators(sigma=-1)
    with pytest.raises(ValueError, match="'a_omega' = 0"):
        compare_estimators(a_omega=0)
    with pytest.raises(ValueError, match="'plants' has 'ieee39'"):
        eta_loop_figures(("ieee39",))


def test_thevenin_eta_loop_builds_and_linearises_with_the_kalman_estimator():
    """Exact equilibrium; the estimator's own poles are the roots of s^2 + k1 s + k2."""
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta", estimator="kalman"))
    assert cl.residual < 1e-9
    assert cl.nstates == 23                  # the filter loop's 19, two more per estimator
    assert "est_k_rho_pu" in cl.state_labels and "est_h_dw_pu" in cl.state_labels
    est = [s for s in cl.sys.syslist if s.name == "est_k"][0]
    A = jacobians(est, est.initial_state([1.0, 0.0]), np.array([1.0, 0.0]),
                  method="central-difference")[0]
    k = steady_state_gain()
    want = np.roots([1, k[1, 1], k[3, 1]])
    got = np.linalg.eigvals(A)
    for w in want:
        assert np.min(np.abs(got - w)) < 1e-6 * abs(w)
    lin = linearise(cl, method="central-difference")
    ev = np.linalg.eigvals(lin.A)
    ev = ev[np.abs(ev) > 1e-3]
    assert ev.real.max() < 0                 # stable at the defaults (omega_n = 1000 rad/s)


@pytest.mark.slow
def test_eta_loop_figures_on_both_plants():
    """Thevenin and 9-bus: kalman stable with margins, the PLL-matched Kalman unstable."""
    res = eta_loop_figures(("thevenin", "wscc9"), (
        ("kalman", "kalman", {}), ("kalman_pll", "kalman", kalman_matched_to_pll(1e-7))))
    rows = {(r.plant, r.label): r for r in res.rows}
    for plant, n in (("thevenin", 23), ("wscc9", 53)):
        good, slow = rows[(plant, "kalman")], rows[(plant, "kalman_pll")]
        assert good.nstates == slow.nstates == n
        assert good.residual < 1e-9
        assert good.closed_loop_stable and good.margins["closed_loop_stable"]
        assert 0 < good.margins["delay_margin"] < 0.01
        assert not slow.closed_loop_stable and slow.margins["gain_margin"] is None
    d = res.to_dict()
    r0 = res.rows[0]
    assert d["rows"][0]["rightmost_root"] == [r0.rightmost_root.real, r0.rightmost_root.imag]


@pytest.mark.slow
def test_kalman_stability_threshold_brackets_the_sign_change():
    """Thevenin eta loop: unstable just below the threshold, stable at and above it."""
    res = kalman_stability_threshold("thevenin", rel_tol=0.05)
    lo, hi = res.bracket_rad_s
    assert hi / lo <= 1.05 and res.threshold_rad_s == hi
    seen = dict(zip(res.omega_n, res.rightmost_real, strict=True))
    assert seen[lo] >= 0 > seen[hi]
    assert 100.0 < hi < 1000.0               # the defaults (1000 rad/s) are stable
    with pytest.raises(ValueError, match="no stability change"):
        kalman_stability_threshold("thevenin", low=2000.0, high=4000.0)


@pytest.mark.slow
def test_thevenin_eta_load_step_runs_normally_with_the_kalman_estimator():
    """The RMS load step makes the bus voltages jump; the estimator's rate states (pu of
    omega_o) stay inside the run bounds.  At 5 s both the Kalman estimate of omega_h and the
    10 ms meter's follow the lightly damped 5.87 rad/s swing (|omega - omega_o| ~ 5e-4
    rad/s); they differ by about the swing's rate times their lag difference,
    5.87 * (10 - 1.41) ms * 5e-4 = 2.5e-5 rad/s: bound 1e-4."""
    from etadesign.scenario import load_step_scenario
    from etadesign.simulate import simulate

    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta", estimator="kalman"))
    res = simulate(cl, load_step_scenario(t_final=5.0), engine="fast")
    assert res.status == "normal"
    w_est, w_meter = res.outputs["omega_ctrl"][-1], res.outputs["omega_meas_h"][-1]
    assert abs(w_est - w_meter) < 1e-4
