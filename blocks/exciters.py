r"""Excitation systems: the IEEE Type-1 (DC1) exciter of Sauer & Pai.

The exciter of every machine of the WSCC 9-bus example (Sauer & Pai, example 7.1) is the IEEE
Type-1 rotating exciter with a rate-feedback stabiliser, written in the book's state form

.. math::

    T_E\,\dot E_{fd} = -(K_E + S_E(E_{fd}))\,E_{fd} + V_R,

    T_F\,\dot R_f = -R_f + \frac{K_F}{T_F} E_{fd},

    T_A\,\dot V_R = -V_R + K_A R_f - \frac{K_A K_F}{T_F} E_{fd} + K_A (V_{ref} - V_t),

with the saturation function :math:`S_E(E_{fd}) = A\,e^{B E_{fd}}`
(:math:`A = 0.0039`, :math:`B = 1.555`).  The rate feedback :math:`K_F s/(1 + sT_F)` of
:math:`E_{fd}` appears as the state :math:`R_f`: :math:`R_f - (K_F/T_F)E_{fd}` is the
feedback signal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from blocks.core import BlockSpec, Param, check_ordered, factory

__all__ = ["ieee_t1_exciter", "exciter_values", "ieee_t1_setpoint", "field_slope",
           "k_e_lower_bound"]

_POS = dict(low=0.0, low_open=True)


def _saturation(p: Any, e_fd: Any, exp: Any) -> Any:
    return p.A_sat * exp(p.B_sat * e_fd)


def field_slope(values: Any, e_fd: float) -> float:
    r"""Slope of the exciter's steady-state field characteristic at ``e_fd``.

    :math:`g(E_{fd}) = (K_E + S_E(E_{fd}))E_{fd}` is the regulator output that holds
    :math:`E_{fd}` at rest; its slope
    :math:`g'(E_{fd}) = K_E + S_E(E_{fd})(1 + B E_{fd})` is the gain of the field's own
    (open-regulator) equation :math:`T_E\dot E_{fd} = -g(E_{fd}) + V_R`.  ``values`` is a
    mapping or an attribute namespace with ``K_E``, ``A_sat``, ``B_sat``.
    """
    get = values.__getitem__ if isinstance(values, Mapping) else values.__getattr__
    if not math.isfinite(get("B_sat") * e_fd) or get("B_sat") * e_fd > 700.0:
        return math.inf
    return get("K_E") + get("A_sat") * math.exp(get("B_sat") * e_fd) * (1.0 + get("B_sat") * e_fd)


def k_e_lower_bound(values: Mapping[str, float], e_fd: float) -> float:
    r"""The smallest accepted :math:`K_E` for the operating field voltage ``e_fd``.

    The steady state :math:`(K_E + S_E(E_{fd}))E_{fd} = V_R` is a regular, locally unique
    root, and the field equation is stable at it, when :math:`g'(E_{fd}) > 0`
    (:func:`field_slope`), i.e. :math:`K_E > -S_E(E_{fd})(1 + B E_{fd})`.  Below the bound the
    initialisation has no such root (a self-excited field whose own loop is unstable at the
    operating point): :func:`ieee_t1_setpoint` refuses it.
    """
    return -values["A_sat"] * math.exp(values["B_sat"] * e_fd) * (1.0 + values["B_sat"] * e_fd)


def _solve_e_fd(p: Any, v_r: float) -> float:
    """E_fd with (K_E + S_E(E_fd)) E_fd = V_R (damped Newton).

    The start is v_r/(K_E + A_sat) when that slope is not small; each step is limited to
    1/B_sat (the exponential grows by at most e per step), so a small K_E + A_sat cannot
    throw the iterate to where exp overflows.  A root that is not reached, or where the
    slope of the characteristic is not positive, raises ``ValueError`` naming K_E.
    """
    slope0 = p.K_E + p.A_sat
    cap = 1.0 / p.B_sat if p.B_sat > 0 else math.inf
    e = v_r / slope0 if slope0 > 1e-3 else 0.0
    if slope0 <= 1e-3 and p.B_sat > 0:
        # a (nearly) self-excited field: start right of the root on the rising, convex branch
        # of g(E) = (K_E + S_E(E)) E, from where Newton descends monotonically onto the root
        e = cap

        def g(z: float) -> float:
            return (p.K_E + p.A_sat * math.exp(p.B_sat * z)) * z

        while e * p.B_sat < 700.0 and not (g(e) >= v_r and field_slope(p, e) > 0):
            e *= 2.0
    f = math.inf
    for _ in range(200):
        s = p.A_sat * math.exp(min(p.B_sat * e, 700.0))
        f = (p.K_E + s) * e - v_r
        df = p.K_E + s + s * p.B_sat * e
        step = f / df if df != 0 else math.copysign(cap, f)
        step = max(-cap, min(cap, step))
        e -= step
        if abs(step) < 1e-15 * max(1.0, abs(e)):
            break
    s = p.A_sat * math.exp(min(p.B_sat * e, 700.0))
    f = (p.K_E + s) * e - v_r
    if not (abs(f) <= 1e-10 * max(1.0, abs(v_r)) and field_slope(p, e) > 0):
        raise ValueError(f"ieee_t1_exciter: parameter 'K_E' = {p.K_E!r} gives no steady state "
                         f"with (K_E + S_E(E_fd)) E_fd = V_R = {v_r:.6g} on the rising branch "
                         "of the field characteristic; accepted: K_E > -S_E(E_fd)(1 + B_sat "
                         "E_fd) at the operating E_fd")
    return e


def _ieee_t1_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        s_e = _saturation(p, x.E_fd, m.exp)
        f_vr = (-x.V_R + p.K_A * x.R_f - p.K_A * p.K_F / p.T_F * x.E_fd
                + p.K_A * (p.V_ref - u.v_t)) / p.T_A
        # non-windup limit on V_R: the derivative is held at zero at a limit it pushes against
        at_limit = ((x.V_R >= p.V_R_max) & (f_vr > 0)) | ((x.V_R <= p.V_R_min) & (f_vr < 0))
        return {"E_fd": (-(p.K_E + s_e) * x.E_fd + x.V_R) / p.T_E,
                "R_f": (-x.R_f + p.K_F / p.T_F * x.E_fd) / p.T_F,
                "V_R": m.where(at_limit, 0, f_vr)}

    def output(x, u, p, m):
        return {"E_fd": x.E_fd, "V_R": x.V_R}

    def init(u, p):
        v_r = p.K_A * (p.V_ref - u.v_t)
        e_fd = _solve_e_fd(p, v_r)
        return {"E_fd": e_fd, "R_f": p.K_F / p.T_F * e_fd, "V_R": v_r}

    return BlockSpec(
        name="exciter", states=("E_fd", "R_f", "V_R"), inputs=("v_t",),
        outputs=("E_fd", "V_R"),
        params=(
            Param("K_A", 20.0, "pu/pu", "amplifier gain", **_POS),
            Param("T_A", 0.2, "s", "amplifier time constant", **_POS),
            Param("K_E", 1.0, "pu/pu", "exciter constant (self-excited field: may be < 0)"),
            Param("T_E", 0.314, "s", "exciter time constant", **_POS),
            Param("K_F", 0.063, "pu/pu", "rate-feedback gain", low=0.0),
            Param("T_F", 0.35, "s", "rate-feedback time constant", **_POS),
            Param("A_sat", 0.0039, "-", "saturation S_E = A_sat exp(B_sat E_fd): factor",
                  low=0.0),
            Param("B_sat", 1.555, "1/pu", "saturation exponent", low=0.0),
            Param("V_ref", 1.0, "pu", "voltage set point (from the operating point)"),
            Param("V_R_max", 1e9, "pu", "upper limit of V_R (example 7.1 gives none)"),
            Param("V_R_min", -1e9, "pu", "lower limit of V_R (example 7.1 gives none)"),
        ),
        dynamics=dynamics, output=output, init=init,
        check=lambda values, owner: check_ordered(values, owner, "V_R_min", "V_R_max"),
    )


@factory(_ieee_t1_spec)
def ieee_t1_exciter():
    r"""IEEE Type-1 exciter (Sauer & Pai form, module docstring) with a non-windup V_R limit.

    Input ``v_t``: terminal-voltage magnitude (pu).  Outputs ``E_fd`` (field voltage, pu of
    the machine's :math:`E_{fd}` base) and ``V_R`` (regulator output).  Defaults are the
    constants of the WSCC 9-bus example (:math:`K_A = 20`, :math:`T_A = 0.2` s,
    :math:`K_E = 1`, :math:`T_E = 0.314` s, :math:`K_F = 0.063`, :math:`T_F = 0.35` s,
    :math:`S_E = 0.0039\,e^{1.555 E_{fd}}`).  The example gives no regulator limits, so the
    defaults of ``V_R_max``/``V_R_min`` (+-1e9) leave V_R free; the limit, when set, is of
    the non-windup kind (:math:`\dot V_R = 0` while V_R sits at a limit and its derivative
    points outwards).  Steady state for a given ``V_ref`` and ``v_t``:
    :math:`V_R = K_A(V_{ref} - V_t)`, :math:`(K_E + S_E(E_{fd}))E_{fd} = V_R`,
    :math:`R_f = (K_F/T_F)E_{fd}`; conversely :func:`ieee_t1_setpoint` gives the ``V_ref``
    that holds a required :math:`E_{fd}`.

    ::

                                  V_R_max
        V_ref --(+)--(+)-->[ K_A/(1 + sT_A) ]--V_R-->(+)-->[ 1/(K_E + sT_E) ]--+--> E_fd
        v_t ----(-)   ^ (-)       V_R_min              ^ (-)                   |
                      |                                +---[ S_E(E_fd) ]<------+
                      +---------------[ sK_F/(1 + sT_F) ]<---------------------+
    """


def exciter_values(data: Any) -> dict[str, float]:
    """Block parameters from a :class:`etadesign.cases.ExciterData` record."""
    return {"K_A": data.k_a, "T_A": data.t_a, "K_E": data.k_e, "T_E": data.t_e,
            "K_F": data.k_f, "T_F": data.t_f, "A_sat": data.s_e_a, "B_sat": data.s_e_b}


def ieee_t1_setpoint(e_fd: float, v_t: float, values: Mapping[str, float]) -> float:
    r"""Voltage set point that holds the field voltage ``e_fd`` at terminal voltage ``v_t``.

    :math:`V_{ref} = V_t + (K_E + S_E(E_{fd}))E_{fd}/K_A`.

    Raises ``ValueError`` naming ``K_E`` when it is not above :func:`k_e_lower_bound` at
    ``e_fd`` (no regular steady state to initialise to).
    """
    if not field_slope(values, e_fd) > 0:
        raise ValueError(f"ieee_t1_exciter: parameter 'K_E' = {values['K_E']!r} is outside the "
                         f"accepted range ({k_e_lower_bound(values, e_fd):.6g}, inf) at the "
                         f"operating field voltage E_fd = {e_fd:.6g} pu (K_E > -S_E(E_fd)(1 + "
                         "B_sat E_fd): the field characteristic must rise at the steady state)")
    s_e = values["A_sat"] * math.exp(values["B_sat"] * e_fd)
    return v_t + (values["K_E"] + s_e) * e_fd / values["K_A"]
