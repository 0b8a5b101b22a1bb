"""Run-time block parameters of the compiled model (``FusedSystem.with_params``, ``params=``).

References: a fresh compilation (cache off) of a loop *built* with the new values, and
python-control's own evaluation of that loop (``InterconnectedSystem._rhs``); central
differences for df/dp; the closed loop's own equilibrium check for a moved set point.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

import etadesign.fast
from etadesign.fast import EquilibriumError, compile_system
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.scenario import load_step_scenario
from etadesign.simulate import simulate

#: the 20 K_eta values of the sweep (within the Thevenin loop's stable range)
K_SWEEP = np.linspace(0.1, 2.0, 20)
#: a short load step: the step at 1 s and 4 s of its response
SCENARIO = load_step_scenario(t_final=5.0)


@cache
def _loop(k_eta: float = 1.0):
    return build_closed_loop(thevenin_plant(source="current"),
                             IBRConfig(control="eta", eta={"K_eta": float(k_eta)}))


@cache
def _fused():
    return compile_system(_loop().sys, cache=False)


def _fresh(k_eta: float):
    """The loop built with ``k_eta``, compiled from scratch (cache off)."""
    return compile_system(_loop(k_eta).sys, cache=False)


def _point(cl, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = cl.x0 + 0.02 * np.maximum(np.abs(cl.x0), 1.0) * rng.standard_normal(cl.x0.size)
    return x, cl.u0 + rng.uniform(-0.1, 0.1, cl.sys.ninputs)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_parameters_are_registers_named_block_dot_param():
    fs = _fused()
    cl = _loop()
    names = [p.name for p in cl.parameters()]
    assert set(fs.param_values) == set(names) and fs.baked_blocks == []
    eta = next(s for s in cl.sys.syslist if s.name == "eta")
    # a complex parameter is a _re/_im pair of registers
    i_re, i_im = fs.param_names.index("eta.Y_re"), fs.param_names.index("eta.Y_im")
    assert (fs.params[i_re], fs.params[i_im]) == (eta.values["Y"].real, eta.values["Y"].imag)
    assert fs.params[fs.param_names.index("eta.K_eta")] == eta.values["K_eta"] == 1.0
    info = {p.name: p for p in cl.parameters()}["eta.K_eta"]
    assert (info.value, info.low, info.range) == (1.0, 0.0, "[0, inf)")
    with pytest.raises(ValueError):
        fs.params[0] = 2.0                       # immutable: only with_params changes it


@pytest.mark.parametrize("k_eta", [0.5, 1.7])
def test_with_params_equals_a_fresh_compile_of_the_rebuilt_loop(k_eta):
    fs, ref = _fused(), _fresh(k_eta)
    moved = fs.with_params({"eta.K_eta": k_eta})
    assert moved.tapes["rhs"][0] is fs.tapes["rhs"][0]          # the same program
    cl_k = _loop(k_eta)
    for seed in range(5):
        x, u = _point(cl_k, seed)
        for f in ("rhs", "out", "jac_x", "jac_u"):
            assert _rel(getattr(moved, f)(x, u), getattr(ref, f)(x, u)) <= 1e-13, f
        # and python-control's sweep over the rebuilt loop's own block functions
        assert _rel(moved.rhs(x, u), cl_k.sys._rhs(0.0, x, u)) <= 1e-10
    # the original is unchanged
    x, u = _point(_loop(), 0)
    assert _rel(fs.rhs(x, u), _loop().sys._rhs(0.0, x, u)) <= 1e-10
    assert fs.param_values["eta.K_eta"] == 1.0


def test_parameter_sensitivity_against_central_differences():
    fs = _fused()
    x, u = _point(_loop(), 7)
    J = fs.jac_p(x, u)
    assert J.shape == (fs.nx, len(fs.param_names))
    for name, h in (("eta.K_eta", 1e-6), ("vpi.v_ref", 1e-7), ("eta.Y", 1e-5j),
                    ("droop.R", 1e-7)):
        v = fs.param_values[name]
        col = fs.param_names.index(name + ("_im" if isinstance(h, complex) else ""))
        fd = (fs.with_params({name: v + h}).rhs(x, u)
              - fs.with_params({name: v - h}).rhs(x, u)) / (2 * abs(h))
        assert np.max(np.abs(J[:, col] - fd)) <= 1e-6 * max(np.max(np.abs(fd)), 1.0), name


@pytest.mark.parametrize("mapping, error, words", [
    ({"eta.K_eta": -0.5}, ValueError, ["'K_eta'", "-0.5", "[0, inf)"]),
    ({"eta.K": 1.0}, ValueError, ["'eta.K'", "accepted", "eta.K_eta"]),
    ({"eta.K_eta": 1j}, TypeError, ["'K_eta'", "real"]),
    ({"eta.K_eta": math.nan}, ValueError, ["'K_eta'", "[0, inf)"]),
    ([("eta.K_eta", 1.0)], TypeError, ["mapping"]),
])
def test_bad_parameters_are_refused_before_anything_runs(mapping, error, words):
    fs = _fused()
    fs.reset_counters()
    with pytest.raises(error) as err:
        fs.with_params(mapping)
    assert all(w in str(err.value) for w in words), str(err.value)
    with pytest.raises(error) as err:
        simulate(_loop(), SCENARIO, engine="fast", params=mapping)
    assert all(w in str(err.value) for w in words), str(err.value)
    assert fs.n_rhs == fs.n_jac == 0


@pytest.mark.parametrize("mapping", [{"eta.K": 1.0}, {"eta.K_eta": -0.5},
                                     {"eta.K_eta": 0.5, "droop.R": -1.0}])
def test_bad_parameters_are_refused_before_the_loop_is_compiled(mapping):
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    with pytest.raises(ValueError, match="simulate: "):
        simulate(cl, SCENARIO, engine="fast", params=mapping)
    assert getattr(cl, "_fused", None) is None        # nothing was compiled


def test_params_on_the_python_control_engine_are_refused():
    with pytest.raises(ValueError, match="fast engine only"):
        simulate(_loop(), SCENARIO, params={"eta.K_eta": 0.5})


def test_a_moved_set_point_gets_its_own_equilibrium():
    cl = _loop()
    fs = _fused().with_params({"vpi.v_ref": 1.03})
    x, res = fs.equilibrium(cl.x0, cl.u0)
    assert res <= 1e-10 and np.max(np.abs(x - cl.x0)) > 1e-3
    # python-control's loop with that set point is at rest there too
    vpi = next(s for s in cl.sys.syslist if s.name == "vpi")
    old = vpi.set_parameters(v_ref=1.03)
    try:
        assert np.max(np.abs(cl.sys._rhs(0.0, x, cl.u0))) <= 1e-9
        assert cl.outputs(x)["v_h_d"] ** 2 + cl.outputs(x)["v_h_q"] ** 2 == \
            pytest.approx(1.03 ** 2, rel=1e-9)
    finally:
        vpi.set_parameters(**old)
    r = simulate(cl, SCENARIO, engine="fast", params={"vpi.v_ref": 1.03}, derived=False)
    np.testing.assert_allclose(r.states[:, 0], x, rtol=0, atol=1e-12)
    assert r.equilibrium_residual <= 1e-10 and r.params == {"vpi.v_ref": 1.03}


def test_an_unreachable_equilibrium_is_refused():
    cl = _loop()
    fs = _fused().with_params({"vpi.v_ref": 1.03})
    with pytest.raises(EquilibriumError, match="did not converge"):
        fs.equilibrium(cl.x0, cl.u0, maxit=1)


def _sweep(monkeypatch) -> list:
    """The 20 K_eta runs through ``params=``, asserting they cost one compilation."""
    cl = _loop()
    cl._fused = None
    calls = []
    real = etadesign.fast.compile_system
    monkeypatch.setattr(etadesign.fast, "compile_system",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    runs = [simulate(cl, SCENARIO, engine="fast", params={"eta.K_eta": float(k)},
                     derived=False, check_stability=False) for k in K_SWEEP]
    assert len(calls) == 1 and all(r.normal for r in runs)
    # K_eta changes nothing at rest: every run starts from the loop's own equilibrium
    assert all(np.array_equal(r.states[:, 0], cl.x0) for r in runs)
    # the runs differ from each other (the parameter acts)
    assert np.max(np.abs(runs[0].outputs - runs[19].outputs)) > 1e-3
    monkeypatch.setenv("ETADESIGN_CACHE", "0")      # the references compiled from scratch
    return runs


def _equal_to_the_rebuilt_loop(run, k_eta: float) -> None:
    ref = simulate(_loop(k_eta), SCENARIO, engine="fast", derived=False,
                   check_stability=False)
    assert np.array_equal(ref.time, run.time)
    scale = np.max(np.abs(ref.outputs), axis=1, keepdims=True) + 1e-12
    assert np.max(np.abs(run.outputs - ref.outputs) / scale) <= 1e-8


def test_a_k_eta_sweep_compiles_once_and_equals_a_rebuilt_loop(monkeypatch):
    runs = _sweep(monkeypatch)
    _equal_to_the_rebuilt_loop(runs[19], K_SWEEP[19])


@pytest.mark.slow
def test_a_k_eta_sweep_equals_20_rebuilt_loops(monkeypatch):
    runs = _sweep(monkeypatch)
    for run, k in zip(runs, K_SWEEP, strict=True):
        _equal_to_the_rebuilt_loop(run, k)


@pytest.mark.slow
def test_nine_bus_loop_with_params_equals_a_fresh_compile():
    """The network plant's DAE stays as it is; the controllers' parameters reach its
    residuals through the IBR's current, so the algebraic programs carry them too."""
    from etadesign.plants import wscc9_plant

    def loop(k: float):
        return build_closed_loop(wscc9_plant(control_source="current"),
                                 IBRConfig(control="eta", eta={"K_eta": k}))

    cl, cl_k = loop(1.0), loop(0.5)
    moved = compile_system(cl.sys, cache=False).with_params({"eta.K_eta": 0.5})
    ref = compile_system(cl_k.sys, cache=False)
    assert moved.baked_blocks == [] and moved.algebraic is not ref.algebraic
    for seed in range(3):
        x, u = _point(cl_k, seed)
        assert _rel(moved.rhs(x, u), ref.rhs(x, u)) <= 1e-13
        assert _rel(moved.out(x, u), ref.out(x, u)) <= 1e-13
        assert _rel(moved.jac_x(x, u), ref.jac_x(x, u)) <= 1e-12
        assert _rel(moved.rhs(x, u), cl_k.sys._rhs(0.0, x, u)) <= 1e-9


def test_printed_backend_reads_the_parameters_from_its_tuple():
    """The scalar-Python programs print each parameter as ``theta[i]``: one printing
    serves every value (the numpy backend executes it again with the new tuple)."""
    fs = compile_system(_loop().sys, backend="numpy")
    moved = fs.with_params({"eta.K_eta": 0.5})
    assert moved.sources is fs.sources and "theta[" in fs.sources["rhs"]
    assert "K_eta" not in fs.sources["rhs"]
    ref = _fresh(0.5)                    # the loop built with K_eta = 0.5, compiled afresh
    for seed in range(3):
        x, u = _point(_loop(0.5), seed)
        for f in ("rhs", "out", "jac_x", "jac_p"):
            assert _rel(getattr(moved, f)(x, u), getattr(ref, f)(x, u)) <= 1e-13, f


def test_params_survive_a_set_point_event_on_another_block():
    """A set-point event recompiles the loop (the blocks' values changed); the run's own
    parameters are applied again, except the ones the event sets."""
    from etadesign.scenario import Scenario, SetpointChange

    cl = _loop()
    droop = next(s for s in cl.sys.syslist if s.name == "droop")
    same = SetpointChange(t=0.5, block="droop", values=(("i_d0", droop.values["i_d0"]),))
    r = simulate(cl, Scenario(events=(same,), t_final=2.0), engine="fast",
                 params={"vpi.v_ref": 1.03}, derived=False)
    # at rest at the moved equilibrium throughout, to the solver's atol = 1e-8 (v_ref back
    # at 1.025 moves the states by more than 1e-3 in 1.5 s: the second run below)
    assert np.max(np.abs(r.states - r.states[:, :1])) <= 1e-6
    assert np.max(np.abs(r.states[:, 0] - cl.x0)) > 1e-3
    # an event on the overridden parameter itself takes over from its time on
    back = SetpointChange(t=0.5, block="vpi", values=(("v_ref", 1.025),))
    r = simulate(cl, Scenario(events=(back,), t_final=2.0), engine="fast",
                 params={"vpi.v_ref": 1.03}, derived=False)
    assert np.max(np.abs(r.states[:, -1] - r.states[:, 0])) > 1e-3
    assert cl.fused().param_values["vpi.v_ref"] == 1.025      # the loop is restored
