r"""The paper's printed forms, transcribed exactly, against their corrections.

Each erratum is a pair of checks: the printed form (an expected
non-identity, ``holds=False`` with a large residual) and the corrected form
(an identity).  :func:`errata_table` gives the rows
``{equation, printed, corrected, printed_holds, corrected_holds}``.

Errata of ``eta-control-paper.tex``:

* eq. (park2cf), third line, the imaginary part: printed
  :math:`(v_d\dot v_q - v_d\dot v_d)/(v_q^2 + v_q^2)`, two typos; corrected
  :math:`(v_d\dot v_q - v_q\dot v_d)/(v_d^2 + v_q^2)`.  Either typo alone
  already breaks the identity.
* eq. (cmplx_freq), Appendix A, second line: printed
  :math:`(\dot v_h/v_h + \jmath\dot\alpha)\bar u`, the symbol of another
  quantity; corrected :math:`(\dot u/u + \jmath\dot\alpha)\bar u` with
  :math:`u = |\bar u|`.
* eq. (mu), Appendix D: printed :math:`\int_0^t|\bar\eta_r|\,d\tau =
  \int_0^t\sqrt{\rho_r^2 + (\omega_r-\omega_o)^2}\,d\tau`; the first integrand is
  :math:`\sqrt{\rho_r^2+\omega_r^2}`, so the equality fails; corrected
  :math:`\int_0^t|\bar\eta_r - \jmath\omega_o|\,d\tau`, the deviation from
  :math:`\bar\eta^{ref}` that the text describes.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from etadesign.symbolic.cf_forms import cf_from_definition, j, park_cf, real_function, t
from etadesign.symbolic.checks import Check, identity_check, to_jets

__all__ = ["Erratum", "ERRATA", "errata_checks", "errata_table"]


@dataclass(frozen=True)
class Erratum:
    """One printed equation and its correction (LaTeX), with where it is printed."""

    key: str
    equation: str
    printed: str
    corrected: str


ERRATA = (
    Erratum("park_omega", "eq. (park2cf), line 3 (imaginary part of the Park CF)",
            r"\frac{v_{d}\dot v_{q} - v_{d}\dot v_{d}}{v_{q}^2 + v_{q}^2}",
            r"\frac{v_{d}\dot v_{q} - v_{q}\dot v_{d}}{v_{d}^2 + v_{q}^2}"),
    Erratum("cf_definition", "eq. (cmplx_freq), Appendix A, line 2",
            r"\dot{\bar u} = \left(\frac{\dot v_h}{v_h} + \jmath\dot\alpha\right)\bar u",
            r"\dot{\bar u} = \left(\frac{\dot u}{u} + \jmath\dot\alpha\right)\bar u,"
            r"\ u = |\bar u|"),
    Erratum("mu_index", "eq. (mu), Appendix D",
            r"\int_0^t|\bar\eta_r|\,d\tau = \int_0^t\sqrt{\rho_r^2+(\omega_r-\omega_o)^2}\,d\tau",
            r"\int_0^t|\bar\eta_r - \jmath\omega_o|\,d\tau = "
            r"\int_0^t\sqrt{\rho_r^2+(\omega_r-\omega_o)^2}\,d\tau"),
)


def _park_omega() -> tuple[Check, Check, list[Check]]:
    vd, vq, th = real_function("v_d"), real_function("v_q"), real_function("theta_dq")
    eta = cf_from_definition(vd, vq, th)
    dvd, dvq = sp.diff(vd, t), sp.diff(vq, t)
    # the imaginary part of the definition minus omega_dq (from the jets, where re/im are safe)
    im_eta = sp.im(sp.expand(to_jets(eta, t))) - to_jets(sp.diff(th, t), t)
    printed = (vd * dvq - vd * dvd) / (vq**2 + vq**2)
    corrected = (vd * dvq - vq * dvd) / (vd**2 + vq**2)
    e = ERRATA[0]
    c_p = identity_check("erratum_park_omega_printed", r"\omega-\omega_{dq} = " + e.printed,
                         im_eta, to_jets(printed, t), expect_holds=False,
                         detail="printed form (paper), against the CF by definition.")
    c_c = identity_check("erratum_park_omega_corrected", r"\omega-\omega_{dq} = " + e.corrected,
                         im_eta, to_jets(corrected, t),
                         detail="corrected form, against the CF by definition.")
    partial = [
        identity_check("park_omega_numerator_only", "", im_eta,
                       to_jets((vd * dvq - vq * dvd) / (vq**2 + vq**2), t), expect_holds=False),
        identity_check("park_omega_denominator_only", "", im_eta,
                       to_jets((vd * dvq - vd * dvd) / (vd**2 + vq**2), t), expect_holds=False),
    ]
    # the printed derivation goes on to (d/dt + j omega_dq) v: only the corrected form gets there
    rho, _ = park_cf(vd, vq, sp.diff(th, t))
    v = vd + j * vq
    lhs = to_jets((rho + j * (sp.diff(th, t) + printed)) * v, t)
    rhs = to_jets(sp.diff(v, t) + j * sp.diff(th, t) * v, t)
    chain = identity_check("park_omega_printed_chain", "", lhs, rhs, expect_holds=False)
    return c_p, c_c, [*partial, chain]


def _cf_definition() -> tuple[Check, Check]:
    m, a = real_function("u_mag", positive=True), real_function("alpha")
    vh = real_function("v_h", positive=True)
    u = m * sp.exp(j * a)
    e = ERRATA[1]
    printed = (sp.diff(vh, t) / vh + j * sp.diff(a, t)) * u
    corrected = (sp.diff(m, t) / m + j * sp.diff(a, t)) * u
    c_p = identity_check("erratum_cf_definition_printed", e.printed, sp.diff(u, t), printed, t=t,
                         expect_holds=False,
                         detail="printed form: v_h is not the magnitude of u (an independent "
                                "positive function here).")
    c_c = identity_check("erratum_cf_definition_corrected", e.corrected, sp.diff(u, t),
                         corrected, t=t, detail="corrected form, u = |u|.")
    return c_p, c_c


def _mu_index() -> tuple[Check, Check]:
    rho, om = sp.Symbol("rho_r", real=True), sp.Symbol("omega_r", real=True)
    w = sp.Symbol("omega_o", positive=True)
    eta = rho + j * om
    target = rho**2 + (om - w) ** 2
    ranges = {"omega_o": (300.0, 450.0), "omega_r": (300.0, 450.0), "rho_r": (-5.0, 5.0)}
    e = ERRATA[2]
    c_p = identity_check("erratum_mu_index_printed", e.printed,
                         sp.expand(eta * sp.conjugate(eta)), target, ranges=ranges,
                         expect_holds=False,
                         detail="squared integrands: |eta|^2 - (rho^2 + (omega - omega_o)^2) = "
                                "omega_o (2 omega - omega_o).")
    d = eta - j * w
    c_c = identity_check("erratum_mu_index_corrected", e.corrected,
                         sp.expand(d * sp.conjugate(d)), target, ranges=ranges,
                         detail="squared integrands.")
    return c_p, c_c


def errata_checks() -> list[Check]:
    """The printed and corrected forms of every erratum, as checks."""
    p1, c1, extra = _park_omega()
    p2, c2 = _cf_definition()
    p3, c3 = _mu_index()
    notes = "; ".join(f"{x.name}: {'holds' if x.holds else 'fails'} (residual "
                      f"{x.max_residual:.3g})" for x in extra)
    p1 = Check(p1.name, p1.statement_latex, p1.holds, p1.max_residual,
               p1.detail + " Each typo alone: " + notes + ".", p1.expect_holds, p1.tolerance,
               p1.symbolic)
    return [p1, c1, p2, c2, p3, c3]


def errata_table(checks: list[Check] | None = None) -> list[dict[str, object]]:
    """Rows ``{equation, printed, corrected, printed_holds, corrected_holds}``.

    Also ``printed_residual`` and ``corrected_residual``.  ``checks`` defaults
    to :func:`errata_checks`.
    """
    cs = {c.name: c for c in (checks or errata_checks())}
    rows = []
    for e in ERRATA:
        p, c = cs[f"erratum_{e.key}_printed"], cs[f"erratum_{e.key}_corrected"]
        rows.append({"equation": e.equation, "printed": e.printed, "corrected": e.corrected,
                     "printed_holds": p.holds, "corrected_holds": c.holds,
                     "printed_residual": p.max_residual, "corrected_residual": c.max_residual})
    return rows
