r"""Small-signal checks: the symbolic closed loop against the implemented interconnection.

:class:`~etadesign.symbolic.interconnect.SymbolicInterconnect`
(:mod:`etadesign.symbolic.interconnect`) rebuilds an interconnection from its subsystems'
traced equations and linearises it exactly by the chain rule; the estimators' transfer
functions are checked in :mod:`etadesign.symbolic.estimator_transfer`.  Their public names
are importable from here too.

Checks:

* ``smallsignal_jacobian``: symbolic A, B of the eta-controlled Thevenin closed
  loop at its equilibrium against central differences of ``cl.sys.dynamics``
  (and, for information, against ``control.linearize``'s forward differences);
* ``smallsignal_eta_path``: the eta path (estimator + law + wash-out +
  integrator), traced with symbolic parameters, has the closed-form transfer
  function :math:`\bar\imath_\eta = -K_\eta\bar Y\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}
  \bar v_k` whenever :math:`\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k)`;
* ``smallsignal_loop_tf``: the loop broken at the eta current reference:
  the symbolic model's :math:`C(sI-A)^{-1}B + D`, the reduced form
  :math:`G_\eta(s)P_{v_k}(s)` and ``control.frequency_response`` of the
  implemented broken loop agree at several frequencies;
* ``srf_pll_transfer``, ``rho_pll_transfer``: the estimators' closed-form
  small-signal transfer functions (the blocks' documented ones).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control as ct
import numpy as np
import sympy as sp

from blocks.estimators import cf_filter
from blocks.eta import eta_control
from etadesign.symbolic.checks import N_POINTS, SEED, Check, drop_eps2, is_zero
from etadesign.symbolic.estimator_transfer import rho_pll_transfer, srf_pll_transfer
from etadesign.symbolic.interconnect import LinearModel, SymbolicInterconnect
from etadesign.symbolic.interconnect import compile_block as compile_block

__all__ = ["SymbolicInterconnect", "LinearModel", "eta_closed_loop", "central_jacobian",
           "smallsignal_jacobian", "smallsignal_eta_path", "smallsignal_loop_tf",
           "srf_pll_transfer", "rho_pll_transfer", "eta_path_tf", "SMALLSIGNAL",
           "FREQUENCIES"]

#: Frequencies (rad/s) of the frequency-response comparisons.
FREQUENCIES = np.array([0.05, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0])


# --------------------------------------------------------------------------- the closed loop
def eta_closed_loop(meters: bool = True):
    """The eta-controlled Thevenin closed loop of :mod:`etadesign.ibr` (defaults)."""
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants.thevenin import thevenin_plant
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta"), meters=meters)


def central_jacobian(fun, x0: np.ndarray, u0: np.ndarray, rel_step: float = 1e-4,
                     richardson: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """d fun/dx and d fun/du by central differences of ``fun(x, u)`` (a vector).

    Step ``h_i = rel_step * max(1, |z_i|)``; with ``richardson`` the
    combination ``(4 D(h/2) - D(h))/3`` removes the O(h^2) term, leaving
    O(h^4) truncation and O(eps/h) rounding.
    """
    def cd(z0: np.ndarray, f, h: float) -> np.ndarray:
        cols = []
        for i in range(z0.size):
            hi = h * max(1.0, abs(z0[i]))
            e = np.zeros(z0.size)
            e[i] = hi
            cols.append((np.asarray(f(z0 + e)) - np.asarray(f(z0 - e))) / (2 * hi))
        return np.array(cols).T

    def both(h):
        return (cd(x0, lambda z: fun(z, u0), h), cd(u0, lambda z: fun(x0, z), h))

    A1, B1 = both(rel_step)
    if not richardson:
        return A1, B1
    A2, B2 = both(rel_step / 2)
    return (4 * A2 - A1) / 3, (4 * B2 - B1) / 3


def _rel_rows(a: np.ndarray, b: np.ndarray) -> float:
    r"""Row-wise relative difference :math:`\max_i \max_j|a_{ij}-b_{ij}| / s_i`.

    :math:`s_i = \max(\max_j|a_{ij}|, \max_j|b_{ij}|, 10^{-9}\max_{kl}|a_{kl}|)`: each row
    (the gradient of one state derivative) is compared at its own scale, so
    exact zeros next to large entries are judged by the row's size.
    """
    row = np.maximum(np.max(np.abs(a), axis=1), np.max(np.abs(b), axis=1))
    scale = np.maximum(row, 1e-9 * max(float(np.max(np.abs(a))), 1e-300))
    return float(np.max(np.max(np.abs(a - b), axis=1) / scale))


def smallsignal_jacobian(cl: Any = None) -> Check:
    r"""9. Symbolic Jacobian of the eta closed loop = numerical linearisation of ``cl.sys``."""
    cl = cl or eta_closed_loop()
    sym = SymbolicInterconnect(cl.sys)
    # the substitution reproduces the implemented right-hand side
    rng = np.random.default_rng(SEED)
    rhs_res = 0.0
    for _ in range(20):
        x = cl.x0 + 1e-3 * rng.standard_normal(cl.x0.size) * np.maximum(1, np.abs(cl.x0))
        u = 1e-2 * rng.standard_normal(cl.u0.size)
        a, b = sym.evaluate(x, u)[0], cl.sys.dynamics(0.0, x, u)
        rhs_res = max(rhs_res, float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b)))))
    lm = sym.linearize(cl.x0, cl.u0)
    A_c, B_c = central_jacobian(lambda x, u: cl.sys.dynamics(0.0, x, u), cl.x0, cl.u0)
    rel_a, rel_b = _rel_rows(lm.A, A_c), _rel_rows(lm.B, B_c)
    fwd = ct.linearize(cl.sys, cl.x0, cl.u0)
    rel_fwd = _rel_rows(lm.A, fwd.A)
    tol = 1e-6
    res = max(rel_a, rel_b)
    eig = np.linalg.eigvals(lm.A)
    n_zero = int(np.sum(np.abs(eig) < 1e-5))
    em = eig[(np.abs(eig.imag) > 1.0)]
    em = em[np.argmax(em.real)] if em.size else complex("nan")
    return Check(
        "smallsignal_jacobian",
        r"\frac{\partial F}{\partial x}\Big|_{x_0}\ \text{(symbolic, substituted interconnection)}"
        r" = A\ \text{(central differences of the implemented system)}",
        bool(res <= tol and rhs_res <= 1e-12), res,
        f"eta-controlled Thevenin closed loop, {len(sym.x)} states, {len(sym.signals)} "
        "signals substituted along connect_map/input_map. F(x, u) of the substitution vs "
        f"cl.sys.dynamics at 20 points near x0: {rhs_res:.2g}. Jacobian: row-wise relative "
        "difference (each row at its own scale) against Richardson-extrapolated central "
        f"differences (relative step 1e-4): A {rel_a:.2g}, B {rel_b:.2g}, tolerance {tol:g}; "
        f"control.linearize (forward differences, eps 1e-6) differs by {rel_fwd:.2g}. "
        f"Eigenvalues: {n_zero} at 0 (|lambda| < 1e-5), expected from the structure: "
        "rotating the grid angle with every network-frame state is a symmetry; "
        "w - i_eta/(K_eta T_wo) is conserved by the wash-out + integrator realisation "
        "(inside the circle); the voltage-PI integrator and the q-axis eta integrator act on "
        f"the same reference. Least damped oscillatory mode {em.real:.4g} +/- "
        f"{abs(em.imag):.4g}j 1/s.",
        True, tol, None, extra={"A": lm.A, "A_central": A_c, "A_forward": fwd.A})


# --------------------------------------------------------------------------- eta path
def eta_path_tf(s: Any, K_eta: Any, T_wo: Any, T_m: Any, Y: complex | sp.Expr) -> Any:
    r"""Closed form :math:`G_\eta(s) = -K_\eta\bar Y\,\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}`
    (complex gain from :math:`\bar v_k` to :math:`\bar\imath_\eta`)."""
    return -K_eta * Y * s * T_wo / ((1 + s * T_wo) * (1 + s * T_m))


def _complex_as_real(z: Any) -> np.ndarray:
    """2x2 real matrix of multiplication by the complex number z."""
    return np.array([[z.real, -z.imag], [z.imag, z.real]])


def smallsignal_eta_path() -> Check:
    r"""9. The eta path's transfer function, traced with symbolic parameters.

    Estimator ``cf_filter`` on :math:`\bar v_k`, known-admittance law with
    :math:`\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k)`,
    :math:`\bar\eta^{ref} = \jmath\omega_o = \jmath\omega_{dq}`, wash-out and
    integrator, linearised at a general operating point
    :math:`(\bar v_{h0}, \bar v_{k0})`:
    :math:`\bar\imath_\eta = -K_\eta\bar Y\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}\bar v_k`,
    independent of :math:`\bar v_h`.
    """
    eta_spec, cf_spec = eta_control.spec(1, 0, "known"), cf_filter.spec()
    te, tc = eta_spec.trace(), cf_spec.trace()
    ue = dict(zip(eta_spec.inputs, te.u, strict=True))
    uc = dict(zip(cf_spec.inputs, tc.u, strict=True))
    wo = tc.p["omega_o"]
    Y = te.p["Y"]
    vkd, vkq, vhd, vhq = sp.symbols("v_k_d v_k_q v_h_d v_h_q", real=True)
    gc = dict(zip(cf_spec.outputs, tc.g, strict=True))
    rep_c = {uc["v_d"]: vkd, uc["v_q"]: vkq}
    ih = (Y.d * (vhd - vkd) - Y.q * (vhq - vkq), Y.d * (vhq - vkq) + Y.q * (vhd - vkd))
    rep_e = {ue["v_h_d"]: vhd, ue["v_h_q"]: vhq, ue["v_k_d"]: vkd, ue["v_k_q"]: vkq,
             ue["i_hk_d"]: ih[0], ue["i_hk_q"]: ih[1],
             ue["rho_k"]: gc["rho"].xreplace(rep_c), ue["omega_k"]: gc["omega"].xreplace(rep_c),
             ue["i_wu_d"]: 0, ue["i_wu_q"]: 0,
             te.p["rho_ref"]: 0, te.p["omega_ref"]: wo, te.p["omega_dq"]: wo,
             te.p["Y_sh"].d: 0, te.p["Y_sh"].q: 0}
    xs = list(te.x) + list(tc.x)
    F = [e.xreplace(rep_e) for e in te.f] + [e.xreplace(rep_c) for e in tc.f]
    F = [drop_eps2(e) for e in F]
    inputs = [vkd, vkq, vhd, vhq]
    # operating point: filter at rest (z = v_k0), wash-out state at the law value (zero)
    x0s, u0s = sp.symbols("w_d0 w_q0 i_eta_d0 i_eta_q0", real=True), \
        sp.symbols("v_k0_d v_k0_q v_h0_d v_h0_q", real=True)
    op = dict(zip(inputs, u0s, strict=True))
    op.update({tc.x[0]: u0s[0], tc.x[1]: u0s[1], te.x[0]: 0, te.x[1]: 0,
               te.x[2]: x0s[2], te.x[3]: x0s[3]})
    Fm = sp.Matrix(F)
    A = Fm.jacobian(xs).xreplace(op)
    B = Fm.jacobian(inputs).xreplace(op)
    A, B = A.applyfunc(sp.cancel), B.applyfunc(sp.cancel)
    s = sp.Symbol("s")
    Cm = sp.zeros(2, len(xs))
    Cm[0, 2] = Cm[1, 3] = 1                       # outputs i_eta_d, i_eta_q (states)
    G = (Cm * (s * sp.eye(len(xs)) - A).LUsolve(B)).applyfunc(sp.cancel)
    g = eta_path_tf(s, te.p["K_eta"], te.p["T_wo"], tc.p["T_m"], 1)
    target = sp.Matrix([[g * Y.d, -g * Y.q, 0, 0], [g * Y.q, g * Y.d, 0, 0]])
    diff = (G - target).applyfunc(sp.cancel)
    proven = is_zero(list(diff))
    # numeric: at random frequencies, parameters and operating points
    syms = sorted(set().union(*(e.free_symbols for e in G)) - {s}, key=str)
    fG = sp.lambdify([s] + syms, G, modules="numpy")
    fT = sp.lambdify([s] + syms, target, modules="numpy")
    rng = np.random.default_rng(SEED)
    res = 0.0
    for _ in range(N_POINTS // 4):
        vals = [rng.uniform(0.5, 2.0) if str(v) in ("K_eta", "v_k0_d", "v_h0_d") else
                rng.uniform(1.0, 100.0) if str(v) == "T_wo" else
                rng.uniform(1e-3, 0.05) if str(v) == "T_m" else
                rng.uniform(300.0, 400.0) if str(v) == "omega_o" else
                rng.uniform(-20.0, 20.0) if str(v).startswith("Y") else rng.uniform(-0.3, 0.3)
                for v in syms]
        sv = 1j * 10 ** rng.uniform(-2, 3)
        a, b = np.array(fG(sv, *vals), dtype=complex), np.array(fT(sv, *vals), dtype=complex)
        res = max(res, float(np.max(np.abs(a - b)) / max(1e-300, np.max(np.abs(b)))))
    return Check(
        "smallsignal_eta_path",
        r"\bar\imath_\eta(s) = -K_\eta\bar Y\,\frac{sT_{wo}}{(1+sT_{wo})(1+sT_m)}\,\bar v_k(s)"
        r"\quad(\bar\imath_{hk} = \bar Y(\bar v_h - \bar v_k))",
        bool(proven and res <= 1e-9), res,
        "blocks.eta (known, local) and blocks.estimators.cf_filter traced with symbolic "
        "parameters, composed, linearised symbolically at a general operating point "
        "(regularisation 1e-24 dropped) and solved for C (sI - A)^-1 B: "
        f"{'equals' if proven else 'DIFFERS from'} the closed form (v_h column zero); "
        f"numeric at {N_POINTS // 4} random (s, parameters, operating point).",
        True, 1e-9, proven)


# --------------------------------------------------------------------------- loop TF
def _broken_loop(cl: Any, cut: Sequence[str], outputs: Sequence[str]):
    """The implemented interconnection with ``cut`` inputs detached (python-control)."""
    sys = cl.sys
    M = np.asarray(sys.connect_map)
    in_names, out_names = [], []
    for s in sys.syslist:
        in_names += [f"{s.name}.{n}" for n in s.input_labels]
        out_names += [f"{s.name}.{n}" for n in s.output_labels]
    conns = [[in_names[i], out_names[j]] for i, j in zip(*np.nonzero(M), strict=True)
             if in_names[i] not in cut]
    gains = [M[i, j] for i, j in zip(*np.nonzero(M), strict=True) if in_names[i] not in cut]
    if any(g != 1 for g in gains):
        raise ValueError("_broken_loop: only unit-gain connections are supported")
    ext_in = []
    for k in range(sys.ninputs):
        rows = np.nonzero(np.asarray(sys.input_map)[:, k])[0]
        ext_in.append(in_names[rows[0]])
    return ct.interconnect(
        sys.syslist, connections=conns, inplist=ext_in + list(cut),
        inputs=list(sys.input_labels) + [c.replace(".", "__cut__") for c in cut],
        outlist=list(outputs), outputs=[o.replace(".", "__") for o in outputs],
        check_unused=False, name="broken_loop")


def smallsignal_loop_tf(cl: Any = None) -> Check:
    r"""9. The loop broken at the eta current reference: three ways to the same L(s).

    Cut: the eta current reference entering the converter reference
    (``rot_eta.x_d``, ``rot_eta.x_q``).  Return: ``eta.i_eta``.  Compared at
    :data:`FREQUENCIES`:

    * symbolic linear model (chain rule): :math:`C(j\omega I - A)^{-1}B + D`;
    * reduced form :math:`G_\eta(j\omega)\,P_{v_k}(j\omega)`, with the closed-form eta
      path (:func:`eta_path_tf`) and :math:`P_{v_k}` the response of the bus-k voltage;
    * ``control.frequency_response`` of ``control.linearize`` of the implemented
      broken interconnection (forward differences, hence the looser tolerance), and
      of its central-difference linearisation.
    """
    cl = cl or eta_closed_loop()
    cut = ["rot_eta.x_d", "rot_eta.x_q"]
    outs = ["eta.i_eta_d", "eta.i_eta_q", "plant.v_k_d", "plant.v_k_q"]
    sym = SymbolicInterconnect(cl.sys, cut=cut)
    u0 = np.concatenate([cl.u0, np.zeros(len(cut))])
    lm = sym.linearize(cl.x0, u0, outputs=outs)
    G_sym = lm.frequency_response(FREQUENCIES)[:, len(cl.u0):, :]          # (4, 2, nw)
    broken = _broken_loop(cl, cut, outs)
    lin = ct.linearize(broken, cl.x0, u0, eps=1e-7)
    fr = ct.frequency_response(lin, FREQUENCIES)
    G_num = np.asarray(fr.complex)[:, len(cl.u0):, :]
    A_c, B_c = central_jacobian(lambda x, u: broken.dynamics(0.0, x, u), cl.x0, u0)
    C_c, D_c = central_jacobian(lambda x, u: broken.output(0.0, x, u), cl.x0, u0)
    fr_c = ct.frequency_response(ct.ss(A_c, B_c, C_c, D_c), FREQUENCIES)
    G_cen = np.asarray(fr_c.complex)[:, len(cl.u0):, :]
    eta = cl.sys.syslist[[s.name for s in cl.sys.syslist].index("eta")]
    est_k = cl.sys.syslist[[s.name for s in cl.sys.syslist].index("est_k")]
    pv = eta.values
    red = np.empty((2, 2, FREQUENCIES.size), dtype=complex)
    for k, w in enumerate(FREQUENCIES):
        g = eta_path_tf(1j * w, pv["K_eta"], pv["T_wo"], est_k.values["T_m"], 1.0)
        Yr = _complex_as_real(complex(pv["Y"]))
        red[:, :, k] = g * Yr @ G_sym[2:4, :, k]
    loop_sym, loop_num = G_sym[:2], G_num[:2]

    r_num = max(float(np.max(np.abs(loop_sym[:, :, k] - loop_num[:, :, k]))
                      / np.max(np.abs(loop_num[:, :, k]))) for k in range(FREQUENCIES.size))
    r_cen = max(float(np.max(np.abs(loop_sym[:, :, k] - G_cen[:2, :, k]))
                      / np.max(np.abs(G_cen[:2, :, k]))) for k in range(FREQUENCIES.size))
    r_red = max(float(np.max(np.abs(loop_sym[:, :, k] - red[:, :, k]))
                      / np.max(np.abs(loop_sym[:, :, k]))) for k in range(FREQUENCIES.size))
    tol_num, tol_cen, tol_red = 1e-5, 1e-7, 1e-9
    mags = ", ".join(f"{w:g}: {np.max(np.abs(loop_sym[:, :, k])):.3g}"
                     for k, w in enumerate(FREQUENCIES))
    return Check(
        "smallsignal_loop_tf",
        r"L(j\omega) = C(j\omega I - A)^{-1}B + D = G_\eta(j\omega)P_{v_k}(j\omega)"
        r" = \text{frequency\_response(linearize(broken loop))}",
        bool(r_num <= tol_num and r_cen <= tol_cen and r_red <= tol_red),
        max(r_num, r_cen, r_red),
        f"loop broken at rot_eta.x (the eta current reference), returned at eta.i_eta; "
        f"{FREQUENCIES.size} frequencies {FREQUENCIES.min():g}..{FREQUENCIES.max():g} rad/s. "
        f"Symbolic model vs control.frequency_response of control.linearize (forward "
        f"differences, eps 1e-7): {r_num:.2g} (tolerance {tol_num:g}, set by the forward "
        f"differences); against control.frequency_response of a central-difference "
        f"(Richardson) linearisation of the same system: {r_cen:.2g} (tolerance "
        f"{tol_cen:g}: (j omega I - A) is ill-conditioned near the zero eigenvalues at the "
        f"lowest frequencies); symbolic model vs the reduced closed form G_eta P_vk: {r_red:.2g} "
        f"(tolerance {tol_red:g}). max|L| per frequency: {mags}.",
        True, max(tol_num, tol_red), None,
        extra={"omega": FREQUENCIES, "L_sym": loop_sym, "L_num": loop_num, "L_reduced": red})


#: The small-signal check functions (those taking the closed loop accept it as argument).
SMALLSIGNAL = (smallsignal_jacobian, smallsignal_eta_path, smallsignal_loop_tf,
               srf_pll_transfer, rho_pll_transfer)
