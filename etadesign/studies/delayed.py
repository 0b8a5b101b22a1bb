r"""Remote-measurement delay in the time domain, with an exact delay.

The eta-control of the method reads the voltage of a remote bus k; a
communication delay :math:`\tau` makes its input :math:`\bar v_k(t-\tau)`.
:func:`simulate_delayed` integrates the closed loop with that pure delay (no
Padé approximation); :func:`etadesign.studies.delay_study` runs the method's load step at
given :math:`(\tau, K_\eta)` points beside the verdict of the delay-gain map
(:mod:`etadesign.analysis.delay_gain`), and :func:`etadesign.report.delay_section` writes
the report section.  This module is one job, the method of steps (the opened loop, its
history buffer, the bounds and the segment integrator), kept together although it is
about 700 lines long: its parts share the history's and the segments' invariants.

Method
------
The delayed connections are opened (:meth:`etadesign.ibr.ClosedLoop.interconnect`
with ``drop``/``extra_inputs``): each delayed source signal :math:`z = g(x, u)`
feeds its destinations through a new external input :math:`w`, and the
closed loop becomes the retarded system

.. math::

    \dot x = f\big(x(t), u(t), w(t)\big), \qquad w(t) = z(t - \tau),
    \qquad z(t) = g\big(x(t), u(t)\big),

with :math:`z(t) = z(0)` (the equilibrium) for :math:`t \le 0`.  It is compiled
by :func:`etadesign.fast.compile_system` and integrated on a fixed grid of
step :math:`h \le \min(dt, \tau)` by the trapezoidal rule (A-stable, order 2;
``method="bdf2"``: BDF2, L-stable, order 2, a backward-Euler first step in
every segment)

.. math::

    x_{n+1} = x_n + \tfrac h2 \big(f(x_n, u_n, w_n) + f(x_{n+1}, u_{n+1}, w_{n+1})\big),

solved by the simplified Newton iteration of :mod:`etadesign.fast.integrate`
on the analytic Jacobian :math:`\partial f/\partial x`.  Because
:math:`\tau \ge h`, :math:`w_{n+1} = z(t_{n+1} - \tau)` lies at or before
:math:`t_n`: it is read from the history of :math:`z` and every step stays an
ODE step (the method of steps).  The history holds :math:`z` and
:math:`\dot z = (\partial g/\partial x) f` (central difference along
:math:`f`) at every step; between two steps it is the cubic Hermite
interpolant, whose error :math:`h^4 \max|z^{(4)}|/384` is two orders below the
trapezoidal rule's global :math:`O(h^2)` error (``interpolation="linear"``:
:math:`h^2 \max|\ddot z|/8`, the same order).  On a grid where
:math:`\tau/h` is an integer the history is read at its own samples and the
interpolation is exact.

Discontinuities: an event makes :math:`z` jump (an algebraic response to a new
input); the jump reaches :math:`w` at :math:`t_{ev} + \tau`, where a
breakpoint ends a segment so that no step straddles it (the kink it leaves in
:math:`\dot z` is propagated once more, to :math:`t_{ev} + 2\tau`).  Events are
applied between segments as :func:`etadesign.simulate.simulate` does, as data
(``ev.update`` maps the state, the inputs and the run-time parameters to new
inputs and parameters: the network state into the compiled model's registers,
block parameters by ``FusedSystem.with_params``; nothing is recompiled or
mutated).  The delayed signal must not feed through
to itself (a neutral system), which is checked.

With every delay zero no connection is opened and the same fixed-step method
runs on the closed loop itself; it agrees with
``simulate(cl, scenario, engine="fast")`` to the integration error (tested).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from etadesign.analysis.delay import delay_eigenvalues
from etadesign.fast import compile_system
from etadesign.fast.integrate import (
    ImplicitNewton,
    IntegrationStats,
    check_tolerances,
    fixed_grid,
    hermite_interpolate,
)
from etadesign.ibr import ClosedLoop
from etadesign.scenario import Scenario, event_update, run_parameters
from etadesign.simulate import (
    UNSTABLE_REAL_PART,
    ZERO_MODE_TOL,
    RunBounds,
    SimulationResult,
    angle_states,
    check_run,
    derived_outputs,
    network_registers,
    no_solution_error,
    output_rate,
    rightmost_mode,
    warn_flagged,
)
from etadesign.studies.design import DELAY_PLACEMENTS

__all__ = ["DelayedLink", "delayed_links", "simulate_delayed", "DELAY_METHODS",
           "INTERPOLATIONS", "STABILITY_CHECK_MAX_STATES"]

DELAY_METHODS = ("trapezoid", "bdf2")
INTERPOLATIONS = ("hermite", "linear")

#: Subsystems that only observe (their inputs are never delayed).
_OBSERVERS = ("meters",)

#: Largest loop (states) whose delayed spectrum simulate_delayed checks by default.
STABILITY_CHECK_MAX_STATES = 40

#: Times closer than this (s) are the same instant when the history is read.
_TTOL = 1e-9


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


def _check_no_feedthrough(op: _Opened, x: np.ndarray, u: np.ndarray) -> None:
    """z must not depend on w (retarded, not neutral, type)."""
    nw = len(op.links)
    y0 = op.fused.out(x, u)[op.z_idx]
    for j in range(nw):
        up = u.copy()
        up[op.nu_cl + j] += 1e-3 * max(1.0, abs(up[op.nu_cl + j]))
        if np.max(np.abs(op.fused.out(x, up)[op.z_idx] - y0)) > 1e-12:
            raise ValueError(f"simulate_delayed: the delayed signal {op.links[j].source!r} "
                             "feeds through to a delayed signal (a neutral delay system); not "
                             "supported")


class _History:
    """Samples of the delayed source signals z and their slopes, for reading z(t - tau)."""

    def __init__(self, z0: np.ndarray, taus: np.ndarray, capacity: int, hermite: bool):
        self.z0 = z0
        self.taus = taus
        self.hermite = hermite
        self.T = np.empty(capacity)
        self.Z = np.empty((capacity, z0.size))
        self.D = np.empty((capacity, z0.size))
        self.n = 0

    def append(self, t: float, z: np.ndarray, dz: np.ndarray) -> None:
        if self.n == self.T.size:
            grow = max(16, self.T.size)
            self.T = np.concatenate([self.T, np.empty(grow)])
            self.Z = np.vstack([self.Z, np.empty((grow, self.z0.size))])
            self.D = np.vstack([self.D, np.empty((grow, self.z0.size))])
        self.T[self.n], self.Z[self.n], self.D[self.n] = t, z, dz
        self.n += 1

    def delayed(self, t: float, left: bool = False) -> np.ndarray:
        """w(t): component j is z_j(t - tau_j) (the equilibrium value before t = 0).

        At a time where z jumps (an event, two samples), ``left`` selects the
        value before the jump, otherwise the value after it.  Times within
        ``_TTOL`` of a sample are read at that sample.
        """
        w = np.empty(self.z0.size)
        T = self.T[:self.n]
        for j, tau in enumerate(self.taus):
            s = t - tau
            if s < -_TTOL or self.n == 0:
                w[j] = self.z0[j]
                continue
            s = min(max(s, 0.0), T[-1])      # rounding: s lies in [0, last sample]
            if left:
                k = int(np.searchsorted(T, s - _TTOL, side="left"))   # first sample >= s
                if T[k] <= s + _TTOL:
                    w[j] = self.Z[k, j]
                    continue
                k -= 1
            else:
                k = int(np.searchsorted(T, s + _TTOL, side="right")) - 1  # last sample <= s
                if T[k] >= s - _TTOL or k == self.n - 1:
                    w[j] = self.Z[k, j]
                    continue
            h = T[k + 1] - T[k]
            r = (s - T[k]) / h
            if self.hermite:
                w[j] = ((1 + 2 * r) * (1 - r) ** 2 * self.Z[k, j] + r * (1 - r) ** 2 * h
                        * self.D[k, j] + r ** 2 * (3 - 2 * r) * self.Z[k + 1, j]
                        + r ** 2 * (r - 1) * h * self.D[k + 1, j])
            else:
                w[j] = (1 - r) * self.Z[k, j] + r * self.Z[k + 1, j]
        return w


def _slope(fused, x: np.ndarray, u: np.ndarray, f: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """dz/dt = (dg/dx) f by a central difference along f (u constant within a segment)."""
    e = 1e-6 / max(1.0, float(np.max(np.abs(f))))
    return (fused.out(x + e * f, u)[idx] - fused.out(x - e * f, u)[idx]) / (2 * e)


@dataclass
class _Stop:
    reason: str = ""
    t: float = math.nan

    @property
    def stopped(self) -> bool:
        return bool(self.reason)


@dataclass
class _Bounds:
    """Where a run counts as diverged (and stops)."""

    v_range: tuple[float, float]
    v_idx: list[tuple[int, int]]
    solvable_idx: int | None
    x0: np.ndarray | None = None            # the divergence bound on the states
    movable: np.ndarray | None = None       # (the angles excluded)
    state_bound: float = math.inf
    state_labels: Sequence[str] = ()

    def check(self, y: np.ndarray, x: np.ndarray | None = None) -> str:
        if self.solvable_idx is not None and y[self.solvable_idx] < 0.5:
            return "the network has no solution (voltage collapse)"
        lo, hi = self.v_range
        for jd, jq in self.v_idx:
            v = math.hypot(y[jd], y[jq])
            if not lo <= v <= hi:
                return f"a bus voltage left [{lo:g}, {hi:g}] pu (|v| = {v:.3g} pu)"
        if x is not None and self.x0 is not None and self.movable is not None:
            dev = np.abs(x - self.x0) / np.maximum(1.0, np.abs(self.x0))
            dev[~self.movable] = 0.0
            j = int(np.argmax(dev))
            if dev[j] > self.state_bound:
                return (f"state {self.state_labels[j]} = {x[j]:.4g} left the divergence bound "
                        f"|x - x0| <= {self.state_bound:g} max(1, |x0|) (x0 = {self.x0[j]:.4g})")
        return ""


def _initial_rightmost(op: _Opened, x: np.ndarray, u: np.ndarray) -> complex:
    r"""Rightmost root of the delayed loop linearised at the initial equilibrium.

    :math:`\dot x = A_0 x + \sum_j A_j x(t - \tau_j)` with :math:`A_0 = f_x` and
    :math:`A_j = f_{w_j} g_{j,x}` (the opened loop's Jacobian and a central
    difference of the delayed source :math:`z_j = g_j(x)`); structural zero roots
    (``|s| < 1e-3`` rad/s) excluded.  NaN if the roots cannot be resolved.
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
        roots = delay_eigenvalues(A0, list((A, tau) for tau, A in terms.items()), n_roots=8)
    except (RuntimeError, ValueError, np.linalg.LinAlgError):
        return complex(math.nan, math.nan)
    roots = roots[np.abs(roots) >= ZERO_MODE_TOL]
    return complex(roots[np.argmax(roots.real)]) if roots.size else complex(math.nan, math.nan)


def simulate_delayed(cl: ClosedLoop, scenario: Scenario, delays: Mapping[str, float], *,
                     dt: float = 1e-3, t_grid: Sequence[float] | None = None,
                     fine: tuple[float, float] = (5e-5, 0.02),
                     method: str = "trapezoid", interpolation: str = "hermite",
                     v_bounds: tuple[float, float] = (0.2, 2.0), rtol: float = 1e-6,
                     atol: float = 1e-8, newton_tol: float = 1e-3, max_newton: int = 6,
                     derived: bool = True, bounds: Any = None,
                     check_stability: bool | None = None,
                     rightmost_root: complex | None = None) -> Any:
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
    links = delayed_links(cl, delays)
    t_start = _time.perf_counter()
    taus = np.array([lk.tau for lk in links])
    h_max = float(min(dt, taus.min())) if taus.size else float(dt)
    p_run = run_parameters(cl)           # the nominal network; events map it (no mutation)
    opened = _open(cl, links)
    fused = base = opened.fused
    fused.refresh_parameters(reseed=True)
    network_registers(fused, cl, p_run)
    nw = len(links)
    x = cl.x0.copy()
    u_cl = cl.u0.copy()
    # equilibrium of the delayed signals (no feedthrough from w to z: two passes suffice)
    z0 = np.zeros(nw)
    if nw:
        for _ in range(2):
            z0 = fused.out(x, np.concatenate([u_cl, z0]))[opened.z_idx]
        _check_no_feedthrough(opened, x, np.concatenate([u_cl, z0]))
    labels_cl = list(cl.sys.output_labels)
    u_full0 = np.concatenate([u_cl, z0])
    movable = np.ones(x.size, dtype=bool)
    movable[angle_states(fused.rhs, x, u_full0)] = False
    if check_stability is None:
        check_stability = x.size <= STABILITY_CHECK_MAX_STATES
    if rightmost_root is not None:
        lam = complex(rightmost_root)
        if not (math.isfinite(lam.real) and math.isfinite(lam.imag)):
            raise ValueError(f"simulate_delayed: parameter 'rightmost_root' = {rightmost_root!r}"
                             "; accepted: a finite complex number")
    elif check_stability:
        lam = _initial_rightmost(opened, x, u_full0)
    else:
        lam = complex(math.nan, math.nan)
    fused.refresh_parameters(reseed=True)   # the checks moved the algebraic warm start
    stop_bounds = _Bounds((lo, hi), [(labels_cl.index(f"v_{b}_d"), labels_cl.index(f"v_{b}_q"))
                                     for b in cl.buses if f"v_{b}_d" in labels_cl],
                          labels_cl.index("solvable") if "solvable" in labels_cl else None,
                          x.copy(), movable, bounds.state_bound, list(cl.sys.state_labels))
    # segments: events, and the breakpoints where an event's jump reaches the delayed inputs
    ev_times = [ev.t for ev in scenario.events]
    brk = {round(te + k * tau, 12) for te in ev_times for tau in set(taus.tolist())
           for k in (1, 2) if te + k * tau < scenario.t_final}
    fine_step, fine_span = fine
    if fine_span > 0:           # where the fine steps after each event end
        brk |= {round(te + fine_span, 12) for te in ev_times if te + fine_span < scenario.t_final}
    brk = sorted(brk - set(ev_times))
    marks = sorted([(t, "event", i) for i, t in enumerate(ev_times)]
                   + [(t, "break", -1) for t in brk], key=lambda m: (m[0], m[1] != "event"))
    hist = _History(z0, taus, int(scenario.t_final / h_max) + 4 * len(marks) + 16
                    + int(len(ev_times) * fine_span / fine_step),
                    interpolation == "hermite")
    stats = IntegrationStats(method=f"delayed/{method}")
    stop = _Stop()
    T_out: list[np.ndarray] = []
    X_out: list[np.ndarray] = []
    U_out: list[np.ndarray] = []
    Y_out: list[np.ndarray] = []
    D_out: list[tuple[np.ndarray, list[str]]] = []
    labels_all = labels_cl + [f"{lk.name}_source" for lk in links]
    t_grid_arr = None if t_grid is None else np.sort(np.asarray(t_grid, float))
    seg_bounds = [0.0] + [m[0] for m in marks] + [scenario.t_final]
    try:
        for k in range(len(seg_bounds) - 1):
            t0, t1 = seg_bounds[k], seg_bounds[k + 1]
            if k > 0 and marks[k - 1][1] == "event":
                ev = scenario.events[marks[k - 1][2]]
                u_cl, p_new = event_update(ev, cl, x, u_cl, p_run)
                if p_new.blocks != p_run.blocks:        # the same compiled program
                    fused = base.with_params(p_new.blocks)
                network_registers(fused, cl, p_new)
                p_run = p_new
            # the right-hand values at the segment start (after the event or the jump)
            u_full = np.concatenate([u_cl, hist.delayed(t0)])
            if k > 0 and marks[k - 1][1] == "event" and stop_bounds.solvable_idx is not None:
                y_start = fused.out(x, u_full)     # the network just after the event
                if not y_start[stop_bounds.solvable_idx] >= 0.5:
                    raise no_solution_error(cl, labels_cl, y_start, t0, "delayed")
            f = fused.rhs(x, u_full)
            if nw:
                hist.append(t0, fused.out(x, u_full)[opened.z_idx],
                            _slope(fused, x, u_full, f, opened.z_idx))
            if t1 <= t0:
                continue
            in_fine = any(te - _TTOL <= t0 and t1 <= te + fine_span + _TTOL for te in ev_times)
            h_seg = min(h_max, fine_step) if in_fine else h_max
            Ts, Xs, Us, Fs = _segment(fused, opened, hist, x, u_cl, f, t0, t1, h_seg, method,
                                      stop_bounds, stats, stop, rtol, atol, newton_tol,
                                      max_newton)
            if t_grid_arr is None or Ts.size < 2:
                te, Xe, Ue = Ts, Xs.T, Us.T
            else:
                sel = t_grid_arr[(t_grid_arr > Ts[0] + _TTOL) & (t_grid_arr < Ts[-1] - _TTOL)]
                te = np.concatenate([[Ts[0]], sel, [Ts[-1]]])
                Xe = hermite_interpolate(Ts, Xs, Fs, te).T
                Ue = np.tile(u_cl, (te.size, 1))
                if nw:
                    Ue = np.hstack([Ue, np.array([Us[0, opened.nu_cl:]]
                                                 + [hist.delayed(tt) for tt in sel]
                                                 + [Us[-1, opened.nu_cl:]])])
                Ue = Ue.T
            # outputs while the segment's equations hold (a network event changes them)
            Ye = fused.out_many(Xe, Ue)
            T_out.append(te)
            X_out.append(Xe)
            U_out.append(Ue)
            Y_out.append(Ye)
            if derived:
                D_out.append(output_rate(cl, Xe, Ue, fused))
            x = Xs[-1].copy()
            if stop.stopped:
                break
        dy_end = D_out[-1][:, -1] if derived else \
            output_rate(cl, X_out[-1][:, -1:], U_out[-1][:, -1:], fused)[:, 0]
    finally:                    # the compiled form back at the nominal network
        base.refresh_parameters(reseed=True)
    t = np.concatenate(T_out)
    xs, us = np.hstack(X_out), np.hstack(U_out)
    ys_all = np.hstack(Y_out)               # the closed loop's outputs, then the sources z
    extra, extra_labels = (derived_outputs(cl, t, ys_all, np.hstack(D_out), labels_all) if derived
                           else (np.zeros((0, t.size)), []))
    ys = np.vstack([ys_all[:opened.ny_cl], us[opened.nu_cl:]])
    labels = labels_cl + [lk.name for lk in links]
    omega_o = float(getattr(cl.plant, "values", {}).get("omega_o", math.nan))
    violations = check_run(cl.buses, labels_cl, ys_all[:, -1], dy_end, omega_o, bounds)
    stats.success = True
    stats.t_reached = float(t[-1])
    resp = SimulationResult(
        t, np.vstack([ys, extra]), xs, us[:opened.nu_cl],
        output_labels=labels + extra_labels, state_labels=list(cl.sys.state_labels),
        input_labels=list(cl.sys.input_labels), sysname=cl.sys.name,
        title=f"{cl.config.control}: {scenario.name}, delays "
              + ", ".join(f"{lk.source} {lk.tau * 1e3:g} ms" for lk in links),
        events=[ev.describe() for ev in scenario.events], engine="delayed", method=method,
        buses=tuple(cl.buses), ibr_bus=cl.ibr_bus, frame=getattr(cl.plant, "frame", None),
        omega_o=omega_o, wall_time=_time.perf_counter() - t_start, stats=stats,
        t_stop=stop.t, stop_reason=stop.reason, diverged=stop.stopped,
        linearly_unstable=bool(lam.real > UNSTABLE_REAL_PART), rightmost_eigenvalue=lam,
        out_of_bounds=bool(violations), bound_violations=violations, bounds=bounds,
        delays={lk.source: lk.tau for lk in links}, step=h_max)
    warn_flagged(resp, "simulate_delayed")
    return resp


def _segment(fused, opened: _Opened, hist: _History, x: np.ndarray, u_cl: np.ndarray,
             f: np.ndarray, t0: float, t1: float, h_max: float, method: str, bounds: _Bounds,
             stats, stop: _Stop, rtol: float, atol: float, newton_tol: float,
             max_newton: int) -> tuple[np.ndarray, ...]:
    """Fixed steps over [t0, t1]; returns the step times, states, inputs and slopes."""
    nw = len(opened.links)
    T, h = fixed_grid(t0, t1, h_max)
    n = T.size - 1
    Xs = np.empty((n + 1, fused.nx))
    Fs = np.empty((n + 1, fused.nx))
    Us = np.empty((n + 1, fused.nu))
    newton = ImplicitNewton(fused, rtol, atol, newton_tol, max_newton, stats)
    Xs[0], Fs[0] = x, f
    Us[0, :opened.nu_cl] = u_cl
    Us[0, opened.nu_cl:] = hist.delayed(t0)
    x_prev = None
    last = n
    for k in range(n):
        u_new = np.empty(fused.nu)
        u_new[:opened.nu_cl] = u_cl
        if nw:      # the left-hand value at the segment end: no step straddles a jump
            u_new[opened.nu_cl:] = hist.delayed(T[k + 1], left=k == n - 1)
        if method == "trapezoid":
            gamma = 0.5 * h
            c = x + gamma * f
        elif x_prev is None:
            gamma = h
            c = x
        else:
            gamma = 2.0 * h / 3.0
            c = (4.0 * x - x_prev) / 3.0
        z = x + h * f if x_prev is None else 2.0 * x - x_prev
        try:
            z = newton.solve(z, c, gamma, u_new, T[k + 1])
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            stop.reason = "no solution of the implicit step (Newton failed)"
            stop.t = float(T[k + 1])
            stats.message = str(exc)
            last = k
            break
        if not np.all(np.isfinite(z)):
            stop.reason, stop.t = "state not finite", float(T[k + 1])
            last = k
            break
        x_prev, x = x, z
        f = (z - c) / gamma
        Xs[k + 1], Fs[k + 1], Us[k + 1] = x, f, u_new
        y = fused.out(x, u_new)
        if nw:
            hist.append(T[k + 1], y[opened.z_idx], _slope(fused, x, u_new, f, opened.z_idx))
        why = bounds.check(y, x)
        if why:
            stop.reason, stop.t = why, float(T[k + 1])
            last = k + 1
            break
    stats.n_steps += last
    return T[:last + 1], Xs[:last + 1], Us[:last + 1], Fs[:last + 1]
