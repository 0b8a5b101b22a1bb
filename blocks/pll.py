r"""The synchronising PLL of a converter: the frame of its controller (in place of the ideal
voltage-aligned frame), for the dynamic-phasor studies.

:func:`blocks.estimators.srf_pll` estimates the frequency for the CF estimators: its phase
detector is normalised (:math:`\sin(\theta_v - \hat\theta)`), its gains are the estimator's
(0.05, 0.1) and it returns :math:`\hat\theta` and :math:`\hat\omega` only.  A converter's
synchronising PLL needs the frame itself, :math:`e^{\jmath\hat\theta}` and the voltage in it,
and is usually the textbook SRF-PLL whose phase detector is the q component of the voltage in
the PLL frame (un-normalised, so its loop gain scales with :math:`|v|`).  :func:`frame_pll` is
that PLL, built on the same equations (:func:`blocks.estimators.srf_pll`'s trace, its gains
multiplied by :math:`|v|` to undo the normalisation; ``normalised=True`` keeps it):

.. math::

    \bar v_c = \bar v\,e^{-\jmath\hat\theta}, \quad e = v_{c,q} = |v|\sin(\theta_v - \hat\theta),
    \quad \Delta\hat\omega = K_p e + \xi, \quad \dot\xi = K_i e, \quad
    \dot{\hat\theta} = \omega_b\,\Delta\hat\omega, \quad
    \hat\omega = \omega_o + \omega_b\,\Delta\hat\omega .

:math:`\hat\theta` is the angle of the controller's d axis in the network frame rotating at
:math:`\omega_o`; a control-frame current :math:`\bar\imath_c` enters the network as
:math:`\bar\imath_c e^{\jmath\hat\theta}` (outputs ``cos``, ``sin``).

Normalisation (what the gains mean).  Linearised about a voltage of magnitude :math:`V`, the
closed loop from :math:`\theta_v` to :math:`\hat\theta` has the characteristic polynomial

.. math::

    s^2 + \omega_b K_p V\, s + \omega_b K_i V = 0
    \qquad (V \to 1 \text{ with } \texttt{normalised=True}).

With the default :math:`\omega_b = \omega_o` the loop-filter output is a frequency deviation
in pu (:math:`K_p` in pu frequency per pu voltage, as the estimator PLL of
:mod:`blocks.estimators`): the paper's :math:`K_p = 0.2`, :math:`K_i = 1` place the poles at
-5.4 and -70.0 1/s (:math:`V = 1`).  With :math:`\omega_b = 1` the gains are in rad/s per pu
voltage and the same numbers give :math:`s^2 + 0.2 s + 1` (1 rad/s, damping 0.1), the other
reading of the paper's values; the paper does not say which it uses.
"""

from __future__ import annotations

from blocks.core import BlockSpec, Cx, Overlay, Param, factory
from blocks.estimators import srf_pll
from blocks.outer import OMEGA_O

__all__ = ["frame_pll"]

_SRF = srf_pll.spec()


def _frame_spec(normalised: bool = False) -> BlockSpec:
    if not isinstance(normalised, bool):
        raise TypeError(f"frame_pll: option 'normalised' = {normalised!r} must be a bool")

    def loop(u, p, m):
        g = 1 if normalised else m.mag(u.cx("v"))      # undo srf_pll's 1/|v|
        return Overlay(p, Kp_w=p.K_p * g, Ki_w=p.K_i * g, omega_o=p.omega_b)

    def dynamics(x, u, p, m):
        return dict(_SRF.dynamics(x, u, loop(u, p, m), m))

    def output(x, u, p, m):
        rate = _SRF.dynamics(x, u, loop(u, p, m), m)["theta"]
        c, s = m.cos(x.theta), m.sin(x.theta)
        v_c = u.cx("v") * Cx(c, -s)
        return {"theta": x.theta, "omega": p.omega_o + rate, "cos": c, "sin": s,
                "v_c_d": v_c.d, "v_c_q": v_c.q}

    return BlockSpec(
        name="frame_pll", states=_SRF.states, inputs=("v_d", "v_q"),
        outputs=("theta", "omega", "cos", "sin", "v_c_d", "v_c_q"),
        params=(Param("K_p", 0.2, "pu/pu", "loop-filter proportional gain (frequency per "
                      "voltage, in units of omega_b)", low=0.0, low_open=True),
                Param("K_i", 1.0, "pu/(pu s)", "loop-filter integral gain (in units of "
                      "omega_b)", low=0.0, low_open=True),
                Param("omega_b", OMEGA_O, "rad/s", "frequency base of the loop-filter output "
                      "(omega_o: gains in pu; 1: gains in rad/s)", low=0.0, low_open=True),
                Param("omega_o", OMEGA_O, "rad/s", "network frame angular frequency",
                      low=0.0, low_open=True)),
        dynamics=dynamics, output=output, init=_SRF.init)


@factory(_frame_spec, options={"normalised": False})
def frame_pll():
    r"""SRF-PLL giving the controller frame :math:`e^{\jmath\hat\theta}` (module docstring).

    Linearised poles: roots of :math:`s^2 + \omega_b K_p V s + \omega_b K_i V`
    (:math:`V = |v|`; 1 if ``normalised``).  Outputs: ``theta`` (rad, network frame),
    ``omega`` (rad/s, absolute), ``cos``, ``sin`` (the rotation to the network frame),
    ``v_c_d``, ``v_c_q`` (the voltage in the controller frame; :math:`v_{c,q} = 0` when
    locked).

    ::

        v --> [ x e^{-j theta} ] --v_c--> (v_c_q) --> [ K_p + K_i/s ] --dw--> [ omega_b/s ]
                    ^                                                            |
                    +------------------------------ theta -----------------------+
    """
