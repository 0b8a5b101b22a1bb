r"""Read a PSS/E RAW power-flow file (revisions 32 and 33) into a :class:`Case`.

Records are fields separated by commas or blanks, strings in single or double quotes, ``/``
starts a comment, a record starting with ``0`` ends a section and ``Q`` the data. Read:

=========================  ===================================================================
RAW data                    :class:`Case`
=========================  ===================================================================
case identification         ``SBASE`` (MVA base), ``REV`` (32 or 33), ``BASFRQ`` (Hz, default
                            60); the two title lines become the case name
bus ``IDE`` 1 / 2 / 3 / 4   ``'pq'`` / ``'pv'`` / ``'slack'`` / left out with what connects to it;
                            a type-2 bus without an in-service unit is PQ (as PSS/E treats it);
                            ``VM``, ``VA`` start the power flow and are the stored solution
load (``STATUS`` 1)         :class:`Load` ``(PL + j QL)/SBASE``; the constant-admittance part
                            ``YP + j YQ`` (MW, Mvar at 1 pu, ``YQ`` < 0 inductive) is a
                            :class:`Shunt` ``(YP + j YQ)/SBASE``, exactly; a constant-current
                            part (``IP``, ``IQ`` non-zero) is refused
fixed shunt (``STATUS`` 1)  :class:`Shunt` ``(GL + j BL)/SBASE``
switched shunt              a :class:`Shunt` ``j BINIT/SBASE`` held at its initial value
generator (``STAT`` 1)      :class:`Generator` ``PG/SBASE``, ``VS``, ``QB``/``QT`` per unit;
                            ``IREG`` must be 0 or the unit's own bus (no remote regulation);
                            the step-up data ``ZR ... GTAP`` are not used (as in PSS/E's power
                            flow); a renewable control mode ``WMOD`` != 0 is noted, not applied
non-transformer branch      :class:`Branch` ``R``, ``X``, ``b_half = B/2``; the line-end shunts
(``ST`` 1)                  ``GI + j BI``, ``GJ + j BJ`` are :class:`Shunt` at the end buses
two-winding transformer     :class:`Branch` (below); three-winding transformers (``K`` != 0) are
(``STAT`` 1)                refused with the file, line and record
=========================  ===================================================================

Two-winding transformers. PSS/E's model is bus I --[t1 : 1]-- Z --[1 : t2]-- bus J with the
series impedance Z between the two ideal windings. Referring the winding-2 ratio to the
winding-1 side (scale the internal nodes by t2: voltages × t2, currents / t2) gives the
:class:`Branch` π model with the tap on the from side,

.. math::

    \mathrm{tap} = t_1 / t_2, \qquad \varphi = \mathrm{ANG1}, \qquad r + jx = Z\,t_2^2 .

Supported codes:

* ``CW`` (winding data): 1 -- ``WINDV`` in pu of the bus base voltage, ``t = WINDV``;
  2 -- ``WINDV`` in kV, ``t = WINDV / BASKV``; 3 -- ``WINDV`` in pu of the nominal winding
  voltage, ``t = WINDV * NOMV / BASKV`` (``NOMV`` = 0 means the bus base).
* ``CZ`` (impedance data): 1 -- ``R1-2, X1-2`` pu on ``SBASE`` and the bus base voltage;
  2 -- pu on ``SBASE1-2`` and the winding-1 nominal voltage,
  ``Z = (R + jX)(SBASE/SBASE1-2)(NOMV1/BASKV_I)^2``; 3 -- ``R1-2`` is the load loss in W and
  ``X1-2`` the impedance magnitude in pu on ``SBASE1-2``, ``R = loss/(1e6 SBASE1-2)``,
  ``X = sqrt(|Z|^2 - R^2)``, then as code 2.
* ``CM`` (magnetising admittance): 1 -- ``MAG1 + j MAG2`` pu on ``SBASE``, placed as a
  :class:`Shunt` at the winding-1 bus; code 2 is refused when ``MAG1``, ``MAG2`` are non-zero.
* Tap control (``COD1``) is not applied: ``WINDV1`` is the fixed ratio (the file's solved
  position). Impedance-correction tables are not applied.

Sections read and ignored: area, impedance-correction, multi-section line, zone, inter-area
transfer, owner data. Sections refused when not empty: dc lines (two-terminal, VSC,
multi-terminal), FACTS, GNE and induction-machine data.

Generators are named ``G<bus>``, or ``G<bus>_<id>`` where a bus has several in-service units.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from .case import Branch, Bus, Case, Generator, Load, Shunt
from .io_common import CaseFile, file_error, generator_names, parse_real

__all__ = ["RAW_REVISIONS", "read_raw"]

#: PSS/E RAW revisions this reader accepts (same layouts for every field it reads).
RAW_REVISIONS = (32, 33)

_BUS = ("I", "NAME", "BASKV", "IDE", "AREA", "ZONE", "OWNER", "VM", "VA")
_LOAD = ("I", "ID", "STATUS", "AREA", "ZONE", "PL", "QL", "IP", "IQ", "YP", "YQ")
_SHUNT = ("I", "ID", "STATUS", "GL", "BL")
_GEN = ("I", "ID", "PG", "QG", "QT", "QB", "VS", "IREG", "MBASE", "ZR", "ZX", "RT", "XT",
        "GTAP", "STAT", "RMPCT", "PT", "PB", "O1", "F1", "O2", "F2", "O3", "F3", "O4", "F4",
        "WMOD", "WPF")
_BRANCH = ("I", "J", "CKT", "R", "X", "B", "RATEA", "RATEB", "RATEC", "GI", "BI", "GJ", "BJ",
           "ST")
_XF1 = ("I", "J", "K", "CKT", "CW", "CZ", "CM", "MAG1", "MAG2", "NMETR", "NAME", "STAT")
_XF2 = ("R1-2", "X1-2", "SBASE1-2")
_XF3 = ("WINDV1", "NOMV1", "ANG1")
_XF4 = ("WINDV2", "NOMV2")
_SWSHUNT = ("I", "MODSW", "ADJM", "STAT", "VSWHI", "VSWLO", "SWREM", "RMPCT", "RMIDNT",
            "BINIT")
#: Sections after the transformers, in file order; True: refused when not empty.
_TAIL = (("area", False), ("two-terminal dc line", True), ("VSC dc line", True),
         ("impedance correction", False), ("multi-terminal dc line", True),
         ("multi-section line", False), ("zone", False), ("inter-area transfer", False),
         ("owner", False), ("FACTS device", True), ("switched shunt", None),
         ("GNE device", True), ("induction machine", True))
#: Default of each optional field (a missing or empty field takes it).
_DEFAULTS = {"BASKV": "0", "IDE": "1", "AREA": "1", "ZONE": "1", "OWNER": "1", "VM": "1",
             "VA": "0", "ID": "1", "STATUS": "1", "PL": "0", "QL": "0", "IP": "0", "IQ": "0",
             "YP": "0", "YQ": "0", "GL": "0", "BL": "0", "PG": "0", "QG": "0", "QT": "9999",
             "QB": "-9999", "VS": "1", "IREG": "0", "MBASE": "0", "ZR": "0", "ZX": "1",
             "RT": "0", "XT": "0", "GTAP": "1", "STAT": "1", "CKT": "1", "R": "0", "B": "0",
             "RATEA": "0", "RATEB": "0", "RATEC": "0", "GI": "0", "BI": "0", "GJ": "0",
             "BJ": "0", "ST": "1", "K": "0", "CW": "1", "CZ": "1", "CM": "1", "MAG1": "0",
             "MAG2": "0", "NMETR": "2", "NAME": "", "R1-2": "0", "SBASE1-2": "0",
             "NOMV1": "0", "ANG1": "0", "NOMV2": "0", "MODSW": "1", "ADJM": "0",
             "VSWHI": "1", "VSWLO": "1", "SWREM": "0", "RMPCT": "100", "RMIDNT": "",
             "BINIT": "0", "PT": "9999", "PB": "-9999", "O1": "1", "F1": "1", "O2": "0",
             "F2": "1", "O3": "0", "F3": "1", "O4": "0", "F4": "1", "WMOD": "0", "WPF": "1"}
_TEXT = {"NAME", "ID", "CKT", "RMIDNT"}
_INTS = {"I", "J", "K", "IDE", "AREA", "ZONE", "OWNER", "STATUS", "IREG", "STAT", "ST", "CW",
         "CZ", "CM", "NMETR", "MODSW", "ADJM", "SWREM", "O1", "O2", "O3", "O4", "WMOD"}


_TOKEN = re.compile(r"""'[^']*'|"[^"]*"|,|/|[^,\s'"/]+""")


def split_record(line: str) -> list[str | None]:
    """Fields of one RAW/DYR line: commas or blanks separate, quotes keep text, ``/`` ends the
    data (a comment follows). An empty field between two commas is ``None`` (its default)."""
    fields: list[str | None] = []
    after_value = False
    for tok in _TOKEN.findall(line):
        if tok == "/":
            break
        if tok == ",":
            if not after_value:
                fields.append(None)
            after_value = False
            continue
        fields.append(tok[1:-1] if tok[0] in "'\"" else tok)
        after_value = True
    return fields


@dataclass
class _Rec:
    no: int
    vals: dict


class _Reader:
    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.lines = path.read_text().splitlines()
        except UnicodeDecodeError as err:
            raise file_error(path, 0, "encoding", str(err), "a text file") from None
        self.pos = 0

    def error(self, no: int, field: str, value: object, accepted: str, where: str = ""
              ) -> ValueError:
        return file_error(self.path, no, field, value, accepted, where)

    def next_line(self) -> tuple[int, str] | None:
        while self.pos < len(self.lines):
            self.pos += 1
            line = self.lines[self.pos - 1]
            if line.strip() and not line.lstrip().startswith("@!"):
                return self.pos, line
        return None

    def parse(self, no: int, line: str, names: tuple[str, ...], where: str,
              required: int = 1) -> dict:
        raw = split_record(line)
        if len(raw) < required:
            raise self.error(no, names[len(raw)], None, f"a value ({len(names)} fields: "
                             f"{', '.join(names)})", where)
        vals: dict = {}
        for k, name in enumerate(names):
            text = raw[k] if k < len(raw) else None
            if text is None or (text.strip() == "" and name not in _TEXT):
                if name not in _DEFAULTS:
                    raise self.error(no, name, text, "a value (no default)", where)
                text = _DEFAULTS[name]
            if name in _TEXT:
                vals[name] = text.strip()
            elif name in _INTS:
                x = parse_real(text, self.path, no, name, where)
                if x != int(x):
                    raise self.error(no, name, text, "an integer", where)
                vals[name] = int(x)
            else:
                vals[name] = parse_real(text, self.path, no, name, where)
        return vals

    def section(self, names: tuple[str, ...], what: str, required: int = 1) -> list[_Rec]:
        out = []
        while True:
            got = self.next_line()
            if got is None:
                raise self.error(len(self.lines), what, "end of file",
                                 f"the {what} data ended by a record '0'")
            no, line = got
            first = split_record(line)[:1]
            if first and first[0] is not None and first[0].strip() == "0":
                return out
            if first and first[0] is not None and first[0].strip().upper() == "Q":
                self.pos -= 1
                return out
            out.append(_Rec(no, self.parse(no, line, names, f"{what} record", required)))


def _shunt_y(g: float, b: float, sbase: float) -> tuple[float, float]:
    return g / sbase, b / sbase


def read_raw(path: str | Path) -> CaseFile:
    """Read a PSS/E RAW file (revision 32 or 33).

    Parameters
    ----------
    path : str or Path
        The ``.raw`` file.

    Returns
    -------
    CaseFile
        The case (named after the title line, or the file), the stored solution (``VM``,
        ``VA``) and the machine identifiers.

    Raises
    ------
    ValueError
        A missing file, a malformed or unsupported record (a three-winding transformer, remote
        voltage regulation, a constant-current load, a non-empty dc-line section ...), or data
        the :class:`Case` refuses; the message names the file, the line and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"read_raw: field 'path' = {str(path)!r}; accepted: an existing PSS/E "
                         "RAW file")
    rd = _Reader(path)
    got = rd.next_line()
    if got is None:
        raise rd.error(0, "IC", "empty file", "a case identification record")
    no, line = got
    head = split_record(line)
    names = ("IC", "SBASE", "REV", "XFRRAT", "NXFRAT", "BASFRQ")
    vals = [head[k] if k < len(head) else None for k in range(6)]
    ic = parse_real(vals[0] or "0", path, no, "IC", "case identification")
    if ic != 0:
        raise rd.error(no, "IC", vals[0], "0 (a base case; change records are not read)",
                       "case identification")
    sbase = parse_real(vals[1] or "100", path, no, "SBASE", "case identification")
    if sbase <= 0:
        raise rd.error(no, "SBASE", vals[1], "a base > 0 MVA", "case identification")
    rev = parse_real(vals[2] or "33", path, no, "REV", "case identification")
    if rev not in RAW_REVISIONS:
        raise rd.error(no, "REV", vals[2], f"one of {list(RAW_REVISIONS)}",
                       "case identification")
    f_hz = parse_real(vals[5] or "0", path, no, "BASFRQ", "case identification")
    if f_hz < 0:
        raise rd.error(no, "BASFRQ", vals[5], "a frequency > 0 Hz (0 or none: 60 Hz)",
                       "case identification")
    f_hz = f_hz or 60.0     # PSS/E: BASFRQ 0 or absent means the default 60 Hz
    del names
    titles = [rd.lines[rd.pos] if rd.pos < len(rd.lines) else "",
              rd.lines[rd.pos + 1] if rd.pos + 1 < len(rd.lines) else ""]
    rd.pos += 2
    title = titles[0].strip() or path.stem

    notes: list[str] = []
    bus_recs = rd.section(_BUS, "bus")
    load_recs = rd.section(_LOAD, "load")
    fsh_recs = rd.section(_SHUNT, "fixed shunt")
    gen_recs = rd.section(_GEN, "generator")
    br_recs = rd.section(_BRANCH, "branch", required=5)

    # transformers: four lines each (two-winding)
    xf = []
    while True:
        got = rd.next_line()
        if got is None:
            raise rd.error(len(rd.lines), "transformer", "end of file",
                           "the transformer data ended by a record '0'")
        no, line = got
        first = split_record(line)[:1]
        if first and first[0] is not None and first[0].strip() == "0":
            break
        r1 = rd.parse(no, line, _XF1, "transformer record", required=3)
        if r1["K"] != 0:
            raise rd.error(no, "K", r1["K"], "0 (two-winding transformers only; "
                           f"three-winding transformer {r1['I']}-{r1['J']}-{r1['K']} "
                           f"circuit {r1['CKT']!r} is not supported)", "transformer record")
        parts = [(no, r1)]
        for names in (_XF2, _XF3, _XF4):
            got = rd.next_line()
            if got is None:
                raise rd.error(no, names[0], "end of file", "the four lines of a "
                               "two-winding transformer record", "transformer record")
            n2, l2 = got
            parts.append((n2, rd.parse(n2, l2, names, "transformer record", required=1
                                       if names is not _XF2 else 2)))
        xf.append(parts)

    # the remaining sections
    sw_recs: list[_Rec] = []
    for what, refused in _TAIL:
        if rd.pos >= len(rd.lines):
            break
        peek = rd.next_line()
        if peek is None:
            break
        no, line = peek
        first = (split_record(line)[:1] or [None])[0]
        if first is not None and first.strip().upper() == "Q":
            break
        rd.pos -= 1
        if what == "switched shunt":
            sw_recs = rd.section(_SWSHUNT, what)
            continue
        if first is not None and first.strip() != "0" and refused:
            raise rd.error(no, what, line.strip()[:40], f"an empty {what} section (not "
                           "supported)", f"{what} data")
        while True:         # skip the section's records up to its '0'
            got = rd.next_line()
            if got is None:
                break
            first = (split_record(got[1])[:1] or [None])[0]
            if first is not None and first.strip() == "0":
                break

    # buses
    info: dict[int, _Rec] = {}
    for rec in bus_recs:
        v = rec.vals
        n = v["I"]
        where = f"bus {n}"
        if not 1 <= n <= 999997:
            raise rd.error(rec.no, "I", n, "a bus number 1..999997", "bus record")
        if n in info:
            raise rd.error(rec.no, "I", n, f"a bus number not used on line {info[n].no}",
                           "bus record")
        if v["IDE"] not in (1, 2, 3, 4):
            raise rd.error(rec.no, "IDE", v["IDE"], "1, 2, 3 or 4", where)
        if v["VM"] <= 0:
            raise rd.error(rec.no, "VM", v["VM"], "a magnitude > 0 pu", where)
        if v["BASKV"] < 0:
            raise rd.error(rec.no, "BASKV", v["BASKV"], "a voltage >= 0 kV", where)
        info[n] = rec
    live = {n for n, r in info.items() if r.vals["IDE"] != 4}
    if len(live) < len(info):
        notes.append(f"isolated buses (IDE 4) left out: {sorted(set(info) - live)}")

    def bus_of(rec: _Rec, field: str, what: str) -> int:
        n = abs(rec.vals[field])
        if n not in info:
            raise rd.error(rec.no, field, rec.vals[field], "a bus of the bus data", what)
        return n

    def kv(n: int) -> float:
        return info[n].vals["BASKV"]

    loads, shunts = [], []
    for rec in load_recs:
        v = rec.vals
        n = bus_of(rec, "I", "load record")
        where = f"load {v['ID']!r} at bus {n}"
        if v["STATUS"] == 0 or n not in live:
            notes.append(f"{where} (line {rec.no}) out of service: left out")
            continue
        for fld in ("IP", "IQ"):
            if v[fld] != 0:
                raise rd.error(rec.no, fld, v[fld], "0 (constant-current loads are not "
                               "supported)", where)
        if v["PL"] or v["QL"]:
            loads.append(Load(n, v["PL"] / sbase, v["QL"] / sbase, name=v["ID"]))
        if v["YP"] or v["YQ"]:
            shunts.append(Shunt(n, *_shunt_y(v["YP"], v["YQ"], sbase), name=f"load {v['ID']}"))
            notes.append(f"{where}: constant-admittance part YP + jYQ as a shunt")
    for rec in fsh_recs:
        v = rec.vals
        n = bus_of(rec, "I", "fixed shunt record")
        if v["STATUS"] == 0 or n not in live:
            notes.append(f"fixed shunt {v['ID']!r} at bus {n} (line {rec.no}) out of service: "
                         "left out")
            continue
        shunts.append(Shunt(n, *_shunt_y(v["GL"], v["BL"], sbase), name=v["ID"]))
    for rec in sw_recs:
        v = rec.vals
        n = bus_of(rec, "I", "switched shunt record")
        if v["STAT"] == 0 or n not in live or v["BINIT"] == 0:
            continue
        shunts.append(Shunt(n, 0.0, v["BINIT"] / sbase, name="switched"))
        notes.append(f"switched shunt at bus {n} held at BINIT = {v['BINIT']:g} Mvar")

    units: list[tuple[int, str]] = []
    gens: list[_Rec] = []
    for rec in gen_recs:
        v = rec.vals
        n = bus_of(rec, "I", "generator record")
        where = f"generator {v['ID']!r} at bus {n}"
        if v["STAT"] == 0 or n not in live:
            notes.append(f"{where} (line {rec.no}) out of service: left out")
            continue
        if info[n].vals["IDE"] == 1:
            raise rd.error(rec.no, "I", n, f"a bus of type 2 or 3 (bus {n} has IDE 1)", where)
        if v["IREG"] not in (0, n):
            raise rd.error(rec.no, "IREG", v["IREG"], f"0 or {n} (remote voltage regulation "
                           "is not supported)", where)
        if v["VS"] <= 0:
            raise rd.error(rec.no, "VS", v["VS"], "a set point > 0 pu", where)
        if v["QB"] > v["QT"]:
            raise rd.error(rec.no, "QB", v["QB"], f"QB <= QT = {v['QT']!r}", where)
        if v["WMOD"] != 0:
            notes.append(f"{where} (line {rec.no}) has WMOD = {v['WMOD']} (renewable reactive "
                         "control, not applied): its QT, QB used as given")
        units.append((n, v["ID"]))
        gens.append(rec)
    gnames = generator_names(units)
    v_reg: dict[int, tuple[float, int]] = {}
    generators = []
    for name, (n, _), rec in zip(gnames, units, gens, strict=True):
        v = rec.vals
        if n in v_reg and abs(v_reg[n][0] - v["VS"]) > 1e-9:
            raise rd.error(rec.no, "VS", v["VS"], f"VS = {v_reg[n][0]!r} of the unit on line "
                           f"{v_reg[n][1]} at the same bus", f"generator {v['ID']!r} at bus {n}")
        v_reg.setdefault(n, (v["VS"], rec.no))
        generators.append(Generator(n, name, p=v["PG"] / sbase, v_set=v["VS"],
                                    q_min=v["QB"] / sbase, q_max=v["QT"] / sbase))

    branches = []
    for rec in br_recs:
        v = rec.vals
        f, t = bus_of(rec, "I", "branch record"), bus_of(rec, "J", "branch record")
        where = f"branch {f}-{t} circuit {v['CKT']!r}"
        if v["ST"] == 0 or f not in live or t not in live:
            notes.append(f"{where} (line {rec.no}) out of service: left out")
            continue
        if complex(v["R"], v["X"]) == 0:
            raise rd.error(rec.no, "X", v["X"], "|R + jX| > 0", where)
        branches.append(Branch(f, t, r=v["R"], x=v["X"], b_half=v["B"] / 2.0,
                               name=f"{f}-{t}#{v['CKT']}"))
        for end, g, b in ((f, v["GI"], v["BI"]), (t, v["GJ"], v["BJ"])):
            if g or b:
                shunts.append(Shunt(end, g, b, name=f"line {f}-{t}#{v['CKT']}"))

    for parts in xf:
        (n1, r1), (n2, r2), (n3, r3), (n4, r4) = parts
        f = abs(r1["I"])
        t = abs(r1["J"])
        for fld, n in (("I", f), ("J", t)):
            if n not in info:
                raise rd.error(n1, fld, n, "a bus of the bus data", "transformer record")
        where = f"transformer {f}-{t} circuit {r1['CKT']!r}"
        if r1["STAT"] == 0 or f not in live or t not in live:
            notes.append(f"{where} (line {n1}) out of service: left out")
            continue
        for fld, allowed in (("CW", (1, 2, 3)), ("CZ", (1, 2, 3)), ("CM", (1, 2))):
            if r1[fld] not in allowed:
                raise rd.error(n1, fld, r1[fld], f"one of {list(allowed)}", where)
        kv_f, kv_t = kv(f), kv(t)
        for n, kvv, line_no in ((f, kv_f, n3), (t, kv_t, n4)):
            if r1["CW"] != 1 and kvv <= 0:
                raise rd.error(line_no, "BASKV", kvv, f"a base voltage > 0 kV at bus {n} "
                               f"(CW = {r1['CW']} needs it)", where)
        nomv1 = r3["NOMV1"] if r3["NOMV1"] > 0 else kv_f
        nomv2 = r4["NOMV2"] if r4["NOMV2"] > 0 else kv_t
        w1 = r3["WINDV1"] if r3["WINDV1"] is not None else 1.0
        w2 = r4["WINDV2"]
        if r1["CW"] == 1:
            t1, t2 = w1, w2
        elif r1["CW"] == 2:
            t1, t2 = w1 / kv_f, w2 / kv_t
        else:
            t1, t2 = w1 * nomv1 / kv_f, w2 * nomv2 / kv_t
        for fld, val, line_no in (("WINDV1", t1, n3), ("WINDV2", t2, n4)):
            if not (math.isfinite(val) and val > 0):
                raise rd.error(line_no, fld, val, "a ratio > 0", where)
        r12, x12, sb12 = r2["R1-2"], r2["X1-2"], r2["SBASE1-2"]
        if r1["CZ"] != 1 and sb12 <= 0:
            raise rd.error(n2, "SBASE1-2", sb12, f"a winding base > 0 MVA (CZ = {r1['CZ']})",
                           where)
        if r1["CZ"] == 3:
            r_w = r12 / (1e6 * sb12)
            if x12 < abs(r_w):
                raise rd.error(n2, "X1-2", x12, f"|Z| >= R = {r_w:g} pu (CZ = 3)", where)
            x12 = math.sqrt(x12**2 - r_w**2)
            r12 = r_w
        if r1["CZ"] in (2, 3):
            if r1["CW"] != 1 and kv_f <= 0:
                raise rd.error(n3, "BASKV", kv_f, "a base voltage > 0 kV", where)
            scale = (sbase / sb12) * ((nomv1 / kv_f) ** 2 if kv_f > 0 else 1.0)
            r12, x12 = r12 * scale, x12 * scale
        if complex(r12, x12) == 0:
            raise rd.error(n2, "X1-2", r2["X1-2"], "|R1-2 + jX1-2| > 0", where)
        branches.append(Branch(f, t, r=r12 * t2**2, x=x12 * t2**2, b_half=0.0, tap=t1 / t2,
                               phase_deg=r3["ANG1"], name=f"{f}-{t}#{r1['CKT']}"))
        if r1["MAG1"] or r1["MAG2"]:
            if r1["CM"] == 2:
                raise rd.error(n1, "CM", 2, "1 (magnetising admittance in pu; CM = 2 with "
                               "MAG1, MAG2 non-zero is not supported)", where)
            shunts.append(Shunt(f, r1["MAG1"], r1["MAG2"], name=f"magnetising {f}-{t}"))

    buses = []
    slack = [n for n in live if info[n].vals["IDE"] == 3]
    if len(slack) != 1:
        raise rd.error(bus_recs[0].no if bus_recs else 0, "IDE", slack,
                       "exactly one bus of type 3 (swing bus)", "bus data")
    for n, rec in info.items():
        if n not in live:
            continue
        v = rec.vals
        kind = {1: "pq", 2: "pv", 3: "slack"}[v["IDE"]]
        if kind == "pv" and n not in v_reg:
            notes.append(f"bus {n} (line {rec.no}) has IDE 2 without an in-service unit: PQ")
            kind = "pq"
        if kind == "slack" and n not in v_reg:
            raise rd.error(rec.no, "IDE", 3, "a swing bus with an in-service generator",
                           f"bus {n}")
        buses.append(Bus(n, kind, v_set=v_reg[n][0] if kind != "pq" else v["VM"],
                         angle_set_deg=v["VA"], base_kv=v["BASKV"] if v["BASKV"] > 0 else 1.0,
                         name=v["NAME"]))
    try:
        case = Case(title, buses, branches, loads, generators, base_mva=sbase, f_hz=f_hz,
                    shunts=shunts)
    except ValueError as err:
        raise ValueError(f"{path.name}: {err}") from None
    return CaseFile(case=case, path=str(path), format=f"psse-raw-{int(rev)}",
                    stored_vm={n: info[n].vals["VM"] for n in live},
                    stored_va_deg={n: info[n].vals["VA"] for n in live},
                    units={nm: u for nm, u in zip(gnames, units, strict=True)},
                    notes=tuple(notes),
                    mbase_mva={nm: rec.vals["MBASE"] for nm, rec in zip(gnames, gens,
                                                                        strict=True)})
