r"""Exact evaluation of an LTI system on the imaginary axis (or the unit circle).

:math:`G(x)` at :math:`x = j\omega` (continuous time) or :math:`x = e^{j\omega\,dt}`
(discrete time), at one frequency for the root searches of the margins and on a grid,
``inf`` at a pole and without python-control's warnings.

Functions
---------
lti_point_evaluator
    ``w -> G(x(w))`` as a matrix, for one frequency at a time.
lti_response
    ``G(x(w))`` on a grid, shape ``(p, m, N)``.
"""

from __future__ import annotations

from collections.abc import Callable

import control
import numpy as np

__all__ = ["lti_point_evaluator", "lti_response"]


def lti_point_evaluator(sys: control.LTI) -> Callable[[float], np.ndarray]:
    r"""Exact evaluation of an LTI system at one frequency (rad/s) as a matrix.

    Transfer functions are evaluated with ``numpy.polyval`` per entry and
    state-space systems as :math:`C (xI - A)^{-1} B + D`, with
    :math:`x = j\omega` (continuous time) or :math:`e^{j\omega\,dt}`
    (discrete time); this is what ``sys(x)`` computes, without its overhead in
    the inner loops of the root searches.

    Parameters
    ----------
    sys : control.LTI
        Transfer function, state-space system or other LTI object (evaluated by
        ``sys(x)``).

    Returns
    -------
    callable
        ``w -> (p, m)`` complex array, ``inf`` at a pole.
    """
    p, m = sys.noutputs, sys.ninputs
    if sys.isdtime(strict=True):
        dt = 1.0 if sys.dt is True else float(sys.dt)

        def point(w: float) -> complex:
            return complex(np.exp(1j * w * dt))

    else:

        def point(w: float) -> complex:
            return complex(0.0, w)

    if isinstance(sys, control.TransferFunction):
        entries = [
            [(np.asarray(sys.num[i][j]), np.asarray(sys.den[i][j])) for j in range(m)]
            for i in range(p)
        ]

        def ev(w: float) -> np.ndarray:
            x = point(w)
            with np.errstate(divide="ignore", invalid="ignore"):  # a pole gives inf
                return np.array(
                    [
                        [np.polyval(num, x) / np.polyval(den, x) for num, den in row]
                        for row in entries
                    ],
                    dtype=complex,
                )

    elif isinstance(sys, control.StateSpace) and sys.nstates > 0:
        A, B, C, D = (np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.D))
        eye = np.eye(A.shape[0])

        def ev(w: float) -> np.ndarray:
            try:
                return C @ np.linalg.solve(point(w) * eye - A, B) + D
            except np.linalg.LinAlgError:  # a pole at this frequency
                return np.full((p, m), complex(np.inf, 0.0))

    else:

        def ev(w: float) -> np.ndarray:
            val = sys(point(w), squeeze=False, warn_infinite=False)
            return np.asarray(val, dtype=complex).reshape(p, m)

    return ev


def lti_response(sys: control.LTI, omega: np.ndarray) -> np.ndarray:
    r"""Frequency response of an LTI system on a grid, ``inf`` at poles, without warnings.

    Parameters
    ----------
    sys : control.LTI
        Transfer function or state-space system (continuous, or discrete evaluated at
        :math:`e^{j\omega\,dt}`).
    omega : numpy.ndarray, shape (N,)
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray of complex, shape (p, m, N)
        :math:`G(j\omega_k)` for each frequency.
    """
    if sys.isdtime(strict=True):
        dt = 1.0 if sys.dt is True else float(sys.dt)
        x = np.exp(1j * omega * dt)
    else:
        x = 1j * omega
    with np.errstate(divide="ignore", invalid="ignore"):
        resp = sys(x, squeeze=False, warn_infinite=False)
    return np.asarray(resp, dtype=complex).reshape(sys.noutputs, sys.ninputs, omega.size)
