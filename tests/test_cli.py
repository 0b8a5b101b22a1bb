"""The etadesign command."""

import json

import pytest

from etadesign.cli import main
from etadesign.report import TABLE_COLUMNS


def test_report_writes_figure_and_table(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", "--out", str(out), "--tf", "2.0", "--t-mu", "2.0", "--quiet"]) == 0
    for name in ("comparison.png", "comparison.csv", "comparison.md", "report.md",
                 "report.json"):
        assert (out / name).stat().st_size > 0
    data = json.loads((out / "report.json").read_text())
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


def test_unknown_case_rejected():
    with pytest.raises(SystemExit):
        main(["report", "--case", "ieee14"])
