"""The studies: compute only (no figures, no Markdown).

Each study is a function of :mod:`etadesign.studies` returning its numbers (the report
renders them, :mod:`etadesign.report`):

* :mod:`~etadesign.studies.comparison`: the three controls on the Thevenin plant, the
  run status and the summaries every study shares;
* :mod:`~etadesign.studies.wscc9`: the method's 9-bus studies (load step, fault, the
  sensitivities, the current limits);
* :mod:`~etadesign.studies.rx`: the R/X study;
* :mod:`~etadesign.studies.design`: the linear design study (modes, margins, delay-gain
  map, damping sweep);
* :mod:`~etadesign.studies.delayed`: the exact-delay simulation; :mod:`~etadesign.studies.
  delay`: the delay study on it;
* :mod:`~etadesign.studies.estimators`: the CF estimators compared;
* :mod:`~etadesign.studies.result`: the frozen result every study returns (read like a
  mapping of its fields, JSON by ``to_dict()``).

Each name of ``__all__`` is imported from its module on first use (``from etadesign.studies
import status_note`` loads :mod:`~etadesign.studies.comparison` alone).
"""

from __future__ import annotations

import importlib

#: Name -> the module of the package that defines it.
NAMES: dict[str, str] = {
    "ControlSummary": "etadesign.studies.comparison",
    "compare_controls": "etadesign.studies.comparison",
    "summarise": "etadesign.studies.comparison",
    "CONTROL_LABELS": "etadesign.studies.comparison",
    "METER_SETTLE_S": "etadesign.studies.comparison",
    "run_status": "etadesign.studies.comparison",
    "status_note": "etadesign.studies.comparison",
    "WITHHELD_FIELDS": "etadesign.studies.comparison",
    "normalise_to_standard": "etadesign.studies.comparison",
    "MU_FIELDS": "etadesign.studies.comparison",
    "STATUS_WORDS": "etadesign.studies.comparison",
    "with_status": "etadesign.studies.comparison",
    "DelayStudyResult": "etadesign.studies.delay",
    "oscillation_envelope": "etadesign.studies.delay",
    "envelope_growth_rate": "etadesign.studies.delay",
    "delay_study": "etadesign.studies.delay",
    "network_plant_supported": "etadesign.studies.delay",
    "plant_name": "etadesign.studies.delay",
    "time_domain_verdict": "etadesign.studies.delay",
    "GROWTH_TOL": "etadesign.studies.delay",
    "PLANTS": "etadesign.studies.delay",
    "DelayedLink": "etadesign.studies.delayed",
    "delayed_links": "etadesign.studies.delayed",
    "simulate_delayed": "etadesign.studies.delayed",
    "DELAY_METHODS": "etadesign.studies.delayed",
    "INTERPOLATIONS": "etadesign.studies.delayed",
    "STABILITY_CHECK_MAX_STATES": "etadesign.studies.delayed",
    "DELAY_PLACEMENTS": "etadesign.studies.design",
    "ETA_CURRENT": "etadesign.studies.design",
    "ETA_LAWS": "etadesign.studies.design",
    "MAP_PLACEMENTS": "etadesign.studies.design",
    "MARGIN_OMEGA": "etadesign.studies.design",
    "MARGIN_PLACEMENT": "etadesign.studies.design",
    "PAPER_DELAY_POINTS": "etadesign.studies.design",
    "DelayPlacement": "etadesign.studies.design",
    "DesignStudyResult": "etadesign.studies.design",
    "damping_sweep": "etadesign.studies.design",
    "delay_gain_maps": "etadesign.studies.design",
    "design_study": "etadesign.studies.design",
    "eta_loop_factory": "etadesign.studies.design",
    "margin_omega": "etadesign.studies.design",
    "margins_table": "etadesign.studies.design",
    "with_computed_branch_current": "etadesign.studies.design",
    "wscc9_plant_with_damping": "etadesign.studies.design",
    "ESTIMATOR_KINDS": "etadesign.studies.estimators",
    "EstimatorRow": "etadesign.studies.estimators",
    "EstimatorComparison": "etadesign.studies.estimators",
    "LoopRow": "etadesign.studies.estimators",
    "EtaLoopFigures": "etadesign.studies.estimators",
    "kalman_matched_to_pll": "etadesign.studies.estimators",
    "make_estimator": "etadesign.studies.estimators",
    "compare_estimators": "etadesign.studies.estimators",
    "eta_loop_figures": "etadesign.studies.estimators",
    "KalmanThreshold": "etadesign.studies.estimators",
    "kalman_stability_threshold": "etadesign.studies.estimators",
    "StudyRecord": "etadesign.studies.result",
    "scenario_dict": "etadesign.studies.result",
    "RX_RATIOS": "etadesign.studies.rx",
    "SETTLE_S": "etadesign.studies.rx",
    "RXStudyResult": "etadesign.studies.rx",
    "rx_study": "etadesign.studies.rx",
    "rx_label": "etadesign.studies.rx",
    "rx_key": "etadesign.studies.rx",
    "power_flow_summary": "etadesign.studies.rx",
    "PAPER_TABLES": "etadesign.studies.wscc9",
    "STUDY_CONTROLS": "etadesign.studies.wscc9",
    "wscc9_study": "etadesign.studies.wscc9",
    "study_closed_loop": "etadesign.studies.wscc9",
    "paper_comparison": "etadesign.studies.wscc9",
    "StudyResult": "etadesign.studies.wscc9",
    "LimitStudyResult": "etadesign.studies.wscc9",
    "eta_estimator_sensitivity": "etadesign.studies.wscc9",
    "ibr_currents": "etadesign.studies.wscc9",
    "fault_current_response": "etadesign.studies.wscc9",
    "regfm_sensitivity": "etadesign.studies.wscc9",
    "reserve_of_limit": "etadesign.studies.wscc9",
    "current_limit_study": "etadesign.studies.wscc9",
    "REGFM_I_MAX": "etadesign.studies.wscc9",
    "governor_droop_sum": "etadesign.studies.wscc9",
    "estimator_note": "etadesign.studies.wscc9",
    "pair_status": "etadesign.studies.wscc9",
}

__all__ = list(NAMES)


def __getattr__(name: str) -> object:
    """The name ``name`` of ``__all__``, imported from its module on first use."""
    module = NAMES.get(name)
    if module is None:
        raise AttributeError(f"module 'etadesign.studies' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *NAMES})
