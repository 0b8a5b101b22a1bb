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


_NUMBA: dict[str, Any] = {}


def _numba_kernels() -> dict[str, Any]:
    """The compiled solver kernels (once per process): LU, Newton, chord, Jacobian, rows."""
    if _NUMBA:
        return _NUMBA
    import numba

    from etadesign.fast.compile import _tape_vm

    vm = _tape_vm()
    opts = dict(cache=False, error_model="numpy", boundscheck=False)

    @numba.njit(**opts)
    def lu_factor(M, piv):  # pragma: no cover - compiled
        """In-place LU with partial pivoting; False if singular."""
        n = M.shape[0]
        for k in range(n):
            p = k
            big = abs(M[k, k])
            for i in range(k + 1, n):
                if abs(M[i, k]) > big:
                    big = abs(M[i, k])
                    p = i
            piv[k] = p
            if big == 0.0 or not np.isfinite(big):
                return False
            if p != k:
                for j in range(n):
                    tmp = M[k, j]
                    M[k, j] = M[p, j]
                    M[p, j] = tmp
            for i in range(k + 1, n):
                M[i, k] /= M[k, k]
                m = M[i, k]
                if m != 0.0:
                    for j in range(k + 1, n):
                        M[i, j] -= m * M[k, j]
        return True

    @numba.njit(**opts)
    def lu_solve(LU, piv, b):  # pragma: no cover - compiled
        """Solve in place with the factors of lu_factor."""
        n = LU.shape[0]
        for k in range(n):
            p = piv[k]
            if p != k:
                tmp = b[k]
                b[k] = b[p]
                b[p] = tmp
        for i in range(n):
            s = b[i]
            for j in range(i):
                s -= LU[i, j] * b[j]
            b[i] = s
        for i in range(n - 1, -1, -1):
            s = b[i]
            for j in range(i + 1, n):
                s -= LU[i, j] * b[j]
            b[i] = s / LU[i, i]

    @numba.njit(**opts)
    def max_abs(v):  # pragma: no cover - compiled
        m = 0.0
        for i in range(v.shape[0]):
            a = abs(v[i])
            if not a <= m:
                m = a
        return m

    @numba.njit(**opts)
    def newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit, HLU,
               hpiv, chord):  # pragma: no cover - compiled
        """Newton with step halving; leaves the last factorised H_z in HLU."""
        hv = np.empty(nz)
        hn = np.empty(nz)
        jz = np.empty(nz * nz)
        z0 = np.empty(nz)
        dz = np.empty(nz)
        vm(hcode, hconst, x, w, hv)
        err = max_abs(hv)
        it = 0
        while err > tol and it < maxit:
            vm(jcode, jconst, x, w, jz)
            for i in range(nz):
                for j in range(nz):
                    HLU[i, j] = jz[i * nz + j]
            chord[0] = lu_factor(HLU, hpiv)
            if not chord[0]:
                break
            for i in range(nz):
                dz[i] = -hv[i]
            lu_solve(HLU, hpiv, dz)
            for i in range(nz):
                z0[i] = w[z_off + i]
            t = 1.0
            errn = np.inf
            for _ in range(12):
                for i in range(nz):
                    w[z_off + i] = z0[i] + t * dz[i]
                vm(hcode, hconst, x, w, hn)
                errn = max_abs(hn)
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

    @numba.njit(**opts)
    def solve_z(hcode, hconst, jcode, jconst, x, w, z_off, nz, ok_idx, z_start, tol, maxit,
                HLU, hpiv, chord):  # pragma: no cover - compiled
        """z at x: chord steps on the last factorised H_z (one residual each) while they
        contract, then Newton from there, then Newton from the operating-point solution."""
        hv = np.empty(nz)
        vm(hcode, hconst, x, w, hv)
        err = max_abs(hv)
        it = 0
        if chord[0]:
            for _ in range(8):
                if err <= tol:
                    break
                lu_solve(HLU, hpiv, hv)
                for i in range(nz):
                    w[z_off + i] -= hv[i]
                vm(hcode, hconst, x, w, hv)
                errn = max_abs(hv)
                it += 1
                stalled = not errn <= 0.5 * err
                err = errn
                if stalled:
                    break
        if not err <= tol:
            it2, err = newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit,
                              HLU, hpiv, chord)
            it += it2
        if not err <= tol:
            for i in range(nz):
                w[z_off + i] = z_start[i]
            it2, err = newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit,
                              HLU, hpiv, chord)
            it += it2
        w[ok_idx] = 1.0 if err <= tol else 0.0
        return it, err

    @numba.njit(**opts)
    def jac_total(fv, hv, hz, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c, hx_r, hx_c, hu_r, hu_c,
                  nx, nu, nz, A, B, HLU, hpiv, chord):  # pragma: no cover - compiled
        """A = F_x - F_z H_z^-1 H_x and B = F_u - F_z H_z^-1 H_u from the sparse values."""
        A[:, :] = 0.0
        B[:, :] = 0.0
        m = 0
        for e in range(fx_r.shape[0]):
            A[fx_r[e], fx_c[e]] = fv[m]
            m += 1
        for e in range(fu_r.shape[0]):
            B[fu_r[e], fu_c[e]] = fv[m]
            m += 1
        Fz = np.zeros((nx, nz))
        for e in range(fz_r.shape[0]):
            Fz[fz_r[e], fz_c[e]] = fv[m]
            m += 1
        H = np.zeros((nz, nx + nu))
        for e in range(hx_r.shape[0]):
            H[hx_r[e], hx_c[e]] = hv[e]
        for e in range(hu_r.shape[0]):
            H[hu_r[e], nx + hu_c[e]] = hv[hx_r.shape[0] + e]
        for i in range(nz):
            for j in range(nz):
                HLU[i, j] = hz[i * nz + j]
        chord[0] = lu_factor(HLU, hpiv)
        if not chord[0]:
            return False
        col = np.empty(nz)
        for j in range(nx + nu):
            nonzero = False
            for i in range(nz):
                col[i] = H[i, j]
                nonzero = nonzero or col[i] != 0.0
            if not nonzero:
                continue
            lu_solve(HLU, hpiv, col)
            for i in range(nx):
                acc = 0.0
                for k in range(nz):
                    acc += Fz[i, k] * col[k]
                if j < nx:
                    A[i, j] -= acc
                else:
                    B[i, j - nx] -= acc
        return True

    @numba.njit(**opts)
    def rows(hcode, hconst, jcode, jconst, code, consts, X, U, w, nu, z_off, nz, ok_idx,
             z_start, tol, maxit, nx, nout, out, HLU, hpiv, chord):  # pragma: no cover
        nrow = out.shape[0] // max(nout, 1)
        res = np.empty(nout)
        fails = 0
        for row in range(nrow):
            for i in range(nu):
                w[i] = U[row * nu + i]
            x = X[row * nx:(row + 1) * nx].copy()
            it, err = solve_z(hcode, hconst, jcode, jconst, x, w, z_off, nz, ok_idx, z_start,
                              tol, maxit, HLU, hpiv, chord)
            if not err <= tol:
                fails += 1
            vm(code, consts, x, w, res)
            for i in range(nout):
                out[row * nout + i] = res[i]
        return fails

    _NUMBA.update(lu_factor=lu_factor, lu_solve=lu_solve, newton=newton, solve_z=solve_z,
                  jac_total=jac_total, rows=rows)
    return _NUMBA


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
