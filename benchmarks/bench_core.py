"""Benchmark: one ``etadesign simulate`` in a fresh process, end to end, cold and warm cache.

The command of the 9-bus eta-control study::

    etadesign simulate --case wscc9 --control eta --event load:bus=5,scale=1.2,t=T_EV
                       --tf TF --out DIR [--engine python-control]

at the horizons ``--tfs`` (default 1, 5, 30 s; the load step at 1 s, at 0.5 s for a 1 s
horizon, since an event must come before the end), each in a new process, timed from the
start of the process to its exit (imports, building the plant and the closed loop,
compiling or loading the model, the run, writing ``result.csv``):

* ``fast``, ``cache="cold"``: an empty cache directory (``ETADESIGN_CACHE_DIR`` set to a
  new temporary directory, ``NUMBA_CACHE_DIR`` unset, so numba's kernels start cold too):
  the sympy compilation and the numba compilation are both paid;
* ``fast``, ``cache="warm"``: the same directory after that run: both are loaded;
* ``python-control``: the reference engine (no compilation).

Each row also gives the smallest wall time of the repeats, the process's CPU time (user +
system, from ``getrusage`` of the children; on a shared machine the wall time includes
waiting for a core, the CPU time does not), the run's own ``wall_time_s`` from
``run.json`` (the ``simulate`` call; the compiled model is compiled or loaded before it,
when the loop is built for the compiled engine), the load average when it ran, and
``max_abs_diff``: the largest difference of
any ``result.csv`` column from the python-control run of the same horizon, scaled by
max(1, the column's peak).

A second table splits the compilation of the 9-bus eta loop in a fresh process
(``compile_system``'s statistics): everything cold; the model's tapes cold but numba's
kernels warm (so the row shows the sympy work alone); everything warm.

A third runs ``benchmarks/bench_params.py`` in a fresh process on the warm cache: one run
of the 9-bus eta load step beside 20 runs through ``params=`` (one compiled model) and 20
rebuilt loops (``case`` ``wscc9_eta_params``).  A fourth runs the 9-bus design report end to
end, ``etadesign report --case wscc9 --quiet --out DIR`` in a fresh process with an empty
cache (``case`` ``wscc9_report_cli``: the delay-gain map, the linear study and every 9-bus
study included; ``--no-report`` skips it, about 2.5 min on an idle 2-core machine).  The
last rows (``case`` ``target``) state each target, the measured value and whether it is met:

* the warm ``etadesign simulate`` of the 30 s horizon under 3 s, start to exit (wall, the
  smallest of the repeats; its CPU time and the machine's load are in the row);
* the warm ``etadesign simulate`` faster than ``--engine python-control`` at every horizon
  measured (the smallest ratio of their median walls);
* a ``params=`` run within 1.5x of a single run;
* the 9-bus report under 3 min, start to exit (wall; CPU time and load in the row).

On a shared machine the wall times include waiting for a core: compare the CPU times, and
read a wall-time target as met only at a load average below the number of cores.

Every row is printed as one JSON line as it is measured (after the tables).

Usage::

    python benchmarks/bench_core.py [--repeats N] [--tfs 1,5,30] [--runs 20] [--no-compile]
                                    [--no-report] [--json OUT.json]

``OUT.json`` is a list of rows ``{case, engine, cache, t_end, wall_s_median, wall_s_all,
cpu_s_median, simulate_wall_s, max_abs_diff, load_avg, ...}`` (compile rows: ``cache`` the
state of the directory, ``lookup`` what ``compile_system`` found, and its phase times) like
``benchmarks/bench_engines.py``'s (``case`` is ``wscc9_eta_load_step_cli`` or
``wscc9_eta_compile``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

CASE = "wscc9_eta_load_step_cli"
COMPILE_CASE = "wscc9_eta_compile"
PARAMS_CASE = "wscc9_eta_params"
REPORT_CASE = "wscc9_report_cli"
TFS = (1.0, 5.0, 30.0)
#: Targets: the warm 30 s run, start to exit (s); a params= run over a single run; the
#: 9-bus report, start to exit (s).
TARGET_WARM_S = 3.0
TARGET_PARAMS_RATIO = 1.5
TARGET_REPORT_S = 180.0
BENCH_PARAMS = Path(__file__).with_name("bench_params.py")

_COMPILE_SCRIPT = """
import json, time
t0 = time.perf_counter()
from etadesign.fast import compile_system
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import wscc9_plant
cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))
t1 = time.perf_counter()
fs = compile_system(cl.sys)
t2 = time.perf_counter()
s = fs.stats
print(json.dumps({"build_s": t1 - t0, "compile_s": t2 - t1, "cache": s.cache,
                  "t_substitute": s.t_substitute, "t_cse": s.t_cse,
                  "t_jacobian": s.t_jacobian, "t_codegen": s.t_codegen,
                  "t_backend": s.t_backend, "t_key": s.t_key, "t_load": s.t_load}))
"""


def _command() -> list[str]:
    script = Path(sys.executable).with_name("etadesign")
    return [str(script)] if script.exists() else [sys.executable, "-m", "etadesign.cli"]


def _env(cache_dir: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("NUMBA_CACHE_DIR", None)
    env.pop("ETADESIGN_CACHE", None)
    if cache_dir is not None:
        env["ETADESIGN_CACHE_DIR"] = str(cache_dir)
    return env


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall and CPU time (user + system) of one child process, and its stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise RuntimeError(f"benchmark: {' '.join(cmd)} failed ({res.returncode}):\n"
                           f"{res.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, res.stdout


def _simulate_cmd(tf: float, engine: str, out: Path) -> list[str]:
    t_ev = 1.0 if tf > 1.0 else 0.5 * tf
    return _command() + ["simulate", "--case", "wscc9", "--control", "eta", "--event",
                         f"load:bus=5,scale=1.2,t={t_ev:g}", "--tf", f"{tf:g}", "--engine",
                         engine, "--out", str(out)]


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path) as fh:
        names = fh.readline().strip().split(",")
    return names, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def _diff(a: Path, b: Path) -> float:
    """Largest column difference of two result.csv files, each scaled by max(1, its peak)."""
    na, A = _read_csv(a)
    nb, B = _read_csv(b)
    if na != nb or A.shape != B.shape or not np.allclose(A[:, 0], B[:, 0], atol=1e-9):
        raise RuntimeError("benchmark: the runs wrote different grids or columns")
    scale = np.maximum(1.0, np.max(np.abs(B), axis=0))
    return float(np.max(np.abs(A - B) / scale))


def _row(engine: str, cache: str | None, tf: float, walls: list[float], cpus: list[float],
         sim_walls: list[float]) -> dict[str, Any]:
    return {"case": CASE, "engine": engine, "cache": cache, "t_end": tf,
            "method": "odeint" if engine == "fast" else "BDF",
            "wall_s_median": statistics.median(walls), "wall_s_min": min(walls),
            "wall_s_all": walls, "cpu_s_median": statistics.median(cpus), "cpu_s_all": cpus,
            "simulate_wall_s": statistics.median(sim_walls), "rhs_evals": None,
            "jac_evals": None, "max_abs_diff": None, "load_avg": os.getloadavg()[0]}


def bench_cli(tfs: list[float], repeats: int, work: Path) -> list[dict[str, Any]]:
    """The end-to-end rows: cold, warm and python-control per horizon."""
    rows: list[dict[str, Any]] = []
    for tf in tfs:
        outs: dict[str, Path] = {}
        # cold: a new, empty cache directory for each repeat
        walls, cpus, sims = [], [], []
        for k in range(repeats):
            cdir = work / f"cache_{tf:g}_{k}"
            out = work / f"fast_cold_{tf:g}"
            w, c, _ = _timed(_simulate_cmd(tf, "fast", out), _env(cdir))
            walls.append(w)
            cpus.append(c)
            sims.append(json.loads((out / "run.json").read_text())["wall_time_s"])
        rows.append(_row("fast", "cold", tf, walls, cpus, sims))
        outs["cold"] = out / "result.csv"
        # warm: the last cold run's directory
        walls, cpus, sims = [], [], []
        for _ in range(repeats):
            out = work / f"fast_warm_{tf:g}"
            w, c, _ = _timed(_simulate_cmd(tf, "fast", out), _env(cdir))
            walls.append(w)
            cpus.append(c)
            sims.append(json.loads((out / "run.json").read_text())["wall_time_s"])
        rows.append(_row("fast", "warm", tf, walls, cpus, sims))
        outs["warm"] = out / "result.csv"
        walls, cpus, sims = [], [], []
        for _ in range(repeats):
            out = work / f"pc_{tf:g}"
            w, c, _ = _timed(_simulate_cmd(tf, "python-control", out), _env(work / "unused"))
            walls.append(w)
            cpus.append(c)
            sims.append(json.loads((out / "run.json").read_text())["wall_time_s"])
        pc = _row("python-control", None, tf, walls, cpus, sims)
        pc["max_abs_diff"] = 0.0
        rows[-2]["max_abs_diff"] = _diff(outs["cold"], out / "result.csv")
        rows[-1]["max_abs_diff"] = _diff(outs["warm"], out / "result.csv")
        for r in rows[-2:]:
            r["speedup_vs_python_control"] = pc["wall_s_median"] / r["wall_s_median"]
        rows.append(pc)
        _print(rows[-3:])
    return rows


def bench_compile(work: Path) -> list[dict[str, Any]]:
    """compile_system in a fresh process: cold, tapes cold with numba warm, warm."""
    cdir = work / "cache_compile"
    rows = []
    for state in ("cold", "numba-warm", "warm"):
        if state == "numba-warm":
            shutil.rmtree(cdir / "fused")
        w, c, out = _timed([sys.executable, "-c", _COMPILE_SCRIPT], _env(cdir))
        st = json.loads(out.strip().splitlines()[-1])
        rows.append({"case": COMPILE_CASE, "engine": "fast", "cache": state,
                     "wall_s_median": st["compile_s"], "wall_s_all": [st["compile_s"]],
                     "process_wall_s": w, "process_cpu_s": c, "rhs_evals": None,
                     "jac_evals": None, "max_abs_diff": None, "load_avg": os.getloadavg()[0],
                     "lookup": st["cache"],
                     **{k: v for k, v in st.items() if k not in ("compile_s", "cache")}})
    print(f"\n{'compile_system (9-bus eta loop)':<34}{'lookup':<8}{'total s':>9}{'sympy s':>9}"
          f"{'numba s':>9}{'key s':>8}{'load s':>8}")
    for r in rows:
        sympy_s = r["t_substitute"] + r["t_cse"] + r["t_jacobian"] + r["t_codegen"]
        print(f"{r['cache']:<34}{r['lookup']:<8}{r['wall_s_median']:>9.2f}{sympy_s:>9.2f}"
              f"{r['t_backend']:>9.2f}{r['t_key']:>8.3f}{r['t_load']:>8.3f}")
    return rows


def bench_params(work: Path, cache_dir: Path, runs: int) -> list[dict[str, Any]]:
    """``bench_params.py`` in a fresh process on the warm cache ``cache_dir``."""
    out = work / "params.json"
    cmd = [sys.executable, str(BENCH_PARAMS), "--runs", str(runs), "--warm", "--json", str(out)]
    w, c, text = _timed(cmd, _env(cache_dir))
    print("\n" + text.rstrip())
    rows = json.loads(out.read_text())
    for r in rows:
        r.update(case=PARAMS_CASE, engine="fast", cache="warm", process_wall_s=w,
                 process_cpu_s=c, load_avg=os.getloadavg()[0])
    return rows


def _report_cmd(out: Path) -> list[str]:
    return _command() + ["report", "--case", "wscc9", "--quiet", "--out", str(out)]


def bench_report(work: Path) -> list[dict[str, Any]]:
    """``etadesign report --case wscc9`` in a fresh process with an empty cache."""
    out = work / "report"
    load = os.getloadavg()[0]
    w, c, _ = _timed(_report_cmd(out), _env(work / "cache_report"))
    data = json.loads((out / "report.json").read_text())
    row = {"case": REPORT_CASE, "engine": "fast", "cache": "cold", "wall_s_median": w,
           "wall_s_all": [w], "cpu_s_median": c, "rhs_evals": None, "jac_evals": None,
           "max_abs_diff": None, "load_avg_start": load, "load_avg": os.getloadavg()[0],
           "delay_gain_map": bool(data.get("delay_gain_map")), "sections": sorted(data)}
    print(f"\netadesign report --case wscc9 (empty cache): {w:.1f} s wall, {c:.1f} s CPU, "
          f"load average {load:.1f} -> {row['load_avg']:.1f}")
    return [row]


def targets(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The target rows: each target, its measured value and whether it is met."""
    out = []
    warm = [r for r in rows if r.get("case") == CASE and r.get("cache") == "warm"
            and r.get("t_end") == 30.0]
    if warm:
        r = warm[0]
        out.append({"case": "target", "target": f"warm etadesign simulate --tf 30 < "
                    f"{TARGET_WARM_S:g} s start to exit", "value": r["wall_s_min"],
                    "cpu_s": r["cpu_s_median"], "limit": TARGET_WARM_S,
                    "met": r["wall_s_min"] < TARGET_WARM_S, "load_avg": r["load_avg"]})
    ratios = [r["speedup_vs_python_control"] for r in rows if r.get("case") == CASE
              and r.get("cache") == "warm" and "speedup_vs_python_control" in r]
    if ratios:
        out.append({"case": "target", "target": "warm etadesign simulate faster than "
                    "--engine python-control at every horizon (smallest wall ratio)",
                    "value": min(ratios), "limit": 1.0, "met": min(ratios) > 1.0,
                    "load_avg": os.getloadavg()[0]})
    sweep = [r for r in rows if r.get("case") == PARAMS_CASE and r.get("mode") == "sweep_params"]
    if sweep:
        r = sweep[0]
        out.append({"case": "target", "target": f"a params= run within "
                    f"{TARGET_PARAMS_RATIO:g}x of a single run", "value": r["ratio_to_single"],
                    "cpu_ratio": r.get("cpu_ratio_to_single"), "limit": TARGET_PARAMS_RATIO,
                    "met": r["ratio_to_single"] <= TARGET_PARAMS_RATIO,
                    "load_avg": r["load_avg"]})
    report = [r for r in rows if r.get("case") == REPORT_CASE]
    if report:
        r = report[0]
        out.append({"case": "target", "target": f"etadesign report --case wscc9 < "
                    f"{TARGET_REPORT_S:g} s start to exit (empty cache)",
                    "value": r["wall_s_median"], "cpu_s": r["cpu_s_median"],
                    "limit": TARGET_REPORT_S, "met": r["wall_s_median"] < TARGET_REPORT_S,
                    "load_avg": r["load_avg"]})
    for r in out:
        cpu = f", CPU {r['cpu_s']:.3g} s" if r.get("cpu_s") is not None else ""
        print(f"target: {r['target']}: {r['value']:.3g} ({'met' if r['met'] else 'NOT met'}"
              f"{cpu}, load average {r['load_avg']:.1f})")
    return out


def _print(rows: list[dict[str, Any]]) -> None:
    hdr = (f"{'engine':<16}{'cache':<7}{'t_end':>6}{'wall s':>9}{'cpu s':>8}{'run s':>8}"
           f"{'vs pc':>7}{'diff vs pc':>12}{'load':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        sp = r.get("speedup_vs_python_control")
        diff = r["max_abs_diff"]
        print(f"{r['engine']:<16}{r['cache'] or '-':<7}{r['t_end']:>6g}"
              f"{r['wall_s_median']:>9.2f}{r['cpu_s_median']:>8.2f}{r['simulate_wall_s']:>8.2f}"
              f"{'' if sp is None else f'{sp:.2f}':>7}"
              f"{'' if diff is None else f'{diff:.1e}':>12}{r['load_avg']:>6.1f}")


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the benchmark, print the tables and write the JSON list of rows."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="runs per configuration")
    ap.add_argument("--tfs", default=",".join(f"{t:g}" for t in TFS),
                    help="horizons in s, comma-separated")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile table")
    ap.add_argument("--runs", type=int, default=20, help="params= runs (0: skip that table)")
    ap.add_argument("--no-report", action="store_true",
                    help="skip the 9-bus report row (etadesign report --case wscc9)")
    args = ap.parse_args(argv)
    try:
        tfs = [float(t) for t in args.tfs.split(",") if t]
    except ValueError:
        ap.error(f"--tfs {args.tfs!r}: expected positive numbers separated by commas")
    if not tfs or any(not t > 0 for t in tfs) or args.repeats < 1 or args.runs < 0:
        ap.error("--tfs must be positive horizons, --repeats at least 1, --runs at least 0")
    print(f"python {sys.version.split()[0]}, {platform.machine()}, {os.cpu_count()} cores, "
          f"load average {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench_core_") as tmp:
        work = Path(tmp)
        rows = bench_cli(tfs, args.repeats, work)
        if args.runs > 0:
            warm_dir = sorted(work.glob("cache_*"))[-1]       # a cold run filled it
            rows += bench_params(work, warm_dir, args.runs)
        if not args.no_compile:
            rows += bench_compile(work)
        if not args.no_report:
            rows += bench_report(work)
        rows += targets(rows)
    print()
    for r in rows:
        print(json.dumps(r, default=float))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, default=float))
        print(f"wrote {args.json}")
    return rows


if __name__ == "__main__":
    main()
