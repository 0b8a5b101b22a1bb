"""Typed perturbations and scenarios.

An event is data: a time ``t`` and a map ``update(closed_loop, x, u, p) -> (u, p)`` of the
state ``x``, the external inputs ``u`` and the run-time parameters ``p``
(:class:`RunParameters`: the network plant's :class:`~etadesign.plants.network.NetworkState`
and the block parameters set by events) at the event to the new inputs and parameters.  No
event changes the plant, a block or the closed loop: the simulator applies the new ``(u, p)``
to the next integration segment (the compiled model's parameter registers, or python-control's
``params``), re-solves the algebraic network there, and starts every run from the nominal
parameters again, so no discontinuous input is ever fed to an adaptive solver and a scenario
run twice gives the same result.

``apply(closed_loop, u, x)`` is the in-place form of the input and network events (it returns
the new inputs, or sets the network plant's own state, as its in-place methods do); a
set-point change has no in-place form: it exists only as run-time parameters.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

__all__ = ["Event", "RunParameters", "run_parameters", "event_update", "LoadStep",
           "LoadChange", "Fault",
           "FaultClear", "BranchTrip", "GeneratorTrip", "SetpointChange", "Scenario",
           "load_step_scenario", "parse_event",
           "EVENT_KEYS", "check_events_against_case", "read_number"]


@dataclass(frozen=True)
class RunParameters:
    """The run-time parameters that events change (module docstring).

    Attributes
    ----------
    network : NetworkState or None
        The network plant's state (None for a plant without a network).
    blocks : mapping
        ``"<block>.<param>"`` -> value: the block parameters that differ from the loop's
        (the run's ``params`` and set-point events).
    """

    network: Any = None
    blocks: Mapping[str, Any] = field(default_factory=dict)


def run_parameters(cl: Any, blocks: Mapping[str, Any] | None = None) -> RunParameters:
    """The nominal run-time parameters of a closed loop: its plant's pre-event network state
    (if it has one) and ``blocks``."""
    return RunParameters(network=getattr(cl.plant, "nominal_network", None),
                         blocks=dict(blocks or {}))


def event_update(ev: Any, cl: Any, x: np.ndarray, u: np.ndarray,
                 p: RunParameters) -> tuple[np.ndarray, RunParameters]:
    """``ev.update(cl, x, u, p)``; for an event that only has the in-place form
    ``apply(cl, u, x)`` (a user's own input event), its result as the new inputs and ``p``
    unchanged."""
    if hasattr(ev, "update"):
        return ev.update(cl, x, u, p)
    return np.asarray(ev.apply(cl, np.array(u, dtype=float), x), dtype=float), p


class Event(Protocol):
    """What the simulator needs of a perturbation (:func:`event_update` also accepts an
    object with ``t`` and the in-place ``apply(cl, u, x) -> u`` only)."""

    t: float

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]: ...

    def describe(self) -> str: ...


def _is_real(v: Any) -> bool:
    """A real number (Python or numpy), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def _check_time(owner: str, t: float) -> float:
    if not _is_real(t):
        raise TypeError(f"{owner}: parameter 't' = {t!r} has type {type(t).__name__}; "
                        "expected a real number in [0, inf) s")
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"{owner}: parameter 't' = {t!r} is outside the accepted range "
                         "[0, inf) s")
    return float(t)


def _check_bus(owner: str, name: str, bus: Any) -> int:
    """A bus number: a positive integer (Python or numpy), not a bool or a float."""
    if isinstance(bus, (bool, np.bool_)) or not isinstance(bus, numbers.Integral):
        raise TypeError(f"{owner}: parameter {name!r} = {bus!r} has type "
                        f"{type(bus).__name__}; expected a bus number (an integer >= 1)")
    if bus < 1:
        raise ValueError(f"{owner}: parameter {name!r} = {bus!r} is outside the accepted range "
                         "[1, inf) (a bus number)")
    return int(bus)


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
            _finite("LoadStep", name, getattr(self, name))

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New inputs: the admittance step added to ``dG_load``, ``dB_load``."""
        op = cl.plant.operating_point
        vk2 = abs(getattr(op, "v_load", op.v_k)) ** 2
        u = np.array(u, dtype=float)
        labels = cl.sys.input_labels
        u[labels.index("dG_load")] += self.dP / vk2
        u[labels.index("dB_load")] += -self.dQ / vk2
        return u, p

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        """In-place form (module docstring): the new inputs."""
        return self.update(cl, x, u, RunParameters())[0]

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
        if not _is_real(tf):
            raise TypeError(f"Scenario: parameter 't_final' = {tf!r} has type "
                            f"{type(tf).__name__}; expected a real number in (0, inf) s")
        if not math.isfinite(tf) or tf <= 0:
            raise ValueError(f"Scenario: parameter 't_final' = {tf!r} is outside the accepted "
                             "range (0, inf) s")
        object.__setattr__(self, "t_final", float(tf))
        flat = []
        for ev in self.events:
            if not (hasattr(ev, "update") or hasattr(ev, "apply")) or not hasattr(ev, "t"):
                raise TypeError(f"Scenario: {ev!r} is not an event (needs 't' and 'update', "
                                "or 'apply')")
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
    ulist = cl.signals(x, u)                # every subsystem input (ClosedLoop.signals)
    return x[:plant.nstates], ulist[:plant.ninputs]


def _network_update(cl: Any, p: RunParameters, method: str, what: str, *args: Any,
                    **kw: Any) -> RunParameters:
    """``p`` with its network state mapped by the plant's ``method`` (a pure map)."""
    fn = _need(cl, method, what)
    state = p.network if p.network is not None else cl.plant.nominal_network
    return replace(p, network=fn(state, *args, **kw))


def _apply_in_place(ev: Any, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The in-place form of a network event: the plant's own network state replaced."""
    _need(cl, "set_network", type(ev).__name__)
    u, p = ev.update(cl, x, u, RunParameters(network=cl.plant.network))
    cl.plant.set_network(p.network)
    return u


def _need(cl: Any, method: str, what: str) -> Any:
    """The plant's bound ``method``, or a TypeError naming the event."""
    fn = getattr(cl.plant, method, None)
    if fn is None:
        raise TypeError(f"{what}: the plant {type(cl.plant).__name__} has no network to change "
                        f"(needs {method}); use LoadStep on the Thevenin plant")
    return fn


def _finite(owner: str, name: str, v: Any, positive: bool = False) -> float:
    rng = "(0, inf)" if positive else "a finite number"
    if not _is_real(v):
        raise TypeError(f"{owner}: parameter {name!r} = {v!r} has type {type(v).__name__}; "
                        f"expected a real number ({rng})")
    if not math.isfinite(v) or (positive and v <= 0):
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
        _check_bus("LoadChange", "bus", self.bus)
        if self.scale is None and self.dp is None and self.dq is None:
            raise ValueError("LoadChange: needs 'scale' or 'dp'/'dq'; none was given")
        if self.scale is not None:
            _finite("LoadChange", "scale", self.scale)
            if self.scale < 0:
                raise ValueError(f"LoadChange: parameter 'scale' = {self.scale!r} is outside "
                                 "the accepted range [0, inf)")
        for name in ("dp", "dq"):
            if getattr(self, name) is not None:
                _finite("LoadChange", name, getattr(self, name))

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New network state: the load changed (power converted at the voltage of the
        network solution at ``(x, u)`` in ``p``)."""
        _need(cl, "with_load_change", "LoadChange")
        xp, up = _plant_io(cl, x, u)           # the plant's inputs: the IBR's outputs
        return u, _network_update(cl, p, "with_load_change", "LoadChange", self.bus,
                                  scale=self.scale, dp=self.dp, dq=self.dq, x=xp, u=up)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """In-place form (module docstring)."""
        return _apply_in_place(self, cl, u, x)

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

    def __post_init__(self) -> None:
        _check_time("FaultClear", self.t)
        _check_bus("FaultClear", "bus", self.bus)

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New network state: the fault at the bus removed."""
        return u, _network_update(cl, p, "without_fault", "FaultClear", self.bus)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """In-place form (module docstring)."""
        return _apply_in_place(self, cl, u, x)

    def describe(self) -> str:
        return f"fault at bus {self.bus} cleared at t = {self.t:g} s"


@dataclass(frozen=True)
class Fault:
    """Three-phase fault at a bus through an impedance r + jx, cleared at ``clear``.

    The fault impedance is a resistance and an inductive reactance, r >= 0 and x >= 0 pu,
    not both zero (a bolted fault takes a small value).  A capacitive "fault" (x < 0) is a
    series-resonant shunt that can raise the bus voltage above its pre-fault value; it is
    refused.
    """

    t: float
    bus: int
    r: float = 0.0
    x: float = 0.0
    clear: float | None = None

    def __post_init__(self) -> None:
        _check_time("Fault", self.t)
        _check_bus("Fault", "bus", self.bus)
        _finite("Fault", "r", self.r)
        _finite("Fault", "x", self.x)
        for name in ("r", "x"):
            if getattr(self, name) < 0:
                raise ValueError(f"Fault: parameter {name!r} = {getattr(self, name)!r} is "
                                 "outside the accepted range [0, inf) pu (a resistive-inductive "
                                 "fault impedance)")
        if self.r == 0 and self.x == 0:
            raise ValueError(f"Fault: impedance r + jx = {self.r} + j{self.x} pu; accepted: "
                             "r >= 0, x >= 0 and a nonzero impedance")
        if self.clear is not None and not (_finite("Fault", "clear", self.clear) > self.t):
            raise ValueError(f"Fault: parameter 'clear' = {self.clear!r} must be after "
                             f"t = {self.t}")

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New network state: the fault shunt at the bus."""
        return u, _network_update(cl, p, "with_fault", "Fault", self.bus, self.r, self.x)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """In-place form (module docstring)."""
        return _apply_in_place(self, cl, u, x)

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
        _check_bus("BranchTrip", "from_bus", self.from_bus)
        _check_bus("BranchTrip", "to_bus", self.to_bus)
        if self.from_bus == self.to_bus:
            raise ValueError(f"BranchTrip: parameter 'to_bus' = {self.to_bus!r} equals "
                             f"'from_bus'; accepted: a bus other than {self.from_bus!r}")

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New network state: the branch out of service."""
        return u, _network_update(cl, p, "with_branch_tripped", "BranchTrip", self.from_bus,
                                  self.to_bus)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """In-place form (module docstring)."""
        return _apply_in_place(self, cl, u, x)

    def describe(self) -> str:
        return f"branch {self.from_bus}-{self.to_bus} tripped at t = {self.t:g} s"


@dataclass(frozen=True)
class GeneratorTrip:
    """Disconnection of a synchronous machine."""

    t: float
    name: str

    def __post_init__(self) -> None:
        _check_time("GeneratorTrip", self.t)
        if not isinstance(self.name, str) or not self.name.strip():
            raise (TypeError if not isinstance(self.name, str) else ValueError)(
                f"GeneratorTrip: parameter 'name' = {self.name!r}; accepted: a non-empty "
                "generator name (str)")

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New network state: the machine (or the IBR) out of service."""
        return u, _network_update(cl, p, "with_generator_tripped", "GeneratorTrip", self.name)

    def apply(self, cl: Any, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """In-place form (module docstring)."""
        return _apply_in_place(self, cl, u, x)

    def describe(self) -> str:
        return f"generator {self.name} tripped at t = {self.t:g} s"


@dataclass(frozen=True)
class SetpointChange:
    """Change of parameters of one block of the closed loop (a set point, a gain).

    ``values`` maps parameter names of the block named ``block`` (for example
    ``vpi``: ``v_ref``; ``droop``: ``i_d0``; ``eta``: ``K_eta``) to new values,
    validated like the block's own parameters.  The event sets the run-time parameters
    ``"<block>.<param>"`` of the run (:class:`RunParameters`); the block itself is not
    changed.
    """

    t: float
    block: str
    values: tuple[tuple[str, float], ...]

    def __post_init__(self) -> None:
        _check_time("SetpointChange", self.t)
        if not isinstance(self.block, str) or not self.block:
            raise TypeError(f"SetpointChange: parameter 'block' = {self.block!r}; accepted: a "
                            "block name (non-empty str)")
        if not self.values:
            raise ValueError("SetpointChange: give at least one parameter=value")
        values = tuple((str(k), v) for k, v in dict(self.values).items())
        for k, v in values:
            if isinstance(v, numbers.Complex) and not _is_real(v) \
                    and not isinstance(v, (bool, np.bool_)):
                if not (math.isfinite(complex(v).real) and math.isfinite(complex(v).imag)):
                    raise ValueError(f"SetpointChange: parameter {k!r} = {v!r} is not finite")
            else:
                _finite("SetpointChange", k, v)
        object.__setattr__(self, "values", values)

    def _target(self, cl: Any) -> Any:
        blocks = {s.name: s for s in cl.sys.syslist}
        blk = blocks.get(self.block)
        if blk is None or not hasattr(blk, "set_parameters"):
            raise ValueError(f"SetpointChange: no block {self.block!r} with parameters; blocks: "
                             f"{sorted(n for n, b in blocks.items() if hasattr(b, 'spec'))}")
        return blk

    def update(self, cl: Any, x: np.ndarray, u: np.ndarray,
               p: RunParameters) -> tuple[np.ndarray, RunParameters]:
        """New block parameters ``"<block>.<param>"``, validated by the block's spec."""
        blk = self._target(cl)
        prefix = f"{self.block}."
        current = {k[len(prefix):]: v for k, v in p.blocks.items() if k.startswith(prefix)}
        blk.spec.resolve({**blk.values, **current, **dict(self.values)}, owner=blk.name)
        blocks = dict(p.blocks)
        blocks.update({f"{prefix}{k}": v for k, v in self.values})
        return u, replace(p, blocks=blocks)

    def describe(self) -> str:
        vals = ", ".join(f"{k} = {v:g}" for k, v in self.values)
        return f"set point change of {self.block}: {vals} at t = {self.t:g} s"


#: Keys of each event kind of :func:`parse_event` (``setpoint`` also takes the block's
#: parameter names).
EVENT_KEYS: dict[str, tuple[str, ...]] = {
    "load": ("bus", "scale", "dp", "dq", "t"),
    "fault": ("bus", "r", "x", "t", "clear"),
    "trip": ("branch", "gen", "t"),
    "setpoint": ("block", "t"),
}

_FORMS = ("load:bus=5,scale=1.2,t=1 | load:bus=5,dp=0.504,dq=0,t=1 | "
          "fault:bus=7,r=0.03,x=0.3,t=1,clear=1.2 | trip:branch=5-7,t=1 | trip:gen=G3,t=1 | "
          "setpoint:block=vpi,v_ref=1.03,t=1")


#: Number and integer literals of an event spec (ASCII digits, no digit separators).
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_INTEGER = re.compile(r"[+-]?\d+", re.ASCII)


def read_number(text: str) -> float:
    """A decimal number literal (ASCII digits, sign, point, exponent; surrounding spaces
    ignored), or ``nan``/``inf``, as float.

    Stricter than :func:`float`, which also reads ``1_0`` as 10 and non-ASCII digits.

    Raises
    ------
    ValueError
        If ``text`` is not such a literal.
    """
    raw = text.strip()
    if raw.lower().lstrip("+-") in ("nan", "inf", "infinity") or _NUMBER.fullmatch(raw):
        return float(raw)
    raise ValueError(f"{text!r} is not a number")


def parse_event(spec: str) -> list:
    """Events from a command-line spec ``kind:key=value,key=value,...``.

    ==========  ===============================================  ==========================
    kind        keys (``t`` is always required, in s)             event
    ==========  ===============================================  ==========================
    load        ``bus``, ``scale`` and/or ``dp``, ``dq`` (pu)     :class:`LoadChange`
    fault       ``bus``, ``r``, ``x`` (pu, >= 0), ``clear`` (s)    :class:`Fault`
    trip        ``branch=A-B`` or ``gen=NAME`` (``IBR``: the IBR)  :class:`BranchTrip`,
                                                                   :class:`GeneratorTrip`
    setpoint    ``block=NAME`` and ``PARAM=value`` pairs           :class:`SetpointChange`
    ==========  ===============================================  ==========================

    Examples: ``load:bus=5,scale=1.2,t=1``, ``load:bus=5,dp=0.504,t=1``,
    ``fault:bus=7,r=0.03,x=0.3,t=1,clear=1.2``, ``trip:branch=5-7,t=1``,
    ``trip:gen=G3,t=1``, ``setpoint:block=vpi,v_ref=1.03,t=1`` (the parameter ``v_ref`` of
    the closed loop's block ``vpi`` set to 1.03 at 1 s; any block with parameters, any of its
    parameters, validated by the block when the event is applied, for the rest of the run).

    Spaces around ``:``, ``=`` and ``,`` are ignored.  Bus numbers are integers; numbers are
    finite.  Every key may appear once.

    Raises
    ------
    ValueError
        Naming the key, its value and what is accepted: a malformed spec, an unknown kind or
        key (the kind's keys are listed), a repeated key, a missing ``t`` or bus, a value
        that is not a number (an integer for a bus), or a value the event refuses.
    """
    if not isinstance(spec, str):
        raise TypeError(f"parse_event: spec = {spec!r} has type {type(spec).__name__}; "
                        f"expected a str of the form {_FORMS}")
    kind, sep, rest = (part.strip() for part in spec.partition(":"))
    if not sep or kind not in EVENT_KEYS:
        raise ValueError(f"parse_event: unknown event kind {kind!r} in {spec!r}; kinds: "
                         f"{', '.join(EVENT_KEYS)} ({_FORMS})")
    kv: dict[str, str] = {}
    for item in rest.split(","):
        if not item.strip():
            continue
        key, eq, raw = (part.strip() for part in item.partition("="))
        if not eq or not key:
            raise ValueError(f"parse_event: cannot read {item.strip()!r} in {spec!r}; expected "
                             "key=value")
        if key in kv:
            raise ValueError(f"parse_event: key {key!r} given twice in {spec!r}")
        kv[key] = raw
    accepted = EVENT_KEYS[kind]
    if kind != "setpoint":
        unknown = [k for k in kv if k not in accepted]
        if unknown:
            raise ValueError(f"parse_event: unknown key(s) {unknown} in {spec!r}; accepted "
                             f"keys of {kind!r}: {list(accepted)}")

    def num(key: str, required: bool = False) -> float | None:
        if key not in kv:
            if required:
                raise ValueError(f"parse_event: {spec!r} needs {key}=")
            return None
        raw = kv.pop(key)
        if raw.lower().lstrip("+-") in ("nan", "inf", "infinity"):
            raise ValueError(f"parse_event: {key}={raw!r} in {spec!r}; accepted: a finite "
                             "number")
        if not _NUMBER.fullmatch(raw):
            raise ValueError(f"parse_event: {key}={raw!r} in {spec!r} is not a number")
        v = float(raw)
        if not math.isfinite(v):
            raise ValueError(f"parse_event: {key}={raw!r} in {spec!r}; accepted: a finite "
                             "number")
        return v

    def bus_number(key: str, raw: str | None = None) -> int:
        if raw is None:
            if key not in kv:
                raise ValueError(f"parse_event: {spec!r} needs {key}=")
            raw = kv.pop(key)
        if not _INTEGER.fullmatch(raw):
            raise ValueError(f"parse_event: {key}={raw!r} in {spec!r} is not a bus number "
                             "(an integer >= 1)")
        b = int(raw)
        if b < 1:
            raise ValueError(f"parse_event: {key}={raw!r} in {spec!r}; accepted: a bus "
                             "number >= 1")
        return b

    t = num("t", required=True)
    if kind == "load":
        ev = LoadChange(t, bus_number("bus"), scale=num("scale"), dp=num("dp"), dq=num("dq"))
    elif kind == "fault":
        bus = bus_number("bus")
        r, x = num("r"), num("x")
        ev = Fault(t, bus, 0.0 if r is None else r, 0.0 if x is None else x, num("clear"))
    elif kind == "trip":
        if ("branch" in kv) == ("gen" in kv):
            raise ValueError(f"parse_event: {spec!r} needs exactly one of branch=A-B, gen=NAME")
        if "branch" in kv:
            raw = kv.pop("branch")
            a, dash, b = (part.strip() for part in raw.partition("-"))
            if not dash:
                raise ValueError(f"parse_event: branch={raw!r} in {spec!r}; accepted: "
                                 "branch=A-B with two bus numbers")
            ev = BranchTrip(t, bus_number("branch", a), bus_number("branch", b))
        else:
            name = kv.pop("gen")
            if not name:
                raise ValueError(f"parse_event: gen={name!r} in {spec!r}; accepted: a "
                                 "generator name (gen=G3, gen=IBR)")
            ev = GeneratorTrip(t, name)
    else:
        if not kv.get("block"):
            raise ValueError(f"parse_event: {spec!r} needs block=NAME and PARAM=value pairs")
        block = kv.pop("block")
        ev = SetpointChange(t, block, tuple((k, num(k)) for k in list(kv)))
    return [ev]


def check_events_against_case(events: Sequence[Any], case: Any,
                              devices: Sequence[str] | None = None) -> None:
    """Check network events against a case before any model is built.

    Every bus an event names must be a bus of ``case``; a ``scale`` load change must be at a
    bus with a load; a tripped branch must exist and its opening must leave the network
    connected; a tripped generator must be one of ``devices`` (default: the case's generator
    names), tripped once, and one synchronous machine (a device other than ``"IBR"``) must
    stay in service.

    Raises
    ------
    ValueError
        Naming the event, the offending value and the accepted values.
    """
    import dataclasses

    buses = set(case.bus_numbers)
    loads = {ld.bus for ld in case.loads}
    names = list(devices) if devices is not None else [g.name for g in case.generators]
    out: set[int] = set()
    tripped: set[str] = set()
    machines = [n for n in names if n != "IBR"]
    for ev in sorted(events, key=lambda e: e.t):
        what = ev.describe() if hasattr(ev, "describe") else repr(ev)
        for attr in ("bus", "from_bus", "to_bus"):
            b = getattr(ev, attr, None)
            if b is not None and b not in buses:
                raise ValueError(f"event {what!r}: {attr} = {b!r} is not a bus of case "
                                 f"{case.name!r}; accepted: {sorted(buses)}")
        if isinstance(ev, LoadChange) and ev.scale is not None and ev.bus not in loads:
            raise ValueError(f"event {what!r}: bus {ev.bus} has no load to scale; accepted: "
                             f"buses {sorted(loads)} (or dp=/dq= to add a load)")
        if isinstance(ev, BranchTrip):
            pair = {ev.from_bus, ev.to_bus}
            hits = [j for j, br in enumerate(case.branches)
                    if {br.from_bus, br.to_bus} == pair and j not in out]
            if not hits:
                have = sorted(f"{br.from_bus}-{br.to_bus}" for br in case.branches)
                raise ValueError(f"event {what!r}: branch = {ev.from_bus}-{ev.to_bus} is not "
                                 f"an in-service branch of case {case.name!r}; accepted: {have}")
            out.add(hits[0])
            kept = [br for j, br in enumerate(case.branches) if j not in out]
            try:
                dataclasses.replace(case, branches=kept)
            except ValueError as err:
                raise ValueError(f"event {what!r}: opening branch {ev.from_bus}-{ev.to_bus} "
                                 f"splits the network ({err})") from None
        if isinstance(ev, GeneratorTrip):
            if ev.name not in names:
                raise ValueError(f"event {what!r}: gen = {ev.name!r} is not a generator of "
                                 f"case {case.name!r}; accepted: {names}")
            if ev.name in tripped:
                raise ValueError(f"event {what!r}: gen = {ev.name!r} is already tripped")
            tripped.add(ev.name)
            if machines and set(machines) <= tripped:
                raise ValueError(f"event {what!r}: gen = {ev.name!r} is the last synchronous "
                                 f"machine in service; accepted: one of "
                                 f"{sorted(set(names) - tripped)}")
