r"""The compiled kernels of the fast engine, cached on disk by numba.

Every numba function of :mod:`etadesign.fast` is here, at module level, over arrays only:
the tape interpreter :func:`tape_vm` that runs every compiled program, the dense LU, the
sparse LU with a static pivot order (:func:`lu_symbolic`, :func:`sparse_factor`,
:func:`sparse_solve`; the analysis is :mod:`etadesign.fast.sparse_lu`) and the
Newton/chord solver of the algebraic unknowns on either (:func:`fac_factor`,
:func:`fac_solve`; :mod:`etadesign.fast.algebraic`), the total Jacobian by the implicit
function theorem, and the semi-implicit Euler-Maruyama loop
(:mod:`etadesign.fast.compiled_em`).  None depends on a model: a model is data (the
integer code and float constants of its tapes), so the machine code is compiled once and
reused by every model and every process.

Caching
-------
The functions are compiled by numba on first call (2-5 s for the interpreter, as much
again for the solver and the loop) and the machine code is written to numba's cache
(``cache=True``); a later process loads it instead of compiling.  The cache lives in
``<etadesign cache>/numba`` (:func:`etadesign.fast.cache.cache_dir`, i.e.
``$ETADESIGN_CACHE_DIR``, else ``$XDG_CACHE_HOME/etadesign`` or ``~/.cache/etadesign``) so that
it is written where the tapes are, also when the package sits in a read-only site-packages,
and cleared with them; ``NUMBA_CACHE_DIR``, when set, wins (numba's own setting).  The
location is fixed when this module is first imported in a process.  With
``ETADESIGN_CACHE=0``, or if the directory cannot be written, the kernels are compiled in
memory as before.  numba invalidates an entry when this file changes (its index records
the file's time stamp and size) but not when a function called from another file does:
that is why every kernel that calls another kernel is in this one file.

Without numba this module still imports: the functions are then plain Python (the
``"numba"`` backend refuses to run without numba, so they serve only as a reference).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

__all__ = ["tape_vm", "lu_factor", "lu_solve", "newton", "solve_z", "jac_total",
           "jac_total_z", "rows", "euler_maruyama_loop", "lu_compress", "lu_solve_compressed",
           "lu_symbolic", "sparse_factor", "sparse_solve", "fac_factor", "fac_solve",
           "fac_solve_rows", "FAC_HEADER", "FAC_OK", "FAC_SINGULAR", "FAC_PIVOT", "PIVOT_TOL",
           "numba_cache_location", "KERNELS"]

_OPTS = dict(error_model="numpy", boundscheck=False)


def _jit(fn: Callable[..., Any]) -> Any:
    """A lazily compiled numba dispatcher (caching is switched on by :func:`_enable_cache`)."""
    return numba.njit(**_OPTS)(fn) if numba is not None else fn


# --------------------------------------------------------------------------- interpreter
@_jit
def tape_vm(code, consts, x, u, out):  # pragma: no cover - compiled
    """Run a tape: ``out`` from the states ``x`` and the (extended) inputs ``u``.

    The tape format and the opcode numbers are those of :mod:`etadesign.fast.compile`
    (``OPS``, ``HEADER``, ``WIDTH``); the comments name each opcode.

    Registers: x, u, the constants, then the temporaries.  With ``x`` holding several rows
    of ``nx`` states (and ``u`` as many rows), the tape runs once per row.
    """
    nreg = code[0]
    nout = code[1]
    ninstr = code[2]
    nx = code[3 + nout]
    nu = code[4 + nout]
    nc = consts.shape[0]
    nrow = 1
    if nx > 0:
        nrow = x.shape[0] // nx
    elif nu > 0:
        nrow = u.shape[0] // nu
    r = np.empty(nreg)
    for i in range(nc):
        r[nx + nu + i] = consts[i]
    base = 5 + nout
    for row in range(nrow):
        for i in range(nx):
            r[i] = x[row * nx + i]
        for i in range(nu):
            r[nx + i] = u[row * nu + i]
        p = base
        for _k in range(ninstr):
            op = code[p]
            d = code[p + 1]
            a = code[p + 2]
            b = code[p + 3]
            c = code[p + 4]
            if op < 17:
                if op < 8:
                    if op < 4:
                        if op == 0:  # mul
                            r[d] = r[a] * r[b]
                        elif op == 1:  # add
                            r[d] = r[a] + r[b]
                        elif op == 2:  # fma
                            r[d] = r[a] * r[b] + r[c]
                        else:  # sub
                            r[d] = r[a] - r[b]
                    else:
                        if op == 4:  # div
                            r[d] = r[a] / r[b]
                        elif op == 5:  # neg
                            r[d] = -r[a]
                        elif op == 6:  # sqrt
                            r[d] = math.sqrt(r[a])
                        else:  # select
                            r[d] = r[b] if r[a] != 0.0 else r[c]
                else:
                    if op < 12:
                        if op == 8:  # sin
                            r[d] = math.sin(r[a])
                        elif op == 9:  # cos
                            r[d] = math.cos(r[a])
                        elif op == 10:  # le
                            r[d] = 1.0 if r[a] <= r[b] else 0.0
                        else:  # lt
                            r[d] = 1.0 if r[a] < r[b] else 0.0
                    else:
                        if op < 14:
                            if op == 12:  # pow
                                r[d] = r[a] ** r[b]
                            else:  # exp
                                r[d] = math.exp(r[a])
                        else:
                            if op == 14:  # log
                                r[d] = math.log(r[a])
                            elif op == 15:  # atan2
                                r[d] = math.atan2(r[a], r[b])
                            else:  # abs
                                r[d] = abs(r[a])
            else:
                if op < 25:
                    if op < 21:
                        if op == 17:  # tan
                            r[d] = math.tan(r[a])
                        elif op == 18:  # eq
                            r[d] = 1.0 if r[a] == r[b] else 0.0
                        elif op == 19:  # ne
                            r[d] = 1.0 if r[a] != r[b] else 0.0
                        else:  # and
                            r[d] = 1.0 if (r[a] != 0.0 and r[b] != 0.0) else 0.0
                    else:
                        if op == 21:  # or
                            r[d] = 1.0 if (r[a] != 0.0 or r[b] != 0.0) else 0.0
                        elif op == 22:  # not
                            r[d] = 1.0 if r[a] == 0.0 else 0.0
                        elif op == 23:  # sign
                            r[d] = 0.0 if r[a] == 0.0 else math.copysign(1.0, r[a])
                        else:  # asin
                            r[d] = math.asin(r[a])
                else:
                    if op < 29:
                        if op == 25:  # acos
                            r[d] = math.acos(r[a])
                        elif op == 26:  # atan
                            r[d] = math.atan(r[a])
                        elif op == 27:  # sinh
                            r[d] = math.sinh(r[a])
                        else:  # cosh
                            r[d] = math.cosh(r[a])
                    else:
                        if op < 31:
                            if op == 29:  # tanh
                                r[d] = math.tanh(r[a])
                            else:  # floor
                                r[d] = math.floor(r[a])
                        else:
                            if op == 31:  # ceil
                                r[d] = math.ceil(r[a])
                            elif op == 32:  # min
                                r[d] = r[a] if r[a] <= r[b] else r[b]
                            else:  # max
                                r[d] = r[a] if r[a] >= r[b] else r[b]
            p += 5
        for i in range(nout):
            out[row * nout + i] = r[code[3 + i]]


# --------------------------------------------------------------------------- dense algebra
@_jit
def lu_factor(M, piv):  # pragma: no cover - compiled
    """In-place LU with partial pivoting; False if singular.

    The update of the rows below the pivot runs over the nonzeros of the pivot row only
    (the same operations as the dense update without its zero terms: the Jacobians of the
    closed loops are sparse, I - h J of the 9-bus eta loop has 363 of 2401 entries).
    """
    n = M.shape[0]
    cols = np.empty(n, dtype=np.int64)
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
        nc = 0
        for j in range(k + 1, n):
            if M[k, j] != 0.0:
                cols[nc] = j
                nc += 1
        for i in range(k + 1, n):
            M[i, k] /= M[k, k]
            m = M[i, k]
            if m != 0.0:
                for e in range(nc):
                    j = cols[e]
                    M[i, j] -= m * M[k, j]
    return True


@_jit
def apply_pivots(piv, b):  # pragma: no cover - compiled
    """The row interchanges of :func:`lu_factor` applied to ``b`` in place."""
    for k in range(b.shape[0]):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp


@_jit
def lu_solve(LU, piv, b):  # pragma: no cover - compiled
    """Solve in place with the factors of :func:`lu_factor`."""
    n = LU.shape[0]
    apply_pivots(piv, b)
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


@_jit
def max_abs(v):  # pragma: no cover - compiled
    """max |v_i| (nan if any entry is nan)."""
    m = 0.0
    for i in range(v.shape[0]):
        a = abs(v[i])
        if not a <= m:
            m = a
    return m


# --------------------------------------------------------------------------- sparse algebra
#: Words of the header of a factor structure ``S`` (:mod:`etadesign.fast.sparse_lu`).
FAC_HEADER = 16
#: Factorisation results: done; singular or not finite; a pivot of the static order failed
#: the threshold test (or no order chosen yet): the order must be chosen again.
FAC_OK = 0
FAC_SINGULAR = 1
FAC_PIVOT = 2
#: Threshold of the static pivot order: a pivot below this fraction of the largest entry
#: below it in its column (the entry partial pivoting would have taken) fails.
PIVOT_TOL = 0.01


@_jit
def _grow(a, need):  # pragma: no cover - compiled
    """``a`` with room for ``need`` entries (a copy twice as long when it has not)."""
    if need <= a.shape[0]:
        return a
    b = np.empty(max(need, 2 * a.shape[0]), dtype=a.dtype)
    b[:a.shape[0]] = a
    return b


@_jit
def lu_symbolic(n, bptr, bidx):  # pragma: no cover - compiled
    """The structure of the LU factors of B (CSC ``bptr``, ``bidx``) without pivoting.

    Column j of L + U is the reach of B's column j through the columns of L before it:
    row k < j of the pattern (visited in increasing order) adds the rows of L's column k.
    Returns ``(lptr, lrow, uptr, urow)``: L strictly below the diagonal and U strictly
    above it, by columns, U's rows of each column in increasing order (the order the
    numeric factorisation uses them in).  Cost: the envelope of the pattern.
    """
    flag = np.full(n, -1, dtype=np.int64)
    lptr = np.zeros(n + 1, dtype=np.int64)
    uptr = np.zeros(n + 1, dtype=np.int64)
    lrow = np.empty(max(16, 2 * bidx.shape[0]), dtype=np.int64)
    urow = np.empty(max(16, 2 * bidx.shape[0]), dtype=np.int64)
    nl = 0
    nu = 0
    for j in range(n):
        lo = j
        for p in range(bptr[j], bptr[j + 1]):
            i = bidx[p]
            if flag[i] != j:
                flag[i] = j
                if i < lo:
                    lo = i
                elif i > j:
                    lrow = _grow(lrow, nl + 1)
                    lrow[nl] = i
                    nl += 1
        for k in range(lo, j):
            if flag[k] != j:
                continue
            urow = _grow(urow, nu + 1)
            urow[nu] = k
            nu += 1
            for q in range(lptr[k], lptr[k + 1]):
                i = lrow[q]
                if flag[i] != j:
                    flag[i] = j
                    if i > j:
                        lrow = _grow(lrow, nl + 1)
                        lrow[nl] = i
                        nl += 1
        lptr[j + 1] = nl
        uptr[j + 1] = nu
    return lptr, lrow[:nl].copy(), uptr, urow[:nu].copy()


@_jit
def sparse_factor(hz, S, LU):  # pragma: no cover - compiled
    """Numeric LU of B = P_r H_z P_c in the structure of ``S`` (left-looking, by columns).

    ``hz``: the values of H_z in its CSC pattern; ``LU`` receives L's values, U's strictly
    upper values and U's diagonal, in that order.  Each pivot is checked against the
    largest entry below it (:data:`PIVOT_TOL`).  Returns a ``FAC_*`` code.
    """
    n = S[1]
    if S[3] == 0:
        return FAC_PIVOT
    nnz = S[2]
    nL = S[4]
    nU = S[5]
    aptr = S[S[8]:S[8] + n + 1]
    brow = S[S[9]:S[9] + nnz]
    pc = S[S[10]:S[10] + n]
    lptr = S[S[12]:S[12] + n + 1]
    lrow = S[S[13]:S[13] + nL]
    uptr = S[S[14]:S[14] + n + 1]
    urow = S[S[15]:S[15] + nU]
    x = np.zeros(n)
    for j in range(n):
        c = pc[j]
        for e in range(aptr[c], aptr[c + 1]):
            x[brow[e]] = hz[e]
        for q in range(uptr[j], uptr[j + 1]):
            k = urow[q]
            xk = x[k]
            x[k] = 0.0
            LU[nL + q] = xk
            if xk != 0.0:
                for r in range(lptr[k], lptr[k + 1]):
                    x[lrow[r]] -= LU[r] * xk
        d = x[j]
        x[j] = 0.0
        big = 0.0
        for r in range(lptr[j], lptr[j + 1]):
            a = abs(x[lrow[r]])
            if not a <= big:
                big = a
        if not (np.isfinite(d) and np.isfinite(big)):
            return FAC_SINGULAR
        if d == 0.0 or abs(d) < PIVOT_TOL * big:
            return FAC_PIVOT
        LU[nL + nU + j] = d
        for r in range(lptr[j], lptr[j + 1]):
            i = lrow[r]
            LU[r] = x[i] / d
            x[i] = 0.0
    return FAC_OK


@_jit
def sparse_solve(S, LU, b):  # pragma: no cover - compiled
    """Solve H_z v = b in place with the factors of :func:`sparse_factor`."""
    n = S[1]
    nL = S[4]
    nU = S[5]
    pc = S[S[10]:S[10] + n]
    pr = S[S[11]:S[11] + n]
    lptr = S[S[12]:S[12] + n + 1]
    lrow = S[S[13]:S[13] + nL]
    uptr = S[S[14]:S[14] + n + 1]
    urow = S[S[15]:S[15] + nU]
    t = np.empty(n)
    for i in range(n):
        t[i] = b[pr[i]]
    for j in range(n):
        tj = t[j]
        if tj != 0.0:
            for r in range(lptr[j], lptr[j + 1]):
                t[lrow[r]] -= LU[r] * tj
    for j in range(n - 1, -1, -1):
        tj = t[j] / LU[nL + nU + j]
        t[j] = tj
        if tj != 0.0:
            for q in range(uptr[j], uptr[j + 1]):
                t[urow[q]] -= LU[nL + q] * tj
    for j in range(n):
        b[pc[j]] = t[j]


@_jit
def fac_factor(hz, S, LU, piv, fst):  # pragma: no cover - compiled
    """Factorise H_z from the values ``hz`` of its pattern: dense (``S[0] == 0``: scattered
    into ``LU`` as an n x n array, :func:`lu_factor`) or sparse (:func:`sparse_factor`).

    ``fst``: ``[factors valid (chord steps may use them), last FAC_* code,
    factorisations, pivot failures]``.  Returns the ``FAC_*`` code.
    """
    n = S[1]
    nnz = S[2]
    if S[0] == 0:
        M = LU.reshape((n, n))
        M[:, :] = 0.0
        hr = S[S[6]:S[6] + nnz]
        hc = S[S[7]:S[7] + nnz]
        for e in range(nnz):
            M[hr[e], hc[e]] += hz[e]
        code = FAC_OK if lu_factor(M, piv) else FAC_SINGULAR
    else:
        code = sparse_factor(hz, S, LU)
    fst[0] = 1 if code == FAC_OK else 0
    fst[1] = code
    fst[2] += 1
    if code == FAC_PIVOT:
        fst[3] += 1
    return code


@_jit
def fac_solve(S, LU, piv, b):  # pragma: no cover - compiled
    """Solve H_z v = b in place with the factors of :func:`fac_factor`."""
    if S[0] == 0:
        n = S[1]
        lu_solve(LU.reshape((n, n)), piv, b)
    else:
        sparse_solve(S, LU, b)


@_jit
def fac_solve_rows(S, LU, piv, M):  # pragma: no cover - compiled
    """:func:`fac_solve` of every row of ``M`` (shape (m, n)), in place."""
    for r in range(M.shape[0]):
        fac_solve(S, LU, piv, M[r])


# --------------------------------------------------------------------------- algebraic solve
@_jit
def newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit, S, LU, piv,
           fst):  # pragma: no cover - compiled
    """Newton with step halving; leaves the last factorised H_z in (S, LU, piv) and stops
    when a factorisation fails (its code in ``fst[1]``)."""
    hv = np.empty(nz)
    hn = np.empty(nz)
    jz = np.empty(S[2])
    z0 = np.empty(nz)
    dz = np.empty(nz)
    tape_vm(hcode, hconst, x, w, hv)
    err = max_abs(hv)
    it = 0
    while err > tol and it < maxit:
        tape_vm(jcode, jconst, x, w, jz)
        if fac_factor(jz, S, LU, piv, fst) != FAC_OK:
            break
        for i in range(nz):
            dz[i] = -hv[i]
        fac_solve(S, LU, piv, dz)
        for i in range(nz):
            z0[i] = w[z_off + i]
        t = 1.0
        errn = np.inf
        for _ in range(12):
            for i in range(nz):
                w[z_off + i] = z0[i] + t * dz[i]
            tape_vm(hcode, hconst, x, w, hn)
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


@_jit
def solve_z(hcode, hconst, jcode, jconst, x, w, z_off, nz, ok_idx, z_start, tol, maxit,
            S, LU, piv, fst):  # pragma: no cover - compiled
    """z at x: chord steps on the last factorised H_z (one residual each) while they
    contract, then Newton from there, then Newton from the operating-point solution.

    A pivot of the static sparse order that fails its test ends the solve unsolved with
    ``fst[1] == FAC_PIVOT``: the caller chooses the order again and repeats it.
    """
    hv = np.empty(nz)
    tape_vm(hcode, hconst, x, w, hv)
    err = max_abs(hv)
    it = 0
    fst[1] = FAC_OK
    if fst[0] != 0:
        for _ in range(8):
            if err <= tol:
                break
            fac_solve(S, LU, piv, hv)
            for i in range(nz):
                w[z_off + i] -= hv[i]
            tape_vm(hcode, hconst, x, w, hv)
            errn = max_abs(hv)
            it += 1
            stalled = not errn <= 0.5 * err
            err = errn
            if stalled:
                break
    if not err <= tol:
        it2, err = newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit,
                          S, LU, piv, fst)
        it += it2
    if not err <= tol and fst[1] != FAC_PIVOT:
        for i in range(nz):
            w[z_off + i] = z_start[i]
        it2, err = newton(hcode, hconst, jcode, jconst, x, w, z_off, nz, tol, maxit,
                          S, LU, piv, fst)
        it += it2
    w[ok_idx] = 1.0 if err <= tol else 0.0
    return it, err


@_jit
def jac_total_z(fv, hv, hz, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c, hx_r, hx_c, hu_r, hu_c,
                nx, nu, nz, A, B, S, LU, piv, fst, Z):  # pragma: no cover - compiled
    """A = F_x + F_z Z_x and B = F_u + F_z Z_u from the sparse values, with
    Z = dz/d(x, u) = -H_z^-1 [H_x H_u] written into ``Z`` (shape (nz, nx + nu)); H_z
    factorised into (S, LU, piv) from its values ``hz``.  Dense A, B, F_z and Z: for
    the systems the dense solver serves (the sparse ones: :mod:`etadesign.fast.compile`)."""
    A[:, :] = 0.0
    B[:, :] = 0.0
    Z[:, :] = 0.0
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
    if fac_factor(hz, S, LU, piv, fst) != FAC_OK:
        return False
    col = np.empty(nz)
    for j in range(nx + nu):
        nonzero = False
        for i in range(nz):
            col[i] = H[i, j]
            nonzero = nonzero or col[i] != 0.0
        if not nonzero:
            continue
        fac_solve(S, LU, piv, col)
        for k in range(nz):
            Z[k, j] = -col[k]
        for i in range(nx):
            acc = 0.0
            for k in range(nz):
                acc += Fz[i, k] * col[k]
            if j < nx:
                A[i, j] -= acc
            else:
                B[i, j - nx] -= acc
    return True


@_jit
def jac_total(fv, hv, hz, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c, hx_r, hx_c, hu_r, hu_c,
              nx, nu, nz, A, B, S, LU, piv, fst):  # pragma: no cover - compiled
    """A = F_x - F_z H_z^-1 H_x and B = F_u - F_z H_z^-1 H_u from the sparse values."""
    return jac_total_z(fv, hv, hz, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c, hx_r, hx_c, hu_r,
                       hu_c, nx, nu, nz, A, B, S, LU, piv, fst, np.empty((nz, nx + nu)))


@_jit
def rows(hcode, hconst, jcode, jconst, code, consts, X, U, w, nu, z_off, nz, ok_idx,
         z_start, tol, maxit, nx, nout, out, S, LU, piv, fst):  # pragma: no cover
    """A program row by row (flattened X, U, out), the algebraic unknowns solved per row;
    returns the number of rows whose solve failed, or ``-1 - row`` when a pivot of the
    static sparse order failed at ``row`` (rows before it are done)."""
    nrow = out.shape[0] // max(nout, 1)
    res = np.empty(nout)
    fails = 0
    for row in range(nrow):
        for i in range(nu):
            w[i] = U[row * nu + i]
        x = X[row * nx:(row + 1) * nx].copy()
        it, err = solve_z(hcode, hconst, jcode, jconst, x, w, z_off, nz, ok_idx, z_start,
                          tol, maxit, S, LU, piv, fst)
        if not err <= tol:
            if fst[1] == FAC_PIVOT:
                return -1 - row
            fails += 1
        tape_vm(code, consts, x, w, res)
        for i in range(nout):
            out[row * nout + i] = res[i]
    return fails


# --------------------------------------------------------------------------- Euler-Maruyama
@_jit
def lu_compress(LU, lrow, lcol, lval, uptr, ucol, uval, udiag):  # pragma: no cover
    """The nonzeros of the factors of :func:`lu_factor`: L (strictly lower, row order)
    as triplets, U (strictly upper) by rows with its diagonal apart; returns nnz(L)."""
    n = LU.shape[0]
    nl = 0
    for i in range(n):
        for j in range(i):
            if LU[i, j] != 0.0:
                lrow[nl] = i
                lcol[nl] = j
                lval[nl] = LU[i, j]
                nl += 1
    m = 0
    for i in range(n):
        uptr[i] = m
        for j in range(i + 1, n):
            if LU[i, j] != 0.0:
                ucol[m] = j
                uval[m] = LU[i, j]
                m += 1
        udiag[i] = LU[i, i]
    uptr[n] = m
    return nl


@_jit
def lu_solve_compressed(piv, nl, lrow, lcol, lval, uptr, ucol, uval, udiag,
                        b):  # pragma: no cover - compiled
    """:func:`lu_solve` on the factors kept by :func:`lu_compress` (only their nonzeros)."""
    n = b.shape[0]
    apply_pivots(piv, b)
    for e in range(nl):
        b[lrow[e]] -= lval[e] * b[lcol[e]]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for e in range(uptr[i], uptr[i + 1]):
            s -= uval[e] * b[ucol[e]]
        b[i] = s / udiag[i]


@_jit
def euler_maruyama_loop(rhs_code, rhs_c, jac_code, jac_c, has_alg, h_code, h_c, hz_code,
                        hz_c, hj_code, hj_c, nz, z_off, ok_idx, z_start, tol, maxit, fx_r,
                        fx_c, fu_r, fu_c, fz_r, fz_c, hx_r, hx_c, hu_r, hu_c, x0, w, nu,
                        umean, in_idx, a_ou, b_ou, st_idx, st_sig, noise, dt, n_steps,
                        theta, jac_every, keep, Xs, Us, S, LU_z, piv_z, fst, predict,
                        counts):  # pragma: no cover - compiled
    """The semi-implicit Euler-Maruyama loop (:mod:`etadesign.fast.compiled_em`).

    ``predict``: start each network solve from the first-order prediction
    z_n + Z_x (x_n - x_{n-1}) + Z_u (u_n - u_{n-1}) (Z = dz/d(x, u) of the last Jacobian
    refresh) instead of z_{n-1}.  ``counts[0]`` receives the iterations of the network
    solves (chord and Newton steps; one residual evaluation each, plus one per solve).
    ``(S, LU_z, piv_z, fst)``: the factors of H_z (:func:`fac_factor`); a failed solve
    with ``fst[1] == FAC_PIVOT`` ends the loop (returned as a failure at that step).
    """
    nx = x0.shape[0]
    n_in = in_idx.shape[0]
    n_st = st_idx.shape[0]
    x = x0.copy()
    eta = np.zeros(n_in)
    u = umean.copy()
    f = np.empty(nx)
    fv = np.empty(fx_r.shape[0] + fu_r.shape[0] + fz_r.shape[0])
    hv = np.empty(max(hx_r.shape[0] + hu_r.shape[0], 1))
    hz = np.empty(max(S[2], 1))
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nu))
    LU = np.eye(nx)
    piv = np.zeros(nx, dtype=np.int64)
    lrow = np.empty(nx * nx, dtype=np.int64)
    lcol = np.empty(nx * nx, dtype=np.int64)
    lval = np.empty(nx * nx)
    uptr = np.empty(nx + 1, dtype=np.int64)
    ucol = np.empty(nx * nx, dtype=np.int64)
    uval = np.empty(nx * nx)
    udiag = np.empty(nx)
    nl = 0
    Z = np.zeros((max(nz, 1), nx + nu))
    z_prev = np.zeros(max(nz, 1))
    x_prev = x0.copy()
    u_prev = umean.copy()
    have_prev = False
    dW = np.zeros(nx)
    dx = np.empty(nx)
    slot = 0
    n_jac = 0
    n_fail = 0
    n_it = 0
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
        for i in range(nu):
            w[i] = u[i]
        if has_alg:
            if predict and have_prev:
                for r in range(nz):
                    acc = z_prev[r]
                    for j in range(nx):
                        acc += Z[r, j] * (x[j] - x_prev[j])
                    for j in range(nu):
                        acc += Z[r, nx + j] * (u[j] - u_prev[j])
                    w[z_off + r] = acc
            it, err = solve_z(h_code, h_c, hz_code, hz_c, x, w, z_off, nz, ok_idx,
                              z_start, tol, maxit, S, LU_z, piv_z, fst)
            n_it += it
            if not err <= tol:
                n_fail += 1
                if fst[1] == FAC_PIVOT:
                    counts[0] = n_it
                    return k + 1, n_jac, n_fail
        tape_vm(rhs_code, rhs_c, x, w, f)
        if k % jac_every == 0:
            tape_vm(jac_code, jac_c, x, w, fv)
            if has_alg:
                tape_vm(hj_code, hj_c, x, w, hv)
                tape_vm(hz_code, hz_c, x, w, hz)
                if not jac_total_z(fv, hv, hz, fx_r, fx_c, fu_r, fu_c, fz_r, fz_c, hx_r,
                                   hx_c, hu_r, hu_c, nx, nu, nz, A, B, S, LU_z, piv_z, fst,
                                   Z):
                    counts[0] = n_it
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
                counts[0] = n_it
                return k + 1, n_jac, n_fail
            nl = lu_compress(LU, lrow, lcol, lval, uptr, ucol, uval, udiag)
            n_jac += 1
        if has_alg:
            for r in range(nz):
                z_prev[r] = w[z_off + r]
            for j in range(nx):
                x_prev[j] = x[j]
            for j in range(nu):
                u_prev[j] = u[j]
            have_prev = True
        for i in range(nx):
            dx[i] = dt * f[i] + dW[i]
        lu_solve_compressed(piv, nl, lrow, lcol, lval, uptr, ucol, uval, udiag, dx)
        finite = True
        for i in range(nx):
            x[i] += dx[i]
            if not np.isfinite(x[i]):
                finite = False
        if not finite:
            counts[0] = n_it
            return k + 1, n_jac, n_fail
        for i in range(nu):
            u[i] = umean[i]
        for j in range(n_in):
            eta[j] = a_ou[j] * eta[j] + b_ou[j] * noise[k, n_st + j]
            u[in_idx[j]] += eta[j]
    counts[0] = n_it
    return -1, n_jac, n_fail


#: Every kernel by name.
KERNELS = {"tape_vm": tape_vm, "lu_factor": lu_factor, "lu_solve": lu_solve,
           "max_abs": max_abs, "newton": newton, "solve_z": solve_z, "jac_total": jac_total,
           "rows": rows, "euler_maruyama_loop": euler_maruyama_loop,
           "jac_total_z": jac_total_z, "lu_compress": lu_compress,
           "lu_solve_compressed": lu_solve_compressed, "apply_pivots": apply_pivots,
           "lu_symbolic": lu_symbolic, "sparse_factor": sparse_factor,
           "sparse_solve": sparse_solve, "fac_factor": fac_factor, "fac_solve": fac_solve,
           "fac_solve_rows": fac_solve_rows, "_grow": _grow}


# --------------------------------------------------------------------------- caching
def _enable_cache() -> str | None:
    """Switch numba's disk cache on for every kernel; returns its directory (None: off).

    numba picks a dispatcher's cache directory when caching is enabled on it (from
    ``numba.config.CACHE_DIR`` if set, else beside the source file): the directory is set
    for that moment only, so other numba users in the process keep their own setting.
    """
    if numba is None or not all(hasattr(d, "enable_caching") for d in KERNELS.values()):
        return None                     # no numba, or NUMBA_DISABLE_JIT: plain functions
    from etadesign.fast.cache import cache_enabled, numba_cache_dir

    if not cache_enabled():
        return None
    previous = numba.config.CACHE_DIR
    target = previous or str(numba_cache_dir())
    try:
        numba.config.CACHE_DIR = target
        for disp in KERNELS.values():
            disp.enable_caching()
    except (OSError, RuntimeError):     # no writable location: compile in memory
        for disp in KERNELS.values():
            disp._cache = numba.core.caching.NullCache()
        return None
    finally:
        numba.config.CACHE_DIR = previous
    return target


_CACHE_LOCATION = _enable_cache()


def numba_cache_location() -> str | None:
    """Directory of numba's cache of these kernels in this process (None: in memory only)."""
    return _CACHE_LOCATION
