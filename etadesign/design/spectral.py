r"""Spectral quantities of a design point and their exact first-order sensitivities.

Eigenvalues of the undelayed loop :math:`A = A_0 + A_1`: for a simple eigenvalue
:math:`\lambda` with right and left eigenvectors :math:`v`, :math:`w`,

.. math::

    \frac{\partial\lambda}{\partial p_j} = \frac{w^H (\partial A/\partial p_j)\, v}{w^H v},
    \qquad
    \frac{\partial\zeta}{\partial p_j} = -\frac{\Re\lambda'\,|\lambda|^2
        - \Re\lambda\,\Re(\bar\lambda\lambda')}{|\lambda|^3}

for the damping ratio :math:`\zeta = -\Re\lambda/|\lambda|`.  Roots of the delayed loop,
:math:`M(s) = sI - A_0 - A_1 e^{-s\tau}`, :math:`M(s^*) v = 0`, :math:`w^H M(s^*) = 0`
(singular vectors of the smallest singular value):

.. math::

    \frac{\partial s^*}{\partial p_j} = \frac{w^H (\partial A_0/\partial p_j +
        \partial A_1/\partial p_j\, e^{-s^*\tau})\, v}{w^H (I + \tau A_1 e^{-s^*\tau})\, v}.

The rightmost delayed root is that of :func:`etadesign.analysis.delay_gain.rightmost_root`
(the delay spectrum by Chebyshev collocation with Newton refinement); a minimum over modes
carries the gradient of the minimising mode (a generalised gradient where two modes cross).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from etadesign.analysis.delay import delay_eigenvalues
from etadesign.analysis.delay_gain import rightmost_root

__all__ = ["Sensitive", "spectral_abscissa", "em_damping", "delayed_rightmost",
           "delayed_em_damping", "max_over_delays", "rightmost_roots", "continued_root",
           "tolerated_delay"]


@dataclass(frozen=True)
class Sensitive:
    """A scalar with its gradient and the root it came from.

    Attributes
    ----------
    value : float
    grad : ndarray
        :math:`\\partial\\,\\mathrm{value}/\\partial p_j` in the order of the names given.
    root : complex
        The eigenvalue or delayed root that sets ``value`` (NaN if none).
    """

    value: float
    grad: np.ndarray
    root: complex = complex(np.nan, np.nan)


def _eig(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lam, vl, vr = sla.eig(A, left=True, right=True)
    return lam, vl, vr


def _dlam(i: int, vl: np.ndarray, vr: np.ndarray, dA: Sequence[np.ndarray]) -> np.ndarray:
    w, v = vl[:, i], vr[:, i]
    den = np.vdot(w, v)
    return np.array([np.vdot(w, d @ v) / den for d in dA])


def _dzeta(lam: complex, dl: np.ndarray) -> np.ndarray:
    r = abs(lam)
    return -(dl.real * r**2 - lam.real * (np.conj(lam) * dl).real) / r**3


def spectral_abscissa(A: np.ndarray, dA: Sequence[np.ndarray], *, zero_tol: float = 1e-3
                      ) -> Sensitive:
    """Largest real part of the eigenvalues with :math:`|\\lambda| \\ge` ``zero_tol``."""
    lam, vl, vr = _eig(A)
    keep = np.flatnonzero(np.abs(lam) >= zero_tol)
    i = int(keep[np.argmax(lam[keep].real)])
    return Sensitive(float(lam[i].real), _dlam(i, vl, vr, dA).real, complex(lam[i]))


def _band(lam: np.ndarray, band: tuple[float, float]) -> np.ndarray:
    f = np.abs(lam.imag) / (2 * np.pi)
    return np.flatnonzero((lam.imag > 0) & (f >= band[0]) & (f <= band[1]))


def em_damping(A: np.ndarray, dA: Sequence[np.ndarray], band: tuple[float, float]
               ) -> Sensitive:
    """Smallest damping ratio of the oscillatory eigenvalues in ``band`` (Hz).

    ``value`` is 1 (critically damped) when the band holds no oscillatory mode.
    """
    lam, vl, vr = _eig(A)
    idx = _band(lam, band)
    if not idx.size:
        return Sensitive(1.0, np.zeros(len(dA)))
    z = -lam[idx].real / np.abs(lam[idx])
    i = int(idx[np.argmin(z)])
    return Sensitive(float(z.min()), _dzeta(lam[i], _dlam(i, vl, vr, dA)), complex(lam[i]))


def _droot(s: complex, A0: np.ndarray, A1: np.ndarray, tau: float,
           dA0: Sequence[np.ndarray], dA1: Sequence[np.ndarray]) -> np.ndarray:
    e = np.exp(-s * tau)
    n = A0.shape[0]
    M = s * np.eye(n) - A0 - A1 * e
    U, _, Vh = np.linalg.svd(M)
    v, w = Vh[-1].conj(), U[:, -1]
    den = np.vdot(w, (np.eye(n) + tau * A1 * e) @ v)
    return np.array([np.vdot(w, (d0 + d1 * e) @ v) / den for d0, d1 in zip(dA0, dA1,
                                                                          strict=True)])


def delayed_rightmost(A0: np.ndarray, A1: np.ndarray, tau: float,
                      dA0: Sequence[np.ndarray], dA1: Sequence[np.ndarray], *,
                      zero_tol: float = 1e-3) -> Sensitive:
    """Real part of the rightmost root of the delayed loop at ``tau`` (structural zeros out)."""
    if tau == 0.0:
        return spectral_abscissa(A0 + A1, [a + b for a, b in zip(dA0, dA1, strict=True)],
                                 zero_tol=zero_tol)
    s = rightmost_root(A0, A1, tau, zero_tol=zero_tol)
    return Sensitive(float(s.real), _droot(s, A0, A1, tau, dA0, dA1).real, s)


def continued_root(A0: np.ndarray, A1: np.ndarray, tau: float, s0: complex, *,
                   steps: int = 4, tol: float = 1e-10, max_newton: int = 30) -> complex:
    r"""The root of the delayed loop at ``tau`` continued from the root ``s0`` at 0 delay.

    The delay is raised in ``steps`` equal steps; at each, Newton's method on
    :math:`\det M(s)`, :math:`s \leftarrow s - 1/\operatorname{tr}(M(s)^{-1} M'(s))`,
    :math:`M' = I + \tau A_1 e^{-s\tau}`, starts from the previous root.  NaN if Newton
    fails to converge (the root left the branch).
    """
    n = A0.shape[0]
    eye = np.eye(n)
    s = complex(s0)
    for t in np.linspace(tau / steps, tau, steps):
        for _ in range(max_newton):
            e = np.exp(-s * t)
            M = s * eye - A0 - A1 * e
            try:
                q = np.trace(np.linalg.solve(M, eye + t * A1 * e))
            except np.linalg.LinAlgError:
                break
            ds = -1.0 / q
            s += ds
            if abs(ds) <= tol * max(1.0, abs(s)):
                break
        else:
            return complex(np.nan, np.nan)
    return s


def rightmost_roots(A0: np.ndarray, A1: np.ndarray, tau: float,
                    dA0: Sequence[np.ndarray], dA1: Sequence[np.ndarray], *, count: int = 4,
                    zero_tol: float = 1e-3) -> list[Sensitive]:
    """The ``count`` rightmost roots (one of each conjugate pair), rightmost first.

    Their real parts, each with its gradient, as separate constraints keep the next root
    in view when the rightmost changes (the maximum alone is not differentiable there).
    The roots are those of :func:`etadesign.analysis.delay.delay_eigenvalues` as
    :func:`etadesign.analysis.delay_gain.rightmost_root` computes them (its default
    collocation), or the eigenvalues for ``tau = 0``.
    """
    if tau == 0.0:
        lam, vl, vr = _eig(A0 + A1)
        dA = [a + b for a, b in zip(dA0, dA1, strict=True)]
        keep = np.flatnonzero((np.abs(lam) >= zero_tol) & (lam.imag >= 0))
        keep = keep[np.argsort(-lam[keep].real)][:count]
        return [Sensitive(float(lam[i].real), _dlam(i, vl, vr, dA).real, complex(lam[i]))
                for i in keep]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        roots = delay_eigenvalues(A0, [(A1, tau)], n_roots=max(8, 2 * count), n_nodes=24,
                                  reduced=True)
    roots = roots[(np.abs(roots) >= zero_tol) & (roots.imag >= 0)]
    top = roots[np.argsort(-roots.real)][:count]
    s0 = rightmost_root(A0, A1, tau, zero_tol=zero_tol)
    if not top.size or s0.real > top[0].real + 1e-9:
        top = np.concatenate([[complex(s0.real, abs(s0.imag))], top])[:count]
    return [Sensitive(float(s.real), _droot(complex(s), A0, A1, tau, dA0, dA1).real,
                      complex(s)) for s in top]


def delayed_em_damping(A0: np.ndarray, A1: np.ndarray, tau: float,
                       dA0: Sequence[np.ndarray], dA1: Sequence[np.ndarray],
                       band: tuple[float, float]) -> Sensitive:
    """Smallest damping ratio of the delayed loop's electromechanical roots (Hz band).

    Each oscillatory eigenvalue of the undelayed loop in ``band`` is continued to the delay
    ``tau`` (:func:`continued_root`); the roots still in the band count.  1 when none is.
    """
    if tau == 0.0:
        return em_damping(A0 + A1, [a + b for a, b in zip(dA0, dA1, strict=True)], band)
    lam = np.linalg.eigvals(A0 + A1)
    roots = np.array([continued_root(A0, A1, tau, s) for s in lam[_band(lam, band)]],
                     dtype=complex)
    roots = roots[np.isfinite(roots)]
    idx = _band(roots, band)
    if not idx.size:
        return Sensitive(1.0, np.zeros(len(dA0)))
    z = -roots[idx].real / np.abs(roots[idx])
    s = complex(roots[idx[np.argmin(z)]])
    ds = _droot(s, A0, A1, tau, dA0, dA1)
    return Sensitive(float(z.min()), _dzeta(s, ds), s)


def max_over_delays(A0: np.ndarray, A1: np.ndarray, tau: float,
                    dA0: Sequence[np.ndarray], dA1: Sequence[np.ndarray], *, n_grid: int = 16,
                    zero_tol: float = 1e-3) -> Sensitive:
    r""":math:`\max_{0 < t \le \tau} \Re s^*(t)` of the rightmost root, with its gradient.

    The rightmost real part is taken on ``n_grid`` delays evenly spaced in (0, tau], the
    three largest interior local maxima refined by a bounded scalar search between their
    neighbours; the gradient is that
    of the rightmost root at the maximising delay (the envelope theorem).  Stability over the
    whole interval, not only at its end, is what a delay margin means.
    """
    from scipy.optimize import minimize_scalar

    def sig(t: float) -> float:
        return rightmost_root(A0, A1, float(t), zero_tol=zero_tol).real

    ts = np.linspace(tau / n_grid, tau, n_grid)
    vals = np.array([sig(t) for t in ts])
    k = int(np.argmax(vals))
    t_best, v_best = float(ts[k]), float(vals[k])
    # every interior local maximum of the samples (the three largest) is refined
    peaks = [i for i in range(n_grid - 1)
             if vals[i] >= vals[i + 1] and (i == 0 or vals[i] >= vals[i - 1])]
    for i in sorted(peaks, key=lambda i: -vals[i])[:3]:
        lo = float(ts[i - 1]) if i > 0 else 0.5 * float(ts[0])
        res = minimize_scalar(lambda t: -sig(t), bounds=(lo, float(ts[i + 1])),
                              method="bounded", options={"xatol": 1e-4 * tau})
        if -res.fun > v_best:
            t_best, v_best = float(res.x), float(-res.fun)
    r = delayed_rightmost(A0, A1, t_best, dA0, dA1, zero_tol=zero_tol)
    return Sensitive(r.value, r.grad, r.root)


def tolerated_delay(A0: np.ndarray, A1: np.ndarray, *, tau_max: float = 0.2,
                    n_scan: int = 40, rtol: float = 1e-3, zero_tol: float = 1e-3,
                    sigma_min: float = 0.0) -> float:
    """Largest delay up to which the loop stays stable (s): scan, then bisection.

    The scan runs over 8 delays geometric from ``tau_max/1000`` to ``tau_max/n_scan`` and
    ``n_scan`` evenly spaced up to ``tau_max`` (a stability window narrower than
    ``tau_max/n_scan`` can escape it); the first unstable one and the stable one before it
    bracket the delay margin, refined by bisection to ``rtol`` relative.  0 if the undelayed
    loop is unstable, ``inf`` if every scanned delay is stable (the margin exceeds
    ``tau_max``).
    """
    def stable(tau: float) -> bool:
        return rightmost_root(A0, A1, tau, zero_tol=zero_tol).real < -sigma_min

    if not stable(0.0):
        return 0.0
    lo = 0.0
    grid = np.union1d(np.geomspace(tau_max / 1000, tau_max / n_scan, 8),
                      np.linspace(tau_max / n_scan, tau_max, n_scan))
    for tau in grid:
        if not stable(float(tau)):
            hi = float(tau)
            break
        lo = float(tau)
    else:
        return float("inf")
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return 0.5 * (lo + hi)
