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

Numerically repeated and defective eigenvalues are clustered by
:mod:`etadesign.analysis.eigen_clusters` (the participation factors of their joint
invariant subspace, the cluster mean as the eigenvalue, a ``UserWarning`` per cluster).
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

from etadesign.analysis.eigen_clusters import modal_decomposition
from etadesign.analysis.json_values import json_safe

__all__ = [
    "Mode",
    "electromechanical_modes",
    "format_mode_table",
    "mode_table",
]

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
        belongs to (1 for a simple eigenvalue; see
        :mod:`etadesign.analysis.eigen_clusters`).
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
    eigenvalues are handled as described in :mod:`etadesign.analysis.eigen_clusters`
    and produce a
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

    lam, part, sizes, defective, cond, notes = modal_decomposition(A_mat)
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
