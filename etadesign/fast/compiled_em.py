r"""The semi-implicit Euler-Maruyama loop compiled whole (numba backend).

:func:`etadesign.fast.integrate.euler_maruyama` steps in Python: each step costs a few
kernel calls plus Python and numpy overhead, about 0.2 ms on the 9-bus system, i.e. 20 s
for a 100 s run at 1 ms.  For a system on the tape interpreter with a constant mean input,
the same scheme,

.. math::

    (I - \theta h J_n)\,\Delta x_n = h f(x_n, u_n) + G\,\Delta W_n, \qquad
    J_n = \partial f/\partial x \text{ refreshed every } k \text{ steps},

runs here as one compiled loop calling the interpreter.  The algebraic unknowns of a
network plant are solved at every step to the same tolerance as elsewhere: chord
iterations on :math:`H_z^{-1}` factorised with the Jacobian (one residual evaluation
each), and the full Newton iteration of :mod:`etadesign.fast.algebraic` when they stall;
the Jacobian is assembled by the implicit function theorem.  The
random numbers are drawn beforehand in the Python loop's order, so both loops give the
same path for the same seed (to rounding).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["compiled_em_available", "run_compiled_em"]

_KERNELS: dict[str, Any] = {}


def compiled_em_available(fused: Any) -> bool:
    """Whether ``fused`` can use the compiled loop (tape backend with Jacobians)."""
    return bool(fused.tapes) and "jac" in fused.tapes


def _coords(p: Any) -> tuple[np.ndarray, np.ndarray]:
    cols = np.repeat(np.arange(p.shape[1]), np.diff(p.indptr))
    return p.indices.astype(np.int64), cols.astype(np.int64)


def _kernel() -> Any:
    if "em" in _KERNELS:
        return _KERNELS["em"]
    import numba

    from etadesign.fast.algebraic import _numba_kernels
    from etadesign.fast.compile import _tape_vm

    vm = _tape_vm()
    k = _numba_kernels()
    lu_factor, lu_solve, solve_z, jac_total = (k["lu_factor"], k["lu_solve"], k["solve_z"],
                                               k["jac_total"])

    @numba.njit(cache=False, error_model="numpy", boundscheck=False)
    def em(rhs_code, rhs_c, jac_code, jac_c, has_alg, h_code, h_c, hz_code, hz_c, hj_code,
           hj_c, nz, z_off, ok_idx, z_start, tol, maxit, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c,
           hx_r, hx_c, hu_r, hu_c, x0, w, nu, umean, in_idx, a_ou, b_ou, st_idx, st_sig,
           noise, dt, n_steps, theta, jac_every, keep, Xs, Us, HLU, hpiv,
           chord):  # pragma: no cover - compiled
        nx = x0.shape[0]
        n_in = in_idx.shape[0]
        n_st = st_idx.shape[0]
        x = x0.copy()
        eta = np.zeros(n_in)
        u = umean.copy()
        f = np.empty(nx)
        fv = np.empty(fx_r.shape[0] + fu_r.shape[0] + fz_r.shape[0])
        hv = np.empty(max(hx_r.shape[0] + hu_r.shape[0], 1))
        hz = np.empty(max(nz * nz, 1))
        A = np.zeros((nx, nx))
        B = np.zeros((nx, nu))
        LU = np.eye(nx)
        piv = np.zeros(nx, dtype=np.int64)
        dW = np.zeros(nx)
        dx = np.empty(nx)
        slot = 0
        n_jac = 0
        n_fail = 0
        for k in range(n_steps + 1):
            if keep[k]:
                Xs[slot, :] = x
                Us[slot, :] = u
                slot += 1
            if k == n_steps:
                break
            for i in range(nx):
                dW[i] = 0.0
            for j in range(n_st):
                dW[st_idx[j]] = st_sig[j] * noise[k, j]
            eta_new = a_ou * eta
            for j in range(n_in):
                eta_new[j] += b_ou[j] * noise[k, n_st + j]
            for i in range(nu):
                w[i] = u[i]
            if has_alg:
                it, err = solve_z(h_code, h_c, hz_code, hz_c, x, w, z_off, nz, ok_idx,
                                  z_start, tol, maxit, HLU, hpiv, chord)
                if not err <= tol:
                    n_fail += 1
            vm(rhs_code, rhs_c, x, w, f)
            if k % jac_every == 0:
                vm(jac_code, jac_c, x, w, fv)
                if has_alg:
                    vm(hj_code, hj_c, x, w, hv)
                    vm(hz_code, hz_c, x, w, hz)
                    if not jac_total(fv, hv, hz, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c, hx_r,
                                     hx_c, hu_r, hu_c, nx, nu, nz, A, B, HLU, hpiv, chord):
                        return k + 1, n_jac, n_fail + 1
                else:
                    A[:, :] = 0.0
                    for e in range(fx_r.shape[0]):
                        A[fx_r[e], fx_c[e]] = fv[e]
                for i in range(nx):
                    for j in range(nx):
                        LU[i, j] = -theta * dt * A[i, j]
                    LU[i, i] += 1.0
                if not lu_factor(LU, piv):
                    return k + 1, n_jac, n_fail
                n_jac += 1
            for i in range(nx):
                dx[i] = dt * f[i] + dW[i]
            lu_solve(LU, piv, dx)
            finite = True
            for i in range(nx):
                x[i] += dx[i]
                if not np.isfinite(x[i]):
                    finite = False
            if not finite:
                return k + 1, n_jac, n_fail
            eta = eta_new
            u = umean.copy()
            for j in range(n_in):
                u[in_idx[j]] += eta[j]
        return -1, n_jac, n_fail

    _KERNELS["em"] = em
    return em


def run_compiled_em(fused: Any, x0: np.ndarray, umean: np.ndarray, in_idx: np.ndarray,
                    a_ou: np.ndarray, b_ou: np.ndarray, st_idx: np.ndarray,
                    st_sig: np.ndarray, noise: np.ndarray, dt: float, n_steps: int,
                    theta: float, jac_every: int, keep: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """Run the compiled loop; returns (X, U, failed_step or -1, jac evaluations, failures)."""
    em = _kernel()
    rhs_code, rhs_c = fused.tapes["rhs"]
    jac_code, jac_c = fused.tapes["jac"]
    alg = fused.algebraic
    empty = np.zeros(0, dtype=np.int64)
    if alg is not None:
        pats = alg.patterns
        fx, fu, fz = (_coords(pats[k]) for k in ("fx", "fu", "fz"))
        hx, hu = (_coords(pats[k]) for k in ("hx", "hu"))
        h_code, h_c = fused.tapes["alg"]
        hz_code, hz_c = fused.tapes["alg_z"]
        hj_code, hj_c = fused.tapes["alg_jac"]
        w = alg.w.copy()
        nz, z_off, ok_idx, z_start = alg.nz, alg.z_off, alg.ok_idx, alg.z_start
        HLU, hpiv, chord = alg.HLU.copy(), alg.hpiv.copy(), alg.chord.copy()
        from etadesign.fast.algebraic import NEWTON_MAXIT, NEWTON_TOL
        tol, maxit = NEWTON_TOL, NEWTON_MAXIT
    else:
        fx = _coords(fused.jac_pattern_x)
        fu = _coords(fused.jac_pattern_u)
        fz = hx = hu = (empty, empty)
        h_code = hz_code = hj_code = rhs_code
        h_c = hz_c = hj_c = rhs_c
        w = np.zeros(fused.nu)
        nz = z_off = ok_idx = 0
        z_start = np.zeros(0)
        tol, maxit = 0.0, 0
        HLU, hpiv, chord = np.eye(1), np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.bool_)
    nkeep = int(np.sum(keep))
    Xs = np.empty((nkeep, fused.nx))
    Us = np.empty((nkeep, fused.nu))
    failed, n_jac, n_fail = em(
        rhs_code, rhs_c, jac_code, jac_c, alg is not None, h_code, h_c, hz_code, hz_c,
        hj_code, hj_c, nz, z_off, ok_idx, z_start, tol, maxit, fx[0], fx[1], fu[0], fu[1],
        fz[0], fz[1], hx[0], hx[1], hu[0], hu[1], np.ascontiguousarray(x0, dtype=float), w,
        fused.nu, np.ascontiguousarray(umean, dtype=float), in_idx.astype(np.int64),
        a_ou.astype(float), b_ou.astype(float), st_idx.astype(np.int64),
        st_sig.astype(float), np.ascontiguousarray(noise, dtype=float), float(dt),
        int(n_steps), float(theta), int(jac_every), keep.astype(np.bool_), Xs, Us, HLU, hpiv,
        chord)
    if alg is not None:
        alg.w[alg.z_off:alg.z_off + alg.nz] = w[alg.z_off:alg.z_off + alg.nz]
    return Xs, Us, int(failed), int(n_jac), int(n_fail)
