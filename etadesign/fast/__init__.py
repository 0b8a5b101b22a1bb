"""Fast path: an interconnection of blocks compiled into one right-hand side.

:func:`compile_system` fuses a python-control interconnection of
:class:`blocks.core.Block` into a :class:`FusedSystem` (right-hand side,
outputs and analytic Jacobians generated from the block traces, compiled
with numba when available); :mod:`etadesign.fast.integrate` integrates it.
Compiled models and numba's machine code are cached on disk
(:mod:`etadesign.fast.cache`), so a later process only loads them.
"""

from etadesign.fast.compile import (
    BACKENDS,
    AlgebraicLoopError,
    CompileStats,
    EquilibriumError,
    FusedSystem,
    ParameterInfo,
    compile_system,
    model_key,
    numba_available,
    parameter_table,
)

__all__ = ["compile_system", "FusedSystem", "CompileStats", "AlgebraicLoopError", "BACKENDS",
           "numba_available", "model_key", "ParameterInfo", "parameter_table",
           "EquilibriumError"]
