r"""The symbolic closed loop of an interconnection of blocks, and its exact linearisation.

:class:`SymbolicInterconnect` rebuilds an ``InterconnectedSystem`` from its
subsystems' traced equations (``Block.trace``, parameter values
substituted): every subsystem input is replaced by the expression python-control
computes for it,

.. math::

    u_{sub} = M\,y_{sub} + B_{in}\,u_{ext},

with :math:`M` the ``connect_map`` and :math:`B_{in}` the ``input_map`` and each
output :math:`y_{sub}` by its traced expression :math:`g(x, u_{sub})`, in the
order the signals depend on each other (an algebraic loop is reported).  The
Jacobian of the resulting closed loop :math:`\dot x = F(x, u_{ext})` follows
from the chain rule of the subsystems' symbolic partial derivatives,

.. math::

    \frac{dF}{dx} = \frac{\partial f}{\partial x} + \frac{\partial f}{\partial u_{sub}}
    \frac{du_{sub}}{dx},\qquad
    \frac{du_{sub}}{dx} = M\left(\frac{\partial g}{\partial x}
    + \frac{\partial g}{\partial u_{sub}}\frac{du_{sub}}{dx}\right),

accumulated signal by signal in the same order: exact up to rounding, without
finite differences.  A loop can be broken at named subsystem inputs (they
become external inputs) to obtain a loop transfer function.

The small-signal checks (:mod:`etadesign.symbolic.smallsignal`) compare it with the
implemented interconnection.

Classes and functions
---------------------
SymbolicInterconnect
    The closed loop rebuilt from the subsystems' traces.
LinearModel
    A named linear model and its frequency response.
compile_block
    Values and exact Jacobian of expressions as one numerical function.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp
from sympy.logic.boolalg import BooleanAtom, BooleanFunction

__all__ = ["LinearModel", "SymbolicInterconnect", "compile_block"]


@dataclass
class LinearModel:
    """A linear model ``dx = A x + B u``, ``y = C x + D u`` with signal names."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: list[str]
    inputs: list[str]
    outputs: list[str]

    def frequency_response(self, omega: Iterable[float]) -> np.ndarray:
        """``G(j omega)`` as an array (noutputs, ninputs, len(omega))."""
        w = np.asarray(list(omega), dtype=float)
        n = self.A.shape[0]
        out = np.empty((self.C.shape[0], self.B.shape[1], w.size), dtype=complex)
        for k, wk in enumerate(w):
            out[:, :, k] = self.C @ np.linalg.solve(1j * wk * np.eye(n) - self.A, self.B) + self.D
        return out


class SymbolicInterconnect:
    """Symbolic closed loop of a python-control ``InterconnectedSystem`` of blocks.

    Parameters
    ----------
    sys : control.InterconnectedSystem
        Interconnection whose subsystems carry a ``trace`` (``blocks.core.Block``).
    cut : sequence of str
        Subsystem inputs (``"<subsystem>.<input>"``) to detach from the
        connection map; each becomes an external input named as given.

    Attributes
    ----------
    x : list of sympy.Symbol
        States, named as ``sys.state_labels``.
    u : list of sympy.Symbol
        External inputs (``sys.input_labels`` followed by the cut inputs).
    signals : dict
        Subsystem signal symbol -> expression in ``x``, ``u`` and earlier
        signals, in dependency order.
    f : list of sympy.Expr
        Right-hand side in the subsystem signal symbols (substitute
        ``signals`` in order, or call :meth:`substituted`, for ``F(x, u)``).
    """

    def __init__(self, sys: Any, cut: Sequence[str] = ()):
        self.sys = sys
        self.cut = list(cut)
        self.x: list[sp.Symbol] = []
        self._in_sym: list[sp.Symbol] = []
        self._out_sym: list[sp.Symbol] = []
        self._in_names: list[str] = []
        self._out_names: list[str] = []
        self._blocks = []          # (sys, state slice, input slice, output slice, f, g, xs, us)
        self.f: list[sp.Expr] = []
        xo = uo = yo = 0
        for s in sys.syslist:
            tr = getattr(s, "trace", None)
            if tr is None:
                raise TypeError(f"SymbolicInterconnect: subsystem {s.name!r} has no trace")
            xs = [sp.Symbol(f"{s.name}_{n}", real=True) for n in s.state_labels]
            us = [sp.Symbol(f"{s.name}__{n}", real=True) for n in s.input_labels]
            ys = [sp.Symbol(f"{s.name}__out__{n}", real=True) for n in s.output_labels]
            rep = dict(zip(tr.x, xs, strict=True))
            rep.update(zip(tr.u, us, strict=True))
            f = [sp.sympify(e).xreplace(rep) for e in tr.f]
            g = [sp.sympify(e).xreplace(rep) for e in tr.g]
            self._blocks.append((s, slice(xo, xo + s.nstates), slice(uo, uo + s.ninputs),
                                 slice(yo, yo + s.noutputs), f, g, xs, us))
            self.x += xs
            self.f += f
            self._in_sym += us
            self._out_sym += ys
            self._in_names += [f"{s.name}.{n}" for n in s.input_labels]
            self._out_names += [f"{s.name}.{n}" for n in s.output_labels]
            xo, uo, yo = xo + s.nstates, uo + s.ninputs, yo + s.noutputs
        if [str(v) for v in self.x] != list(sys.state_labels):
            raise ValueError("SymbolicInterconnect: state naming differs from the system's")
        unknown = sorted(set(self.cut) - set(self._in_names))
        if unknown:
            raise ValueError(f"SymbolicInterconnect: no subsystem inputs {unknown}")
        ext = [sp.Symbol(n, real=True) for n in sys.input_labels]
        cut_syms = [sp.Symbol(c.replace(".", "__cut__"), real=True) for c in self.cut]
        self.u = ext + cut_syms
        # input expressions from the connection and input maps
        M, Bin = np.asarray(sys.connect_map), np.asarray(sys.input_map)
        in_expr: dict[sp.Symbol, sp.Expr] = {}
        for i, usym in enumerate(self._in_sym):
            name = self._in_names[i]
            if name in self.cut:
                in_expr[usym] = cut_syms[self.cut.index(name)]
                continue
            e = sp.S(0)
            for jj in np.nonzero(M[i])[0]:
                e += _num(M[i, jj]) * self._out_sym[jj]
            for k in np.nonzero(Bin[i])[0]:
                e += _num(Bin[i, k]) * ext[k]
            in_expr[usym] = e
        out_expr: dict[sp.Symbol, sp.Expr] = {}
        for b in self._blocks:
            out_expr.update(zip(self._out_sym[b[3]], b[5], strict=True))
        self._expr = {**in_expr, **out_expr}
        self.signals = {s: self._expr[s] for s in self._order()}

    # -- structure -------------------------------------------------------------
    def _order(self) -> list[sp.Symbol]:
        """Signals sorted so that each depends only on earlier ones (DFS)."""
        sigs = set(self._expr)
        deps = {s: [d for d in e.free_symbols if d in sigs] for s, e in self._expr.items()}
        order: list[sp.Symbol] = []
        state: dict[sp.Symbol, int] = {}

        def visit(s: sp.Symbol, path: list[sp.Symbol]) -> None:
            st = state.get(s, 0)
            if st == 2:
                return
            if st == 1:
                loop = " -> ".join(str(p) for p in path[path.index(s):] + [s])
                raise RuntimeError(f"SymbolicInterconnect: algebraic loop {loop}")
            state[s] = 1
            for d in sorted(deps[s], key=str):
                visit(d, path + [s])
            state[s] = 2
            order.append(s)

        for s in sorted(sigs, key=str):
            visit(s, [])
        return order

    def signal(self, name: str) -> sp.Symbol:
        """Symbol of a subsystem output ``"<subsystem>.<output>"``."""
        return self._out_sym[self._out_names.index(name)]

    def substituted(self, exprs: Sequence[sp.Expr] | None = None) -> list[sp.Expr]:
        """``exprs`` (default :attr:`f`) with every signal substituted: functions of x, u."""
        full: dict[sp.Symbol, sp.Expr] = {}
        for s, e in self.signals.items():
            full[s] = e.xreplace(full)
        return [sp.sympify(e).xreplace(full) for e in (self.f if exprs is None else exprs)]

    # -- numerics --------------------------------------------------------------
    def _compiled(self) -> tuple[dict[sp.Symbol, tuple[Any, ...]], list[tuple[Any, ...]]]:
        """Per signal: how to evaluate it; per block: its compiled program."""
        if getattr(self, "_cache", None) is None:
            progs = [compile_block(b[6] + b[7], list(b[5]) + list(b[4])) for b in self._blocks]
            cache: dict[sp.Symbol, tuple[Any, ...]] = {}
            owner = {}
            for bi, b in enumerate(self._blocks):
                for k, ysym in enumerate(self._out_sym[b[3]]):
                    owner[ysym] = (bi, k)
            for sig, e in self.signals.items():
                if sig in owner:
                    cache[sig] = ("out", *owner[sig])
                else:
                    cache[sig] = ("in", [(a, float(e.coeff(a))) for a in
                                         sorted(e.free_symbols, key=str)])
            self._cache = (cache, progs)
        return self._cache

    def evaluate(self, x: Sequence[float], u: Sequence[float] | None = None,
                 jacobian: bool = False):
        """dx/dt and all subsystem signals at (x, u); with derivatives if ``jacobian``.

        Signals are evaluated in dependency order (a subsystem's program is
        run with the inputs known so far; an output never reads an input it
        does not depend on).  Returns ``(dxdt, values)`` or
        ``(dxdt, values, dF, dsig)``: ``dF`` is d(dx/dt)/d(x, u) and ``dsig``
        maps each signal to its total derivative (a row over x then u),
        accumulated by the chain rule from the subsystems' exact partial
        derivatives.
        """
        x = np.asarray(x, dtype=float)
        u = np.zeros(len(self.u)) if u is None else np.asarray(u, dtype=float)
        nxu = x.size + u.size
        val: dict[sp.Symbol, float] = dict(zip(self.x, x, strict=True))
        val.update(zip(self.u, u, strict=True))
        eye = np.eye(nxu)
        der: dict[sp.Symbol, np.ndarray] = {s: eye[k] for k, s in enumerate(self.x + self.u)}
        nan = float("nan")
        cache, progs = self._compiled()

        def chain(args: Sequence[sp.Symbol], row: Sequence[float]) -> np.ndarray:
            out = np.zeros(nxu)
            for a, d in zip(args, row, strict=True):
                if d != 0.0:
                    out += d * der[a]
            return out

        with np.errstate(invalid="ignore"):
            for sig, spec in cache.items():
                if spec[0] == "in":
                    val[sig] = float(sum(c * val[a] for a, c in spec[1]))
                    if jacobian:
                        der[sig] = sum((c * der[a] for a, c in spec[1]), np.zeros(nxu))
                    continue
                bi, k = spec[1], spec[2]
                b = self._blocks[bi]
                args = b[6] + b[7]
                vals, jac = progs[bi]([val.get(a, nan) for a in args])
                val[sig] = float(vals[k])
                if jacobian:
                    der[sig] = chain(args, jac[k])
        dx = np.zeros(x.size)
        dF = np.zeros((x.size, nxu))
        for bi, b in enumerate(self._blocks):
            if not b[4]:
                continue
            args = b[6] + b[7]
            vals, jac = progs[bi]([val[a] for a in args])
            ny = len(b[5])
            dx[b[1]] = vals[ny:]
            if jacobian:
                for r in range(len(b[4])):
                    dF[b[1].start + r] = chain(args, jac[ny + r])
        if jacobian:
            return dx, val, dF, der
        return dx, val

    def linearize(self, x0: Sequence[float], u0: Sequence[float] | None = None,
                  outputs: Sequence[str] = ()) -> LinearModel:
        """Exact (chain-rule) linearisation at (x0, u0); ``outputs`` are subsystem outputs."""
        dx, val, dF, der = self.evaluate(x0, u0, jacobian=True)
        nx = len(self.x)
        C = np.array([der[self.signal(o)][:nx] for o in outputs]).reshape(len(outputs), nx)
        D = np.array([der[self.signal(o)][nx:] for o in outputs]).reshape(len(outputs),
                                                                          len(self.u))
        return LinearModel(dF[:, :nx], dF[:, nx:], C, D, [str(s) for s in self.x],
                           [str(s) for s in self.u], list(outputs))


def _num(c: float) -> sp.Expr:
    return sp.Integer(int(c)) if float(c).is_integer() else sp.Float(c)


_PROGRAMS: dict[tuple[int, int], tuple[Any, Any]] = {}


def compile_block(args: Sequence[sp.Symbol], exprs: Sequence[sp.Expr]):
    r"""Values and exact Jacobian of ``exprs`` w.r.t. ``args`` as one numerical function.

    The expressions are reduced to common subexpressions (``sympy.cse``) and
    differentiated node by node in forward mode: for a node
    :math:`c_k = e_k(a, c_{<k})`, :math:`\nabla c_k = \sum_b \partial e_k/\partial b\,
    \nabla b`, with every partial derivative taken symbolically.  The result is
    the symbolic Jacobian of the expressions written over their shared
    subexpressions, which keeps it small where the expanded tree (a network
    solution repeated in every output) is not.  Returns ``fn(values) -> (f, J)``.
    """
    key = (id(exprs[0]) if exprs else 0, hash(tuple(exprs)))
    hit = _PROGRAMS.get(key)
    if hit is not None and hit[0] == (tuple(args), tuple(exprs)):
        return hit[1]
    args = list(args)
    reps, red = sp.cse(list(exprs), symbols=sp.numbered_symbols("_c"), list=True)
    pos = {a: k for k, a in enumerate(args)}
    grad: dict[sp.Symbol, dict[sp.Symbol, sp.Expr]] = {a: {a: sp.S.One} for a in args}
    prog: list[tuple[sp.Symbol, sp.Expr]] = []
    gsym = sp.numbered_symbols("_g")

    def gradient(e: sp.Expr) -> dict[sp.Symbol, sp.Expr]:
        gs: dict[sp.Symbol, sp.Expr] = {}
        if e.is_Relational or isinstance(e, (BooleanFunction, BooleanAtom)):
            return gs                                      # conditions carry no derivative
        for b in sorted(e.free_symbols & set(grad), key=str):
            db = sp.diff(e, b)
            if db == 0:
                continue
            for a, gb in grad[b].items():
                gs[a] = gs.get(a, sp.S.Zero) + db * gb
        return gs

    for sym, e in reps:
        prog.append((sym, e))
        grad[sym] = {}
        for a, ge in gradient(e).items():
            g = next(gsym)
            prog.append((g, ge))
            grad[sym][a] = g
    jac = []
    for r in red:
        row = [sp.S.Zero] * len(args)
        for a, ge in gradient(r).items():
            row[pos[a]] = ge
        jac.append(row)
    fn = sp.lambdify([args], [list(red), jac], modules="math", cse=lambda e: (prog, e))
    _PROGRAMS[key] = ((tuple(args), tuple(exprs)), fn)
    return fn

