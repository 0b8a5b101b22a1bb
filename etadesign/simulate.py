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
"""

from __future__ import annotations

import copy
import math
import time as _time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from types import SimpleNamespace
from typing import Any

import control as ct
import numpy as np

from etadesign.fast.differences import central_jacobians
from etadesign.fast.integrate import (
    IVP_METHODS,
    Budget,
    BudgetedRHS,
    BudgetExceeded,
    check_tolerances,
)
from etadesign.ibr import ClosedLoop
from etadesign.metrics import complex_frequency, cumulative_mu, log_voltage
from etadesign.scenario import RunParameters, Scenario, event_update, run_parameters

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
#: Real part (1/s) above which the initial equilibrium counts as linearly unstable.
UNSTABLE_REAL_PART = 1e-6
#: Eigenvalues of magnitude below this (rad/s) are the structural zero modes (README).
ZERO_MODE_TOL = 1e-3
#: Segments shorter than this (s) take one explicit Euler step instead of the solver
#: (its error, |J| |f| h^2 / 2, is below 1e-12 for |J| |f| < 1e6 1/s^2).
SHORT_SEGMENT = 1e-9


class SimulationError(RuntimeError):
    """A run could not be computed: the message names the cause, the time and the engine.

    Attributes
    ----------
    t : float
        Time reached (s; NaN if unknown).
    cause : str
        ``"solver"``, ``"non-finite state"``, ``"no network solution"``,
        ``"budget"`` or ``"segment"``.
    engine : str
    """

    def __init__(self, message: str, *, t: float = math.nan, cause: str = "",
                 engine: str = "") -> None:
        super().__init__(message)
        self.t, self.cause, self.engine = t, cause, engine


class SimulationWarning(UserWarning):
    """A run came back, but not as a normal operating trajectory."""


class DivergenceWarning(SimulationWarning):
    """The run diverged (a state left its bound) or its initial equilibrium is unstable."""


class OperatingLimitWarning(SimulationWarning):
    """The run ended with a bus voltage or frequency outside the operating bounds."""


def _positive(owner: str, name: str, v: Any, *, zero: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
            or not math.isfinite(v) or v < 0 or (v == 0 and not zero):
        rng = "[0, inf)" if zero else "(0, inf)"
        raise ValueError(f"{owner}: parameter {name!r} = {v!r} is outside the accepted range "
                         f"{rng} s")
    return float(v)


@dataclass(frozen=True)
class OutputGrid:
    """Output sampling after each event: fine first, coarser later (s).

    ``fine``, ``medium``, ``coarse``: sample spacings, finite and > 0;
    ``fine_span``, ``medium_span``: how long after each event they apply,
    finite and >= 0.
    """

    fine: float = 1e-4
    fine_span: float = 0.02
    medium: float = 1e-3
    medium_span: float = 0.5
    coarse: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("fine", "medium", "coarse"):
            _positive("OutputGrid", name, getattr(self, name))
        for name in ("fine_span", "medium_span"):
            _positive("OutputGrid", name, getattr(self, name), zero=True)


@dataclass(frozen=True)
class RunBounds:
    """Where a run stops being a normal operating trajectory (module docstring).

    Attributes
    ----------
    v_range : (float, float)
        Accepted bus voltage magnitudes at the final sample (pu), ``0 <= low < high``.
        Default 0.5-1.5 pu: outside it a bus has collapsed or is over-excited far
        beyond any ride-through curve.
    f_band : float
        Accepted deviation of every bus frequency from nominal at the final
        sample (Hz, > 0).  Default 3 Hz (57-63 Hz at 60 Hz): beyond it
        generators trip and load shedding has long acted.
    state_bound : float
        Divergence bound, relative: a state with
        :math:`|x_i - x_{0,i}| > b \\max(1, |x_{0,i}|)` (angles excluded) ends the
        run as diverged (> 0; default 20, ten times the largest relative
        excursion of the studies' normal runs, 2.7 on the 9-bus fault).
    """

    v_range: tuple[float, float] = (0.5, 1.5)
    f_band: float = 3.0
    state_bound: float = 20.0

    def __post_init__(self) -> None:
        lo_hi = self.v_range
        ok = (isinstance(lo_hi, (tuple, list)) and len(lo_hi) == 2
              and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                      and math.isfinite(v) for v in lo_hi) and 0 <= lo_hi[0] < lo_hi[1])
        if not ok:
            raise ValueError(f"RunBounds: parameter 'v_range' = {lo_hi!r}; accepted: "
                             "(low, high) pu with 0 <= low < high, finite")
        for name in ("f_band", "state_bound"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"RunBounds: parameter {name!r} = {v!r} is outside the "
                                 "accepted range (0, inf)")


class SimulationResult(ct.TimeResponseData):
    """A simulated run: a ``control.TimeResponseData`` with the run's record.

    Outputs, states and inputs by name as in python-control (``outputs``,
    ``output_labels``, ``to_pandas()``, ...).  ``success`` is True (a run
    the solver could not complete raises :class:`SimulationError`);
    ``message`` is the status text.

    Attributes
    ----------
    events : list of str
        Descriptions of the scenario's events.
    engine, method : str
        ``"python-control"``, ``"fast"`` or ``"delayed"``, and the solver.
    buses : tuple of str
    ibr_bus : str or None
    frame : str or None
        The IBR synchronisation frame.
    omega_o : float
        Nominal angular frequency (rad/s).
    wall_time : float
        Wall time of the run (s).
    stats : IntegrationStats or None
        Solver work summed over the segments (the compiled engines; None for
        python-control, whose ``input_output_response`` does not return it).
    t_stop : float
        Where a stopped run stopped (s); NaN when it reached ``t_final``.
    stop_reason : str
        Why it stopped ("" when it reached ``t_final``).
    diverged : bool
        A state left the divergence bound (:class:`RunBounds`) or, for the
        delayed runs, a voltage left ``v_bounds`` or the implicit step failed.
    linearly_unstable : bool
        The rightmost eigenvalue at the initial equilibrium has a real part
        above :data:`UNSTABLE_REAL_PART` (structural zero modes excluded).
    rightmost_eigenvalue : complex
        That eigenvalue (1/s); NaN when not computed.
    out_of_bounds : bool
        A bus voltage or frequency at the final sample is outside the bounds.
    bound_violations : tuple of str
        Which (signal, value, bound), readable.
    bounds : RunBounds
    delays : dict or None
        Delayed runs: source signal -> delay (s).
    step : float
        Delayed runs: the largest step (s); NaN otherwise.
    """

    def __init__(self, time: np.ndarray, outputs: np.ndarray, states: np.ndarray,
                 inputs: np.ndarray, *, output_labels: Sequence[str],
                 state_labels: Sequence[str], input_labels: Sequence[str], sysname: str,
                 title: str, events: Sequence[str] = (), engine: str = "", method: str = "",
                 buses: Sequence[str] = (), ibr_bus: str | None = None,
                 frame: str | None = None, omega_o: float = math.nan,
                 wall_time: float = math.nan, stats: Any = None, t_stop: float = math.nan,
                 stop_reason: str = "", diverged: bool = False,
                 linearly_unstable: bool = False,
                 rightmost_eigenvalue: complex = complex(math.nan, math.nan),
                 out_of_bounds: bool = False, bound_violations: Sequence[str] = (),
                 bounds: RunBounds | None = None, delays: dict | None = None,
                 step: float = math.nan) -> None:
        super().__init__(time, outputs, states, inputs, output_labels=list(output_labels),
                         state_labels=list(state_labels), input_labels=list(input_labels),
                         sysname=sysname, title=title, issiso=False, squeeze=False,
                         success=True)
        self.events = list(events)
        self.engine, self.method = engine, method
        self.buses, self.ibr_bus = tuple(buses), ibr_bus
        self.frame, self.omega_o = frame, float(omega_o)
        self.wall_time = float(wall_time)
        self.stats = stats
        self.t_stop, self.stop_reason = float(t_stop), stop_reason
        self.diverged = bool(diverged)
        self.linearly_unstable = bool(linearly_unstable)
        self.rightmost_eigenvalue = complex(rightmost_eigenvalue)
        self.out_of_bounds = bool(out_of_bounds)
        self.bound_violations = tuple(bound_violations)
        self.bounds = bounds if bounds is not None else RunBounds()
        self.delays = delays
        self.step = float(step)
        self.message = self.status_text()

    def output(self, name: str) -> np.ndarray:
        """Samples of the output ``name`` (``ValueError`` naming the outputs if absent)."""
        if name not in self.output_labels:
            raise ValueError(f"SimulationResult: no output {name!r}; outputs: "
                             f"{list(self.output_labels)}")
        return self.outputs[list(self.output_labels).index(name)]

    def state(self, name: str) -> np.ndarray:
        """Samples of the state ``name`` (``ValueError`` naming the states if absent)."""
        if name not in self.state_labels:
            raise ValueError(f"SimulationResult: no state {name!r}; states: "
                             f"{list(self.state_labels)}")
        return self.states[list(self.state_labels).index(name)]

    @property
    def normal(self) -> bool:
        """True for a normal operating trajectory: not diverged, not linearly
        unstable, inside the operating bounds at the end."""
        return not (self.diverged or self.linearly_unstable or self.out_of_bounds)

    @property
    def status(self) -> str:
        """``"normal"``, ``"diverged"``, ``"linearly unstable"`` or ``"out of bounds"``
        (the first that applies, in that order of severity)."""
        if self.diverged:
            return "diverged"
        if self.linearly_unstable:
            return "linearly unstable"
        if self.out_of_bounds:
            return "out of bounds"
        return "normal"

    def status_text(self) -> str:
        """One line: the status and its reasons."""
        parts = []
        if self.diverged:
            parts.append(f"diverged at t = {self.t_stop:.6g} s ({self.stop_reason})")
        if self.linearly_unstable:
            lam = self.rightmost_eigenvalue
            parts.append(f"linearly unstable at t = 0 (rightmost eigenvalue "
                         f"{lam.real:.4g}{lam.imag:+.4g}j 1/s)")
        if self.out_of_bounds:
            parts.append("out of the operating bounds at the end: "
                         + "; ".join(self.bound_violations))
        return "; ".join(parts) if parts else "normal"

    def run_record(self) -> dict[str, Any]:
        """The status fields as plain JSON-ready values."""
        lam = self.rightmost_eigenvalue
        return {"status": self.status, "normal": self.normal, "diverged": self.diverged,
                "linearly_unstable": self.linearly_unstable,
                "rightmost_eigenvalue": None if math.isnan(lam.real) else [lam.real, lam.imag],
                "out_of_bounds": self.out_of_bounds,
                "bound_violations": list(self.bound_violations),
                "t_stop_s": None if math.isnan(self.t_stop) else self.t_stop,
                "stop_reason": self.stop_reason, "engine": self.engine,
                "method": self.method, "wall_time_s": self.wall_time}


def output_grid(t0: float, t1: float, grid: OutputGrid = OutputGrid()) -> np.ndarray:
    """Sample times of a segment [t0, t1] (both ends included)."""
    parts = [np.arange(t0, min(t1, t0 + grid.fine_span), grid.fine),
             np.arange(t0 + grid.fine_span, min(t1, t0 + grid.medium_span), grid.medium),
             np.arange(t0 + grid.medium_span, t1, grid.coarse), [t1]]
    t = np.concatenate(parts)
    return np.unique(t[(t >= t0) & (t <= t1)])


# --------------------------------------------------------------------------- checks
def angle_states(rhs: Callable[[np.ndarray, np.ndarray], np.ndarray], x0: np.ndarray,
                 u0: np.ndarray, tol: float = 1e-8) -> np.ndarray:
    """Indices of the states along which ``rhs`` is 2 pi-periodic at ``(x0, u0)`` (angles).

    A steady frequency offset makes such a state drift without bound in a
    normal run, so the divergence bound does not apply to it.
    """
    f0 = np.asarray(rhs(x0, u0), dtype=float)
    scale = tol * (1.0 + float(np.max(np.abs(f0)))) if f0.size else tol
    out = []
    for i in range(x0.size):
        x = x0.copy()
        x[i] += 2 * math.pi
        if np.max(np.abs(np.asarray(rhs(x, u0), dtype=float) - f0)) <= scale:
            out.append(i)
    return np.asarray(out, dtype=int)


def rightmost_of(roots: np.ndarray, zero_tol: float = ZERO_MODE_TOL) -> complex:
    """The root of largest real part, the structural zero modes (``|s| < zero_tol``) left out.

    NaN when only zero modes (or none) are left.  The one rule of the stability verdicts:
    of a run's start (:func:`rightmost_mode`) and of the delayed loops
    (:func:`etadesign.analysis.delay_gain.rightmost_root`).
    """
    roots = np.asarray(roots)
    roots = roots[np.abs(roots) >= zero_tol]
    if not roots.size:
        return complex(math.nan, math.nan)
    return complex(roots[np.argmax(roots.real)])


def rightmost_mode(A: np.ndarray, zero_tol: float = ZERO_MODE_TOL) -> complex:
    """Rightmost eigenvalue of ``A``, the structural zero modes (``|s| < zero_tol``) excluded
    (:func:`rightmost_of`); NaN when only zero modes are left."""
    if A.size == 0:
        return complex(math.nan, math.nan)
    return rightmost_of(np.linalg.eigvals(A), zero_tol)


def _divergence(xs: np.ndarray, x0: np.ndarray, movable: np.ndarray, b: float) -> int:
    """First sample (column) where a finite non-angle state leaves its bound; -1 if none."""
    if not movable.any():
        return -1
    scale = b * np.maximum(1.0, np.abs(x0[movable]))
    with np.errstate(invalid="ignore"):
        bad = np.any(np.abs(xs[movable] - x0[movable, None]) > scale[:, None], axis=0)
    return int(np.argmax(bad)) if bad.any() else -1


def check_run(buses: Sequence[str], labels: Sequence[str], y_end: np.ndarray,
              dy_end: np.ndarray, omega_o: float, bounds: RunBounds) -> list[str]:
    """Operating-bound violations at the final sample (module docstring), readable.

    Parameters
    ----------
    buses : sequence of str
        Buses with outputs ``v_<bus>_d``, ``v_<bus>_q``.
    labels : sequence of str
        Output labels of ``y_end``.
    y_end, dy_end : ndarray
        Outputs and their time derivatives at the final sample.
    omega_o : float
        Nominal angular frequency (rad/s).
    bounds : RunBounds
    """
    out = []
    lo, hi = bounds.v_range
    f_o = omega_o / (2 * math.pi)
    for b in buses:
        jd, jq = labels.index(f"v_{b}_d"), labels.index(f"v_{b}_q")
        v = math.hypot(y_end[jd], y_end[jq])
        if not lo <= v <= hi:
            out.append(f"|v_{b}| = {v:.4g} pu outside [{lo:g}, {hi:g}] pu")
        if v > 0 and math.isfinite(omega_o):
            _, w = complex_frequency(np.array([y_end[jd]]), np.array([y_end[jq]]),
                                     np.array([dy_end[jd]]), np.array([dy_end[jq]]), omega_o)
            f = float(w[0]) / (2 * math.pi)
            if not abs(f - f_o) <= bounds.f_band:
                out.append(f"f_{b} = {f:.4g} Hz outside {f_o:g} +- {bounds.f_band:g} Hz")
    return out


def no_solution_error(cl: ClosedLoop, labels: Sequence[str], y: np.ndarray, t: float,
                      engine: str) -> SimulationError:
    """The error for a sample where the network has no solution, with what is known there.

    ``y``: the outputs (``labels``) at the best iterate of the network solve.
    """
    lab = list(labels)
    mags = {b: math.hypot(y[lab.index(f"v_{b}_d")], y[lab.index(f"v_{b}_q")])
            for b in cl.buses if f"v_{b}_d" in lab}
    where = ""
    if mags:
        low = min(mags, key=mags.get)
        where = f"; at the best iterate the lowest bus voltage is |v_{low}| = {mags[low]:.3g} pu"
    has_ibr = getattr(cl.config, "control", "none") != "none"
    vh = mags.get(cl.ibr_bus)
    if has_ibr and vh is not None and vh <= 1e-6:
        cause = f"the IBR bus {cl.ibr_bus} voltage vanishes (|v| = {vh:.3g} pu)"
    elif has_ibr and getattr(cl.plant, "frame", None) == "voltage":
        cause = (f"the network equations have no solution with the IBR's voltage-aligned "
                 f"(ideal-PLL) current at bus {cl.ibr_bus} (|v_{cl.ibr_bus}| = "
                 f"{vh if vh is not None else math.nan:.3g} pu): the angle condition of that "
                 "frame has no root, e.g. active current pushed into a reactive path behind "
                 "a low-impedance fault, or voltage collapse")
    else:
        cause = "the network equations have no solution (voltage collapse)"
    return SimulationError(f"simulate ({engine} engine): no network solution at t = {t:.6g} s: "
                           f"{cause}{where}", t=t, cause="no network solution", engine=engine)


# --------------------------------------------------------------------------- driver
def simulate(cl: ClosedLoop, scenario: Scenario, *, engine: str = "python-control",
             method: str | None = None, rtol: float = 1e-6, atol: float = 1e-8,
             grid: OutputGrid = OutputGrid(), derived: bool = True,
             bounds: RunBounds = RunBounds(), budget: Budget = DEFAULT_BUDGET,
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
    t_start = _time.perf_counter()
    sys = cl.sys
    seg_loop: Any = cl                   # output_rate reads the segment's system from it
    p_run = run_parameters(cl, overrides)   # the nominal network, the run's parameters
    loops: dict = {}
    if engine != "fast" and p_run.network is not None:   # a fresh view of the plant: no
        sys = _loop_system(cl, p_run, loops)             # earlier run's warm start
        seg_loop = SimpleNamespace(sys=sys)
    fused = cl.fused() if engine == "fast" else None
    x, u = cl.x0.copy(), cl.u0.copy()
    eq_residual = float(cl.residual)
    if fused is not None and overrides:
        nominal = fused.param_values
        fused = fused.with_params(overrides)        # validated here, before any run
        fused.refresh_parameters(reseed=True)
        if fused.param_values != nominal:           # the equilibrium may move (set points)
            x, eq_residual = fused.equilibrium(cl.x0, u)
    if fused is not None:
        fused.refresh_parameters(reseed=True)
    x_init = x.copy()
    method = method or ("odeint" if engine == "fast" else "BDF")
    omega_o = float(cl.plant.values["omega_o"])
    labels = list(sys.output_labels)
    i_solv = labels.index("solvable") if "solvable" in labels else None

    def rhs0(xx: np.ndarray, uu: np.ndarray) -> np.ndarray:
        return fused.rhs(xx, uu) if fused is not None else sys.dynamics(0.0, xx, uu)

    movable = np.ones(x.size, dtype=bool)
    movable[angle_states(rhs0, x, u)] = False
    lam = complex(math.nan, math.nan)
    if check_stability and x.size:
        if fused is not None:
            A = fused.jac_x(x, u)
        else:
            A = central_jacobians(sys, x, u)[0]        # no compiler here
        lam = rightmost_mode(A)
    unstable = bool(lam.real > UNSTABLE_REAL_PART)
    if fused is not None:       # the checks moved the algebraic solve's warm start
        fused.refresh_parameters(reseed=True)
        network_registers(fused, cl, p_run)
    base = fused

    bnds = [0.0] + [ev.t for ev in scenario.events] + [scenario.t_final]
    T, X, U, Y, DY = [], [], [], [], []
    stats = None
    ev_iter = iter(scenario.events)
    stop_t, stop_reason = math.nan, ""
    try:
        for k in range(len(bnds) - 1):
            if k > 0:           # the event: new inputs and run-time parameters, nothing mutated
                ev = next(ev_iter)
                u, p_new = event_update(ev, cl, x, u, p_run)
                if base is not None:
                    if p_new.blocks != p_run.blocks:     # the same compiled program
                        fused = base.with_params(p_new.blocks)
                    network_registers(fused, cl, p_new)
                elif p_new != p_run:
                    sys = _loop_system(cl, p_new, loops)
                    seg_loop = SimpleNamespace(sys=sys)
                p_run = p_new
            t0, t1 = bnds[k], bnds[k + 1]
            if t1 <= t0:
                continue
            out_fn = fused.out if fused is not None else partial(sys.output, t0)
            if i_solv is not None:      # the network after the event, before any step
                y_start = np.asarray(out_fn(x, u), dtype=float)
                if not y_start[i_solv] >= 0.5:
                    raise no_solution_error(cl, labels, y_start, t0, engine)
            tk = output_grid(t0, t1, grid)
            if t1 - t0 < SHORT_SEGMENT:
                tk = np.array([t0, t1])
                xk = np.column_stack([x, x + (t1 - t0) * rhs0(x, u)])
                yk = np.column_stack([out_fn(xk[:, 0], u), out_fn(xk[:, 1], u)])
                ok, msg, t_reached, seg_stats = True, "", t1, None
            elif fused is None:
                xk, yk, ok, msg, t_reached = _segment_python_control(
                    sys, tk, u, x, method, rtol, atol, budget)
                seg_stats = None
            else:
                xk, yk, ok, msg, t_reached, seg_stats = _segment_fast(
                    fused, tk, u, x, method, rtol, atol, budget)
            if seg_stats is not None:
                if stats is None:
                    from etadesign.fast.integrate import IntegrationStats

                    stats = IntegrationStats(method=seg_stats.method)
                stats.add(seg_stats)
            tk = tk[:xk.shape[1]]
            # the divergence bound, then the network's solvability, on the samples we have
            kd = _divergence(xk, x_init, movable, bounds.state_bound)
            nonfinite = np.flatnonzero(~np.all(np.isfinite(xk), axis=0))
            if nonfinite.size and (kd < 0 or nonfinite[0] <= kd):
                tb = float(tk[nonfinite[0]])
                raise SimulationError(f"simulate ({engine} engine, {method}): non-finite state "
                                      f"at t = {tb:.6g} s", t=tb, cause="non-finite state",
                                      engine=engine)
            if i_solv is not None:
                bad = np.flatnonzero(~(yk[i_solv] >= 0.5))
                if bad.size and (kd < 0 or bad[0] <= kd):
                    raise no_solution_error(cl, labels, yk[:, bad[0]], float(tk[bad[0]]), engine)
            if kd >= 0:
                xk, yk, tk = xk[:, :kd + 1], yk[:, :kd + 1], tk[:kd + 1]
                dev = np.abs(xk[:, -1] - x_init) / np.maximum(1.0, np.abs(x_init))
                j = int(np.argmax(np.where(movable, dev, -1.0)))
                stop_t = float(tk[-1])
                stop_reason = (f"state {sys.state_labels[j]} = {xk[j, -1]:.4g} left the "
                               f"divergence bound |x - x0| <= {bounds.state_bound:g} "
                               f"max(1, |x0|) (x0 = {x_init[j]:.4g})")
            elif not ok:
                cause = ("non-finite state" if "not finite" in msg else
                         "no network solution" if "no solution" in msg else
                         "budget" if "budget" in msg else "solver")
                raise SimulationError(
                    f"simulate ({engine} engine, {method}): {cause} at t = {t_reached:.6g} s "
                    f"in the segment [{t0:g}, {t1:g}] s: {msg}", t=t_reached, cause=cause,
                    engine=engine)
            Uk = np.tile(u[:, None], (1, tk.size))
            if derived:             # with this segment's network: the derivative of y
                DY.append(output_rate(seg_loop, xk, Uk, fused))
            T.append(tk)
            X.append(xk)
            U.append(Uk)
            Y.append(yk)
            x = xk[:, -1].copy()
            if stop_reason:
                break
        dy_end = DY[-1][:, -1] if derived else \
            output_rate(seg_loop, X[-1][:, -1:], U[-1][:, -1:], fused)[:, 0]
    finally:                    # the loop's compiled form back at the nominal network
        if base is not None:
            cl.fused().refresh_parameters(reseed=True)
    t = np.concatenate(T)
    xs, us, ys = np.hstack(X), np.hstack(U), np.hstack(Y)
    extra, extra_labels = derived_outputs(cl, t, ys, np.hstack(DY), labels) if derived \
        else (np.zeros((0, t.size)), [])
    violations = check_run(cl.buses, labels, ys[:, -1], dy_end, omega_o, bounds)
    resp = SimulationResult(
        t, np.vstack([ys, extra]), xs, us,
        output_labels=labels + extra_labels, state_labels=list(sys.state_labels),
        input_labels=list(sys.input_labels), sysname=sys.name,
        title=f"{cl.config.control}: {scenario.name}",
        events=[ev.describe() for ev in scenario.events], engine=engine, method=method,
        buses=tuple(cl.buses), ibr_bus=cl.ibr_bus, frame=getattr(cl.plant, "frame", None),
        omega_o=omega_o, wall_time=_time.perf_counter() - t_start, stats=stats,
        t_stop=stop_t, stop_reason=stop_reason, diverged=bool(stop_reason),
        linearly_unstable=unstable, rightmost_eigenvalue=lam,
        out_of_bounds=bool(violations), bound_violations=violations, bounds=bounds)
    resp.params, resp.equilibrium_residual = overrides, eq_residual
    warn_flagged(resp, "simulate")
    return resp


def warn_flagged(resp: SimulationResult, owner: str) -> None:
    """Issue the warning of a flagged run (:class:`DivergenceWarning`,
    :class:`OperatingLimitWarning`)."""
    if resp.diverged or resp.linearly_unstable:
        warnings.warn(f"{owner}: {resp.title}: {resp.status_text()}", DivergenceWarning,
                      stacklevel=3)
    if resp.out_of_bounds:
        warnings.warn(f"{owner}: {resp.title}: out of the operating bounds at the end: "
                      + "; ".join(resp.bound_violations), OperatingLimitWarning, stacklevel=3)


def network_registers(fused: Any, cl: ClosedLoop, p: RunParameters) -> None:
    """Write the network state of ``p`` (:class:`~etadesign.scenario.RunParameters`) into
    the compiled model's parameter registers (``fused.algebraic``; nothing else changes)."""
    if fused.algebraic is not None and p.network is not None:
        fused.algebraic.set_parameters(cl.plant.network_parameters(p.network))


def _loop_system(cl: ClosedLoop, p: RunParameters, cache: dict) -> ct.InterconnectedSystem:
    """The python-control interconnection of ``cl`` at the run-time parameters ``p``: the
    plant viewed in ``p.network`` (``NetworkPlant.with_network``) and copies of the blocks
    at ``p.blocks``; ``cl`` and its blocks are unchanged."""
    key = (p.network, tuple(sorted((k, repr(v)) for k, v in p.blocks.items())))
    if key in cache:
        return cache[key]
    values: dict[str, dict[str, Any]] = {}
    for name, v in p.blocks.items():
        blk, _, par = name.partition(".")
        values.setdefault(blk, {})[par] = v
    systems = []
    for s in cl.systems:
        if s is cl.plant and p.network is not None and hasattr(s, "with_network"):
            s = s.with_network(p.network)
        elif s.name in values:
            s = copy.copy(s)                 # set_parameters rebinds the copy's functions
            s.set_parameters(**values[s.name])
        systems.append(s)
    cache[key] = ct.interconnect(
        systems, connections=cl.connections, inplist=[q for q, _ in cl.ext_inputs],
        inputs=[n for _, n in cl.ext_inputs], outlist=[o for o, _ in cl.ext_outputs],
        outputs=[n for _, n in cl.ext_outputs], name=cl.sys.name, check_unused=False)
    return cache[key]


def _segment_python_control(sys, tk, u, x, method, rtol, atol, budget):
    """One segment on python-control; (x, y, ok, message, t_reached).

    ``control.input_output_response`` integrates a system whose update function is
    ``sys.dynamics`` watched by the budget and whose output function is ``sys.output``
    (python-control's public evaluations of the interconnection).
    """
    Uk = np.tile(u[:, None], (1, tk.size))
    watch = BudgetedRHS(sys.dynamics, budget)
    watched = ct.nlsys(lambda t, xx, uu, params: watch(t, xx, uu),
                       lambda t, xx, uu, params: sys.output(t, xx, uu),
                       inputs=sys.ninputs, outputs=sys.noutputs, states=sys.nstates,
                       name=f"{sys.name}_watched")
    try:
        r = ct.input_output_response(
            watched, tk, Uk, x, solve_ivp_method=method,
            solve_ivp_kwargs={"rtol": rtol, "atol": atol}, return_x=True)
    except BudgetExceeded as exc:
        return (x[:, None].copy(), np.asarray(sys.output(tk[0], x, u), dtype=float)[:, None],
                False, str(exc), exc.t)
    except (RuntimeError, ValueError) as err:
        raise SimulationError(f"simulate (python-control engine, {method}): the segment "
                              f"[{tk[0]:g}, {tk[-1]:g}] s failed: {err}",
                              t=float(tk[0]), cause="segment",
                              engine="python-control") from err
    xs, ys = np.atleast_2d(r.states), np.atleast_2d(r.outputs)
    if not r.success:
        return xs[:, :1], ys[:, :1], False, f"solve_ivp: {r.message}", \
            watch.t if math.isfinite(watch.t) else float(tk[0])
    return xs, ys, True, "", float(tk[-1])


def _segment_fast(fused, tk, u, x, method, rtol, atol, budget):
    """One segment on the compiled engine; (x, y, ok, message, t_reached, stats)."""
    from etadesign.fast.integrate import integrate

    try:
        tr = integrate(fused, x, u, (tk[0], tk[-1]), tk, method=method, rtol=rtol, atol=atol,
                       budget=budget)
    except (ValueError, np.linalg.LinAlgError) as err:
        raise SimulationError(f"simulate (fast engine, {method}): the segment "
                              f"[{tk[0]:g}, {tk[-1]:g}] s failed: {err}", t=float(tk[0]),
                              cause="segment", engine="fast") from err
    st = tr.stats
    return tr.x, tr.y, st.success, st.message, st.t_reached, st


def output_rate(cl: ClosedLoop, xs: np.ndarray, us: np.ndarray, fused=None) -> np.ndarray:
    """dy/dt along a segment: the directional derivative of the output map along f.

    Central differences, :math:`(y(x + h f) - y(x - h f)) / 2h` with
    :math:`h = 10^{-6} / \\max(1, |f|_\\infty)` per sample.  Evaluated with the network
    of the segment (before the next event changes it); on the compiled model in one
    compiled loop per evaluation (``rhs_many``, ``out_many``), on python-control by its
    public ``dynamics`` and ``output``.
    """
    sys = cl.sys
    n = xs.shape[1]
    if n == 0:
        return np.zeros((sys.noutputs, 0))
    if fused is not None:
        F = fused.rhs_many(xs, us)
        h = 1e-6 / np.maximum(1.0, np.max(np.abs(F), axis=0, initial=0.0))
        return (fused.out_many(xs + h * F, us) - fused.out_many(xs - h * F, us)) / (2 * h)
    cols = []
    for i in range(n):
        f = np.asarray(sys.dynamics(0.0, xs[:, i], us[:, i]), dtype=float)
        h = 1e-6 / max(1.0, float(np.max(np.abs(f), initial=0.0)))
        cols.append((np.asarray(sys.output(0.0, xs[:, i] + h * f, us[:, i]))
                     - np.asarray(sys.output(0.0, xs[:, i] - h * f, us[:, i]))) / (2 * h))
    return np.column_stack(cols)


def derived_outputs(cl: ClosedLoop, t: np.ndarray, ys: np.ndarray, dy: np.ndarray,
                    labels: list[str]) -> tuple[np.ndarray, list[str]]:
    """Exact CF and mu of every bus, and the measured mu.

    ``ys`` are the outputs at the times ``t`` (one column each), ``dy`` their rates
    (:func:`output_rate`), ``labels`` the output names. Returns the derived rows
    (``rho_<bus>``, ``omega_<bus>``, ``mu_<bus>``, ... and the totals) and their names.
    """
    omega_o = float(cl.plant.values["omega_o"])
    n = t.size
    out, names = [], []
    mu_tot = np.zeros(n)
    mu_meas_tot = np.zeros(n)
    have_meters = all(f"rho_meas_{b}" in labels for b in cl.buses)
    for bus in cl.buses:
        jd, jq = labels.index(f"v_{bus}_d"), labels.index(f"v_{bus}_q")
        vd, vq = ys[jd], ys[jq]
        rho, omega = complex_frequency(vd, vq, dy[jd], dy[jq], omega_o)
        chords = np.abs(np.diff(log_voltage(vd, vq)))
        mu = cumulative_mu(t, rho, omega - omega_o, jumps=chords)
        out += [rho, omega, mu]
        names += [f"rho_{bus}", f"omega_{bus}", f"mu_{bus}"]
        mu_tot += mu
        if have_meters:
            mm = cumulative_mu(t, ys[labels.index(f"rho_meas_{bus}")],
                               ys[labels.index(f"omega_meas_{bus}")] - omega_o)
            out.append(mm)
            names.append(f"mu_meas_{bus}")
            mu_meas_tot += mm
    out.append(mu_tot)
    names.append("mu")
    if have_meters:
        out.append(mu_meas_tot)
        names.append("mu_meas")
    return np.vstack(out), names
