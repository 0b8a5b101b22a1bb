"""Benchmark: power flow, plant build, compile and a 10 s run against the number of buses.

Cases (all-machine systems, no IBR; ``--cases`` picks some):

* ``wscc9`` -- ``wscc9_plant(original=True)`` (two-axis machines, IEEE-T1, TGOV1, AGC);
* ``ieee39`` -- ``imported_plant`` of the shipped case39.m + ieee39.dyr (GENROU, no controls);
* ``npcc140`` -- ``imported_plant`` of the PST file datanp48.m (27 two-axis, 21 classical
  machines, 12 DC1 exciters as IEEE-T1);
* ``activsg2000`` -- ``network_plant`` of case_ACTIVSg2000.m with the classical-machine rule
  (``etadesign.cases.classical_machine_data``: H = 4 s, x'_d = 0.3 pu on each unit's base).

Each case runs in its own process, stage by stage: ``load`` (read the files), ``powerflow``
(Newton to 1e-10 pu, the median of 3), ``plant`` (the plant constructor, which solves the
power flow again and traces the network), ``closed_loop`` (``build_closed_loop(plant,
IBRConfig(control="none"))``), ``compile`` (``cl.fused()``, the compiled model; the model
cache is a fresh temporary directory, so this is the cold compile) and ``simulate`` (10 s
with a 5 % load increase at the first load bus at 1 s, fast engine).  Each stage's wall time
is printed as it ends; a case whose stage exceeds ``--stage-timeout`` seconds is stopped, and
its row says which stage it was in.  ``--profile STAGE`` runs that stage under cProfile and
puts its 15 costliest functions (cumulative time) in the row.

The plant's network trace (``etadesign.plants.network_trace``) is in sparse nodal form: the
unknowns z are the voltages of every bus (``nz`` = 2 x buses), the residual is Kirchhoff's law
at every bus over the fixed pattern of Y (``y_nnz`` complex products, linear in buses +
branches); the compiled engine compiles dh/dz as its nonzeros and factorises it sparse
(``etadesign.fast``).  A case above ``--max-nz`` unknowns skips the stages after the plant,
and its rows say why.

Rows (``--json OUT.json``: a list): ``case, buses, branches, machines, states, nz, y_nnz,
stage, wall_s, cpu_s`` (or ``skipped``) per stage, then ``fit`` rows per stage (``of``
wall and CPU time) with the exponent b of t ~ a n^b (least squares on log-log over the cases
that finished it).  On a shared machine the CPU times are the steadier measure.

Usage::

    python benchmarks/bench_cases.py [--cases wscc9,ieee39,npcc140,activsg2000]
        [--stage-timeout 1800] [--profile plant] [--max-nz 10000] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import selectors
import subprocess
import sys
import tempfile
import time

CASES = ("wscc9", "ieee39", "npcc140", "activsg2000")
STAGES = ("load", "powerflow", "plant", "closed_loop", "compile", "simulate")


def _emit(row: dict) -> None:
    print("ROW " + json.dumps(row), flush=True)


def _top(prof: cProfile.Profile, n: int = 15) -> list[str]:
    buf = io.StringIO()
    st = pstats.Stats(prof, stream=buf)
    st.sort_stats("cumulative").print_stats(n)
    return [ln.rstrip() for ln in buf.getvalue().splitlines()
            if ln.strip() and ("(" in ln and ")" in ln) and "{" not in ln[:5]][-n:]


def run_one(name: str, profile: str | None, max_nz: int) -> None:
    """Run the stages of one case in this process, one ROW line per stage."""
    from etadesign.cases.builtin import classical_machine_data, load_case
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.network import solve_power_flow
    from etadesign.plants import imported_plant, network_plant, wscc9_plant
    from etadesign.scenario import LoadChange, Scenario
    from etadesign.simulate import simulate

    info: dict = {"case": name}
    objs: dict = {}

    def stage(label: str, fn):
        prof = cProfile.Profile() if profile == label else None
        t0, c0 = time.perf_counter(), time.process_time()
        if prof:
            prof.enable()
        out = fn()
        if prof:
            prof.disable()
        row = {**info, "stage": label, "wall_s": time.perf_counter() - t0,
               "cpu_s": time.process_time() - c0}
        if prof:
            row["profile"] = _top(prof)
        _emit(row)
        return out

    lc = stage("load", lambda: load_case(name, original=name == "wscc9"))
    case = lc.case
    info.update(buses=len(case.buses), branches=len(case.branches),
                machines=len(case.generators))

    def pf3():
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            solve_power_flow(case, tol=1e-10)
            ts.append(time.perf_counter() - t0)
        return sorted(ts)[1]

    t_pf = pf3()
    _emit({**info, "stage": "powerflow", "wall_s": t_pf})

    def build():
        if name == "wscc9":
            return wscc9_plant(original=True)
        if name == "activsg2000":
            data = classical_machine_data(lc.case_file)
            return network_plant(case, data, machine="classical", exciters=False,
                                 governors=False, agc=False,
                                 ibr_bus=case.generators[0].bus,
                                 ibr_adjacent_bus=next(
                                     b.to_bus if b.from_bus == case.generators[0].bus
                                     else b.from_bus for b in case.branches
                                     if case.generators[0].bus in (b.from_bus, b.to_bus)))
        return imported_plant(lc.case_file, lc.dynamic)

    plant = stage("plant", build)
    nz = plant.operating_point.v.size * (4 if plant.source == "voltage" else 2)
    info.update(states=len(plant.x0), nz=nz, y_nnz=plant._y_pattern().nnz)
    if nz > max_nz:
        for label in STAGES[3:]:
            _emit({**info, "stage": label, "wall_s": None,
                   "skipped": f"{nz} algebraic unknowns; --max-nz {max_nz}"})
        return
    objs["cl"] = stage("closed_loop", lambda: build_closed_loop(plant, IBRConfig(
        control="none")))
    stage("compile", lambda: objs["cl"].fused())
    bus = next(ld.bus for ld in case.loads if ld.p > 0)
    sc = Scenario(events=(LoadChange(t=1.0, bus=bus, scale=1.05),), t_final=10.0,
                  name="bench")
    stage("simulate", lambda: simulate(objs["cl"], sc, engine="fast"))


def _fit(rows: list[dict], what: str = "wall_s") -> list[dict]:
    out = []
    for st in STAGES:
        pts = [(r["buses"], r[what]) for r in rows if r.get("stage") == st
               and r.get(what) and "buses" in r]
        if len(pts) < 2:
            continue
        xs = [math.log(n) for n, _ in pts]
        ys = [math.log(t) for _, t in pts]
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        sxx = sum((x - mx) ** 2 for x in xs)
        b = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sxx
        out.append({"case": "fit", "of": what, "stage": st, "exponent": b,
                    "points": len(pts), "buses": [n for n, _ in pts]})
    return out


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--stage-timeout", type=float, default=1800.0)
    ap.add_argument("--profile", default=None, choices=STAGES)
    ap.add_argument("--max-nz", type=int, default=10_000,
                    help="skip closed loop, compile and run of a case with more algebraic "
                         "unknowns than this")
    ap.add_argument("--json", default=None)
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        run_one(args.one, args.profile, args.max_nz)
        return []
    names = [c for c in args.cases.split(",") if c]
    bad = [c for c in names if c not in CASES]
    if bad:
        ap.error(f"argument --cases: {bad} not in {list(CASES)}")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1",
           "ETADESIGN_CACHE_DIR": tempfile.mkdtemp(prefix="etadesign-bench-cases-")}
    rows: list[dict] = []
    for name in names:
        cmd = [sys.executable, __file__, "--one", name]
        if args.profile:
            cmd += ["--profile", args.profile]
        cmd += ["--max-nz", str(args.max_nz)]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env)
        done: list[str] = []
        last = time.perf_counter()
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        timed_out = False
        while True:
            ready = sel.select(timeout=5.0)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    break
                if line.startswith("ROW "):
                    row = json.loads(line[4:])
                    rows.append(row)
                    done.append(row["stage"])
                    last = time.perf_counter()
                    if row["wall_s"] is None:
                        print(f"{name:12s} {row['stage']:12s} skipped: {row['skipped']}",
                              flush=True)
                    else:
                        print(f"{name:12s} {row['stage']:12s} {row['wall_s']:10.3f} s "
                              f"(CPU {row.get('cpu_s', math.nan):.3f} s)", flush=True)
                    for ln in row.get("profile", []):
                        print("    " + ln)
            elif time.perf_counter() - last > args.stage_timeout:
                timed_out = True
                proc.kill()
                break
        proc.wait()
        if timed_out or proc.returncode:
            nxt = next((s for s in STAGES if s not in done), None)
            err = proc.stderr.read().strip().splitlines()[-1:] if not timed_out else []
            row = {"case": name, "stage": nxt, "wall_s": None,
                   "stopped": f"after {args.stage_timeout:g} s" if timed_out
                   else f"exit {proc.returncode}: {' '.join(err)}"}
            rows.append(row)
            print(f"{name:12s} {nxt:12s} stopped ({row['stopped']})", flush=True)
    rows += _fit(rows) + _fit(rows, "cpu_s")
    for r in rows:
        if r["case"] == "fit":
            print(f"fit {r['stage']:12s} {r['of'][:-2]:4s} ~ n^{r['exponent']:.2f} over "
                  f"{r['buses']}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return rows


if __name__ == "__main__":
    main()
