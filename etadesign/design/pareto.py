"""Sampled Pareto fronts of a tuned loop: mu against damping and against tolerated delay.

The loop is sampled on a grid of (K_eta, T_wo), the other tuned parameters held at their
tuned values; at each point: mu of the IBR bus in the load-step run (exact variant, at
``t_mu``), the smallest damping ratio of the electromechanical modes (undelayed loop) and
the tolerated delay in the requirement's placement (largest delay with the rightmost root
in the left half-plane, :func:`etadesign.design.spectral.tolerated_delay`).  A front is the
set of non-dominated samples (lower mu, higher damping or delay); a sampled front, not the
solution of the bi-objective problem.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from etadesign.design.model import LoopModel
from etadesign.design.requirements import SIGMA_MIN, Requirements
from etadesign.design.spectral import em_damping, tolerated_delay

__all__ = ["ParetoSamples", "pareto_samples", "non_dominated"]


@dataclass(frozen=True)
class ParetoSamples:
    """The samples and their two fronts (indices into ``rows``)."""

    rows: list[dict[str, Any]]
    front_damping: list[int]
    front_delay: list[int]

    def to_dict(self) -> dict[str, Any]:
        return {"rows": self.rows, "front_damping": self.front_damping,
                "front_delay": self.front_delay}


def non_dominated(cost: Sequence[float], benefit: Sequence[float]) -> list[int]:
    """Indices of the points no other point beats (cost <= and benefit >=, one strictly),
    sorted by cost; points with a non-finite cost are left out."""
    c, b = np.asarray(cost, float), np.asarray(benefit, float)
    idx = []
    for i in range(c.size):
        if not math.isfinite(c[i]):
            continue
        dom = (c <= c[i]) & (b >= b[i]) & ((c < c[i]) | (b > b[i])) & np.isfinite(c)
        if not dom.any():
            idx.append(i)
    return sorted(idx, key=lambda i: c[i])


def pareto_samples(model: LoopModel, req: Requirements, values: Mapping[str, float], *,
                   gains: Sequence[float] = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0),
                   washouts: Sequence[float] = (0.3, 1.0, 5.0, 50.0),
                   tau_max: float = 0.2) -> ParetoSamples:
    """Sample the (K_eta, T_wo) grid around the tuned values (module docstring)."""
    rows = []
    fixed = dict(values)
    if req.i_max is not None:
        fixed["limiter.i_max"] = req.i_max
    for k in gains:
        for t in washouts:
            v = {**fixed, "eta.K_eta": float(k), "eta.T_wo": float(t)}
            A0, A1 = model.matrices(v)
            d = em_damping(A0 + A1, [], req.em_band).value
            tol = tolerated_delay(A0, A1, tau_max=tau_max, zero_tol=model.zero_tol,
                                  sigma_min=SIGMA_MIN)
            run = model.load_step(v)
            rows.append({"K_eta": float(k), "T_wo_s": float(t),
                         "mu_local": run.mu_local if run.ok else None,
                         "min_em_damping": d,
                         "tolerated_delay_s": tol if math.isfinite(tol) else None,
                         "tolerated_delay_above_s": tau_max if not math.isfinite(tol)
                         else None})
    mu = [r["mu_local"] if r["mu_local"] is not None else math.inf for r in rows]
    dl = [r["tolerated_delay_s"] if r["tolerated_delay_s"] is not None else tau_max
          for r in rows]
    return ParetoSamples(rows, non_dominated(mu, [r["min_em_damping"] for r in rows]),
                         non_dominated(mu, dl))
