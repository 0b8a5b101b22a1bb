"""REGFM_A1 grid-forming control (droop-based GFM, W. Du et al., PNNL, 2023)."""

from __future__ import annotations

from blocks.core import BlockSpec, Param, factory
from blocks.outer import OMEGA_O

__all__ = ["regfm_a1"]

_POS = dict(low=0.0, low_open=True)


def _regfm_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        e_v = p.V_ref + p.m_q * (p.Q_ref - x.Q_f) - x.V_f
        return {
            "P_f": (u.P - x.P_f) / p.T_Pf,
            "Q_f": (u.Q - x.Q_f) / p.T_Qf,
            "V_f": (u.v_mag - x.V_f) / p.T_Vf,
            "d_omega": (p.m_p * (p.P_ref - x.P_f) - x.d_omega) / p.T_omega,
            "delta": p.omega_o * x.d_omega,
            "xi_v": p.K_i * e_v,
        }

    def output(x, u, p, m):
        e_v = p.V_ref + p.m_q * (p.Q_ref - x.Q_f) - x.V_f
        E = p.E0 + p.K_p * e_v + x.xi_v
        return {"e_d": E * m.cos(x.delta), "e_q": E * m.sin(x.delta), "E": E,
                "omega": p.omega_o * (1 + x.d_omega), "delta": x.delta}

    def init(u, p):
        return {"P_f": u.P, "Q_f": u.Q, "V_f": u.v_mag,
                "d_omega": p.m_p * (p.P_ref - u.P), "delta": p.delta0, "xi_v": 0.0}

    return BlockSpec(
        name="regfm", states=("P_f", "Q_f", "V_f", "d_omega", "delta", "xi_v"),
        inputs=("P", "Q", "v_mag"), outputs=("e_d", "e_q", "E", "omega", "delta"),
        params=(
            Param("T_omega", 20.0, "s", "P-f time constant (inertia M = T_omega/m_p)", **_POS),
            Param("m_p", 1e-3, "pu/pu", "P-f droop (damping D = 1/m_p)", **_POS),
            Param("K_p", 5.0, "pu/pu", "Q-V PI proportional gain", low=0.0),
            Param("K_i", 1.0, "pu/(pu s)", "Q-V PI integral gain", low=0.0),
            Param("m_q", 0.0, "pu/pu", "Q-V droop on the voltage set point", low=0.0),
            Param("T_Pf", 0.02, "s", "active-power measurement filter", **_POS),
            Param("T_Qf", 0.02, "s", "reactive-power measurement filter", **_POS),
            Param("T_Vf", 0.02, "s", "voltage measurement filter", **_POS),
            Param("P_ref", 0.0, "pu", "active-power set point"),
            Param("Q_ref", 0.0, "pu", "reactive-power set point"),
            Param("V_ref", 1.0, "pu", "voltage set point", **_POS),
            Param("E0", 1.0, "pu", "internal voltage at the operating point", **_POS),
            Param("delta0", 0.0, "rad", "internal angle at the operating point"),
            Param("omega_o", OMEGA_O, "rad/s", "nominal angular frequency", **_POS),
        ),
        dynamics=dynamics, output=output, init=init,
    )


@factory(_regfm_spec)
def regfm_a1():
    r"""REGFM_A1 internal-voltage controller: P-f and Q-V loops of a droop GFM.

    The converter is a voltage source :math:`E e^{\jmath\delta}` behind the
    coupling reactance X_L; the reactance, the current limit and the network
    solution belong to the plant (``source="voltage"``).  Equations:

    .. math::

        T_{Pf}\dot P_f = P - P_f, \quad T_{Qf}\dot Q_f = Q - Q_f, \quad
        T_{Vf}\dot V_f = |v| - V_f,

        T_\omega \dot{\Delta\omega} = m_p (P^{ref} - P_f) - \Delta\omega, \quad
        \dot\delta = \omega_o \Delta\omega,

        e_v = V^{ref} + m_q (Q^{ref} - Q_f) - V_f, \quad \dot\xi = K_i e_v, \quad
        E = E_0 + K_p e_v + \xi.

    Multiplying the P-f equation by 1/m_p gives the swing equation
    :math:`M \dot{\Delta\omega} = P^{ref} - P_f - D\Delta\omega` with
    :math:`M = T_\omega/m_p` and :math:`D = 1/m_p`; T_omega -> 0 is a pure
    droop.  Defaults: the method's study values (T_omega = 20 s,
    m_p = 0.001, K_p = 5, K_i = 1); filters 20 ms and no Q droop (m_q = 0)
    where the study leaves them unstated.  Taken literally these give
    M = 20 000 s and D = 1000 pu: on a few-second horizon the source behaves
    almost as an infinite bus.  Frequency and power-overload PI loops of the
    full model stay inactive inside the power limits and are not modelled.

    ::

        P --[TPf]--> (P_ref - .) --[ m_p/(1 + s T_omega) ]--dw--> [ omega_o/s ] --> delta
        Q --[TQf]--> (m_q (Q_ref - .)) --+
        |v|-[TVf]--(-)-------(V_ref +)---+--> [ K_p + K_i/s ] --(+E0)--> E
                                               e = E e^{j delta}
    """
