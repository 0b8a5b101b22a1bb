r"""The margins of a loop from its crossings, gated on the closed loop's stability.

:func:`summarise_margins` turns the crossings found by :mod:`etadesign.analysis.margins`
(SISO Nyquist plot or characteristic loci) into a :class:`Margins`, the critical margin of
each kind, and blanks them for an unstable closed loop (verdict of
:mod:`etadesign.analysis.loop_verdict`).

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
characteristic root
(:func:`~etadesign.analysis.loop_verdict.closed_loop_rightmost_root`: the delayed closed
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
summarise_margins
    A :class:`Margins` from the crossings and the verdict.
wrap_phase_margin
    The phase margin of one gain crossover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from etadesign.analysis.json_values import json_safe

__all__ = ["Margins", "summarise_margins", "wrap_phase_margin"]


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


def wrap_phase_margin(angle: float) -> float:
    r"""Phase margin (rad) in [-pi, pi) from the phase of L at a gain crossover:
    :math:`PM = \angle L(j\omega_c) + \pi`, wrapped."""
    return float(np.remainder(angle, 2 * math.pi) - math.pi)


def summarise_margins(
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
    pms = [wrap_phase_margin(float(np.angle(v))) for _, v, _ in gc]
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
