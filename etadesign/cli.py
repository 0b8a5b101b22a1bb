"""The ``etadesign`` command."""

from __future__ import annotations

import argparse
import sys

__all__ = ["main"]


def _report(args: argparse.Namespace) -> int:
    from etadesign.report import write_report

    data = write_report(args.out, case=args.case, t_final=args.tf, t_mu=args.t_mu,
                        progress=not args.quiet)
    from etadesign.report import _markdown
    print(_markdown(data["comparison"], args.t_mu))
    print(f"\nreport written to {args.out}/ (report.md, report.json, comparison.png, "
          "comparison.csv)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``etadesign`` console command."""
    parser = argparse.ArgumentParser(prog="etadesign", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    rep = sub.add_parser("report", help="run the design study and write the report")
    rep.add_argument("--case", default="thevenin", choices=["thevenin"])
    rep.add_argument("--out", default="report", help="output folder (default: report)")
    rep.add_argument("--tf", type=float, default=30.0, help="simulation horizon (s)")
    rep.add_argument("--t-mu", type=float, default=5.0, help="time at which mu is read (s)")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.set_defaults(func=_report)
    args = parser.parse_args(argv)
    if args.command is None:
        args = parser.parse_args(["report", *(argv or [])])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
