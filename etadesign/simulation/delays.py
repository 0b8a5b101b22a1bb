r"""The method of steps for exact delays: a segment integrator with a history buffer.

The closed loop with its delayed connections opened (``w``: the delayed inputs, ``z``: their
sources, extra outputs of the opened model) is the retarded system

.. math::

    \dot x = f\big(x(t), u(t), w(t)\big), \qquad w(t) = z(t - \tau),
    \qquad z(t) = g\big(x(t), u(t)\big),

with :math:`z(t) = z(0)` for :math:`t \le 0`.  :class:`MethodOfSteps` integrates it on a
fixed grid of step :math:`h \le \min(dt, \tau)` by the trapezoidal rule or BDF2
(:func:`etadesign.fast.integrate.implicit_formula`, solved by
:class:`~etadesign.fast.integrate.ImplicitNewton` on the analytic Jacobian).  Because
:math:`\tau \ge h`, :math:`w_{n+1}` lies at or before :math:`t_n`: it is read from the
:class:`History` of :math:`z` and every step stays an ODE step.  The history holds :math:`z`
and :math:`\dot z = (\partial g/\partial x) f` (central difference along :math:`f`) at every
step; between two steps it is the cubic Hermite interpolant (error :math:`h^4 \max|z^{(4)}|
/384`; ``interpolation="linear"``: :math:`h^2 \max|\ddot z|/8`).  On a grid where
:math:`\tau/h` is an integer the history is read at its own samples.

Discontinuities: an event makes :math:`z` jump; the jump reaches :math:`w` at
:math:`t_{ev} + \tau`, a breakpoint (:meth:`MethodOfSteps.start`) that ends a segment so that
no step straddles it (and :math:`t_{ev} + 2\tau`, where the kink it leaves in :math:`\dot z`
arrives).  The integrator checks every step (the driver's
:meth:`~etadesign.simulation.checks.Monitor.step_reason`): a fixed-step method cannot step
back, so a lost network solution, a bus voltage outside the range, a failed Newton iteration
or a state out of its bound stops the run there.  With no delayed connection it is the
fixed-step method on the closed loop itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from etadesign.fast.integrate import (
    ImplicitNewton,
    IntegrationStats,
    fixed_grid,
    hermite_interpolate,
    implicit_formula,
)
from etadesign.ibr import ClosedLoop
from etadesign.scenario import RunParameters
from etadesign.simulation.checks import Monitor
from etadesign.simulation.segments import CompiledSegments, Segment, network_registers

__all__ = ["History", "MethodOfSteps", "delayed_steps", "source_slope", "linear_dde",
           "DELAY_METHODS", "INTERPOLATIONS", "TIME_TOL"]

DELAY_METHODS = ("trapezoid", "bdf2")
INTERPOLATIONS = ("hermite", "linear")

#: Times closer than this (s) are the same instant when the history is read.
TIME_TOL = 1e-9


class History:
    """Samples of the delayed source signals z and their slopes, for reading z(t - tau).

    Parameters
    ----------
    z0 : ndarray
        The equilibrium values (the history before t = 0).
    taus : ndarray
        The delay of each signal (s).
    capacity : int
        Samples allocated (the buffer grows when full).
    hermite : bool
        Cubic Hermite interpolation between samples (else linear).
    """

    def __init__(self, z0: np.ndarray, taus: np.ndarray, capacity: int, hermite: bool):
        self.z0 = z0
        self.taus = taus
        self.hermite = hermite
        self.T = np.empty(capacity)
        self.Z = np.empty((capacity, z0.size))
        self.D = np.empty((capacity, z0.size))
        self.n = 0
        self.groups = [(tau, np.flatnonzero(self.taus == tau))
                       for tau in dict.fromkeys(self.taus.tolist())]

    def append(self, t: float, z: np.ndarray, dz: np.ndarray) -> None:
        """Store z and dz/dt at t (after the samples stored so far)."""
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
        :data:`TIME_TOL` of a sample are read at that sample.  One search per distinct
        delay (the components that share it are read together).
        """
        w = np.empty(self.z0.size)
        T = self.T[:self.n]
        for tau, j in self.groups:
            s = t - tau
            if s < -TIME_TOL or self.n == 0:
                w[j] = self.z0[j]
                continue
            s = min(max(s, 0.0), T[-1])      # rounding: s lies in [0, last sample]
            if left:
                k = int(np.searchsorted(T, s - TIME_TOL, side="left"))   # first sample >= s
                if T[k] <= s + TIME_TOL:
                    w[j] = self.Z[k, j]
                    continue
                k -= 1
            else:
                k = int(np.searchsorted(T, s + TIME_TOL, side="right")) - 1  # last <= s
                if T[k] >= s - TIME_TOL or k == self.n - 1:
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


def source_slope(model: Any, x: np.ndarray, u: np.ndarray, f: np.ndarray,
                 idx: np.ndarray) -> np.ndarray:
    """dz/dt = (dg/dx) f of the outputs ``idx`` of ``model`` by a central difference along f
    (u constant within a step)."""
    e = 1e-6 / max(1.0, float(np.max(np.abs(f))))
    return (model.out(x + e * f, u)[idx] - model.out(x - e * f, u)[idx]) / (2 * e)


def delayed_steps(model: Any, hist: History, x: np.ndarray, u_loop: np.ndarray,
                  f: np.ndarray, t0: float, t1: float, h_max: float, method: str,
                  newton: Any, stats: IntegrationStats, z_idx: np.ndarray,
                  check: Callable[[np.ndarray, np.ndarray], str] | None = None,
                  slope: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None
                  = None) -> tuple:
    r"""The method of steps over [t0, t1]: equal fixed steps of at most ``h_max``.

    ``model`` (``rhs``, ``out``, ``nx``, ``nu``): inputs ``u_loop`` then the delayed ones
    :math:`w`, read from ``hist`` (:math:`w_{n+1}` at its left-hand value at the segment
    end: no step straddles a jump); outputs ``z_idx`` are the delayed sources, appended to
    ``hist`` after every step with their slopes (:func:`source_slope`).  Each step solves
    the implicit formula of ``method`` (:func:`~etadesign.fast.integrate.implicit_formula`)
    by ``newton.solve(z, c, gamma, u, t)`` (:class:`~etadesign.fast.integrate.ImplicitNewton`,
    or an exact linear solve).  ``check(y, x)`` (e.g. :meth:`Monitor.step_reason`) stops the
    steps with its reason; ``slope(x, u, f)``: dz/dt where it is known exactly.

    Returns
    -------
    T, X, U, F : ndarray
        Step times and the states, inputs and slopes at them (one row a step).
    reason : str
        Why the steps stopped early ("" when ``t1`` was reached): Newton failed, the state
        is not finite, or ``check``'s reason.
    t_stop : float
        Where (NaN when ``t1`` was reached).
    """
    nu, nw = u_loop.size, z_idx.size
    T, h = fixed_grid(t0, t1, h_max)
    n = T.size - 1
    Xs = np.empty((n + 1, model.nx))
    Fs = np.empty((n + 1, model.nx))
    Us = np.empty((n + 1, model.nu))
    Xs[0], Fs[0] = x, f
    Us[0, :nu] = u_loop
    Us[0, nu:] = hist.delayed(t0)
    x_prev = None
    last = n
    reason, t_stop = "", math.nan
    for k in range(n):
        u_new = np.empty(model.nu)
        u_new[:nu] = u_loop
        if nw:      # the left-hand value at the segment end: no step straddles a jump
            u_new[nu:] = hist.delayed(T[k + 1], left=k == n - 1)
        gamma, c = implicit_formula(method, h, x, x_prev, f)
        z = x + h * f if x_prev is None else 2.0 * x - x_prev
        try:
            z = newton.solve(z, c, gamma, u_new, T[k + 1])
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            reason = "no solution of the implicit step (Newton failed)"
            t_stop = float(T[k + 1])
            stats.message = str(exc)
            last = k
            break
        if not np.isfinite(z).all():
            reason, t_stop = "state not finite", float(T[k + 1])
            last = k
            break
        x_prev, x = x, z
        f = (z - c) / gamma
        Xs[k + 1], Fs[k + 1], Us[k + 1] = x, f, u_new
        y = model.out(x, u_new)
        if nw:
            hist.append(T[k + 1], y[z_idx], source_slope(model, x, u_new, f, z_idx)
                        if slope is None else slope(x, u_new, f))
        why = check(y, x) if check is not None else ""
        if why:
            reason, t_stop = why, float(T[k + 1])
            last = k + 1
            break
    stats.n_steps += last
    return T[:last + 1], Xs[:last + 1], Us[:last + 1], Fs[:last + 1], reason, t_stop


class MethodOfSteps(CompiledSegments):
    """Segments of the opened loop with exact delays (module docstring).

    Parameters
    ----------
    cl : ClosedLoop
        The closed loop (its inputs and outputs come first in the opened model's).
    fused : FusedSystem
        The opened loop compiled: inputs ``cl``'s then one ``w`` per delayed signal, outputs
        ``cl``'s then one ``z`` per delayed signal.
    names : sequence of str
        The delayed signals' names (outputs of the result, ``w``).
    taus : sequence of float
        Their delays (s, > 0).
    sources : sequence of str, optional
        Their sources, ``'<subsystem>.<output>'`` (messages; default ``names``).
    dt : float
        Largest step (s); the step is also at most the smallest delay.
    fine : (float, float)
        Steps of at most ``fine[0]`` during ``fine[1]`` s after each event.
    method : {"trapezoid", "bdf2"}
    interpolation : {"hermite", "linear"}
    t_grid : ndarray, optional
        Output times (sorted); default every step.  Segment ends are always included.
    v_range : (float, float)
        The bus-voltage range of the step checks (pu).
    rtol, atol, newton_tol, max_newton
        Newton convergence (:class:`~etadesign.fast.integrate.ImplicitNewton`).
    """

    engine = "delayed"
    checks_steps = True

    def __init__(self, cl: ClosedLoop, fused: Any, names: Sequence[str],
                 taus: Sequence[float], *, sources: Sequence[str] | None = None,
                 dt: float, fine: tuple[float, float],
                 method: str = "trapezoid", interpolation: str = "hermite",
                 t_grid: np.ndarray | None = None, v_range: tuple[float, float] = (0.2, 2.0),
                 rtol: float = 1e-6, atol: float = 1e-8, newton_tol: float = 1e-3,
                 max_newton: int = 6) -> None:
        super().__init__(cl, method, rtol, atol, fused=fused)
        self.names = list(names)
        self.sources = list(names if sources is None else sources)
        self.taus = np.asarray(taus, dtype=float)
        self.nw = len(self.names)
        self.z_idx = self.ny_loop + np.arange(self.nw)
        self.output_labels = self.output_labels + [f"{n}_source" for n in self.names]
        self.extra_outputs = list(self.names)
        self.h_max = float(min(dt, self.taus.min())) if self.taus.size else float(dt)
        self.fine = fine
        self.interpolation = interpolation
        self.t_grid = t_grid
        self.v_range = v_range
        self.newton_tol, self.max_newton = newton_tol, max_newton
        self.z0 = np.zeros(self.nw)

    # ------------------------------------------------------------------ set-up
    def prepare(self, x: np.ndarray, u: np.ndarray,
                p: RunParameters) -> tuple[np.ndarray, np.ndarray]:
        """The equilibrium of the delayed signals (no feedthrough from w to z: two passes
        suffice; checked) and the model's input there."""
        fused = self.fused
        fused.refresh_parameters(reseed=True)
        network_registers(fused, self.cl, p)
        z0 = np.zeros(self.nw)
        if self.nw:
            for _ in range(2):
                z0 = fused.out(x, np.concatenate([u, z0]))[self.z_idx]
            self._check_no_feedthrough(x, np.concatenate([u, z0]))
        self.z0 = z0
        return x, np.concatenate([u, z0])

    def _check_no_feedthrough(self, x: np.ndarray, u: np.ndarray) -> None:
        """z must not depend on w (retarded, not neutral, type)."""
        y0 = self.fused.out(x, u)[self.z_idx]
        for j in range(self.nw):
            up = u.copy()
            up[self.nu_loop + j] += 1e-3 * max(1.0, abs(up[self.nu_loop + j]))
            if np.max(np.abs(self.fused.out(x, up)[self.z_idx] - y0)) > 1e-12:
                raise ValueError(f"simulate_delayed: the delayed signal {self.sources[j]!r} "
                                 "feeds through to a delayed signal (a neutral delay "
                                 "system); not supported")

    def start(self, monitor: Monitor, event_times: Sequence[float],
              t_final: float) -> list[float]:
        """The breakpoints where an event's jump reaches the delayed inputs (t_ev + tau,
        t_ev + 2 tau) and where the fine steps after each event end."""
        self.monitor = monitor
        self.event_times = list(event_times)
        brk = {round(te + k * tau, 12) for te in event_times for tau in set(self.taus.tolist())
               for k in (1, 2) if te + k * tau < t_final}
        fine_step, fine_span = self.fine
        if fine_span > 0:
            brk |= {round(te + fine_span, 12) for te in event_times
                    if te + fine_span < t_final}
        n_marks = len(brk) + len(self.event_times)
        self.hist = History(self.z0, self.taus, int(t_final / self.h_max) + 4 * n_marks + 16
                            + int(len(self.event_times) * fine_span / fine_step),
                            self.interpolation == "hermite")
        return sorted(brk)

    def begin(self, t0: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The right-hand values at a segment start (after an event or a jump): stored in the
        history."""
        u_full = np.concatenate([u, self.hist.delayed(t0)])
        self.f_start = self.fused.rhs(x, u_full)
        if self.nw:
            self.hist.append(t0, self.fused.out(x, u_full)[self.z_idx],
                             source_slope(self.fused, x, u_full, self.f_start, self.z_idx))
        return u_full

    # ------------------------------------------------------------------ a segment
    def segment(self, t0: float, t1: float, x: np.ndarray, u: np.ndarray,
                t_out: np.ndarray | None) -> Segment:
        fine_step, fine_span = self.fine
        in_fine = any(te - TIME_TOL <= t0 and t1 <= te + fine_span + TIME_TOL
                      for te in self.event_times)
        h_seg = min(self.h_max, fine_step) if in_fine else self.h_max
        stats = IntegrationStats(method=f"delayed/{self.method}")
        newton = ImplicitNewton(self.fused, self.rtol, self.atol, self.newton_tol,
                                self.max_newton, stats)
        Ts, Xs, Us, Fs, reason, t_stop = delayed_steps(
            self.fused, self.hist, x, u, self.f_start, t0, t1, h_seg, self.method, newton, stats,
            self.z_idx, self.monitor.step_reason)
        stats.t_reached = float(Ts[-1])
        grid = self.t_grid
        if grid is None or Ts.size < 2:
            te, Xe, Ue = Ts, Xs.T, Us.T
        else:
            sel = grid[(grid > Ts[0] + TIME_TOL) & (grid < Ts[-1] - TIME_TOL)]
            te = np.concatenate([[Ts[0]], sel, [Ts[-1]]])
            Xe = hermite_interpolate(Ts, Xs, Fs, te).T
            Ue = np.tile(u, (te.size, 1))
            if self.nw:
                Ue = np.hstack([Ue, np.array([Us[0, self.nu_loop:]]
                                             + [self.hist.delayed(tt) for tt in sel]
                                             + [Us[-1, self.nu_loop:]])])
            Ue = Ue.T
        # outputs while the segment's equations hold (a network event changes them)
        Ye = self.fused.out_many(Xe, Ue)
        return Segment(te, Xe, Ue, Ye, stats, True, stats.message, float(Ts[-1]), reason,
                       t_stop)


class _LinearDelayed:
    """dx/dt = A0 x + A1 w with w = x(t - tau): inputs w, outputs z = x (``A1`` None: no
    delayed input)."""

    def __init__(self, A0: np.ndarray, A1: np.ndarray | None) -> None:
        self.A0, self.A1 = A0, A1
        self.nx = A0.shape[0]
        self.nu = 0 if A1 is None else self.nx

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.A0 @ x if self.A1 is None else self.A0 @ x + self.A1 @ u

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.A0

    def out(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return x

    def solve(self, z: np.ndarray, c: np.ndarray, gamma: float, u: np.ndarray,
              t: float) -> np.ndarray:
        """The implicit step's exact solution, z = (I - gamma A0)^-1 (c + gamma A1 u)."""
        if gamma != getattr(self, "gamma", None):
            self.gamma = gamma
            self.M = np.linalg.inv(np.eye(self.nx) - gamma * self.A0)
        return self.M @ (c if self.A1 is None else c + gamma * (self.A1 @ u))


def linear_dde(A0: np.ndarray, A1: np.ndarray, tau: float, x0: np.ndarray, t_final: float,
               dt: float, *, method: str = "trapezoid",
               interpolation: str = "hermite") -> tuple[np.ndarray, np.ndarray]:
    r"""The linear retarded system :math:`\dot x = A_0 x + A_1 x(t - \tau)`,
    :math:`x(t) = x_0` for :math:`t \le 0`, by the method of steps (:func:`delayed_steps`,
    the history of the delayed runs, on one segment).

    Parameters
    ----------
    A0, A1 : ndarray, shape (n, n)
    tau : float
        Delay (s, >= 0; 0: :math:`\dot x = (A_0 + A_1) x`).
    x0 : ndarray, shape (n,)
    t_final : float
        Horizon (s); the last step ends at or after it.
    dt : float
        Step (s); with ``tau / dt`` an integer the history is read at its own samples.
    method, interpolation
        As in :class:`MethodOfSteps`.

    Returns
    -------
    t : ndarray, shape (m + 1,)
    X : ndarray, shape (m + 1, n)
        The state at the steps (one row a step; fewer when a step failed).
    """
    A0, A1 = np.asarray(A0, dtype=float), np.asarray(A1, dtype=float)
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    n_steps = max(1, math.ceil(t_final / dt - 1e-9))
    delayed = tau > 0
    model = _LinearDelayed(A0, A1 if delayed else None) if delayed else \
        _LinearDelayed(A0 + A1, None)
    hist = History(x0.copy(), np.full(x0.size if delayed else 0, float(tau)), n_steps + 16,
                   interpolation == "hermite")
    z_idx = np.arange(x0.size) if delayed else np.arange(0)
    f0 = model.rhs(x0, x0 if delayed else np.zeros(0))
    if delayed:
        hist.append(0.0, x0.copy(), f0)
    stats = IntegrationStats(method=f"dde/{method}")
    T, X, _, _, _, _ = delayed_steps(model, hist, x0.copy(), np.zeros(0), f0, 0.0,
                                     n_steps * dt, dt, method, model, stats, z_idx,
                                     slope=lambda x, u, f: f)      # z = x
    return T, X
