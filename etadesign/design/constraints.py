r"""The constraints :math:`g_i(p) \ge 0` of the requirements, with their gradients, and
the requirement table of a result.

The constraints of the :class:`~etadesign.design.requirements.Requirements`:

=====================  =================================================================
constraint             :math:`g_i(p) \ge 0`
=====================  =================================================================
stability              :math:`-\alpha(A_{cl}) - \sigma_{min}`, the spectral abscissa
                       (structural zero roots excluded)
damping                :math:`\min_{em}\zeta - \zeta_{min}` (with ``damping_with_delay``
                       also on the delayed loop's electromechanical roots)
delay_margin           :math:`-\Re s^*(\tau_{req}) - \sigma_{min}`, the rightmost root of
                       the delay spectrum in the named placement (its four rightmost
                       roots as separate rows), and
                       :math:`-\max_{0<t\le\tau_{req}}\Re s^*(t) - \sigma_{min}`
                       (stability at :math:`\tau_{req}` alone admits a loop unstable at a
                       smaller delay; samples of t were exploited by the optimiser)
gain_margin            the same with :math:`K_\eta \to g_m K_\eta`
corner <k>             the rightmost root at corner k of the parameter box
current                :math:`i_{max} - \max_t|\bar\imath(t)|` through the load step
=====================  =================================================================

The spectral constraints carry the exact eigenvalue and delayed-root sensitivities of
:mod:`etadesign.design.spectral`; the time-domain quantities (objective, current) are
differentiated by forward differences of runs at tight tolerances (rtol 1e-8).

Functions
---------
evaluate
    Every constraint at a point, with its gradient.
requirement_table
    Requirement -> required, achieved, met.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from etadesign.design.model import DesignModel, LoopModel
from etadesign.design.requirements import SIGMA_MIN, RequirementError, Requirements, corner_points
from etadesign.design.spectral import (
    delayed_em_damping,
    delayed_rightmost,
    em_damping,
    max_over_delays,
    rightmost_roots,
    tolerated_delay,
)

__all__ = ["ROOT_ROWS", "FEASIBLE_TOL", "evaluate", "requirement_table"]

#: Rightmost roots of the delayed loop given to the optimiser as separate constraints.
ROOT_ROWS = 4

#: Tolerance of a met constraint (g >= -FEASIBLE_TOL).
FEASIBLE_TOL = 1e-6


def evaluate(model: DesignModel, req: Requirements, values: Mapping[str, float],
             names: Sequence[str], *, gradients: bool = True) -> dict[str, tuple[float, Any]]:
    r"""Every constraint :math:`g_i \ge 0` at ``values``, with its gradient in ``names``.

    Returns
    -------
    dict
        Constraint name -> ``(g, grad)`` (grad an ndarray over ``names``, or None without
        ``gradients`` or for a constraint differentiated by the caller: ``current``), plus
        ``"_achieved"`` -> the measured quantities (damping ratios, rightmost roots (1/s),
        peak current (pu)) as ``(value, root)`` pairs.
    """
    values = dict(values)
    names = list(names)
    A0, A1 = model.matrices(values)
    if gradients:
        dA0, dA1 = model.derivatives(values, names)
    else:
        dA0 = dA1 = [np.zeros_like(A0)] * len(names)
    out: dict[str, tuple[float, Any]] = {}
    ach: dict[str, Any] = {}
    zt = model.zero_tol
    st = delayed_rightmost(A0, A1, 0.0, dA0, dA1, zero_tol=zt)
    out["stability"] = (-st.value - SIGMA_MIN, -st.grad)
    ach["rightmost_root"] = st.root
    tau = req.tau
    if req.zeta_min is not None:
        d = em_damping(A0 + A1, [a + b for a, b in zip(dA0, dA1, strict=True)], req.em_band)
        out["damping"] = (d.value - req.zeta_min, d.grad)
        ach["damping"] = (d.value, d.root)
        if tau > 0 and req.damping_with_delay:
            dd = delayed_em_damping(A0, A1, tau, dA0, dA1, req.em_band)
            out["damping_delayed"] = (dd.value - req.zeta_min, dd.grad)
            ach["damping_delayed"] = (dd.value, dd.root)
    if tau > 0:
        rs = rightmost_roots(A0, A1, tau, dA0, dA1, count=ROOT_ROWS, zero_tol=zt)
        for i, r in enumerate(rs):
            out["delay_margin" if i == 0 else f"delay_margin_root_{i + 1}"] = (
                -r.value - SIGMA_MIN, -r.grad)
        ach["delay_margin"] = (rs[0].value, rs[0].root)
        # no stability window below tau_req: the largest real part over (0, tau_req]
        r = max_over_delays(A0, A1, tau, dA0, dA1, zero_tol=zt)
        out["delay_window"] = (-r.value - SIGMA_MIN, -r.grad)
    if req.gain_margin is not None:
        g = req.gain_margin
        k = model.gain_name
        scaled = {**values, k: (values[k] if k in values else _nominal(model, k)) * g}
        B0, B1 = model.matrices(scaled)
        if gradients:
            e0, e1 = model.derivatives(scaled, names)
            if k in names:        # d/dK of A(g K) = g A'(g K)
                j = names.index(k)
                e0[j], e1[j] = g * e0[j], g * e1[j]
        else:
            e0, e1 = dA0, dA1
        r = delayed_rightmost(B0, B1, tau, e0, e1, zero_tol=zt)
        out["gain_margin"] = (-r.value - SIGMA_MIN, -r.grad)
        ach["gain_margin"] = (r.value, r.root)
    for i, c in enumerate(corner_points(req.corners) if req.corners else []):
        pt = {**values, **c}
        B0, B1 = model.matrices(pt)
        if gradients:
            e0, e1 = model.derivatives(pt, names)
            for j, n in enumerate(names):     # a corner fixes a parameter it names
                if n in c:
                    e0[j], e1[j] = 0 * e0[j], 0 * e1[j]
        else:
            e0, e1 = dA0, dA1
        r = delayed_rightmost(B0, B1, tau, e0, e1, zero_tol=zt)
        out[f"corner_{i}"] = (-r.value - SIGMA_MIN, -r.grad)
        ach[f"corner_{i}"] = (r.value, r.root, c)
    if req.i_max is not None and model.has_time_domain:
        run = model.load_step({**values, "limiter.i_max": req.i_max})
        out["current"] = (req.i_max * (1 + 1e-3) - run.peak_current, None)
        ach["peak_current"] = run.peak_current
    out["_achieved"] = (math.nan, ach)
    return out


def _nominal(model: DesignModel, name: str) -> float:
    if isinstance(model, LoopModel):
        return model.nominal(name)
    raise RequirementError(f"optimise: no value given for {name!r}")


def requirement_table(model: DesignModel, req: Requirements, values: Mapping[str, float]
                      ) -> dict[str, dict[str, Any]]:
    """Requirement -> ``{"required", "achieved", "met", "unit"}`` from :func:`evaluate`."""
    v = dict(values)
    if req.i_max is not None:
        v["limiter.i_max"] = req.i_max
    ev = evaluate(model, req, v, list(values), gradients=False)
    ach = ev.pop("_achieved")[1]
    out: dict[str, dict[str, Any]] = {
        "stability": {"required": f"Re s < -{SIGMA_MIN:g}",
                      "achieved": float(ach["rightmost_root"].real), "unit": "1/s",
                      "met": ev["stability"][0] >= -FEASIBLE_TOL}}
    if req.zeta_min is not None:
        out["zeta_min"] = {"required": req.zeta_min, "achieved": ach["damping"][0], "unit": "-",
                           "met": ev["damping"][0] >= -FEASIBLE_TOL}
        if "damping_delayed" in ev:
            out["zeta_min_delayed"] = {"required": req.zeta_min,
                                       "achieved": ach["damping_delayed"][0], "unit": "-",
                                       "met": ev["damping_delayed"][0] >= -FEASIBLE_TOL}
    if req.delay_margin is not None:
        A0, A1 = model.matrices(v)
        out["delay_margin"] = {"required": req.delay_margin,
                               "achieved": tolerated_delay(A0, A1, tau_max=max(
                                   0.2, 2 * req.delay_margin), zero_tol=model.zero_tol,
                                   sigma_min=SIGMA_MIN),
                               "unit": "s", "met": ev["delay_margin"][0] >= -FEASIBLE_TOL,
                               "rightmost_root_at_required": [ach["delay_margin"][1].real,
                                                              ach["delay_margin"][1].imag]}
    if req.gain_margin is not None:
        out["gain_margin"] = {"required": req.gain_margin,
                              "achieved": f"Re s = {ach['gain_margin'][0]:.4g} 1/s at "
                                          f"{req.gain_margin:g} x {model.gain_name}",
                              "unit": "-", "met": ev["gain_margin"][0] >= -FEASIBLE_TOL}
    if req.corners:
        worst = max((a for k, a in ach.items() if k.startswith("corner_")), key=lambda a: a[0])
        out["corners"] = {"required": "stable at every corner", "achieved": worst[0],
                          "worst_corner": worst[2], "unit": "1/s",
                          "met": all(g >= -FEASIBLE_TOL for k, (g, _) in ev.items()
                                     if k.startswith("corner_"))}
    if "current" in ev:
        out["i_max"] = {"required": req.i_max, "achieved": ach["peak_current"], "unit": "pu",
                        "met": ev["current"][0] >= -FEASIBLE_TOL}
    return out
