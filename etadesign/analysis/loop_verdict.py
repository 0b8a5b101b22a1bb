r"""The stability verdict of a closed loop from its exact rightmost root.

The loop :math:`L(s)e^{-s\tau}` in negative feedback has the closed loop
:math:`\dot x = A x - B C x(t - \tau)` (a state-space realisation of :math:`L`), whose
roots are computed exactly (:func:`etadesign.analysis.delay.delay_eigenvalues`); every
margin of :mod:`etadesign.analysis.margins` is gated on this verdict.

Functions
---------
closed_loop_rightmost_root
    Rightmost root of the (delayed) closed loop of a return ratio.
closed_loop_verdict
    (stable, rightmost root), or a root given by the caller checked.
"""

from __future__ import annotations

import math
import numbers
import warnings
from typing import Any

import control
import numpy as np

from etadesign.analysis.delay import as_delay, delay_eigenvalues

__all__ = ["closed_loop_rightmost_root", "closed_loop_verdict"]


def closed_loop_rightmost_root(L: Any, delay: float = 0.0, *,
                               zero_tol: float = 0.0) -> complex | None:
    r"""Rightmost characteristic root of the closed loop of a return ratio.

    The loop is :math:`L(s) e^{-s\tau}` in *negative* feedback (return
    difference :math:`I + L e^{-s\tau}`). With a state-space realisation
    :math:`(A, B, C, D)` of :math:`L` the closed loop is

    .. math::

        \dot x = A x - B C\, x(t - \tau) \quad (D = 0), \qquad
        \dot x = (A - B (I + D)^{-1} C)\, x \quad (\tau = 0),

    whose roots are computed exactly (:func:`etadesign.analysis.delay.
    delay_eigenvalues`; eigenvalues without delay). Discrete-time loops
    without delay give the closed-loop eigenvalue of largest modulus.

    Parameters
    ----------
    L : control.TransferFunction or control.StateSpace
        Square return ratio. Frequency-response data and other objects give
        ``None`` (the closed loop cannot be formed from them).
    delay : float, default 0.0
        Loop delay :math:`\tau` (s, finite, >= 0).
    zero_tol : float, default 0.0
        Roots with :math:`|s| <` ``zero_tol`` (discrete time: :math:`|z - 1|
        <` ``zero_tol``) are left out: structural zero roots of an invariance,
        which no feedback moves.

    Returns
    -------
    complex or None
        The root of largest real part (discrete time: largest modulus);
        ``None`` if the closed loop cannot be formed here (FRD data, a
        discrete-time loop with a delay, a delayed loop with direct
        feedthrough -- a neutral system --, an ill-posed loop with
        :math:`\det(I + D) = 0`) or has no root left.

    Raises
    ------
    TypeError, ValueError
        For a non-square loop or a bad ``delay`` / ``zero_tol``.
    """
    tau = as_delay(delay, "delay")
    zt = as_delay(zero_tol, "zero_tol")
    if isinstance(L, control.FrequencyResponseData) or not isinstance(L, control.LTI):
        return None
    if L.ninputs != L.noutputs:
        raise ValueError(f"L must be square, got {L.noutputs} outputs x {L.ninputs} inputs")
    ss = L if isinstance(L, control.StateSpace) else control.ss(L)
    A, B, C, D = (np.asarray(M, dtype=float) for M in (ss.A, ss.B, ss.C, ss.D))
    n, m = A.shape[0], ss.ninputs
    if n == 0:
        return None
    dtime = ss.isdtime(strict=True)
    if tau == 0.0 or not np.any(D):
        IpD = np.eye(m) + D
        if tau == 0.0 and abs(np.linalg.det(IpD)) < 1e-12 * max(1.0, np.abs(D).max()):
            return None
    else:
        return None  # a delayed direct feedthrough: neutral type, not handled here
    if tau == 0.0:
        roots = np.linalg.eigvals(A - B @ np.linalg.solve(IpD, C))
        keep = np.abs(roots - (1.0 if dtime else 0.0)) >= zt
        roots = roots[keep]
        if not roots.size:
            return None
        return complex(roots[np.argmax(np.abs(roots) if dtime else roots.real)])
    if dtime:
        return None
    # fixed collocation grids, checked against a finer one: the automatic node growth of
    # delay_eigenvalues can chase far-left roots for long; only the rightmost one matters
    A1 = -B @ C
    best = None
    for nodes in (24, 36, 60, 100):
        for k in (8, 16, 32):
            with warnings.catch_warnings():   # fewer roots than asked: only the first counts
                warnings.filterwarnings("ignore", message="delay_eigenvalues found")
                roots = delay_eigenvalues(A, [(A1, tau)], n_roots=k, n_nodes=nodes)
            roots = roots[np.abs(roots) >= zt]
            if roots.size:
                break
        if not roots.size:
            return None
        r = complex(roots[np.argmax(roots.real)])
        if best is not None and abs(r - best) <= 1e-8 * max(1.0, abs(r)):
            return r
        best = r
    return best


def closed_loop_verdict(L: Any, tau: float, zero_tol: float,
             given: complex | None) -> tuple[bool | None, complex | None]:
    """(stable, rightmost root) of the closed loop; ``given`` overrides the computation.

    Parameters
    ----------
    L : Any
        The return ratio (an LTI system; anything else gives no verdict unless ``given``).
    tau : float
        Loop delay (s), checked.
    zero_tol : float
        As for :func:`closed_loop_rightmost_root`.
    given : complex or None
        The rightmost root known to the caller.

    Returns
    -------
    (bool or None, complex or None)
        Stable when the root has a negative real part (discrete time: modulus below 1);
        ``(None, None)`` when the closed loop cannot be formed and no root is given.

    Raises
    ------
    TypeError, ValueError
        For a ``given`` that is not a finite complex number.
    """
    dtime = isinstance(L, control.LTI) and L.isdtime(strict=True)
    if given is not None:
        if isinstance(given, (bool, np.bool_)) or not isinstance(given, numbers.Number):
            raise TypeError(f"rightmost_root must be a complex number, got {given!r}")
        root = complex(given)
        if not (math.isfinite(root.real) and math.isfinite(root.imag)):
            raise ValueError(f"rightmost_root must be finite, got {given!r}")
    else:
        if isinstance(L, control.LTI):
            root = closed_loop_rightmost_root(L, tau, zero_tol=zero_tol)
        else:
            as_delay(zero_tol, "zero_tol")
            root = None
        if root is None:
            return None, None
    return (bool(abs(root) < 1.0) if dtime else bool(root.real < 0.0)), root
