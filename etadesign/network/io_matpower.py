r"""Read a MATPOWER case file (``.m``, case format version 2) into a :class:`Case`.

The file is read as text by a small tokenizer -- nothing is evaluated. It reads the statements
``mpc.version = '2';``, ``mpc.baseMVA = <number>;`` and the numeric matrices ``mpc.bus``,
``mpc.gen``, ``mpc.branch`` (rows ended by ``;`` or a line break, entries by blanks or commas,
``%`` comments); other fields (``gencost``, ``areas``, cell arrays such as ``bus_name``) are
skipped. Conversion (MATPOWER's ``caseformat``):

===============================  =============================================================
MATPOWER                          :class:`Case`
===============================  =============================================================
bus type 1 / 2 / 3 / 4            ``'pq'`` / ``'pv'`` / ``'slack'`` / left out (with its
                                  branches); a type-2 bus without an in-service unit is PQ
``Pd + j Qd`` (MW, Mvar)          :class:`Load` ``(Pd + j Qd) / baseMVA``
``Gs + j Bs`` (MW, Mvar at 1 pu)  :class:`Shunt` ``(Gs + j Bs) / baseMVA``
``Vm``, ``Va``                    power-flow start and :attr:`CaseFile.stored_vm` /
                                  ``stored_va_deg``
gen ``Pg``, ``Vg``, ``Qmin/max``  :class:`Generator` ``Pg / baseMVA``, ``Vg``, limits / baseMVA
                                  (units with ``status`` <= 0 left out)
branch ``r, x, b``                :class:`Branch` ``r``, ``x``, ``b_half = b / 2``
``ratio`` (0 = 1), ``angle``      ``tap`` (from side, as in :class:`Branch`), ``phase_deg``
``status`` 0                      left out
===============================  =============================================================

Generators are named ``G<bus>`` (``G<bus>_<k>``, k = 1, 2, ... in file order, where a bus has
several units).
"""

from __future__ import annotations

import re
from pathlib import Path

from .case import Branch, Bus, Case, Generator, Load, Shunt
from .io_common import CaseFile, file_error, generator_names, parse_real

__all__ = ["read_matpower"]

_STATEMENT = re.compile(r"^\s*mpc\.(\w+)\s*=\s*(.*)$")
#: Columns read from each matrix (MATPOWER's names, 0-based positions are the list order).
_BUS_COLS = ("bus_i", "type", "Pd", "Qd", "Gs", "Bs", "area", "Vm", "Va", "baseKV")
_GEN_COLS = ("bus", "Pg", "Qg", "Qmax", "Qmin", "Vg", "mBase", "status")
_BRANCH_COLS = ("fbus", "tbus", "r", "x", "b", "rateA", "rateB", "rateC", "ratio", "angle",
                "status")


def _strip_comment(line: str) -> str:
    """Drop a ``%`` comment, not inside a quoted string."""
    quoted = False
    for i, ch in enumerate(line):
        if ch == "'":
            quoted = not quoted
        elif ch == "%" and not quoted:
            return line[:i]
    return line


def _tokenize(path: Path) -> tuple[dict[str, tuple[str, int]],
                                   dict[str, list[tuple[int, list[str]]]]]:
    """Scalars (text, line) and matrices (rows of (line, tokens)) assigned to ``mpc.<name>``."""
    scalars: dict[str, tuple[str, int]] = {}
    matrices: dict[str, list[tuple[int, list[str]]]] = {}
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as err:
        raise file_error(path, 0, "encoding", str(err), "a text file") from None
    in_matrix: str | None = None
    closer = "]"
    start = 0
    for no, raw in enumerate(lines, start=1):
        text = _strip_comment(raw)
        if in_matrix is None:
            m = _STATEMENT.match(text)
            if not m:
                continue
            name, rest = m.group(1), m.group(2).strip()
            if rest.startswith("[") or rest.startswith("{"):
                in_matrix, closer, start = name, "]" if rest[0] == "[" else "}", no
                matrices[name] = []
                text = rest[1:]
            else:
                scalars[name] = (rest.rstrip(";").strip(), no)
                continue
        end = text.find(closer)
        body = text if end < 0 else text[:end]
        if closer == "]":
            for part in body.split(";"):
                tokens = [t for t in re.split(r"[\s,]+", part.strip()) if t]
                if tokens:
                    matrices[in_matrix].append((no, tokens))
        if end >= 0:
            if closer == "}":
                matrices.pop(in_matrix)
            in_matrix = None
    if in_matrix is not None:
        raise file_error(path, start, f"mpc.{in_matrix}", "[ ...", f"a matrix closed by "
                         f"'{closer}' before the end of the file")
    return scalars, matrices


def _rows(path: Path, matrices: dict, name: str, cols: tuple[str, ...]
          ) -> list[tuple[int, dict[str, float]]]:
    if name not in matrices:
        raise file_error(path, 0, f"mpc.{name}", None, f"an 'mpc.{name} = [...]' matrix")
    out = []
    for k, (no, tokens) in enumerate(matrices[name], start=1):
        where = f"{name} row {k}"
        if len(tokens) < len(cols):
            raise file_error(path, no, cols[len(tokens)], None,
                             f"at least {len(cols)} columns ({', '.join(cols)}); "
                             f"this row has {len(tokens)}", where)
        vals = {c: parse_real(t, path, no, c, where, allow_inf=c in ("Qmax", "Qmin"))
                for c, t in zip(cols, tokens, strict=False)}
        out.append((no, vals))
    return out


def _int(path: Path, no: int, where: str, col: str, x: float, minimum: int = 1) -> int:
    if x != int(x) or x < minimum:
        raise file_error(path, no, col, x, f"an integer >= {minimum}", where)
    return int(x)


def read_matpower(path: str | Path) -> CaseFile:
    """Read a MATPOWER version-2 case file.

    Parameters
    ----------
    path : str or Path
        The ``.m`` file.

    Returns
    -------
    CaseFile
        The case (named after the file), the stored solution and the unit identifiers.

    Raises
    ------
    ValueError
        A missing file, a malformed statement or matrix entry, or data the :class:`Case`
        refuses; the message names the file, the line and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"read_matpower: field 'path' = {str(path)!r}; accepted: an existing "
                         "MATPOWER .m file")
    scalars, matrices = _tokenize(path)
    version, vline = scalars.get("version", ("'2'", 0))
    if version.strip("'\"") != "2":
        raise file_error(path, vline, "mpc.version", version, "'2' (MATPOWER case format 2)")
    if "baseMVA" not in scalars:
        raise file_error(path, 0, "mpc.baseMVA", None, "an 'mpc.baseMVA = <MVA>;' statement")
    text, bline = scalars["baseMVA"]
    base = parse_real(text, path, bline, "mpc.baseMVA")
    if base <= 0:
        raise file_error(path, bline, "mpc.baseMVA", base, "a base > 0 MVA")

    notes: list[str] = []
    bus_rows = _rows(path, matrices, "bus", _BUS_COLS)
    gen_rows = _rows(path, matrices, "gen", _GEN_COLS)
    br_rows = _rows(path, matrices, "branch", _BRANCH_COLS)

    info: dict[int, tuple[int, dict]] = {}
    for no, r in bus_rows:
        where = f"bus {r['bus_i']:g}"
        n = _int(path, no, where, "bus_i", r["bus_i"])
        if n in info:
            raise file_error(path, no, "bus_i", n, "a bus number not used by another row")
        kind = _int(path, no, where, "type", r["type"])
        if kind not in (1, 2, 3, 4):
            raise file_error(path, no, "type", kind, "1 (PQ), 2 (PV), 3 (reference) or "
                             "4 (isolated)", where)
        if r["Vm"] <= 0:
            raise file_error(path, no, "Vm", r["Vm"], "a magnitude > 0 pu", where)
        if r["baseKV"] < 0:
            raise file_error(path, no, "baseKV", r["baseKV"], "a voltage >= 0 kV", where)
        info[n] = (no, r)
    live = {n for n, (_, r) in info.items() if r["type"] != 4}
    if len(live) < len(info):
        notes.append(f"isolated buses (type 4) left out: {sorted(set(info) - live)}")

    units: list[tuple[int, str]] = []
    gens: list[tuple[int, dict]] = []
    per_bus: dict[int, int] = {}
    for no, r in gen_rows:
        n = _int(path, no, "gen row", "bus", r["bus"])
        where = f"gen at bus {n}"
        if n not in info:
            raise file_error(path, no, "bus", n, "a bus of mpc.bus", where)
        per_bus[n] = per_bus.get(n, 0) + 1
        if r["status"] <= 0 or n not in live:
            notes.append(f"unit {per_bus[n]} at bus {n} (line {no}) out of service: left out")
            continue
        if info[n][1]["type"] == 1:
            raise file_error(path, no, "bus", n, "a PV or reference bus (bus "
                             f"{n} is of type 1, PQ)", where)
        if r["Vg"] <= 0:
            raise file_error(path, no, "Vg", r["Vg"], "a set point > 0 pu", where)
        units.append((n, str(per_bus[n])))
        gens.append((no, r))
    names = generator_names(units)
    v_reg: dict[int, tuple[float, int]] = {}
    generators = []
    for name, (n, _), (no, r) in zip(names, units, gens, strict=True):
        if n in v_reg and abs(v_reg[n][0] - r["Vg"]) > 1e-9:
            raise file_error(path, no, "Vg", r["Vg"], f"the Vg = {v_reg[n][0]!r} of the unit "
                             f"on line {v_reg[n][1]} at the same bus", f"gen at bus {n}")
        v_reg.setdefault(n, (r["Vg"], no))
        q_max = r["Qmax"] / base
        q_min = r["Qmin"] / base
        if q_min > q_max:   # the Case refuses it; say where
            raise file_error(path, no, "Qmin", r["Qmin"], f"Qmin <= Qmax = {r['Qmax']!r}",
                             f"gen at bus {n}")
        generators.append(Generator(n, name, p=r["Pg"] / base, v_set=r["Vg"],
                                    q_min=q_min, q_max=q_max))

    buses, loads, shunts = [], [], []
    slack = [n for n in live if info[n][1]["type"] == 3]
    if len(slack) != 1:
        raise file_error(path, bus_rows[0][0] if bus_rows else 0, "type", slack,
                         "exactly one bus of type 3 (reference)", "bus data")
    for n, (no, r) in info.items():
        if n not in live:
            continue
        kind = {1: "pq", 2: "pv", 3: "slack"}[int(r["type"])]
        if kind == "pv" and n not in v_reg:
            notes.append(f"bus {n} (line {no}) is PV without an in-service unit: made PQ")
            kind = "pq"
        if kind == "slack" and n not in v_reg:
            raise file_error(path, no, "type", 3, "a reference bus with an in-service unit",
                             f"bus {n}")
        vm = v_reg[n][0] if kind != "pq" else r["Vm"]
        buses.append(Bus(n, kind, v_set=vm, angle_set_deg=r["Va"],
                         base_kv=r["baseKV"] if r["baseKV"] > 0 else 1.0))
        if r["Pd"] or r["Qd"]:
            loads.append(Load(n, r["Pd"] / base, r["Qd"] / base))
        if r["Gs"] or r["Bs"]:
            shunts.append(Shunt(n, r["Gs"] / base, r["Bs"] / base))

    branches = []
    for k, (no, r) in enumerate(br_rows, start=1):
        where = f"branch row {k}"
        f = _int(path, no, where, "fbus", r["fbus"])
        t = _int(path, no, where, "tbus", r["tbus"])
        for col, n in (("fbus", f), ("tbus", t)):
            if n not in info:
                raise file_error(path, no, col, n, "a bus of mpc.bus", where)
        if r["status"] <= 0 or f not in live or t not in live:
            notes.append(f"branch {f}-{t} (line {no}) out of service: left out")
            continue
        if r["ratio"] < 0:
            raise file_error(path, no, "ratio", r["ratio"], "0 (a line) or a ratio > 0", where)
        if complex(r["r"], r["x"]) == 0:
            raise file_error(path, no, "x", r["x"], "|r + jx| > 0", where)
        branches.append(Branch(f, t, r=r["r"], x=r["x"], b_half=r["b"] / 2.0,
                               tap=r["ratio"] if r["ratio"] != 0 else 1.0,
                               phase_deg=r["angle"], name=f"{f}-{t}#{k}"))

    try:
        case = Case(path.stem, buses, branches, loads, generators, base_mva=base,
                    shunts=shunts)
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from None
    return CaseFile(case=case, path=str(path), format="matpower-2",
                    stored_vm={n: r["Vm"] for n, (_, r) in info.items() if n in live},
                    stored_va_deg={n: r["Va"] for n, (_, r) in info.items() if n in live},
                    units={nm: u for nm, u in zip(names, units, strict=True)},
                    notes=tuple(notes),
                    mbase_mva={nm: r["mBase"] for nm, (_, r) in zip(names, gens, strict=True)})
