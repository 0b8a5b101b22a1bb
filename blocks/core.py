"""The block definition: parameters declared once, equations written once.

Every block of the library is a :class:`BlockSpec`: named states, inputs and
outputs, a tuple of :class:`Param` declarations (default, unit, description,
accepted range) and two Python functions that write the block's equations,

    dynamics(x, u, p, m) -> {state: dx/dt}        output(x, u, p, m) -> {output: y}

where ``x``, ``u`` and ``p`` give the states, inputs and parameters by name
and ``m`` is the math namespace :mod:`blocks.ops`.  The functions are only
ever evaluated on sympy symbols: the trace is the single definition from
which every numerical form is generated,

* the python-control system (:class:`Block`, a ``NonlinearIOSystem`` whose
  update and output functions are ``sympy.lambdify`` of the trace, generated on
  their first call),
* the symbolic expressions used by the verification layer, with the
  parameters kept as symbols,
* any fused right-hand side and Jacobian of an interconnection of blocks.

No equation exists in a second, hand-written copy.
"""

from __future__ import annotations

import inspect
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np
import sympy as sp

from blocks import ops
from blocks.cx import Cx

__all__ = ["Param", "BlockSpec", "Block", "Cx", "Overlay", "factory", "check_choice",
           "check_ordered", "check_positive_int"]


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Param:
    """Declaration of one block parameter.

    Parameters
    ----------
    name : str
        Parameter name (a Python identifier).
    default : float or complex
        Default value.
    unit : str
        Unit ("s", "pu", "rad/s", "-", ...), shown in the generated docs.
    description : str
        One-line description.
    low, high : float
        Bounds of the accepted range (real parameters).
    low_open, high_open : bool
        Whether the bound itself is excluded.
    kind : {"real", "complex"}
        Real parameters must be finite real numbers in range; complex
        parameters must be finite, and nonzero when ``nonzero`` is set.
    nonzero : bool
        Reject zero (complex parameters such as admittances).
    """

    name: str
    default: float | complex
    unit: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    kind: str = "real"
    nonzero: bool = False

    def range_text(self) -> str:
        """The accepted range in interval notation."""
        if self.kind == "complex":
            return "finite complex, nonzero" if self.nonzero else "finite complex"
        lo = "(" if (self.low_open or math.isinf(self.low)) else "["
        hi = ")" if (self.high_open or math.isinf(self.high)) else "]"
        text = f"{lo}{_fmt(self.low)}, {_fmt(self.high)}{hi}"
        return text + (", nonzero" if self.nonzero else "")

    def validate(self, value: Any, owner: str) -> float | complex:
        """Return ``value`` as float/complex or raise a descriptive error."""
        where = f"{owner}: parameter {self.name!r}"
        accepted = f"accepted range {self.range_text()} {self.unit}".rstrip()
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Number):
            raise TypeError(
                f"{where} = {value!r} has type {type(value).__name__}; expected a "
                f"{'complex' if self.kind == 'complex' else 'real'} number ({accepted})"
            )
        if self.kind == "complex":
            z = complex(value)
            if not (math.isfinite(z.real) and math.isfinite(z.imag)):
                raise ValueError(f"{where} = {value!r} is not finite; {accepted}")
            if self.nonzero and z == 0:
                raise ValueError(f"{where} = {value!r} must be nonzero; {accepted}")
            return z
        if isinstance(value, numbers.Complex) and not isinstance(value, numbers.Real):
            if complex(value).imag != 0:
                raise TypeError(f"{where} = {value!r} is complex; expected a real number "
                                f"({accepted})")
            value = complex(value).real
        v = float(value)
        ok = math.isfinite(v)
        ok = ok and (v > self.low if self.low_open else v >= self.low)
        ok = ok and (v < self.high if self.high_open else v <= self.high)
        ok = ok and not (self.nonzero and v == 0.0)
        if not ok:
            raise ValueError(f"{where} = {value!r} is outside the {accepted}")
        return v


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:g}"


def check_choice(owner: str, name: str, value: Any, choices: Sequence[Any]) -> Any:
    """Validate a structural option against its accepted values."""
    if value not in choices:
        raise ValueError(f"{owner}: option {name!r} = {value!r} is not one of {list(choices)}")
    return value


def check_ordered(values: Mapping[str, Any], owner: str, low: str, high: str) -> None:
    """Cross-parameter rule ``values[low] <= values[high]`` (limits, bounds)."""
    lo, hi = values[low], values[high]
    if lo > hi:
        raise ValueError(f"{owner}: parameter {low!r} = {lo!r} exceeds {high!r} = {hi!r}; "
                         f"accepted: {low} <= {high}")


def check_positive_int(owner: str, name: str, value: Any, low: int = 1) -> int:
    """Validate an integer structural option ``value >= low``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{owner}: option {name!r} = {value!r} must be an integer >= {low}")
    if value < low:
        raise ValueError(f"{owner}: option {name!r} = {value!r} is outside the accepted range "
                         f"[{low}, inf)")
    return int(value)


# --------------------------------------------------------------------------- namespaces
class _Vars:
    """Attribute access to a block's symbols by name (states, inputs or params)."""

    def __init__(self, owner: str, kind: str, values: Mapping[str, Any]):
        object.__setattr__(self, "_owner", owner)
        object.__setattr__(self, "_kind", kind)
        object.__setattr__(self, "_values", dict(values))

    def __getattr__(self, name: str) -> Any:
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(f"{self._owner}: no {self._kind} named {name!r}") from None

    def cx(self, stem: str) -> Cx:
        """The complex signal ``stem_d + j stem_q``."""
        return Cx(getattr(self, stem + "_d"), getattr(self, stem + "_q"))


class Overlay:
    """A namespace (states, inputs or parameters) with some names replaced.

    Lets a block's equations run on another block's namespace with a few values substituted
    (a wrapped machine at another terminal voltage, the PLL's gains rescaled), so the wrapped
    equations are reused, not copied.
    """

    def __init__(self, base: Any, **values: Any) -> None:
        self._base, self._values = base, values

    def __getattr__(self, name: str) -> Any:
        if name in self._values:
            return self._values[name]
        return getattr(self._base, name)

    def cx(self, stem: str) -> Cx:
        """The complex signal ``stem_d + j stem_q``."""
        return Cx(getattr(self, stem + "_d"), getattr(self, stem + "_q"))


def _symbol(name: str) -> sp.Symbol:
    return sp.Symbol(name, real=True)


# --------------------------------------------------------------------------- block spec
@dataclass
class BlockSpec:
    """Single definition of a block: ports, parameters and equations.

    See the module docstring for the form of ``dynamics`` and ``output``.
    """

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    params: tuple[Param, ...]
    output: Callable[..., Mapping[str, Any]]
    dynamics: Callable[..., Mapping[str, Any]] | None = None
    init: Callable[..., Mapping[str, Any]] | None = None
    description: str = ""
    constants: Mapping[str, Any] = field(default_factory=dict)
    #: Cross-parameter rules the per-parameter ranges cannot express:
    #: ``check(values, owner)`` raises ``ValueError`` naming the parameters.
    check: Callable[[Mapping[str, Any], str], None] | None = None

    def __post_init__(self) -> None:
        names = list(self.states) + list(self.inputs)
        if len(set(names)) != len(names):
            raise ValueError(f"{self.name}: state and input names must be distinct: {names}")
        if len(set(self.outputs)) != len(self.outputs):
            raise ValueError(f"{self.name}: duplicate output names {self.outputs}")
        if self.states and self.dynamics is None:
            raise ValueError(f"{self.name}: states declared but no dynamics given")
        self._by_name = {p.name: p for p in self.params}

    # -- parameters -------------------------------------------------------
    def resolve(self, values: Mapping[str, Any], owner: str | None = None) -> dict[str, Any]:
        """Validated parameter values: defaults overridden by ``values``."""
        owner = owner or self.name
        unknown = sorted(set(values) - set(self._by_name))
        if unknown:
            raise TypeError(
                f"{owner}: unknown parameter(s) {unknown}; accepted: {sorted(self._by_name)}"
            )
        out = {}
        for p in self.params:
            out[p.name] = p.validate(values.get(p.name, p.default), owner)
        if self.check is not None:
            self.check(out, owner)
        return out

    # -- tracing ------------------------------------------------------------
    def symbols(self) -> tuple[list[sp.Symbol], list[sp.Symbol], dict[str, Any]]:
        """Sympy symbols of the states, inputs and parameters."""
        xs = [_symbol(n) for n in self.states]
        us = [_symbol(n) for n in self.inputs]
        ps: dict[str, Any] = {}
        for p in self.params:
            if p.kind == "complex":
                ps[p.name] = Cx(_symbol(p.name + "_re"), _symbol(p.name + "_im"))
            else:
                ps[p.name] = _symbol(p.name)
        return xs, us, ps

    def trace(self, params: Mapping[str, Any] | None = None) -> Trace:
        """Evaluate the equations on symbols.

        ``params=None`` keeps the parameters symbolic; otherwise the given
        (validated) values are substituted.
        """
        xs, us, psyms = self.symbols()
        if params is None:
            pvals: dict[str, Any] = dict(psyms)
        else:
            pvals = {k: (Cx.of(v) if isinstance(v, complex) else v) for k, v in params.items()}
        pvals.update(self.constants)
        xv = _Vars(self.name, "state", dict(zip(self.states, xs, strict=True)))
        uv = _Vars(self.name, "input", dict(zip(self.inputs, us, strict=True)))
        pv = _Vars(self.name, "parameter", pvals)
        f = self._collect("dynamics", self.states, self.dynamics, xv, uv, pv, ops) \
            if self.states else []
        g = self._collect("output", self.outputs, self.output, xv, uv, pv, ops)
        return Trace(xs, us, f, g, psyms)

    def _collect(self, what, names, fn, xv, uv, pv, ops) -> list[sp.Expr]:
        res = fn(xv, uv, pv, ops)
        if set(res) != set(names):
            raise ValueError(f"{self.name}: {what} returned {sorted(res)}, expected {list(names)}")
        return [sp.sympify(res[n]) for n in names]

    def build(self, name: str | None = None, **values: Any) -> Block:
        """Validate ``values`` and return the python-control system."""
        return Block(self, self.resolve(values, owner=name or self.name), name or self.name)

    def doc_tables(self) -> str:
        """Port and parameter tables (numpydoc 'Notes' text)."""
        rows = ["Ports", "-----", ""]
        rows.append("=========  " + " ".join(["=" * 24]))
        rows.append("kind       signals")
        rows.append("=========  " + " ".join(["=" * 24]))
        for kind, names in (("inputs", self.inputs), ("outputs", self.outputs),
                            ("states", self.states)):
            rows.append(f"{kind:<9}  {', '.join(names) if names else '(none)'}")
        rows.append("=========  " + " ".join(["=" * 24]))
        if self.params:
            rows += ["", "Block parameters", "----------------", ""]
            for p in self.params:
                rows.append(f"``{p.name}`` = {p.default!r} {p.unit}, range {p.range_text()}")
                rows.append(f"    {p.description}")
        return "\n".join(rows)


@dataclass
class Trace:
    """Symbols and expressions of a traced block."""

    x: list[sp.Symbol]
    u: list[sp.Symbol]
    f: list[sp.Expr]
    g: list[sp.Expr]
    p: dict[str, Any]


# --------------------------------------------------------------------------- the system
class Block(ct.NonlinearIOSystem):
    """A python-control nonlinear I/O system generated from a :class:`BlockSpec`.

    Attributes
    ----------
    spec : BlockSpec
        The definition the system was generated from.
    values : dict
        The validated parameter values.
    trace : Trace
        Symbolic states, inputs and the right-hand side / output expressions
        with the parameter values substituted.
    """

    def __init__(self, spec: BlockSpec, values: Mapping[str, Any], name: str):
        self.spec = spec
        self.values = dict(values)
        self._trace: Trace | None = None
        self._numeric: tuple[Callable | None, Callable] | None = None
        super().__init__(
            _Lazy(self, 0) if spec.states else None, _Lazy(self, 1),
            inputs=list(spec.inputs), outputs=list(spec.outputs),
            states=list(spec.states) if spec.states else None, name=name,
        )

    @property
    def trace(self) -> Trace:
        """The equations traced on symbols with the parameter values substituted.

        Traced on first use (a block compiled by :mod:`etadesign.fast` needs only its
        trace on parameter symbols, ``spec.trace(None)``).
        """
        if self._trace is None:
            self._trace = self.spec.trace(self.values)
        return self._trace

    def numeric(self) -> tuple[Callable | None, Callable]:
        """``(f, g)``: the update and output functions ``fn(x, u) -> list`` of the trace.

        ``sympy.lambdify`` of :attr:`trace` (``cse=True``, the ``math`` module), generated
        on the first call and kept; ``f`` is None for a block without states.  The
        python-control update and output functions call them, so a block that is only
        ever compiled never pays for them.
        """
        if self._numeric is None:
            tr = self.trace
            args = [tr.x, tr.u]
            f_num = sp.lambdify(args, tr.f, modules="math", cse=True) if self.spec.states \
                else None
            self._numeric = (f_num, sp.lambdify(args, tr.g, modules="math", cse=True))
        return self._numeric

    def set_parameters(self, **values: Any) -> dict[str, Any]:
        """Change parameter values in place (validated); returns the previous values.

        The update and output functions are regenerated from the spec (on their next
        call), so an interconnection holding this block sees the new values at once.
        (A fused right-hand side compiled earlier does not: compile it again.)
        """
        old = dict(self.values)
        new = self.spec.resolve({**self.values, **values}, owner=self.name)
        self.values = new
        self._trace = None
        self._numeric = None
        if self.spec.states:            # rebound, in case this block is a copy of another
            self.updfcn = _Lazy(self, 0)
        self.outfcn = _Lazy(self, 1)
        return {k: old[k] for k in values}

    def initial_state(self, u: Sequence[float]) -> np.ndarray | None:
        """Steady-state states for constant inputs ``u``, or None if the block has no rule.

        The rule (``spec.init``) solves dx/dt = 0 for the states given the
        inputs; free integrators (whose equilibrium any value satisfies) start
        at zero.  Closed-loop initialisation checks the result against the
        right-hand side, so a wrong rule cannot pass unnoticed.
        """
        if not self.spec.states:
            return np.zeros(0)
        if self.spec.init is None:
            return None
        uv = _Vars(self.name, "input", dict(zip(self.spec.inputs, map(float, u), strict=True)))
        pv = _Vars(self.name, "parameter", {**self.values, **self.spec.constants})
        res = self.spec.init(uv, pv)
        return np.array([float(res[n]) for n in self.spec.states])

    def evaluate(self, x: Sequence[float], u: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Right-hand side and outputs at ``(x, u)`` (time-invariant blocks)."""
        f, g = self.numeric()
        xv, uv = np.asarray(x, float), np.asarray(u, float)
        dx = np.array(f(xv, uv), dtype=float) if f is not None else np.zeros(0)
        return dx, np.array(g(xv, uv), dtype=float)


class _Lazy:
    """A python-control update (``which=0``) or output (``1``) function of a block:
    ``(t, x, u, params) -> array``, from :meth:`Block.numeric` (generated on first call)."""

    __slots__ = ("block", "which")

    def __init__(self, block: Block, which: int) -> None:
        self.block, self.which = block, which

    def __call__(self, t, x, u, params):  # noqa: ARG002 - python-control signature
        return np.array(self.block.numeric()[self.which](x, u), dtype=float)

    def __repr__(self) -> str:
        return f"<{('update', 'output')[self.which]} function of block {self.block.name!r}>"


# --------------------------------------------------------------------------- factories
def factory(make_spec: Callable[..., BlockSpec], *, options: Mapping[str, Any] | None = None):
    """Decorate a block factory: signature and docs generated from its spec.

    ``make_spec(**options)`` returns the block's spec for the given
    structural options.  The decorated factory accepts ``name``, the
    structural options and every declared parameter as keywords; its
    ``__signature__`` lists them with their defaults and its docstring gains
    the port and parameter tables, so each parameter is declared once.
    """
    options = dict(options or {})

    def decorate(fn: Callable) -> Callable:
        default_spec = make_spec(**options)
        default_name = default_spec.name

        def build(*args: Any, name: str | None = None, **kwargs: Any) -> Block:
            if args:
                raise TypeError(f"{default_name}: parameters must be given by keyword")
            opts = {k: kwargs.pop(k) for k in list(kwargs) if k in options}
            spec = make_spec(**{**options, **opts})
            return spec.build(name=name or spec.name, **kwargs)

        build.__name__ = fn.__name__
        build.__qualname__ = fn.__qualname__
        build.__module__ = fn.__module__
        build.__doc__ = (inspect.cleandoc(fn.__doc__ or "") + "\n\n" + default_spec.doc_tables())
        kw = inspect.Parameter.KEYWORD_ONLY
        sig = [inspect.Parameter("name", kw, default=None, annotation="str | None")]
        sig += [inspect.Parameter(k, kw, default=v) for k, v in options.items()]
        sig += [inspect.Parameter(p.name, kw, default=p.default) for p in default_spec.params]
        build.__signature__ = inspect.Signature(sig, return_annotation="Block")
        build.spec = make_spec
        return build

    return decorate
