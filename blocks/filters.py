"""Linear filters and the PI controller."""

from __future__ import annotations

from blocks.core import BlockSpec, Param, check_ordered, factory

__all__ = ["lag", "washout", "pi_controller"]

_T = dict(unit="s", low=0.0, low_open=True)


def _lag_spec() -> BlockSpec:
    return BlockSpec(
        name="lag", states=("x",), inputs=("u",), outputs=("y",),
        params=(Param("T", 1.0, description="time constant", **_T),
                Param("K", 1.0, "-", "static gain")),
        dynamics=lambda x, u, p, m: {"x": (p.K * u.u - x.x) / p.T},
        output=lambda x, u, p, m: {"y": x.x},
        init=lambda u, p: {"x": p.K * u.u},
    )


@factory(_lag_spec)
def lag():
    r"""First-order lag  T dy/dt = K u - y.

    Transfer function :math:`K / (1 + s T)`; step response
    :math:`y(t) = K (1 - e^{-t/T})`.

    ::

        u --> [ K / (1 + sT) ] --> y
    """


def _washout_spec() -> BlockSpec:
    return BlockSpec(
        name="washout", states=("x",), inputs=("u",), outputs=("y",),
        params=(Param("T", 1.0, description="wash-out time constant", **_T),
                Param("K", 1.0, "-", "high-frequency gain")),
        dynamics=lambda x, u, p, m: {"x": (u.u - x.x) / p.T},
        output=lambda x, u, p, m: {"y": p.K * (u.u - x.x)},
        init=lambda u, p: {"x": u.u},
    )


@factory(_washout_spec)
def washout():
    r"""Wash-out (high-pass) filter  y = K sT / (1 + sT) u.

    Realised as  T dx/dt = u - x,  y = K (u - x).  Step response
    :math:`y(t) = K e^{-t/T}`; at steady state x = u and y = 0.

    ::

        u --> [ K sT / (1 + sT) ] --> y
    """


def _pi_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        y_unlim = p.Kp * u.e + x.xi
        y = m.maximum(p.y_min, m.minimum(p.y_max, y_unlim))
        return {"xi": p.Ki * u.e + p.Kaw * (y - y_unlim)}

    def output(x, u, p, m):
        y_unlim = p.Kp * u.e + x.xi
        return {"y": m.maximum(p.y_min, m.minimum(p.y_max, y_unlim))}

    return BlockSpec(
        name="pi", states=("xi",), inputs=("e",), outputs=("y",),
        params=(Param("Kp", 1.0, "-", "proportional gain"),
                Param("Ki", 1.0, "1/s", "integral gain"),
                Param("Kaw", 0.0, "1/s", "back-calculation (anti-windup) gain", low=0.0),
                Param("y_min", -1e9, "-", "lower output limit"),
                Param("y_max", 1e9, "-", "upper output limit")),
        dynamics=dynamics, output=output,
        init=lambda u, p: {"xi": 0.0},
        check=lambda values, owner: check_ordered(values, owner, "y_min", "y_max"),
    )


@factory(_pi_spec)
def pi_controller():
    r"""PI controller with output saturation and back-calculation anti-windup.

    .. math::

        \bar y = K_p e + \xi, \qquad y = \mathrm{sat}_{[y_{min}, y_{max}]}(\bar y),
        \qquad \dot\xi = K_i e + K_{aw} (y - \bar y).

    With ``Kaw = 0`` the integrator winds up under a saturated output; with
    ``Kaw > 0`` the state settles where K_i e = K_aw (\bar y - y), so the
    excess over the limit stays bounded by K_i |e| / K_aw.

    ::

        e --+--[ Kp ]---------------+--> ybar --[ sat ]--+--> y
            |                       |                    |
            +--[ Ki ]--(+)--[ 1/s ]-+        ybar -(-)---+
                        ^                         |
                        +-------[ Kaw ]-----------+
    """
