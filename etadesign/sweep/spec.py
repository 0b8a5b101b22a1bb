"""The TOML description of a sweep: study, case, parameter grid, seeds.

A spec file::

    study = "load_step_mu"          # a study of STUDIES, or "package.module:factory"
    case = "wscc9"                  # the study's case (load_step_mu: thevenin | wscc9)
    control = "eta"                 # the study's control (load_step_mu: eta | standard)
    seeds = 1                       # optional: N (seeds 0..N-1) or a list of ints >= 0
    name = "K_eta x i_max"          # optional label

    [options]                       # the study's own options
    t_final = 30.0
    t_mu = 5.0

    [grid]                          # run-time parameters, Cartesian product, first slowest
    "eta.K_eta" = [0.25, 0.5, 1.0]
    "limiter.i_max" = { start = 1.9, stop = 2.4, num = 6 }

Grid values are a non-empty list of finite numbers (or bools or strings), or an evenly
spaced range ``{start, stop, num}`` (``num`` >= 1 values, both ends included).  Without
``seeds`` each parameter set is one point with seed None.

The study names a factory ``factory(spec: SweepSpec) -> task`` (the task contract of
:mod:`etadesign.sweep`); it checks ``case``, ``control`` and ``options`` and raises a
ValueError naming the key, its value and the accepted values.  :data:`STUDIES` lists the
built-in names; any other study is given as ``"package.module:factory"``.
"""

from __future__ import annotations

import importlib
import math
import numbers
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from etadesign.sweep.runner import MAX_POINTS, grid_points

if sys.version_info >= (3, 11):
    import tomllib
else:                                                         # pragma: no cover - 3.10
    import tomli as tomllib

__all__ = ["STUDIES", "SweepSpec", "load_spec", "parse_spec", "option_number",
           "reject_unknown_options", "resolve_study"]

#: Built-in studies: name -> "module:factory".  ``noise`` is the stochastic study's hook:
#: its module provides ``sweep_task(spec)``.
STUDIES: dict[str, str] = {
    "load_step_mu": "etadesign.sweep.tasks:load_step_mu_task",
    "noise": "etadesign.studies.noise:sweep_task",
}
TOP_KEYS = ("study", "case", "control", "seeds", "name", "options", "grid")
#: The most seeds ``seeds = N`` may ask for.
MAX_SEEDS = 100_000


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep description (module docstring).

    Attributes
    ----------
    study : str
        Study name (:data:`STUDIES`) or ``"module:factory"``.
    case, control : str or None
        The study's case and control, as given (the study checks them).
    seeds : tuple of int or None
        The seeds of every parameter set (``(None,)`` without ``seeds``).
    grid : dict of str to tuple
        Parameter name -> values, in file order.
    options : dict
        The study's options, as given.
    name : str
        Label (default: the study's name).
    source : str
        Where the spec came from (a file name, or ``"<dict>"``), for messages.
    """

    study: str
    case: str | None = None
    control: str | None = None
    seeds: tuple[int | None, ...] = (None,)
    grid: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)
    options: Mapping[str, Any] = field(default_factory=dict)
    name: str = ""
    source: str = "<dict>"

    @property
    def owner(self) -> str:
        """The prefix of this spec's messages."""
        return f"sweep spec {self.source!r}"

    def points(self) -> list[dict[str, Any]]:
        """The grid's points for every seed (:func:`~etadesign.sweep.runner.grid_points`)."""
        return grid_points(self.grid, self.seeds)

    def task(self) -> Any:
        """The study's task for this spec (its factory checks case, control, options)."""
        return resolve_study(self.study, self.owner)(self)


def resolve_study(study: str, owner: str = "sweep spec") -> Any:
    """The factory of ``study``: a name of :data:`STUDIES` or ``"module:factory"``."""
    target = STUDIES.get(study, study)
    mod_name, sep, attr = target.partition(":")
    if not sep or not mod_name or not attr:
        raise ValueError(f"{owner}: study = {study!r} is not one of {sorted(STUDIES)} nor a "
                         "'package.module:factory' path")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as err:
        raise ValueError(f"{owner}: study = {study!r}: module {mod_name!r} cannot be "
                         f"imported ({err}); accepted: {sorted(STUDIES)} or an importable "
                         "'package.module:factory'") from None
    factory = getattr(mod, attr, None)
    if not callable(factory):
        raise ValueError(f"{owner}: study = {study!r}: {mod_name} has no factory {attr!r} "
                         "(factory(spec) -> task)")
    return factory


# --------------------------------------------------------------------------- checks
def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def option_number(spec: SweepSpec, name: str, default: float, *, low: float = -math.inf,
                  high: float = math.inf, low_open: bool = False, high_open: bool = False,
                  unit: str = "") -> float:
    """``spec.options[name]`` (or ``default``) checked to be a finite number in range.

    Raises
    ------
    TypeError, ValueError
        Naming ``options.<name>``, its value and the accepted range.
    """
    v = spec.options.get(name, default)
    rng = (f"{'(' if low_open or low == -math.inf else '['}{low:g}, {high:g}"
           f"{')' if high_open or high == math.inf else ']'}" + (f" {unit}" if unit else ""))
    if not _is_number(v):
        raise TypeError(f"{spec.owner}: options.{name} = {v!r} is not a number; accepted "
                        f"range {rng}")
    v = float(v)
    ok = math.isfinite(v) and (v > low if low_open else v >= low) \
        and (v < high if high_open else v <= high)
    if not ok:
        raise ValueError(f"{spec.owner}: options.{name} = {v!r} is outside the accepted "
                         f"range {rng}")
    return v


def reject_unknown_options(spec: SweepSpec, accepted: Sequence[str]) -> None:
    """Refuse any option of ``spec`` not in ``accepted`` (naming them and the accepted)."""
    bad = sorted(set(spec.options) - set(accepted))
    if bad:
        raise ValueError(f"{spec.owner}: unknown option(s) {bad} for study {spec.study!r}; "
                         f"accepted: {sorted(accepted)}")


def _grid_values(owner: str, name: str, v: Any) -> tuple[Any, ...]:
    where = f'grid."{name}"' if "." in name else f"grid.{name}"
    if isinstance(v, Mapping):
        keys = set(v)
        if keys != {"start", "stop", "num"}:
            raise ValueError(f"{owner}: {where} = {dict(v)!r}: a range needs exactly the keys "
                             "start, stop, num (or give a list of values)")
        start, stop, num = v["start"], v["stop"], v["num"]
        for k, x in (("start", start), ("stop", stop)):
            if not _is_number(x) or not math.isfinite(float(x)):
                raise ValueError(f"{owner}: {where}.{k} = {x!r} is not a finite number")
        if isinstance(num, bool) or not isinstance(num, numbers.Integral) \
                or not 1 <= num <= MAX_POINTS:
            raise ValueError(f"{owner}: {where}.num = {num!r} is outside the accepted range: "
                             f"an int in [1, {MAX_POINTS}]")
        if num == 1 and start != stop:
            raise ValueError(f"{owner}: {where}: num = 1 needs start == stop (got {start!r}, "
                             f"{stop!r})")
        return tuple(float(x) for x in np.linspace(float(start), float(stop), int(num)))
    if not isinstance(v, list) or not v:
        raise ValueError(f"{owner}: {where} = {v!r}; accepted: a non-empty list of values or "
                         "a range {start, stop, num}")
    out = []
    for x in v:
        if _is_number(x):
            if not math.isfinite(float(x)):
                raise ValueError(f"{owner}: {where} holds {x!r}; accepted: finite numbers")
            out.append(float(x))
        elif isinstance(x, (bool, str)):
            out.append(x)
        else:
            raise ValueError(f"{owner}: {where} holds {x!r} of type {type(x).__name__}; "
                             "accepted: numbers, bools or strings")
    if len(set(out)) != len(out):
        raise ValueError(f"{owner}: {where} = {v!r} repeats a value")
    return tuple(out)


def _seeds(owner: str, v: Any) -> tuple[int | None, ...]:
    if v is None:
        return (None,)
    if isinstance(v, bool):
        raise ValueError(f"{owner}: seeds = {v!r}; accepted: a count N in [1, {MAX_SEEDS}] "
                         "(seeds 0..N-1) or a non-empty list of distinct ints >= 0")
    if isinstance(v, numbers.Integral):
        if not 1 <= v <= MAX_SEEDS:
            raise ValueError(f"{owner}: seeds = {v!r} is outside the accepted range "
                             f"[1, {MAX_SEEDS}] (a count: seeds 0..N-1)")
        return tuple(range(int(v)))
    if isinstance(v, list) and v and all(isinstance(s, numbers.Integral)
                                         and not isinstance(s, bool) and 0 <= s < 2**63
                                         for s in v):
        if len(set(v)) != len(v):
            raise ValueError(f"{owner}: seeds = {v!r} repeats a seed")
        return tuple(int(s) for s in v)
    raise ValueError(f"{owner}: seeds = {v!r}; accepted: a count N in [1, {MAX_SEEDS}] "
                     "(seeds 0..N-1) or a non-empty list of distinct ints in [0, 2**63)")


def parse_spec(data: Mapping[str, Any], source: str = "<dict>") -> SweepSpec:
    """A :class:`SweepSpec` from the parsed TOML table ``data``, every field checked.

    Raises
    ------
    TypeError, ValueError
        Naming the key, its value and what is accepted (study names, ranges).
    """
    owner = f"sweep spec {source!r}"
    if not isinstance(data, Mapping):
        raise TypeError(f"{owner}: {data!r} is not a table")
    bad = [k for k in data if k not in TOP_KEYS]
    if bad:
        raise ValueError(f"{owner}: unknown key(s) {bad}; accepted: {list(TOP_KEYS)}")
    study = data.get("study")
    if not isinstance(study, str) or not study:
        raise ValueError(f"{owner}: study = {study!r}; accepted: one of {sorted(STUDIES)} or "
                         "'package.module:factory'")
    if study not in STUDIES and ":" not in study:
        raise ValueError(f"{owner}: study = {study!r} is not one of {sorted(STUDIES)} (or "
                         "give 'package.module:factory')")
    for k in ("case", "control", "name"):
        if k in data and (not isinstance(data[k], str) or not data[k]):
            raise ValueError(f"{owner}: {k} = {data[k]!r} is not a non-empty string")
    for k in ("options", "grid"):
        if k in data and not isinstance(data[k], Mapping):
            raise ValueError(f"{owner}: {k} = {data[k]!r} is not a table ([{k}])")
    seeds = _seeds(owner, data.get("seeds"))
    raw = data.get("grid", {})
    sizes = [v.get("num") if isinstance(v, Mapping) else v for v in raw.values()]
    sizes = [len(v) if isinstance(v, list) else v for v in sizes]
    if all(isinstance(k, int) and not isinstance(k, bool) and k >= 1 for k in sizes):
        n = math.prod(sizes) * len(seeds)      # counted before any range is made
        if n > MAX_POINTS:
            raise ValueError(f"{owner}: the grid and seeds make {n} points; accepted: at "
                             f"most {MAX_POINTS}")
    grid = {str(n): _grid_values(owner, str(n), v) for n, v in raw.items()}
    return SweepSpec(study=study, case=data.get("case"), control=data.get("control"),
                     seeds=seeds, grid=grid, options=dict(data.get("options", {})),
                     name=data.get("name", study), source=source)


def load_spec(path: str | os.PathLike) -> SweepSpec:
    """Read and check a TOML spec file (:func:`parse_spec`).

    Raises
    ------
    ValueError
        If the file cannot be read, is not TOML (line and column given), or a field is bad.
    """
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as err:
        raise ValueError(f"sweep spec {str(path)!r}: cannot be read "
                         f"({err.strerror or err})") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"sweep spec {str(path)!r}: not valid TOML ({err})") from None
    return parse_spec(data, source=str(path))
