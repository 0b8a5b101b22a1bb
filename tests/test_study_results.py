"""The studies' results: frozen, read like the mapping of their fields, JSON by to_dict()."""

from __future__ import annotations

import dataclasses
import json

import pytest

from etadesign.scenario import LoadStep, Scenario
from etadesign.studies import (
    ControlSummary,
    DelayStudyResult,
    DesignStudyResult,
    LimitStudyResult,
    RXStudyResult,
    StudyResult,
)

SCENARIO = Scenario(events=(LoadStep(t=1.0, dP=0.5),), t_final=3.0, name="step")


def _results():
    rows = [{"tau_s": 0.05, "k_eta": 0.2, "verdict": "stable"}]
    return [
        DesignStudyResult(operating_point={"P_pu": 1.0}, modes=[], electromechanical_modes=[],
                          margins=[{"k_eta": 1.0}], delay_gain_map={"aligned": {"tau_s": [0.0]}}),
        DelayStudyResult(rows=rows, responses={(0.05, 0.2): object()}, scenario=SCENARIO,
                         affinity_error=1e-12),
        LimitStudyResult(rows=[{"i_max_pu": 1.9}], responses={1.9: object()}),
        RXStudyResult(ratios=("base", 2.0), results={}, rows=[{"x_over_r": 2.0, "mu": 0.1}],
                      power_flow={"2": {"losses_pu": 0.05}}, t_mu=5.0),
    ]


@pytest.mark.parametrize("result", _results(), ids=lambda r: type(r).__name__)
def test_a_result_is_frozen_json_and_read_by_field(result):
    name = dataclasses.fields(result)[0].name
    assert result[name] is getattr(result, name)           # read like the dict it replaces
    assert list(result) == [f.name for f in dataclasses.fields(result)]
    with pytest.raises(KeyError):
        result["no such field"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(result, name, None)
    d = result.to_dict()
    json.dumps(d)                                          # responses and objects left out
    assert "responses" not in d and "results" not in d
    first = next(iter(d.values()))
    if isinstance(first, (list, dict)) and first:          # a copy: editing it keeps the result
        (first.append if isinstance(first, list) else first.update)(
            {"edited": 1} if isinstance(first, list) else {"edited": 1})
        assert result.to_dict() != d


def test_the_json_of_the_results_names_what_it_holds():
    design, delay, limits, rx = _results()
    assert list(design.to_dict()) == ["operating_point", "modes", "electromechanical_modes",
                                      "margins", "delay_gain_map"]
    assert delay.to_dict()["scenario"] == {"name": "step", "events": [LoadStep(
        t=1.0, dP=0.5).describe()], "t_final_s": 3.0}
    assert rx.to_dict() == {"ratios": ["base", "2"], "rows": [{"x_over_r": "2", "mu": 0.1}],
                            "power_flow": {"2": {"losses_pu": 0.05}}, "t_mu_s": 5.0}
    assert limits.to_dict() == {"rows": [{"i_max_pu": 1.9}]}


def test_a_study_result_gives_its_summaries():
    s = ControlSummary("eta", 0.01, 0.02, 0.011, 0.021, -0.05, -0.2, 1.7, 0.1, 0.02, 5.0, 0.5,
                       ratios={"mu_h": 0.02})
    res = StudyResult("load_step", SCENARIO, {"eta": object()}, [s])
    d = res.to_dict()
    json.dumps(d)
    assert d["study"] == "load_step" and d["scenario"]["t_final_s"] == 3.0
    assert d["summaries"] == [s.as_dict()] and d["summaries"][0]["nadir_hz"] == -0.05
