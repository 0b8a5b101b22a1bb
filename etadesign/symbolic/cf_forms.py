r"""The complex frequency written two ways, and the symbols of time the identities use.

By definition, :math:`\bar\eta = \tfrac{d}{dt}\ln|\bar V| + \jmath\tfrac{d}{dt}\arg\bar V`
(:func:`cf_from_definition`); from the dq components, the corrected Park identities
:math:`\rho = (v_d\dot v_d + v_q\dot v_q)/|v|^2`,
:math:`\omega = \omega_{dq} + (v_d\dot v_q - v_q\dot v_d)/|v|^2` (:func:`park_cf`).
Complex quantities are ``x_d + j x_q`` in real symbols; functions of time are sympy
functions of :data:`t`.

Functions
---------
cf_from_definition
    The CF of a dq vector by its definition.
park_cf
    (rho, omega) from the dq components.
bus_voltage_cf
    A bus voltage (function of t) and its CF by the Park identities.
real_function
    A real function of time.
complex_symbol
    The complex symbol ``stem_d + j stem_q``.
"""

from __future__ import annotations

import math

import sympy as sp

__all__ = ["OMEGA_O", "j", "t", "real_function", "complex_symbol", "cf_from_definition",
           "park_cf", "bus_voltage_cf"]

#: Nominal angular frequency (rad/s).
OMEGA_O = 2 * math.pi * 60.0

#: The imaginary unit.
j = sp.I
#: Time.
t = sp.Symbol("t", real=True)


def real_function(name: str, positive: bool = False) -> sp.Expr:
    """A real (optionally positive) function of time ``name(t)``."""
    if positive:
        return sp.Function(name, real=True, positive=True)(t)
    return sp.Function(name, real=True)(t)


def complex_symbol(stem: str) -> sp.Expr:
    """The complex symbol ``stem_d + j stem_q`` in real symbols."""
    return sp.Symbol(stem + "_d", real=True) + j * sp.Symbol(stem + "_q", real=True)


def cf_from_definition(v_d: sp.Expr, v_q: sp.Expr, theta_dq: sp.Expr) -> sp.Expr:
    r"""CF of the vector :math:`\bar V = (v_d + \jmath v_q) e^{\jmath\theta_{dq}}` by definition.

    :math:`\bar\eta = \tfrac{d}{dt}\ln|\bar V| + \jmath\,\tfrac{d}{dt}\arg\bar V` with
    :math:`|\bar V| = \sqrt{v_d^2 + v_q^2}` and
    :math:`\arg\bar V = \theta_{dq} + \operatorname{atan2}(v_q, v_d)`.
    """
    mag = sp.sqrt(v_d**2 + v_q**2)
    return sp.diff(sp.log(mag), t) + j * sp.diff(theta_dq + sp.atan2(v_q, v_d), t)


def park_cf(v_d: sp.Expr, v_q: sp.Expr, omega_dq: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    r"""(rho, omega) from the dq components: the corrected Park identities.

    :math:`\rho = (v_d\dot v_d + v_q\dot v_q)/(v_d^2+v_q^2)`,
    :math:`\omega = \omega_{dq} + (v_d\dot v_q - v_q\dot v_d)/(v_d^2+v_q^2)`.
    """
    den = v_d**2 + v_q**2
    rho = (v_d * sp.diff(v_d, t) + v_q * sp.diff(v_q, t)) / den
    om = omega_dq + (v_d * sp.diff(v_q, t) - v_q * sp.diff(v_d, t)) / den
    return rho, om


def bus_voltage_cf(stem: str, omega_dq: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """A bus voltage (function of t) and its CF written with the Park identities."""
    vd, vq = real_function(stem + "_d"), real_function(stem + "_q")
    rho, om = park_cf(vd, vq, omega_dq)
    return vd + j * vq, rho + j * om

