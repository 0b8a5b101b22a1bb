"""The estimator comparison's Markdown tables parse with the right cells; the figure draws."""

import math

import matplotlib
import pytest

from etadesign.report.estimators import (
    ESTIMATOR_FIGURE,
    estimator_figure,
    estimator_markdown,
    estimator_section,
)
from etadesign.studies.estimators import EtaLoopFigures, LoopRow, compare_estimators
from tests.system.md_tables import md_tables


@pytest.fixture(scope="module")
def small():
    return compare_estimators(("kalman",), t_noise=0.2, t_noise_skip=0.01,
                              t_settle=0.5, substeps=1)


def _loop_row(stable):
    m = {"closed_loop_stable": stable, "gain_margin": 1.8 if stable else None,
         "phase_crossover_frequency": 1476.2,
         "phase_margin_deg": 0.7 if stable else None, "gain_crossover_frequency": 5.87,
         "delay_margin": 4.8e-4 if stable else None, "stability_margin": 0.012}
    return LoopRow(plant="thevenin", estimator="kalman", estimator_params={}, nstates=23,
                   residual=3e-11, rightmost_root=complex(-0.01 if stable else 0.2, 5.87),
                   rightmost_damping=0.0018, rightmost_frequency_hz=0.93,
                   rightmost_dominant=(("plant_omega", 0.39), ("a|b", 0.1)),
                   estimator_poles=(), closed_loop_stable=stable, margins=m,
                   label="kalman | defaults")


def test_tables_parse_with_every_cell(small):
    loops = EtaLoopFigures((_loop_row(True), _loop_row(False)))
    text = estimator_markdown(small, loops, figure="estimators.png")
    tabs = md_tables(text)
    assert tabs == [(10, [10]), (11, [11, 11])]
    assert "unstable" in text and "a\\|b" in text and "![" in text
    assert "1.8 @ 1476" in text
    # a stable loop without phase crossover: an infinite gain margin, not a missing one
    inf = _loop_row(True)
    inf = LoopRow(**{**inf.__dict__, "margins": {**inf.margins, "gain_margin": None}})
    text = estimator_markdown(small, EtaLoopFigures((inf,)))
    assert "∞ (no phase crossover)" in text
    assert small.to_dict()["rows"][0]["kind"] == "kalman"
    assert "traces" in small.to_dict(traces=True)


def test_figure_keeps_the_backend_and_draws_each_estimator(small):
    backend = matplotlib.get_backend()
    fig = estimator_figure(small)
    ax1, ax2 = fig.axes
    assert len(ax1.lines) == len(ax2.lines) == len(small.rows)
    assert matplotlib.get_backend() == backend


def test_section_writes_its_figure_and_table(tmp_path):
    data, lines, figs = estimator_section(tmp_path / "out", kinds=("kalman",), loops=False,
                                          thresholds=False, t_noise=0.1, t_settle=0.3,
                                          substeps=1)
    assert figs == [ESTIMATOR_FIGURE] and (tmp_path / "out" / ESTIMATOR_FIGURE).is_file()
    assert md_tables("\n".join(lines)) == [(10, [10])]
    assert data["loops"] is None and data["thresholds"] == []
    assert data["comparison"]["rows"][0]["lag_omega_analytic_s"] == pytest.approx(
        math.sqrt(2) / 1000.0, rel=1e-12)


@pytest.mark.slow
def test_section_with_the_loops_and_threshold(tmp_path):
    data, lines, _ = estimator_section(tmp_path, plants=("thevenin",), t_noise=1.0)
    text = "\n".join(lines)
    assert md_tables(text) == [(10, [10] * 4), (11, [11] * 4)]
    assert "Smallest Kalman ω_n keeping the thevenin eta loop stable" in text
    th = data["thresholds"][0]
    assert th["bracket_rad_s"][0] < th["threshold_rad_s"] < 1000.0
