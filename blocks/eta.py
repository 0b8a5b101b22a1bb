"""eta-control: the complex-frequency current reference of Bernal & Milano."""

from __future__ import annotations

from blocks.core import BlockSpec, Cx, Param, check_choice, check_positive_int, factory
from blocks.outer import OMEGA_O

__all__ = ["eta_control", "ADMITTANCE_MODES"]

ADMITTANCE_MODES = ("known", "estimated")


def _k(j: int, n: int) -> str:
    """Suffix of branch j (1-based): '' for a single branch, else the index."""
    return "" if n == 1 else str(j)


def estimated_admittance(i_hk: Cx, v_h: Cx, v_k: Cx, y_nom: Cx, dv_min, m) -> Cx:
    r"""Regularised estimate of Y = i_hk / (v_h - v_k).

    .. math::

        \hat Y = \frac{\bar\imath_{hk} (\bar v_h - \bar v_k)^* + \delta^2 Y_{nom}}
                      {|\bar v_h - \bar v_k|^2 + \delta^2}

    equals i_hk/(v_h - v_k) when |v_h - v_k| >> delta and tends to the
    nominal admittance as the voltage difference (and so the branch current)
    vanishes, where the plain quotient is 0/0.
    """
    dv = v_h - v_k
    num = i_hk * dv.conj() + Cx.of(y_nom).scale(dv_min**2)
    return num.scale(1 / (dv.abs2() + dv_min**2))


def _eta_spec(n_branches: int = 1, target: int = 0, admittance: str = "known") -> BlockSpec:
    owner = "eta_control"
    n = check_positive_int(owner, "n_branches", n_branches)
    tgt = check_positive_int(owner, "target", target, low=0)
    if tgt > n:
        raise ValueError(f"{owner}: option 'target' = {target!r} is outside the accepted range "
                         f"[0, {n}] (0 = local bus h, j = remote bus of branch j)")
    check_choice(owner, "admittance", admittance, ADMITTANCE_MODES)

    buses = ["h"] + [f"k{_k(j, n)}" for j in range(1, n + 1)]
    held = buses[tgt]
    cf_inputs = [s for b in buses if b != held for s in (f"rho_{b}", f"omega_{b}")]
    inputs = ["v_h_d", "v_h_q"]
    for j in range(1, n + 1):
        inputs += [f"v_k{_k(j, n)}_d", f"v_k{_k(j, n)}_q", f"i_hk{_k(j, n)}_d",
                   f"i_hk{_k(j, n)}_q"]
    inputs += cf_inputs + ["i_wu_d", "i_wu_q"]

    params = [Param("K_eta", 1.0, "-", "integrator gain K_eta = 1/T_eta", low=0.0),
              Param("T_wo", 50.0, "s", "wash-out time constant", low=0.0, low_open=True),
              Param("rho_ref", 0.0, "1/s", "real part of eta_ref"),
              Param("omega_ref", OMEGA_O, "rad/s", "imaginary part of eta_ref",
                    low=0.0, low_open=True),
              Param("omega_dq", OMEGA_O, "rad/s", "Park frame angular frequency",
                    low=0.0, low_open=True)]
    for j in range(1, n + 1):
        params.append(Param(f"Y{_k(j, n)}", 1 / 0.0625j, "pu", f"admittance of branch h-k{j}",
                            kind="complex", nonzero=True))
    params.append(Param("Y_sh", 0j, "pu", "shunt admittance at bus h (to ground)",
                        kind="complex"))
    if admittance == "estimated":
        params.append(Param("dv_min", 1e-3, "pu", "regularisation of |v_h - v_k| in the "
                            "admittance estimate", low=0.0, low_open=True))

    def law(u, p, m) -> Cx:
        eta_ref = Cx(p.rho_ref, p.omega_ref)

        def eta(b: str) -> Cx:
            return eta_ref if b == held else Cx(getattr(u, f"rho_{b}"), getattr(u, f"omega_{b}"))

        v_h = u.cx("v_h")
        total = Cx(0, 0)
        for j in range(1, n + 1):
            s = _k(j, n)
            v_k, i_hk = u.cx(f"v_k{s}"), u.cx(f"i_hk{s}")
            y = getattr(p, f"Y{s}")
            if admittance == "estimated":
                y = estimated_admittance(i_hk, v_h, v_k, y, p.dv_min, m)
            total = total + y * (v_h * eta("h") - v_k * eta(f"k{s}")) \
                - Cx(0, p.omega_dq) * i_hk
        # the shunt branch: its current is Y_sh v_h, computed rather than measured
        i_sh = p.Y_sh * v_h
        total = total + p.Y_sh * (v_h * eta("h")) - Cx(0, p.omega_dq) * i_sh
        return total

    def dynamics(x, u, p, m):
        L = law(u, p, m)
        return {"w_d": (L.d - x.w_d) / p.T_wo, "w_q": (L.q - x.w_q) / p.T_wo,
                "i_eta_d": p.K_eta * (L.d - x.w_d) + u.i_wu_d,
                "i_eta_q": p.K_eta * (L.q - x.w_q) + u.i_wu_q}

    def output(x, u, p, m):
        L = law(u, p, m)
        return {"i_eta_d": x.i_eta_d, "i_eta_q": x.i_eta_q, "L_d": L.d, "L_q": L.q}

    def init(u, p):
        # steady state: wash-out state equals the law; the integrator starts empty
        L = law(u, p, _NUMERIC)
        return {"w_d": L.d, "w_q": L.q, "i_eta_d": 0.0, "i_eta_q": 0.0}

    return BlockSpec(
        name="eta", states=("w_d", "w_q", "i_eta_d", "i_eta_q"), inputs=tuple(inputs),
        outputs=("i_eta_d", "i_eta_q", "L_d", "L_q"), params=tuple(params),
        dynamics=dynamics, output=output, init=init,
    )


class _Numeric:
    """Numeric stand-in for :mod:`blocks.ops` used by initialisation rules."""

    @staticmethod
    def abs2(z: Cx) -> float:
        return z.d**2 + z.q**2


_NUMERIC = _Numeric()


@factory(_eta_spec, options={"n_branches": 1, "target": 0, "admittance": "known"})
def eta_control():
    r"""eta-control: integrate the current derivative that holds a bus CF at eta_ref.

    Known admittance (sum over the branches k of bus h, shunt included as a
    branch to ground, eta of the held bus replaced by eta_ref):

    .. math::

        L = \sum_{k} \left[ Y_{hk} (\bar v_h \bar\eta_h - \bar v_k \bar\eta_k)
            - \jmath \omega_{dq} \bar\imath_{hk} \right]

    Estimated admittance: :math:`Y_{hk}` replaced by the regularised estimate
    :math:`\hat Y` of :func:`estimated_admittance` built from the measured
    branch current (``admittance="estimated"``).  It equals the paper's
    :math:`(\bar v_h\bar\eta^{ref} - \bar v_k\bar\eta_k)/(\bar v_h-\bar v_k)\,
    \bar\imath_{hk}` away from :math:`\bar v_h = \bar v_k`; at the
    singularity it falls back on the nominal admittance.

    Implementation (wash-out ahead of the integrator, gain K_eta = 1/T_eta,
    back-calculation input from the current limiter):

    .. math::

        T_{wo} \dot w = L - w, \qquad
        \frac{d\bar\imath_\eta}{dt} = K_\eta (L - w) + \bar\imath_{wu},

    and the current reference is :math:`\bar\imath^{ref} = \bar\imath^{ref_o}
    + \bar\imath_\eta` (summed outside the block).  All complex signals are
    Park vectors in the frame rotating at ``omega_dq`` (the network frame);
    CF inputs are ``rho`` in 1/s and ``omega`` in rad/s.

    Options: ``n_branches`` (branches k1..kn; single-branch signals carry no
    index), ``target`` (0: hold eta_h, the local variant, measuring the remote
    CFs; j: hold the CF of bus k_j, the remote variant, measuring eta_h and
    the other CFs), ``admittance`` ("known" or "estimated").

    With :math:`\bar\imath_{hk} = Y_{hk}(\bar v_h - \bar v_k)`, the local law
    reduces to :math:`-Y_{hk}\bar v_k(\bar\eta_k - \jmath\omega_o)`, the remote
    CF deviation times the branch admittance.

    A delay on the remote measurement v_k alone breaks the cancellation
    :math:`Y v_h \eta^{ref} - \jmath\omega_o\bar\imath_{hk} = \jmath\omega_o Y v_k` only
    for the known admittance with a fresh measured :math:`\bar\imath_{hk}`: with the
    estimated admittance (built from the same delayed v_k), or with
    :math:`\bar\imath_{hk}` computed from the two voltages, the law stays
    :math:`-\hat Y\bar v_k(\eta_k - \jmath\omega_o)` of the delayed voltage, to first
    order the law with every input delayed together.

    Remote variant (``target=1``): with the same branch current the law reduces to
    :math:`Y\bar v_h(\eta_h - \jmath\omega_o) = Y\,d\bar v_h/dt`, so
    :math:`\bar\imath_\eta = +K_\eta Y\,s T_{wo}/(1 + sT_{wo})\,\Delta\bar v_h`: positive
    feedback on a current-source IBR through the grid's driving-point impedance
    :math:`Z_{hh} = Z_t + Z_k` at h.  Its static loop gain :math:`K_\eta Y Z_{hh}` must stay
    below one:

    .. math::

        K_\eta < \frac{1}{\Re(Y Z_{hh})} = \frac{X_t}{X_t + X_k}

    (:math:`X_t` the transformer reactance, :math:`X_k` the grid's Thevenin reactance seen
    from bus k; 0.335 on the Thevenin plant, 0.2545 on the 9-bus network).  The bound is
    necessary, not sufficient: a resistive :math:`Z_k` lowers it through the current-loop
    and CF-filter lags, and on a grid of finite inertia the same law is a negative
    synchronising coefficient (unstable for every :math:`K_\eta > 0`).  See
    :mod:`etadesign.plants.remote_eta`; ``build_closed_loop`` warns above the bound.

    ::

        v_h, v_k, i_hk, eta_k --> [ L ] --> [ sT_wo/(1+sT_wo) ] --> [ K_eta ] --(+)--+
                                                                            ^    |
                                                                  i_wu -----+    v
                                                                      i_eta <-- [ 1/s ]
    """
