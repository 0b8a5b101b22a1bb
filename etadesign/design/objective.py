r"""The objective of the tuning: :math:`\mu` of the load-step run, or a weighted sum.

:math:`J(p) = \sum_n w_n\,\mu_n(p)`, :math:`n \in` ``{"mu_local", "mu_total"}``: :math:`\mu`
of the IBR bus (``"mu_local"``) or of all buses (``"mu_total"``) at ``t_mu`` in the
nonlinear load-step run (exact variant).

Functions
---------
objective_function
    :math:`J` as a function of the parameter values.
objective_weights
    The weights of an objective given by name or by weights.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from etadesign.design.model import DesignModel, LoopModel
from etadesign.design.requirements import RequirementError

__all__ = ["OBJECTIVES", "objective_function", "objective_weights"]

#: Objective names (weights of a weighted objective are given per name).
OBJECTIVES = ("mu_local", "mu_total")


def objective_function(model: DesignModel, objective: Any) -> Callable[[dict[str, float]], float]:
    r"""The objective :math:`J(p)` as a function of the parameter values.

    Parameters
    ----------
    model : DesignModel
        A loop (its load-step run gives :math:`\mu`) or a matrix model with its own
        ``objective``.
    objective : str, mapping or callable
        A name of :data:`OBJECTIVES`, weights of them, or ``values -> float`` (returned as
        it is).

    Returns
    -------
    callable
        ``values -> J``: :math:`\sum_n w_n \mu_n` of the run, ``inf`` when the run fails.

    Raises
    ------
    RequirementError
        A bad objective, or a model without an objective and no callable.
    """
    if callable(objective):
        return objective
    if isinstance(model, LoopModel):
        weights = objective_weights(objective)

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


def objective_weights(objective: Any) -> dict[str, float]:
    """The weights ``name -> w >= 0`` of an objective given by name or by weights
    (RequirementError for an unknown name, a bad weight or only zero weights)."""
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
