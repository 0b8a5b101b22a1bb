r"""Small-signal checks: the symbolic closed loop against the implemented interconnection.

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

Checks:

* ``smallsignal_jacobian``: symbolic A, B of the eta-controlled Thevenin closed
  loop at its equilibrium against central differences of ``cl.sys.dynamics``
  (and, for information, against ``control.linearize``'s forward differences);
* ``smallsignal_eta_path``: the eta path (estimator + law + wash-out +
  integrator), traced with symbolic parameters, has the closed-form transfer
  function :math:`\bar\imath_\eta = -K_\eta\bar Y\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}
  \bar v_k` whenever :math:`\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k)`;
* ``smallsignal_loop_tf``: the loop broken at the eta current reference:
  the symbolic model's :math:`C(sI-A)^{-1}B + D`, the reduced form
  :math:`G_\eta(s)P_{v_k}(s)` and ``control.frequency_response`` of the
  implemented broken loop agree at several frequencies;
* ``srf_pll_transfer``, ``rho_pll_transfer``: the estimators' closed-form
  small-signal transfer functions (the blocks' documented ones).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
import sympy as sp
from sympy.logic.boolalg import BooleanAtom, BooleanFunction

from blocks import ops
from blocks.estimators import cf_filter, rho_pll, srf_pll
from blocks.eta import eta_control
from etadesign.symbolic.checks import N_POINTS, SEED, Check, is_zero

__all__ = ["SymbolicInterconnect", "LinearModel", "eta_closed_loop", "central_jacobian",
           "smallsignal_jacobian", "smallsignal_eta_path", "smallsignal_loop_tf",
           "srf_pll_transfer", "rho_pll_transfer", "eta_path_tf", "SMALLSIGNAL",
           "FREQUENCIES"]

#: Frequencies (rad/s) of the frequency-response comparisons.
FREQUENCIES = np.array([0.05, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0])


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


# --------------------------------------------------------------------------- the closed loop
def eta_closed_loop(meters: bool = True):
    """The eta-controlled Thevenin closed loop of :mod:`etadesign.ibr` (defaults)."""
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants.thevenin import thevenin_plant
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), meters=meters)


def central_jacobian(fun, x0: np.ndarray, u0: np.ndarray, rel_step: float = 1e-4,
                     richardson: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """d fun/dx and d fun/du by central differences of ``fun(x, u)`` (a vector).

    Step ``h_i = rel_step * max(1, |z_i|)``; with ``richardson`` the
    combination ``(4 D(h/2) - D(h))/3`` removes the O(h^2) term, leaving
    O(h^4) truncation and O(eps/h) rounding.
    """
    def cd(z0: np.ndarray, f, h: float) -> np.ndarray:
        cols = []
        for i in range(z0.size):
            hi = h * max(1.0, abs(z0[i]))
            e = np.zeros(z0.size)
            e[i] = hi
            cols.append((np.asarray(f(z0 + e)) - np.asarray(f(z0 - e))) / (2 * hi))
        return np.array(cols).T

    def both(h):
        return (cd(x0, lambda z: fun(z, u0), h), cd(u0, lambda z: fun(x0, z), h))

    A1, B1 = both(rel_step)
    if not richardson:
        return A1, B1
    A2, B2 = both(rel_step / 2)
    return (4 * A2 - A1) / 3, (4 * B2 - B1) / 3


def _rel_rows(a: np.ndarray, b: np.ndarray) -> float:
    r"""Row-wise relative difference :math:`\max_i \max_j|a_{ij}-b_{ij}| / s_i`.

    :math:`s_i = \max(\max_j|a_{ij}|, \max_j|b_{ij}|, 10^{-9}\max_{kl}|a_{kl}|)`: each row
    (the gradient of one state derivative) is compared at its own scale, so
    exact zeros next to large entries are judged by the row's size.
    """
    row = np.maximum(np.max(np.abs(a), axis=1), np.max(np.abs(b), axis=1))
    scale = np.maximum(row, 1e-9 * max(float(np.max(np.abs(a))), 1e-300))
    return float(np.max(np.max(np.abs(a - b), axis=1) / scale))


def smallsignal_jacobian(cl: Any = None) -> Check:
    r"""9. Symbolic Jacobian of the eta closed loop = numerical linearisation of ``cl.sys``."""
    cl = cl or eta_closed_loop()
    sym = SymbolicInterconnect(cl.sys)
    # the substitution reproduces the implemented right-hand side
    rng = np.random.default_rng(SEED)
    rhs_res = 0.0
    for _ in range(20):
        x = cl.x0 + 1e-3 * rng.standard_normal(cl.x0.size) * np.maximum(1, np.abs(cl.x0))
        u = 1e-2 * rng.standard_normal(cl.u0.size)
        a, b = sym.evaluate(x, u)[0], cl.sys.dynamics(0.0, x, u)
        rhs_res = max(rhs_res, float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))))
    lm = sym.linearize(cl.x0, cl.u0)
    A_c, B_c = central_jacobian(lambda x, u: cl.sys.dynamics(0.0, x, u), cl.x0, cl.u0)
    rel_a, rel_b = _rel_rows(lm.A, A_c), _rel_rows(lm.B, B_c)
    fwd = ct.linearize(cl.sys, cl.x0, cl.u0)
    rel_fwd = _rel_rows(lm.A, fwd.A)
    tol = 1e-6
    res = max(rel_a, rel_b)
    eig = np.linalg.eigvals(lm.A)
    n_zero = int(np.sum(np.abs(eig) < 1e-5))
    em = eig[(np.abs(eig.imag) > 1.0)]
    em = em[np.argmax(em.real)] if em.size else complex("nan")
    return Check(
        "smallsignal_jacobian",
        r"\frac{\partial F}{\partial x}\Big|_{x_0}\ \text{(symbolic, substituted interconnection)}"
        r" = A\ \text{(central differences of the implemented system)}",
        bool(res <= tol and rhs_res <= 1e-12), res,
        f"eta-controlled Thevenin closed loop, {len(sym.x)} states, {len(sym.signals)} "
        "signals substituted along connect_map/input_map. F(x, u) of the substitution vs "
        f"cl.sys.dynamics at 20 points near x0: {rhs_res:.2g}. Jacobian: row-wise relative "
        "difference (each row at its own scale) against Richardson-extrapolated central "
        f"differences (relative step 1e-4): A {rel_a:.2g}, B {rel_b:.2g}, tolerance {tol:g}; "
        f"control.linearize (forward differences, eps 1e-6) differs by {rel_fwd:.2g}. "
        f"Eigenvalues: {n_zero} at 0 (|lambda| < 1e-5), expected from the structure: "
        "rotating the grid angle with every network-frame state is a symmetry; "
        "w - i_eta/(K_eta T_wo) is conserved by the wash-out + integrator realisation "
        "(inside the circle); the voltage-PI integrator and the q-axis eta integrator act on "
        f"the same reference. Least damped oscillatory mode {em.real:.4g} +/- "
        f"{abs(em.imag):.4g}j 1/s.",
        True, tol, None, extra={"A": lm.A, "A_central": A_c, "A_forward": fwd.A})


# --------------------------------------------------------------------------- eta path
def eta_path_tf(s: Any, K_eta: Any, T_wo: Any, T_m: Any, Y: complex | sp.Expr) -> Any:
    r"""Closed form :math:`G_\eta(s) = -K_\eta\bar Y\,\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}`
    (complex gain from :math:`\bar v_k` to :math:`\bar\imath_\eta`)."""
    return -K_eta * Y * s * T_wo / ((1 + s * T_wo) * (1 + s * T_m))


def _complex_as_real(z: Any) -> np.ndarray:
    """2x2 real matrix of multiplication by the complex number z."""
    return np.array([[z.real, -z.imag], [z.imag, z.real]])


def smallsignal_eta_path() -> Check:
    r"""9. The eta path's transfer function, traced with symbolic parameters.

    Estimator ``cf_filter`` on :math:`\bar v_k`, known-admittance law with
    :math:`\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k)`,
    :math:`\bar\eta^{ref} = \jmath\omega_o = \jmath\omega_{dq}`, wash-out and
    integrator, linearised at a general operating point
    :math:`(\bar v_{h0}, \bar v_{k0})`:
    :math:`\bar\imath_\eta = -K_\eta\bar Y\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}\bar v_k`,
    independent of :math:`\bar v_h`.
    """
    eta_spec, cf_spec = eta_control.spec(1, 0, "known"), cf_filter.spec()
    te, tc = eta_spec.trace(), cf_spec.trace()
    ue = dict(zip(eta_spec.inputs, te.u, strict=True))
    uc = dict(zip(cf_spec.inputs, tc.u, strict=True))
    wo = tc.p["omega_o"]
    Y = te.p["Y"]
    vkd, vkq, vhd, vhq = sp.symbols("v_k_d v_k_q v_h_d v_h_q", real=True)
    gc = dict(zip(cf_spec.outputs, tc.g, strict=True))
    rep_c = {uc["v_d"]: vkd, uc["v_q"]: vkq}
    ih = (Y.d * (vhd - vkd) - Y.q * (vhq - vkq), Y.d * (vhq - vkq) + Y.q * (vhd - vkd))
    rep_e = {ue["v_h_d"]: vhd, ue["v_h_q"]: vhq, ue["v_k_d"]: vkd, ue["v_k_q"]: vkq,
             ue["i_hk_d"]: ih[0], ue["i_hk_q"]: ih[1],
             ue["rho_k"]: gc["rho"].xreplace(rep_c), ue["omega_k"]: gc["omega"].xreplace(rep_c),
             ue["i_wu_d"]: 0, ue["i_wu_q"]: 0,
             te.p["rho_ref"]: 0, te.p["omega_ref"]: wo, te.p["omega_dq"]: wo,
             te.p["Y_sh"].d: 0, te.p["Y_sh"].q: 0}
    xs = list(te.x) + list(tc.x)
    F = [e.xreplace(rep_e) for e in te.f] + [e.xreplace(rep_c) for e in tc.f]
    F = [_drop_eps(e) for e in F]
    inputs = [vkd, vkq, vhd, vhq]
    # operating point: filter at rest (z = v_k0), wash-out state at the law value (zero)
    x0s, u0s = sp.symbols("w_d0 w_q0 i_eta_d0 i_eta_q0", real=True), \
        sp.symbols("v_k0_d v_k0_q v_h0_d v_h0_q", real=True)
    op = dict(zip(inputs, u0s, strict=True))
    op.update({tc.x[0]: u0s[0], tc.x[1]: u0s[1], te.x[0]: 0, te.x[1]: 0,
               te.x[2]: x0s[2], te.x[3]: x0s[3]})
    Fm = sp.Matrix(F)
    A = Fm.jacobian(xs).xreplace(op)
    B = Fm.jacobian(inputs).xreplace(op)
    A, B = A.applyfunc(sp.cancel), B.applyfunc(sp.cancel)
    s = sp.Symbol("s")
    Cm = sp.zeros(2, len(xs))
    Cm[0, 2] = Cm[1, 3] = 1                       # outputs i_eta_d, i_eta_q (states)
    G = (Cm * (s * sp.eye(len(xs)) - A).LUsolve(B)).applyfunc(sp.cancel)
    g = eta_path_tf(s, te.p["K_eta"], te.p["T_wo"], tc.p["T_m"], 1)
    target = sp.Matrix([[g * Y.d, -g * Y.q, 0, 0], [g * Y.q, g * Y.d, 0, 0]])
    diff = (G - target).applyfunc(sp.cancel)
    proven = is_zero(list(diff))
    # numeric: at random frequencies, parameters and operating points
    syms = sorted(set().union(*(e.free_symbols for e in G)) - {s}, key=str)
    fG = sp.lambdify([s] + syms, G, modules="numpy")
    fT = sp.lambdify([s] + syms, target, modules="numpy")
    rng = np.random.default_rng(SEED)
    res = 0.0
    for _ in range(N_POINTS // 4):
        vals = [rng.uniform(0.5, 2.0) if str(v) in ("K_eta", "v_k0_d", "v_h0_d") else
                rng.uniform(1.0, 100.0) if str(v) == "T_wo" else
                rng.uniform(1e-3, 0.05) if str(v) == "T_m" else
                rng.uniform(300.0, 400.0) if str(v) == "omega_o" else
                rng.uniform(-20.0, 20.0) if str(v).startswith("Y") else rng.uniform(-0.3, 0.3)
                for v in syms]
        sv = 1j * 10 ** rng.uniform(-2, 3)
        a, b = np.array(fG(sv, *vals), dtype=complex), np.array(fT(sv, *vals), dtype=complex)
        res = max(res, float(np.max(np.abs(a - b)) / max(1e-300, np.max(np.abs(b)))))
    return Check(
        "smallsignal_eta_path",
        r"\bar\imath_\eta(s) = -K_\eta\bar Y\,\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}\,\bar v_k(s)"
        r"\quad(\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k))",
        bool(proven and res <= 1e-9), res,
        "blocks.eta (known, local) and blocks.estimators.cf_filter traced with symbolic "
        "parameters, composed, linearised symbolically at a general operating point "
        "(regularisation 1e-24 dropped) and solved for C (sI - A)^-1 B: "
        f"{'equals' if proven else 'DIFFERS from'} the closed form (v_h column zero); "
        f"numeric at {N_POINTS // 4} random (s, parameters, operating point).",
        True, 1e-9, proven)


def _drop_eps(e: sp.Expr) -> sp.Expr:
    return e.xreplace({sp.Float(ops.EPS2): 0})


# --------------------------------------------------------------------------- loop TF
def _broken_loop(cl: Any, cut: Sequence[str], outputs: Sequence[str]):
    """The implemented interconnection with ``cut`` inputs detached (python-control)."""
    sys = cl.sys
    M = np.asarray(sys.connect_map)
    in_names, out_names = [], []
    for s in sys.syslist:
        in_names += [f"{s.name}.{n}" for n in s.input_labels]
        out_names += [f"{s.name}.{n}" for n in s.output_labels]
    conns = [[in_names[i], out_names[j]] for i, j in zip(*np.nonzero(M), strict=True)
             if in_names[i] not in cut]
    gains = [M[i, j] for i, j in zip(*np.nonzero(M), strict=True) if in_names[i] not in cut]
    if any(g != 1 for g in gains):
        raise ValueError("_broken_loop: only unit-gain connections are supported")
    ext_in = []
    for k in range(sys.ninputs):
        rows = np.nonzero(np.asarray(sys.input_map)[:, k])[0]
        ext_in.append(in_names[rows[0]])
    return ct.interconnect(
        sys.syslist, connections=conns, inplist=ext_in + list(cut),
        inputs=list(sys.input_labels) + [c.replace(".", "__cut__") for c in cut],
        outlist=list(outputs), outputs=[o.replace(".", "__") for o in outputs],
        check_unused=False, name="broken_loop")


def smallsignal_loop_tf(cl: Any = None) -> Check:
    r"""9. The loop broken at the eta current reference: three ways to the same L(s).

    Cut: the eta current reference entering the converter reference
    (``rot_eta.x_d``, ``rot_eta.x_q``).  Return: ``eta.i_eta``.  Compared at
    :data:`FREQUENCIES`:

    * symbolic linear model (chain rule): :math:`C(j\omega I - A)^{-1}B + D`;
    * reduced form :math:`G_\eta(j\omega)\,P_{v_k}(j\omega)`, with the closed-form eta
      path (:func:`eta_path_tf`) and :math:`P_{v_k}` the response of the bus-k voltage;
    * ``control.frequency_response`` of ``control.linearize`` of the implemented
      broken interconnection (forward differences, hence the looser tolerance), and
      of its central-difference linearisation.
    """
    cl = cl or eta_closed_loop()
    cut = ["rot_eta.x_d", "rot_eta.x_q"]
    outs = ["eta.i_eta_d", "eta.i_eta_q", "plant.v_k_d", "plant.v_k_q"]
    sym = SymbolicInterconnect(cl.sys, cut=cut)
    u0 = np.concatenate([cl.u0, np.zeros(len(cut))])
    lm = sym.linearize(cl.x0, u0, outputs=outs)
    G_sym = lm.frequency_response(FREQUENCIES)[:, len(cl.u0):, :]          # (4, 2, nw)
    broken = _broken_loop(cl, cut, outs)
    lin = ct.linearize(broken, cl.x0, u0, eps=1e-7)
    fr = ct.frequency_response(lin, FREQUENCIES)
    G_num = np.asarray(fr.complex)[:, len(cl.u0):, :]
    A_c, B_c = central_jacobian(lambda x, u: broken.dynamics(0.0, x, u), cl.x0, u0)
    C_c, D_c = central_jacobian(lambda x, u: broken.output(0.0, x, u), cl.x0, u0)
    fr_c = ct.frequency_response(ct.ss(A_c, B_c, C_c, D_c), FREQUENCIES)
    G_cen = np.asarray(fr_c.complex)[:, len(cl.u0):, :]
    eta = cl.sys.syslist[[s.name for s in cl.sys.syslist].index("eta")]
    est_k = cl.sys.syslist[[s.name for s in cl.sys.syslist].index("est_k")]
    pv = eta.values
    red = np.empty((2, 2, FREQUENCIES.size), dtype=complex)
    for k, w in enumerate(FREQUENCIES):
        g = eta_path_tf(1j * w, pv["K_eta"], pv["T_wo"], est_k.values["T_m"], 1.0)
        Yr = _complex_as_real(complex(pv["Y"]))
        red[:, :, k] = g * Yr @ G_sym[2:4, :, k]
    loop_sym, loop_num = G_sym[:2], G_num[:2]

    r_num = max(float(np.max(np.abs(loop_sym[:, :, k] - loop_num[:, :, k]))
                      / np.max(np.abs(loop_num[:, :, k]))) for k in range(FREQUENCIES.size))
    r_cen = max(float(np.max(np.abs(loop_sym[:, :, k] - G_cen[:2, :, k]))
                      / np.max(np.abs(G_cen[:2, :, k]))) for k in range(FREQUENCIES.size))
    r_red = max(float(np.max(np.abs(loop_sym[:, :, k] - red[:, :, k]))
                      / np.max(np.abs(loop_sym[:, :, k]))) for k in range(FREQUENCIES.size))
    tol_num, tol_cen, tol_red = 1e-5, 1e-7, 1e-9
    mags = ", ".join(f"{w:g}: {np.max(np.abs(loop_sym[:, :, k])):.3g}"
                     for k, w in enumerate(FREQUENCIES))
    return Check(
        "smallsignal_loop_tf",
        r"L(j\omega) = C(j\omega I - A)^{-1}B + D = G_\eta(j\omega)P_{v_k}(j\omega)"
        r" = \text{frequency\_response(linearize(broken loop))}",
        bool(r_num <= tol_num and r_cen <= tol_cen and r_red <= tol_red),
        max(r_num, r_cen, r_red),
        f"loop broken at rot_eta.x (the eta current reference), returned at eta.i_eta; "
        f"{FREQUENCIES.size} frequencies {FREQUENCIES.min():g}..{FREQUENCIES.max():g} rad/s. "
        f"Symbolic model vs control.frequency_response of control.linearize (forward "
        f"differences, eps 1e-7): {r_num:.2g} (tolerance {tol_num:g}, set by the forward "
        f"differences); against control.frequency_response of a central-difference "
        f"(Richardson) linearisation of the same system: {r_cen:.2g} (tolerance "
        f"{tol_cen:g}: (j omega I - A) is ill-conditioned near the zero eigenvalues at the "
        f"lowest frequencies); symbolic model vs the reduced closed form G_eta P_vk: {r_red:.2g} "
        f"(tolerance {tol_red:g}). max|L| per frequency: {mags}.",
        True, max(tol_num, tol_red), None,
        extra={"omega": FREQUENCIES, "L_sym": loop_sym, "L_num": loop_num, "L_reduced": red})


# --------------------------------------------------------------------------- estimators
def _siso_tf(f: list[sp.Expr], g: sp.Expr, xs: list[sp.Symbol], u: sp.Symbol,
             op: dict, s: sp.Symbol) -> sp.Expr:
    F = sp.Matrix(f)
    A = F.jacobian(xs).xreplace(op).applyfunc(sp.simplify)
    B = F.jacobian([u]).xreplace(op).applyfunc(sp.simplify)
    C = sp.Matrix([g]).jacobian(xs).xreplace(op).applyfunc(sp.simplify)
    D = sp.Matrix([g]).jacobian([u]).xreplace(op).applyfunc(sp.simplify)
    return sp.cancel((C * (s * sp.eye(len(xs)) - A).LUsolve(B) + D)[0, 0])


def _tf_check(name: str, statement: str, G: sp.Expr, target: sp.Expr, s: sp.Symbol,
              ranges: dict[str, tuple[float, float]], detail: str) -> Check:
    proven = is_zero(sp.cancel(G - target))
    syms = sorted((G.free_symbols | target.free_symbols) - {s}, key=str)
    fG, fT = (sp.lambdify([s] + syms, e, modules="numpy") for e in (G, target))
    rng = np.random.default_rng(SEED)
    n = N_POINTS
    vals = [rng.uniform(*ranges.get(str(v), (0.5, 2.0)), n) for v in syms]
    sv = 1j * 10 ** rng.uniform(-2, 3, n)
    a, b = np.asarray(fG(sv, *vals)), np.asarray(fT(sv, *vals))
    res = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))
    return Check(name, statement, bool(proven and res <= 1e-9), res,
                 detail + f" sympy: {'equal' if proven else 'NOT equal'}; numeric at {n} "
                 "random (j omega, parameters).", True, 1e-9, proven)


def srf_pll_transfer() -> Check:
    r"""SRF-PLL: :math:`\hat\omega/\omega_v = \omega_o(K_Ps + K_I)/(s^2 + \omega_oK_Ps +
    \omega_oK_I)`, from the block's traced equations."""
    spec = srf_pll.spec()
    tr = spec.trace()
    x = dict(zip(spec.states, tr.x, strict=True))
    u = dict(zip(spec.inputs, tr.u, strict=True))
    V, th_v = sp.Symbol("V", positive=True), sp.Symbol("theta_v", real=True)
    rep = {u["v_d"]: V * sp.cos(th_v), u["v_q"]: V * sp.sin(th_v)}
    f = [_drop_eps(e.xreplace(rep)) for e in tr.f]
    g = _drop_eps(tr.g[spec.outputs.index("omega")].xreplace(rep))
    th0 = sp.Symbol("theta_0", real=True)
    s = sp.Symbol("s")
    op = {th_v: th0, x["theta"]: th0, x["xi_w"]: 0}
    G_theta = _siso_tf(f, g, [x["theta"], x["xi_w"]], th_v, op, s)
    G = sp.cancel(G_theta / s)            # input omega_v - omega_o = s theta_v
    wo, Kp, Ki = tr.p["omega_o"], tr.p["Kp_w"], tr.p["Ki_w"]
    target = wo * (Kp * s + Ki) / (s**2 + wo * Kp * s + wo * Ki)
    return _tf_check("srf_pll_transfer",
                     r"\frac{\hat\omega}{\omega_v} = \frac{\omega_o(K_Ps + K_I)}{s^2 + "
                     r"\omega_oK_Ps + \omega_oK_I}", G, target, s,
                     {"omega_o": (300.0, 400.0), "Kp_w": (0.01, 1.0), "Ki_w": (0.01, 1.0)},
                     "blocks.estimators.srf_pll traced with symbolic parameters, input "
                     "v = V exp(j theta_v), linearised at lock.")


def rho_pll_transfer() -> Check:
    r"""rho loop: :math:`\hat\rho/\rho = (K_Ps + K_I)/(s^2 + K_Ps + K_I)`, traced block."""
    spec = rho_pll.spec()
    tr = spec.trace()
    x = dict(zip(spec.states, tr.x, strict=True))
    u = dict(zip(spec.inputs, tr.u, strict=True))
    lv, th = sp.Symbol("ell_v", real=True), sp.Symbol("theta_v", real=True)
    rep = {u["v_d"]: sp.exp(lv) * sp.cos(th), u["v_q"]: sp.exp(lv) * sp.sin(th)}
    f = [sp.simplify(_drop_eps(e.xreplace(rep))) for e in tr.f]
    g = sp.simplify(_drop_eps(tr.g[0].xreplace(rep)))
    l0 = sp.Symbol("ell_0", real=True)
    s = sp.Symbol("s")
    G_l = _siso_tf(f, g, [x["ell"], x["xi_r"]], lv, {lv: l0, x["ell"]: l0, x["xi_r"]: 0}, s)
    G = sp.cancel(G_l / s)                # rho = s ln|v|
    Kp, Ki = tr.p["Kp_r"], tr.p["Ki_r"]
    target = (Kp * s + Ki) / (s**2 + Kp * s + Ki)
    return _tf_check("rho_pll_transfer",
                     r"\frac{\hat\rho}{\rho} = \frac{K_Ps + K_I}{s^2 + K_Ps + K_I}", G, target, s,
                     {"Kp_r": (10.0, 500.0), "Ki_r": (10.0, 1000.0)},
                     "blocks.estimators.rho_pll traced with symbolic parameters, input "
                     "ln|v|, linearised at rest.")


#: The small-signal check functions (those taking the closed loop accept it as argument).
SMALLSIGNAL = (smallsignal_jacobian, smallsignal_eta_path, smallsignal_loop_tf,
               srf_pll_transfer, rho_pll_transfer)
