"""A failed, stalled or diverged run never comes back as a normal result.

Regression cases: an integrator failure the fast engine ignored (tolerances 0
returned a trajectory off by up to 12 in the CF outputs), a near-bolted 9-bus
fault on which odeint stalled for more than 10 minutes, an unstable 50 ms Padé
loop and an unstable exact-delay run returned as normal runs, every failure
called a "voltage collapse at the IBR bus", and a collapsed operating point
(53 Hz, 0.46 pu after a fivefold load) returned unflagged.
"""

from __future__ import annotations

import math
import pickle
import signal
import time
import warnings
from contextlib import contextmanager

import control as ct
import numpy as np
import pytest

from etadesign.analysis.delay_gain import rightmost_root
from etadesign.analysis.linear import jacobians
from etadesign.fast.integrate import (
    Budget,
    BudgetedRHS,
    BudgetExceeded,
    IntegrationStats,
    integrate,
)
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant, wscc9_plant
from etadesign.scenario import Scenario, load_step_scenario, parse_event
from etadesign.simulate import (
    DivergenceWarning,
    OperatingLimitWarning,
    OutputGrid,
    RunBounds,
    SimulationError,
    SimulationResult,
    SimulationWarning,
    angle_states,
    simulate,
)
from etadesign.studies import simulate_delayed


@contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging the suite) if the block runs longer than ``seconds``."""
    def expire(*_):
        raise TimeoutError(f"did not end within {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def standard():
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="standard"))
    cl.fused()
    return cl


@pytest.fixture(scope="module")
def eta():
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))


@pytest.fixture(scope="module")
def eta_pade():
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta", delay=0.05))


@pytest.fixture(scope="module")
def wscc9_eta():
    cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))
    cl.fused()                      # compiled here, so that the tests time the runs alone
    return cl


# --------------------------------------------------------------------------- 1. validation
@pytest.mark.parametrize("kw,name", [
    (dict(rtol=0.0, atol=0.0), "rtol"), (dict(rtol=float("nan")), "rtol"),
    (dict(atol=-1.0), "atol"), (dict(atol=float("inf")), "atol"), (dict(rtol="1e-6"), "rtol"),
])
def test_bad_tolerances_are_refused_before_any_work(standard, kw, name):
    for engine in ("fast", "python-control"):
        t0 = time.perf_counter()
        with pytest.raises(ValueError, match=rf"'{name}' = .* accepted range \(0, inf\)"):
            simulate(standard, load_step_scenario(t_final=3.0), engine=engine, **kw)
        assert time.perf_counter() - t0 < 0.5           # before any integration


def test_bad_tolerances_of_the_delayed_runs_are_refused(eta):
    with pytest.raises(ValueError, match=r"simulate_delayed: parameter 'atol' = 0"):
        simulate_delayed(eta, Scenario(t_final=0.1), {"remote": 0.05}, atol=0)


@pytest.mark.parametrize("kw,name", [
    (dict(fine=0), "fine"), (dict(coarse=-1.0), "coarse"), (dict(medium=float("nan")), "medium"),
    (dict(fine_span=-0.1), "fine_span"), (dict(medium_span=float("inf")), "medium_span"),
])
def test_bad_output_grid_is_refused(kw, name):
    with pytest.raises(ValueError, match=rf"OutputGrid: parameter '{name}' = .* accepted range"):
        OutputGrid(**kw)


@pytest.mark.parametrize("engine,method", [("fast", "trapezoid"), ("fast", "euler"),
                                           ("python-control", "odeint")])
def test_unknown_solver_is_refused(standard, engine, method):
    with pytest.raises(ValueError, match=rf"'method' = '{method}' is not one of"):
        simulate(standard, load_step_scenario(t_final=3.0), engine=engine, method=method)


def test_bad_bounds_and_budget_are_refused():
    with pytest.raises(ValueError, match="v_range"):
        RunBounds(v_range=(1.5, 0.5))
    with pytest.raises(ValueError, match="f_band"):
        RunBounds(f_band=0.0)
    with pytest.raises(ValueError, match="max_rhs"):
        Budget(max_rhs=0)
    with pytest.raises(ValueError, match="max_wall"):
        Budget(max_wall=float("nan"))


# --------------------------------------------------------------------------- 1. solver status
def test_integrator_failure_raises_with_time_message_and_engine(standard):
    """LSODA refuses rtol 1e-16 (illegal input, return flag -3); the run used to go on."""
    with pytest.raises(SimulationError) as err:
        simulate(standard, load_step_scenario(t_final=3.0), engine="fast", rtol=1e-16,
                 atol=1e-30)
    e = err.value
    assert e.cause == "solver" and e.engine == "fast" and e.t == 0.0
    assert "LSODA" in str(e) and "Illegal input" in str(e) and "t = 0 s" in str(e)
    assert "collapse" not in str(e)


def test_integrate_reports_the_failure_and_keeps_only_solved_samples(standard):
    fs = standard.fused()
    t_eval = np.linspace(0.0, 1.0, 101)
    tr = integrate(fs, standard.x0, standard.u0, (0.0, 1.0), t_eval, method="odeint",
                   rtol=1e-16, atol=1e-30)
    assert not tr.stats.success and "LSODA" in tr.stats.message
    assert tr.stats.t_reached == 0.0 and tr.t.size == 1
    np.testing.assert_array_equal(tr.x[:, 0], standard.x0)
    ok = integrate(fs, standard.x0, standard.u0, (0.0, 1.0), t_eval, method="odeint")
    assert ok.stats.success and ok.stats.t_reached == 1.0 and ok.t.size == 101


def test_fixed_step_newton_failure_keeps_no_extrapolated_samples(standard):
    """A 3 pu load step with a 0.1 s trapezoidal step and at most two Newton iterations
    fails at the first step: no output past the last converged step (they used to be
    extrapolated from it)."""
    from etadesign.scenario import LoadStep

    u = LoadStep(0.0, 3.0).apply(standard, standard.u0)
    tr = integrate(standard.fused(), standard.x0, u, (0.0, 1.0), np.linspace(0.0, 1.0, 11),
                   method="trapezoid", dt=0.1, max_newton=2)
    assert not tr.stats.success and "Newton" in tr.stats.message and "t = 0.1 s" in \
        tr.stats.message
    assert tr.stats.t_reached == 0.0 and tr.t.tolist() == [0.0]


@pytest.mark.parametrize("engine,method", [("fast", "odeint"), ("fast", "RK45"),
                                           ("fast", "BDF"), ("python-control", "BDF")])
def test_step_budget_ends_a_run_with_a_named_error(standard, engine, method):
    with pytest.raises(SimulationError) as err:
        simulate(standard, load_step_scenario(t_final=3.0), engine=engine, method=method,
                 budget=Budget(max_rhs=40))
    e = err.value
    assert e.cause == "budget" and "40 right-hand sides" in str(e) and 0.0 <= e.t < 3.0
    assert "_rhs" not in vars(standard.sys)           # the python-control hook is removed
    assert simulate(standard, Scenario(t_final=0.2), engine=engine).normal


def test_a_callers_rhs_hook_survives_a_python_control_run(standard):
    """The budget hooks the interconnection's right-hand side; a caller's own hook (the
    benchmark's counter) stays in place and sees every evaluation."""
    calls = []
    rhs = type(standard.sys)._rhs
    standard.sys._rhs = lambda t, x, u: (calls.append(t), rhs(standard.sys, t, x, u))[1]
    try:
        simulate(standard, Scenario(t_final=0.05), engine="python-control",
                 check_stability=False)
    finally:
        hook = vars(standard.sys).pop("_rhs", None)
    assert hook is not None and len(calls) > standard.x0.size     # angle test + the solver


def test_wall_budget_and_non_finite_state():
    watch = BudgetedRHS(lambda t, x, u: -x, Budget(max_wall=1e-9))
    with pytest.raises(BudgetExceeded, match="wall-clock budget"):
        for _ in range(64):
            watch(0.5, np.ones(2), None)
    with pytest.raises(BudgetExceeded, match="not finite at t = 0.25 s") as err:
        BudgetedRHS(lambda t, x, u: x)(0.25, np.array([1.0, np.nan]), None)
    assert err.value.t == 0.25


# --------------------------------------------------------------------------- 2. bolted fault
@pytest.mark.parametrize("z,engine", [(1e-9, "fast"), (1e-6, "fast"), (3e-3, "fast"),
                                      (1e-9, "python-control")])
def test_near_bolted_fault_ends_in_seconds_with_the_cause(wscc9_eta, z, engine):
    """The ideal-PLL (voltage-aligned) current source has no network solution behind it.

    With bus 7 shorted, bus 2 sees only the transformer, v_2 = j X_T i e^{j theta(v_2)}:
    the angle condition holds only for i_d = 0, and i_d (1.6 pu, a state of the 1 ms
    current loop) cannot jump.  Not a stiffness problem: the same fault runs in the fixed
    frame (slow test below).  The run used to stall in odeint for more than 10 minutes; the
    deadline (60 s, wall clock, generous for a loaded machine) catches a stall, the cause and
    time of the error show where it stopped.
    """
    sc = Scenario(events=parse_event(f"fault:bus=7,r={z},x={z},t=0.1,clear=0.2"), t_final=0.5)
    with deadline(60), pytest.raises(SimulationError) as err:
        simulate(wscc9_eta, sc, engine=engine)
    e = err.value
    assert e.cause == "no network solution" and e.t == pytest.approx(0.1) and e.engine == engine
    assert "bus 2" in str(e) and "voltage-aligned" in str(e)


def test_near_bolted_fault_ends_the_delayed_run_too(wscc9_eta):
    sc = Scenario(events=parse_event("fault:bus=7,r=1e-9,x=1e-9,t=0.1,clear=0.2"), t_final=0.3)
    with deadline(60), pytest.raises(SimulationError) as err:
        simulate_delayed(wscc9_eta, sc, {"remote": 0.0})      # no delay: the loop's own form
    assert err.value.cause == "no network solution" and err.value.t == pytest.approx(0.1)
    assert err.value.engine == "delayed" and "bus 2" in str(err.value)


def test_lost_network_solution_inside_a_segment_ends_the_integration(wscc9_eta):
    """Without simulate's check at the segment start, the integrator's own budget ends it."""
    cl = wscc9_eta
    fs = cl.fused()
    cl.plant.reset()
    fs.refresh_parameters(reseed=True)
    try:
        for ev in parse_event("fault:bus=7,r=1e-9,x=1e-9,t=0.1"):
            ev.apply(cl, cl.u0, cl.x0)
        fs.refresh_parameters()
        with deadline(60):
            tr = integrate(fs, cl.x0, cl.u0, (0.1, 0.2), np.linspace(0.1, 0.2, 11),
                           method="odeint", budget=Budget(max_unsolved=50))
    finally:
        cl.plant.reset()
        fs.refresh_parameters(reseed=True)
    assert not tr.stats.success
    assert "no solution at 50 successive evaluations" in tr.stats.message
    assert tr.stats.t_reached == pytest.approx(0.1, abs=1e-3)


@pytest.mark.slow
def test_the_same_fault_runs_in_the_fixed_frame():
    cl = build_closed_loop(wscc9_plant(frame="fixed"), IBRConfig(control="eta"))
    sc = Scenario(events=parse_event("fault:bus=7,r=1e-9,x=1e-9,t=0.1,clear=0.2"), t_final=0.5)
    # it is computed, and 0.3 s after clearing bus 2 has not recovered (flagged, not hidden)
    with pytest.warns(OperatingLimitWarning, match=r"\|v_2\| = 0\.4"):
        r = simulate(cl, sc, engine="fast")
    assert r.status == "out of bounds"
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    during = (r.time > 0.1) & (r.time < 0.2)
    assert np.all(np.hypot(y["v_7_d"], y["v_7_q"])[during] < 1e-7)   # |Z_f| |I| with I ~ pu


# --------------------------------------------------------------------------- 3. divergence
def test_unstable_pade_loop_is_flagged_and_stopped(eta_pade):
    """Rightmost eigenvalue +610 1/s; the run used to return |i_eta| = 81.5 pu, mu_h = 110."""
    with pytest.warns(OperatingLimitWarning), pytest.warns(DivergenceWarning,
                                                           match="linearly unstable"):
        r = simulate(eta_pade, load_step_scenario(t_final=5.0), engine="fast")
    lam_ref = rightmost_root(jacobians(eta_pade.sys, eta_pade.x0, eta_pade.u0,
                                       method="central-difference")[0],
                             np.zeros((eta_pade.x0.size,) * 2), 0.0)
    assert lam_ref.real > 600
    assert r.rightmost_eigenvalue == pytest.approx(lam_ref, rel=1e-5)  # analytic vs differences
    assert r.linearly_unstable and r.diverged and not r.normal and r.status == "diverged"
    assert r.time[-1] == r.t_stop < 5.0 and "divergence bound" in r.stop_reason
    # the run ends at the first sample outside the bound, and every earlier one is inside it
    movable = np.ones(eta_pade.x0.size, bool)
    movable[angle_states(eta_pade.fused().rhs, eta_pade.x0, eta_pade.u0)] = False
    rel = (np.abs(r.states - eta_pade.x0[:, None])
           / np.maximum(1, np.abs(eta_pade.x0))[:, None])[movable].max(axis=0)
    assert rel[-1] > r.bounds.state_bound >= rel[:-1].max()


def test_unstable_exact_delay_run_is_flagged(eta):
    """50 ms on the remote voltage at K_eta = 1: the run used to complete with diverged=False
    and the state 12-318 away from the equilibrium."""
    with pytest.warns(OperatingLimitWarning), pytest.warns(DivergenceWarning, match="diverged"):
        r = simulate_delayed(eta, load_step_scenario(t_final=3.0), {"remote": 0.05},
                             check_stability=False)
    assert isinstance(r, SimulationResult) and r.engine == "delayed"
    assert r.diverged and not r.normal and r.t_stop < 3.0 and r.time[-1] == r.t_stop
    assert "divergence bound" in r.stop_reason
    assert math.isnan(r.rightmost_eigenvalue.real) and not r.linearly_unstable


@pytest.mark.slow
def test_exact_delay_spectrum_at_start_matches_the_delay_gain_map(eta):
    from etadesign.analysis.linear import delayed_model
    from etadesign.studies import DELAY_PLACEMENTS

    with pytest.warns(DivergenceWarning, match="linearly unstable at t = 0"):
        r = simulate_delayed(eta, Scenario(t_final=0.1), {"remote": 0.05})
    signals, destinations = DELAY_PLACEMENTS["remote"]
    dm = delayed_model(eta, signals, 0.05, destinations=destinations)
    ref = rightmost_root(dm.A0, dm.A1, 0.05)
    assert ref.real > 0 and r.linearly_unstable
    assert r.rightmost_eigenvalue == pytest.approx(ref, rel=1e-4)


# --------------------------------------------------------------------------- 4. causes
@pytest.mark.parametrize("engine", ["fast", "python-control"])
def test_a_tiny_final_time_is_a_run_not_a_collapse(eta, engine):
    r = simulate(eta, Scenario(t_final=1e-300), engine=engine)
    np.testing.assert_array_equal(r.time, [0.0, 1e-300])
    np.testing.assert_allclose(r.states[:, -1], eta.x0, rtol=0, atol=1e-290)
    assert r.normal and r.outputs[r.output_labels.index("mu")][-1] == 0.0


# --------------------------------------------------------------------------- 5. bounds
def test_frequency_outside_its_band_at_the_end_is_flagged(eta):
    """+150 % of the load: the run ends at 52.3 Hz (measured), returned unflagged before."""
    with pytest.warns(OperatingLimitWarning) as rec:
        r = simulate(eta, load_step_scenario(fraction=1.5, t_final=30.0), engine="fast")
    assert not any(issubclass(w.category, DivergenceWarning) for w in rec)
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    f_h = y["omega_h"][-1] / (2 * math.pi)
    assert abs(f_h - 60.0) > 3.0                        # the final sample, from the outputs
    assert r.out_of_bounds and r.status == "out of bounds" and not r.normal
    assert any(s.startswith(f"f_h = {f_h:.4g} Hz") for s in r.bound_violations)
    assert not r.diverged and not r.linearly_unstable and r.time[-1] == 30.0


def test_collapse_with_a_runaway_integrator_is_flagged_both_ways(standard):
    """+400 % of the load (the total x5): the voltage-PI integrator winds up past the
    divergence bound (20 pu) at 12.3 s while the voltage falls below 0.5 pu and the
    frequency below 57 Hz (before: 53.5 Hz and 0.44 pu at 30 s, unflagged)."""
    with pytest.warns(SimulationWarning) as rec:
        r = simulate(standard, load_step_scenario(fraction=4.0, t_final=30.0), engine="fast")
    kinds = {w.category for w in rec if issubclass(w.category, SimulationWarning)}
    assert kinds == {DivergenceWarning, OperatingLimitWarning}
    assert r.diverged and "vpi_xi" in r.stop_reason and r.time[-1] == r.t_stop < 30.0
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    v_k = math.hypot(y["v_k_d"][-1], y["v_k_q"][-1])
    assert v_k < 0.5 and any(s.startswith(f"|v_k| = {v_k:.4g} pu") for s in r.bound_violations)
    assert r.out_of_bounds and r.status == "diverged"


@pytest.mark.slow
def test_collapsed_9bus_operating_point_is_flagged(wscc9_eta):
    with pytest.warns(OperatingLimitWarning, match="f_"):
        r = simulate(wscc9_eta, Scenario(events=parse_event("load:bus=5,scale=10,t=1"),
                                         t_final=30.0), engine="fast")
    assert r.out_of_bounds and not r.normal


# --------------------------------------------------------------------------- 6. the result
def test_normal_run_is_a_declared_time_response(eta):
    with warnings.catch_warnings():
        warnings.simplefilter("error", SimulationWarning)
        r = simulate(eta, load_step_scenario(t_final=3.0), engine="fast")
    assert isinstance(r, SimulationResult) and isinstance(r, ct.TimeResponseData)
    assert r.normal and r.status == "normal" and r.success and r.message == "normal"
    assert not (r.diverged or r.linearly_unstable or r.out_of_bounds)
    assert r.rightmost_eigenvalue.real < 0 and math.isnan(r.t_stop) and r.stop_reason == ""
    # the attributes callers use
    assert r.events == ["load step +0.504+0.000j pu at t = 1 s"]
    assert (r.engine, r.method, r.buses, r.ibr_bus, r.frame) == ("fast", "odeint", ("h", "k"),
                                                                  "h", "voltage")
    assert r.omega_o == pytest.approx(2 * math.pi * 60) and r.wall_time > 0
    assert isinstance(r.stats, IntegrationStats) and r.stats.success
    assert r.stats.n_rhs > 0 and r.stats.t_reached == 3.0
    assert r.outputs.shape == (len(r.output_labels), r.time.size)
    assert r.states.shape == (len(r.state_labels), r.time.size)
    assert r.run_record()["status"] == "normal"
    np.testing.assert_array_equal(r.output("mu"), r.outputs[r.output_labels.index("mu")])
    np.testing.assert_array_equal(r.state("plant_delta"),
                                  r.states[r.state_labels.index("plant_delta")])
    with pytest.raises(ValueError, match="no output 'nope'"):
        r.output("nope")
    back = pickle.loads(pickle.dumps(r))               # sweep workers send results back
    assert isinstance(back, SimulationResult) and back.stats.n_rhs == r.stats.n_rhs
    again = r(squeeze=True)                             # python-control's re-view
    assert isinstance(again, SimulationResult) and again.normal
    pd = pytest.importorskip("pandas")
    df = r.to_pandas()
    assert isinstance(df, pd.DataFrame) and "mu" in df.columns
