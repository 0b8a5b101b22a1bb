"""ANDES's small-signal eigenvalues of a PSS/E case, the band modes as JSON.

Run by the Python interpreter of a separate environment that has ANDES 2.0.0 (GPL-3.0;
never imported by the toolkit)::

    /path/to/andes-venv/bin/python tests/data/andes/andes_eig.py --raw ieee39.raw \
        --dyr etadesign/cases/data/ieee39.dyr --out tests/data/andes/ieee39_eig.json

Settings as ``benchmarks/andes_driver.py``: constant power in the power flow, constant
impedance in the time domain (``PQ.p2z = PQ.q2z = 1``); the system initialised for the time
domain (``TDS.init``), then ``EIG.run``; the power flow solved to ``--pflow-tol`` (1e-11 pu;
ANDES's own default is 1e-6).  The JSON holds ``andes_version``, ``argv``, the oscillatory
eigenvalues with 0.1 <= f <= 3 Hz and damping <= 0.7 (``re``, ``im``, ``f_hz``, ``zeta``),
and for each the participation summed per machine (``G<bus>``), from ANDES's
``EIG.pfactors`` (rows modes, columns states, rounded by ANDES to 5 decimals).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--raw", required=True)
    ap.add_argument("--dyr", required=True)
    ap.add_argument("--band", default="0.1,3")
    ap.add_argument("--pflow-tol", type=float, default=1e-11,
                    help="ANDES power-flow tolerance (its default is 1e-6 pu)")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    import andes

    andes.config_logger(stream_level=40)
    ss = andes.load(args.raw, addfile=args.dyr, setup=False, no_output=True,
                    default_config=True)
    ss.PQ.config.pq2z = 0
    ss.PQ.config.p2p, ss.PQ.config.p2i, ss.PQ.config.p2z = 0.0, 0.0, 1.0
    ss.PQ.config.q2q, ss.PQ.config.q2i, ss.PQ.config.q2z = 0.0, 0.0, 1.0
    ss.setup()
    ss.PFlow.config.tol = args.pflow_tol
    ss.PFlow.run()
    ss.TDS.init()
    ss.EIG.run()
    mu = np.asarray(ss.EIG.mu)
    pf = np.asarray(ss.EIG.pfactors)          # modes x states (ANDES rounds them to 1e-5)
    names = list(ss.dae.x_name)
    lo, hi = (float(v) for v in args.band.split(","))
    # machine of each state: the generator model's bus
    owner = {}
    for m in ("GENROU", "GENCLS", "GENSAL"):
        if m in ss.models and ss.models[m].n:
            mdl = ss.models[m]
            for var in mdl.states.values():
                for i, a in enumerate(var.a):
                    owner[int(a)] = f"G{int(mdl.bus.v[i])}"
    modes = []
    for j, lam in enumerate(mu):
        f = abs(lam.imag) / (2 * np.pi)
        if lam.imag <= 0 or not lo <= f <= hi or abs(lam) < 1e-3 or -lam.real / abs(lam) > 0.7:
            continue
        p = np.abs(pf[j, :])
        p = p / p.sum()
        by = {}
        for k, pk in enumerate(p):
            g = owner.get(k, "other")
            by[g] = by.get(g, 0.0) + float(pk)
        modes.append({"re": float(lam.real), "im": float(lam.imag), "f_hz": f,
                      "zeta": float(-lam.real / abs(lam)),
                      "participation": dict(sorted(by.items(), key=lambda kv: -kv[1]))})
    out = {"andes_version": andes.__version__, "argv": sys.argv[1:], "n_states": len(names),
           "modes": sorted(modes, key=lambda m: m["f_hz"])}
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
