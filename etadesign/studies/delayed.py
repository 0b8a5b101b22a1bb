r"""Remote-measurement delay in the time domain, with an exact delay.

The eta-control of the method reads the voltage of a remote bus k; a
communication delay :math:`\tau` makes its input :math:`\bar v_k(t-\tau)`.
:func:`simulate_delayed` integrates the closed loop with that pure delay (no
Padé approximation); :func:`etadesign.studies.delay_study` runs the method's load step at
given :math:`(\tau, K_\eta)` points beside the verdict of the delay-gain map
(:mod:`etadesign.analysis.delay_gain`), and :func:`etadesign.report.delay_section` writes
the report section.  This module opens the delayed connections and calls the one simulation driver
(:func:`etadesign.simulation.driver.run_segments`) with the method of steps
(:class:`etadesign.simulation.delays.MethodOfSteps`: the fixed-step implicit methods with the
history buffer, its order and interpolation error, the breakpoints).

Method
------
The delayed connections are opened (:meth:`etadesign.ibr.ClosedLoop.interconnect`
with ``drop``/``extra_inputs``): each delayed source signal :math:`z = g(x, u)`
feeds its destinations through a new external input :math:`w`, and the
closed loop becomes the retarded system

.. math::

    \dot x = f\big(x(t), u(t), w(t)\big), \qquad w(t) = z(t - \tau),

with :math:`z(t) = z(0)` (the equilibrium) for :math:`t \le 0`, compiled by
:func:`etadesign.fast.compile_system` and integrated by the method of steps on a fixed grid
of step :math:`h \le \min(dt, \tau)` (trapezoidal rule or BDF2, both of order 2; see
:mod:`etadesign.simulation.delays`).  Events are applied between segments as for every run
of the driver, as data (``ev.update`` maps the state, the inputs and the run-time parameters
to new inputs and parameters; nothing is recompiled or mutated).  The delayed signal must not
feed through to itself (a neutral system), which is checked.  The initial stability verdict
is the rightmost root of the delayed loop linearised at the equilibrium, with the exact
delays (:func:`etadesign.analysis.delay.delay_eigenvalues`, the zero modes left out by
:func:`etadesign.simulation.checks.rightmost_of`).

With every delay zero no connection is opened and the same fixed-step method
runs on the closed loop itself; it agrees with
``simulate(cl, scenario, engine="fast")`` to the integration error (tested).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from etadesign.analysis.delay import delay_eigenvalues
from etadesign.analysis.delay_gain import rightmost_root
from etadesign.fast import compile_system
from etadesign.fast.integrate import check_tolerances
from etadesign.ibr import ClosedLoop
from etadesign.scenario import Scenario, run_parameters
from etadesign.simulation.checks import rightmost_mode, rightmost_of
from etadesign.simulation.delays import DELAY_METHODS, INTERPOLATIONS, MethodOfSteps
from etadesign.simulation.driver import run_segments
from etadesign.simulation.result import RunBounds, SimulationResult
from etadesign.studies.design import DELAY_PLACEMENTS

__all__ = ["DelayedLink", "delayed_links", "simulate_delayed", "DELAY_METHODS",
           "INTERPOLATIONS", "STABILITY_CHECK_MAX_STATES"]

#: Subsystems that only observe (their inputs are never delayed).
_OBSERVERS = ("meters",)

#: Largest loop (states) whose delayed spectrum simulate_delayed checks by default.
STABILITY_CHECK_MAX_STATES = 40


@dataclass(frozen=True)
class DelayedLink:
    """A source signal and the connections it feeds through a delay.

    Attributes
    ----------
    source : str
        ``'<subsystem>.<output>'`` (e.g. ``'plant.v_k_d'``).
    destinations : tuple of str
        Subsystem inputs that receive ``source(t - tau)``.
    tau : float
        Delay (s).
    """

    source: str
    destinations: tuple[str, ...]
    tau: float

    @property
    def name(self) -> str:
        """Label of the delayed signal (an input of the opened loop, an output of the result)."""
        return self.source.replace(".", "_") + "_delayed"


def _check_tau(key: str, tau: Any) -> float:
    if isinstance(tau, bool) or not isinstance(tau, (int, float)) or not math.isfinite(tau) \
            or tau < 0:
        raise ValueError(f"simulate_delayed: parameter 'delays[{key!r}]' = {tau!r} is outside "
                         "the accepted range [0, inf) s")
    return float(tau)


def delayed_links(cl: ClosedLoop, delays: Mapping[str, float]) -> list[DelayedLink]:
    """The connections of ``cl`` that ``delays`` puts a delay on.

    Parameters
    ----------
    cl : ClosedLoop
    delays : mapping of str to float
        Keys: a placement of :data:`etadesign.studies.DELAY_PLACEMENTS`
        (``"remote"``: the remote-bus voltage into the eta law and its CF
        estimator; ``"aligned"``: every input of the eta law) or a source
        signal ``'<subsystem>.<output>'`` (every connection it feeds except the
        observing CF meters); values: the delay (s, >= 0).

    Returns
    -------
    list of DelayedLink
        One per delayed source signal, zero delays left out.

    Raises
    ------
    ValueError
        For a negative or non-finite delay, an unknown key, a signal that
        feeds nothing, or a source given two different delays.
    """
    if not isinstance(delays, Mapping):
        raise ValueError(f"simulate_delayed: parameter 'delays' = {delays!r} must be a mapping "
                         f"{{placement or signal: tau}}; placements: {list(DELAY_PLACEMENTS)}")
    known = {c[1] for c in cl.connections}
    out: dict[str, DelayedLink] = {}
    for key, tau in delays.items():
        tau = _check_tau(key, tau)
        if key in DELAY_PLACEMENTS:
            signals, dests = DELAY_PLACEMENTS[key]
        elif key in known:
            signals, dests = [key], None
        else:
            raise ValueError(f"simulate_delayed: key {key!r} of 'delays' is neither a placement "
                             f"{list(DELAY_PLACEMENTS)} nor a source signal of the closed loop "
                             f"({sorted(known)})")
        for s in signals:
            feeds = [c[0] for c in cl.connections if c[1] == s]
            if dests is None:
                sel = tuple(d for d in feeds if d.split(".")[0] not in _OBSERVERS)
            else:
                sel = tuple(d for d in feeds if d in dests)
            if not sel:
                raise ValueError(f"simulate_delayed: signal {s!r} (from {key!r}) feeds no "
                                 f"delayable connection of the {cl.sys.name!r} loop")
            if s in out and out[s].tau != tau:
                raise ValueError(f"simulate_delayed: signal {s!r} is given two delays "
                                 f"({out[s].tau} and {tau} s)")
            prev = out[s].destinations if s in out else ()
            out[s] = DelayedLink(s, tuple(dict.fromkeys(prev + sel)), tau)
    return [lk for lk in out.values() if lk.tau > 0]


@dataclass
class _Opened:
    """The closed loop with the delayed connections opened, compiled."""

    fused: Any
    links: list[DelayedLink]
    nu_cl: int                 # inputs of the closed loop (then one w per link)
    ny_cl: int                 # outputs of the closed loop (then one z per link)

    @property
    def z_idx(self) -> np.ndarray:
        return self.ny_cl + np.arange(len(self.links))


def _open(cl: ClosedLoop, links: list[DelayedLink]) -> _Opened:
    if not links:
        return _Opened(cl.fused(), [], cl.sys.ninputs, cl.sys.noutputs)
    sys = cl.interconnect(
        extra_inputs=[(list(lk.destinations), lk.name) for lk in links],
        extra_outputs=[(lk.source, lk.source.replace(".", "_") + "_source") for lk in links],
        drop={(d, lk.source) for lk in links for d in lk.destinations},
        name=f"{cl.sys.name}_delayed")
    return _Opened(compile_system(sys), links, cl.sys.ninputs, cl.sys.noutputs)


def _initial_rightmost(op: _Opened, x: np.ndarray, u: np.ndarray) -> complex:
    r"""Rightmost root of the delayed loop linearised at the initial equilibrium.

    :math:`\dot x = A_0 x + \sum_j A_j x(t - \tau_j)` with :math:`A_0 = f_x` and
    :math:`A_j = f_{w_j} g_{j,x}` (the opened loop's Jacobian and a central
    difference of the delayed source :math:`z_j = g_j(x)`); structural zero roots
    (``|s| < 1e-3`` rad/s) excluded.  One delay: the root of the delay-gain map
    (:func:`etadesign.analysis.delay_gain.rightmost_root`); several: the rightmost of
    :func:`etadesign.analysis.delay.delay_eigenvalues` (:func:`rightmost_of`).  NaN if the
    roots cannot be resolved.
    """
    fused = op.fused
    A0 = fused.jac_x(x, u)
    if not op.links:
        return rightmost_mode(A0)
    Bw = fused.jac_u(x, u)[:, op.nu_cl:]
    G = np.empty((len(op.links), x.size))
    for i in range(x.size):
        h = 1e-6 * max(1.0, abs(x[i]))
        e = np.zeros(x.size)
        e[i] = h
        G[:, i] = (fused.out(x + e, u)[op.z_idx] - fused.out(x - e, u)[op.z_idx]) / (2 * h)
    terms: dict[float, np.ndarray] = {}
    for j, lk in enumerate(op.links):
        terms[lk.tau] = terms.get(lk.tau, 0.0) + np.outer(Bw[:, j], G[j])
    try:
        if len(terms) == 1:         # the delay-gain map's rule (one delay)
            ((tau, A1),) = terms.items()
            return rightmost_root(A0, A1, tau)
        roots = delay_eigenvalues(A0, list((A, tau) for tau, A in terms.items()), n_roots=8)
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        return complex(math.nan, math.nan)
    return rightmost_of(roots)


def simulate_delayed(cl: ClosedLoop, scenario: Scenario, delays: Mapping[str, float], *,
                     dt: float = 1e-3, t_grid: Sequence[float] | None = None,
                     fine: tuple[float, float] = (5e-5, 0.02),
                     method: str = "trapezoid", interpolation: str = "hermite",
                     v_bounds: tuple[float, float] = (0.2, 2.0), rtol: float = 1e-6,
                     atol: float = 1e-8, newton_tol: float = 1e-3, max_newton: int = 6,
                     derived: bool = True, bounds: Any = None,
                     check_stability: bool | None = None,
                     rightmost_root: complex | None = None) -> SimulationResult:
    r"""Simulate ``cl`` through ``scenario`` with pure delays on some of its connections.

    The retarded system :math:`\dot x = f(x, u, w)`, :math:`w(t) = z(t-\tau)`
    (see the module docstring for the method, its order and the interpolation
    error), from the equilibrium ``cl.x0`` with the equilibrium history.

    Parameters
    ----------
    cl : ClosedLoop
        Closed loop without a Padé delay (``IBRConfig(delay=0)``), on a plant
        that :func:`etadesign.fast.compile_system` supports.
    scenario : Scenario
        Events and final time.
    delays : mapping of str to float
        ``{placement or source signal: tau}`` (s), see :func:`delayed_links`;
        e.g. ``{"remote": 0.05}`` delays the remote-bus voltage into the eta
        law and its CF estimator.  Zero delays close the connection.
    dt : float
        Largest step (s), in (0, 0.01]; the step is also at most the smallest
        nonzero delay, and each segment is divided into equal steps.
    fine : (float, float)
        ``(step, span)``: steps of at most ``step`` (s) during ``span`` (s)
        after each event, where the current loops and CF filters (1 ms)
        respond; span 0 for none.
    t_grid : array_like, optional
        Output times; default every step.  Segment ends (events and the
        breakpoints :math:`t_{ev} + \tau`) are always included, twice (left
        and right values of the algebraic signals).
    method : {"trapezoid", "bdf2"}
        Fixed-step implicit method (both of order 2).
    interpolation : {"hermite", "linear"}
        Interpolation of the history between steps.
    v_bounds : (float, float)
        The run stops (``resp.diverged``) when a bus voltage magnitude leaves
        this range (pu), when the network has no solution (``solvable``
        output), when Newton fails, when the state is not finite or when a
        state leaves the divergence bound of ``bounds``.
    rtol, atol, newton_tol, max_newton : float
        Newton convergence (see :func:`etadesign.fast.integrate.integrate`).
    derived : bool
        Add the exact CF and mu outputs of :func:`etadesign.simulate.simulate`
        (``rho_<bus>``, ``omega_<bus>``, ``mu_<bus>``, ``mu``, ``mu_meas``).
    bounds : etadesign.simulate.RunBounds, optional
        The divergence bound on the states and the operating bounds judged at
        the final sample (default ``RunBounds()``).
    check_stability : bool, optional
        Compute the rightmost root of the delayed loop linearised at the
        initial equilibrium, with the exact delays (``linearly_unstable``;
        :func:`etadesign.analysis.delay.delay_eigenvalues`).  Default: for
        loops of at most :data:`STABILITY_CHECK_MAX_STATES` states (the
        discretised generator's eigenproblem grows as the cube of the states:
        0.5 s for the 19-state Thevenin eta loop with one BLAS thread, 7 s with
        the BLAS threads competing on a loaded 2-core machine; far more for the
        9-bus loop, whose delay studies take the verdict from the delay-gain map).
    rightmost_root : complex, optional
        The exact rightmost root of the delayed loop at the initial equilibrium when it is
        already known (the delay-gain map computes it for the same loop and delays); it sets
        ``linearly_unstable`` and ``rightmost_eigenvalue`` in place of ``check_stability``'s
        computation.

    Returns
    -------
    etadesign.simulate.SimulationResult
        Outputs: the closed loop's, then the delayed signals
        (``<subsystem>_<output>_delayed``, :attr:`DelayedLink.name`), then the
        derived ones.  The record of :func:`etadesign.simulate.simulate`
        (``events``, ``engine`` = ``"delayed"``, ``method``, ``buses``,
        ``ibr_bus``, ``wall_time``, ``frame``, ``omega_o``, ``stats``
        (:class:`etadesign.fast.integrate.IntegrationStats`), ``diverged``,
        ``t_stop`` (s, NaN when the run completed), ``stop_reason``,
        ``linearly_unstable``, ``rightmost_eigenvalue``, ``out_of_bounds``,
        ``status``, ``normal``) and ``delays`` (source -> tau), ``step`` (s).
        A flagged run also issues a :class:`etadesign.simulate.DivergenceWarning`
        or :class:`etadesign.simulate.OperatingLimitWarning`.

    Raises
    ------
    ValueError
        For bad parameters (the message names the parameter, its value and
        the accepted range).
    TypeError
        If the plant cannot be compiled.
    etadesign.simulate.SimulationError
        If the network has no solution right after an event (before any
        step; e.g. the voltage-aligned IBR behind a near-bolted fault).  Later
        in a run, a lost network solution or a failed implicit step stops it
        as diverged.
    """
    bounds = RunBounds() if bounds is None else bounds
    if not isinstance(bounds, RunBounds):
        raise TypeError(f"simulate_delayed: parameter 'bounds' = {bounds!r} is not a RunBounds")

    rtol, atol = check_tolerances("simulate_delayed", rtol, atol)
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= 0.01):
        raise ValueError(f"simulate_delayed: parameter 'dt' = {dt!r} is outside the accepted "
                         "range (0, 0.01] s")
    if method not in DELAY_METHODS:
        raise ValueError(f"simulate_delayed: parameter 'method' = {method!r} is not one of "
                         f"{list(DELAY_METHODS)}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"simulate_delayed: parameter 'interpolation' = {interpolation!r} is "
                         f"not one of {list(INTERPOLATIONS)}")
    if not (len(fine) == 2 and 0 < fine[0] <= dt and 0 <= fine[1] < scenario.t_final):
        raise ValueError(f"simulate_delayed: parameter 'fine' = {fine!r}; accepted: (step, "
                         f"span) with 0 < step <= dt = {dt} s and 0 <= span < t_final")
    lo, hi = v_bounds
    if not (0 <= lo < hi):
        raise ValueError(f"simulate_delayed: parameter 'v_bounds' = {v_bounds!r}; accepted: "
                         "0 <= low < high (pu)")
    if getattr(cl.config, "delay", 0.0):
        raise ValueError(f"simulate_delayed: the closed loop already has a Padé delay "
                         f"(IBRConfig.delay = {cl.config.delay}); build it with delay=0")
    if rightmost_root is not None:
        lam = complex(rightmost_root)
        if not (math.isfinite(lam.real) and math.isfinite(lam.imag)):
            raise ValueError(f"simulate_delayed: parameter 'rightmost_root' = {rightmost_root!r}"
                             "; accepted: a finite complex number")
    links = delayed_links(cl, delays)
    started = time.perf_counter()
    opened = _open(cl, links)
    if check_stability is None:
        check_stability = cl.x0.size <= STABILITY_CHECK_MAX_STATES
    integrator = MethodOfSteps(
        cl, opened.fused, [lk.name for lk in links], [lk.tau for lk in links],
        sources=[lk.source for lk in links], dt=dt,
        fine=fine, method=method, interpolation=interpolation,
        t_grid=None if t_grid is None else np.sort(np.asarray(t_grid, float)),
        v_range=(lo, hi), rtol=rtol, atol=atol, newton_tol=newton_tol, max_newton=max_newton)
    rightmost: Any = (lam if rightmost_root is not None else
                      (lambda x, u: _initial_rightmost(opened, x, u)) if check_stability
                      else None)
    return run_segments(
        cl, scenario, integrator, p=run_parameters(cl), grid=None, derived=derived,
        bounds=bounds, rightmost=rightmost, owner="simulate_delayed",
        title=f"{cl.config.control}: {scenario.name}, delays "
              + ", ".join(f"{lk.source} {lk.tau * 1e3:g} ms" for lk in links),
        record={"delays": {lk.source: lk.tau for lk in links}, "step": integrator.h_max},
        started=started)
