r"""Tuning: choose controller parameters to minimise mu subject to design requirements.

Problem
-------
Over the tuned parameters :math:`p` (searched in :math:`z = \ln p` inside a box),

.. math::

    \min_p\; J(p) \quad\text{s.t.}\quad g_i(p) \ge 0,

with :math:`J` the stated objective (``"mu_local"``: :math:`\mu` of the IBR bus at
``t_mu`` in the nonlinear load-step run, exact variant; ``"mu_total"``: :math:`\mu` of all
buses; or a weighted sum ``{"mu_local": w1, "mu_total": w2}``) and the constraints of the
:class:`~etadesign.design.requirements.Requirements` (the constraints and their gradients:
:mod:`etadesign.design.constraints`).  The search
(:mod:`etadesign.design.multistart`) is SLSQP from several starts; the best feasible
candidate is verified again from scratch (:func:`etadesign.design.verify.verify`).  The
objective is in :mod:`etadesign.design.objective`, the result types in
:mod:`etadesign.design.tune_result`; their public names are importable from here too.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

from etadesign.design.constraints import FEASIBLE_TOL, evaluate, requirement_table
from etadesign.design.model import CASES, loop_model
from etadesign.design.multistart import DEFAULT_BOUNDS, check_bounds, optimise
from etadesign.design.objective import OBJECTIVES, objective_function, objective_weights
from etadesign.design.requirements import RequirementError, Requirements
from etadesign.design.tune_result import Candidate, TuneResult, finite_or_none

__all__ = ["TUNED_DEFAULT", "DEFAULT_BOUNDS", "OBJECTIVES", "Candidate", "TuneResult",
           "check_loop_names", "evaluate", "optimise", "requirement_table", "tune"]

#: Parameters tuned by default (run-time names of the eta loop).
TUNED_DEFAULT = ("eta.K_eta", "eta.T_wo", "limiter.K_wu")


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
    objective_weights(objective)
    bnds = {**DEFAULT_BOUNDS, **dict(bounds or {})}
    check_bounds(params, bnds)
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
    f_base = objective_function(model, objective)(base_vals)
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
        objective={"name": obj_name, "weights": objective_weights(objective),
                   "value": best.objective, "unit": "-", "t_mu_s": t_mu, "variant": "exact",
                   "baseline": finite_or_none(f_base), "baseline_params": base_vals},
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


