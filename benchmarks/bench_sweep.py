"""Benchmark: one sweep serial and on a two-process local dask cluster, in one run.

The sweep: the 9-bus eta-control load step (+16 % of the total load at 1 s) over a K_eta
grid, ``T_FINAL`` = 100 s per point (the horizon of the stochastic runs; a deterministic run
of the same model and length stands in for them), through
:func:`etadesign.sweep.run_sweep`.  The model is compiled (or loaded) once before timing.

Rows (printed as JSON, one per line, and written with ``--json OUT.json``):

* ``serial``: every point in this process (the model already built here);
* ``distributed_steady``: the same points on a LocalCluster of ``--workers`` processes
  (one thread each, :func:`etadesign.sweep.local_cluster`) already started, each
  worker's model built beforehand (one warm-up task pinned to each worker): the sweep's
  own cost;
* ``distributed_cold``: the same points with ``workers=N`` (the runner starts and closes its
  own cluster; the workers import the package, build the loop and load it from the disk
  cache): the cost a user sees end to end;
* ``startup``: the cluster start and the workers' model build of the steady row.

``ratio`` is serial wall time over the row's (target >= 1.8 on 2 free cores for the steady
row).  On a machine shared with other work the wall times say little about two cores, so
the steady row also gives ``ratio_cpu``: the serial sweep's CPU time over the wall time two
free cores would need for the distributed one (the larger of the busiest worker's CPU time
and the CPU time of the workers and this process -- scheduler and client -- spread over
the workers).  The records of the serial and distributed runs are compared (``identical``: the
results of every point equal).  The model cache goes to a fresh temporary directory unless
``--warm``.

Usage::

    python benchmarks/bench_sweep.py [--points 16] [--workers 2] [--tf 100] [--warm]
                                     [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

T_FINAL = 100.0


class _BothControls:
    """The noise study's two controls as one task: ``params["control"]`` 0 or 1 picks one."""

    def __init__(self, *tasks) -> None:
        self.tasks = tasks

    @property
    def name(self) -> str:
        return "noise wscc9 " + " + ".join(t.control for t in self.tasks)

    @property
    def cache_key(self) -> str:
        return "|".join(t.cache_key for t in self.tasks)

    def prepare(self) -> None:
        for t in self.tasks:
            t.prepare()

    def __call__(self, point: dict) -> dict:
        params = dict(point["params"])
        task = self.tasks[int(params.pop("control"))]
        out = task({"params": params, "seed": point["seed"]})
        return {k: v for k, v in out.items() if k != "integration"}   # its wall time varies


def _warm(task) -> int:
    """Build this worker's model and run it once (kernels loaded)."""
    task.prepare()
    if isinstance(task, _BothControls):
        for k in range(len(task.tasks)):
            task({"params": {"control": float(k), "noise_speed": 0.0}, "seed": None})
    else:
        task({"params": {}, "seed": None})
    return os.getpid()


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tf", type=float, default=T_FINAL)
    ap.add_argument("--warm", action="store_true", help="use the existing model cache")
    ap.add_argument("--json", default=None)
    ap.add_argument("--study", choices=["load_step", "noise"], default="load_step",
                    help="load_step: the K_eta grid above; noise: the CF-estimation study's "
                         "stochastic runs, 3 noise speeds x --seeds seeds x 2 controls "
                         "(Standard and eta with their PLLs), --tf s each")
    ap.add_argument("--seeds", type=int, default=4)
    args = ap.parse_args(argv)
    if not args.warm:
        os.environ["ETADESIGN_CACHE_DIR"] = tempfile.mkdtemp(prefix="etadesign-bench-")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    import numpy as np
    from distributed import Client

    from etadesign.sweep import LoadStepMuTask, grid_points, local_cluster, run_sweep

    if args.study == "noise":
        from etadesign.studies.noise import NoiseTask

        task = _BothControls(NoiseTask("standard_pll", t_final=args.tf),
                             NoiseTask("eta_pll", t_final=args.tf))
        pts = grid_points({"control": [0.0, 1.0], "noise_speed": [0.5, 2.0, 20.0]},
                          seeds=range(args.seeds))
    else:
        task = LoadStepMuTask(case="wscc9", control="eta", t_final=args.tf)
        pts = grid_points({"eta.K_eta": [float(k) for k in np.linspace(0.3, 1.0, args.points)]})
    base = Path(tempfile.mkdtemp(prefix="etadesign-bench-sweep-"))
    t = time.perf_counter()
    _warm(task)                                   # compile (or load) once, here
    t_prepare = time.perf_counter() - t
    rows = []

    t, c = time.perf_counter(), time.process_time()
    ser = run_sweep(task, pts, store=base / "serial", scheduler="serial", progress=False)
    t_ser, c_ser = time.perf_counter() - t, time.process_time() - c
    rows.append({"mode": "serial", "points": len(pts), "workers": 1, "wall_s": t_ser,
                 "cpu_s": c_ser, "per_point_s": t_ser / len(pts), "ratio": 1.0,
                 "ok": ser.n_ok, "prepare_s": t_prepare})

    t = time.perf_counter()
    with local_cluster(args.workers) as cluster, Client(cluster) as client:
        # each worker builds its model in its task thread (worker_model keys on the thread)
        client.gather([client.submit(_warm, task, workers=[w], allow_other_workers=False,
                                     pure=False)
                       for w in client.scheduler_info()["workers"]])
        t_start = time.perf_counter() - t
        cpu0, c0 = client.run(time.process_time), time.process_time()
        t = time.perf_counter()
        dist = run_sweep(task, pts, store=base / "steady", scheduler=cluster.scheduler_address,
                         progress=False)
        t_dist = time.perf_counter() - t
        c_client = time.process_time() - c0
        cpu1 = client.run(time.process_time)
    worker_cpu = [cpu1[w] - cpu0[w] for w in cpu1]
    # what 2 free cores would give: the busiest worker's CPU, or all the CPU spread evenly
    free_core_wall = max(max(worker_cpu), (sum(worker_cpu) + c_client) / args.workers)
    rows.append({"mode": "startup", "workers": args.workers, "wall_s": t_start})
    strip = [{k: v for k, v in r.items() if k != "run"} for r in ser]
    rows.append({"mode": "distributed_steady", "points": len(pts), "workers": args.workers,
                 "wall_s": t_dist, "per_point_s": t_dist / len(pts), "ratio": t_ser / t_dist,
                 "worker_cpu_s": worker_cpu, "client_cpu_s": c_client,
                 "ratio_cpu": c_ser / free_core_wall, "ok": dist.n_ok,
                 "identical": strip == [{k: v for k, v in r.items() if k != "run"}
                                        for r in dist],
                 "workers_used": len({r["run"]["worker"] for r in dist})})

    t = time.perf_counter()
    cold = run_sweep(task, pts, store=base / "cold", workers=args.workers, progress=False)
    t_cold = time.perf_counter() - t
    rows.append({"mode": "distributed_cold", "points": len(pts), "workers": args.workers,
                 "wall_s": t_cold, "per_point_s": t_cold / len(pts), "ratio": t_ser / t_cold,
                 "ok": cold.n_ok, "identical": strip == [{k: v for k, v in r.items()
                                                           if k != "run"} for r in cold]})
    for r in rows:
        case = "wscc9_noise_study" if args.study == "noise" else "wscc9_eta_load_step"
        print(json.dumps({"case": case, "t_final_s": args.tf, **r}))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return rows


if __name__ == "__main__":
    main()
