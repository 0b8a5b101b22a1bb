r"""Modal analysis of linear state-space models: eigenvalues, damping and
participation factors.

For :math:`\dot x = A x`, :math:`x \in \mathbb{R}^n` (or :math:`\mathbb{C}^n`),
with eigen-decomposition :math:`A V = V \Lambda` and :math:`W = V^{-1}` (the
rows :math:`w_i` of :math:`W` are left eigenvectors, normalised so that
:math:`w_i v_i = 1`), each eigenvalue :math:`\lambda_i = \sigma_i + j\omega_i`
defines a mode with

* frequency :math:`f_i = |\omega_i| / (2\pi)` in Hz,
* damping ratio :math:`\zeta_i = -\sigma_i / |\lambda_i|` (1 for a stable real
  mode, negative for an unstable one),
* time constant :math:`T_i = -1/\sigma_i` for a real mode,
* participation factors :math:`p_{ki} = |v_{ki} w_{ik}|`, normalised so that
  :math:`\sum_k p_{ki} = 1`.

The (complex) unnormalised factor :math:`v_{ki} w_{ik}` is the sensitivity
:math:`\partial\lambda_i / \partial a_{kk}` and also the diagonal entry
:math:`k` of the spectral projector :math:`P_i = v_i w_i` onto mode
:math:`i`, so the participation factors of a mode always sum (as complex
numbers) to 1 before taking moduli. They measure how much state :math:`k`
takes part in mode :math:`i` and vice versa, independently of the units of
the states.

Functions
---------
mode_table
    All modes of a state matrix or ``control.StateSpace``, sorted.
format_mode_table
    Markdown rendering of a mode table.
electromechanical_modes
    The oscillatory modes in a frequency band (0.1-3 Hz by default).

Notes
-----
Repeated and defective eigenvalues. When :math:`A` is defective (a Jordan
block) or nearly so, :math:`V` is singular or ill-conditioned and
:math:`V^{-1}` is meaningless or inaccurate; when an eigenvalue is repeated
but semisimple, the individual eigenvectors, and hence the per-mode
participation factors, are not unique. In both cases the computed
eigenvalues of the group are numerically indistinguishable (they differ by
less than their perturbation sensitivity). :func:`mode_table` detects such
clusters and reports for each member the participation factors of the
*invariant subspace* of the whole cluster, computed from the spectral
projector :math:`P = X Y^H` (ordered Schur form and a Sylvester equation,
no inversion of :math:`V`); the cluster's eigenvalue is replaced by the
cluster mean, which is well-conditioned even when the individual computed
eigenvalues are not. A ``UserWarning`` names the affected eigenvalues, one
warning per cluster. For a simple eigenvalue the projector reduces to
:math:`v_i w_i`, i.e. the definition above.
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

from etadesign.analysis.json_values import json_safe

__all__ = [
    "Mode",
    "electromechanical_modes",
    "format_mode_table",
    "mode_table",
]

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

_SORT_KEYS = ("damping", "real")


# ---------------------------------------------------------------------------
# result type
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Mode:
    r"""One row of a mode table (a real mode, or a complex-conjugate pair).

    Attributes
    ----------
    eigenvalue : complex
        :math:`\lambda = \sigma + j\omega` in 1/s. For a conjugate pair of a
        real matrix, the member with :math:`\omega > 0`.
    frequency_hz : float
        :math:`|\omega| / (2\pi)`, >= 0.
    damping_ratio : float
        :math:`\zeta = -\sigma/|\lambda|`; 0 for :math:`\lambda = 0`.
    time_constant : float or None
        :math:`-1/\sigma` in s for a real mode (negative for an unstable
        mode, ``inf`` for :math:`\lambda = 0`); ``None`` for an oscillatory
        mode.
    participation : tuple of float
        Normalised participation factors :math:`p_{ki}`, one per state in
        the order of ``state_labels``; they sum to 1.
    state_labels : tuple of str
        State names.
    dominant : tuple of (str, float)
        The ``n_dominant`` states with the largest participation, largest
        first (ties in state order), with their participation.
    paired : bool
        Whether the row stands for the conjugate pair
        :math:`\lambda, \bar\lambda` of a real matrix.
    multiplicity : int
        Number of computed eigenvalues in the numerical cluster this mode
        belongs to (1 for a simple eigenvalue; see the module notes).
    defective : bool
        Whether the cluster's eigenvectors are numerically dependent (a
        Jordan block, or nearly).
    condition : float
        Estimated eigenvalue condition number :math:`\|v\|\,\|w\|/|w v|`
        (1 for a normal matrix; of order :math:`1/\sqrt{\epsilon}` or
        larger for a numerically defective eigenvalue).
    """

    eigenvalue: complex
    frequency_hz: float
    damping_ratio: float
    time_constant: float | None
    participation: tuple[float, ...]
    state_labels: tuple[str, ...]
    dominant: tuple[tuple[str, float], ...]
    paired: bool = False
    multiplicity: int = 1
    defective: bool = False
    condition: float = 1.0

    @property
    def real(self) -> float:
        """Real part :math:`\\sigma` (1/s)."""
        return float(self.eigenvalue.real)

    @property
    def imag(self) -> float:
        """Imaginary part :math:`\\omega` (rad/s)."""
        return float(self.eigenvalue.imag)

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency :math:`|\\lambda|` in rad/s."""
        return float(abs(self.eigenvalue))

    @property
    def oscillatory(self) -> bool:
        """Whether the mode has a non-zero imaginary part."""
        return self.eigenvalue.imag != 0.0

    @property
    def stable(self) -> bool:
        """Whether :math:`\\sigma < 0`."""
        return self.eigenvalue.real < 0.0

    def participation_of(self, state: str) -> float:
        """Participation of the state named ``state`` in this mode."""
        try:
            return self.participation[self.state_labels.index(state)]
        except ValueError:
            raise KeyError(f"state {state!r} is not one of {list(self.state_labels)}") from None

    def as_dict(self) -> dict[str, Any]:
        """Plain, JSON-serialisable dictionary (non-finite numbers become ``None``)."""
        return json_safe(
            {
                "eigenvalue_real": self.real,
                "eigenvalue_imag": self.imag,
                "frequency_hz": self.frequency_hz,
                "damping_ratio": self.damping_ratio,
                "time_constant": self.time_constant,
                "natural_frequency_rad_s": self.natural_frequency,
                "paired": self.paired,
                "multiplicity": self.multiplicity,
                "defective": self.defective,
                "condition": self.condition,
                "dominant": [{"state": name, "participation": p} for name, p in self.dominant],
                "participation": dict(zip(self.state_labels, self.participation, strict=True)),
            }
        )


# ---------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------


def _state_matrix(A: Any) -> tuple[np.ndarray, list[str] | None]:
    """Return ``(A, labels)`` from an array or a ``control.StateSpace``."""
    if isinstance(A, control.StateSpace):
        if A.isdtime(strict=True):
            raise ValueError(
                "A must be a continuous-time system: damping ratios and frequencies "
                f"are defined in the s-plane, got a discrete-time system with dt={A.dt}"
            )
        return np.asarray(A.A), list(A.state_labels)
    if isinstance(A, control.LTI):
        raise TypeError(
            f"A must be a square state matrix or a control.StateSpace, got "
            f"{type(A).__name__}; convert it with control.ss() first"
        )
    try:
        arr = np.asarray(A)
    except Exception as exc:
        raise TypeError(f"A must be a numeric square matrix, got {A!r}") from exc
    if arr.dtype == bool or arr.dtype.kind not in "iufc":
        raise TypeError(f"A must be a numeric square matrix, got dtype {arr.dtype}")
    return arr, None


def _validate_matrix(arr: np.ndarray) -> np.ndarray:
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise ValueError(f"A must be a non-empty square 2-D matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("A must have only finite entries")
    return np.array(arr, dtype=complex if arr.dtype.kind == "c" else float)


def _validate_labels(labels: Any, n: int) -> tuple[str, ...]:
    if isinstance(labels, str) or not isinstance(labels, Iterable):
        raise TypeError(f"state_labels must be a sequence of {n} strings, got {labels!r}")
    out = tuple(labels)
    if len(out) != n:
        raise ValueError(f"state_labels must have one name per state ({n}), got {len(out)}")
    for name in out:
        if not isinstance(name, str):
            raise TypeError(f"state_labels must contain strings, got {name!r}")
    if len(set(out)) != n:
        dup = sorted({name for name in out if out.count(name) > 1})
        raise ValueError(f"state_labels must be unique, got duplicates {dup}")
    return out


def _validate_frequency(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number of Hz, got {value!r}")
    f = float(value)
    if math.isnan(f) or f < 0.0:
        raise ValueError(f"{name} must be >= 0 Hz, got {value!r}")
    return f


# ---------------------------------------------------------------------------
# eigen-decomposition with clusters
# ---------------------------------------------------------------------------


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


def _modal_decomposition(
    A: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Eigenvalues, normalised participation (columns), cluster sizes,
    defective flags, condition numbers and warning texts."""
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


# ---------------------------------------------------------------------------
# public functions
# ---------------------------------------------------------------------------


def mode_table(
    A: Any,
    state_labels: Sequence[str] | None = None,
    *,
    n_dominant: int = 3,
    f_min_hz: float = 0.0,
    f_max_hz: float | None = None,
    sort: str = "damping",
) -> list[Mode]:
    r"""Modes of :math:`\dot x = A x` with damping and participation factors.

    Parameters
    ----------
    A : array_like, shape (n, n), or control.StateSpace
        State matrix (real or complex, finite), or a continuous-time
        ``control.StateSpace`` whose ``A`` and ``state_labels`` are used.
    state_labels : sequence of str, optional
        Unique state names, one per state. Defaults to the system's state
        names for a ``StateSpace`` and to ``x[0], x[1], ...`` otherwise.
    n_dominant : int, default 3
        Number of most-participating states reported per mode (clipped to
        ``n``).
    f_min_hz, f_max_hz : float
        Keep only modes with ``f_min_hz <= frequency_hz <= f_max_hz``
        (``f_max_hz=None``: no upper limit). Real modes have frequency 0.
    sort : {"damping", "real"}, default "damping"
        ``"damping"``: by damping ratio ascending (least damped first; ties
        by real part, largest first, then frequency). ``"real"``: by real
        part descending (rightmost, i.e. least stable, first; ties by
        frequency).

    Returns
    -------
    list of Mode
        For a real matrix one row per real eigenvalue and one per
        complex-conjugate pair (the member with positive imaginary part);
        for a complex matrix one row per eigenvalue. A repeated eigenvalue
        of multiplicity :math:`m` gives :math:`m` rows.

    Notes
    -----
    Definitions (see the module docstring): :math:`f = |\operatorname{Im}
    \lambda|/2\pi`, :math:`\zeta = -\operatorname{Re}\lambda/|\lambda|`,
    :math:`T = -1/\operatorname{Re}\lambda` for real modes and
    :math:`p_{ki} = |v_{ki} w_{ik}| / \sum_l |v_{li} w_{il}|` with
    :math:`W = V^{-1}`. For a simple eigenvalue the row :math:`w_i` of
    :math:`V^{-1}` is the left eigenvector scaled so that
    :math:`w_i v_i = 1`; since the normalisation removes that scale, the
    left eigenvectors are taken directly from LAPACK instead of inverting a
    possibly ill-conditioned :math:`V`. Numerically repeated or defective
    eigenvalues are handled as described in the module notes and produce a
    ``UserWarning``.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[0.0, 1.0], [-4.0, -0.4]])   # omega_n = 2, zeta = 0.1
    >>> m = mode_table(A, ["delta", "omega"])[0]
    >>> round(m.damping_ratio, 12), m.dominant
    (0.1, (('delta', 0.5), ('omega', 0.5)))
    """
    arr, sys_labels = _state_matrix(A)
    A_mat = _validate_matrix(arr)
    n = A_mat.shape[0]
    if state_labels is None:
        state_labels = sys_labels if sys_labels is not None else [f"x[{k}]" for k in range(n)]
    labels = _validate_labels(state_labels, n)
    if isinstance(n_dominant, bool) or not isinstance(n_dominant, numbers.Integral):
        raise TypeError(f"n_dominant must be an integer >= 1, got {n_dominant!r}")
    if n_dominant < 1:
        raise ValueError(f"n_dominant must be an integer >= 1, got {n_dominant!r}")
    f_lo = _validate_frequency(f_min_hz, "f_min_hz")
    f_hi = math.inf if f_max_hz is None else _validate_frequency(f_max_hz, "f_max_hz")
    if f_hi < f_lo:
        raise ValueError(f"f_max_hz must be >= f_min_hz, got {f_max_hz!r} < {f_min_hz!r}")
    if sort not in _SORT_KEYS:
        raise ValueError(f"sort must be one of {_SORT_KEYS}, got {sort!r}")

    lam, part, sizes, defective, cond, notes = _modal_decomposition(A_mat)
    for note in notes:      # one warning per cluster, so that a caller can filter by cluster
        warnings.warn("mode_table: " + note, UserWarning, stacklevel=2)

    real_matrix = A_mat.dtype.kind != "c"
    k_dom = min(int(n_dominant), n)
    modes: list[Mode] = []
    for i in range(n):
        z = complex(lam[i])
        if real_matrix and z.imag < 0:
            continue  # represented by its conjugate
        f = abs(z.imag) / (2.0 * math.pi)
        if not f_lo <= f <= f_hi:
            continue
        mag = abs(z)
        zeta = -z.real / mag if mag > 0 else 0.0
        if z.imag == 0:
            tc: float | None = -1.0 / z.real if z.real != 0 else math.inf
        else:
            tc = None
        p = tuple(float(v) for v in part[:, i])
        order = sorted(range(n), key=lambda k, p=p: (-p[k], k))[:k_dom]
        modes.append(
            Mode(
                eigenvalue=z,
                frequency_hz=float(f),
                damping_ratio=float(zeta),
                time_constant=tc,
                participation=p,
                state_labels=labels,
                dominant=tuple((labels[k], p[k]) for k in order),
                paired=real_matrix and z.imag > 0,
                multiplicity=int(sizes[i]),
                defective=bool(defective[i]),
                condition=float(cond[i]),
            )
        )
    if sort == "damping":
        modes.sort(key=lambda m: (m.damping_ratio, -m.real, m.frequency_hz))
    else:
        modes.sort(key=lambda m: (-m.real, m.frequency_hz))
    return modes


def electromechanical_modes(
    modes: Iterable[Mode], f_range: tuple[float, float] = (0.1, 3.0)
) -> list[Mode]:
    """Oscillatory modes with frequency in ``f_range`` (Hz, inclusive).

    Parameters
    ----------
    modes : iterable of Mode
        A mode table, e.g. from :func:`mode_table`.
    f_range : (float, float), default (0.1, 3.0)
        Band in Hz, ``0 <= low <= high``; the default covers local-plant and
        inter-area electromechanical modes of synchronous machines.

    Returns
    -------
    list of Mode
        The oscillatory modes (non-zero imaginary part) in the band, in the
        input order.
    """
    if isinstance(f_range, (str, bytes)) or not isinstance(f_range, Sequence) or len(f_range) != 2:
        raise TypeError(f"f_range must be a pair (low_hz, high_hz), got {f_range!r}")
    lo = _validate_frequency(f_range[0], "f_range[0]")
    hi = _validate_frequency(f_range[1], "f_range[1]")
    if hi < lo:
        raise ValueError(f"f_range must satisfy low <= high, got {f_range!r}")
    out = []
    for m in modes:
        if not isinstance(m, Mode):
            raise TypeError(f"modes must contain Mode objects, got {type(m).__name__}")
        if m.oscillatory and lo <= m.frequency_hz <= hi:
            out.append(m)
    return out


def format_mode_table(modes: Iterable[Mode], *, precision: int = 4) -> str:
    """Markdown table of modes.

    Columns: row number, eigenvalue (``a ± jb`` for a conjugate pair),
    frequency (Hz), damping ratio, time constant (s; real modes only) and
    the dominant states with their participation factors.

    Parameters
    ----------
    modes : iterable of Mode
    precision : int, default 4
        Significant digits of the numbers.

    Returns
    -------
    str
        The table, one line per mode after a header, without a trailing
        newline.
    """
    if isinstance(precision, bool) or not isinstance(precision, numbers.Integral):
        raise TypeError(f"precision must be an integer >= 1, got {precision!r}")
    if precision < 1:
        raise ValueError(f"precision must be an integer >= 1, got {precision!r}")
    g = f".{int(precision)}g"

    def esc(text: str) -> str:
        return text.replace("|", r"\|")

    lines = [
        "| # | Eigenvalue (1/s) | f (Hz) | ζ | τ (s) | Dominant states |",
        "|---:|:---|---:|---:|---:|:---|",
    ]
    for k, m in enumerate(modes, start=1):
        if not isinstance(m, Mode):
            raise TypeError(f"modes must contain Mode objects, got {type(m).__name__}")
        if m.imag == 0:
            eig = format(m.real, g)
        else:
            sign = "±" if m.paired else ("+" if m.imag > 0 else "-")
            eig = f"{format(m.real, g)} {sign} j{format(abs(m.imag), g)}"
        tc = "—" if m.time_constant is None else format(m.time_constant, g)
        dom = ", ".join(f"{esc(name)} ({p:.2f})" for name, p in m.dominant)
        lines.append(
            f"| {k} | {eig} | {format(m.frequency_hz, g)} | {format(m.damping_ratio, g)} "
            f"| {tc} | {dom} |"
        )
    return "\n".join(lines)
