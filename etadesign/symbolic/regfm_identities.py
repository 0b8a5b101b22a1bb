r"""Identities of the REGFM_A1 P-f loop, on the block's traced equation (statement 7 of
:mod:`etadesign.symbolic.identities`).

7. the P-f loop is a swing equation :math:`M\dot{\Delta\omega} = P^{ref} - P_f -
   D\Delta\omega`, :math:`M = T_\omega/m_p`, :math:`D = 1/m_p`, and tends to the droop
   :math:`\Delta\omega = m_p(P^{ref} - P_f)` as :math:`T_\omega \to 0^+`.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from blocks.regfm import regfm_a1
from etadesign.symbolic.checks import N_POINTS, SEED, TOL_IDENTITY, Check, identity_check

__all__ = ["regfm_swing", "regfm_droop_limit"]


# --------------------------------------------------------------------------- 7
def _regfm():
    spec = regfm_a1.spec()
    tr = spec.trace()
    x = dict(zip(spec.states, tr.x, strict=True))
    f = dict(zip(spec.states, tr.f, strict=True))
    return spec, tr, x, f


_REGFM_RANGES = {"T_omega": (0.1, 30.0), "m_p": (1e-3, 0.1), "P_ref": (-2.0, 2.0),
                 "P_f": (-2.0, 2.0), "d_omega": (-0.05, 0.05)}


def regfm_swing() -> Check:
    r"""7. REGFM_A1 P-f loop: :math:`M\dot{\Delta\omega} = P^{ref} - P_f - D\Delta\omega`,
    :math:`M = T_\omega/m_p`, :math:`D = 1/m_p`, from the block's traced equation."""
    spec, tr, x, f = _regfm()
    T, mp, Pref = tr.p["T_omega"], tr.p["m_p"], tr.p["P_ref"]
    M, D = T / mp, 1 / mp
    dw = x["d_omega"]
    c1 = identity_check("regfm_swing", "", M * f["d_omega"], Pref - x["P_f"] - D * dw,
                        ranges=_REGFM_RANGES)
    # and the rotor-angle form: M/omega_o delta'' = P_ref - P_f - D/omega_o delta'
    wo = tr.p["omega_o"]
    ddelta = sp.diff(f["delta"], dw) * f["d_omega"]          # d/dt of omega_o * d_omega
    c2 = identity_check("regfm_swing_angle", "", M / wo * ddelta,
                        Pref - x["P_f"] - D / wo * f["delta"],
                        ranges={**_REGFM_RANGES, "omega_o": (300.0, 400.0)})
    return Check(
        "regfm_swing",
        r"\frac{T_\omega}{m_p}\dot{\Delta\omega} = P^{ref} - P_f - \frac{1}{m_p}\Delta\omega"
        r",\ M = T_\omega/m_p,\ D = 1/m_p",
        bool(c1.holds and c2.holds), max(c1.max_residual, c2.max_residual),
        "blocks.regfm traced with symbolic parameters (d_omega and delta equations); also "
        "M/omega_o d2delta/dt2 = P_ref - P_f - D/omega_o ddelta/dt. " + c1.detail,
        True, TOL_IDENTITY, bool(c1.symbolic and c2.symbolic))


def regfm_droop_limit() -> Check:
    r"""7. :math:`T_\omega\to0^+`: :math:`\Delta\omega = m_p(P^{ref} - P_f)`, a droop."""
    spec, tr, x, f = _regfm()
    T, mp, Pref = tr.p["T_omega"], tr.p["m_p"], tr.p["P_ref"]
    Tp = sp.Symbol("T_omega_pos", positive=True)
    tp = sp.Symbol("t", positive=True)
    w0 = sp.Symbol("Delta_omega_0", real=True)
    droop = mp * (Pref - x["P_f"])
    # candidate solution for constant P_f; the equation is linear, so it is the solution
    sol = droop + (w0 - droop) * sp.exp(-tp / Tp)
    ode = f["d_omega"].xreplace({x["d_omega"]: sol, T: Tp})
    expo = sp.simplify(sp.diff(sol, tp) - ode) + (sol.subs(tp, 0) - w0)
    lim = sp.simplify(sp.limit(sol, Tp, 0, "+") - droop)
    # the algebraic limit of the equation itself: T_omega f -> m_p (P_ref - P_f) - d_omega
    alg = sp.simplify(sp.limit(T * f["d_omega"], T, 0) - (droop - x["d_omega"]))
    proven = lim == 0 and expo == 0 and alg == 0
    fn = sp.lambdify([tp, Tp, mp, Pref, x["P_f"], w0], sol, modules="numpy")
    rng = np.random.default_rng(SEED)
    n = N_POINTS
    args = [rng.uniform(0.05, 5.0, n), np.full(n, 1e-6), rng.uniform(1e-3, 0.1, n),
            rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-0.05, 0.05, n)]
    with np.errstate(under="ignore"):
        val = fn(*args)
    res = float(np.max(np.abs(val - args[2] * (args[3] - args[4]))))
    return Check(
        "regfm_droop_limit",
        r"T_\omega\to 0^+:\ \Delta\omega(t) = m_p(P^{ref} - P_f)\ (t > 0)",
        bool(proven and res <= TOL_IDENTITY), res,
        "for constant P_f the traced d_omega equation (linear) is solved by "
        "m_p (P_ref - P_f) + (Delta_omega_0 - m_p (P_ref - P_f)) exp(-t/T_omega) "
        f"({'proven by substitution' if expo == 0 else 'NOT proven'}); its limit "
        f"T_omega -> 0+ at t > 0 is the droop ({'proven' if lim == 0 else 'NOT proven'}); "
        "numeric: the solution at T_omega = 1e-6 s against the droop for t in [0.05, 5] s.",
        True, TOL_IDENTITY, proven)


