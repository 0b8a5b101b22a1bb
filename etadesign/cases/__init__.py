"""Reference power-system cases: the WSCC 9-bus system in Python, built-in case files
(:data:`BUILTIN_CASES`) and :func:`load_case` for a name or a RAW/MATPOWER file."""

from .builtin import BUILTIN_CASES, LoadedCase, builtin_path, load_case
from .wscc9 import WSCC9_EXCITER, WSCC9_MACHINES, ExciterData, MachineData, wscc9

__all__ = ["BUILTIN_CASES", "WSCC9_EXCITER", "WSCC9_MACHINES", "ExciterData", "LoadedCase",
           "MachineData", "builtin_path", "load_case", "wscc9"]
