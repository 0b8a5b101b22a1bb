r"""Remote-measurement delay in the time domain, with an exact delay.

The eta-control of the method reads the voltage of a remote bus k; a
communication delay :math:`\tau` makes its input :math:`\bar v_k(t-\tau)`.
:func:`simulate_delayed` integrates the closed loop with that pure delay (no
Padé approximation), :func:`delay_study` runs the method's load step at given
:math:`(\tau, K_\eta)` points beside the verdict of the delay-gain map
(:mod:`etadesign.analysis.delay_gain`), and :func:`delay_section` writes the
report section.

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
applied between segments as :func:`etadesign.simulate.simulate` does
(``ev.apply``, then ``FusedSystem.refresh_parameters``; events that
``changes_equations`` recompile).  The delayed signal must not feed through
to itself (a neutral system), which is checked.

With every delay zero no connection is opened and the same fixed-step method
runs on the closed loop itself; it agrees with
``simulate(cl, scenario, engine="fast")`` to the integration error (tested).
"""

from __future__ import annotations

import math
import time as _time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from etadesign.design_study import DELAY_PLACEMENTS
from etadesign.ibr import ClosedLoop
from etadesign.scenario import Scenario

__all__ = ["DelayedLink", "delayed_links", "simulate_delayed", "oscillation_envelope",
           "envelope_growth_rate", "delay_study", "DELAY_METHODS",
           "INTERPOLATIONS", "network_plant_supported", "time_domain_verdict",
           "GROWTH_TOL", "PLANTS", "delay_section", "delay_table", "plot_delay_runs",
           "point_label"]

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
        Keys: a placement of :data:`etadesign.design_study.DELAY_PLACEMENTS`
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
    from etadesign.fast import compile_system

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
    from etadesign.analysis.delay import delay_eigenvalues
    from etadesign.simulate import ZERO_MODE_TOL, rightmost_mode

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
                     check_stability: bool | None = None) -> Any:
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
    from etadesign.fast.integrate import IntegrationStats, hermite_interpolate
    from etadesign.simulate import (
        UNSTABLE_REAL_PART,
        RunBounds,
        SimulationResult,
        angle_states,
        check_run,
        derived_outputs,
        no_solution_error,
        output_rate,
        restore,
        warn_flagged,
    )

    bounds = RunBounds() if bounds is None else bounds
    if not isinstance(bounds, RunBounds):
        raise TypeError(f"simulate_delayed: parameter 'bounds' = {bounds!r} is not a RunBounds")

    from etadesign.fast.integrate import check_tolerances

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
    if hasattr(cl.plant, "reset"):
        cl.plant.reset()                 # a network plant starts from its pre-event topology
    opened = _open(cl, links)
    fused = opened.fused
    fused.refresh_parameters(reseed=True)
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
    lam = _initial_rightmost(opened, x, u_full0) if check_stability \
        else complex(math.nan, math.nan)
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
    cl.undo = []
    seg_bounds = [0.0] + [m[0] for m in marks] + [scenario.t_final]
    try:
        for k in range(len(seg_bounds) - 1):
            t0, t1 = seg_bounds[k], seg_bounds[k + 1]
            if k > 0 and marks[k - 1][1] == "event":
                ev = scenario.events[marks[k - 1][2]]
                u_cl = ev.apply(cl, u_cl, x)
                if getattr(ev, "changes_equations", False):
                    cl._fused = None
                    opened = _open(cl, links)
                    fused = opened.fused
                fused.refresh_parameters()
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
    finally:
        restore(cl, fused)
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
    from etadesign.fast.integrate import ImplicitNewton, fixed_grid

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


# --------------------------------------------------------------------------- growth
def oscillation_envelope(t: np.ndarray, s: np.ndarray, *, window: float, t_from: float,
                         t_to: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Envelope of the oscillation in a signal: the largest :math:`|\dot s|` per window.

    The derivative removes a slowly moving mean (a new operating point, a
    frequency offset), so a decaying oscillation gives a decaying envelope
    and a steady state a vanishing one.

    Parameters
    ----------
    t, s : ndarray
        Samples (times may repeat at events; repeated samples are skipped).
    window : float
        Window length (s); at least half a period of the oscillation of
        interest, so that each window holds a peak of :math:`|\dot s|`.
    t_from, t_to : float
        Span (s).

    Returns
    -------
    tc, env : ndarray
        Window centres (s) and envelope (units of s per second); windows
        without samples are left out.
    """
    if not (window > 0):
        raise ValueError(f"oscillation_envelope: parameter 'window' = {window!r} is outside "
                         "(0, inf) s")
    t = np.asarray(t, float)
    s = np.asarray(s, float)
    keep = np.concatenate([np.diff(t) > 0, [True]])
    t, s = t[keep], s[keep]
    ds = np.gradient(s, t) if t.size > 2 else np.zeros_like(s)
    edges = np.arange(t_from, t_to - 0.5 * window + 1e-12, window)
    tc, env = [], []
    for a in edges:
        w = (t >= a) & (t < a + window)
        if np.count_nonzero(w) >= 2:
            tc.append(a + 0.5 * window)
            env.append(float(np.max(np.abs(ds[w]))))
    return np.array(tc), np.array(env)


def envelope_growth_rate(t: np.ndarray, s: np.ndarray, *, window: float, t_from: float,
                         t_to: float, band: float | None = None) -> float:
    r"""Exponential growth rate (1/s) of the oscillation envelope of ``s``.

    Least-squares slope of :math:`\ln e_j` against the window centres, with
    :math:`e_j` from :func:`oscillation_envelope`: in the linear regime a
    mode :math:`e^{\sigma t}` gives :math:`\sigma` (the rightmost root's real
    part once the other modes have decayed).  ``band``: keep only the windows
    before the envelope first comes within ``band`` decades of its largest
    value and that lie more than ``band`` decades above the smallest of
    them (the linear phase of a run that grows from rounding errors into
    saturation).

    Parameters
    ----------
    t, s : ndarray
        Samples of the signal.
    window : float
        Window length (s), see :func:`oscillation_envelope`.
    t_from, t_to : float
        Span of the fit (s).
    band : float, optional
        Decades that bound the linear phase (see above); None: every window.

    Returns
    -------
    float
        Growth rate (1/s); NaN with fewer than three windows.
    """
    tc, env = oscillation_envelope(t, s, window=window, t_from=t_from, t_to=t_to)
    ok = env > 0
    tc, env = tc[ok], env[ok]
    if band is not None and env.size:
        le = np.log10(env)
        first_high = int(np.argmax(le >= le.max() - band))     # saturation from here on
        tc, le = tc[:first_high], le[:first_high]
        if le.size:
            sel = le > le.min() + band
            tc, env = tc[sel], 10.0 ** le[sel]
        else:
            env = le
    if env.size < 3:
        return float("nan")
    return float(np.polyfit(tc, np.log(env), 1)[0])


# --------------------------------------------------------------------------- study
#: Growth rates within +-GROWTH_TOL (1/s) are "marginal": the envelope changes by
#: less than e^(0.005 * 29) = 1.16 over the 29 s after the load step, less than the
#: difference between the envelope rate of a mode and the real part of the rightmost
#: root measured on the Thevenin loop (up to 3e-3 1/s, when the rightmost root is a
#: slow real one that the oscillation envelope does not carry).
GROWTH_TOL = 0.005

PLANTS = ("thevenin", "wscc9")


def network_plant_supported() -> bool:
    """Whether :func:`etadesign.fast.compile_system` compiles a closed loop on the 9-bus plant.

    The delayed simulation compiles the closed loop; until the compiler
    supports the network plant it raises ``TypeError`` and the 9-bus delay
    runs are not possible.
    """
    from etadesign.design_study import eta_loop_factory
    from etadesign.plants import wscc9_plant

    try:
        eta_loop_factory(plant_factory=wscc9_plant)(1.0).fused()
    except TypeError:
        return False
    return True


def _plant_factory(plant: str | Callable[..., Any]) -> tuple[str, Callable[..., Any]]:
    from etadesign.plants import thevenin_plant, wscc9_plant

    if callable(plant):
        return getattr(plant, "__name__", "plant"), plant
    if plant not in PLANTS:
        raise ValueError(f"delay_study: parameter 'plant' = {plant!r} is not one of "
                         f"{list(PLANTS)} or a plant factory")
    return plant, {"thevenin": thevenin_plant, "wscc9": wscc9_plant}[plant]


def time_domain_verdict(resp: ct.TimeResponseData, t_event: float, *,
                        signal: str = "i_mag", window: float = 1.0, fast_window: float = 0.05,
                        tol: float = GROWTH_TOL) -> dict[str, Any]:
    """Stable / unstable / marginal from a (delayed) run of the load step.

    * A run that stopped (``resp.diverged``) is unstable; its divergence time
      is ``t_stop`` and its growth rate is fitted on ``fast_window`` windows
      (50 ms: at least half a period of oscillations above 31 rad/s, those of
      the delay instabilities) over the linear phase (the windows more than
      two decades above the smallest and below the largest envelope).
    * Otherwise the growth rate of the oscillation envelope of ``signal``
      (the IBR current magnitude by default, :func:`envelope_growth_rate`,
      1 s windows) is fitted from 1 s after the event to the end of the run
      or to the first activation of the current limiter (``sigma`` < 1),
      whichever is first: saturation ends the linear regime.  Unstable above
      ``tol``, stable below ``-tol``, marginal in between.

    Parameters
    ----------
    resp : control.TimeResponseData
        A run of :func:`simulate_delayed` (or of :func:`etadesign.simulate.simulate`).
    t_event : float
        Time of the load step (s).
    signal : str
        Output whose oscillation envelope is fitted.
    window, fast_window : float
        Envelope windows (s) of a completed and of a diverged run.
    tol : float
        Growth rate (1/s) below which in magnitude the verdict is "marginal".

    Returns
    -------
    dict
        ``verdict`` ("stable", "unstable", "marginal" or "undetermined"),
        ``growth_rate_1_s``, ``fit_window_s``, ``diverged``, ``t_stop_s``,
        ``stop_reason``, ``divergence_after_event_s``,
        ``limiter_active_from_s`` (first time sigma < 1, or None),
        ``growth_signal``.
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    t = resp.time
    s = y[signal]
    out: dict[str, Any] = {"diverged": bool(getattr(resp, "diverged", False)),
                           "t_stop_s": float(getattr(resp, "t_stop", math.nan)),
                           "stop_reason": getattr(resp, "stop_reason", ""),
                           "growth_signal": signal}
    limited = np.nonzero(y["sigma"] < 1 - 1e-9)[0] if "sigma" in y else np.array([], int)
    out["limiter_active_from_s"] = float(t[limited[0]]) if limited.size else None
    if out["diverged"]:
        out["divergence_after_event_s"] = out["t_stop_s"] - t_event
        rate = envelope_growth_rate(t, s, window=fast_window, t_from=0.0, t_to=out["t_stop_s"],
                                    band=2.0)
        out.update(growth_rate_1_s=rate, fit_window_s=[0.0, out["t_stop_s"]],
                   verdict="unstable")
        return out
    t_end = float(t[-1]) if not limited.size else float(t[limited[0]])
    t_from = t_event + 1.0
    if t_end - t_from < 3 * window:     # saturated early: fit what precedes saturation
        t_from = t_event + 0.1 * window
    rate = envelope_growth_rate(t, s, window=window, t_from=t_from, t_to=t_end)
    out.update(divergence_after_event_s=None, growth_rate_1_s=rate, fit_window_s=[t_from, t_end])
    if not np.isfinite(rate):
        out["verdict"] = "undetermined"
    else:
        out["verdict"] = "unstable" if rate > tol else "stable" if rate < -tol else "marginal"
    return out


def delay_study(points: Sequence[tuple[float, float]] = ((0.0, 1.0), (0.05, 0.2)), *,
                placement: str = "remote", t_final: float = 30.0,
                plant: str | Callable[..., Any] = "thevenin", dt: float = 1e-3,
                k_max: float = 5.0, limits: bool = True, progress: bool = False
                ) -> dict[str, Any]:
    r"""The eta-control load step at each :math:`(\tau, K_\eta)` point, beside the delay-gain map.

    For each point:

    * **map**: the rightmost exact root of the linearised delayed model
      :math:`\dot x = A_0(K) x + A_1(K) x(t-\tau)` (built from the loop opened at
      the placement's signals, :func:`etadesign.analysis.delay_gain.gain_family`)
      and its verdict, and the stability limit :math:`K^*(\tau)`
      (:func:`etadesign.analysis.delay_gain.stable_gain_limit`, bisection to
      1 %);
    * **time domain**: :func:`simulate_delayed` of the load step (+16 % of the
      9-bus total load, 0.504 pu, at 1 s) with the exact delay, and its
      :func:`time_domain_verdict` (growth rate, or divergence time).

    Parameters
    ----------
    points : sequence of (float, float)
        ``(tau, K_eta)``: delay (s, >= 0) and gain (>= 0).  Default: the
        method's two points, 0 ms with K = 1 and 50 ms with K = 0.2.
    placement : {"remote", "aligned"}
        Which inputs of the eta law the delay acts on
        (:data:`etadesign.design_study.DELAY_PLACEMENTS`).
    t_final : float
        Horizon (s), > 1 (the load step is at 1 s).
    plant : {"thevenin", "wscc9"} or callable
        Plant (a factory taking no argument).  The 9-bus plant needs the
        compiler's support of the network plant (:func:`network_plant_supported`).
    dt : float
        Step of the delayed simulation (s).
    k_max : float
        Largest gain of the K* search.
    limits : bool
        Also compute K*(tau) for each point's delay.
    progress : bool
        Progress bar.

    Returns
    -------
    dict
        ``rows`` (one JSON-ready dict per point: ``tau_s``, ``k_eta``,
        ``placement``, ``plant``, ``map_rightmost_root`` [re, im],
        ``map_stable``, ``k_eta_limit`` (K*(tau), None if above ``k_max``),
        the :func:`time_domain_verdict` fields, ``agrees``, ``mu_meas_2@5s``
        style summary ``mu_meas@5s``, ``wall_time_s``) and ``responses``
        (``(tau, K) -> TimeResponseData``).

        Each row also carries the run's status (``status``, ``normal``,
        ``status_note``, :func:`etadesign.comparison.run_status`; ``bound_violations``)
        and ``simulation_warnings``, the messages of the
        :class:`~etadesign.simulate.SimulationWarning` s the run issued: the study
        runs unstable points on purpose, so they are recorded, not shown.  The
        time-domain ``verdict`` is the run status where the run is not normal
        ("unstable" for a run that diverged, "out of bounds" for one that ended
        outside the operating bounds) and the growth-rate verdict otherwise; the
        latter is kept as ``growth_verdict``.  ``agrees``: the map's verdict and the
        time domain's are the same (an out-of-bounds run counts as unstable);
        ``mu@5s`` and ``mu_meas@5s`` are None for an abnormal run.

    Raises
    ------
    ValueError
        For a bad point, placement, horizon or plant.
    TypeError
        If the plant cannot be compiled (the 9-bus plant before the compiler
        supports it).
    """
    from etadesign.analysis.delay_gain import gain_family, rightmost_root, stable_gain_limit
    from etadesign.comparison import run_status
    from etadesign.design_study import eta_loop_factory
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.metrics import value_at
    from etadesign.scenario import LoadStep
    from etadesign.simulate import SimulationWarning

    if placement not in DELAY_PLACEMENTS:
        raise ValueError(f"delay_study: parameter 'placement' = {placement!r} is not one of "
                         f"{list(DELAY_PLACEMENTS)}")
    if not (isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final > 1.0):
        raise ValueError(f"delay_study: parameter 't_final' = {t_final!r} is outside the "
                         "accepted range (1, inf) s (the load step is at 1 s)")
    pts = []
    for p in points:
        try:
            tau, K = (float(v) for v in p)
        except (TypeError, ValueError):
            raise ValueError(f"delay_study: point {p!r} of 'points' is not a (tau, K_eta) "
                             "pair") from None
        if not (math.isfinite(tau) and tau >= 0 and math.isfinite(K) and K >= 0):
            raise ValueError(f"delay_study: point {p!r} of 'points' is outside the accepted "
                             "range tau in [0, inf) s, K_eta in [0, inf)")
        pts.append((tau, K))
    name, factory = _plant_factory(plant)
    make = eta_loop_factory(plant_factory=factory)
    signals, dests = DELAY_PLACEMENTS[placement]
    fam = gain_family(make, signals, destinations=dests)
    scenario = Scenario(events=(LoadStep(t=1.0, dP=0.16 * 3.15),), t_final=float(t_final),
                        name="load step +16 % (0.504 pu) at 1 s")
    t_ev = scenario.events[0].t
    it: Any = pts
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(pts, desc=f"delay study ({name}, {placement} placement)", unit="run",
                  leave=False)
    rows, responses = [], {}
    for tau, K in it:
        root = rightmost_root(*fam.at(K), tau)
        k_lim = stable_gain_limit(fam, tau, k_max=k_max, rtol=1e-2) if limits else None
        cl = build_closed_loop(factory(), IBRConfig(control="eta", eta={"K_eta": K}))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            resp = simulate_delayed(cl, scenario, {placement: tau}, dt=dt,
                                    check_stability=False)
        flagged = [w for w in caught if issubclass(w.category, SimulationWarning)]
        for w in caught:              # anything else reaches the user as it came
            if not issubclass(w.category, SimulationWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        v = time_domain_verdict(resp, t_ev)
        st = run_status(resp)
        verdict = v["verdict"] if st["normal"] or resp.diverged else st["status"]
        y = dict(zip(resp.output_labels, resp.outputs, strict=True))
        t5 = 5.0 if resp.time[-1] >= 5.0 and st["normal"] else None
        map_stable = bool(root.real < 0)
        row = {"tau_s": tau, "k_eta": K, "placement": placement, "plant": name,
               "map_rightmost_root": [root.real, root.imag], "map_stable": map_stable,
               "k_eta_limit": None if k_lim is None or not np.isfinite(k_lim) else float(k_lim),
               **v, "growth_verdict": v["verdict"], "verdict": verdict,
               "agrees": verdict == "stable" if map_stable else verdict in ("unstable",
                                                                          "out of bounds"),
               **st, "bound_violations": list(resp.bound_violations),
               "simulation_warnings": [str(w.message) for w in flagged],
               "mu@5s": None if t5 is None else value_at(resp.time, y["mu"], t5),
               "mu_meas@5s": None if t5 is None or "mu_meas" not in y
               else value_at(resp.time, y["mu_meas"], t5),
               "step_s": resp.step, "wall_time_s": resp.wall_time}
        rows.append(row)
        responses[(tau, K)] = resp
    return {"rows": rows, "responses": responses, "scenario": scenario,
            "affinity_error": fam.affinity_error}


# --------------------------------------------------------------------------- report
_PLANT_TITLES = {"wscc9": "WSCC 9-bus", "thevenin": "Thevenin plant"}


def _instability_note(row: dict[str, Any], t_event: float) -> str:
    """One sentence on how an unstable run behaved."""
    what = f"At {point_label(row)}"
    lim = row.get("limiter_active_from_s")
    if row["diverged"]:
        early = lim is not None and lim < t_event
        return (f"{what} the run diverges (stopped at {row['t_stop_s']:.3f} s: "
                f"{row['stop_reason']}), growing at {row['growth_rate_1_s']:.3g} 1/s"
                + (" from rounding errors before the step: the equilibrium itself is unstable."
                   if early else "."))
    return (f"{what} the oscillation grows at {row['growth_rate_1_s']:.3g} 1/s"
            + (f" until the current limiter saturates it (from {lim:.2f} s) into a limit cycle."
               if lim is not None else "."))


def point_label(row: dict[str, Any]) -> str:
    """``"τ = 50 ms (remote), K_η = 0.2"``: the label of a :func:`delay_study` row."""
    tau_ms = 1e3 * row["tau_s"]
    where = "" if tau_ms == 0 else f" ({row['placement']})"
    return f"τ = {tau_ms:g} ms{where}, K_η = {row['k_eta']:g}"


def plot_delay_runs(rows: Sequence[dict[str, Any]], responses: Mapping[tuple, Any],
                    title: str) -> Any:
    """IBR-bus frequency (10 ms meter) and IBR current magnitude of each run.

    Two panels in the method's layout (:func:`etadesign.report_wscc9.plot_panels`);
    a run that diverged ends with a cross at its stop time (at the axis edge when
    off scale), and the axes are scaled to the runs that did not (the diverging ones
    leave them within a few tens of ms).  Above each whole-run panel, the runs that
    leave its final y range and their extremes there.

    Parameters
    ----------
    rows : sequence of dict
        Rows of :func:`delay_study` (``placement``, ``tau_s``, ``k_eta``).
    responses : mapping
        ``(placement, tau, K) -> TimeResponseData``.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from etadesign.plotting import robust_limits
    from etadesign.report_wscc9 import plot_panels, signal

    by_label = {}
    for row in rows:
        by_label[point_label(row)] = responses[row["placement"], row["tau_s"], row["k_eta"]]
    first = next(iter(by_label.values()))
    bus = first.ibr_bus
    t_ev = 1.0
    fig = plot_panels(by_label, (signal(f"omega_meas_{bus}", 1 / (2 * np.pi)),
                                 f"$f_{{{bus}}}$ (Hz)"),
                      (signal("i_mag"), "IBR $|\\bar\\imath|$ (pu)"),
                      f"{title}\nbus-{bus} frequency through the 10 ms CF meter",
                      t_event=t_ev, t_mu=None)
    calm = [r for r in by_label.values() if not getattr(r, "diverged", False)]
    n_cols = len(fig.axes) // 2
    for k, (name, scale, unit) in enumerate(((f"omega_meas_{bus}", 1 / (2 * np.pi), "Hz"),
                                             ("i_mag", 1.0, "pu"))):
        for ax in fig.axes[k * n_cols:(k + 1) * n_cols]:
            if calm:          # the diverging runs leave the axes within a few tens of ms
                lim = robust_limits([(r.time, r.outputs[r.output_labels.index(name)] * scale)
                                     for r in calm], [t_ev], t_range=ax.get_xlim())
                if lim is not None:
                    ax.set_ylim(*lim)
            # the off-scale marks and note of the first y range no longer hold: redo them
            for line in list(ax.get_lines()):
                if line.get_marker() in ("^", "v") and len(line.get_xdata()) == 1:
                    line.remove()
            ax.set_title("")
            lo, hi = ax.get_ylim()
            t0, t1 = ax.get_xlim()
            parts = []
            for line, (label, r) in zip(list(ax.get_lines()), by_label.items(), strict=False):
                y = r.outputs[r.output_labels.index(name)] * scale
                diverged = getattr(r, "diverged", False)
                if diverged:
                    ax.plot(r.time[-1], np.clip(y[-1], lo, hi), "x", color=line.get_color(),
                            ms=8, clip_on=False, zorder=5)
                sel = (r.time >= t0) & (r.time <= t1) & np.isfinite(y)
                if not sel.any() or (y[sel].min() >= lo and y[sel].max() <= hi):
                    continue
                y_lo, y_hi = float(y[sel].min()), float(y[sel].max())
                ext = (f"{y_lo:.4g} to {y_hi:.4g}" if y_lo < lo and y_hi > hi else
                       f"min {y_lo:.4g}" if y_lo < lo else f"max {y_hi:.4g}")
                parts.append(f"{label}: {ext} {unit}"
                             + (f" (diverges, × at {r.time[-1]:.3g} s)" if diverged else ""))
            if parts and ax in fig.axes[(k + 1) * n_cols - 1:(k + 1) * n_cols]:
                ax.set_title("off scale: " + "; ".join(parts), fontsize=6.5, loc="left",
                             wrap=True)
    return fig


def delay_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown table of :func:`delay_study` rows (one line per point), as a list of lines.

    The time-domain column is the run status where the run is not normal, the
    growth-rate verdict otherwise (:func:`delay_study`); the run status is shown.
    """
    from etadesign.report import markdown_table, status_cell

    body = []
    for r in rows:
        re_, im_ = r["map_rightmost_root"]
        k_lim = "–" if r.get("k_eta_limit") is None else f"{r['k_eta_limit']:.3g}"
        stop = (f"{r['t_stop_s']:.3f}" if r["diverged"]
                else "–")
        g = r["growth_rate_1_s"]
        body.append([r["placement"], f"{1e3 * r['tau_s']:g}", f"{r['k_eta']:g}",
                     f"{re_:+.4g} {im_:+.4g}j", "stable" if r["map_stable"] else "unstable",
                     k_lim, r["verdict"], "–" if not np.isfinite(g) else f"{g:+.4g}", stop,
                     status_cell(r), "yes" if r["agrees"] else "NO"])
    return markdown_table(["placement", "τ (ms)", "K_η", "map: rightmost root (1/s)", "map",
                           "K*(τ)", "time domain", "growth rate (1/s)", "diverged at (s)",
                           "run status", "map and time domain agree"], body)


def delay_section(out: Path | str, *, plant: str | Callable[..., Any] = "wscc9",
                  t_final: float = 30.0,
                  points: Sequence[tuple[float, float]] = ((0.0, 1.0), (0.05, 0.2)),
                  placements: Sequence[str] = ("remote", "aligned"), dt: float = 1e-3,
                  limits: bool = False, progress: bool = True,
                  prefix: str = "wscc9_delay") -> tuple[dict[str, Any], list[str], list[str]]:
    r"""Run the delay study for the placements and write its report section.

    Parameters
    ----------
    out : path
        Folder of the figure.
    plant : {"wscc9", "thevenin"} or callable
        Plant of :func:`delay_study`.  If the 9-bus plant cannot be compiled
        (:func:`network_plant_supported` is False) the section says so and
        holds no runs.
    t_final : float
        Horizon (s).
    points : sequence of (float, float)
        ``(tau, K_eta)`` points (default: the method's).
    placements : sequence of str
        Delay placements (:data:`etadesign.design_study.DELAY_PLACEMENTS`).
    dt : float
        Step of the delayed simulation (s).
    limits : bool
        Also compute :math:`K^*(\tau)` for each point (minutes per delay on the
        9-bus plant; the report's delay-gain map gives it on a grid).
    progress : bool
        Progress bar.
    prefix : str
        Figure file name prefix (``<prefix>_f_i.png``).

    Returns
    -------
    json_data : dict
        ``{"plant", "t_final_s", "dt_s", "rows", "supported"}``; the report
        stores it under ``data["wscc9"]["delay"]``.
    md_lines : list of str
    fig_names : list of str
    """
    out = Path(out)
    name, _ = _plant_factory(plant)
    md = ["### Remote-measurement delay in the time domain (exact delay)", ""]
    if name == "wscc9" and not network_plant_supported():
        md += ["Not run: the fast compiler does not support the network plant, which the "
               "exact-delay simulation compiles.", ""]
        return {"plant": name, "supported": False, "rows": []}, md, []
    rows, responses = [], {}
    for placement in placements:
        st = delay_study(points, placement=placement, t_final=t_final, plant=plant, dt=dt,
                         limits=limits, progress=progress)
        for row in st["rows"]:
            if placement != placements[0] and row["tau_s"] == 0.0:
                continue               # no delay: the same run in every placement
            rows.append(row)
            responses[placement, row["tau_s"], row["k_eta"]] = \
                st["responses"][row["tau_s"], row["k_eta"]]
    fig = plot_delay_runs(rows, responses, f"{_PLANT_TITLES.get(name, name)} — η-control "
                          "load step with a delayed remote measurement")
    figs = [f"{prefix}_f_i.png"]
    fig.savefig(out / figs[0])
    import matplotlib.pyplot as plt
    plt.close(fig)
    agree = all(r["agrees"] for r in rows)
    notes = [_instability_note(r, t_event=1.0) for r in rows if r["verdict"] == "unstable"]
    notes += [f"At {point_label(r)} the run ends out of the operating bounds "
              f"({r['status_note']}) although the envelope of |i| "
              + ("decays" if r["growth_verdict"] == "stable" else
                 "neither grows nor decays" if r["growth_verdict"] == "marginal" else
                 "has no fitted growth rate")
              + f" (growth rate {r['growth_rate_1_s']:+.3g} 1/s): the status sets the verdict."
              for r in rows
              if r["verdict"] == "out of bounds" and r["growth_verdict"] != "unstable"]
    n_warn = sum(len(r["simulation_warnings"]) for r in rows)
    if n_warn:
        notes.append(f"The runs issued {n_warn} simulation warning(s) (recorded in the rows of "
                     "report.json, not shown while the study ran): the unstable points are run "
                     "on purpose.")
    md += [f"The load step with the remote bus voltage delayed by an exact τ (history buffer, "
           f"trapezoidal rule, {dt * 1e3:g} ms steps, {t_final:g} s), beside the delay–gain "
           "map's verdict (the rightmost root of the linearised delayed model). *remote*: "
           "only v_k and its CF estimate are delayed; *aligned*: every input of the η law. "
           "Time-domain verdict: the growth rate of the oscillation envelope of |i| "
           f"(stable below −{GROWTH_TOL:g} 1/s, unstable above +{GROWTH_TOL:g} 1/s), fitted "
           "before the current limiter saturates; a run that diverges is stopped and "
           "reported with its growth over the linear phase.", "",
           *delay_table(rows), "",
           ("The time domain agrees with the map at every point." if agree else
            "The time domain and the map DISAGREE at " + "; ".join(
                f"{point_label(r)} (map {'stable' if r['map_stable'] else 'unstable'}, "
                f"time domain {r['verdict']})" for r in rows if not r["agrees"]) + ".")
           + "".join(" " + n for n in notes), ""]
    md += [f"![{n}]({n})" for n in figs] + [""]
    data = {"plant": name, "supported": True, "t_final_s": float(t_final), "dt_s": dt,
            "rows": rows}
    return data, md, figs
