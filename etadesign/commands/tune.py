"""``etadesign tune --case thevenin|wscc9 [requirements] --out DIR``: tune the eta loop.

Registered by :func:`etadesign.cli.build_parser` (:func:`add_tune_parser`).  Every mistake
(an option out of range, a requirement the case cannot have, an unwritable ``--out``) is
one line on stderr, ``etadesign tune: error: ...``, exit code 2, before any model is built
(the operating-point check of ``--i-max`` needs the plant, built in well under a second).
Writes DIR/tune.json (``params``, ``requirements``, ``objective``, ``verified``), DIR/tune.md,
DIR/tune_record.json (every start, the verification runs, the Pareto samples) and
DIR/pareto.png (mu against damping and against the tolerated delay).  Exit code 0 when
the tuned loop is verified, 1 when no candidate met every requirement (the files are
written either way and say which requirement failed).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_tune_parser", "tune_command"]


def _number(what: str, low: float, high: float = math.inf, *, low_open: bool = True):
    accepted = f"{'(' if low_open else '['}{low:g}, {high:g}{']' if math.isfinite(high) else ')'}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
        if not ok:
            raise argparse.ArgumentTypeError(f"{text!r} is outside the accepted range "
                                             f"{accepted} ({what})")
        return v

    return parse


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is outside the accepted range [1, inf)")
    return v


def _band(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LOW,HIGH in Hz, e.g. 0.1,1.5"
                                         ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise argparse.ArgumentTypeError(f"{text!r}: accepted 0 <= LOW < HIGH, finite (Hz)")
    return lo, hi


def _corner(text: str) -> tuple[str, tuple[float, float]]:
    name, sep, rng = text.partition("=")
    try:
        lo, hi = (float(p) for p in rng.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=LOW,HIGH, e.g. "
                                         "Y_mag_error=-0.05,0.05") from None
    if not sep or not name.strip() or not (math.isfinite(lo) and math.isfinite(hi)
                                           and lo <= hi):
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=LOW,HIGH with finite "
                                         "LOW <= HIGH")
    return name.strip(), (lo, hi)


def add_tune_parser(sub: Any, formatter_class: Any = None) -> argparse.ArgumentParser:
    """Add the ``tune`` subcommand to ``sub`` (an argparse subparsers action)."""
    from etadesign.design.requirements import PLACEMENTS
    from etadesign.design.tune import DEFAULT_BOUNDS, OBJECTIVES, TUNED_DEFAULT

    kw = {"formatter_class": formatter_class} if formatter_class else {}
    tp = sub.add_parser(
        "tune", help="tune the eta loop (K_eta, T_wo, K_wu, ...) against requirements",
        description="Choose the eta loop's parameters to minimise mu of the IBR bus in the "
                    "load step subject to the requirements; every candidate is checked in "
                    "the time domain and the result verified again from a fresh loop. "
                    "Writes DIR/tune.json, DIR/tune.md, DIR/tune_record.json and "
                    "DIR/pareto.png; exit 1 when no candidate meets every requirement.", **kw)
    tp.add_argument("--case", required=True, choices=["thevenin", "wscc9"],
                    help="plant of the eta loop")
    tp.add_argument("--zeta-min", type=_number("damping ratio", 0.0, 0.99, low_open=False),
                    default=None, metavar="Z",
                    help="minimum damping ratio of every electromechanical mode (0.1-3 Hz), "
                         "e.g. 0.05")
    tp.add_argument("--em-band", type=_band, default=None, metavar="LOW,HIGH",
                    help="band of the electromechanical modes --zeta-min applies to (Hz; "
                         "default 0.1,3)")
    tp.add_argument("--damping-with-delay", action="store_true",
                    help="--zeta-min applies to the delayed loop's roots at --delay-margin too")
    tp.add_argument("--delay-margin", type=_number("s", 0.0, 1.0), default=None, metavar="S",
                    help="delay (s) the loop must tolerate in --placement")
    tp.add_argument("--placement", choices=list(PLACEMENTS), default=None,
                    help="where the delay acts (needs --delay-margin; default remote)")
    tp.add_argument("--gain-margin", type=_number("factor", 1.0, 100.0), default=None,
                    metavar="G", help="gain margin of the eta path (factor > 1)")
    tp.add_argument("--i-max", type=_number("pu", 0.0), default=None, metavar="I",
                    help="current limit (pu): the limiter's limit, and the peak current "
                         "through the load step must stay within it")
    tp.add_argument("--corner", action="append", type=_corner, default=None,
                    metavar="NAME=LOW,HIGH",
                    help="stable at every corner of this parameter range (repeatable; a "
                         "run-time parameter of the loop or Y_mag_error, Y_angle_error_deg, "
                         "omega_bias, estimator_T_m)")
    tp.add_argument("--params", default=",".join(TUNED_DEFAULT), metavar="NAME,NAME,...",
                    help=f"tuned parameters, comma-separated, of {sorted(DEFAULT_BOUNDS)}")
    tp.add_argument("--objective", choices=list(OBJECTIVES), default="mu_local",
                    help="mu of the IBR bus, or of all buses, at --t-mu")
    tp.add_argument("--t-mu", type=_number("s", 1.0), default=5.0,
                    help="time at which mu is read (s), after the load step at 1 s")
    tp.add_argument("--starts", type=_count, default=3, help="starts of the optimiser")
    tp.add_argument("--no-pareto", action="store_true",
                    help="skip the Pareto samples and figure")
    tp.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    tp.set_defaults(func=tune_command, command_parser=tp)
    return tp


def _writable(out: str) -> bool:
    p = Path(out)
    if p.exists():
        return p.is_dir() and os.access(p, os.W_OK)
    parent = p.parent if str(p.parent) else Path(".")
    while not parent.exists():
        parent = parent.parent
    return parent.is_dir() and os.access(parent, os.W_OK)


def tune_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Handler of ``etadesign tune`` (module docstring); returns the exit code."""
    from etadesign.design.requirements import RequirementError, Requirements
    from etadesign.design.tune import DEFAULT_BOUNDS

    if args.placement is not None and args.delay_margin is None:
        parser.error("argument --placement: needs --delay-margin")
    if args.damping_with_delay and (args.delay_margin is None or args.zeta_min is None):
        parser.error("argument --damping-with-delay: needs --zeta-min and --delay-margin")
    if not args.out.strip() or not _writable(args.out):
        parser.error(f"argument --out: cannot write to {args.out!r}")
    names = [n.strip() for n in args.params.split(",")]
    bad = [n for n in names if n not in DEFAULT_BOUNDS]
    if bad or len(set(names)) != len(names):
        parser.error(f"argument --params: {bad or names!r}; accepted: distinct names of "
                     f"{sorted(DEFAULT_BOUNDS)}")
    try:
        req = Requirements(zeta_min=args.zeta_min, delay_margin=args.delay_margin,
                           placement=args.placement or "remote",
                           gain_margin=args.gain_margin, i_max=args.i_max,
                           damping_with_delay=args.damping_with_delay,
                           corners=dict(args.corner or []),
                           **({"em_band": args.em_band} if args.em_band else {}))
    except RequirementError as exc:
        parser.error(str(exc))
    if req.i_max is not None:
        from etadesign.plants import thevenin_plant, wscc9_plant

        plant = {"thevenin": thevenin_plant, "wscc9": wscc9_plant}[args.case]()
        i0 = abs(complex(plant.operating_point.i))
        if req.i_max <= i0:
            parser.error(f"argument --i-max: {req.i_max:g} pu is at or below the "
                         f"operating-point current {i0:.4g} pu; accepted: > {i0:.4g} pu")
    from etadesign.design.pareto import pareto_samples
    from etadesign.design.tune import tune
    from etadesign.design.verify import verify
    from etadesign.report.tuning import write_tune

    try:
        res = tune(args.case, req, params=names, objective=args.objective, t_mu=args.t_mu,
                   starts=args.starts)
    except RequirementError as exc:
        parser.error(str(exc))
    samples = None
    if not args.no_pareto:
        from etadesign.design.model import loop_model

        m = loop_model(args.case, req.placement, t_mu=args.t_mu)
        samples = pareto_samples(m, req, res.params,
                                 tau_max=max(0.2, 2 * req.tau))
    ref = None
    if "eta.K_eta" in res.params:
        ref_params = {"eta.K_eta": 0.2}
        ref = verify(args.case, ref_params, req, t_mu=args.t_mu)
    paths = write_tune(res, args.out, samples=samples, baseline=ref)
    failed = [k for k, r in res.requirements.items() if not r["met"]]
    values = ", ".join(f"{k} = {v:.4g}" for k, v in res.params.items())
    base = res.objective["baseline"]
    print(f"tune {args.case}: {values}; {args.objective} = {res.objective['value']:.4g} "
          f"(start {'unstable' if base is None else format(base, '.4g')}); "
          + ("verified" if res.verified else f"NOT verified ({', '.join(failed) or 'runs'})")
          + f"; {res.wall_time:.0f} s; written {paths['json']}", file=sys.stdout)
    return 0 if res.verified else 1
