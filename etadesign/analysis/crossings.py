r"""Crossings of a function sampled on a frequency grid: located, then refined.

A crossing of :math:`f(\omega) = 0` is located on the grid by a sign change
(:func:`brackets_root`, :func:`linear_crossing`) and refined by a bracketed root search
(:func:`refine_root`) where :math:`f` can be evaluated at any frequency; minima (the
stability margin) likewise (:func:`refine_minimum`).

Functions
---------
brackets_root
    Whether an interval of the grid brackets a zero.
linear_crossing
    The zero of the chord.
interpolate_linear
    Linear interpolation of complex values.
refine_root
    Bracketed root search near a grid crossing.
refine_minimum
    Bounded minimum search near a grid minimum.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.optimize

__all__ = ["brackets_root", "interpolate_linear", "linear_crossing", "refine_minimum",
           "refine_root"]

# brentq tolerances for the refinement of crossings
_XTOL = 1e-14
_RTOL = 4 * np.finfo(float).eps


def brackets_root(fa: float, fb: float, last: bool) -> bool:
    """Whether ``f`` changes sign on [a, b) from ``fa = f(a)`` to ``fb = f(b)``.

    A zero at the right end counts only for the last interval (``last``), so that a
    zero on a grid point is found once; a non-finite value brackets nothing.
    """
    if not (np.isfinite(fa) and np.isfinite(fb)):
        return False
    if fa == 0.0:
        return True
    if fb == 0.0:
        return last
    return fa * fb < 0


def linear_crossing(fa: float, fb: float, a: float, b: float) -> float:
    """The zero of the line through ``(a, fa)`` and ``(b, fb)``: :math:`a + (b - a)
    f_a/(f_a - f_b)` (``a`` for a flat line)."""
    if fa == fb:
        return float(a)
    return float(a + (b - a) * fa / (fa - fb))


def interpolate_linear(za: complex, zb: complex, a: float, b: float, w: float) -> complex:
    """The value at ``w`` of the line through ``(a, za)`` and ``(b, zb)`` (complex values)."""
    t = 0.0 if b == a else (w - a) / (b - a)
    return complex(za + t * (zb - za))


def refine_root(f: Callable[[float], float], w0: float, grid: np.ndarray) -> float:
    """Root of ``f`` near ``w0``, bracketed by the neighbouring grid points.

    The brackets tried widen by one grid point on each side up to twice; the root is
    found by ``scipy.optimize.brentq`` (``xtol`` 1e-14, ``rtol`` 4 eps); ``w0`` is
    returned when no bracket changes sign.
    """
    k = int(np.clip(np.searchsorted(grid, w0) - 1, 0, grid.size - 2))
    for width in (0, 1, 2):
        a = grid[max(k - width, 0)]
        b = grid[min(k + 1 + width, grid.size - 1)]
        try:
            fa, fb = f(a), f(b)
        except (ZeroDivisionError, FloatingPointError):
            continue
        if not (np.isfinite(fa) and np.isfinite(fb)):
            continue
        if fa == 0.0:
            return float(a)
        if fb == 0.0:
            return float(b)
        if fa * fb < 0:
            return float(scipy.optimize.brentq(f, a, b, xtol=_XTOL, rtol=_RTOL))
    return float(w0)


def refine_minimum(f: Callable[[float], float], w0: float, grid: np.ndarray) -> float:
    """Minimum of ``f`` between the grid points around ``w0`` (bounded scalar search);
    ``w0`` is kept if it is lower."""
    k = int(np.clip(np.searchsorted(grid, w0), 0, grid.size - 1))
    a = grid[max(k - 1, 0)]
    b = grid[min(k + 1, grid.size - 1)]
    if b <= a:
        return float(w0)
    res = scipy.optimize.minimize_scalar(
        f, bounds=(a, b), method="bounded", options={"xatol": 1e-12 * max(b, 1e-300)}
    )
    return float(res.x) if f(res.x) <= f(w0) else float(w0)
