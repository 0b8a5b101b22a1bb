r"""Frequency grids of the margin searches: a given grid checked, the default grid built.

The default grid (:func:`default_omega`) spans the loop's characteristic frequencies
(:func:`characteristic_frequencies`: poles, zeros, :math:`1/\tau`) with two decades on
each side, 100 points a decade, and resolves a delay's phase :math:`\omega\tau` with a
linear part of step 0.2 rad.

Functions
---------
as_omega
    Check and sort a given grid.
characteristic_frequencies
    Moduli of the poles and zeros, and :math:`1/\tau`.
default_omega
    The default grid of a loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import control
import numpy as np

__all__ = ["as_omega", "characteristic_frequencies", "default_omega"]

# default frequency grid
_POINTS_PER_DECADE = 100
_MAX_EXTRA_DECADES = 6
_GAIN_FLOOR = 1e-2  # the grid extends upwards until the loop gain is below this
_DELAY_PHASE_STEP = 0.2  # rad of delay phase per grid step at high frequency
_MAX_LINEAR_POINTS = 20000


def as_omega(omega: Any, name: str = "omega") -> np.ndarray:
    """A frequency grid checked and sorted.

    Parameters
    ----------
    omega : array_like
        Real frequencies in rad/s, finite and >= 0, at least 2 distinct.
    name : str, default "omega"
        Parameter name used in the error messages.

    Returns
    -------
    numpy.ndarray, shape (N,)
        The distinct frequencies, increasing.

    Raises
    ------
    TypeError
        For a non-real array.
    ValueError
        For fewer than 2 distinct frequencies, a negative or non-finite one.
    """
    w = np.asarray(omega)
    if w.dtype == bool or w.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be a real 1-D array of frequencies in rad/s, got {omega!r}")
    w = np.atleast_1d(w.astype(float))
    if w.ndim != 1 or w.size < 2:
        raise ValueError(f"{name} must be a 1-D array of at least 2 frequencies, got {omega!r}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"{name} must contain finite frequencies >= 0 rad/s")
    w = np.unique(w)
    if w.size < 2:
        raise ValueError(f"{name} must contain at least 2 distinct frequencies")
    return w


def characteristic_frequencies(sys: control.LTI, tau: float) -> list[float]:
    r"""Characteristic frequencies (rad/s) of a system: the moduli of its poles and zeros
    (discrete time: of :math:`\ln(z)/dt`) and :math:`1/\tau`; ``[1.0]`` if there is none.

    Parameters
    ----------
    sys : control.LTI
    tau : float
        Loop delay (s), >= 0.

    Returns
    -------
    list of float
    """
    feats: list[float] = []
    for getter in (sys.poles, sys.zeros):
        try:
            vals = np.asarray(getter(), dtype=complex)
        except Exception:  # zeros of some MIMO systems need optional packages
            continue
        if sys.isdtime(strict=True):
            dt = 1.0 if sys.dt is True else float(sys.dt)
            vals = vals[vals != 0]
            with np.errstate(all="ignore"):
                vals = np.log(vals) / dt
        mags = np.abs(vals)
        feats.extend(float(v) for v in mags[np.isfinite(mags) & (mags > 0)])
    if tau > 0:
        feats.append(1.0 / tau)
    return feats or [1.0]


def default_omega(sys: control.LTI, tau: float, gain: Callable[[float], float]) -> np.ndarray:
    r"""Default grid: log-spaced around the system's features, extended until the
    loop gain is large at the low end and small at the high end, plus a linear
    grid fine enough for the delay's phase.

    Parameters
    ----------
    sys : control.LTI
        The loop (its poles, zeros and sampling time set the range).
    tau : float
        Loop delay (s), >= 0.
    gain : callable
        ``w -> |L(jw)|`` (a loop gain; for a square loop the largest eigenvalue modulus).

    Returns
    -------
    numpy.ndarray
        Increasing frequencies (rad/s): two decades beyond the features on each side,
        extended by up to six decades until the gain is >= 1 at the low end and below
        :math:`10^{-2}` at the high end (below the Nyquist frequency in discrete time);
        with a delay, cut where the gain falls below :math:`10^{-2}` for good and joined
        with a linear grid of step :math:`0.2/\tau` there.
    """
    feats = characteristic_frequencies(sys, tau)
    lo = 10.0 ** (math.floor(math.log10(min(feats))) - 2)
    hi = 10.0 ** (math.ceil(math.log10(max(feats))) + 2)
    with np.errstate(all="ignore"):
        for _ in range(_MAX_EXTRA_DECADES):
            if gain(lo) >= 1.0:
                break
            lo /= 10.0
        for _ in range(_MAX_EXTRA_DECADES):
            if gain(hi) < _GAIN_FLOOR:
                break
            hi *= 10.0
    nyquist = math.inf
    if sys.isdtime(strict=True):
        dt = 1.0 if sys.dt is True else float(sys.dt)
        nyquist = math.pi / dt
        hi = min(hi, nyquist * (1 - 1e-9))
        lo = min(lo, hi / 1e3)
    n_dec = math.log10(hi / lo)
    w = np.logspace(math.log10(lo), math.log10(hi), int(math.ceil(n_dec * _POINTS_PER_DECADE)) + 1)
    if tau > 0:
        with np.errstate(all="ignore"):
            g = np.array([gain(x) for x in w])
        above = w[g >= _GAIN_FLOOR]
        top = min(hi, 1.2 * float(above[-1])) if above.size else hi
        # beyond `top` a log grid would alias the delay's phase: stop there
        w = w[w <= top]
        n_lin = min(_MAX_LINEAR_POINTS, int(math.ceil(top * tau / _DELAY_PHASE_STEP)) + 1)
        if n_lin > 2:
            w = np.union1d(w, np.linspace(lo, top, n_lin))
    return w
