"""The one simulation driver: a run split at its events, one segment integrator.

:func:`run_segments` runs a closed loop through a scenario with a segment integrator
(:mod:`etadesign.simulation.segments`, :mod:`etadesign.simulation.delays`):

1. ``integrator.prepare``: the model at the run's parameters, the initial state (an
   equilibrium solved again when the run's parameters move it);
2. the checks at the start: the angle states (exempt from the divergence bound,
   :func:`~etadesign.simulation.checks.angle_states`) and the rightmost eigenvalue or root at
   the initial equilibrium (``rightmost``);
3. the segments between the events and the integrator's breakpoints: at an event, the event
   as data, ``update(cl, x, u, p) -> (u, p)`` (:func:`etadesign.scenario.event_update`), the
   new run-time parameters handed to the integrator (nothing is mutated or recompiled); the
   network's solvability checked at the start of the run and after every event; the segment
   integrated on the output grid; its samples checked (:class:`~etadesign.simulation.checks.
   Monitor`: the divergence bound stops the run, a non-finite state, a lost network solution
   or a solver failure raise :class:`~etadesign.simulation.result.SimulationError`; an
   integrator that checks every step reports its stop instead);
4. the derived outputs (exact CF and mu, :mod:`etadesign.simulation.outputs`), the operating
   bounds at the final sample (:func:`~etadesign.simulation.checks.check_run`) and the
   :class:`~etadesign.simulation.result.SimulationResult`, with its warning if flagged.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from etadesign.fast.integrate import IntegrationStats
from etadesign.ibr import ClosedLoop
from etadesign.scenario import RunParameters, Scenario, event_update, run_parameters
from etadesign.simulation.checks import (
    UNSTABLE_REAL_PART,
    Monitor,
    angle_states,
    check_run,
    no_solution_error,
)
from etadesign.simulation.outputs import derived_outputs
from etadesign.simulation.result import (
    OutputGrid,
    RunBounds,
    SimulationError,
    SimulationResult,
    output_grid,
    warn_flagged,
)
from etadesign.simulation.segments import SegmentIntegrator

__all__ = ["run_segments"]

#: The default output grid and bounds of a run.
_GRID, _BOUNDS = OutputGrid(), RunBounds()


def run_segments(cl: ClosedLoop, scenario: Scenario, integrator: SegmentIntegrator, *,
                 p: RunParameters | None = None, grid: OutputGrid | None = _GRID,
                 derived: bool = True, bounds: RunBounds = _BOUNDS,
                 rightmost: complex | Callable[[np.ndarray, np.ndarray], complex] | None = None,
                 owner: str = "simulate", title: str | None = None,
                 record: Mapping[str, Any] | None = None,
                 started: float | None = None) -> SimulationResult:
    """Run ``cl`` from its equilibrium through ``scenario`` with ``integrator`` (module
    docstring).

    Parameters
    ----------
    cl : ClosedLoop
    scenario : Scenario
    integrator : SegmentIntegrator
        The segment integrator (:class:`~etadesign.simulation.segments.SegmentIntegrator`).
    p : RunParameters, optional
        The run-time parameters at the start (default the loop's nominal ones).
    grid : OutputGrid or None
        Output samples of each segment; None: the integrator's own (its steps).
    derived : bool
        Add the exact CF and mu outputs (:func:`~etadesign.simulation.outputs.derived_outputs`).
    bounds : RunBounds
        The divergence bound and the operating bounds at the final sample.
    rightmost : complex or callable, optional
        The rightmost eigenvalue (or root) at the initial equilibrium, or a function of the
        initial state and model input that computes it; None: not checked (NaN).
    owner : str
        The name in messages and warnings.
    title : str, optional
        The result's title (default ``"<control>: <scenario>"``).
    record : mapping, optional
        Further declared fields of the result (``delays``, ``step``, ``params``,
        ``excitation``, ``seed``).
    started : float, optional
        ``time.perf_counter()`` when the caller started the run (the result's ``wall_time``
        counts from there: the model's compilation or loading included).

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationError
        The run cannot be computed (non-finite state, no network solution, solver failure,
        budget).
    """
    t_start = time.perf_counter() if started is None else started
    p_run = run_parameters(cl) if p is None else p
    engine, method = integrator.engine, integrator.method
    labels = list(integrator.output_labels)
    x, u = cl.x0.copy(), cl.u0.copy()
    x, u_model = integrator.prepare(x, u, p_run)
    x_init = x.copy()
    movable = np.ones(x.size, dtype=bool)
    movable[angle_states(integrator.rhs, x, u_model)] = False
    if callable(rightmost):
        lam = complex(rightmost(x, u_model)) if x.size else complex(math.nan, math.nan)
    else:
        lam = complex(math.nan, math.nan) if rightmost is None else complex(rightmost)
    integrator.set_parameters(p_run, reseed=True)   # the checks moved the warm start
    monitor = Monitor(x_init, movable, bounds.state_bound, integrator.state_labels, labels,
                      cl.buses, getattr(integrator, "v_range", None))
    ev_times = [ev.t for ev in scenario.events]
    brk = sorted(set(integrator.start(monitor, ev_times, scenario.t_final)) - set(ev_times))
    marks = sorted([(t, "event", i) for i, t in enumerate(ev_times)]
                   + [(t, "break", -1) for t in brk], key=lambda m: (m[0], m[1] != "event"))
    ends = [0.0] + [m[0] for m in marks] + [scenario.t_final]
    T, X, U, Y, DY = [], [], [], [], []
    stats: IntegrationStats | None = None
    stop_t, stop_reason = math.nan, ""
    try:
        for k in range(len(ends) - 1):
            t0, t1 = ends[k], ends[k + 1]
            after_event = k > 0 and marks[k - 1][1] == "event"
            if after_event:     # new inputs and run-time parameters, nothing mutated
                ev = scenario.events[marks[k - 1][2]]
                u, p_new = event_update(ev, cl, x, u, p_run)
                integrator.set_parameters(p_new)
                p_run = p_new
            u_model = integrator.begin(t0, x, u)
            if monitor.i_solv is not None and (k == 0 or after_event):
                y_start = integrator.out(x, u_model)    # the network before any step
                if not y_start[monitor.i_solv] >= 0.5:
                    raise no_solution_error(cl, labels, y_start, t0, engine)
            if t1 <= t0:
                continue
            seg = integrator.segment(t0, t1, x, u, None if grid is None
                                     else output_grid(t0, t1, grid))
            if seg.stats is not None:
                if stats is None:
                    stats = IntegrationStats(method=seg.stats.method)
                stats.add(seg.stats)
            tk, xk, uk, yk = seg.t[:seg.x.shape[1]], seg.x, seg.u, seg.y
            if integrator.checks_steps:
                stop_t, stop_reason = seg.stop_t, seg.stop_reason
            else:
                tk, xk, uk, yk, stop_t, stop_reason = _checked(monitor, tk, xk, uk, yk, owner,
                                                               engine, method, cl, labels)
            if not seg.ok and not stop_reason:
                cause = _cause(seg.message)
                raise SimulationError(
                    f"{owner} ({engine} engine, {method}): {cause} at t = {seg.t_reached:.6g}"
                    f" s in the segment [{t0:g}, {t1:g}] s: {seg.message}", t=seg.t_reached,
                    cause=cause, engine=engine)
            if derived:             # with this segment's equations: the derivative of y
                DY.append(integrator.output_rate(xk, uk))
            T.append(tk)
            X.append(xk)
            U.append(uk)
            Y.append(yk)
            x = xk[:, -1].copy()
            if stop_reason:
                break
        dy_end = DY[-1][:, -1] if derived else \
            integrator.output_rate(X[-1][:, -1:], U[-1][:, -1:])[:, 0]
    finally:                    # the compiled form back at the nominal network
        integrator.finish()
    t = np.concatenate(T)
    xs, us, ys = np.hstack(X), np.hstack(U), np.hstack(Y)
    extra, extra_labels = derived_outputs(cl, t, ys, np.hstack(DY), labels) if derived \
        else (np.zeros((0, t.size)), [])
    ny, nu = integrator.ny_loop, integrator.nu_loop
    omega_o = float(getattr(cl.plant, "values", {}).get("omega_o", math.nan))
    violations = check_run(cl.buses, labels, ys[:, -1], dy_end, omega_o, bounds)
    resp = SimulationResult(
        t, np.vstack([ys[:ny], us[nu:], extra]), xs, us[:nu],
        output_labels=labels[:ny] + list(integrator.extra_outputs) + extra_labels,
        state_labels=list(integrator.state_labels), input_labels=list(cl.sys.input_labels),
        sysname=cl.sys.name, title=title or f"{cl.config.control}: {scenario.name}",
        events=[ev.describe() for ev in scenario.events], engine=engine,
        method=integrator.method, buses=tuple(cl.buses), ibr_bus=cl.ibr_bus,
        frame=getattr(cl.plant, "frame", None), omega_o=omega_o,
        wall_time=time.perf_counter() - t_start, stats=stats, t_stop=stop_t,
        stop_reason=stop_reason, diverged=bool(stop_reason),
        linearly_unstable=bool(lam.real > UNSTABLE_REAL_PART), rightmost_eigenvalue=lam,
        out_of_bounds=bool(violations), bound_violations=violations, bounds=bounds,
        equilibrium_residual=getattr(integrator, "equilibrium_residual", math.nan),
        **dict(record or {}))
    warn_flagged(resp, owner, stacklevel=4)
    return resp


def _cause(msg: str) -> str:
    return ("non-finite state" if "not finite" in msg else
            "no network solution" if "no solution" in msg else
            "budget" if "budget" in msg else "solver")


def _checked(monitor: Monitor, tk: np.ndarray, xk: np.ndarray, uk: np.ndarray,
             yk: np.ndarray, owner: str, engine: str, method: str, cl: ClosedLoop,
             labels: list[str]) -> tuple:
    """The divergence bound, then the network's solvability, on a segment's samples: the
    samples up to a divergence and its stop time and reason; raises for a non-finite state
    or a sample without a network solution before it."""
    kd = monitor.first_divergence(xk)
    nonfinite = np.flatnonzero(~np.all(np.isfinite(xk), axis=0))
    if nonfinite.size and (kd < 0 or nonfinite[0] <= kd):
        tb = float(tk[nonfinite[0]])
        raise SimulationError(f"{owner} ({engine} engine, {method}): non-finite state "
                              f"at t = {tb:.6g} s", t=tb, cause="non-finite state",
                              engine=engine)
    bad = monitor.first_unsolved(yk)
    if bad >= 0 and (kd < 0 or bad <= kd):
        raise no_solution_error(cl, labels, yk[:, bad], float(tk[bad]), engine)
    if kd < 0:
        return tk, xk, uk, yk, math.nan, ""
    xk, uk, yk, tk = xk[:, :kd + 1], uk[:, :kd + 1], yk[:, :kd + 1], tk[:kd + 1]
    return tk, xk, uk, yk, float(tk[-1]), monitor.divergence_reason(xk[:, -1])
