r"""Synchronous machines: the two-axis (4th-order) and the classical (2nd-order) model.

Both follow Sauer & Pai (*Power System Dynamics and Stability*, 1998, ch. 6-7), per unit on
the system base, with the swing equation in torque form and the speed in per unit,

.. math::

    \frac{d\delta}{dt} = \omega_s(\omega - 1), \qquad
    2H\,\frac{d\omega}{dt} = T_M - T_E - D(\omega - 1),

which is Sauer & Pai's :math:`(2H/\omega_s)\,d\omega/dt = T_M - T_E - D(\omega - \omega_s)`
with :math:`\omega` in rad/s divided through by :math:`\omega_s` (so ``D`` here is in pu
torque per pu speed, :math:`D = \omega_s D_{SP}`).

Ports
-----
Every machine block takes the terminal voltage as a Park vector of the *network* frame
(inputs ``v_d``, ``v_q``: real and imaginary part of the bus phasor, frame rotating at
:math:`\omega_s`) and returns the stator current injected into the network in the same frame
(outputs ``i_d``, ``i_q``).  The rotor (machine) frame of Sauer & Pai has its q axis at the
angle :math:`\delta` of the network frame, so that

.. math::

    (x_{rd} + \jmath x_{rq})\, e^{\jmath(\delta - \pi/2)} = x_d + \jmath x_q
    \quad\text{(rotor frame -> network frame)},

i.e. :math:`v_{rd} = |v|\sin(\delta-\theta)`, :math:`v_{rq} = |v|\cos(\delta-\theta)` for a
bus voltage :math:`|v|e^{\jmath\theta}`.  Rotor-frame quantities are the outputs ``i_rd``,
``i_rq``, ``v_rd``, ``v_rq`` (Sauer & Pai's :math:`I_d, I_q, V_d, V_q`).

Because the stator equations are algebraic and *affine* in the terminal voltage, a network
solver can read the machine's Norton form from the traced output (the current at zero voltage
and its Jacobian with respect to ``v_d``, ``v_q``); saliency (:math:`x'_d \ne x'_q`) makes
that Jacobian a real 2x2 matrix that turns with :math:`2\delta`, not a complex scalar.  The
equations are written once, here; :mod:`etadesign.plants.network` uses them through the
blocks' lambdified functions and traces.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Mapping
from typing import Any

from blocks.core import Block, BlockSpec, Cx, Param, factory
from blocks.outer import OMEGA_O

__all__ = [
    "MACHINE_MODELS",
    "classical_machine",
    "two_axis_machine",
    "machine_values",
    "check_machine_values",
    "two_axis_initial_conditions",
    "classical_initial_conditions",
    "build_machine",
    "to_rotor_frame",
    "to_network_frame",
    "swing_rates",
]

#: Names of the machine models.
MACHINE_MODELS = ("two-axis", "classical")

_POS = dict(low=0.0, low_open=True)

_H = Param("H", 3.0, "s", "inertia constant on the system base", **_POS)
_D = Param("D", 0.0, "pu/pu", "damping, pu torque per pu speed deviation", low=0.0)
_RS = Param("R_s", 0.0, "pu", "stator resistance", low=0.0)
_WS = Param("omega_s", OMEGA_O, "rad/s", "synchronous angular speed", **_POS)
_XDP = Param("x_d_prime", 0.2, "pu", "d-axis transient reactance x'_d", **_POS)

_OUTPUTS = ("i_d", "i_q", "P", "Q", "T_E", "v_t", "delta", "omega")


def _to_rotor(z: Cx, delta: Any, m: Any) -> Cx:
    r"""Network frame -> rotor frame: :math:`z\,e^{-\jmath(\delta - \pi/2)}`."""
    s, c = m.sin(delta), m.cos(delta)
    return Cx(z.d * s - z.q * c, z.d * c + z.q * s)


def _to_network(z: Cx, delta: Any, m: Any) -> Cx:
    r"""Rotor frame -> network frame: :math:`z\,e^{\jmath(\delta - \pi/2)}`."""
    s, c = m.sin(delta), m.cos(delta)
    return Cx(z.d * s + z.q * c, -z.d * c + z.q * s)


def _swing(x: Any, u: Any, p: Any, t_e: Any) -> dict[str, Any]:
    return {"delta": p.omega_s * (x.omega - 1),
            "omega": (u.T_M - t_e - p.D * (x.omega - 1)) / (2 * p.H)}


# --------------------------------------------------------------------------- two-axis model
def _two_axis_stator(x: Any, u: Any, p: Any, m: Any) -> dict[str, Any]:
    v_r = _to_rotor(u.cx("v"), x.delta, m)
    dd, dq = x.e_d - v_r.d, x.e_q - v_r.q
    det = p.R_s**2 + p.x_d_prime * p.x_q_prime
    i_r = Cx((p.R_s * dd + p.x_q_prime * dq) / det, (-p.x_d_prime * dd + p.R_s * dq) / det)
    t_e = x.e_d * i_r.d + x.e_q * i_r.q + (p.x_q_prime - p.x_d_prime) * i_r.d * i_r.q
    return {"v_r": v_r, "i_r": i_r, "i": _to_network(i_r, x.delta, m), "T_E": t_e}


def _two_axis_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        s = _two_axis_stator(x, u, p, m)
        i_r = s["i_r"]
        return {**_swing(x, u, p, s["T_E"]),
                "e_q": (-x.e_q - (p.x_d - p.x_d_prime) * i_r.d + u.E_fd) / p.T_d0_prime,
                "e_d": (-x.e_d + (p.x_q - p.x_q_prime) * i_r.q) / p.T_q0_prime}

    def output(x, u, p, m):
        s = _two_axis_stator(x, u, p, m)
        v_r, i_r, i = s["v_r"], s["i_r"], s["i"]
        return {"i_d": i.d, "i_q": i.q,
                "P": v_r.d * i_r.d + v_r.q * i_r.q, "Q": v_r.q * i_r.d - v_r.d * i_r.q,
                "T_E": s["T_E"], "v_t": m.mag(v_r), "delta": x.delta, "omega": x.omega,
                "i_rd": i_r.d, "i_rq": i_r.q, "v_rd": v_r.d, "v_rq": v_r.q}

    return BlockSpec(
        name="machine", states=("delta", "omega", "e_q", "e_d"),
        inputs=("v_d", "v_q", "T_M", "E_fd"),
        outputs=_OUTPUTS + ("i_rd", "i_rq", "v_rd", "v_rq"),
        params=(
            _H, _D,
            Param("x_d", 1.0, "pu", "d-axis synchronous reactance", **_POS),
            _XDP,
            Param("x_q", 1.0, "pu", "q-axis synchronous reactance", **_POS),
            Param("x_q_prime", 0.2, "pu", "q-axis transient reactance x'_q", **_POS),
            Param("T_d0_prime", 6.0, "s", "d-axis open-circuit transient time constant", **_POS),
            Param("T_q0_prime", 0.5, "s", "q-axis open-circuit transient time constant", **_POS),
            _RS, _WS,
        ),
        dynamics=dynamics, output=output,
        check=lambda values, owner: check_machine_values(values, owner),  # defined below
    )


@factory(_two_axis_spec)
def two_axis_machine():
    r"""Two-axis (4th-order) synchronous machine (Sauer & Pai, ch. 7, the two-axis model).

    States :math:`\delta` (rad, angle of the q axis in the network frame), :math:`\omega` (pu),
    :math:`E'_q`, :math:`E'_d` (``e_q``, ``e_d``, pu).  Differential equations

    .. math::

        T'_{d0}\,\dot E'_q = -E'_q - (x_d - x'_d) I_d + E_{fd}, \qquad
        T'_{q0}\,\dot E'_d = -E'_d + (x_q - x'_q) I_q,

        \dot\delta = \omega_s(\omega - 1), \qquad
        2H\dot\omega = T_M - T_E - D(\omega - 1),

    electrical torque

    .. math::

        T_E = E'_d I_d + E'_q I_q + (x'_q - x'_d) I_d I_q
        \;(= \psi_d I_q - \psi_q I_d = P + R_s |I|^2),

    and the stator algebraic equations (rotor frame, saliency :math:`x'_d \ne x'_q` kept)

    .. math::

        E'_d - V_d - R_s I_d + x'_q I_q = 0, \qquad
        E'_q - V_q - R_s I_q - x'_d I_d = 0,

    solved for the current:
    :math:`I_d = (R_s\Delta_d + x'_q\Delta_q)/(R_s^2 + x'_d x'_q)`,
    :math:`I_q = (-x'_d\Delta_d + R_s\Delta_q)/(R_s^2 + x'_d x'_q)` with
    :math:`\Delta = E' - V`.  Here :math:`I_d, I_q, V_d, V_q` are the rotor-frame outputs
    ``i_rd, i_rq, v_rd, v_rq``; the inputs ``v_d, v_q`` and outputs ``i_d, i_q`` are the
    network-frame Park vectors (module docstring).  ``P``, ``Q`` are the terminal powers
    (:math:`P = V_dI_d + V_qI_q`, :math:`Q = V_qI_d - V_dI_q`), ``v_t`` the terminal voltage
    magnitude.  Initial conditions: :func:`two_axis_initial_conditions`.

    ::

        E_fd --> [ field: T'd0, x_d - x'_d ] --E'q--+
                 [ q-axis: T'q0, x_q - x'_q ] --E'd--+--> [ stator (x'_d, x'_q, R_s) ] --> i
        T_M ---(+)--> [ 1/(2Hs) ] --omega--> [ omega_s/s ] --delta--^        ^
                ^ -T_E - D(omega - 1)                                      v (terminal)
    """


# --------------------------------------------------------------------------- classical model
def _classical_stator(x: Any, u: Any, p: Any, m: Any) -> dict[str, Any]:
    e = Cx(p.E * m.cos(x.delta), p.E * m.sin(x.delta))
    i = (e - u.cx("v")) / Cx(p.R_s, p.x_d_prime)
    return {"e": e, "i": i, "T_E": (e * i.conj()).d}


def _classical_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        return _swing(x, u, p, _classical_stator(x, u, p, m)["T_E"])

    def output(x, u, p, m):
        s = _classical_stator(x, u, p, m)
        i, v = s["i"], u.cx("v")
        sv = v * i.conj()
        i_r = _to_rotor(i, x.delta, m)
        return {"i_d": i.d, "i_q": i.q, "P": sv.d, "Q": sv.q, "T_E": s["T_E"],
                "v_t": m.mag(v), "delta": x.delta, "omega": x.omega,
                "i_rd": i_r.d, "i_rq": i_r.q}

    return BlockSpec(
        name="machine", states=("delta", "omega"), inputs=("v_d", "v_q", "T_M"),
        outputs=_OUTPUTS + ("i_rd", "i_rq"),
        params=(_H, _D, _XDP,
                Param("E", 1.0, "pu", "internal EMF magnitude |E'| (constant)", **_POS),
                _RS, _WS),
        dynamics=dynamics, output=output,
        check=lambda values, owner: check_machine_values(values, owner),  # defined below
    )


@factory(_classical_spec)
def classical_machine():
    r"""Classical (2nd-order) synchronous machine: constant EMF behind the transient reactance.

    .. math::

        \bar E = E\,e^{\jmath\delta}, \qquad
        \bar\imath = \frac{\bar E - \bar v}{R_s + \jmath x'_d}, \qquad
        T_E = \Re(\bar E\,\bar\imath^*),

        \dot\delta = \omega_s(\omega - 1), \qquad 2H\dot\omega = T_M - T_E - D(\omega - 1).

    :math:`\delta` is the angle of :math:`\bar E` in the network frame (Sauer & Pai's
    classical model, ch. 7).  There is no field winding, hence no ``E_fd`` input: the
    classical model takes no exciter.  Initial conditions: :func:`classical_initial_conditions`.

    ::

        T_M --(+)--> [ 1/(2Hs) ] --omega--> [ omega_s/s ] --delta--> E e^{j delta}
               ^ -T_E - D(omega - 1)                                    |
               +------------------ T_E = Re(E i*) <-- [ 1/(R_s + j x'_d) ] <-- (E - v)
    """


# --------------------------------------------------------------------------- data and init
def machine_values(data: Any, model: str = "two-axis") -> dict[str, float]:
    """Block parameters of a machine from a :class:`etadesign.cases.MachineData` record.

    ``model="classical"`` keeps H, D, x'_d and R_s (E follows from the operating point).
    """
    if model == "two-axis":
        return {"H": data.h, "D": data.d, "x_d": data.x_d, "x_d_prime": data.x_d_prime,
                "x_q": data.x_q, "x_q_prime": data.x_q_prime, "T_d0_prime": data.t_d0_prime,
                "T_q0_prime": data.t_q0_prime, "R_s": data.r_s}
    if model == "classical":
        return {"H": data.h, "D": data.d, "x_d_prime": data.x_d_prime, "R_s": data.r_s}
    raise ValueError(f"machine_values: option 'model' = {model!r} is not one of "
                     f"{list(MACHINE_MODELS)}")


def check_machine_values(values: Mapping[str, float], owner: str) -> None:
    """Cross-parameter checks the per-parameter ranges cannot express.

    Requires :math:`x_d \\ge x'_d \\ge x''_d` and :math:`x_q \\ge x'_q \\ge x''_q` for the
    reactances present (``x_d``, ``x_d_prime``, ``x_d_double_prime`` and the q-axis ones): a
    transient reactance above the synchronous one makes the field (or q-axis) winding a
    negative resistance, :math:`(x_d - x'_d) I_d` driving :math:`E'_q` the wrong way.  The
    machine blocks run this check whenever their parameters are resolved.
    """
    for ax in ("d", "q"):
        chain = [n for n in (f"x_{ax}", f"x_{ax}_prime", f"x_{ax}_double_prime")
                 if values.get(n) is not None]
        for big, small in zip(chain, chain[1:], strict=False):
            if values[small] > values[big]:
                raise ValueError(f"{owner}: parameter {small!r} = {values[small]!r} exceeds "
                                 f"{big!r} = {values[big]!r}; accepted: {small} <= {big}")


def two_axis_initial_conditions(values: Mapping[str, float], v: complex,
                                s: complex) -> tuple[dict[str, float], dict[str, float]]:
    r"""Steady state of the two-axis machine at terminal voltage ``v`` delivering ``s = P + jQ``.

    Sauer & Pai's initial-condition procedure (ch. 7, example 7.1): :math:`\bar I = (S/\bar V)^*`,
    :math:`\delta = \arg(\bar V + (R_s + \jmath x_q)\bar I)`; rotor-frame
    :math:`I_{d,q}, V_{d,q}` by :math:`e^{-\jmath(\delta-\pi/2)}`;
    :math:`E'_d = (x_q - x'_q) I_q`, :math:`E'_q = V_q + R_s I_q + x'_d I_d`,
    :math:`E_{fd} = E'_q + (x_d - x'_d) I_d`, :math:`T_M = T_E = P + R_s|I|^2`,
    :math:`\omega = 1`.

    Returns
    -------
    states : dict
        ``delta``, ``omega``, ``e_q``, ``e_d``.
    inputs : dict
        The equilibrium inputs ``v_d``, ``v_q``, ``T_M``, ``E_fd``.
    """
    v, s = complex(v), complex(s)
    if abs(v) == 0:
        raise ValueError("two_axis_initial_conditions: zero terminal voltage")
    i = (s / v).conjugate()
    delta = cmath.phase(v + complex(values["R_s"], values["x_q"]) * i)
    rot = cmath.exp(-1j * (delta - math.pi / 2))
    i_r, v_r = i * rot, v * rot
    e_d = (values["x_q"] - values["x_q_prime"]) * i_r.imag
    e_q = v_r.imag + values["R_s"] * i_r.imag + values["x_d_prime"] * i_r.real
    e_fd = e_q + (values["x_d"] - values["x_d_prime"]) * i_r.real
    t_m = s.real + values["R_s"] * abs(i) ** 2
    return ({"delta": delta, "omega": 1.0, "e_q": e_q, "e_d": e_d},
            {"v_d": v.real, "v_q": v.imag, "T_M": t_m, "E_fd": e_fd})


def classical_initial_conditions(values: Mapping[str, float], v: complex,
                                 s: complex) -> tuple[dict[str, float], dict[str, float]]:
    r"""Steady state of the classical machine at terminal voltage ``v`` delivering ``s``.

    :math:`\bar E = \bar V + (R_s + \jmath x'_d)(S/\bar V)^*`; :math:`E = |\bar E|`,
    :math:`\delta = \arg\bar E`, :math:`T_M = \Re(\bar E\bar I^*)`, :math:`\omega = 1`.

    Returns
    -------
    states : dict
        ``delta``, ``omega``.
    inputs : dict
        ``v_d``, ``v_q``, ``T_M`` and the EMF magnitude ``E`` (a block parameter).
    """
    v, s = complex(v), complex(s)
    if abs(v) == 0:
        raise ValueError("classical_initial_conditions: zero terminal voltage")
    i = (s / v).conjugate()
    e = v + complex(values["R_s"], values["x_d_prime"]) * i
    return ({"delta": cmath.phase(e), "omega": 1.0},
            {"v_d": v.real, "v_q": v.imag, "T_M": (e * i.conjugate()).real, "E": abs(e)})


def build_machine(model: str, name: str, values: Mapping[str, float]) -> Block:
    """Build a machine block of the given model after the cross-parameter checks."""
    check_machine_values(values, name)
    if model == "two-axis":
        return two_axis_machine(name=name, **values)
    if model == "classical":
        return classical_machine(name=name, **values)
    raise ValueError(f"{name}: option 'machine' = {model!r} is not one of {list(MACHINE_MODELS)}")


#: Public names of the frame rotations and the swing equation, for the other machine models
#: (:mod:`blocks.genrou`), so that each is written once.
to_rotor_frame = _to_rotor
to_network_frame = _to_network
swing_rates = _swing
