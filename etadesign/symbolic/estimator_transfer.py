r"""The CF estimators' closed-form small-signal transfer functions, from the blocks' traced
equations.

* ``srf_pll_transfer``: :math:`\hat\omega/\omega_v = \omega_o(K_Ps + K_I)/(s^2 +
  \omega_oK_Ps + \omega_oK_I)`;
* ``rho_pll_transfer``: :math:`\hat\rho/\rho = (K_Ps + K_I)/(s^2 + K_Ps + K_I)`.

Each traced block is linearised symbolically at its rest point, solved for
:math:`C(sI - A)^{-1}B + D` and compared with the closed form by sympy and at random
:math:`(j\omega, \text{parameters})`.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from blocks.estimators import rho_pll, srf_pll
from etadesign.symbolic.checks import N_POINTS, SEED, Check, drop_eps2, is_zero

__all__ = ["srf_pll_transfer", "rho_pll_transfer"]


def _siso_tf(f: list[sp.Expr], g: sp.Expr, xs: list[sp.Symbol], u: sp.Symbol,
             op: dict, s: sp.Symbol) -> sp.Expr:
    F = sp.Matrix(f)
    A = F.jacobian(xs).xreplace(op).applyfunc(sp.simplify)
    B = F.jacobian([u]).xreplace(op).applyfunc(sp.simplify)
    C = sp.Matrix([g]).jacobian(xs).xreplace(op).applyfunc(sp.simplify)
    D = sp.Matrix([g]).jacobian([u]).xreplace(op).applyfunc(sp.simplify)
    return sp.cancel((C * (s * sp.eye(len(xs)) - A).LUsolve(B) + D)[0, 0])


def _tf_check(name: str, statement: str, G: sp.Expr, target: sp.Expr, s: sp.Symbol,
              ranges: dict[str, tuple[float, float]], detail: str) -> Check:
    proven = is_zero(sp.cancel(G - target))
    syms = sorted((G.free_symbols | target.free_symbols) - {s}, key=str)
    fG, fT = (sp.lambdify([s] + syms, e, modules="numpy") for e in (G, target))
    rng = np.random.default_rng(SEED)
    n = N_POINTS
    vals = [rng.uniform(*ranges.get(str(v), (0.5, 2.0)), n) for v in syms]
    sv = 1j * 10 ** rng.uniform(-2, 3, n)
    a, b = np.asarray(fG(sv, *vals)), np.asarray(fT(sv, *vals))
    res = float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))
    return Check(name, statement, bool(proven and res <= 1e-9), res,
                 detail + f" sympy: {'equal' if proven else 'NOT equal'}; numeric at {n} "
                 "random (j omega, parameters).", True, 1e-9, proven)


def srf_pll_transfer() -> Check:
    r"""SRF-PLL: :math:`\hat\omega/\omega_v = \omega_o(K_Ps + K_I)/(s^2 + \omega_oK_Ps +
    \omega_oK_I)`, from the block's traced equations."""
    spec = srf_pll.spec()
    tr = spec.trace()
    x = dict(zip(spec.states, tr.x, strict=True))
    u = dict(zip(spec.inputs, tr.u, strict=True))
    V, th_v = sp.Symbol("V", positive=True), sp.Symbol("theta_v", real=True)
    rep = {u["v_d"]: V * sp.cos(th_v), u["v_q"]: V * sp.sin(th_v)}
    f = [drop_eps2(e.xreplace(rep)) for e in tr.f]
    g = drop_eps2(tr.g[spec.outputs.index("omega")].xreplace(rep))
    th0 = sp.Symbol("theta_0", real=True)
    s = sp.Symbol("s")
    op = {th_v: th0, x["theta"]: th0, x["xi_w"]: 0}
    G_theta = _siso_tf(f, g, [x["theta"], x["xi_w"]], th_v, op, s)
    G = sp.cancel(G_theta / s)            # input omega_v - omega_o = s theta_v
    wo, Kp, Ki = tr.p["omega_o"], tr.p["Kp_w"], tr.p["Ki_w"]
    target = wo * (Kp * s + Ki) / (s**2 + wo * Kp * s + wo * Ki)
    return _tf_check("srf_pll_transfer",
                     r"\frac{\hat\omega}{\omega_v} = \frac{\omega_o(K_Ps + K_I)}{s^2 + "
                     r"\omega_oK_Ps + \omega_oK_I}", G, target, s,
                     {"omega_o": (300.0, 400.0), "Kp_w": (0.01, 1.0), "Ki_w": (0.01, 1.0)},
                     "blocks.estimators.srf_pll traced with symbolic parameters, input "
                     "v = V exp(j theta_v), linearised at lock.")


def rho_pll_transfer() -> Check:
    r"""rho loop: :math:`\hat\rho/\rho = (K_Ps + K_I)/(s^2 + K_Ps + K_I)`, traced block."""
    spec = rho_pll.spec()
    tr = spec.trace()
    x = dict(zip(spec.states, tr.x, strict=True))
    u = dict(zip(spec.inputs, tr.u, strict=True))
    lv, th = sp.Symbol("ell_v", real=True), sp.Symbol("theta_v", real=True)
    rep = {u["v_d"]: sp.exp(lv) * sp.cos(th), u["v_q"]: sp.exp(lv) * sp.sin(th)}
    f = [sp.simplify(drop_eps2(e.xreplace(rep))) for e in tr.f]
    g = sp.simplify(drop_eps2(tr.g[0].xreplace(rep)))
    l0 = sp.Symbol("ell_0", real=True)
    s = sp.Symbol("s")
    G_l = _siso_tf(f, g, [x["ell"], x["xi_r"]], lv, {lv: l0, x["ell"]: l0, x["xi_r"]: 0}, s)
    G = sp.cancel(G_l / s)                # rho = s ln|v|
    Kp, Ki = tr.p["Kp_r"], tr.p["Ki_r"]
    target = (Kp * s + Ki) / (s**2 + Kp * s + Ki)
    return _tf_check("rho_pll_transfer",
                     r"\frac{\hat\rho}{\rho} = \frac{K_Ps + K_I}{s^2 + K_Ps + K_I}", G, target, s,
                     {"Kp_r": (10.0, 500.0), "Ki_r": (10.0, 1000.0)},
                     "blocks.estimators.rho_pll traced with symbolic parameters, input "
                     "ln|v|, linearised at rest.")

