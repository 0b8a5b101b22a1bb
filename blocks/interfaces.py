r"""Network interfaces of an IBR: the current a converter injects into the network.

Devices of the full-network plant (:mod:`etadesign.plants.network_trace` wires them to the
network residual), each written once here and traced like every block.

Current source (``ibr_current_source``): the control-frame current :math:`\bar\imath_c = i_d
+ \jmath i_q` turned into the network frame, :math:`\bar\imath = \bar\imath_c
e^{\jmath\theta_c}`; ``frame="voltage"`` aligns the control frame with the terminal voltage,
:math:`e^{\jmath\theta_c} = \bar v/\sqrt{|\bar v|^2 + \epsilon^2}` (an ideal PLL),
``frame="fixed"`` keeps it at angle zero.

Voltage source behind a reactance with the REGFM_A1 current limit (``regfm_a1_interface``):
the unlimited current :math:`\bar\imath_u = (\bar e - \bar v_a)/(\jmath X_L)` at the voltage
:math:`\bar v_a` of the network solved with the source, and the injected current
:math:`\bar\imath = \bar\imath_u \min(1, I_{max}/|\bar\imath_u|)` (with
:math:`|\bar\imath_u| = \sqrt{i_{u,d}^2 + i_{u,q}^2 + \epsilon^2}`): scaled to :math:`I_{max}`
at the same angle (the spec's rule; the internal voltage that would produce it is
:math:`\bar v + \jmath X_L \bar\imath`).
"""

from __future__ import annotations

from blocks.core import BlockSpec, Param, check_choice, factory
from blocks.ops import EPS2

__all__ = ["ibr_current_source", "regfm_a1_interface", "INTERFACE_FRAMES"]

#: Control frames of the current source.
INTERFACE_FRAMES = ("voltage", "fixed")


def _current_source_spec(frame: str = "voltage") -> BlockSpec:
    check_choice("ibr_current_source", "frame", frame, INTERFACE_FRAMES)

    def output(x, u, p, m):
        if frame == "voltage":
            r = m.sqrt(u.v_d ** 2 + u.v_q ** 2 + EPS2)
            c, s = u.v_d / r, u.v_q / r
        else:
            c, s = 1, 0
        return {"i_net_d": u.i_d * c - u.i_q * s, "i_net_q": u.i_d * s + u.i_q * c,
                "cos": c, "sin": s}

    return BlockSpec(name="ibr_interface", states=(), inputs=("i_d", "i_q", "v_d", "v_q"),
                     outputs=("i_net_d", "i_net_q", "cos", "sin"), params=(), output=output)


@factory(_current_source_spec, options={"frame": "voltage"})
def ibr_current_source():
    r"""Current-source interface: :math:`\bar\imath = (i_d + \jmath i_q) e^{\jmath\theta_c}`.

    ::

        i_d, i_q --> [ x e^{j theta_c} ] --> i_net      (cos, sin) = e^{j theta_c}
                          ^
        v_d, v_q ---------+  (frame="voltage": theta_c = angle of v; "fixed": 0)
    """


def _regfm_interface_spec() -> BlockSpec:
    def output(x, u, p, m):
        i_d = (u.e_q - u.v_q) / p.X_L                     # (e - v)/(j X_L)
        i_q = -(u.e_d - u.v_d) / p.X_L
        mag = m.sqrt(i_d ** 2 + i_q ** 2 + EPS2)          # regularised: finite at i_u = 0
        scale = p.I_max / m.maximum(mag, p.I_max)           # min(1, I_max/|i_u|)
        return {"i_u_d": i_d, "i_u_q": i_q, "i_net_d": i_d * scale, "i_net_q": i_q * scale}

    return BlockSpec(
        name="ibr_interface", states=(), inputs=("e_d", "e_q", "v_d", "v_q"),
        outputs=("i_u_d", "i_u_q", "i_net_d", "i_net_q"),
        params=(Param("X_L", 0.15, "pu", "coupling reactance", low=0.0, low_open=True),
                Param("I_max", 2.4, "pu", "current limit", low=0.0, low_open=True)),
        output=output)


@factory(_regfm_interface_spec)
def regfm_a1_interface():
    r"""Voltage source behind :math:`jX_L` with the REGFM_A1 current limit.

    .. math::

        \bar\imath_u = \frac{\bar e - \bar v}{\jmath X_L}, \qquad
        \bar\imath = \bar\imath_u \min\left(1, \frac{I_{max}}{|\bar\imath_u|}\right)

    ``v`` is the terminal voltage of the network solved with the voltage source (the
    plant's first solution); ``i_net`` is injected as a current into the second.

    ::

        e_d, e_q --> [ (e - v)/(j X_L) ] --> i_u --> [ circle limit I_max ] --> i_net
        v_d, v_q ---------^
    """
