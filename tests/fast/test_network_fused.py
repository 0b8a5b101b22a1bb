"""The compiled full-network loop against the python-control loop, and events as data.

Both evaluate the one DAE form of the plant (:mod:`etadesign.plants.network_trace`): the
python-control plant through its lambdified expressions and Newton's method in Python, the
fused system through the compiled programs and the compiled iteration.  These tests check the
compiler and the two solvers (equal within 1e-10 relative at random states and inputs, before
and after events; Jacobians equal central differences; simulations of both engines agree
within their tolerances); the residual itself is checked against physics in
``tests/plants/test_network_residual.py``.  Events: a run maps (x, u, p) to new inputs and
parameters between segments and changes nothing it was given -- not the plant, not a block,
not the closed loop or its compiled form -- so a scenario run twice gives the same result.
"""

from __future__ import annotations

import copy
from functools import cache

import numpy as np
import pytest

from etadesign.fast import compile_system
from etadesign.fast.integrate import NoiseSpec, euler_maruyama
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import wscc9_plant
from etadesign.scenario import (
    BranchTrip,
    Fault,
    GeneratorTrip,
    LoadChange,
    LoadStep,
    RunParameters,
    Scenario,
    SetpointChange,
    run_parameters,
)
from etadesign.simulate import simulate

from .test_compile import _central_fd, _max_rel, _row_rel

CONFIGS = {
    "eta": dict(control="eta"),
    "standard": dict(control="standard"),
    "regfm_a1": dict(control="regfm_a1", source="voltage"),
    "original": dict(control="none", original=True),
    "eta_classical_zip": dict(control="eta", machine="classical", load_model="zip"),
}


@cache
def _loop(name: str):
    c = dict(CONFIGS[name])
    control = c.pop("control")
    source = c.pop("source", "current")
    plant = wscc9_plant(control_source=source, **c)
    cl = build_closed_loop(plant, IBRConfig(control=control))
    return cl, compile_system(cl.sys)


def _points(cl, n: int, seed: int, spread: float = 0.02):
    rng = np.random.default_rng(seed)
    return [(cl.x0 + spread * np.maximum(np.abs(cl.x0), 1.0) * rng.standard_normal(cl.x0.size),
             cl.u0 + rng.uniform(-0.1, 0.1, cl.sys.ninputs)) for _ in range(n)]


def _compare(cl, fs, pts) -> tuple[float, float]:
    f_fast = np.array([fs.rhs(x, u) for x, u in pts])
    f_ref = np.array([cl.sys.dynamics(0.0, x, u) for x, u in pts])
    y_fast = np.array([fs.out(x, u) for x, u in pts])
    y_ref = np.array([cl.sys.output(0.0, x, u) for x, u in pts])
    return _max_rel(f_fast, f_ref), _max_rel(y_fast, y_ref)


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow)
                                  if n == "eta_classical_zip" else n for n in CONFIGS])
def test_rhs_and_outputs_equal_the_network_plant(name):
    cl, fs = _loop(name)
    assert fs.algebraic is not None and fs.algebraic.nz == len(fs.z_symbols) > 0
    assert fs.output_labels == list(cl.sys.output_labels)
    assert np.max(np.abs(fs.rhs(cl.x0, cl.u0))) < 1e-8          # the plant's own tolerance
    ef, ey = _compare(cl, fs, _points(cl, 12, seed=1))
    assert ef < 1e-10 and ey < 1e-10, (name, ef, ey)
    assert fs.algebraic.n_fail == 0


@pytest.mark.parametrize("name", ["eta", "regfm_a1"])
def test_jacobians_equal_central_differences(name):
    cl, fs = _loop(name)
    for x, u in _points(cl, 2, seed=3):
        A, B = fs.linearize(x, u)
        A_fd = _central_fd(lambda z, u=u: cl.sys.dynamics(0.0, z, u), x)
        B_fd = _central_fd(lambda v, x=x: cl.sys.dynamics(0.0, x, v), u)
        assert _row_rel(A, A_fd) < 1e-6, name
        assert _row_rel(B, B_fd) < 1e-6, name
        # outside the compiled pattern the differences are rounding: the network is solved
        # by Newton's method to max|h| <= 1e-12 from a warm start, so a structural zero comes
        # out at ~1e-13 of its row (measured), not exactly 0
        outside = fs.jac_pattern_x.toarray() == 0
        row = np.max(np.abs(A_fd), axis=1, keepdims=True)
        assert np.all(np.abs(A_fd)[outside] <= 1e-10 * np.broadcast_to(row, A_fd.shape)[outside])


def test_out_many_equals_pointwise():
    cl, fs = _loop("eta")
    pts = _points(cl, 6, seed=2)
    X = np.column_stack([x for x, _ in pts])
    U = np.column_stack([u for _, u in pts])
    Y = fs.out_many(X, U)
    # each evaluation solves the network to max|h| <= 1e-12 from the previous solution, so the
    # two paths agree to the solve's tolerance as the outputs amplify it (the exact CF outputs
    # by up to ~100): 1e-10 (1 + |y|)
    for k, (x, u) in enumerate(pts):
        y = fs.out(x, u)
        assert np.all(np.abs(Y[:, k] - y) <= 1e-10 * (1.0 + np.abs(y)))


def test_equal_after_every_kind_of_event():
    cl, fs = _loop("eta")
    plant = cl.plant
    events = [lambda: plant.apply_fault(7, 0.03, 0.3),
              lambda: plant.trip_branch(5, 7),
              lambda: plant.apply_load_change(5, dp=0.5),
              lambda: plant.trip_generator("G3"),
              lambda: plant.trip_generator(plant.ibr_name)]
    try:
        for k, apply in enumerate(events):
            plant.reset()
            apply()
            fs.refresh_parameters()
            ef, ey = _compare(cl, fs, _points(cl, 4, seed=10 + k, spread=0.005))
            assert ef < 1e-10 and ey < 1e-10, (plant.events[-1], ef, ey)
    finally:
        plant.reset()
        fs.refresh_parameters(reseed=True)
    ef, ey = _compare(cl, fs, _points(cl, 3, seed=20))
    assert ef < 1e-10 and ey < 1e-10


def test_a_reseeded_evaluation_does_not_depend_on_earlier_ones():
    """``refresh_parameters(reseed=True)`` makes a run independent of earlier runs: after it,
    an evaluation at (x, u) gives the same bits whatever was evaluated before.  Reference: the
    evaluation from the restart point with no factors kept (chord flag cleared)."""
    cl, fs = _loop("eta")
    (x, u), = _points(cl, 1, seed=30)

    def evaluate():
        return np.concatenate([fs.rhs(x, u), fs.out(x, u), fs.jac_x(x, u).ravel()])

    try:
        fs.refresh_parameters(reseed=True)
        fs.algebraic.chord[:] = False
        ref = evaluate()
        for xh, uh in _points(cl, 3, seed=31, spread=0.1):
            fs.rhs(xh, uh)                       # an earlier evaluation elsewhere
            fs.refresh_parameters(reseed=True)
            np.testing.assert_array_equal(evaluate(), ref)
    finally:
        fs.refresh_parameters(reseed=True)
        fs.algebraic.chord[:] = False


def test_unsolvable_network_is_flagged():
    """A bolted fault at the IBR bus (1e-8 pu) collapses its voltage below 1e-6 pu:
    'solvable' drops in both evaluations."""
    cl, fs = _loop("eta")
    plant = cl.plant
    try:
        plant.apply_fault(2, 0.0, 1e-8)
        fs.refresh_parameters()
        y = dict(zip(fs.output_labels, fs.out(cl.x0, cl.u0), strict=True))
        y_ref = dict(zip(cl.sys.output_labels, cl.sys.output(0.0, cl.x0, cl.u0), strict=True))
        assert y["solvable"] == y_ref["solvable"] == 0.0
        assert y["v_h_mag"] == pytest.approx(y_ref["v_h_mag"], rel=1e-6)
    finally:
        plant.reset()
        fs.refresh_parameters(reseed=True)
    assert fs.out(cl.x0, cl.u0)[fs.index("solvable", "output")] == 1.0


def test_compiled_euler_maruyama_on_the_network():
    """Stochastic load noise: the compiled loop (chord iterations on the network) follows
    the Python loop (full Newton at every evaluation) to the network tolerance."""
    cl, fs = _loop("eta")
    noise = NoiseSpec(u_mean=cl.u0, input_sigma={"dG_load": 0.05, "dB_load": 0.02},
                      input_tau=0.1)
    py = euler_maruyama(fs, cl.x0, noise, 1e-3, 300, seed=5, compiled=False)
    co = euler_maruyama(fs, cl.x0, noise, 1e-3, 300, seed=5)
    assert co.stats.success and co.stats.method.endswith("/compiled")
    np.testing.assert_array_equal(co.u, py.u)
    assert np.max(np.abs(co.x - py.x)) < 1e-9
    assert np.max(np.abs(co.x - cl.x0[:, None])) > 1e-4          # the noise moved it


SCENARIOS = {
    "load_step": Scenario(events=(LoadStep(t=0.3, dP=0.16 * 3.15),), t_final=1.0),
    "fault": Scenario(events=(Fault(t=0.3, bus=7, r=0.03, x=0.3, clear=0.5),), t_final=1.0),
}


def _agree(name: str, sc: Scenario, tol: float) -> None:
    cl, _ = _loop(name)
    kw = dict(rtol=1e-7, atol=1e-9)
    fast = simulate(cl, sc, engine="fast", **kw)
    # LSODA for the reference too: python-control's BDF with its numerical Jacobian is
    # chaotic in cost on this loop (a 3e-16 change of one gain took it from 4.5k to 53k
    # right-hand sides), LSODA is not (8k)
    ref = simulate(cl, sc, engine="python-control", method="LSODA", **kw)
    assert fast.engine == "fast"
    lab = list(ref.output_labels)
    # per unit: absolute; rad/s (omega_meas, ~377): relative -- scaled by max(1, peak)
    for sig in ("v_2_d", "v_2_q", "P", "Q", "omega_coi", "omega_meas_2", "i_mag", "rho_2",
                "mu_2", "mu_meas_2"):
        i = lab.index(sig)
        scale = max(1.0, float(np.max(np.abs(ref.outputs[i]))))
        assert np.max(np.abs(fast.outputs[i] - ref.outputs[i])) < tol * scale, (name, sig)
    scale = np.maximum(1.0, np.max(np.abs(ref.states), axis=1))
    assert np.max(np.abs(fast.states - ref.states).T / scale) < 10 * tol


@pytest.mark.parametrize("study", list(SCENARIOS))
def test_both_engines_agree_on_the_eta_studies(study):
    _agree("eta", SCENARIOS[study], 1e-5)


SLOW_SCENARIOS = {
    "branch_trip": Scenario(events=(BranchTrip(t=0.5, from_bus=5, to_bus=7),), t_final=3.0),
    "generator_trip": Scenario(events=(GeneratorTrip(t=0.5, name="G3"),), t_final=3.0),
    **SCENARIOS,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["standard", "regfm_a1", "original", "eta_classical_zip"])
@pytest.mark.parametrize("study", list(SLOW_SCENARIOS))
def test_both_engines_agree_everywhere(name, study):
    _agree(name, SLOW_SCENARIOS[study], 1e-5)


EVENTS_SCENARIO = Scenario(events=(LoadChange(0.05, 5, dp=0.3),
                                   Fault(0.1, 7, 0.03, 0.3, clear=0.15),
                                   SetpointChange(0.2, "vpi", (("v_ref", 1.03),)),
                                   BranchTrip(0.25, 5, 7), GeneratorTrip(0.3, "G3")),
                           t_final=0.4, name="every kind of event")


def _snapshot(cl):
    """What a run must leave as it found it."""
    fs = cl.fused()
    plant = cl.plant
    return {"network": plant.network, "events": list(plant.events),
            "p_plant": plant.network_parameters().copy(),
            "blocks": {s.name: copy.deepcopy(getattr(s, "values", None))
                       for s in cl.sys.syslist},
            "syslist": [id(s) for s in cl.sys.syslist], "fused": id(fs),
            "params": fs.params.copy(),
            "p_fused": fs.algebraic.w[fs.algebraic.nu + fs.algebraic.nz:
                                      fs.algebraic.ok_idx].copy(),
            "x0": cl.x0.copy(), "u0": cl.u0.copy()}


def _same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert a[k] == b[k], k


@pytest.mark.parametrize("engine", ["fast",
                                    pytest.param("python-control", marks=pytest.mark.slow)])
def test_a_scenario_run_twice_is_identical_and_changes_nothing(engine):
    cl, _ = _loop("eta")
    before = _snapshot(cl)
    r1 = simulate(cl, EVENTS_SCENARIO, engine=engine, check_stability=False)
    _same(before, _snapshot(cl))
    r2 = simulate(cl, EVENTS_SCENARIO, engine=engine, check_stability=False)
    _same(before, _snapshot(cl))
    np.testing.assert_array_equal(r1.time, r2.time)
    np.testing.assert_array_equal(r1.states, r2.states)
    np.testing.assert_array_equal(r1.outputs, r2.outputs)
    # the events acted: the set point and the trips are in the trajectory
    y = dict(zip(r1.output_labels, r1.outputs, strict=True))
    assert abs(y["P_G3"][-1]) == 0.0 and abs(y["P_G3"][0]) > 0.5
    assert not hasattr(cl, "undo") or cl.undo == []


def test_event_maps_are_pure():
    """update() returns new (u, p) and leaves its arguments alone; the network state is a
    value the plant evaluates with, not a change of the plant."""
    cl, _ = _loop("eta")
    p0 = run_parameters(cl)
    assert p0 == RunParameters(network=cl.plant.nominal_network, blocks={})
    u0 = cl.u0.copy()
    u, p = LoadChange(1.0, 5, dp=0.3).update(cl, cl.x0, u0, p0)
    np.testing.assert_array_equal(u0, cl.u0)
    u, p = Fault(1.0, 7, 0.0, 0.1).update(cl, cl.x0, u, p)
    u, p = SetpointChange(1.0, "vpi", (("v_ref", 1.02),)).update(cl, cl.x0, u, p)
    assert p0.network == cl.plant.nominal_network and p0.blocks == {}
    assert dict(p.network.faults) == {7: 1 / 0.1j}
    assert p.blocks == {"vpi.v_ref": 1.02}
    assert cl.plant.network == cl.plant.nominal_network
    # the faulted network is a different parameter vector of the same plant
    sol = cl.plant.network_solution(network=p.network)
    assert abs(sol.v[cl.plant.case.bus_index[7]]) < 0.5 < abs(cl.plant.network_solution().v[
        cl.plant.case.bus_index[7]])
    with pytest.raises(ValueError, match="v_ref|range"):
        SetpointChange(1.0, "vpi", (("K_p", -1.0),)).update(cl, cl.x0, u, p)
