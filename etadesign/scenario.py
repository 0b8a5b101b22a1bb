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

__all__ = ["Event", "LoadStep", "LoadChange", "Fault", "FaultClear", "BranchTrip",
           "GeneratorTrip", "SetpointChange", "Scenario", "load_step_scenario", "parse_event"]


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
        flat = []
        for ev in self.events:
            if not hasattr(ev, "apply") or not hasattr(ev, "t"):
                raise TypeError(f"Scenario: {ev!r} is not an event (needs 't' and 'apply')")
            flat.append(ev)
            flat.extend(getattr(ev, "children", tuple)())
        for ev in flat:
            if ev.t >= tf:
                raise ValueError(f"Scenario: event at t = {ev.t} s is not before t_final = {tf} s")
        object.__setattr__(self, "events", tuple(sorted(flat, key=lambda e: e.t)))


def load_step_scenario(fraction: float = 0.16, total_load: float = 3.15, t: float = 1.0,
                       t_final: float = 30.0) -> Scenario:
    """The method's load step: +``fraction`` of the total load P at ``t``.

    Defaults: +16 % of the 9-bus total load (3.15 pu), i.e. 0.504 pu, at 1 s.
    """
    return Scenario(events=(LoadStep(t=t, dP=fraction * total_load),), t_final=t_final,
                    name=f"load step +{100 * fraction:g} %")


# --------------------------------------------------------------------------- network events
def _plant_io(cl: Any, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's own state and input inside the closed loop (the plant is subsystem 0)."""
    plant = cl.plant
    ulist, _ = cl.sys._compute_static_io(0.0, x, u)
    return x[:plant.nstates], ulist[:plant.ninputs]


def _need(cl: Any, method: str, what: str) -> Any:
    fn = getattr(cl.plant, method, None)
    if fn is None:
        raise TypeError(f"{what}: the plant {type(cl.plant).__name__} has no network to change "
                        f"(needs {method}); use LoadStep on the Thevenin plant")
    return fn


def _finite(owner: str, name: str, v: Any, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
            or (positive and v <= 0):
        rng = "(0, inf)" if positive else "a finite number"
        raise ValueError(f"{owner}: parameter {name!r} = {v!r}; accepted: {rng}")
    return float(v)


@dataclass(frozen=True)
class LoadChange:
    """Load change at a network bus: admittance scaled, or power added.

    ``scale`` multiplies the bus load (its admittance for constant-impedance
    loads); ``dp``, ``dq`` add a load, converted to an admittance at the
    pre-event voltage of the bus (the network solution at the event).
    """

    t: float
    bus: int
    scale: float | None = None
    dp: float | None = None
    dq: float | None = None

    def __post_init__(self) -> None:
        _check_time("LoadChange", self.t)
        if self.scale is None and self.dp is None and self.dq is None:
            raise ValueError("LoadChange: give 'scale' or 'dp'/'dq'")
        if self.scale is not None:
            _finite("LoadChange", "scale", self.scale)
            if self.scale < 0:
                raise ValueError(f"LoadChange: parameter 'scale' = {self.scale!r} is outside "
                                 "the accepted range [0, inf)")
        for name in ("dp", "dq"):
            if getattr(self, name) is not None:
                _finite("LoadChange", name, getattr(self, name))

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        fn = _need(cl, "apply_load_change", "LoadChange")
        xp, up = _plant_io(cl, x, u)
        fn(self.bus, scale=self.scale, dp=self.dp, dq=self.dq, x=xp, u=up)
        return u

    def describe(self) -> str:
        what = f"x{self.scale:g}" if self.scale is not None else ""
        if self.dp is not None or self.dq is not None:
            what += f" {self.dp or 0:+.3f}{self.dq or 0:+.3f}j pu"
        return f"load change at bus {self.bus} {what.strip()} at t = {self.t:g} s"


@dataclass(frozen=True)
class FaultClear:
    """Clearing of a fault at a bus."""

    t: float
    bus: int

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        _need(cl, "clear_fault", "FaultClear")(self.bus)
        return u

    def describe(self) -> str:
        return f"fault at bus {self.bus} cleared at t = {self.t:g} s"


@dataclass(frozen=True)
class Fault:
    """Three-phase fault at a bus through an impedance r + jx, cleared at ``clear``."""

    t: float
    bus: int
    r: float = 0.0
    x: float = 0.0
    clear: float | None = None

    def __post_init__(self) -> None:
        _check_time("Fault", self.t)
        _finite("Fault", "r", self.r)
        _finite("Fault", "x", self.x)
        if self.r < 0 or (self.r == 0 and self.x == 0):
            raise ValueError(f"Fault: impedance r + jx = {self.r} + j{self.x} pu; accepted: "
                             "r >= 0 and a nonzero impedance")
        if self.clear is not None and not (_finite("Fault", "clear", self.clear) > self.t):
            raise ValueError(f"Fault: parameter 'clear' = {self.clear!r} must be after "
                             f"t = {self.t}")

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        _need(cl, "apply_fault", "Fault")(self.bus, self.r, self.x)
        return u

    def children(self) -> tuple:
        return () if self.clear is None else (FaultClear(self.clear, self.bus),)

    def describe(self) -> str:
        return (f"fault at bus {self.bus} through {self.r:g}+j{self.x:g} pu at t = {self.t:g} s")


@dataclass(frozen=True)
class BranchTrip:
    """Opening of the branch(es) between two buses."""

    t: float
    from_bus: int
    to_bus: int

    def __post_init__(self) -> None:
        _check_time("BranchTrip", self.t)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        _need(cl, "trip_branch", "BranchTrip")(self.from_bus, self.to_bus)
        return u

    def describe(self) -> str:
        return f"branch {self.from_bus}-{self.to_bus} tripped at t = {self.t:g} s"


@dataclass(frozen=True)
class GeneratorTrip:
    """Disconnection of a synchronous machine."""

    t: float
    name: str

    def __post_init__(self) -> None:
        _check_time("GeneratorTrip", self.t)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        _need(cl, "trip_generator", "GeneratorTrip")(self.name)
        return u

    def describe(self) -> str:
        return f"generator {self.name} tripped at t = {self.t:g} s"


@dataclass(frozen=True)
class SetpointChange:
    """Change of parameters of one block of the closed loop (a set point, a gain).

    ``values`` maps parameter names of the block named ``block`` (for example
    ``vpi``: ``v_ref``; ``droop``: ``i_d0``; ``eta``: ``K_eta``) to new values,
    validated like the block's own parameters.  The simulator restores the
    previous values at the end of the run.
    """

    t: float
    block: str
    values: tuple[tuple[str, float], ...]
    changes_equations = True

    def __post_init__(self) -> None:
        _check_time("SetpointChange", self.t)
        if not self.values:
            raise ValueError("SetpointChange: give at least one parameter=value")
        object.__setattr__(self, "values", tuple((str(k), v) for k, v in dict(self.values).items()))

    def _target(self, cl: Any) -> Any:
        blocks = {s.name: s for s in cl.sys.syslist}
        blk = blocks.get(self.block)
        if blk is None or not hasattr(blk, "set_parameters"):
            raise ValueError(f"SetpointChange: no block {self.block!r} with parameters; blocks: "
                             f"{sorted(n for n, b in blocks.items() if hasattr(b, 'spec'))}")
        return blk

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        previous = self._target(cl).set_parameters(**dict(self.values))
        cl.undo.append((self._target(cl), previous))
        return u

    def describe(self) -> str:
        vals = ", ".join(f"{k} = {v:g}" for k, v in self.values)
        return f"set point change of {self.block}: {vals} at t = {self.t:g} s"


def parse_event(spec: str) -> list:
    """Events from a command-line spec.

    ``load:bus=5,scale=1.2,t=1``, ``load:bus=5,dp=0.504,t=1``,
    ``fault:bus=7,r=0.03,x=0.3,t=1,clear=1.2``, ``trip:branch=5-7,t=1``,
    ``trip:gen=G3,t=1`` (``trip:gen=IBR,t=1`` trips the IBR),
    ``setpoint:block=vpi,v_ref=1.03,t=1``.
    """
    kind, _, rest = spec.partition(":")
    try:
        kv = dict(item.split("=", 1) for item in rest.split(",") if item)
    except ValueError:
        raise ValueError(f"parse_event: cannot read {spec!r}; expected kind:key=value,...") \
            from None

    def num(key: str, required: bool = False) -> float | None:
        if key not in kv:
            if required:
                raise ValueError(f"parse_event: {spec!r} needs {key}=")
            return None
        raw = kv.pop(key)
        try:
            return float(raw)
        except ValueError:
            raise ValueError(f"parse_event: {key}={raw!r} in {spec!r} is not a number") \
                from None

    t = num("t", required=True)
    if kind == "load":
        ev = LoadChange(t, int(num("bus", True)), scale=num("scale"), dp=num("dp"),
                        dq=num("dq"))
    elif kind == "fault":
        ev = Fault(t, int(num("bus", True)), num("r") or 0.0, num("x") or 0.0, num("clear"))
    elif kind == "trip" and "branch" in kv:
        a, _, b = kv.pop("branch").partition("-")
        ev = BranchTrip(t, int(a), int(b))
    elif kind == "trip" and "gen" in kv:
        ev = GeneratorTrip(t, kv.pop("gen"))
    elif kind == "setpoint" and "block" in kv:
        block = kv.pop("block")
        ev = SetpointChange(t, block, tuple((k, num(k)) for k in list(kv)))
    else:
        raise ValueError(f"parse_event: unknown event {spec!r}; kinds: load, fault, trip, "
                         "setpoint")
    if kv:
        raise ValueError(f"parse_event: unknown key(s) {sorted(kv)} in {spec!r}")
    return [ev]
