"""The checks of a run: what stops it, what flags it, what makes it fail.

* :func:`angle_states`: the states along which the dynamics are 2 pi-periodic (exempt from
  the divergence bound);
* :func:`rightmost_of`, :func:`rightmost_mode`: the stability verdict at the initial
  equilibrium (structural zero modes, ``|s| <`` :data:`ZERO_MODE_TOL`, excluded; unstable
  above :data:`UNSTABLE_REAL_PART`);
* :class:`Monitor`: the divergence bound on the states, the network's solvability and, for
  the step-by-step integrators, a bus-voltage range, at the output samples or at every step;
* :func:`check_run`: the operating bounds at the final sample;
* :func:`no_solution_error`: the error of a sample where the network has no solution.

One set of checks for every run of the driver (:mod:`etadesign.simulation.driver`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from etadesign.ibr import ClosedLoop
from etadesign.metrics import complex_frequency
from etadesign.simulation.result import RunBounds, SimulationError

__all__ = ["UNSTABLE_REAL_PART", "ZERO_MODE_TOL", "angle_states", "rightmost_of",
           "rightmost_mode", "Monitor", "check_run", "no_solution_error"]

#: Real part (1/s) above which the initial equilibrium counts as linearly unstable.
UNSTABLE_REAL_PART = 1e-6
#: Eigenvalues of magnitude below this (rad/s) are the structural zero modes (README).
ZERO_MODE_TOL = 1e-3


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


class Monitor:
    r"""Where a run stops: the divergence bound, the network's solvability, a voltage range.

    Divergence: a state :math:`i` that is not an angle (``movable``) with
    :math:`|x_i - x_{0,i}| > b \max(1, |x_{0,i}|)`, ``b = state_bound``.  Solvability: the
    output ``solvable`` (network plants) below 0.5.  Voltage range: a bus voltage magnitude
    outside ``v_range`` (pu; None: not checked).  The driver applies the first two to the
    output samples of each segment (:meth:`first_divergence`, :meth:`first_unsolved`); an
    integrator that checks every step calls :meth:`step_reason`.

    Parameters
    ----------
    x0 : ndarray
        The initial state.
    movable : ndarray of bool
        The states under the divergence bound (the angles excluded, :func:`angle_states`).
    state_bound : float
    state_labels, labels, buses : sequence of str
        State names, the model's output names, the buses (outputs ``v_<bus>_d``,
        ``v_<bus>_q``).
    v_range : (float, float), optional
    """

    def __init__(self, x0: np.ndarray, movable: np.ndarray, state_bound: float,
                 state_labels: Sequence[str], labels: Sequence[str], buses: Sequence[str],
                 v_range: tuple[float, float] | None = None) -> None:
        self.x0 = np.asarray(x0, dtype=float).copy()
        self.movable = np.asarray(movable, dtype=bool)
        self.state_bound = float(state_bound)
        self.state_labels = list(state_labels)
        lab = list(labels)
        self.i_solv = lab.index("solvable") if "solvable" in lab else None
        self.v_range = v_range
        self.v_idx = [(lab.index(f"v_{b}_d"), lab.index(f"v_{b}_q")) for b in buses
                      if f"v_{b}_d" in lab]
        self._scale = self.state_bound * np.maximum(1.0, np.abs(self.x0[self.movable]))

    def first_divergence(self, xs: np.ndarray) -> int:
        """First sample (column of ``xs``) where a finite non-angle state leaves its bound;
        -1 if none."""
        if not self.movable.any():
            return -1
        with np.errstate(invalid="ignore"):
            bad = np.any(np.abs(xs[self.movable] - self.x0[self.movable, None])
                         > self._scale[:, None], axis=0)
        return int(np.argmax(bad)) if bad.any() else -1

    def divergence_reason(self, x: np.ndarray) -> str:
        """The stop reason of a state ``x`` past the bound: the state furthest out."""
        dev = np.abs(x - self.x0) / np.maximum(1.0, np.abs(self.x0))
        j = int(np.argmax(np.where(self.movable, dev, -1.0)))
        return (f"state {self.state_labels[j]} = {x[j]:.4g} left the divergence bound "
                f"|x - x0| <= {self.state_bound:g} max(1, |x0|) (x0 = {self.x0[j]:.4g})")

    def first_unsolved(self, ys: np.ndarray) -> int:
        """First sample (column of the outputs ``ys``) without a network solution; -1 if
        none (or no ``solvable`` output)."""
        if self.i_solv is None:
            return -1
        bad = np.flatnonzero(~(ys[self.i_solv] >= 0.5))
        return int(bad[0]) if bad.size else -1

    def step_reason(self, y: np.ndarray, x: np.ndarray) -> str:
        """Why a step with outputs ``y`` and state ``x`` stops the run ("" if it does not):
        no network solution, a bus voltage outside ``v_range``, the divergence bound."""
        if self.i_solv is not None and y[self.i_solv] < 0.5:
            return "the network has no solution (voltage collapse)"
        if self.v_range is not None:
            lo, hi = self.v_range
            for jd, jq in self.v_idx:
                v = math.hypot(y[jd], y[jq])
                if not lo <= v <= hi:
                    return f"a bus voltage left [{lo:g}, {hi:g}] pu (|v| = {v:.3g} pu)"
        if self.first_divergence(x[:, None]) >= 0:
            return self.divergence_reason(x)
        return ""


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


