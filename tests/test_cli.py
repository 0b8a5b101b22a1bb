"""The etadesign command."""

import json

import jsonschema
import pytest

from etadesign.cli import main
from etadesign.report import STATUS_COLUMNS, TABLE_COLUMNS, schema_path


def test_report_writes_figures_tables_and_valid_json(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", "--out", str(out), "--tf", "2.0", "--t-mu", "2.0", "--quiet",
                 "--taus", "0,10"]) == 0
    for name in ("comparison.png", "delay_gain.png", "comparison.csv", "comparison.md",
                 "report.md", "report.html", "report.json"):
        assert (out / name).stat().st_size > 0
    data = json.loads((out / "report.json").read_text())
    jsonschema.validate(data, json.loads(schema_path().read_text()))
    assert "data:image/png;base64," in (out / "report.html").read_text()
    # the delayed loops' characteristic loci too, one figure per delayed margins row
    delayed = [r for r in data["margins"] if r["tau_s"] > 0]
    assert delayed and all((out / r["loop_figure"]).stat().st_size > 0 for r in delayed)
    assert all(r["loop_figure"] in data["figures"] for r in delayed)
    assert all(r["loop_figure"] in (out / "report.md").read_text() for r in delayed)
    dg = data["delay_gain_map"]["remote"]
    assert dg["tau_s"] == [0.0, 0.01] and dg["k_eta_limit"][1] > 0
    assert data["electromechanical_modes"]
    rows = {r["control"]: r for r in data["comparison"]}
    assert set(rows) == {"standard", "regfm_a1", "eta"}
    assert all(set(r) == set(TABLE_COLUMNS) for r in rows.values())
    assert rows["standard"]["mu_h_ratio"] == pytest.approx(1.0)
    assert rows["eta"]["mu_h"] < rows["standard"]["mu_h"]
    header = (out / "comparison.csv").read_text().splitlines()[0].split(",")
    assert header == list(TABLE_COLUMNS)
    assert "η-control" in capsys.readouterr().out


def test_powerflow_json(capsys):
    assert main(["powerflow", "--case", "wscc9", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    vm = {b["bus"]: b["vm_pu"] for b in res["buses"]}
    assert vm[2] == pytest.approx(1.025, abs=1e-9)
    assert res["converged"]


def test_schema_rejects_a_broken_report(tmp_path):
    """The schema can fail: a report with a negative mu or a missing key is refused."""
    schema = json.loads(schema_path().read_text())
    good = {"schema_version": 1, "etadesign_version": "x", "case": "thevenin",
            "scenario": {"name": "s", "events": [], "t_final_s": 1.0},
            "synchronisation_frame": "voltage", "mu_time_s": 1.0,
            "mu_variants": {"exact": "", "measured": ""}, "figures": [],
            "comparison": [{k: 0.0 for k in TABLE_COLUMNS
                            if k not in ("control", *STATUS_COLUMNS)}
                           | {"control": "eta", "status": "normal", "normal": True,
                              "status_note": ""}]}
    jsonschema.validate(good, schema)
    for key, value in (("status", "fine"), ("normal", "yes")):   # the status is checked
        wrong = json.loads(json.dumps(good))
        wrong["comparison"][0][key] = value
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(wrong, schema)
    withheld = json.loads(json.dumps(good))                     # withheld numbers are null
    withheld["comparison"][0] |= {"mu_h": None, "status": "diverged", "normal": False,
                                  "status_note": "diverged at 1.02 s"}
    jsonschema.validate(withheld, schema)
    bad = json.loads(json.dumps(good))
    bad["comparison"][0]["mu_h"] = -1.0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)
    del good["figures"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(good, schema)


def test_unknown_case_rejected():
    with pytest.raises(SystemExit):
        main(["report", "--case", "ieee14"])


@pytest.mark.slow
def test_wscc9_report(tmp_path):
    """The 9-bus report (minutes: deselected by default, run with -m slow)."""
    out = tmp_path / "rep9"
    assert main(["report", "--case", "wscc9", "--out", str(out), "--tf", "6", "--quiet"]) == 0
    data = json.loads((out / "report.json").read_text())
    jsonschema.validate(data, json.loads(schema_path().read_text()))
    assert len(data["paper_comparison"]) == 24
    assert all(r["note"] or 0.5 <= r["ratio"] <= 2 for r in data["paper_comparison"])
