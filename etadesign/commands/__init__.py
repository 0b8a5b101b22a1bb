"""Commands of ``etadesign`` built beside :mod:`etadesign.cli`, each its parser and its run.

* ``tune`` (:mod:`etadesign.commands.tune`): the control tuned under requirements, written by
  :func:`etadesign.report.tuning.write_tune`;
* ``discretise`` (:mod:`etadesign.commands.discretise`): the sampled controller, its margins
  and its C99 update step.

They are in the command layer (above the report) because they parse arguments, compute through
:mod:`etadesign.design` and write files through the report; :mod:`etadesign.cli` builds their
parsers only when their command is asked for.
"""
