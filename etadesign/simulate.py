"""Simulation of a closed loop through a scenario, split at its events.

The run is integrated piecewise between event times with
``control.input_output_response`` (the reference engine) or the compiled
engine (:mod:`etadesign.fast`), each event applied between segments with the
state carried over.  At an event time the result holds two samples, the left
and the right values of the algebraic signals.  The result is a
:class:`SimulationResult` (a ``control.TimeResponseData``) whose outputs are
the closed loop's outputs followed by derived signals:

* ``rho_<bus>``, ``omega_<bus>``: the exact CF of each bus voltage, from the
  directional derivative of the output map along the vector field,
  :math:`\\dot{\\bar v} = (\\partial \\bar v/\\partial x) f(x, u)` (central
  differences, step scaled to |f|), in 1/s and rad/s;
* ``mu_<bus>``, ``mu`` (exact) and ``mu_meas_<bus>``, ``mu_meas`` (measured
  by the 10 ms CF meters), cumulative; see :mod:`etadesign.metrics`.

What a run is, and what it is not
---------------------------------
A run that cannot be computed raises :class:`SimulationError` naming the
cause, the time reached and the engine: the solver reported a failure
(LSODA's return flag, the ``solve_ivp`` status, the fixed-step Newton
iteration), the state stopped being finite, the network equations have no
solution (at a segment start, at an output sample, or at many successive
evaluations inside a step), or the segment's :class:`~etadesign.fast.integrate.Budget`
(right-hand sides, wall time) ran out.  A run that can be computed but is not
a normal operating trajectory comes back flagged, with a warning:

* ``linearly_unstable``: the closed loop's rightmost eigenvalue at the initial
  equilibrium (structural zero modes, ``|s| < 1e-3`` rad/s, excluded) has a real
  part above ``1e-6`` 1/s (:class:`DivergenceWarning`);
* ``diverged``: a state left its divergence bound,
  :math:`|x_i - x_{0,i}| > b\\,\\max(1, |x_{0,i}|)` with ``b =
  RunBounds.state_bound`` (default 20), for every state but the angles (states
  along which the right-hand side is :math:`2\\pi`-periodic: a steady frequency
  offset makes them drift without bound in a normal run).  The run stops at
  the first such sample (``t_stop``, ``stop_reason``; :class:`DivergenceWarning`);
* ``out_of_bounds``: at the final sample a bus voltage magnitude is outside
  ``RunBounds.v_range`` (default 0.5-1.5 pu) or a bus frequency deviates from
  nominal by more than ``RunBounds.f_band`` (default 3 Hz): the run did not
  come back to an acceptable operating point (:class:`OperatingLimitWarning`).
  Only the final sample is judged: during a fault the voltages dip and the
  exact CF of an algebraic voltage spikes by design.

``result.normal`` is False for any of them (``result.status`` says which).

The driver and its parts
------------------------
:func:`simulate` is a thin call of the one driver,
:func:`etadesign.simulation.driver.run_segments`, with the segment integrator of the engine
(:class:`~etadesign.simulation.segments.PythonControlSegments`,
:class:`~etadesign.simulation.segments.CompiledSegments`); the delayed runs
(:func:`etadesign.studies.simulate_delayed`, :class:`~etadesign.simulation.delays.MethodOfSteps`)
and the stochastic runs (:func:`etadesign.studies.noise.simulate_load_noise`,
:class:`~etadesign.simulation.segments.EulerMaruyamaSegments`) call the same driver.  The
names of :mod:`etadesign.simulation` are importable from here as before: the result and its
grid and bounds (:mod:`~etadesign.simulation.result`), the checks
(:mod:`~etadesign.simulation.checks`), the derived outputs (:mod:`~etadesign.simulation.outputs`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

from etadesign.fast.integrate import IVP_METHODS, Budget, check_tolerances
from etadesign.ibr import ClosedLoop
from etadesign.scenario import Scenario, run_parameters
from etadesign.simulation.checks import (
    UNSTABLE_REAL_PART,
    ZERO_MODE_TOL,
    angle_states,
    check_run,
    no_solution_error,
    rightmost_mode,
    rightmost_of,
)
from etadesign.simulation.driver import run_segments
from etadesign.simulation.outputs import derived_outputs, output_rate
from etadesign.simulation.result import (
    DivergenceWarning,
    OperatingLimitWarning,
    OutputGrid,
    RunBounds,
    SimulationError,
    SimulationResult,
    SimulationWarning,
    output_grid,
    warn_flagged,
)
from etadesign.simulation.segments import (
    SHORT_SEGMENT,
    CompiledSegments,
    PythonControlSegments,
    network_registers,
)

__all__ = ["simulate", "SimulationError", "SimulationResult", "SimulationWarning",
           "DivergenceWarning", "OperatingLimitWarning", "RunBounds", "OutputGrid",
           "output_grid", "output_rate", "derived_outputs", "ENGINES",
           "DEFAULT_BUDGET", "UNSTABLE_REAL_PART",
           "ZERO_MODE_TOL", "SHORT_SEGMENT", "check_run", "angle_states", "rightmost_mode",
           "rightmost_of",
           "no_solution_error", "warn_flagged", "FAST_METHODS", "network_registers"]

ENGINES = ("python-control", "fast")
#: Solvers of the compiled engine (the fixed-step methods of
#: :func:`etadesign.fast.integrate.integrate` need a step, which a run does not take).
FAST_METHODS = ("odeint",) + IVP_METHODS

#: Default limits of one segment: right-hand sides, wall time (s), successive
#: evaluations without a network solution.  A 30 s 9-bus run spends about 9e3
#: right-hand sides in all; the two engines' 9-bus runs take 0.3-14 s.
DEFAULT_BUDGET = Budget(max_rhs=200_000, max_wall=300.0, max_unsolved=50)

#: The default output grid and bounds of a run.
_GRID, _BOUNDS = OutputGrid(), RunBounds()


def simulate(cl: ClosedLoop, scenario: Scenario, *, engine: str = "python-control",
             method: str | None = None, rtol: float = 1e-6, atol: float = 1e-8,
             grid: OutputGrid = _GRID, derived: bool = True,
             bounds: RunBounds = _BOUNDS, budget: Budget = DEFAULT_BUDGET,
             check_stability: bool = True,
             params: Mapping[str, Any] | None = None) -> SimulationResult:
    """Simulate ``cl`` from its equilibrium through ``scenario``.

    Parameters
    ----------
    cl : ClosedLoop
        Closed loop from :func:`etadesign.ibr.build_closed_loop`.
    scenario : Scenario
        Events and final time.
    engine : {"python-control", "fast"}
        ``"python-control"``: ``control.input_output_response`` on the
        interconnection (the reference).  ``"fast"``: the interconnection
        compiled into one right-hand side with its analytic Jacobian
        (:mod:`etadesign.fast`), same equations, same segments.
    method : str, optional
        Solver.  python-control engine: a ``solve_ivp`` method, default
        ``"BDF"`` (measured fastest on these stiff loops: 1 ms current loops
        beside a 50 s wash-out; LSODA with finite-difference Jacobians was
        4.5x slower on the 30 s eta load step).  Fast engine: default
        ``"odeint"`` (LSODA with the analytic Jacobian), or any method of
        :func:`etadesign.fast.integrate.integrate`.
    rtol, atol : float
        Solver tolerances, finite and > 0.
    grid : OutputGrid
        Output sampling.
    derived : bool
        Add the exact CF and mu of every bus and the measured mu (outputs
        ``rho_<bus>``, ``omega_<bus>``, ``mu_<bus>``, ``mu``, ...); they cost
        three evaluations per output sample.
    bounds : RunBounds
        Operating bounds judged at the final sample and the divergence bound
        (module docstring).
    budget : Budget
        Limits of each segment's integration (default :data:`DEFAULT_BUDGET`:
        2e5 right-hand sides, 300 s wall, 50 successive evaluations without a
        network solution).
    check_stability : bool
        Compute the rightmost eigenvalue at the initial equilibrium
        (``linearly_unstable``; one Jacobian, analytic on the compiled engine,
        central differences on python-control).
    params : mapping, optional
        Fast engine only: block parameters ``"<block>.<param>"`` -> value for this
        run (``cl.parameters()`` lists the names, units and ranges), applied to the
        loop's compiled model without compiling again
        (:meth:`~etadesign.fast.FusedSystem.with_params`).  When a value differs
        from the loop's, the equilibrium is solved again by Newton's method on the
        compiled model from ``cl.x0`` (``equilibrium_residual`` of the result).  A
        set-point event on one of these parameters overrides it from its time on.
        The python-control engine refuses ``params``: its blocks evaluate
        functions generated with their values substituted (build the loop with the
        values instead).

    Returns
    -------
    SimulationResult
        Named outputs, states and inputs, and the run's record: ``events``,
        ``engine``, ``method``, ``stats``, ``wall_time``, ``frame``,
        ``diverged``, ``linearly_unstable``, ``out_of_bounds``, ``status``,
        ``normal`` (see the class), ``params`` (the values given) and
        ``equilibrium_residual`` (max |dx/dt| at the initial state).  A flagged run also issues a
        :class:`DivergenceWarning` or :class:`OperatingLimitWarning`.

    Raises
    ------
    ValueError
        For a bad engine, tolerance, grid, bounds or budget, before any work;
        for ``params`` on the python-control engine, an unknown name or a value
        out of its range (the message names it and lists the accepted names or
        the range), before the run.
    etadesign.fast.EquilibriumError
        If ``params`` moves the equilibrium and Newton's method does not find it.
    SimulationError
        If the run cannot be computed (module docstring): solver failure,
        non-finite state, no network solution, budget exhausted.
    """
    if engine not in ENGINES:
        raise ValueError(f"simulate: parameter 'engine' = {engine!r} is not one of "
                         f"{list(ENGINES)}")
    accepted = FAST_METHODS if engine == "fast" else IVP_METHODS
    if method is not None and method not in accepted:
        raise ValueError(f"simulate: parameter 'method' = {method!r} is not one of "
                         f"{list(accepted)} (engine {engine!r})")
    rtol, atol = check_tolerances("simulate", rtol, atol)
    for name, v, kind in (("grid", grid, OutputGrid), ("bounds", bounds, RunBounds),
                          ("budget", budget, Budget)):
        if not isinstance(v, kind):
            raise TypeError(f"simulate: parameter {name!r} = {v!r} is not a {kind.__name__}")
    if params is not None and not isinstance(params, Mapping):
        raise TypeError(f"simulate: parameter 'params' = {params!r} is not a mapping of "
                        "'<block>.<param>' names to values")
    if params and engine != "fast":
        raise ValueError(f"simulate: parameter 'params' is supported on the fast engine only "
                         f"(engine='fast'), got engine={engine!r}: python-control's blocks "
                         "have their values substituted; build the loop with the values")
    overrides = dict(params or {})
    if overrides:                        # names and ranges, before anything is compiled
        from etadesign.fast.compile import check_param_overrides

        check_param_overrides(cl.sys, overrides)
    started = time.perf_counter()
    p_run = run_parameters(cl, overrides)   # the nominal network, the run's parameters
    method = method or ("odeint" if engine == "fast" else "BDF")
    if engine == "fast":
        integrator: Any = CompiledSegments(cl, method, rtol, atol, budget, params=overrides)
    else:
        integrator = PythonControlSegments(cl, method, rtol, atol, budget)
    return run_segments(
        cl, scenario, integrator, p=p_run, grid=grid, derived=derived, bounds=bounds,
        rightmost=(lambda x, u: rightmost_mode(integrator.jac_x(x, u))) if check_stability
        else None, owner="simulate", record={"params": overrides}, started=started)
