"""Complex (Park-vector) quantities as (d, q) pairs of real expressions.

The number type of the block equations: :mod:`blocks.ops` (the math namespace ``m``) and
:mod:`blocks.core` (the traces) both use it, so it sits below them.
"""

from __future__ import annotations

from typing import Any

__all__ = ["Cx", "J"]


class Cx:
    """A complex quantity held as a (d, q) pair of real expressions.

    Blocks write complex (Park-vector) arithmetic with this class so that the
    traced expressions stay real, one per ``_d``/``_q`` signal.
    """

    __slots__ = ("d", "q")

    def __init__(self, d: Any, q: Any = 0):
        self.d = d
        self.q = q

    @staticmethod
    def of(z: Any) -> Cx:
        if isinstance(z, Cx):
            return z
        if isinstance(z, complex):
            return Cx(z.real, z.imag)
        return Cx(z, 0)

    def __add__(self, o: Any) -> Cx:
        o = Cx.of(o)
        return Cx(self.d + o.d, self.q + o.q)

    __radd__ = __add__

    def __sub__(self, o: Any) -> Cx:
        o = Cx.of(o)
        return Cx(self.d - o.d, self.q - o.q)

    def __rsub__(self, o: Any) -> Cx:
        return Cx.of(o) - self

    def __neg__(self) -> Cx:
        return Cx(-self.d, -self.q)

    def __mul__(self, o: Any) -> Cx:
        o = Cx.of(o)
        return Cx(self.d * o.d - self.q * o.q, self.d * o.q + self.q * o.d)

    __rmul__ = __mul__

    def __truediv__(self, o: Any) -> Cx:
        o = Cx.of(o)
        den = o.d**2 + o.q**2
        return Cx((self.d * o.d + self.q * o.q) / den, (self.q * o.d - self.d * o.q) / den)

    def conj(self) -> Cx:
        return Cx(self.d, -self.q)

    def abs2(self) -> Any:
        return self.d**2 + self.q**2

    def scale(self, k: Any) -> Cx:
        """Multiply by a real scalar expression."""
        return Cx(k * self.d, k * self.q)

    def __repr__(self) -> str:
        return f"Cx({self.d!r}, {self.q!r})"


J = Cx(0, 1)
