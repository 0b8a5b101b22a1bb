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


@pytest.mark.slow
def test_cli_sweep_on_a_local_cluster_and_an_unreachable_scheduler(tmp_path, capsys):
    from etadesign.cli import main

    spec = tmp_path / "s.toml"
    spec.write_text('study = "tests.sweep.sample_tasks:draw_factory"\nseeds = 3\n'
                    "[grid]\na = [1, 2]\n")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "2",
                 "--quiet"]) == 0
    assert "6 point(s), 6 ok, 0 failed, 0 resumed from the store; local (2 worker(s))" \
        in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(spec), "--out", str(tmp_path / "o2"), "--scheduler",
              "tcp://127.0.0.1:9", "--quiet"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1
    assert "argument --scheduler: run_sweep: cannot reach the dask scheduler at " \
           "'tcp://127.0.0.1:9'" in err
