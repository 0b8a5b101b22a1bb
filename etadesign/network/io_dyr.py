"""Read PSS/E dynamic data (``.dyr``) into typed records.

A record is ``IBUS 'MODEL' ID <parameters> /`` over one or more lines (fields separated by
blanks or commas, ``/`` ends it, what follows ``/`` on its line is a comment). Each supported
model becomes a frozen dataclass with its parameters by name, in PSS/E's order:

=========  ===================================================================================
model       parameters (PSS/E order)
=========  ===================================================================================
GENCLS      h, d
GENROU      tpdo, tppdo, tpqo, tppqo, h, d, xd, xq, xpd, xpq, xppd, xl, s10, s12
GENSAL      tpdo, tppdo, tppqo, h, d, xd, xq, xpd, xppd, xl, s10, s12
IEEEX1      tr, ka, ta, tb, tc, vrmax, vrmin, ke, te, kf, tf1, switch, e1, se_e1, e2, se_e2
IEEET1      tr, ka, ta, vrmax, vrmin, ke, te, kf, tf, switch, e1, se_e1, e2, se_e2
SEXS        ta_tb, tb, k, te, emin, emax
TGOV1       r, t1, vmax, vmin, t2, t3, dt
IEEEG1      jbus, m, k, t1, t2, t3, uo, uc, pmax, pmin, t4, k1, k2, t5, k3, k4, t6, k5, k6, t7,
            k7, k8
=========  ===================================================================================

(``tpdo`` = T'do, ``tppdo`` = T''do, ``xpd`` = X'd, ``xppd`` = X''d, ``s10``/``s12`` = S(1.0)/
S(1.2); times in s, reactances in pu on the machine base ``MBASE`` of the RAW generator record.)

A model not in this table is collected with its file, line, bus and id; after the whole file is
read ONE :class:`ValueError` lists every unsupported model and where it is used, unless
``unsupported="ignore"``, which keeps them in :attr:`DynamicData.ignored` (never dropped
silently).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, fields, make_dataclass
from pathlib import Path
from typing import Literal

from .io_common import CaseFile, file_error, parse_real
from .io_psse import split_record

__all__ = ["DYR_MODELS", "RECORD_TYPES", "DynamicData", "DynamicRecord", "UnsupportedModel",
           "read_dyr"]

#: Parameter names of each supported model, in PSS/E order.
DYR_MODELS: dict[str, tuple[str, ...]] = {
    "GENCLS": ("h", "d"),
    "GENROU": ("tpdo", "tppdo", "tpqo", "tppqo", "h", "d", "xd", "xq", "xpd", "xpq", "xppd",
               "xl", "s10", "s12"),
    "GENSAL": ("tpdo", "tppdo", "tppqo", "h", "d", "xd", "xq", "xpd", "xppd", "xl", "s10",
               "s12"),
    "IEEEX1": ("tr", "ka", "ta", "tb", "tc", "vrmax", "vrmin", "ke", "te", "kf", "tf1",
               "switch", "e1", "se_e1", "e2", "se_e2"),
    "IEEET1": ("tr", "ka", "ta", "vrmax", "vrmin", "ke", "te", "kf", "tf", "switch", "e1",
               "se_e1", "e2", "se_e2"),
    "SEXS": ("ta_tb", "tb", "k", "te", "emin", "emax"),
    "TGOV1": ("r", "t1", "vmax", "vmin", "t2", "t3", "dt"),
    "IEEEG1": ("jbus", "m", "k", "t1", "t2", "t3", "uo", "uc", "pmax", "pmin", "t4", "k1", "k2",
               "t5", "k3", "k4", "t6", "k5", "k6", "t7", "k7", "k8"),
}
#: Integer parameters (PSS/E ICONs).
_ICONS = {("IEEEG1", "jbus"), ("IEEEG1", "m")}


@dataclass(frozen=True)
class DynamicRecord:
    """Common part of every dynamic record.

    Attributes
    ----------
    bus : int
        The machine's bus (``IBUS``).
    id : str
        Machine identifier (as in the RAW generator record, blanks stripped).
    path : str
        The file.
    line : int
        Line where the record starts.
    """

    bus: int
    id: str
    path: str
    line: int

    @property
    def model(self) -> str:
        """PSS/E model name."""
        return type(self).__name__

    def params(self) -> dict[str, float]:
        """Parameters by name, in PSS/E order."""
        return {f.name: getattr(self, f.name) for f in fields(self)[4:]}


RECORD_TYPES: dict[str, type[DynamicRecord]] = {
    model: make_dataclass(model, [(p, int if (model, p) in _ICONS else float)
                                  for p in names],
                          bases=(DynamicRecord,), frozen=True,
                          namespace={"__doc__": f"PSS/E {model} record: "
                                                f"{', '.join(names)} (PSS/E order)."})
    for model, names in DYR_MODELS.items()
}


@dataclass(frozen=True)
class UnsupportedModel:
    """Where an unsupported model is used: ``model``, ``path``, ``line``, ``bus``, ``id``."""

    model: str
    path: str
    line: int
    bus: int
    id: str

    def __str__(self) -> str:
        return f"{self.model} ({Path(self.path).name}, line {self.line}, bus {self.bus}, " \
               f"id {self.id!r})"


@dataclass(frozen=True)
class DynamicData:
    """The records of a ``.dyr`` file.

    Attributes
    ----------
    path : str
        The file.
    records : tuple of DynamicRecord
        Supported records in file order.
    ignored : tuple of UnsupportedModel
        Records of unsupported models (only with ``unsupported="ignore"``).
    """

    path: str
    records: tuple[DynamicRecord, ...]
    ignored: tuple[UnsupportedModel, ...] = ()

    def __iter__(self) -> Iterator[DynamicRecord]:
        return iter(self.records)

    def __len__(self) -> int:
        return len(self.records)

    def of_model(self, model: str) -> tuple[DynamicRecord, ...]:
        """The records of one model."""
        return tuple(r for r in self.records if r.model == model)

    def for_machine(self, bus: int, uid: str) -> tuple[DynamicRecord, ...]:
        """The records of machine ``uid`` at ``bus``."""
        key = str(uid).strip()
        return tuple(r for r in self.records if r.bus == bus and r.id == key)

    def check_against(self, case_file: CaseFile) -> dict[str, tuple[DynamicRecord, ...]]:
        """Map each record to its generator of ``case_file`` (by bus and machine id).

        Returns
        -------
        dict
            Generator name -> its records.

        Raises
        ------
        ValueError
            Naming the file and line of every record whose machine is not an in-service
            generator of the case.
        """
        by_key = {u: name for name, u in case_file.units.items()}
        out: dict[str, list[DynamicRecord]] = {}
        missing = []
        for r in self.records:
            name = by_key.get((r.bus, r.id))
            if name is None:
                missing.append(f"{r.model} (line {r.line}, bus {r.bus}, id {r.id!r})")
            else:
                out.setdefault(name, []).append(r)
        if missing:
            raise ValueError(f"{Path(self.path).name}: {len(missing)} record(s) name a machine "
                             f"that is not an in-service generator of "
                             f"{Path(case_file.path).name}: {'; '.join(missing)}")
        return {k: tuple(v) for k, v in out.items()}


def _records(path: Path) -> Iterator[tuple[int, list[str]]]:
    """(first line, fields) of each ``/``-terminated record."""
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError as err:
        raise file_error(path, 0, "encoding", str(err), "a text file") from None
    buf: list[str] = []
    start = 0
    for no, line in enumerate(lines, start=1):
        text = line.strip()
        if not buf and (not text or text.startswith("//") or text.startswith("@!")):
            continue
        if not buf:
            start = no
        buf.extend(f for f in split_record(line) if f is not None)
        if "/" in _outside_quotes(line):
            yield start, buf
            buf = []
    if buf:
        raise file_error(path, start, "/", "end of file", "a record ended by '/'",
                         f"record starting {' '.join(buf[:3])}")


def _outside_quotes(line: str) -> str:
    out, quote = [], ""
    for ch in line:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        else:
            out.append(ch)
    return "".join(out)


def read_dyr(path: str | Path, unsupported: Literal["error", "ignore"] = "error"
             ) -> DynamicData:
    """Read a PSS/E ``.dyr`` file.

    Parameters
    ----------
    path : str or Path
        The file.
    unsupported : {'error', 'ignore'}, default 'error'
        ``'error'``: one :class:`ValueError` listing every unsupported model and where it is
        used (file, line, bus, id). ``'ignore'``: keep them in :attr:`DynamicData.ignored`.

    Returns
    -------
    DynamicData

    Raises
    ------
    ValueError
        A missing file, a malformed record (a parameter that is not a number, too few or too
        many parameters: the message names the file, line, model and parameter), or unsupported
        models (above).
    """
    if unsupported not in ("error", "ignore"):
        raise ValueError(f"read_dyr: field 'unsupported' = {unsupported!r}; accepted: "
                         "'error' or 'ignore'")
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"read_dyr: field 'path' = {str(path)!r}; accepted: an existing .dyr "
                         "file")
    records: list[DynamicRecord] = []
    unknown: list[UnsupportedModel] = []
    for no, toks in _records(path):
        if len(toks) < 3:
            raise file_error(path, no, ["IBUS", "MODEL", "ID"][len(toks)], None,
                             "a value (a record is IBUS 'MODEL' ID parameters /)")
        bus_f = parse_real(toks[0], path, no, "IBUS", "dynamic record")
        if bus_f != int(bus_f) or bus_f < 1:
            raise file_error(path, no, "IBUS", toks[0], "a bus number >= 1", "dynamic record")
        bus = int(bus_f)
        model = toks[1].strip().upper()
        uid = toks[2].strip()
        where = f"{model} at bus {bus} id {uid!r}"
        if model not in DYR_MODELS:
            unknown.append(UnsupportedModel(model, str(path), no, bus, uid))
            continue
        names = DYR_MODELS[model]
        vals = toks[3:]
        if len(vals) < len(names):
            raise file_error(path, no, names[len(vals)], None,
                             f"{len(names)} parameters ({', '.join(names)}); the record has "
                             f"{len(vals)}", where)
        if len(vals) > len(names):
            raise file_error(path, no, "parameters", " ".join(vals[len(names):]),
                             f"{len(names)} parameters ({', '.join(names)}); the record has "
                             f"{len(vals)}", where)
        kw: dict[str, float | int] = {}
        for name, text in zip(names, vals, strict=True):
            x = parse_real(text, path, no, name, where)
            if (model, name) in _ICONS:
                if x != int(x):
                    raise file_error(path, no, name, text, "an integer", where)
                kw[name] = int(x)
            else:
                kw[name] = x
        records.append(RECORD_TYPES[model](bus=bus, id=uid, path=str(path), line=no, **kw))
    if unknown and unsupported == "error":
        models = sorted({u.model for u in unknown})
        raise ValueError(f"{path.name}: unsupported dynamic model(s) {', '.join(models)} in "
                         f"{len(unknown)} record(s): {'; '.join(str(u) for u in unknown)} "
                         "(pass unsupported='ignore' to read the rest)")
    return DynamicData(str(path), tuple(records), tuple(unknown))
