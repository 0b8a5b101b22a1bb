r"""Algebraic unknowns of a fused system: Newton's method on the compiled residual.

A subsystem written as a semi-explicit DAE (an
:class:`~etadesign.plants.network_trace.AlgebraicTrace`, e.g. the full-network plant)
contributes algebraic unknowns :math:`z` with residuals :math:`h(x, u, z; p) = 0`.  The fused
programs then read an *extended input* :math:`w = (u, z, p, ok)`; before each evaluation
:math:`z` is solved by Newton's method on the compiled residual and its dense Jacobian
:math:`\partial h/\partial z` (LU with partial pivoting, step halving), from the previous
solution, to ``tol`` in :math:`\max|h|`, plus one polishing step.  If that fails it restarts
from the operating-point solution; if that fails too, ``ok`` is 0 (the network output
``solvable`` drops) and the best iterate is used, which the simulator reports.

Jacobians follow from the implicit function theorem,

.. math::

    \frac{dz}{dx} = -H_z^{-1} H_x, \qquad
    \frac{df}{dx} = F_x + F_z \frac{dz}{dx}

(the same for :math:`u`), with :math:`F_\cdot, H_\cdot` the forward-mode derivatives of the
compiled programs.

With the numba backend the iteration is one compiled function calling the tape
interpreter; otherwise it runs in Python over the backend's kernels.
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
    polish = True
    while (err > tol or polish) and it < maxit:
        if err <= tol:
            polish = False
            if err < 1e-15:
                break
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


_NUMBA: dict[str, Any] = {}


def _numba_newton() -> Callable[..., tuple[int, float]]:
    """Newton's method over two tapes, compiled once per process."""
    if "newton" in _NUMBA:
        return _NUMBA["newton"]
    import numba

    from etadesign.fast.compile import _tape_vm

    vm = _tape_vm()

    @numba.njit(cache=False, error_model="numpy", boundscheck=False)
    def lu_solve(A, b):  # pragma: no cover - compiled
        n = b.shape[0]
        M = A.copy()
        y = b.copy()
        for k in range(n):
            p = k
            big = abs(M[k, k])
            for i in range(k + 1, n):
                if abs(M[i, k]) > big:
                    big = abs(M[i, k])
                    p = i
            if big == 0.0 or not math.isfinite(big):
                return False
            if p != k:
                for j in range(n):
                    tmp = M[k, j]
                    M[k, j] = M[p, j]
                    M[p, j] = tmp
                tmp = y[k]
                y[k] = y[p]
                y[p] = tmp
            for i in range(k + 1, n):
                m = M[i, k] / M[k, k]
                if m != 0.0:
                    for j in range(k + 1, n):
                        M[i, j] -= m * M[k, j]
                    y[i] -= m * y[k]
        for k in range(n - 1, -1, -1):
            s = y[k]
            for j in range(k + 1, n):
                s -= M[k, j] * y[j]
            y[k] = s / M[k, k]
        for k in range(n):
            b[k] = y[k]
        return True

    @numba.njit(cache=False, error_model="numpy", boundscheck=False)
    def newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit):  # pragma: no cover
        hv = np.empty(nz)
        hn = np.empty(nz)
        jz = np.empty(nz * nz)
        z0 = np.empty(nz)
        vm(hcode, hconst, x, w, hv)
        err = 0.0
        for i in range(nz):
            err = max(err, abs(hv[i]))
        it = 0
        polish = True
        while (err > tol or polish) and it < maxit:
            if err <= tol:
                polish = False
                if err < 1e-15:
                    break
            vm(jcode, jconst, x, w, jz)
            dz = -hv
            if not lu_solve(jz.reshape((nz, nz)), dz):
                break
            for i in range(nz):
                z0[i] = w[z_off + i]
            t = 1.0
            errn = np.inf
            for _ in range(12):
                for i in range(nz):
                    w[z_off + i] = z0[i] + t * dz[i]
                vm(hcode, hconst, x, w, hn)
                errn = 0.0
                for i in range(nz):
                    errn = max(errn, abs(hn[i]))
                if errn < err:
                    break
                t *= 0.5
            if not errn < err:
                for i in range(nz):
                    w[z_off + i] = z0[i]
                break
            for i in range(nz):
                hv[i] = hn[i]
            err = errn
            it += 1
        return it, err

    @numba.njit(cache=False, error_model="numpy", boundscheck=False)
    def rows(hcode, hconst, jcode, jconst, code, consts, X, U, w, nu, z_off, nz, ok_idx,
             z_start, tol, maxit, nx, nout, out):  # pragma: no cover - compiled
        nrow = out.shape[0] // max(nout, 1)
        res = np.empty(nout)
        fails = 0
        for row in range(nrow):
            for i in range(nu):
                w[i] = U[row * nu + i]
            x = X[row * nx:(row + 1) * nx].copy()
            it, err = newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit)
            if not err <= tol:
                for i in range(nz):
                    w[z_off + i] = z_start[i]
                it, err = newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit)
            w[ok_idx] = 1.0 if err <= tol else 0.0
            if not err <= tol:
                fails += 1
            vm(code, consts, x, w, res)
            for i in range(nout):
                out[row * nout + i] = res[i]
        return fails

    _NUMBA["newton"] = newton
    _NUMBA["rows"] = rows
    return newton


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
        self._newton = _numba_newton() if tapes is not None else None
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

    def seed(self, z: np.ndarray) -> None:
        """Set the starting point and the restart point of the iteration."""
        z = np.asarray(z, dtype=float).ravel()
        if z.size != self.nz:
            raise ValueError(f"algebraic part: seed has {z.size} values, expected {self.nz}")
        self.z_start = z.copy()
        self.w[self.z_off:self.z_off + self.nz] = z

    def _iterate(self, x: np.ndarray) -> tuple[int, float]:
        if self._newton is not None:
            hc, hk, jc, jk = self.tapes
            return self._newton(hc, hk, jc, jk, x, self.w, self.z_off, self.nz, NEWTON_TOL,
                                NEWTON_MAXIT)
        return _newton_py(self.h_kernel, self.hz_kernel, x, self.w, self.z_off, self.nz,
                          NEWTON_TOL, NEWTON_MAXIT)

    def solve(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The extended input at ``(x, u)`` (z solved; a view into the solver's buffer)."""
        self.w[:self.nu] = u
        it, err = self._iterate(x)
        if not err <= NEWTON_TOL:
            self.w[self.z_off:self.z_off + self.nz] = self.z_start
            it2, err = self._iterate(x)
            it += it2
        ok = err <= NEWTON_TOL
        self.w[self.ok_idx] = 1.0 if ok else 0.0
        self.n_solve += 1
        self.iterations += it
        self.n_fail += 0 if ok else 1
        return self.w

    def rows(self, code_consts: tuple | None, kernel: Kernel, X: np.ndarray, U: np.ndarray,
             nx: int, nout: int, out: np.ndarray) -> None:
        """Evaluate ``kernel`` row by row (flattened ``X``, ``U``, ``out``), z solved per row."""
        nrow = out.size // max(nout, 1)
        if self._newton is not None and code_consts is not None:
            hc, hk, jc, jk = self.tapes
            fails = _NUMBA["rows"](hc, hk, jc, jk, code_consts[0], code_consts[1], X, U,
                                   self.w, self.nu, self.z_off, self.nz, self.ok_idx,
                                   self.z_start, NEWTON_TOL, NEWTON_MAXIT, nx, nout, out)
            self.n_solve += nrow
            self.n_fail += int(fails)
            return
        for row in range(nrow):
            w = self.solve(X[row * nx:(row + 1) * nx], U[row * self.nu:(row + 1) * self.nu])
            res = np.empty(nout)
            kernel(X[row * nx:(row + 1) * nx].copy(), w, res)
            out[row * nout:(row + 1) * nout] = res
