r"""Algebraic unknowns of a fused system: Newton's method on the compiled residual.

A subsystem written as a semi-explicit DAE (an
:class:`~etadesign.plants.network_trace.AlgebraicTrace`, e.g. the full-network plant)
contributes algebraic unknowns :math:`z` with residuals :math:`h(x, u, z; p) = 0`.  The fused
programs then read an *extended input* :math:`w = (u, z, p, ok)`; before each evaluation
:math:`z` is solved to ``NEWTON_TOL`` in :math:`\max|h|`, from the previous solution:
chord steps on the last factorised :math:`H_z = \partial h/\partial z` (one residual
evaluation each) while they contract at least twofold, then Newton's method on the compiled
residual and the nonzeros of its Jacobian (step halving).  If that fails it restarts from
the operating-point solution; if that fails too, ``ok`` is 0 (the network output
``solvable`` drops) and the best iterate is used, which the simulator reports.

:math:`H_z` is factorised densely below ``SPARSE_NZ_MIN`` unknowns and by a sparse LU with
a static pivot order above (:mod:`etadesign.fast.sparse_lu`): the order is chosen by
SuperLU at the first solve, and again where a pivot fails its threshold test (a
*reorder*; if the solve still fails on a pivot it is done once by
:func:`~etadesign.plants.network_trace.newton_solve` on SuperLU's factors, an *splu
solve*).  :meth:`AlgebraicPart.solver_stats` says which ran.

Jacobians follow from the implicit function theorem,

.. math::

    \frac{dz}{dx} = -H_z^{-1} H_x, \qquad
    \frac{df}{dx} = F_x + F_z \frac{dz}{dx}

(the same for :math:`u`), with :math:`F_\cdot, H_\cdot` the forward-mode derivatives of the
compiled programs and the same factors of :math:`H_z`.

With the numba backend the iteration is one compiled function calling the tape
interpreter (:func:`etadesign.fast.kernels.solve_z`, compiled once and cached on disk by
numba); otherwise :func:`etadesign.plants.network_trace.newton_solve` runs it in Python over
the backend's kernels.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sps

from etadesign.fast import sparse_lu
from etadesign.plants.network_trace import NEWTON_MAXIT, NEWTON_TOL, newton_solve

__all__ = ["AlgebraicPart", "NEWTON_TOL", "NEWTON_MAXIT"]

Kernel = Callable[[np.ndarray, np.ndarray, np.ndarray], None]


def _kernel_module() -> Any:
    """:mod:`etadesign.fast.kernels` (imported when first needed: importing it fixes numba's
    cache location)."""
    from etadesign.fast import kernels

    return kernels


def _numba_kernels() -> dict[str, Any]:
    """The compiled solver kernels (:mod:`etadesign.fast.kernels`, cached on disk)."""
    return _kernel_module().KERNELS


class AlgebraicPart:
    """Algebraic unknowns of a fused system and their solver (module docstring).

    Parameters
    ----------
    nu, nz : int
        External inputs and algebraic unknowns; the extended input is
        ``w = (u[nu], z[nz], p, ok)``.
    p_sources : list of callable
        ``() -> ndarray`` per algebraic subsystem: its current parameters, concatenated.
    h_kernel, hz_kernel : callable
        Kernels of the residual and of the nonzeros of its z-Jacobian (``hz_pattern``'s
        CSC order).
    hz_pattern : scipy.sparse.csc_matrix
        Structural pattern of :math:`H_z` (``nz x nz``).
    tapes : tuple, optional
        ``(hcode, hconst, jcode, jconst)`` for the compiled iteration (numba backend).
    lu : {"auto", "dense", "sparse"}
        The factors of :math:`H_z` (:mod:`etadesign.fast.sparse_lu`; ``"auto"``: sparse
        from ``SPARSE_NZ_MIN`` unknowns on).
    """

    def __init__(self, nu: int, nz: int, p_sources: Sequence[Callable[[], np.ndarray]],
                 h_kernel: Kernel, hz_kernel: Kernel, hz_pattern: sps.csc_matrix,
                 tapes: tuple | None = None, lu: str = "auto") -> None:
        self.nu, self.nz = nu, nz
        self.z_off = nu
        self.p_sources = list(p_sources)
        p = self._read_parameters()
        self.np = p.size
        self.ok_idx = nu + nz + self.np
        self.w = np.zeros(self.ok_idx + 1)
        self.w[nu + nz:self.ok_idx] = p
        self.z_start = np.zeros(nz)
        self.h_kernel, self.hz_kernel = h_kernel, hz_kernel
        if hz_pattern.shape != (nz, nz):
            raise ValueError(f"algebraic part: parameter 'hz_pattern' has shape "
                             f"{hz_pattern.shape}, expected ({nz}, {nz})")
        self.hz_pattern = sps.csc_matrix(hz_pattern)
        self.tapes = tapes
        self._k = _numba_kernels() if tapes is not None else None
        self._solve_z = self._k["solve_z"] if self._k is not None else None
        # a stale static order's code (etadesign.fast.kernels.FAC_PIVOT), read with them
        self._pivot_code = _kernel_module().FAC_PIVOT if self._k is not None else -1
        self.n_solve = 0
        self.n_fail = 0
        self.iterations = 0
        self.set_lu(lu)

    # -- the factors -------------------------------------------------------------------
    def set_lu(self, kind: str = "auto") -> None:
        """Use dense or sparse factors of :math:`H_z` from now on (``"auto"``: by size)."""
        if kind not in sparse_lu.LU_KINDS:
            raise ValueError(f"algebraic part: parameter 'lu' = {kind!r}; accepted: "
                             f"{sparse_lu.LU_KINDS}")
        if kind == "auto":
            kind = "sparse" if self.nz >= sparse_lu.SPARSE_NZ_MIN else "dense"
        self.lu_kind = kind
        self.fac = (sparse_lu.sparse_factors if kind == "sparse"
                    else sparse_lu.dense_factors)(self.hz_pattern)
        f = self.fac
        # the dense solve's arguments, bound once (its arrays never change)
        self._dense = (*self.tapes, f.S, f.LU, f.piv, f.fst) \
            if kind == "dense" and self.tapes is not None else None
        self.n_reorder = 0
        self.n_splu = 0

    @property
    def chord(self) -> np.ndarray:
        """Whether the last factors may serve chord steps (a writable one-entry view)."""
        return self.fac.fst[:1]

    def hz_values(self, x: np.ndarray, w: np.ndarray | None = None) -> np.ndarray:
        """The nonzeros of :math:`H_z` at ``x`` and the extended input ``w`` (default: the
        solver's), in ``hz_pattern``'s order."""
        vals = np.empty(self.hz_pattern.nnz)
        self.hz_kernel(np.ascontiguousarray(x, dtype=np.float64),
                       self.w if w is None else w, vals)
        return vals

    def hz_matrix(self, x: np.ndarray, w: np.ndarray | None = None) -> sps.csc_matrix:
        """:math:`H_z` at ``x`` (and ``w``) as a sparse matrix."""
        p = self.hz_pattern
        return sps.csc_matrix((self.hz_values(x, w), p.indices, p.indptr), shape=p.shape)

    def choose_order(self, x: np.ndarray) -> bool:
        """Choose the sparse order (:func:`etadesign.fast.sparse_lu.analyse`) at ``x`` and
        the present iterate, or at the operating-point solution if H_z is singular there;
        False if it is singular at both."""
        if sparse_lu.analyse(self.fac, self.hz_pattern, self.hz_values(x)):
            return True
        w = self.w.copy()
        w[self.z_off:self.z_off + self.nz] = self.z_start
        return sparse_lu.analyse(self.fac, self.hz_pattern, self.hz_values(x, w))

    def solver_stats(self) -> dict[str, Any]:
        """Which factors ran and how often: ``lu`` (``"dense"``/``"sparse"``), ``nz``,
        ``nnz_hz``, ``nnz_lu`` (stored factor entries), ``factorisations``,
        ``pivot_failures`` (pivots of the static order that failed their test),
        ``reorders`` (orders chosen again by SuperLU), ``splu_solves`` (solves done by
        SuperLU's Newton), ``solves``, ``failures``, ``iterations``."""
        f = self.fac
        return {"lu": self.lu_kind, "nz": self.nz, "nnz_hz": int(self.hz_pattern.nnz),
                "nnz_lu": int(f.nnz_lu), "factorisations": int(f.fst[2]),
                "pivot_failures": int(f.fst[3]), "reorders": self.n_reorder,
                "splu_solves": self.n_splu, "solves": self.n_solve,
                "failures": self.n_fail, "iterations": self.iterations}

    # -- parameters and start ----------------------------------------------------------
    def _read_parameters(self) -> np.ndarray:
        parts = [np.asarray(src(), dtype=float).ravel() for src in self.p_sources]
        return np.concatenate(parts) if parts else np.zeros(0)

    def refresh(self) -> None:
        """Re-read the parameters (after an event)."""
        p = self._read_parameters()
        if p.size != self.np:
            raise ValueError(f"algebraic part: {p.size} parameters, compiled with {self.np}")
        self.w[self.nu + self.nz:self.ok_idx] = p

    def set_parameters(self, p: np.ndarray) -> None:
        """Set the parameters to ``p`` (the values of an event's network state), in place of
        the sources' current values; :meth:`refresh` reads the sources again."""
        p = np.asarray(p, dtype=float).ravel()
        if p.size != self.np:
            raise ValueError(f"algebraic part: {p.size} parameters, compiled with {self.np}")
        self.w[self.nu + self.nz:self.ok_idx] = p

    def seed(self, z: np.ndarray) -> None:
        """Set the starting point and the restart point of the iteration.

        The factors of an earlier point no longer serve chord steps (the chord flag is
        cleared), so that an evaluation after a seed does not depend on what was evaluated
        before it.
        """
        z = np.asarray(z, dtype=float).ravel()
        if z.size != self.nz:
            raise ValueError(f"algebraic part: seed has {z.size} values, expected {self.nz}")
        self.z_start = z.copy()
        self.w[self.z_off:self.z_off + self.nz] = z
        self.chord[:] = 0

    # -- the solve ---------------------------------------------------------------------
    def _compiled(self, x: np.ndarray) -> tuple[int, float]:
        hc, hk, jc, jk = self.tapes
        f = self.fac
        return self._k["solve_z"](hc, hk, jc, jk, x, self.w, self.z_off, self.nz,
                                  self.ok_idx, self.z_start, NEWTON_TOL, NEWTON_MAXIT,
                                  f.S, f.LU, f.piv, f.fst)

    def _python(self, x: np.ndarray, sparse: bool) -> tuple[int, float]:
        """:func:`~etadesign.plants.network_trace.newton_solve` on the kernels, from the
        present iterate (the compiled iteration's steps, in Python)."""
        o, n, w = self.z_off, self.nz, self.w

        def h(z: np.ndarray) -> np.ndarray:
            w[o:o + n] = z
            out = np.empty(n)
            self.h_kernel(x, w, out)
            return out

        def h_z(z: np.ndarray) -> np.ndarray | sps.csc_matrix:
            w[o:o + n] = z
            m = self.hz_matrix(x)
            return m if sparse else m.toarray()

        z, it, err = newton_solve(h, h_z, w[o:o + n].copy(), tol=NEWTON_TOL,
                                  maxit=NEWTON_MAXIT)
        w[o:o + n] = z
        return it, err

    def solve(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The extended input at ``(x, u)`` (z solved; a view into the solver's buffer)."""
        self.w[:self.nu] = u
        o, n = self.z_off, self.nz
        if self._k is not None:
            d = self._dense
            if d is not None:                    # the hot path: one compiled call
                it, err = self._solve_z(d[0], d[1], d[2], d[3], x, self.w, o, n, self.ok_idx,
                                        self.z_start, NEWTON_TOL, NEWTON_MAXIT, d[4], d[5],
                                        d[6], d[7])
                self.n_solve += 1
                self.iterations += it
                if not err <= NEWTON_TOL:
                    self.n_fail += 1
                return self.w
            if not self.fac.ordered:
                self.choose_order(x)
            z_in = self.w[o:o + n].copy()
            it, err = self._compiled(x)
            if not err <= NEWTON_TOL and self.fac.fst[1] == self._pivot_code:
                self.w[o:o + n] = z_in           # a stale order: choose it again here
                self.n_reorder += 1
                it2, err = self._compiled(x) if self.choose_order(x) else (0, np.inf)
                it += it2
                if not err <= NEWTON_TOL and self.fac.fst[1] == self._pivot_code:
                    self.w[o:o + n] = z_in
                    self.n_splu += 1
                    it2, err = self._python(x, sparse=True)
                    it += it2
                    self.w[self.ok_idx] = 1.0 if err <= NEWTON_TOL else 0.0
        else:
            sparse = self.lu_kind == "sparse"
            it, err = self._python(x, sparse)
            if not err <= NEWTON_TOL:
                self.w[o:o + n] = self.z_start
                it2, err = self._python(x, sparse)
                it += it2
            self.w[self.ok_idx] = 1.0 if err <= NEWTON_TOL else 0.0
        ok = err <= NEWTON_TOL
        self.n_solve += 1
        self.iterations += it
        self.n_fail += 0 if ok else 1
        return self.w

    def rows(self, code_consts: tuple | None, kernel: Kernel, X: np.ndarray, U: np.ndarray,
             nx: int, nout: int, out: np.ndarray) -> None:
        """Evaluate ``kernel`` row by row (flattened ``X``, ``U``, ``out``), z solved per row."""
        nrow = out.size // max(nout, 1)
        if self._k is not None and code_consts is not None:
            hc, hk, jc, jk = self.tapes
            start = 0
            while start < nrow:
                if not self.fac.ordered:
                    self.choose_order(X[start * nx:(start + 1) * nx])
                f = self.fac
                fails = self._k["rows"](hc, hk, jc, jk, code_consts[0], code_consts[1],
                                        X[start * nx:], U[start * self.nu:], self.w, self.nu,
                                        self.z_off, self.nz, self.ok_idx, self.z_start,
                                        NEWTON_TOL, NEWTON_MAXIT, nx, nout,
                                        out[start * nout:], f.S, f.LU, f.piv, f.fst)
                if fails >= 0:
                    self.n_solve += nrow - start
                    self.n_fail += int(fails)
                    return
                # a pivot of the static order failed at this row: that row in Python
                row = start - 1 - int(fails)
                self.n_solve += row - start
                w = self.solve(X[row * nx:(row + 1) * nx], U[row * self.nu:(row + 1) * self.nu])
                res = np.empty(nout)
                kernel(X[row * nx:(row + 1) * nx].copy(), w, res)
                out[row * nout:(row + 1) * nout] = res
                start = row + 1
            return
        for row in range(nrow):
            w = self.solve(X[row * nx:(row + 1) * nx], U[row * self.nu:(row + 1) * self.nu])
            res = np.empty(nout)
            kernel(X[row * nx:(row + 1) * nx].copy(), w, res)
            out[row * nout:(row + 1) * nout] = res
