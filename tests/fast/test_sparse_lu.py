"""The sparse algebraic solver: factors of dh/dz, the nodal Newton solve and exact Jacobians.

Kernel level (no model): the static-order sparse LU (:mod:`etadesign.fast.sparse_lu`) against
LAPACK's dense solve on random nodal-like matrices (2 x 2 blocks on a random graph), its pivot
test (an order chosen at other values fails, and SuperLU's order at the values restores it),
singular and non-finite input.  Model level: the synthetic nodal ladder of
``tests/fast/nodal_ladder.py`` compiled, its network solved by the compiled Newton iteration
on dense and on sparse factors equal to the ladder's own numpy Newton solve (a dense Y and a
central-difference Jacobian, an independent oracle) to 1e-10 pu, and the exact Jacobians
equal to central differences (Richardson, row-relative 1e-7).
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
import scipy.sparse as sps

from etadesign.fast import compile_system, sparse_lu

from .nodal_ladder import ladder, ladder_system, nodal_matrix
from .test_compile import _central_fd, _row_rel


class _Kernels:
    """:mod:`etadesign.fast.kernels` on first use: importing it fixes numba's cache location,
    which the suite's fixture sets first (``tests/conftest.py``)."""

    def __getattr__(self, name: str):
        if name.startswith("_"):                 # pytest's collection probes: not a kernel
            raise AttributeError(name)
        from etadesign.fast import kernels

        return getattr(kernels, name)


kn = _Kernels()


# --------------------------------------------------------------------------- kernels
def _solve(fac: sparse_lu.Factors, A: sps.csc_matrix, b: np.ndarray) -> tuple[int, np.ndarray]:
    code = kn.fac_factor(A.data.copy(), fac.S, fac.LU, fac.piv, fac.fst)
    x = b.copy()
    if code == kn.FAC_OK:
        kn.fac_solve(fac.S, fac.LU, fac.piv, x)
    return code, x


@pytest.mark.parametrize("nb", [5, 40, 300])
def test_sparse_factors_solve_as_lapack(nb):
    A = nodal_matrix(nb, seed=nb)
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    ref = np.linalg.solve(A.toarray(), b)
    for kind in ("sparse", "dense"):
        fac = (sparse_lu.sparse_factors if kind == "sparse" else sparse_lu.dense_factors)(A)
        if kind == "sparse":
            assert not fac.ordered
            assert _solve(fac, A, b)[0] == kn.FAC_PIVOT      # no order chosen yet
            assert sparse_lu.analyse(fac, A, A.data)
        code, x = _solve(fac, A, b)
        assert code == kn.FAC_OK and fac.fst[0] == 1
        assert np.max(np.abs(x - ref)) <= 1e-12 * np.max(np.abs(ref))
        # several right-hand sides at once, as the Jacobian elimination solves them
        M = np.random.default_rng(2).standard_normal((3, A.shape[0]))
        ref_m = np.linalg.solve(A.toarray(), M.T).T
        kn.fac_solve_rows(fac.S, fac.LU, fac.piv, M)
        assert np.max(np.abs(M - ref_m)) <= 1e-12 * np.max(np.abs(ref_m))
        if kind == "dense":
            assert fac.nnz_lu == (2 * nb) ** 2
        elif nb >= 40:                          # the fill of a fill-reducing order
            assert fac.nnz_lu < 0.25 * (2 * nb) ** 2


def test_a_stale_order_fails_its_pivot_test_and_superlu_chooses_it_again():
    A = nodal_matrix(30, seed=3, lossy=0.0)       # lossless: G = 0 off the shunts
    b = np.ones(A.shape[0])
    # an order chosen where the diagonal dominates: the diagonal pivots, which at the true
    # values are the small G entries (|G| < 0.01 |B| below them)
    fake = np.where(A.indices == np.repeat(np.arange(A.shape[1]), np.diff(A.indptr)),
                    1e6, 1.0)
    fac = sparse_lu.sparse_factors(A)
    assert sparse_lu.analyse(fac, A, fake)
    code, _ = _solve(fac, A, b)
    assert code == kn.FAC_PIVOT and fac.fst[0] == 0 and fac.fst[3] == 1
    assert sparse_lu.analyse(fac, A, A.data)
    code, x = _solve(fac, A, b)
    assert code == kn.FAC_OK
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-12)


def test_singular_and_non_finite_h_z():
    A = nodal_matrix(6, seed=4)
    S = A.tolil()
    S[3, :] = 0.0                                  # an empty row: singular
    S = sps.csc_matrix(S)
    fac = sparse_lu.sparse_factors(A)
    assert not sparse_lu.analyse(fac, A, _values_in(A, S))
    assert not fac.ordered
    assert sparse_lu.analyse(fac, A, A.data)
    bad = A.data.copy()
    bad[0] = np.nan
    assert kn.fac_factor(bad, fac.S, fac.LU, fac.piv, fac.fst) == kn.FAC_SINGULAR
    dense = sparse_lu.dense_factors(A)
    assert kn.fac_factor(_values_in(A, S), dense.S, dense.LU, dense.piv, dense.fst) \
        == kn.FAC_SINGULAR
    with pytest.raises(ValueError, match="ordering"):
        sparse_lu.analyse(fac, A, A.data, ordering="AMD")
    with pytest.raises(ValueError, match="values"):
        sparse_lu.analyse(fac, A, A.data[:-1])


def _values_in(pattern: sps.csc_matrix, M: sps.spmatrix) -> np.ndarray:
    """``M``'s values at ``pattern``'s entries, in its CSC order."""
    rows = pattern.indices
    cols = np.repeat(np.arange(pattern.shape[1]), np.diff(pattern.indptr))
    return np.asarray(M.toarray()[rows, cols], dtype=float)


# --------------------------------------------------------------------------- the ladder
@cache
def _ladder(n: int, backend: str = "auto", lossless: bool = False):
    data = ladder(n, lossless=lossless)
    return data, compile_system(ladder_system(data), backend=backend)


def _oracle_z(data, x, u) -> np.ndarray:
    V = data.solve(x, u)
    return np.column_stack([V.real, V.imag]).ravel()


def _solved_z(fs, x, u) -> np.ndarray:
    alg = fs.algebraic
    fs.rhs(x, u)
    assert alg.w[alg.ok_idx] == 1.0
    return alg.w[alg.z_off:alg.z_off + alg.nz].copy()


@pytest.mark.parametrize("n", [10, 20])
def test_ladder_network_solve_equals_the_numpy_newton(n):
    data, fs = _ladder(n)
    alg = fs.algebraic
    assert alg.nz == 2 * n and fs.stats.nnz_hz == alg.hz_pattern.nnz < (2 * n) ** 2 // 2
    assert alg.lu_kind == ("sparse" if 2 * n >= sparse_lu.SPARSE_NZ_MIN else "dense")
    rng = np.random.default_rng(n)
    for k in range(3):
        x = data.x0(seed=k)
        u = np.array([rng.uniform(0, 0.2), rng.uniform(-0.1, 0.1)])
        ref = _oracle_z(data, x, u)
        for kind in ("dense", "sparse"):
            alg.set_lu(kind)
            alg.seed(alg.z_start)
            z = _solved_z(fs, x, u)
            assert np.max(np.abs(z - ref)) <= 1e-10, kind
            st = alg.solver_stats()
            assert st["lu"] == kind and st["factorisations"] >= 1 and st["failures"] == 0
            if kind == "sparse":
                assert 0 < st["nnz_lu"] < (2 * n) ** 2 and st["splu_solves"] == 0
    alg.set_lu("auto")


def test_ladder_solve_without_numba_calls_newton_solve_on_the_sparse_h_z():
    data, fs = _ladder(10, backend="numpy")
    alg = fs.algebraic
    x, u = data.x0(seed=5), np.array([0.1, 0.05])
    for kind in ("dense", "sparse"):
        alg.set_lu(kind)
        alg.seed(alg.z_start)
        assert np.max(np.abs(_solved_z(fs, x, u) - _oracle_z(data, x, u))) <= 1e-10


@pytest.mark.parametrize("n", [10, 20])
def test_ladder_jacobians_equal_central_differences(n):
    data, fs = _ladder(n)
    alg = fs.algebraic
    x, u = data.x0(seed=7), np.array([0.05, 0.02])
    for kind in ("dense", "sparse"):
        alg.set_lu(kind)
        A, B = fs.linearize(x, u)
        A_fd = _central_fd(lambda xx: fs.rhs(xx, u), x)
        B_fd = _central_fd(lambda uu: fs.rhs(x, uu), u)
        assert _row_rel(A, A_fd) <= 1e-7, kind
        assert _row_rel(B, B_fd) <= 1e-7, kind
        # nothing off the pattern; the term through z reaches every machine
        assert not np.any(A[fs.jac_pattern_x.toarray() == 0])
        assert np.count_nonzero(A) > 2 * data.mbus.size
    alg.set_lu("auto")


def test_a_stale_order_in_the_ladder_solve_is_chosen_again():
    data, fs = _ladder(12, lossless=True)
    alg = fs.algebraic
    alg.set_lu("sparse")
    p = alg.hz_pattern
    diag = p.indices == np.repeat(np.arange(p.shape[1]), np.diff(p.indptr))
    assert sparse_lu.analyse(alg.fac, p, np.where(diag, 1e6, 1.0))   # diagonal pivots
    x, u = data.x0(seed=2), np.zeros(2)
    z = _solved_z(fs, x, u)
    st = alg.solver_stats()
    assert st["pivot_failures"] >= 1 and st["reorders"] >= 1 and st["failures"] == 0
    assert np.max(np.abs(z - _oracle_z(data, x, u))) <= 1e-10
    alg.set_lu("auto")


def test_ladder_outputs_along_a_trajectory_and_the_compiled_em_loop_on_sparse_factors():
    from etadesign.fast.compiled_em import run_compiled_em

    data, fs = _ladder(20)
    alg = fs.algebraic
    rng = np.random.default_rng(3)
    X = np.column_stack([data.x0(seed=k) for k in range(4)])
    U = rng.uniform(0, 0.1, (2, 4))
    runs = {}
    for kind in ("dense", "sparse"):
        alg.set_lu(kind)
        Y = fs.out_many(X, U)
        Y1 = np.column_stack([fs.out(X[:, k], U[:, k]) for k in range(4)])
        np.testing.assert_allclose(Y, Y1, rtol=0, atol=1e-11)
        alg.seed(alg.z_start)
        n = 200
        noise = rng.standard_normal((n, 2)) if kind == "dense" else runs["noise"]
        runs["noise"] = noise
        Xs, _, failed, n_jac, n_fail, _ = run_compiled_em(
            fs, data.x0(), np.zeros(2), np.array([0, 1]), np.full(2, 0.99), np.full(2, 0.01),
            np.zeros(0, np.int64), np.zeros(0), noise, 1e-3, n, 0.5, 10,
            np.ones(n + 1, dtype=bool))
        assert failed == -1 and n_fail == 0 and n_jac == n // 10
        runs[kind] = Xs
    np.testing.assert_allclose(runs["sparse"], runs["dense"], rtol=0, atol=1e-9)
    alg.set_lu("auto")


@pytest.mark.slow
def test_a_200_bus_ladder_solve_and_jacobian():
    """The sparse solve equals SuperLU's Newton (``newton_solve`` on the sparse H_z) and the
    dense factors' solve to 1e-10 pu (the numpy oracle's own residual: 1e-12 at both); the
    exact Jacobian equals central differences column by column."""
    from etadesign.plants.network_trace import newton_solve

    data, fs = _ladder(200)
    alg = fs.algebraic
    assert alg.lu_kind == "sparse"
    x, u = data.x0(seed=1), np.array([0.05, 0.0])
    z = _solved_z(fs, x, u)
    V = z[0::2] + 1j * z[1::2]
    assert np.max(np.abs(data.residual(V, x, u))) <= 1e-11
    w = alg.w.copy()
    o, nz = alg.z_off, alg.nz

    def h(zz):
        w[o:o + nz] = zz
        out = np.empty(nz)
        alg.h_kernel(x, w, out)
        return out

    def h_z(zz):
        w[o:o + nz] = zz
        return alg.hz_matrix(x, w)

    z_ref, _, err = newton_solve(h, h_z, alg.z_start.copy())
    assert err <= 1e-12 and np.max(np.abs(z - z_ref)) <= 1e-10
    alg.set_lu("dense")
    alg.seed(alg.z_start)
    assert np.max(np.abs(_solved_z(fs, x, u) - z)) <= 1e-10
    alg.set_lu("sparse")
    A = fs.jac_x(x, u)
    for c in np.random.default_rng(0).choice(fs.nx, 8, replace=False):
        e = np.zeros(fs.nx)
        e[c] = 1.0
        h_ = 1e-5
        fd = (fs.rhs(x + h_ * e, u) - fs.rhs(x - h_ * e, u)) / (2 * h_)
        assert np.max(np.abs(A[:, c] - fd)) <= 1e-6 * max(1.0, np.max(np.abs(fd)))
    alg.set_lu("auto")
