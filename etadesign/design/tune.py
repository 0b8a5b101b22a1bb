r"""Tuning: choose controller parameters to minimise mu subject to design requirements.

Problem
-------
Over the tuned parameters :math:`p` (searched in :math:`z = \ln p` inside a box),

.. math::

    \min_p\; J(p) \quad\text{s.t.}\quad g_i(p) \ge 0,

with :math:`J` the stated objective (``"mu_local"``: :math:`\mu` of the IBR bus at
``t_mu`` in the nonlinear load-step run, exact variant; ``"mu_total"``: :math:`\mu` of all
buses; or a weighted sum ``{"mu_local": w1, "mu_total": w2}``) and the constraints of the
:class:`~etadesign.design.requirements.Requirements`:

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
differentiated by forward differences of runs at tight tolerances (rtol 1e-8).  The
problem is solved by SLSQP (:func:`scipy.optimize.minimize`) from several starts (the
given start and scrambled Sobol points of the box), each infeasible start first moved
towards feasibility by L-BFGS-B on the squared spectral violations; every candidate is
checked against all constraints and, for a loop, run in the time domain; the best feasible
one is kept and verified again from scratch (:func:`etadesign.design.verify.verify`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from etadesign.design.model import CASES, DesignModel, LoopModel, loop_model
from etadesign.design.requirements import SIGMA_MIN, RequirementError, Requirements, corner_points
from etadesign.design.spectral import (
    delayed_em_damping,
    delayed_rightmost,
    em_damping,
    max_over_delays,
    rightmost_roots,
    tolerated_delay,
)

__all__ = ["TUNED_DEFAULT", "DEFAULT_BOUNDS", "OBJECTIVES", "Candidate", "TuneResult",
           "check_loop_names", "evaluate", "optimise", "requirement_table", "tune"]

#: Parameters tuned by default (run-time names of the eta loop).
TUNED_DEFAULT = ("eta.K_eta", "eta.T_wo", "limiter.K_wu")

#: Search box of the parameters the tuner knows (values in their units).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "eta.K_eta": (0.01, 5.0), "eta.T_wo": (0.1, 100.0), "limiter.K_wu": (1.0, 1000.0),
    "droop.R": (0.01, 0.2), "droop.T_f": (0.05, 5.0), "vpi.K_p": (0.5, 50.0),
    "vpi.K_i": (0.1, 50.0),
}

#: Objective names (weights of a weighted objective are given per name).
OBJECTIVES = ("mu_local", "mu_total")

#: Rightmost roots of the delayed loop given to the optimiser as separate constraints.
ROOT_ROWS = 4

#: Tolerance of a met constraint (g >= -FEASIBLE_TOL).
FEASIBLE_TOL = 1e-6


@dataclass(frozen=True)
class Candidate:
    """One start's result.

    Attributes
    ----------
    start, values : dict
        Start point and result (parameter -> value).
    feasible_start : dict
        Where SLSQP started: the start, or where the feasibility phase moved it.
    objective : float
    constraints : dict
        Constraint name -> g (>= 0 when met).
    feasible : bool
    time_domain_ok : bool
        The load-step run completed, stable and not diverged (True for a matrix model).
    iterations : int
    message : str
    """

    start: dict[str, float]
    values: dict[str, float]
    objective: float
    constraints: dict[str, float]
    feasible: bool
    time_domain_ok: bool
    iterations: int
    message: str
    feasible_start: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"start": self.start, "feasible_start": self.feasible_start,
                "values": self.values, "objective": _finite(self.objective),
                "constraints": {k: _finite(v) for k, v in self.constraints.items()},
                "feasible": self.feasible, "time_domain_ok": self.time_domain_ok,
                "iterations": self.iterations, "message": self.message}


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


@dataclass(frozen=True)
class TuneResult:
    """The tuned parameters, what they achieve, and how they were found.

    Attributes
    ----------
    params : dict
        Tuned values by their ``params=`` names.
    requirements : dict
        Name -> ``{"required", "achieved", "met", "unit", ...}`` from the independent
        verification (:func:`etadesign.design.verify.verify`) for a loop, from the
        optimiser's own evaluation for a matrix model.
    objective : dict
        ``{"name", "value", "unit", "baseline"}`` (the baseline: the start values).
    verified : bool
        Every requirement met on re-verification (fresh linearisation, time-domain runs).
    candidates : list of Candidate
    case, placement : str
    wall_time : float
    verification : dict
        The verification's full record (time-domain runs included).
    """

    params: dict[str, float]
    requirements: dict[str, dict[str, Any]]
    objective: dict[str, Any]
    verified: bool
    candidates: list[Candidate] = field(default_factory=list)
    case: str = ""
    placement: str = ""
    wall_time: float = math.nan
    verification: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready values (``tune.json`` keeps the four first keys)."""
        return {"params": self.params, "requirements": self.requirements,
                "objective": self.objective, "verified": self.verified,
                "case": self.case, "placement": self.placement,
                "wall_time_s": self.wall_time, "notes": self.notes,
                "candidates": [c.to_dict() for c in self.candidates],
                "verification": self.verification}


# --------------------------------------------------------------------------- evaluation
def _objective_fn(model: DesignModel, objective: Any) -> Callable[[dict[str, float]], float]:
    if callable(objective):
        return objective
    if isinstance(model, LoopModel):
        weights = _weights(objective)

        def f(values: dict[str, float]) -> float:
            run = model.load_step(values)
            if not run.ok:
                return math.inf
            return sum(w * (run.mu_local if n == "mu_local" else run.mu_total)
                       for n, w in weights.items())
        return f
    if getattr(model, "objective", None) is None:
        raise RequirementError("optimise: parameter 'objective' must be a callable for a "
                               "model without its own objective")
    return model.objective


def _weights(objective: Any) -> dict[str, float]:
    if isinstance(objective, str):
        objective = {objective: 1.0}
    if not isinstance(objective, Mapping) or not objective:
        raise RequirementError(f"tune: parameter 'objective' = {objective!r}; accepted: one "
                               f"of {list(OBJECTIVES)} or a mapping of them to weights >= 0")
    out = {}
    for n, w in objective.items():
        if n not in OBJECTIVES:
            raise RequirementError(f"tune: parameter 'objective' names {n!r}; accepted: "
                                   f"{list(OBJECTIVES)}")
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (math.isfinite(w)
                                                                          and w >= 0):
            raise RequirementError(f"tune: parameter 'objective' weight of {n!r} = {w!r} is "
                                   "outside the accepted range [0, inf)")
        out[n] = float(w)
    if not any(out.values()):
        raise RequirementError("tune: parameter 'objective' has only zero weights")
    return out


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


# --------------------------------------------------------------------------- optimiser
def _check_bounds(names: Sequence[str], bounds: Mapping[str, tuple[float, float]]
                  ) -> dict[str, tuple[float, float]]:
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
        See the module docstring (a callable ``values -> float`` for a matrix model).
    fixed : mapping, optional
        Values of other parameters held during the search.
    fd_step : float
        Forward-difference step of the objective and current in :math:`\ln p`.
    """
    names = list(names)
    bnds = _check_bounds(names, bounds)
    if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
        raise RequirementError(f"tune: parameter 'starts' = {starts!r}; accepted: an integer "
                               ">= 1")
    fixed = dict(fixed or {})
    lo = np.log([bnds[n][0] for n in names])
    hi = np.log([bnds[n][1] for n in names])
    f_obj = _objective_fn(model, objective)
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


# --------------------------------------------------------------------------- the loop tuner
def tune(case: str = "wscc9", requirements: Requirements | None = None, *,
         params: Sequence[str] = TUNED_DEFAULT,
         bounds: Mapping[str, tuple[float, float]] | None = None,
         objective: Any = "mu_local", start: Mapping[str, float] | None = None,
         starts: int = 3, seed: int = 0, maxiter: int = 40, t_mu: float = 5.0,
         plant_params: Mapping[str, Any] | None = None,
         verify_result: bool = True) -> TuneResult:
    """Tune the eta loop of a case for its requirements.

    Parameters
    ----------
    case : {"thevenin", "wscc9"}
        Plant of the eta loop.
    requirements : Requirements
        What the result must achieve (default: stability only).
    params : sequence of str
        Tuned run-time parameters (default K_eta, T_wo, K_wu; droop ``droop.R``,
        ``droop.T_f`` and voltage-PI ``vpi.K_p``, ``vpi.K_i`` gains may be added).
    bounds : mapping, optional
        Search box per parameter (default :data:`DEFAULT_BOUNDS`).
    objective : str or mapping
        ``"mu_local"`` (default), ``"mu_total"`` or weights of both.
    start : mapping, optional
        First start (default: the loop's values).
    starts, seed, maxiter : int
        Number of starts (the first at ``start``, the others scrambled Sobol points),
        the Sobol seed and SLSQP's iteration limit.
    t_mu : float
        Time at which mu is read (s).
    plant_params : mapping, optional
        Operating point / network options of the plant factory.
    verify_result : bool
        Re-verify the result from a fresh loop (:func:`etadesign.design.verify.verify`).

    Returns
    -------
    TuneResult

    Raises
    ------
    RequirementError
        Bad case, requirements, parameter names, bounds or objective (before any run).
    """
    t0 = time.perf_counter()
    if case not in CASES:
        raise RequirementError(f"tune: parameter 'case' = {case!r} is not one of {list(CASES)}")
    req = requirements if requirements is not None else Requirements()
    if not isinstance(req, Requirements):
        raise RequirementError(f"tune: parameter 'requirements' = {req!r} has type "
                               f"{type(req).__name__}; expected a Requirements")
    if isinstance(params, str) or not params:
        raise RequirementError(f"tune: parameter 'params' = {params!r}; expected a non-empty "
                               "sequence of parameter names")
    _weights(objective)
    bnds = {**DEFAULT_BOUNDS, **dict(bounds or {})}
    _check_bounds(params, bnds)
    check_loop_names(case, list(params) + list(req.corners), req.i_max, plant_params)
    model = loop_model(case, req.placement, t_mu=t_mu, plant_params=plant_params)
    st = {n: model.nominal(n) for n in params}
    st.update({k: float(v) for k, v in dict(start or {}).items()})
    cands = optimise(model, req, list(params), bnds, st, objective=objective, starts=starts,
                     seed=seed, maxiter=maxiter)
    best = cands[0]
    base_vals = {n: model.nominal(n) for n in params}
    if req.i_max is not None:
        base_vals = {**base_vals, "limiter.i_max": req.i_max}
    f_base = _objective_fn(model, objective)(base_vals)
    rec: dict[str, Any] = {}
    reqs: dict[str, dict[str, Any]]
    verified = False
    if verify_result:
        from etadesign.design.verify import verify

        rec = verify(case, best.values, req, plant_params=plant_params, t_mu=t_mu)
        reqs, verified = rec["requirements"], bool(rec["verified"])
    else:
        reqs = requirement_table(model, req, best.values)
    obj_name = objective if isinstance(objective, str) else "weighted"
    notes = []
    if "limiter.K_wu" in params and req.i_max is None:
        notes.append("limiter.K_wu acts only while the limiter limits; without an i_max "
                     "requirement the limiter keeps its own limit (3 pu), which the load step "
                     "does not reach, so K_wu stays at its start value")
    if not best.feasible:
        failed = sorted(k for k, g in best.constraints.items() if g < -FEASIBLE_TOL)
        notes.append(f"no start reached a feasible point; the least infeasible is returned "
                     f"(violated: {', '.join(failed)})")
    return TuneResult(
        params=dict(best.values), requirements=reqs,
        objective={"name": obj_name, "weights": _weights(objective), "value": best.objective,
                   "unit": "-", "t_mu_s": t_mu, "variant": "exact",
                   "baseline": _finite(f_base), "baseline_params": base_vals},
        verified=verified, candidates=cands, case=case, placement=req.placement,
        wall_time=time.perf_counter() - t0, verification=rec, notes=notes)


def check_loop_names(case: str, names: Sequence[str], i_max: float | None = None,
                     plant_params: Mapping[str, Any] | None = None) -> None:
    """Refuse names that are not real run-time parameters of the case's eta loop (or
    uncertainty names), and an ``i_max`` at or below the operating-point current, from the
    block specs and the power flow alone (nothing is compiled)."""
    from etadesign.design.model import UNCERTAINTIES, plant_factory
    from etadesign.ibr import IBRConfig, build_closed_loop

    plant = plant_factory(case)(**dict(plant_params or {}))
    if i_max is not None:
        i0 = abs(complex(plant.operating_point.i))
        if i_max <= i0:
            raise RequirementError(f"tune: requirement 'i_max' = {i_max!r} pu is at or below "
                                   f"the operating-point current {i0:.4g} pu; accepted: "
                                   f"i_max > {i0:.4g} pu")
    cl = build_closed_loop(plant, IBRConfig(control="eta"), meters=True)
    real = sorted(p.name for p in cl.parameters() if p.kind == "real")
    for n in names:
        if n not in UNCERTAINTIES and n not in real:
            raise RequirementError(f"tune: parameter {n!r} is not a real run-time parameter "
                                   f"of the {case} eta loop; accepted: "
                                   f"{real + list(UNCERTAINTIES)}")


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
