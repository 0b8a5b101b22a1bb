"""Linearisation of closed loops, loops opened at named signals, delayed linear models.

Opening a loop at a signal ``z`` (the output of one subsystem) replaces every
connection it feeds by a new external input ``w``; the state vector is
unchanged.  Linearised at the equilibrium,

.. math::

    \\dot x = A x + B_w w, \\qquad z = C_z x + D_{zw} w,

and closing ``w = z`` again gives back the closed loop, :math:`A_{cl} = A +
B_w (I - D_{zw})^{-1} C_z`.  A pure delay in the loop, ``w(t) = z(t - tau)``,
gives the retarded system :math:`\\dot x = A_0 x + A_1 x(t-\\tau)` with
:math:`A_0 = A`, :math:`A_1 = B_w C_z` (when :math:`D_{zw} = 0`; otherwise the
system is of neutral type and is refused).  The loop transfer matrix for
margins in the negative-feedback convention :math:`\\det(I + L) = 0` is
:math:`L(s) = -G_{zw}(s)`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control as ct
import numpy as np

__all__ = ["linearise", "OpenLoop", "open_loop_at", "DelayedModel", "delayed_model",
           "jacobians"]


def jacobians(sys: ct.InputOutputSystem, x0: np.ndarray, u0: np.ndarray,
              eps: float = 1e-6) -> tuple[np.ndarray, ...]:
    """A, B, C, D of ``sys`` at (x0, u0) by central differences.

    The step of component j is ``eps * max(1, |x_j|)``: truncation error
    O(h^2), rounding O(1e-16/h), about 1e-10 relative for smooth equations.
    """
    x0 = np.asarray(x0, float)
    u0 = np.asarray(u0, float)
    nx, nu = x0.size, u0.size
    f0 = sys._rhs(0.0, x0, u0)
    y0 = sys._out(0.0, x0, u0)
    A, B = np.zeros((f0.size, nx)), np.zeros((f0.size, nu))
    C, D = np.zeros((y0.size, nx)), np.zeros((y0.size, nu))
    for j in range(nx):
        h = eps * max(1.0, abs(x0[j]))
        e = np.zeros(nx)
        e[j] = h
        A[:, j] = (sys._rhs(0.0, x0 + e, u0) - sys._rhs(0.0, x0 - e, u0)) / (2 * h)
        C[:, j] = (sys._out(0.0, x0 + e, u0) - sys._out(0.0, x0 - e, u0)) / (2 * h)
    for j in range(nu):
        h = eps * max(1.0, abs(u0[j]))
        e = np.zeros(nu)
        e[j] = h
        B[:, j] = (sys._rhs(0.0, x0, u0 + e) - sys._rhs(0.0, x0, u0 - e)) / (2 * h)
        D[:, j] = (sys._out(0.0, x0, u0 + e) - sys._out(0.0, x0, u0 - e)) / (2 * h)
    return A, B, C, D


def linearise(sys: ct.InputOutputSystem, x0: np.ndarray, u0: np.ndarray, *,
              eps: float = 1e-6) -> ct.StateSpace:
    """Linearisation as a named ``control.StateSpace`` (central differences).

    python-control's own ``linearize`` uses one-sided differences; the central
    form here is second-order accurate.
    """
    A, B, C, D = jacobians(sys, x0, u0, eps)
    return ct.ss(A, B, C, D, states=list(sys.state_labels), inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), name=f"{sys.name}_lin")


@dataclass
class OpenLoop:
    """A closed loop opened at named signals.

    Attributes
    ----------
    sys : control.InterconnectedSystem
        Inputs: the closed loop's inputs, then ``w`` (one per opened signal);
        outputs: the closed loop's outputs, then ``z``.
    x0, u0 : ndarray
        Equilibrium state and inputs (``w`` at its equilibrium value ``z(x0)``).
    signals : list of str
        Opened source signals, ``'<subsystem>.<output>'``.
    w, z : list of int
        Indices of the loop inputs and outputs in ``sys``.
    """

    sys: ct.InterconnectedSystem
    x0: np.ndarray
    u0: np.ndarray
    signals: list[str]
    w: list[int]
    z: list[int]

    def matrices(self, eps: float = 1e-6) -> tuple[np.ndarray, ...]:
        """A, B_w, C_z, D_zw at the equilibrium."""
        A, B, C, D = jacobians(self.sys, self.x0, self.u0, eps)
        return A, B[:, self.w], C[self.z, :], D[np.ix_(self.z, self.w)]

    def loop_transfer(self, eps: float = 1e-6) -> ct.StateSpace:
        """L(s) = -G_zw(s), negative-feedback convention det(I + L) = 0."""
        A, Bw, Cz, Dzw = self.matrices(eps)
        names = [s.replace(".", "_") for s in self.signals]
        return ct.ss(A, Bw, -Cz, -Dzw, states=list(self.sys.state_labels),
                     inputs=[f"{n}_w" for n in names], outputs=[f"{n}_z" for n in names],
                     name="loop")


def open_loop_at(cl, signals: Sequence[str], destinations: Sequence[str] | None = None
                 ) -> OpenLoop:
    """Open the closed loop ``cl`` at the source signals ``signals``.

    Parameters
    ----------
    cl : etadesign.ibr.ClosedLoop
    signals : list of str
        Source signals ``'<subsystem>.<output>'`` (for a complex signal give
        both ``_d`` and ``_q``).
    destinations : list of str, optional
        Only the connections to these subsystem inputs are opened (default:
        every connection the signal feeds).

    Raises
    ------
    ValueError
        If a signal feeds no connection (unknown name) or a destination is
        not fed by it.
    """
    signals = list(signals)
    feeds = {s: [c[0] for c in cl.connections if c[1] == s] for s in signals}
    for s, d in feeds.items():
        if not d:
            sources = sorted({c[1] for c in cl.connections})
            raise ValueError(f"open_loop_at: signal {s!r} feeds no connection; known sources: "
                             f"{sources}")
    if destinations is not None:
        dests = set(destinations)
        for s in signals:
            feeds[s] = [d for d in feeds[s] if d in dests]
        unused = dests - {d for v in feeds.values() for d in v}
        if unused:
            raise ValueError(f"open_loop_at: destination(s) {sorted(unused)} are not fed by "
                             f"{signals}")
    names = [s.replace(".", "_") for s in signals]
    sys = cl.interconnect(
        extra_inputs=[(feeds[s], f"{n}_w") for s, n in zip(signals, names, strict=True)],
        extra_outputs=[(s, f"{n}_z") for s, n in zip(signals, names, strict=True)],
        drop={(d, s) for s in signals for d in feeds[s]}, name="open_loop")
    nz = len(signals)
    z_idx = list(range(sys.noutputs - nz, sys.noutputs))
    w_idx = list(range(sys.ninputs - nz, sys.ninputs))
    u0 = np.concatenate([cl.u0, np.zeros(nz)])
    u0[w_idx] = sys._out(0.0, cl.x0, u0)[z_idx]
    return OpenLoop(sys, cl.x0.copy(), u0, signals, w_idx, z_idx)


@dataclass
class DelayedModel:
    """Linear retarded model dx/dt = A0 x + A1 x(t - tau) of a loop with a delayed signal."""

    A0: np.ndarray
    A1: np.ndarray
    tau: float
    state_labels: list[str]

    @property
    def delays(self) -> list[tuple[np.ndarray, float]]:
        return [(self.A1, self.tau)]


def delayed_model(cl, signals: Sequence[str], tau: float, *,
                  destinations: Sequence[str] | None = None, eps: float = 1e-6,
                  open_loop: OpenLoop | None = None) -> DelayedModel:
    """The delayed linear model of ``cl`` with ``signals`` delayed by ``tau``.

    Built from the interconnection, not derived by hand: the loop is opened at
    ``signals``, linearised, and the delay put back as ``w(t) = z(t - tau)``.
    ``cl`` must be built without a Padé delay on those signals.
    """
    if not np.isfinite(tau) or tau < 0:
        raise ValueError(f"delayed_model: parameter 'tau' = {tau!r} is outside the accepted "
                         "range [0, inf) s")
    ol = open_loop or open_loop_at(cl, signals, destinations)
    A, Bw, Cz, Dzw = ol.matrices(eps)
    if np.max(np.abs(Dzw), initial=0.0) > 1e-9:
        raise ValueError("delayed_model: the delayed signal has a direct feedthrough to itself "
                         "(a neutral delay system); not supported")
    return DelayedModel(A, Bw @ Cz, float(tau), list(ol.sys.state_labels))
