"""The report's optional sections (``--include``): refusals before any run, and one section
written end to end (slow)."""

from __future__ import annotations

import json

import pytest

from etadesign.cli import main
from etadesign.report import write_report
from etadesign.report.extra import EXTRA_SECTIONS, check_include


@pytest.mark.parametrize(("include", "case", "err", "match"), [
    (("bogus",), "thevenin", ValueError, "accepted: \\['estimators', 'noise', 'tuning'\\]"),
    (("noise",), "thevenin", ValueError, "needs case 'wscc9'"),
    (("tuning", "tuning"), "wscc9", ValueError, "twice"),
    ("noise", "wscc9", TypeError, "is a string"),
])
def test_bad_sections_are_refused_before_any_run(tmp_path, include, case, err, match):
    out = tmp_path / "r"
    with pytest.raises(err, match=match):
        write_report(out, case=case, include=include)
    assert not out.exists()


def test_sections_are_written_in_their_order():
    assert check_include(("tuning", "estimators"), "wscc9") == ("estimators", "tuning")
    assert EXTRA_SECTIONS == ("estimators", "noise", "tuning")


def test_cli_include_mistakes_are_one_line_exit_2(tmp_path, capsys):
    for spec in ("bogus", "noise", ","):
        with pytest.raises(SystemExit) as exc:
            main(["report", "--include", spec, "--out", str(tmp_path / "r")])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--include" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_estimator_section_in_the_thevenin_report(tmp_path):
    data = write_report(tmp_path, case="thevenin", t_final=3.0, t_mu=2.0, analysis=False,
                        progress=False, include=("estimators",))
    saved = json.loads((tmp_path / "report.json").read_text())
    assert "estimators" in saved and "estimators" in data
    text = (tmp_path / "report.md").read_text()
    for fig in data["figures"]:
        assert (tmp_path / fig).is_file()
    assert any(f.startswith("estimators") for f in data["figures"])
    assert "Kalman" in text
