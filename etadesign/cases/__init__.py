"""Reference power-system cases."""

from .wscc9 import WSCC9_EXCITER, WSCC9_MACHINES, ExciterData, MachineData, wscc9

__all__ = ["WSCC9_EXCITER", "WSCC9_MACHINES", "ExciterData", "MachineData", "wscc9"]
