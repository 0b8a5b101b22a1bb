r"""The semi-implicit Euler-Maruyama loop compiled whole (numba backend).

:func:`etadesign.fast.integrate.euler_maruyama` steps in Python: each step costs a few
kernel calls plus Python and numpy overhead, about 0.2 ms on the 9-bus system, i.e. 20 s
for a 100 s run at 1 ms.  For a system on the tape interpreter with a constant mean input,
the same scheme,

.. math::

    (I - \theta h J_n)\,\Delta x_n = h f(x_n, z_n, u_n) + G\,\Delta W_n, \qquad
    J_n = \partial f/\partial x \text{ refreshed every } k \text{ steps},

runs here as one compiled loop calling the interpreter
(:func:`etadesign.fast.kernels.euler_maruyama_loop`, compiled once, cached on disk by
numba).  The random numbers are drawn beforehand in the Python loop's order, so both loops
give the same path for the same seed (to the network tolerance).

Per step, on the 9-bus eta loop (49 states, 8 algebraic unknowns):

* the network: the algebraic unknowns :math:`z` solved to ``network_tol`` in
  :math:`\max|h|` by chord iterations on :math:`H_z` factorised at the last refresh (one
  residual evaluation each, about 0.9 us), the full Newton iteration of
  :mod:`etadesign.fast.algebraic` when they stall.  With ``predict`` each solve starts
  from the first-order prediction

  .. math::

      z^{(0)}_{n} = z_{n-1} + Z_x (x_n - x_{n-1}) + Z_u (u_n - u_{n-1}), \qquad
      Z = \frac{dz}{d(x, u)} = -H_z^{-1} [H_x\ H_u],

  Z from the last Jacobian refresh (the implicit-function-theorem factor the total
  Jacobian is built from, :func:`etadesign.fast.kernels.jac_total_z`).  The input jump of
  the noise, which no extrapolation of z in time can foresee, enters through Z_u.  The
  prediction is off by about 1e-9-1e-8 pu where z_{n-1} is off by 3e-4: one chord step
  fewer at 1e-12, about one in all at 1e-9;
* the right-hand side (2.9 us) and the solve with the factors of
  :math:`I - \theta h J` (only their nonzeros, :func:`etadesign.fast.kernels.lu_compress`;
  the same operations as the dense substitution, without the zero terms);
* every ``jac_every`` steps the refresh: the Jacobian tapes (23 us), the total Jacobian
  and the LU of :math:`I - \theta h J` (over the pivot rows' nonzeros).  Any matrix in
  place of J keeps the scheme first-order consistent (a W-method); a staler one changes
  the path by O(h).

Measured (``benchmarks/bench_noise.py``, 100 s at 1 ms, the engine benchmark's case, CPU
time on a loaded 2-core machine): 1.55 s before these changes, 1.49 s with the previous
settings (J every 10 steps, 1e-12 pu), 0.92-0.98 s with J every 50 steps, 1e-9 pu and the
prediction (1.07 network iterations per step instead of 2.96).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sps

from etadesign.fast.sparse_lu import dense_factors

__all__ = ["compiled_em_available", "run_compiled_em"]

def compiled_em_available(fused: Any) -> bool:
    """Whether ``fused`` can use the compiled loop (tape backend with Jacobians)."""
    return bool(fused.tapes) and "jac" in fused.tapes


def _coords(p: Any) -> tuple[np.ndarray, np.ndarray]:
    cols = np.repeat(np.arange(p.shape[1]), np.diff(p.indptr))
    return p.indices.astype(np.int64), cols.astype(np.int64)


def run_compiled_em(fused: Any, x0: np.ndarray, umean: np.ndarray, in_idx: np.ndarray,
                    a_ou: np.ndarray, b_ou: np.ndarray, st_idx: np.ndarray,
                    st_sig: np.ndarray, noise: np.ndarray, dt: float, n_steps: int,
                    theta: float, jac_every: int, keep: np.ndarray, *,
                    network_tol: float | None = None, predict: bool = True
                    ) -> tuple[np.ndarray, np.ndarray, int, int, int, int]:
    """Run the compiled loop.

    Returns ``(X, U, failed_step or -1, jac evaluations, failed network solves, network
    iterations)``; ``network_tol`` (default :data:`etadesign.fast.algebraic.NEWTON_TOL`)
    and ``predict`` as in the module docstring.
    """
    from etadesign.fast.kernels import euler_maruyama_loop as em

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
        # a run depends on its arguments only: the network solve starts from the
        # operating-point solution by Newton's method, not from the last evaluation's
        w = alg.w.copy()
        nz, z_off, ok_idx, z_start = alg.nz, alg.z_off, alg.ok_idx, alg.z_start
        w[z_off:z_off + nz] = z_start
        # the solver's factors of H_z: their kind and order (chosen now if not yet), no
        # values (a pivot of the order that fails its test ends the loop as a failed solve)
        if not alg.fac.ordered:
            alg.choose_order(x0)
        fac = alg.fac.copy()
        fac.fst[:] = 0
        from etadesign.fast.algebraic import NEWTON_MAXIT, NEWTON_TOL
        tol = NEWTON_TOL if network_tol is None else float(network_tol)
        maxit = NEWTON_MAXIT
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
        fac = dense_factors(sps.csc_matrix((1, 1)))
    nkeep = int(np.sum(keep))
    Xs = np.empty((nkeep, fused.nx))
    Us = np.empty((nkeep, fused.nu))
    counts = np.zeros(1, dtype=np.int64)
    args = (rhs_code, rhs_c, jac_code, jac_c, alg is not None, h_code, h_c, hz_code, hz_c,
            hj_code, hj_c, nz, z_off, ok_idx, z_start, tol, maxit, fx[0], fx[1], fu[0], fu[1],
            fz[0], fz[1], hx[0], hx[1], hu[0], hu[1], np.ascontiguousarray(x0, dtype=float))
    failed, n_jac, n_fail = em(
        *args, w, fused.nu, np.ascontiguousarray(umean, dtype=float), in_idx.astype(np.int64),
        a_ou.astype(float), b_ou.astype(float), st_idx.astype(np.int64),
        st_sig.astype(float), np.ascontiguousarray(noise, dtype=float), float(dt),
        int(n_steps), float(theta), int(jac_every), keep.astype(np.bool_), Xs, Us, fac.S,
        fac.LU, fac.piv, fac.fst, bool(predict), counts)
    if alg is not None:
        alg.w[alg.z_off:alg.z_off + alg.nz] = w[alg.z_off:alg.z_off + alg.nz]
    return Xs, Us, int(failed), int(n_jac), int(n_fail), int(counts[0])
