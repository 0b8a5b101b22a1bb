"""The block, and its parameters on the system base, of a PSS/E dynamic (DYR) record.

==========  ===============================  ==========================================
DYR model   block                            parameters
==========  ===============================  ==========================================
GENROU      :func:`blocks.genrou.genrou_machine`  :func:`blocks.genrou.machine_values_from_dyr`
GENSAL      :func:`blocks.genrou.gensal_machine`  :func:`blocks.genrou.machine_values_from_dyr`
IEEEX1      :func:`blocks.exciters.ieeex1_exciter`  :func:`blocks.exciters.ieeex1_values`
IEEET1      :func:`blocks.exciters.ieeex1_exciter`  :func:`blocks.exciters.ieeet1_values`
SEXS        :func:`blocks.exciters.sexs_exciter`  :func:`blocks.exciters.sexs_values`
TGOV1       :func:`blocks.governors.tgov1`     :func:`blocks.governors.tgov1_values_from_dyr`
IEEEG1      :func:`blocks.governors.ieeeg1`    :func:`blocks.governors.ieeeg1_values`
==========  ===============================  ==========================================

Records are read by :func:`etadesign.network.read_dyr` (any object with the model as its
class name and ``params()`` works: :mod:`blocks` does not import :mod:`etadesign`).  GENCLS is
not here: its transient reactance is in the RAW generator record, not in the DYR record.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from blocks.exciters import (
    ieeet1_values,
    ieeex1_exciter,
    ieeex1_values,
    sexs_exciter,
    sexs_values,
)
from blocks.genrou import genrou_machine, gensal_machine, machine_values_from_dyr
from blocks.governors import ieeeg1, ieeeg1_values, tgov1, tgov1_values_from_dyr

__all__ = ["DYR_BLOCKS", "block_from_dyr"]

#: DYR model -> (block factory, its kind: 'machine', 'exciter' or 'governor').
DYR_BLOCKS: dict[str, tuple[Callable[..., Any], str]] = {
    "GENROU": (genrou_machine, "machine"), "GENSAL": (gensal_machine, "machine"),
    "IEEEX1": (ieeex1_exciter, "exciter"), "IEEET1": (ieeex1_exciter, "exciter"),
    "SEXS": (sexs_exciter, "exciter"), "TGOV1": (tgov1, "governor"),
    "IEEEG1": (ieeeg1, "governor"),
}


def block_from_dyr(record: Any, mbase_mva: float, sbase_mva: float = 100.0, *,
                   r_s: float = 0.0) -> tuple[Callable[..., Any], dict[str, Any]]:
    """``(factory, values)`` for a DYR record; ``factory(name=..., **values)`` builds the block.

    ``mbase_mva`` is the machine's base (the RAW generator record's MBASE), ``sbase_mva`` the
    system base; ``r_s`` the stator resistance on the machine base (machines only).  Exciter
    values need no conversion (module docstrings of the blocks).  The voltage set point of an
    exciter and the load reference of a governor are operating-point values: set them with
    :func:`blocks.exciters.ieeex1_setpoint`, :func:`blocks.exciters.sexs_setpoint`,
    :func:`blocks.governors.ieeeg1_setpoint` (TGOV1: ``P_ref`` equal to the mechanical power).
    """
    model = type(record).__name__
    if model not in DYR_BLOCKS:
        raise ValueError(f"block_from_dyr: record model {model!r}; accepted: "
                         f"{sorted(DYR_BLOCKS)}")
    fac = DYR_BLOCKS[model][0]
    if model in ("GENROU", "GENSAL"):
        return fac, machine_values_from_dyr(record, mbase_mva, sbase_mva, r_s=r_s)
    if model == "IEEEX1":
        return fac, ieeex1_values(record)
    if model == "IEEET1":
        return fac, ieeet1_values(record)
    if model == "SEXS":
        return fac, sexs_values(record)
    if model == "TGOV1":
        return fac, tgov1_values_from_dyr(record, mbase_mva, sbase_mva)
    return fac, ieeeg1_values(record, mbase_mva, sbase_mva)
