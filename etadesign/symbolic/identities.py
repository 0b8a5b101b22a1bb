r"""The identities behind eta-control, proven with sympy and checked numerically.

Every public function returns one :class:`~etadesign.symbolic.checks.Check`.
Complex quantities are written as ``x_d + j x_q`` in real symbols; functions
of time are sympy functions of ``t``, differentiated exactly and then turned
into jets for the simplification and the random evaluation.

The statements (per unit, eta in rad/s, rho in 1/s):

1. complex frequency: :math:`\dot{\bar u} = \bar\eta\,\bar u`,
   :math:`\bar\eta = \tfrac{d}{dt}\ln|\bar u| + \jmath\dot\alpha`;
2. Park derivative: :math:`\bar\eta\bar v = (\tfrac{d}{dt} + \jmath\omega_{dq})\bar v`,
   :math:`\rho = (v_d\dot v_d + v_q\dot v_q)/|v|^2`,
   :math:`\omega - \omega_{dq} = (v_d\dot v_q - v_q\dot v_d)/|v|^2`;
4. branch current dynamics, single branch and several branches with a shunt;
5. eta-control: reduced known-admittance law, estimated = known, the
   regularised estimate and its limits, zero law at steady state, tracking
   implies :math:`\bar\eta_h = \bar\eta^{ref}`;
6. circle limiter and its back-calculation (on the block's traced equations);
7. REGFM_A1 P-f loop as a swing equation, droop limit (traced equation);
8. the index mu as the arc length of :math:`\ln\bar v_r`.

(Item 3, the printed forms, is :mod:`etadesign.symbolic.errata`; item 9, small
signal, is :mod:`etadesign.symbolic.smallsignal`.)
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from scipy import integrate

from blocks import ops
from blocks.core import Cx
from blocks.eta import estimated_admittance
from blocks.limiter import circle_limiter
from blocks.regfm import regfm_a1
from etadesign.symbolic.checks import (
    N_POINTS,
    SEED,
    TOL_IDENTITY,
    Check,
    identity_check,
    is_zero,
    to_jets,
)

__all__ = [
    "OMEGA_O", "t", "park_cf", "cf_from_definition", "law_known", "law_estimated",
    "complex_frequency", "park_derivative", "park_components",
    "branch_current", "branch_current_multi",
    "eta_known_reduces", "eta_estimated_equals_known", "eta_estimate_regularised",
    "eta_steady_state", "eta_tracking",
    "limiter_magnitude_angle", "backcalc_eta_keeps_angle", "backcalc_reference_turns",
    "regfm_swing", "regfm_droop_limit", "mu_arc_length", "mu_arc_length_trajectory",
    "IDENTITIES",
]

#: Nominal angular frequency (rad/s).
OMEGA_O = 2 * math.pi * 60.0

j = sp.I
#: Time.
t = sp.Symbol("t", real=True)


def _f(name: str, positive: bool = False) -> sp.Expr:
    """A real (optionally positive) function of time."""
    if positive:
        return sp.Function(name, real=True, positive=True)(t)
    return sp.Function(name, real=True)(t)


def _cs(stem: str) -> sp.Expr:
    """The complex symbol ``stem_d + j stem_q`` in real symbols."""
    return sp.Symbol(stem + "_d", real=True) + j * sp.Symbol(stem + "_q", real=True)


def _cf(stem: str) -> sp.Expr:
    """The complex function ``stem_d(t) + j stem_q(t)``."""
    return _f(stem + "_d") + j * _f(stem + "_q")


def _parts(z: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    return sp.re(z), sp.im(z)


# --------------------------------------------------------------------------- derivation forms
def cf_from_definition(v_d: sp.Expr, v_q: sp.Expr, theta_dq: sp.Expr) -> sp.Expr:
    r"""CF of the vector :math:`\bar V = (v_d + \jmath v_q) e^{\jmath\theta_{dq}}` by definition.

    :math:`\bar\eta = \tfrac{d}{dt}\ln|\bar V| + \jmath\,\tfrac{d}{dt}\arg\bar V` with
    :math:`|\bar V| = \sqrt{v_d^2 + v_q^2}` and
    :math:`\arg\bar V = \theta_{dq} + \operatorname{atan2}(v_q, v_d)`.
    """
    mag = sp.sqrt(v_d**2 + v_q**2)
    return sp.diff(sp.log(mag), t) + j * sp.diff(theta_dq + sp.atan2(v_q, v_d), t)


def park_cf(v_d: sp.Expr, v_q: sp.Expr, omega_dq: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    r"""(rho, omega) from the dq components: the corrected Park identities.

    :math:`\rho = (v_d\dot v_d + v_q\dot v_q)/(v_d^2+v_q^2)`,
    :math:`\omega = \omega_{dq} + (v_d\dot v_q - v_q\dot v_d)/(v_d^2+v_q^2)`.
    """
    den = v_d**2 + v_q**2
    rho = (v_d * sp.diff(v_d, t) + v_q * sp.diff(v_q, t)) / den
    om = omega_dq + (v_d * sp.diff(v_q, t) - v_q * sp.diff(v_d, t)) / den
    return rho, om


def _bus(stem: str, omega_dq: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """A bus voltage (function of t) and its CF written with the Park identities."""
    vd, vq = _f(stem + "_d"), _f(stem + "_q")
    rho, om = park_cf(vd, vq, omega_dq)
    return vd + j * vq, rho + j * om


# --------------------------------------------------------------------------- 1, 2
def complex_frequency() -> Check:
    r"""1. :math:`\dot{\bar u} = \bar\eta\bar u` for :math:`\bar u = |u| e^{\jmath\alpha}`."""
    m, a = _f("u_mag", positive=True), _f("alpha")
    u = m * sp.exp(j * a)
    eta = sp.diff(sp.log(m), t) + j * sp.diff(a, t)
    return identity_check(
        "complex_frequency",
        r"\dot{\bar u} = \bar\eta\,\bar u,\quad \bar\eta = \frac{d}{dt}\ln|\bar u|"
        r" + \jmath\,\dot\alpha,\quad \bar u = |\bar u|e^{\jmath\alpha}",
        sp.diff(u, t), eta * u, t=t,
        detail="u = |u| exp(j alpha) with |u|(t) > 0 and alpha(t) arbitrary smooth functions.")


def park_derivative() -> Check:
    r"""2. :math:`\bar\eta\bar v = (d/dt + \jmath\omega_{dq})\bar v` (dq vector, frame angle
    theta)."""
    vd, vq, th = _f("v_d"), _f("v_q"), _f("theta_dq")
    v = vd + j * vq
    eta = cf_from_definition(vd, vq, th)
    return identity_check(
        "park_derivative",
        r"\bar\eta\,\bar v = \left(\frac{d}{dt} + \jmath\,\omega_{dq}\right)\bar v,"
        r"\quad \omega_{dq} = \dot\theta_{dq}",
        eta * v, sp.diff(v, t) + j * sp.diff(th, t) * v, t=t,
        detail="eta of the stationary-frame vector v exp(j theta_dq(t)) by its definition "
               "(d ln|v|/dt + j d arg/dt, arg = theta_dq + atan2(v_q, v_d)); omega_dq(t) may "
               "vary in time.")


def park_components() -> Check:
    r"""2. The dq-component forms of rho and omega - omega_dq."""
    vd, vq, th = _f("v_d"), _f("v_q"), _f("theta_dq")
    eta = to_jets(cf_from_definition(vd, vq, th), t)
    rho, om = park_cf(vd, vq, sp.diff(th, t))
    rho, om = to_jets(rho, t), to_jets(om, t)
    re, im = _parts(sp.expand(eta))
    return identity_check(
        "park_components",
        r"\rho = \frac{v_d\dot v_d + v_q\dot v_q}{v_d^2+v_q^2},\quad "
        r"\omega-\omega_{dq} = \frac{v_d\dot v_q - v_q\dot v_d}{v_d^2+v_q^2}",
        [re, im], [rho, om],
        detail="real and imaginary parts of the CF by definition against the dq formulas "
               "(atan(v_q/v_d) of the printed derivation has the same derivative as atan2).")


# --------------------------------------------------------------------------- 4
def branch_current() -> Check:
    r"""4. :math:`\tfrac{d}{dt}\bar\imath_{hk} = \bar Y(\bar v_h\bar\eta_h - \bar v_k\bar\eta_k)
    - \jmath\omega_{dq}\bar\imath_{hk}` for :math:`\bar\imath_{hk} = \bar Y(\bar v_h-\bar v_k)`."""
    wdq = sp.diff(_f("theta_dq"), t)
    Y = _cs("Y")
    vh, eh = _bus("v_h", wdq)
    vk, ek = _bus("v_k", wdq)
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
    wdq = sp.diff(_f("theta_dq"), t)
    vh, eh = _bus("v_h", wdq)
    terms, i_h = 0, 0
    for b in ("1", "2"):
        Y = _cs("Y" + b)
        vk, ek = _bus("v_k" + b, wdq)
        i_b = Y * (vh - vk)
        i_h += i_b
        terms += Y * (vh * eh - vk * ek) - j * wdq * i_b
    Ysh = _cs("Y_sh")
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
    vh, vk, Y = _cs("v_h"), _cs("v_k"), _cs("Y")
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
    vh, vk, Y = _cs("v_h"), _cs("v_k"), _cs("Y")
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
    vh = _cs("v_h")
    Ls, Le = 0, 0
    for b in ("1", "2"):
        Y, vk, ib = _cs("Y" + b), _cs("v_k" + b), _cs("i_x" + b)
        Ls += law_known(vh, vk, Y * (vh - vk), j * w, j * w, Y, w)
        Le += law_estimated(vh, vk, ib, j * w, j * w, w)     # any branch current
    Ysh = _cs("Y_sh")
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
    vh = _cs("v_h")
    Ys = [_cs("Y1"), _cs("Y2")]
    vks = [_cs("v_k1"), _cs("v_k2")]
    eks = [sp.Symbol(f"rho_k{b}", real=True) + j * sp.Symbol(f"omega_k{b}", real=True)
           for b in ("1", "2")]
    Ysh = _cs("Y_sh")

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


# --------------------------------------------------------------------------- 6
def _branch(expr: sp.Expr, k: int) -> sp.Expr:
    """Replace every Piecewise by its k-th branch expression."""
    return expr.replace(lambda z: isinstance(z, sp.Piecewise), lambda z: z.args[k][0])


def _no_eps(expr: sp.Expr) -> sp.Expr:
    """Drop the magnitude regularisation EPS2 of blocks.ops (1e-24 pu^2)."""
    return expr.xreplace({sp.Float(ops.EPS2): 0})


def _limiter(backcalc: str):
    spec = circle_limiter.spec(backcalc)
    tr = spec.trace()
    u = dict(zip(spec.inputs, tr.u, strict=True))
    g = dict(zip(spec.outputs, tr.g, strict=True))
    return spec, tr, u, g


def _limiter_samples(n: int, seed: int, outside_only: bool = False):
    rng = np.random.default_rng(seed)
    i_max = rng.uniform(1.0, 2.5, n)
    k_wu = rng.uniform(1.0, 200.0, n)
    lo = 1.05 if outside_only else 0.1
    mag = i_max * rng.uniform(lo, 3.0, n)
    ang = rng.uniform(-np.pi, np.pi, n)
    i_ref = mag * np.exp(1j * ang)
    i_eta = rng.uniform(0.2, 1.0, n) * i_ref * np.exp(1j * rng.uniform(-1.2, 1.2, n))
    return i_max, k_wu, i_ref, i_eta


def limiter_magnitude_angle() -> Check:
    r"""6. :math:`|\bar\imath_{lim}| = \min(|\bar\imath^{ref}|, i_{max})`,
    :math:`\arg\bar\imath_{lim} = \arg\bar\imath^{ref}` (traced block)."""
    spec, tr, u, g = _limiter("eta")
    ir = Cx(u["i_ref_d"], u["i_ref_q"])
    il = Cx(g["i_lim_d"], g["i_lim_q"])
    i_max = tr.p["i_max"]
    cross = il.q * ir.d - il.d * ir.q          # Im(i_lim conj(i_ref))
    inside = [_branch(il.abs2(), 0) - ir.abs2(), _branch(cross, 0)]
    outside = [_no_eps(_branch(il.abs2(), 1)) - i_max**2, _branch(cross, 1)]
    proven = is_zero([*inside, *outside])
    # numeric, on the implemented (lambdified) expressions with the regularisation kept
    n = N_POINTS
    i_max_v, k_v, i_ref, i_eta = _limiter_samples(n, SEED)
    fn = sp.lambdify([tr.u, list(tr.p.values())], tr.g, modules="numpy")
    xs = [i_ref.real, i_ref.imag, i_eta.real, i_eta.imag]
    out = fn(xs, [i_max_v, k_v])
    i_lim = np.asarray(out[0]) + 1j * np.asarray(out[1])
    r_mag = np.abs(np.abs(i_lim) - np.minimum(np.abs(i_ref), i_max_v)) / i_max_v
    r_ang = np.abs(np.angle(i_lim / i_ref))
    res = float(max(r_mag.max(), r_ang.max()))
    holds = bool(proven and res <= TOL_IDENTITY)
    return Check(
        "limiter_magnitude_angle",
        r"\sigma = \min\!\left(1, \frac{i_{max}}{|\bar\imath^{ref}|}\right),\ "
        r"|\sigma\bar\imath^{ref}| = \min(|\bar\imath^{ref}|, i_{max}),\ "
        r"\arg(\sigma\bar\imath^{ref}) = \arg\bar\imath^{ref}",
        holds, res,
        "on blocks.limiter's traced outputs, branch by branch (inside: sigma = 1; outside: "
        "sigma = i_max/|i_ref|, regularisation 1e-24 dropped for the proof): "
        f"sympy {'reduces |i_lim|^2 - min^2 and Im(i_lim i_ref*) to 0' if proven else 'FAILS'}; "
        f"numeric on the lambdified block with the regularisation kept, {n} points with "
        "|i_ref|/i_max in [0.1, 3]: max of the relative magnitude error and the angle error "
        "(rad).", True, TOL_IDENTITY, proven)


def _sigma_in_unit_interval(sig: sp.Expr, u: dict, i_max: sp.Symbol) -> bool:
    """Prove 0 < sigma <= 1 branch by branch (outside: |i_ref| = i_max (1 + a), a > 0)."""
    ip, a, phi = sp.Symbol("i_max", positive=True), sp.Symbol("a", positive=True), \
        sp.Symbol("phi", real=True)
    r = ip * (1 + a)
    rep = {i_max: ip, u["i_ref_d"]: r * sp.cos(phi), u["i_ref_q"]: r * sp.sin(phi)}
    out = sp.simplify(_no_eps(_branch(sig, 1)).xreplace(rep))
    return bool(_branch(sig, 0) == 1 and out.is_positive and (1 - out).is_positive)


def _backcalc_numeric(backcalc: str, n: int, seed: int):
    spec, tr, u, g = _limiter(backcalc)
    i_max_v, k_v, i_ref, i_eta = _limiter_samples(n, seed, outside_only=True)
    fn = sp.lambdify([tr.u, list(tr.p.values())], tr.g, modules="numpy")
    xs = [i_ref.real, i_ref.imag] + ([i_eta.real, i_eta.imag] if backcalc == "eta" else [])
    out = fn(xs, [i_max_v, k_v])
    i_wu = np.asarray(out[2]) + 1j * np.asarray(out[3])
    sigma = np.asarray(out[4], dtype=float)
    return i_max_v, k_v, i_ref, i_eta, i_wu, sigma


def backcalc_eta_keeps_angle() -> Check:
    r"""6. ``backcalc="eta"``: the term is parallel to :math:`\bar\imath_\eta` and shrinks it.

    :math:`\bar\imath_{wu} = -K_{wu}(1-\sigma)\bar\imath_\eta`, so
    :math:`\Im(\bar\imath_\eta^*\bar\imath_{wu}) = 0` and its contribution to
    :math:`d|\bar\imath_\eta|^2/dt` is :math:`2\Re(\bar\imath_\eta^*\bar\imath_{wu}) =
    -2K_{wu}(1-\sigma)|\bar\imath_\eta|^2 \le 0`, whatever :math:`\bar\imath^{ref_o} =
    \bar\imath^{ref} - \bar\imath_\eta`.
    """
    spec, tr, u, g = _limiter("eta")
    ie = Cx(u["i_eta_d"], u["i_eta_q"])
    iw = Cx(g["i_wu_d"], g["i_wu_q"])
    sig = g["sigma"]
    K = tr.p["K_wu"]
    par = ie.d * iw.q - ie.q * iw.d
    rate = 2 * (ie.d * iw.d + ie.q * iw.q) + 2 * K * (1 - sig) * ie.abs2()
    sigma_le_1 = _sigma_in_unit_interval(sig, u, tr.p["i_max"])
    proven = is_zero([par, rate])
    i_max_v, k_v, i_ref, i_eta, i_wu, sigma = _backcalc_numeric("eta", N_POINTS, SEED)
    sin_angle = np.abs((np.conj(i_eta) * i_wu).imag) / (np.abs(i_eta) * np.abs(i_wu))
    contrib = 2 * (np.conj(i_eta) * i_wu).real
    expect = -2 * k_v * (1 - sigma) * np.abs(i_eta) ** 2
    r_rate = np.abs(contrib - expect) / np.maximum(1.0, np.abs(expect))
    res = float(max(sin_angle.max(), r_rate.max()))
    nonpos = bool(np.all(contrib <= 0) and np.all(sigma <= 1) and np.all(sigma > 0))
    i_ro = i_ref - i_eta
    return Check(
        "backcalc_eta_keeps_angle",
        r"\bar\imath_{wu} = -K_{wu}(1-\sigma)\bar\imath_\eta:\ \Im(\bar\imath_\eta^*"
        r"\bar\imath_{wu}) = 0,\ 2\Re(\bar\imath_\eta^*\bar\imath_{wu}) = -2K_{wu}(1-\sigma)"
        r"|\bar\imath_\eta|^2\le 0",
        bool(proven and sigma_le_1 and nonpos and res <= TOL_IDENTITY), res,
        "on blocks.limiter's traced outputs (backcalc='eta'); sympy "
        f"{'reduces both to 0' if proven else 'FAILS'}; 0 < sigma <= 1 on both branches "
        f"({'proven' if sigma_le_1 else 'NOT proven'}); numeric at {N_POINTS} saturated points "
        f"with |i_ref_o| up to {np.abs(i_ro).max():.2f} pu: max |sin angle(i_wu, i_eta)| and "
        f"relative rate error; all contributions <= 0: {nonpos}.",
        True, TOL_IDENTITY, bool(proven and sigma_le_1))


def backcalc_reference_turns() -> Check:
    r"""6. ``backcalc="reference"`` turns :math:`\bar\imath_\eta` when
    :math:`\bar\imath^{ref_o}\ne0`.

    :math:`K_{wu}(\bar\imath_{lim} - \bar\imath^{ref}) = -K_{wu}(1-\sigma)(\bar\imath^{ref_o}
    + \bar\imath_\eta)`, so :math:`\Im(\bar\imath_\eta^*\bar\imath_{wu}) = -K_{wu}(1-\sigma)
    \Im(\bar\imath_\eta^*\bar\imath^{ref_o})`: the statement "parallel to i_eta" fails (an
    expected non-identity, the "can fail" demonstration of the layer).
    """
    spec, tr, u, g = _limiter("reference")
    ie = Cx(sp.Symbol("i_eta_d", real=True), sp.Symbol("i_eta_q", real=True))
    io = Cx(sp.Symbol("i_refo_d", real=True), sp.Symbol("i_refo_q", real=True))
    rep = {u["i_ref_d"]: io.d + ie.d, u["i_ref_q"]: io.q + ie.q}
    iw = Cx(g["i_wu_d"].xreplace(rep), g["i_wu_q"].xreplace(rep))
    sig = g["sigma"].xreplace(rep)
    par = ie.d * iw.q - ie.q * iw.d
    turn = -tr.p["K_wu"] * (1 - sig) * (ie.d * io.q - ie.q * io.d)
    derivation_ok = is_zero(par - turn)
    parallel_proven = is_zero(_branch(par, 1))
    i_max_v, k_v, i_ref, i_eta, i_wu, sigma = _backcalc_numeric("reference", N_POINTS, SEED)
    sin_angle = np.abs((np.conj(i_eta) * i_wu).imag) / (np.abs(i_eta) * np.abs(i_wu))
    res = float(sin_angle.max())
    return Check(
        "backcalc_reference_turns",
        r"K_{wu}(\bar\imath_{lim} - \bar\imath^{ref})\parallel\bar\imath_\eta\ "
        r"\text{when}\ \bar\imath^{ref_o}\ne 0",
        bool(parallel_proven and res <= TOL_IDENTITY), res,
        "expected non-identity. On blocks.limiter's traced outputs (backcalc='reference') "
        "with i_ref = i_ref_o + i_eta: Im(i_eta* i_wu) = -K_wu (1 - sigma) Im(i_eta* i_ref_o) "
        f"({'proven' if derivation_ok else 'NOT proven'}), nonzero in the saturated branch; "
        f"max |sin angle(i_wu, i_eta)| = {res:.3g} at {N_POINTS} saturated points.",
        False, TOL_IDENTITY, parallel_proven)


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


# --------------------------------------------------------------------------- 8
def mu_arc_length() -> Check:
    r"""8. :math:`|\tfrac{d}{dt}\ln\bar v_r| = |\bar\eta_r - \jmath\omega_o|`: mu is an arc
    length."""
    vd, vq = _f("v_d"), _f("v_q")
    w = sp.Symbol("omega_o", positive=True)
    ell_re = sp.log(sp.sqrt(vd**2 + vq**2))
    ell_im = sp.atan2(vq, vd)
    rho, om = park_cf(vd, vq, w)
    return identity_check(
        "mu_arc_length",
        r"\left|\frac{d}{dt}\ln\bar v_r\right|^2 = \rho_r^2 + (\omega_r - \omega_o)^2"
        r"\ \Rightarrow\ \mu_r = \int_0^t|\bar\eta_r - \jmath\omega_o|\,d\tau ="
        r" \text{arc length of}\ \ln\bar v_r",
        sp.diff(ell_re, t) ** 2 + sp.diff(ell_im, t) ** 2, rho**2 + (om - w) ** 2, t=t,
        ranges={"omega_o": (300.0, 450.0)},
        detail="v_r in the network frame (omega_dq = omega_o), ln v_r = ln|v_r| + j arg v_r "
               "with the angle unwrapped; rho, omega from the Park identities.")


def mu_arc_length_trajectory() -> Check:
    r"""8. Numeric: mu by quadrature of :math:`\sqrt{\rho^2 + (\omega-\omega_o)^2}` equals the
    polyline length of :math:`\ln\bar v(t)` on a sample trajectory."""
    vd_t = (1 + 0.08 * sp.exp(-0.4 * t) * sp.sin(3 * t)) * sp.cos(0.3 * sp.sin(2 * t) + 0.1 * t)
    vq_t = (1 + 0.08 * sp.exp(-0.4 * t) * sp.sin(3 * t)) * sp.sin(0.3 * sp.sin(2 * t) + 0.1 * t)
    rho, om = park_cf(vd_t, vq_t, OMEGA_O)
    integrand = sp.lambdify(t, sp.sqrt(rho**2 + (om - OMEGA_O) ** 2), modules="numpy")
    t_end = 5.0
    mu_quad, _ = integrate.quad(integrand, 0.0, t_end, limit=400, epsabs=1e-13, epsrel=1e-13)
    tt = np.linspace(0.0, t_end, 200_001)
    v = sp.lambdify(t, vd_t + j * vq_t, modules="numpy")(tt)
    ell = np.log(np.abs(v)) + 1j * np.unwrap(np.angle(v))
    mu_arc = float(np.sum(np.abs(np.diff(ell))))
    res = abs(mu_quad - mu_arc) / mu_quad
    tol = 1e-8
    return Check(
        "mu_arc_length_trajectory",
        r"\int_0^5\sqrt{\rho^2+(\omega-\omega_o)^2}\,dt = \sum|\Delta\ln\bar v|"
        r"\ \text{(polyline, 2\cdot10^5 segments)}",
        bool(res <= tol), res,
        f"v(t) = (1 + 0.08 e^(-0.4t) sin 3t) exp(j(0.3 sin 2t + 0.1 t)) on [0, 5] s: "
        f"quadrature {mu_quad:.12g}, arc length {mu_arc:.12g}; relative difference "
        f"(chord error O(h^2)), tolerance {tol:g}.",
        True, tol, None)


#: The identity functions of this module, in the order of the statements.
IDENTITIES = (
    complex_frequency, park_derivative, park_components, branch_current, branch_current_multi,
    eta_known_reduces, eta_estimated_equals_known, eta_estimate_regularised, eta_steady_state,
    eta_tracking, limiter_magnitude_angle, backcalc_eta_keeps_angle, backcalc_reference_turns,
    regfm_swing, regfm_droop_limit, mu_arc_length, mu_arc_length_trajectory,
)
