r"""Characteristic loci: the eigenvalues of a square return ratio over frequency.

:math:`\lambda_i(j\omega)` are the eigenvalues of :math:`G(j\omega)e^{-j\omega\tau}`,
matched between neighbouring frequencies so that each locus is continuous; the
generalised Nyquist criterion counts their encirclements of :math:`-1`.

Functions
---------
characteristic_loci
    The loci of a loop on a grid.
loop_evaluators
    Grid and point evaluators of a square return ratio.
loci_on_grid
    The loci from a grid evaluator.
track_loci
    Eigenvalues ordered continuously in frequency.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.optimize

from etadesign.analysis.delay import as_delay
from etadesign.analysis.frequency_grid import as_omega
from etadesign.analysis.lti_evaluation import lti_point_evaluator, lti_response

__all__ = ["CharacteristicLoci", "characteristic_loci", "loci_on_grid", "loop_evaluators",
           "track_loci"]


@dataclass(frozen=True)
class CharacteristicLoci:
    r"""Characteristic loci of a square return ratio.

    Attributes
    ----------
    omega : numpy.ndarray, shape (N,)
        Frequencies in rad/s, increasing.
    loci : numpy.ndarray of complex, shape (m, N)
        ``loci[i, k]`` is the eigenvalue :math:`\lambda_i(j\omega_k)` of
        :math:`G(j\omega_k) e^{-j\omega_k\tau}`; each row is one locus,
        continuous in frequency.
    delay : float
        The delay :math:`\tau` (s) included.
    """

    omega: np.ndarray
    loci: np.ndarray
    delay: float = 0.0

    @property
    def n_loci(self) -> int:
        """Number of loci (the size of the return ratio)."""
        return int(self.loci.shape[0])


def loop_evaluators(
    G: Any, name: str = "G"
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[float], np.ndarray] | None, int]:
    """Evaluators of a square return ratio.

    Parameters
    ----------
    G : control.LTI, control.FrequencyResponseData or callable
        As for :func:`characteristic_loci`.
    name : str, default "G"
        Parameter name used in the error messages.

    Returns
    -------
    (callable, callable or None, int)
        The grid evaluator ``w -> (N, m, m)``, the point evaluator ``w -> (m, m)``
        (``None`` for frequency-response data) and the size ``m``.

    Raises
    ------
    TypeError, ValueError
        For another type, or a loop that is not square.
    """
    if isinstance(G, control.LTI):
        if G.ninputs != G.noutputs:
            raise ValueError(
                f"{name} must be square, got {G.noutputs} outputs x {G.ninputs} inputs"
            )
        m = int(G.ninputs)
        if isinstance(G, control.FrequencyResponseData):

            def on_grid(w: np.ndarray) -> np.ndarray:
                return np.moveaxis(np.asarray(G.eval(w, squeeze=False), dtype=complex), -1, 0)

            return on_grid, None, m
        point = lti_point_evaluator(G)

        def on_grid(w: np.ndarray) -> np.ndarray:
            return np.moveaxis(lti_response(G, w), -1, 0)

        return on_grid, point, m
    if callable(G):
        probe = np.asarray(G(1j), dtype=complex)
        if probe.ndim == 0:
            probe = probe.reshape(1, 1)
        if probe.ndim != 2 or probe.shape[0] != probe.shape[1] or probe.shape[0] == 0:
            raise ValueError(
                f"{name}(s) must return a square matrix, got shape {probe.shape} at s = 1j"
            )
        m = probe.shape[0]

        def point(w: float) -> np.ndarray:
            val = np.asarray(G(1j * w), dtype=complex)
            if val.ndim == 0:
                val = val.reshape(1, 1)
            if val.shape != (m, m):
                raise ValueError(
                    f"{name}(s) must return an {m}x{m} matrix, got shape {val.shape} "
                    f"at s = {1j * w}"
                )
            return val

        def on_grid(w: np.ndarray) -> np.ndarray:
            return np.stack([point(float(x)) for x in w])

        return on_grid, point, m
    raise TypeError(
        f"{name} must be a python-control LTI system, FrequencyResponseData or a "
        f"callable s -> square matrix, got {type(G).__name__}"
    )


def track_loci(eigs: np.ndarray) -> np.ndarray:
    """Order eigenvalues (N, m) so that each column is continuous in frequency.

    The first frequency is ordered by decreasing modulus; at each further
    frequency the eigenvalues are matched to a linear extrapolation of the
    previous two points by a minimum-total-distance assignment.
    """
    out = np.empty_like(eigs)
    first = eigs[0]
    out[0] = first[np.lexsort((np.angle(first), -np.abs(first)))]
    for k in range(1, eigs.shape[0]):
        pred = out[k - 1] if k == 1 else 2 * out[k - 1] - out[k - 2]
        with np.errstate(all="ignore"):
            cost = np.abs(pred[:, None] - eigs[k][None, :])
        cost = np.where(np.isfinite(cost), cost, 1e300)
        rows, cols = scipy.optimize.linear_sum_assignment(cost)
        out[k, rows] = eigs[k, cols]
    return out


def characteristic_loci(G: Any, omega: Any, *, delay: float = 0.0) -> CharacteristicLoci:
    r"""Characteristic loci: eigenvalues of the return ratio over frequency.

    For a square return ratio :math:`G(s)` (negative feedback, return
    difference :math:`I + G`), the characteristic loci are the eigenvalues
    :math:`\lambda_i(j\omega)` of :math:`G(j\omega) e^{-j\omega\tau}`, traced
    as continuous curves in frequency. By the generalised Nyquist criterion
    the closed loop is stable iff the loci, over the full Nyquist contour,
    encircle :math:`-1` anticlockwise as many times in total as :math:`G`
    has unstable poles.

    Parameters
    ----------
    G : control.LTI, control.FrequencyResponseData or callable
        Square return ratio: a python-control system (continuous time, or
        discrete time evaluated at :math:`e^{j\omega\,dt}`), frequency
        response data whose frequencies include ``omega``, or a function
        ``s -> (m, m) array`` evaluated at :math:`s = j\omega`.
    omega : array_like
        Frequencies in rad/s (>= 0, at least 2; sorted and de-duplicated).
    delay : float, default 0.0
        Delay :math:`\tau` (s) common to all loop channels.

    Returns
    -------
    CharacteristicLoci

    Notes
    -----
    Eigenvalues are matched between neighbouring frequencies by a
    minimum-total-distance assignment to a linear extrapolation of each
    locus, so loci stay continuous through close approaches and crossings as
    long as the grid resolves them; at a frequency where two eigenvalues
    coincide the continuation is ambiguous (as it is mathematically).
    """
    tau = as_delay(delay, "delay")
    on_grid, _, m = loop_evaluators(G)
    w = as_omega(omega)
    return loci_on_grid(on_grid, w, tau)


def loci_on_grid(on_grid: Callable, w: np.ndarray, tau: float) -> CharacteristicLoci:
    r"""The characteristic loci of :math:`G(j\omega)e^{-j\omega\tau}` on the checked grid
    ``w`` from the grid evaluator of :func:`loop_evaluators`; ValueError where ``G`` is
    not finite."""
    mats = on_grid(w)
    if not np.all(np.isfinite(mats)):
        k = int(np.argwhere(~np.all(np.isfinite(mats), axis=(1, 2)))[0, 0])
        raise ValueError(
            f"G is not finite at omega = {float(w[k])!r} rad/s (a pole on the imaginary axis?); "
            "choose omega avoiding it"
        )
    eigs = np.linalg.eigvals(mats) * np.exp(-1j * w * tau)[:, None]
    return CharacteristicLoci(omega=w, loci=track_loci(eigs).T.copy(), delay=tau)
