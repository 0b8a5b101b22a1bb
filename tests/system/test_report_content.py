"""What the report shows: tables that render, the verdict from the run's numbers, the metrics'
definitions, the 9-bus notes (fault frames, REGFM_A1 current limit)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from etadesign.metrics import frequency_nadir, mu_split, rocof, signed_rocof
from etadesign.report import (
    default_k_eta,
    escape_cell,
    html_page,
    markdown_table,
    report_verdict,
    write_report,
)
from etadesign.scenario import load_step_scenario
from etadesign.studies import METER_SETTLE_S, compare_controls
from tests.system.md_tables import md_tables


def _html_tables(page: str) -> list[tuple[int, list[int]]]:
    out = []
    for tab in re.findall(r"<table>(.*?)</table>", page, flags=re.S):
        rows = re.findall(r"<tr>(.*?)</tr>", tab, flags=re.S)
        head = rows[0].count("<th>")
        out.append((head, [r.count("<td>") for r in rows[1:]]))
    return out


def _pipe_tables_in_source(text: str) -> int:
    """Number of pipe tables: a header line followed by a delimiter line."""
    lines = text.splitlines()
    return sum(1 for a, b in zip(lines, lines[1:], strict=False)
               if a.startswith("|") and re.fullmatch(r"\|(---\|)+", b))


def test_markdown_table_escapes_pipes_and_renders_every_cell(tmp_path):
    head = ["control", "peak |i| (pu)", "max |i| − i_max"]
    rows = [["A|B", "1.0", "|x|"], ["C", "2.0", "3"]]
    text = "\n".join(markdown_table(head, rows))
    assert md_tables(text) == [(3, [3, 3])]
    html = html_page(text, tmp_path)
    assert _html_tables(html) == [(3, [3, 3])]
    assert "<th>peak |i| (pu)</th>" in html and "<td>A|B</td>" in html
    assert escape_cell("a|b") == "a\\|b"
    with pytest.raises(ValueError, match="3 cells"):
        markdown_table(["a", "b"], [["1", "2", "3"]])


def test_report_tables_of_every_section_render(tmp_path):
    """The comparison, limits, delay and verdict Markdown of fabricated rows: every table
    parses (GFM) into as many cells per row as its header, and the HTML holds the same."""
    from etadesign.report import (
        TABLE_COLUMNS,
        comparison_markdown,
        delay_table,
        limits_table,
        verdict_markdown,
    )

    row = {k: 0.5 for k in TABLE_COLUMNS} | {"control": "eta", "nadir_deviation_hz": -0.1}
    lim = {"i_max_pu": 1.9, "reserve_paper": 0.14, "reserve_at_v0": 0.16, "mu_meas": 0.1,
           "mu": 0.2, "mu_meas_2": 0.05, "max_current_pu": 1.9, "max_i_eta_pu": 1.0,
           "time_limited_s": 0.3}
    dly = {"placement": "remote", "tau_s": 0.05, "k_eta": 0.2, "map_rightmost_root": [1, 2],
           "map_stable": False, "k_eta_limit": None, "verdict": "unstable",
           "growth_rate_1_s": 3.0, "diverged": True, "t_stop_s": 1.5, "agrees": True}
    text = "\n\n".join(["\n".join(comparison_markdown([row, row | {"control": "standard"}], 5.0)
                                   .splitlines()),
                        "\n".join(limits_table([lim, lim])), "\n".join(delay_table([dly])),
                        "\n".join(verdict_markdown(report_verdict(_fake_data([None, 1.5, 0.4]),
                                                                 analysis=True)))])
    tables = md_tables(text)
    assert len(tables) == _pipe_tables_in_source(text) == 3
    assert [h for h, _ in tables] == [12, 11, 11]     # each with its run status column
    for head, rows in tables:
        assert rows and all(n == head for n in rows)
    assert _html_tables(html_page(text, tmp_path)) == tables
    assert "<li><strong>" in html_page(text, tmp_path)


def test_metric_signs_and_the_mu_split():
    t = np.linspace(0.0, 10.0, 10001)
    f = 1.0 - 0.01 * np.clip(t - 1.0, 0.0, 2.0) / 60.0     # -0.01 Hz/s for 2 s (pu of 60 Hz)
    assert frequency_nadir(t, f) == pytest.approx(-0.02, rel=1e-9)
    assert signed_rocof(t, f) == pytest.approx(-0.01, rel=1e-6)
    assert rocof(t, f) == pytest.approx(0.01, rel=1e-6)
    # a cumulative index with a jump of 0.5 at t = 1 (repeated time), slope 1 afterwards
    tt = np.array([0.0, 1.0, 1.0, 1.1, 5.0])
    mu = np.array([0.0, 0.2, 0.7, 0.8, 4.7])
    sp = mu_split(tt, mu, 1.0, 0.1, 5.0)
    assert sp == pytest.approx({"before": 0.2, "jump": 0.5, "fast": 0.1, "rest": 3.9})
    assert sum(sp.values()) == pytest.approx(4.7)
    with pytest.raises(ValueError, match="t_event"):
        mu_split(tt, mu, 1.0, 0.1, 6.0)


@pytest.fixture(scope="module")
def thevenin_6s():           # three 6 s runs of the Thevenin plant: the tests using it are slow
    return compare_controls(scenario=load_step_scenario(t_final=6.0), t_mu=5.0)


@pytest.mark.slow
def test_max_eta_deviation_is_the_tracking_not_the_jump(thevenin_6s):
    """Counted from the event, the meter's peak was the response to the algebraic jump,
    the same for Standard and eta (the current is a state); from METER_SETTLE_S on it
    measures the control: eta holds the CF over 100x closer than Standard."""
    resp, summ = thevenin_6s
    s = {x.control: x for x in summ}
    peaks = {}
    for c in ("standard", "eta"):
        y = dict(zip(resp[c].output_labels, resp[c].outputs, strict=True))
        sel = resp[c].time >= 1.0
        peaks[c] = np.max(np.hypot(y["rho_meas_h"][sel], y["omega_meas_h"][sel]
                                   - resp[c].omega_o))
    assert peaks["eta"] == pytest.approx(peaks["standard"], rel=1e-9)      # the jump
    assert s["eta"].max_eta_deviation < 0.01 * s["standard"].max_eta_deviation
    assert METER_SETTLE_S == pytest.approx(0.1)
    # sign convention: the load step lowers the frequency
    assert s["standard"].nadir_deviation_hz < 0 and s["standard"].rocof_signed_hz_s < 0
    assert s["standard"].as_dict()["nadir_hz"] == s["standard"].nadir_deviation_hz
    assert s["standard"].rocof_hz_s == abs(s["standard"].rocof_signed_hz_s)


@pytest.mark.slow
def test_eta_exact_mu_gap_is_the_jump_and_the_fast_return(thevenin_6s):
    from etadesign.report import mu_variant_gap

    resp, _ = thevenin_6s
    gap = mu_variant_gap(resp["eta"], 5.0, 1.0)
    ex, me = gap["exact"], gap["measured"]
    assert me["jump"] == pytest.approx(0.0, abs=1e-12)          # a meter sees no jump
    # the chord of the jump is |Δ ln v| >= |Δ ln|v|| (the voltage magnitude's share)
    assert ex["jump"] >= abs(np.log(gap["v_h_after_pu"] / gap["v_h_before_pu"])) - 1e-12
    # the fast return undoes the jump: |v_h| back within 0.1 % of its drop
    drop = gap["v_h_before_pu"] - gap["v_h_after_pu"]
    assert abs(gap["v_h_fast_pu"] - gap["v_h_before_pu"]) < 1e-3 * drop
    assert ex["fast"] >= ex["jump"] * 0.9          # going back costs at least the way out
    assert ex["jump"] + ex["fast"] > 0.9 * sum(ex.values())
    y = dict(zip(resp["eta"].output_labels, resp["eta"].outputs, strict=True))
    assert sum(ex.values()) == pytest.approx(np.interp(5.0, resp["eta"].time, y["mu_h"]),
                                             rel=1e-9)


def _fake_data(k_lim, modes_real=-0.0125):
    em = {"eigenvalue_real": modes_real, "eigenvalue_imag": 5.87, "frequency_hz": 0.934,
          "damping_ratio": -modes_real / np.hypot(modes_real, 5.87), "dominant": []}
    row = {"control": "eta", "mu_h_ratio": 0.01, "mu_ratio": 0.02, "mu_meas_h_ratio": 0.001,
           "mu_meas_ratio": 0.005}
    return {"mu_time_s": 5.0, "comparison": [row, {**row, "control": "regfm_a1"}],
            "modes": [em, {**em, "eigenvalue_real": -900.0, "eigenvalue_imag": 10.0}],
            "electromechanical_modes": [em],
            "margins": [{"k_eta": 1.0, "tau_s": 0.0, "delay_margin_s": 0.00117,
                         "delay_margin_crossover_rad_s": 1160.0,
                         "delay_margin_at_crossover_s": 0.00252,
                         "gain_crossover_rad_s": 5.87}],
            "delay_gain_map": {"remote": {"tau_s": [0.0, 0.005, 0.01], "k_eta_limit": k_lim,
                                          "k_max_searched": 5.0,
                                          "points": [{"tau_s": 0.05, "k_eta": 0.2,
                                                      "rightmost_root": [0.2, 4.0],
                                                      "stable": False}]}}}


def test_verdict_follows_the_numbers():
    assert default_k_eta() == 1.0
    v = report_verdict(_fake_data([None, 1.5, 0.4]), analysis=True)
    assert v["eta_loop_stable"] is True
    d = v["delay_limit_at_default_gain"]["remote"]
    assert (d["tau_stable_s"], d["tau_unstable_s"]) == (0.005, 0.01)
    text = " ".join(v["lines"])
    assert "between τ = 5 ms (stable) and 10 ms" in text and "0.934 Hz" in text
    assert "delay margin of 1.17 ms" in text and v["electromechanical_mode"]["sets_loop_crossover"]
    # the critical margin named with its own crossover, not the phase margin's
    assert "1.17 ms (critical, at the crossover ω = 1.16e+03 rad/s)" in text
    assert "At the phase-margin crossover ω_c = 5.87 rad/s it is 2.52 ms." in text
    # a different run, a different verdict
    v2 = report_verdict(_fake_data([None, 0.3, 0.2], modes_real=0.01), analysis=True)
    assert v2["eta_loop_stable"] is False and "UNSTABLE" in " ".join(v2["lines"])
    assert "delay margin" not in " ".join(v2["lines"])       # no margin for an unstable loop
    assert v2["delay_limit_at_default_gain"]["remote"]["tau_unstable_s"] == 0.005
    off = report_verdict(_fake_data([None]), analysis=False)
    assert off["eta_loop_stable"] is None and "Not assessed" in off["lines"][-1]


@pytest.mark.slow
def test_report_tables_render_and_verdict_is_in_json(tmp_path):
    """--no-analysis report: every table of report.md parses with a GFM parser into as
    many cells per row as its header, and report.html holds the same cells."""
    import jsonschema

    from etadesign.report import schema_path

    data = write_report(tmp_path, t_final=6.0, analysis=False, progress=False)
    text = (tmp_path / "report.md").read_text()
    tables = md_tables(text)
    assert len(tables) == _pipe_tables_in_source(text) >= 1
    for head, rows in tables:
        assert rows and all(n == head for n in rows)
    assert _html_tables((tmp_path / "report.html").read_text()) == tables
    assert text.index("## Verdict") < text.index("## Time-domain")
    jsonschema.validate(data, json.loads(schema_path().read_text()))
    v = data["verdict"]
    eta = next(r for r in data["comparison"] if r["control"] == "eta")
    assert v["load_step_ratios"]["eta"]["mu_meas_h_ratio"] == eta["mu_meas_h_ratio"]
    assert v["lines"][0].startswith("**Every run is normal** (3 runs")
    assert v["runs_read"] == 3 and v["abnormal_runs"] == []
    assert all(r["status"] == "normal" and r["normal"] for r in data["comparison"])
    assert f"{eta['mu_meas_h_ratio']:.3g}" in v["lines"][1]
    assert v["eta_loop_stable"] is None and v["not_assessed"]
    gap = data["mu_variant_gap"]["eta"]
    assert f"{gap['exact']['jump']:.3g}" in text
