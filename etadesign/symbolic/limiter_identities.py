r"""Identities of the circle limiter and its back-calculation, on the block's traced
equations (statement 6 of :mod:`etadesign.symbolic.identities`).

6. :math:`|\bar\imath_{lim}| = \min(|\bar\imath^{ref}|, i_{max})` with the angle kept;
   ``backcalc="eta"`` keeps :math:`\bar\imath_{wu}` parallel to :math:`\bar\imath_\eta` and
   shrinks it; ``backcalc="reference"`` turns it (an expected non-identity).
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from blocks.core import Cx
from blocks.limiter import circle_limiter
from etadesign.symbolic.checks import N_POINTS, SEED, TOL_IDENTITY, Check, drop_eps2, is_zero

__all__ = ["limiter_magnitude_angle", "backcalc_eta_keeps_angle", "backcalc_reference_turns"]


# --------------------------------------------------------------------------- 6
def _branch(expr: sp.Expr, k: int) -> sp.Expr:
    """Replace every Piecewise by its k-th branch expression."""
    return expr.replace(lambda z: isinstance(z, sp.Piecewise), lambda z: z.args[k][0])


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
    outside = [drop_eps2(_branch(il.abs2(), 1)) - i_max**2, _branch(cross, 1)]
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
    out = sp.simplify(drop_eps2(_branch(sig, 1)).xreplace(rep))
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


