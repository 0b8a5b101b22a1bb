"""What every study returns: a frozen result, read like the dict it holds, JSON by ``to_dict()``.

A study (:mod:`etadesign.studies`) computes; the report (:mod:`etadesign.report`) renders
its ``to_dict()``.  ``result["rows"]`` reads the field ``rows`` (the results are
:class:`collections.abc.Mapping` s over their fields), so code that took the study's dict
reads the result unchanged; fields cannot be reassigned.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar

__all__ = ["StudyRecord", "json_ready", "scenario_dict"]


def scenario_dict(scenario: Any) -> dict[str, Any]:
    """A scenario as JSON: ``name``, ``events`` (their descriptions), ``t_final_s``."""
    return {"name": scenario.name, "events": [e.describe() for e in scenario.events],
            "t_final_s": float(scenario.t_final)}


def json_ready(value: Any) -> Any:
    """Nested values with non-finite floats as None and complex numbers as [re, im]."""
    if isinstance(value, dict):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, complex):
        return [json_ready(value.real), json_ready(value.imag)]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return value


@dataclass(frozen=True)
class StudyRecord(Mapping):
    """Base of the studies' results: the fields, read by name as a mapping.

    Subclasses are frozen dataclasses; :meth:`to_dict` gives the JSON-ready numbers (a
    copy: editing it leaves the result as it was), without what is not JSON (responses).
    """

    def __getitem__(self, key: str) -> Any:
        if key not in self._names():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    def _names(self) -> tuple[str, ...]:
        return tuple(f.name for f in fields(self))

    #: Fields left out of :meth:`to_dict` (not JSON: time responses, scenarios).
    NOT_JSON: ClassVar[tuple[str, ...]] = ()

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready fields (a deep copy), in their order."""
        return {k: copy.deepcopy(getattr(self, k)) for k in self._names()
                if k not in self.NOT_JSON}
