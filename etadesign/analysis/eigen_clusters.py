r"""Eigen-decomposition with numerical clusters: eigenvalues, participation factors,
condition numbers.

For :math:`\dot x = A x` with :math:`A V = V\Lambda` and :math:`W = V^{-1}`, the
participation factors of mode :math:`i` are :math:`p_{ki} = |v_{ki} w_{ik}|`, normalised
to sum 1 (the diagonal of the spectral projector :math:`P_i = v_i w_i`), computed here
from LAPACK's left and right eigenvectors; :mod:`etadesign.analysis.modes` builds the
mode table from them.

Repeated and defective eigenvalues
----------------------------------
When :math:`A` is defective (a Jordan
block) or nearly so, :math:`V` is singular or ill-conditioned and
:math:`V^{-1}` is meaningless or inaccurate; when an eigenvalue is repeated
but semisimple, the individual eigenvectors, and hence the per-mode
participation factors, are not unique. In both cases the computed
eigenvalues of the group are numerically indistinguishable (they differ by
less than their perturbation sensitivity). :func:`modal_decomposition` detects such
clusters and reports for each member the participation factors of the
*invariant subspace* of the whole cluster, computed from the spectral
projector :math:`P = X Y^H` (ordered Schur form and a Sylvester equation,
no inversion of :math:`V`); the cluster's eigenvalue is replaced by the
cluster mean, which is well-conditioned even when the individual computed
eigenvalues are not. A ``UserWarning`` names the affected eigenvalues, one
warning per cluster. For a simple eigenvalue the projector reduces to
:math:`v_i w_i`, i.e. the definition above.

Functions
---------
modal_decomposition
    Eigenvalues, participation factors, cluster sizes, defective flags, condition
    numbers and the warning texts.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = ["modal_decomposition"]

_EPS = float(np.finfo(float).eps)

# Eigenvalues i, j are merged into one cluster when |l_i - l_j| is below
# _LINK_FACTOR * n * eps * ||A||_F * max(kappa_i, kappa_j, 1), capped at
# _CLUSTER_CAP * ||A||_F (the cap lets Jordan blocks of order up to about 3,
# whose computed eigenvalues split by ~eps^(1/m) ||A||, be merged, while
# genuinely distinct eigenvalues are kept apart).
_LINK_FACTOR = 10.0
_CLUSTER_CAP = _EPS**0.25

# Simple eigenvalues with a condition number above this get a warning.
_KAPPA_WARN = 1e8


class _Clusters:
    """Union-find over eigenvalue indices."""

    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, i: int, j: int) -> None:
        ri, rj = self.find(i), self.find(j)
        if ri != rj:
            self.parent[max(ri, rj)] = min(ri, rj)

    def groups(self) -> list[list[int]]:
        out: dict[int, list[int]] = {}
        for i in range(len(self.parent)):
            out.setdefault(self.find(i), []).append(i)
        return list(out.values())


def _condition_numbers(vl: np.ndarray, vr: np.ndarray) -> np.ndarray:
    r"""Eigenvalue condition numbers, robust to repeated eigenvalues.

    Two estimates are combined: :math:`1/|y_i^H x_i|` from the unit left and
    right eigenvectors of LAPACK (exact for simple eigenvalues, meaningless
    for repeated ones), and :math:`\|e_i^T V^{-1}\|` with unit columns of
    :math:`V` (well defined for a semisimple repeated eigenvalue, infinite or
    huge when :math:`V` is singular). The smaller one is used.
    """
    with np.errstate(all="ignore"):
        dots = np.abs(np.sum(vl.conj() * vr, axis=0))
        k_lapack = np.where(dots > 0, 1.0 / np.where(dots > 0, dots, 1.0), np.inf)
        try:
            W = np.linalg.inv(vr)
            k_inv = np.sqrt(np.sum(np.abs(W) ** 2, axis=1))
            k_inv = np.where(np.isfinite(k_inv), k_inv, np.inf)
        except np.linalg.LinAlgError:
            k_inv = np.full(vr.shape[1], np.inf)
    return np.minimum(k_lapack, k_inv)


def _cluster_projector_diagonal(A: np.ndarray, lam: np.ndarray, idx: list[int]) -> np.ndarray:
    r"""Diagonal of the spectral projector onto the invariant subspace of ``lam[idx]``.

    With the ordered complex Schur form :math:`A = Q T Q^H`,
    :math:`T = \begin{bmatrix} T_{11} & T_{12} \\ 0 & T_{22}\end{bmatrix}`,
    the cluster's eigenvalues in :math:`T_{11}`, the projector is
    :math:`P = Q \begin{bmatrix} I & -Y \\ 0 & 0\end{bmatrix} Q^H` with
    :math:`T_{11} Y - Y T_{22} = -T_{12}`.
    """
    n = A.shape[0]
    k = len(idx)
    if k == n:
        return np.ones(n, dtype=complex)
    members = lam[idx]
    centre = members.mean()
    radius = float(np.max(np.abs(members - centre)))
    others = np.delete(lam, idx)
    gap = float(np.min(np.abs(others - centre))) if others.size else math.inf
    # select by proximity to the centre, halfway between the cluster and the rest
    limit = radius + 0.5 * max(gap - radius, 0.0)

    def select(x: complex) -> bool:
        return abs(x - centre) <= limit

    T, Q, sdim = scipy.linalg.schur(A.astype(complex), output="complex", sort=select)
    if sdim != k:
        raise np.linalg.LinAlgError(
            f"ordered Schur form selected {sdim} eigenvalues instead of {k}"
        )
    Y = scipy.linalg.solve_sylvester(T[:k, :k], -T[k:, k:], -T[:k, k:])
    M = Q[:, :k].conj().T - Y @ Q[:, k:].conj().T
    return np.einsum("ra,ar->r", Q[:, :k], M)


def modal_decomposition(
    A: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Eigen-decomposition of ``A`` with numerically coincident eigenvalues clustered.

    Parameters
    ----------
    A : numpy.ndarray, shape (n, n)
        Finite real or complex square matrix.

    Returns
    -------
    (lam, part, sizes, defective, cond, notes)
        Eigenvalues (a cluster's members replaced by its mean), normalised participation
        factors (column i for eigenvalue i, summing to 1), cluster sizes, defective
        flags, condition numbers and warning texts (one per cluster or ill-conditioned
        eigenvalue).
    """
    n = A.shape[0]
    lam, vl, vr = scipy.linalg.eig(A, left=True, right=True)
    kappa = _condition_numbers(vl, vr)
    norm_a = float(np.linalg.norm(A, "fro"))
    base = _LINK_FACTOR * n * _EPS * norm_a
    cap = _CLUSTER_CAP * norm_a

    clusters = _Clusters(n)
    dist = np.abs(lam[:, None] - lam[None, :])
    kmax = np.maximum(np.maximum(kappa[:, None], kappa[None, :]), 1.0)
    with np.errstate(all="ignore"):
        link = dist <= np.minimum(cap, base * kmax)
    for i, j in zip(*np.nonzero(np.triu(link, 1)), strict=True):
        clusters.union(int(i), int(j))

    lam_out = lam.astype(complex).copy()
    part = np.zeros((n, n))
    sizes = np.ones(n, dtype=int)
    defective = np.zeros(n, dtype=bool)
    cond = kappa.copy()
    notes: list[str] = []
    real_matrix = A.dtype.kind != "c"
    for group in clusters.groups():
        if len(group) == 1:
            i = group[0]
            d = vr[:, i] * vl[:, i].conj()
            total = float(np.sum(np.abs(d)))
            if total > 0 and np.isfinite(total):
                part[:, i] = np.abs(d) / total
            else:  # cannot happen for a simple eigenvalue; keep a safe fallback
                group_d = _cluster_projector_diagonal(A, lam, group)
                part[:, i] = np.abs(group_d) / np.sum(np.abs(group_d))
            if kappa[i] > _KAPPA_WARN:
                notes.append(
                    f"eigenvalue {_fmt_complex(lam[i])} is ill-conditioned "
                    f"(condition number {kappa[i]:.1e}); its participation factors are "
                    "sensitive to perturbations of A"
                )
            continue
        members = lam[group]
        centre = complex(members.mean())
        if real_matrix and np.array_equal(
            np.sort_complex(members), np.sort_complex(members.conj())
        ):
            centre = complex(centre.real, 0.0)
        try:
            d = _cluster_projector_diagonal(A, lam, group)
            total = float(np.sum(np.abs(d)))
            if not (total > 0 and np.isfinite(total)):
                raise np.linalg.LinAlgError("degenerate projector")
            p = np.abs(d) / total
        except (np.linalg.LinAlgError, ValueError):
            with np.errstate(all="ignore"):
                d = np.abs(vr[:, group] * vl[:, group].conj()).sum(axis=1)
            p = d / d.sum() if d.sum() > 0 else np.full(n, 1.0 / n)
            notes.append(
                f"could not separate the invariant subspace of the eigenvalues near "
                f"{_fmt_complex(centre)}; their participation factors are approximate"
            )
        # numerically dependent eigenvectors <=> defective (Jordan structure)
        sv = np.linalg.svd(vr[:, group], compute_uv=False)
        is_defective = bool(sv[-1] <= math.sqrt(_EPS) * sv[0])
        for i in group:
            lam_out[i] = centre
            part[:, i] = p
            sizes[i] = len(group)
            defective[i] = is_defective
        kind = "defective (or nearly)" if is_defective else "repeated (semisimple)"
        notes.append(
            f"{len(group)} numerically coincident eigenvalues near {_fmt_complex(centre)} "
            f"are {kind}: their participation factors are those of their joint "
            "invariant subspace and the cluster mean is reported as the eigenvalue"
        )
    return lam_out, part, sizes, defective, cond, notes


def _fmt_complex(z: complex) -> str:
    z = complex(z)
    if z.imag == 0:
        return f"{z.real:.6g}"
    sign = "+" if z.imag > 0 else "-"
    return f"{z.real:.6g} {sign} j{abs(z.imag):.6g}"

