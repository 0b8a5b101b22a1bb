r"""The search of the tuning: SLSQP in :math:`z = \ln p` from several starts.

The problem :math:`\min_p J(p)` s.t. :math:`g_i(p) \ge 0`
(:mod:`etadesign.design.objective`, :mod:`etadesign.design.constraints`) is solved by
SLSQP (:func:`scipy.optimize.minimize`) from several starts (the given start and scrambled
Sobol points of the box), each infeasible start first moved towards feasibility by
L-BFGS-B on the squared spectral violations; every candidate is checked against all
constraints and, for a loop, run in the time domain; the candidates are returned best
first.

Functions
---------
optimise
    One :class:`~etadesign.design.tune_result.Candidate` per start, best first.
check_bounds
    The search box of the tuned parameters.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from etadesign.design.constraints import FEASIBLE_TOL, evaluate
from etadesign.design.model import DesignModel, LoopModel
from etadesign.design.objective import objective_function
from etadesign.design.requirements import RequirementError, Requirements
from etadesign.design.tune_result import Candidate

__all__ = ["DEFAULT_BOUNDS", "check_bounds", "optimise"]

#: Search box of the parameters the tuner knows (values in their units).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "eta.K_eta": (0.01, 5.0), "eta.T_wo": (0.1, 100.0), "limiter.K_wu": (1.0, 1000.0),
    "droop.R": (0.01, 0.2), "droop.T_f": (0.05, 5.0), "vpi.K_p": (0.5, 50.0),
    "vpi.K_i": (0.1, 50.0),
}


def check_bounds(names: Sequence[str], bounds: Mapping[str, tuple[float, float]]
                  ) -> dict[str, tuple[float, float]]:
    """The search box of ``names``, each ``0 < low < high`` finite (RequirementError
    otherwise, or for a name without a range)."""
    out = {}
    for n in names:
        if n not in bounds:
            raise RequirementError(f"tune: no search range for parameter {n!r}; give "
                                   f"bounds={{{n!r}: (low, high)}} (known: "
                                   f"{sorted(DEFAULT_BOUNDS)})")
        lo, hi = bounds[n]
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise RequirementError(f"tune: bounds of {n!r} = {(lo, hi)!r}; accepted: "
                                   "0 < low < high, finite (the search is in ln p)")
        out[n] = (float(lo), float(hi))
    return out


def optimise(model: DesignModel, req: Requirements, names: Sequence[str],
             bounds: Mapping[str, tuple[float, float]], start: Mapping[str, float], *,
             objective: Any = "mu_local", starts: int = 3, seed: int = 0,
             maxiter: int = 40, fixed: Mapping[str, float] | None = None,
             fd_step: float = 1e-4) -> list[Candidate]:
    r"""SLSQP from ``starts`` points; one :class:`Candidate` per start, best first.

    Parameters
    ----------
    model : DesignModel
    req : Requirements
    names : sequence of str
        Tuned parameters (all positive; searched in :math:`\ln p`).
    bounds : mapping
        ``name -> (low, high)``, ``0 < low < high``.
    start : mapping
        First start (clipped into the box); the others are scrambled Sobol points.
    objective : str, mapping or callable
        See :mod:`etadesign.design.objective` (a callable ``values -> float`` for a matrix model).
    fixed : mapping, optional
        Values of other parameters held during the search.
    fd_step : float
        Forward-difference step of the objective and current in :math:`\ln p`.
    """
    names = list(names)
    bnds = check_bounds(names, bounds)
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise RequirementError(f"tune: parameter 'starts' = {starts!r}; accepted: an integer "
                               ">= 1")
    fixed = dict(fixed or {})
    lo = np.log([bnds[n][0] for n in names])
    hi = np.log([bnds[n][1] for n in names])
    f_obj = objective_function(model, objective)
    i_key = "limiter.i_max"

    def values_of(z: np.ndarray) -> dict[str, float]:
        return {**fixed, **{n: float(math.exp(v)) for n, v in zip(names, z, strict=True)}}

    def obj_and_current(z: np.ndarray) -> tuple[float, float | None]:
        v = values_of(z)
        if req.i_max is not None:
            v[i_key] = req.i_max
        f = f_obj(v)
        cur = None
        if req.i_max is not None and isinstance(model, LoopModel):
            cur = req.i_max * (1 + 1e-3) - model.load_step(v).peak_current
        return f, cur

    z0s = [np.clip(np.log([float(start[n]) for n in names]), lo, hi)]
    if starts > 1:
        pts = qmc.Sobol(len(names), scramble=True, seed=seed).random(2 ** math.ceil(
            math.log2(starts - 1)) if starts > 2 else 1)[:starts - 1]
        z0s += [lo + p * (hi - lo) for p in pts]

    cands = []
    for z_start in z0s:
        z0 = z_start
        f0, _ = obj_and_current(z0)
        scale = abs(f0) if math.isfinite(f0) and f0 != 0 else 1.0
        memo: dict[bytes, Any] = {}

        def cons(z: np.ndarray, memo: dict = memo) -> tuple[np.ndarray, np.ndarray]:
            key = z.tobytes()
            if key not in memo:
                v = values_of(z)
                ev = evaluate(model, req, v, names)
                ev.pop("_achieved")
                g, J = [], []
                pv = np.exp(z)
                for name, (gi, gr) in ev.items():
                    if name == "current":
                        continue
                    g.append(gi)
                    J.append(np.asarray(gr) * pv)       # d/d ln p
                if req.i_max is not None and isinstance(model, LoopModel):
                    _, c0 = obj_and_current(z)
                    gr = np.zeros(len(names))
                    for j in range(len(names)):
                        dz = np.zeros(len(names))
                        dz[j] = fd_step
                        gr[j] = (obj_and_current(z + dz)[1] - c0) / fd_step
                    g.append(c0)
                    J.append(gr)
                memo.clear()
                memo[key] = (np.array(g), np.array(J))
            return memo[key]

        def fun(z: np.ndarray, scale: float = scale) -> tuple[float, np.ndarray]:
            f, _ = obj_and_current(z)
            gr = np.zeros(len(names))
            if math.isfinite(f):
                for j in range(len(names)):
                    dz = np.zeros(len(names))
                    dz[j] = fd_step
                    fj, _ = obj_and_current(z + dz)
                    gr[j] = (fj - f) / fd_step if math.isfinite(fj) else 0.0
            else:
                f = 1e6 * scale
            return f / scale, gr / scale

        # phase 1: from an infeasible start, reduce the spectral violations first
        # (sum of min(0, g)^2 with the exact gradients; no run is needed)
        g0, _ = cons(z0)
        if np.min(g0, initial=0.0) < 0:
            def viol(z: np.ndarray, c: Any = cons) -> tuple[float, np.ndarray]:
                g, J = c(z)
                neg = np.minimum(g, 0.0)
                return float(neg @ neg) * 1e4, 2e4 * (neg @ J)

            ph1 = minimize(viol, z0, jac=True, method="L-BFGS-B",
                           bounds=list(zip(lo, hi, strict=True)),
                           options={"maxiter": 60, "ftol": 1e-14, "gtol": 1e-12})
            z0 = np.clip(ph1.x, lo, hi)
        res = minimize(fun, z0, jac=True, method="SLSQP",
                       bounds=list(zip(lo, hi, strict=True)),
                       constraints=[{"type": "ineq", "fun": lambda z, c=cons: c(z)[0],
                                     "jac": lambda z, c=cons: c(z)[1]}],
                       options={"maxiter": maxiter, "ftol": 1e-7})
        z = np.clip(res.x, lo, hi)
        v = values_of(z)
        ev = evaluate(model, req, {**v, **({i_key: req.i_max} if req.i_max else {})}, names,
                      gradients=False)
        ev.pop("_achieved")
        g = {k: float(val) for k, (val, _) in ev.items()}
        f, _ = obj_and_current(z)
        td = True
        if isinstance(model, LoopModel):
            run = model.load_step({**v, **({i_key: req.i_max} if req.i_max else {})},
                                  t_final=max(model.t_mu, 30.0))
            td = run.ok
        feas = all(val >= -FEASIBLE_TOL for val in g.values()) and math.isfinite(f)
        cands.append(Candidate(start={n: float(math.exp(a)) for n, a in zip(names, z_start,
                                                                              strict=True)},
                               feasible_start={n: float(math.exp(a))
                                               for n, a in zip(names, z0, strict=True)},
                               values={n: v[n] for n in names}, objective=float(f),
                               constraints=g, feasible=bool(feas), time_domain_ok=bool(td),
                               iterations=int(res.nit), message=str(res.message)))
    cands.sort(key=lambda c: (not (c.feasible and c.time_domain_ok),
                              -min(c.constraints.values(), default=0.0)
                              if not c.feasible else c.objective))
    return cands

