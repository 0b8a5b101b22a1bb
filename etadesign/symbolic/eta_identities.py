r"""Identities of the branch currents and of the eta-control law (statements 4 and 5 of
:mod:`etadesign.symbolic.identities`).

4. branch current dynamics, single branch and several branches with a shunt:
   :math:`\tfrac{d}{dt}\bar\imath_{hk} = \bar Y(\bar v_h\bar\eta_h - \bar v_k\bar\eta_k)
   - \jmath\omega_{dq}\bar\imath_{hk}`;
5. eta-control: reduced known-admittance law, estimated = known, the regularised estimate
   and its limits, zero law at steady state, tracking implies
   :math:`\bar\eta_h = \bar\eta^{ref}`.
"""

from __future__ import annotations

import sympy as sp

from blocks import ops
from blocks.core import Cx
from blocks.eta import estimated_admittance
from etadesign.symbolic.cf_forms import bus_voltage_cf, complex_symbol, j, real_function, t
from etadesign.symbolic.checks import Check, identity_check

__all__ = ["branch_current", "branch_current_multi", "law_known", "law_estimated",
           "eta_known_reduces", "eta_estimated_equals_known", "eta_estimate_regularised",
           "eta_steady_state", "eta_tracking"]


# --------------------------------------------------------------------------- 4
def branch_current() -> Check:
    r"""4. :math:`\tfrac{d}{dt}\bar\imath_{hk} = \bar Y(\bar v_h\bar\eta_h - \bar v_k\bar\eta_k)
    - \jmath\omega_{dq}\bar\imath_{hk}` for :math:`\bar\imath_{hk} = \bar Y(\bar v_h-\bar v_k)`."""
    wdq = sp.diff(real_function("theta_dq"), t)
    Y = complex_symbol("Y")
    vh, eh = bus_voltage_cf("v_h", wdq)
    vk, ek = bus_voltage_cf("v_k", wdq)
    i_hk = Y * (vh - vk)
    return identity_check(
        "branch_current",
        r"\frac{d\bar\imath_{hk}}{dt} = \bar Y_{hk}(\bar v_h\bar\eta_h - \bar v_k\bar\eta_k)"
        r" - \jmath\,\omega_{dq}\,\bar\imath_{hk},\quad "
        r"\bar\imath_{hk} = \bar Y_{hk}(\bar v_h - \bar v_k)",
        sp.diff(i_hk, t), Y * (vh * eh - vk * ek) - j * wdq * i_hk, t=t,
        detail="constant complex Y; eta_h, eta_k written with the Park identities "
               "(component forms), omega_dq(t) = d theta_dq/dt.")


def branch_current_multi() -> Check:
    r"""4. Sum over two branches and a shunt (ground as :math:`\bar v = 0`)."""
    wdq = sp.diff(real_function("theta_dq"), t)
    vh, eh = bus_voltage_cf("v_h", wdq)
    terms, i_h = 0, 0
    for b in ("1", "2"):
        Y = complex_symbol("Y" + b)
        vk, ek = bus_voltage_cf("v_k" + b, wdq)
        i_b = Y * (vh - vk)
        i_h += i_b
        terms += Y * (vh * eh - vk * ek) - j * wdq * i_b
    Ysh = complex_symbol("Y_sh")
    i_sh = Ysh * (vh - 0)
    i_h += i_sh
    terms += Ysh * (vh * eh - 0) - j * wdq * i_sh   # ground: v_g eta_g = v_g' + j w v_g = 0
    return identity_check(
        "branch_current_multi",
        r"\frac{d\bar\imath_h}{dt} = \sum_{k\in\mathcal K}\left[\bar Y_{hk}(\bar v_h\bar\eta_h"
        r" - \bar v_k\bar\eta_k) - \jmath\,\omega_{dq}\bar\imath_{hk}\right],\quad"
        r" \mathcal K = \{k_1, k_2, \mathrm{ground}\}",
        sp.diff(i_h, t), terms, t=t,
        detail="two branches and a shunt Y_sh to ground (v_ground = 0, so v eta = 0 for it).")


# --------------------------------------------------------------------------- 5
def law_known(vh, vk, i_hk, eta_h, eta_k, Y, w_dq):
    r"""Known-admittance law of one branch: :math:`\bar Y(\bar v_h\bar\eta_h - \bar v_k\bar\eta_k)
    - \jmath\omega_{dq}\bar\imath_{hk}`."""
    return Y * (vh * eta_h - vk * eta_k) - j * w_dq * i_hk


def law_estimated(vh, vk, i_hk, eta_h, eta_k, w_dq):
    r"""Estimated-admittance law of one branch (the paper's form):
    :math:`\left(\frac{\bar v_h\bar\eta_h - \bar v_k\bar\eta_k}{\bar v_h - \bar v_k}
    - \jmath\omega_{dq}\right)\bar\imath_{hk}`."""
    return ((vh * eta_h - vk * eta_k) / (vh - vk) - j * w_dq) * i_hk


_W = sp.Symbol("omega_ref", positive=True)
_V_RANGES = {"v_h_d": (0.8, 1.2), "v_h_q": (-0.3, 0.3), "v_k_d": (0.8, 1.2),
             "v_k_q": (-0.6, -0.35), "omega_ref": (300.0, 450.0), "omega_k": (300.0, 450.0),
             "omega_h": (300.0, 450.0)}


def eta_known_reduces() -> Check:
    r"""5. With :math:`\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k)` the known law is
    :math:`-\bar Y\bar v_k(\bar\eta_k - \jmath\omega^{ref})`."""
    vh, vk, Y = complex_symbol("v_h"), complex_symbol("v_k"), complex_symbol("Y")
    ek = sp.Symbol("rho_k", real=True) + j * sp.Symbol("omega_k", real=True)
    L = law_known(vh, vk, Y * (vh - vk), j * _W, ek, Y, _W)
    return identity_check(
        "eta_known_reduces",
        r"\bar Y(\bar v_h\,\jmath\omega^{ref} - \bar v_k\bar\eta_k) - \jmath\omega^{ref}"
        r"\bar\imath_{hk} = -\bar Y\bar v_k(\bar\eta_k - \jmath\omega^{ref})",
        L, -Y * vk * (ek - j * _W), ranges=_V_RANGES,
        detail="eta_ref = j omega_ref, omega_dq = omega_ref, i_hk = Y (v_h - v_k): the law "
               "integrates the remote bus's CF deviation.")


def eta_estimated_equals_known() -> Check:
    r"""5. Estimated-admittance law equals the known-admittance law on the branch relation."""
    vh, vk, Y = complex_symbol("v_h"), complex_symbol("v_k"), complex_symbol("Y")
    eh = sp.Symbol("rho_h", real=True) + j * sp.Symbol("omega_h", real=True)
    ek = sp.Symbol("rho_k", real=True) + j * sp.Symbol("omega_k", real=True)
    w = sp.Symbol("omega_dq", real=True)
    i_hk = Y * (vh - vk)
    return identity_check(
        "eta_estimated_equals_known",
        r"\left(\frac{\bar v_h\bar\eta_h - \bar v_k\bar\eta_k}{\bar v_h - \bar v_k}"
        r" - \jmath\omega_{dq}\right)\bar\imath_{hk} = \bar Y(\bar v_h\bar\eta_h - \bar v_k"
        r"\bar\eta_k) - \jmath\omega_{dq}\bar\imath_{hk}\ \text{if}\ \bar\imath_{hk} ="
        r" \bar Y(\bar v_h - \bar v_k)",
        law_estimated(vh, vk, i_hk, eh, ek, w), law_known(vh, vk, i_hk, eh, ek, Y, w),
        ranges={**_V_RANGES, "omega_dq": (300.0, 450.0)},
        detail="any eta_h (held at eta_ref or measured), any omega_dq; v_h != v_k.")


def eta_estimate_regularised() -> Check:
    r"""5. The block's regularised estimate and its two limits.

    With :math:`\bar\imath = \bar Y\Delta\bar v`, :math:`\Delta\bar v = \bar v_h - \bar v_k`:
    :math:`\hat Y = \bar Y + \delta^2(\bar Y_{nom} - \bar Y)/(|\Delta\bar v|^2 + \delta^2)`,
    hence :math:`\hat Y \to \bar Y` as :math:`\delta\to 0` and
    :math:`\hat Y\to\bar Y_{nom}` as :math:`\Delta\bar v\to 0`.
    """
    syms = {n: sp.Symbol(n, real=True) for n in
            ("v_h_d", "v_h_q", "v_k_d", "v_k_q", "Y_d", "Y_q", "Yn_d", "Yn_q")}
    dv_min = sp.Symbol("dv_min", positive=True)
    vh, vk = Cx(syms["v_h_d"], syms["v_h_q"]), Cx(syms["v_k_d"], syms["v_k_q"])
    Y, Yn = Cx(syms["Y_d"], syms["Y_q"]), Cx(syms["Yn_d"], syms["Yn_q"])
    i_hk = Y * (vh - vk)
    est = estimated_admittance(i_hk, vh, vk, Yn, dv_min, ops)
    dv2 = (vh - vk).abs2()
    closed = Y + (Yn - Y).scale(dv_min**2 / (dv2 + dv_min**2))
    c = identity_check(
        "eta_estimate_regularised", "", [est.d, est.q], [closed.d, closed.q],
        ranges={"dv_min": (1e-3, 0.5)})
    # the limits, on the block's expression itself
    lim_delta = [sp.simplify(sp.limit(e, dv_min, 0, "+") - y)
                 for e, y in ((est.d, Y.d), (est.q, Y.q))]
    eps = sp.Symbol("epsilon", positive=True)
    toward = {syms["v_k_d"]: syms["v_h_d"] - eps * sp.Symbol("e_d", real=True),
              syms["v_k_q"]: syms["v_h_q"] - eps * sp.Symbol("e_q", real=True)}
    lim_dv = [sp.simplify(sp.limit(e.xreplace(toward), eps, 0, "+") - y)
              for e, y in ((est.d, Yn.d), (est.q, Yn.q))]
    limits_ok = all(z == 0 for z in lim_delta + lim_dv)
    return Check(
        "eta_estimate_regularised",
        r"\hat Y = \frac{\bar\imath_{hk}\Delta\bar v^* + \delta^2\bar Y_{nom}}{|\Delta\bar v|^2"
        r" + \delta^2} = \bar Y + \frac{\delta^2(\bar Y_{nom} - \bar Y)}{|\Delta\bar v|^2 +"
        r" \delta^2}\ \xrightarrow[\delta\to0]{}\ \bar Y,\ \xrightarrow[\Delta\bar v\to0]{}"
        r"\ \bar Y_{nom}",
        bool(c.holds and limits_ok), c.max_residual,
        "blocks.eta.estimated_admittance evaluated on symbols with i_hk = Y (v_h - v_k); "
        f"limits by sympy.limit: delta -> 0+ gives Y ({_proven(lim_delta)}), "
        f"v_k = v_h - eps e, eps -> 0+ gives Y_nom ({_proven(lim_dv)}). "
        + c.detail, True, c.tolerance, bool(c.symbolic and limits_ok))


def _proven(zeros: list[sp.Expr]) -> str:
    return "proven" if all(z == 0 for z in zeros) else "NOT proven"


def eta_steady_state() -> Check:
    r"""5. At a steady state (eta = j omega_o at every bus) the law is zero."""
    w = sp.Symbol("omega_o", positive=True)
    vh = complex_symbol("v_h")
    Ls, Le = 0, 0
    for b in ("1", "2"):
        Y, vk, ib = complex_symbol("Y" + b), complex_symbol("v_k" + b), complex_symbol("i_x" + b)
        Ls += law_known(vh, vk, Y * (vh - vk), j * w, j * w, Y, w)
        Le += law_estimated(vh, vk, ib, j * w, j * w, w)     # any branch current
    Ysh = complex_symbol("Y_sh")
    Ls += law_known(vh, 0, Ysh * vh, j * w, j * w, Ysh, w)
    ranges = {"omega_o": (300.0, 450.0), "v_k1_d": (0.2, 0.7), "v_k2_d": (1.3, 1.8),
              "v_h_d": (0.9, 1.1)}
    return identity_check(
        "eta_steady_state",
        r"\bar\eta_h = \bar\eta_k = \jmath\omega_o,\ \omega_{dq} = \omega_o\ \Rightarrow\ "
        r"L = \sum_k\left[\bar Y_{hk}(\bar v_h - \bar v_k)\jmath\omega_o - \jmath\omega_o"
        r"\bar\imath_{hk}\right] = 0",
        [Ls, Le], [0, 0], ranges=ranges,
        detail="known law (two branches and a shunt, i_hk = Y (v_h - v_k)) and estimated law "
               "(any measured i_hk): the wash-out and the integrator then see no input.")


def eta_tracking() -> Check:
    r"""5. Exact current tracking of the integrated law forces the held CF to eta_ref.

    Physical dynamics minus the law (K_eta = 1, no wash-out) is
    :math:`(\sum_k\bar Y_{hk} + \bar Y_{sh})\bar v_h(\bar\eta_h - \bar\eta^{ref})` (local
    variant) or :math:`-\bar Y_{hk_1}\bar v_{k_1}(\bar\eta_{k_1} - \bar\eta^{ref})` (remote
    variant), so their equality has the unique solution :math:`\bar\eta = \bar\eta^{ref}`.
    """
    w = sp.Symbol("omega_dq", real=True)
    rh, wh = sp.Symbol("rho_h", real=True), sp.Symbol("omega_h", real=True)
    rr, wr = sp.Symbol("rho_ref", real=True), sp.Symbol("omega_ref", real=True)
    eh, eref = rh + j * wh, rr + j * wr
    vh = complex_symbol("v_h")
    Ys = [complex_symbol("Y1"), complex_symbol("Y2")]
    vks = [complex_symbol("v_k1"), complex_symbol("v_k2")]
    eks = [sp.Symbol(f"rho_k{b}", real=True) + j * sp.Symbol(f"omega_k{b}", real=True)
           for b in ("1", "2")]
    Ysh = complex_symbol("Y_sh")

    def total(e_h, e_k):
        s = sum(law_known(vh, vk, Y * (vh - vk), e_h, ek, Y, w)
                for Y, vk, ek in zip(Ys, vks, e_k, strict=True))
        return s + law_known(vh, 0, Ysh * vh, e_h, 0, Ysh, w)

    phys = total(eh, eks)
    local = total(eref, eks)
    remote = total(eh, [eref, eks[1]])
    c = identity_check(
        "eta_tracking", "",
        [phys - local, phys - remote],
        [(Ys[0] + Ys[1] + Ysh) * vh * (eh - eref), -Ys[0] * vks[0] * (eks[0] - eref)])
    # uniqueness: solve the two real equations for the held CF
    re, im = (phys - local).expand().as_real_imag()
    sol_l = sp.solve([re, im], [rh, wh], dict=True)
    rk1, wk1 = sp.Symbol("rho_k1", real=True), sp.Symbol("omega_k1", real=True)
    re, im = (phys - remote).expand().as_real_imag()
    sol_r = sp.solve([re, im], [rk1, wk1], dict=True)
    unique = (len(sol_l) == 1 and sp.simplify(sol_l[0][rh] - rr) == 0
              and sp.simplify(sol_l[0][wh] - wr) == 0 and len(sol_r) == 1
              and sp.simplify(sol_r[0][rk1] - rr) == 0 and sp.simplify(sol_r[0][wk1] - wr) == 0)
    return Check(
        "eta_tracking",
        r"\frac{d\bar\imath_h}{dt}\Big|_{\text{network}} = \sum_k\left[\bar Y_{hk}(\bar v_h"
        r"\bar\eta^{ref} - \bar v_k\bar\eta_k) - \jmath\omega_{dq}\bar\imath_{hk}\right]"
        r"\ \Rightarrow\ \bar\eta_h = \bar\eta^{ref}",
        bool(c.holds and unique), c.max_residual,
        "two branches and a shunt; network side from identity 4, law with eta_h held at "
        "eta_ref (local) or eta_k1 held (remote); sympy.solve of the real and imaginary "
        f"parts for the held CF: {'unique solution eta_ref' if unique else 'NOT unique'} "
        "(requires (sum Y) v_h != 0, resp. Y v_k != 0). " + c.detail,
        True, c.tolerance, bool(c.symbolic and unique))


