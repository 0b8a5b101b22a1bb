"""The end-to-end benchmark's interface: its commands, its comparison and its OUT.json rows."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.benchmark

BENCH = Path(__file__).parent.parent / "benchmarks" / "bench_core.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_core", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_commands_put_the_event_inside_the_horizon(tmp_path):
    bench = _bench()
    for tf, t_ev in ((1.0, "0.5"), (5.0, "1"), (30.0, "1")):
        cmd = bench._simulate_cmd(tf, "fast", tmp_path)
        assert cmd[cmd.index("--event") + 1] == f"load:bus=5,scale=1.2,t={t_ev}"
        assert cmd[cmd.index("--tf") + 1] == f"{tf:g}"
        assert cmd[cmd.index("--engine") + 1] == "fast"


def test_diff_scales_each_column_by_its_peak(tmp_path):
    bench = _bench()
    t = np.linspace(0, 1, 5)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    yb = np.column_stack([t, 1 + 0.0 * t, 300 + 0.0 * t])      # the reference
    ya = yb.copy()
    ya[2, 1] += 0.01                   # 0.01 on a column of peak 1: 1e-2
    ya[3, 2] += 0.3                    # 0.3 on a column of peak 300: 1e-3
    for p, y in ((a, ya), (b, yb)):
        np.savetxt(p, y, delimiter=",", header="t,V_1,omega", comments="")
    assert bench._diff(a, b) == pytest.approx(0.01, rel=1e-12)
    np.savetxt(b, yb[:, :2], delimiter=",", header="t,V_1", comments="")
    with pytest.raises(RuntimeError, match="different"):
        bench._diff(a, b)


@pytest.mark.slow
def test_rows_of_a_short_run(tmp_path, capsys):
    out = tmp_path / "out.json"
    _bench().main(["--tfs", "0.5", "--no-compile", "--runs", "0", "--no-report", "--json",
                   str(out)])
    rows = json.loads(out.read_text())
    targets = [r for r in rows if r["case"] == "target"]
    rows = [r for r in rows if r["case"] != "target"]
    assert [(r["engine"], r["cache"]) for r in rows] == [("fast", "cold"), ("fast", "warm"),
                                                         ("python-control", None)]
    assert [t["limit"] for t in targets] == [1.0]       # faster than python-control
    for r in rows:
        assert {"case", "engine", "wall_s_median", "rhs_evals", "jac_evals",
                "max_abs_diff", "cpu_s_median", "t_end"} <= set(r)
        assert r["wall_s_median"] > 0 and r["t_end"] == 0.5
    assert all(r["max_abs_diff"] < 1e-3 for r in rows)
    assert "vs pc" in capsys.readouterr().out


def test_targets_are_judged_on_the_rows(capsys):
    bench = _bench()
    rows = [{"case": bench.CASE, "cache": "warm", "t_end": 30.0, "wall_s_min": 2.9,
             "cpu_s_median": 2.5, "load_avg": 0.5, "speedup_vs_python_control": 4.0},
            {"case": bench.CASE, "cache": "warm", "t_end": 5.0, "wall_s_min": 9.0,
             "cpu_s_median": 2.5, "load_avg": 0.5, "speedup_vs_python_control": 0.9},
            {"case": bench.CASE, "cache": "cold", "t_end": 5.0, "wall_s_min": 9.0,
             "cpu_s_median": 2.5, "load_avg": 0.5, "speedup_vs_python_control": 0.1},
            {"case": bench.PARAMS_CASE, "mode": "sweep_params", "ratio_to_single": 1.6,
             "cpu_ratio_to_single": 1.2, "load_avg": 0.5},
            {"case": bench.REPORT_CASE, "wall_s_median": 170.0, "cpu_s_median": 150.0,
             "load_avg": 1.5}]
    warm, faster, params, report = bench.targets(rows)
    assert (warm["value"], warm["met"]) == (2.9, True)          # the 30 s row only
    assert (faster["value"], faster["met"]) == (0.9, False)     # the warm rows' smallest
    assert (params["value"], params["cpu_ratio"], params["met"]) == (1.6, 1.2, False)
    assert (report["value"], report["cpu_s"], report["met"]) == (170.0, 150.0, True)
    assert "NOT met" in capsys.readouterr().out


def test_the_report_row_runs_the_9_bus_report(tmp_path):
    cmd = _bench()._report_cmd(tmp_path)
    assert cmd[cmd.index("report"):] == ["report", "--case", "wscc9", "--quiet", "--out",
                                         str(tmp_path)]
