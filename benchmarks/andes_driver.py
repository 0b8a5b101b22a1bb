"""Run one ANDES time-domain simulation of a PSS/E case and write its trajectories as JSON.

Run by the Python interpreter of a separate environment that has ANDES (GPL-3.0; never
imported by the toolkit)::

    /path/to/andes-venv/bin/python benchmarks/andes_driver.py --raw CASE.raw --dyr CASE.dyr \
        --event trip:gen=21,t=1 --tf 15 --out andes.json

It imports only ``andes``, ``numpy`` and the standard library.  Settings:

* loads: constant power in the power flow (``PQ.pq2z = 0``) and constant impedance in the
  time domain (``PQ.p2z = PQ.q2z = 1``);
* integration: ANDES's implicit trapezoidal rule with the fixed step ``--tstep`` (s) and the
  Newton tolerance ``--tol`` (pu);
* events: ``trip:gen=BUS[_ID],t=T`` toggles the synchronous machine at that bus off (ANDES
  ``Toggle``); ``fault:bus=B,r=R,x=X,t=T,clear=TC`` a shunt fault (ANDES ``Fault``, ``rf``,
  ``xf`` in pu on the system base).

The JSON holds ``andes_version``, ``argv``, ``settings``, ``timing_s`` (``import``, ``load``,
``pflow``, ``tds``, ``total``: wall times in this process), ``pflow`` (bus numbers, ``vm``
pu, ``va_deg``), ``t`` (s), ``omega`` (machine name -> per-unit speed) and ``v`` (bus number ->
voltage magnitude, pu).  Machine names follow the toolkit's rule: ``G<bus>``, or
``G<bus>_<id>`` where a bus has several units.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

T_START = time.perf_counter()


def _event(spec: str) -> tuple[str, dict[str, str]]:
    kind, _, rest = spec.partition(":")
    kv = dict(item.split("=", 1) for item in rest.replace(" ", "").split(",") if item)
    if kind.strip() not in ("trip", "fault"):
        raise SystemExit(f"andes_driver: error: event {spec!r}: kind must be trip or fault")
    return kind.strip(), kv


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--raw", required=True)
    ap.add_argument("--dyr", required=True)
    ap.add_argument("--event", action="append", default=[])
    ap.add_argument("--tf", type=float, default=15.0)
    ap.add_argument("--tstep", type=float, default=1 / 120)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--out", required=True)
    ap.add_argument("--no-trajectories", action="store_true",
                    help="time only: do not write t, omega, v")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    import andes
    import numpy as np
    andes.config_logger(stream_level=40)
    t_import = time.perf_counter() - t0

    t0 = time.perf_counter()
    ss = andes.load(args.raw, addfile=args.dyr, setup=False, no_output=True,
                    default_config=True)
    ss.PQ.config.pq2z = 0
    ss.PQ.config.p2p, ss.PQ.config.p2i, ss.PQ.config.p2z = 0.0, 0.0, 1.0
    ss.PQ.config.q2q, ss.PQ.config.q2i, ss.PQ.config.q2z = 0.0, 0.0, 1.0
    syn = [m for m in ("GENROU", "GENCLS", "GENSAL") if m in ss.models
           and ss.models[m].n > 0]
    # static generator of each machine -> (bus, id)
    static = {}
    for name in ("PV", "Slack"):
        mdl = ss.models[name]
        for i, idx in enumerate(mdl.idx.v):
            static[idx] = (int(mdl.bus.v[i]), str(mdl.subidx.v[i]) if hasattr(mdl, "subidx")
                           else "1")
    units = []   # (model, device index, bus, id)
    for m in syn:
        mdl = ss.models[m]
        for i, idx in enumerate(mdl.idx.v):
            bus, uid = static.get(mdl.gen.v[i], (int(mdl.bus.v[i]), "1"))
            units.append((m, idx, bus, uid))
    per_bus: dict[int, int] = {}
    for _, _, bus, _ in units:
        per_bus[bus] = per_bus.get(bus, 0) + 1

    def unit_name(bus: int, uid: str) -> str:
        return f"G{bus}" if per_bus[bus] == 1 else f"G{bus}_{uid}"

    names = {idx: unit_name(bus, uid) for _, idx, bus, uid in units}
    for spec in args.event:
        kind, kv = _event(spec)
        if kind == "trip":
            target = "G" + kv["gen"].lstrip("G")
            hits = [(m, idx) for m, idx, _, _ in units if names[idx] == target]
            if len(hits) != 1:
                raise SystemExit(f"andes_driver: error: event {spec!r}: no machine {target}")
            ss.add("Toggle", {"model": hits[0][0], "dev": hits[0][1], "t": float(kv["t"])})
        else:
            ss.add("Fault", {"bus": int(kv["bus"]), "tf": float(kv["t"]),
                             "tc": float(kv["clear"]), "rf": float(kv.get("r", 0.0)),
                             "xf": float(kv.get("x", 1e-4))})
    ss.setup()
    t_load = time.perf_counter() - t0

    t0 = time.perf_counter()
    ss.PFlow.config.tol = 1e-10
    ss.PFlow.run()
    t_pflow = time.perf_counter() - t0
    if not ss.PFlow.converged:
        raise SystemExit("andes_driver: error: the power flow did not converge")
    bus_ids = [int(b) for b in ss.Bus.idx.v]
    pflow = {"bus": bus_ids, "vm": [float(x) for x in ss.Bus.v.v],
             "va_deg": [float(np.degrees(x)) for x in ss.Bus.a.v]}

    t0 = time.perf_counter()
    ss.TDS.config.tf = args.tf
    ss.TDS.config.tstep = args.tstep
    ss.TDS.config.tol = args.tol
    ss.TDS.config.no_tqdm = 1
    ss.TDS.config.criteria = 0
    ss.TDS.run()
    t_tds = time.perf_counter() - t0

    out = {"andes_version": andes.__version__, "argv": sys.argv[1:],
           "settings": {"tf": args.tf, "tstep": args.tstep, "tol": args.tol,
                        "method": ss.TDS.config.method, "fixt": ss.TDS.config.fixt,
                        "loads": "constant power in the power flow, constant impedance in TDS",
                        "events": args.event},
           "timing_s": {"import": t_import, "load": t_load, "pflow": t_pflow, "tds": t_tds,
                        "total": time.perf_counter() - T_START},
           "tds_exit_code": int(getattr(ss, "exit_code", 0)),
           "pflow": pflow}
    if not args.no_trajectories:
        ts = ss.dae.ts
        t = np.asarray(ts.t)
        out["t"] = t.tolist()
        out["omega"] = {}
        for m, idx, _, _ in units:
            mdl = ss.models[m]
            k = mdl.idx.v.index(idx)
            out["omega"][names[idx]] = np.asarray(ts.x[:, mdl.omega.a[k]]).tolist()
        out["v"] = {str(b): np.asarray(ts.y[:, ss.Bus.v.a[i]]).tolist()
                    for i, b in enumerate(bus_ids)}
    with open(args.out, "w") as fh:
        json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main())
