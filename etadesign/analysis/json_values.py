"""JSON-serialisable values of the analysis results (non-finite numbers become ``None``).

Functions
---------
json_safe
    Convert nested results to values ``json.dumps`` accepts with ``allow_nan=False``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_safe"]


def json_safe(value: Any) -> Any:
    """Recursively convert ``value`` to JSON-serialisable Python objects.

    Mappings become ``dict`` with ``str`` keys, sequences and arrays become
    ``list``, numpy scalars become Python scalars, complex numbers become
    ``[real, imag]``, and non-finite floats (``inf``, ``nan``) become
    ``None``.

    Parameters
    ----------
    value : Any
        Nested structure of mappings, sequences, arrays, numbers, strings,
        booleans and ``None``.

    Returns
    -------
    Any
        A structure that ``json.dumps`` accepts with ``allow_nan=False``.

    Raises
    ------
    TypeError
        For objects of any other type.
    """
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, numbers.Complex):
        z = complex(value)
        return [json_safe(z.real), json_safe(z.imag)]
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [json_safe(v) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    raise TypeError(f"json_safe cannot convert an object of type {type(value).__name__}")
