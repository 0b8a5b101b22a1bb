"""A loop that runs on the compiled engine is initialised on its compiled model.

``build_closed_loop(..., engine="fast")`` solves the equilibrium with the compiled model's
subsystem signals and right-hand side (:meth:`FusedSystem.signals`, :meth:`FusedSystem.rhs`),
loaded from the model cache when it is there; the python-control engine keeps python-control's
public evaluations.  Checked here:

* on a warm cache, building such a loop and running it on the compiled engine generates no
  numeric function of any block or of the network plant: ``sympy.lambdify`` and the network
  plant's DAE form (``NetworkPlant.algebraic_trace``) are patched to raise;
* the two equilibria are the same point to the rounding of the evaluations: the same
  Gauss-Seidel rule from the same seed, the inputs of each block evaluated by two programs
  generated from the same traces.  Largest differences measured (scaled by max(1, |x|)):
  Thevenin eta loop 3.3e-12 (the eta wash-out state ``eta_w_d``, whose value at the
  equilibrium is rounding: 3.1e-12 against -1.6e-13), Standard 7.4e-15, REGFM_A1 2.7e-15;
  9-bus eta loop 1.1e-11 (``eta_w_q``; the network's Newton solve stops at 1e-12).
  Asserted at 1e-10, a tenth of the equilibrium tolerance;
* the residual of the compiled path is the compiled model's own max |dx/dt|, and the point is
  an equilibrium of the python-control evaluation too (below the tolerance 1e-9);
* a fresh ``etadesign simulate`` process on a warm cache builds its loop, runs it and writes
  its files without ``sympy.lambdify``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import sympy

from blocks.core import Block
from etadesign.ibr import INIT_ENGINES, IBRConfig, build_closed_loop, initialise
from etadesign.plants import thevenin_plant, wscc9_plant
from etadesign.plants.network import NetworkPlant
from etadesign.scenario import LoadChange, Scenario, load_step_scenario
from etadesign.simulate import simulate


def _refuse(name: str):
    def refuse(*args, **kwargs):
        raise AssertionError(f"{name} called on a warm compiled-engine build or run")
    return refuse


def _no_numeric_generation(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sympy, "lambdify", _refuse("sympy.lambdify"))
    monkeypatch.setattr(NetworkPlant, "algebraic_trace", _refuse("NetworkPlant.algebraic_trace"))


def _scaled(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


def test_a_warm_thevenin_loop_is_built_and_run_without_generating_functions(monkeypatch):
    ref = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), engine="fast")  # the cache
    _no_numeric_generation(monkeypatch)
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), engine="fast")
    assert cl.fused().stats.cache == "hit"
    resp = simulate(cl, load_step_scenario(t_final=2.0), engine="fast")
    assert resp.normal and resp.engine == "fast"
    monkeypatch.undo()
    assert _scaled(cl.x0, ref.x0) < 1e-10
    assert cl.residual == float(np.max(np.abs(cl.fused().rhs(cl.x0, cl.u0))))
    assert np.max(np.abs(ref.rhs(cl.x0))) < 1e-9      # an equilibrium of either model


def test_a_point_the_rule_leaves_above_tolerance_is_polished_by_newton(monkeypatch):
    """The droop filter's steady-state rule made 1e-6 wrong: on the compiled model Newton's
    method with the exact Jacobian brings the point back to the equilibrium; the
    python-control path, which has no such step, refuses the point."""
    ref = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), engine="fast")
    rule = Block.initial_state

    def off_by_1e_6(self, u):
        x = rule(self, u)
        return x + 1e-6 if self.name == "droop" else x

    monkeypatch.setattr(Block, "initial_state", off_by_1e_6)
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), engine="fast")
    assert cl.residual < 1e-9
    assert _scaled(cl.x0, ref.x0) < 1e-10
    with pytest.raises(RuntimeError, match=r"no equilibrium; max \|dx/dt\| = 0\.001 at "
                       "state 'inner_i_d'"):          # 1e-6 of current through the 1 ms lag
        build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))


@pytest.mark.slow
@pytest.mark.parametrize("control", ["standard", "eta"])
def test_the_classical_machine_loops_start_from_one_point(control):
    """The 9-bus loops with classical machines: where the compiled network solve (stopped at
    max|h| <= 1e-12) left the block rule 2.2e-9 above the tolerance on an earlier network
    residual, the Newton polish brings it below."""
    pc = build_closed_loop(wscc9_plant(machine="classical"), IBRConfig(control=control))
    fast = build_closed_loop(wscc9_plant(machine="classical"), IBRConfig(control=control),
                             engine="fast")
    assert fast.residual < 1e-9 and np.max(np.abs(pc.rhs(fast.x0))) < 1e-9
    assert _scaled(fast.x0, pc.x0) < 1e-10


@pytest.mark.slow
@pytest.mark.parametrize("control", ["standard", "regfm_a1"])
def test_the_two_engines_start_from_one_point(control):
    source = "voltage" if control == "regfm_a1" else "current"
    pc = build_closed_loop(thevenin_plant(source=source), IBRConfig(control=control))
    fast = build_closed_loop(thevenin_plant(source=source), IBRConfig(control=control),
                             engine="fast")
    assert _scaled(fast.x0, pc.x0) < 1e-10
    assert fast.residual < 1e-9 and np.max(np.abs(pc.rhs(fast.x0))) < 1e-9


def test_the_engine_is_checked_before_any_work():
    assert INIT_ENGINES == ("python-control", "fast")
    with pytest.raises(ValueError, match=r"'engine' = 'numba'.*\['python-control', 'fast'\]"):
        build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), engine="numba")
    with pytest.raises(ValueError, match=r"initialise: parameter 'engine' = 'auto'"):
        initialise(None, engine="auto")            # before the loop is looked at


@pytest.mark.slow
def test_a_warm_9_bus_loop_is_built_and_run_without_generating_functions(monkeypatch):
    ref = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))
    build_closed_loop(wscc9_plant(), IBRConfig(control="eta"), engine="fast")     # the cache
    _no_numeric_generation(monkeypatch)
    cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"), engine="fast")
    assert cl.fused().stats.cache == "hit"
    sc = Scenario(events=(LoadChange(t=0.5, bus=5, scale=1.2),), t_final=1.0, name="warm")
    resp = simulate(cl, sc, engine="fast")
    assert resp.normal
    monkeypatch.undo()
    assert _scaled(cl.x0, ref.x0) < 1e-10
    assert cl.residual < 1e-9 and np.max(np.abs(ref.rhs(cl.x0))) < 1e-9


@pytest.mark.slow
def test_a_fresh_simulate_process_on_a_warm_cache_generates_no_function(tmp_path):
    """From the closed loop's build to the exit of ``etadesign simulate``: no ``lambdify``
    (the plant's constructor, before it, is the plant's own business: it may generate the
    machines' Norton admittances)."""
    args = ["simulate", "--case", "wscc9", "--control", "eta", "--event",
            "load:bus=5,scale=1.2,t=0.5", "--tf", "1", "--out", str(tmp_path / "run")]
    code = textwrap.dedent(f"""
        import sys
        import sympy
        import etadesign.ibr as ibr
        from etadesign.cli import main
        build = ibr.build_closed_loop
        def refuse(*a, **k):
            raise AssertionError("sympy.lambdify called")
        def patched_build(*a, **k):         # from here on, nothing may be generated
            if sys.argv[1] == "patched":
                sympy.lambdify = refuse
            return build(*a, **k)
        ibr.build_closed_loop = patched_build
        sys.exit(main({args!r}))
        """)
    env = dict(os.environ)
    for mode in ("fill", "patched"):         # the first process fills the cache
        res = subprocess.run([sys.executable, "-c", code, mode], env=env, capture_output=True,
                             text=True, timeout=900)
        assert res.returncode == 0, res.stderr[-3000:]
    assert "mu =" in res.stdout
