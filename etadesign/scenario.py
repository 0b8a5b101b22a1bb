"""Typed perturbations and scenarios.

An event is an object with a time ``t`` and an ``apply(closed_loop, u, x)``
method that changes the closed loop (its external inputs, or the plant's
network) given the state ``x`` at the event, and returns the new external
input vector.  The simulator
integrates piecewise between event times and re-solves the algebraic
network at each event, so no discontinuous input is ever fed to an adaptive
solver.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

__all__ = ["Event", "LoadStep", "Scenario", "load_step_scenario"]


class Event(Protocol):
    """What the simulator needs of a perturbation."""

    t: float

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray: ...

    def describe(self) -> str: ...


def _check_time(owner: str, t: float) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
        raise ValueError(f"{owner}: parameter 't' = {t!r} is outside the accepted range "
                         "[0, inf) s")
    return float(t)


@dataclass(frozen=True)
class LoadStep:
    """Step of the load at the plant's load bus, as a constant-impedance change.

    Parameters
    ----------
    t : float
        Event time (s).
    dP, dQ : float
        Power added (pu on 100 MVA) at the pre-event voltage of the load bus;
        it enters as the admittance :math:`\\Delta Y = (\\Delta P - j\\Delta Q)/|v_k(0)|^2`,
        so the power actually drawn follows the voltage squared.
    """

    t: float
    dP: float
    dQ: float = 0.0

    def __post_init__(self) -> None:
        _check_time("LoadStep", self.t)
        for name in ("dP", "dQ"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"LoadStep: parameter {name!r} = {v!r} must be a finite number "
                                 "(pu)")

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        op = cl.plant.operating_point
        vk2 = abs(getattr(op, "v_load", op.v_k)) ** 2
        u = u.copy()
        labels = cl.sys.input_labels
        u[labels.index("dG_load")] += self.dP / vk2
        u[labels.index("dB_load")] += -self.dQ / vk2
        return u

    def describe(self) -> str:
        return f"load step {self.dP:+.3f}{self.dQ:+.3f}j pu at t = {self.t:g} s"


@dataclass(frozen=True)
class Scenario:
    """A list of events and a final time."""

    events: Sequence[Event] = field(default_factory=tuple)
    t_final: float = 30.0
    name: str = "scenario"

    def __post_init__(self) -> None:
        tf = self.t_final
        if isinstance(tf, bool) or not isinstance(tf, (int, float)) or not math.isfinite(tf) \
                or tf <= 0:
            raise ValueError(f"Scenario: parameter 't_final' = {tf!r} is outside the accepted "
                             "range (0, inf) s")
        for ev in self.events:
            if not hasattr(ev, "apply") or not hasattr(ev, "t"):
                raise TypeError(f"Scenario: {ev!r} is not an event (needs 't' and 'apply')")
            if ev.t >= tf:
                raise ValueError(f"Scenario: event at t = {ev.t} s is not before t_final = {tf} s")
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.t)))


def load_step_scenario(fraction: float = 0.16, total_load: float = 3.15, t: float = 1.0,
                       t_final: float = 30.0) -> Scenario:
    """The method's load step: +``fraction`` of the total load P at ``t``.

    Defaults: +16 % of the 9-bus total load (3.15 pu), i.e. 0.504 pu, at 1 s.
    """
    return Scenario(events=(LoadStep(t=t, dP=fraction * total_load),), t_final=t_final,
                    name=f"load step +{100 * fraction:g} %")
