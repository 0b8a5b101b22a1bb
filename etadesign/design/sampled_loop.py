r"""The sampled-data loop: stability, damping and margins at a sample rate, and the
lowest rate that meets the requirements.

Sampled-data loop: the plant linearised exactly, discretised by ZOH at the same T, closed
with the discrete controller (limiter linearised at its operating point, inside the circle:
:math:`\bar\imath_{lim} = \bar\imath^{ref}`, :math:`\bar\imath_{wu} = 0`).  Stable when every
eigenvalue lies inside the unit circle; modes :math:`s = \ln(z)/T`, damping
:math:`\zeta = -\Re s/|s|`; the structural zero modes of the continuous loop (rotation
invariance, the voltage-PI and q-axis eta integrators on one reference, :math:`|s| < 10^{-3}`
1/s) map to :math:`z = 1` and are left out.  Margins: the loop opened at the plant's current
input, :math:`L(z) = -K_d(z)\,z^{-1} G_d(z)` (continuous :math:`L(s) = -K(s) G(s)`), by
characteristic loci (:func:`etadesign.analysis.margins.mimo_margins`).

Functions
---------
continuous_assessment
    The continuous loop (no delay).
assess_rate
    The sampled-data loop at one rate.
lowest_rate
    Bisection on log(rate) for the lowest rate meeting the requirements.
discretisation_study
    Each rate assessed and the lowest one found.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from etadesign.design.controller_split import ControllerModel
from etadesign.design.sampled_controller import check_method, check_rate, discretise

__all__ = ["ZERO_TOL", "SamplingRequirements", "RateAssessment", "DiscretisationResult",
           "assess_rate", "continuous_assessment", "lowest_rate", "discretisation_study"]

#: Structural zero modes (1/s), left out of every verdict (README, "Structural zero modes").
ZERO_TOL = 1e-3


@dataclass(frozen=True)
class SamplingRequirements:
    """What a sample rate must keep.

    The defaults ask only for what sampling takes away from any stable design: stability,
    no negatively damped mode and 6 dB of gain margin (the continuous eta loop at
    K_eta = 1 has no phase crossover, its phase margin of 0.85 deg is set by its barely
    damped electromechanical mode, which sampling does not move much).  State damping and
    phase margin for a tuned design.

    Parameters
    ----------
    zeta_min : float, default 0.0
        Smallest damping ratio of every (non-structural) mode of the sampled-data loop,
        in [-1, 1].
    gain_margin_db_min : float, default 6.0
        Smallest gain margin (dB) of the loop opened at the plant's current input, in
        [0, 60].
    phase_margin_deg_min : float, default 0.0
        Smallest phase margin (deg) there, in [0, 90].
    """

    zeta_min: float = 0.0
    gain_margin_db_min: float = 6.0
    phase_margin_deg_min: float = 0.0

    #: Accepted range of each field.
    RANGES = {"zeta_min": (-1.0, 1.0), "gain_margin_db_min": (0.0, 60.0),
              "phase_margin_deg_min": (0.0, 90.0)}

    def __post_init__(self) -> None:
        for name, (lo, hi) in self.RANGES.items():
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) \
                    or not (math.isfinite(float(v)) and lo <= float(v) <= hi):
                raise ValueError(f"SamplingRequirements: parameter {name!r} = {v!r} is "
                                 f"outside the accepted range [{lo:g}, {hi:g}]")

    def to_dict(self) -> dict[str, float]:
        return {"zeta_min": float(self.zeta_min),
                "gain_margin_db_min": float(self.gain_margin_db_min),
                "phase_margin_deg_min": float(self.phase_margin_deg_min)}


# --------------------------------------------------------------------------- the loops
def _modes(eigs: np.ndarray, dt: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(s-plane roots without the structural zeros, their damping ratios).

    A discrete root at z = 0 (a pure delay) is s = -inf: damping 1.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.log(eigs.astype(complex)) / dt if dt else eigs.astype(complex)
        s = s[np.abs(s) >= ZERO_TOL]
        zeta = np.where(np.isfinite(s), -s.real / np.abs(s), 1.0)
    return s, zeta


@dataclass(frozen=True)
class RateAssessment:
    """Stability and margins of one loop (continuous: ``rate_hz`` None).

    Attributes
    ----------
    rate_hz : float or None
    method : str
    stable : bool
        Every non-structural root in the open left half-plane (discrete: inside the unit
        circle).
    spectral_radius : float or None
        Largest |z| of the non-structural discrete roots.
    rightmost_s : complex
        Rightmost root in s (discrete: ln(z)/T).
    zeta_min : float
        Smallest damping ratio of the non-structural roots.
    gain_margin_db, phase_margin_deg, gain_crossover_rad_s, delay_margin_s : float
        Critical characteristic-loci margins of the loop opened at the plant input
        (``nan`` when unstable).
    meets : bool or None
        Whether the requirements hold.
    """

    rate_hz: float | None
    method: str
    stable: bool
    spectral_radius: float | None
    rightmost_s: complex
    zeta_min: float
    gain_margin_db: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    delay_margin_s: float
    meets: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        from etadesign.analysis.margins import json_safe

        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["rightmost_s"] = [self.rightmost_s.real, self.rightmost_s.imag]
        return json_safe(d)


def _assess(L: ct.StateSpace, CL: ct.StateSpace, dt: float | None, method: str,
            rate: float | None, req: SamplingRequirements | None) -> RateAssessment:
    from etadesign.analysis.margins import mimo_margins

    eigs = np.linalg.eigvals(np.asarray(CL.A, dtype=float))
    if dt:
        with np.errstate(divide="ignore"):
            keep = np.abs(np.log(eigs.astype(complex)) / dt) >= ZERO_TOL
    else:
        keep = np.abs(eigs) >= ZERO_TOL
    roots = eigs[keep]
    s, zeta = _modes(eigs, dt)
    if dt:
        rho = float(np.max(np.abs(roots)))
        stable = rho < 1.0
        root = complex(roots[np.argmax(np.abs(roots))])
    else:
        rho = None
        stable = bool(np.max(roots.real) < 0)
        root = complex(roots[np.argmax(roots.real)])
    right = complex(s[np.argmax(s.real)])
    gm = pm = wc = dm = math.nan
    if stable:
        # the controller's integrators put poles of L at s = 0 (z = 1): keep the grid off them
        w_hi = 0.999 * math.pi / dt if dt else 1e5
        mg = mimo_margins(L, rightmost_root=root, zero_tol=0.0,
                          omega=np.logspace(-2, math.log10(w_hi), 600))
        gm, pm = mg.gain_margin_db, mg.phase_margin_deg
        wc, dm = mg.gain_crossover_frequency, mg.delay_margin
    meets = None
    if req is not None:
        meets = bool(stable and float(np.min(zeta)) >= req.zeta_min
                     and gm >= req.gain_margin_db_min and pm >= req.phase_margin_deg_min)
    return RateAssessment(rate, method, bool(stable), rho, right, float(np.min(zeta)),
                          float(gm), float(pm), float(wc), float(dm), meets)


def continuous_assessment(model: ControllerModel, requirements: SamplingRequirements | None = None
                          ) -> RateAssessment:
    """Stability, damping and margins of the continuous loop (no delay)."""
    K = model.linear_controller()
    L = -ct.series(model.plant, K)
    return _assess(L, model.continuous_loop(), None, "continuous", None, requirements)


def assess_rate(model: ControllerModel, rate_hz: float, method: str = "tustin",
                requirements: SamplingRequirements | None = None) -> RateAssessment:
    """Stability, damping and margins of the sampled-data loop at ``rate_hz``.

    The plant discretised by ZOH at T = 1/rate_hz, the controller by ``method`` with one
    sample of computation delay (:mod:`etadesign.design.sampled_controller`).
    """
    dc = discretise(model, rate_hz, method)
    Kd = dc.linear(delay=True)
    Gd = ct.sample_system(model.plant, dc.dt, "zoh")
    CL = ct.feedback(Gd, Kd, sign=1)
    L = -ct.series(Gd, Kd)
    return _assess(L, CL, dc.dt, method, dc.rate_hz, requirements)


def lowest_rate(model: ControllerModel, method: str = "tustin",
                requirements: SamplingRequirements | None = None, *, low_hz: float = 100.0,
                high_hz: float = 100e3, rtol: float = 0.01
                ) -> tuple[float | None, list[RateAssessment]]:
    """Lowest sample rate that meets ``requirements``, by bisection on log(rate).

    Assumes that a rate meeting the requirements keeps meeting them above it (checked at
    both ends of the bracket, not in between).

    Returns
    -------
    rate : float or None
        The lowest rate found (within ``rtol``, the upper end of the last bracket); ``None``
        if ``high_hz`` does not meet the requirements; ``low_hz`` if it already does.
    trail : list of RateAssessment
        Every rate evaluated, in order.
    """
    req = requirements or SamplingRequirements()
    lo = check_rate("lowest_rate", low_hz, "low_hz")
    hi = check_rate("lowest_rate", high_hz, "high_hz")
    if not lo < hi:
        raise ValueError(f"lowest_rate: parameters 'low_hz' = {low_hz!r} and 'high_hz' = "
                         f"{high_hz!r}: accepted low_hz < high_hz")
    if isinstance(rtol, bool) or not isinstance(rtol, numbers.Real) or not 1e-6 <= rtol <= 1:
        raise ValueError(f"lowest_rate: parameter 'rtol' = {rtol!r} is outside the accepted "
                         "range [1e-6, 1]")
    trail = [assess_rate(model, hi, method, req)]
    if not trail[-1].meets:
        return None, trail
    trail.append(assess_rate(model, lo, method, req))
    if trail[-1].meets:
        return lo, trail
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        a = assess_rate(model, mid, method, req)
        trail.append(a)
        lo, hi = (lo, mid) if a.meets else (mid, hi)
    return hi, trail


# --------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class DiscretisationResult:
    """The continuous loop beside the sampled-data loop at each rate, and the lowest rate."""

    case: str
    method: str
    requirements: SamplingRequirements
    continuous: RateAssessment
    rates: tuple[RateAssessment, ...]
    lowest_rate_hz: float | None
    bisection: tuple[RateAssessment, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"case": self.case, "method": self.method,
                "requirements": self.requirements.to_dict(),
                "margins_loop": "opened at the plant's current input (characteristic loci)",
                "continuous": self.continuous.to_dict(),
                "rates": [r.to_dict() for r in self.rates],
                "lowest_rate_hz": self.lowest_rate_hz,
                "bisection": [r.to_dict() for r in self.bisection]}


def discretisation_study(model: ControllerModel, rates: Sequence[float],
                         method: str = "tustin",
                         requirements: SamplingRequirements | None = None, *,
                         low_hz: float = 100.0, high_hz: float = 100e3, rtol: float = 0.01
                         ) -> DiscretisationResult:
    """Assess each rate and find the lowest one meeting ``requirements``."""
    req = requirements or SamplingRequirements()
    method = check_method("discretisation_study", method)
    rs = [check_rate("discretisation_study", r) for r in rates]
    if not rs:
        raise ValueError("discretisation_study: parameter 'rates' is empty; give at least "
                         "one rate in Hz")
    cont = continuous_assessment(model, req)
    per = tuple(assess_rate(model, r, method, req) for r in rs)
    low, trail = lowest_rate(model, method, req, low_hz=low_hz, high_hz=high_hz, rtol=rtol)
    return DiscretisationResult(model.case, method, req, cont, per, low, tuple(trail))

