"""Benchmark: python-control's engine against the fused, compiled engine.

Case ``thevenin_eta_load_step``: the eta-controlled IBR on the Thevenin plant,
at its equilibrium until t = 1 s, then a load step dG_load = 0.16 pu until
t = 30 s (5 s with ``--quick``).  Both engines integrate the same two segments
(split at the step, the state carried over) with the same tolerances and
output grid, in one process:

* ``python-control``: ``control.input_output_response`` with
  ``solve_ivp_method`` LSODA and BDF (its Jacobian by the solvers' finite
  differences); right-hand-side calls are counted by wrapping ``sys._rhs``;
* ``fast``: :func:`etadesign.fast.compile.compile_system` once, then
  :func:`etadesign.fast.integrate.integrate_piecewise` with LSODA, BDF and
  Radau (``solve_ivp``) and LSODA through ``odeint``, all on the analytic
  Jacobian, and the fixed-step trapezoidal method (dt = 1 ms).

Each configuration runs ``--repeats`` times; the median wall time is
reported.  Accuracy: ``max_abs_diff`` is the largest difference of any
output from python-control/LSODA on the common grid; ``max_abs_err_ref`` the
largest difference from a reference run (fast engine, Radau,
rtol = 1e-10, atol = 1e-12).

Usage::

    python benchmarks/bench_engines.py [--quick] [--repeats N] [--json OUT.json]

The JSON file holds ``{"rows": [...], "compile": {...}, "per_call_us": {...},
"settings": {...}}``; each row has ``case, engine, method, wall_s_median,
rhs_evals, jac_evals, max_abs_diff`` and more.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from etadesign.fast import compile_system
from etadesign.fast.compile import FusedSystem
from etadesign.fast.integrate import integrate_piecewise
from etadesign.ibr import ClosedLoop, IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

CASE = "thevenin_eta_load_step"
T_STEP = 1.0
LOAD_STEP = 0.16
RTOL, ATOL = 1e-6, 1e-8
DT_OUT = 0.01
FIXED_DT = 1e-3


def build_case() -> ClosedLoop:
    """The eta closed loop on the Thevenin plant, at its equilibrium."""
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))


def segments(cl: ClosedLoop, t_end: float) -> tuple[list[float], list[np.ndarray],
                                                     list[np.ndarray]]:
    """Breakpoints, constant inputs and output grids of the two segments."""
    step = np.zeros(cl.sys.ninputs)
    step[cl.sys.input_labels.index("dG_load")] = LOAD_STEP
    bp = [0.0, T_STEP, t_end]
    grids = [np.linspace(0.0, T_STEP, int(round(T_STEP / DT_OUT)) + 1),
             np.linspace(T_STEP, t_end, int(round((t_end - T_STEP) / DT_OUT)) + 1)]
    return bp, [cl.u0.copy(), step], grids


# --------------------------------------------------------------------------- engines
def run_python_control(cl: ClosedLoop, method: str, t_end: float) -> dict[str, Any]:
    """Both segments with ``control.input_output_response``; counts RHS calls."""
    bp, inputs, grids = segments(cl, t_end)
    sys_ = cl.sys
    calls = [0]
    rhs = type(sys_)._rhs

    def counted(t, x, u):
        calls[0] += 1
        return rhs(sys_, t, x, u)

    sys_._rhs = counted                       # instance attribute shadows the method
    try:
        start = time.perf_counter()
        x = cl.x0
        ys = []
        for u, T in zip(inputs, grids, strict=True):
            U = np.repeat(u[:, None], T.size, axis=1)
            resp = ct.input_output_response(sys_, T, U, x, solve_ivp_method=method,
                                            solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL})
            ys.append(resp.outputs)
            x = resp.states[:, -1]
        wall = time.perf_counter() - start
    finally:
        del sys_._rhs
    return {"wall_s": wall, "y": np.concatenate(ys, axis=1), "rhs_evals": calls[0],
            "jac_evals": None, "lu": None}


def run_fast(fs: FusedSystem, cl: ClosedLoop, method: str, t_end: float,
             rtol: float = RTOL, atol: float = ATOL) -> dict[str, Any]:
    """Both segments with the fused system."""
    bp, inputs, grids = segments(cl, t_end)
    kw: dict[str, Any] = {"method": method, "rtol": rtol, "atol": atol}
    if method in ("trapezoid", "bdf2"):
        kw["dt"] = FIXED_DT
    start = time.perf_counter()
    tr = integrate_piecewise(fs, cl.x0, bp, inputs, grids, **kw)
    wall = time.perf_counter() - start
    if not tr.stats.success:
        raise RuntimeError(f"fast engine, {method}: {tr.stats.message}")
    return {"wall_s": wall, "y": tr.y, "rhs_evals": tr.stats.n_rhs,
            "jac_evals": tr.stats.n_jac, "lu": tr.stats.n_lu}


def median_run(fn: Callable[[], dict[str, Any]], repeats: int) -> dict[str, Any]:
    """Run ``fn`` ``repeats`` times; the last result with the median wall time."""
    runs = [fn() for _ in range(repeats)]
    res = dict(runs[-1])
    res["wall_s_all"] = [r["wall_s"] for r in runs]
    res["wall_s_median"] = statistics.median(res["wall_s_all"])
    return res


def per_call_us(fn: Callable[[], Any], n: int) -> float:
    """Mean wall time of one call (µs)."""
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1e6


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark, print the table and write the JSON file."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 s instead of 30 s")
    ap.add_argument("--repeats", type=int, default=None,
                    help="runs per configuration (default 3, or 5 for the fast engine)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    t_end = 5.0 if args.quick else 30.0
    rep_pc = args.repeats or 3
    rep_fast = args.repeats or 5

    cl = build_case()
    t0 = time.perf_counter()
    fs = compile_system(cl.sys)
    t_compile_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    fs = compile_system(cl.sys)
    t_compile = time.perf_counter() - t0
    compile_info = {"backend": fs.backend, "first_s": t_compile_first, "again_s": t_compile,
                    "nx": fs.nx, "nu": fs.nu, "ny": fs.ny, "nnz_jac_x": fs.nnz,
                    "stats": fs.stats.__dict__}
    print(f"case {CASE}: {fs.nx} states, {fs.nu} inputs, {fs.ny} outputs, t_end = {t_end} s")
    print(f"compile: {t_compile_first:.2f} s in a fresh process (one-time interpreter "
          f"compilation included), {t_compile:.2f} s for the system alone")
    print(f"  {fs.stats.summary()}")

    x, u = cl.x0, cl.u0
    calls = {"python-control rhs": per_call_us(lambda: cl.sys._rhs(0.0, x, u), 300),
             "python-control out": per_call_us(lambda: cl.sys._out(0.0, x, u), 300),
             "fast rhs": per_call_us(lambda: fs.rhs(x, u), 5000),
             "fast out": per_call_us(lambda: fs.out(x, u), 5000),
             "fast jac_x": per_call_us(lambda: fs.jac_x(x, u), 5000)}
    fs.reset_counters()
    print("per call: " + ", ".join(f"{k} {v:.1f} us" for k, v in calls.items()))

    ref = run_fast(fs, cl, "Radau", t_end, rtol=1e-10, atol=1e-12)["y"]
    results: list[tuple[str, str, dict[str, Any]]] = []
    for method in ("LSODA", "BDF"):
        results.append(("python-control", method,
                        median_run(lambda m=method: run_python_control(cl, m, t_end), rep_pc)))
    for method in ("LSODA", "BDF", "Radau", "odeint", "trapezoid"):
        results.append(("fast", method,
                        median_run(lambda m=method: run_fast(fs, cl, m, t_end), rep_fast)))

    baseline = results[0][2]["y"]
    rows = []
    for engine, method, r in results:
        rows.append({
            "case": CASE, "engine": engine, "method": method, "rtol": RTOL, "atol": ATOL,
            "fixed_dt": FIXED_DT if method == "trapezoid" else None,
            "wall_s_median": r["wall_s_median"], "wall_s_all": r["wall_s_all"],
            "rhs_evals": r["rhs_evals"], "jac_evals": r["jac_evals"], "lu": r["lu"],
            "max_abs_diff": float(np.max(np.abs(r["y"] - baseline))),
            "max_abs_err_ref": float(np.max(np.abs(r["y"] - ref))),
        })
    for engine in ("python-control", "fast"):
        mine = [r for r in rows if r["engine"] == engine and r["method"] != "trapezoid"]
        best = min(mine, key=lambda r: r["wall_s_median"])
        for r in mine:
            r["fastest"] = r is best
    rows[-1]["fastest"] = False

    hdr = (f"{'engine':<15}{'method':<11}{'wall s':>9}{'ratio':>8}{'rhs':>8}{'jac':>6}"
           f"{'lu':>6}{'diff vs pc':>12}{'err vs ref':>12}")
    print(hdr)
    print("-" * len(hdr))
    base = rows[0]["wall_s_median"]
    for r in rows:
        jac = "-" if r["jac_evals"] is None else str(r["jac_evals"])
        if r["engine"] == "python-control":
            jac = "fd"
        lu = "-" if r["lu"] is None else str(r["lu"])
        print(f"{r['engine']:<15}{r['method']:<11}{r['wall_s_median']:>9.3f}"
              f"{base / r['wall_s_median']:>8.1f}{r['rhs_evals']:>8}{jac:>6}{lu:>6}"
              f"{r['max_abs_diff']:>12.2e}{r['max_abs_err_ref']:>12.2e}")
    pc_best = min((r for r in rows if r["engine"] == "python-control"),
                  key=lambda r: r["wall_s_median"])
    fast_best = min((r for r in rows if r["engine"] == "fast" and r["method"] != "trapezoid"),
                    key=lambda r: r["wall_s_median"])
    print(f"fastest python-control: {pc_best['method']} {pc_best['wall_s_median']:.3f} s; "
          f"fastest fast: {fast_best['method']} {fast_best['wall_s_median']:.3f} s; speed-up "
          f"{pc_best['wall_s_median'] / fast_best['wall_s_median']:.1f}x (compile "
          f"{t_compile:.2f} s not included)")

    out = {"rows": rows, "compile": compile_info, "per_call_us": calls,
           "settings": {"t_end": t_end, "t_step": T_STEP, "load_step": LOAD_STEP,
                        "rtol": RTOL, "atol": ATOL, "dt_out": DT_OUT,
                        "repeats": {"python-control": rep_pc, "fast": rep_fast},
                        "python": sys.version.split()[0], "control": ct.__version__,
                        "numpy": np.__version__, "machine": platform.machine()}}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2, default=float))
        print(f"wrote {args.json}")
    return out


if __name__ == "__main__":
    main()
