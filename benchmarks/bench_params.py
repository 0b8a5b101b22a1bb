"""Benchmark: a K_eta sweep of the 9-bus eta load step through ``params=``, one compile.

Side by side in one process:

* ``single``: one run of the 9-bus eta-control load step (+20 % at bus 5, 1 s) at the
  default K_eta = 1 on the compiled engine, after its model is compiled (the integration
  time of one run: ``SimulationResult.wall_time`` minus nothing, the compile is paid before);
* ``sweep_params``: ``N`` runs at K_eta spread over [0.2, 1.0] through
  ``simulate(cl, scenario, engine="fast", params={"eta.K_eta": k})`` on that same closed
  loop: no compile (the count of compiles is read from the closed loop's compiled model and
  printed), each run's wall time;
* ``sweep_rebuild``: the same gains by building a closed loop per gain (what a sweep cost
  before run-time parameters: a build, a cache lookup or compile, the run), counted per run.

Every loop is built for the compiled engine (``build_closed_loop(..., engine="fast")``: its
equilibrium solved on the compiled model, loaded from the cache), so no python-control
function of a block or of the network plant is generated.

The target is a sweep run within 1.5x of a single run's integration time. Rows are printed
and written with ``--json OUT.json`` as a list ``{case, mode, runs, wall_s_total,
wall_s_per_run, ratio_to_single, cpu_s_total, cpu_s_per_run, cpu_ratio_to_single}`` like
the other benchmarks' (the CPU time of this process, ``time.process_time``: on a shared
machine the wall ratio includes waiting for a core, the CPU ratio does not). The model cache goes
to a fresh temporary directory unless ``--warm`` is given (then ``$ETADESIGN_CACHE_DIR`` or
the user cache is used).

Usage::

    python benchmarks/bench_params.py [--runs 20] [--tf 30] [--warm] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--tf", type=float, default=30.0)
    ap.add_argument("--warm", action="store_true", help="use the existing model cache")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if not args.warm:
        os.environ["ETADESIGN_CACHE_DIR"] = tempfile.mkdtemp(prefix="etadesign-bench-")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import wscc9_plant
    from etadesign.scenario import LoadChange, Scenario
    from etadesign.simulate import simulate

    scenario = Scenario(events=(LoadChange(t=1.0, bus=5, scale=1.2),), t_final=args.tf,
                        name="bench")
    gains = np.linspace(0.2, 1.0, args.runs)

    t0 = time.perf_counter()
    cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"), engine="fast")
    fused = cl.fused()
    t_compile = time.perf_counter() - t0
    simulate(cl, scenario, engine="fast")                 # warm the kernels' first call
    t, c = time.perf_counter(), time.process_time()
    single = simulate(cl, scenario, engine="fast")
    t_single, c_single = time.perf_counter() - t, time.process_time() - c
    rows = [{"case": "wscc9_eta_load_step", "mode": "single", "runs": 1,
             "wall_s_total": t_single, "wall_s_per_run": t_single, "ratio_to_single": 1.0,
             "cpu_s_total": c_single, "cpu_s_per_run": c_single, "cpu_ratio_to_single": 1.0,
             "compile_s": t_compile, "status": single.status}]

    t, c = time.perf_counter(), time.process_time()
    results = [simulate(cl, scenario, engine="fast", params={"eta.K_eta": float(k)})
               for k in gains]
    t_sweep, c_sweep = time.perf_counter() - t, time.process_time() - c
    same_model = cl.fused() is fused
    rows.append({"case": "wscc9_eta_load_step", "mode": "sweep_params", "runs": args.runs,
                 "wall_s_total": t_sweep, "wall_s_per_run": t_sweep / args.runs,
                 "ratio_to_single": t_sweep / args.runs / t_single,
                 "cpu_s_total": c_sweep, "cpu_s_per_run": c_sweep / args.runs,
                 "cpu_ratio_to_single": c_sweep / args.runs / c_single,
                 "one_compiled_model": same_model,
                 "statuses": sorted({r.status for r in results})})

    t, c = time.perf_counter(), time.process_time()
    for k in gains:
        loop = build_closed_loop(wscc9_plant(),
                                 IBRConfig(control="eta", eta={"K_eta": float(k)}),
                                 engine="fast")
        simulate(loop, scenario, engine="fast")
    t_rebuild, c_rebuild = time.perf_counter() - t, time.process_time() - c
    rows.append({"case": "wscc9_eta_load_step", "mode": "sweep_rebuild", "runs": args.runs,
                 "wall_s_total": t_rebuild, "wall_s_per_run": t_rebuild / args.runs,
                 "ratio_to_single": t_rebuild / args.runs / t_single,
                 "cpu_s_total": c_rebuild, "cpu_s_per_run": c_rebuild / args.runs,
                 "cpu_ratio_to_single": c_rebuild / args.runs / c_single})

    print(f"{'mode':<15}{'runs':>6}{'total (s)':>12}{'per run (s)':>13}{'/ single':>10}"
          f"{'cpu/run (s)':>13}{'cpu / single':>14}")
    for r in rows:
        print(f"{r['mode']:<15}{r['runs']:>6}{r['wall_s_total']:>12.3f}"
              f"{r['wall_s_per_run']:>13.3f}{r['ratio_to_single']:>10.2f}"
              f"{r['cpu_s_per_run']:>13.3f}{r['cpu_ratio_to_single']:>14.2f}")
    print(f"compile of the loop: {t_compile:.2f} s; the sweep reused one compiled model: "
          f"{same_model}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return rows


if __name__ == "__main__":
    main()
