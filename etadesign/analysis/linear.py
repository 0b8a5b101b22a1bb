r"""Linearisation of closed loops, loops opened at named signals, delayed linear models.

Linearisation
-------------
For :math:`\dot x = f(x, u)`, :math:`y = g(x, u)` at :math:`(x_0, u_0)`,

.. math::

    A = f_x, \qquad B = f_u, \qquad C = g_x, \qquad D = g_u .

``method="exact"`` (the default) takes them from the compiled model
(:func:`etadesign.fast.compile_system`): forward-mode derivatives of the
block traces, exact to rounding, and for the full-network plant, whose port
voltages :math:`z` are algebraic unknowns of :math:`0 = h(x, z, u)`, the
total derivatives of the implicit function theorem, :math:`f_x - f_z
h_z^{-1} h_x`.  The compiled model has derivatives of the right-hand side
only, so :math:`C` and :math:`D` come from the same compiler through an
*output probe*: the interconnection is compiled with one extra integrator
state per requested output,

.. math::

    \dot s_r = y_r(x, u), \qquad\text{so}\qquad
    \frac{\partial \dot s}{\partial x} = C, \quad
    \frac{\partial \dot s}{\partial u} = D ,

and one Jacobian evaluation of the probed model returns all four matrices
(the probe feeds nothing back, so the block :math:`A` is the system's own).
Compiled models are kept in memory per system and in the disk cache of the
compiled engine (``$ETADESIGN_CACHE_DIR``), so a system is compiled once;
the compilation itself costs seconds (README, "Linearisation").

``method="central-difference"`` is the oracle the exact matrices are tested
against: central differences of python-control's public evaluation
(``sys.dynamics``, ``sys.output``), step :math:`h_j = \epsilon \max(1,
|x_j|)`, truncation error :math:`O(h^2)`, rounding :math:`O(10^{-16}/h)`,
about :math:`10^{-9}` relative for the closed loops here.  It needs no
compiler, so it also linearises systems that :func:`compile_system` refuses
(a subsystem that is not a traced block) and is what the python-control
reference engine uses.

Opened loops
------------
Opening a loop at a signal ``z`` (the output of one subsystem) replaces every
connection it feeds by a new external input ``w``; the state vector is
unchanged.  Linearised at the equilibrium,

.. math::

    \dot x = A x + B_w w, \qquad z = C_z x + D_{zw} w,

and closing ``w = z`` again gives back the closed loop, :math:`A_{cl} = A +
B_w (I - D_{zw})^{-1} C_z`.  A pure delay in the loop, ``w(t) = z(t - tau)``,
gives the retarded system :math:`\dot x = A_0 x + A_1 x(t-\tau)` with
:math:`A_0 = A`, :math:`A_1 = B_w C_z` (when :math:`D_{zw} = 0`; otherwise the
system is of neutral type and is refused).  The loop transfer matrix for
margins in the negative-feedback convention :math:`\det(I + L) = 0` is
:math:`L(s) = -G_{zw}(s)`.

Spelling: this module says ``linearise``.  ``control.linearize`` (and the
``linearize`` method python-control systems and :class:`ClosedLoop` answer)
is python-control's one-sided forward difference, and
:meth:`etadesign.fast.FusedSystem.linearize` returns the compiled model's
``(A, B)`` only; :func:`linearise` returns the named ``control.StateSpace``
with exact ``A, B, C, D``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from etadesign.fast.differences import central_jacobians

__all__ = ["METHODS", "linearise", "OpenLoop", "open_loop_at", "DelayedModel", "delayed_model",
           "jacobians"]

#: Linearisation methods: the compiled model's exact Jacobians, or the central-difference oracle.
METHODS = ("exact", "central-difference")

#: Name of the output-probe subsystem added for C and D (made unique if taken).
_PROBE = "output_probe"


# --------------------------------------------------------------------------- arguments
def _check_method(owner: str, method: Any) -> str:
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"{owner}: parameter 'method' = {method!r} is not one of "
                         f"{list(METHODS)}")
    return method


def _check_eps(owner: str, eps: Any) -> float:
    if isinstance(eps, bool) or not isinstance(eps, (int, float, np.floating, np.integer)) \
            or not math.isfinite(float(eps)) or not 0.0 < float(eps) < 1.0:
        raise ValueError(f"{owner}: parameter 'eps' = {eps!r} is outside the accepted range "
                         "(0, 1) (relative step of the central differences)")
    return float(eps)


def _vector(owner: str, name: str, v: Any, n: int) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"{owner}: parameter {name!r} = {v!r} is not a vector of real "
                        f"numbers (expected length {n})") from None
    if a.size != n:
        raise ValueError(f"{owner}: parameter {name!r} has length {a.size}; the system has "
                         f"{n}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{owner}: parameter {name!r} has non-finite entries")
    return a


def _resolve(owner: str, sys: Any, x0: Any, u0: Any
             ) -> tuple[ct.InputOutputSystem, np.ndarray, np.ndarray]:
    """The python-control system and the point; a closed loop gives its own equilibrium."""
    inner = getattr(sys, "__dict__", {}).get("sys")
    if isinstance(inner, ct.InputOutputSystem) and not isinstance(sys, ct.InputOutputSystem):
        x0 = sys.x0 if x0 is None else x0          # an etadesign ClosedLoop
        u0 = sys.u0 if u0 is None else u0
        sys = inner
    if not isinstance(sys, ct.NonlinearIOSystem):
        raise TypeError(f"{owner}: parameter 'sys' = {sys!r} is a {type(sys).__name__}; "
                        "expected a control.NonlinearIOSystem (an interconnection of blocks, "
                        "a block) or a ClosedLoop")
    if x0 is None or u0 is None:
        raise TypeError(f"{owner}: parameters 'x0' and 'u0' are required for a "
                        f"{type(sys).__name__} (a ClosedLoop supplies its equilibrium)")
    return (sys, _vector(owner, "x0", x0, sys.nstates),
            _vector(owner, "u0", u0, sys.ninputs))


# --------------------------------------------------------------------------- exact
def _as_interconnection(sys: ct.NonlinearIOSystem) -> ct.InterconnectedSystem:
    """A single block as an interconnection of one subsystem (inputs in, outputs out)."""
    if isinstance(sys, ct.InterconnectedSystem):
        return sys
    one = ct.InterconnectedSystem([sys], inputs=list(sys.input_labels),
                                  outputs=list(sys.output_labels),
                                  states=list(sys.state_labels), name=f"{sys.name}_system")
    one.connect_map = np.zeros((sys.ninputs, sys.noutputs))
    one.input_map = np.eye(sys.ninputs)
    one.output_map = np.hstack([np.eye(sys.noutputs), np.zeros((sys.noutputs, sys.ninputs))])
    return one


def _probed(sys: ct.InterconnectedSystem, rows: Sequence[int]) -> ct.InterconnectedSystem:
    r"""``sys`` with an output probe: one integrator state per output in ``rows``.

    Output r of ``sys`` is ``output_map[r] @ [y_sub; s_sub]`` over the subsystem
    outputs and inputs, and the subsystem inputs are ``connect_map @ y_sub +
    input_map @ u``, so the probe's inputs are ``(O_y + O_s M) y_sub + O_s N u``.
    """
    from blocks.signals import linear_block

    n_out = sum(s.noutputs for s in sys.syslist)
    nr = len(rows)
    O = np.asarray(sys.output_map, dtype=float)[list(rows)]
    Oy, Os = O[:, :n_out], O[:, n_out:]
    names = {s.name for s in sys.syslist}
    name = _PROBE
    while name in names:
        name += "_"
    probe = linear_block(np.zeros((nr, nr)), np.eye(nr), np.zeros((0, nr)), np.zeros((0, nr)),
                         name=name, states=[f"s{r}" for r in rows],
                         inputs=[f"y{r}" for r in rows])
    aug = ct.InterconnectedSystem(
        [*sys.syslist, probe], inputs=list(sys.input_labels), outputs=list(sys.output_labels),
        states=[*sys.state_labels, *(f"{name}_s{r}" for r in rows)], name=f"{sys.name}_probed")
    M = np.asarray(sys.connect_map, dtype=float)
    N = np.asarray(sys.input_map, dtype=float)
    aug.connect_map = np.vstack([M, Oy + Os @ M])
    aug.input_map = np.vstack([N, Os @ N])
    aug.output_map = np.hstack([sys.output_map, np.zeros((sys.noutputs, nr))])
    return aug


# compiled probed models: per system (weakly), per tuple of probed outputs, with the traces
# they were compiled from (a block's set_parameters replaces its trace: compile again)
_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _compiled(owner: str, sys: ct.NonlinearIOSystem, rows: tuple[int, ...]) -> Any:
    from etadesign.fast import compile_system

    traces = tuple(getattr(s, "trace", None) for s in getattr(sys, "syslist", [sys]))
    memo = _COMPILED.setdefault(sys, {})
    hit = memo.get(rows)
    if hit is not None and all(a is b for a, b in zip(hit[0], traces, strict=True)):
        return hit[1]
    try:
        fused = compile_system(_probed(_as_interconnection(sys), rows))
    except TypeError as e:
        raise TypeError(f"{owner}: {e}; method='central-difference' linearises any "
                        "python-control system") from e
    memo[rows] = (traces, fused)
    return fused


def _exact(owner: str, sys: ct.NonlinearIOSystem, x0: np.ndarray, u0: np.ndarray,
           rows: Sequence[int] | None = None) -> tuple[np.ndarray, ...]:
    """A, B and the rows ``rows`` (default: all) of C, D from the compiled probed model."""
    if not sys.isctime():
        raise ValueError(f"{owner}: parameter 'sys' = {sys.name!r} is a discrete-time system; "
                         "method='exact' linearises continuous-time systems "
                         "(method='central-difference' differentiates any update function)")
    rows = tuple(range(sys.noutputs)) if rows is None else tuple(int(r) for r in rows)
    fused = _compiled(owner, sys, rows)
    fused.refresh_parameters(reseed=True)     # the network as it is now; no earlier iterate
    nx = x0.size
    Aa, Ba = fused.linearize(np.concatenate([x0, np.zeros(len(rows))]), u0)
    A, B, C, D = Aa[:nx, :nx], Ba[:nx], Aa[nx:, :nx], Ba[nx:]
    for label, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise ValueError(f"{owner}: the Jacobian {label} of {sys.name!r} has non-finite "
                             "entries at (x0, u0) (a singular point of the equations)")
    return A.copy(), B.copy(), C.copy(), D.copy()


# --------------------------------------------------------------------------- public
def jacobians(sys: Any, x0: np.ndarray | None = None, u0: np.ndarray | None = None,
              eps: float = 1e-6, *, method: str = "exact") -> tuple[np.ndarray, ...]:
    r"""A, B, C, D of ``sys`` at (x0, u0).

    Parameters
    ----------
    sys : control.NonlinearIOSystem or etadesign.ibr.ClosedLoop
        An interconnection of blocks (anything
        :func:`etadesign.fast.compile_system` accepts, the full-network plant
        included), a single block, or a closed loop (then ``x0`` and ``u0``
        default to its equilibrium).
    x0, u0 : array_like
        State and input (the states in ``sys.state_labels`` order).
    eps : float, default 1e-6
        Relative step of ``method="central-difference"`` (unused by
        ``"exact"``).
    method : {"exact", "central-difference"}
        ``"exact"``: the compiled model's forward-mode Jacobians (module
        docstring; compiled once per system and cached).
        ``"central-difference"``: the oracle, second-order central differences
        of ``sys.dynamics`` and ``sys.output``.

    Returns
    -------
    A, B, C, D : ndarray
        Shapes (nx, nx), (nx, nu), (ny, nx), (ny, nu).

    Raises
    ------
    ValueError
        Unknown ``method``, ``eps`` outside (0, 1), ``x0``/``u0`` of the
        wrong length or not finite, a non-finite exact Jacobian.
    TypeError
        ``sys`` is not a python-control system, or (``"exact"``) a subsystem
        the compiler does not accept.
    """
    method = _check_method("jacobians", method)
    sys, x0, u0 = _resolve("jacobians", sys, x0, u0)
    if method == "exact":
        return _exact("jacobians", sys, x0, u0)
    return central_jacobians(sys, x0, u0, _check_eps("jacobians", eps))


def linearise(sys: Any, x0: np.ndarray | None = None, u0: np.ndarray | None = None, *,
              eps: float = 1e-6, method: str = "exact") -> ct.StateSpace:
    """Linearisation as a named ``control.StateSpace``.

    Parameters and methods as :func:`jacobians`; the state, input and output
    names are those of ``sys``.  ``linearise(cl)`` linearises a closed loop at
    its equilibrium.  (python-control's ``control.linearize`` uses one-sided
    differences, error about 1e-6 relative; the default here is exact.)
    """
    _check_method("linearise", method)
    sys, x0, u0 = _resolve("linearise", sys, x0, u0)
    if sys.ninputs == 0:     # control.ss cannot hold a D of shape (ny, 0)
        raise ValueError(f"linearise: parameter 'sys' = {sys.name!r} has no inputs, which a "
                         "control.StateSpace cannot represent; jacobians() returns its A, C")
    A, B, C, D = jacobians(sys, x0, u0, eps, method=method)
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

    def matrices(self, eps: float = 1e-6, *, method: str = "exact"
                 ) -> tuple[np.ndarray, ...]:
        """A, B_w, C_z, D_zw at the equilibrium (methods as :func:`jacobians`).

        The exact method probes only the outputs ``z``.
        """
        method = _check_method("OpenLoop.matrices", method)
        if method == "exact":
            A, B, Cz, Dz = _exact("OpenLoop.matrices", self.sys, self.x0, self.u0, self.z)
            return A, B[:, self.w], Cz, Dz[:, self.w]
        A, B, C, D = central_jacobians(self.sys, self.x0, self.u0,
                                       _check_eps("OpenLoop.matrices", eps))
        return A, B[:, self.w], C[self.z, :], D[np.ix_(self.z, self.w)]

    def loop_transfer(self, eps: float = 1e-6, *, method: str = "exact") -> ct.StateSpace:
        """L(s) = -G_zw(s), negative-feedback convention det(I + L) = 0."""
        A, Bw, Cz, Dzw = self.matrices(eps, method=method)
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
    # z does not depend on w (the closed loop has no algebraic loop), so w = 0 here is exact
    u0[w_idx] = np.asarray(sys.output(0.0, cl.x0, u0), dtype=float)[z_idx]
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
                  open_loop: OpenLoop | None = None, method: str = "exact") -> DelayedModel:
    """The delayed linear model of ``cl`` with ``signals`` delayed by ``tau``.

    Built from the interconnection, not derived by hand: the loop is opened at
    ``signals``, linearised (``method`` as :func:`jacobians`), and the delay
    put back as ``w(t) = z(t - tau)``.  ``cl`` must be built without a Padé
    delay on those signals.
    """
    if not np.isfinite(tau) or tau < 0:
        raise ValueError(f"delayed_model: parameter 'tau' = {tau!r} is outside the accepted "
                         "range [0, inf) s")
    method = _check_method("delayed_model", method)
    ol = open_loop or open_loop_at(cl, signals, destinations)
    A, Bw, Cz, Dzw = ol.matrices(eps, method=method)
    if np.max(np.abs(Dzw), initial=0.0) > 1e-9:
        raise ValueError("delayed_model: the delayed signal has a direct feedthrough to itself "
                         "(a neutral delay system); not supported")
    return DelayedModel(A, Bw @ Cz, float(tau), list(ol.sys.state_labels))
