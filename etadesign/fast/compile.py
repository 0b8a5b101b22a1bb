"""Compile an interconnection of blocks into one fused right-hand side.

A python-control :class:`~control.InterconnectedSystem` evaluates its
right-hand side by sweeping over its subsystems until the internal signals
stop changing (DESIGN.md §7): the per-call cost grows with the number of
blocks and is paid at every solver step.  Every subsystem of this library is
a :class:`blocks.core.Block` whose equations were traced on sympy symbols,
so the whole interconnection can instead be written as one set of
expressions and compiled once:

1. **Substitution.**  Each subsystem input is
   :math:`s_i = \\sum_j C_{ij} y_j + \\sum_k B_{ik} u_k` (``connect_map`` and
   ``input_map``), and each subsystem output :math:`y_j = g_j(x, s)` depends
   on the inputs that appear in its traced expression (its direct
   feedthrough).  The signals are resolved depth first, i.e. in the
   topological order of that dependency; a cycle is an algebraic loop and
   raises :class:`AlgebraicLoopError` naming its signals.  Substitution is
   memoised on the shared expression graph, so its cost is the number of
   distinct subexpressions, not the size of the expanded trees.  The result
   is the closed system's :math:`f(x, u)` and :math:`y(x, u)` (``output_map``
   over the subsystem outputs and inputs) as sympy expressions in the global
   states and external inputs only (``FusedSystem.f_expr``, ``y_expr``).
2. **Common subexpressions.**  ``sympy.cse`` (``optimizations=None``, input
   order) turns the shared graph into a straight-line program of small
   assignments.
3. **Jacobians.**  Forward-mode differentiation of that program: the
   derivative of each assignment is the sum over its arguments of the small
   partial derivative times the argument's derivative, kept as sparse rows.
   This costs one ``diff`` of a small expression per assignment argument;
   ``diff`` of the expanded expressions revisits every shared subtree once
   per path (11 s for the plant block alone, against well under a second
   here).  Only structurally nonzero entries are generated; their pattern
   is the sparse Jacobian.
4. **Evaluation.**  Three backends run the same programs:

   * ``"numba"`` (the default when numba is installed): the programs are
     encoded as instruction tapes (``op, dst, a, b, c`` over a register file
     holding x, u, the constants and the temporaries) executed by one
     ``numba.njit`` interpreter (:mod:`etadesign.fast.kernels`).  The
     interpreter is compiled once (2-5 s) and kept in numba's disk cache,
     after which a system of any size costs no compilation at all, and it
     can be called from other compiled code.  The tapes are data: they are
     kept in the compiled-model cache (:mod:`etadesign.fast.cache`), so a
     later process compiling the same model only loads them.
     Measured on the eta closed loop (19 states): 4-5 µs for the
     right-hand side (310 operations), 15 µs for both Jacobians (1429),
     against 1.3 µs for the straight-line code below and 0.8-1.6 ms for
     python-control's sweep.
   * ``"numba-source"``: the programs printed as scalar Python (below) and
     compiled by ``numba.njit`` as straight-line code: the fastest to run
     (1.3 µs for the eta loop's right-hand side) but numba's front end
     costs 2-5 ms per scalar operation (type inference and lowering, not
     LLVM), i.e. 13 s for the eta loop with its Jacobians.  Worth it only
     for long runs of one model.  Not cached (the functions are generated
     source, which numba cannot cache and this package does not store).
   * ``"numpy"``: the printed scalar Python executed with ``exec`` (no numba
     needed; inputs and outputs are numpy arrays, the arithmetic is Python
     floats).

   Printed code uses :class:`sympy.printing.pycode.PythonCodePrinter`
   (``math`` functions, ``Piecewise`` as conditional expressions, floats
   printed exactly).  All backends follow IEEE arithmetic where Python
   would raise: a division by zero or ``sqrt`` of a negative number in a
   branch that a ``Piecewise`` then discards leaves the result finite (the
   ``"numpy"`` backend re-evaluates with numpy scalars when Python raises).

**Run-time parameters.**  Every numeric parameter (:class:`blocks.core.Param`) of
every block is traced as a symbol named ``<block>.<param>`` (a complex one as the
pair ``<block>.<param>_re``, ``_im``), from the block's trace on symbols
(``BlockSpec.trace(params=None)``); structural options stay baked, since they
select the spec.  The symbols survive cse and differentiation like the states, and
every tape opens its constants with a *parameter section*, one register per
parameter, so that :meth:`FusedSystem.with_params` only copies the constants with
other values there: the same instructions, no compilation, exact Jacobians at the
new values, and one disk-cache entry for every value (the key digests the traces on
symbols).  Values are validated by each block's own spec (``BlockSpec.resolve``:
ranges, units, cross-parameter rules) before anything is built.  The same forward
sweep, with the parameters as more columns, gives the sensitivity df/dp
(:meth:`FusedSystem.jac_p`, a program of its own run on demand; with algebraic
unknowns it also gives :math:`\\partial h/\\partial p`, and the total derivative follows
from the implicit function theorem, :math:`F_p - F_z H_z^{-1} H_p`).  What stays baked: a
block whose equations cannot be traced on symbols (they branch on a value; listed in
``FusedSystem.baked_blocks``) and the
parameters of DAE subsystems (the network plant's device data: its admittance
matrices keep their event parameters ``p_symbols``, set by the plant itself).

**Signals.**  The same substitution gives every subsystem input in the global symbols; a
program of its own (``"sig"``, :meth:`FusedSystem.signals`) evaluates them, so that a closed
loop can be initialised block by block on the compiled model (python-control's internal
input vector, without its fixed-point sweep).

**Algebraic unknowns.**  A DAE subsystem's residual ``h`` is compiled with the structural
nonzeros of :math:`H_z = \\partial h/\\partial z` only (program ``"alg_z"``, CSC pattern
``algebraic.patterns["hz"]``, like ``jac_pattern_x``): a nodal network's :math:`H_z` has the
pattern of its admittance matrix.  The solver factorises it densely below
``sparse_lu.SPARSE_NZ_MIN`` unknowns and by a sparse LU with a static fill-reducing order
above (:mod:`etadesign.fast.sparse_lu`, :mod:`etadesign.fast.algebraic`).  The total
Jacobians :math:`F_x - F_z H_z^{-1} H_x` (and for u and p) use the same factors: by a
compiled dense elimination for small systems (``DENSE_ELIMINATION``), otherwise with
:math:`F_z` and :math:`H` sparse (:class:`_Elimination`); their pattern couples the
unknowns of each connected component of :math:`H_z`'s graph.

No equation is written here: every expression comes from the block traces.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import control as ct
import numpy as np
import scipy.sparse as sps
import sympy as sp
from scipy.sparse import csgraph
from scipy.sparse.linalg import splu
from sympy.functions.elementary.piecewise import ExprCondPair
from sympy.printing.pycode import PythonCodePrinter

from blocks.core import Block

__all__ = ["compile_system", "FusedSystem", "AlgebraicLoopError", "CompileStats", "BACKENDS",
           "numba_available", "model_key", "check_tape", "OPS", "ParameterInfo",
           "parameter_table", "check_param_overrides", "EquilibriumError"]

BACKENDS = ("auto", "numba", "numba-source", "numpy")

#: Density of the state Jacobian below which (and from this many states on) the
#: sparse form is recommended to the integrators.  Measured here: SuperLU
#: (``splu``) is 5-20x slower than LAPACK's dense ``getrf`` up to 100 states at
#: densities 0.05-0.26 and breaks even around 200.
SPARSE_DENSITY = 0.1
SPARSE_MIN_STATES = 150
#: Largest nx * nz for which the total Jacobian with algebraic unknowns is formed by the
#: compiled dense elimination (:func:`etadesign.fast.kernels.jac_total`: dense F_z and
#: H, one solve per column of H, on the solver's factors, dense or sparse); above it F_z and
#: H stay sparse and only the rows of F_z and the columns of H with a nonzero enter
#: (:class:`_Elimination`).  Measured on the nodal ladder (``benchmarks/bench_sparse.py``):
#: 0.04-0.3 ms against 0.25-0.6 ms up to nx * nz = 8000.
DENSE_ELIMINATION = 10_000


class AlgebraicLoopError(ValueError):
    """The interconnection has a loop of direct feedthrough (an algebraic loop)."""


def numba_available() -> bool:
    """Whether numba can be imported."""
    return _import_numba() is not None


def _import_numba() -> Any:
    try:
        import numba
    except ImportError:  # pragma: no cover - depends on the environment
        return None
    return numba


# --------------------------------------------------------------------------- statistics
@dataclass
class CompileStats:
    """Sizes and timings of one compilation.

    Attributes
    ----------
    backend : str
        Backend used (``"numba"``, ``"numba-source"`` or ``"numpy"``).
    t_substitute, t_cse, t_jacobian, t_codegen, t_backend, t_total : float
        Wall time of each phase (s).  ``t_backend`` includes the one-time
        compilation of the numba kernels (or their load from numba's cache) when
        this call triggered it.  On a cache hit the symbolic phases are 0.
    cache : str
        ``"off"`` (not looked up: cache disabled or not the numba backend),
        ``"miss"`` (compiled and stored), ``"hit"`` (loaded), ``"unwritable"``
        (compiled, could not be stored).
    key : str
        The model's cache key (:mod:`etadesign.fast.cache`; empty when off).
    t_key, t_load : float
        Wall time of computing the key and of loading the entry (s).
    n_assign_rhs, n_assign_out, n_assign_jac : int
        Assignments of the straight-line programs (after cse and pruning).
    n_ops_rhs, n_ops_out, n_ops_jac : int
        Tape instructions (numba backend; 0 otherwise).
    nnz_jac_x, nnz_jac_u : int
        Structural nonzeros of the state and input Jacobians.
    nnz_hz : int
        Structural nonzeros of the algebraic Jacobian dh/dz (0 without algebraic unknowns).
    alg_lu : str
        The factors of dh/dz the algebraic solve starts with: ``"dense"`` or ``"sparse"``
        (:mod:`etadesign.fast.sparse_lu`; empty without algebraic unknowns).  What ran is in
        ``FusedSystem.algebraic.solver_stats()``.
    """

    backend: str = ""
    t_substitute: float = 0.0
    t_cse: float = 0.0
    t_jacobian: float = 0.0
    t_codegen: float = 0.0
    t_backend: float = 0.0
    t_total: float = 0.0
    n_assign_rhs: int = 0
    n_assign_out: int = 0
    n_assign_jac: int = 0
    n_ops_rhs: int = 0
    n_ops_out: int = 0
    n_ops_jac: int = 0
    nnz_jac_x: int = 0
    nnz_jac_u: int = 0
    nnz_hz: int = 0
    alg_lu: str = ""
    cache: str = "off"
    key: str = ""
    t_key: float = 0.0
    t_load: float = 0.0

    def summary(self) -> str:
        """One-line human-readable summary."""
        ops = (f"; tape ops rhs={self.n_ops_rhs} out={self.n_ops_out} jac={self.n_ops_jac}"
               if self.n_ops_rhs else "")
        cached = (f"; cache {self.cache} (key {self.t_key:.3f} s, load {self.t_load:.3f} s)"
                  if self.cache != "off" else "; cache off")
        return (f"backend={self.backend} total={self.t_total:.2f}s (substitute "
                f"{self.t_substitute:.2f}, cse {self.t_cse:.2f}, jacobian {self.t_jacobian:.2f}, "
                f"codegen {self.t_codegen:.2f}, backend {self.t_backend:.2f}); assignments rhs="
                f"{self.n_assign_rhs} out={self.n_assign_out} jac={self.n_assign_jac}{ops}; "
                f"nnz(df/dx)={self.nnz_jac_x} nnz(df/du)={self.nnz_jac_u}"
                + (f" nnz(dh/dz)={self.nnz_hz} ({self.alg_lu} LU)" if self.alg_lu else "")
                + cached)


# --------------------------------------------------------------------------- the product
Kernel = Callable[[np.ndarray, np.ndarray, np.ndarray], None]


@dataclass(eq=False)
class FusedSystem:
    """The compiled right-hand side, outputs and Jacobians of an interconnection.

    Built by :func:`compile_system`.  Evaluation methods take ``x`` (states,
    ``state_labels`` order) and ``u`` (external inputs, ``input_labels``
    order) as float arrays; the system is time invariant (time enters only
    through the inputs).

    Attributes
    ----------
    state_labels, input_labels, output_labels : list of str
        Signal names of the interconnection (python-control's labels).
    x_symbols, u_symbols : list of sympy.Symbol
        Symbols of the states and inputs in ``f_expr`` and ``y_expr``.
    f_expr, y_expr : list of sympy.Expr
        The closed system's right-hand side and outputs (in the states, the
        inputs and, with algebraic subsystems, ``z_symbols`` and ``p_symbols``).
        A system loaded from the cache builds them on first access (the
        substitution step only, well under a second for the 9-bus loop).
    z_symbols, p_symbols, h_expr : list
        Algebraic unknowns, event parameters and residuals ``h = 0`` of the
        subsystems written as DAEs (empty for blocks only).
    algebraic : etadesign.fast.algebraic.AlgebraicPart or None
        Their solver: every evaluation solves ``z`` first.
    backend : str
    stats : CompileStats
    jac_pattern_x, jac_pattern_u : scipy.sparse.csc_matrix or None
        Structural nonzero pattern (ones) of df/dx and df/du (None when
        compiled without Jacobians).
    n_rhs, n_out, n_jac : int
        Evaluation counters: one per :meth:`rhs` call, one per output point
        (:meth:`out`, :meth:`out_many`), one per Jacobian evaluation (any of
        :meth:`jac_x`, :meth:`jac_u`, :meth:`jac_x_sparse`,
        :meth:`linearize`, :meth:`jac_p`).  :meth:`reset_counters` zeroes them.
    param_names : list of str
        The run-time parameter registers, ``<block>.<param>`` (``_re``/``_im``
        for complex parameters), in register order.
    params : ndarray
        Their values (read-only: :meth:`with_params` makes a new system).
    param_values : dict
        ``<block>.<param>`` -> value (float or complex), the keys
        :meth:`with_params` accepts.
    param_symbols : list of sympy.Symbol
        The parameters' symbols in ``f_expr`` and ``y_expr``.
    jac_pattern_p : scipy.sparse.csc_matrix or None
        Structural nonzero pattern of df/dp (None when not generated).
    """

    state_labels: list[str]
    input_labels: list[str]
    output_labels: list[str]
    x_symbols: list[sp.Symbol]
    u_symbols: list[sp.Symbol]
    backend: str
    stats: CompileStats
    _rhs: Kernel = field(repr=False)
    _out: Kernel = field(repr=False)
    _jac: Kernel | None = field(repr=False, default=None)
    _sources: Callable[[], dict[str, str]] | None = field(repr=False, default=None)
    jac_pattern_x: sps.csc_matrix | None = None
    jac_pattern_u: sps.csc_matrix | None = None
    tapes: dict[str, tuple[np.ndarray, np.ndarray]] = field(repr=False, default_factory=dict)
    z_symbols: list[sp.Symbol] = field(default_factory=list)
    p_symbols: list[sp.Symbol] = field(default_factory=list)
    algebraic: Any = field(repr=False, default=None)
    n_rhs: int = 0
    n_out: int = 0
    n_jac: int = 0
    _exprs: tuple[list, list, list] | None = field(repr=False, default=None)
    _symbolic: Callable[[], tuple[list, list, list]] | None = field(repr=False, default=None)
    param_symbols: list[sp.Symbol] = field(repr=False, default_factory=list)
    param_names: list[str] = field(default_factory=list)
    params: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    param_values: dict[str, Any] = field(repr=False, default_factory=dict)
    jac_pattern_p: sps.csc_matrix | None = field(repr=False, default=None)
    _jac_p: Kernel | None = field(repr=False, default=None)
    _space: Any = field(repr=False, default=None)
    _build: Callable[[dict[str, Any], bool], FusedSystem] | None = field(repr=False,
                                                                          default=None)
    _sig: Kernel | None = field(repr=False, default=None)
    n_signals: int = 0

    def __post_init__(self) -> None:
        self.nx, self.nu, self.ny = (len(self.state_labels), len(self.input_labels),
                                     len(self.output_labels))
        self.params = np.array(self.params, dtype=np.float64)
        self.params.flags.writeable = False     # the model is immutable: use with_params
        self._source_cache: dict[str, str] | None = None
        if self.jac_pattern_x is not None:
            px, pu = self.jac_pattern_x, self.jac_pattern_u
            self._nnz_x = px.nnz
            self._nvals = px.nnz + pu.nnz
            self._rows_x, self._cols_x = _csc_coords(px)
            self._rows_u, self._cols_u = _csc_coords(pu)

    # -- evaluation --------------------------------------------------------
    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt at ``(x, u)``, shape (nx,)."""
        self.n_rhs += 1
        out = np.empty(self.nx)
        self._rhs(_vec(x), _vec(u), out)
        return out

    def out(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Outputs at ``(x, u)``, shape (ny,)."""
        self.n_out += 1
        y = np.empty(self.ny)
        self._out(_vec(x), _vec(u), y)
        return y

    def out_many(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Outputs along a trajectory.

        Parameters
        ----------
        X : ndarray, shape (nx, nt)
            States, one column per time.
        U : ndarray, shape (nu, nt) or (nu,)
            Inputs per column, or one input vector for all columns.

        Returns
        -------
        ndarray, shape (ny, nt)
        """
        Y = self._many("out", self._out, X, U, self.ny)
        self.n_out += Y.shape[1]
        return Y

    def rhs_many(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        """dx/dt along a trajectory: :meth:`rhs` of every column of ``X`` (and ``U``),
        in one compiled loop on the tape backend.  Shapes as :meth:`out_many`; returns
        ``(nx, nt)``."""
        F = self._many("rhs", self._rhs, X, U, self.nx)
        self.n_rhs += F.shape[1]
        return F

    def _many(self, which: str, kernel: Kernel, X: np.ndarray, U: np.ndarray,
              nout: int) -> np.ndarray:
        X = np.asarray(X, dtype=float).reshape(self.nx, -1)
        nt = X.shape[1]
        U = np.broadcast_to(np.asarray(U, dtype=float).reshape(self.nu, -1), (self.nu, nt))
        Xt = np.array(X.T, dtype=np.float64, order="C")
        Ut = np.array(U.T, dtype=np.float64, order="C")
        Yt = np.empty((nt, nout))
        if self.algebraic is not None:
            raw = self.algebraic.raw_out if which == "out" else self.algebraic.raw_rhs
            self.algebraic.rows(self.tapes.get(which), raw, Xt.ravel(), Ut.ravel(), self.nx,
                                nout, Yt.ravel())
        elif self.tapes and (self.nx or self.nu):    # the interpreter loops over rows itself
            kernel(Xt.ravel(), Ut.ravel(), Yt.ravel())
        else:
            for k in range(nt):
                kernel(Xt[k], Ut[k], Yt[k])
        return Yt.T.copy()

    def signals(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The input of every subsystem at ``(x, u)``, shape (``n_signals``,).

        In the order of the interconnection: the subsystems in turn (``syslist``), each
        its ``input_labels`` (python-control's internal input vector).  Generated with the
        right-hand side from the same substitution, so a closed loop can be initialised
        block by block on the compiled model.
        """
        if self._sig is None:
            raise RuntimeError("FusedSystem: no signal program (not built by compile_system)")
        s = np.empty(self.n_signals)
        self._sig(_vec(x), _vec(u), s)
        return s

    def _jac_values(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self._jac is None:
            raise RuntimeError("FusedSystem: compiled without Jacobians (jacobian=False)")
        self.n_jac += 1
        vals = np.empty(self._nvals)
        self._jac(_vec(x), _vec(u), vals)
        return vals

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Dense state Jacobian df/dx, shape (nx, nx)."""
        vals = self._jac_values(x, u)
        J = np.zeros((self.nx, self.nx))
        J[self._rows_x, self._cols_x] = vals[:self._nnz_x]
        return J

    def jac_u(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Dense input Jacobian df/du, shape (nx, nu)."""
        vals = self._jac_values(x, u)
        J = np.zeros((self.nx, self.nu))
        J[self._rows_u, self._cols_u] = vals[self._nnz_x:]
        return J

    def jac_x_sparse(self, x: np.ndarray, u: np.ndarray) -> sps.csc_matrix:
        """Sparse state Jacobian df/dx (CSC, the pattern ``jac_pattern_x``)."""
        vals = self._jac_values(x, u)
        p = self.jac_pattern_x
        return sps.csc_matrix((vals[:self._nnz_x], p.indices.copy(), p.indptr.copy()),
                              shape=p.shape)

    def linearize(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State and input Jacobians ``(A, B)`` from one evaluation."""
        vals = self._jac_values(x, u)
        A = np.zeros((self.nx, self.nx))
        B = np.zeros((self.nx, self.nu))
        A[self._rows_x, self._cols_x] = vals[:self._nnz_x]
        B[self._rows_u, self._cols_u] = vals[self._nnz_x:]
        return A, B

    def jac_p(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        r"""Dense parameter sensitivity df/dp, shape (nx, len(param_names)).

        Columns in ``param_names`` order (complex parameters as ``_re``/``_im`` columns).
        Generated when compiled with Jacobians.  With algebraic unknowns ``z`` (the
        network plant) it is the total derivative at the network solution,
        :math:`rac{df}{dp} = F_p - F_z H_z^{-1} H_p` (implicit function theorem; the
        network's own device data are not run-time parameters).
        """
        if self._jac_p is None:
            raise RuntimeError("FusedSystem: df/dp not generated (compiled without Jacobians "
                               "or without run-time parameters)")
        self.n_jac += 1
        p = self.jac_pattern_p
        vals = np.empty(p.nnz)
        self._jac_p(_vec(x), _vec(u), vals)
        J = np.zeros(p.shape)
        rows, cols = _csc_coords(p)
        J[rows, cols] = vals
        return J

    # -- run-time parameters ---------------------------------------------------
    @property
    def baked_blocks(self) -> list[str]:
        """Blocks whose parameter values are substituted in the program (not run-time)."""
        return list(self._space.baked) if self._space is not None else []

    def with_params(self, mapping: Any) -> FusedSystem:
        r"""The same compiled program at other block-parameter values.

        Parameters
        ----------
        mapping : Mapping[str, float | complex]
            ``"<block>.<param>"`` -> value (``param_values`` lists the names; a complex
            parameter takes one complex value).  Unlisted parameters keep this system's
            values.

        Returns
        -------
        FusedSystem
            A new system sharing the compiled program (tapes, patterns, sympy forms) and
            differing only in its parameter vector ``params``; ``self`` is unchanged.

        Raises
        ------
        ValueError, TypeError
            Before anything is built: an unknown name (the message lists the accepted
            ones), or a value its block's :class:`blocks.core.Param` refuses (the message
            names the parameter and its accepted range and unit).
        """
        if self._build is None:
            raise RuntimeError("FusedSystem: not built by compile_system")
        return self._build(self._space.update(self.param_values, mapping), False)

    def equilibrium(self, x0: np.ndarray, u: np.ndarray, *, tol: float = 1e-10,
                    maxit: int = 50) -> tuple[np.ndarray, float]:
        r"""An equilibrium :math:`f(x, u) = 0` by Newton's method from ``x0``.

        Each step solves :math:`J \Delta x = -f` with the exact Jacobian in the
        least-squares sense (minimum norm: a free direction, e.g. an angle, stays
        where it is) and halves it until :math:`\max|f|` decreases.

        Returns
        -------
        (x, residual) : (ndarray, float)
            The equilibrium and its :math:`\max|f|` (``<= tol``).

        Raises
        ------
        EquilibriumError
            If ``max |f|`` is still above ``tol`` after ``maxit`` steps or a step
            stops decreasing it (the message gives the residual and the worst state).
        """
        x = np.array(x0, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        f = self.rhs(x, u)
        err = float(np.max(np.abs(f))) if f.size else 0.0
        for _ in range(maxit):
            if err <= tol or not math.isfinite(err):
                break
            dx = np.linalg.lstsq(self.jac_x(x, u), -f, rcond=None)[0]
            t, improved = 1.0, False
            for _ in range(30):
                xn = x + t * dx
                fn = self.rhs(xn, u)
                en = float(np.max(np.abs(fn)))
                if en < err:
                    x, f, err, improved = xn, fn, en, True
                    break
                t *= 0.5
            if not improved:
                break
        if not err <= tol:
            worst = int(np.argmax(np.abs(f))) if f.size else 0
            raise EquilibriumError(
                f"equilibrium: Newton's method did not converge: max |dx/dt| = {err:.3g} "
                f"(tolerance {tol:g}) at state {self.state_labels[worst]!r}")
        return x, err

    # -- structure -----------------------------------------------------------
    def _expressions(self) -> tuple[list, list, list]:
        if self._exprs is None:
            self._exprs = self._symbolic()
        return self._exprs

    @property
    def f_expr(self) -> list[sp.Expr]:
        """The closed system's right-hand side (sympy, in the global symbols)."""
        return self._expressions()[0]

    @property
    def y_expr(self) -> list[sp.Expr]:
        """The closed system's outputs (sympy, in the global symbols)."""
        return self._expressions()[1]

    @property
    def h_expr(self) -> list[sp.Expr]:
        """Residuals ``h = 0`` of the algebraic subsystems (empty for blocks only)."""
        return self._expressions()[2]

    @property
    def sources(self) -> dict[str, str]:
        """Generated scalar Python of ``"rhs"``, ``"out"`` and ``"jac"`` (printed on demand;
        for a system loaded from the cache, from a fresh compilation of the same model)."""
        if self._source_cache is None:
            self._source_cache = self._sources() if self._sources else {}
        return self._source_cache

    @property
    def has_jacobian(self) -> bool:
        """Whether Jacobian functions were generated."""
        return self._jac is not None

    @property
    def nnz(self) -> int:
        """Structural nonzeros of df/dx."""
        return self.stats.nnz_jac_x

    @property
    def jac_density(self) -> float:
        """nnz(df/dx) / nx^2."""
        return self.nnz / max(self.nx * self.nx, 1)

    @property
    def sparse_pays(self) -> bool:
        """Whether a sparse LU is expected to beat a dense one for df/dx.

        True from ``SPARSE_MIN_STATES`` states on when the density is below
        ``SPARSE_DENSITY``; below that size LAPACK's dense LU is faster than
        SuperLU whatever the pattern.
        """
        return self.has_jacobian and self.nx >= SPARSE_MIN_STATES \
            and self.jac_density < SPARSE_DENSITY

    def refresh_parameters(self, reseed: bool = False) -> None:
        """Re-read the event-dependent parameters of the subsystems (after an event).

        A system of blocks only has none; subsystems with algebraic equations
        (a network plant) change their numeric parameters at events.
        ``reseed``: also restart the algebraic iteration from the operating
        point's solution (so that a run does not depend on earlier runs).
        """
        if self.algebraic is not None:
            self.algebraic.refresh()
            if reseed:
                self.algebraic.seed(self.algebraic.z_start)

    def reset_counters(self) -> None:
        """Zero ``n_rhs``, ``n_out`` and ``n_jac``."""
        self.n_rhs = self.n_out = self.n_jac = 0

    def index(self, label: str, kind: str = "state") -> int:
        """Index of a ``"state"``, ``"input"`` or ``"output"`` label."""
        labels = {"state": self.state_labels, "input": self.input_labels,
                  "output": self.output_labels}[kind]
        return labels.index(label)


def _vec(a: Any) -> np.ndarray:
    v = np.ascontiguousarray(a, dtype=np.float64)
    return v if v.flags.writeable else v.copy()      # compiled kernels take writable arrays


def _csc_coords(p: sps.csc_matrix) -> tuple[np.ndarray, np.ndarray]:
    cols = np.repeat(np.arange(p.shape[1]), np.diff(p.indptr))
    return p.indices.astype(np.intp), cols


# --------------------------------------------------------------------------- substitution
@dataclass
class _Layout:
    """Offsets of each subsystem's states, inputs and outputs in the global vectors.

    ``pmaps[b]``: block ``b``'s parameter symbols -> the global parameter symbols
    (``<block>.<param>``); ``theta``: the global parameter registers in order, each
    ``(block index, Param, component)`` with component ``""``, ``"re"`` or ``"im"``;
    ``baked``: the blocks whose parameters are substituted (their equations cannot be
    traced on symbols).
    """

    blocks: list[Any]
    traces: list[Any]
    x_off: list[int]
    u_off: list[int]
    in_names: list[str]
    out_names: list[str]
    owner_out: list[tuple[int, int]]
    algebraic: list[int] = field(default_factory=list)
    pmaps: list[dict[sp.Basic, sp.Basic]] = field(default_factory=list)
    theta: list[tuple[int, Any, str]] = field(default_factory=list)
    theta_syms: list[sp.Symbol] = field(default_factory=list)
    baked: list[str] = field(default_factory=list)

    def trace(self, b: int) -> Any:
        """Subsystem ``b``'s trace, built now if it was deferred (:func:`_deferred`)."""
        if self.traces[b] is None:
            sub = self.blocks[b]
            tr = _checked(sub, _trace_of(sub))
            if not hasattr(tr, "h"):
                raise TypeError(f"compile_system: subsystem {sub.name!r} lists the inputs of "
                                "a DAE form but its algebraic_trace() has no residuals")
            self.traces[b] = tr
        return self.traces[b]


def _deferred(sub: Any) -> bool:
    """Whether a DAE subsystem's trace can wait: it lists what the trace is built from
    (``algebraic_trace_inputs()``, the cache key) and gives its run-time callables without
    it (``algebraic_runtime()``), and has an operating point (``x0``, ``u0``)."""
    return (not isinstance(sub, Block) and hasattr(sub, "algebraic_trace")
            and hasattr(sub, "algebraic_trace_inputs") and hasattr(sub, "algebraic_runtime")
            and hasattr(sub, "x0") and hasattr(sub, "u0"))


def _checked(sub: Any, tr: Any) -> Any:
    if (len(tr.x), len(tr.u), len(tr.g)) != (sub.nstates, sub.ninputs, sub.noutputs):
        raise ValueError(f"compile_system: the trace of subsystem {sub.name!r} does not "
                         "match its python-control signals")
    return tr


def _trace_of(sub: Any) -> Any:
    """A subsystem's trace: a Block's, or the DAE form of a subsystem that has one."""
    if isinstance(sub, Block):
        return sub.trace
    make = getattr(sub, "algebraic_trace", None)
    if make is None:
        raise TypeError(
            f"compile_system: subsystem {sub.name!r} is a {type(sub).__name__}, not a "
            "blocks.core.Block and without an algebraic_trace(); only traced subsystems can "
            "be fused (a linear system can be built with blocks.signals.linear_block)")
    return make()


def _symbolic_trace(sub: Block) -> Any:
    """A block's trace with its parameters kept as symbols, or None if its equations
    need numeric parameter values (they branch on them) or the trace does not match."""
    try:
        return _checked(sub, sub.spec.trace(None))
    except Exception:  # noqa: BLE001 - any failure means: keep this block's values baked
        return None


def _register_parameters(lay: _Layout, b: int, sub: Block, tr: Any) -> None:
    """Global symbols ``<block>.<param>`` (``_re``/``_im`` for complex ones) for block ``b``."""
    pmap: dict[sp.Basic, sp.Basic] = {}
    for prm in sub.spec.params:
        local = tr.p[prm.name]
        parts = ((local.d, "re"), (local.q, "im")) if prm.kind == "complex" else ((local, ""),)
        for s, comp in parts:
            g = sp.Symbol(f"{sub.name}.{prm.name}" + (f"_{comp}" if comp else ""), real=True)
            pmap[s] = g
            lay.theta.append((b, prm, comp))
            lay.theta_syms.append(g)
    lay.pmaps[b] = pmap


def _layout(sys: ct.InterconnectedSystem) -> _Layout:
    if not isinstance(sys, ct.InterconnectedSystem):
        raise TypeError(f"compile_system: expected a control.InterconnectedSystem, got "
                        f"{type(sys).__name__} {getattr(sys, 'name', '')!r}")
    lay = _Layout([], [], [], [], [], [], [])
    nx = nu = 0
    for b, sub in enumerate(sys.syslist):
        lay.pmaps.append({})
        # a DAE subsystem's trace costs sympy work: deferred until it is compiled
        if isinstance(sub, Block):
            # parameters as run-time registers: the trace on symbols (structure only)
            tr = _symbolic_trace(sub)
            if tr is None:
                tr = _checked(sub, sub.trace)
                lay.baked.append(sub.name)
            else:
                _register_parameters(lay, b, sub, tr)
        else:
            tr = None if _deferred(sub) else _checked(sub, _trace_of(sub))
        if tr is None or hasattr(tr, "h"):
            lay.algebraic.append(b)
        lay.blocks.append(sub)
        lay.traces.append(tr)
        lay.x_off.append(nx)
        lay.u_off.append(nu)
        lay.in_names += [f"{sub.name}.{s}" for s in sub.input_labels]
        lay.out_names += [f"{sub.name}.{s}" for s in sub.output_labels]
        lay.owner_out += [(b, k) for k in range(sub.noutputs)]
        nx, nu = nx + sub.nstates, nu + sub.ninputs
    if nx != sys.nstates:
        raise ValueError("compile_system: subsystem states do not add up to the system's")
    return lay


def _weight(c: float) -> sp.Expr:
    return sp.Integer(int(c)) if float(c).is_integer() else sp.Float(float(c))


def _linear(terms: Iterable[tuple[float, sp.Expr]]) -> sp.Expr:
    parts = [e if c == 1 else _weight(c) * e for c, e in terms if c != 0]
    return sp.Add(*parts) if parts else sp.Integer(0)


def _replace(e: sp.Basic, mapping: dict[sp.Basic, sp.Basic], memo: dict[sp.Basic, sp.Basic]
             ) -> sp.Basic:
    """``e.xreplace(mapping)`` memoised on the shared expression graph."""
    try:
        return memo[e]
    except KeyError:
        pass
    if e in mapping:
        r = mapping[e]
    elif not e.args:
        r = e
    else:
        args = [_replace(a, mapping, memo) for a in e.args]
        if not any(n is not o for n, o in zip(args, e.args, strict=True)):
            r = e
        elif isinstance(e, (sp.Piecewise, ExprCondPair)):
            # as it stands: sympy's constructors fold a Piecewise met in a condition
            # (``piecewise_fold``, a walk of the expanded tree), seconds for a limiter
            # chain; the programs evaluate the nested form as well
            r = sp.Basic.__new__(type(e), *args)
        else:
            r = e.func(*args)
    memo[e] = r
    return r


def _symbols_in(*exprs: sp.Basic) -> set[sp.Basic]:
    """Free symbols of expressions, visiting each shared subexpression once.

    ``Basic.free_symbols`` walks the expanded tree, which for the substituted
    interconnection is exponentially larger than its graph.
    """
    seen: set[int] = set()
    found: set[sp.Basic] = set()
    stack = list(exprs)
    while stack:
        e = stack.pop()
        if id(e) in seen:
            continue
        seen.add(id(e))
        if e.is_Symbol:
            found.add(e)
        else:
            stack.extend(e.args)
    return found


class _Resolver:
    """Depth-first resolution of internal signals in feedthrough order."""

    def __init__(self, sys: ct.InterconnectedSystem, lay: _Layout,
                 X: Sequence[sp.Symbol], U: Sequence[sp.Symbol],
                 extra: Sequence[dict[sp.Basic, sp.Basic]] = ()):
        self.sys, self.lay, self.U = sys, lay, U
        # per block: symbol -> global expression (states now, inputs as they resolve),
        # and the memo of the replacement (valid because entries never change)
        self.maps: list[dict[sp.Basic, sp.Basic]] = []
        self.memos: list[dict[sp.Basic, sp.Basic]] = []
        extra = list(extra) or [{} for _ in lay.blocks]
        for b in range(len(lay.blocks)):
            tr = lay.trace(b)
            off = lay.x_off[b]
            self.maps.append({s: X[off + k] for k, s in enumerate(tr.x)} | extra[b]
                             | lay.pmaps[b])
            self.memos.append({})
        self.inp: dict[int, sp.Expr] = {}
        self.out: dict[int, sp.Expr] = {}
        self._open: set[tuple[str, int]] = set()
        self._path: list[tuple[str, int]] = []

    def _enter(self, key: tuple[str, int]) -> None:
        if key in self._open:
            names = [self._name(k) for k in self._path[self._path.index(key):]]
            raise AlgebraicLoopError(
                f"compile_system: algebraic loop in {self.sys.name!r} through direct "
                f"feedthrough: {' -> '.join(names + [self._name(key)])} (a signal depends "
                "on itself without a state in between; break the loop with a state or solve "
                "it inside one block)")
        self._open.add(key)
        self._path.append(key)

    def _leave(self, key: tuple[str, int]) -> None:
        self._open.discard(key)
        self._path.pop()

    def _name(self, key: tuple[str, int]) -> str:
        kind, i = key
        return self.lay.in_names[i] if kind == "in" else self.lay.out_names[i]

    def input(self, i: int) -> sp.Expr:
        """Expression of global subsystem input ``i``."""
        if i not in self.inp:
            key = ("in", i)
            self._enter(key)
            row_c, row_b = self.sys.connect_map[i], self.sys.input_map[i]
            terms = [(row_c[j], self.output(j)) for j in np.flatnonzero(row_c)]
            terms += [(row_b[k], self.U[k]) for k in np.flatnonzero(row_b)]
            self.inp[i] = _linear(terms)
            self._leave(key)
        return self.inp[i]

    def _bind_inputs(self, b: int, used: Iterable[sp.Basic]) -> dict[sp.Basic, sp.Basic]:
        mapping = self.maps[b]
        for k, s in enumerate(self.lay.trace(b).u):
            if s in used and s not in mapping:
                mapping[s] = self.input(self.lay.u_off[b] + k)
        return mapping

    def output(self, j: int) -> sp.Expr:
        """Expression of global subsystem output ``j``."""
        if j not in self.out:
            key = ("out", j)
            self._enter(key)
            b, k = self.lay.owner_out[j]
            g = self.lay.trace(b).g[k]
            g = sp.sympify(g)
            mapping = self._bind_inputs(b, _symbols_in(g))
            self.out[j] = _replace(g, mapping, self.memos[b])
            self._leave(key)
        return self.out[j]

    def dynamics(self, b: int, which: str = "f") -> list[sp.Expr]:
        """Right-hand side (or, ``which="h"``, residuals) of block ``b`` in global symbols."""
        fs = [sp.sympify(f) for f in getattr(self.lay.trace(b), which)]
        used = _symbols_in(*fs)
        mapping = self._bind_inputs(b, used)
        return [_replace(f, mapping, self.memos[b]) for f in fs]

    def system_output(self, r: int) -> sp.Expr:
        """Expression of external output ``r`` (output_map over outputs and inputs)."""
        row = self.sys.output_map[r]
        n_out = len(self.lay.out_names)
        return _linear((row[j], self.output(j) if j < n_out else self.input(j - n_out))
                       for j in np.flatnonzero(row))


# --------------------------------------------------------------------------- differentiation
def _needed(assign: Sequence[tuple[sp.Symbol, sp.Expr]], outputs: Iterable[sp.Expr]
            ) -> list[tuple[sp.Symbol, sp.Expr]]:
    """The assignments ``outputs`` depend on, in program order."""
    defined = {s for s, _ in assign}
    need: set[sp.Basic] = set()
    for e in outputs:
        need |= e.free_symbols & defined
    keep = []
    for s, e in reversed(assign):
        if s in need:
            keep.append((s, e))
            need |= e.free_symbols & defined
    keep.reverse()
    return keep


def _is_condition(e: sp.Basic) -> bool:
    return isinstance(e, sp.logic.boolalg.Boolean) and not isinstance(e, sp.Expr)


def _forward_derivatives(assign: Sequence[tuple[sp.Symbol, sp.Expr]],
                         variables: Sequence[sp.Symbol], outputs: Sequence[sp.Expr],
                         names: Iterator[sp.Symbol]
                         ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[dict[int, sp.Expr]]]:
    """Forward-mode derivatives of a straight-line program.

    Returns the derivative assignments (to follow ``assign``) and, for each
    output, its sparse gradient row ``{variable index: expression}``.
    Conditions (relational assignments) carry no derivative: the derivative
    of a ``Piecewise`` is the ``Piecewise`` of the derivatives.
    """
    grad: dict[sp.Basic, dict[int, sp.Expr]] = {v: {m: sp.Integer(1)}
                                                for m, v in enumerate(variables)}
    extra: list[tuple[sp.Symbol, sp.Expr]] = []

    def named(e: sp.Expr) -> sp.Expr:
        if e.is_Atom or (e.is_Mul and len(e.args) == 2 and e.args[0].is_Number
                         and e.args[1].is_Atom):
            return e
        s = next(names)
        extra.append((s, e))
        return s

    def row(e: sp.Expr) -> dict[int, sp.Expr]:
        acc: dict[int, list[sp.Expr]] = {}
        for a in sorted(e.free_symbols, key=str):
            ga = grad.get(a)
            if not ga:
                continue
            pa = e.diff(a)
            if pa == 0:
                continue
            pa = named(pa)
            for m, dam in ga.items():
                acc.setdefault(m, []).append(pa if dam == 1 else pa * dam)
        out = {m: sp.Add(*terms) for m, terms in sorted(acc.items())}
        return {m: d for m, d in out.items() if d != 0}

    for s, e in assign:
        if _is_condition(e):
            continue
        grad[s] = {m: named(d) for m, d in row(e).items()}
    return extra, [row(e) for e in outputs]


def _pattern(rows: Sequence[dict[int, sp.Expr]], ncols: int
             ) -> tuple[sps.csc_matrix, list[sp.Expr]]:
    """CSC pattern of sparse rows and the entry expressions in CSC order."""
    entries = sorted((m, i, e) for i, r in enumerate(rows) for m, e in r.items())
    counts = np.zeros(ncols + 1, dtype=np.int32)
    for m, _, _ in entries:
        counts[m + 1] += 1
    indptr = np.cumsum(counts, dtype=np.int32)
    indices = np.array([i for _, i, _ in entries], dtype=np.int32)
    pat = sps.csc_matrix((np.ones(len(entries)), indices, indptr), shape=(len(rows), ncols))
    return pat, [e for _, _, e in entries]


def _total_pattern(base: sps.csc_matrix, fz: sps.csc_matrix, hz: sps.csc_matrix,
                   h: sps.csc_matrix) -> sps.csc_matrix:
    """Pattern of the total derivative :math:`F - F_z H_z^{-1} H` (ones, CSC, sorted).

    :math:`H_z^{-1}` couples the unknowns of each connected component of the graph of
    :math:`H_z` (the inverse of an irreducible block is structurally full), so the term
    through z fills the rows of :math:`F_z` and the columns of :math:`H` of one component.
    """
    nz = hz.shape[0]
    ncomp, labels = csgraph.connected_components(hz + hz.T, directed=False)
    E = sps.csc_matrix((np.ones(nz), (np.arange(nz), labels)), shape=(nz, ncomp))
    total = sps.csc_matrix(((base + (fz @ E) @ (E.T @ h)) != 0).astype(float))
    total.sort_indices()
    return total


# --------------------------------------------------------------------------- tape backend
#: Opcodes of the tape interpreter (:func:`etadesign.fast.kernels.tape_vm`), in their numeric
#: order (roughly by frequency: the interpreter dispatches on a balanced if-tree).
OPS = ("mul", "add", "fma", "sub", "div", "neg", "sqrt", "select", "sin", "cos", "le", "lt",
       "pow", "exp", "log", "atan2", "abs", "tan", "eq", "ne", "and", "or", "not", "sign",
       "asin", "acos", "atan", "sinh", "cosh", "tanh", "floor", "ceil", "min", "max")
#: A tape: HEADER words (registers, outputs, instructions), the output registers, nx and
#: nu, then the instructions, WIDTH words each (op, d, a, b, c).
HEADER = 3
WIDTH = 5
_OP = {name: k for k, name in enumerate(OPS)}
_UNARY = {sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.exp: "exp", sp.log: "log",
          sp.Abs: "abs", sp.sign: "sign", sp.asin: "asin", sp.acos: "acos", sp.atan: "atan",
          sp.sinh: "sinh", sp.cosh: "cosh", sp.tanh: "tanh", sp.floor: "floor",
          sp.ceiling: "ceil"}
_REL = {sp.StrictLessThan: ("lt", False), sp.LessThan: ("le", False),
        sp.StrictGreaterThan: ("lt", True), sp.GreaterThan: ("le", True),
        sp.Equality: ("eq", False), sp.Unequality: ("ne", False)}

class _TapeBuilder:
    """Encode expressions over the program's assignments as an instruction tape.

    Registers: the states, the inputs, the constants, then one temporary per
    distinct operation.  The constants open with the parameter section: one
    register per run-time parameter ``TH`` (value ``theta``), so that a copy of
    the constants with other values there is the same program at other
    parameters.  Expressions are encoded lazily from the outputs, so
    assignments the outputs do not use produce no instructions.
    """

    def __init__(self, X: Sequence[sp.Symbol], U: Sequence[sp.Symbol],
                 defs: dict[sp.Basic, sp.Expr], TH: Sequence[sp.Symbol] = (),
                 theta: Sequence[float] = ()):
        self.nx, self.nu = len(X), len(U)
        self.defs = defs
        self.fixed: dict[sp.Basic, tuple[str, int]] = {}
        for i, s in enumerate(X):
            self.fixed[s] = ("x", i)
        for i, s in enumerate(U):
            self.fixed[s] = ("x", self.nx + i)
        for i, s in enumerate(TH):
            self.fixed[s] = ("c", i)
        self.consts: dict[float, int] = {}
        self.const_vals: list[float] = [float(v) for v in theta]
        self.memo: dict[sp.Basic, tuple[str, int]] = {}
        self.instr: list[tuple[int, tuple[str, int], tuple, tuple, tuple]] = []
        self.ntemp = 0

    # -- registers ------------------------------------------------------------
    def const(self, v: float) -> tuple[str, int]:
        key = v if not math.isnan(v) else "nan"
        if key not in self.consts:
            self.consts[key] = len(self.const_vals)
            self.const_vals.append(v)
        return ("c", self.consts[key])

    def emit(self, op: str, a: tuple, b: tuple | None = None, c: tuple | None = None
             ) -> tuple[str, int]:
        d = ("t", self.ntemp)
        self.ntemp += 1
        self.instr.append((_OP[op], d, a, b or ("x", 0), c or ("x", 0)))
        return d

    # -- expressions ------------------------------------------------------------
    def reg(self, e: sp.Basic) -> tuple[str, int]:
        if e in self.fixed:
            return self.fixed[e]
        if e in self.memo:
            return self.memo[e]
        if e in self.defs:
            r = self.reg(self.defs[e])
        else:
            r = self._encode(e)
        self.memo[e] = r
        return r

    def _encode(self, e: sp.Basic) -> tuple[str, int]:
        if e is sp.true or e is sp.false:
            return self.const(1.0 if e is sp.true else 0.0)
        if e.is_Number or e.is_NumberSymbol:
            return self.const(_number(e))
        if e.is_Symbol:
            raise ValueError(f"compile_system: unbound symbol {e} in the generated program")
        if e.is_Add:
            return self._add(e)
        if e.is_Mul:
            return self._mul(e)
        if e.is_Pow:
            return self._pow(e.base, e.exp)
        if isinstance(e, sp.Piecewise):
            if e.args[-1].cond != sp.true:
                raise ValueError(f"compile_system: Piecewise without a default branch: {e}")
            acc = self.reg(e.args[-1].expr)
            for pe, pc in reversed(e.args[:-1]):
                acc = self.emit("select", self.reg(pc), self.reg(pe), acc)
            return acc
        if isinstance(e, sp.ITE):
            return self.emit("select", *(self.reg(a) for a in e.args))
        if type(e) in _REL:
            op, swap = _REL[type(e)]
            a, b = self.reg(e.lhs), self.reg(e.rhs)
            return self.emit(op, b, a) if swap else self.emit(op, a, b)
        if isinstance(e, (sp.And, sp.Or)):
            op = "and" if isinstance(e, sp.And) else "or"
            acc = self.reg(e.args[0])
            for a in e.args[1:]:
                acc = self.emit(op, acc, self.reg(a))
            return acc
        if isinstance(e, sp.Not):
            return self.emit("not", self.reg(e.args[0]))
        if isinstance(e, (sp.Min, sp.Max)):
            op = "min" if isinstance(e, sp.Min) else "max"
            acc = self.reg(e.args[0])
            for a in e.args[1:]:
                acc = self.emit(op, acc, self.reg(a))
            return acc
        if e.func == sp.atan2:
            return self.emit("atan2", self.reg(e.args[0]), self.reg(e.args[1]))
        if e.func in _UNARY and len(e.args) == 1:
            return self.emit(_UNARY[e.func], self.reg(e.args[0]))
        if isinstance(e, sp.Heaviside):
            h0 = e.args[1] if len(e.args) > 1 else sp.Rational(1, 2)
            return self._encode(sp.Piecewise((0, e.args[0] < 0), (h0, sp.Eq(e.args[0], 0)),
                                             (1, True)))
        raise ValueError(f"compile_system: the numba tape cannot encode {type(e).__name__} "
                         f"({e}); use backend='numpy' or 'numba-source'")

    def _add(self, e: sp.Add) -> tuple[str, int]:
        pos, neg = [], []
        for t in e.args:
            c, rest = t.as_coeff_Mul()
            (neg if c.is_Number and c < 0 else pos).append(t)
        if not pos:
            return self.emit("neg", self._add_terms([-t for t in neg], []))
        return self._add_terms(pos, neg)

    def _add_terms(self, pos: list[sp.Expr], neg: list[sp.Expr]) -> tuple[str, int]:
        acc = self.reg(pos[0])
        for t in pos[1:]:
            if t.is_Mul:
                a, b = self._mul_split(t)
                acc = self.emit("fma", a, b, acc)
            else:
                acc = self.emit("add", acc, self.reg(t))
        for t in neg:
            acc = self.emit("sub", acc, self.reg(-t))
        return acc

    def _mul_split(self, e: sp.Mul) -> tuple[tuple, tuple]:
        """Registers (p, q) with p * q = e (q the last factor)."""
        *first, last = e.args
        return self.reg(sp.Mul(*first)), self.reg(last)

    def _mul(self, e: sp.Mul) -> tuple[str, int]:
        c, rest = e.as_coeff_Mul()
        if c.is_Number and c < 0:
            return self.emit("neg", self.reg(-e))
        num, den = [], []
        for f in e.args:
            if f.is_Pow and f.exp.is_Number and f.exp < 0:
                den.append(sp.Pow(f.base, -f.exp))
            else:
                num.append(f)
        if den:
            d = self._product([self.reg(f) for f in den])
            n = self._product([self.reg(f) for f in num]) if num else self.const(1.0)
            return self.emit("div", n, d)
        return self._product([self.reg(f) for f in num])

    def _product(self, regs: list[tuple]) -> tuple[str, int]:
        acc = regs[0]
        for r in regs[1:]:
            acc = self.emit("mul", acc, r)
        return acc

    def _pow(self, base: sp.Expr, ex: sp.Expr) -> tuple[str, int]:
        if ex.is_Integer:
            n = int(ex)
            if n == 0:
                return self.const(1.0)
            if n < 0:
                return self.emit("div", self.const(1.0), self.reg(sp.Pow(base, -n)))
            return self._ipow(self.reg(base), n)
        if ex == sp.Rational(1, 2):
            return self.emit("sqrt", self.reg(base))
        if ex == sp.Rational(-1, 2):
            return self.emit("div", self.const(1.0), self.reg(sp.sqrt(base)))
        return self.emit("pow", self.reg(base), self.reg(ex))

    def _ipow(self, b: tuple, n: int) -> tuple[str, int]:
        result = None
        sq = b
        while n:
            if n & 1:
                result = sq if result is None else self.emit("mul", result, sq)
            n >>= 1
            if n:
                sq = self.emit("mul", sq, sq)
        return result

    # -- assembly ---------------------------------------------------------------
    def tape(self, outputs: Sequence[sp.Expr]) -> tuple[np.ndarray, np.ndarray]:
        """The code and constant arrays computing ``outputs``."""
        self.memo, self.instr, self.ntemp = {}, [], 0
        outs = [self.reg(sp.sympify(e)) for e in outputs]
        nc = len(self.const_vals)
        base = {"x": 0, "c": self.nx + self.nu, "t": self.nx + self.nu + nc}
        nreg = self.nx + self.nu + nc + self.ntemp

        def idx(r: tuple[str, int]) -> int:
            return base[r[0]] + r[1]

        head = [nreg, len(outs), len(self.instr)] + [idx(r) for r in outs] + [self.nx, self.nu]
        body = [v for op, d, a, b, c in self.instr for v in (op, idx(d), idx(a), idx(b), idx(c))]
        return (np.array(head + body, dtype=np.int32),
                np.array(self.const_vals, dtype=np.float64))


def _number(e: sp.Basic) -> float:
    if e is sp.zoo or e is sp.nan:
        return math.nan
    return float(e)


def _tape_kernel(code: np.ndarray, consts: np.ndarray) -> Kernel:
    from etadesign.fast.kernels import tape_vm

    def run(x: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
        tape_vm(code, consts, x, u, out)

    return run


# --------------------------------------------------------------------------- printed source
class _Printer(PythonCodePrinter):
    """Scalar Python printer: ``math`` functions, floats printed exactly."""

    def __init__(self, theta: Sequence[sp.Symbol] = ()) -> None:
        super().__init__({"fully_qualified_modules": True, "standard": "python3"})
        # run-time parameters read from the kernel's global tuple ``theta``
        self._theta = {s: f"theta[{i}]" for i, s in enumerate(theta)}

    def _print_Symbol(self, expr: sp.Symbol) -> str:
        if expr in self._theta:
            return self._theta[expr]
        return super()._print_Symbol(expr)

    def _print_Float(self, expr: sp.Float) -> str:
        v = float(expr)
        if math.isfinite(v):
            return repr(v)
        return "math.nan" if math.isnan(v) else ("math.inf" if v > 0 else "(-math.inf)")

    def _print_Piecewise(self, expr: sp.Piecewise) -> str:
        if expr.args[-1].cond != sp.true:
            raise ValueError(f"compile_system: Piecewise without a default branch: {expr}")
        return super()._print_Piecewise(expr)


def _source(fname: str, assign: Sequence[tuple[sp.Symbol, sp.Expr]],
            outputs: Sequence[sp.Expr], X: Sequence[sp.Symbol], U: Sequence[sp.Symbol],
            TH: Sequence[sp.Symbol] = ()) -> str:
    printer = _Printer(TH)
    used: set[sp.Basic] = set()
    for _, e in assign:
        used |= e.free_symbols
    for e in outputs:
        used |= sp.sympify(e).free_symbols
    lines = [f"def {fname}(x, u, out):"]
    lines += [f"    {v} = x[{i}]" for i, v in enumerate(X) if v in used]
    lines += [f"    {v} = u[{i}]" for i, v in enumerate(U) if v in used]
    lines += [f"    {s} = {printer.doprint(e)}" for s, e in assign]
    lines += [f"    out[{i}] = {printer.doprint(e)}" for i, e in enumerate(outputs)]
    if len(lines) == 1:
        lines.append("    pass")
    return "\n".join(lines) + "\n"


def _exec_function(src: str, fname: str, math_ns: Any, theta: Sequence[float] = ()
                   ) -> Callable[..., None]:
    ns: dict[str, Any] = {"math": math_ns, "theta": tuple(float(v) for v in theta)}
    exec(compile(src, f"<fused {fname}>", "exec"), ns)  # noqa: S102 - generated code
    return ns[fname]


#: numpy stand-ins for the ``math`` functions of the printed code (IEEE results)
_IEEE_MATH = SimpleNamespace(
    sqrt=np.sqrt, sin=np.sin, cos=np.cos, tan=np.tan, exp=np.exp, log=np.log,
    atan2=np.arctan2, asin=np.arcsin, acos=np.arccos, atan=np.arctan, sinh=np.sinh,
    cosh=np.cosh, tanh=np.tanh, floor=np.floor, ceil=np.ceil, copysign=np.copysign,
    fabs=np.fabs, pi=math.pi, e=math.e, inf=math.inf, nan=math.nan)


def _python_kernel(src: str, fname: str, theta: Sequence[float] = ()) -> Kernel:
    """Plain-Python kernel, re-evaluated with IEEE numpy scalars where Python raises.

    The fast path runs on Python floats (``tolist``), about three times faster
    than numpy scalars; Python raises on a division by zero, an overflow or
    ``sqrt`` of a negative number and returns a complex number for a fractional
    power of a negative one, where IEEE arithmetic gives inf or nan.
    """
    fast = _exec_function(src, fname, math, theta)
    ieee = _exec_function(src, fname, _IEEE_MATH, theta)

    def run(x: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
        try:
            fast(x.tolist(), u.tolist(), out)
        except (ZeroDivisionError, ValueError, OverflowError, TypeError):
            with np.errstate(all="ignore"):
                ieee(x, u, out)

    return run


def _numba_source_kernel(src: str, fname: str, theta: Sequence[float] = ()) -> Kernel:
    numba = _import_numba()
    fn = _exec_function(src, fname, math, theta)     # numba freezes the tuple: one per theta
    sig = "void(float64[::1], float64[::1], float64[::1])"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=numba.NumbaWarning)
        return numba.njit(sig, cache=False, error_model="numpy")(fn)


def _resolve_backend(backend: str) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"compile_system: backend {backend!r} is not one of {list(BACKENDS)}")
    if backend == "auto":
        return "numba" if numba_available() else "numpy"
    if backend.startswith("numba") and not numba_available():
        raise ImportError(f"compile_system: backend={backend!r} needs numba (pip install "
                          "numba); backend='auto' falls back to plain Python")
    return backend


# --------------------------------------------------------------------------- entry point
def compile_system(sys: ct.InterconnectedSystem, *, backend: str = "auto",
                   jacobian: bool = True, cache: bool | None = None) -> FusedSystem:
    """Fuse an interconnection of blocks into one compiled right-hand side.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        Interconnection whose subsystems are all :class:`blocks.core.Block`
        (e.g. ``ClosedLoop.sys``), or a DAE subsystem with an
        ``algebraic_trace()``.  Block parameters become run-time registers
        (module docstring, "Run-time parameters") holding the blocks' present
        values; :meth:`FusedSystem.with_params` changes them.
    backend : {"auto", "numba", "numba-source", "numpy"}
        See the module docstring.  ``"auto"``: ``"numba"`` when numba is
        importable, else ``"numpy"``.
    jacobian : bool
        Also generate df/dx and df/du.
    cache : bool or None
        Look the model up in the on-disk cache, and store it there after
        compiling (:mod:`etadesign.fast.cache`; the ``"numba"`` backend only:
        the other backends' programs are code, not data).  None (default):
        on unless ``ETADESIGN_CACHE=0``.  A loaded model evaluates exactly as
        the compilation that stored it.

    Returns
    -------
    FusedSystem

    Raises
    ------
    TypeError
        If ``sys`` is not an interconnection or a subsystem is not a Block
        (the message names it), or ``cache`` is not a bool or None.
    AlgebraicLoopError
        If a loop of direct feedthrough connects the subsystems (the
        message lists its signals).
    ImportError
        If a numba backend is requested and numba is not installed.
    """
    t_start = time.perf_counter()
    if cache is not None and not isinstance(cache, bool):
        raise TypeError(f"compile_system: parameter 'cache' = {cache!r}; accepted: True, False "
                        "or None (on unless ETADESIGN_CACHE=0)")
    from etadesign.fast import cache as disk

    backend = _resolve_backend(backend)
    stats = CompileStats(backend=backend)
    lay = _layout(sys)
    sym = _Symbols(sys, lay)
    use_cache = backend == "numba" and (disk.cache_enabled() if cache is None else cache)
    parts: _Parts | None = None
    if use_cache:
        t0 = time.perf_counter()
        stats.key = _model_key(sys, lay, backend, jacobian)
        stats.t_key = time.perf_counter() - t0
        t0 = time.perf_counter()
        parts = _load_parts(stats.key, sym, jacobian, stats)
        stats.t_load = time.perf_counter() - t0
        stats.cache = "hit" if parts is not None else "miss"
    if parts is None:
        parts = _compile_parts(sys, lay, sym, backend, jacobian, stats)
        if use_cache and not _store_parts(stats.key, parts, sym, jacobian, stats):
            stats.cache = "unwritable"

    def symbolic() -> tuple[list, list, list]:
        return _substitute(sys, lay, sym)

    printed: list[dict[str, str]] = []

    def sources() -> dict[str, str]:
        if not printed:
            if parts.programs is None:       # loaded: print a fresh compilation's programs
                printed.append(compile_system(sys, backend=backend, jacobian=jacobian,
                                              cache=False).sources)
            else:
                printed.append({k: _source(f"fused_{k}", a, o, sym.X, sym.W, sym.TH)
                                for k, (a, o) in parts.programs.items()})
        return printed[0]

    labels = (list(sys.state_labels), list(sys.input_labels), list(sys.output_labels))
    nx, nu = sys.nstates, sys.ninputs

    def build(values: dict[str, Any], warm: bool) -> FusedSystem:
        """4. backend: the kernels of the shared programs at parameter values ``values``."""
        t0 = time.perf_counter()
        theta = sym.space.vector(values)
        tapes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        if backend == "numba":
            tapes = {k: (code, _with_section(consts, theta))
                     for k, (code, consts) in parts.tapes.items()}
            kernels = {k: _tape_kernel(*t) for k, t in tapes.items()}
        else:
            make = _python_kernel if backend == "numpy" else _numba_source_kernel
            kernels = {k: make(src, f"fused_{k}", theta) for k, src in sources().items()}
        algebraic = None
        nz = len(sym.Z)
        pat_p = parts.pat_p
        if nz and pat_p is not None:     # total df/dp: F_p + F_z dz/dp
            pat_p = _total_pattern(parts.pat_p, parts.alg_pats["fz"], parts.alg_pats["hz"],
                                   parts.alg_pats["hp"])
        if nz:
            from etadesign.fast.algebraic import AlgebraicPart

            algebraic = AlgebraicPart(
                nu, nz, sym.p_sources, kernels["alg"], kernels["alg_z"],
                parts.alg_pats["hz"],
                tapes=(*tapes["alg"], *tapes["alg_z"]) if tapes else None)
            stats.alg_lu = algebraic.lu_kind
            algebraic.seed(sym.z_seed())
            algebraic.patterns = parts.alg_pats
            kernels = _algebraic_kernels(kernels, algebraic, nx, nu, nz, parts.alg_pats,
                                         parts.pat_x, parts.pat_u, parts.pat_p, pat_p)
        if backend == "numba" and warm:
            _warm(tapes, algebraic, nx)
        if warm:
            stats.t_backend = time.perf_counter() - t0
            stats.t_total = time.perf_counter() - t_start
        return FusedSystem(
            state_labels=list(labels[0]), input_labels=list(labels[1]),
            output_labels=list(labels[2]), x_symbols=sym.X, u_symbols=sym.U,
            backend=backend, stats=stats, _rhs=kernels["rhs"], _out=kernels["out"],
            _jac=kernels.get("jac"), _sources=sources, jac_pattern_x=parts.pat_x,
            jac_pattern_u=parts.pat_u, tapes=tapes, z_symbols=sym.Z, p_symbols=sym.P,
            algebraic=algebraic, _exprs=parts.exprs, _symbolic=symbolic,
            param_symbols=sym.TH, param_names=list(sym.space.names), params=theta,
            param_values=dict(values), jac_pattern_p=pat_p, _jac_p=kernels.get("jac_p"),
            _space=sym.space, _build=build, _sig=kernels.get("sig"), n_signals=sym.n_sig)

    return build(dict(sym.space.initial), warm=True)


def _with_section(consts: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """A tape's constants with its parameter section (the first registers) set to ``theta``."""
    c = np.array(consts, dtype=np.float64, copy=True)
    c[:theta.size] = theta
    return c


@dataclass(frozen=True)
class ParameterInfo:
    """One run-time parameter of a compiled interconnection (``<block>.<param>``).

    Attributes
    ----------
    name : str
        ``"<block>.<param>"``, the key of :meth:`FusedSystem.with_params`.
    value : float or complex
        Its value in the interconnection's blocks.
    unit, range, description : str
        From the block's :class:`blocks.core.Param` (``range`` in interval notation).
    low, high : float
        Bounds of a real parameter (``-inf``/``inf`` when open-ended or complex).
    kind : {"real", "complex"}
    """

    name: str
    value: float | complex
    unit: str
    range: str
    low: float
    high: float
    kind: str
    description: str


def parameter_table(sys: ct.InterconnectedSystem) -> list[ParameterInfo]:
    """Every block parameter of an interconnection, in subsystem and declaration order.

    These are the names :meth:`FusedSystem.with_params` accepts (a block whose equations
    need numeric parameter values keeps them baked: :attr:`FusedSystem.baked_blocks`).
    """
    out = []
    for sub in sys.syslist:
        if not isinstance(sub, Block):
            continue
        for prm in sub.spec.params:
            out.append(ParameterInfo(
                name=f"{sub.name}.{prm.name}", value=sub.values[prm.name], unit=prm.unit,
                range=prm.range_text(), low=prm.low, high=prm.high, kind=prm.kind,
                description=prm.description))
    return out


def check_param_overrides(sys: ct.InterconnectedSystem, mapping: Any,
                          owner: str = "simulate") -> None:
    """Refuse unknown names and out-of-range values of ``mapping`` without compiling.

    The names are those of :func:`parameter_table`; each touched block's values are
    checked by its own spec (:meth:`blocks.core.BlockSpec.resolve`: ranges and the
    cross-parameter rules), as :meth:`FusedSystem.with_params` does after compiling.
    """
    from collections.abc import Mapping

    if not isinstance(mapping, Mapping):
        raise TypeError(f"{owner}: parameter 'params' = {mapping!r} is not a mapping of "
                        "'<block>.<param>' names to values")
    blocks = {sub.name: sub for sub in sys.syslist if isinstance(sub, Block)}
    touched: dict[str, dict[str, Any]] = {}
    unknown = []
    for key in mapping:
        blk, _, prm = str(key).partition(".")
        if blk not in blocks or prm not in {p.name for p in blocks[blk].spec.params}:
            unknown.append(str(key))
        else:
            touched.setdefault(blk, {})[prm] = mapping[key]
    if unknown:
        raise ValueError(f"{owner}: unknown parameter(s) {sorted(unknown)} in 'params'; "
                         f"accepted: {[i.name for i in parameter_table(sys)]}")
    for blk, changes in touched.items():
        try:
            blocks[blk].spec.resolve({**blocks[blk].values, **changes}, owner=blk)
        except (TypeError, ValueError) as err:
            raise type(err)(f"{owner}: {err}") from None


class _ParamSpace:
    """The run-time parameters of a compilation: names, registers and validation.

    Shared, read-only, by a compiled system and every copy :meth:`FusedSystem.with_params`
    makes of it.
    """

    def __init__(self, lay: _Layout) -> None:
        self.names = [str(g) for g in lay.theta_syms]
        self.entries: dict[str, tuple[str, Any, Any, list[int]]] = {}
        self.by_block: dict[str, list[str]] = {}
        for i, (b, prm, _comp) in enumerate(lay.theta):
            blk = lay.blocks[b]
            key = f"{blk.name}.{prm.name}"
            if key not in self.entries:
                self.entries[key] = (blk.name, blk.spec, prm, [])
                self.by_block.setdefault(blk.name, []).append(key)
            self.entries[key][3].append(i)
        self.baked = list(lay.baked)
        self.initial = {key: lay.blocks[b].values[prm.name]
                        for b, prm, _ in lay.theta
                        for key in [f"{lay.blocks[b].name}.{prm.name}"]}

    def vector(self, values: dict[str, Any]) -> np.ndarray:
        """The register values (``names`` order) of parameter-level ``values``."""
        theta = np.empty(len(self.names))
        for key, (_, _, prm, idx) in self.entries.items():
            v = values[key]
            if prm.kind == "complex":
                theta[idx[0]], theta[idx[1]] = complex(v).real, complex(v).imag
            else:
                theta[idx[0]] = float(v)
        return theta

    def update(self, current: dict[str, Any], mapping: Any) -> dict[str, Any]:
        """``current`` with ``mapping`` applied, every changed block validated by its spec."""
        from collections.abc import Mapping

        if not isinstance(mapping, Mapping):
            raise TypeError(f"with_params: parameter 'mapping' = {mapping!r} is not a mapping "
                            "of '<block>.<param>' names to values")
        unknown = sorted(str(k) for k in mapping if k not in self.entries)
        if unknown:
            baked = [k for k in unknown if str(k).split(".", 1)[0] in self.baked]
            note = (f" ({baked} belong to blocks whose parameters are baked: "
                    f"{self.baked})" if baked else "")
            raise ValueError(f"with_params: unknown parameter(s) {unknown}{note}; accepted: "
                             f"{sorted(self.entries)}")
        new = dict(current)
        touched: dict[str, dict[str, Any]] = {}
        for key, v in mapping.items():
            blk, _, prm, _ = self.entries[key]
            touched.setdefault(blk, {})[prm.name] = v
        for blk, changes in touched.items():
            spec = self.entries[self.by_block[blk][0]][1]
            values = {self.entries[k][2].name: current[k] for k in self.by_block[blk]}
            try:
                resolved = spec.resolve({**values, **changes}, owner=blk)
            except (TypeError, ValueError) as err:
                raise type(err)(f"with_params: {err}") from None
            for k in self.by_block[blk]:
                new[k] = resolved[self.entries[k][2].name]
        return new


class EquilibriumError(RuntimeError):
    """Newton's method found no equilibrium of the compiled model (the message says why)."""


class _Symbols:
    """Global symbols of an interconnection and the run-time data of its DAE subsystems.

    Built without the deferred traces: a DAE subsystem's parameter source and the start of
    its algebraic solve come from its run-time callables; the map from its trace's symbols
    to the global ones (``extra_maps``, needed only to compile) builds the trace.
    """

    def __init__(self, sys: ct.InterconnectedSystem, lay: _Layout) -> None:
        self.lay = lay
        self.X = [sp.Symbol(f"x_{i}", real=True) for i in range(sys.nstates)]
        self.U = [sp.Symbol(f"u_{k}", real=True) for k in range(sys.ninputs)]
        self.ny = sys.noutputs
        self.n_sig = int(sys.connect_map.shape[0])     # every subsystem input
        # algebraic unknowns, event parameters and the convergence flag of DAE subsystems
        self.Z: list[sp.Symbol] = []
        self.P: list[sp.Symbol] = []
        self.OK = sp.Symbol("alg_ok", real=True)
        self.p_sources: list[Callable[[], np.ndarray]] = []
        self._alg: list[tuple[int, list, list]] = []
        seeds = []
        for b in lay.algebraic:
            sub, tr = lay.blocks[b], lay.traces[b]
            if tr is None:
                p_values, z_values = sub.algebraic_runtime()
                z0 = np.asarray(z_values(sub.x0, sub.u0), dtype=float).ravel()
                n_z, n_p = z0.size, np.asarray(p_values()).size
            else:
                p_values = tr.p_values
                z0 = (np.asarray(tr.z_values(sub.x0, sub.u0), dtype=float).ravel()
                      if hasattr(sub, "x0") else np.zeros(len(tr.z)))
                n_z, n_p = len(tr.z), len(tr.p)
            zs = [sp.Symbol(f"z_{len(self.Z) + i}", real=True) for i in range(n_z)]
            ps = [sp.Symbol(f"p_{len(self.P) + i}", real=True) for i in range(n_p)]
            self.Z, self.P = self.Z + zs, self.P + ps
            self._alg.append((b, zs, ps))
            self.p_sources.append(p_values)
            seeds.append(z0)
        self._z_seed = np.concatenate(seeds) if seeds else np.zeros(0)
        self._maps: list[dict[sp.Basic, sp.Basic]] | None = None
        # run-time block parameters: a section of every tape's constants
        self.TH = list(lay.theta_syms)
        self.space = _ParamSpace(lay)
        # the programs' (extended) input vector
        self.W = self.U + self.Z + self.P + [self.OK] if self.Z else self.U

    @property
    def extra_maps(self) -> list[dict[sp.Basic, sp.Basic]]:
        """Per subsystem: its trace's algebraic symbols -> the global ones."""
        if self._maps is None:
            maps: list[dict[sp.Basic, sp.Basic]] = [{} for _ in self.lay.blocks]
            for b, zs, ps in self._alg:
                tr = self.lay.trace(b)
                if (len(tr.z), len(tr.p)) != (len(zs), len(ps)):
                    raise ValueError(
                        f"compile_system: subsystem {self.lay.blocks[b].name!r}: its DAE form "
                        f"has {len(tr.z)} unknowns and {len(tr.p)} parameters, its run-time "
                        f"callables {len(zs)} and {len(ps)}")
                m = dict(zip(tr.z, zs, strict=True)) | dict(zip(tr.p, ps, strict=True))
                m[tr.ok] = self.OK
                maps[b] = m
            self._maps = maps
        return self._maps

    def z_seed(self) -> np.ndarray:
        """The algebraic subsystems' own solution at their operating point."""
        return self._z_seed.copy()


@dataclass
class _Parts:
    """What compilation produces and the cache stores (plus, when compiled here, sympy)."""

    tapes: dict[str, tuple[np.ndarray, np.ndarray]]
    pat_x: sps.csc_matrix | None
    pat_u: sps.csc_matrix | None
    alg_pats: dict[str, sps.csc_matrix]
    programs: dict[str, tuple[list, list]] | None = None
    exprs: tuple[list, list, list] | None = None
    pat_p: sps.csc_matrix | None = None


def _substitute(sys: ct.InterconnectedSystem, lay: _Layout, sym: _Symbols
                ) -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """Step 1: ``(f, y, h)`` of the closed system in the global symbols."""
    return _substitute_all(sys, lay, sym)[:3]


def _substitute_all(sys: ct.InterconnectedSystem, lay: _Layout, sym: _Symbols
                    ) -> tuple[list[sp.Expr], list[sp.Expr], list[sp.Expr], list[sp.Expr]]:
    """``(f, y, h, s)``: step 1 and ``s``, every subsystem input in the global symbols."""
    res = _Resolver(sys, lay, sym.X, sym.U, sym.extra_maps)
    f_expr: list[sp.Expr] = []
    for b, blk in enumerate(lay.blocks):
        if blk.nstates:
            f_expr += res.dynamics(b)
    h_expr: list[sp.Expr] = []
    for b in lay.algebraic:
        h_expr += res.dynamics(b, "h")
    y_expr = [res.system_output(r) for r in range(sys.noutputs)]
    # every input, so that any loop is reported (and the signal program)
    s_expr = [res.input(i) for i in range(len(lay.in_names))]
    stray = _symbols_in(*f_expr, *y_expr, *h_expr, *s_expr) - set(sym.X) - set(sym.W) \
        - set(sym.TH)
    if stray:
        raise ValueError(f"compile_system: free symbols {sorted(map(str, stray))} left after "
                         "substitution (a block traced with symbolic parameters?)")
    return f_expr, y_expr, h_expr, s_expr


def _merged(a: Sequence[tuple[sp.Symbol, sp.Expr]], b: Sequence[tuple[sp.Symbol, sp.Expr]]
            ) -> list[tuple[sp.Symbol, sp.Expr]]:
    """Two programs over the same cse assignments as one (``b``'s new assignments after
    ``a``'s, each defined once; the derivative names of the two sweeps are distinct)."""
    seen = {s for s, _ in a}
    return list(a) + [(s, e) for s, e in b if s not in seen]


def _compile_parts(sys: ct.InterconnectedSystem, lay: _Layout, sym: _Symbols, backend: str,
                   jacobian: bool, stats: CompileStats) -> _Parts:
    """Steps 1-3 and the tapes (module docstring)."""
    X, U, Z, W = sym.X, sym.U, sym.Z, sym.W
    nx, nu, ny, nz = sys.nstates, sys.ninputs, sys.noutputs, len(Z)

    # 1. substitution, in feedthrough order
    t0 = time.perf_counter()
    f_expr, y_expr, h_expr, s_expr = _substitute_all(sys, lay, sym)
    stats.t_substitute = time.perf_counter() - t0

    # 2. common subexpressions (the subsystem inputs last: they share the outputs' terms)
    t0 = time.perf_counter()
    reps, reduced = sp.cse(f_expr + y_expr + h_expr + s_expr,
                           symbols=sp.numbered_symbols("c_"), optimizations=None, order="none")
    f_red, y_red = list(reduced[:nx]), list(reduced[nx:nx + ny])
    h_red = list(reduced[nx + ny:nx + ny + nz])
    s_red = list(reduced[nx + ny + nz:])
    stats.t_cse = time.perf_counter() - t0

    # 3. Jacobians (forward mode over the program)
    pat_x = pat_u = None
    jac_entries: list[sp.Expr] = []
    jac_assign: list[tuple[sp.Symbol, sp.Expr]] = []
    TH, nth = sym.TH, len(sym.TH)
    # df/dp: more columns of the same forward sweep (with algebraic unknowns, dh/dp too:
    # the total derivative F_p - F_z H_z^-1 H_p is formed at evaluation)
    sens = jacobian and nth > 0
    pat_p = None
    rhs_assign = _needed(reps, f_red)
    out_assign = _needed(reps, y_red)
    programs = {"rhs": (rhs_assign, f_red), "out": (out_assign, y_red),
                "sig": (_needed(reps, s_red), s_red)}
    alg_pats: dict[str, sps.csc_matrix] = {}
    if nz:
        alg_assign = _needed(reps, h_red)
        extra_h, rows_h = _forward_derivatives(alg_assign, X + U + Z + (TH if sens else []),
                                               h_red, sp.numbered_symbols("e_"))
        # dh/dz: its structural nonzeros only, in CSC order (etadesign.fast.sparse_lu)
        alg_pats["hz"], hz_entries = _pattern([{m - nx - nu: e for m, e in r.items()
                                                if nx + nu <= m < nx + nu + nz}
                                               for r in rows_h], nz)
        stats.nnz_hz = alg_pats["hz"].nnz
        programs["alg"] = (alg_assign, h_red)
        programs["alg_z"] = (_needed(alg_assign + extra_h, hz_entries), hz_entries)
    if jacobian:
        t0 = time.perf_counter()
        extra, rows = _forward_derivatives(rhs_assign, X + U + Z + (TH if sens else []),
                                           f_red, sp.numbered_symbols("d_"))
        pat_x, ex = _pattern([{m: e for m, e in r.items() if m < nx} for r in rows], nx)
        pat_u, eu = _pattern([{m - nx: e for m, e in r.items() if nx <= m < nx + nu}
                              for r in rows], nu)
        jac_entries = ex + eu
        if nz:
            alg_pats["fz"], ez = _pattern([{m - nx - nu: e for m, e in r.items()
                                            if nx + nu <= m < nx + nu + nz} for r in rows], nz)
            jac_entries += ez
            alg_pats["hx"], hx = _pattern([{m: e for m, e in r.items() if m < nx}
                                           for r in rows_h], nx)
            alg_pats["hu"], hu = _pattern([{m - nx: e for m, e in r.items()
                                            if nx <= m < nx + nu} for r in rows_h], nu)
            alg_pats["fx"], alg_pats["fu"] = pat_x, pat_u
            programs["alg_jac"] = (_needed(alg_assign + extra_h, hx + hu), hx + hu)
            # total derivative: F_x + F_z dz/dx, dz/dx = -H_z^-1 H_x
            pat_x = _total_pattern(pat_x, alg_pats["fz"], alg_pats["hz"], alg_pats["hx"])
            pat_u = _total_pattern(pat_u, alg_pats["fz"], alg_pats["hz"], alg_pats["hu"])
        jac_assign = _needed(rhs_assign + extra, jac_entries)
        if sens:
            k0 = nx + nu + nz                    # the parameter columns
            pat_p, ep = _pattern([{m - k0: e for m, e in r.items() if m >= k0}
                                  for r in rows], nth)
            assign_p = rhs_assign + extra
            if nz:                               # and dh/dp, after dF/dp in the program
                alg_pats["hp"], eh = _pattern([{m - k0: e for m, e in r.items() if m >= k0}
                                               for r in rows_h], nth)
                ep = ep + eh
                assign_p = _merged(rhs_assign + extra, alg_assign + extra_h)
            programs["jac_p"] = (_needed(assign_p, ep), ep)
        stats.nnz_jac_x, stats.nnz_jac_u = pat_x.nnz, pat_u.nnz
        stats.t_jacobian = time.perf_counter() - t0
        programs["jac"] = (jac_assign, jac_entries)
    stats.n_assign_rhs, stats.n_assign_out = len(rhs_assign), len(out_assign)
    stats.n_assign_jac = len(jac_assign)

    # tapes
    t0 = time.perf_counter()
    tapes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if backend == "numba":
        theta = sym.space.vector(sym.space.initial)
        for k, (a, o) in programs.items():
            tapes[k] = _TapeBuilder(X, W, dict(a), TH, theta).tape(o)
        ninstr = {k: int(code[2]) for k, (code, _) in tapes.items()}
        stats.n_ops_rhs, stats.n_ops_out = ninstr["rhs"], ninstr["out"]
        stats.n_ops_jac = ninstr.get("jac", 0)
    stats.t_codegen = time.perf_counter() - t0
    return _Parts(tapes=tapes, pat_x=pat_x, pat_u=pat_u, alg_pats=alg_pats, programs=programs,
                  exprs=(f_expr, y_expr, h_expr), pat_p=pat_p)


def _warm(tapes: dict[str, tuple[np.ndarray, np.ndarray]], alg: Any, nx: int) -> None:
    """Compile (or load from numba's cache) the kernels a run calls, on scratch arrays.

    Every call has the argument types of the real ones, so no compilation is left for the
    first solver step; nothing of the model's state is touched.
    """
    from etadesign.fast import kernels as kn

    for code, consts in tapes.values():
        kn.tape_vm(code, consts, np.zeros(nx), np.zeros(int(code[4 + code[1]])),
                   np.zeros(int(code[1])))
    if alg is None:
        return
    hc, hk, jc, jk = alg.tapes
    w = alg.w.copy()
    fac = alg.fac.copy()
    x = np.zeros(nx)
    kn.solve_z(hc, hk, jc, jk, x, w, alg.z_off, alg.nz, alg.ok_idx, alg.z_start.copy(), 0.0, 0,
               fac.S, fac.LU, fac.piv, fac.fst)
    kn.rows(hc, hk, jc, jk, hc, hk, np.zeros(0), np.zeros(0), w, alg.nu, alg.z_off, alg.nz,
            alg.ok_idx, alg.z_start.copy(), 0.0, 0, nx, alg.nz, np.zeros(0), fac.S, fac.LU,
            fac.piv, fac.fst)
    kn.fac_solve_rows(fac.S, fac.LU, fac.piv, np.zeros((0, max(alg.nz, 1))))
    if "jac" in tapes:
        pats = alg.patterns
        nu, nz = alg.nu, alg.nz
        flat = [np.asarray(c, dtype=np.int64) for k in ("fx", "fu", "fz", "hx", "hu")
                for c in _csc_coords(pats[k])]
        if nx * nz <= DENSE_ELIMINATION:
            kn.jac_total(np.zeros(sum(pats[k].nnz for k in ("fx", "fu", "fz"))),
                         np.zeros(pats["hx"].nnz + pats["hu"].nnz),
                         np.zeros(pats["hz"].nnz), *flat, nx, nu, nz, np.empty((nx, nx)),
                         np.empty((nx, nu)), fac.S, fac.LU, fac.piv, fac.fst)


# --------------------------------------------------------------------------- disk cache
#: Statistics kept with an entry (sizes of the compilation that produced it).
_STORED_STATS = ("n_assign_rhs", "n_assign_out", "n_assign_jac", "n_ops_rhs", "n_ops_out",
                 "n_ops_jac", "nnz_jac_x", "nnz_jac_u", "t_substitute", "t_cse", "t_jacobian",
                 "t_codegen")
_ALG_PATTERNS = ("fx", "fu", "fz", "hx", "hu", "hp", "hz")


def model_key(sys: ct.InterconnectedSystem, *, backend: str = "auto",
              jacobian: bool = True) -> str:
    """The cache key of an interconnection (:mod:`etadesign.fast.cache`, "The key").

    Equal keys mean equal compiled programs: the key digests every subsystem's trace
    (a block's traced on its parameter symbols, so that its parameter values, run-time
    registers, are not part of the key; a block whose parameters stay baked and the
    network plant's DAE data with their values), the connection maps, the backend,
    ``jacobian`` and the version stamps.
    """
    return _model_key(sys, _layout(sys), _resolve_backend(backend), jacobian)


def _model_key(sys: ct.InterconnectedSystem, lay: _Layout, backend: str,
               jacobian: bool) -> str:
    """Digest of everything the compiled programs depend on (:mod:`etadesign.fast.cache`)."""
    from etadesign.fast import cache as disk

    h = disk.ExprHasher()
    h.text(disk.package_stamp(), backend, bool(jacobian), sys.nstates, sys.ninputs,
           sys.noutputs, len(lay.blocks), "run-time block parameters 1", "signals 1",
           "dae parameter sensitivity 1", "sparse dh/dz 1")
    for b, sub in enumerate(lay.blocks):
        dae = b in lay.algebraic
        h.text("dae" if dae else "block", sub.nstates, sub.ninputs, sub.noutputs)
        if _deferred(sub):
            # the data the DAE form is built from (cheap), not the form (sympy work)
            try:
                inputs = disk.ExprHasher()
                inputs.obj(sub.algebraic_trace_inputs())
                h.text("inputs", type(sub).__module__, type(sub).__qualname__,
                       inputs.hexdigest())
                continue
            except TypeError:               # not plain data: key on the form itself
                pass
        tr = lay.trace(b)
        if isinstance(sub, Block):
            baked = sub.name in lay.baked
            h.text("baked" if baked else "parameters",
                   *[] if baked else [(prm.name, prm.kind) for prm in sub.spec.params])
        h.exprs(tr.x)
        h.exprs(tr.u)
        h.exprs(tr.f)
        h.exprs(tr.g)
        if dae:
            h.exprs(tr.z)
            h.exprs(tr.p)
            h.exprs([tr.ok])
            h.exprs(tr.h)
    for m in (sys.connect_map, sys.input_map, sys.output_map):
        h.array(np.asarray(m, dtype=np.float64))
    return h.hexdigest()


def _pattern_arrays(name: str, p: sps.csc_matrix) -> dict[str, np.ndarray]:
    return {f"{name}.indices": np.asarray(p.indices, dtype=np.int32),
            f"{name}.indptr": np.asarray(p.indptr, dtype=np.int32),
            f"{name}.shape": np.asarray(p.shape, dtype=np.int64)}


def _store_parts(key: str, parts: _Parts, sym: _Symbols, jacobian: bool,
                 stats: CompileStats) -> bool:
    from etadesign.fast import cache as disk

    arrays: dict[str, np.ndarray] = {}
    for k, (code, consts) in parts.tapes.items():
        arrays[f"{k}.code"], arrays[f"{k}.consts"] = code, consts
    pats = {"pat_x": parts.pat_x, "pat_u": parts.pat_u} if jacobian else {}
    if parts.pat_p is not None:
        pats["pat_p"] = parts.pat_p
    pats.update({f"alg_{k}": parts.alg_pats[k] for k in _ALG_PATTERNS if k in parts.alg_pats})
    for name, p in pats.items():
        arrays.update(_pattern_arrays(name, p))
    meta = {"programs": sorted(parts.tapes), "patterns": sorted(pats),
            "sizes": {"nx": len(sym.X), "nu": len(sym.U), "ny": sym.ny, "nz": len(sym.Z),
                      "np": len(sym.P), "nw": len(sym.W), "nth": len(sym.TH)},
            "jacobian": bool(jacobian),
            "stats": {k: getattr(stats, k) for k in _STORED_STATS}}
    return disk.store_entry(key, meta, arrays)


def _load_parts(key: str, sym: _Symbols, jacobian: bool, stats: CompileStats) -> _Parts | None:
    """The stored parts of ``key`` if the entry exists and makes a valid model, else None.

    A damaged or inconsistent entry is removed (and then compiled and stored again).
    """
    from etadesign.fast import cache as disk

    entry = disk.load_entry(key)
    if entry is None:
        return None
    meta, arrays = entry
    try:
        parts = _parts_from_arrays(meta, arrays, sym, jacobian)
    except (KeyError, TypeError, ValueError, IndexError):
        disk.remove_entry(key)
        return None
    for k, v in meta["stats"].items():
        if k in _STORED_STATS and k.startswith(("n_", "nnz_")):
            setattr(stats, k, int(v))
    if "hz" in parts.alg_pats:
        stats.nnz_hz = parts.alg_pats["hz"].nnz
    return parts


def _parts_from_arrays(meta: dict[str, Any], arrays: dict[str, np.ndarray], sym: _Symbols,
                       jacobian: bool) -> _Parts:
    """Rebuild and check the parts (raises ValueError on anything inconsistent)."""
    nx, nu, nz, nw = len(sym.X), len(sym.U), len(sym.Z), len(sym.W)
    nth = len(sym.TH)
    expect = {"nx": nx, "nu": nu, "ny": sym.ny, "nz": nz, "np": len(sym.P), "nw": nw,
              "nth": nth}
    if meta["sizes"] != expect or meta["jacobian"] != bool(jacobian):
        raise ValueError("sizes differ")
    pats = {}
    for name in meta["patterns"]:
        shape = tuple(int(v) for v in arrays[f"{name}.shape"])
        indices, indptr = arrays[f"{name}.indices"], arrays[f"{name}.indptr"]
        if len(shape) != 2 or indices.dtype != np.int32 or indptr.dtype != np.int32 \
                or indices.ndim != 1 or indptr.shape != (shape[1] + 1,) or indptr[0] != 0 \
                or np.any(np.diff(indptr) < 0) or indptr[-1] != indices.size \
                or (indices.size and (indices.min() < 0 or indices.max() >= shape[0])):
            raise ValueError(f"pattern {name} is inconsistent")
        p = sps.csc_matrix((np.ones(indices.size), indices, indptr), shape=shape)
        pats[name] = p
    pat_x, pat_u = pats.get("pat_x"), pats.get("pat_u")
    if jacobian and (pat_x is None or pat_x.shape != (nx, nx) or pat_u.shape != (nx, nu)):
        raise ValueError("Jacobian patterns missing")
    alg_pats = {k: pats[f"alg_{k}"] for k in _ALG_PATTERNS if f"alg_{k}" in pats}
    sens = jacobian and nth > 0
    pat_p = pats.get("pat_p")
    if sens and (pat_p is None or pat_p.shape != (nx, nth)):
        raise ValueError("parameter sensitivity pattern missing")
    names = {"rhs", "out", "sig"} | ({"alg", "alg_z"} if nz else set()) \
        | ({"jac"} | ({"alg_jac"} if nz else set()) if jacobian else set()) \
        | ({"jac_p"} if sens else set())
    if set(meta["programs"]) != names:
        raise ValueError("programs differ")
    if (nz and "hz" not in alg_pats) or ("hz" in alg_pats
                                         and alg_pats["hz"].shape != (nz, nz)):
        raise ValueError("dh/dz pattern missing")
    nout = {"rhs": nx, "out": sym.ny, "sig": sym.n_sig, "alg": nz,
            "alg_z": alg_pats["hz"].nnz if nz else 0}
    if jacobian:
        if nz:
            nout["jac"] = sum(alg_pats[k].nnz for k in ("fx", "fu", "fz"))
            nout["alg_jac"] = alg_pats["hx"].nnz + alg_pats["hu"].nnz
        else:
            nout["jac"] = pat_x.nnz + pat_u.nnz
        if sens:
            nout["jac_p"] = pat_p.nnz + (alg_pats["hp"].nnz if nz else 0)
    tapes = {}
    for k in names:
        code, consts = arrays[f"{k}.code"], arrays[f"{k}.consts"]
        check_tape(code, consts, nx, nw, nout[k])
        if consts.size < nth:
            raise ValueError(f"tape {k}: no parameter section")
        tapes[k] = (code, consts)
    return _Parts(tapes=tapes, pat_x=pat_x, pat_u=pat_u, alg_pats=alg_pats,
                  pat_p=pat_p if sens else None)


def check_tape(code: np.ndarray, consts: np.ndarray, nx: int, nu: int,
               nout: int | None = None) -> None:
    """Check that a tape is well formed for ``nx`` states and ``nu`` inputs.

    The interpreter runs without bounds checks, so a tape read from disk is checked
    before use: dtypes and lengths, the header (``nx``, ``nu``, the number of outputs
    when given), every opcode known, every operand and output a register of the tape and
    every destination a temporary.

    Raises
    ------
    ValueError
        Naming what is wrong.
    """
    if not (isinstance(code, np.ndarray) and code.dtype == np.int32 and code.ndim == 1
            and code.flags.c_contiguous and isinstance(consts, np.ndarray)
            and consts.dtype == np.float64 and consts.ndim == 1):
        raise ValueError("tape: code must be a 1-d int32 array and consts a 1-d float64 one")
    if code.size < HEADER + 2:
        raise ValueError(f"tape: {code.size} words, shorter than its header")
    nreg, n_out, ninstr = (int(v) for v in code[:HEADER])
    if n_out < 0 or ninstr < 0 or code.size != HEADER + n_out + 2 + WIDTH * ninstr:
        raise ValueError(f"tape: {code.size} words for {n_out} outputs and {ninstr} "
                         "instructions")
    if nout is not None and n_out != nout:
        raise ValueError(f"tape: {n_out} outputs, expected {nout}")
    tx, tu = int(code[HEADER + n_out]), int(code[HEADER + n_out + 1])
    if (tx, tu) != (nx, nu):
        raise ValueError(f"tape: compiled for nx={tx}, nu={tu}, expected nx={nx}, nu={nu}")
    first_temp = nx + nu + consts.size
    if nreg < first_temp:
        raise ValueError(f"tape: {nreg} registers, fewer than its inputs and constants")
    outs = code[HEADER:HEADER + n_out]
    body = code[HEADER + n_out + 2:].reshape(ninstr, WIDTH)
    if outs.size and (outs.min() < 0 or outs.max() >= nreg):
        raise ValueError("tape: an output register is out of range")
    if ninstr:
        if body[:, 0].min() < 0 or body[:, 0].max() >= len(OPS):
            raise ValueError("tape: unknown opcode")
        if body[:, 1].min() < first_temp or body[:, 1].max() >= nreg:
            raise ValueError("tape: a destination is not a temporary register")
        if body[:, 2:].min() < 0 or body[:, 2:].max() >= nreg:
            raise ValueError("tape: an operand register is out of range")


class _Elimination:
    r"""The total derivative :math:`F - F_z H_z^{-1} H` on a target pattern, with sparse
    F_z and H (implicit function theorem; ``H`` is :math:`[H_x\ H_u]` or :math:`H_p`).

    Only the rows of :math:`F_z` and the columns of :math:`H` with a nonzero enter:
    :math:`T = F_z[r] H_z^{-1} H[:, c]` is formed from solves with the factors of
    :math:`H_z`, ``CHUNK`` columns at a time, and gathered into the target's entries.
    """

    CHUNK = 256

    def __init__(self, fz: sps.csc_matrix, h_rows: np.ndarray, h_cols: np.ndarray,
                 base: sps.csc_matrix, target_rows: np.ndarray, target_cols: np.ndarray
                 ) -> None:
        nz = fz.shape[1]
        self.nz = nz
        fz_r, fz_c = _csc_coords(fz)
        self.frows = np.unique(fz_r)
        self.fz_ri = np.searchsorted(self.frows, fz_r)
        self.fz_c = fz_c
        self.hcols = np.unique(h_cols)
        hj = np.searchsorted(self.hcols, h_cols)
        order = np.argsort(hj, kind="stable")
        self.h_order, self.h_j, self.h_r = order, hj[order], np.asarray(h_rows)[order]
        self.h_starts = np.searchsorted(self.h_j, np.arange(0, self.hcols.size + self.CHUNK,
                                                            self.CHUNK))
        # target entries: their value in the base (F's values, in base's CSC order) and in T
        lookup = sps.csc_matrix((np.arange(1, base.nnz + 1, dtype=float), base.indices,
                                 base.indptr), shape=base.shape)
        idx = np.asarray(lookup[target_rows, target_cols]).ravel().astype(np.intp) - 1
        self.t_base = np.flatnonzero(idx >= 0)
        self.base_idx = idx[self.t_base]
        ti = np.searchsorted(self.frows, target_rows)
        tj = np.searchsorted(self.hcols, target_cols)
        hit = (ti < self.frows.size) & (tj < self.hcols.size)
        hit[hit] &= (self.frows[ti[hit]] == target_rows[hit]) \
            & (self.hcols[tj[hit]] == target_cols[hit])
        self.t_hit = np.flatnonzero(hit)
        self.t_flat = ti[hit] * self.hcols.size + tj[hit]
        self.n_target = target_rows.size

    def total(self, fv: np.ndarray, fz_vals: np.ndarray, h_vals: np.ndarray,
              solver: Callable[[], Callable[[np.ndarray], None]]) -> np.ndarray:
        """The target's values; ``solver()`` factorises H_z and returns the in-place solve
        of the rows of an (m, nz) array (called only when H has a nonzero value)."""
        vals = np.zeros(self.n_target)
        vals[self.t_base] = fv[self.base_idx]
        if not self.t_hit.size or not np.any(h_vals):
            return vals
        solve = solver()
        nfr, nhc = self.frows.size, self.hcols.size
        Fz = sps.csr_matrix((fz_vals, (self.fz_ri, self.fz_c)), shape=(nfr, self.nz))
        T = np.empty((nfr, nhc))
        hv = h_vals[self.h_order]
        for c0 in range(0, nhc, self.CHUNK):
            c1 = min(c0 + self.CHUNK, nhc)
            k = c0 // self.CHUNK
            e0, e1 = self.h_starts[k], self.h_starts[k + 1]
            M = np.zeros((c1 - c0, self.nz))
            M[self.h_j[e0:e1] - c0, self.h_r[e0:e1]] = hv[e0:e1]
            solve(M)
            T[:, c0:c1] = Fz @ M.T
        vals[self.t_hit] -= T.ravel()[self.t_flat]
        return vals


def _hz_solver(alg: Any, x: np.ndarray, w: np.ndarray, hz_k: Kernel
               ) -> Callable[[], Callable[[np.ndarray], None]]:
    """A factoriser of H_z at ``(x, w)`` for :class:`_Elimination` (the solver's factors on
    the tape backend, SuperLU otherwise)."""
    def factorise() -> Callable[[np.ndarray], None]:
        from etadesign.fast import kernels as kn
        from etadesign.fast import sparse_lu

        p = alg.hz_pattern
        hz = np.empty(p.nnz)
        hz_k(x, w, hz)
        if alg._k is not None:
            f = alg.fac
            code = kn.fac_factor(hz, f.S, f.LU, f.piv, f.fst)
            if code == kn.FAC_PIVOT and sparse_lu.analyse(f, p, hz):
                alg.n_reorder += 1
                code = kn.fac_factor(hz, f.S, f.LU, f.piv, f.fst)
            if code != kn.FAC_OK:
                raise np.linalg.LinAlgError("algebraic Jacobian dh/dz is singular")

            def solve(M: np.ndarray) -> None:
                kn.fac_solve_rows(f.S, f.LU, f.piv, M)
            return solve
        try:
            lu = splu(sps.csc_matrix((hz, p.indices, p.indptr), shape=p.shape))
        except RuntimeError:
            raise np.linalg.LinAlgError("algebraic Jacobian dh/dz is singular") from None

        def solve_py(M: np.ndarray) -> None:
            M[:] = lu.solve(np.ascontiguousarray(M.T)).T
        return solve_py
    return factorise


def _algebraic_kernels(kernels: dict[str, Kernel], alg: Any, nx: int, nu: int, nz: int,
                       pats: dict[str, sps.csc_matrix], pat_x: Any, pat_u: Any,
                       pat_fp: Any = None, pat_p: Any = None) -> dict[str, Kernel]:
    """Kernels of (x, u) that solve the algebraic unknowns first (``alg.solve``)."""
    from etadesign.fast.kernels import FAC_PIVOT

    rhs_k, out_k, jac_k = kernels["rhs"], kernels["out"], kernels.get("jac")
    sig_k = kernels["sig"]
    alg.raw_out, alg.raw_rhs = out_k, rhs_k
    hz_k, hj_k = kernels["alg_z"], kernels.get("alg_jac")

    def rhs(x: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
        rhs_k(x, alg.solve(x, u), out)

    def output(x: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
        out_k(x, alg.solve(x, u), out)

    def signals(x: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
        sig_k(x, alg.solve(x, u), out)

    new = {"rhs": rhs, "out": output, "sig": signals}
    if jac_k is None:
        return new
    coords = {k: _csc_coords(p) for k, p in pats.items()}
    n_f = [pats[k].nnz for k in ("fx", "fu", "fz")]
    n_h = [pats[k].nnz for k in ("hx", "hu")]
    n_hz = pats["hz"].nnz
    rx, cx = _csc_coords(pat_x)
    ru, cu = _csc_coords(pat_u)
    flat = [np.asarray(c, dtype=np.int64) for k in ("fx", "fu", "fz", "hx", "hu")
            for c in coords[k]]
    b = n_f[0] + n_f[1]                      # F_z's values in fv
    # [F_x F_u] - F_z H_z^-1 [H_x H_u] on the total patterns (the sparse solver's path)
    # (hstack keeps each part's CSC order: the base's entries in the order of fv)
    elim_xu = _Elimination(pats["fz"], np.concatenate([coords["hx"][0], coords["hu"][0]]),
                           np.concatenate([coords["hx"][1], nx + coords["hu"][1]]),
                           sps.csc_matrix(sps.hstack([pats["fx"], pats["fu"]], format="csc")),
                           np.concatenate([rx, ru]), np.concatenate([cx, nx + cu]))

    def jac(x: np.ndarray, u: np.ndarray, vals: np.ndarray) -> None:
        w = alg.solve(x, u)
        fv = np.empty(sum(n_f))
        jac_k(x, w, fv)
        hv = np.empty(sum(n_h))
        hj_k(x, w, hv)
        if alg._k is not None and nx * nz <= DENSE_ELIMINATION:
            hz = np.empty(n_hz)
            hz_k(x, w, hz)
            A, B = np.empty((nx, nx)), np.empty((nx, nu))
            f = alg.fac
            if not f.ordered:
                alg.choose_order(x)
            ok = alg._k["jac_total"](fv, hv, hz, *flat, nx, nu, nz, A, B, f.S, f.LU, f.piv,
                                     f.fst)
            if not ok and f.fst[1] == FAC_PIVOT and alg.choose_order(x):
                alg.n_reorder += 1
                ok = alg._k["jac_total"](fv, hv, hz, *flat, nx, nu, nz, A, B, f.S, f.LU,
                                         f.piv, f.fst)
            if not ok:
                raise np.linalg.LinAlgError("algebraic Jacobian dh/dz is singular")
            vals[:rx.size] = A[rx, cx]
            vals[rx.size:] = B[ru, cu]
            return
        vals[:] = elim_xu.total(fv, fv[b:], hv, _hz_solver(alg, x, w, hz_k))

    new["jac"] = jac
    jp_k = kernels.get("jac_p")
    if jp_k is None or pat_fp is None:
        return new
    n_fp = pat_fp.nnz
    rp, cp = _csc_coords(pat_p)
    hp_r, hp_c = _csc_coords(pats["hp"])
    elim_p = _Elimination(pats["fz"], hp_r, hp_c, pat_fp, rp, cp)

    def jac_p(x: np.ndarray, u: np.ndarray, vals: np.ndarray) -> None:
        """F_p - F_z H_z^-1 H_p at the network solution (implicit function theorem)."""
        w = alg.solve(x, u)
        pv = np.empty(n_fp + pats["hp"].nnz)
        jp_k(x, w, pv)
        fv = np.empty(sum(n_f))
        jac_k(x, w, fv)
        vals[:] = elim_p.total(pv, fv[b:], pv[n_fp:], _hz_solver(alg, x, w, hz_k))

    new["jac_p"] = jac_p
    return new

