"""Typed, validated power-system case data.

A :class:`Case` is a set of buses, branches, constant-power loads, generators and fixed bus
shunts, all in per unit on the case's MVA base (``base_mva``, 100 MVA by default). Every item
checks its own fields when it is constructed, and :meth:`Case.validate` (run by
``Case.__post_init__``) checks the references between items and the topology. Bad data
raises :class:`ValueError` with a message that names the item, the field, its value and the
accepted range, e.g.::

    Branch 'L4-5' (4->5): field 'tap' = -1.0; accepted: tap > 0

Conventions
-----------
* Per unit on ``base_mva`` for powers and on the bus base voltage for impedances.
* Branch charging is given as ``b_half`` = B/2, the susceptance of *each* shunt arm of the
  π model (the total line charging is ``2 * b_half``). This is how Anderson & Fouad and Sauer &
  Pai tabulate the WSCC 9-bus system.
* Off-nominal taps sit on the from side: the from-bus voltage is ``tap * exp(j phase)`` times
  the voltage of the branch's internal from node (MATPOWER's π model).
* Loads are constant power at the power-flow stage; a dynamic model may convert them to
  constant impedance with the solved voltages.
* Generator and load powers are positive when produced / consumed, respectively.
* A fixed shunt is an admittance ``g + j b`` from its bus to ground (``b > 0`` capacitive): it
  consumes :math:`S = (g - j b)|V|^2` and enters the diagonal of the bus admittance matrix.

Items are frozen dataclasses; use :func:`dataclasses.replace` to derive a modified copy, which
is validated again.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

__all__ = ["BUS_KINDS", "Branch", "Bus", "BusKind", "Case", "Generator", "Load", "Shunt"]

BusKind = Literal["slack", "pv", "pq"]
BUS_KINDS: tuple[str, ...] = ("slack", "pv", "pq")

#: Tolerance on the agreement of a generator's voltage set point with its bus's ``v_set``.
_V_SET_AGREEMENT = 1e-9


def _fail(item: str, name: str, value: object, accepted: str) -> None:
    raise ValueError(f"{item}: field '{name}' = {value!r}; accepted: {accepted}")


def _check_int(item: str, name: str, value: object, *, minimum: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        _fail(item, name, value, f"an integer >= {minimum}")
    if value < minimum:  # type: ignore[operator]
        _fail(item, name, value, f"an integer >= {minimum}")


def _check_real(
    item: str,
    name: str,
    value: object,
    *,
    accepted: str = "a finite real number",
    allow_inf: bool = False,
) -> float:
    """Check that ``value`` is a real number (finite unless ``allow_inf``) and return it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail(item, name, value, accepted)
    x = float(value)  # type: ignore[arg-type]
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        _fail(item, name, value, accepted)
    return x


def _check_positive(item: str, name: str, value: object) -> None:
    x = _check_real(item, name, value, accepted=f"a finite {name} > 0")
    if not x > 0.0:
        _fail(item, name, value, f"a finite {name} > 0")


def _check_str(item: str, name: str, value: object) -> None:
    if not isinstance(value, str):
        _fail(item, name, value, "a string")


@dataclass(frozen=True)
class Bus:
    """A network bus.

    Parameters
    ----------
    number : int
        Bus number (a positive integer, unique in the case).
    kind : {'slack', 'pv', 'pq'}
        ``'slack'``: |V| and angle held (``v_set``, ``angle_set_deg``), P and Q free;
        ``'pv'``: P and |V| held by a generator; ``'pq'``: P and Q held (loads only).
    v_set : float, default 1.0
        Voltage magnitude in pu. At slack and PV buses it is the regulated set point and must
        agree with the generator's ``v_set``; at PQ buses it is the initial guess.
    angle_set_deg : float, default 0.0
        Voltage angle in degrees: the reference angle at the slack bus, the initial guess
        elsewhere.
    base_kv : float, default 1.0
        Base voltage (line-to-line kV), > 0. Informative at the power-flow stage: impedances are
        already in pu.
    name : str, default ''
        Free-text label.
    """

    number: int
    kind: BusKind
    v_set: float = 1.0
    angle_set_deg: float = 0.0
    base_kv: float = 1.0
    name: str = ""

    def __post_init__(self) -> None:
        self.validate()

    @property
    def label(self) -> str:
        """Short description used in error messages."""
        return f"Bus {self.number!r}" + (f" ({self.name!r})" if self.name else "")

    def validate(self) -> None:
        """Check the bus's own fields; raise :class:`ValueError` on bad data."""
        _check_int(f"Bus {self.number!r}", "number", self.number)
        item = self.label
        if self.kind not in BUS_KINDS:
            _fail(item, "kind", self.kind, "one of 'slack', 'pv', 'pq'")
        _check_positive(item, "v_set", self.v_set)
        _check_real(item, "angle_set_deg", self.angle_set_deg)
        _check_positive(item, "base_kv", self.base_kv)
        _check_str(item, "name", self.name)


@dataclass(frozen=True)
class Branch:
    """A line or transformer, as a π model with an optional ideal transformer on the from side.

    ::

        from ──[ tap·e^{jφ} : 1 ]──┬──[ r + jx ]──┬── to
                                 j·b_half       j·b_half
                                   │              │
                                  ───            ───

    Parameters
    ----------
    from_bus, to_bus : int
        Bus numbers of the two ends (different).
    r, x : float
        Series resistance and reactance in pu; ``|r + jx|`` must be > 0.
    b_half : float, default 0.0
        Charging susceptance of each shunt arm in pu, i.e. half the total line charging B.
    tap : float, default 1.0
        Off-nominal turns ratio on the from side, > 0 (1.0 for a line).
    phase_deg : float, default 0.0
        Phase shift of the from-side ideal transformer in degrees.
    name : str, default ''
        Free-text label.
    """

    from_bus: int
    to_bus: int
    r: float
    x: float
    b_half: float = 0.0
    tap: float = 1.0
    phase_deg: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        self.validate()

    @property
    def label(self) -> str:
        """Short description used in error messages."""
        name = f" {self.name!r}" if self.name else ""
        return f"Branch{name} ({self.from_bus!r}->{self.to_bus!r})"

    def validate(self) -> None:
        """Check the branch's own fields; raise :class:`ValueError` on bad data."""
        item = self.label
        _check_int(item, "from_bus", self.from_bus)
        _check_int(item, "to_bus", self.to_bus)
        if self.from_bus == self.to_bus:
            _fail(item, "to_bus", self.to_bus, f"a bus other than from_bus = {self.from_bus}")
        r = _check_real(item, "r", self.r)
        x = _check_real(item, "x", self.x)
        if abs(complex(r, x)) == 0.0:
            raise ValueError(
                f"{item}: fields 'r' = {self.r!r}, 'x' = {self.x!r} give a zero series "
                "impedance; accepted: |r + jx| > 0 (merge the two buses instead)"
            )
        _check_real(item, "b_half", self.b_half)
        _check_positive(item, "tap", self.tap)
        _check_real(item, "phase_deg", self.phase_deg)
        _check_str(item, "name", self.name)


class _AtBus:
    """Label and checks shared by the items that sit at one bus with two real values
    (:class:`Load`, :class:`Shunt`): ``bus``, the reals named by ``_REALS``, ``name``."""

    _KIND = ""
    _REALS: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.validate()

    @property
    def label(self) -> str:
        """Short description used in error messages."""
        name = f" {self.name!r}" if self.name else ""  # type: ignore[attr-defined]
        return f"{self._KIND}{name} at bus {self.bus!r}"  # type: ignore[attr-defined]

    def validate(self) -> None:
        """Check the item's own fields; raise :class:`ValueError` on bad data."""
        item = self.label
        _check_int(item, "bus", self.bus)  # type: ignore[attr-defined]
        for f in self._REALS:
            _check_real(item, f, getattr(self, f))
        _check_str(item, "name", self.name)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class Load(_AtBus):
    """A constant-power load, ``S = p + j q`` pu consumed at ``bus``.

    Parameters
    ----------
    bus : int
        Bus number.
    p, q : float
        Active and reactive power consumed, pu on the case base (finite, any sign).
    name : str, default ''
        Free-text label.
    """

    bus: int
    p: float
    q: float
    name: str = ""

    _KIND = "Load"
    _REALS = ("p", "q")


@dataclass(frozen=True)
class Generator:
    """A generating unit (synchronous machine or IBR) at a slack or PV bus.

    Parameters
    ----------
    bus : int
        Bus number; the bus must be of kind ``'slack'`` or ``'pv'``.
    name : str
        Unique, non-empty name (results are keyed by it).
    p : float
        Scheduled active power in pu. Ignored at the slack bus, whose P is a power-flow result.
    v_set : float
        Regulated voltage magnitude in pu (> 0); must agree with the bus's ``v_set``.
    q_min, q_max : float, default -inf, +inf
        Reactive-power limits in pu (``q_min <= q_max``; ±inf means unlimited). Used only when
        the power flow enforces Q limits.
    """

    bus: int
    name: str
    p: float
    v_set: float
    q_min: float = -math.inf
    q_max: float = math.inf

    def __post_init__(self) -> None:
        self.validate()

    @property
    def label(self) -> str:
        """Short description used in error messages."""
        return f"Generator {self.name!r} at bus {self.bus!r}"

    def validate(self) -> None:
        """Check the generator's own fields; raise :class:`ValueError` on bad data."""
        item = self.label
        _check_int(item, "bus", self.bus)
        if not isinstance(self.name, str) or not self.name:
            _fail(item, "name", self.name, "a non-empty string")
        _check_real(item, "p", self.p)
        _check_positive(item, "v_set", self.v_set)
        q_min = _check_real(item, "q_min", self.q_min, accepted="a real number or -inf",
                            allow_inf=True)
        q_max = _check_real(item, "q_max", self.q_max, accepted="a real number or +inf",
                            allow_inf=True)
        if q_min == math.inf:
            _fail(item, "q_min", self.q_min, "a real number or -inf")
        if q_max == -math.inf:
            _fail(item, "q_max", self.q_max, "a real number or +inf")
        if q_min > q_max:
            _fail(item, "q_max", self.q_max, f"q_max >= q_min = {self.q_min!r}")


@dataclass(frozen=True)
class Shunt(_AtBus):
    """A fixed shunt admittance ``y = g + j b`` pu from ``bus`` to ground.

    The current into the shunt is :math:`i = y v`, so it consumes :math:`S = (g - j b)|v|^2`:
    ``g`` > 0 absorbs active power, ``b`` > 0 is a capacitor (reactive injection).

    Parameters
    ----------
    bus : int
        Bus number.
    g, b : float
        Conductance and susceptance in pu on the case base (finite, any sign).
    name : str, default ''
        Free-text label.
    """

    bus: int
    g: float
    b: float
    name: str = ""

    _KIND = "Shunt"
    _REALS = ("g", "b")


def _as_tuple(items: Iterable[object], cls: type, what: str) -> tuple:
    out = tuple(items)
    for i, it in enumerate(out):
        if not isinstance(it, cls):
            raise ValueError(
                f"Case: field '{what}' item {i} = {it!r}; accepted: a {cls.__name__} instance"
            )
    return out


@dataclass(frozen=True)
class Case:
    """A validated power-system case.

    Parameters
    ----------
    name : str
        Case name.
    buses, branches, loads, generators : iterable
        The items (stored as tuples). Several loads may share a bus; each slack or PV bus has
        at least one generator (several at one bus share its ``v_set``).
    base_mva : float, default 100.0
        Power base in MVA (> 0).
    f_hz : float, default 60.0
        Nominal frequency in Hz (> 0).
    shunts : iterable of Shunt, default ()
        Fixed bus shunts (several may share a bus; they add).

    Raises
    ------
    ValueError
        On any inconsistency, see :meth:`validate`.
    """

    name: str
    buses: tuple[Bus, ...]
    branches: tuple[Branch, ...]
    loads: tuple[Load, ...] = ()
    generators: tuple[Generator, ...] = ()
    base_mva: float = 100.0
    f_hz: float = 60.0
    shunts: tuple[Shunt, ...] = ()
    _index: dict[int, int] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "buses", _as_tuple(self.buses, Bus, "buses"))
        object.__setattr__(self, "branches", _as_tuple(self.branches, Branch, "branches"))
        object.__setattr__(self, "loads", _as_tuple(self.loads, Load, "loads"))
        object.__setattr__(self, "generators", _as_tuple(self.generators, Generator, "generators"))
        object.__setattr__(self, "shunts", _as_tuple(self.shunts, Shunt, "shunts"))
        self.validate()

    # -- accessors ---------------------------------------------------------------------------
    @property
    def bus_numbers(self) -> tuple[int, ...]:
        """Bus numbers in storage order (the row order of the admittance matrix)."""
        return tuple(b.number for b in self.buses)

    @property
    def bus_index(self) -> dict[int, int]:
        """Map bus number -> row index (a fresh dict)."""
        return dict(self._index)

    def bus(self, number: int) -> Bus:
        """Return the bus with the given number (``KeyError`` if absent)."""
        return self.buses[self._index[number]]

    def generator(self, name: str) -> Generator:
        """Return the generator with the given name (``KeyError`` if absent)."""
        for g in self.generators:
            if g.name == name:
                return g
        raise KeyError(name)

    @property
    def slack_bus(self) -> Bus:
        """The (single) slack bus."""
        return next(b for b in self.buses if b.kind == "slack")

    # -- validation --------------------------------------------------------------------------
    def validate(self) -> None:
        """Check the whole case; raise :class:`ValueError` naming the offending item and field.

        Checks, beyond each item's own fields: at least one bus; unique bus numbers; exactly one
        slack bus; branches, loads, shunts and generators refer to existing buses; each slack / PV
        bus has at least one generator and no generator sits on a PQ bus; a generator's ``v_set``
        agrees with its bus's; unique generator names; ``base_mva`` and ``f_hz`` finite and
        positive; the branch graph is connected (no islanded bus, no several islands).
        """
        _check_str("Case", "name", self.name)
        item = f"Case {self.name!r}"
        _check_positive(item, "base_mva", self.base_mva)
        _check_positive(item, "f_hz", self.f_hz)
        for it in (*self.buses, *self.branches, *self.loads, *self.generators, *self.shunts):
            it.validate()
        if not self.buses:
            _fail(item, "buses", self.buses, "at least one bus")

        index: dict[int, int] = {}
        for i, b in enumerate(self.buses):
            if b.number in index:
                _fail(f"{b.label} (position {i})", "number", b.number,
                      "a bus number not used by another bus")
            index[b.number] = i
        object.__setattr__(self, "_index", index)

        slacks = [b.number for b in self.buses if b.kind == "slack"]
        if len(slacks) != 1:
            raise ValueError(
                f"{item}: field 'kind' is 'slack' at {len(slacks)} buses {slacks}; "
                "accepted: exactly one slack bus"
            )

        def known(label: str, name: str, number: int) -> None:
            if number not in index:
                _fail(label, name, number, f"an existing bus number {sorted(index)}")

        for br in self.branches:
            known(br.label, "from_bus", br.from_bus)
            known(br.label, "to_bus", br.to_bus)
        for ld in self.loads:
            known(ld.label, "bus", ld.bus)
        for sh in self.shunts:
            known(sh.label, "bus", sh.bus)

        names: set[str] = set()
        gen_at: dict[int, Generator] = {}
        for g in self.generators:
            known(g.label, "bus", g.bus)
            if g.name in names:
                _fail(g.label, "name", g.name, "a name not used by another generator")
            names.add(g.name)
            bus = self.buses[index[g.bus]]
            if bus.kind == "pq":
                _fail(g.label, "bus", g.bus, "a bus of kind 'slack' or 'pv' (this one is 'pq')")
            # several units may share a bus (they hold the same voltage, see v_set below)
            gen_at.setdefault(g.bus, g)
            if abs(g.v_set - bus.v_set) > _V_SET_AGREEMENT:
                _fail(g.label, "v_set", g.v_set, f"the v_set of {bus.label}, {bus.v_set!r}")
        for b in self.buses:
            if b.kind != "pq" and b.number not in gen_at:
                _fail(b.label, "kind", b.kind, "'pq' for a bus without a generator")

        self._check_connected(index)

    def _check_connected(self, index: dict[int, int]) -> None:
        n = len(self.buses)
        if n == 1:
            return
        f = np.array([index[br.from_bus] for br in self.branches], dtype=np.int64)
        t = np.array([index[br.to_bus] for br in self.branches], dtype=np.int64)
        graph = sp.coo_matrix((np.ones(f.size), (f, t)), shape=(n, n)).tocsr()
        n_islands, labels = connected_components(graph, directed=False)
        if n_islands == 1:
            return
        islands = [
            [self.buses[i].number for i in np.flatnonzero(labels == k)] for k in range(n_islands)
        ]
        lone = [isl[0] for isl in islands if len(isl) == 1]
        if lone:
            bus = self.buses[index[lone[0]]]
            raise ValueError(
                f"{bus.label}: field 'number' = {bus.number!r} is islanded (no branch connects "
                f"it; isolated buses {lone}); accepted: every bus connected to the network"
            )
        raise ValueError(
            f"Case {self.name!r}: field 'branches' leaves {n_islands} islands {islands}; "
            "accepted: one connected network"
        )
