"""The engine benchmark's interface: OUT.json is a list of rows with the documented keys."""

import importlib.util
import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.benchmark

BENCH = Path(__file__).parent.parent / "benchmarks" / "bench_engines.py"


def test_quick_thevenin_rows(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("bench_engines", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "out.json"
    bench.main(["--quick", "--cases", "thevenin_eta_load_step", "--repeats", "1",
                "--json", str(out)])
    rows = json.loads(out.read_text())
    assert isinstance(rows, list) and rows
    for r in rows:
        assert {"case", "engine", "wall_s_median", "rhs_evals", "jac_evals",
                "max_abs_diff"} <= set(r)
        assert r["case"] == "thevenin_eta_load_step"
        assert r["engine"] in ("python-control", "fast")
        assert r["wall_s_median"] > 0 and r["rhs_evals"] > 0
    ref = [r for r in rows if r["reference"]]
    assert len(ref) == 1 and ref[0]["engine"] == "python-control" and ref[0]["max_abs_diff"] == 0
    # the engines agree within the solvers' tolerance (rtol 1e-6; outputs scaled by their peak)
    assert all(r["max_abs_diff"] < 1e-3 for r in rows)
    assert "speed-up" in capsys.readouterr().out
