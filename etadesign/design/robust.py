r"""Robustness of a tuned eta loop: worst cases over an uncertainty box, and a small-gain bound.

Uncertainties (:data:`etadesign.design.model.UNCERTAINTIES`): the admittance the eta law
assumes, :math:`Y = Y_0 (1 + e) e^{j\theta}` (default box :math:`|e| \le 0.3`,
:math:`|\theta| \le 10°`); a bias :math:`b` of the remote CF estimate
:math:`\omega_k` (:math:`|b| \le 0.5` rad/s, 80 mHz); the estimator's time constant
:math:`T_m` (bandwidth :math:`1/T_m`, 0.5 to 10 ms); and the operating point (the loading
and the X/R ratio of the grid), which changes the plant and so is taken on a list of
rebuilt loops.

For each operating point and each measure — the rightmost root (of the delayed loop at
:math:`\tau_{req}` with a delay requirement, else of the undelayed loop), the smallest
electromechanical damping ratio, and :math:`\mu` of the IBR bus in the load step — the
worst case over the box is found

* on a grid (``levels`` values per uncertainty, the box's corners and centre included), and
* each uncertainty alone: the interval about its nominal value where the loop stays
  stable (:func:`one_at_a_time`), and
* by optimisation: L-BFGS-B in the box from the three worst grid points, with the exact
  root sensitivities for the spectral measures and forward differences of runs for
  :math:`\mu`; the optimised worst case is at least as bad as the grid's.

Small-gain reading.  The Jacobian is affine in each uncertainty :math:`p_j` to first order,
:math:`A_i(p) = A_i + \sum_j \delta_j h_j E_{ij}` with :math:`\delta_j = (p_j - c_j)/h_j
\in [-1, 1]` (centre :math:`c_j`, half-width :math:`h_j`, :math:`E_{ij} = \partial A_i/
\partial p_j` at the centre); exactly affine for the admittance, in which the eta law is
linear.  Factoring :math:`h_j E_{ij} = U_{ij} V_{ij}^T` (SVD, rank :math:`r_{ij}`) writes the
loop as the nominal delayed loop in feedback with :math:`\Delta = \mathrm{diag}(\delta_j
I_{r_j})`, :math:`|\delta_j| \le 1`, through

.. math::

    M(s) = V^T \big(sI - A_0 - A_1 e^{-s\tau}\big)^{-1} U(s), \qquad
    U(s) = [\ldots, U_{0j}, U_{1j} e^{-s\tau}, \ldots].

If the nominal loop is stable and :math:`\mu_\Delta(M(j\omega)) < 1` for every
:math:`\omega`, every loop in the box is stable.  The bound computed is the upper bound
:math:`\bar\mu = \min_D \sigma_{max}(D M D^{-1})` over positive scalings :math:`D = \mathrm{
diag}(d_j I_{r_j})`, which commute with :math:`\Delta` (for real :math:`\delta_j` it is
conservative, and so is treating the repeated :math:`\delta_j` blocks with scalar
:math:`d_j`); :math:`1/\max_\omega\bar\mu` is the factor by which the box may be scaled
about its centre with stability guaranteed.  Assumptions: the first-order (affine) model of
the uncertainties the Jacobian is not affine in (:math:`T_m`), a frequency grid
(:data:`SMALL_GAIN_OMEGA`, from 0.1 rad/s), the structural zero roots unaffected (their
spectral projection is removed from :math:`M`), and the nonlinear effects of a large
disturbance (the limiter, the load step) outside the reading.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize

from etadesign.design.model import UNCERTAINTIES, DesignModel, loop_model
from etadesign.design.requirements import RequirementError, Requirements
from etadesign.design.spectral import delayed_rightmost, em_damping

__all__ = ["DEFAULT_BOX", "OPERATING_POINTS", "SMALL_GAIN_OMEGA", "RobustnessResult",
           "one_at_a_time", "robustness", "small_gain", "structured_singular_value_bound",
           "worst_case"]

#: Default uncertainty box (values in the units of UNCERTAINTIES).
DEFAULT_BOX: dict[str, tuple[float, float]] = {
    "Y_mag_error": (-0.3, 0.3), "Y_angle_error_deg": (-10.0, 10.0),
    "omega_bias": (-0.5, 0.5), "estimator_T_m": (0.5e-3, 10e-3),
}

#: Operating points per case: name -> plant keywords (loading and X/R).
OPERATING_POINTS: dict[str, dict[str, dict[str, Any]]] = {
    "thevenin": {"base": {}, "load -20 %": {"P_L": 0.8 * 3.15, "Q_L": 0.8 * 1.15},
                 "load +20 %": {"P_L": 1.2 * 3.15, "Q_L": 1.2 * 1.15},
                 "X/R = 2": {"R_th": 0.2 / math.sqrt(5), "X_th": 2 * 0.2 / math.sqrt(5)},
                 "X/R = 1": {"R_th": 0.2 / math.sqrt(2), "X_th": 0.2 / math.sqrt(2)}},
    "wscc9": {"base": {}, "X/R = 2": {"x_over_r": 2.0}, "X/R = 1": {"x_over_r": 1.0}},
}

#: Frequency grid of the small-gain reading (rad/s).
SMALL_GAIN_OMEGA = np.logspace(-1, 3.5, 300)


@dataclass(frozen=True)
class RobustnessResult:
    """Worst cases per operating point and the small-gain reading (``to_dict()``)."""

    case: str
    params: dict[str, float]
    box: dict[str, tuple[float, float]]
    tau: float
    placement: str
    operating_points: dict[str, dict[str, Any]]
    small_gain: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"case": self.case, "params": self.params,
                "box": {k: list(v) for k, v in self.box.items()}, "tau_s": self.tau,
                "placement": self.placement, "operating_points": self.operating_points,
                "small_gain": self.small_gain}


def _check_box(model: DesignModel, box: Mapping[str, tuple[float, float]]
               ) -> dict[str, tuple[float, float]]:
    out = {}
    for n, b in box.items():
        model.check_names([n], "robustness")
        lo, hi = (float(b[0]), float(b[1]))
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise RequirementError(f"robustness: box of {n!r} = {b!r}; accepted: finite "
                                   "low < high")
        out[n] = (lo, hi)
    return out


def _measures(model: DesignModel, req: Requirements, v: dict[str, float], names: list[str],
              grad: bool) -> dict[str, tuple[float, np.ndarray | None]]:
    """Rightmost root and smallest em damping; a point without an equilibrium counts as
    unstable (+inf, damping -inf, zero gradients)."""
    from etadesign.fast import EquilibriumError

    try:
        A0, A1 = model.matrices(v)
    except EquilibriumError:
        z = np.zeros(len(names))
        return {"rightmost_real": (math.inf, z), "min_em_damping": (-math.inf, z)}
    if grad:
        d0, d1 = model.derivatives(v, names)
    else:
        d0 = d1 = [np.zeros_like(A0)] * len(names)
    r = delayed_rightmost(A0, A1, req.tau, d0, d1, zero_tol=model.zero_tol)
    d = em_damping(A0 + A1, [a + b for a, b in zip(d0, d1, strict=True)], req.em_band)
    return {"rightmost_real": (r.value, r.grad if grad else None),
            "min_em_damping": (d.value, d.grad if grad else None)}


def worst_case(model: DesignModel, req: Requirements, base: dict[str, float],
               box: dict[str, tuple[float, float]], levels: int, time_domain: bool
               ) -> dict[str, Any]:
    """Worst rightmost root, damping (and mu) over the box: grid, then L-BFGS-B from the
    worst grid points (module docstring).  ``nominal`` holds the measures at the box
    names' nominal values."""
    names = list(box)
    lo = np.array([box[n][0] for n in names])
    hi = np.array([box[n][1] for n in names])
    grid_vals = [np.linspace(box[n][0], box[n][1], levels) for n in names]
    rows = []
    for pt in itertools.product(*grid_vals):
        v = {**base, **dict(zip(names, map(float, pt), strict=True))}
        m = _measures(model, req, v, names, grad=False)
        row = {"point": dict(zip(names, map(float, pt), strict=True)),
               "rightmost_real": m["rightmost_real"][0],
               "min_em_damping": m["min_em_damping"][0]}
        if time_domain:
            run = model.load_step(v)
            row["mu_local"] = run.mu_local if run.ok else math.inf
        rows.append(row)
    # sign: larger is worse for each measure
    sense = {"rightmost_real": 1.0, "min_em_damping": -1.0, "mu_local": 1.0}
    worst: dict[str, Any] = {}
    for key, sg in sense.items():
        if key == "mu_local" and not time_domain:
            continue
        order = sorted(range(len(rows)), key=lambda i: -sg * rows[i][key])
        g_best = rows[order[0]]
        best_val, best_pt = sg * g_best[key], dict(g_best["point"])

        def f(x: np.ndarray, key: str = key, sg: float = sg) -> tuple[float, np.ndarray]:
            v = {**base, **dict(zip(names, map(float, x), strict=True))}
            if key == "mu_local":
                run = model.load_step(v)
                return (-run.mu_local if run.ok else -1e6), np.zeros(len(names))
            val, gr = _measures(model, req, v, names, grad=True)[key]
            return -sg * val, -sg * np.asarray(gr)

        n_opt = 0
        for i in order[:3 if key != "mu_local" else 1]:
            x0 = np.array([rows[i]["point"][n] for n in names])
            if key == "mu_local":
                res = minimize(lambda x: f(x)[0], x0, method="L-BFGS-B",
                               bounds=list(zip(lo, hi, strict=True)),
                               options={"maxiter": 8, "eps": 1e-4 * float(np.max(hi - lo))})
            else:
                res = minimize(f, x0, jac=True, method="L-BFGS-B",
                               bounds=list(zip(lo, hi, strict=True)), options={"maxiter": 30})
            n_opt += int(res.nfev)
            if -res.fun > best_val:
                best_val = float(-res.fun)
                best_pt = dict(zip(names, map(float, res.x), strict=True))
        worst[key] = {"grid": {"value": g_best[key], "point": g_best["point"]},
                      "optimised": {"value": sg * best_val, "point": best_pt,
                                    "evaluations": n_opt}}
    nominal = _measures(model, req, {**base, **{n: model.nominal(n) for n in names}}, names,
                        grad=False)
    return {"nominal": {k: v[0] for k, v in nominal.items()}, "worst": worst,
            "grid_points": len(rows), "stable_everywhere_on_grid":
            bool(all(r["rightmost_real"] < 0 for r in rows)), "grid": rows}


def structured_singular_value_bound(M: np.ndarray, blocks: Sequence[int]) -> float:
    """:math:`\\min_D \\sigma_{max}(D M D^{-1})` over positive block scalings (module
    docstring); ``blocks`` are the sizes of the repeated-scalar blocks, in order."""
    sizes = list(blocks)
    if len(sizes) == 1:
        return float(np.linalg.norm(M, 2))
    idx = np.repeat(np.arange(len(sizes)), sizes)

    def sig(logd: np.ndarray) -> float:
        d = np.exp(np.concatenate([[0.0], logd]))[idx]
        return float(np.linalg.norm((d[:, None] * M) / d[None, :], 2))

    res = minimize(sig, np.zeros(len(sizes) - 1), method="Nelder-Mead",
                   options={"xatol": 1e-3, "fatol": 1e-6, "maxiter": 400})
    return float(min(res.fun, sig(np.zeros(len(sizes) - 1))))


def _eig_lr(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import scipy.linalg as sla

    return sla.eig(A, left=True, right=True)


def one_at_a_time(model: DesignModel, req: Requirements, base: dict[str, float],
                  box: dict[str, tuple[float, float]], *, rtol: float = 1e-3
                  ) -> dict[str, Any]:
    """Each uncertainty alone (the others nominal): the interval about its nominal value in
    which the loop stays stable (bisection towards each end of the box, assuming one
    crossing per side), and the rightmost root at the box's ends."""
    out = {}
    for n, (lo, hi) in box.items():
        c = model.nominal(n)

        def sigma(x: float, n: str = n) -> float:
            return _measures(model, req, {**base, n: float(x)}, [], grad=False)[
                "rightmost_real"][0]

        s_c = sigma(c)
        ends = {}
        for side, end in (("low", lo), ("high", hi)):
            if s_c >= 0:
                ends[side] = None
                continue
            if sigma(end) < 0:
                ends[side] = end
                continue
            a, b = c, end
            while abs(b - a) > rtol * max(abs(end - c), 1e-12):
                m = 0.5 * (a + b)
                a, b = (m, b) if sigma(m) < 0 else (a, m)
            ends[side] = 0.5 * (a + b)
        out[n] = {"nominal": c, "stable_from": ends["low"], "stable_to": ends["high"],
                  "box": [lo, hi], "rightmost_real_at_low": sigma(lo),
                  "rightmost_real_at_high": sigma(hi),
                  "whole_range_stable": ends["low"] == lo and ends["high"] == hi}
    return out


def small_gain(model: DesignModel, req: Requirements, base: dict[str, float],
               box: dict[str, tuple[float, float]], *,
               omega: np.ndarray = SMALL_GAIN_OMEGA, rank_tol: float = 1e-8
               ) -> dict[str, Any]:
    """The small-gain / structured reading of the box (module docstring)."""
    names = list(box)
    centre = {**base, **{n: 0.5 * (box[n][0] + box[n][1]) for n in names}}
    A0, A1 = model.matrices(centre)
    d0, d1 = model.derivatives(centre, names)
    tau = req.tau
    Us0, Us1, Vs, sizes, kept = [], [], [], [], []
    for j, n in enumerate(names):
        h = 0.5 * (box[n][1] - box[n][0])
        Ecat = np.vstack([h * d0[j], h * d1[j]])   # [E0; E1] = [U0; U1] V^T, one V
        u, s, vt = np.linalg.svd(Ecat)
        r = int(np.sum(s > rank_tol * max(s[0], 1e-300)))
        if r == 0:
            continue
        n_x = A0.shape[0]
        Us0.append(u[:n_x, :r] * s[:r])
        Us1.append(u[n_x:, :r] * s[:r])
        Vs.append(vt[:r])
        sizes.append(r)
        kept.append(n)
    if not sizes:
        return {"mu_upper_bound": 0.0, "guaranteed_box_scale": math.inf, "blocks": []}
    U0, U1, V = np.hstack(Us0), np.hstack(Us1), np.vstack(Vs)
    n = A0.shape[0]
    # the structural zero roots (|s| < zero_tol, unmoved by any uncertainty) projected out
    lam, vl, vr = _eig_lr(A0 + A1)
    z = np.flatnonzero(np.abs(lam) < model.zero_tol)
    if z.size:
        R0, L0 = vr[:, z], vl[:, z]
        P0 = R0 @ np.linalg.solve(L0.conj().T @ R0, L0.conj().T)
        V = V @ (np.eye(n) - P0)
    mus, sigmas = [], []
    for w in omega:
        s = 1j * w
        e = np.exp(-s * tau)
        Mc = s * np.eye(n) - A0 - A1 * e
        M = V @ np.linalg.solve(Mc, U0 + U1 * e)
        sigmas.append(float(np.linalg.norm(M, 2)))
        mus.append(structured_singular_value_bound(M, sizes))
    k = int(np.argmax(mus))
    mu_max = mus[k]
    nominal = delayed_rightmost(A0, A1, tau, [], [], zero_tol=model.zero_tol).value
    return {"blocks": dict(zip(kept, sizes, strict=True)),
            "nominal_rightmost_real": nominal,
            "sigma_max": float(max(sigmas)), "mu_upper_bound": float(mu_max),
            "at_omega_rad_s": float(omega[k]),
            "guaranteed_box_scale": float(1 / mu_max) if mu_max > 0 else math.inf,
            "guaranteed": bool(nominal < 0 and mu_max < 1),
            "tau_s": tau, "omega_grid_rad_s": [float(omega[0]), float(omega[-1]),
                                               len(omega)]}


def robustness(case: str, params: Mapping[str, float], requirements: Requirements | None = None,
               *, box: Mapping[str, tuple[float, float]] | None = None,
               operating_points: Mapping[str, Mapping[str, Any]] | None = None,
               levels: int = 3, time_domain: bool = True, t_mu: float = 5.0
               ) -> RobustnessResult:
    """Worst cases of stability, damping and mu over the box, per operating point.

    Parameters
    ----------
    case : {"thevenin", "wscc9"}
    params : mapping
        The loop's (tuned) values, run-time names.
    requirements : Requirements, optional
        Gives the delay (``delay_margin``, ``placement``) and the band; default: no delay.
    box : mapping, optional
        ``{uncertainty or parameter: (low, high)}`` (default :data:`DEFAULT_BOX`).
    operating_points : mapping, optional
        ``{label: plant keywords}`` (default :data:`OPERATING_POINTS` of the case).
    levels : int
        Grid values per uncertainty (>= 2).
    time_domain : bool
        Include mu of the load step (one run per grid point).
    """
    req = requirements or Requirements()
    if isinstance(levels, bool) or not isinstance(levels, int) or levels < 2:
        raise RequirementError(f"robustness: parameter 'levels' = {levels!r}; accepted: an "
                               "integer >= 2")
    ops = dict(operating_points if operating_points is not None
               else OPERATING_POINTS.get(case, {"base": {}}))
    out: dict[str, dict[str, Any]] = {}
    sg: dict[str, Any] = {}
    bx: dict[str, tuple[float, float]] = {}
    for label, pp in ops.items():
        model = loop_model(case, req.placement, t_mu=t_mu, plant_params=pp)
        bx = _check_box(model, dict(box if box is not None else DEFAULT_BOX))
        base = dict(params)
        res = worst_case(model, req, base, bx, levels, time_domain)
        out[label] = {"plant_params": dict(pp), **res,
                      "one_at_a_time": one_at_a_time(model, req, base, bx)}
        if label == next(iter(ops)):
            sg = small_gain(model, req, base, bx)
            sg["uncertainties"] = {k: UNCERTAINTIES.get(k, ("", ""))[1] for k in bx}
            sg["operating_point"] = label
    return RobustnessResult(case=case, params=dict(params), box=bx, tau=req.tau,
                            placement=req.placement, operating_points=out, small_gain=sg)
