r"""Subtransient synchronous machines of PSS/E: GENROU (round rotor) and GENSAL (salient pole).

Same ports and conventions as :mod:`blocks.machines` (network-frame terminal voltage ``v_d``,
``v_q``, mechanical torque ``T_M`` and field voltage ``E_fd`` in; the stator current injected
into the network ``i_d``, ``i_q`` out, rotor-frame quantities as extra outputs; rotor q axis at
the angle :math:`\delta` of the network frame; swing equation in torque form,
:math:`\dot\delta = \omega_s(\omega - 1)`, :math:`2H\dot\omega = T_M - T_E - D(\omega - 1)`),
per unit on the SYSTEM base (:func:`machine_values_from_dyr` converts a DYR record from its
machine base).

Equations (PSS/E Model Library, GENROU and GENSAL; the same equations in the public
PowerSimulationsDynamics.jl "Round Rotor Machine" documentation and the OpenIPSL models
validated against PSS/E), with :math:`x'' = x''_d = x''_q` and the leakage reactance
:math:`x_l`,

.. math::

    \gamma_{d1} = \frac{x'' - x_l}{x'_d - x_l}, \quad
    \gamma_{d2} = \frac{x'_d - x''}{(x'_d - x_l)^2}, \quad
    \gamma_{q1} = \frac{x'' - x_l}{x'_q - x_l}, \quad
    \gamma_{q2} = \frac{x'_q - x''}{(x'_q - x_l)^2}, \quad
    \gamma_{qd} = \frac{x_q - x_l}{x_d - x_l},

    \psi''_d = \gamma_{d1} E'_q + (1 - \gamma_{d1})\psi_{kd}, \qquad
    \psi''_q = \gamma_{q1} E'_d + (1 - \gamma_{q1})\psi_{kq}\quad\text{(GENROU)},

    X_{ad}I_{fd} = E'_q + (x_d - x'_d)\bigl(\gamma_{d1} I_d + \gamma_{d2}(E'_q - \psi_{kd})\bigr)
    + \mathrm{Sat}_d,

    T'_{d0}\dot E'_q = E_{fd} - X_{ad}I_{fd}, \qquad
    T''_{d0}\dot\psi_{kd} = E'_q - \psi_{kd} - (x'_d - x_l) I_d,

GENROU's q axis (transient and subtransient circuits)

.. math::

    T'_{q0}\dot E'_d = -E'_d - (x_q - x'_q)\bigl(\gamma_{q2}(E'_d - \psi_{kq})
    - \gamma_{q1} I_q\bigr) - \gamma_{qd}\,\mathrm{Sat}_q, \qquad
    T''_{q0}\dot\psi_{kq} = E'_d - \psi_{kq} + (x'_q - x_l) I_q,

GENSAL's q axis (one subtransient circuit, :math:`x'_q` absent)

.. math::

    T''_{q0}\dot\psi''_q = -\psi''_q + (x_q - x'') I_q,

and the stator, algebraic and affine in the terminal voltage because :math:`x''_d = x''_q`
(rotor frame, :math:`\bar z_r = z_d + \jmath z_q`):

.. math::

    \bar V_r = \bar E''_r - (R_s + \jmath x'')\bar I_r, \qquad
    \bar E''_r = \psi''_q + \jmath\psi''_d, \qquad
    T_E = \psi''_d I_q + \psi''_q I_d \;(= P + R_s|I|^2).

In the network frame :math:`\bar\imath = (\bar E'' - \bar v)/(R_s + \jmath x'')`: a Norton
source :math:`\bar E''/(R_s + \jmath x'')` behind the constant admittance
:math:`1/(R_s + \jmath x'')`, with no saliency term.

Saturation (:mod:`blocks.saturation`, the PSS/E quadratic :math:`S(x) = B(x - A)^2/x` through
:math:`S(1.0)` = ``S_10`` and :math:`S(1.2)` = ``S_12``):

* GENROU, on the magnitude of the subtransient (air-gap) flux, both axes, as PSS/E:
  :math:`\mathrm{Sat}_d = S(|\psi''|)\,\psi''_d`, :math:`\mathrm{Sat}_q = S(|\psi''|)\,\psi''_q`,
  :math:`|\psi''| = \sqrt{\psi''^2_d + \psi''^2_q}`;
* GENSAL, d axis only, on :math:`E'_q` as PSS/E's GENSAL (and OpenIPSL's, which is validated
  against it): :math:`\mathrm{Sat}_d = S(E'_q)\,E'_q`.  (PSLF's ``gensal`` saturates on
  :math:`\psi''_d` instead.)

Modelling decisions, where this differs from PSS/E: the speed multiplies neither the
subtransient flux in the stator equations nor the power (PSS/E's :math:`T_M = P_m/\omega`):
torque form with ``T_M`` an input, as the two-axis model of :mod:`blocks.machines`; the
difference is second order in :math:`\omega - 1` and zero at every steady state.  PSS/E
expects :math:`x_l < x''`; :math:`x_l \ge x''` (a non-positive damper leakage, as six machines
of the shipped IEEE 39-bus data) is accepted, as ANDES accepts it with a warning, because the
equations stay regular; :math:`x_l < x'_d, x'_q` (the :math:`\gamma` denominators) is required.

Limits of the reduction (tested): with :math:`\psi_{kd}, \psi_{kq}` at their quasi-steady values
:math:`E'_q - (x'_d - x_l)I_d`, :math:`E'_d + (x'_q - x_l)I_q` (the limit
:math:`T''_{d0}, T''_{q0} \to 0`) and no saturation, GENROU's current, torque and the rates of
:math:`\delta, \omega, E'_q, E'_d` are exactly those of the two-axis model with the same
:math:`x'_d, x'_q` (its saliency :math:`x'_d \ne x'_q` included).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Mapping
from typing import Any

from blocks.core import BlockSpec, Cx, Param, factory
from blocks.machines import check_machine_values, swing_rates, to_network_frame, to_rotor_frame
from blocks.outer import OMEGA_O
from blocks.saturation import check_saturation_points, saturation_product

__all__ = [
    "genrou_machine",
    "gensal_machine",
    "genrou_initial_conditions",
    "gensal_initial_conditions",
    "machine_values_from_dyr",
    "check_subtransient_values",
    "SATURATION_POINTS",
]

#: The flux values (pu) at which PSS/E gives the machine saturation ``S_10``, ``S_12``.
SATURATION_POINTS = (1.0, 1.2)

_POS = dict(low=0.0, low_open=True)
_COMMON = (
    Param("H", 3.0, "s", "inertia constant on the system base", **_POS),
    Param("D", 0.0, "pu/pu", "damping, pu torque per pu speed deviation", low=0.0),
    Param("x_d", 1.8, "pu", "d-axis synchronous reactance", **_POS),
    Param("x_q", 1.7, "pu", "q-axis synchronous reactance", **_POS),
    Param("x_d_prime", 0.3, "pu", "d-axis transient reactance x'_d", **_POS),
)
_XPP = Param("x_d_double_prime", 0.25, "pu", "subtransient reactance x''_d = x''_q", **_POS)
_XL = Param("x_l", 0.15, "pu", "stator leakage reactance", low=0.0)
_TD0P = Param("T_d0_prime", 6.0, "s", "d-axis open-circuit transient time constant T'_d0",
              **_POS)
_TD0PP = Param("T_d0_double_prime", 0.05, "s",
               "d-axis open-circuit subtransient time constant T''_d0", **_POS)
_TQ0PP = Param("T_q0_double_prime", 0.05, "s",
               "q-axis open-circuit subtransient time constant T''_q0", **_POS)
_SAT = (
    Param("S_10", 0.0, "-", "saturation S(1.0) (PSS/E quadratic)", low=0.0),
    Param("S_12", 0.0, "-", "saturation S(1.2) (PSS/E quadratic)", low=0.0),
)
_TAIL = (
    Param("R_s", 0.0, "pu", "stator resistance", low=0.0),
    Param("omega_s", OMEGA_O, "rad/s", "synchronous angular speed", **_POS),
)
_OUTPUTS = ("i_d", "i_q", "P", "Q", "T_E", "v_t", "delta", "omega", "i_rd", "i_rq", "v_rd",
            "v_rq", "psi_pp", "XadIfd")


def check_subtransient_values(values: Mapping[str, float], owner: str) -> None:
    """Cross-parameter rules of GENROU / GENSAL (raise ``ValueError`` naming the parameter).

    :math:`x_d \\ge x'_d \\ge x''`, :math:`x_q \\ge x'_q \\ge x''` (GENROU) or
    :math:`x_q \\ge x''` (GENSAL) (:func:`blocks.machines.check_machine_values`);
    :math:`x_l < x'_d`, :math:`x_l < x'_q`, :math:`x_l < x_d`, :math:`x_l < x_q` (the
    :math:`\\gamma` denominators); the saturation points (:mod:`blocks.saturation`).
    """
    check_machine_values(values, owner)
    q_next = "x_q_prime" if "x_q_prime" in values else "x_q"
    if values["x_d_double_prime"] > values[q_next]:
        raise ValueError(f"{owner}: parameter 'x_d_double_prime' = "
                         f"{values['x_d_double_prime']!r} exceeds {q_next!r} = "
                         f"{values[q_next]!r}; accepted: x_d_double_prime (= x''_q) <= {q_next}")
    for big in ("x_d_prime", "x_q_prime", "x_d", "x_q"):
        if big in values and not values["x_l"] < values[big]:
            raise ValueError(f"{owner}: parameter 'x_l' = {values['x_l']!r} is not below "
                             f"{big!r} = {values[big]!r}; accepted: 0 <= x_l < {big}")
    x1, x2 = SATURATION_POINTS
    check_saturation_points(owner, x1, values["S_10"], x2, values["S_12"],
                            ("1.0", "S_10", "1.2", "S_12"))


# --------------------------------------------------------------------------- shared equations
def _has(p: Any, name: str) -> bool:
    try:
        getattr(p, name)
    except AttributeError:
        return False
    return True


def _fluxes(x: Any, p: Any) -> tuple[Any, Any]:
    """Subtransient fluxes (psi''_d, psi''_q) from the states."""
    g_d1 = (p.x_d_double_prime - p.x_l) / (p.x_d_prime - p.x_l)
    psi_d = g_d1 * x.e_q + (1 - g_d1) * x.psi_kd
    if _has(p, "x_q_prime"):
        g_q1 = (p.x_d_double_prime - p.x_l) / (p.x_q_prime - p.x_l)
        return psi_d, g_q1 * x.e_d + (1 - g_q1) * x.psi_kq
    return psi_d, x.psi_q_pp


def _stator(x: Any, u: Any, p: Any, m: Any) -> dict[str, Any]:
    psi_d, psi_q = _fluxes(x, p)
    v_r = to_rotor_frame(u.cx("v"), x.delta, m)
    i_r = (Cx(psi_q, psi_d) - v_r) / Cx(p.R_s, p.x_d_double_prime)
    return {"psi_d": psi_d, "psi_q": psi_q, "v_r": v_r, "i_r": i_r,
            "i": to_network_frame(i_r, x.delta, m), "T_E": psi_d * i_r.q + psi_q * i_r.d}


def _saturation_d(x: Any, p: Any, s: Mapping[str, Any], m: Any) -> tuple[Any, Any]:
    """(Sat_d, S(|psi''|) or None): GENROU on |psi''|, GENSAL on E'_q (module docstring)."""
    x1, x2 = SATURATION_POINTS
    if _has(p, "x_q_prime"):
        mag = m.mag(Cx(s["psi_d"], s["psi_q"]))
        s_e = saturation_product(mag, x1, p.S_10, x2, p.S_12, m) / mag
        return s_e * s["psi_d"], s_e
    return saturation_product(x.e_q, x1, p.S_10, x2, p.S_12, m), None


def _field(x: Any, p: Any, i_d: Any, sat_d: Any) -> Any:
    """X_ad I_fd (module docstring)."""
    g_d1 = (p.x_d_double_prime - p.x_l) / (p.x_d_prime - p.x_l)
    g_d2 = (p.x_d_prime - p.x_d_double_prime) / (p.x_d_prime - p.x_l) ** 2
    return x.e_q + (p.x_d - p.x_d_prime) * (g_d1 * i_d + g_d2 * (x.e_q - x.psi_kd)) + sat_d


def _dynamics(x: Any, u: Any, p: Any, m: Any) -> dict[str, Any]:
    s = _stator(x, u, p, m)
    i_r = s["i_r"]
    sat_d, s_e = _saturation_d(x, p, s, m)
    out = {**swing_rates(x, u, p, s["T_E"]),
           "e_q": (u.E_fd - _field(x, p, i_r.d, sat_d)) / p.T_d0_prime,
           "psi_kd": (x.e_q - x.psi_kd - (p.x_d_prime - p.x_l) * i_r.d) / p.T_d0_double_prime}
    if s_e is not None:   # GENROU
        g_q1 = (p.x_d_double_prime - p.x_l) / (p.x_q_prime - p.x_l)
        g_q2 = (p.x_q_prime - p.x_d_double_prime) / (p.x_q_prime - p.x_l) ** 2
        g_qd = (p.x_q - p.x_l) / (p.x_d - p.x_l)
        xaq_i1q = (x.e_d + (p.x_q - p.x_q_prime) * (g_q2 * (x.e_d - x.psi_kq) - g_q1 * i_r.q)
                   + g_qd * s_e * s["psi_q"])
        out["e_d"] = -xaq_i1q / p.T_q0_prime
        out["psi_kq"] = (x.e_d - x.psi_kq + (p.x_q_prime - p.x_l) * i_r.q) / p.T_q0_double_prime
    else:                 # GENSAL
        out["psi_q_pp"] = (-x.psi_q_pp + (p.x_q - p.x_d_double_prime) * i_r.q) \
            / p.T_q0_double_prime
    return out


def _output(x: Any, u: Any, p: Any, m: Any) -> dict[str, Any]:
    s = _stator(x, u, p, m)
    v_r, i_r, i = s["v_r"], s["i_r"], s["i"]
    sat_d, _ = _saturation_d(x, p, s, m)
    return {"i_d": i.d, "i_q": i.q,
            "P": v_r.d * i_r.d + v_r.q * i_r.q, "Q": v_r.q * i_r.d - v_r.d * i_r.q,
            "T_E": s["T_E"], "v_t": m.mag(v_r), "delta": x.delta, "omega": x.omega,
            "i_rd": i_r.d, "i_rq": i_r.q, "v_rd": v_r.d, "v_rq": v_r.q,
            "psi_pp": m.mag(Cx(s["psi_d"], s["psi_q"])),
            "XadIfd": _field(x, p, i_r.d, sat_d)}


def _genrou_spec() -> BlockSpec:
    return BlockSpec(
        name="genrou", states=("delta", "omega", "e_q", "e_d", "psi_kd", "psi_kq"),
        inputs=("v_d", "v_q", "T_M", "E_fd"), outputs=_OUTPUTS,
        params=_COMMON + (
            Param("x_q_prime", 0.55, "pu", "q-axis transient reactance x'_q", **_POS),
            _XPP, _XL, _TD0P, _TD0PP,
            Param("T_q0_prime", 0.8, "s", "q-axis open-circuit transient time constant T'_q0",
                  **_POS),
            _TQ0PP) + _SAT + _TAIL,
        dynamics=_dynamics, output=_output,
        check=lambda values, owner: check_subtransient_values(values, owner),
    )


def _gensal_spec() -> BlockSpec:
    return BlockSpec(
        name="gensal", states=("delta", "omega", "e_q", "psi_kd", "psi_q_pp"),
        inputs=("v_d", "v_q", "T_M", "E_fd"), outputs=_OUTPUTS,
        params=_COMMON + (_XPP, _XL, _TD0P, _TD0PP, _TQ0PP) + _SAT + _TAIL,
        dynamics=_dynamics, output=_output,
        check=lambda values, owner: check_subtransient_values(values, owner),
    )


@factory(_genrou_spec)
def genrou_machine():
    r"""GENROU: round-rotor machine, 6th order, PSS/E quadratic saturation on :math:`|\psi''|`.

    States :math:`\delta` (rad), :math:`\omega` (pu), :math:`E'_q`, :math:`E'_d`,
    :math:`\psi_{kd}`, :math:`\psi_{kq}` (pu); equations in the module docstring.  Outputs as
    the two-axis machine, plus ``psi_pp`` (:math:`|\psi''|`) and ``XadIfd`` (field current
    :math:`X_{ad}I_{fd}`, equal to :math:`E_{fd}` at rest).  Initial conditions:
    :func:`genrou_initial_conditions`; data from a DYR record: :func:`machine_values_from_dyr`.

    ::

        E_fd -->(+)--[ 1/sT'd0 ]--E'q--[ psi_kd: 1/(1+sT''d0) ]--+--> psi''_d --+
                ^ -XadIfd (incl. S(|psi''|) psi''_d)                              |
        q axis: [ 1/sT'q0 ]--E'd--[ psi_kq: 1/(1+sT''q0) ]------> psi''_q --------+
                                                                                  v
        v -->[ i = (E'' - v)/(R_s + j x'') ]--> i, T_E --> [ swing: H, D ] --> delta, omega
    """


@factory(_gensal_spec)
def gensal_machine():
    r"""GENSAL: salient-pole machine, 5th order, PSS/E quadratic saturation on :math:`E'_q`.

    States :math:`\delta`, :math:`\omega`, :math:`E'_q`, :math:`\psi_{kd}`, :math:`\psi''_q`
    (``psi_q_pp``); equations in the module docstring.  Outputs as :func:`genrou_machine`.
    Initial conditions: :func:`gensal_initial_conditions`.
    """


# --------------------------------------------------------------------------- initialisation
def _terminal(values: Mapping[str, float], v: complex, s: complex, owner: str
              ) -> tuple[complex, complex, complex]:
    v, s = complex(v), complex(s)
    if not (math.isfinite(abs(v)) and abs(v) > 0):
        raise ValueError(f"{owner}: terminal voltage v = {v!r} must be finite and nonzero")
    if not math.isfinite(abs(s)):
        raise ValueError(f"{owner}: power s = {s!r} must be finite")
    i = (s / v).conjugate()
    return v, i, v + complex(values["R_s"], values["x_d_double_prime"]) * i


def genrou_initial_conditions(values: Mapping[str, float], v: complex, s: complex
                              ) -> tuple[dict[str, float], dict[str, float]]:
    r"""Steady state of GENROU at terminal voltage ``v`` delivering ``s = P + jQ`` (system base).

    Closed form, saturation included (the PSS/E procedure): :math:`\bar I = (S/\bar V)^*`,
    :math:`\bar E'' = \bar V + (R_s + \jmath x'')\bar I`, :math:`S_e = S(|\bar E''|)`; at rest
    :math:`(1 + \gamma_{qd}S_e)\psi''_q = (x_q - x'')I_q`, so the rotor q axis lies along
    :math:`(1 + \gamma_{qd}S_e)\bar E'' + \jmath(x_q - x'')\bar I`:
    :math:`\delta = \arg` of it (:math:`\arg(\bar V + (R_s + \jmath x_q)\bar I)` without
    saturation).  Then, in the rotor frame, :math:`E'_q = \psi''_d + (x'_d - x'')I_d`,
    :math:`\psi_{kd} = E'_q - (x'_d - x_l)I_d`, :math:`E'_d = \psi''_q - (x'_q - x'')I_q`,
    :math:`\psi_{kq} = E'_d + (x'_q - x_l)I_q`,
    :math:`E_{fd} = E'_q + (x_d - x'_d)I_d + S_e\psi''_d`, :math:`T_M = P + R_s|I|^2`.

    ``values``: the block's validated parameters (``genrou_machine.spec().resolve(...)``).

    Returns
    -------
    states : dict
        ``delta``, ``omega``, ``e_q``, ``e_d``, ``psi_kd``, ``psi_kq``.
    inputs : dict
        The equilibrium inputs ``v_d``, ``v_q``, ``T_M``, ``E_fd``.
    """
    p = values
    v, i, e2 = _terminal(p, v, s, "genrou_initial_conditions")
    x1, x2 = SATURATION_POINTS
    s_e = saturation_product(abs(e2), x1, p["S_10"], x2, p["S_12"]) / abs(e2)
    g_qd = (p["x_q"] - p["x_l"]) / (p["x_d"] - p["x_l"])
    delta = cmath.phase((1 + g_qd * s_e) * e2 + 1j * (p["x_q"] - p["x_d_double_prime"]) * i)
    rot = cmath.exp(-1j * (delta - math.pi / 2))
    i_r, e_r = i * rot, e2 * rot
    psi_d, psi_q = e_r.imag, e_r.real
    e_q = psi_d + (p["x_d_prime"] - p["x_d_double_prime"]) * i_r.real
    e_d = psi_q - (p["x_q_prime"] - p["x_d_double_prime"]) * i_r.imag
    states = {"delta": delta, "omega": 1.0, "e_q": e_q, "e_d": e_d,
              "psi_kd": e_q - (p["x_d_prime"] - p["x_l"]) * i_r.real,
              "psi_kq": e_d + (p["x_q_prime"] - p["x_l"]) * i_r.imag}
    e_fd = e_q + (p["x_d"] - p["x_d_prime"]) * i_r.real + s_e * psi_d
    return states, {"v_d": v.real, "v_q": v.imag, "T_M": complex(s).real + p["R_s"] * abs(i) ** 2,
                    "E_fd": e_fd}


def gensal_initial_conditions(values: Mapping[str, float], v: complex, s: complex
                              ) -> tuple[dict[str, float], dict[str, float]]:
    r"""Steady state of GENSAL at terminal voltage ``v`` delivering ``s`` (system base).

    :math:`\delta = \arg(\bar V + (R_s + \jmath x_q)\bar I)` (the q-axis saturation is absent),
    :math:`\psi''_q = (x_q - x'')I_q`, :math:`E'_q = \psi''_d + (x'_d - x'')I_d`,
    :math:`\psi_{kd} = E'_q - (x'_d - x_l)I_d`,
    :math:`E_{fd} = E'_q + S(E'_q)E'_q + (x_d - x'_d)I_d`, :math:`T_M = P + R_s|I|^2`.

    Returns
    -------
    states : dict
        ``delta``, ``omega``, ``e_q``, ``psi_kd``, ``psi_q_pp``.
    inputs : dict
        ``v_d``, ``v_q``, ``T_M``, ``E_fd``.
    """
    p = values
    v, i, e2 = _terminal(p, v, s, "gensal_initial_conditions")
    delta = cmath.phase(v + complex(p["R_s"], p["x_q"]) * i)
    rot = cmath.exp(-1j * (delta - math.pi / 2))
    i_r, e_r = i * rot, e2 * rot
    e_q = e_r.imag + (p["x_d_prime"] - p["x_d_double_prime"]) * i_r.real
    x1, x2 = SATURATION_POINTS
    e_fd = e_q + saturation_product(e_q, x1, p["S_10"], x2, p["S_12"]) \
        + (p["x_d"] - p["x_d_prime"]) * i_r.real
    states = {"delta": delta, "omega": 1.0, "e_q": e_q,
              "psi_kd": e_q - (p["x_d_prime"] - p["x_l"]) * i_r.real, "psi_q_pp": e_r.real}
    return states, {"v_d": v.real, "v_q": v.imag, "T_M": complex(s).real + p["R_s"] * abs(i) ** 2,
                    "E_fd": e_fd}


# --------------------------------------------------------------------------- DYR data
#: DYR parameter -> block parameter, GENROU and GENSAL (reactances, H, D converted by base).
_DYR_NAMES = {"tpdo": "T_d0_prime", "tppdo": "T_d0_double_prime", "tpqo": "T_q0_prime",
              "tppqo": "T_q0_double_prime", "h": "H", "d": "D", "xd": "x_d", "xq": "x_q",
              "xpd": "x_d_prime", "xpq": "x_q_prime", "xppd": "x_d_double_prime", "xl": "x_l",
              "s10": "S_10", "s12": "S_12"}
_IMPEDANCES = {"x_d", "x_q", "x_d_prime", "x_q_prime", "x_d_double_prime", "x_l", "R_s"}
_POWERS = {"H", "D"}


def machine_values_from_dyr(record: Any, mbase_mva: float, sbase_mva: float = 100.0,
                            r_s: float = 0.0) -> dict[str, float]:
    r"""Block parameters on the system base from a GENROU or GENSAL DYR record.

    DYR machine data are on the machine base ``MBASE`` (the RAW generator record's MBASE,
    :attr:`etadesign.network.CaseFile.mbase_mva`).  With :math:`k = S_{mbase}/S_{sbase}` and the
    same voltage base:

    * reactances and the stator resistance :math:`x_{sys} = x/k` (impedance base
      :math:`V^2/S`);
    * :math:`H_{sys} = kH` (stored energy over the base power) and :math:`D_{sys} = kD` (a
      torque per pu speed);
    * time constants, the saturation :math:`S(1.0)`, :math:`S(1.2)` (functions of the flux in
      pu of rated voltage) and :math:`E_{fd}` (a voltage) are unchanged.

    Then the machine's currents and powers are k times their machine-base values, which is
    what the network on the system base sees.  ``r_s`` is the stator resistance on the machine
    base (DYR records do not carry it; the RAW record's ZSORCE R is the usual source).
    """
    model = type(record).__name__
    if model not in ("GENROU", "GENSAL"):
        raise ValueError(f"machine_values_from_dyr: record model {model!r}; accepted: "
                         "'GENROU' or 'GENSAL'")
    if not (mbase_mva > 0 and sbase_mva > 0 and math.isfinite(mbase_mva * sbase_mva)):
        raise ValueError(f"machine_values_from_dyr: 'mbase_mva' = {mbase_mva!r}, 'sbase_mva' = "
                         f"{sbase_mva!r}; accepted: finite and > 0")
    k = mbase_mva / sbase_mva
    out: dict[str, float] = {"R_s": float(r_s)}
    for key, val in record.params().items():
        out[_DYR_NAMES[key]] = float(val)
    for key in out:
        if key in _IMPEDANCES:
            out[key] /= k
        elif key in _POWERS:
            out[key] *= k
    return out
