"""The report's optional sections (``--include``): refusals before any run, and one section
written end to end (slow)."""

from __future__ import annotations

import json

import pytest

from etadesign.cli import main
from etadesign.report import write_report
from etadesign.report.extra import EXTRA_SECTIONS, check_include


@pytest.mark.parametrize(("include", "case", "err", "match"), [
    (("bogus",), "thevenin", ValueError,
     "accepted: \\['estimators', 'noise', 'tuning', 'modes'\\]"),
    (("noise",), "thevenin", ValueError, "needs case 'wscc9'"),
    (("modes",), "thevenin", ValueError, "section 'modes' needs case 'wscc9'"),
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
    assert check_include(("modes", "estimators"), "wscc9") == ("estimators", "modes")
    assert EXTRA_SECTIONS == ("estimators", "noise", "tuning", "modes")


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


def test_modes_section_renders_the_system_modes_study(tmp_path, monkeypatch):
    """``--include modes`` writes the study's ``to_dict()`` under ``system_modes`` and its
    Markdown section (the study itself is tested in tests/analysis/test_system_modes.py;
    here it is replaced by a recorded stand-in so that the wiring is tested alone)."""
    import etadesign.studies.system_modes as sm
    from etadesign.report.extra import extra_sections
    from etadesign.report.system_modes import system_modes_markdown

    calls = []

    class Recorded:
        def __init__(self, d):
            self.d = d

        def to_dict(self):
            return self.d

    mode = {"frequency_hz": 1.25, "damping_ratio": 0.05, "kind": "local",
            "participation": {"G2": 0.7, "G3": 0.3}}
    record = {"case": "wscc9", "band_hz": [0.1, 3.0], "rule": "the rule",
              "systems": [{"label": "original", "ibr": None, "n_states": 28,
                           "modes": [mode], "dominant_inter_area": None}]}

    def fake(case, **kw):
        calls.append(case)
        return Recorded(record)

    monkeypatch.setattr(sm, "system_modes", fake)
    expected = system_modes_markdown(record)
    data, md, figs = extra_sections(tmp_path, "wscc9", ("modes",))
    assert calls == ["wscc9"]
    assert data == {"system_modes": record}
    assert md == ["## Modes of the whole system", "", *expected, ""]
    assert any("1.2500" in line and "G2 (0.70)" in line for line in md)
    assert figs == []
