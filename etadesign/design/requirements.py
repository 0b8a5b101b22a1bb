r"""Design requirements of a tuned loop, checked on construction.

A :class:`Requirements` holds what a tuned controller must achieve; every field is optional
(``None``: not required) except the stability of the loop itself, which is always required.

==================  ==========================================================================
field               requirement (evaluated at the tuned parameters)
==================  ==========================================================================
``zeta_min``        damping ratio :math:`\zeta = -\Re\lambda/|\lambda|` of every
                    electromechanical mode (oscillatory, frequency in ``em_band`` Hz) of the
                    exact linearisation :math:`\ge \zeta_{min}`; with ``damping_with_delay``
                    (and ``delay_margin``) also of the electromechanical roots of the delayed
                    loop at :math:`\tau_{req}`
``delay_margin``    :math:`\tau_{req}` (s): the rightmost root of the delayed loop
                    :math:`\det(sI - A_0 - A_1 e^{-s\tau_{req}}) = 0` (delay in ``placement``)
                    in the open left half-plane, :math:`\Re s < -\sigma_{min}`
``placement``       where the delay acts (:data:`PLACEMENTS`)
``gain_margin``     :math:`g_m > 1`: the loop with the eta current scaled by :math:`g_m`
                    (:math:`K_\eta \to g_m K_\eta`, delayed by :math:`\tau_{req}` if given)
                    still has its rightmost root in the left half-plane
``i_max``           the limiter's current limit (pu); the peak converter current
                    :math:`\max_t |\bar\imath(t)|` through the load step must stay within it
``corners``         ``{parameter: (low, high)}``: the loop (delayed by :math:`\tau_{req}` if
                    given) is stable at every corner of the box, the tuned values held
==================  ==========================================================================

Bad requirements raise :class:`RequirementError` (a ``ValueError``) naming the field, its
value and the accepted range, before any model is built.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["PLACEMENTS", "EM_BAND", "SIGMA_MIN", "Requirements", "RequirementError",
           "corner_points"]

#: Delay placements, those of the delay-gain map (:data:`etadesign.studies.design.
#: MAP_PLACEMENTS`): ``remote`` (only v_k and its CF estimate delayed, known admittance,
#: measured i_hk), ``aligned`` (every input of the eta law delayed together),
#: ``estimated_admittance`` (only v_k delayed, admittance estimated from the measured i_hk),
#: ``reduced_law`` (only v_k delayed, i_hk computed from the two voltages).
PLACEMENTS = ("remote", "aligned", "estimated_admittance", "reduced_law")

#: Frequency band of the electromechanical modes (Hz), that of
#: :func:`etadesign.analysis.modes.electromechanical_modes`.
EM_BAND = (0.1, 3.0)

#: Stability margin of the rightmost root: Re s < -SIGMA_MIN (1/s).
SIGMA_MIN = 1e-4

#: Most corners a requirement may ask for (2**n evaluations per candidate).
MAX_CORNER_PARAMS = 6


class RequirementError(ValueError):
    """A requirement outside its accepted range (the message names field, value, range)."""


def _real(name: str, value: Any, *, low: float, low_open: bool, high: float = math.inf,
          unit: str = "") -> float:
    accepted = f"{'(' if low_open else '['}{low:g}, {high:g}{']' if math.isfinite(high) else ')'}"
    accepted += f" {unit}" if unit else ""
    if isinstance(value, (bool,)) or not isinstance(value, numbers.Real):
        raise RequirementError(f"Requirements: field {name!r} = {value!r} has type "
                               f"{type(value).__name__}; expected a real number in the "
                               f"accepted range {accepted}")
    v = float(value)
    ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
    if not ok:
        raise RequirementError(f"Requirements: field {name!r} = {value!r} is outside the "
                               f"accepted range {accepted}")
    return v


@dataclass(frozen=True)
class Requirements:
    """What a tuned loop must achieve (see the module docstring for each field).

    Parameters
    ----------
    zeta_min : float, optional
        Minimum damping ratio of the electromechanical modes, in [0, 1).
    delay_margin : float, optional
        Delay the loop must tolerate (s), > 0.
    placement : str
        Placement of that delay, one of :data:`PLACEMENTS` (default ``"remote"``).
    gain_margin : float, optional
        Gain margin of the eta path (factor), > 1.
    i_max : float, optional
        Current limit (pu), > 0; at least the operating-point current (checked by
        :func:`etadesign.design.tune` once the plant is known).
    corners : mapping, optional
        ``{name: (low, high)}`` of run-time parameters of the loop (``cl.parameters()``)
        or of the uncertainty names of :data:`etadesign.design.robust.UNCERTAINTIES`,
        at most 6 of them, ``low <= high``, finite.
    em_band : (float, float)
        Band of the electromechanical modes (Hz), default :data:`EM_BAND`.
    damping_with_delay : bool
        Require ``zeta_min`` of the delayed loop's electromechanical roots as well.
    """

    zeta_min: float | None = None
    delay_margin: float | None = None
    placement: str = "remote"
    gain_margin: float | None = None
    i_max: float | None = None
    corners: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    em_band: tuple[float, float] = EM_BAND
    damping_with_delay: bool = False

    def __post_init__(self) -> None:
        if self.zeta_min is not None:
            object.__setattr__(self, "zeta_min", _real("zeta_min", self.zeta_min, low=0.0,
                                                       low_open=False, high=0.99))
        if self.delay_margin is not None:
            object.__setattr__(self, "delay_margin",
                               _real("delay_margin", self.delay_margin, low=0.0, low_open=True,
                                     high=1.0, unit="s"))
        if self.placement not in PLACEMENTS:
            raise RequirementError(f"Requirements: field 'placement' = {self.placement!r} is "
                                   f"not one of {list(PLACEMENTS)}")
        if self.gain_margin is not None:
            object.__setattr__(self, "gain_margin",
                               _real("gain_margin", self.gain_margin, low=1.0, low_open=True,
                                     high=100.0))
        if self.i_max is not None:
            object.__setattr__(self, "i_max", _real("i_max", self.i_max, low=0.0,
                                                    low_open=True, unit="pu"))
        if not isinstance(self.corners, Mapping):
            raise RequirementError(f"Requirements: field 'corners' = {self.corners!r} must be "
                                   "a mapping {parameter name: (low, high)}")
        if len(self.corners) > MAX_CORNER_PARAMS:
            raise RequirementError(f"Requirements: field 'corners' has {len(self.corners)} "
                                   f"parameters; accepted: at most {MAX_CORNER_PARAMS}")
        corners = {}
        for name, box in self.corners.items():
            if not isinstance(name, str):
                raise RequirementError(f"Requirements: field 'corners' has key {name!r}; "
                                       "expected a parameter name (str)")
            if isinstance(box, (str, bytes)) or not hasattr(box, "__len__") or len(box) != 2:
                raise RequirementError(f"Requirements: field 'corners[{name!r}]' = {box!r}; "
                                       "expected a pair (low, high)")
            lo = _real(f"corners[{name!r}][0]", box[0], low=-math.inf, low_open=True)
            hi = _real(f"corners[{name!r}][1]", box[1], low=-math.inf, low_open=True)
            if lo > hi:
                raise RequirementError(f"Requirements: field 'corners[{name!r}]' = {box!r} "
                                       "has low > high; accepted: low <= high")
            corners[name] = (lo, hi)
        object.__setattr__(self, "corners", corners)
        band = self.em_band
        if isinstance(band, (str, bytes)) or not hasattr(band, "__len__") or len(band) != 2:
            raise RequirementError(f"Requirements: field 'em_band' = {band!r}; expected a pair "
                                   "(low_hz, high_hz)")
        lo = _real("em_band[0]", band[0], low=0.0, low_open=False, unit="Hz")
        hi = _real("em_band[1]", band[1], low=lo, low_open=True, unit="Hz")
        object.__setattr__(self, "em_band", (lo, hi))
        if not isinstance(self.damping_with_delay, bool):
            raise RequirementError(f"Requirements: field 'damping_with_delay' = "
                                   f"{self.damping_with_delay!r}; expected True or False")

    @property
    def tau(self) -> float:
        """The required delay (s), 0 without a delay requirement."""
        return float(self.delay_margin or 0.0)

    def to_dict(self) -> dict[str, Any]:
        """The requirements as JSON-ready values (``None`` for those not required)."""
        return {"zeta_min": self.zeta_min, "delay_margin_s": self.delay_margin,
                "placement": self.placement, "gain_margin": self.gain_margin,
                "i_max_pu": self.i_max, "corners": {k: list(v) for k, v in self.corners.items()},
                "em_band_hz": list(self.em_band),
                "damping_with_delay": self.damping_with_delay}


def corner_points(corners: Mapping[str, tuple[float, float]]) -> list[dict[str, float]]:
    """Every corner of the box ``{name: (low, high)}`` (2**n dicts; one empty dict for none)."""
    names = list(corners)
    return [dict(zip(names, c, strict=True))
            for c in itertools.product(*(sorted(set(corners[n])) for n in names))]
