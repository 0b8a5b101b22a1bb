r"""The check object of the symbolic layer and the tools every check uses.

A :class:`Check` is one named statement of the derivation (or one agreement
between a block and the derivation), with the outcome of a symbolic proof and
of a numerical evaluation of its residual at random points (fixed seed).

Residuals
---------
Identities are written as ``lhs == rhs``.  The numerical residual of one
sample is the mixed absolute/relative difference

.. math::

    r = \frac{|\mathrm{lhs} - \mathrm{rhs}|}{\max(1, |\mathrm{lhs}|, |\mathrm{rhs}|)},

and ``max_residual`` is its maximum over the samples.  Derivatives of
functions of time enter through *jets*: after differentiation every
:math:`f(t)`, :math:`\dot f(t)`, ... is replaced by an independent real
number, which is exactly the set of values an identity between expressions in
:math:`f` and its derivatives has to hold for.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from blocks import ops

__all__ = ["Check", "SEED", "N_POINTS", "TOL_IDENTITY", "is_zero", "to_jets",
           "sample_residual", "identity_check", "checks_table", "checks_json", "mixed_residual",
           "drop_eps2"]

#: Seed of every random sample of the symbolic layer.
SEED = 20240611
#: Number of random points per numerical residual.
N_POINTS = 200
#: Tolerance on the mixed residual of an identity evaluated in double precision.
TOL_IDENTITY = 1e-9


@dataclass(frozen=True)
class Check:
    r"""Outcome of one named statement.

    Parameters
    ----------
    name : str
        Short identifier (``snake_case``), unique within :func:`run_all`.
    statement_latex : str
        The statement in LaTeX.
    holds : bool
        Whether the statement holds: symbolic proof succeeded (when one is
        attempted) and ``max_residual <= tolerance``.
    max_residual : float
        Largest numerical residual over the samples.
    detail : str
        How the check was made, and what was found.
    expect_holds : bool
        False for an expected non-identity (a printed typo, the "can fail"
        demonstrations); ``ok`` is true when ``holds == expect_holds``.
    tolerance : float
        Residual tolerance used for ``holds``.
    symbolic : bool or None
        Outcome of the symbolic proof, None when no proof was attempted.
    """

    name: str
    statement_latex: str
    holds: bool
    max_residual: float
    detail: str = ""
    expect_holds: bool = True
    tolerance: float = TOL_IDENTITY
    symbolic: bool | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, compare=False)

    @property
    def ok(self) -> bool:
        """True when the outcome is the expected one."""
        return self.holds == self.expect_holds

    @property
    def expected(self) -> str:
        """``"holds"`` for an identity, ``"fails"`` for an expected non-identity."""
        return "holds" if self.expect_holds else "fails"

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready record ``{name, statement, holds, max_residual, expected, ...}``."""
        d = asdict(self)
        d.pop("extra")
        return {"name": self.name, "statement": self.statement_latex, "holds": bool(self.holds),
                "max_residual": float(self.max_residual), "expected": self.expected,
                "ok": self.ok, "tolerance": float(self.tolerance),
                "symbolic": d["symbolic"], "detail": self.detail}


# --------------------------------------------------------------------------- symbolic tools
def is_zero(expr: Any, thorough: bool = True) -> bool:
    """Whether sympy reduces ``expr`` to zero.

    Tries, in order of cost: the expanded numerator of ``together`` (decides
    every rational function, complex ones included); ``expand``; then, if
    ``thorough``, ``simplify``, ``trigsimp`` after ``simplify`` and
    for a complex expression the same on its real and imaginary parts.  A
    False answer means "not proven", which for the expressions of this layer
    (rational functions of the jets and symbols) is decided by the numerical
    residual.
    """
    if isinstance(expr, (list, tuple, sp.MatrixBase)):
        return all(is_zero(e, thorough) for e in expr)
    e = sp.sympify(expr)
    if e == 0:
        return True
    try:
        if sp.expand(sp.numer(sp.together(e))) == 0:
            return True
    except (TypeError, NotImplementedError):  # pragma: no cover - sympy corner cases
        pass
    if sp.expand(e) == 0:
        return True
    if not thorough:
        return False
    for step in (sp.simplify, lambda z: sp.trigsimp(sp.simplify(z))):
        try:
            if step(e) == 0:
                return True
        except (TypeError, NotImplementedError):  # pragma: no cover
            continue
    if e.has(sp.I):
        re, im = e.as_real_imag()
        if re != e and im != 0:
            return is_zero(re) and is_zero(im)
    return False


def drop_eps2(expr: sp.Expr) -> sp.Expr:
    r"""``expr`` with the magnitude regularisation ``blocks.ops.EPS2`` (1e-24 pu^2) set to 0.

    The blocks' magnitudes are :math:`\sqrt{|z|^2 + \epsilon^2}`; a proof on their
    traced expressions drops :math:`\epsilon^2` (the numerical checks keep it).
    """
    return expr.xreplace({sp.Float(ops.EPS2): 0})


def _jet_name(f: sp.Expr, k: int) -> str:
    stem = f.func.__name__
    return stem if k == 0 else ("d" * k) + "_" + stem


def to_jets(expr: Any, t: sp.Symbol) -> Any:
    """Replace every function of ``t`` and its derivatives by real symbols.

    ``f(t)`` becomes ``f``, ``f'(t)`` becomes ``d_f``, ``f''(t)`` ``dd_f``.
    A function declared positive gives a positive symbol.
    """
    if isinstance(expr, (list, tuple)):
        return type(expr)(to_jets(e, t) for e in expr)
    expr = sp.sympify(expr)
    rep: dict[sp.Expr, sp.Symbol] = {}
    for d in sorted(expr.atoms(sp.Derivative), key=lambda z: -z.derivative_count):
        rep[d] = sp.Symbol(_jet_name(d.expr, d.derivative_count), real=True)
    for f in expr.atoms(sp.core.function.AppliedUndef):
        if f.args == (t,):
            rep[f] = sp.Symbol(_jet_name(f, 0), real=True, positive=f.is_positive or None)
    # derivatives before functions: xreplace is simultaneous and matches whole nodes
    return expr.xreplace(rep)


def _ranges_for(symbols: Iterable[sp.Symbol],
                ranges: Mapping[str, tuple[float, float]] | None) -> list[tuple[float, float]]:
    out = []
    for s in symbols:
        if ranges and s.name in ranges:
            out.append(ranges[s.name])
        elif s.is_positive:
            out.append((0.5, 2.0))
        else:
            out.append((-2.0, 2.0))
    return out


def mixed_residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|a - b| / max(1, |a|, |b|)`` elementwise."""
    a, b = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
    return np.abs(a - b) / np.maximum(1.0, np.maximum(np.abs(a), np.abs(b)))


def sample_residual(lhs: Any, rhs: Any, *, ranges: Mapping[str, tuple[float, float]] | None = None,
                    n: int = N_POINTS, seed: int = SEED,
                    extra: Sequence[sp.Symbol] = ()) -> float:
    """Largest mixed residual of ``lhs == rhs`` at ``n`` random points.

    Every free symbol is drawn uniformly from ``ranges[name]`` (default
    (0.5, 2) for positive symbols, (-2, 2) otherwise).  ``lhs`` and ``rhs``
    may be lists (compared componentwise) and complex-valued.
    """
    lhs_l = list(lhs) if isinstance(lhs, (list, tuple, sp.MatrixBase)) else [lhs]
    rhs_l = list(rhs) if isinstance(rhs, (list, tuple, sp.MatrixBase)) else [rhs]
    exprs = [sp.sympify(e) for e in lhs_l + rhs_l]
    syms = sorted(set().union(*(e.free_symbols for e in exprs)) | set(extra),
                  key=lambda s: s.name)
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(lo, hi, n) for lo, hi in _ranges_for(syms, ranges)]
    fn = sp.lambdify(syms, exprs, modules="numpy")
    with np.errstate(all="ignore"):
        vals = [np.broadcast_to(np.asarray(v, dtype=complex), (n,)) for v in fn(*cols)]
    k = len(lhs_l)
    res = [mixed_residual(vals[i], vals[k + i]) for i in range(k)]
    worst = float(np.max(res)) if res else 0.0
    return worst if np.isfinite(worst) else float("inf")


def identity_check(name: str, statement: str, lhs: Any, rhs: Any, *, t: sp.Symbol | None = None,
                   detail: str = "", expect_holds: bool = True,
                   ranges: Mapping[str, tuple[float, float]] | None = None,
                   tol: float = TOL_IDENTITY, seed: int = SEED) -> Check:
    """Prove ``lhs == rhs`` with sympy and evaluate its residual at random points.

    ``t`` names the time variable when the sides contain functions of time;
    they are then turned into jets (:func:`to_jets`) after differentiation.
    The check holds when the symbolic difference reduces to zero and the
    numerical residual is below ``tol``.
    """
    lhs_l = list(lhs) if isinstance(lhs, (list, tuple)) else [lhs]
    rhs_l = list(rhs) if isinstance(rhs, (list, tuple)) else [rhs]
    if t is not None:
        lhs_l, rhs_l = to_jets(lhs_l, t), to_jets(rhs_l, t)
    res = sample_residual(lhs_l, rhs_l, ranges=ranges, seed=seed)
    # a clearly nonzero residual needs no expensive simplification to be "not proven"
    proven = is_zero([sp.sympify(a) - sp.sympify(b) for a, b in zip(lhs_l, rhs_l, strict=True)],
                     thorough=res <= 1e3 * tol)
    holds = bool(proven and res <= tol)
    how = f"sympy: {'reduces to 0' if proven else 'does not reduce to 0'}; " \
          f"numeric: max residual {res:.3g} at {N_POINTS} random points (seed {seed})"
    return Check(name, statement, holds, res, (detail + " " + how).strip(), expect_holds, tol,
                 proven)


# --------------------------------------------------------------------------- reporting
def checks_table(checks: Sequence[Check], *, width: int = 64) -> str:
    """Plain-text table: identity, statement, holds/fails, max residual, expected."""
    rows = [("identity", "statement", "result", "max residual", "expected")]
    for c in checks:
        stmt = c.statement_latex.replace("\n", " ")
        if len(stmt) > width:
            stmt = stmt[: width - 3] + "..."
        result = "holds" if c.holds else "fails"
        mark = "" if c.ok else "  <-- UNEXPECTED"
        rows.append((c.name, stmt, result, f"{c.max_residual:.3g}", c.expected + mark))
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = []
    for j, r in enumerate(rows):
        lines.append("  ".join(r[i].ljust(widths[i]) for i in range(4)) + "  " + r[4])
        if j == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 8)
    n_bad = sum(not c.ok for c in checks)
    lines.append("")
    lines.append(f"{len(checks)} checks, {sum(c.holds for c in checks)} hold, "
                 f"{sum(not c.expect_holds for c in checks)} expected non-identities, "
                 f"{n_bad} unexpected outcome(s)")
    return "\n".join(lines)


def checks_json(checks: Sequence[Check]) -> str:
    """The checks as a JSON list of records (see :meth:`Check.as_dict`)."""
    def clean(d: dict[str, Any]) -> dict[str, Any]:
        r = d["max_residual"]
        d["max_residual"] = r if np.isfinite(r) else None
        return d
    return json.dumps([clean(c.as_dict()) for c in checks], indent=2)

