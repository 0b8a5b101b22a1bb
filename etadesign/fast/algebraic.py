r"""Algebraic unknowns of a fused system: Newton's method on the compiled residual.

A subsystem written as a semi-explicit DAE (an
:class:`~etadesign.plants.network_trace.AlgebraicTrace`, e.g. the full-network plant)
contributes algebraic unknowns :math:`z` with residuals :math:`h(x, u, z; p) = 0`.  The fused
programs then read an *extended input* :math:`w = (u, z, p, ok)`; before each evaluation
:math:`z` is solved to ``NEWTON_TOL`` in :math:`\max|h|`, from the previous solution:
chord steps on the last factorised :math:`\partial h/\partial z` (one residual evaluation
each) while they contract at least twofold, then Newton's method on the compiled residual
and its dense Jacobian (LU with partial pivoting, step halving).  If that fails it restarts
from the operating-point solution; if that fails too, ``ok`` is 0 (the network output
``solvable`` drops) and the best iterate is used, which the simulator reports.

Jacobians follow from the implicit function theorem,

.. math::

    \frac{dz}{dx} = -H_z^{-1} H_x, \qquad
    \frac{df}{dx} = F_x + F_z \frac{dz}{dx}

(the same for :math:`u`), with :math:`F_\cdot, H_\cdot` the forward-mode derivatives of the
compiled programs.

With the numba backend the iteration is one compiled function calling the tape
interpreter (:func:`etadesign.fast.kernels.solve_z`, compiled once and cached on disk by
numba); otherwise it runs in Python over the backend's kernels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["AlgebraicPart", "NEWTON_TOL", "NEWTON_MAXIT"]

#: Convergence tolerance of the algebraic solve, max |h| (pu).
NEWTON_TOL = 1e-12
#: Newton iterations before the restart from the operating-point solution.
NEWTON_MAXIT = 30

Kernel = Callable[[np.ndarray, np.ndarray, np.ndarray], None]


def _lu_solve_py(A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    try:
        return np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        return None


def _newton_py(h_kernel: Kernel, hz_kernel: Kernel, x: np.ndarray, w: np.ndarray,
               z_off: int, nz: int, tol: float, maxit: int) -> tuple[int, float]:
    hv = np.empty(nz)
    hn = np.empty(nz)
    jz = np.empty(nz * nz)
    h_kernel(x, w, hv)
    err = float(np.max(np.abs(hv)))
    it = 0
    while err > tol and it < maxit:
        hz_kernel(x, w, jz)
        dz = _lu_solve_py(jz.reshape(nz, nz), -hv)
        if dz is None or not np.all(np.isfinite(dz)):
            break
        z0 = w[z_off:z_off + nz].copy()
        t = 1.0
        errn = math.inf
        for _ in range(12):
            w[z_off:z_off + nz] = z0 + t * dz
            h_kernel(x, w, hn)
            errn = float(np.max(np.abs(hn)))
            if errn < err:
                break
            t *= 0.5
        if not errn < err:
            w[z_off:z_off + nz] = z0
            break
        hv, hn = hn, hv
        err = errn
        it += 1
    return it, err


def _numba_kernels() -> dict[str, Any]:
    """The compiled solver kernels (:mod:`etadesign.fast.kernels`, cached on disk)."""
    from etadesign.fast.kernels import KERNELS

    return KERNELS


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
        Kernels of the residual and its dense z-Jacobian (row-major).
    tapes : tuple, optional
        ``(hcode, hconst, jcode, jconst)`` for the compiled iteration (numba backend).
    """

    def __init__(self, nu: int, nz: int, p_sources: Sequence[Callable[[], np.ndarray]],
                 h_kernel: Kernel, hz_kernel: Kernel, tapes: tuple | None = None) -> None:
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
        self.tapes = tapes
        self._k = _numba_kernels() if tapes is not None else None
        # the last factorised H_z (chord iterations) and whether it is valid
        self.HLU = np.eye(max(nz, 1))
        self.hpiv = np.zeros(max(nz, 1), dtype=np.int64)
        self.chord = np.zeros(1, dtype=np.bool_)
        self.n_solve = 0
        self.n_fail = 0
        self.iterations = 0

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
        """Set the starting point and the restart point of the iteration."""
        z = np.asarray(z, dtype=float).ravel()
        if z.size != self.nz:
            raise ValueError(f"algebraic part: seed has {z.size} values, expected {self.nz}")
        self.z_start = z.copy()
        self.w[self.z_off:self.z_off + self.nz] = z

    def solve(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The extended input at ``(x, u)`` (z solved; a view into the solver's buffer)."""
        self.w[:self.nu] = u
        if self._k is not None:
            hc, hk, jc, jk = self.tapes
            it, err = self._k["solve_z"](hc, hk, jc, jk, x, self.w, self.z_off, self.nz,
                                         self.ok_idx, self.z_start, NEWTON_TOL, NEWTON_MAXIT,
                                         self.HLU, self.hpiv, self.chord)
        else:
            it, err = _newton_py(self.h_kernel, self.hz_kernel, x, self.w, self.z_off,
                                 self.nz, NEWTON_TOL, NEWTON_MAXIT)
            if not err <= NEWTON_TOL:
                self.w[self.z_off:self.z_off + self.nz] = self.z_start
                it2, err = _newton_py(self.h_kernel, self.hz_kernel, x, self.w, self.z_off,
                                      self.nz, NEWTON_TOL, NEWTON_MAXIT)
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
            fails = self._k["rows"](hc, hk, jc, jk, code_consts[0], code_consts[1], X, U,
                                    self.w, self.nu, self.z_off, self.nz, self.ok_idx,
                                    self.z_start, NEWTON_TOL, NEWTON_MAXIT, nx, nout, out,
                                    self.HLU, self.hpiv, self.chord)
            self.n_solve += nrow
            self.n_fail += int(fails)
            return
        for row in range(nrow):
            w = self.solve(X[row * nx:(row + 1) * nx], U[row * self.nu:(row + 1) * self.nu])
            res = np.empty(nout)
            kernel(X[row * nx:(row + 1) * nx].copy(), w, res)
            out[row * nout:(row + 1) * nout] = res
