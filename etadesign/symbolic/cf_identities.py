r"""Identities of the complex frequency itself: its definition, the Park derivative, mu as an
arc length (statements 1, 2 and 8 of :mod:`etadesign.symbolic.identities`).

1. complex frequency: :math:`\dot{\bar u} = \bar\eta\,\bar u`,
   :math:`\bar\eta = \tfrac{d}{dt}\ln|\bar u| + \jmath\dot\alpha`;
2. Park derivative: :math:`\bar\eta\bar v = (\tfrac{d}{dt} + \jmath\omega_{dq})\bar v`,
   and the dq-component forms of :math:`\rho` and :math:`\omega - \omega_{dq}`;
8. the index mu as the arc length of :math:`\ln\bar v_r`.
"""

from __future__ import annotations

import numpy as np
import sympy as sp
from scipy import integrate

from etadesign.symbolic.cf_forms import OMEGA_O, cf_from_definition, j, park_cf, real_function, t
from etadesign.symbolic.checks import Check, identity_check, to_jets

__all__ = ["complex_frequency", "park_derivative", "park_components", "mu_arc_length",
           "mu_arc_length_trajectory"]


def _parts(z: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    return sp.re(z), sp.im(z)


# --------------------------------------------------------------------------- 1, 2
def complex_frequency() -> Check:
    r"""1. :math:`\dot{\bar u} = \bar\eta\bar u` for :math:`\bar u = |u| e^{\jmath\alpha}`."""
    m, a = real_function("u_mag", positive=True), real_function("alpha")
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
    vd, vq, th = real_function("v_d"), real_function("v_q"), real_function("theta_dq")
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
    vd, vq, th = real_function("v_d"), real_function("v_q"), real_function("theta_dq")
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


# --------------------------------------------------------------------------- 8
def mu_arc_length() -> Check:
    r"""8. :math:`|\tfrac{d}{dt}\ln\bar v_r| = |\bar\eta_r - \jmath\omega_o|`: mu is an arc
    length."""
    vd, vq = real_function("v_d"), real_function("v_q")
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


