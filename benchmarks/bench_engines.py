"""Benchmark: python-control's engine against the fused, compiled engine, side by side.

Cases (all with eta-control; ``--quick`` shortens the horizons):

* ``thevenin_eta_load_step``: Thevenin plant, load step dG = 0.16 pu at 1 s, 30 s (5 s);
* ``wscc9_eta_load_step``: WSCC 9-bus, +16 % of the total load P at bus 5 at 1 s, 30 s (5 s);
* ``wscc9_eta_fault``: WSCC 9-bus, fault at bus 7 through 0.03 + j0.3 pu, 1.0-1.2 s,
  30 s (5 s);
* ``wscc9_eta_stochastic_100s``: WSCC 9-bus, 100 s (10 s) at dt = 1 ms with
  Ornstein-Uhlenbeck load noise on ``dG_load``, ``dB_load`` (sigma 0.02 / 0.01 pu,
  tau 0.5 s), the semi-implicit Euler-Maruyama scheme, seed 1.

Deterministic cases run through :func:`etadesign.simulate.simulate` (the same event
segments for both engines; ``derived=False``, so only the integration is timed):

* ``python-control``: ``control.input_output_response`` with ``solve_ivp`` (its Jacobian by
  the solver's finite differences); the methods in ``--pc-methods`` (default BDF, measured
  the fastest on these loops: LSODA was 4.5x slower on the Thevenin case and stalls on the
  9-bus one; pass ``--pc-methods BDF,LSODA`` to measure it again).  RHS calls are counted
  by wrapping the interconnection's ``_rhs``.
* ``fast``: the fused system (:func:`etadesign.fast.compile_system`, compile time reported
  separately), LSODA through ``odeint`` and BDF/Radau through ``solve_ivp``, all on the
  analytic Jacobian.

The stochastic case runs the same scheme, path and seed
(:func:`etadesign.fast.integrate.euler_maruyama`) on the fused system (the compiled loop)
and on python-control's evaluation of the interconnection (its ``_rhs``, and a
finite-difference Jacobian at every refresh), the latter over the first
``--pc-stochastic-s`` seconds only (it costs about 2 ms per RHS call).

Each configuration runs ``--repeats`` times (python-control on the 9-bus: once unless
given); the median wall time is reported.  ``max_abs_diff`` is the largest difference of
any output (scaled by max(1, its peak): per unit for the per-unit signals, relative for
those in rad/s) from the reference row of the case (python-control's fastest method) on
the common grid; ``max_abs_err_ref`` the largest difference from a tight run (fast engine,
Radau, rtol = 1e-10, atol = 1e-12).  An ``agreement`` row per network case runs both
engines at rtol = 1e-8, atol = 1e-10 over the first 1.5 s (the event at 1 s included):
the difference left is the engines', not the tolerances'.

Usage::

    python benchmarks/bench_engines.py [--quick] [--repeats N] [--json OUT.json]
                                       [--cases a,b] [--pc-methods BDF,LSODA]

``OUT.json`` is a list of rows ``{case, engine, wall_s_median, rhs_evals, jac_evals,
max_abs_diff, ...}`` (``engine`` is ``python-control`` or ``fast``; more keys: method,
tolerances, horizon, compile time, ratio to the case's reference).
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

from etadesign.fast.integrate import NoiseSpec, euler_maruyama
from etadesign.ibr import ClosedLoop, IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant, wscc9_plant
from etadesign.scenario import Fault, LoadStep, Scenario
from etadesign.simulate import simulate

CASES = ("thevenin_eta_load_step", "wscc9_eta_load_step", "wscc9_eta_fault",
         "wscc9_eta_stochastic_100s")
RTOL, ATOL = 1e-6, 1e-8
TIGHT = {"rtol": 1e-10, "atol": 1e-12}
AGREE = {"rtol": 1e-8, "atol": 1e-10}
T_AGREE = 1.5
DT_EM = 1e-3
NOISE = NoiseSpec(input_sigma={"dG_load": 0.02, "dB_load": 0.01}, input_tau=0.5)


def build(case: str) -> ClosedLoop:
    """The eta closed loop of a case, at its equilibrium."""
    plant = thevenin_plant() if case.startswith("thevenin") else wscc9_plant()
    return build_closed_loop(plant, IBRConfig(control="eta"))


def scenario(case: str, t_end: float, cl: ClosedLoop) -> Scenario:
    """The event list of a deterministic case."""
    if case == "thevenin_eta_load_step":
        y = cl.outputs(cl.x0)                     # dG = dP/|v_k|^2 = 0.16 pu at the step
        vk2 = y["v_k_d"] ** 2 + y["v_k_q"] ** 2
        return Scenario(events=(LoadStep(t=1.0, dP=0.16 * vk2),), t_final=t_end)
    if case == "wscc9_eta_load_step":
        return Scenario(events=(LoadStep(t=1.0, dP=0.16 * 3.15),), t_final=t_end)
    if case == "wscc9_eta_fault":
        return Scenario(events=(Fault(t=1.0, bus=7, r=0.03, x=0.3, clear=1.2),),
                        t_final=t_end)
    raise ValueError(f"no deterministic scenario for case {case!r}")


# --------------------------------------------------------------------------- runners
class _Counted:
    """Counts the calls of the interconnection's RHS while active."""

    def __init__(self, cl: ClosedLoop) -> None:
        self.sys, self.calls = cl.sys, 0

    def __enter__(self) -> _Counted:
        rhs = type(self.sys)._rhs

        def counted(t, x, u):
            self.calls += 1
            return rhs(self.sys, t, x, u)

        self.sys._rhs = counted                  # instance attribute shadows the method
        return self

    def __exit__(self, *exc: Any) -> None:
        del self.sys._rhs


def run_simulate(cl: ClosedLoop, sc: Scenario, engine: str, method: str,
                 tol: dict[str, float]) -> dict[str, Any]:
    """One deterministic run; wall time, counts and outputs."""
    if engine == "fast":
        fs = cl.fused()
        fs.reset_counters()
        start = time.perf_counter()
        r = simulate(cl, sc, engine="fast", method=method, derived=False, **tol)
        wall = time.perf_counter() - start
        return {"wall_s": wall, "y": r.outputs, "t": r.time, "rhs_evals": fs.n_rhs,
                "jac_evals": fs.n_jac}
    with _Counted(cl) as c:
        start = time.perf_counter()
        r = simulate(cl, sc, engine="python-control", method=method, derived=False, **tol)
        wall = time.perf_counter() - start
    return {"wall_s": wall, "y": r.outputs, "t": r.time, "rhs_evals": c.calls,
            "jac_evals": None}


class PythonControlModel:
    """python-control's evaluation of an interconnection behind the fused-system interface.

    ``rhs``/``out`` call the interconnection's ``_rhs``/``_out``; ``jac_x`` is central
    differences of ``_rhs`` (2 nx calls).  Lets :func:`euler_maruyama` run the same scheme
    on the reference engine.
    """

    has_jacobian = True
    tapes: dict = {}
    algebraic = None

    def __init__(self, cl: ClosedLoop) -> None:
        s = cl.sys
        self.sys = s
        self.nx, self.nu, self.ny = s.nstates, s.ninputs, s.noutputs
        self.state_labels, self.input_labels = list(s.state_labels), list(s.input_labels)
        self.output_labels = list(s.output_labels)
        self.n_rhs = self.n_jac = self.n_out = 0

    def index(self, label: str, kind: str = "state") -> int:
        return {"state": self.state_labels, "input": self.input_labels,
                "output": self.output_labels}[kind].index(label)

    def rhs(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self.n_rhs += 1
        return self.sys._rhs(0.0, x, u)

    def jac_x(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self.n_jac += 1
        J = np.empty((self.nx, self.nx))
        for j in range(self.nx):
            h = 1e-6 * max(1.0, abs(x[j]))
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            J[:, j] = (self.rhs(xp, u) - self.rhs(xm, u)) / (2 * h)
        return J

    def out_many(self, X: np.ndarray, U: np.ndarray) -> np.ndarray:
        self.n_out += X.shape[1]
        return np.column_stack([self.sys._out(0.0, X[:, k], U[:, k])
                                for k in range(X.shape[1])])


def run_stochastic(cl: ClosedLoop, engine: str, t_end: float, jac_every: int = 10
                   ) -> dict[str, Any]:
    """The stochastic case: semi-implicit Euler-Maruyama, dt = 1 ms, seed 1."""
    model = cl.fused() if engine == "fast" else PythonControlModel(cl)
    spec = NoiseSpec(u_mean=cl.u0, input_sigma=NOISE.input_sigma, input_tau=NOISE.input_tau)
    n = int(round(t_end / DT_EM))
    r0, j0 = model.n_rhs, model.n_jac
    start = time.perf_counter()
    tr = euler_maruyama(model, cl.x0, spec, DT_EM, n, seed=1, save_every=10,
                        jac_every=jac_every)
    wall = time.perf_counter() - start
    if not tr.stats.success:
        raise RuntimeError(f"{engine} stochastic run failed: {tr.stats.message}")
    rhs = model.n_rhs - r0                        # python-control: FD Jacobian calls included
    return {"wall_s": wall, "y": tr.y, "t": tr.t, "rhs_evals": rhs,
            "jac_evals": model.n_jac - j0, "method": f"{tr.stats.method}, J every {jac_every}"}


def median_run(fn: Callable[[], dict[str, Any]], repeats: int) -> dict[str, Any]:
    """Run ``fn`` ``repeats`` times; the last result with the median wall time."""
    runs = [fn() for _ in range(repeats)]
    res = dict(runs[-1])
    res["wall_s_all"] = [r["wall_s"] for r in runs]
    res["wall_s_median"] = statistics.median(res["wall_s_all"])
    return res


def _diff(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Largest output difference, each output scaled by max(1, its peak in ``b``).

    Absolute for the per-unit signals (peaks below 1 pu or near it), relative for the
    ones in rad/s (frequencies near 377 rad/s).
    """
    n = min(a["y"].shape[1], b["y"].shape[1])
    if n == 0 or not np.allclose(a["t"][:n], b["t"][:n], rtol=0, atol=1e-9):
        raise RuntimeError("benchmark: runs on different output grids")
    scale = np.maximum(1.0, np.max(np.abs(b["y"][:, :n]), axis=1, keepdims=True))
    return float(np.max(np.abs(a["y"][:, :n] - b["y"][:, :n]) / scale))


# --------------------------------------------------------------------------- one case
def bench_case(case: str, quick: bool, repeats: int | None, pc_methods: list[str],
               pc_stochastic_s: float) -> list[dict[str, Any]]:
    """Rows of one case (printed as they come)."""
    network = case.startswith("wscc9")
    cl = build(case)
    t0 = time.perf_counter()
    fs = cl.fused()
    t_compile = time.perf_counter() - t0
    print(f"\n== {case}: {fs.nx} states, {fs.nu} inputs, {fs.ny} outputs"
          + (f", {fs.algebraic.nz} algebraic unknowns" if fs.algebraic is not None else "")
          + f"; compile {t_compile:.2f} s ({fs.stats.summary()})")
    x, u = cl.x0, cl.u0
    per_call = {"python-control rhs": _per_call(lambda: cl.sys._rhs(0.0, x, u), 50),
                "fast rhs": _per_call(lambda: fs.rhs(x, u), 2000),
                "fast jac_x": _per_call(lambda: fs.jac_x(x, u), 200)}
    print("per call: " + ", ".join(f"{k} {v:.1f} us" for k, v in per_call.items()))
    rep_pc = repeats or (1 if network else 3)
    rep_fast = repeats or 5
    common = {"compile_s": t_compile, "nx": fs.nx, "per_call_us": per_call}
    rows: list[dict[str, Any]] = []

    if case.endswith("stochastic_100s"):
        t_end = 10.0 if quick else 100.0
        t_pc = min(pc_stochastic_s, t_end)
        euler_maruyama(fs, cl.x0, NoiseSpec(u_mean=cl.u0), DT_EM, 10)   # compile the loop
        fast = median_run(lambda: run_stochastic(cl, "fast", t_end), rep_fast)
        lazy = median_run(lambda: run_stochastic(cl, "fast", t_end, jac_every=50), rep_fast)
        pc = median_run(lambda: run_stochastic(cl, "python-control", t_pc), 1)
        for engine, r, t in (("python-control", pc, t_pc), ("fast", fast, t_end),
                             ("fast", lazy, t_end)):
            rows.append({"case": case, "engine": engine, "method": r["method"],
                         "dt": DT_EM, "t_end": t, "wall_s_median": r["wall_s_median"],
                         "wall_s_all": r["wall_s_all"], "wall_s_per_simulated_s":
                         r["wall_s_median"] / t, "rhs_evals": r["rhs_evals"],
                         "jac_evals": r["jac_evals"], "max_abs_diff": _diff(r, pc),
                         "max_abs_diff_vs_fast_j10": _diff(r, fast),
                         "reference": engine == "python-control", **common})
        for r in rows:
            r["speedup_vs_reference"] = (rows[0]["wall_s_per_simulated_s"]
                                         / r["wall_s_per_simulated_s"])
        ratio = rows[1]["speedup_vs_reference"]
        _print(rows)
        print(f"fast: {t_end:g} s simulated in {fast['wall_s_median']:.2f} s wall with J every "
              f"10 steps, {lazy['wall_s_median']:.2f} s with J every 50 (max difference "
              f"{rows[2]['max_abs_diff_vs_fast_j10']:.1e}); target 2 s for 100 s; "
              f"{ratio:.0f}x python-control per simulated second")
        return rows

    t_end = 5.0 if quick else 30.0
    sc = scenario(case, t_end, cl)
    tight = run_simulate(cl, sc, "fast", "Radau", TIGHT)
    results = []
    for m in pc_methods:
        results.append(("python-control", m, RTOL, ATOL, median_run(
            lambda m=m: run_simulate(cl, sc, "python-control", m,
                                     {"rtol": RTOL, "atol": ATOL}), rep_pc)))
    for m in ("odeint", "BDF", "Radau"):
        results.append(("fast", m, RTOL, ATOL, median_run(
            lambda m=m: run_simulate(cl, sc, "fast", m, {"rtol": RTOL, "atol": ATOL}),
            rep_fast)))
    ref = min((r for r in results if r[0] == "python-control"),
              key=lambda r: r[4]["wall_s_median"])
    for engine, m, rt, at, r in results:
        rows.append({"case": case, "engine": engine, "method": m, "rtol": rt, "atol": at,
                     "t_end": t_end, "wall_s_median": r["wall_s_median"],
                     "wall_s_all": r["wall_s_all"], "rhs_evals": r["rhs_evals"],
                     "jac_evals": r["jac_evals"], "max_abs_diff": _diff(r, ref[4]),
                     "max_abs_err_ref": _diff(r, tight), "reference": r is ref[4],
                     "speedup_vs_reference": ref[4]["wall_s_median"] / r["wall_s_median"],
                     **common})
    if network:
        sc2 = scenario(case, T_AGREE, cl)
        a = run_simulate(cl, sc2, "python-control", ref[1], AGREE)
        b = run_simulate(cl, sc2, "fast", "Radau", AGREE)
        for engine, m, r in (("python-control", ref[1], a), ("fast", "Radau", b)):
            rows.append({"case": case, "engine": engine, "method": m, **AGREE,
                         "t_end": T_AGREE, "wall_s_median": r["wall_s"], "wall_s_all":
                         [r["wall_s"]], "rhs_evals": r["rhs_evals"],
                         "jac_evals": r["jac_evals"], "max_abs_diff": _diff(r, a),
                         "agreement": True, "reference": False, **common})
    _print(rows)
    best = min((r for r in rows if r["engine"] == "fast" and not r.get("agreement")),
               key=lambda r: r["wall_s_median"])
    print(f"reference: python-control {ref[1]} {ref[4]['wall_s_median']:.2f} s; fastest "
          f"fast: {best['method']} {best['wall_s_median']:.3f} s; speed-up "
          f"{best['speedup_vs_reference']:.0f}x (compile {t_compile:.1f} s not included)")
    if network:
        agree = [r for r in rows if r.get("agreement")][-1]["max_abs_diff"]
        print(f"agreement at rtol {AGREE['rtol']:g} over {T_AGREE:g} s: max |y_fast - y_pc| "
              f"= {agree:.2e}")
    return rows


def _per_call(fn: Callable[[], Any], n: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n * 1e6


def _print(rows: list[dict[str, Any]]) -> None:
    hdr = (f"{'engine':<15}{'method':<34}{'t_end':>6}{'wall s':>9}{'ratio':>8}{'rhs':>9}"
           f"{'jac':>7}{'diff vs ref':>13}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        jac = "fd" if r["jac_evals"] is None else str(r["jac_evals"])
        tag = " (agreement)" if r.get("agreement") else ""
        ratio = r.get("speedup_vs_reference")
        print(f"{r['engine']:<15}{r['method'] + tag:<34}{r['t_end']:>6g}"
              f"{r['wall_s_median']:>9.3f}{'' if ratio is None else f'{ratio:.1f}':>8}"
              f"{r['rhs_evals']:>9}{jac:>7}{r['max_abs_diff']:>13.2e}")


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """Run the benchmark, print the tables and write the JSON list of rows."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short horizons")
    ap.add_argument("--repeats", type=int, default=None,
                    help="runs per configuration (default: fast 5, python-control 3 on "
                         "Thevenin and 1 on the 9-bus)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    ap.add_argument("--pc-methods", default="BDF",
                    help="solve_ivp methods of the python-control engine")
    ap.add_argument("--pc-stochastic-s", type=float, default=2.0,
                    help="simulated seconds of the python-control stochastic run")
    args = ap.parse_args(argv)
    cases = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        ap.error(f"unknown case(s) {unknown}; accepted: {list(CASES)}")
    print(f"python {sys.version.split()[0]}, control {ct.__version__}, numpy "
          f"{np.__version__}, {platform.machine()}")
    rows: list[dict[str, Any]] = []
    for case in cases:
        rows += bench_case(case, args.quick, args.repeats, args.pc_methods.split(","),
                           args.pc_stochastic_s)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, default=float))
        print(f"wrote {args.json}")
    return rows


if __name__ == "__main__":
    main()
