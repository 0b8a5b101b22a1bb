"""The current-limit study's report section: files, table against the study rows, the bound."""

import re

import pytest

import etadesign.studies as studies
from etadesign.report import limits_section, limits_table


@pytest.fixture(scope="module")
def section(tmp_path_factory):
    """limits_section on 2 s runs at 1.9 and 2.4 pu, with the study's rows kept aside."""
    out = tmp_path_factory.mktemp("limits")
    seen = {}
    original = studies.current_limit_study

    def spy(*args, **kwargs):
        seen["study"] = original(*args, **kwargs)
        return seen["study"]

    mp = pytest.MonkeyPatch()
    mp.setattr(studies, "current_limit_study", spy)
    try:
        data, md, figs = limits_section(out, t_final=2.0, progress=False,
                                        i_max_values=(1.9, 2.4))
    finally:
        mp.undo()
    return out, data, md, figs, seen["study"]


def test_figures_are_written(section):
    out, _, md, figs, _ = section
    assert figs == ["wscc9_limits_v_f.png", "wscc9_limits_i.png"]
    for name in figs:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"![{name}]({name})" in md


def _table_rows(md):
    rows = [ln for ln in md if re.match(r"^\| \d", ln)]
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in rows]


def test_table_numbers_are_the_study_rows(section):
    """Each printed number equals the study's value at the printed precision."""
    _, data, md, _, study = section
    assert data["rows"] == study["rows"]
    table = _table_rows(md)
    assert len(table) == len(study["rows"])
    for cells, r in zip(table, study["rows"], strict=True):
        assert float(cells[0]) == r["i_max_pu"]
        assert float(cells[1].rstrip(" %")) == pytest.approx(100 * r["reserve_paper"], abs=0.05)
        assert float(cells[2].rstrip(" %")) == pytest.approx(100 * r["reserve_at_v0"], abs=0.05)
        assert float(cells[3]) == pytest.approx(r["mu_meas"], rel=1e-3)
        assert float(cells[4]) == pytest.approx(r["mu"], rel=1e-3)
        assert float(cells[5]) == pytest.approx(r["mu_meas_2"], rel=1e-3)
        assert float(cells[6]) == pytest.approx(r["max_current_pu"], abs=5e-5)
        assert float(cells[7]) == pytest.approx(r["max_current_pu"] - r["i_max_pu"],
                                                rel=0.01, abs=1e-14)
        assert float(cells[8]) == pytest.approx(r["max_i_eta_pu"], abs=5e-5)
        assert float(cells[9]) == pytest.approx(r["time_limited_s"], abs=5e-4)
        assert cells[10] == "normal" and r["status"] == "normal" and r["normal"]
    # the headers name the time mu was read at: min(5 s, horizon)
    assert "μ@2s meas." in md[md.index(next(ln for ln in md if ln.startswith("| i_max")))]


def test_reserves_and_the_bound(section):
    """The method's reserves (14 % at 1.9, 32 % at 2.4 pu, to the 0.5 % it quotes); |i| <= i_max
    up to the solver tolerance (1e-6); the 1.9 pu limit is reached, the bound is stated."""
    _, data, md, _, _ = section
    by = {r["i_max_pu"]: r for r in data["rows"]}
    assert 100 * by[1.9]["reserve_paper"] == pytest.approx(14.0, abs=0.5)
    assert 100 * by[2.4]["reserve_paper"] == pytest.approx(32.0, abs=0.5)
    assert data["max_excess_pu"] == max(r["max_current_pu"] - r["i_max_pu"]
                                        for r in data["rows"])
    assert data["max_excess_pu"] < 1e-6
    assert by[1.9]["time_limited_s"] > 0.1
    text = "\n".join(md)
    assert f"{data['max_excess_pu']:+.2e} pu" in text
    if by[2.4]["time_limited_s"] == 0.0:
        assert "never reached for i_max = 2.4 pu" in text


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"'t_final' = 0.5"):
        limits_section(tmp_path, t_final=0.5)
    with pytest.raises(ValueError, match="'i_max_values'"):
        limits_section(tmp_path, i_max_values=(1.9, 0.0))
    with pytest.raises(ValueError, match=r"'K_wu' = -1"):
        limits_section(tmp_path, K_wu=-1.0)


def test_table_of_given_rows():
    row = {"i_max_pu": 2.0, "reserve_paper": 0.185, "reserve_at_v0": 0.2049, "mu_meas": 1.5,
           "mu": 2.0, "mu_meas_2": 0.1, "max_current_pu": 2.0000001, "max_i_eta_pu": 0.7,
           "time_limited_s": 1.25}
    lines = limits_table([row], t_mu=5.0)
    assert lines[2] == ("| 2 | 18.5 % | 20.5 % | 1.5 | 2 | 0.1 | 2.0000 | +1.00e-07 | 0.7000 | "
                        "1.250 | normal |")         # a row without a status counts as normal


@pytest.mark.slow
def test_full_study_30s(tmp_path):
    """The method's six limits over 30 s: the bound holds for each; a lower limit is active
    at least as long (the demand above it is larger); |i_eta| bounded."""
    data, md, figs = limits_section(tmp_path, progress=False)
    rows = sorted(data["rows"], key=lambda r: r["i_max_pu"])
    for r in rows:
        print({k: r[k] for k in ("i_max_pu", "reserve_paper", "mu_meas", "max_current_pu",
                                 "max_i_eta_pu", "time_limited_s")})
        assert r["max_current_pu"] <= r["i_max_pu"] + 1e-6
        assert r["max_i_eta_pu"] < 2.0
    active = [r["time_limited_s"] for r in rows]
    assert all(a >= b - 1e-3 for a, b in zip(active, active[1:], strict=False))
