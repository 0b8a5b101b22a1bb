r"""Read a Power System Toolbox (PST) data file (``.m``) into a :class:`Case` and its dynamic data.

PST data files (J. Chow, G. Rogers; Sandia's PSTess) are MATLAB scripts that assign numeric
matrices.  Nothing here is evaluated: the file is read as text and only these statements are
accepted,

* a matrix literal ``name = [ ... ];`` -- rows ended by ``;`` or a line break, entries by
  blanks or commas, ``%`` comments, ``...`` continuing a row on the next line, ``[]`` empty;
  a later assignment to the same name replaces the earlier one (kept in
  :attr:`PstMatrices.superseded`);
* a column scaling ``name(:,a:b) = name(:,a:b)/k;`` (``k`` a finite non-zero number; columns
  1-based and inclusive), applied to the matrix as assigned so far, as PST's ``bus(:,4:7) =
  bus(:,4:7)/100;`` turns MW into pu.

Anything else (an expression, a function call, a string, a ``function`` line) raises
:class:`ValueError` naming the file, the line and the reason.

Conversion to :class:`Case` (:func:`read_pst`), PST's ``loadflow`` conventions:

=============================  ==================================================================
PST                            :class:`Case`
=============================  ==================================================================
``bus`` type 1 / 2 / 3         ``'slack'`` / ``'pv'`` / ``'pq'``
``bus`` V, angle (cols 2, 3)   power-flow start, :attr:`CaseFile.stored_vm` / ``stored_va_deg``
p_gen, q_gen (cols 4, 5)       at slack/PV buses the generators' output (``p``; Q is a result);
                               at a PQ bus a fixed injection, netted into the bus's load (note)
p_load, q_load (cols 6, 7)     :class:`Load`
G, B shunt (cols 8, 9)         :class:`Shunt` (pu at 1 pu voltage, B > 0 capacitive)
q_gen_max/min (cols 11, 12)    generator Q limits (× the unit's reactive fraction)
``line`` R, X, B               :class:`Branch` ``r``, ``x``, ``b_half = B/2``
tap (col 6; 0 = 1), phase      ``tap`` on the from side, ``phase_deg`` (PST's ``y_sparse``)
``mac_con`` rows               one :class:`Generator` per machine at its bus (col 2): ``p`` =
                               bus p_gen × active fraction (col 22), Q shared by the reactive
                               fractions (col 23; limits scaled by them); fractions of 0 and 0
                               read as 1 and 1 (PST's ``mac_indx``)
=============================  ==================================================================

Generators are named ``G<bus>``, or ``G<bus>_<k>`` (``k`` the PST machine number) where a bus
has several machines.  A swing/PV bus without a machine in ``mac_con`` (all of them in a
power-flow file) gets one unit ``G<bus>`` with id :data:`NO_MACHINE` (``'0'``): it holds the
bus voltage in the power flow, and the plant builder turns its output into a negative load, as
PST's ``red_ybus`` does.  Machine bases (col 3) are :attr:`CaseFile.mbase_mva`.

Dynamic data (:func:`read_pst_dynamic`): each ``mac_con`` row is a machine record, of PST's model
by its reactances (``mac_indx``): :math:`x_d = 0` the classical model (``mac_em``), :math:`x''_d =
0` the transient-reactance (two-axis) model (``mac_tra``), otherwise the subtransient model
(``mac_sub``, not supported).  ``exc_con`` rows of type 1 are IEEE DC1 exciters (``exc_dc12``);
``tg_con`` rows are PST's turbine governor ``tg``.  Columns are named after PST's headers
(:data:`MAC_COLUMNS`, :data:`EXC_COLUMNS`, :data:`TG_COLUMNS`); values on the machine base.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import numpy as np

from .case import Branch, Bus, Case, Generator, Load, Shunt
from .io_common import CaseFile, FileFieldError, file_error, generator_names

__all__ = ["BUS_COLUMNS", "EXC_COLUMNS", "LINE_COLUMNS", "MAC_COLUMNS", "NO_MACHINE",
           "PST_MATRICES",
           "TG_COLUMNS", "PstDynamicData", "PstMatrices", "PstRecord", "read_pst",
           "read_pst_dynamic", "read_pst_matrices"]

#: Column names of PST's ``bus`` matrix (1-based column k is entry k-1).
BUS_COLUMNS = ("number", "v", "angle_deg", "p_gen", "q_gen", "p_load", "q_load", "g_shunt",
               "b_shunt", "type", "q_gen_max", "q_gen_min", "base_kv", "v_max", "v_min")
#: Column names of PST's ``line`` matrix.
LINE_COLUMNS = ("from_bus", "to_bus", "r", "x", "b", "tap", "phase_deg", "tap_max", "tap_min",
                "tap_step")
#: Column names of PST's ``mac_con`` matrix (machine base).
MAC_COLUMNS = ("number", "bus", "mbase", "x_l", "r_a", "x_d", "x_d_prime", "x_d_double_prime",
               "T_d0_prime", "T_d0_double_prime", "x_q", "x_q_prime", "x_q_double_prime",
               "T_q0_prime", "T_q0_double_prime", "H", "d_0", "d_1", "bus_number", "S_1_0",
               "S_1_2", "frac_p", "frac_q")
#: Column names of PST's ``exc_con`` matrix (DC1/DC2 layout).
EXC_COLUMNS = ("type", "machine", "T_R", "K_A", "T_A", "T_B", "T_C", "V_R_max", "V_R_min",
               "K_E", "T_E", "E_1", "S_E1", "E_2", "S_E2", "K_F", "T_F")
#: Column names of PST's ``tg_con`` matrix (``tg``, the file's header): speed reference, 1/R
#: and T_max on the machine base; ``T_c`` the servo lag, ``(1 + sT_3)/(1 + sT_s)`` and
#: ``(1 + sT_4)/(1 + sT_5)`` the two lead-lags (``tg.m``).
TG_COLUMNS = ("type", "machine", "w_ref", "inv_R", "T_max", "T_c", "T_s", "T_3", "T_4", "T_5")
#: Matrices :func:`read_pst_dynamic` interprets; ``sw_con`` (PST's simulation control) is read
#: and not used.  Any other non-empty matrix is an unsupported model.
PST_MATRICES = ("bus", "line", "mac_con", "exc_con", "tg_con", "sw_con")

#: Unit id of a swing/PV bus that has no machine in ``mac_con``.
NO_MACHINE = "0"

_NAME = r"[A-Za-z]\w*"
_ASSIGN = re.compile(rf"^\s*({_NAME})\s*=\s*\[(.*)$")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eEdD][-+]?\d+)?"
_SCALE = re.compile(rf"^\s*({_NAME})\s*\(\s*:\s*,\s*(\d+)\s*:\s*(\d+)\s*\)\s*=\s*({_NAME})\s*"
                    rf"\(\s*:\s*,\s*(\d+)\s*:\s*(\d+)\s*\)\s*/\s*({_NUMBER})\s*;?\s*$")
_TOKEN = re.compile(rf"^{_NUMBER}$")


@dataclass(frozen=True)
class PstMatrices:
    """The numeric matrices of a PST data file, as its statements leave them.

    Attributes
    ----------
    path : str
        The file.
    matrices : Mapping[str, numpy.ndarray]
        Name -> 2-D float array (0 x 0 for ``[]``), after the file's column scalings.
    rows : Mapping[str, tuple of int]
        Name -> the 1-based line on which each row starts.
    lines : Mapping[str, int]
        Name -> the line of its (last) assignment.
    superseded : Mapping[str, tuple of (numpy.ndarray, tuple of int, int)]
        Name -> every earlier assignment (matrix, row lines, line), oldest first, e.g. PST's
        ``tg_con`` data before ``tg_con = [];``.
    scalings : tuple of str
        The column scalings applied, as ``'line L: bus(:,4:7) / 100'``.
    """

    path: str
    matrices: Mapping[str, np.ndarray]
    rows: Mapping[str, tuple[int, ...]]
    lines: Mapping[str, int]
    superseded: Mapping[str, tuple[tuple[np.ndarray, tuple[int, ...], int], ...]] = \
        field(default_factory=dict)
    scalings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in ("matrices", "rows", "lines", "superseded"):
            object.__setattr__(self, name, MappingProxyType(dict(getattr(self, name))))


def _code(raw: str) -> tuple[str, bool]:
    """(code without the comment and continuation, whether the line continues)."""
    i = raw.find("%")
    text = raw if i < 0 else raw[:i]
    j = text.find("...")
    if j >= 0:
        return text[:j], True
    return text, False


def read_pst_matrices(path: str | Path) -> PstMatrices:
    """Read the matrices of a PST data file (module docstring: the two accepted statements).

    Raises
    ------
    ValueError
        A missing file, or a statement that is neither a matrix literal nor a column scaling, an
        entry that is not a number, rows of different lengths, an unclosed matrix, a scaling
        outside the matrix's columns or by zero; the message names the file, the line and why.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"read_pst_matrices: field 'path' = {str(path)!r}; accepted: an "
                         "existing PST data file")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as err:
        raise file_error(path, 0, "encoding", str(err), "a text file") from None
    mats: dict[str, np.ndarray] = {}
    rows_at: dict[str, tuple[int, ...]] = {}
    where: dict[str, int] = {}
    old: dict[str, list] = {}
    scalings: list[str] = []

    name: str | None = None
    start = 0
    rows: list[list[float]] = []
    row_lines: list[int] = []
    cur: list[float] = []
    cur_line = 0

    def refuse(no: int, text: str, reason: str) -> FileFieldError:
        return FileFieldError(f"{path.name}, line {no}: {reason}: {text.strip()!r} (a PST data "
                              "file is read, not evaluated: only 'name = [ ... ];' and "
                              "'name(:,a:b) = name(:,a:b)/k;' are accepted)", str(path), no,
                              "statement")

    def end_row() -> None:
        nonlocal cur
        if cur:
            rows.append(cur)
            row_lines.append(cur_line)
        cur = []

    def close(no: int) -> None:
        nonlocal name
        assert name is not None
        widths = {len(r) for r in rows}
        if len(widths) > 1:
            k = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
            raise FileFieldError(f"{path.name}, line {row_lines[k]}: {name} row {k + 1} has "
                                 f"{len(rows[k])} entries; accepted: {len(rows[0])} as in its "
                                 f"row 1 (line {row_lines[0]})", str(path), row_lines[k], name)
        arr = np.array(rows, dtype=float) if rows else np.zeros((0, 0))
        if name in mats:
            old.setdefault(name, []).append((mats[name], rows_at[name], where[name]))
        mats[name], rows_at[name], where[name] = arr, tuple(row_lines), start
        name = None

    for no, raw in enumerate(lines, start=1):
        text, cont = _code(raw)
        if name is None:
            if not text.strip():
                continue
            m = _ASSIGN.match(text)
            if m is None:
                s = _SCALE.match(text)
                if s is None:
                    raise refuse(no, raw, "not a matrix literal or a column scaling")
                tgt, a, b, src, a2, b2, k = s.groups()
                if (tgt, a, b) != (src, a2, b2):
                    raise refuse(no, raw, "a scaling must divide the same columns of the same "
                                 "matrix it assigns")
                if tgt not in mats:
                    raise refuse(no, raw, f"scaling of {tgt!r} before any assignment to it")
                lo, hi, kk = int(a), int(b), float(k.replace("d", "e").replace("D", "E"))
                arr = mats[tgt]
                if not (1 <= lo <= hi <= arr.shape[1]):
                    raise refuse(no, raw, f"columns {lo}:{hi} outside the {arr.shape[1]} "
                                 f"columns of {tgt!r}")
                if kk == 0 or not math.isfinite(kk):
                    raise refuse(no, raw, "a divisor that is zero or not finite")
                arr = arr.copy()
                arr[:, lo - 1:hi] /= kk
                mats[tgt] = arr
                scalings.append(f"line {no}: {tgt}(:,{lo}:{hi}) / {kk:g}")
                continue
            name, start = m.group(1), no
            rows, row_lines, cur = [], [], []
            text = m.group(2)
        end = text.find("]")
        body = text if end < 0 else text[:end]
        if "[" in body:
            raise refuse(no, raw, f"a nested bracket inside matrix {name!r}")
        parts = body.split(";")
        for i, part in enumerate(parts):
            for tok in (t for t in re.split(r"[\s,]+", part.strip()) if t):
                if not _TOKEN.match(tok):
                    raise refuse(no, raw, f"entry {tok!r} of matrix {name!r} is not a number")
                x = float(tok.replace("d", "e").replace("D", "E"))
                if not math.isfinite(x):
                    raise refuse(no, raw, f"entry {tok!r} of matrix {name!r} is not finite")
                if not cur:
                    cur_line = no
                cur.append(x)
            if i < len(parts) - 1:
                end_row()
        if end >= 0:
            rest = text[end + 1:].strip()
            if rest not in ("", ";"):
                raise refuse(no, raw, f"text after the closing bracket of {name!r}")
            end_row()
            close(no)
        elif not cont:
            end_row()
    if name is not None:
        raise FileFieldError(f"{path.name}, line {start}: matrix {name!r} is not closed by ']' "
                             "before the end of the file", str(path), start, name)
    return PstMatrices(str(path), mats, rows_at, where,
                       {k: tuple(v) for k, v in old.items()}, tuple(scalings))


def _columns(arr: np.ndarray, names: tuple[str, ...], minimum: int, what: str, path: Path,
             rows: tuple[int, ...]) -> Iterator[tuple[int, int, dict[str, float]]]:
    """(row index, line, named values) of each row; missing trailing columns read as 0."""
    if arr.size and arr.shape[1] < minimum:
        raise file_error(path, rows[0], names[arr.shape[1]], None,
                         f"at least {minimum} columns ({', '.join(names[:minimum])}); {what} has "
                         f"{arr.shape[1]}", what)
    for i in range(arr.shape[0]):
        vals = {n: float(arr[i, k]) if k < arr.shape[1] else 0.0 for k, n in enumerate(names)}
        yield i, rows[i], vals


def _int(path: Path, line: int, what: str, col: str, x: float) -> int:
    if x != int(x) or x < 1:
        raise file_error(path, line, col, x, "an integer >= 1", what)
    return int(x)


def _machines(path: Path, pm: PstMatrices) -> list[tuple[int, dict[str, float]]]:
    """(line, values) of each ``mac_con`` row, fractions defaulted as PST's ``mac_indx``."""
    if "mac_con" not in pm.matrices or pm.matrices["mac_con"].size == 0:
        return []
    out = []
    for _, line, v in _columns(pm.matrices["mac_con"], MAC_COLUMNS, 16, "mac_con", path,
                               pm.rows["mac_con"]):
        if pm.matrices["mac_con"].shape[1] < 22 or (v["frac_p"] == 0 and v["frac_q"] == 0):
            v["frac_p"], v["frac_q"] = 1.0, 1.0
        out.append((line, v))
    return out


def read_pst(path: str | Path) -> CaseFile:
    """Read the power-flow part of a PST data file (``bus``, ``line``, ``mac_con``).

    Parameters
    ----------
    path : str or Path
        The ``.m`` data file.

    Returns
    -------
    CaseFile
        Format ``'pst'``; the case named after the file, the stored solution (bus columns 2
        and 3), the machines as units (id: the PST machine number) with their bases.

    Raises
    ------
    ValueError
        A malformed file (:func:`read_pst_matrices`), a missing ``bus`` or ``line`` matrix, an
        unknown bus type, a machine at a PQ bus or at an unknown bus, active fractions at a
        bus that do not add to 1, or data the :class:`Case` refuses; the
        message names the file, the line and the field.
    """
    path = Path(path)
    pm = read_pst_matrices(path)
    for need in ("bus", "line"):
        if need not in pm.matrices or pm.matrices[need].size == 0:
            raise file_error(path, 0, need, None, f"a non-empty '{need} = [ ... ];' matrix")
    notes: list[str] = list(pm.scalings and [f"column scaling applied: {s}"
                                             for s in pm.scalings])
    info: dict[int, tuple[int, dict[str, float]]] = {}
    for _, line, v in _columns(pm.matrices["bus"], BUS_COLUMNS, 10, "bus", path,
                               pm.rows["bus"]):
        n = _int(path, line, f"bus row (line {line})", "number", v["number"])
        if n in info:
            raise file_error(path, line, "number", n, "a bus number not used by another row",
                             f"bus {n}")
        if v["type"] not in (1, 2, 3):
            raise file_error(path, line, "type", v["type"], "1 (swing), 2 (PV) or 3 (PQ)",
                             f"bus {n}")
        if not v["v"] > 0:
            raise file_error(path, line, "v", v["v"], "a magnitude > 0 pu", f"bus {n}")
        if pm.matrices["bus"].shape[1] < 12:
            v["q_gen_max"], v["q_gen_min"] = math.inf, -math.inf
        info[n] = (line, v)

    macs = _machines(path, pm)
    units: list[tuple[int, str]] = []
    mrows: list[tuple[int, dict[str, float]]] = []
    for line, v in macs:
        num = _int(path, line, "mac_con row", "number", v["number"])
        bus = _int(path, line, f"machine {num}", "bus", v["bus"])
        if bus not in info:
            raise file_error(path, line, "bus", bus, "a bus of the bus matrix", f"machine {num}")
        if info[bus][1]["type"] == 3:
            raise file_error(path, line, "bus", bus, f"a swing or PV bus (bus {bus} is of type "
                             "3, PQ)", f"machine {num}")
        if not v["mbase"] > 0:
            raise file_error(path, line, "mbase", v["mbase"], "a base > 0 MVA",
                             f"machine {num}")
        units.append((bus, str(num)))
        mrows.append((line, v))
    with_machine = {bus for bus, _ in units}
    bare = [n for n, (_, v) in info.items() if v["type"] in (1, 2) and n not in with_machine]
    for n in bare:
        units.append((n, NO_MACHINE))
        mrows.append((info[n][0], {"number": 0, "bus": n, "mbase": 0.0, "frac_p": 1.0,
                                   "frac_q": 1.0}))
    if bare and macs:
        notes.append(f"swing/PV bus(es) {bare} have no machine in mac_con: one unit each, id "
                     f"{NO_MACHINE!r} (PST holds their voltage in the load flow and turns their "
                     "output into a negative constant-impedance load in the simulation)")
    elif bare:
        notes.append("no mac_con matrix: one unit per swing/PV bus")
    names = generator_names(units)
    at_bus: dict[int, list[int]] = {}
    for k, (bus, _) in enumerate(units):
        at_bus.setdefault(bus, []).append(k)
    generators = []
    for k, ((bus, uid), (line, v)) in enumerate(zip(units, mrows, strict=True)):
        b = info[bus][1]
        share = sum(mrows[j][1]["frac_p"] for j in at_bus[bus])
        if len(at_bus[bus]) > 1 and abs(share - 1.0) > 1e-9:
            raise file_error(path, line, "frac_p", v["frac_p"], f"active fractions of the "
                             f"machines at bus {bus} adding to 1 (they add to {share:g})",
                             f"machine {uid}")
        fq = v["frac_q"]
        generators.append(Generator(bus, names[k], p=b["p_gen"] * v["frac_p"], v_set=b["v"],
                                    q_min=b["q_gen_min"] * fq if fq else -math.inf,
                                    q_max=b["q_gen_max"] * fq if fq else math.inf))
    buses, loads, shunts = [], [], []
    for n, (line, v) in info.items():
        kind = {1: "slack", 2: "pv", 3: "pq"}[int(v["type"])]
        buses.append(Bus(n, kind, v_set=v["v"], angle_set_deg=v["angle_deg"],
                         base_kv=v["base_kv"] if v["base_kv"] > 0 else 1.0))
        p, q = v["p_load"], v["q_load"]
        if kind == "pq" and (v["p_gen"] or v["q_gen"]):
            notes.append(f"bus {n} (line {line}) is PQ with a fixed injection {v['p_gen']:g} + "
                         f"j{v['q_gen']:g} pu: netted into its load")
            p, q = p - v["p_gen"], q - v["q_gen"]
        if p or q:
            loads.append(Load(n, p, q))
        if v["g_shunt"] or v["b_shunt"]:
            shunts.append(Shunt(n, v["g_shunt"], v["b_shunt"]))
    branches = []
    extra_tap = False
    for k, line, v in _columns(pm.matrices["line"], LINE_COLUMNS, 5, "line", path,
                               pm.rows["line"]):
        where = f"line row {k + 1}"
        f = _int(path, line, where, "from_bus", v["from_bus"])
        t = _int(path, line, where, "to_bus", v["to_bus"])
        for col, nb in (("from_bus", f), ("to_bus", t)):
            if nb not in info:
                raise file_error(path, line, col, nb, "a bus of the bus matrix", where)
        if v["tap"] < 0:
            raise file_error(path, line, "tap", v["tap"], "0 (a line) or a ratio > 0", where)
        if complex(v["r"], v["x"]) == 0:
            raise file_error(path, line, "x", v["x"], "|r + jx| > 0", where)
        extra_tap = extra_tap or any(v[c] for c in ("tap_max", "tap_min", "tap_step"))
        branches.append(Branch(f, t, r=v["r"], x=v["x"], b_half=v["b"] / 2.0,
                               tap=v["tap"] if v["tap"] != 0 else 1.0,
                               phase_deg=v["phase_deg"], name=f"{f}-{t}#{k + 1}"))
    if extra_tap:
        notes.append("line columns 8-10 (tap limits and step of PST's tap changers) not used: "
                     "taps held at column 6")
    try:
        case = Case(path.stem, buses, branches, loads, generators, shunts=shunts)
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from None
    return CaseFile(case=case, path=str(path), format="pst",
                    stored_vm={n: v["v"] for n, (_, v) in info.items()},
                    stored_va_deg={n: v["angle_deg"] for n, (_, v) in info.items()},
                    units=dict(zip(names, units, strict=True)), notes=tuple(notes),
                    mbase_mva={nm: v["mbase"] for nm, (_, v) in zip(names, mrows,
                                                                    strict=True)})


@dataclass(frozen=True)
class PstRecord:
    """One dynamic record of a PST data file.

    Attributes
    ----------
    model : str
        ``'classical'`` or ``'two-axis'`` (``mac_con``), ``'DC1'`` (``exc_con`` type 1),
        ``'TG'`` (``tg_con`` type 1).
    bus : int
        The machine's bus.
    id : str
        The PST machine number (as the unit id of :func:`read_pst`).
    path : str
        The file.
    line : int
        Line where the row starts.
    values : Mapping[str, float]
        The row by column name (:data:`MAC_COLUMNS`, :data:`EXC_COLUMNS`, :data:`TG_COLUMNS`).
    """

    model: str
    bus: int
    id: str
    path: str
    line: int
    values: Mapping[str, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "values", MappingProxyType(dict(self.values)))

    def params(self) -> dict[str, float]:
        """The row by column name."""
        return dict(self.values)


@dataclass(frozen=True)
class PstDynamicData:
    """The dynamic data of a PST file: machines, exciters and governors as the file leaves them.

    Attributes
    ----------
    path : str
        The file.
    records : tuple of PstRecord
        Machines, then exciters, then governors (``tg_con`` as finally assigned).
    governor_data : tuple of PstRecord
        The last non-empty ``tg_con`` of the file, also when a later ``tg_con = [];``
        disables it (as ``datanp48.m`` does): data an option may put back.
    ignored : tuple of str
        What the file holds and the reader does not use (with ``unsupported="ignore"``).
    """

    path: str
    records: tuple[PstRecord, ...]
    governor_data: tuple[PstRecord, ...] = ()
    ignored: tuple[str, ...] = ()

    def __iter__(self) -> Iterator[PstRecord]:
        return iter(self.records)

    def __len__(self) -> int:
        return len(self.records)

    def of_model(self, model: str) -> tuple[PstRecord, ...]:
        """The records of one model."""
        return tuple(r for r in self.records if r.model == model)

    def check_against(self, case_file: CaseFile) -> dict[str, tuple[PstRecord, ...]]:
        """Map each record to its generator of ``case_file`` (by bus and machine number).

        Raises
        ------
        ValueError
            Naming the file and line of every record whose machine is not a unit of the case.
        """
        by_key = {u: name for name, u in case_file.units.items()}
        out: dict[str, list[PstRecord]] = {}
        missing = []
        for r in self.records:
            nm = by_key.get((r.bus, r.id))
            if nm is None:
                missing.append(f"{r.model} (line {r.line}, bus {r.bus}, machine {r.id})")
            else:
                out.setdefault(nm, []).append(r)
        if missing:
            raise ValueError(f"{Path(self.path).name}: {len(missing)} record(s) name a machine "
                             f"that is not a unit of {Path(case_file.path).name}: "
                             f"{'; '.join(missing)}")
        return {k: tuple(v) for k, v in out.items()}


def _governors(path: Path, arr: np.ndarray, rows: tuple[int, ...], mac_bus: dict[int, int],
               problems: list[str]) -> list[PstRecord]:
    out = []
    for _, line, v in _columns(arr, TG_COLUMNS, 10, "tg_con", path, rows):
        num = _int(path, line, "tg_con row", "machine", v["machine"])
        if num not in mac_bus:
            raise file_error(path, line, "machine", num, "a machine number of mac_con",
                             "tg_con row")
        if v["type"] != 1:
            problems.append(f"tg_con line {line}: governor type {v['type']:g} of machine {num} "
                            "(only type 1, PST's tg)")
            continue
        out.append(PstRecord("TG", mac_bus[num], str(num), str(path), line, v))
    return out


def read_pst_dynamic(path: str | Path, unsupported: Literal["error", "ignore"] = "error"
                     ) -> PstDynamicData:
    """Read the dynamic data of a PST file (``mac_con``, ``exc_con``, ``tg_con``).

    Parameters
    ----------
    path : str or Path
        The data file.
    unsupported : {'error', 'ignore'}
        ``'error'``: one :class:`ValueError` listing everything not supported (subtransient
        machines, exciter types other than 1, governor types other than 1, machine saturation or
        the second damping coefficient ``d_1`` non-zero, any other non-empty matrix such as
        ``pss_con``); ``'ignore'``: keep them in :attr:`PstDynamicData.ignored`.

    Returns
    -------
    PstDynamicData

    Raises
    ------
    ValueError
        A malformed file, no ``mac_con``, a record naming an unknown machine, or unsupported
        data (above).
    """
    if unsupported not in ("error", "ignore"):
        raise ValueError(f"read_pst_dynamic: field 'unsupported' = {unsupported!r}; accepted: "
                         "'error' or 'ignore'")
    path = Path(path)
    pm = read_pst_matrices(path)
    macs = _machines(path, pm)
    if not macs:
        raise file_error(path, 0, "mac_con", None, "a non-empty 'mac_con = [ ... ];' matrix")
    problems: list[str] = []
    for name, arr in pm.matrices.items():
        if name not in PST_MATRICES and arr.size:
            problems.append(f"matrix {name!r} (line {pm.lines[name]}) is not read")
    recs: list[PstRecord] = []
    mac_bus: dict[int, int] = {}
    for line, v in macs:
        num, bus = int(v["number"]), int(v["bus"])
        mac_bus[num] = bus
        if v["x_d"] == 0:
            model = "classical"
        elif v["x_d_double_prime"] == 0:
            model = "two-axis"
        else:
            problems.append(f"mac_con line {line}: machine {num} is subtransient (x''_d = "
                            f"{v['x_d_double_prime']:g}; PST's mac_sub)")
            continue
        bad = [c for c in ("d_1", "S_1_0", "S_1_2") if v[c]]
        if bad:
            problems.append(f"mac_con line {line}: machine {num} has "
                            f"{', '.join(f'{c} = {v[c]:g}' for c in bad)} (not modelled)")
            continue
        recs.append(PstRecord(model, bus, str(num), str(path), line, v))
    if "exc_con" in pm.matrices:
        for _, line, v in _columns(pm.matrices["exc_con"], EXC_COLUMNS, 17, "exc_con", path,
                                   pm.rows["exc_con"]):
            num = _int(path, line, "exc_con row", "machine", v["machine"])
            if num not in mac_bus:
                raise file_error(path, line, "machine", num, "a machine number of mac_con",
                                 "exc_con row")
            if v["type"] != 1:
                problems.append(f"exc_con line {line}: exciter type {v['type']:g} of machine "
                                f"{num} (only type 1, DC1)")
                continue
            recs.append(PstRecord("DC1", mac_bus[num], str(num), str(path), line, v))
    gov_now: list[PstRecord] = []
    gov_data: list[PstRecord] = []
    if "tg_con" in pm.matrices:
        gov_now = _governors(path, pm.matrices["tg_con"], pm.rows["tg_con"], mac_bus, problems)
        gov_data = gov_now
        if not gov_now:
            for arr, rows, _ in reversed(pm.superseded.get("tg_con", ())):
                if arr.size:
                    gov_data = _governors(path, arr, rows, mac_bus, [])
                    break
    if problems and unsupported == "error":
        raise ValueError(f"{path.name}: unsupported PST data in {len(problems)} place(s): "
                         f"{'; '.join(problems)} (pass unsupported='ignore' to read the rest)")
    return PstDynamicData(str(path), tuple(recs + gov_now), tuple(gov_data), tuple(problems))
