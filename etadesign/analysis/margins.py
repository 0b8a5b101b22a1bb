r"""Classical stability margins of SISO loops and characteristic-loci margins
of MIMO loops, with exact time delays.

Sign convention
---------------
All loops are *negative* feedback loops with return ratio :math:`L` (SISO)
or :math:`G` (MIMO, square): the closed loop is :math:`L/(1 + L)`,
respectively has the return difference :math:`I + G`, and the critical
point of the Nyquist plot is :math:`-1`. A controller :math:`K` and a plant
:math:`P` give :math:`L = PK` (or :math:`KP`); a positive-feedback loop
must be passed as :math:`-L`.

Definitions (each per crossing, then the critical one is reported):

* phase crossover :math:`\omega_{pc}`: :math:`L(j\omega_{pc})` is real and
  negative; gain margin :math:`GM = 1/|L(j\omega_{pc})|` (the gain factor
  that puts the plot through :math:`-1`; :math:`GM < 1` is a gain-reduction
  margin). The reported GM is the one closest to 1 in the logarithmic
  sense, as in ``control.stability_margins``; ``inf`` without phase
  crossover.
* gain crossover :math:`\omega_c`: :math:`|L(j\omega_c)| = 1`; phase margin
  :math:`PM = \angle L(j\omega_c) + 180^\circ`, wrapped to
  :math:`[-180^\circ, 180^\circ)`. The reported PM is the one of smallest
  magnitude; ``inf`` without gain crossover.
* delay margin at a gain crossover :math:`\omega_c > 0`: the smallest
  additional delay that makes the plot pass through :math:`-1` there,
  :math:`\phi_c/\omega_c`, with :math:`\phi_c \in [0, 2\pi)` the phase
  margin of that crossover in radians taken modulo :math:`2\pi`. The
  (critical) delay margin is :math:`DM = \min_c \phi_c/\omega_c`; ``inf``
  without gain crossover. It is additional to any ``delay`` already
  included in the loop. The critical DM need not be at the crossover of
  the critical PM (a larger phase margin at a much higher frequency can
  give a smaller delay margin): both crossovers are reported, each with its
  own PM and DM.
* stability margin (modulus margin): :math:`\min_\omega |1 + L(j\omega)|`,
  for MIMO loops :math:`\min_\omega \sigma_{\min}(I + G(j\omega))
  = 1/\|S\|_\infty`.

These margins are distances of a *stable* closed loop to instability; for an
unstable closed loop they mean nothing (a negative phase margin taken modulo
:math:`2\pi` would read as a large "delay margin"). Every margin is therefore
gated on the closed loop's stability, decided from its exact rightmost
characteristic root (:func:`closed_loop_rightmost_root`: the delayed closed
loop :math:`\dot x = A x - B C x(t - \tau)` of a state-space realisation of
:math:`L`, by :func:`etadesign.analysis.delay.delay_eigenvalues`). For an
unstable closed loop the margins, their frequencies and the per-crossing
margins are ``nan`` (``None`` in JSON); the crossing frequencies themselves
(geometry of the Nyquist plot) are kept. Where the closed loop cannot be
formed (frequency-response data, a callable, a discrete-time loop with a
delay, a delayed loop with direct feedthrough, which is of neutral type)
the verdict is ``None`` (not checked) unless the caller passes
``rightmost_root``, and the margins are those of the plot, valid only if the
closed loop is stable.

Functions
---------
siso_margins
    Margins of a SISO loop, with an optional exact delay.
closed_loop_rightmost_root
    Rightmost root of the (delayed) closed loop of a return ratio.
characteristic_loci
    Eigenvalues of the return ratio over frequency, tracked continuously.
mimo_margins
    Margins from the characteristic loci (generalised Nyquist criterion).
plot_loci
    Nyquist-plane plot of characteristic loci.
json_safe
    Convert results to JSON-serialisable values (non-finite -> ``None``).
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

import control
import numpy as np
import scipy.optimize

from etadesign.analysis.delay import as_delay, delay_eigenvalues, delay_frequency_response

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

# default frequency grid
_POINTS_PER_DECADE = 100
_MAX_EXTRA_DECADES = 6
_GAIN_FLOOR = 1e-2  # the grid extends upwards until the loop gain is below this
_DELAY_PHASE_STEP = 0.2  # rad of delay phase per grid step at high frequency
_MAX_LINEAR_POINTS = 20000

# brentq tolerances for the refinement of crossings
_XTOL = 1e-14
_RTOL = 4 * np.finfo(float).eps


# ---------------------------------------------------------------------------
# JSON helper and result types
# ---------------------------------------------------------------------------


def json_safe(value: Any) -> Any:
    """Recursively convert ``value`` to JSON-serialisable Python objects.

    Mappings become ``dict`` with ``str`` keys, sequences and arrays become
    ``list``, numpy scalars become Python scalars, complex numbers become
    ``[real, imag]``, and non-finite floats (``inf``, ``nan``) become
    ``None``.

    Parameters
    ----------
    value : Any
        Nested structure of mappings, sequences, arrays, numbers, strings,
        booleans and ``None``.

    Returns
    -------
    Any
        A structure that ``json.dumps`` accepts with ``allow_nan=False``.

    Raises
    ------
    TypeError
        For objects of any other type.
    """
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, numbers.Complex):
        z = complex(value)
        return [json_safe(z.real), json_safe(z.imag)]
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    raise TypeError(f"json_safe cannot convert an object of type {type(value).__name__}")


@dataclass(frozen=True)
class Margins:
    """Stability margins of a loop (see the module docstring for definitions).

    Attributes
    ----------
    gain_margin : float
        Critical gain margin (absolute); ``inf`` without phase crossover,
        ``nan`` for an unstable closed loop (as every margin below).
    gain_margin_db : float
        ``20 log10(gain_margin)``.
    phase_margin_deg : float
        Critical phase margin in degrees; ``inf`` without gain crossover.
    delay_margin : float
        Critical delay margin in s (additional to ``delay``), the minimum over
        the gain crossovers, attained at ``delay_margin_frequency``; ``inf``
        without gain crossover at a positive frequency.
    stability_margin : float
        Minimum distance of the Nyquist plot to -1 (MIMO:
        :math:`\\min_\\omega \\sigma_{\\min}(I+G)`).
    phase_crossover_frequency, gain_crossover_frequency : float
        Frequencies (rad/s) of the reported gain and phase margins; ``nan``
        if there is none.
    delay_margin_frequency, stability_margin_frequency : float
        Frequencies (rad/s) at which the delay and stability margins are
        attained; ``nan`` if there is none.
    delay : float
        Delay (s) included in the loop.
    gain_margins, phase_crossover_frequencies : tuple of float
        All gain margins and their phase crossover frequencies, sorted by
        frequency.
    phase_margins_deg, gain_crossover_frequencies, delay_margins : tuple of float
        All phase margins, their gain crossover frequencies and the
        per-crossover delay margins, sorted by frequency.
    phase_crossover_loci, gain_crossover_loci : tuple of int
        Index of the characteristic locus of each crossing (all 0 for SISO).
    method : str
        ``"siso"`` or ``"characteristic loci"``.
    closed_loop_stable : bool or None
        Verdict on the closed loop (with ``delay``) from its rightmost root:
        ``True`` if every root (those with ``|s| < zero_tol`` left out) has a
        negative real part (discrete time: modulus below 1); ``None`` if it
        could not be formed and was not given (see the module docstring).
    rightmost_root : complex or None
        The root that decides the verdict (rightmost in s; discrete time:
        largest modulus in z); ``None`` if not known.
    delay_margin_at_crossover : float
        Delay margin (s) at ``gain_crossover_frequency``, the crossover of
        the reported phase margin: the phase margin taken modulo 2 pi over
        ``gain_crossover_frequency``.
    delay_margin_phase_margin_deg : float
        Phase margin (deg) at ``delay_margin_frequency``, the crossover of the
        critical delay margin.
    """

    gain_margin: float
    gain_margin_db: float
    phase_margin_deg: float
    delay_margin: float
    stability_margin: float
    phase_crossover_frequency: float
    gain_crossover_frequency: float
    delay_margin_frequency: float
    stability_margin_frequency: float
    delay: float
    gain_margins: tuple[float, ...] = ()
    phase_crossover_frequencies: tuple[float, ...] = ()
    phase_margins_deg: tuple[float, ...] = ()
    gain_crossover_frequencies: tuple[float, ...] = ()
    delay_margins: tuple[float, ...] = ()
    phase_crossover_loci: tuple[int, ...] = ()
    gain_crossover_loci: tuple[int, ...] = ()
    method: str = "siso"
    closed_loop_stable: bool | None = None
    rightmost_root: complex | None = None
    delay_margin_at_crossover: float = math.nan
    delay_margin_phase_margin_deg: float = math.nan

    @property
    def phase_margin(self) -> float:
        """Phase margin in radians."""
        return math.radians(self.phase_margin_deg)

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dictionary; ``inf``/``nan`` become ``None``."""
        return json_safe({f.name: getattr(self, f.name) for f in fields(self)})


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


# ---------------------------------------------------------------------------
# validation and evaluation
# ---------------------------------------------------------------------------


def _as_omega(omega: Any, name: str = "omega") -> np.ndarray:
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


def _lti_point_evaluator(sys: control.LTI) -> Callable[[float], np.ndarray]:
    r"""Exact evaluation of an LTI system at one frequency (rad/s) as a matrix.

    Transfer functions are evaluated with ``numpy.polyval`` per entry and
    state-space systems as :math:`C (xI - A)^{-1} B + D`, with
    :math:`x = j\omega` (continuous time) or :math:`e^{j\omega\,dt}`
    (discrete time); this is what ``sys(x)`` computes, without its overhead in
    the inner loops of the root searches.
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


def _lti_response(sys: control.LTI, omega: np.ndarray) -> np.ndarray:
    """Frequency response (p, m, N) of an LTI system, ``inf`` at poles, no warnings."""
    if sys.isdtime(strict=True):
        dt = 1.0 if sys.dt is True else float(sys.dt)
        x = np.exp(1j * omega * dt)
    else:
        x = 1j * omega
    with np.errstate(divide="ignore", invalid="ignore"):
        resp = sys(x, squeeze=False, warn_infinite=False)
    return np.asarray(resp, dtype=complex).reshape(sys.noutputs, sys.ninputs, omega.size)


def _features(sys: control.LTI, tau: float) -> list[float]:
    """Characteristic frequencies (rad/s) of a system: poles, zeros, 1/tau."""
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


def _default_omega(sys: control.LTI, tau: float, gain: Callable[[float], float]) -> np.ndarray:
    """Default grid: log-spaced around the system's features, extended until the
    loop gain is large at the low end and small at the high end, plus a linear
    grid fine enough for the delay's phase."""
    feats = _features(sys, tau)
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


# ---------------------------------------------------------------------------
# closed-loop verdict
# ---------------------------------------------------------------------------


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


def _verdict(L: Any, tau: float, zero_tol: float,
             given: complex | None) -> tuple[bool | None, complex | None]:
    """(stable, rightmost root) of the closed loop; ``given`` overrides the computation."""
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


def _check_lti(sys: Any, name: str) -> None:
    if not isinstance(sys, control.LTI):
        raise TypeError(
            f"{name} must be a python-control LTI system (TransferFunction, StateSpace) "
            f"or FrequencyResponseData, got {type(sys).__name__}"
        )


# ---------------------------------------------------------------------------
# crossings
# ---------------------------------------------------------------------------


def _wrap_pm(angle: float) -> float:
    """Phase margin (rad) in [-pi, pi) from the phase of L at a gain crossover."""
    return float(np.remainder(angle, 2 * math.pi) - math.pi)


def _refine_root(f: Callable[[float], float], w0: float, grid: np.ndarray) -> float:
    """Root of ``f`` near ``w0``, bracketed by the neighbouring grid points."""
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


def _refine_minimum(f: Callable[[float], float], w0: float, grid: np.ndarray) -> float:
    k = int(np.clip(np.searchsorted(grid, w0), 0, grid.size - 1))
    a = grid[max(k - 1, 0)]
    b = grid[min(k + 1, grid.size - 1)]
    if b <= a:
        return float(w0)
    res = scipy.optimize.minimize_scalar(
        f, bounds=(a, b), method="bounded", options={"xatol": 1e-12 * max(b, 1e-300)}
    )
    return float(res.x) if f(res.x) <= f(w0) else float(w0)


def _summarise(
    pc: list[tuple[float, complex, int]],
    gc: list[tuple[float, complex, int]],
    sm: tuple[float, float],
    tau: float,
    method: str,
    verdict: tuple[bool | None, complex | None] = (None, None),
) -> Margins:
    """Assemble a Margins from phase crossings ``(w, value, locus)`` (value real
    negative), gain crossings ``(w, value, locus)`` (|value| = 1), the
    stability margin ``(value, w)`` and the closed-loop verdict
    ``(stable, rightmost root)``; an unstable verdict blanks every margin."""
    pc = sorted(pc, key=lambda t: (t[0], t[2]))
    gc = sorted(gc, key=lambda t: (t[0], t[2]))
    with np.errstate(divide="ignore"):
        gms = [float(1.0 / abs(v)) if v != 0 else math.inf for _, v, _ in pc]
    pms = [_wrap_pm(float(np.angle(v))) for _, v, _ in gc]
    dms = [
        float(np.remainder(p, 2 * math.pi) / w) if w > 0 else math.inf
        for (w, _, _), p in zip(gc, pms, strict=True)
    ]

    gm, w_pc = math.inf, math.nan
    finite = [i for i, g in enumerate(gms) if 0 < g < math.inf]
    if finite:
        i = min(finite, key=lambda j: abs(math.log(gms[j])))
        gm, w_pc = gms[i], pc[i][0]
    elif gms and any(g == 0 for g in gms):  # |L| infinite at a crossing
        i = gms.index(0.0)
        gm, w_pc = 0.0, pc[i][0]
    pm, w_gc = math.inf, math.nan
    if pms:
        i = min(range(len(pms)), key=lambda j: abs(pms[j]))
        pm, w_gc = math.degrees(pms[i]), gc[i][0]
    dm_at_pc = math.inf
    if pms:
        dm_at_pc = dms[min(range(len(pms)), key=lambda j: abs(pms[j]))]
    dm, w_dm, pm_at_dm = math.inf, math.nan, math.nan
    if dms and min(dms) < math.inf:
        i = min(range(len(dms)), key=lambda j: dms[j])
        dm, w_dm, pm_at_dm = dms[i], gc[i][0], math.degrees(pms[i])
    with np.errstate(divide="ignore"):
        gm_db = 20.0 * math.log10(gm) if gm > 0 else -math.inf
    stable, root = verdict
    if stable is False:  # margins of an unstable loop mean nothing: blank every one
        nan = math.nan
        gm = gm_db = pm = dm = dm_at_pc = pm_at_dm = nan
        w_pc = w_gc = w_dm = nan
        sm = (nan, nan)
        gms = [nan] * len(gms)
        pms = [nan] * len(pms)
        dms = [nan] * len(dms)
    return Margins(
        gain_margin=gm,
        gain_margin_db=gm_db,
        phase_margin_deg=pm,
        delay_margin=dm,
        stability_margin=float(sm[0]),
        phase_crossover_frequency=float(w_pc),
        gain_crossover_frequency=float(w_gc),
        delay_margin_frequency=float(w_dm),
        stability_margin_frequency=float(sm[1]),
        delay=tau,
        gain_margins=tuple(gms),
        phase_crossover_frequencies=tuple(float(w) for w, _, _ in pc),
        phase_margins_deg=tuple(math.degrees(p) for p in pms),
        gain_crossover_frequencies=tuple(float(w) for w, _, _ in gc),
        delay_margins=tuple(dms),
        phase_crossover_loci=tuple(int(i) for _, _, i in pc),
        gain_crossover_loci=tuple(int(i) for _, _, i in gc),
        method=method,
        closed_loop_stable=stable,
        rightmost_root=root,
        delay_margin_at_crossover=float(dm_at_pc),
        delay_margin_phase_margin_deg=float(pm_at_dm),
    )


# ---------------------------------------------------------------------------
# SISO
# ---------------------------------------------------------------------------


def siso_margins(L: Any, *, delay: float = 0.0, omega: Any = None, zero_tol: float = 0.0,
                 rightmost_root: complex | None = None) -> Margins:
    r"""Gain, phase, delay and stability margins of a SISO loop.

    The loop is :math:`L(s) e^{-s\tau}` in unity *negative* feedback
    (closed loop :math:`L e^{-s\tau}/(1 + L e^{-s\tau})`); see the module
    docstring for the definitions of the margins.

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
    verdict = _verdict(L, tau, zero_tol, rightmost_root)
    is_frd = isinstance(L, control.FrequencyResponseData)
    w_grid = None if omega is None else _as_omega(omega)

    if is_frd:
        evaluate = None
    else:
        ev = _lti_point_evaluator(L)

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
        return _summarise(pc, gc, sm, tau, "siso", verdict)

    if w_grid is None and not is_frd:
        with np.errstate(all="ignore"):
            w_grid = _default_omega(L, tau, lambda w: abs(evaluate(w)))
    if not is_frd:  # evaluated here so that poles on the grid give inf, not warnings
        L = control.FrequencyResponseData(
            _lti_response(L, w_grid),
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
            wpc = np.array([_refine_root(sin_phase, w, grid) for w in wpc])
            wgc = np.array([_refine_root(log_gain, w, grid) for w in wgc])
            wms = np.array([_refine_minimum(dist, w, grid) for w in wms])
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
    return _summarise(pc, gc, sm, tau, "siso", verdict)


# ---------------------------------------------------------------------------
# MIMO: characteristic loci
# ---------------------------------------------------------------------------


def _mimo_evaluators(
    G: Any, name: str = "G"
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[float], np.ndarray] | None, int]:
    """Return (grid evaluator -> (N, m, m), point evaluator or None, m)."""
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
        point = _lti_point_evaluator(G)

        def on_grid(w: np.ndarray) -> np.ndarray:
            return np.moveaxis(_lti_response(G, w), -1, 0)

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


def _track(eigs: np.ndarray) -> np.ndarray:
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
    on_grid, _, m = _mimo_evaluators(G)
    w = _as_omega(omega)
    return _loci_on_grid(on_grid, w, tau)


def _loci_on_grid(on_grid: Callable, w: np.ndarray, tau: float) -> CharacteristicLoci:
    mats = on_grid(w)
    if not np.all(np.isfinite(mats)):
        k = int(np.argwhere(~np.all(np.isfinite(mats), axis=(1, 2)))[0, 0])
        raise ValueError(
            f"G is not finite at omega = {float(w[k])!r} rad/s (a pole on the imaginary axis?); "
            "choose omega avoiding it"
        )
    eigs = np.linalg.eigvals(mats) * np.exp(-1j * w * tau)[:, None]
    return CharacteristicLoci(omega=w, loci=_track(eigs).T.copy(), delay=tau)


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
    the module docstring); the stability margin is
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
    on_grid, point, m = _mimo_evaluators(G)
    verdict = _verdict(G, tau, zero_tol, rightmost_root)
    if omega is None:
        if isinstance(G, control.FrequencyResponseData):
            w = np.asarray(G.omega, dtype=float)
        elif isinstance(G, control.LTI):
            assert point is not None

            def gain(x: float) -> float:
                return float(np.max(np.abs(np.linalg.eigvals(point(x)))))

            with np.errstate(all="ignore"):
                w = _default_omega(G, tau, gain)
        else:
            raise ValueError("omega is required when G is a callable (frequencies in rad/s)")
    else:
        w = _as_omega(omega)
    loci = _loci_on_grid(on_grid, w, tau)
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
            if _brackets(lg[k], lg[k + 1], last=k == grid.size - 2):
                wc = _crossing(lg[k], lg[k + 1], a, b)
                if point is not None:
                    f = _locus_function(point, z[k], z[k + 1], a, b, tau, "gain")
                    wc = _refine_root(f, wc, np.array([a, b]))
                    gc.append((wc, _locus_value(point, z[k], z[k + 1], a, b, tau, wc), i))
                else:
                    gc.append((wc, _interp(z[k], z[k + 1], a, b, wc), i))
            # phase crossover: negative real axis
            if _brackets(im[k], im[k + 1], last=k == grid.size - 2):
                wp = _crossing(im[k], im[k + 1], a, b)
                if point is not None:
                    f = _locus_function(point, z[k], z[k + 1], a, b, tau, "phase")
                    wp = _refine_root(f, wp, np.array([a, b]))
                    val = _locus_value(point, z[k], z[k + 1], a, b, tau, wp)
                else:
                    val = _interp(z[k], z[k + 1], a, b, wp)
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

        w_sm = _refine_minimum(sigma, w_sm, grid)
        sm = min(sm, sigma(w_sm))
    return _summarise(pc, gc, (sm, w_sm), tau, "characteristic loci", verdict)


def _brackets(fa: float, fb: float, last: bool) -> bool:
    """Sign change on [a, b); a zero at the right end counts only for the last interval."""
    if not (np.isfinite(fa) and np.isfinite(fb)):
        return False
    if fa == 0.0:
        return True
    if fb == 0.0:
        return last
    return fa * fb < 0


def _crossing(fa: float, fb: float, a: float, b: float) -> float:
    if fa == fb:
        return float(a)
    return float(a + (b - a) * fa / (fa - fb))


def _interp(za: complex, zb: complex, a: float, b: float, w: float) -> complex:
    t = 0.0 if b == a else (w - a) / (b - a)
    return complex(za + t * (zb - za))


def _locus_value(point, za, zb, a, b, tau, w) -> complex:
    """Eigenvalue of G(jw) e^{-jw tau} nearest the locus interpolated between
    the grid points a and b."""
    ref = _interp(za, zb, a, b, w)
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


# ---------------------------------------------------------------------------
# plotting
# ---------------------------------------------------------------------------


def plot_loci(
    loci: CharacteristicLoci,
    *,
    ax: Any = None,
    mirror: bool = True,
    unit_circle: bool = True,
    labels: list[str] | None = None,
    title: str | None = None,
) -> Any:
    """Plot characteristic loci in the Nyquist plane.

    Parameters
    ----------
    loci : CharacteristicLoci
        From :func:`characteristic_loci`.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; a new figure is created otherwise.
    mirror : bool, default True
        Also draw the complex conjugates (negative frequencies of a real
        system) as dashed lines.
    unit_circle : bool, default True
        Draw the unit circle (gain crossovers lie on it).
    labels : list of str, optional
        Legend labels, one per locus (default ``λ1, λ2, ...``).
    title : str, optional
        Axes title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure with axes labelled "Re" and "Im"; the critical point -1
        is marked.
    """
    if not isinstance(loci, CharacteristicLoci):
        raise TypeError(f"loci must be a CharacteristicLoci, got {type(loci).__name__}")
    n = loci.n_loci
    if labels is None:
        labels = [f"λ{i + 1}" for i in range(n)]
    elif len(labels) != n:
        raise ValueError(f"labels must have one entry per locus ({n}), got {len(labels)}")
    if ax is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6, 5))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    for i in range(n):
        z = loci.loci[i]
        (line,) = ax.plot(z.real, z.imag, label=labels[i])
        if mirror:
            ax.plot(z.real, -z.imag, linestyle="--", color=line.get_color(), linewidth=0.8)
    if unit_circle:
        t = np.linspace(0, 2 * np.pi, 361)
        ax.plot(np.cos(t), np.sin(t), color="0.6", linestyle=":", linewidth=0.8)
    ax.plot([-1.0], [0.0], marker="+", color="red", markersize=10, linestyle="none", label="−1")
    ax.axhline(0.0, color="0.8", linewidth=0.5)
    ax.axvline(0.0, color="0.8", linewidth=0.5)
    ax.set_xlabel("Re")
    ax.set_ylabel("Im")
    if title is not None:
        ax.set_title(title)
    ax.legend(loc="best")
    return fig
