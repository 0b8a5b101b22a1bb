"""Built-in cases shipped as data files, and loading a case by name or path.

===============  =========================================  =======================================
name             case                                       files (``etadesign/cases/data``,
                                                            sources and licences in ``README.md``)
===============  =========================================  =======================================
``wscc9``        WSCC 3-machine 9-bus (:func:`wscc9`)       built in Python
``ieee39``       New England 39-bus, 10 machines            ``case39.m`` (MATPOWER), ``ieee39.dyr``
                                                            (GENROU data of the 10 machines)
``npcc140``      NPCC 140-bus, 48 machines (27 two-axis,    ``datanp48.m`` (PST format, Sandia
                 21 classical), 24 DC1 exciters             PSTess, MIT licence): network and
                                                            dynamic data in one file
``activsg2000``  synthetic Texas 2000-bus (ACTIVSg2000),    ``case_ACTIVSg2000.m`` (MATPOWER,
                 432 in-service units                       CC BY 4.0); machines by
                                                            :func:`classical_machine_data`
===============  =========================================  =======================================

:func:`load_case` accepts these names or a path to a PSS/E RAW (``.raw``), MATPOWER (``.m`` with
``mpc.`` statements) or PST (``.m`` with ``bus = [ ... ];``) file, optionally with a PSS/E
dynamic-data file (``.dyr``); a PST file carries its own dynamic data.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

from ..network.case import Case
from ..network.io_common import CaseFile
from ..network.io_dyr import DynamicData, read_dyr
from ..network.io_matpower import read_matpower
from ..network.io_psse import read_raw
from ..network.io_pst import PstDynamicData, read_pst, read_pst_dynamic
from .wscc9 import wscc9

__all__ = ["BUILTIN_CASES", "BUILTIN_DYR", "CASE_SUFFIXES", "CLASSICAL_RULE", "LoadedCase",
           "builtin_path", "case_format", "classical_machine_data", "load_case"]

#: Built-in case name -> data file in ``etadesign/cases/data`` (None: built in Python).
BUILTIN_CASES: dict[str, str | None] = {"wscc9": None, "ieee39": "case39.m",
                                        "npcc140": "datanp48.m",
                                        "activsg2000": "case_ACTIVSg2000.m"}
#: Built-in case name -> its shipped dynamic data (read by :func:`load_case` unless ``dyr``);
#: a ``.m`` entry is a PST file read by :func:`~etadesign.network.io_pst.read_pst_dynamic`.
BUILTIN_DYR: dict[str, str] = {"ieee39": "ieee39.dyr", "npcc140": "datanp48.m"}
#: File suffixes :func:`load_case` reads, and their reader (``.m``: MATPOWER or PST, by
#: :func:`case_format`).
CASE_SUFFIXES = {".raw": read_raw, ".m": read_matpower}
#: The classical-machine rule of a case without dynamic data (:func:`classical_machine_data`):
#: H and x'_d on each unit's own MVA base, no damping.
CLASSICAL_RULE: dict[str, float] = {"H_s": 4.0, "x_d_prime_pu": 0.3, "D_pu": 0.0}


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
    dynamic : DynamicData or PstDynamicData or None
        The dynamic data read from ``dyr`` (or a built-in case's shipped data, or a PST file's
        own), if any.
    """

    name: str
    case: Case
    case_file: CaseFile | None = None
    dynamic: DynamicData | PstDynamicData | None = None


def case_format(path: str | Path) -> str:
    """``'psse-raw'``, ``'matpower'`` or ``'pst'``: the format of a case file, by its suffix
    and, for ``.m``, by its statements (``mpc.<field> =`` is MATPOWER, ``bus = [`` is PST).

    Raises
    ------
    ValueError
        Another suffix, or a ``.m`` file with neither kind of statement.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".raw":
        return "psse-raw"
    if suffix != ".m":
        raise ValueError(f"case_format: field 'path' = {str(path)!r}; accepted: a file ending "
                         f"in {' or '.join(CASE_SUFFIXES)}")
    text = path.read_text(errors="replace")
    code = "\n".join(line.split("%", 1)[0] for line in text.splitlines())
    if re.search(r"^\s*mpc\.\w+\s*=", code, re.M):
        return "matpower"
    if re.search(r"^\s*bus\s*=\s*\[", code, re.M):
        return "pst"
    raise ValueError(f"case_format: {path.name}: neither a MATPOWER case ('mpc.bus = [...]') "
                     "nor a PST data file ('bus = [...];')")


_READERS = {"psse-raw": read_raw, "matpower": read_matpower, "pst": read_pst}


def classical_machine_data(case_file: CaseFile, *, h_s: float = CLASSICAL_RULE["H_s"],
                           x_d_prime_pu: float = CLASSICAL_RULE["x_d_prime_pu"],
                           d_pu: float = CLASSICAL_RULE["D_pu"],
                           sbase_mva: float | None = None) -> dict[str, dict[str, float]]:
    r"""Classical-machine data for every unit of a case without dynamic data.

    The rule (:data:`CLASSICAL_RULE`): on each unit's own MVA base (``mBase``/``MBASE``;
    the case base where the file gives none) :math:`H` = ``h_s`` (4 s), :math:`x'_d` =
    ``x_d_prime_pu`` (0.3 pu), :math:`D` = ``d_pu`` (0), converted to the system base with
    :math:`k = S_{mach}/S_{sys}`: :math:`H k`, :math:`x'_d/k`, :math:`D k`.  The values are
    typical of large thermal units: Kundur (*Power System Stability and Control*, 1994,
    table 3.2/3.3) gives H = 2.5-6 s for thermal units (4 s a common middle value) and
    :math:`x'_d` = 0.15-0.4 pu on the machine base; D = 0 leaves the damping to the network.

    Returns
    -------
    dict
        Unit name -> ``{"H", "x_d_prime", "D"}`` on the system base, as
        :func:`etadesign.plants.network_plant` takes for ``machine="classical"``.
    """
    for nm, val in (("h_s", h_s), ("x_d_prime_pu", x_d_prime_pu)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
            raise ValueError(f"classical_machine_data: field {nm!r} = {val!r}; accepted: a "
                             "finite number > 0")
    if not (isinstance(d_pu, (int, float)) and math.isfinite(d_pu) and d_pu >= 0):
        raise ValueError(f"classical_machine_data: field 'd_pu' = {d_pu!r}; accepted: a finite "
                         "number >= 0")
    sbase = case_file.case.base_mva if sbase_mva is None else sbase_mva
    out = {}
    for g in case_file.case.generators:
        mb = case_file.mbase_mva.get(g.name, 0.0)
        k = (mb if mb > 0 else sbase) / sbase
        out[g.name] = {"H": h_s * k, "x_d_prime": x_d_prime_pu / k, "D": d_pu * k}
    return out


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
        A name of :data:`BUILTIN_CASES` or a path ending in ``.raw`` or ``.m`` (MATPOWER or
        PST, :func:`case_format`).
    dyr : str or Path, optional
        PSS/E dynamic data (or a PST ``.m`` file's); every record must name an in-service
        generator of the case. A built-in case with shipped dynamic data (:data:`BUILTIN_DYR`)
        reads them by default, a PST file its own.
    original : bool, default False
        ``wscc9`` only: the all-machine system (see :func:`wscc9`).
    unsupported : {'error', 'ignore'}, default 'error'
        Passed to :func:`~etadesign.network.io_dyr.read_dyr` (or ``read_pst_dynamic``).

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
        path = builtin_path(case)
    else:
        path = Path(case)
        if path.suffix.lower() not in CASE_SUFFIXES:
            raise ValueError(f"load_case: field 'case' = {case!r}; accepted: one of "
                             f"{sorted(BUILTIN_CASES)} or a file ending in "
                             f"{' or '.join(CASE_SUFFIXES)}")
        if not path.is_file():
            raise ValueError(f"load_case: field 'case' = {case!r}: no such file")
    try:
        fmt = case_format(path)
    except ValueError as err:
        raise ValueError(f"load_case: field 'case' = {case!r}: {err}") from None
    cf = _READERS[fmt](path)
    dyn: DynamicData | PstDynamicData | None = None
    if dyr is None and case in BUILTIN_DYR:
        dyr = builtin_path(case, "dyr")
    elif dyr is None and fmt == "pst":
        dyr = path
    if dyr is not None:
        if Path(dyr).suffix.lower() == ".m":
            dyn = read_pst_dynamic(dyr, unsupported=unsupported)
        else:
            dyn = read_dyr(dyr, unsupported=unsupported)
        dyn.check_against(cf)
    return LoadedCase(case, cf.case, cf, dyn)
