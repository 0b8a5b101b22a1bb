"""benchmarks/bench_andes.py's file helpers and comparison, on small made-up data."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_andes.py"
pytestmark = pytest.mark.benchmark

RAW = """0,   100.00, 33, 0, 1, 60.00     / header
title one
title two
1,'B1', 230.0,3,1,1,1,1.03,0.0,1.1,0.9,1.1,0.9
2,'B2', 230.0,2,1,1,1,1.01,-5.0,1.1,0.9,1.1,0.9
0 / END OF BUS DATA, BEGIN LOAD DATA
2,'1',1,1,1,50.0,10.0,0,0,0,0,1,1,0
0 / END OF LOAD DATA, BEGIN FIXED SHUNT DATA
0 / END OF FIXED SHUNT DATA, BEGIN GENERATOR DATA
1,'1', 20.0, 5.0, 99.0, -99.0,1.03,0, 900.0, 0.0, 0.25, 0,0,1,1,100,999,-999,1,1
2,'2', 30.0, 5.0, 99.0, -99.0,1.01,0, 500.0, 0.0, 0.30, 0,0,1,1,100,999,-999,1,1
2,'3', 30.0, 5.0, 99.0, -99.0,1.01,0, 500.0, 0.0, 0.35, 0,0,1,0,100,999,-999,1,1
0 / END OF GENERATOR DATA, BEGIN BRANCH DATA
"""

DYR = """  1 'GENROU' 1  8.0 0.03 0.4 0.05
     6.5 0.0 1.8 1.7 0.3
     0.55 0.25 0.06 0.0 0.0 /
  1 'EXDC2 ' 1 0.02 20.0 0.02 1.0
     1.0 1.0 1.0 /
  1 'TGOV1' 1 0.05 0.49 33.0 0.4 2.1 7.0 0.0 /
"""


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_andes", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_source_reactances_of_the_in_service_units(bench, tmp_path):
    path = tmp_path / "two.raw"
    path.write_text(RAW)
    # unit (2, '3') is out of service (STAT = 0)
    assert bench.raw_source_reactances(path) == {(1, "1"): 0.25, (2, "2"): 0.30}


def test_reduce_dyr_keeps_whole_records_of_the_named_models(bench):
    out = bench.reduce_dyr(DYR, keep=("GENROU", "TGOV1"))
    assert "EXDC2" not in out and out.count("/") == 2
    assert out.splitlines()[:3] == DYR.splitlines()[:3]
    assert out.splitlines()[-1] == DYR.splitlines()[-1]


def test_compare_finds_the_largest_difference_and_skips_event_times(bench):
    t = np.r_[np.linspace(0, 1, 101), 1.0, np.linspace(1.01, 2, 100)]
    v = np.r_[np.ones(101), 0.5 * np.ones(101)]           # a jump at t = 1 (two samples)
    base = {"t": t.tolist(), "omega": {"G1": np.ones_like(t).tolist()},
            "v": {"1": v.tolist()},
            "pflow": {"bus": [1], "vm": [1.0], "va_deg": [0.0], "stored_vm": [1.0],
                      "stored_va_deg": [0.0]}}
    other = {**base, "omega": {"G1": (1 + 1e-4 * np.sin(t)).tolist()}}
    c = bench.compare(base, other, t_clear=1.0, dt=0.01)
    grid = np.arange(0.005, 2.0, 0.01)
    # the max of 1e-4 sin on the grid, within the linear interpolation's h^2/8 = 1.25e-5
    assert c["omega"]["max_abs_pu"] == pytest.approx(1e-4 * np.sin(grid).max(), rel=1.3e-5)
    assert abs(c["omega"]["t_s"] - np.pi / 2) < 0.01
    assert c["v"]["max_abs_pu"] == 0.0                    # the jump itself is never sampled
    assert c["pflow"]["toolkit_vs_andes_vm_pu"] == 0.0
