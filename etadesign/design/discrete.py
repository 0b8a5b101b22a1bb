"""The sampled controller of an IBR, its sampled-data loop and the lowest sample rate.

One job a module, each public name importable from here too:

* :mod:`etadesign.design.controller_split`: the controller of a closed loop split at its
  circle limiter, its linear parts linearised exactly (:func:`controller_model`);
* :mod:`etadesign.design.sampled_controller`: the discretisation of those parts, the
  limiter kept nonlinear, one sample of computation delay, the update step
  (:func:`discretise`, :class:`DiscreteController`);
* :mod:`etadesign.design.sampled_loop`: stability, damping and margins of the
  sampled-data loop, the lowest rate that meets :class:`SamplingRequirements`
  (:func:`assess_rate`, :func:`lowest_rate`, :func:`discretisation_study`);
* :mod:`etadesign.design.case_loop`: the eta closed loop of a plant of the command line
  (:func:`closed_loop_for_case`).
"""

from etadesign.design.case_loop import CASES, closed_loop_for_case
from etadesign.design.controller_split import ControllerModel, controller_model
from etadesign.design.sampled_controller import METHODS, DiscreteController, discretise
from etadesign.design.sampled_controller import RATE_RANGE as RATE_RANGE
from etadesign.design.sampled_loop import ZERO_TOL as ZERO_TOL
from etadesign.design.sampled_loop import (
    DiscretisationResult,
    RateAssessment,
    SamplingRequirements,
    assess_rate,
    continuous_assessment,
    discretisation_study,
    lowest_rate,
)

__all__ = ["METHODS", "CASES", "SamplingRequirements", "ControllerModel", "DiscreteController",
           "RateAssessment", "DiscretisationResult", "controller_model", "discretise",
           "assess_rate", "continuous_assessment", "lowest_rate", "discretisation_study",
           "closed_loop_for_case"]
