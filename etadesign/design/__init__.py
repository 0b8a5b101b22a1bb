"""Controller design: tuning against requirements, robustness, the sampled controller and its code.

* :func:`tune` (:mod:`etadesign.design.tune`): controller parameters minimising mu subject to
  :class:`Requirements` (damping, delay margin in a placement, gain margin, current limit,
  stability over a parameter box), verified again from scratch (:func:`verify`);
* :func:`robustness` (:mod:`etadesign.design.robust`): the worst case of stability, damping
  and mu over an uncertainty box (admittance error of the eta law, estimator bias and
  bandwidth, operating point), by optimisation and on a grid;
* the sampled (discretised) controller and its code: :mod:`etadesign.design.discrete`.
"""

from etadesign.design.requirements import PLACEMENTS, RequirementError, Requirements
from etadesign.design.tune import TuneResult, optimise, tune

__all__ = ["PLACEMENTS", "Requirements", "RequirementError", "TuneResult", "optimise", "tune"]
