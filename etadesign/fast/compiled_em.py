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

    from etadesign.fast.algebraic import _numba_newton
    from etadesign.fast.compile import _tape_vm

    vm = _tape_vm()
    newton = _numba_newton()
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

    @numba.njit(cache=False, error_model="numpy", boundscheck=False)
    def em(rhs_code, rhs_c, jac_code, jac_c, has_alg, h_code, h_c, hz_code, hz_c, hj_code,
           hj_c, nz, z_off, ok_idx, z_start, tol, maxit, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c,
           hx_r, hx_c, hu_r, hu_c, x0, w, nu, umean, in_idx, a_ou, b_ou, st_idx, st_sig,
           noise, dt, n_steps, theta, jac_every, keep, Xs, Us):  # pragma: no cover
        nx = x0.shape[0]
        n_in = in_idx.shape[0]
        n_st = st_idx.shape[0]
        x = x0.copy()
        eta = np.zeros(n_in)
        u = umean.copy()
        f = np.empty(nx)
        nf = fx_r.shape[0] + fu_r.shape[0] + fz_r.shape[0]
        fv = np.empty(nf)
        nh = hx_r.shape[0] + hu_r.shape[0]
        hv = np.empty(max(nh, 1))
        hz = np.empty(max(nz * nz, 1))
        LU = np.eye(nx)
        piv = np.zeros(nx, dtype=np.int64)
        HLU = np.eye(max(nz, 1))
        hpiv = np.zeros(max(nz, 1), dtype=np.int64)
        have_hzinv = False
        col = np.empty(max(nz, 1))
        hres = np.empty(max(nz, 1))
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
            # the extended input at (x, u): z solved first
            for i in range(nu):
                w[i] = u[i]
            if has_alg:
                # chord iterations on the last factorised H_z (refreshed with J), then
                # full Newton if they stall
                err = np.inf
                if have_hzinv:
                    vm(h_code, h_c, x, w, hres)
                    err = np.max(np.abs(hres))
                    for _ in range(8):
                        if err <= tol:
                            break
                        lu_solve(HLU, hpiv, hres)
                        for i in range(nz):
                            w[z_off + i] -= hres[i]
                        vm(h_code, h_c, x, w, hres)
                        errn = np.max(np.abs(hres))
                        stalled = errn > 0.5 * err
                        err = errn
                        if stalled:
                            break
                if not err <= tol:
                    it, err = newton(h_code, h_c, hz_code, hz_c, x, w, z_off, nz, tol, maxit)
                if not err <= tol:
                    for i in range(nz):
                        w[z_off + i] = z_start[i]
                    it, err = newton(h_code, h_c, hz_code, hz_c, x, w, z_off, nz, tol, maxit)
                w[ok_idx] = 1.0 if err <= tol else 0.0
                if not err <= tol:
                    n_fail += 1
            vm(rhs_code, rhs_c, x, w, f)
            if k % jac_every == 0:
                vm(jac_code, jac_c, x, w, fv)
                A = np.zeros((nx, nx))
                m = 0
                for e in range(fx_r.shape[0]):
                    A[fx_r[e], fx_c[e]] = fv[m]
                    m += 1
                if has_alg:
                    m += fu_r.shape[0]
                    Fz = np.zeros((nx, nz))
                    for e in range(fz_r.shape[0]):
                        Fz[fz_r[e], fz_c[e]] = fv[m]
                        m += 1
                    vm(hj_code, hj_c, x, w, hv)
                    vm(hz_code, hz_c, x, w, hz)
                    Hx = np.zeros((nz, nx))
                    for e in range(hx_r.shape[0]):
                        Hx[hx_r[e], hx_c[e]] = hv[e]
                    for i in range(nz):
                        for j in range(nz):
                            HLU[i, j] = hz[i * nz + j]
                    have_hzinv = lu_factor(HLU, hpiv)
                    if not have_hzinv:
                        return k + 1, n_jac, n_fail + 1
                    # A -= F_z H_z^-1 H_x, one column of H_x at a time
                    for j in range(nx):
                        for i in range(nz):
                            col[i] = Hx[i, j]
                        lu_solve(HLU, hpiv, col)
                        for i in range(nx):
                            acc = 0.0
                            for m2 in range(nz):
                                acc += Fz[i, m2] * col[m2]
                            A[i, j] -= acc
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
        int(n_steps), float(theta), int(jac_every), keep.astype(np.bool_), Xs, Us)
    if alg is not None:
        alg.w[alg.z_off:alg.z_off + alg.nz] = w[alg.z_off:alg.z_off + alg.nz]
    return Xs, Us, int(failed), int(n_jac), int(n_fail)
