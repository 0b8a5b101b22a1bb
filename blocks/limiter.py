"""Circle current limiter with back-calculation for the eta integrator."""

from __future__ import annotations

from blocks.core import BlockSpec, Param, check_choice, factory

__all__ = ["circle_limiter", "BACKCALC_FORMS"]

#: Back-calculation forms: ``"eta"`` (default) -K_wu (1 - sigma) i_eta, parallel to
#: i_eta; ``"reference"`` K_wu (i_lim - i_ref), parallel to the total reference.
BACKCALC_FORMS = ("eta", "reference")


def _limiter_spec(backcalc: str = "eta") -> BlockSpec:
    check_choice("circle_limiter", "backcalc", backcalc, BACKCALC_FORMS)

    def sigma(u, p, m):
        mag2 = u.i_ref_d**2 + u.i_ref_q**2
        return m.where(mag2 <= p.i_max**2, 1, p.i_max / m.sqrt(mag2 + m.EPS2))

    def output(x, u, p, m):
        s = sigma(u, p, m)
        i_ref = u.cx("i_ref")
        i_lim = i_ref.scale(s)
        if backcalc == "eta":
            i_wu = u.cx("i_eta").scale(-p.K_wu * (1 - s))
        else:
            i_wu = (i_lim - i_ref).scale(p.K_wu)
        return {"i_lim_d": i_lim.d, "i_lim_q": i_lim.q,
                "i_wu_d": i_wu.d, "i_wu_q": i_wu.q, "sigma": s}

    inputs = ("i_ref_d", "i_ref_q") + (("i_eta_d", "i_eta_q") if backcalc == "eta" else ())
    return BlockSpec(
        name="limiter", states=(), inputs=inputs,
        outputs=("i_lim_d", "i_lim_q", "i_wu_d", "i_wu_q", "sigma"),
        params=(Param("i_max", 3.0, "pu", "maximum current magnitude (default inactive in "
                      "the base studies)", low=0.0, low_open=True),
                Param("K_wu", 100.0, "1/s", "back-calculation gain", low=0.0)),
        output=output,
    )


@factory(_limiter_spec, options={"backcalc": "eta"})
def circle_limiter():
    r"""Circle current limiter with a back-calculation signal.

    .. math::

        \sigma = \min\left(1, \frac{i_{max}}{|\bar\imath^{ref}|}\right), \qquad
        \bar\imath_{lim} = \sigma\, \bar\imath^{ref}.

    The magnitude is confined to the circle of radius ``i_max``; the angle is
    unchanged.  The back-calculation output ``i_wu`` is fed to the
    derivative of the eta integrator:

    * ``backcalc="eta"`` (default): :math:`\bar\imath_{wu} = -K_{wu} (1 - \sigma)
      \bar\imath_\eta`.  It is parallel to :math:`\bar\imath_\eta`, so it
      shrinks the magnitude of the eta current without turning it, which is
      the behaviour the method's description asks for, also when the slower
      reference :math:`\bar\imath^{ref_o}` is nonzero.
    * ``backcalc="reference"``: :math:`K_{wu} (\bar\imath_{lim} - \bar\imath^{ref})
      = -K_{wu}(1-\sigma)\bar\imath^{ref}`, the classic form.  It is parallel
      to the *total* reference and turns :math:`\bar\imath_\eta` whenever
      :math:`\bar\imath^{ref_o} \ne 0`.  Its inputs carry no ``i_eta``.

    Both vanish inside the circle (sigma = 1).  The ``"eta"`` form is
    expressed in the frame of its ``i_eta`` input; the ``"reference"`` form in
    the frame of ``i_ref``.

    ::

        i_ref --+--> [ x sigma ] ----------------------> i_lim
                |        ^
                +--> [ sigma = min(1, i_max/|i_ref|) ]
                                 |
        i_eta ------> [ -K_wu (1 - sigma) ] ----------> i_wu
    """
