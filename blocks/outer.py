"""Baseline outer loops: frequency droop and voltage PI."""

from __future__ import annotations

import math

from blocks.core import BlockSpec, Param, factory

__all__ = ["frequency_droop", "voltage_pi", "OMEGA_O"]

#: Nominal angular frequency of the 60 Hz system (rad/s).
OMEGA_O = 2 * math.pi * 60.0


def _droop_spec() -> BlockSpec:
    return BlockSpec(
        name="droop", states=("x",), inputs=("omega",), outputs=("i_d_ref",),
        params=(Param("R", 0.06, "pu", "droop (pu frequency per pu current)",
                      low=0.0, low_open=True),
                Param("T_f", 1.2, "s", "filter time constant", low=0.0, low_open=True),
                Param("i_d0", 0.0, "pu", "current set point (operating point)"),
                Param("omega_o", OMEGA_O, "rad/s", "nominal angular frequency",
                      low=0.0, low_open=True)),
        dynamics=lambda x, u, p, m: {
            "x": (-(u.omega / p.omega_o - 1) / p.R - x.x) / p.T_f},
        output=lambda x, u, p, m: {"i_d_ref": p.i_d0 + x.x},
        init=lambda u, p: {"x": -(u.omega / p.omega_o - 1) / p.R},
    )


@factory(_droop_spec)
def frequency_droop():
    r"""Frequency droop with a first-order filter on the d-axis current.

    .. math::

        T_f \frac{dx}{dt} = -\frac{\omega/\omega_o - 1}{R} - x, \qquad
        i_d^{ref} = i_{d0} + x.

    ``omega`` is the measured angular frequency of the terminal voltage in
    rad/s (output of a CF estimator).

    ::

        omega --> (-1/R (omega/omega_o - 1)) --> [ 1/(1 + s T_f) ] --(+ i_d0)--> i_d_ref
    """


def _vpi_spec() -> BlockSpec:
    def err(u, p):
        return p.v_ref - u.v_mag

    return BlockSpec(
        name="vpi", states=("xi",), inputs=("v_mag",), outputs=("i_q_ref",),
        params=(Param("K_p", 10.0, "pu/pu", "proportional gain", low=0.0),
                Param("K_i", 5.0, "pu/(pu s)", "integral gain", low=0.0),
                Param("v_ref", 1.0, "pu", "voltage set point", low=0.0, low_open=True),
                Param("i_q0", 0.0, "pu", "current set point (operating point)")),
        dynamics=lambda x, u, p, m: {"xi": p.K_i * err(u, p)},
        output=lambda x, u, p, m: {"i_q_ref": p.i_q0 - (p.K_p * err(u, p) + x.xi)},
        init=lambda u, p: {"xi": 0.0},
    )


@factory(_vpi_spec)
def voltage_pi():
    r"""Voltage-magnitude PI acting on the q-axis current.

    .. math::

        e = v^{ref} - |v|, \qquad \dot\xi = K_i e, \qquad
        i_q^{ref} = i_{q0} - (K_p e + \xi).

    A low voltage (e > 0) drives i_q negative: reactive injection, by the
    convention i_q < 0 for capacitive output with the voltage on the d axis.

    ::

        v_mag --(v_ref -)--> e --> [ K_p + K_i/s ] --(i_q0 -)--> i_q_ref
    """
