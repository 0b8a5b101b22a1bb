"""The result of a tuning: each start's candidate and the tuned parameters with what they achieve.

Classes
-------
Candidate
    One start's result of the search (:func:`etadesign.design.multistart.optimise`).
TuneResult
    The result of :func:`etadesign.design.tune.tune`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Candidate", "TuneResult", "finite_or_none"]


@dataclass(frozen=True)
class Candidate:
    """One start's result.

    Attributes
    ----------
    start, values : dict
        Start point and result (parameter -> value).
    feasible_start : dict
        Where SLSQP started: the start, or where the feasibility phase moved it.
    objective : float
    constraints : dict
        Constraint name -> g (>= 0 when met).
    feasible : bool
    time_domain_ok : bool
        The load-step run completed, stable and not diverged (True for a matrix model).
    iterations : int
    message : str
    """

    start: dict[str, float]
    values: dict[str, float]
    objective: float
    constraints: dict[str, float]
    feasible: bool
    time_domain_ok: bool
    iterations: int
    message: str
    feasible_start: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"start": self.start, "feasible_start": self.feasible_start,
                "values": self.values, "objective": finite_or_none(self.objective),
                "constraints": {k: finite_or_none(v) for k, v in self.constraints.items()},
                "feasible": self.feasible, "time_domain_ok": self.time_domain_ok,
                "iterations": self.iterations, "message": self.message}


def finite_or_none(v: float) -> float | None:
    """``v`` as a float, ``None`` for ``None`` or a non-finite value (JSON)."""
    return float(v) if v is not None and math.isfinite(v) else None


@dataclass(frozen=True)
class TuneResult:
    """The tuned parameters, what they achieve, and how they were found.

    Attributes
    ----------
    params : dict
        Tuned values by their ``params=`` names.
    requirements : dict
        Name -> ``{"required", "achieved", "met", "unit", ...}`` from the independent
        verification (:func:`etadesign.design.verify.verify`) for a loop, from the
        optimiser's own evaluation for a matrix model.
    objective : dict
        ``{"name", "value", "unit", "baseline"}`` (the baseline: the start values).
    verified : bool
        Every requirement met on re-verification (fresh linearisation, time-domain runs).
    candidates : list of Candidate
    case, placement : str
    wall_time : float
    verification : dict
        The verification's full record (time-domain runs included).
    """

    params: dict[str, float]
    requirements: dict[str, dict[str, Any]]
    objective: dict[str, Any]
    verified: bool
    candidates: list[Candidate] = field(default_factory=list)
    case: str = ""
    placement: str = ""
    wall_time: float = math.nan
    verification: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready values (``tune.json`` keeps the four first keys)."""
        return {"params": self.params, "requirements": self.requirements,
                "objective": self.objective, "verified": self.verified,
                "case": self.case, "placement": self.placement,
                "wall_time_s": self.wall_time, "notes": self.notes,
                "candidates": [c.to_dict() for c in self.candidates],
                "verification": self.verification}

