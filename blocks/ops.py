"""Math namespace in which block equations are written (``m`` in the specs).

Every function returns a sympy expression.  Non-smooth operations are
written as ``Piecewise`` so that their derivatives (Jacobians, linear
analysis) stay defined, and every division by a magnitude goes through a
regularised form so that an evaluation at zero signal (python-control feeds
zeros to output functions during its first fixed-point sweeps) returns a
finite number instead of raising.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from blocks.cx import Cx, J

__all__ = ["EPS2", "Cx", "J", "sqrt", "exp", "log", "sin", "cos", "atan2",
           "minimum", "maximum", "where", "abs2", "mag", "safe_div", "pi"]

#: Regularisation of squared magnitudes (pu^2).  It is below double precision
#: relative to any operating voltage or current (|x|^2 ~ 1), so it changes no
#: result at an operating point; it only keeps expressions finite at x = 0.
EPS2 = 1e-24

pi = sp.pi
sqrt = sp.sqrt
exp = sp.exp
log = sp.log
sin = sp.sin
cos = sp.cos
atan2 = sp.atan2


def minimum(a: Any, b: Any) -> sp.Expr:
    """min(a, b) as a Piecewise."""
    return sp.Piecewise((a, sp.Le(a, b)), (b, True))


def maximum(a: Any, b: Any) -> sp.Expr:
    """max(a, b) as a Piecewise."""
    return sp.Piecewise((a, sp.Ge(a, b)), (b, True))


def where(cond: Any, a: Any, b: Any) -> sp.Expr:
    """``a`` where ``cond`` holds, else ``b``."""
    return sp.Piecewise((a, cond), (b, True))


def abs2(z: Cx) -> sp.Expr:
    """|z|^2 + EPS2 (regularised squared magnitude)."""
    return z.d**2 + z.q**2 + EPS2


def mag(z: Cx) -> sp.Expr:
    """sqrt(|z|^2 + EPS2)."""
    return sp.sqrt(abs2(z))


def safe_div(a: Cx, b: Cx) -> Cx:
    """a / b with the denominator's squared magnitude regularised."""
    den = abs2(b)
    return Cx((a.d * b.d + a.q * b.q) / den, (a.q * b.d - a.d * b.q) / den)
