"""Segment integrators: what the driver calls to integrate one segment between events.

The driver (:func:`etadesign.simulation.driver.run_segments`) splits a run at its events and
breakpoints and hands each segment to a :class:`SegmentIntegrator`:

==========================  ==================================================================
integrator                  method
==========================  ==================================================================
:class:`PythonControlSegments`  ``control.input_output_response`` on the interconnection
                            (``solve_ivp``; the reference)
:class:`CompiledSegments`   the compiled model (:mod:`etadesign.fast`): LSODA (``odeint``) or
                            ``solve_ivp`` BDF/Radau/LSODA with the analytic Jacobian, or the
                            fixed-step trapezoid/BDF2 (:func:`etadesign.fast.integrate.integrate`)
:class:`~etadesign.simulation.delays.MethodOfSteps`  exact delays: the fixed-step implicit
                            methods on the opened loop with a history buffer
:class:`EulerMaruyamaSegments`  the stochastic excitation
                            (:func:`etadesign.fast.integrate.euler_maruyama`)
==========================  ==================================================================

Model inputs: the closed loop's inputs come first (``nu_loop`` of them, those events map); an
integrator may add its own after them (the delayed signals); ``extra_outputs`` names those
the result reports as outputs.  Model outputs: the closed loop's first (``ny_loop``), then the
integrator's own (``output_labels``).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Protocol

import control as ct
import numpy as np

from etadesign.fast.differences import central_jacobians
from etadesign.fast.integrate import (
    Budget,
    BudgetedRHS,
    BudgetExceeded,
    IntegrationStats,
    NoiseSpec,
    euler_maruyama,
    integrate,
)
from etadesign.ibr import ClosedLoop
from etadesign.scenario import RunParameters
from etadesign.simulation.checks import Monitor
from etadesign.simulation.outputs import output_rate
from etadesign.simulation.result import SimulationError

__all__ = ["Segment", "SegmentIntegrator", "PythonControlSegments", "CompiledSegments",
           "EulerMaruyamaSegments", "network_registers", "SHORT_SEGMENT"]

#: Segments shorter than this (s) take one explicit Euler step instead of the solver
#: (its error, |J| |f| h^2 / 2, is below 1e-12 for |J| |f| < 1e6 1/s^2).
SHORT_SEGMENT = 1e-9


@dataclass
class Segment:
    """One integrated segment.

    Attributes
    ----------
    t : ndarray, shape (nt,)
    x : ndarray, shape (nx, nt)
    u : ndarray, shape (nu, nt)
        The model's inputs at the samples (the loop's first).
    y : ndarray, shape (ny, nt)
        The model's outputs, evaluated with the segment's equations.
    stats : IntegrationStats or None
    ok : bool
        False when the solver failed (``message``, ``t_reached``); the driver raises.
    message : str
    t_reached : float
    stop_reason, stop_t : str, float
        An integrator that checks every step (:attr:`SegmentIntegrator.checks_steps`) stops
        the run here, the reason from :meth:`Monitor.step_reason`.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    stats: IntegrationStats | None = None
    ok: bool = True
    message: str = ""
    t_reached: float = math.nan
    stop_reason: str = ""
    stop_t: float = math.nan


class SegmentIntegrator(Protocol):
    """What the driver needs of a segment integrator.

    Attributes: ``engine``, ``method`` (the result's record), ``checks_steps`` (it applies
    the driver's :class:`Monitor` at every step itself), ``nu_loop``, ``ny_loop``,
    ``output_labels`` (the model's outputs), ``extra_outputs`` (names of the model inputs
    past ``nu_loop`` that the result reports as outputs), ``state_labels``.
    """

    engine: str
    method: str
    checks_steps: bool
    nu_loop: int
    ny_loop: int
    output_labels: list[str]
    extra_outputs: list[str]

    def prepare(self, x: np.ndarray, u: np.ndarray,
                p: RunParameters) -> tuple[np.ndarray, np.ndarray]:
        """Set up the model at the run's parameters ``p``; the initial state and the model's
        input for the checks at the start."""

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """df/dx at (x, u) (the stability check)."""

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def set_parameters(self, p: RunParameters, reseed: bool = False) -> None:
        """The run-time parameters from here on (``reseed``: restart the algebraic
        iteration from the operating point)."""

    def start(self, monitor: Monitor, event_times: Sequence[float],
              t_final: float) -> list[float]:
        """Before the first segment; returns the breakpoints (segment ends between events)."""

    def begin(self, t0: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """At the start of a segment (after an event): the model's input there."""

    def out(self, x: np.ndarray, u: np.ndarray) -> np.ndarray: ...

    def segment(self, t0: float, t1: float, x: np.ndarray, u: np.ndarray,
                t_out: np.ndarray | None) -> Segment:
        """Integrate from ``x`` at ``t0`` to ``t1`` with the loop's inputs ``u``; samples at
        ``t_out`` (None: the integrator's own)."""

    def output_rate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dy/dt along the segment (:func:`etadesign.simulation.outputs.output_rate`)."""

    def finish(self) -> None:
        """After the run (also when it failed): the compiled model back at its nominal
        network."""


def network_registers(fused: Any, cl: ClosedLoop, p: RunParameters) -> None:
    """Write the network state of ``p`` (:class:`~etadesign.scenario.RunParameters`) into
    the compiled model's parameter registers (``fused.algebraic``; nothing else changes)."""
    if fused.algebraic is not None and p.network is not None:
        fused.algebraic.set_parameters(cl.plant.network_parameters(p.network))


class _Base:
    """What every integrator of a closed loop shares: labels, the short-segment rule."""

    checks_steps = False
    extra_outputs: list[str] = []

    def __init__(self, cl: ClosedLoop, method: str) -> None:
        self.cl, self.method = cl, method
        self.equilibrium_residual = float(getattr(cl, "residual", math.nan))
        self.nu_loop, self.ny_loop = cl.sys.ninputs, cl.sys.noutputs
        self.output_labels = list(cl.sys.output_labels)
        self.state_labels = list(cl.sys.state_labels)

    def start(self, monitor: Monitor, event_times: Sequence[float],
              t_final: float) -> list[float]:
        self.monitor = monitor
        return []

    def begin(self, t0: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return u

    def short(self, t0: float, t1: float, x: np.ndarray, u: np.ndarray) -> Segment:
        """A segment shorter than :data:`SHORT_SEGMENT`: one explicit Euler step."""
        xk = np.column_stack([x, x + (t1 - t0) * self.rhs(x, u)])
        yk = np.column_stack([self.out(xk[:, 0], u), self.out(xk[:, 1], u)])
        return Segment(np.array([t0, t1]), xk, np.column_stack([u, u]), yk, None, True, "", t1)


class PythonControlSegments(_Base):
    """``control.input_output_response`` on the interconnection, one per parameter set.

    The plant is viewed in the run's network state (``NetworkPlant.with_network``) and the
    changed blocks are copies at the run's parameters; ``cl`` is unchanged.  Its right-hand
    side is watched by the segment's :class:`~etadesign.fast.integrate.Budget`.

    Parameters
    ----------
    cl : ClosedLoop
    method : str
        A ``solve_ivp`` method.
    rtol, atol : float
        Its tolerances.
    budget : Budget
        Limits of each segment.
    """

    engine = "python-control"

    def __init__(self, cl: ClosedLoop, method: str, rtol: float, atol: float,
                 budget: Budget) -> None:
        super().__init__(cl, method)
        self.rtol, self.atol, self.budget = rtol, atol, budget
        self.sys = cl.sys
        self.loop: Any = cl
        self.p: RunParameters | None = None
        self.cache: dict = {}

    def prepare(self, x: np.ndarray, u: np.ndarray,
                p: RunParameters) -> tuple[np.ndarray, np.ndarray]:
        self.set_parameters(p)
        return x, u

    def set_parameters(self, p: RunParameters, reseed: bool = False) -> None:
        first = self.p is None
        if (first and p.network is not None) or (not first and p != self.p):
            self.sys = _loop_system(self.cl, p, self.cache)    # a fresh view of the plant
            self.loop = SimpleNamespace(sys=self.sys)
        self.p = p

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.sys.dynamics(0.0, x, u)

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return central_jacobians(self.sys, x, u)[0]          # no compiler here

    def out(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.sys.output(0.0, x, u), dtype=float)

    def output_rate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return output_rate(self.loop, x, u)

    def finish(self) -> None:
        pass

    def segment(self, t0: float, t1: float, x: np.ndarray, u: np.ndarray,
                t_out: np.ndarray | None) -> Segment:
        tk = np.array([t0, t1]) if t_out is None else t_out
        if t1 - t0 < SHORT_SEGMENT:
            return self.short(t0, t1, x, u)
        sys, method = self.sys, self.method
        Uk = np.tile(u[:, None], (1, tk.size))
        watch = BudgetedRHS(sys.dynamics, self.budget)
        watched = ct.nlsys(lambda t, xx, uu, params: watch(t, xx, uu),
                           lambda t, xx, uu, params: sys.output(t, xx, uu),
                           inputs=sys.ninputs, outputs=sys.noutputs, states=sys.nstates,
                           name=f"{sys.name}_watched")
        try:
            r = ct.input_output_response(
                watched, tk, Uk, x, solve_ivp_method=method,
                solve_ivp_kwargs={"rtol": self.rtol, "atol": self.atol}, return_x=True)
        except BudgetExceeded as exc:
            return Segment(tk[:1], x[:, None].copy(), Uk[:, :1],
                           np.asarray(sys.output(tk[0], x, u), dtype=float)[:, None], None,
                           False, str(exc), exc.t)
        except (RuntimeError, ValueError) as err:
            raise SimulationError(f"simulate (python-control engine, {method}): the segment "
                                  f"[{tk[0]:g}, {tk[-1]:g}] s failed: {err}",
                                  t=float(tk[0]), cause="segment",
                                  engine="python-control") from err
        xs, ys = np.atleast_2d(r.states), np.atleast_2d(r.outputs)
        if not r.success:
            return Segment(tk[:1], xs[:, :1], Uk[:, :1], ys[:, :1], None, False,
                           f"solve_ivp: {r.message}",
                           watch.t if math.isfinite(watch.t) else float(tk[0]))
        return Segment(tk, xs, Uk, ys, None, True, "", float(tk[-1]))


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


class CompiledSegments(_Base):
    """The compiled model (``fused``, default ``cl.fused()``) through
    :func:`etadesign.fast.integrate.integrate`.

    Run-time parameters: the network state into the model's registers
    (:func:`network_registers`), block parameters by ``FusedSystem.with_params`` on the
    same compiled program.  ``params``: the run's block parameters; when they move the
    equilibrium it is solved again (:meth:`prepare`, ``equilibrium_residual``).

    Parameters
    ----------
    cl : ClosedLoop
    method : str
        A method of :func:`~etadesign.fast.integrate.integrate`: ``"odeint"`` (LSODA with the
        analytic Jacobian), a ``solve_ivp`` method, or ``"trapezoid"``/``"bdf2"`` (give
        ``dt``).
    rtol, atol : float
        Tolerances.
    budget : Budget, optional
        Limits of each segment (the adaptive methods).
    fused : FusedSystem, optional
        The compiled model (default the loop's, ``cl.fused()``).
    params : mapping, optional
        The run's block parameters ``"<block>.<param>"`` -> value.
    **options
        Further keywords of ``integrate`` (``dt``, ``max_step``, ``newton_tol``, ...).
    """

    engine = "fast"

    def __init__(self, cl: ClosedLoop, method: str = "odeint", rtol: float = 1e-6,
                 atol: float = 1e-8, budget: Budget | None = None, *, fused: Any = None,
                 params: Mapping[str, Any] | None = None, **options: Any) -> None:
        super().__init__(cl, method)
        self.rtol, self.atol, self.budget, self.options = rtol, atol, budget, options
        self.nominal = cl.fused() if fused is None else None
        self.base = self.fused = self.nominal if fused is None else fused
        self.params = dict(params or {})
        self.p: RunParameters | None = None

    def prepare(self, x: np.ndarray, u: np.ndarray,
                p: RunParameters) -> tuple[np.ndarray, np.ndarray]:
        fused = self.fused
        if self.params:
            nominal = fused.param_values
            fused = fused.with_params(self.params)        # validated here, before any run
            fused.refresh_parameters(reseed=True)
            if fused.param_values != nominal:           # the equilibrium may move (set points)
                x, self.equilibrium_residual = fused.equilibrium(x, u)
            self.base = self.fused = fused
        fused.refresh_parameters(reseed=True)
        return x, u

    def set_parameters(self, p: RunParameters, reseed: bool = False) -> None:
        if reseed:                   # the checks moved the algebraic solve's warm start
            self.fused.refresh_parameters(reseed=True)
        elif self.p is not None and p.blocks != self.p.blocks:   # the same compiled program
            self.fused = self.base.with_params(p.blocks)
        network_registers(self.fused, self.cl, p)
        self.p = p

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.fused.rhs(x, u)

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.fused.jac_x(x, u)

    def out(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(self.fused.out(x, u), dtype=float)

    def output_rate(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return output_rate(self.cl, x, u, self.fused)

    def finish(self) -> None:
        if self.nominal is not None:
            self.nominal.refresh_parameters(reseed=True)
        if self.base is not self.nominal:
            self.base.refresh_parameters(reseed=True)

    def segment(self, t0: float, t1: float, x: np.ndarray, u: np.ndarray,
                t_out: np.ndarray | None) -> Segment:
        tk = np.array([t0, t1]) if t_out is None else t_out
        if t1 - t0 < SHORT_SEGMENT:
            return self.short(t0, t1, x, u)
        try:
            tr = integrate(self.fused, x, u, (tk[0], tk[-1]), tk, method=self.method,
                           rtol=self.rtol, atol=self.atol, budget=self.budget, **self.options)
        except (ValueError, np.linalg.LinAlgError) as err:
            raise SimulationError(f"simulate (fast engine, {self.method}): the segment "
                                  f"[{tk[0]:g}, {tk[-1]:g}] s failed: {err}", t=float(tk[0]),
                                  cause="segment", engine="fast") from err
        st = tr.stats
        return Segment(tr.t, tr.x, tr.u, tr.y, st, st.success, st.message, st.t_reached)


class EulerMaruyamaSegments(CompiledSegments):
    """The stochastic excitation on the compiled model: one segment of
    :func:`etadesign.fast.integrate.euler_maruyama` (its default semi-implicit scheme).

    ``excitation``: the noise (:class:`~etadesign.fast.integrate.NoiseSpec`; its mean input
    is the loop's input of the segment), ``dt`` the step, ``seed`` the noise's seed,
    ``save_every`` the stored steps, ``settings`` further keywords of ``euler_maruyama``.  The
    samples are the stored steps (the output grid does not apply); the inputs hold the
    sampled noise.  A scenario with events is refused: the noise process would restart at
    each segment.
    """

    engine = "stochastic"

    def __init__(self, cl: ClosedLoop, excitation: NoiseSpec, dt: float, seed: int | None,
                 *, save_every: int = 1, settings: Mapping[str, Any] | None = None,
                 fused: Any = None) -> None:
        if not isinstance(excitation, NoiseSpec):
            raise TypeError(f"EulerMaruyamaSegments: parameter 'excitation' = {excitation!r} "
                            "is not a NoiseSpec")
        super().__init__(cl, "euler_maruyama", fused=fused)
        self.excitation, self.dt, self.seed = excitation, float(dt), seed
        self.save_every, self.settings = int(save_every), dict(settings or {})
        self.rng = np.random.default_rng(seed)

    def start(self, monitor: Monitor, event_times: Sequence[float],
              t_final: float) -> list[float]:
        if len(event_times):
            raise ValueError("a stochastic run (Euler-Maruyama) takes a scenario without "
                             f"events; got events at {list(event_times)} s")
        return super().start(monitor, event_times, t_final)

    def segment(self, t0: float, t1: float, x: np.ndarray, u: np.ndarray,
                t_out: np.ndarray | None) -> Segment:
        spec = NoiseSpec(u_mean=u, input_sigma=self.excitation.input_sigma,
                         input_tau=self.excitation.input_tau,
                         state_sigma=self.excitation.state_sigma)
        tr = euler_maruyama(self.fused, x, spec, self.dt, int(round((t1 - t0) / self.dt)),
                            seed=self.rng, save_every=self.save_every, t0=t0,
                            **self.settings)
        st = tr.stats
        self.method = st.method
        return Segment(tr.t, tr.x, tr.u, tr.y, st, st.success, st.message,
                       float(tr.t[-1]) if tr.t.size else t0)
