"""Wall time of the design study's delay-gain maps, old and new root finding side by side.

One case per process::

    python benchmarks/bench_design_study.py [--case thevenin|wscc9] [--study] [--json OUT]

Prints one JSON object.  For each placement of the map (``remote``, ``aligned``,
``estimated_admittance``, ``reduced_law``) the gain family is built once (its
linearisations are timed apart: ``families_s``), then K*(tau) at the study's delays is
computed with

* ``full_bisection``: the full Chebyshev generator of size n(N+1) and bisection (the
  study's previous root finding, except for Newton's stop at the round-off level);
* ``reduced_bisection``: the generator on the history of the delayed signals only, size
  n + rN (the default);
* ``reduced_brent``: the same with Brent's method on Re of the rightmost root;

with the wall time, the number of rightmost-root evaluations, and the largest relative
difference of K* from ``full_bisection`` (``None`` = stable up to k_max in both).  The
9-bus case builds the ``aligned`` family only and times ``rightmost_root`` per
evaluation (the full generator is too slow for the whole map), with the map's cost
extrapolated from it and the Thevenin maps' 369 evaluations.  ``--study`` also times
``design_study()`` end to end.
"""

from __future__ import annotations

import os

# one BLAS thread: threads spinning on shared cores distort every eigenvalue timing
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

TAUS = (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1)
VARIANTS = {"full_bisection": (False, "bisection"), "reduced_bisection": (True, "bisection"),
            "reduced_brent": (True, "brent")}


def _families(plant_factory, names):
    from etadesign.analysis.delay_gain import gain_family
    from etadesign.studies import MAP_PLACEMENTS, eta_loop_factory

    fams = {}
    for name in names:
        pl = MAP_PLACEMENTS[name]
        make = eta_loop_factory(plant_factory=plant_factory, law=pl.law)
        fams[name] = gain_family(make, list(pl.signals), destinations=None
                                 if pl.destinations is None else list(pl.destinations))
    return fams


def _counting():
    """Count rightmost_root calls made by stable_gain_limit."""
    from etadesign.analysis import delay_gain

    calls = [0]
    original = delay_gain.rightmost_root

    def counted(*a, **kw):
        calls[0] += 1
        return original(*a, **kw)
    delay_gain.rightmost_root = counted
    return calls


def _rel(a, b):
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)):
        return None if (a is None or not np.isfinite(a)) == (b is None or not np.isfinite(b)) \
            else float("inf")
    return abs(a - b) / abs(b) if b else abs(a - b)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("thevenin", "wscc9"), default="thevenin")
    ap.add_argument("--study", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")

    from etadesign.analysis import delay_gain
    from etadesign.plants import thevenin_plant, wscc9_plant

    factory = thevenin_plant if args.case == "thevenin" else wscc9_plant
    out: dict = {"case": args.case, "taus_s": list(TAUS)}
    t = time.perf_counter()
    from etadesign.studies import MAP_PLACEMENTS

    fams = _families(factory, list(MAP_PLACEMENTS) if args.case == "thevenin" else ["aligned"])
    out["families_s"] = time.perf_counter() - t
    out["n_states"] = int(next(iter(fams.values())).A0[0].shape[0])
    out["delayed_rank"] = {k: int(np.linalg.matrix_rank(f.at(1.0)[1])) for k, f in fams.items()}
    calls = _counting()
    if args.case == "thevenin":
        res: dict = {}
        for var, (reduced, method) in VARIANTS.items():
            t, c0 = time.perf_counter(), calls[0]
            ks = {name: [delay_gain.stable_gain_limit(f, tau, k_max=5.0, rtol=1e-2,
                                                      method=method, reduced=reduced)
                         for tau in TAUS] for name, f in fams.items()}
            res[var] = {"wall_s": time.perf_counter() - t, "evaluations": calls[0] - c0,
                        "k_star": {k: [None if not np.isfinite(x) else x for x in v]
                                   for k, v in ks.items()}}
        ref = res["full_bisection"]["k_star"]
        for r in res.values():
            diffs = [_rel(a, b) for name in ref
                     for a, b in zip(r["k_star"][name], ref[name], strict=True)]
            r["max_rel_diff_k_star"] = max((d for d in diffs if d is not None), default=0.0)
            r["speed_up"] = res["full_bisection"]["wall_s"] / r["wall_s"]
        out["maps"] = res
    else:
        fam = fams["aligned"]
        per = {}
        for reduced in (True, False):
            t = time.perf_counter()
            roots = [delay_gain.rightmost_root(*fam.at(K), 0.05, reduced=reduced)
                     for K in (0.02, 0.2)]
            per["reduced" if reduced else "full"] = {
                "per_evaluation_s": (time.perf_counter() - t) / 2,
                "roots": [[r.real, r.imag] for r in roots]}
        out["rightmost_root"] = per
        n_eval = 369       # the Thevenin maps' evaluations (4 placements, 7 delays)
        out["map_estimate_s"] = {k: v["per_evaluation_s"] * n_eval for k, v in per.items()}
    if args.study:
        from etadesign.studies import design_study

        t = time.perf_counter()
        design_study(plant_factory=factory)
        out["design_study_s"] = time.perf_counter() - t
    text = json.dumps(out, indent=1)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
