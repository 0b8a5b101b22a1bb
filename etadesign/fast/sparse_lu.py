r"""The factor structures of the algebraic Jacobian :math:`H_z = \partial h/\partial z`.

The compiled engine solves :math:`h(x, u, z) = 0` for the algebraic unknowns by Newton's
method and chord steps (:mod:`etadesign.fast.algebraic`), and eliminates :math:`z` from
the Jacobians with the same factors (:math:`dz/dx = -H_z^{-1} H_x`).  :math:`H_z` is
compiled as its structural nonzeros only, in a CSC pattern; its factors are held in three
arrays the compiled kernels read (:mod:`etadesign.fast.kernels`): an integer structure
``S``, the factor values ``LU`` and the dense pivots ``piv``.  Two kinds:

* **dense** (``nz < SPARSE_NZ_MIN``): the values are scattered into an ``nz x nz`` array
  and factorised by LU with partial pivoting (:func:`~etadesign.fast.kernels.lu_factor`);
* **sparse**: :math:`B = P_r H_z P_c = L U` with the row and column orders chosen once,
  by SuperLU (``scipy.sparse.linalg.splu``: COLAMD column order, partial pivoting) on the
  values at the first factorisation; the structure of L and U without pivoting
  (:func:`~etadesign.fast.kernels.lu_symbolic`, the fill of that order) is computed then
  too, and every later factorisation is numeric only, in compiled code, in that order
  (:func:`~etadesign.fast.kernels.sparse_factor`, left-looking by columns).  Each pivot is
  checked against the largest entry below it in its column, the entry partial pivoting
  would take: below :data:`etadesign.fast.kernels.PIVOT_TOL` (0.01) of it the order is
  stale, and it is chosen again
  by SuperLU at the point where it failed (:func:`analyse`; counted as a fallback).

The crossover ``SPARSE_NZ_MIN`` was measured (``benchmarks/bench_sparse.py``, a nodal
ladder network, one Newton step: residual, Jacobian tape, factorisation and solve):
see its value's comment.

Layout of ``S`` (int64): a header of :data:`etadesign.fast.kernels.FAC_HEADER` words,
``[kind, n, nnz(H_z), ordered, nnz(L), nnz(U) - n, offsets...]``, then the pattern's rows
and columns (CSC order) and, for the sparse kind, H_z's column pointers, each entry's row
in B, the column and row orders, and L's and U's column structures.  ``LU`` holds
``n * n`` values (dense) or L's, U's off-diagonal and U's diagonal values (sparse).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sps
from scipy.sparse.linalg import splu

__all__ = ["SPARSE_NZ_MIN", "LU_KINDS", "Factors", "dense_factors", "sparse_factors",
           "analyse", "ORDERINGS"]

#: Algebraic unknowns from which the sparse LU serves (below: the dense one).  Measured on
#: the nodal networks of ``benchmarks/bench_sparse.py`` (loaded 2-core machine): one
#: factorisation and solve break even at nz = 20 (3.5 + 1.4 us dense, 4.0 + 1.2 us sparse),
#: a whole Newton step of the compiled ladder (residual and H_z tapes included) at nz = 20-30
#: (17 us both at 20; 12.0 against 9.9 us at 30, 16.4 against 14.8 us at 40, 30.7 against
#: 17.8 us at 60).  The dense LU skips the zeros of the pivot rows, so it stays close below.
SPARSE_NZ_MIN = 32
#: The kinds of factors: ``"auto"`` chooses by ``SPARSE_NZ_MIN``.
LU_KINDS = ("auto", "dense", "sparse")
#: Column orders SuperLU may choose the sparse order with (``splu(permc_spec=...)``).
ORDERINGS = ("COLAMD", "MMD_AT_PLUS_A", "MMD_ATA", "NATURAL")

_O_HR, _O_HC, _O_APTR, _O_BROW, _O_PC, _O_PR, _O_LPTR, _O_LROW, _O_UPTR, _O_UROW = range(6, 16)


@dataclass
class Factors:
    """The arrays the compiled solver reads and writes (module docstring).

    Attributes
    ----------
    kind : {"dense", "sparse"}
    S : ndarray of int64
        The structure.
    LU : ndarray of float64
        The factor values.
    piv : ndarray of int64
        Row interchanges of the dense LU (unused by the sparse one).
    fst : ndarray of int64
        ``[factors valid, last code, factorisations, pivot failures]`` (written by
        :func:`etadesign.fast.kernels.fac_factor`).
    nnz_lu : int
        Stored factor entries (``n * n`` dense; nnz(L) + nnz(U) sparse, 0 before the order
        is chosen).
    """

    kind: str
    S: np.ndarray
    LU: np.ndarray
    piv: np.ndarray
    fst: np.ndarray
    nnz_lu: int = 0

    @property
    def ordered(self) -> bool:
        """Whether the factors can be computed (dense, or the sparse order chosen)."""
        return self.kind == "dense" or bool(self.S[3])

    def copy(self) -> Factors:
        """Independent arrays of the same state."""
        return Factors(self.kind, self.S.copy(), self.LU.copy(), self.piv.copy(),
                       self.fst.copy(), self.nnz_lu)


def _kernels():
    """:mod:`etadesign.fast.kernels`, imported on first use (it fixes numba's cache location
    when imported)."""
    from etadesign.fast import kernels

    return kernels


def _header(kind: int, pattern: sps.csc_matrix) -> tuple[np.ndarray, list[np.ndarray]]:
    n = pattern.shape[0]
    if pattern.shape != (n, n):
        raise ValueError(f"sparse_lu: H_z pattern must be square, got {pattern.shape}")
    rows = pattern.indices.astype(np.int64)
    cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(pattern.indptr))
    head = np.zeros(_kernels().FAC_HEADER, dtype=np.int64)
    head[0], head[1], head[2] = kind, n, pattern.nnz
    return head, [rows, cols]


def _pack(head: np.ndarray, segments: list[np.ndarray]) -> np.ndarray:
    off = head.size
    for k, seg in enumerate(segments):
        head[_O_HR + k] = off
        off += seg.size
    return np.concatenate([head, *[np.asarray(s, dtype=np.int64) for s in segments]])


def _state() -> np.ndarray:
    return np.zeros(4, dtype=np.int64)


def dense_factors(pattern: sps.csc_matrix) -> Factors:
    """Dense factors of an ``n x n`` H_z with this CSC pattern."""
    head, segs = _header(0, pattern)
    n = pattern.shape[0]
    return Factors("dense", _pack(head, segs), np.eye(max(n, 1)).ravel()[:n * n].copy(),
                   np.zeros(max(n, 1), dtype=np.int64), _state(), n * n)


def sparse_factors(pattern: sps.csc_matrix) -> Factors:
    """Sparse factors of H_z with this CSC pattern, before their order is chosen
    (:func:`analyse` chooses it; until then a factorisation returns ``FAC_PIVOT``)."""
    head, segs = _header(1, pattern)
    n = pattern.shape[0]
    return Factors("sparse", _pack(head, segs), np.zeros(0),
                   np.zeros(max(n, 1), dtype=np.int64), _state(), 0)


def analyse(fac: Factors, pattern: sps.csc_matrix, values: np.ndarray, *,
            ordering: str = "COLAMD") -> bool:
    """Choose the sparse order at the values ``values`` of ``pattern`` (SuperLU) and store
    it, with the structure of its factors, in ``fac`` (module docstring).

    Returns False (``fac`` unchanged) if SuperLU finds H_z singular there.
    """
    if fac.kind != "sparse":
        raise ValueError(f"analyse: parameter 'fac' is {fac.kind!r} factors; accepted: sparse")
    if ordering not in ORDERINGS:
        raise ValueError(f"analyse: parameter 'ordering' = {ordering!r}; accepted: {ORDERINGS}")
    n = pattern.shape[0]
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (pattern.nnz,):
        raise ValueError(f"analyse: parameter 'values' has shape {values.shape}, expected "
                         f"({pattern.nnz},)")
    A = sps.csc_matrix((values, pattern.indices, pattern.indptr), shape=(n, n))
    if not np.all(np.isfinite(values)):
        return False
    try:
        lu = splu(A, permc_spec=ordering)
    except RuntimeError:                         # exactly singular
        return False
    # Pr A Pc = L U with Pr[perm_r[i], i] = 1 and Pc[i, perm_c[i]] = 1 (scipy's convention):
    # row k of B is row pr[k] of A, column k of B is column pc[k] of A
    pr = np.argsort(lu.perm_r).astype(np.int64)
    pc = np.argsort(lu.perm_c).astype(np.int64)
    pinv = np.empty(n, dtype=np.int64)
    pinv[pr] = np.arange(n, dtype=np.int64)
    brow = pinv[pattern.indices]                  # each entry's row in B
    aptr = pattern.indptr.astype(np.int64)
    # B's columns in CSC: column j of B is column pc[j] of A, rows mapped
    counts = np.diff(aptr)[pc]
    bptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=bptr[1:])
    bidx = np.concatenate([brow[aptr[c]:aptr[c + 1]] for c in pc]) if n else \
        np.zeros(0, dtype=np.int64)
    lptr, lrow, uptr, urow = _kernels().lu_symbolic(n, bptr, bidx.astype(np.int64))
    head, segs = _header(1, pattern)
    head[3], head[4], head[5] = 1, lrow.size, urow.size
    segs += [aptr, brow, pc, pr, lptr, lrow, uptr, urow]
    fac.S = _pack(head, segs)
    fac.LU = np.zeros(lrow.size + urow.size + n)
    fac.nnz_lu = int(lrow.size + urow.size + n)
    fac.fst[0] = 0                                # no valid factors of the new order yet
    return True
