"""The full noisy-load study: controls x noise speeds x seeds, 100 s at 1 ms each.

Writes ``OUT/noise_study.json`` (:meth:`etadesign.studies.noise.NoiseStudyResult.to_dict`)
and, with the report renderer, ``OUT/noise.md`` and ``OUT/wscc9_noise_envelopes.png``.
Points already in ``OUT/store`` are not run again.  Prints each loop's linear stability at
its equilibrium (a linearly unstable loop's statistics are not stationary; the report
withholds them) and the ``eta_pll`` loop's stability crossings.

Usage::

    python scripts/noise_study.py [--out DIR] [--seeds N] [--t-final S]
                                  [--speeds 0,0.5,...] [--scheduler serial|local|ADDRESS]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from etadesign.studies.noise import NOISE_SPEEDS, noise_study

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="noise_study", help="output folder")
    ap.add_argument("--seeds", type=int, default=5, help="seeds per point (>= 1)")
    ap.add_argument("--t-final", type=float, default=100.0, help="horizon (s)")
    ap.add_argument("--speeds", default=",".join(f"{s:g}" for s in NOISE_SPEEDS),
                    help="noise speeds (1/s), comma-separated")
    ap.add_argument("--scheduler", default="serial",
                    help="serial, local (a dask cluster of this machine) or an address")
    args = ap.parse_args(argv)
    try:
        speeds = [float(s) for s in args.speeds.split(",")]
    except ValueError:
        ap.error(f"argument --speeds: {args.speeds!r} is not a comma-separated list of numbers")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    sched = None if args.scheduler == "local" else args.scheduler
    try:
        res = noise_study(speeds=speeds, seeds=args.seeds, t_final=args.t_final,
                          store=out / "store", scheduler=sched, progress=True)
    except (TypeError, ValueError) as exc:
        print(f"noise_study: error: {exc}", file=sys.stderr)
        return 2
    (out / "noise_study.json").write_text(json.dumps(res.to_dict(), indent=1))
    for control, stab in res.stability.items():
        print(f"{control}: {stab['stability_text']}")
    for b in res.boundaries:
        print(f"{b['control']}: stable {b['stable_side']} {b['parameter']} = "
              f"{b['value']:.4g} (bisected in [{b['bracket'][0]:g}, {b['bracket'][1]:g}])")
    try:
        from etadesign.report.noise import write_noise_report
    except ImportError:                       # the renderer is optional here
        return 0
    write_noise_report(res.to_dict(), out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
