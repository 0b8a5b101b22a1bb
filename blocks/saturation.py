r"""The PSS/E quadratic saturation function, fitted through two points.

PSS/E describes the saturation of a machine (GENROU, GENSAL: :math:`S(1.0)`, :math:`S(1.2)`)
and of a DC exciter (IEEEX1: :math:`S_E(E_1)`, :math:`S_E(E_2)`) by two points of the
quadratic function

.. math::

    S(x) = \frac{B\,(x - A)^2}{x} \quad (x > A), \qquad S(x) = 0 \quad (x \le A)

(PSS/E Model Library, GENROU/GENSAL and the DC exciters; the same form in the public ANDES
``ExcQuadSat`` and PowerSimulationsDynamics.jl ``RoundRotorQuadratic`` documentation).  Here
it is written through the product :math:`x\,S(x) = B (x - A)^2 = r(x)^2`, where
:math:`r(x) = \sqrt{B}\,(x - A)` is the straight line through
:math:`(x_1, \sqrt{x_1 S_1})` and :math:`(x_2, \sqrt{x_2 S_2})`:

.. math::

    r(x) = \sqrt{x_1 S_1} + \bigl(\sqrt{x_2 S_2} - \sqrt{x_1 S_1}\bigr)
    \frac{x - x_1}{x_2 - x_1}, \qquad x\,S(x) = \max(r(x), 0)^2,

so :math:`B = ((\sqrt{x_2 S_2} - \sqrt{x_1 S_1})/(x_2 - x_1))^2` and
:math:`A = x_1 - \sqrt{x_1 S_1}/\sqrt B`.  The line form has no division by the data: it is
exact and finite also without saturation (:math:`S_1 = S_2 = 0` gives :math:`S \equiv 0`) and
for :math:`S_1 = 0` (:math:`A = x_1`).  The fit needs :math:`x_2 S_2 > x_1 S_1` when
:math:`S_1 > 0` (the curve must rise: :func:`check_saturation_points`).  This module is the one
place the law is written; the blocks evaluate it on their trace symbols, the initialisation
functions on numbers.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["saturation_line", "saturation_product", "saturation", "saturation_coefficients",
           "check_saturation_points"]


def saturation_line(x: Any, x_1: Any, s_1: Any, x_2: Any, s_2: Any, sqrt: Any = math.sqrt
                    ) -> Any:
    r"""The line :math:`r(x) = \sqrt{B}(x - A)` through the two defining points (module doc)."""
    r_1, r_2 = sqrt(x_1 * s_1), sqrt(x_2 * s_2)
    return r_1 + (r_2 - r_1) * (x - x_1) / (x_2 - x_1)


def saturation_product(x: Any, x_1: Any, s_1: Any, x_2: Any, s_2: Any, m: Any = None) -> Any:
    r""":math:`x\,S(x) = \max(r(x), 0)^2` (module docstring).

    ``m`` is the block math namespace (:mod:`blocks.ops`) on trace symbols; ``None`` evaluates
    on numbers.
    """
    if m is None:
        return max(saturation_line(x, x_1, s_1, x_2, s_2), 0.0) ** 2
    r = saturation_line(x, x_1, s_1, x_2, s_2, m.sqrt)
    return m.where(r > 0, r**2, 0)


def saturation(x: float, x_1: float, s_1: float, x_2: float, s_2: float) -> float:
    r"""The saturation function :math:`S(x) = B(x - A)^2/x` on numbers (``x > 0``)."""
    if not x > 0:
        raise ValueError(f"saturation: argument 'x' = {x!r} must be > 0")
    return saturation_product(x, x_1, s_1, x_2, s_2) / x


def saturation_coefficients(x_1: float, s_1: float, x_2: float, s_2: float
                            ) -> tuple[float, float]:
    r"""The PSS/E coefficients ``(A, B)`` of :math:`S(x) = B(x - A)^2/x` through the two points.

    ``(0.0, 0.0)`` (no saturation) when :math:`S_1 = S_2 = 0`.
    """
    sb = (math.sqrt(x_2 * s_2) - math.sqrt(x_1 * s_1)) / (x_2 - x_1)
    if sb == 0.0:
        return 0.0, 0.0
    return x_1 - math.sqrt(x_1 * s_1) / sb, sb * sb


def check_saturation_points(owner: str, x_1: float, s_1: float, x_2: float, s_2: float,
                            names: tuple[str, str, str, str]) -> None:
    """Refuse two points the quadratic cannot pass through rising.

    Requires :math:`0 < x_1 < x_2`, :math:`S_1, S_2 \\ge 0` and, unless both are zero,
    :math:`x_2 S_2 > x_1 S_1`.  ``names`` are the parameter names of ``x_1, s_1, x_2, s_2``
    in the message.
    """
    n_x1, n_s1, n_x2, n_s2 = names
    if not 0 < x_1 < x_2:
        raise ValueError(f"{owner}: parameters {n_x1!r} = {x_1!r}, {n_x2!r} = {x_2!r}; "
                         f"accepted: 0 < {n_x1} < {n_x2}")
    for n, s in ((n_s1, s_1), (n_s2, s_2)):
        if not s >= 0:
            raise ValueError(f"{owner}: parameter {n!r} = {s!r} is outside the accepted range "
                             "[0, inf)")
    if (s_1 > 0 or s_2 > 0) and not x_2 * s_2 > x_1 * s_1:
        raise ValueError(f"{owner}: parameter {n_s2!r} = {s_2!r} must exceed "
                         f"{n_x1}*{n_s1}/{n_x2} = {x_1 * s_1 / x_2:.6g} (given {n_s1!r} = "
                         f"{s_1!r}): the quadratic saturation must rise between its points; "
                         "accepted: both zero (no saturation) or x_2 S_2 > x_1 S_1")
