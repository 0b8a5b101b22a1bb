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


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``etadesign`` console command."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["verify"]:
        from etadesign.symbolic import verify_main

        return verify_main(argv[1:])
    parser = argparse.ArgumentParser(prog="etadesign", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    rep = sub.add_parser("report", help="run the design study and write the report")
    rep.add_argument("--case", default="thevenin", choices=["thevenin"])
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
    sub.add_parser("verify", help="symbolic verification of the derivations "
                   "(etadesign verify [--json FILE])")
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["report", *argv])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
