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

from blocks.core import BlockSpec, Param, factory

__all__ = ["ieee_t1_exciter", "exciter_values", "ieee_t1_setpoint"]

_POS = dict(low=0.0, low_open=True)


def _saturation(p: Any, e_fd: Any, exp: Any) -> Any:
    return p.A_sat * exp(p.B_sat * e_fd)


def _solve_e_fd(p: Any, v_r: float) -> float:
    """E_fd with (K_E + S_E(E_fd)) E_fd = V_R (Newton, monotone for K_E + S_E > 0)."""
    e = v_r / max(p.K_E + p.A_sat, 1e-6)
    for _ in range(100):
        s = p.A_sat * math.exp(p.B_sat * e)
        f = (p.K_E + s) * e - v_r
        df = p.K_E + s + s * p.B_sat * e
        step = f / df
        e -= step
        if abs(step) < 1e-15 * max(1.0, abs(e)):
            break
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
    """
    s_e = values["A_sat"] * math.exp(values["B_sat"] * e_fd)
    return v_t + (values["K_E"] + s_e) * e_fd / values["K_A"]
