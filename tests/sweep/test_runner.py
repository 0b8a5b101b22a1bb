"""The sweep runner: resume, failures, a worker killed mid-sweep, serial == distributed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from etadesign.sweep import (
    ResultStore,
    SweepResult,
    grid_points,
    local_cluster,
    normalise_points,
    point_id,
    run_sweep,
)
from tests.sweep.sample_tasks import DieOnceTask, DrawTask, ModelTask


def _calls(log_dir: Path) -> list[str]:
    return sorted(p.name.split("-")[0] for p in log_dir.iterdir())


def _without_run(records):
    return [{k: v for k, v in r.items() if k != "run"} for r in records]


@pytest.fixture(scope="module")
def cluster():
    """A two-process local cluster shared by the distributed tests of this module."""
    with local_cluster(2) as c:
        yield c.scheduler_address


def test_grid_points_and_ids():
    pts = grid_points({"a": [1, 2], "b": [0.5, 1.0, 1.5]}, seeds=[0, 1])
    assert len(pts) == 2 * 3 * 2
    assert pts[0] == {"params": {"a": 1, "b": 0.5}, "seed": 0}
    assert pts[1] == {"params": {"a": 1, "b": 0.5}, "seed": 1}        # seeds innermost
    assert pts[-1] == {"params": {"a": 2, "b": 1.5}, "seed": 1}
    norm = normalise_points(pts)
    assert [p["index"] for p in norm] == list(range(12))
    # the id depends on the values, not on the order of the keys nor on 1 vs 1.0
    assert point_id({"a": 1.0, "b": 0.5}, 0) == norm[0]["id"] == point_id({"b": 0.5, "a": 1.0}, 0)
    assert len({p["id"] for p in norm}) == 12
    with pytest.raises(ValueError, match="repeats point 0"):
        normalise_points([{"params": {"a": 1}}, {"params": {"a": 1.0}}])
    with pytest.raises(ValueError, match=r"'a' = inf is outside the accepted range"):
        normalise_points([{"params": {"a": float("inf")}}])
    with pytest.raises(ValueError, match=r"seed = -1 is outside the accepted range \[0, 2\*\*63\)"):
        normalise_points([{"params": {"a": 1}, "seed": -1}])


def test_bad_arguments_refused_before_any_run(tmp_path):
    task = DrawTask(log_dir=str(tmp_path))
    pts = grid_points({"a": [1.0]})
    with pytest.raises(ValueError, match=r"'workers' = 0 is outside the accepted range"):
        run_sweep(task, pts, store=tmp_path / "s", workers=0)
    with pytest.raises(ValueError, match=r"'scheduler' = 'nowhere'; accepted: None"):
        run_sweep(task, pts, store=tmp_path / "s", scheduler="nowhere")
    with pytest.raises(TypeError, match="has no 'cache_key'"):
        run_sweep(lambda p: {}, pts, store=tmp_path / "s", scheduler="serial")
    assert list(tmp_path.iterdir()) == [], "nothing ran"


def test_serial_sweep_records_and_resume(tmp_path):
    log = tmp_path / "log"
    log.mkdir()
    task = DrawTask(log_dir=str(log))
    pts = grid_points({"a": [1.0, 2.0, 3.0]}, seeds=[0, 1])
    first = run_sweep(task, pts[:4], store=tmp_path / "s", scheduler="serial", progress=False)
    assert (first.n_run, first.n_resumed, first.n_ok) == (4, 0, 4)
    rec = first[1]
    assert rec["params"] == {"a": 1.0} and rec["seed"] == 1 and rec["status"] == "ok"
    assert rec["results"]["y"] == 2.0
    assert rec["results"]["draw"] == np.random.default_rng(1).standard_normal()
    assert rec["results"]["vec"] == [0.0, 1.0, 2.0] and rec["results"]["nan"] is None
    assert set(rec["run"]) == {"wall_s", "cpu_s", "started_utc", "worker"}
    on_disk = json.loads((tmp_path / "s" / "points" / f"{rec['id']}.json").read_text())
    assert on_disk == rec
    # the whole grid with the same store: the 4 finished points are skipped
    again = run_sweep(task, pts, store=tmp_path / "s", scheduler="serial", progress=False)
    assert (again.n_run, again.n_resumed, again.n_ok, len(again)) == (2, 4, 6, 6)
    assert _calls(log) == ["1", "1", "2", "2", "3", "3"]            # each point once
    assert _without_run(again.records[:4]) == _without_run(first.records)
    assert SweepResult.from_store(tmp_path / "s").records == again.records
    # a store of another sweep is refused
    with pytest.raises(ValueError, match="holds the sweep of task 'draw'"):
        run_sweep(DrawTask(fail_at=9.0), pts, store=tmp_path / "s", scheduler="serial",
                  progress=False)


def test_a_failing_point_is_recorded_and_the_others_complete(tmp_path, cluster):
    task = DrawTask(fail_at=2.0)
    pts = grid_points({"a": [1.0, 2.0, 3.0, 4.0]})
    res = run_sweep(task, pts, store=tmp_path / "d", scheduler=cluster, progress=False)
    assert [r["status"] for r in res] == ["ok", "error", "ok", "ok"]
    err = res[1]["error"]
    assert err["type"] == "ValueError" and err["message"] == "a = 2 is the failing point"
    assert err["where"].endswith("in __call__") and res[1]["results"] is None
    assert res.values("y").tolist()[::2] == [2.0, 6.0] and np.isnan(res.values("y")[1])
    # a resumed sweep keeps the error unless asked to run it again
    again = run_sweep(task, pts, store=tmp_path / "d", scheduler="serial", progress=False)
    assert (again.n_run, again.n_error) == (0, 1)
    rerun = run_sweep(task, pts, store=tmp_path / "d", scheduler="serial", progress=False,
                      rerun_errors=True)
    assert (rerun.n_run, rerun.n_error) == (1, 1)


def test_serial_and_distributed_give_identical_records(tmp_path, cluster):
    task = DrawTask()
    pts = grid_points({"a": [0.5, 1.5, 2.5]}, seeds=[3, 4])
    ser = run_sweep(task, pts, store=tmp_path / "s", scheduler="serial", progress=False)
    dist = run_sweep(task, pts, store=tmp_path / "d", scheduler=cluster, progress=False)
    assert dist.scheduler == cluster and dist.workers == 2
    assert _without_run(ser.records) == _without_run(dist.records)
    assert len({r["run"]["worker"] for r in dist}) >= 1
    assert ser.rows()[0]["a"] == 0.5 and ser.rows()[0]["draw"] == ser[0]["results"]["draw"]


def test_each_worker_builds_its_model_once(tmp_path, cluster):
    res = run_sweep(ModelTask(), grid_points({"a": [float(a) for a in range(12)]}),
                    store=tmp_path / "m", scheduler=cluster, progress=False)
    by_worker: dict[str, set] = {}
    for r in res:
        by_worker.setdefault(r["run"]["worker"], set()).add(r["results"]["token"])
    assert all(len(tokens) == 1 for tokens in by_worker.values()), by_worker
    # in this process too (serial): one build for every point
    ser = run_sweep(ModelTask(), grid_points({"a": [1.0, 2.0, 3.0]}), store=tmp_path / "s",
                    scheduler="serial", progress=False)
    assert len({r["results"]["token"] for r in ser}) == 1


def test_a_killed_worker_loses_no_finished_point_and_its_point_is_retried(tmp_path):
    marker = tmp_path / "died"
    task = DieOnceTask(marker=str(marker), die_at=4.0)
    pts = grid_points({"a": [float(a) for a in range(8)]})
    store = ResultStore(tmp_path / "k")
    res = run_sweep(task, pts, store=store, workers=2, progress=False)   # a LocalCluster
    assert marker.exists(), "the worker was killed"
    dead_pid = int(marker.read_text())
    assert res.scheduler == "local" and res.n_ok == 8 and res.n_error == 0
    assert [r["results"]["y"] for r in res] == [2.0 * a for a in range(8)]
    assert res[4]["results"]["pid"] != dead_pid          # retried on a live worker
    assert {r["id"] for r in store.records()} == {r["id"] for r in res}
