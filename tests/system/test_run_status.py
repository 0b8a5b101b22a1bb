"""Abnormal runs in the summaries, tables, report.json and the verdict: status, never numbers."""

from __future__ import annotations

import copy
import json
import math
import re

import jsonschema
import pytest

from etadesign.report import (
    STATUS_COLUMNS,
    TABLE_COLUMNS,
    comparison_markdown,
    escape_cell,
    report_verdict,
    schema_path,
)
from etadesign.report.writer import _finite, _rows
from etadesign.scenario import load_step_scenario
from etadesign.studies import (
    WITHHELD_FIELDS,
    ControlSummary,
    compare_controls,
    normalise_to_standard,
    status_note,
    summarise,
)

LAMBDA = complex(0.0697, 4.812)           # the 9-bus SRF-PLL loop's rightmost mode (1/s)


@pytest.fixture(scope="module")
def runs():
    """Standard and eta on the Thevenin plant, 1.5 s (load step at 1 s): both normal."""
    responses, summaries = compare_controls(("standard", "eta"),
                                            scenario=load_step_scenario(t_final=1.5),
                                            t_mu=1.5)
    return responses, summaries


def _flag(resp, **attrs):
    """The same trajectory with a status flag set (the simulator's record)."""
    r = copy.copy(resp)
    for k, v in attrs.items():
        setattr(r, k, v)
    return r


def test_a_normal_run_keeps_its_numbers(runs):
    responses, summaries = runs
    for r, s in zip(responses.values(), summaries, strict=True):
        assert r.normal and s.status == "normal" and s.normal and s.status_note == ""
        assert all(math.isfinite(getattr(s, k)) for k in WITHHELD_FIELDS)
    std, eta = summaries
    assert std.ratios["mu_h"] == 1.0
    assert eta.ratios["mu_meas"] == eta.mu_meas / std.mu_meas


@pytest.mark.parametrize("attrs, status, note", [
    ({"linearly_unstable": True, "rightmost_eigenvalue": LAMBDA}, "linearly unstable",
     "unstable: +0.0697±4.812j 1/s"),
    ({"diverged": True, "t_stop": 1.0213, "stop_reason": "state bound"}, "diverged",
     "diverged at 1.02 s"),
    ({"out_of_bounds": True, "bound_violations": ("|v_h| = 0.41 pu outside [0.5, 1.5] pu",
                                                  "f_h = 56 Hz outside 60 +- 3 Hz")},
     "out of bounds", "out of bounds: |v_h| = 0.41 pu outside [0.5, 1.5] pu (+1 more)"),
])
def test_an_abnormal_run_withholds_its_numbers(runs, attrs, status, note):
    responses, _ = runs
    r = _flag(responses["eta"], **attrs)
    assert r.status == status and not r.normal
    assert status_note(r) == note
    s = summarise("eta", r, t_mu=1.5, t_event=1.0)
    assert (s.status, s.normal, s.status_note) == (status, False, note)
    assert all(math.isnan(getattr(s, k)) for k in WITHHELD_FIELDS)


def test_no_ratio_against_an_abnormal_run(runs):
    responses, summaries = runs
    flagged = _flag(responses["standard"], diverged=True, t_stop=1.2)
    std = summarise("standard", flagged, t_mu=1.5, t_event=1.0)
    eta = copy.deepcopy(summaries[1])
    normalise_to_standard([std, eta])
    assert all(math.isnan(v) for s in (std, eta) for v in s.ratios.values())
    # a normal Standard: the abnormal run has no ratio, the normal one its quotient
    bad = summarise("eta", _flag(responses["eta"], linearly_unstable=True,
                                 rightmost_eigenvalue=LAMBDA), t_mu=1.5, t_event=1.0)
    good = copy.deepcopy(summaries[0])
    normalise_to_standard([good, bad])
    assert good.ratios["mu"] == 1.0 and all(math.isnan(v) for v in bad.ratios.values())


def _table_cells(md: str) -> list[list[str]]:
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    return [[c.strip() for c in ln.strip("|").split(" | ")] for ln in lines[2:]]


def test_report_table_and_json_show_the_status(runs):
    responses, summaries = runs
    bad = summarise("eta", _flag(responses["eta"], linearly_unstable=True,
                                 rightmost_eigenvalue=LAMBDA), t_mu=1.5, t_event=1.0)
    std = copy.deepcopy(summaries[0])
    normalise_to_standard([std, bad])
    rows = _rows([std, bad])
    assert all(set(r) == set(TABLE_COLUMNS) for r in rows)
    std_cells, bad_cells = _table_cells(comparison_markdown(rows, 1.5))
    assert bad_cells[-1] == "unstable: +0.0697±4.812j 1/s" and std_cells[-1] == "normal"
    # no number under the normal columns of the unstable run, numbers in the normal one
    assert bad_cells[1:-1] == ["unstable"] * (len(bad_cells) - 2)
    assert all(re.search(r"\d", c) for c in std_cells[1:-1])
    # report.json: status per row, the withheld numbers null; the schema accepts both rows
    js = _finite(rows)
    assert js[1]["status"] == "linearly unstable" and js[1]["normal"] is False
    assert all(js[1][k] is None for k in ("mu_h", "mu_meas", "nadir_deviation_hz",
                                          "peak_current_pu", "mu_h_ratio"))
    data = {"schema_version": 1, "etadesign_version": "x", "case": "thevenin",
            "scenario": {"name": "s", "events": [], "t_final_s": 1.5},
            "synchronisation_frame": "voltage", "mu_time_s": 1.5,
            "mu_variants": {"exact": "", "measured": ""}, "figures": [], "comparison": js}
    data["verdict"] = _finite(report_verdict(data, analysis=False))
    jsonschema.validate(data, json.loads(schema_path().read_text()))
    v = data["verdict"]
    assert v["runs_read"] == 2 and [b["run"] for b in v["abnormal_runs"]] == ["η-control"]
    text = " ".join(v["lines"])
    assert "not normal: 1 of 2" in text and "unstable: +0.0697±4.812j 1/s" in text
    assert "η-control not compared (unstable: +0.0697±4.812j 1/s)" in text
    # the status columns are the last three of the CSV
    assert TABLE_COLUMNS[-3:] == STATUS_COLUMNS


def _summary(control: str, mu: float, status: str = "normal", note: str = "") -> ControlSummary:
    s = ControlSummary(control=control, mu_h=mu, mu=mu, mu_meas_h=mu, mu_meas=mu,
                       nadir_deviation_hz=-0.1, rocof_signed_hz_s=-0.2, peak_current_pu=1.0,
                       max_eta_deviation=0.1, rms_eta_deviation=0.1, t_mu=5.0, wall_time_s=1.0,
                       status=status, normal=status == "normal", status_note=note)
    if status != "normal":
        for k in WITHHELD_FIELDS:
            setattr(s, k, float("nan"))
    return s


def test_paper_comparison_and_study_table_of_abnormal_runs():
    from etadesign.report import study_table
    from etadesign.studies import StudyResult, paper_comparison

    note = "unstable: +0.0697±4.812j 1/s"
    est = [{"estimator": "filter", "mu_2_ratio_meas": 0.0044, "normal": True,
            "status": "normal", "status_note": ""},
           {"estimator": "pll", "mu_2_ratio_meas": float("nan"), "normal": False,
            "status": "linearly unstable", "status_note": f"eta: {note}, a 0.77 Hz mode"}]
    # eta normal but far below the published ratio: the note says what the PLL run is
    ok = [_summary("standard", 1.0), _summary("regfm_a1", 0.5), _summary("eta", 0.001)]
    normalise_to_standard(ok)
    rows = paper_comparison([StudyResult("load_step", None, {}, ok)], est)
    eta = [r for r in rows if r["control"] == "eta"]
    assert all(r["normal"] and r["status"] == "normal" for r in rows)
    for r in eta:
        assert "pll estimator the 9-bus loop is linearly unstable" in r["note"]
        assert "0.77 Hz" in r["note"] and "withheld" in r["note"]
        assert "0.0066" not in r["note"]
    # eta abnormal: no toolkit number, no ratio, the note says why
    bad = [_summary("standard", 1.0), _summary("eta", 0.1, "linearly unstable", note)]
    normalise_to_standard(bad)
    rows = paper_comparison([StudyResult("load_step", None, {}, bad)])
    for r in rows:
        if r["control"] == "eta":
            assert r["status"] == "linearly unstable" and not r["normal"]
            assert math.isnan(r["toolkit"]) and math.isnan(r["ratio"])
            assert r["note"].startswith("not compared: its run is linearly unstable")
    cells = _table_cells("\n".join(study_table(bad, "load step")))
    assert cells[1][1:-1] == ["unstable"] * 7 and cells[1][-1] == note
    assert cells[0][-1] == "normal" and cells[0][1] == "1"
    # an abnormal Standard: no ratio for anybody, and the footnote says so
    std_bad = [_summary("standard", 1.0, "diverged", "diverged at 1.02 s"),
               _summary("eta", 0.1)]
    normalise_to_standard(std_bad)
    text = "\n".join(study_table(std_bad, "fault"))
    cells = _table_cells(text)
    assert cells[1][1:5] == ["–"] * 4 and "no ratio is computed" in text
    rows = paper_comparison([StudyResult("fault", None, {}, std_bad)])
    assert all(not r["normal"] and "the Standard run is diverged" in r["note"]
               for r in rows if r["control"] == "eta")


def test_limits_table_and_verdict_of_the_9bus_studies():
    from etadesign.report import limits_table

    lim = {"i_max_pu": 1.9, "reserve_paper": 0.14, "reserve_at_v0": 0.16, "mu_meas": 0.1,
           "mu": 0.2, "mu_meas_2": 0.05, "max_current_pu": 1.9, "max_i_eta_pu": 1.0,
           "time_limited_s": 0.3, "status": "normal", "normal": True, "status_note": ""}
    bad = {**lim, "i_max_pu": 2.0, "status": "diverged", "normal": False,
           "status_note": "diverged at 3.5 s",
           **{k: float("nan") for k in ("mu_meas", "mu", "mu_meas_2", "max_current_pu",
                                        "max_i_eta_pu", "time_limited_s")}}
    cells = _table_cells("\n".join(limits_table([lim, bad])))
    assert cells[1][3:-1] == ["diverged"] * 7 and cells[1][-1] == "diverged at 3.5 s"
    assert cells[0][-1] == "normal"
    # the verdict of a 9-bus report names every abnormal run, wherever it is
    std = {"control": "standard", **{f"{k}_ratio": 1.0 for k in ("mu_h", "mu", "mu_meas_h",
                                                                "mu_meas")},
           "status": "normal", "status_note": ""}
    eta = {**std, "control": "eta"}
    summ = [{"control": c, "ratios": {k: 1.0 for k in ("mu_h", "mu", "mu_meas_h", "mu_meas")},
             "status": "normal", "status_note": ""} for c in ("standard", "eta")]
    pll = {"estimator": "pll", "status": "linearly unstable", "normal": False,
           "status_note": "eta: unstable: +0.0697±4.812j 1/s, a 0.77 Hz mode"}
    dly = {"placement": "remote", "tau_s": 0.05, "k_eta": 0.2, "verdict": "unstable",
           "agrees": True, "status": "diverged", "status_note": "diverged at 0.874 s"}
    data = {"mu_time_s": 5.0, "comparison": [std, eta],
            "wscc9": {"load_step": summ, "fault": summ,
                      "eta_estimator_sensitivity": [{**pll, "estimator": "filter",
                                                     "status": "normal", "normal": True,
                                                     "status_note": ""}, pll],
                      "current_limits": {"rows": [lim, bad]}, "delay": {"rows": [dly]}},
            "paper_comparison": []}
    v = report_verdict(data, analysis=False)
    assert v["runs_read"] == 2 + 2 + 2 + 2 + 1
    assert [(b["where"], b["run"]) for b in v["abnormal_runs"]] == [
        ("η estimator sensitivity", "pll estimator"), ("current limits", "i_max = 2 pu"),
        ("delay", "τ = 50 ms (remote), K_η = 0.2")]
    text = " ".join(v["lines"])
    assert "not normal: 3 of 9" in text and "a 0.77 Hz mode" in text
    assert "unstable (run diverged at 0.874 s)" in text


def test_delay_table_shows_the_run_status():
    from etadesign.report import delay_table

    base = {"placement": "aligned", "tau_s": 0.05, "k_eta": 0.2, "map_rightmost_root": [0.13, 3.7],
            "map_stable": False, "k_eta_limit": None, "growth_rate_1_s": -1.3,
            "diverged": False, "t_stop_s": float("nan")}
    oob = {**base, "verdict": "out of bounds", "growth_verdict": "stable", "agrees": True,
           "status": "out of bounds", "normal": False,
           "status_note": "out of bounds: |v_2| = 0.41 pu outside [0.5, 1.5] pu"}
    calm = {**base, "map_rightmost_root": [-0.02, 4.8], "map_stable": True,
            "verdict": "stable", "growth_verdict": "stable", "agrees": True,
            "status": "normal", "normal": True, "status_note": ""}
    cells = _table_cells("\n".join(delay_table([oob, calm])))
    assert cells[0][6] == "out of bounds" and cells[0][-2] == escape_cell(oob["status_note"])
    assert cells[1][6] == "stable" and cells[1][-2] == "normal"
    assert [c[-1] for c in cells] == ["yes", "yes"]
