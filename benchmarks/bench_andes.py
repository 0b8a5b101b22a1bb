"""The toolkit beside ANDES on the same PSS/E files: trajectories and wall time in one run.

::

    python benchmarks/bench_andes.py --andes-python /work/andes-venv/bin/python \
        [--case npcc|kundur|kundur-gencls|activsg2000|FILE.raw] [--dyr FILE.dyr] \
        [--event SPEC ...] [--tf S] [--json OUT.json] [--traj DIR]

Each side runs in its own process:

* **the toolkit** (this interpreter, the project's environment): ``--worker toolkit`` builds
  the all-machine plant of the RAW/DYR pair (:func:`etadesign.plants.imported_plant`; GENCLS
  units take x'_d from the RAW generator record's source reactance ZX, as ANDES does), the
  closed loop for the compiled engine (``build_closed_loop(..., engine="fast")``: the model
  compiled, or loaded from the cache, and its equilibrium solved on it) and runs
  the events on it (LSODA, rtol 1e-6, atol 1e-8).  It runs twice on one fresh model cache: *cold*
  (everything compiled) and *warm* (the compiled model and the numba kernels loaded);
  reported: plant, closed loop with compile (or load), run and process wall times and the
  peak resident memory (``ru_maxrss``).
* **ANDES** (``--andes-python``, a separate environment with ``andes==2.0.0``, GPL-3.0, never
  imported by the toolkit): ``benchmarks/andes_driver.py`` with ANDES's defaults for the wall
  time (trapezoidal rule, fixed step 1/30 s, Newton tolerance 1e-4) and, for the trajectories,
  a step of 1/120 s and tolerance 1e-6.  Its process wall time (start to exit) is the figure
  compared.

Rows are printed as JSON (one per line) and written to ``--json``; ``ratio`` is the toolkit's
warm process wall over ANDES's, beside the target (NPCC: 0.1; a 2000-bus case: 0.25).
``--case activsg2000`` (the toolkit's built-in 2000-bus case; no ANDES dynamic file of it
exists, so only the toolkit side runs) waits for the sparse network trace: today its model
takes hours to compile.

Cases, all ANDES's own files (``andes/cases/``): ``npcc`` (``npcc.raw``, ``npcc_full.dyr``:
GENROU, GENCLS, IEEEX1, TGOV1), ``kundur`` (``kundur.raw`` with ``kundur_full.dyr`` reduced to
GENROU + TGOV1: the EXDC2 exciters, which the toolkit does not have, dropped on both sides) and
``kundur-gencls`` (the GENCLS records of ``kundur_gencls.dyr`` with the TGOV1 records of
``kundur_full.dyr``).  ANDES's IEEE 39-bus case has its dynamic data only in ``.xlsx`` and
numbers its generators unlike ``case39.m``: no same-files comparison of it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DRIVER = HERE / "andes_driver.py"

#: Default event per case: (generator trip, bus fault).
CASE_EVENTS = {
    "npcc": ("trip:gen=G21,t=1", "fault:bus=30,r=0,x=0.05,t=1,clear=1.1"),
    # with constant field voltages a G4 trip makes the GENROU system collapse: the fault first
    "kundur": ("fault:bus=8,r=0,x=0.05,t=1,clear=1.1", None),
    "kundur-gencls": ("trip:gen=G4,t=1", "fault:bus=8,r=0,x=0.05,t=1,clear=1.1"),
    "activsg2000": ("trip:gen=G1,t=1", None),
}
TARGET_RATIO = {"npcc": 0.1, "activsg2000": 0.25}


# --------------------------------------------------------------------------- files
def raw_source_reactances(path: str | Path) -> dict[tuple[int, str], float]:
    """(bus, id) -> ZX (the source reactance, pu on the machine base) of a RAW file's
    in-service generators (revisions 32/33: the fourth section, fields I, ID, ..., ZX)."""
    lines = Path(path).read_text(errors="replace").splitlines()[3:]
    section, out = 0, {}
    for line in lines:
        body = line.split("/")[0].strip() if not line.lstrip().startswith("'") else line
        if not body:
            continue
        first = body.replace(",", " ").split()[0]
        if first in ("0", "Q"):
            section += 1
            if section > 3 or first == "Q":
                break
            continue
        if section == 3:
            import shlex
            f = [x for x in shlex.split(body.replace(",", " ")) if x]
            if len(f) > 14 and float(f[14]) > 0:
                out[(int(f[0]), f[1].strip())] = float(f[10])
    return out


def andes_case_files(andes_python: str, case: str, tmp: Path) -> tuple[str, str]:
    """RAW and DYR paths of a case of the ANDES package (kundur's DYR reduced, see above)."""
    root = subprocess.run([andes_python, "-c", "import andes, os; print(os.path.dirname("
                           "andes.__file__))"], capture_output=True, text=True, check=True
                          ).stdout.strip()
    return case_pair(Path(root) / "cases", case, tmp)


def case_pair(cases: Path, case: str, tmp: Path) -> tuple[str, str]:
    """RAW and DYR paths of ``case`` under ANDES's ``cases`` folder; a reduced or composed
    DYR (``kundur``, ``kundur-gencls``) is written into ``tmp``."""
    cases = Path(cases)
    if case == "npcc":
        return str(cases / "npcc" / "npcc.raw"), str(cases / "npcc" / "npcc_full.dyr")
    if case == "kundur":
        dyr = tmp / "kundur_genrou_tgov1.dyr"
        dyr.write_text(reduce_dyr((cases / "kundur" / "kundur_full.dyr").read_text(),
                                  keep=("GENROU", "TGOV1")))
        return str(cases / "kundur" / "kundur.raw"), str(dyr)
    if case == "kundur-gencls":
        dyr = tmp / "kundur_gencls_tgov1.dyr"
        dyr.write_text(reduce_dyr((cases / "kundur" / "kundur_gencls.dyr").read_text(),
                                  keep=("GENCLS",))
                       + reduce_dyr((cases / "kundur" / "kundur_full.dyr").read_text(),
                                    keep=("TGOV1",)))
        return str(cases / "kundur" / "kundur.raw"), str(dyr)
    raise ValueError(f"bench_andes: case {case!r}; accepted: npcc, kundur, kundur-gencls or a "
                     ".raw file")


def reduce_dyr(text: str, keep: tuple[str, ...]) -> str:
    """The DYR records (each ending with ``/``) whose model is in ``keep``, in file order."""
    out, rec = [], []
    for line in text.splitlines():
        rec.append(line)
        if "/" in line:
            body = " ".join(rec)
            model = body.split("'")[1].strip() if body.count("'") >= 2 else ""
            if model in keep:
                out.extend(rec)
            rec = []
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- toolkit side
def toolkit_closed_loop(raw: str | None, dyr: str | None, builtin: str | None = None
                        ) -> tuple[dict, object, object]:
    """``(timings, closed loop, loaded case)`` of the all-machine system of a RAW/DYR pair
    (GENCLS x'_d from the RAW's ZX) or of a built-in case; the loop is not compiled yet."""
    from etadesign.cases.builtin import load_case
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import imported_plant

    t0 = time.perf_counter()
    lc = load_case(builtin) if builtin else load_case(raw, dyr=dyr)
    if lc.dynamic is None:          # activsg2000: classical machines, as bench_cases.py
        from etadesign.cases.builtin import classical_machine_data
        from etadesign.plants import network_plant
        case = lc.case_file.case
        g0 = case.generators[0].bus
        plant = network_plant(case, classical_machine_data(lc.case_file), machine="classical",
                              exciters=False, governors=False, agc=False, ibr_bus=g0,
                              ibr_adjacent_bus=next(b.to_bus if b.from_bus == g0 else b.from_bus
                                                    for b in case.branches
                                                    if g0 in (b.from_bus, b.to_bus)))
        plant.notes = ()
    else:
        xdp = {}
        if builtin is None:
            zx = raw_source_reactances(raw)
            gencls = {(int(r.bus), str(r.id).strip()) for r in lc.dynamic.records
                      if r.model == "GENCLS"}
            xdp = {nm: zx[u] for nm, u in lc.case_file.units.items()
                   if u in zx and u in gencls}
        plant = imported_plant(lc.case_file, lc.dynamic, gencls_x_d_prime=xdp or None)
    t_plant = time.perf_counter() - t0
    t0 = time.perf_counter()
    # built for the compiled engine: its equilibrium comes from the compiled model (compiled
    # here, or loaded from the model cache), no python-control function is generated
    cl = build_closed_loop(plant, IBRConfig(control="none"), engine="fast")
    return {"plant": t_plant, "closed_loop_and_compile": time.perf_counter() - t0}, cl, lc


def toolkit_trajectories(cl: object, lc: object, events: list[str], tf: float) -> dict:
    """Run ``events`` on the compiled engine (LSODA, rtol 1e-6, atol 1e-8): ``t``, ``omega``
    (machine -> pu), ``v`` (bus -> |V| pu), the run's ``status``, ``run_s`` and ``pflow``
    (the toolkit's power flow beside the file's stored solution)."""
    import numpy as np

    from etadesign.network import solve_power_flow
    from etadesign.scenario import Scenario, parse_event
    from etadesign.simulate import simulate

    evs = [e for spec in events for e in parse_event(spec)]
    t0 = time.perf_counter()
    resp = simulate(cl, Scenario(events=evs, t_final=tf, name="bench_andes"), engine="fast",
                    derived=False)
    t_run = time.perf_counter() - t0
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    case = lc.case_file.case
    pf = solve_power_flow(case, tol=1e-12)
    buses = [b.number for b in case.buses]
    return {"run_s": t_run, "status": resp.status, "t": np.asarray(resp.time).tolist(),
            "omega": {g: np.asarray(y[f"omega_{g}"]).tolist() for g in cl.plant.machines},
            "v": {str(b): np.abs(y[f"v_{b}_d"] + 1j * y[f"v_{b}_q"]).tolist()
                  for b in resp.buses},
            "pflow": {"bus": buses, "vm": [float(abs(v)) for v in pf.v],
                      "va_deg": [float(np.degrees(np.angle(v))) for v in pf.v],
                      "stored_vm": [float(lc.case_file.stored_vm[b]) for b in buses],
                      "stored_va_deg": [float(lc.case_file.stored_va_deg[b]) for b in buses]}}


def toolkit_worker(raw: str | None, dyr: str | None, events: list[str], tf: float, out: str,
                   builtin: str | None = None) -> None:
    """Build, compile and run on the toolkit; write timings and trajectories to ``out``."""
    import resource

    t_start = time.perf_counter()
    import etadesign.ibr  # noqa: F401  (the imports' time, reported apart)
    import etadesign.simulate  # noqa: F401
    timing = {"import": time.perf_counter() - t_start}
    tb, cl, lc = toolkit_closed_loop(raw, dyr, builtin)
    timing.update(tb)
    res = toolkit_trajectories(cl, lc, events, tf)
    timing["run"] = res.pop("run_s")
    timing["total"] = time.perf_counter() - t_start
    ru = resource.getrusage(resource.RUSAGE_SELF)
    res.update(timing_s=timing, nstates=int(cl.nstates), notes=list(cl.plant.notes),
               cpu_s=ru.ru_utime + ru.ru_stime, peak_rss_mb=ru.ru_maxrss / 1024.0)
    Path(out).write_text(json.dumps(res))


def _run(cmd: list[str], env: dict | None = None) -> tuple[float, float]:
    """Run ``cmd``; its wall time and its CPU time (user + system, from the OS)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"bench_andes: {' '.join(cmd[:3])} ... failed:\n{proc.stderr[-3000:]}")
    return wall, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def run_toolkit(raw: str | None, dyr: str | None, events: list[str], tf: float, out: Path,
                cache: str, builtin: str | None = None) -> dict:
    env = {**os.environ, "ETADESIGN_CACHE_DIR": cache, "OPENBLAS_NUM_THREADS": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "toolkit",
           "--out-worker", str(out), "--tf", str(tf)]
    cmd += ["--case", builtin] if builtin else ["--case", raw, "--dyr", dyr]
    for e in events:
        cmd += ["--event", e]
    wall, cpu = _run(cmd, env)
    res = json.loads(out.read_text())
    res["process_wall_s"], res["process_cpu_s"] = wall, cpu
    return res


def run_andes(andes_python: str, raw: str, dyr: str, events: list[str], tf: float, out: Path,
              tstep: float, tol: float, trajectories: bool = True) -> dict:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    cmd = [andes_python, str(DRIVER), "--raw", raw, "--dyr", dyr, "--tf", str(tf),
           "--tstep", repr(tstep), "--tol", repr(tol), "--out", str(out)]
    for e in events:
        cmd += ["--event", e.replace("gen=G", "gen=")]
    if not trajectories:
        cmd.append("--no-trajectories")
    wall, cpu = _run(cmd, env)
    res = json.loads(out.read_text())
    res["process_wall_s"], res["process_cpu_s"] = wall, cpu
    return res


# --------------------------------------------------------------------------- comparison
def compare(tk: dict, an: dict, t_clear: float | None = None, dt: float = 0.01) -> dict:
    """Max |difference| of machine speeds and bus voltages on a common grid (linear
    interpolation, ``dt/2 + k dt`` s), over the run and after ``t_clear``; and of
    the power flows (each side's own solution, and against the file's stored one)."""
    import numpy as np

    t_end = min(tk["t"][-1], an["t"][-1])
    grid = np.arange(dt / 2, t_end, dt)          # no sample at an event time

    def on_grid(t: list, y: list) -> np.ndarray:
        t, y = np.asarray(t), np.asarray(y)
        keep = np.r_[np.diff(t) > 0, True]        # the right value at an event's time
        return np.interp(grid, t[keep], y[keep])

    out: dict = {}
    for key in ("omega", "v"):
        names = sorted(set(tk[key]) & set(an[key]))
        d = np.array([np.abs(on_grid(tk["t"], tk[key][n]) - on_grid(an["t"], an[key][n]))
                      for n in names])
        worst = np.unravel_index(np.argmax(d), d.shape)
        out[key] = {"n": len(names), "max_abs_pu": float(d.max()),
                    "where": names[worst[0]], "t_s": float(grid[worst[1]])}
        if t_clear is not None:
            after = grid > t_clear
            da = d[:, after]
            w2 = np.unravel_index(np.argmax(da), da.shape)
            out[key].update(max_abs_after_clear_pu=float(da.max()),
                            where_after_clear=names[w2[0]],
                            t_after_clear_s=float(grid[after][w2[1]]))
    pt, pa = tk["pflow"], an["pflow"]
    ia = {b: k for k, b in enumerate(pa["bus"])}
    dv = [abs(pt["vm"][k] - pa["vm"][ia[b]]) for k, b in enumerate(pt["bus"]) if b in ia]
    da = [abs(pt["va_deg"][k] - pa["va_deg"][ia[b]]) for k, b in enumerate(pt["bus"])
          if b in ia]
    sv = [abs(pa["vm"][ia[b]] - pt["stored_vm"][k]) for k, b in enumerate(pt["bus"]) if b in ia]
    sa = [abs(pa["va_deg"][ia[b]] - pt["stored_va_deg"][k]) for k, b in enumerate(pt["bus"])
          if b in ia]
    tv = [abs(pt["vm"][k] - pt["stored_vm"][k]) for k in range(len(pt["bus"]))]
    ta = [abs(pt["va_deg"][k] - pt["stored_va_deg"][k]) for k in range(len(pt["bus"]))]
    out["pflow"] = {"toolkit_vs_andes_vm_pu": max(dv), "toolkit_vs_andes_va_deg": max(da),
                    "toolkit_vs_stored_vm_pu": max(tv), "toolkit_vs_stored_va_deg": max(ta),
                    "andes_vs_stored_vm_pu": max(sv), "andes_vs_stored_va_deg": max(sa)}
    return out


def _case_name(path: str) -> str:
    """``<folder>/<file>`` of a case file (ANDES's cases live in ``andes/cases/<folder>/``)."""
    p = Path(path)
    return f"{p.parent.name}/{p.name}"


def _sha256(path: str | Path) -> str:
    import hashlib
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def store_reference(an: dict, path: str | Path, *, files: dict[str, dict], events: list[str],
                    tf: float, command: str, dt: float = 0.04) -> int:
    """Write ANDES's trajectories compactly (``.npz``, no pickles); returns its size in bytes.

    On the grid ``dt/4 + k dt`` (no sample at an event time for dt = 0.04 s and events on
    multiples of 0.1 s): every machine's speed deviation ``omega - 1`` and the voltage magnitude of
    every generator bus and every faulted bus, as float32; ANDES's power flow (float64);
    ``meta`` (JSON): ANDES's version and settings, the events, the command that produced
    the file and each input file's name and SHA-256.
    """
    import numpy as np

    grid = np.arange(dt / 4, tf, dt)
    t = np.asarray(an["t"])
    keep = np.r_[np.diff(t) > 0, True]

    def on_grid(y: list) -> np.ndarray:
        return np.interp(grid, t[keep], np.asarray(y)[keep])

    machines = sorted(an["omega"])
    buses = {int(g[1:].split("_")[0]) for g in machines}
    buses |= {int(kv.split("=")[1]) for e in events if e.startswith("fault")
              for kv in e.split(":")[1].split(",") if kv.startswith("bus")}
    buses = sorted(buses)
    meta = {"andes_version": an["andes_version"], "settings": an["settings"],
            "events": events, "tf_s": tf, "grid": f"t = {dt / 4:g} + k {dt:g} s",
            "command": command, "files": files}
    with open(path, "wb") as fh:
        np.savez_compressed(
            fh, t=grid, machines=np.array(machines), buses=np.array(buses),
            omega_dev=np.array([on_grid(an["omega"][g]) - 1.0 for g in machines], np.float32),
            v=np.array([on_grid(an["v"][str(b)]) for b in buses], np.float32),
            pf_bus=np.array(an["pflow"]["bus"]), pf_vm=np.array(an["pflow"]["vm"]),
            pf_va_deg=np.array(an["pflow"]["va_deg"]), meta=np.array(json.dumps(meta)))
    return Path(path).stat().st_size


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--andes-python", default="/work/andes-venv/bin/python",
                    help="Python interpreter of the environment with andes==2.0.0")
    ap.add_argument("--case", default="npcc")
    ap.add_argument("--dyr", default=None)
    ap.add_argument("--event", action="append", default=None)
    ap.add_argument("--tf", type=float, default=15.0)
    ap.add_argument("--json", default=None, help="write the rows to this file")
    ap.add_argument("--traj", default=None, help="keep both sides' trajectory JSON here")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the cold-cache toolkit run (use --cache for a warm one)")
    ap.add_argument("--cache", default=None, help="model cache folder (default: a fresh one)")
    ap.add_argument("--reference", default=None, metavar="DIR",
                    help="only ANDES: store its trajectories compactly as "
                         "DIR/andes_<case>_<trip|fault>.npz (tests/validation reads them)")
    ap.add_argument("--andes-tstep", type=float, default=1 / 120,
                    help="ANDES's fixed step for the trajectories (s)")
    ap.add_argument("--worker", choices=["toolkit"], help=argparse.SUPPRESS)
    ap.add_argument("--out-worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.worker == "toolkit":
        builtin = None if args.case.endswith(".raw") else args.case
        toolkit_worker(None if builtin else args.case, args.dyr, args.event or [], args.tf,
                       args.out_worker, builtin=builtin)
        return 0

    tmp = Path(tempfile.mkdtemp(prefix="bench_andes_"))
    traj = Path(args.traj) if args.traj else tmp
    traj.mkdir(parents=True, exist_ok=True)
    case = args.case
    builtin = None
    if case.endswith(".raw"):
        if not args.dyr:
            ap.error("argument --dyr: required with a .raw case")
        raw, dyr, label = case, args.dyr, Path(case).stem
    elif case == "activsg2000":
        raw = dyr = None
        builtin, label = case, case
    else:
        raw, dyr = andes_case_files(args.andes_python, case, tmp)
        label = case
    events = args.event or [CASE_EVENTS.get(case, ("trip:gen=G1,t=1",))[0]]
    cache = args.cache or str(tmp / "cache")
    if args.reference:
        an = run_andes(args.andes_python, raw, dyr, events, args.tf, traj / f"andes_{label}.json",
                       args.andes_tstep, 1e-6)
        kind = events[0].split(":")[0]
        out = Path(args.reference) / f"andes_{label}_{kind}.npz"
        out.parent.mkdir(parents=True, exist_ok=True)
        files = {"raw": {"name": _case_name(raw), "sha256": _sha256(raw)},
                 "dyr": {"name": _case_name(dyr), "sha256": _sha256(dyr)}}
        if label == "kundur":
            files["dyr"]["name"] = "kundur/kundur_full.dyr reduced to GENROU, TGOV1"
        elif label == "kundur-gencls":
            files["dyr"]["name"] = ("kundur/kundur_gencls.dyr GENCLS + kundur/kundur_full.dyr "
                                    "TGOV1")
        command = ("python benchmarks/bench_andes.py --andes-python ANDES_PYTHON --case "
                   f"{case} --tf {args.tf:g} --andes-tstep {args.andes_tstep!r} "
                   + " ".join(f"--event '{e}'" for e in events) + f" --reference {args.reference}")
        size = store_reference(an, out, files=files, events=events, tf=args.tf, command=command)
        print(json.dumps({"reference": str(out), "bytes": size}))
        return 0
    rows = []
    runs = ["warm"] if args.no_cold else ["cold", "warm"]
    tk = {}
    for which in runs:
        tk = run_toolkit(raw, dyr, events, args.tf, traj / f"toolkit_{label}_{which}.json",
                         cache, builtin)
        row = {"case": label, "side": f"toolkit ({which} cache)", "events": events,
               "tf_s": args.tf, "process_wall_s": round(tk["process_wall_s"], 3),
               "process_cpu_s": round(tk["process_cpu_s"], 3),
               **{f"{k}_s": round(v, 3) for k, v in tk["timing_s"].items()},
               "peak_rss_mb": round(tk["peak_rss_mb"], 1), "nstates": tk["nstates"],
               "status": tk["status"]}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if raw is None:
        print(json.dumps({"case": label, "side": "ANDES", "note": "no ANDES dynamic data of "
                          "this case: toolkit only"}))
    else:
        an_t = run_andes(args.andes_python, raw, dyr, events, args.tf,
                         traj / f"andes_{label}_timing.json", 1 / 30, 1e-4, trajectories=False)
        row = {"case": label, "side": "ANDES 2.0.0 (defaults: trapezoid, 1/30 s)",
               "events": events, "tf_s": args.tf,
               "process_wall_s": round(an_t["process_wall_s"], 3),
               "process_cpu_s": round(an_t["process_cpu_s"], 3),
               **{f"{k}_s": round(v, 3) for k, v in an_t["timing_s"].items()}}
        rows.append(row)
        print(json.dumps(row), flush=True)
        ratio = tk["process_wall_s"] / an_t["process_wall_s"]
        rows.append({"case": label, "ratio_toolkit_warm_to_andes": round(ratio, 3),
                     "ratio_cpu": round(tk["process_cpu_s"] / an_t["process_cpu_s"], 3),
                     "ratio_run_only": round(tk["timing_s"]["run"] / an_t["timing_s"]["tds"], 3),
                     "target": TARGET_RATIO.get(case), "meets_target":
                     None if case not in TARGET_RATIO else ratio <= TARGET_RATIO[case]})
        print(json.dumps(rows[-1]), flush=True)
        an = run_andes(args.andes_python, raw, dyr, events, args.tf,
                       traj / f"andes_{label}.json", 1 / 120, 1e-6)
        clear = [float(kv.split("=")[1]) for e in events if e.startswith("fault")
                 for kv in e.split(":")[1].split(",") if kv.startswith("clear")]
        cmp = compare(tk, an, max(clear) if clear else None)
        rows.append({"case": label, "comparison": cmp})
        print(json.dumps(rows[-1]), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
