"""The load-step mu study on a local cluster gives the serial sweep's records (slow: each
worker imports the package and loads the compiled loop)."""

from __future__ import annotations

import pytest

from etadesign.sweep import LoadStepMuTask, grid_points, run_sweep


@pytest.mark.slow
def test_load_step_mu_serial_and_distributed_records_are_identical(tmp_path):
    task = LoadStepMuTask(case="thevenin", t_final=5.0, t_mu=3.0)
    pts = grid_points({"eta.K_eta": [0.25, 1.0], "limiter.i_max": [1.9, 3.0]})
    ser = run_sweep(task, pts, store=tmp_path / "s", scheduler="serial", progress=False)
    dist = run_sweep(task, pts, store=tmp_path / "d", workers=2, progress=False)
    assert ser.n_ok == dist.n_ok == 4
    strip = [{k: v for k, v in r.items() if k != "run"} for r in ser]
    assert strip == [{k: v for k, v in r.items() if k != "run"} for r in dist]
    # the tighter current limit caps the peak current
    peak = ser.values("peak_current_pu")
    assert peak[0] <= 1.9 + 1e-6 and peak[2] <= 1.9 + 1e-6
