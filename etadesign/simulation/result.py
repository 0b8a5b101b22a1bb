"""What a run returns and how it is sampled: :class:`SimulationResult` and its record.

:class:`SimulationResult` is a ``control.TimeResponseData`` with declared fields (events,
engine, solver statistics, stop reason, status, the run's parameters and, for the delayed and
stochastic runs, their delays and excitation); every run of the package returns one
(:func:`etadesign.simulate.simulate`, :func:`etadesign.studies.simulate_delayed`,
:func:`etadesign.studies.noise.simulate_load_noise`).  :class:`OutputGrid` and
:func:`output_grid` place the output samples after each event, :class:`RunBounds` says where a
run stops being a normal operating trajectory, and the exceptions and warnings name what went
wrong (the module docstring of :mod:`etadesign.simulate`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

__all__ = ["SimulationError", "SimulationWarning", "DivergenceWarning",
           "OperatingLimitWarning", "OutputGrid", "RunBounds", "SimulationResult",
           "output_grid", "warn_flagged"]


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
        ``"python-control"``, ``"fast"``, ``"delayed"`` or ``"stochastic"``, and the solver.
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
        Delayed runs: the largest step (s); stochastic runs: the step; NaN otherwise.
    params : dict
        The block parameters given for the run (``simulate(params=...)``; empty otherwise).
    equilibrium_residual : float
        max |dx/dt| at the initial state (NaN when not known).
    excitation : NoiseSpec or None
        Stochastic runs: the noise on the inputs and states
        (:class:`etadesign.fast.integrate.NoiseSpec`); the inputs hold the sampled noise.
    seed : int or None
        Stochastic runs: the seed of the noise.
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
                 step: float = math.nan, params: Mapping[str, Any] | None = None,
                 equilibrium_residual: float = math.nan, excitation: Any = None,
                 seed: int | None = None) -> None:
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
        self.params = dict(params or {})
        self.equilibrium_residual = float(equilibrium_residual)
        self.excitation, self.seed = excitation, seed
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



def warn_flagged(resp: SimulationResult, owner: str, stacklevel: int = 3) -> None:
    """Issue the warning of a flagged run (:class:`DivergenceWarning`,
    :class:`OperatingLimitWarning`); ``stacklevel`` as in ``warnings.warn`` (default: the
    caller of the function that calls this one)."""
    if resp.diverged or resp.linearly_unstable:
        warnings.warn(f"{owner}: {resp.title}: {resp.status_text()}", DivergenceWarning,
                      stacklevel=stacklevel)
    if resp.out_of_bounds:
        warnings.warn(f"{owner}: {resp.title}: out of the operating bounds at the end: "
                      + "; ".join(resp.bound_violations), OperatingLimitWarning,
                      stacklevel=stacklevel)


