"""What the case-file readers share: the result record and the error format.

Every reader (:func:`~etadesign.network.io_psse.read_raw`,
:func:`~etadesign.network.io_matpower.read_matpower`) returns a :class:`CaseFile`: the validated
:class:`~etadesign.network.case.Case` plus what the file stores beside the network (its own
power-flow solution, the machine identifiers). A malformed file raises :class:`ValueError` with
the file, the line and the field::

    case39.m, line 84: bus row 2, field 'Vm' = 'x1.04'; accepted: a real number

Generator names are ``G<bus>``, or ``G<bus>_<id>`` at a bus with several in-service units
(``<id>`` the PSS/E machine identifier, or the unit's position at its bus in a MATPOWER file).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType

from .case import Case

__all__ = ["CaseFile", "FileFieldError", "file_error", "generator_names", "parse_real"]


class FileFieldError(ValueError):
    """A malformed case or dynamic-data file (a :class:`ValueError` naming file, line and field).

    Attributes
    ----------
    path : str
        The file.
    line : int
        1-based line number of the offending record (0 when the whole file is concerned).
    field : str
        The field (or record) that is wrong.
    """

    def __init__(self, message: str, path: str, line: int, field: str) -> None:
        super().__init__(message)
        self.path = path
        self.line = line
        self.field = field


def file_error(path: str | Path, line: int, field: str, value: object, accepted: str,
               where: str = "") -> FileFieldError:
    """Build the error for ``field`` = ``value`` at ``path``:``line`` (``where``: the record)."""
    name = Path(path).name
    at = f", line {line}" if line else ""
    rec = f"{where}, " if where else ""
    return FileFieldError(f"{name}{at}: {rec}field '{field}' = {value!r}; accepted: {accepted}",
                          str(path), line, field)


def parse_real(text: str, path: str | Path, line: int, field: str, where: str = "",
               *, allow_inf: bool = False) -> float:
    """Read a real number (Fortran ``D`` exponents accepted); refuse NaN and, unless
    ``allow_inf``, infinities."""
    t = text.strip().replace("D", "E").replace("d", "e")
    try:
        x = float(t)
    except ValueError:
        raise file_error(path, line, field, text, "a real number", where) from None
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise file_error(path, line, field, text, "a finite real number", where)
    return x


def generator_names(units: list[tuple[int, str]]) -> list[str]:
    """``G<bus>`` for a bus's only unit, ``G<bus>_<id>`` where a bus has several."""
    count: dict[int, int] = {}
    for bus, _ in units:
        count[bus] = count.get(bus, 0) + 1
    return [f"G{bus}" if count[bus] == 1 else f"G{bus}_{uid}" for bus, uid in units]


@dataclass(frozen=True)
class CaseFile:
    """A case read from a file.

    Attributes
    ----------
    case : Case
        The validated network. Bus ``v_set``/``angle_set_deg`` start the power flow from the
        file's stored solution (the regulated magnitude at slack and PV buses).
    path : str
        The file read.
    format : str
        ``'psse-raw-32'``, ``'psse-raw-33'`` or ``'matpower-2'``.
    stored_vm, stored_va_deg : Mapping[int, float]
        The bus voltage magnitudes (pu) and angles (deg) stored in the file, by bus number.
    units : Mapping[str, tuple[int, str]]
        Generator name -> (bus, machine id as in the file).
    mbase_mva : Mapping[str, float]
        Generator name -> machine base in MVA (RAW ``MBASE``, MATPOWER ``mBase``): the base of
        the machine's dynamic parameters in a ``.dyr`` file (0 when the file gives none).
    notes : tuple of str
        What the reader left out or converted, one sentence each (out-of-service items, buses
        of type 4, PV buses without a unit made PQ, constant-admittance loads made shunts).
    """

    case: Case
    path: str
    format: str
    stored_vm: Mapping[int, float]
    stored_va_deg: Mapping[int, float]
    units: Mapping[str, tuple[int, str]]
    notes: tuple[str, ...] = ()
    mbase_mva: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("stored_vm", "stored_va_deg", "units", "mbase_mva"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))

    def flat_start(self) -> Case:
        """The same case started flat: |V| = 1 pu at PQ buses and every angle 0 (the slack's
        stored angle kept as the reference)."""
        slack = self.case.slack_bus.number
        buses = [b if b.number == slack else
                 replace(b, v_set=b.v_set if b.kind != "pq" else 1.0, angle_set_deg=0.0)
                 for b in self.case.buses]
        return replace(self.case, buses=buses)

    def generator_name(self, bus: int, uid: str) -> str:
        """The generator name of machine ``uid`` at ``bus`` (``KeyError`` if absent)."""
        key = (int(bus), str(uid).strip())
        for name, u in self.units.items():
            if u == key:
                return name
        raise KeyError(key)
