"""Wall time of linearising the eta closed loops: exact (compiled) against central differences.

One case per process (the compiled engine's cost depends on what the process has loaded)::

    python benchmarks/bench_linearise.py --case thevenin|wscc9 [--study] [--json OUT.json]

Prints one JSON object: the wall and CPU time of the first and of a repeated
``jacobians`` call with each method, the compile statistics of the exact one
(``cache``: hit or miss in ``$ETADESIGN_CACHE_DIR``), and the largest relative
change of the mode table's eigenvalues (the structural zero modes, |s| < 1e-3,
excluded).  ``--study`` also times the linearisations of the design study
(one closed loop, the loops opened at the eta current for K = 0.2 and 1, and
the delayed models of the two placements at K = 0, 1 and 0.5: nine models).
Run it with an empty cache directory for the cold figures, and again for the
warm ones; delete ``<cache>/fused`` only for a cold model with the kernels
already compiled.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("thevenin", "wscc9"), default="thevenin")
    ap.add_argument("--study", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from etadesign.analysis.linear import delayed_model, jacobians, open_loop_at
    from etadesign.analysis.modes import mode_table
    from etadesign.fast.cache import cache_dir
    from etadesign.plants import wscc9_plant
    from etadesign.studies import DELAY_PLACEMENTS, ETA_CURRENT, eta_loop_factory

    make = eta_loop_factory(**({"plant_factory": wscc9_plant} if args.case == "wscc9" else {}))
    cl = make(1.0)
    row: dict = {"case": args.case, "nstates": cl.nstates, "noutputs": cl.noutputs,
                 "cache_dir": str(cache_dir())}
    res = {}
    for method in ("central-difference", "exact"):
        J, w1, c1 = _timed(lambda m=method: jacobians(cl, method=m))
        _, w2, c2 = _timed(lambda m=method: jacobians(cl, method=m))
        res[method] = J
        row[method] = {"first_wall_s": w1, "first_cpu_s": c1, "repeat_wall_s": w2,
                       "repeat_cpu_s": c2}

    def eig(A):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lam = np.array([m.eigenvalue for m in mode_table(A)])
        return lam[np.abs(lam) > 1e-3]

    ex, cd = eig(res["exact"][0]), eig(res["central-difference"][0])
    d = [np.min(np.abs(cd - lam)) / abs(lam) for lam in ex]
    row["modes"] = {"n": int(ex.size), "max_rel_eig_change": float(max(d)),
                    "median_rel_eig_change": float(np.median(d))}
    if args.study:
        loops = {K: make(K) for K in (0.0, 0.2, 0.5, 1.0)}     # built once, not timed
        for method in ("central-difference", "exact"):
            def study(m=method):
                jacobians(loops[1.0], method=m)
                for K in (0.2, 1.0):
                    open_loop_at(loops[K], ETA_CURRENT).matrices(method=m)
                for signals, dests in DELAY_PLACEMENTS.values():
                    for K in (0.0, 1.0, 0.5):
                        delayed_model(loops[K], signals, 0.0, destinations=dests, method=m)
            _, w, c = _timed(study)
            row[f"study_{method}"] = {"wall_s": w, "cpu_s": c}
    text = json.dumps(row, indent=1)
    print(text)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
