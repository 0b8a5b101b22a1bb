"""The ``etadesign`` command."""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _report(args: argparse.Namespace) -> int:
    from etadesign.report import write_report

    kw = {}
    if args.taus:
        kw["taus"] = tuple(float(t) * 1e-3 for t in args.taus.split(","))
    data = write_report(args.out, case=args.case, t_final=args.tf, t_mu=args.t_mu,
                        analysis=not args.no_analysis, progress=not args.quiet, **kw)
    from etadesign.report import _markdown
    print(_markdown(data["comparison"], args.t_mu))
    print(f"\nreport written to {args.out}/ (report.md, report.html, report.json, "
          f"{', '.join(data['figures'])}, comparison.csv)")
    return 0


def _powerflow(args: argparse.Namespace) -> int:
    import json

    from etadesign.cases import wscc9
    from etadesign.network import power_flow_to_dict, solve_power_flow

    if args.case != "wscc9":
        raise SystemExit(f"etadesign powerflow: unknown case {args.case!r}; accepted: wscc9")
    res = power_flow_to_dict(solve_power_flow(wscc9(original=args.original)))
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for b in res["buses"]:
            print(f"bus {b['bus']}: |V| = {b['vm_pu']:.4f} pu, angle = {b['va_deg']:8.3f} deg")
        for g in res["generators"]:
            print(f"{g['name']}: P = {g['p_pu']:.4f} pu, Q = {g['q_pu']:.4f} pu")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    import json

    from etadesign.export import write_result_csv
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import wscc9_plant
    from etadesign.scenario import Scenario, parse_event
    from etadesign.simulate import simulate

    if args.case != "wscc9":
        raise SystemExit(f"etadesign simulate: unknown case {args.case!r}; accepted: wscc9")
    control = "none" if args.original else args.control
    plant = wscc9_plant(original=args.original,
                        control_source="voltage" if control == "regfm_a1" else "current",
                        machine=args.machine, exciters=False if args.no_exciters else None,
                        governors=not args.no_governors, agc=False if args.no_agc else None,
                        frame=args.frame)
    cl = build_closed_loop(plant, IBRConfig(control=control))
    events = [ev for spec in (args.event or []) for ev in parse_event(spec)]
    resp = simulate(cl, Scenario(events=events, t_final=args.tf, name="cli"),
                    engine=args.engine)
    out = write_result_csv(resp, f"{args.out}/result.csv")
    meta = {"case": "wscc9", "original": args.original, "control": control,
            "machine": args.machine, "exciters": not args.no_exciters,
            "governors": not args.no_governors, "agc": not args.no_agc,
            "frame": args.frame, "events": resp.events, "t_final_s": args.tf,
            "engine": resp.engine, "solver": resp.method, "wall_time_s": resp.wall_time,
            "equilibrium_residual": cl.residual}
    (out.parent / "run.json").write_text(json.dumps(meta, indent=2) + "\n")
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    print(f"{control} on wscc9 ({args.machine}), {len(events)} event(s), {args.tf:g} s: "
          f"mu = {y['mu'][-1]:.4g} (exact), {y.get('mu_meas', [float('nan')])[-1]:.4g} "
          f"(measured); {resp.wall_time:.1f} s wall; written {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``etadesign`` console command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["verify"]:
        from etadesign.symbolic import verify_main

        return verify_main(argv[1:])
    parser = argparse.ArgumentParser(prog="etadesign", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    rep = sub.add_parser("report", help="run the design study and write the report")
    rep.add_argument("--case", default="thevenin", choices=["thevenin", "wscc9"])
    rep.add_argument("--out", default="report", help="output folder (default: report)")
    rep.add_argument("--tf", type=float, default=30.0, help="simulation horizon (s)")
    rep.add_argument("--t-mu", type=float, default=5.0, help="time at which mu is read (s)")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.add_argument("--no-analysis", action="store_true",
                     help="only the time-domain comparison (no modes, margins, delay-gain map)")
    rep.add_argument("--taus", default=None,
                     help="delays of the delay-gain map in ms, comma-separated "
                          "(default 0,5,10,20,50,100)")
    rep.set_defaults(func=_report)
    pf = sub.add_parser("powerflow", help="Newton-Raphson power flow of a case")
    pf.add_argument("--case", default="wscc9")
    pf.add_argument("--original", action="store_true", help="the all-machine original system")
    pf.add_argument("--json", action="store_true", help="print JSON")
    pf.set_defaults(func=_powerflow)
    sim = sub.add_parser("simulate", help="simulate a network case through events")
    sim.add_argument("--case", default="wscc9")
    sim.add_argument("--original", action="store_true", help="the all-machine original system")
    sim.add_argument("--machine", default="two-axis", choices=["classical", "two-axis"])
    sim.add_argument("--no-exciters", action="store_true")
    sim.add_argument("--no-governors", action="store_true")
    sim.add_argument("--no-agc", action="store_true")
    sim.add_argument("--control", default="eta", choices=["standard", "regfm_a1", "eta"])
    sim.add_argument("--frame", default="voltage", choices=["voltage", "fixed"],
                     help="IBR synchronisation frame (ideal PLL, or fixed at the initial angle)")
    sim.add_argument("--event", action="append", metavar="SPEC", nargs="+",
                     help="load:bus=5,scale=1.2,t=1 | load:bus=5,dp=0.504,t=1 | "
                          "fault:bus=7,r=0.03,x=0.3,t=1,clear=1.2 | trip:branch=5-7,t=1 | "
                          "trip:gen=G3,t=1")
    sim.add_argument("--tf", type=float, default=30.0, help="final time (s)")
    sim.add_argument("--engine", default="fast", choices=["fast", "python-control"],
                     help="compiled engine (default) or python-control's reference")
    sim.add_argument("--out", required=True, help="output folder (result.csv, run.json)")
    sim.set_defaults(func=_simulate)
    sub.add_parser("verify", help="symbolic verification of the derivations "
                   "(etadesign verify [--json FILE])")
    args = parser.parse_args(argv)
    if getattr(args, "event", None):
        args.event = [spec for group in args.event for spec in group]
    if args.command is None:
        args = parser.parse_args(["report", *argv])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
