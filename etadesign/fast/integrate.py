"""Integrators for a :class:`~etadesign.fast.compile.FusedSystem`.

* :func:`integrate`: ``scipy.integrate.solve_ivp`` with the analytic
  Jacobian for the implicit methods (BDF, Radau, LSODA; dense, or sparse
  when the Jacobian's pattern makes a sparse LU pay); LSODA through
  ``scipy.integrate.odeint`` (``method="odeint"``: stepping and output
  interpolation stay in Fortran, where ``solve_ivp`` spends most of its
  time in Python per step and per output sample, 3-4x faster here); or a fixed-step
  implicit method (``"trapezoid"``, ``"bdf2"``) solved by a simplified
  Newton iteration on the analytic Jacobian (one LU reused across steps and
  refreshed when the iteration slows down), for fixed-step and stochastic
  studies.
* :func:`integrate_piecewise`: the same, split at breakpoints where the
  input changes (DESIGN.md §5: an event ends a segment rather than being fed
  to an adaptive solver as a discontinuity).
* :func:`euler_maruyama`: fixed-step stochastic integration with
  Ornstein-Uhlenbeck noise on inputs and additive noise on states.

Stiffness of the closed loops: the 1 ms current loop and 1 ms CF filters
give eigenvalues near :math:`-2111 \\pm 1098\\jmath` (eta loop at its
equilibrium), so explicit Euler(-Maruyama) at ``dt = 1 ms`` has
:math:`|1 + h\\lambda| = 1.56 > 1` and diverges; it needs ``dt < 0.7 ms``
and is cheap only for short runs.  The default scheme of
:func:`euler_maruyama` is the linearly implicit (semi-implicit)
θ-Maruyama method

.. math::

    (I - \\theta h J)\\,\\Delta x_n = h f(x_n, u_n) + G\\,\\Delta W_n, \\qquad
    x_{n+1} = x_n + \\Delta x_n,

the first Newton step of the drift-implicit θ-scheme (:math:`\\theta = 1`:
backward Euler in the drift, L-stable; :math:`\\theta = 1/2`: trapezoidal,
A-stable).  It is stable for the stiff linear loops at any ``dt`` with the
Jacobian ``J`` refreshed every ``jac_every`` steps, first-order weak and
strong (additive noise) like Euler-Maruyama.  ``scheme="theta"`` solves
the drift-implicit θ-scheme with Newton instead; ``scheme="explicit"`` is
plain Euler-Maruyama.

Every adaptive integration (``solve_ivp`` and ``odeint``) runs under a
:class:`Budget`: its right-hand side is watched, and the integration stops with
``stats.success = False`` and a message naming the time reached and the cause
when it spends more right-hand sides or wall time than allowed, when the state
stops being finite, or when the algebraic unknowns of a DAE-form system have no
solution at many successive evaluations (``FusedSystem.algebraic.n_fail``).  A
solver that reports a failure (``odeint``'s ``full_output`` message, the
``solve_ivp`` status, the fixed-step Newton iteration) also ends the
integration with ``stats.success = False``; the trajectory then holds the
samples up to the failure and ``stats.t_reached`` the time reached.  The
fixed-step methods need no budget: their number of steps and of Newton
iterations per step is bounded.

Arrays follow python-control and scipy: ``x`` has shape (nx, nt), ``y``
(ny, nt), ``u`` (nu, nt).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import ODEintWarning, odeint, solve_ivp
from scipy.linalg.lapack import dgetrf, dgetrs

from etadesign.fast.compile import FusedSystem
from etadesign.fast.ou import ou_coefficients

__all__ = ["integrate", "integrate_piecewise", "euler_maruyama", "NoiseSpec", "Trajectory",
           "IntegrationStats", "StiffnessWarning", "explicit_amplification", "IVP_METHODS",
           "FIXED_METHODS", "EM_SCHEMES", "Budget", "BudgetExceeded", "BudgetedRHS",
           "check_tolerances", "fixed_grid", "hermite_interpolate", "ImplicitNewton",
           "implicit_formula"]

IVP_METHODS = ("BDF", "Radau", "LSODA", "RK45", "RK23", "DOP853")
ODEINT = "odeint"
IMPLICIT_IVP = ("BDF", "Radau", "LSODA")
FIXED_METHODS = ("trapezoid", "bdf2")
EM_SCHEMES = ("semi-implicit", "theta", "explicit")

class StiffnessWarning(UserWarning):
    """An explicit step is outside the stability region of the linearised system."""


def check_tolerances(owner: str, rtol: Any, atol: Any) -> tuple[float, float]:
    """``rtol`` and ``atol`` as floats; ``ValueError`` unless both are finite and > 0."""
    for name, v in (("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) \
                or not math.isfinite(v) or not v > 0:
            raise ValueError(f"{owner}: parameter {name!r} = {v!r} is outside the accepted "
                             "range (0, inf) (a finite positive tolerance)")
    return float(rtol), float(atol)


class BudgetExceeded(RuntimeError):
    """An integration stopped by its :class:`Budget` (``t``: the time reached)."""

    def __init__(self, message: str, t: float):
        super().__init__(message)
        self.t = t


@dataclass(frozen=True)
class Budget:
    """Limits of one adaptive integration (one segment of a run).

    Attributes
    ----------
    max_rhs : int or None
        Right-hand-side evaluations (None: unlimited).
    max_wall : float or None
        Wall time (s; None: unlimited).
    max_unsolved : int or None
        Successive evaluations at which the algebraic unknowns of a DAE-form
        system have no solution (the network lost its solution; None:
        unlimited).  A single failing trial point of a step is not enough:
        the solver may still step back to where the network is solvable.
    """

    max_rhs: int | None = None
    max_wall: float | None = None
    max_unsolved: int | None = None

    def __post_init__(self) -> None:
        for name in ("max_rhs", "max_unsolved"):
            v = getattr(self, name)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer))
                                  or v < 1):
                raise ValueError(f"Budget: parameter {name!r} = {v!r} is outside the accepted "
                                 "range: an integer >= 1, or None")
        v = self.max_wall
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not math.isfinite(v) or v <= 0):
            raise ValueError(f"Budget: parameter 'max_wall' = {v!r} is outside the accepted "
                             "range (0, inf) s, or None")


class BudgetedRHS:
    """A right-hand side ``f(t, x, u)`` watched by a :class:`Budget`.

    Each call counts; it raises :class:`BudgetExceeded` when the state is not
    finite or a limit of the budget is passed.  ``algebraic`` (an object with a
    failure counter ``n_fail``, e.g. ``FusedSystem.algebraic``) enables the
    ``max_unsolved`` test.
    """

    def __init__(self, rhs: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
                 budget: Budget | None = None, algebraic: Any = None):
        self.f = rhs
        self.b = budget or Budget()
        self.start = time.perf_counter()
        self.n = 0
        self.t = math.nan
        self.unsolved = 0
        self.alg = algebraic if self.b.max_unsolved else None

    def __call__(self, t: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self.n += 1
        self.t = float(t)
        if not math.isfinite(float(np.sum(x))):
            raise BudgetExceeded(f"the state is not finite at t = {t:.9g} s", t)
        b = self.b
        if b.max_rhs is not None and self.n > b.max_rhs:
            raise BudgetExceeded(f"step budget exhausted: {b.max_rhs} right-hand sides by "
                                 f"t = {t:.9g} s", t)
        if b.max_wall is not None and (self.n & 31) == 0 \
                and time.perf_counter() - self.start > b.max_wall:
            raise BudgetExceeded(f"wall-clock budget exhausted: {b.max_wall:g} s "
                                 f"({self.n} right-hand sides) by t = {t:.9g} s", t)
        if self.alg is None:
            return self.f(t, x, u)
        fails = self.alg.n_fail
        f = self.f(t, x, u)
        self.unsolved = self.unsolved + 1 if self.alg.n_fail > fails else 0
        if self.unsolved >= b.max_unsolved:
            raise BudgetExceeded(f"the algebraic (network) equations have no solution at "
                                 f"{self.unsolved} successive evaluations, t = {t:.9g} s", t)
        return f


def _watch(fused: FusedSystem, budget: Budget | None) -> BudgetedRHS:
    return BudgetedRHS(lambda t, x, u: fused.rhs(x, u), budget,
                       getattr(fused, "algebraic", None))


def explicit_amplification(fused: FusedSystem, x: Sequence[float], u: Sequence[float],
                           dt: float) -> float:
    """Largest :math:`|1 + h\\lambda|` over the eigenvalues of df/dx at ``(x, u)``.

    Explicit Euler(-Maruyama) amplifies the linearised dynamics by this factor
    per step; above 1 it diverges (or, through the limits, oscillates).
    """
    lam = np.linalg.eigvals(fused.jac_x(np.asarray(x, float), np.asarray(u, float)))
    return float(np.max(np.abs(1.0 + dt * lam))) if lam.size else 1.0


# --------------------------------------------------------------------------- results
@dataclass
class IntegrationStats:
    """Work and outcome of one integration.

    Attributes
    ----------
    method : str
    n_rhs, n_jac, n_lu : int
        Right-hand-side and Jacobian evaluations and LU factorisations.
    n_steps : int
        Accepted steps (fixed-step methods) or returned samples
        (``solve_ivp``, which does not report its step count).
    n_newton : int
        Newton iterations (fixed-step implicit methods); for the compiled
        Euler-Maruyama loop, the iterations of its network solves.
    n_out : int
        Output evaluations.
    wall_s : float
        Wall time including the output evaluation (s).
    success : bool
    message : str
        The solver's or the budget's message when ``success`` is False.
    t_reached : float
        Time the integration reached (s; the end of the interval on success).
    """

    method: str
    n_rhs: int = 0
    n_jac: int = 0
    n_lu: int | None = 0
    n_steps: int = 0
    n_newton: int = 0
    n_out: int = 0
    wall_s: float = 0.0
    success: bool = True
    message: str = ""
    t_reached: float = math.nan

    def add(self, other: IntegrationStats) -> None:
        """Accumulate the counts and times of another segment."""
        for name in ("n_rhs", "n_jac", "n_steps", "n_newton", "n_out", "wall_s"):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.n_lu = None if self.n_lu is None or other.n_lu is None else self.n_lu + other.n_lu
        self.success = self.success and other.success
        if other.message:
            self.message = other.message
        if not math.isnan(other.t_reached):
            self.t_reached = other.t_reached


@dataclass
class Trajectory:
    """Time samples of states, inputs and outputs.

    Attributes
    ----------
    t : ndarray, shape (nt,)
    x : ndarray, shape (nx, nt)
    y : ndarray, shape (ny, nt)
    u : ndarray, shape (nu, nt)
    stats : IntegrationStats
    state_labels, input_labels, output_labels : list of str
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    stats: IntegrationStats
    state_labels: list[str] = field(default_factory=list)
    input_labels: list[str] = field(default_factory=list)
    output_labels: list[str] = field(default_factory=list)

    def output(self, name: str) -> np.ndarray:
        """Samples of the output ``name``."""
        return self.y[self.output_labels.index(name)]

    def state(self, name: str) -> np.ndarray:
        """Samples of the state ``name``."""
        return self.x[self.state_labels.index(name)]

    def __iter__(self):
        """Unpack as ``t, x, y, stats``."""
        return iter((self.t, self.x, self.y, self.stats))


def _input_function(fused: FusedSystem, u: Any) -> Callable[[float], np.ndarray]:
    if callable(u):
        def ufun(t: float) -> np.ndarray:
            v = np.asarray(u(t), dtype=float).reshape(-1)
            if v.size != fused.nu:
                raise ValueError(f"input function returned {v.size} values, expected "
                                 f"{fused.nu} ({fused.input_labels})")
            return v
        return ufun
    v = np.zeros(fused.nu) if u is None else np.asarray(u, dtype=float).reshape(-1)
    if v.size != fused.nu:
        raise ValueError(f"input has {v.size} values, expected {fused.nu} "
                         f"({fused.input_labels})")
    v = v.copy()
    return lambda t: v


def _trajectory(fused: FusedSystem, t: np.ndarray, x: np.ndarray, ufun: Callable,
                stats: IntegrationStats, t_start: float) -> Trajectory:
    U = np.column_stack([ufun(tk) for tk in t]) if t.size else np.zeros((fused.nu, 0))
    n0 = fused.n_out
    y = fused.out_many(x, U) if t.size else np.zeros((fused.ny, 0))
    stats.n_out = fused.n_out - n0
    stats.wall_s = time.perf_counter() - t_start
    return Trajectory(t, x, y, U, stats, list(fused.state_labels), list(fused.input_labels),
                      list(fused.output_labels))


# --------------------------------------------------------------------------- solve_ivp
def integrate(fused: FusedSystem, x0: Sequence[float], u: Any, t_span: tuple[float, float],
              t_eval: Sequence[float] | None = None, *, method: str = "BDF",
              rtol: float = 1e-6, atol: float = 1e-8, max_step: float = math.inf,
              first_step: float | None = None, dt: float | None = None,
              sparse: bool | None = None, newton_tol: float = 1e-3,
              max_newton: int = 6, budget: Budget | None = None) -> Trajectory:
    """Integrate ``dx/dt = f(x, u(t))`` over ``t_span``.

    Parameters
    ----------
    fused : FusedSystem
        Compiled system (with Jacobians for the implicit methods).
    x0 : array_like, shape (nx,)
        Initial state.
    u : array_like, shape (nu,), or callable ``u(t) -> (nu,)``
        Input, constant over the interval or a function of time (keep it
        smooth; split discontinuities with :func:`integrate_piecewise`).
    t_span : (float, float)
        Interval.
    t_eval : array_like, optional
        Output times (inside ``t_span``).  Default: the solver's steps
        (``solve_ivp``), the step grid (fixed-step methods) or the two ends
        of ``t_span`` (``odeint``).
    method : {"BDF", "Radau", "LSODA", "RK45", "RK23", "DOP853", "odeint", "trapezoid", "bdf2"}
        ``solve_ivp`` method (the implicit ones get the analytic Jacobian),
        LSODA through ``odeint`` (analytic Jacobian), or a fixed-step
        implicit method with step ``dt``.
    rtol, atol : float
        Tolerances (``solve_ivp``); for the fixed-step methods they scale
        the Newton convergence test.
    max_step, first_step : float
        Passed to ``solve_ivp``.
    dt : float, optional
        Step of the fixed-step methods (default ``max_step`` if finite); the
        interval is divided into equal steps no longer than ``dt``.
    sparse : bool, optional
        Give BDF/Radau the sparse Jacobian (default: ``fused.sparse_pays``).
        LSODA always takes the dense one.
    newton_tol : float
        Fixed-step methods: Newton stops when the RMS of the update scaled by
        ``atol + rtol |x|`` is below this.
    max_newton : int
        Fixed-step methods: iterations before the Jacobian is refreshed (and
        then before the step fails).
    budget : Budget, optional
        Limits of the adaptive methods (default: none; the state must stay
        finite in any case).

    Returns
    -------
    Trajectory
        Iterable as ``t, x, y, stats``.  On a failure (``stats.success``
        False) it holds the samples up to the failure, ``stats.message`` says
        why and ``stats.t_reached`` where.

    Raises
    ------
    ValueError
        For bad arguments (tolerances not finite and positive, unknown method).
    """
    rtol, atol = check_tolerances("integrate", rtol, atol)
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.size != fused.nx:
        raise ValueError(f"x0 has {x0.size} values, expected {fused.nx}")
    ufun = _input_function(fused, u)
    t0, t1 = float(t_span[0]), float(t_span[1])
    if method in FIXED_METHODS:
        step = dt if dt is not None else max_step
        if not (step and math.isfinite(step) and step > 0):
            raise ValueError(f"integrate: method {method!r} needs a finite step dt > 0")
        return _fixed_step(fused, x0, ufun, t0, t1, float(step), method, t_eval, rtol, atol,
                           newton_tol, max_newton)
    if method == ODEINT:
        return _odeint(fused, x0, ufun, t0, t1, t_eval, rtol, atol, max_step, first_step,
                       budget)
    if method not in IVP_METHODS:
        raise ValueError(f"integrate: method {method!r} is not one of "
                         f"{list(IVP_METHODS + (ODEINT,) + FIXED_METHODS)}")
    start = time.perf_counter()
    n0 = (fused.n_rhs, fused.n_jac)
    kwargs: dict[str, Any] = {"rtol": rtol, "atol": atol, "max_step": max_step}
    if first_step is not None:
        kwargs["first_step"] = first_step
    if t_eval is not None:
        kwargs["t_eval"] = np.asarray(t_eval, dtype=float)
    if method in IMPLICIT_IVP:
        if not fused.has_jacobian:
            raise ValueError(f"integrate: method {method!r} needs a system compiled with "
                             "jacobian=True")
        use_sparse = fused.sparse_pays if sparse is None else sparse
        if use_sparse and method != "LSODA":
            kwargs["jac"] = lambda t, x: fused.jac_x_sparse(x, ufun(t))
        else:
            kwargs["jac"] = lambda t, x: fused.jac_x(x, ufun(t))
    watch = _watch(fused, budget)
    try:
        sol = solve_ivp(lambda t, x: watch(t, x, ufun(t)), (t0, t1), x0, method=method,
                        **kwargs)
    except BudgetExceeded as exc:
        stats = IntegrationStats(method=method, n_rhs=fused.n_rhs - n0[0],
                                 n_jac=fused.n_jac - n0[1], success=False, message=str(exc),
                                 t_reached=exc.t)
        return _trajectory(fused, np.array([t0]), x0[:, None].copy(), ufun, stats, start)
    ok = bool(sol.success) and sol.status == 0
    t_reached = t1 if ok else (watch.t if math.isfinite(watch.t) else t0)
    stats = IntegrationStats(method=method, n_rhs=fused.n_rhs - n0[0],
                             n_jac=fused.n_jac - n0[1], n_lu=int(getattr(sol, "nlu", 0)),
                             n_steps=int(sol.t.size), success=ok,
                             message="" if ok else str(sol.message),
                             t_reached=t_reached)
    return _trajectory(fused, sol.t, sol.y, ufun, stats, start)


def _odeint(fused: FusedSystem, x0: np.ndarray, ufun: Callable, t0: float, t1: float,
            t_eval: Sequence[float] | None, rtol: float, atol: float, max_step: float,
            first_step: float | None, budget: Budget | None) -> Trajectory:
    start = time.perf_counter()
    if not fused.has_jacobian:
        raise ValueError("integrate: method 'odeint' needs a system compiled with jacobian=True")
    t = np.array([t0, t1] if t_eval is None else t_eval, dtype=float)
    if t.size == 0 or t[0] != t0:
        t_grid = np.concatenate([[t0], t])
    else:
        t_grid = t
    n0 = (fused.n_rhs, fused.n_jac)
    watch = _watch(fused, budget)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ODEintWarning)
            X, info = odeint(lambda tt, x: watch(tt, x, ufun(tt)), x0, t_grid,
                             Dfun=lambda tt, x: fused.jac_x(x, ufun(tt)), tfirst=True,
                             rtol=rtol, atol=atol,
                             hmax=max_step if math.isfinite(max_step) else 0.0,
                             h0=first_step or 0.0, mxstep=10**6, full_output=True)
    except BudgetExceeded as exc:
        stats = IntegrationStats(method=ODEINT, n_rhs=fused.n_rhs - n0[0],
                                 n_jac=fused.n_jac - n0[1], n_lu=None, success=False,
                                 message=str(exc), t_reached=exc.t)
        return _trajectory(fused, np.array([t0]), x0[:, None].copy(), ufun, stats, start)
    # odeint reports LSODA's return flag through its message only; on a failure the rows
    # after the last output time reached are not solutions (tcur: the time reached at each
    # output, garbage after the failure)
    ok = info["message"] == "Integration successful."
    n_good = t_grid.size
    t_reached = t1
    if not ok:
        tcur = np.asarray(info["tcur"], dtype=float)
        reached = tcur >= t_grid[1:] - 1e-12 * np.maximum(1.0, np.abs(t_grid[1:]))
        n_good = 1 + int(np.argmin(reached)) if not reached.all() else t_grid.size
        n_good = min(n_good, t_grid.size)
        t_reached = float(tcur[n_good - 1]) if n_good - 1 < tcur.size else t0
        if not (math.isfinite(t_reached) and t0 <= t_reached <= t1):
            t_reached = float(t_grid[n_good - 1])
        if not np.all(np.isfinite(X[:n_good])):
            n_good = int(np.argmin(np.all(np.isfinite(X), axis=1))) or 1
    skip = t_grid.size - t.size
    X = X[skip:max(n_good, skip + 1)].T.copy()
    t = t[:X.shape[1]]
    nst = info.get("nst", [])
    stats = IntegrationStats(method=ODEINT, n_rhs=fused.n_rhs - n0[0], n_jac=fused.n_jac - n0[1],
                             n_lu=None, n_steps=int(nst[n_good - 2]) if len(nst) and n_good > 1
                             else 0, success=ok,
                             message="" if ok else f"odeint (LSODA): {info['message']}",
                             t_reached=t_reached)
    return _trajectory(fused, t, X, ufun, stats, start)


# --------------------------------------------------------------------------- fixed step
def _lu_factor(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LU factors of A (LAPACK getrf directly: the scipy.linalg wrappers cost more than the
    factorisation at this size)."""
    lu, piv, info = dgetrf(A)
    if info > 0:
        raise np.linalg.LinAlgError("singular iteration matrix I - gamma J")
    return lu, piv


def _lu_solve(lu: tuple[np.ndarray, np.ndarray], b: np.ndarray) -> np.ndarray:
    return dgetrs(lu[0], lu[1], b)[0]


def _scaled_rms(dz: np.ndarray, z: np.ndarray, rtol: float, atol: float) -> float:
    v = dz / (atol + rtol * np.abs(z))
    return math.sqrt(float(v @ v) / max(v.size, 1))


class ImplicitNewton:
    """Simplified Newton for ``z = c + gamma f(z, u)`` with a reused LU of I - gamma J."""

    def __init__(self, fused: FusedSystem, rtol: float, atol: float, tol: float, maxit: int,
                 stats: IntegrationStats):
        self.fused, self.rtol, self.atol, self.tol, self.maxit = fused, rtol, atol, tol, maxit
        self.stats = stats
        self.J: np.ndarray | None = None
        self.lu: tuple | None = None
        self.gamma = math.nan
        self.eye = np.eye(fused.nx)

    def _factor(self, gamma: float) -> None:
        self.lu = _lu_factor(self.eye - gamma * self.J)
        self.gamma = gamma
        self.stats.n_lu += 1

    def _refresh(self, z: np.ndarray, u: np.ndarray, gamma: float) -> None:
        self.J = self.fused.jac_x(z, u)
        self._factor(gamma)

    def solve(self, z: np.ndarray, c: np.ndarray, gamma: float, u: np.ndarray, t: float
              ) -> np.ndarray:
        """Solve from the predictor ``z``; raise ``RuntimeError`` when Newton fails.

        Three attempts: the stored LU; a Jacobian refreshed at the
        predictor; full Newton (Jacobian refreshed at every iterate).  An
        attempt stops when the update, scaled by ``atol + rtol |z|``, has an
        RMS below ``tol`` or its linear-convergence estimate
        ``rate / (1 - rate) * err`` is; it gives up when the rate exceeds 0.5
        (first attempt) or 1.
        """
        if self.J is None:
            self._refresh(z, u, gamma)
        elif gamma != self.gamma:
            self._factor(gamma)
        z0 = z.copy()
        for attempt in range(3):
            if attempt == 1:
                self._refresh(z0, u, gamma)
            z = z0.copy()
            prev = math.inf
            for it in range(self.maxit):
                if attempt == 2 and it > 0:
                    self._refresh(z, u, gamma)
                r = z - c - gamma * self.fused.rhs(z, u)
                self.stats.n_newton += 1
                dz = _lu_solve(self.lu, -r)
                z += dz
                err = _scaled_rms(dz, z, self.rtol, self.atol)
                if not math.isfinite(err):
                    break
                if err < self.tol:
                    return z
                if prev < math.inf:
                    rate = err / prev
                    if rate >= (0.5 if attempt == 0 else 1.0):
                        break
                    if rate / (1.0 - rate) * err < self.tol:
                        return z
                prev = err
        raise RuntimeError(f"fixed-step Newton iteration failed to converge at t = {t:.6g} s "
                           "(reduce dt)")


def implicit_formula(method: str, h: float, x: np.ndarray, x_prev: np.ndarray | None,
                     f: np.ndarray) -> tuple[float, np.ndarray]:
    r"""The implicit equation :math:`z = c + \gamma f(z, u_{n+1})` of one fixed step.

    ``"trapezoid"``: :math:`x_{n+1} = x_n + \tfrac h2 (f_n + f_{n+1})`, so
    :math:`\gamma = h/2`, :math:`c = x_n + \tfrac h2 f_n`.  ``"bdf2"``:
    :math:`x_{n+1} = \tfrac13 (4 x_n - x_{n-1}) + \tfrac{2h}3 f_{n+1}`; its first step
    (``x_prev`` None) is backward Euler, :math:`\gamma = h`, :math:`c = x_n`.

    Parameters
    ----------
    method : {"trapezoid", "bdf2"}
    h : float
        Step (s).
    x, x_prev : ndarray
        :math:`x_n` and :math:`x_{n-1}` (None at the first step of a segment).
    f : ndarray
        :math:`f_n` (the derivative the previous implicit step satisfied).

    Returns
    -------
    gamma, c
    """
    if method == "trapezoid":
        return 0.5 * h, x + 0.5 * h * f
    if x_prev is None:
        return h, x
    return 2.0 * h / 3.0, (4.0 * x - x_prev) / 3.0


def _fixed_step(fused: FusedSystem, x0: np.ndarray, ufun: Callable, t0: float, t1: float,
                dt: float, method: str, t_eval: Sequence[float] | None, rtol: float,
                atol: float, newton_tol: float, max_newton: int) -> Trajectory:
    start = time.perf_counter()
    if not fused.has_jacobian:
        raise ValueError(f"integrate: method {method!r} needs a system compiled with "
                         "jacobian=True")
    stats = IntegrationStats(method=method)
    n_rhs0, n_jac0 = fused.n_rhs, fused.n_jac
    T, h = fixed_grid(t0, t1, dt)
    n = T.size - 1
    Xs = np.empty((n + 1, fused.nx))
    Fs = np.empty((n + 1, fused.nx))
    newton = ImplicitNewton(fused, rtol, atol, newton_tol, max_newton, stats)
    x = x0.copy()
    f = fused.rhs(x, ufun(t0))
    Xs[0], Fs[0] = x, f
    x_prev = None
    for k in range(n):
        u_new = ufun(T[k + 1])
        gamma, c = implicit_formula(method, h, x, x_prev, f)
        z = x if x_prev is None else 2.0 * x - x_prev
        try:
            z = newton.solve(z, c, gamma, u_new, T[k + 1])
            if not math.isfinite(float(np.sum(z))):
                raise RuntimeError(f"the state is not finite at t = {T[k + 1]:.9g} s")
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            stats.success, stats.message = False, f"{method}: {exc}"
            T, Xs, Fs = T[:k + 1], Xs[:k + 1], Fs[:k + 1]
            break
        x_prev, x = x, z
        f = (z - c) / gamma                # the derivative the implicit formula satisfies
        Xs[k + 1], Fs[k + 1] = x, f
    stats.n_steps = T.size - 1
    stats.n_rhs, stats.n_jac = fused.n_rhs - n_rhs0, fused.n_jac - n_jac0
    stats.t_reached = float(T[-1])
    if t_eval is None:
        t_out, X = T, Xs.T.copy()
    else:
        t_out = np.asarray(t_eval, dtype=float)
        if not stats.success:          # no samples past the last converged step
            t_out = t_out[t_out <= T[-1]]
        X = hermite_interpolate(T, Xs, Fs, t_out).T
    return _trajectory(fused, t_out, X, ufun, stats, start)


def fixed_grid(t0: float, t1: float, h_max: float) -> tuple[np.ndarray, float]:
    """The fewest equal steps of at most ``h_max`` over [t0, t1]: times and step."""
    n = max(1, math.ceil((t1 - t0) / h_max - 1e-9))
    h = (t1 - t0) / n
    T = t0 + h * np.arange(n + 1)
    T[-1] = t1
    return T, h


def hermite_interpolate(T: np.ndarray, X: np.ndarray, F: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Cubic Hermite interpolation of grid values X and slopes F at times t."""
    if T.size == 1:
        return np.repeat(X[:1], t.size, axis=0)
    k = np.clip(np.searchsorted(T, t, side="right") - 1, 0, T.size - 2)
    h = (T[k + 1] - T[k])[:, None]
    s = ((t - T[k])[:, None]) / h
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s ** 2 * (3 - 2 * s)
    h11 = s ** 2 * (s - 1)
    return h00 * X[k] + h10 * h * F[k] + h01 * X[k + 1] + h11 * h * F[k + 1]


# --------------------------------------------------------------------------- segments
def integrate_piecewise(fused: FusedSystem, x0: Sequence[float], breakpoints: Sequence[float],
                        inputs: Sequence[Any], t_eval: Sequence[Sequence[float]] | None = None,
                        **kwargs: Any) -> Trajectory:
    """Integrate segment by segment, the input changing at the breakpoints.

    Parameters
    ----------
    fused : FusedSystem
    x0 : array_like
        State at ``breakpoints[0]``.
    breakpoints : sequence of float
        ``t_0 < t_1 < ... < t_m``: segment ``i`` spans ``[t_i, t_{i+1}]``.
    inputs : sequence
        One input (constant array or callable) per segment.
    t_eval : sequence of arrays, optional
        Output times of each segment; the segment's end is added when missing.
    **kwargs
        Passed to :func:`integrate` (method, tolerances, ...).

    Returns
    -------
    Trajectory
        Segments concatenated; each breakpoint appears twice, with the
        outputs before and after the input change.
    """
    bp = [float(b) for b in breakpoints]
    if len(inputs) != len(bp) - 1:
        raise ValueError(f"integrate_piecewise: {len(bp) - 1} segments but {len(inputs)} "
                         "inputs")
    if any(b1 <= b0 for b0, b1 in zip(bp[:-1], bp[1:], strict=True)):
        raise ValueError("integrate_piecewise: breakpoints must increase")
    parts: list[Trajectory] = []
    x = np.asarray(x0, dtype=float)
    for i, u in enumerate(inputs):
        te = None
        if t_eval is not None:
            te = np.asarray(t_eval[i], dtype=float)
            if te.size == 0 or te[-1] < bp[i + 1]:
                te = np.append(te, bp[i + 1])
        tr = integrate(fused, x, u, (bp[i], bp[i + 1]), te, **kwargs)
        parts.append(tr)
        if not tr.stats.success:
            break
        x = tr.x[:, -1]
    stats = IntegrationStats(method=parts[0].stats.method)
    for p in parts:
        stats.add(p.stats)
    return Trajectory(np.concatenate([p.t for p in parts]),
                      np.concatenate([p.x for p in parts], axis=1),
                      np.concatenate([p.y for p in parts], axis=1),
                      np.concatenate([p.u for p in parts], axis=1), stats,
                      parts[0].state_labels, parts[0].input_labels, parts[0].output_labels)


# --------------------------------------------------------------------------- stochastic
@dataclass(frozen=True)
class NoiseSpec:
    """Stochastic excitation: OU noise on inputs, additive noise on states.

    Parameters
    ----------
    u_mean : array_like or callable, optional
        Deterministic input (constant or ``u(t)``); zeros by default.
    input_sigma : mapping of str to float
        Stationary standard deviation of the Ornstein-Uhlenbeck noise added
        to each named input (input units).
    input_tau : float or mapping of str to float
        Correlation time of that noise (s, > 0; the inverse of the noise
        speed).  Sampled exactly (:mod:`etadesign.fast.ou`):
        :math:`\\eta_{n+1} = a\\eta_n + \\sigma\\sqrt{1 - a^2}\\,\\xi_n`,
        :math:`a = e^{-h/\\tau}`, starting from 0.  ``inf`` (noise speed 0):
        the noise stays at 0, a deterministic run on the same draws.
    state_sigma : mapping of str to float
        Diffusion of additive white noise on each named state,
        :math:`dx = f\\,dt + \\sigma\\,dW` (state units per sqrt(s)).
    """

    u_mean: Any = None
    input_sigma: Mapping[str, float] = field(default_factory=dict)
    input_tau: float | Mapping[str, float] = 1.0
    state_sigma: Mapping[str, float] = field(default_factory=dict)


def euler_maruyama(fused: FusedSystem, x0: Sequence[float], excitation: Any, dt: float,
                   n_steps: int, seed: int | np.random.Generator | None = None, *,
                   scheme: str = "semi-implicit", theta: float = 1.0, jac_every: int = 10,
                   save_every: int = 1, t0: float = 0.0, rtol: float = 1e-6,
                   atol: float = 1e-8, newton_tol: float = 1e-3,
                   max_newton: int = 6, compiled: bool | None = None,
                   network_tol: float | None = None, predict: bool = True) -> Trajectory:
    """Fixed-step stochastic integration (see the module docstring for the schemes).

    Parameters
    ----------
    fused : FusedSystem
    x0 : array_like
        Initial state.
    excitation : NoiseSpec, array_like or callable
        A :class:`NoiseSpec`, or a deterministic input (constant or ``u(t)``;
        a callable may close over its own random samples).
    dt : float
        Step (s).
    n_steps : int
        Number of steps.
    seed : int or numpy.random.Generator, optional
        Seed of the noise.
    scheme : {"semi-implicit", "theta", "explicit"}
    theta : float
        Implicitness of the drift (``0.5 <= theta <= 1`` for the implicit
        schemes).
    jac_every : int
        Steps between Jacobian refreshes (semi-implicit scheme; the theta
        scheme refreshes when Newton slows down).
    save_every : int
        Store every ``save_every``-th step (the first and the last are kept).
    t0 : float
        Initial time.
    rtol, atol, newton_tol, max_newton
        Newton convergence of ``scheme="theta"`` (see :func:`integrate`).
    compiled : bool, optional
        Run the semi-implicit scheme as one compiled loop
        (:mod:`etadesign.fast.compiled_em`; same path for the same seed).
        Default: when the system is on the tape backend and the mean input is
        constant.  ``True`` where that is not possible raises ``ValueError``.
    network_tol : float, optional
        Compiled loop: tolerance of the network solve, max |h| (pu, > 0;
        default ``etadesign.fast.algebraic.NEWTON_TOL``, 1e-12).
    predict : bool
        Compiled loop: start each network solve from the first-order
        prediction of z (:mod:`etadesign.fast.compiled_em`).

    Returns
    -------
    Trajectory
        With the sampled inputs in ``u``.
    """
    start = time.perf_counter()
    if scheme not in EM_SCHEMES:
        raise ValueError(f"euler_maruyama: scheme {scheme!r} is not one of {list(EM_SCHEMES)}")
    if scheme != "explicit" and not (0.5 <= theta <= 1.0):
        raise ValueError(f"euler_maruyama: theta = {theta!r} is outside [0.5, 1]")
    if scheme != "explicit" and not fused.has_jacobian:
        raise ValueError("euler_maruyama: implicit schemes need jacobian=True")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"euler_maruyama: dt = {dt!r} must be positive")
    n_steps = int(n_steps)
    if n_steps < 1 or save_every < 1 or jac_every < 1:
        raise ValueError("euler_maruyama: n_steps, save_every and jac_every must be >= 1")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    spec = excitation if isinstance(excitation, NoiseSpec) else NoiseSpec(u_mean=excitation)
    umean = _input_function(fused, spec.u_mean)
    in_idx = [fused.index(n, "input") for n in spec.input_sigma]
    in_sig = np.array([float(s) for s in spec.input_sigma.values()])
    taus = np.array([float(spec.input_tau[n]) if isinstance(spec.input_tau, Mapping)
                     else float(spec.input_tau) for n in spec.input_sigma])
    if not np.all(taus > 0):
        raise ValueError(f"euler_maruyama: input_tau = {taus.tolist()} is outside the "
                         "accepted range (0, inf] s")
    if network_tol is not None and not (network_tol > 0 and math.isfinite(network_tol)):
        raise ValueError(f"euler_maruyama: network_tol = {network_tol!r} is outside the "
                         "accepted range (0, inf) pu")
    a_ou, b_ou = ou_coefficients(1.0 / taus, in_sig, dt) if taus.size else (taus, taus)
    st_idx = [fused.index(n, "state") for n in spec.state_sigma]
    st_sig = np.array([float(s) for s in spec.state_sigma.values()]) * math.sqrt(dt)

    stats = IntegrationStats(method=f"euler_maruyama/{scheme}")
    n_rhs0, n_jac0 = fused.n_rhs, fused.n_jac
    eta = np.zeros(len(in_idx))
    x = np.asarray(x0, dtype=float).reshape(-1).copy()
    if x.size != fused.nx:
        raise ValueError(f"x0 has {x.size} values, expected {fused.nx}")
    keep = list(range(0, n_steps + 1, save_every))
    if keep[-1] != n_steps:
        keep.append(n_steps)
    Xs = np.empty((len(keep), fused.nx))
    Us = np.empty((len(keep), fused.nu))
    ts = t0 + dt * np.asarray(keep, dtype=float)
    slot = 0

    def inputs(t: float, eta: np.ndarray) -> np.ndarray:
        u = umean(t).copy()
        u[in_idx] += eta
        return u

    from etadesign.fast.compiled_em import compiled_em_available, run_compiled_em

    can_compile = (scheme == "semi-implicit" and compiled_em_available(fused)
                   and not callable(spec.u_mean))
    if compiled and not can_compile:
        raise ValueError("euler_maruyama: compiled=True needs scheme='semi-implicit', a "
                         "system on the numba tape backend and a constant mean input")
    if network_tol is not None and not (can_compile and compiled is not False):
        raise ValueError("euler_maruyama: network_tol applies to the compiled loop only")
    if can_compile and compiled is not False:
        n_draw = len(st_idx) + len(in_idx)
        noise = rng.standard_normal((n_steps, n_draw)) if n_draw else np.zeros((n_steps, 0))
        mask = np.zeros(n_steps + 1, dtype=bool)
        mask[keep] = True
        Xs, Us, failed, n_jac, n_fail, n_it = run_compiled_em(
            fused, x, umean(t0), np.asarray(in_idx, dtype=np.int64), a_ou, b_ou,
            np.asarray(st_idx, dtype=np.int64), st_sig, noise, dt, n_steps, theta,
            jac_every, mask, network_tol=network_tol, predict=predict)
        stats.n_newton = n_it
        stats.method += "/compiled"
        slot = Xs.shape[0]
        if failed >= 0:
            slot = int(np.searchsorted(keep, failed, side="right"))
            stats.success = False
            stats.message = (f"state not finite at t = {t0 + failed * dt:.6g} s ({scheme} "
                             f"scheme, dt = {dt:g} s)")
        if n_fail:
            stats.success = False
            stats.message = (f"the algebraic equations had no solution at {n_fail} steps "
                             "(network collapse)")
        stats.n_rhs, stats.n_jac = min(n_steps, failed if failed >= 0 else n_steps), n_jac
        stats.n_lu = n_jac
        fused.n_rhs += stats.n_rhs
        fused.n_jac += n_jac
        return _em_trajectory(fused, ts[:slot], Xs[:slot], Us[:slot], t0, dt, stats, start)

    eye = np.eye(fused.nx)
    lu = None
    newton = ImplicitNewton(fused, rtol, atol, newton_tol, max_newton, stats) \
        if scheme == "theta" else None
    u = inputs(t0, eta)
    if scheme == "explicit" and fused.has_jacobian:
        amp = explicit_amplification(fused, x, u, dt)
        if amp > 1.0:
            warnings.warn(f"euler_maruyama: the explicit scheme amplifies the linearised "
                          f"dynamics by {amp:.3g} per step at dt = {dt:g} s (unstable); use "
                          "scheme='semi-implicit' or a smaller dt", StiffnessWarning,
                          stacklevel=2)
    for k in range(n_steps + 1):
        if slot < len(keep) and keep[slot] == k:
            Xs[slot], Us[slot] = x, u
            slot += 1
        if k == n_steps:
            break
        t = t0 + k * dt
        dW = np.zeros(fused.nx)
        if st_idx:
            dW[st_idx] = st_sig * rng.standard_normal(len(st_idx))
        eta_new = a_ou * eta + b_ou * rng.standard_normal(len(in_idx)) if in_idx else eta
        u_new = inputs(t + dt, eta_new)
        f = fused.rhs(x, u)
        if scheme == "explicit":
            x = x + dt * f + dW
        elif scheme == "semi-implicit":
            if lu is None or k % jac_every == 0:
                lu = _lu_factor(eye - theta * dt * fused.jac_x(x, u))
                stats.n_lu += 1
            x = x + _lu_solve(lu, dt * f + dW)
        else:
            c = x + (1.0 - theta) * dt * f + dW
            try:
                x = newton.solve(x + dt * f + dW, c, theta * dt, u_new, t + dt)
            except RuntimeError as exc:
                stats.success, stats.message = False, str(exc)
                break
        if not math.isfinite(float(np.sum(np.abs(x)))):
            stats.success = False
            stats.message = (f"state not finite at t = {t + dt:.6g} s ({scheme} scheme, "
                             f"dt = {dt:g} s)")
            break
        eta, u = eta_new, u_new
    stats.n_rhs, stats.n_jac = fused.n_rhs - n_rhs0, fused.n_jac - n_jac0
    return _em_trajectory(fused, ts[:slot], Xs[:slot], Us[:slot], t0, dt, stats, start)


def _em_trajectory(fused: FusedSystem, ts: np.ndarray, Xs: np.ndarray, Us: np.ndarray,
                   t0: float, dt: float, stats: IntegrationStats, start: float) -> Trajectory:
    """The stored samples of a stochastic run, with their outputs, as a Trajectory."""
    stats.n_steps = int(round((ts[-1] - t0) / dt)) if ts.size else 0
    n0 = fused.n_out
    y = fused.out_many(Xs.T, Us.T)
    stats.n_out = fused.n_out - n0
    stats.wall_s = time.perf_counter() - start
    return Trajectory(ts, Xs.T.copy(), y, Us.T.copy(), stats, list(fused.state_labels),
                      list(fused.input_labels), list(fused.output_labels))
