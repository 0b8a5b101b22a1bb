"""Controller design: tuning against requirements, robustness, the sampled controller and its code.

* :func:`tune` (:mod:`etadesign.design.tune`): controller parameters minimising mu subject to
  :class:`Requirements` (damping, delay margin in a placement, gain margin, current limit,
  stability over a parameter box), verified again from scratch (:func:`verify`);
* :func:`robustness` (:mod:`etadesign.design.robust`): the worst case of stability, damping
  and mu over an uncertainty box (admittance error of the eta law, estimator bias and
  bandwidth, operating point), by optimisation and on a grid;
* the sampled (discretised) controller and its code: :func:`controller_model`,
  :func:`discretise`, :func:`discretisation_study` (:mod:`etadesign.design.discrete`), the
  C99 update step and the coefficients file (:func:`write_outputs`,
  :mod:`etadesign.design.codegen`).
"""

from etadesign.design.codegen import write_outputs
from etadesign.design.controller_split import controller_model
from etadesign.design.multistart import optimise
from etadesign.design.requirements import PLACEMENTS, RequirementError, Requirements
from etadesign.design.robust import RobustnessResult, robustness
from etadesign.design.sampled_controller import DiscreteController, discretise
from etadesign.design.sampled_loop import SamplingRequirements, discretisation_study
from etadesign.design.tune import tune
from etadesign.design.tune_result import TuneResult
from etadesign.design.verify import verify

__all__ = ["PLACEMENTS", "Requirements", "RequirementError", "TuneResult", "optimise", "tune",
           "RobustnessResult", "robustness", "verify",
           "DiscreteController", "SamplingRequirements", "controller_model", "discretise",
           "discretisation_study", "write_outputs"]
