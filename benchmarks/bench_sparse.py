"""Benchmark: the algebraic solve of the compiled engine, dense against sparse factors, vs size.

Two parts, both on nodal networks (z = (Re V, Im V) of every bus, dh/dz with the pattern of
the bus admittance matrix in 2 x 2 blocks, 4-6 nonzeros a row):

* ``factor`` rows: H_z of a random meshed network (``tests/fast/nodal_ladder.py``,
  ``nodal_matrix``) for nz = 2 x buses, the kernels of :mod:`etadesign.fast.kernels` alone:
  one factorisation and one solve with the dense factors (LU with partial pivoting over the
  pivot rows' nonzeros) and with the sparse ones (static order, numeric only), the choice of
  the sparse order (SuperLU + the symbolic fill, once) and the stored factor entries;
* ``model`` rows: the synthetic nodal ladder with machines (``tests/fast/nodal_ladder.py``)
  compiled by :func:`etadesign.fast.compile_system` (cached on disk: a second run loads it),
  then per Newton step (residual tape, H_z tape, factorisation, solve: the solve of a 5 %
  voltage perturbation divided by its iterations), per right-hand side at a point 1e-6 away
  from the last solution (chord steps on the kept factors, what an integrator step costs) and
  per exact Jacobian, on dense and on sparse factors.

The crossover (``SPARSE_NZ_MIN`` in :mod:`etadesign.fast.sparse_lu`) is where the sparse Newton
step becomes cheaper; the exponent of each sparse cost is the slope of a least-squares fit of
log(cost) on log(nz) over the rows with nz >= 200 (target ~1: linear in the buses).  Times are
medians of ``--repeats`` timings of loops of at least 20 ms, CPU time of this process.

Usage::

    python benchmarks/bench_sparse.py [--buses 5,10,...] [--model-buses 10,20,...]
                                      [--repeats N] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from etadesign.fast import compile_system, sparse_lu
from etadesign.fast import kernels as kn

LADDER = Path(__file__).resolve().parent.parent / "tests" / "fast" / "nodal_ladder.py"
FACTOR_BUSES = (5, 10, 15, 20, 25, 30, 40, 50, 100, 200, 500, 1000, 2000, 5000)
MODEL_BUSES = (10, 15, 20, 25, 30, 40, 60, 100, 200, 500, 1000, 2000)
DENSE_MAX_NZ = 2000          # dense factors above this are not timed (O(nz^3), 32 MB at 2000)


def _ladder_module() -> Any:
    spec = importlib.util.spec_from_file_location("nodal_ladder", LADDER)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod                 # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def _time(fn, repeats: int) -> float:
    """Median CPU seconds per call over ``repeats`` loops of >= 20 ms each."""
    fn()
    t0 = time.process_time()
    fn()
    one = max(time.process_time() - t0, 1e-7)
    loops = max(1, int(0.02 / one))
    out = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(loops):
            fn()
        out.append((time.process_time() - t0) / loops)
    return statistics.median(out)


def _factor_times(A: Any, kind: str, repeats: int) -> dict[str, Any]:
    """One factorisation and one solve of H_z = A on ``kind`` factors."""
    row: dict[str, Any] = {}
    if kind == "sparse":
        fac = sparse_lu.sparse_factors(A)
        t0 = time.process_time()
        assert sparse_lu.analyse(fac, A, A.data)
        row["sparse_order_s"] = time.process_time() - t0
    else:
        fac = sparse_lu.dense_factors(A)
    vals = A.data.copy()
    x = np.ones(A.shape[0])
    row[f"{kind}_factor_s"] = _time(
        lambda: kn.fac_factor(vals, fac.S, fac.LU, fac.piv, fac.fst), repeats)
    assert fac.fst[1] == kn.FAC_OK
    row[f"{kind}_solve_s"] = _time(lambda: kn.fac_solve(fac.S, fac.LU, fac.piv, x), repeats)
    row[f"{kind}_nnz_lu"] = int(fac.nnz_lu)
    return row


def bench_factor(buses: list[int], repeats: int) -> list[dict[str, Any]]:
    lad = _ladder_module()
    rows = []
    for nb in buses:
        A = lad.nodal_matrix(nb, seed=nb)
        nz = A.shape[0]
        row: dict[str, Any] = {"case": "factor", "n_bus": nb, "nz": nz, "nnz_hz": int(A.nnz)}
        for kind in ["sparse"] + (["dense"] if nz <= DENSE_MAX_NZ else []):
            row.update(_factor_times(A, kind, repeats))
        rows.append(row)
        print(f"factor nz={nz:6d}  sparse factor {row['sparse_factor_s'] * 1e6:9.1f} us  solve "
              f"{row['sparse_solve_s'] * 1e6:8.1f} us  order {row['sparse_order_s'] * 1e3:7.2f} ms"
              f"  nnz(LU) {row['sparse_nnz_lu']:8d}" + (
                  f"   dense factor {row['dense_factor_s'] * 1e6:10.1f} us  solve "
                  f"{row['dense_solve_s'] * 1e6:8.1f} us" if "dense_factor_s" in row else ""),
              flush=True)
    return rows


def _model_times(fs: Any, x: np.ndarray, u: np.ndarray, kind: str, repeats: int
                 ) -> dict[str, Any]:
    """Per Newton step, per right-hand side and per Jacobian on ``kind`` factors."""
    alg = fs.algebraic
    alg.set_lu(kind)
    alg.seed(alg.z_start)
    fs.rhs(x, u)
    if alg.w[alg.ok_idx] != 1.0:
        raise RuntimeError(f"{kind}: no network solution")
    rng = np.random.default_rng(0)
    o, nz = alg.z_off, alg.nz
    z_sol = alg.w[o:o + nz].copy()
    pert = z_sol * (1 + 0.05 * rng.standard_normal(nz))
    its: list[int] = []

    def newton() -> None:
        alg.fac.fst[0] = 0                       # no chord steps: Newton only
        alg.w[o:o + nz] = pert
        i0 = alg.iterations
        alg.solve(x, u)
        its.append(alg.iterations - i0)

    t_solve = _time(newton, repeats)
    row: dict[str, Any] = {f"{kind}_newton_iterations": statistics.median(its),
                           f"{kind}_newton_step_s": t_solve / max(statistics.median(its), 1)}
    alg.seed(z_sol)
    fs.rhs(x, u)
    xs = [x + 1e-6 * rng.standard_normal(fs.nx) for _ in range(16)]
    k = [0]

    def rhs() -> None:
        fs.rhs(xs[k[0] % 16], u)
        k[0] += 1

    row[f"{kind}_rhs_s"] = _time(rhs, repeats)
    row[f"{kind}_jac_s"] = _time(lambda: fs.jac_x(x, u), max(1, repeats // 2))
    st = alg.solver_stats()
    row[f"{kind}_nnz_lu"] = st["nnz_lu"]
    row[f"{kind}_reorders"] = st["reorders"]
    row[f"{kind}_splu_solves"] = st["splu_solves"]
    return row


def bench_model(buses: list[int], repeats: int) -> list[dict[str, Any]]:
    lad = _ladder_module()
    rows = []
    for nb in buses:
        data = lad.ladder(nb)
        t0 = time.perf_counter()
        fs = compile_system(lad.ladder_system(data))
        t_compile = time.perf_counter() - t0
        alg = fs.algebraic
        x, u = data.x0(seed=1), np.array([0.05, 0.0])
        row: dict[str, Any] = {"case": "model", "n_bus": nb, "nz": alg.nz, "nx": fs.nx,
                               "nnz_hz": int(alg.hz_pattern.nnz), "compile_s": t_compile,
                               "compile_cache": fs.stats.cache,
                               "nnz_jac_x": int(fs.jac_pattern_x.nnz)}
        for kind in ["sparse"] + (["dense"] if alg.nz <= DENSE_MAX_NZ else []):
            row.update(_model_times(fs, x, u, kind, repeats))
        alg.set_lu("auto")
        rows.append(row)
        print(f"model  nz={alg.nz:6d} nx={fs.nx:5d}  compile {t_compile:7.1f} s "
              f"({fs.stats.cache})  sparse: Newton step "
              f"{row['sparse_newton_step_s'] * 1e6:9.1f} us, rhs {row['sparse_rhs_s'] * 1e6:8.1f}"
              f" us, jac {row['sparse_jac_s'] * 1e3:8.2f} ms" + (
                  f"   dense: Newton step {row['dense_newton_step_s'] * 1e6:9.1f} us, rhs "
                  f"{row['dense_rhs_s'] * 1e6:8.1f} us, jac {row['dense_jac_s'] * 1e3:8.2f} ms"
                  if "dense_rhs_s" in row else ""), flush=True)
    return rows


def exponents(rows: list[dict[str, Any]], nz_min: int = 200) -> list[dict[str, Any]]:
    """Slopes of log(cost) on log(nz) over the rows with nz >= nz_min, per case and cost."""
    out = []
    for case in ("factor", "model"):
        sub = [r for r in rows if r["case"] == case and r["nz"] >= nz_min]
        if len(sub) < 2:
            continue
        keys = sorted({k for r in sub for k in r if k.endswith("_s") and k.startswith(
            ("sparse_", "dense_")) and k != "sparse_order_s"} | {"sparse_order_s"})
        for key in keys:
            pts = [(r["nz"], r[key]) for r in sub if key in r and r[key] > 0]
            if len(pts) < 2:
                continue
            nz, t = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
            slope = float(np.polyfit(nz, t, 1)[0])
            out.append({"case": f"{case}_exponent", "cost": key, "exponent": slope,
                        "nz_range": [int(min(p[0] for p in pts)), int(max(p[0] for p in pts))]})
            print(f"exponent {case:6s} {key:24s} {slope:5.2f} (nz {out[-1]['nz_range']})")
    return out


def crossover(rows: list[dict[str, Any]], key: str) -> dict[str, Any] | None:
    """The smallest nz from which the sparse cost ``key`` stays below the dense one."""
    sub = sorted((r for r in rows if f"dense_{key}" in r and f"sparse_{key}" in r),
                 key=lambda r: r["nz"])
    if not sub:
        return None
    cheaper = [r[f"sparse_{key}"] < r[f"dense_{key}"] for r in sub]
    first = next((i for i in range(len(sub)) if all(cheaper[i:])), None)
    res = {"case": "crossover", "cost": key, "rows": sub[0]["case"],
           "nz": sub[first]["nz"] if first is not None else None,
           "below": sub[first - 1]["nz"] if first else None}
    print(f"crossover ({sub[0]['case']}, {key}): sparse cheaper from nz = {res['nz']} "
          f"(dense cheaper at nz = {res['below']})")
    return res


def _ints(text: str) -> list[int]:
    vals = [int(v) for v in text.split(",") if v.strip()]
    if not vals or min(vals) < 4:
        raise argparse.ArgumentTypeError(f"bus counts {text!r}: integers >= 4")
    return vals


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buses", type=_ints, default=list(FACTOR_BUSES),
                    help="bus counts of the factor rows (comma separated)")
    ap.add_argument("--model-buses", type=_ints, default=list(MODEL_BUSES),
                    help="bus counts of the compiled-ladder rows (compilation is symbolic: "
                         "minutes from a few hundred buses on; cached afterwards)")
    ap.add_argument("--no-model", action="store_true", help="the factor rows only")
    ap.add_argument("--repeats", type=int, default=5, help="timings per figure (>= 1)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    rows = bench_factor(args.buses, args.repeats)
    if not args.no_model:
        rows += bench_model(args.model_buses, args.repeats)
    extra = exponents(rows)
    for case, key in (("factor", "factor_s"), ("model", "newton_step_s"), ("model", "rhs_s")):
        c = crossover([r for r in rows if r["case"] == case], key)
        if c is not None:
            extra.append(c)
    meta = {"python": sys.version.split()[0], "machine": platform.machine(),
            "sparse_nz_min": sparse_lu.SPARSE_NZ_MIN, "pivot_tol": kn.PIVOT_TOL}
    rows = [{**r, **meta} for r in rows + extra]
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, default=float))
        print(f"wrote {args.json}")
    return rows


if __name__ == "__main__":
    main()
