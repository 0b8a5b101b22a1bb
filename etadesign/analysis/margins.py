r"""Stability margins of SISO loops and characteristic-loci margins of square MIMO loops,
with exact time delays.

The loop :math:`L(j\omega)e^{-j\omega\tau}` (SISO) or each characteristic locus of
:math:`G(j\omega)e^{-j\omega\tau}` is searched on a frequency grid for its gain
crossovers (:math:`|L| = 1`) and phase crossovers (:math:`L` real and negative), each
refined to round-off on the exact response; the margins are then those of
:mod:`etadesign.analysis.gated_margins` (sign convention, definitions, and the gate on the
closed loop's exact rightmost root, :mod:`etadesign.analysis.loop_verdict`).

The parts this module uses, each in its own module: the exact evaluation of an LTI system
(:mod:`~etadesign.analysis.lti_evaluation`), the frequency grids
(:mod:`~etadesign.analysis.frequency_grid`), the location and refinement of crossings
(:mod:`~etadesign.analysis.crossings`), the characteristic loci
(:mod:`~etadesign.analysis.loci`) and their plot (:mod:`~etadesign.analysis.loci_plot`), and
JSON values (:mod:`~etadesign.analysis.json_values`); their public names are importable
from here too.

Functions
---------
siso_margins
    Margins of a SISO loop, with an optional exact delay.
mimo_margins
    Margins from the characteristic loci (generalised Nyquist criterion).
closed_loop_rightmost_root
    Rightmost root of the (delayed) closed loop of a return ratio.
characteristic_loci
    Eigenvalues of the return ratio over frequency, tracked continuously.
plot_loci
    Nyquist-plane plot of characteristic loci.
json_safe
    Convert results to JSON-serialisable values (non-finite -> ``None``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import control
import numpy as np

from etadesign.analysis.crossings import (
    brackets_root,
    interpolate_linear,
    linear_crossing,
    refine_minimum,
    refine_root,
)
from etadesign.analysis.delay import as_delay, delay_frequency_response
from etadesign.analysis.frequency_grid import as_omega, default_omega
from etadesign.analysis.gated_margins import Margins, summarise_margins
from etadesign.analysis.json_values import json_safe
from etadesign.analysis.loci import (
    CharacteristicLoci,
    characteristic_loci,
    loci_on_grid,
    loop_evaluators,
)
from etadesign.analysis.loci_plot import plot_loci
from etadesign.analysis.loop_verdict import closed_loop_rightmost_root, closed_loop_verdict
from etadesign.analysis.lti_evaluation import lti_point_evaluator, lti_response

__all__ = [
    "CharacteristicLoci",
    "Margins",
    "characteristic_loci",
    "closed_loop_rightmost_root",
    "json_safe",
    "mimo_margins",
    "plot_loci",
    "siso_margins",
]


def siso_margins(L: Any, *, delay: float = 0.0, omega: Any = None, zero_tol: float = 0.0,
                 rightmost_root: complex | None = None) -> Margins:
    r"""Gain, phase, delay and stability margins of a SISO loop.

    The loop is :math:`L(s) e^{-s\tau}` in unity *negative* feedback
    (closed loop :math:`L e^{-s\tau}/(1 + L e^{-s\tau})`); see the module
    definitions of the margins in :mod:`etadesign.analysis.gated_margins`.

    Parameters
    ----------
    L : control.TransferFunction, control.StateSpace or control.FrequencyResponseData
        SISO loop transfer function (return ratio).
    delay : float, default 0.0
        Exact loop delay :math:`\tau` in s (finite, >= 0), included in all
        margins; the delay margin is the additional delay on top of it.
    omega : array_like, optional
        Frequency grid (rad/s, >= 0) on which crossings are searched when
        ``delay > 0`` or ``L`` is frequency response data. For an FRD the
        default is its own grid and given frequencies must be among its
        frequencies. For a system with ``delay > 0`` the default grid
        spans the poles, zeros and :math:`1/\tau` with margins of two
        decades, is extended (by up to six decades) until :math:`|L| \ge 1`
        at the low end and :math:`|L| < 10^{-2}` at the high end, and ends
        where :math:`|L|` falls below :math:`10^{-2}` for good, with a linear
        part of step :math:`0.2/\tau` that resolves the delay's phase. Phase
        crossovers with gain margins above 40 dB beyond the system's own
        frequencies can therefore be missed; pass ``omega`` to control the
        search range.
    zero_tol : float, default 0.0
        Closed-loop roots with :math:`|s| <` ``zero_tol`` are left out of the
        stability verdict (see :func:`closed_loop_rightmost_root`).
    rightmost_root : complex, optional
        The closed loop's rightmost root computed by the caller (for FRD data,
        or a closed loop known better than from ``L``); it decides the
        verdict instead of :func:`closed_loop_rightmost_root`.

    Returns
    -------
    Margins
        With ``closed_loop_stable`` and ``rightmost_root``; every margin
        ``nan`` if the closed loop is unstable.

    Notes
    -----
    Without delay and without ``omega``, a continuous-time LTI loop is
    handled by ``control.stability_margins`` with its polynomial method
    (crossings are roots of polynomials in :math:`\omega`, to round-off).
    Otherwise (a delay, a given grid, a discrete-time system or FRD data)
    the loop :math:`L(j\omega)e^{-j\omega\tau}` is formed exactly on the grid
    (:func:`etadesign.analysis.delay_frequency_response`), its crossings are
    located by ``control.stability_margins`` on that data, and, for an LTI
    ``L``, each crossing is then refined by a bracketed root search on the
    exact response (the magnitude for gain crossovers, the imaginary part
    for phase crossovers) to round-off accuracy. For FRD input the
    crossings come from the spline interpolation used by
    ``control.stability_margins`` and are only as accurate as the data
    grid allows.

    Raises
    ------
    TypeError
        If ``L`` is not a python-control LTI system or FRD, or ``delay`` is
        not a real number.
    ValueError
        If ``L`` is not SISO, ``delay`` is negative or not finite, or
        ``omega`` is not a valid grid.
    """
    _check_lti(L, "L")
    if L.ninputs != 1 or L.noutputs != 1:
        raise ValueError(
            f"L must be SISO (1 input, 1 output), got {L.noutputs} outputs x "
            f"{L.ninputs} inputs; use mimo_margins for square MIMO loops"
        )
    tau = as_delay(delay, "delay")
    verdict = closed_loop_verdict(L, tau, zero_tol, rightmost_root)
    is_frd = isinstance(L, control.FrequencyResponseData)
    w_grid = None if omega is None else as_omega(omega)

    if is_frd:
        evaluate = None
    else:
        ev = lti_point_evaluator(L)

        def evaluate(w: float) -> complex:
            return complex(ev(w)[0, 0]) * complex(np.exp(-1j * w * tau))

    if not is_frd and tau == 0.0 and w_grid is None and not L.isdtime(strict=True):
        _, _, sms, wpc, wgc, wms = control.stability_margins(L, returnall=True)
        pc = [(float(w), evaluate(float(w)), 0) for w in np.atleast_1d(wpc)]
        gc = [(float(w), evaluate(float(w)), 0) for w in np.atleast_1d(wgc)]
        pc = [t for t in pc if np.isfinite(t[1])]
        sms = np.atleast_1d(sms)
        if sms.size:
            i = int(np.argmin(sms))
            sm = (float(sms[i]), float(np.atleast_1d(wms)[i]))
        else:
            sm = (math.nan, math.nan)
        return summarise_margins(pc, gc, sm, tau, "siso", verdict)

    if w_grid is None and not is_frd:
        with np.errstate(all="ignore"):
            w_grid = default_omega(L, tau, lambda w: abs(evaluate(w)))
    if not is_frd:  # evaluated here so that poles on the grid give inf, not warnings
        L = control.FrequencyResponseData(
            lti_response(L, w_grid),
            w_grid,
            inputs=L.input_labels,
            outputs=L.output_labels,
            dt=L.dt,
        )
    F = delay_frequency_response(L, tau, w_grid)
    grid = np.asarray(F.omega, dtype=float)
    bad = ~np.isfinite(F.frdata[0, 0])
    if np.any(bad):
        raise ValueError(
            f"L is not finite at omega = {float(grid[bad][0])!r} rad/s (a pole on the imaginary "
            "axis?); choose omega avoiding it"
        )
    _, _, sms, wpc, wgc, wms = control.stability_margins(F, returnall=True)
    wpc, wgc, wms, sms = (np.atleast_1d(np.asarray(x, dtype=float)) for x in (wpc, wgc, wms, sms))

    if evaluate is not None:

        def log_gain(w: float) -> float:
            return math.log(abs(evaluate(w)))

        def sin_phase(w: float) -> float:
            z = evaluate(w)
            return z.imag / abs(z)

        def dist(w: float) -> float:
            return abs(1.0 + evaluate(w))

        with np.errstate(all="ignore"):
            wpc = np.array([refine_root(sin_phase, w, grid) for w in wpc])
            wgc = np.array([refine_root(log_gain, w, grid) for w in wgc])
            wms = np.array([refine_minimum(dist, w, grid) for w in wms])
        value = evaluate
    else:
        F_smooth = control.FrequencyResponseData(F.frdata, F.omega, smooth=True)

        def value(w: float) -> complex:
            return complex(np.squeeze(F_smooth(1j * w)))

    pc = [(float(w), value(float(w)), 0) for w in wpc]
    pc = [t for t in pc if t[1].real <= 0]
    gc = [(float(w), value(float(w)), 0) for w in wgc]
    if wms.size:
        d = np.array([abs(1.0 + value(float(w))) for w in wms])
        i = int(np.argmin(d))
        sm = (float(d[i]), float(wms[i]))
    else:
        i = int(np.argmin(np.abs(1.0 + F.frdata[0, 0])))
        sm = (float(abs(1.0 + F.frdata[0, 0, i])), float(grid[i]))
    return summarise_margins(pc, gc, sm, tau, "siso", verdict)


def _check_lti(sys: Any, name: str) -> None:
    if not isinstance(sys, control.LTI):
        raise TypeError(
            f"{name} must be a python-control LTI system (TransferFunction, StateSpace) "
            f"or FrequencyResponseData, got {type(sys).__name__}"
        )


def mimo_margins(G: Any, *, delay: float = 0.0, omega: Any = None, zero_tol: float = 0.0,
                 rightmost_root: complex | None = None) -> Margins:
    r"""Stability margins from the characteristic loci of a square loop.

    Each characteristic locus :math:`\lambda_i(j\omega)` of
    :math:`G(j\omega) e^{-j\omega\tau}` (see :func:`characteristic_loci`) is
    treated like a SISO Nyquist plot: gain margins :math:`1/|\lambda_i|`
    where it crosses the negative real axis (at :math:`-1/GM`), phase
    margins :math:`\angle\lambda_i + 180^\circ` where :math:`|\lambda_i| = 1`,
    and delay margins :math:`\phi/\omega_c` at those crossovers. The
    reported margins are the critical ones over all loci (definitions in
    :mod:`etadesign.analysis.gated_margins`); the stability margin is
    :math:`\min_\omega\sigma_{\min}(I + G(j\omega)e^{-j\omega\tau})`.

    Parameters
    ----------
    G : control.LTI, control.FrequencyResponseData or callable
        Square return ratio of the negative feedback loop (return
        difference :math:`I + G`), as for :func:`characteristic_loci`.
    delay : float, default 0.0
        Delay (s) common to all channels; the delay margin is additional to
        it.
    omega : array_like, optional
        Frequency grid (rad/s). Required for a callable ``G``; an FRD uses
        its own frequencies by default; for an LTI system the default grid
        is built as in :func:`siso_margins` from its poles and zeros.
    zero_tol : float, default 0.0
        Closed-loop roots with :math:`|s| <` ``zero_tol`` are left out of the
        stability verdict (structural zero roots).
    rightmost_root : complex, optional
        The closed loop's rightmost root computed by the caller; it decides
        the verdict (required for one on FRD data or a callable ``G``).

    Returns
    -------
    Margins
        With ``method="characteristic loci"``, the locus index of every
        crossing and the closed-loop verdict; every margin ``nan`` if the
        closed loop is unstable.

    Notes
    -----
    Crossings are located on the grid and, when ``G`` can be evaluated at
    any frequency (LTI system or callable), refined by a bracketed root
    search on the eigenvalue of :math:`G(j\omega)` that continues the
    locus; for an FRD they are interpolated linearly between grid points.

    Limits: characteristic-loci margins are margins against a common gain
    or phase change of *all* loops at once (a perturbation :math:`kI` or
    :math:`e^{-j\phi}I`, for which the loci scale or rotate) and against a
    common delay. They are not robustness guarantees against simultaneous
    independent perturbations of the individual channels, nor against
    perturbations that change the eigenvectors: a loop can have large
    characteristic-loci margins and still be destabilised by small
    channel-wise perturbations when :math:`G` is far from normal
    (ill-conditioned eigenvectors). :math:`\sigma_{\min}(I + G)` (the
    stability margin reported here) and structured singular value analysis
    address those.

    Raises
    ------
    TypeError
        If ``G`` is neither an LTI system nor a callable, or ``delay`` is not
        a real number.
    ValueError
        If ``G`` is not square, ``delay`` is negative, or ``omega`` is
        missing (callable ``G``) or invalid.
    """
    tau = as_delay(delay, "delay")
    on_grid, point, m = loop_evaluators(G)
    verdict = closed_loop_verdict(G, tau, zero_tol, rightmost_root)
    if omega is None:
        if isinstance(G, control.FrequencyResponseData):
            w = np.asarray(G.omega, dtype=float)
        elif isinstance(G, control.LTI):
            assert point is not None

            def gain(x: float) -> float:
                return float(np.max(np.abs(np.linalg.eigvals(point(x)))))

            with np.errstate(all="ignore"):
                w = default_omega(G, tau, gain)
        else:
            raise ValueError("omega is required when G is a callable (frequencies in rad/s)")
    else:
        w = as_omega(omega)
    loci = loci_on_grid(on_grid, w, tau)
    grid = loci.omega

    pc: list[tuple[float, complex, int]] = []
    gc: list[tuple[float, complex, int]] = []
    for i in range(m):
        z = loci.loci[i]
        with np.errstate(divide="ignore"):
            lg = np.log(np.abs(z))
        im = z.imag
        for k in range(grid.size - 1):
            a, b = grid[k], grid[k + 1]
            # gain crossover |lambda_i| = 1
            if brackets_root(lg[k], lg[k + 1], last=k == grid.size - 2):
                wc = linear_crossing(lg[k], lg[k + 1], a, b)
                if point is not None:
                    f = _locus_function(point, z[k], z[k + 1], a, b, tau, "gain")
                    wc = refine_root(f, wc, np.array([a, b]))
                    gc.append((wc, _locus_value(point, z[k], z[k + 1], a, b, tau, wc), i))
                else:
                    gc.append((wc, interpolate_linear(z[k], z[k + 1], a, b, wc), i))
            # phase crossover: negative real axis
            if brackets_root(im[k], im[k + 1], last=k == grid.size - 2):
                wp = linear_crossing(im[k], im[k + 1], a, b)
                if point is not None:
                    f = _locus_function(point, z[k], z[k + 1], a, b, tau, "phase")
                    wp = refine_root(f, wp, np.array([a, b]))
                    val = _locus_value(point, z[k], z[k + 1], a, b, tau, wp)
                else:
                    val = interpolate_linear(z[k], z[k + 1], a, b, wp)
                    val = complex(val.real, 0.0)
                if val.real < 0:
                    pc.append((wp, val, i))

    # stability margin: min over frequency of sigma_min(I + G e^{-j w tau})
    mats = on_grid(grid) * np.exp(-1j * grid * tau)[:, None, None]
    smin = np.linalg.svd(np.eye(m)[None] + mats, compute_uv=False)[:, -1]
    k = int(np.argmin(smin))
    w_sm, sm = float(grid[k]), float(smin[k])
    if point is not None:

        def sigma(x: float) -> float:
            M = np.eye(m) + point(x) * np.exp(-1j * x * tau)
            return float(np.linalg.svd(M, compute_uv=False)[-1])

        w_sm = refine_minimum(sigma, w_sm, grid)
        sm = min(sm, sigma(w_sm))
    return summarise_margins(pc, gc, (sm, w_sm), tau, "characteristic loci", verdict)


def _locus_value(point, za, zb, a, b, tau, w) -> complex:
    """Eigenvalue of G(jw) e^{-jw tau} nearest the locus interpolated between
    the grid points a and b."""
    ref = interpolate_linear(za, zb, a, b, w)
    ev = np.linalg.eigvals(point(w)) * np.exp(-1j * w * tau)
    return complex(ev[int(np.argmin(np.abs(ev - ref)))])


def _locus_function(point, za, zb, a, b, tau, kind: str) -> Callable[[float], float]:
    if kind == "gain":

        def f(w: float) -> float:
            return math.log(abs(_locus_value(point, za, zb, a, b, tau, w)))

    else:

        def f(w: float) -> float:
            z = _locus_value(point, za, zb, a, b, tau, w)
            return z.imag / abs(z)

    return f
