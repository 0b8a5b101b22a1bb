"""Delay–gain trade-off of eta-control: the largest stable K_eta for each delay.

The closed loop's Jacobian is affine in K_eta (the gain multiplies the
integrator input of the eta block, and the equilibrium does not depend on it:
the eta current is zero there), so the delayed linear model is

.. math::

    \\dot x = (A_0^{(0)} + K A_0^{(1)}) x + (A_1^{(0)} + K A_1^{(1)}) x(t - \\tau),

built once from two linearisations (K = 0 and K = 1) and checked at a third.
For each delay the stability boundary K*(tau) is a zero of the real part
sigma(K) of the rightmost exact characteristic root
(:func:`etadesign.analysis.delay.delay_eigenvalues`), which is continuous in
K: after a scan that brackets the first loss of stability (the boundary is
the smallest unstable gain; islands of stability above it are not reported)
it is found by bisection on the sign of sigma (``method="bisection"``, the
default) or by Brent's method on sigma (``method="brent"``), to the same
relative tolerance.  Brent's method gains nothing on the eta families: on
the stable side sigma is the real part of a slow mode (about -0.02 1/s,
almost independent of K) while the root that crosses rises steeply on the
other, so sigma is a kinked maximum of two branches and the secant and
inverse-quadratic steps fall back to bisection after costing an evaluation
each (Thevenin ``remote`` map: 19 evaluations per delay against 15).

Structural zero root: with the control frame aligned to the terminal voltage,
rotating every angle and Park vector of the closed loop by the same angle is
an invariance, so det(A_0 + A_1) = 0 and s = 0 is a root for every delay.
Roots with ``|s| < zero_tol`` are excluded from the stability verdict.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from etadesign.analysis.delay import delay_eigenvalues
from etadesign.analysis.linear import delayed_model
from etadesign.simulate import rightmost_mode, rightmost_of
from etadesign.simulation.delays import linear_dde

__all__ = ["GAIN_LIMIT_METHODS", "GainFamily", "gain_family", "rightmost_root",
           "stable_gain_limit", "DelayGainMap", "delay_gain_map", "simulate_dde", "growth_rate",
           "window_maxima", "envelope_rate"]

#: Root finders of :func:`stable_gain_limit` on the bracketed boundary.
GAIN_LIMIT_METHODS = ("bisection", "brent")


@dataclass
class GainFamily:
    """Affine family of delayed models in the gain K."""

    A0: tuple[np.ndarray, np.ndarray]
    A1: tuple[np.ndarray, np.ndarray]
    state_labels: list[str]
    affinity_error: float = float("nan")

    def at(self, K: float) -> tuple[np.ndarray, np.ndarray]:
        return self.A0[0] + K * self.A0[1], self.A1[0] + K * self.A1[1]


def gain_family(make_closed_loop: Callable[[float], object], signals: Sequence[str], *,
                destinations: Sequence[str] | None = None, check_at: float = 0.5,
                tol: float = 1e-6) -> GainFamily:
    """Build the affine family from closed loops at K = 0, 1 and check it at ``check_at``.

    Raises ``ValueError`` if the Jacobian is not affine in K to ``tol``
    (relative to its norm), which would make the family wrong.
    """
    models = {K: delayed_model(make_closed_loop(K), signals, 0.0, destinations=destinations)
              for K in (0.0, 1.0, check_at)}
    fam = GainFamily((models[0.0].A0, models[1.0].A0 - models[0.0].A0),
                     (models[0.0].A1, models[1.0].A1 - models[0.0].A1),
                     models[0.0].state_labels)
    A0c, A1c = fam.at(check_at)
    scale = max(np.max(np.abs(models[1.0].A0)), np.max(np.abs(models[1.0].A1)), 1.0)
    err = max(np.max(np.abs(A0c - models[check_at].A0)),
              np.max(np.abs(A1c - models[check_at].A1))) / scale
    fam.affinity_error = float(err)
    if err > tol:
        raise ValueError(f"gain_family: the Jacobian is not affine in the gain (relative "
                         f"error {err:.2e} > {tol:.0e})")
    return fam


def rightmost_root(A0: np.ndarray, A1: np.ndarray, tau: float, *, zero_tol: float = 1e-3,
                   n_roots: int = 8, n_nodes: int = 24, reduced: bool = True) -> complex:
    """Rightmost characteristic root, the structural zero roots excluded
    (:func:`etadesign.simulate.rightmost_of`, the rule of a run's start too).

    ``zero_tol`` (rad/s) must exceed the square root of the Jacobian's error:
    the rotational invariance gives a defective double zero, which a
    perturbation eps splits into roots of size sqrt(eps).  ``reduced``: collocate
    only the history of the delayed signals (:func:`etadesign.analysis.delay.
    delay_eigenvalues`; the same roots, ``False`` for the full generator).
    """
    for n in (n_roots, 2 * n_roots, 4 * n_roots):
        if tau == 0.0:
            lam = rightmost_mode(A0 + A1, zero_tol)
        else:
            lam = rightmost_of(delay_eigenvalues(A0, [(A1, tau)], n_roots=n, n_nodes=n_nodes,
                                                 reduced=reduced), zero_tol)
        if not np.isnan(lam.real):
            return lam
    raise RuntimeError("rightmost_root: only structural zero roots were found")


def stable_gain_limit(fam: GainFamily, tau: float, *, k_max: float = 5.0,
                      n_scan: int = 12, rtol: float = 1e-3, method: str = "bisection",
                      **root_kw) -> float:
    """Largest K in (0, k_max] below which the delayed loop is stable (inf if all are).

    Scan of ``n_scan`` gains from ``k_max/1000`` to ``k_max``; the first unstable one
    ``hi`` and the stable one before it ``lo`` bracket K*.  If ``lo`` would be 0, ``hi`` is
    halved until a stable gain is found (as bisection does).  Then, with ``method``:

    * ``"bisection"`` (default): bisection on the sign of sigma(K) = Re(rightmost root)
      until ``hi - lo <= rtol * hi``, returning the midpoint;
    * ``"brent"``: :func:`scipy.optimize.brentq` on sigma in [lo, hi], stopped when K*
      is bracketed to within ``rtol/2 * K`` (see the module docstring for why it is not
      the default).

    Either way the error is at most ``rtol/2`` relative (bisection: of ``hi``).  Assumes
    that at K = 0 the delayed signals feed no loop (true of the eta families: the gain
    multiplies the eta integrator's input), so K = 0 is judged without the delay; 0 is
    returned if that loop is unstable or no stable gain is found down to 1e-9 k_max.
    """
    if method not in GAIN_LIMIT_METHODS:
        raise ValueError(f"stable_gain_limit: parameter 'method' = {method!r}; accepted: "
                         f"{list(GAIN_LIMIT_METHODS)}")
    sigmas: dict[float, float] = {}

    def sigma(K: float) -> float:
        # each gain is evaluated once: brentq starts from the bracket's ends
        if K not in sigmas:
            sigmas[K] = rightmost_root(*fam.at(K), tau, **root_kw).real
        return sigmas[K]

    def unstable(K: float) -> bool:
        return sigma(K) > 0

    grid = np.geomspace(k_max / 10 ** 3, k_max, n_scan)
    lo = 0.0
    hi = None
    for K in grid:
        if unstable(K):
            hi = K
            break
        lo = K
    if hi is None:
        return float("inf")
    # K = 0 is looked at only when the smallest scanned gain is unstable, and without the
    # delay: the gain multiplies the eta integrator's input, the only way from the delayed
    # signals back into the loop, so at K = 0 the delay sits in an open path and the spectrum
    # is the undelayed one.  (With the delay, the eta integrators' zero roots there coincide
    # with the structural ones, a multiple root that the collocation splits beyond zero_tol.)
    if lo == 0.0 and rightmost_root(*fam.at(0.0), 0.0, **root_kw).real > 0:
        return 0.0
    if method == "brent":
        while lo == 0.0 and hi > 1e-9 * k_max:
            mid = 0.5 * hi
            if unstable(mid):
                hi = mid
            else:
                lo = mid
        if lo == 0.0:
            return 0.0
        if hi - lo <= rtol * hi:
            return 0.5 * (lo + hi)
        # sigma(lo) <= 0 < sigma(hi); brentq's result x has |x - K*| < xtol + (rtol/2) x
        return float(brentq(sigma, lo, hi, xtol=1e-12 * lo, rtol=0.5 * rtol))
    while hi - lo > rtol * hi and hi > 1e-9 * k_max:
        mid = 0.5 * (lo + hi)
        if unstable(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi) if lo > 0 else 0.0


@dataclass
class DelayGainMap:
    """Stability boundary K*(tau) of a gain family."""

    taus: np.ndarray
    k_limit: np.ndarray
    k_max: float
    points: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"tau_s": [float(t) for t in self.taus],
                "k_eta_limit": [None if not np.isfinite(k) else float(k) for k in self.k_limit],
                "k_max_searched": self.k_max, "points": self.points}


def delay_gain_map(fam: GainFamily, taus: Sequence[float], *, k_max: float = 5.0,
                   points: Sequence[tuple[float, float]] = (), progress: bool | str = False,
                   **kw) -> DelayGainMap:
    """K*(tau) on a grid of delays, and the verdict on given (tau, K) points.

    ``progress``: a progress bar; a string names it.
    """
    it = list(taus)
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(it, desc=progress if isinstance(progress, str) else "delay-gain map",
                  unit="delay", leave=False)
    lim = np.array([stable_gain_limit(fam, float(t), k_max=k_max, **kw) for t in it])
    verdicts = []
    for tau, K in points:
        r = rightmost_root(*fam.at(K), tau)
        verdicts.append({"tau_s": tau, "k_eta": K, "rightmost_root": [r.real, r.imag],
                         "stable": bool(r.real < 0)})
    return DelayGainMap(np.asarray(list(taus), float), lim, k_max, verdicts)


def simulate_dde(A0: np.ndarray, A1: np.ndarray, tau: float, x0: np.ndarray, t_final: float,
                 dt: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate dx/dt = A0 x + A1 x(t - tau), x(t) = x0 for t <= 0.

    The method of steps of the delayed runs (:func:`etadesign.simulation.delays.linear_dde`:
    the trapezoidal rule with the history buffer) on a grid with ``tau`` an integer number
    of steps, so every delayed value lies on the grid; the step is chosen so that
    |lambda| dt < 0.2 for the largest eigenvalue of A0 (at most tau / 4 and 1 ms).
    Returns the step times and the states (one row a step).
    """
    rho = max(np.max(np.abs(np.linalg.eigvals(A0))), 1.0)
    dt = dt or min(0.2 / rho, tau / 4 if tau > 0 else np.inf, 1e-3)
    if tau > 0:
        dt = tau / max(int(round(tau / dt)), 1)
    return linear_dde(A0, A1, tau, np.asarray(x0, dtype=float), t_final, dt)


def window_maxima(t: np.ndarray, m: np.ndarray, *, window: float, t_from: float,
                  t_to: float, at: str = "centre") -> tuple[np.ndarray, np.ndarray]:
    """The largest value of ``m`` in each window ``[a, a + window)`` of ``[t_from, t_to]``.

    Windows start at ``t_from`` every ``window`` s while they end before ``t_to + window/2``;
    a window with fewer than two samples is left out.  Returns the times (s) — the window
    centres (``at="centre"``) or where each maximum is (``at="peak"``) — and the maxima.
    """
    if at not in ("centre", "peak"):
        raise ValueError(f"window_maxima: parameter 'at' = {at!r} is not one of "
                         "['centre', 'peak']")
    if not (window > 0):
        raise ValueError(f"window_maxima: parameter 'window' = {window!r} is outside "
                         "(0, inf) s")
    edges = np.arange(t_from, t_to - 0.5 * window + 1e-12, window)
    tc, env = [], []
    for a in edges:
        w = (t >= a) & (t < a + window)
        if np.count_nonzero(w) >= 2:
            i = int(np.argmax(m[w]))
            tc.append(a + 0.5 * window if at == "centre" else float(t[w][i]))
            env.append(float(m[w][i]))
    return np.array(tc), np.array(env)


def envelope_rate(tc: np.ndarray, env: np.ndarray) -> float:
    r"""Exponential growth rate (1/s) of an envelope: the least-squares slope of
    :math:`\ln e_j` against :math:`t_j` (the positive values; NaN with fewer than three).

    The one growth-rate estimator of the package: of a linear DDE's state norm
    (:func:`growth_rate`) and of a run's oscillation
    (:func:`etadesign.studies.delay.envelope_growth_rate`), both from
    :func:`window_maxima`."""
    tc, env = np.asarray(tc, float), np.asarray(env, float)
    ok = env > 0
    if np.count_nonzero(ok) < 3:
        return float("nan")
    return float(np.polyfit(tc[ok], np.log(env[ok]), 1)[0])


def growth_rate(t: np.ndarray, X: np.ndarray, *, from_fraction: float = 0.5,
                exclude: np.ndarray | None = None) -> float:
    """Exponential growth rate of ||x(t)|| (1/s) fitted over the last part of a run.

    The largest norm in each of 8 windows over ``[from_fraction t_end, t_end]``, at its
    time (to see through the oscillation, :func:`window_maxima`), and :func:`envelope_rate`.
    ``exclude``
    is a direction (the structural zero mode) projected out first.
    """
    Y = X
    if exclude is not None:
        e = exclude / np.linalg.norm(exclude)
        Y = X - np.outer(X @ e, e)
    nrm = np.linalg.norm(Y, axis=1)
    t0, t1 = from_fraction * t[-1], t[-1]
    tc, env = window_maxima(t, nrm, window=(t1 - t0) / 8, t_from=t0, t_to=t1, at="peak")
    return envelope_rate(tc, env)
