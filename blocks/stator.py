r"""Stator flux (electromagnetic) transients for the synchronous machines, in the network frame.

The machine blocks of :mod:`blocks.machines` and :mod:`blocks.genrou` take the stator as
algebraic: their current is an affine function of the terminal voltage,
:math:`\bar\imath = \bar\imath_N(x) + M(x)\,\bar v` (a Norton source and a 2x2 real
admittance that turns with :math:`2\delta` under saliency).  Here the stator flux linkage
:math:`\bar\psi = \psi_d + \jmath\psi_q` in the network frame rotating at :math:`\omega_s`
becomes a state, by the stator voltage law (generator convention, current out of the machine,
Sauer & Pai's :math:`(1/\omega_s)\,d\psi_d/dt = R_s I_d + \omega\psi_q + V_d`,
:math:`(1/\omega_s)\,d\psi_q/dt = R_s I_q - \omega\psi_d + V_q` turned from the rotor frame,
where the speed voltage and the frame's rotation :math:`\dot\delta = \omega_s(\omega - 1)`
combine to the constant :math:`-\jmath\bar\psi`):

.. math::

    \frac{1}{\omega_s}\frac{d\bar\psi}{dt} = \bar v + R_s\bar\imath - \jmath\bar\psi .

Its quasi-static limit :math:`d\bar\psi/dt = 0` is the algebraic stator the machine blocks
already hold: the voltage :math:`\bar v_{eq} = \jmath\bar\psi - R_s\bar\imath` is the terminal
voltage at which the algebraic stator returns the flux's current.  So the wrapper, for a given
flux, solves

.. math::

    \jmath\bar\psi = \bar v_{eq} + R_s\,\bar\imath, \qquad
    \bar\imath = \bar\imath_N + M\,\bar v_{eq}
    \;\Rightarrow\; \bar v_{eq} = (I + R_s M)^{-1}(\jmath\bar\psi - R_s\bar\imath_N),

with :math:`\bar\imath_N`, :math:`M` read from the wrapped block's own output function (at
:math:`\bar v = 0, 1, \jmath`: exact, the stator being affine in :math:`\bar v`), and evaluates
the wrapped block's rotor equations (field, dampers, swing, saturation) at
:math:`\bar v_{eq}`.  No rotor equation and no flux-current relation is written a second time:
for the two-axis model this is :math:`\psi_d = E'_q - x'_d I_d`,
:math:`\psi_q = -E'_d - x'_q I_q` (rotor frame), for GENROU / GENSAL
:math:`\bar\psi = -\jmath\bar E'' - x''\bar\imath`, both implied by the wrapped stator.

The current is then a function of the states alone (no feedthrough from :math:`\bar v`): the
machine is a current injection into a dynamic-phasor node (:mod:`blocks.dynphasor`).  With the
rotor fluxes frozen a round-rotor stator is the RL branch
:math:`(x''/\omega_s)\,d\bar\imath/dt = \bar E'' - \bar v - (R_s + \jmath x'')\bar\imath`;
fed by a stiff bus its two fast modes are

.. math::

    s = -\frac{R_s\omega_s}{2}\left(\frac{1}{x'_d} + \frac{1}{x'_q}\right)
    \pm \jmath\omega_s\sqrt{1 - \frac{R_s^2}{4}\left(\frac{1}{x'_d} - \frac{1}{x'_q}\right)^2}

for the two-axis model (:math:`-R_s\omega_s/x'' \pm \jmath\omega_s` for :math:`x'_d = x'_q = x''`,
GENROU, GENSAL, classical), shifted slightly by the rotor coupling (tested).

Equilibria coincide with the algebraic-stator machine's (same rotor states, flux
:math:`\bar\psi_0 = -\jmath(\bar v_0 + R_s\bar\imath_0)`, :func:`stator_initial_conditions`).
Modelling decision, as in the machine blocks: the speed does not multiply the flux in the
stator (torque form); here the stator law needs no such approximation (the network-frame form
above is exact), and the wrapped rotor equations keep their own.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from blocks.core import Block, BlockSpec, Cx, Overlay, check_choice
from blocks.genrou import (
    genrou_initial_conditions,
    genrou_machine,
    gensal_initial_conditions,
    gensal_machine,
)
from blocks.machines import (
    classical_initial_conditions,
    classical_machine,
    to_rotor_frame,
    two_axis_initial_conditions,
    two_axis_machine,
)

__all__ = ["STATOR_MODELS", "stator_flux_spec", "stator_flux_machine",
           "stator_initial_conditions"]

#: Machine models that take stator flux dynamics: name -> (factory, initial conditions).
_MODELS = {"two-axis": (two_axis_machine, two_axis_initial_conditions),
           "classical": (classical_machine, classical_initial_conditions),
           "genrou": (genrou_machine, genrou_initial_conditions),
           "gensal": (gensal_machine, gensal_initial_conditions)}
STATOR_MODELS = tuple(_MODELS)

_FLUX = ("psi_d", "psi_q")
_TERMINAL = ("P", "Q", "v_t", "v_rd", "v_rq")


def _stator(base: BlockSpec, x: Any, u: Any, p: Any, m: Any) -> tuple[Cx, Any]:
    """(current, inputs at v_eq) for the flux state of ``x``."""
    def current(v_d, v_q):
        y = base.output(x, Overlay(u, v_d=v_d, v_q=v_q), p, m)
        return Cx(y["i_d"], y["i_q"])

    i_n = current(0, 0)
    c1, c2 = current(1, 0) - i_n, current(0, 1) - i_n      # M = [c1 c2] (columns)
    rhs = Cx(-x.psi_q, x.psi_d) - i_n.scale(p.R_s)          # j psi - R_s i_N
    a11, a12 = 1 + p.R_s * c1.d, p.R_s * c2.d               # I + R_s M
    a21, a22 = p.R_s * c1.q, 1 + p.R_s * c2.q
    det = a11 * a22 - a12 * a21
    v_eq = Cx((a22 * rhs.d - a12 * rhs.q) / det, (a11 * rhs.q - a21 * rhs.d) / det)
    i = i_n + c1.scale(v_eq.d) + c2.scale(v_eq.q)
    return i, Overlay(u, v_d=v_eq.d, v_q=v_eq.q)


def stator_flux_spec(model: str = "two-axis") -> BlockSpec:
    """The spec of ``model`` with stator flux states (module docstring)."""
    check_choice("stator_flux_machine", "model", model, STATOR_MODELS)
    base = _MODELS[model][0].spec()
    if not {"v_d", "v_q"} <= set(base.inputs) or not {"i_d", "i_q"} <= set(base.outputs):
        raise ValueError(f"stator_flux_machine: model {model!r} has no network-frame stator")

    def dynamics(x, u, p, m):
        i, u_eq = _stator(base, x, u, p, m)
        rates = dict(base.dynamics(x, u_eq, p, m))
        v = u.cx("v")
        dpsi = (v + i.scale(p.R_s) - Cx(-x.psi_q, x.psi_d)).scale(p.omega_s)
        rates["psi_d"], rates["psi_q"] = dpsi.d, dpsi.q
        return rates

    def output(x, u, p, m):
        i, u_eq = _stator(base, x, u, p, m)
        y = dict(base.output(x, u_eq, p, m))
        v = u.cx("v")
        s = v * i.conj()
        terminal = {"P": s.d, "Q": s.q, "v_t": m.mag(v)}
        v_r = to_rotor_frame(v, x.delta, m)
        terminal.update({"v_rd": v_r.d, "v_rq": v_r.q})
        y.update({k: val for k, val in terminal.items() if k in y})
        y.update({"i_d": i.d, "i_q": i.q, "psi_d": x.psi_d, "psi_q": x.psi_q})
        return y

    return BlockSpec(
        name=base.name, states=base.states + _FLUX, inputs=base.inputs,
        outputs=base.outputs + _FLUX, params=base.params, dynamics=dynamics, output=output,
        description=f"{model} machine with stator flux dynamics", constants=base.constants,
        check=base.check)


def stator_flux_machine(model: str = "two-axis", *, name: str | None = None,
                        **values: Any) -> Block:
    r"""A machine block with stator flux dynamics in the network frame.

    ``model``: one of :data:`STATOR_MODELS` (``"two-axis"``, ``"classical"``, ``"genrou"``,
    ``"gensal"``); ``values``: that model's parameters (its factory's, validated the same
    way).  Equations in the module docstring:

    .. math::

        \frac{1}{\omega_s}\frac{d\bar\psi}{dt} = \bar v + R_s\bar\imath - \jmath\bar\psi,
        \qquad \text{rotor: the wrapped model's equations at }
        \bar v_{eq} = \jmath\bar\psi - R_s\bar\imath .

    Ports
    -----
    =========  ==========================================================================
    inputs     the wrapped model's (``v_d``, ``v_q``, ``T_M`` [, ``E_fd``])
    outputs    the wrapped model's, with ``i_d``, ``i_q`` the flux's current and ``P``,
               ``Q``, ``v_t``, ``v_rd``, ``v_rq`` at the terminal voltage; plus ``psi_d``,
               ``psi_q``
    states     the wrapped model's, plus ``psi_d``, ``psi_q`` (network frame, pu)
    =========  ==========================================================================

    ::

        v --> [ (1/w_s) dpsi/dt = v + R_s i - j psi ] --psi--> [ i, v_eq from the wrapped
               ^                                              stator ] --> i (a state fn)
               +-------------------- i <---------------------------+
                                              v_eq --> [ wrapped rotor ] --> delta, omega, ...
    """
    spec = stator_flux_spec(model)
    return spec.build(name=name or spec.name, **values)


def stator_initial_conditions(model: str, values: Mapping[str, float], v: complex,
                              s: complex) -> tuple[dict[str, float], dict[str, Any]]:
    r"""Steady state of the machine with stator flux states at terminal ``v`` delivering ``s``.

    The wrapped model's own initial conditions (the rotor states and inputs, unchanged) and
    the flux :math:`\bar\psi_0 = -\jmath(\bar v + R_s\bar\imath)`,
    :math:`\bar\imath = (S/\bar v)^*`.
    """
    check_choice("stator_initial_conditions", "model", model, STATOR_MODELS)
    states, inputs = _MODELS[model][1](values, v, s)
    v, s = complex(v), complex(s)
    psi = -1j * (v + values["R_s"] * (s / v).conjugate())
    return {**states, "psi_d": psi.real, "psi_q": psi.imag}, inputs
