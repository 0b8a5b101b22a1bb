"""Reference power-system cases: the WSCC 9-bus system in Python, built-in case files
(:data:`BUILTIN_CASES`: ``ieee39``, ``npcc140``, ``activsg2000``) and :func:`load_case` for a
name or a RAW/MATPOWER/PST file; :func:`classical_machine_data` for a case without dynamic
data, :func:`with_stored_q_limits` for the state a file's stored solution describes."""

from .builtin import BUILTIN_CASES, LoadedCase, builtin_path, classical_machine_data, load_case
from .stored import with_stored_q_limits
from .wscc9 import WSCC9_EXCITER, WSCC9_MACHINES, ExciterData, MachineData, wscc9

__all__ = ["BUILTIN_CASES", "WSCC9_EXCITER", "WSCC9_MACHINES", "ExciterData", "LoadedCase",
           "MachineData", "builtin_path", "classical_machine_data", "load_case", "wscc9",
           "with_stored_q_limits"]
