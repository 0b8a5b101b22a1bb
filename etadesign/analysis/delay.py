r"""Spectral analysis of linear time-invariant systems with discrete delays.

The systems treated here are the retarded delay differential equations

.. math::

    \dot x(t) = A_0 x(t) + \sum_{i=1}^{m} A_i\, x(t - \tau_i),
    \qquad x(t) \in \mathbb{C}^n,\ \tau_i \ge 0,

whose characteristic matrix is

.. math::

    \Delta(s) = s I - A_0 - \sum_{i=1}^{m} A_i e^{-s \tau_i}.

The characteristic roots (the solutions of :math:`\det\Delta(s) = 0`) are
the eigenvalues of the infinitesimal generator of the solution semigroup on
the space of initial functions over :math:`[-\tau_{\max}, 0]`. There are
infinitely many of them (unless the delayed terms are degenerate), but only
finitely many in any right half-plane, so "the rightmost roots" is a
well-defined finite set.

Functions
---------
delay_eigenvalues
    Rightmost characteristic roots: Chebyshev collocation of the
    infinitesimal generator (the method of Breda, Maset and Vermiglio, 2005)
    followed by Newton refinement on the characteristic equation.
pade_delay_eigenvalues
    Eigenvalues of the finite-dimensional model obtained by replacing each
    delay with a Padé approximation (``control.pade``).
pade_convergence
    Distance of the rightmost Padé roots to the exact roots, per order.
delay_frequency_response
    Frequency response of an LTI system in series with an exact delay
    :math:`e^{-j\omega\tau}`, as a ``control.FrequencyResponseData``.
stability_boundary_scalar
    Closed-form critical delay of :math:`\dot x = a x + b x(t-\tau)`.

References
----------
D. Breda, S. Maset and R. Vermiglio, "Pseudospectral differencing methods
for characteristic roots of delay differential equations", SIAM Journal on
Scientific Computing 27(2), 2005, pp. 482-495.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.signal

__all__ = [
    "PadeConvergence",
    "as_delay",
    "delay_eigenvalues",
    "delay_frequency_response",
    "pade_convergence",
    "pade_delay_eigenvalues",
    "stability_boundary_scalar",
]

# Largest |Re(s)| * tau for which exp(-s tau) is evaluated during Newton
# iterations; beyond it the iterate has left any region of interest and the
# candidate is abandoned (this also keeps exp() from overflowing).
_EXP_LIMIT = 600.0

# Limits for the automatic choice of the number of collocation nodes.
_MIN_NODES = 16
_MAX_NODES = 1000
_MAX_GENERATOR_SIZE = 2400

# A characteristic root is "resolved" by the discretisation when a
# discretisation eigenvalue lies within this relative distance of it.
_RESOLVED_RTOL = 1e-6


# ---------------------------------------------------------------------------
# input validation
# ---------------------------------------------------------------------------


def _as_matrix(value: Any, name: str, n: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite square 2-D float or complex array."""
    try:
        arr = np.asarray(value)
    except Exception as exc:
        raise TypeError(f"{name} must be a numeric square matrix, got {value!r}") from exc
    if arr.dtype == bool or not (
        np.issubdtype(arr.dtype, np.number) and arr.dtype.kind in "iufc"
    ):
        raise TypeError(
            f"{name} must be a numeric (real or complex) square matrix, "
            f"got dtype {arr.dtype} from {value!r}"
        )
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise ValueError(
            f"{name} must be a non-empty square 2-D matrix, got shape {arr.shape}"
        )
    if n is not None and arr.shape != (n, n):
        raise ValueError(
            f"{name} must have the same shape as A0, i.e. ({n}, {n}), got shape {arr.shape}"
        )
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        idx = tuple(int(k) for k in bad[0])
        raise ValueError(
            f"{name} must have only finite entries, got {arr[idx]!r} at index {idx}"
        )
    dtype = complex if arr.dtype.kind == "c" else float
    return np.array(arr, dtype=dtype)


def as_delay(value: Any, name: str) -> float:
    """Return ``value`` as a finite float >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
            value = value.item()
        else:
            raise TypeError(
                f"{name} must be a real number (a delay in seconds, finite and >= 0), "
                f"got {value!r}"
            )
    tau = float(value)
    if not math.isfinite(tau) or tau < 0.0:
        raise ValueError(f"{name} must be a finite real number >= 0, got {value!r}")
    return tau


def _as_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _validate_system(
    A0: Any, delays: Any
) -> tuple[np.ndarray, list[tuple[np.ndarray, float]]]:
    """Validate ``(A0, delays)``.

    Returns ``A0`` with all zero-delay terms added to it, and the list of the
    remaining ``(A_i, tau_i)`` with ``tau_i > 0`` and ``A_i != 0``.
    """
    A0 = _as_matrix(A0, "A0")
    n = A0.shape[0]
    if delays is None:
        delays = []
    if isinstance(delays, (str, bytes)) or not isinstance(delays, Iterable):
        raise TypeError(
            f"delays must be a sequence of (A_i, tau_i) pairs, got {delays!r}"
        )
    terms: list[tuple[np.ndarray, float]] = []
    for i, item in enumerate(delays):
        if isinstance(item, (str, bytes)) or not isinstance(item, Sequence) or len(item) != 2:
            raise TypeError(
                f"delays[{i}] must be a pair (A_i, tau_i), got {item!r}"
            )
        Ai = _as_matrix(item[0], f"delays[{i}][0] (A_{i + 1})", n)
        tau = as_delay(item[1], f"delays[{i}][1] (tau_{i + 1})")
        terms.append((Ai, tau))
    if any(Ai.dtype.kind == "c" for Ai, _ in terms) and A0.dtype.kind != "c":
        A0 = A0.astype(complex)
    kept: list[tuple[np.ndarray, float]] = []
    for Ai, tau in terms:
        if tau == 0.0:
            A0 = A0 + Ai
        elif np.any(Ai != 0):
            kept.append((Ai, tau))
    return A0, kept


# ---------------------------------------------------------------------------
# characteristic matrix
# ---------------------------------------------------------------------------


class _CharacteristicMatrix:
    r"""Evaluate :math:`\Delta(s)`, :math:`\Delta'(s)` and the backward error."""

    def __init__(self, A0: np.ndarray, terms: list[tuple[np.ndarray, float]]):
        self.A0 = A0
        self.mats = [Ai for Ai, _ in terms]
        self.taus = np.array([tau for _, tau in terms], dtype=float)
        self.n = A0.shape[0]
        self.eye = np.eye(self.n)
        self.norm_A0 = float(np.linalg.norm(A0, 2))
        self.norm_Ai = np.array([np.linalg.norm(Ai, 2) for Ai in self.mats], dtype=float)
        self.tau_max = float(self.taus.max()) if self.taus.size else 0.0

    def safe(self, s: complex) -> bool:
        """Whether ``exp(-s tau_i)`` is safely representable for all delays."""
        return bool(np.isfinite(s)) and -s.real * self.tau_max < _EXP_LIMIT

    def exps(self, s: complex) -> np.ndarray:
        return np.exp(-s * self.taus)

    def matrix(self, s: complex, e: np.ndarray) -> np.ndarray:
        D = s * self.eye - self.A0
        for Ai, ei in zip(self.mats, e, strict=True):
            D = D - ei * Ai
        return D

    def derivative(self, e: np.ndarray) -> np.ndarray:
        Dp = self.eye.astype(complex)
        for Ai, ei, tau in zip(self.mats, e, self.taus, strict=True):
            Dp = Dp + (tau * ei) * Ai
        return Dp

    def scale(self, s: complex, e: np.ndarray) -> float:
        """Size of the terms of Delta(s): |s| + ||A0|| + sum |e^{-s tau_i}| ||A_i||."""
        return abs(s) + self.norm_A0 + float(np.sum(np.abs(e) * self.norm_Ai))

    def backward_error(self, s: complex) -> float:
        r"""Relative backward error :math:`\sigma_{\min}(\Delta(s))` / term size."""
        if not self.safe(s):
            return math.inf
        e = self.exps(s)
        try:
            smin = scipy.linalg.svdvals(self.matrix(s, e), check_finite=False)[-1]
        except np.linalg.LinAlgError:
            return math.inf
        return float(smin / self.scale(s, e))

    def newton(self, s0: complex, tol: float, max_newton: int) -> complex:
        r"""Newton's method on the smallest singular value of :math:`\Delta(s)`.

        At the iterate :math:`s_k` let :math:`\sigma` be the smallest singular
        value of :math:`\Delta(s_k)` with left/right singular vectors
        :math:`u, v` (so :math:`u^H \Delta(s_k) v = \sigma`). The step is

        .. math:: s_{k+1} = s_k - \frac{u^H \Delta(s_k) v}{u^H \Delta'(s_k) v}.

        Because :math:`u, v` approximate the left/right null vectors to first
        order in :math:`|s_k - s^*|`, the numerator is linear in the error up
        to second-order terms, so the iteration converges quadratically to
        simple (and semisimple) roots. It needs no starting vector. Returns
        the last iterate (possibly NaN if the iteration broke down).

        Stops when the step is below ``tol * max(1, |s|)``, or when, already
        below ``sqrt(tol) * max(1, |s|)`` (the merge distance of roots), it is
        no smaller than the previous one: the iterate has reached the level
        at which round-off in :math:`\sigma_{\min}` moves it (a defective
        root of multiplicity :math:`m` is determined only to about
        :math:`\epsilon^{1/m}`), where further steps wander without progress.
        """
        s = complex(s0)
        failed = complex(np.nan, np.nan)
        floor = math.sqrt(tol)
        last = math.inf
        with np.errstate(all="ignore"):
            for _ in range(max_newton):
                if not self.safe(s):
                    return failed
                e = self.exps(s)
                try:
                    U, sv, Vh = np.linalg.svd(self.matrix(s, e))
                except np.linalg.LinAlgError:
                    return failed
                u = U[:, -1]
                v = Vh[-1].conj()
                denom = complex(u.conj() @ (self.derivative(e) @ v))
                if denom == 0 or not np.isfinite(denom):
                    return s
                step = complex(sv[-1]) / denom
                if not np.isfinite(step) or abs(step) > 1e6 * (1.0 + abs(s)):
                    return failed
                s = s - step
                size = abs(step) / max(1.0, abs(s))
                if size <= tol or (size <= floor and abs(step) >= last):
                    break
                last = abs(step)
        return s


# ---------------------------------------------------------------------------
# Chebyshev collocation of the infinitesimal generator
# ---------------------------------------------------------------------------


def _chebyshev(n_nodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chebyshev extremal nodes on [-1, 1] (x_0 = 1), differentiation matrix and
    barycentric weights."""
    N = n_nodes - 1
    j = np.arange(n_nodes)
    x = np.cos(np.pi * j / N)
    c = np.where((j == 0) | (j == N), 2.0, 1.0) * (-1.0) ** j
    dx = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dx + np.eye(n_nodes))
    D = D - np.diag(D.sum(axis=1))
    w = (-1.0) ** j * np.where((j == 0) | (j == N), 0.5, 1.0)
    return x, D, w


def _lagrange_row(xq: float, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Values at ``xq`` of the Lagrange basis polynomials on nodes ``x``."""
    diff = xq - x
    hit = np.flatnonzero(np.abs(diff) <= 4 * np.finfo(float).eps)
    if hit.size:
        row = np.zeros_like(x)
        row[hit[0]] = 1.0
        return row
    q = w / diff
    return q / q.sum()


def _generator_matrix(
    A0: np.ndarray, terms: list[tuple[np.ndarray, float]], n_nodes: int
) -> np.ndarray:
    r"""Chebyshev collocation matrix of the infinitesimal generator.

    Nodes :math:`\theta_j = \tfrac{\tau_{\max}}{2}(x_j - 1)`,
    :math:`x_j = \cos(j\pi/N)`, :math:`j = 0..N`, so :math:`\theta_0 = 0`.
    Block row 0 imposes the domain condition
    :math:`\varphi'(0) = A_0\varphi(0) + \sum_i A_i \varphi(-\tau_i)` with
    :math:`\varphi(-\tau_i)` obtained by polynomial interpolation; block rows
    :math:`1..N` are the collocated derivative :math:`\varphi'(\theta_j)`.
    """
    n = A0.shape[0]
    tau_max = max(tau for _, tau in terms)
    x, D, w = _chebyshev(n_nodes)
    D = D * (2.0 / tau_max)
    dtype = complex if A0.dtype.kind == "c" else float
    M = np.zeros((n * n_nodes, n * n_nodes), dtype=dtype)
    M[:n, :n] = A0
    for Ai, tau in terms:
        row = _lagrange_row(1.0 - 2.0 * tau / tau_max, x, w)
        M[:n, :] += np.kron(row[None, :], Ai)
    M[n:, :] = np.kron(D[1:, :], np.eye(n))
    return M


def _delay_row_basis(terms: list[tuple[np.ndarray, float]], n: int) -> np.ndarray | None:
    r"""Orthonormal basis :math:`R` (:math:`r \times n`) of the rows of all :math:`A_i`.

    Then :math:`A_i = L_i R` with :math:`L_i = A_i R^H`: the delayed terms see only
    :math:`w = R x`. ``None`` if :math:`r = n` (nothing to gain). The numerical rank
    is that of the stacked :math:`[A_1; \dots; A_m]` (singular values above
    ``max(shape) * eps * sigma_1``), as in :func:`_rank_factor`.
    """
    stacked = np.vstack([Ai for Ai, _ in terms])
    _, sv, Vh = np.linalg.svd(stacked, full_matrices=False)
    r = int(np.sum(sv > max(stacked.shape) * np.finfo(float).eps * sv[0]))
    return Vh[:r] if r < n else None


def _reduced_generator_matrix(
    A0: np.ndarray, terms: list[tuple[np.ndarray, float]], n_nodes: int, R: np.ndarray
) -> np.ndarray:
    r"""Collocation of the generator on :math:`x(0)` and the history of :math:`w = R x`.

    The unknowns are :math:`x_0 = \varphi(0) \in \mathbb{C}^n` and
    :math:`w_j = R\varphi(\theta_j)`, :math:`j = 1..N` (with :math:`w_0 = R x_0`):
    size :math:`n + rN` instead of :math:`n(N+1)`. Block row 0 is the domain
    condition :math:`\varphi'(0) = A_0 x_0 + \sum_i L_i \sum_j \ell_j(-\tau_i) w_j`,
    block rows :math:`1..N` are :math:`R` times those of :func:`_generator_matrix`.
    In the coordinates :math:`(x_0, R\varphi(\theta_j), (I - R^H R)\varphi(\theta_j))`
    the full collocation matrix is block lower triangular: the components unseen by
    the delayed terms are driven by :math:`x_0` and drive nothing. Its eigenvalues are
    therefore those of this matrix together with the eigenvalues of the Chebyshev
    block :math:`D_{1:,1:}` (multiplicity :math:`n - r`), which belong to no
    characteristic root; the discretisation is the same.
    """
    n = A0.shape[0]
    r = R.shape[0]
    tau_max = max(tau for _, tau in terms)
    x, D, w = _chebyshev(n_nodes)
    D = D * (2.0 / tau_max)
    complex_data = A0.dtype.kind == "c" or R.dtype.kind == "c"
    M = np.zeros((n + r * (n_nodes - 1),) * 2, dtype=complex if complex_data else float)
    M[:n, :n] = A0
    RH = R.conj().T
    for Ai, tau in terms:
        row = _lagrange_row(1.0 - 2.0 * tau / tau_max, x, w)
        M[:n, :n] += row[0] * Ai
        M[:n, n:] += np.kron(row[None, 1:], Ai @ RH)
    M[n:, :n] = np.kron(D[1:, :1], R)
    M[n:, n:] = np.kron(D[1:, 1:], np.eye(r))
    return M


def _default_nodes(n: int, n_roots: int) -> int:
    r"""Initial number of collocation nodes.

    About :math:`n` roots lie in each horizontal strip of height
    :math:`2\pi/\tau_{\max}`, so the ``n_roots`` rightmost roots reach
    :math:`|s|\tau_{\max} \approx \pi\, n_{\rm roots}/n`; a degree-:math:`N`
    Chebyshev interpolant resolves :math:`e^{s\theta}` on
    :math:`[-\tau_{\max}, 0]` for :math:`|s|\tau_{\max} \lesssim 2N` minus a
    margin of about 16 (measured: for :math:`\dot x = -x - 2x(t-1)` the roots
    with :math:`|s| \le 1.9(N - 16)` are reproduced to 1e-6 relative), hence
    :math:`N + 1 = 17 + \lceil \tfrac{\pi}{2} n_{\rm roots}/n \rceil` nodes.
    """
    return 17 + math.ceil(0.5 * math.pi * n_roots / n)


def _sort_roots(roots: np.ndarray) -> np.ndarray:
    roots = np.asarray(roots, dtype=complex)
    order = np.lexsort((-roots.imag, -roots.real))
    return roots[order]


def _refine_candidates(
    cm: _CharacteristicMatrix,
    candidates: np.ndarray,
    n_roots: int,
    tol: float,
    max_newton: int,
    real_data: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """Newton-refine candidates (rightmost first); return distinct accepted roots
    and, for each, the distance to the nearest candidate."""
    res_tol = max(100.0 * tol, 1e3 * np.finfo(float).eps)
    merge_rtol = math.sqrt(tol)
    cand = _sort_roots(candidates)
    if real_data:
        # real matrices: eigenvalues come in exact conjugate pairs
        cand = cand[cand.imag >= 0]
    roots: list[complex] = []

    def known(s: complex) -> bool:
        return any(abs(s - r) <= merge_rtol * max(1.0, abs(r)) for r in roots)

    for lam in cand:
        if len(roots) >= n_roots:
            gamma = np.sort(np.real(roots))[::-1][n_roots - 1]
            if lam.real < gamma - 0.25 * (1.0 + abs(gamma)):
                break
        s = cm.newton(lam, tol, max_newton)
        if not np.isfinite(s) or cm.backward_error(s) > res_tol:
            continue
        if real_data and abs(s.imag) <= merge_rtol * max(1.0, abs(s)):
            if cm.backward_error(complex(s.real)) <= res_tol:
                s = complex(s.real)
        new = [s]
        if real_data and s.imag != 0:
            new.append(s.conjugate())
        for r in new:
            if not known(r):
                roots.append(r)
    out = _sort_roots(np.array(roots, dtype=complex))
    if out.size:
        dist = np.min(np.abs(out[:, None] - candidates[None, :]), axis=1)
    else:
        dist = np.zeros(0)
    return out, dist


def delay_eigenvalues(
    A0: Any,
    delays: Sequence[tuple[Any, float]] | None,
    n_roots: int = 10,
    n_nodes: int | None = None,
    tol: float = 1e-12,
    max_newton: int = 50,
    reduced: bool = True,
) -> np.ndarray:
    r"""Rightmost characteristic roots of a linear system with discrete delays.

    Computes roots of :math:`\det\Delta(s) = 0`,

    .. math::

        \Delta(s) = s I - A_0 - \sum_i A_i e^{-s\tau_i},

    the characteristic equation of
    :math:`\dot x(t) = A_0 x(t) + \sum_i A_i x(t-\tau_i)`.

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Undelayed state matrix (real or complex, finite). A scalar is read as
        a 1x1 matrix.
    delays : sequence of (A_i, tau_i)
        Delayed terms: ``A_i`` of shape (n, n), ``tau_i`` a finite delay
        >= 0. Terms with ``tau_i == 0`` are added to ``A0``; zero matrices
        are ignored. ``None`` or ``[]`` means no delay.
    n_roots : int, default 10
        Number of roots wanted (>= 1). The result has ``n_roots`` entries,
        one more if the last one would otherwise split a conjugate pair, and
        fewer only if fewer roots exist (a warning is issued if fewer are
        found).
    n_nodes : int or None, default None
        Number of Chebyshev collocation nodes :math:`N+1` on
        :math:`[-\tau_{\max}, 0]` (>= 3); the discretised generator has size
        :math:`n(N+1)` (:math:`n + rN` with ``reduced``). ``None`` selects it
        automatically: starting from
        :math:`17 + \lceil \tfrac{\pi}{2} n_{\rm roots}/n\rceil` nodes (about
        :math:`n` roots per strip of height :math:`2\pi/\tau_{\max}`; a
        degree-:math:`N` interpolant resolves :math:`|s|\tau_{\max} \lesssim
        2(N - 16)`), the number of nodes is increased by half until the
        result is resolved by the discretisation: every returned root has a
        discretisation eigenvalue within relative distance 1e-6 and every
        discretisation eigenvalue right of the last returned root is within
        that distance of a returned root. The growth stops at 1000 nodes or a
        generator of size 2400 (with a warning if still unresolved). With an
        explicit ``n_nodes`` no adaptation takes place.
    tol : float, default 1e-12
        Newton stops when the step is below ``tol * max(1, |s|)``. A refined
        point is accepted as a root if its relative backward error (see
        Notes) is below ``max(100 * tol, 1000 * eps)``; accepted roots closer
        than ``sqrt(tol) * max(1, |s|)`` are merged.
    max_newton : int, default 50
        Maximum Newton iterations per candidate.
    reduced : bool, default True
        If the delayed matrices have rank :math:`r < n` together (the rows of all
        :math:`A_i` span an :math:`r`-dimensional space, :math:`A_i = L_i R`),
        discretise only the history of :math:`w = R x` (see Notes): a generator
        of size :math:`n + rN` in place of :math:`n(N+1)`, with the same
        eigenvalues less spurious ones that approximate no root. ``False``
        always builds the full generator.

    Returns
    -------
    numpy.ndarray of complex
        Distinct roots sorted by real part, largest first (ties: larger
        imaginary part first). For real data conjugate pairs are returned
        exactly conjugate, and both members are present. Multiplicities are
        not reported. Without (nonzero-delay) delayed terms the ``n_roots``
        rightmost eigenvalues of ``A0 + sum(A_i)`` are returned, with
        multiplicity (at most ``n``).

    Raises
    ------
    TypeError, ValueError
        For ill-formed input, naming the parameter, its value and the
        accepted range.

    Notes
    -----
    *Discretisation.* Following Breda, Maset and Vermiglio (2005), the roots
    are the eigenvalues of the infinitesimal generator
    :math:`\mathcal{A}\varphi = \varphi'` of the solution semigroup on
    :math:`C([-\tau_{\max}, 0], \mathbb{C}^n)`, with domain
    :math:`\varphi'(0) = A_0\varphi(0) + \sum_i A_i\varphi(-\tau_i)`. The
    function :math:`\varphi` is replaced by its interpolating polynomial at
    the Chebyshev extremal nodes :math:`\theta_j = \tfrac{\tau_{\max}}{2}
    (\cos(j\pi/N) - 1)`; collocating the derivative at
    :math:`\theta_1, \dots, \theta_N` and the domain condition at
    :math:`\theta_0 = 0` gives a matrix of size :math:`n(N+1)` whose
    eigenvalues converge spectrally fast to the characteristic roots of
    small modulus; spurious eigenvalues of the discretisation have large
    modulus and large negative real part.

    *Low-rank delayed terms.* Only :math:`R\varphi` enters the domain
    condition, so the history components in the null space of :math:`R` are
    driven by :math:`\varphi(0)` but drive nothing: the full collocation
    matrix is block triangular, and its eigenvalues are those of the
    collocation of :math:`(\varphi(0), R\varphi(\theta_1), \dots,
    R\varphi(\theta_N))` together with the eigenvalues of the collocated
    derivative with :math:`\varphi(0) = 0`, which approximate no
    characteristic root (there is none: :math:`\psi' = \lambda\psi`,
    :math:`\psi(0) = 0` forces :math:`\psi = 0`). A loop closed through a
    few delayed signals thus costs :math:`O((n + rN)^3)` rather than
    :math:`O((nN)^3)`.

    *Refinement.* Discretisation eigenvalues are taken rightmost first and
    refined by Newton's method on the smallest singular value of
    :math:`\Delta(s)`: with :math:`\sigma, u, v` the smallest singular triple
    of :math:`\Delta(s_k)`,
    :math:`s_{k+1} = s_k - \sigma / (u^H\Delta'(s_k)v)`,
    :math:`\Delta'(s) = I + \sum_i \tau_i A_i e^{-s\tau_i}`. This needs no
    eigenvector estimate, is quadratically convergent at simple and
    semisimple roots and linearly at defective ones. Refinement stops once
    ``n_roots`` roots are known and the next candidate lies further left
    than the ``n_roots``-th root by more than ``0.25 (1 + |Re s|)``.

    *Acceptance.* A refined point is kept if its relative backward error

    .. math::

        \eta(s) = \frac{\sigma_{\min}(\Delta(s))}
        {|s| + \|A_0\|_2 + \sum_i |e^{-s\tau_i}|\,\|A_i\|_2}

    is small (this is the normwise distance, relative to the size of the
    terms of :math:`\Delta`, to a system for which :math:`s` is an exact
    root; :math:`\|\Delta(s)\|_2` itself is not a usable scale, e.g. for
    :math:`n = 1` it equals :math:`\sigma_{\min}`). Points where Newton
    failed, or converged to a non-root, are discarded.

    The search is heuristic in one respect: a root that no discretisation
    eigenvalue approximates is missed. The automatic choice of ``n_nodes``
    guards against this for the returned roots; all roots with
    :math:`\operatorname{Re} s \ge \gamma` lie in
    :math:`|s| \le \|A_0\|_2 + \sum_i \|A_i\|_2 e^{-\gamma\tau_i}`, which
    gives the scale that the discretisation has to resolve.

    Accuracy: simple roots are obtained to a few units of round-off relative
    to :math:`|s|`; a defective double root only to about
    :math:`\sqrt{\epsilon}`, as for any method. For degenerate systems in
    which :math:`\det\Delta` has only finitely many zeros (e.g. a nilpotent
    :math:`A_1` acting on a chain), far-left points where
    :math:`|e^{-s\tau}|` is huge can pass the backward-error test: they are
    roots of a system perturbed by round-off, not of the given one.
    """
    A0, terms = _validate_system(A0, delays)
    n_roots = _as_int(n_roots, "n_roots", 1)
    if n_nodes is not None:
        n_nodes = _as_int(n_nodes, "n_nodes", 3)
    if isinstance(tol, bool) or not isinstance(tol, numbers.Real) or not 0 < tol < 1:
        raise ValueError(f"tol must be a real number in (0, 1), got {tol!r}")
    max_newton = _as_int(max_newton, "max_newton", 1)
    if not isinstance(reduced, (bool, np.bool_)):
        raise TypeError(f"reduced must be True or False, got {reduced!r}")
    tol = float(tol)
    n = A0.shape[0]

    real_data = A0.dtype.kind != "c"  # complex A_i make A0 complex (_validate_system)
    if not terms:
        eig = _sort_roots(np.linalg.eigvals(A0))
        return _truncate(eig, np.zeros(eig.size), n_roots, real_data)[0]

    cm = _CharacteristicMatrix(A0, terms)
    adaptive = n_nodes is None
    nodes = _default_nodes(n, n_roots) if adaptive else n_nodes
    max_nodes = max(_MIN_NODES, min(_MAX_NODES, _MAX_GENERATOR_SIZE // n))
    nodes = min(nodes, max_nodes) if adaptive else nodes
    R = _delay_row_basis(terms, n) if reduced else None
    while True:
        if R is None:
            candidates = np.linalg.eigvals(_generator_matrix(A0, terms, nodes))
        else:
            candidates = np.linalg.eigvals(_reduced_generator_matrix(A0, terms, nodes, R))
        roots, dist = _refine_candidates(cm, candidates, n_roots, tol, max_newton, real_data)
        roots, dist = _truncate(roots, dist, n_roots, real_data)
        resolved = roots.size >= n_roots and _is_resolved(roots, dist, candidates)
        if resolved or not adaptive or nodes >= max_nodes:
            break
        nodes = min(max_nodes, math.ceil(1.5 * nodes))
    if roots.size < n_roots:
        warnings.warn(
            f"delay_eigenvalues found {roots.size} of n_roots={n_roots} roots "
            f"with n_nodes={nodes}; the system may have fewer roots, or more "
            "nodes are needed",
            UserWarning,
            stacklevel=2,
        )
    elif adaptive and not resolved:
        warnings.warn(
            f"delay_eigenvalues: with the maximum of n_nodes={nodes} some returned roots "
            "are not resolved by the discretisation; roots may be missing",
            UserWarning,
            stacklevel=2,
        )
    return roots


def _is_resolved(roots: np.ndarray, dist: np.ndarray, candidates: np.ndarray) -> bool:
    """Whether each root has a close discretisation eigenvalue and, conversely,
    each discretisation eigenvalue right of the last root is close to a root."""
    scale = _RESOLVED_RTOL * np.maximum(1.0, np.abs(roots))
    if np.any(dist > scale):
        return False
    right = candidates[candidates.real >= roots[-1].real]
    if right.size == 0:
        return True
    gap = np.abs(right[:, None] - roots[None, :]) - scale[None, :]
    return bool(np.all(np.min(gap, axis=1) <= 0.0))


def _truncate(
    roots: np.ndarray, dist: np.ndarray, n_roots: int, real_data: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Keep the ``n_roots`` first roots, plus the partner of a split pair."""
    k = min(n_roots, roots.size)
    if real_data and 0 < k < roots.size:
        last = roots[k - 1]
        if last.imag != 0 and roots[k] == last.conjugate():
            k += 1
    return roots[:k], dist[:k]


# ---------------------------------------------------------------------------
# Padé approximation
# ---------------------------------------------------------------------------


def _pade_realisation(tau: float, order: int) -> tuple[np.ndarray, ...]:
    num, den = control.pade(tau, order)
    Af, Bf, Cf, Df = scipy.signal.tf2ss(np.asarray(num, float), np.asarray(den, float))
    return Af, Bf, Cf, Df


def _rank_factor(Ai: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Factor ``Ai = L @ R`` with ``R`` of full row rank (numerical rank)."""
    U, sv, Vh = np.linalg.svd(Ai)
    r = int(np.sum(sv > max(Ai.shape) * np.finfo(float).eps * sv[0]))
    return U[:, :r] * sv[:r], Vh[:r]


def _pade_state_matrix(
    A0: np.ndarray, terms: list[tuple[np.ndarray, float]], order: int
) -> np.ndarray:
    n = A0.shape[0]
    blocks_rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    A_top = A0.copy()
    for Ai, tau in terms:
        L, R = _rank_factor(Ai)
        r = R.shape[0]
        Af, Bf, Cf, Df = _pade_realisation(tau, order)
        # filter states xi (k*r): xi' = (Af x I_r) xi + (Bf x I_r) R x,
        # delayed signal  (Cf x I_r) xi + Df R x  ~  R x(t - tau)
        Ir = np.eye(r)
        A_top = A_top + float(Df[0, 0]) * (L @ R)
        blocks_rows.append((np.kron(Af, Ir), L @ np.kron(Cf, Ir), np.kron(Bf, Ir) @ R))
    m = sum(F.shape[0] for F, _, _ in blocks_rows)
    dtype = complex if A0.dtype.kind == "c" else float  # complex A_i make A0 complex
    M = np.zeros((n + m, n + m), dtype=dtype)
    M[:n, :n] = A_top
    k = n
    for F, G, H in blocks_rows:
        p = F.shape[0]
        M[:n, k : k + p] = G
        M[k : k + p, :n] = H
        M[k : k + p, k : k + p] = F
        k += p
    return M


def pade_delay_eigenvalues(
    A0: Any, delays: Sequence[tuple[Any, float]] | None, order: int
) -> np.ndarray:
    r"""Eigenvalues of the Padé-approximated delay system.

    Each delayed term :math:`A_i x(t-\tau_i)` is replaced by the output of a
    Padé approximation :math:`e^{-s\tau_i} \approx p_i(s)/q_i(s)` of degree
    ``order`` (coefficients from ``control.pade(tau_i, order)``, realised with
    ``scipy.signal.tf2ss``).

    Parameters
    ----------
    A0 : array_like, shape (n, n)
        Undelayed state matrix.
    delays : sequence of (A_i, tau_i)
        Delayed terms, as in :func:`delay_eigenvalues`.
    order : int
        Padé order (>= 1), same numerator and denominator degree.

    Returns
    -------
    numpy.ndarray of complex
        All eigenvalues of the augmented state matrix, sorted by real part,
        largest first (ties: larger imaginary part first).

    Notes
    -----
    Only the part of :math:`x` that :math:`A_i` sees needs delaying. With the
    rank factorisation :math:`A_i = L_i R_i` (from the SVD,
    :math:`R_i \in \mathbb{C}^{r_i\times n}`, :math:`r_i = \operatorname{rank}
    A_i`) the delayed signal :math:`w_i = R_i x` of dimension :math:`r_i` is
    passed through :math:`r_i` copies of the scalar Padé filter
    :math:`(A_f, B_f, C_f, D_f)`:

    .. math::

        \dot x = A_0 x + \sum_i L_i\big((C_f\otimes I_{r_i})\xi_i
                 + D_f R_i x\big), \qquad
        \dot \xi_i = (A_f\otimes I_{r_i})\xi_i + (B_f\otimes I_{r_i}) R_i x.

    The augmented matrix has size :math:`n + \text{order}\sum_i r_i`. One
    filter per state component (:math:`R_i = I`) would give the same
    transfer behaviour but add :math:`\text{order}(n - r_i)` uncontrollable
    or unobservable modes at the Padé poles, which are not characteristic
    roots of the delay system.
    """
    A0, terms = _validate_system(A0, delays)
    order = _as_int(order, "order", 1)
    if not terms:
        return _sort_roots(np.linalg.eigvals(A0))
    return _sort_roots(np.linalg.eigvals(_pade_state_matrix(A0, terms, order)))


@dataclass(frozen=True)
class PadeConvergence:
    """Result of :func:`pade_convergence`.

    Attributes
    ----------
    orders : numpy.ndarray of int
        Padé orders examined.
    errors : numpy.ndarray of float
        ``errors[k]`` is the largest, over the exact roots in ``exact``, of
        the distance to the nearest eigenvalue of the order-``orders[k]``
        Padé model.
    exact : numpy.ndarray of complex
        The exact rightmost roots compared against (from
        :func:`delay_eigenvalues`).
    """

    orders: np.ndarray
    errors: np.ndarray
    exact: np.ndarray


def pade_convergence(
    A0: Any,
    delays: Sequence[tuple[Any, float]] | None,
    orders: Iterable[int] = range(1, 9),
    n_compare: int = 2,
) -> PadeConvergence:
    r"""Distance of Padé-model eigenvalues to the exact rightmost roots.

    For each order :math:`m`, the error is
    :math:`\max_{s \in S} \min_{\lambda \in \Lambda_m} |s - \lambda|`, with
    :math:`S` the ``n_compare`` rightmost characteristic roots (both members
    of a conjugate pair; see :func:`delay_eigenvalues`) and
    :math:`\Lambda_m` the eigenvalues from :func:`pade_delay_eigenvalues`.
    An order-:math:`m` Padé approximant matches :math:`e^{-s\tau}` to
    :math:`O((s\tau)^{2m+1})`, so the error decreases rapidly with :math:`m`
    for roots with moderate :math:`|s|\tau`.

    Parameters
    ----------
    A0, delays
        The system, as in :func:`delay_eigenvalues`.
    orders : iterable of int, default range(1, 9)
        Padé orders (each >= 1).
    n_compare : int, default 2
        Number of rightmost exact roots to compare (>= 1).

    Returns
    -------
    PadeConvergence
    """
    n_compare = _as_int(n_compare, "n_compare", 1)
    if isinstance(orders, (str, bytes)) or not isinstance(orders, Iterable):
        raise TypeError(f"orders must be an iterable of integers >= 1, got {orders!r}")
    order_list = [_as_int(m, "orders[]", 1) for m in orders]
    if not order_list:
        raise ValueError(f"orders must contain at least one order >= 1, got {orders!r}")
    exact = delay_eigenvalues(A0, delays, n_roots=n_compare)
    errors = []
    for m in order_list:
        lam = pade_delay_eigenvalues(A0, delays, m)
        errors.append(float(np.max(np.min(np.abs(exact[:, None] - lam[None, :]), axis=1))))
    return PadeConvergence(np.array(order_list), np.array(errors), exact)


# ---------------------------------------------------------------------------
# frequency response and scalar stability boundary
# ---------------------------------------------------------------------------


def delay_frequency_response(
    sys_or_fresp: control.LTI, tau: float, omega: Any = None
) -> control.FrequencyResponseData:
    r"""Frequency response of a system in series with an exact time delay.

    Returns :math:`G(j\omega)\, e^{-j\omega\tau}` as a
    ``control.FrequencyResponseData``, e.g. for ``control.stability_margins``
    or ``control.bode_plot`` with an exact (not Padé-approximated) delay.

    Parameters
    ----------
    sys_or_fresp : control.LTI or control.FrequencyResponseData
        A python-control system (``StateSpace``, ``TransferFunction``; for a
        discrete-time system the response is taken at
        :math:`e^{j\omega\,dt}`), or frequency response data.
    tau : float
        Delay in seconds, finite and >= 0.
    omega : array_like or None
        Frequencies in rad/s (1-D, finite, non-empty; they are sorted). For
        an FRD input ``None`` uses its own frequencies; given frequencies
        must then be among them. Required for other systems.

    Returns
    -------
    control.FrequencyResponseData
        Same inputs/outputs as the system; response
        :math:`G(j\omega_k) e^{-j\omega_k\tau}` at each frequency.
    """
    tau = as_delay(tau, "tau")
    is_frd = isinstance(sys_or_fresp, control.FrequencyResponseData)
    if not is_frd and not isinstance(sys_or_fresp, control.LTI):
        raise TypeError(
            "sys_or_fresp must be a python-control LTI system or "
            f"FrequencyResponseData, got {type(sys_or_fresp).__name__}"
        )
    if omega is None:
        if not is_frd:
            raise ValueError("omega is required (1-D array of frequencies in rad/s), got None")
        w = np.asarray(sys_or_fresp.omega, dtype=float)
        resp = np.asarray(sys_or_fresp.frdata, dtype=complex)
    else:
        w = np.asarray(omega)
        if w.dtype.kind not in "iuf":
            raise TypeError(f"omega must be a real 1-D array of frequencies, got {omega!r}")
        w = np.sort(np.atleast_1d(w.astype(float)))
        if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)):
            raise ValueError(
                f"omega must be a non-empty 1-D array of finite frequencies, got {omega!r}"
            )
        if is_frd:
            resp = np.asarray(sys_or_fresp.eval(w, squeeze=False), dtype=complex)
        else:
            resp = np.asarray(control.frd(sys_or_fresp, w).frdata, dtype=complex)
    resp = resp * np.exp(-1j * w * tau)[None, None, :]
    return control.FrequencyResponseData(
        resp,
        w,
        inputs=sys_or_fresp.input_labels,
        outputs=sys_or_fresp.output_labels,
        dt=sys_or_fresp.dt,
    )


def stability_boundary_scalar(a: float, b: float) -> float:
    r"""Critical delay of the scalar equation :math:`\dot x = a x + b x(t-\tau)`.

    The characteristic equation is :math:`s = a + b e^{-s\tau}` (real
    :math:`a, b`). Results:

    * :math:`a + b \ge 0`: not asymptotically stable for any
      :math:`\tau \ge 0` (for :math:`a + b > 0`,
      :math:`f(s) = s - a - b e^{-s\tau}` has :math:`f(0) < 0` and
      :math:`f(+\infty) = +\infty`, so there is a positive real root; for
      :math:`a + b = 0`, :math:`s = 0` is a root). Returns ``0.0``.
    * :math:`a + b < 0` and :math:`|b| \le |a|` (this forces :math:`a < 0`
      and means :math:`a < -|b|` or :math:`a = b < 0`): stable for every
      delay. A root on the imaginary axis :math:`s = j\omega` would need
      :math:`|j\omega - a| = |b|`, i.e. :math:`\omega^2 = b^2 - a^2`, which
      has no solution with :math:`\omega \neq 0`, and :math:`s = 0` is not a
      root. Returns ``inf``.
    * :math:`a + b < 0` and :math:`|b| > |a|` (then :math:`b < -|a|`): the
      root crosses at :math:`\omega = \sqrt{b^2 - a^2}` where
      :math:`\cos\omega\tau = -a/b`, :math:`\sin\omega\tau = \omega/|b| > 0`,
      so the first crossing is at

      .. math:: \tau^* = \frac{\arccos(-a/b)}{\sqrt{b^2 - a^2}};

      crossings are always from left to right, so the equation is
      asymptotically stable exactly for :math:`0 \le \tau < \tau^*`.

    Parameters
    ----------
    a, b : float
        Finite real coefficients.

    Returns
    -------
    float
        :math:`\tau^*` (stable iff :math:`\tau < \tau^*`); ``inf`` if stable
        for all delays; ``0.0`` if not asymptotically stable even at
        :math:`\tau = 0`.
    """
    vals = []
    for name, v in (("a", a), ("b", b)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise TypeError(f"{name} must be a finite real number, got {v!r}")
        if not math.isfinite(float(v)):
            raise ValueError(f"{name} must be a finite real number, got {v!r}")
        vals.append(float(v))
    a, b = vals
    if a + b >= 0.0:
        return 0.0
    if abs(b) <= abs(a):
        return math.inf
    return math.acos(-a / b) / math.sqrt(b * b - a * a)
