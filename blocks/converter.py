"""Inner current loop of the converter."""

from __future__ import annotations

from blocks.core import BlockSpec, Param, factory

__all__ = ["inner_current_loop"]


def _inner_spec() -> BlockSpec:
    return BlockSpec(
        name="inner", states=("i_d", "i_q"), inputs=("i_ref_d", "i_ref_q"),
        outputs=("i_d", "i_q"),
        params=(Param("T_d", 1e-3, "s", "d-axis current-loop time constant",
                      low=0.0, low_open=True),
                Param("T_q", 1e-3, "s", "q-axis current-loop time constant",
                      low=0.0, low_open=True)),
        dynamics=lambda x, u, p, m: {"i_d": (u.i_ref_d - x.i_d) / p.T_d,
                                     "i_q": (u.i_ref_q - x.i_q) / p.T_q},
        output=lambda x, u, p, m: {"i_d": x.i_d, "i_q": x.i_q},
        init=lambda u, p: {"i_d": u.i_ref_d, "i_q": u.i_ref_q},
    )


@factory(_inner_spec)
def inner_current_loop():
    r"""Closed inner current loop as two first-order lags.

    .. math::

        T_d \frac{d i_d}{dt} = i_d^{ref} - i_d, \qquad
        T_q \frac{d i_q}{dt} = i_q^{ref} - i_q.

    Signals are in the converter's control frame (d along the synchronising
    voltage); injection is positive into the grid.

    ::

        i_ref_d --> [ 1/(1 + s T_d) ] --> i_d
        i_ref_q --> [ 1/(1 + s T_q) ] --> i_q
    """
