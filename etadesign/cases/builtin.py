"""Built-in cases shipped as data files, and loading a case by name or path.

=========  ======================================  ============================================
name        case                                    files (``etadesign/cases/data``, ``README.md``)
=========  ======================================  ============================================
``wscc9``   WSCC 3-machine 9-bus (:func:`wscc9`)    built in Python
``ieee39``  New England 39-bus, 10 machines         ``case39.m`` (MATPOWER), ``ieee39.dyr``
                                                    (GENROU data of the 10 machines, 100 MVA)
=========  ======================================  ============================================

:func:`load_case` accepts these names or a path to a PSS/E RAW (``.raw``) or MATPOWER (``.m``)
file, optionally with a PSS/E dynamic-data file (``.dyr``).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

from ..network.case import Case
from ..network.io_common import CaseFile
from ..network.io_dyr import DynamicData, read_dyr
from ..network.io_matpower import read_matpower
from ..network.io_psse import read_raw
from .wscc9 import wscc9

__all__ = ["BUILTIN_CASES", "BUILTIN_DYR", "CASE_SUFFIXES", "LoadedCase", "builtin_path",
           "load_case"]

#: Built-in case name -> data file in ``etadesign/cases/data`` (None: built in Python).
BUILTIN_CASES: dict[str, str | None] = {"wscc9": None, "ieee39": "case39.m"}
#: Built-in case name -> its shipped dynamic data (read by :func:`load_case` unless ``dyr``).
BUILTIN_DYR: dict[str, str] = {"ieee39": "ieee39.dyr"}
#: File suffixes :func:`load_case` reads, and their reader.
CASE_SUFFIXES = {".raw": read_raw, ".m": read_matpower}


@dataclass(frozen=True)
class LoadedCase:
    """A case by name or file, with what its files carry.

    Attributes
    ----------
    name : str
        The built-in name, or the file path given.
    case : Case
        The validated network.
    case_file : CaseFile or None
        The file's record (stored solution, machine ids); None for a case built in Python.
    dynamic : DynamicData or None
        The dynamic data read from ``dyr``, if given.
    """

    name: str
    case: Case
    case_file: CaseFile | None = None
    dynamic: DynamicData | None = None


def builtin_path(name: str, kind: Literal["case", "dyr"] = "case") -> Path:
    """Path of a built-in case's data file, or of its dynamic data (``kind="dyr"``).

    Raises
    ------
    ValueError
        For an unknown name, a case built in Python, or a case without shipped dynamic data.
    """
    table = BUILTIN_CASES if kind == "case" else BUILTIN_DYR
    file = table.get(name) if kind in ("case", "dyr") else None
    if file is None:
        raise ValueError(f"builtin_path: field 'name' = {name!r} (kind {kind!r}); accepted: "
                         f"one of {[k for k, v in table.items() if v]}")
    return Path(str(resources.files("etadesign.cases") / "data" / file))


def load_case(case: str, dyr: str | Path | None = None, *, original: bool = False,
              unsupported: Literal["error", "ignore"] = "error") -> LoadedCase:
    """Load a built-in case by name, or a ``.raw``/``.m`` file, with optional ``.dyr`` data.

    Parameters
    ----------
    case : str
        A name of :data:`BUILTIN_CASES` or a path ending in ``.raw`` or ``.m``.
    dyr : str or Path, optional
        PSS/E dynamic data; every record must name an in-service generator of the case. A
        built-in case with shipped dynamic data (:data:`BUILTIN_DYR`) reads them by default.
    original : bool, default False
        ``wscc9`` only: the all-machine system (see :func:`wscc9`).
    unsupported : {'error', 'ignore'}, default 'error'
        Passed to :func:`~etadesign.network.io_dyr.read_dyr`.

    Raises
    ------
    ValueError
        An unknown name, a file that does not exist or has another suffix, a malformed file
        (naming file, line and field), or dynamic data that do not match the case.
    """
    if not isinstance(case, str) or not case.strip():
        raise ValueError(f"load_case: field 'case' = {case!r}; accepted: one of "
                         f"{sorted(BUILTIN_CASES)} or a .raw/.m file")
    if original and case != "wscc9":
        raise ValueError(f"load_case: field 'original' = True is only for case 'wscc9' "
                         f"(got {case!r})")
    if case == "wscc9":
        if dyr is not None:
            raise ValueError("load_case: field 'dyr' is for a case read from a file, not "
                             "'wscc9' (its machine data are etadesign.cases.WSCC9_MACHINES)")
        return LoadedCase(case, wscc9(original=original))
    if case in BUILTIN_CASES:
        cf = read_matpower(builtin_path(case)) if BUILTIN_CASES[case].endswith(".m") \
            else read_raw(builtin_path(case))
    else:
        path = Path(case)
        reader = CASE_SUFFIXES.get(path.suffix.lower())
        if reader is None:
            raise ValueError(f"load_case: field 'case' = {case!r}; accepted: one of "
                             f"{sorted(BUILTIN_CASES)} or a file ending in "
                             f"{' or '.join(CASE_SUFFIXES)}")
        if not path.is_file():
            raise ValueError(f"load_case: field 'case' = {case!r}: no such file")
        cf = reader(path)
    dyn = None
    if dyr is None and case in BUILTIN_DYR:
        dyr = builtin_path(case, "dyr")
    if dyr is not None:
        dyn = read_dyr(dyr, unsupported=unsupported)
        dyn.check_against(cf)
    return LoadedCase(case, cf.case, cf, dyn)
