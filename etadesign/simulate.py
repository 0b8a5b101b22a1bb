"""Simulation of a closed loop through a scenario, split at its events.

The run is integrated piecewise between event times with
``control.input_output_response`` (the reference engine), each event
applied between segments with the state carried over.  At an event time the
result holds two samples, the left and the right values of the algebraic
signals.  The result is a ``control.TimeResponseData`` whose outputs are the
closed loop's outputs followed by derived signals:

* ``rho_<bus>``, ``omega_<bus>``: the exact CF of each bus voltage, from the
  directional derivative of the output map along the vector field,
  :math:`\\dot{\\bar v} = (\\partial \\bar v/\\partial x) f(x, u)` (central
  differences, step scaled to |f|), in 1/s and rad/s;
* ``mu_<bus>``, ``mu`` (exact) and ``mu_meas_<bus>``, ``mu_meas`` (measured
  by the 10 ms CF meters), cumulative; see :mod:`etadesign.metrics`.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import control as ct
import numpy as np

from etadesign.ibr import ClosedLoop
from etadesign.metrics import cumulative_mu, log_voltage
from etadesign.scenario import Scenario

__all__ = ["simulate", "SimulationError", "output_grid", "ENGINES"]

ENGINES = ("python-control", "fast")


class SimulationError(RuntimeError):
    """The solver failed or the network lost its solution during a run."""


@dataclass(frozen=True)
class OutputGrid:
    """Output sampling after each event: fine first, coarser later (s)."""

    fine: float = 1e-4
    fine_span: float = 0.02
    medium: float = 1e-3
    medium_span: float = 0.5
    coarse: float = 1e-2


def output_grid(t0: float, t1: float, grid: OutputGrid = OutputGrid()) -> np.ndarray:
    """Sample times of a segment [t0, t1] (both ends included)."""
    parts = [np.arange(t0, min(t1, t0 + grid.fine_span), grid.fine),
             np.arange(t0 + grid.fine_span, min(t1, t0 + grid.medium_span), grid.medium),
             np.arange(t0 + grid.medium_span, t1, grid.coarse), [t1]]
    t = np.concatenate(parts)
    return np.unique(t[(t >= t0) & (t <= t1)])


def simulate(cl: ClosedLoop, scenario: Scenario, *, engine: str = "python-control",
             method: str | None = None, rtol: float = 1e-6, atol: float = 1e-8,
             grid: OutputGrid = OutputGrid(), derived: bool = True) -> ct.TimeResponseData:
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
        Solver tolerances.
    grid : OutputGrid
        Output sampling.
    derived : bool
        Add the exact CF and mu of every bus and the measured mu (outputs
        ``rho_<bus>``, ``omega_<bus>``, ``mu_<bus>``, ``mu``, ...); they cost
        three evaluations per output sample.

    Returns
    -------
    control.TimeResponseData
        With named outputs, states and inputs; ``resp.sysname``, and extra
        attributes ``resp.events`` (descriptions), ``resp.wall_time``,
        ``resp.frame`` (the IBR synchronisation frame).

    Raises
    ------
    SimulationError
        If the solver fails or the network has no solution (voltage
        collapse) at some sample.
    """
    if engine not in ENGINES:
        raise ValueError(f"simulate: engine {engine!r} is not one of {list(ENGINES)}")
    t_start = _time.perf_counter()
    sys = cl.sys
    if hasattr(cl.plant, "reset"):
        cl.plant.reset()                 # a network plant starts from its pre-event topology
    fused = cl.fused() if engine == "fast" else None
    if fused is not None:
        fused.refresh_parameters(reseed=True)
    method = method or ("odeint" if engine == "fast" else "BDF")
    x, u = cl.x0.copy(), cl.u0.copy()
    bounds = [0.0] + [ev.t for ev in scenario.events] + [scenario.t_final]
    T, X, U, Y, DY = [], [], [], [], []
    ev_iter = iter(scenario.events)
    cl.undo = []
    try:
        for k in range(len(bounds) - 1):
            if k > 0:
                ev = next(ev_iter)
                u = ev.apply(cl, u, x)
                if fused is not None and getattr(ev, "changes_equations", False):
                    cl._fused = None
                    fused = cl.fused()
                if fused is not None:
                    fused.refresh_parameters()   # a network event changes its matrices
            t0, t1 = bounds[k], bounds[k + 1]
            if t1 <= t0:
                continue
            tk = output_grid(t0, t1, grid)
            Uk = np.tile(u[:, None], (1, tk.size))
            if fused is None:
                xk, yk = _segment_python_control(sys, tk, Uk, x, method, rtol, atol)
            else:
                xk, yk = _segment_fast(fused, tk, u, x, method, rtol, atol)
            if derived:             # with this segment's network: the derivative of y
                DY.append(_output_rate(cl, xk, Uk, fused))
            T.append(tk)
            X.append(xk)
            U.append(Uk)
            Y.append(yk)
            x = xk[:, -1].copy()
    finally:
        restore(cl)
    t = np.concatenate(T)
    xs, us, ys = np.hstack(X), np.hstack(U), np.hstack(Y)
    labels = list(sys.output_labels)
    if "solvable" in labels and np.any(ys[labels.index("solvable")] < 0.5):
        bad = t[ys[labels.index("solvable")] < 0.5][0]
        raise SimulationError(f"simulate: the network has no solution from t = {bad:.4f} s "
                              "(voltage collapse at the IBR bus)")
    extra, extra_labels = _derived(cl, t, ys, np.hstack(DY), labels) if derived \
        else (np.zeros((0, t.size)), [])
    resp = ct.TimeResponseData(
        t, np.vstack([ys, extra]), xs, us,
        output_labels=labels + extra_labels, state_labels=list(sys.state_labels),
        input_labels=list(sys.input_labels), sysname=sys.name,
        title=f"{cl.config.control}: {scenario.name}", issiso=False, squeeze=False)
    resp.events = [ev.describe() for ev in scenario.events]
    resp.engine, resp.method = engine, method
    resp.buses, resp.ibr_bus = tuple(cl.buses), cl.ibr_bus
    resp.wall_time = _time.perf_counter() - t_start
    resp.frame = getattr(cl.plant, "frame", None)
    resp.omega_o = float(cl.plant.values["omega_o"])
    return resp


def restore(cl: ClosedLoop, *fused) -> None:
    """Undo what a run's events changed: the plant's network, changed block parameters.

    A network plant gets its pre-event topology back and every compiled form of the
    loop (``cl``'s own and the ``fused`` given) re-reads its parameters; parameters
    changed by set-point events are restored (and ``cl``'s compiled form dropped).
    """
    if hasattr(cl.plant, "reset"):
        cl.plant.reset()
        forms = {id(f): f for f in (*fused, getattr(cl, "_fused", None)) if f is not None}
        for f in forms.values():
            f.refresh_parameters(reseed=True)
    for blk, previous in reversed(cl.undo):
        blk.set_parameters(**previous)
    if cl.undo:
        cl._fused = None
    cl.undo = []


def _segment_python_control(sys, tk, Uk, x, method, rtol, atol):
    try:
        r = ct.input_output_response(
            sys, tk, Uk, x, solve_ivp_method=method,
            solve_ivp_kwargs={"rtol": rtol, "atol": atol}, return_x=True)
    except (RuntimeError, ValueError) as err:
        raise SimulationError(f"simulate: segment [{tk[0]}, {tk[-1]}] s failed: {err}") from err
    if not r.success:
        raise SimulationError(f"simulate: solver failed in [{tk[0]}, {tk[-1]}] s: {r.message}")
    return np.atleast_2d(r.states), np.atleast_2d(r.outputs)


def _segment_fast(fused, tk, u, x, method, rtol, atol):
    from etadesign.fast.integrate import integrate

    try:
        tr = integrate(fused, x, u, (tk[0], tk[-1]), tk, method=method, rtol=rtol, atol=atol)
    except (RuntimeError, ValueError, np.linalg.LinAlgError) as err:
        raise SimulationError(f"simulate: segment [{tk[0]}, {tk[-1]}] s failed: {err}") from err
    return tr.x, tr.y


def _output_rate(cl: ClosedLoop, xs: np.ndarray, us: np.ndarray, fused=None) -> np.ndarray:
    """dy/dt along a segment: the directional derivative of the output map along f.

    Evaluated with the network of the segment (before the next event changes it).
    """
    sys = cl.sys
    if fused is not None:
        rhs_fn, out_fn = fused.rhs, fused.out
    else:
        def rhs_fn(x, u):
            return sys._rhs(0.0, x, u)

        def out_fn(x, u):
            return sys._out(0.0, x, u)
    n = xs.shape[1]
    cols = []
    for i in range(n):
        f = rhs_fn(xs[:, i], us[:, i])
        h = 1e-6 / max(1.0, float(np.max(np.abs(f))))
        cols.append((out_fn(xs[:, i] + h * f, us[:, i])
                     - out_fn(xs[:, i] - h * f, us[:, i])) / (2 * h))
    return np.column_stack(cols) if cols else np.zeros((sys.noutputs, 0))


def _derived(cl: ClosedLoop, t, ys, dy, labels):
    """Exact CF and mu of every bus, and the measured mu."""
    omega_o = float(cl.plant.values["omega_o"])
    n = t.size
    out, names = [], []
    mu_tot = np.zeros(n)
    mu_meas_tot = np.zeros(n)
    have_meters = all(f"rho_meas_{b}" in labels for b in cl.buses)
    for bus in cl.buses:
        jd, jq = labels.index(f"v_{bus}_d"), labels.index(f"v_{bus}_q")
        vd, vq = ys[jd], ys[jq]
        den = vd**2 + vq**2
        rho = (vd * dy[jd] + vq * dy[jq]) / den
        dw = (vd * dy[jq] - vq * dy[jd]) / den
        chords = np.abs(np.diff(log_voltage(vd, vq)))
        mu = cumulative_mu(t, rho, dw, jumps=chords)
        out += [rho, omega_o + dw, mu]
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
