"""``etadesign modes --case NAME|FILE [--dyr FILE] [--ibr G<bus>] [--control ...] [--band
LOW,HIGH] [--json FILE]``: the electromechanical modes of a whole system, for each control.

Registered by :func:`etadesign.cli.build_parser` (:func:`add_modes_parser`); computes
:func:`etadesign.studies.system_modes.system_modes` and prints a short table per system (the
all-machine system, then each control with the IBR in place of ``--ibr``): every band mode's
frequency, damping, type and top participants, and the dominant inter-area mode.  ``--json``
writes the study's ``to_dict()``.  Every mistake (an unknown case or file, a unit the case does
not have, a control or band out of range, an unwritable ``--json``) is one line on stderr,
``etadesign modes: error: ...``, exit code 2, before any model is built.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_modes_parser", "modes_command", "modes_text"]


def _band(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected LOW,HIGH in Hz, e.g. 0.1,3"
                                         ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise argparse.ArgumentTypeError(f"{text!r}: accepted 0 < LOW < HIGH, finite (Hz)")
    return lo, hi


def _controls(text: str) -> tuple[str, ...]:
    from etadesign.studies.system_modes import CONTROLS

    names = tuple(t.strip() for t in text.split(","))
    if not names or any(n not in CONTROLS for n in names) or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r}: accepted distinct names of "
                                         f"{', '.join(CONTROLS)}, comma-separated")
    return names


def _xdp(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in text.split(","):
        name, eq, val = item.partition("=")
        try:
            v = float(val)
        except ValueError:
            v = math.nan
        if not eq or not name.strip() or not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{item!r} in {text!r}: expected G<bus>=X with "
                                             "X > 0 (pu, machine base)")
        out[name.strip()] = v
    return out


def add_modes_parser(sub: Any, formatter_class: Any = None) -> argparse.ArgumentParser:
    """Add the ``modes`` subcommand to ``sub`` (an argparse subparsers action)."""
    kw = {"formatter_class": formatter_class} if formatter_class else {}
    mp = sub.add_parser(
        "modes", help="electromechanical modes of a whole system, for each control",
        description="Linearise the all-machine system and each control with the IBR at "
                    "their equilibria (the compiled model's exact Jacobian) and list every "
                    "mode in the electromechanical band: frequency, damping, local or "
                    "inter-area, participation by machine; the dominant inter-area mode.",
        **kw)
    mp.add_argument("--case", required=True, metavar="{wscc9,ieee39,npcc140}|FILE",
                    help="a built-in case or a PSS/E RAW (.raw) / MATPOWER or PST (.m) file")
    mp.add_argument("--dyr", metavar="FILE", default=None,
                    help="PSS/E dynamic data (a file case's, or in place of a built-in case's)")
    mp.add_argument("--ibr", default=None, metavar="G<bus>",
                    help="the unit replaced by the IBR for each --control (wscc9: G2); "
                         "without it only the all-machine system")
    mp.add_argument("--control", type=_controls, default=None, metavar="NAME,...",
                    help="controls of the IBR, comma-separated, of standard, eta, regfm_a1 "
                         "(default: every control the case takes; regfm_a1 on wscc9 only)")
    mp.add_argument("--band", type=_band, default=(0.1, 3.0), metavar="LOW,HIGH",
                    help="electromechanical band (Hz)")
    mp.add_argument("--method", choices=["auto", "dense", "sparse"], default="auto",
                    help="eigenvalues: dense, or sparse shift-invert (auto: dense up to 3000 "
                         "states)")
    mp.add_argument("--no-original", action="store_true",
                    help="leave out the all-machine system (needs --ibr)")
    mp.add_argument("--gencls-x-d-prime", type=_xdp, default=None, metavar="G=X,...",
                    help="transient reactance (pu, machine base) of each GENCLS unit")
    mp.add_argument("--json", metavar="FILE", default=None,
                    help="write the study (every mode, participation, mode shape) as JSON")
    mp.set_defaults(func=modes_command, command_parser=mp)
    return mp


def modes_text(data: dict[str, Any], n_top: int = 3) -> str:
    """The printed table of a :class:`SystemModesResult` ``to_dict()``."""
    lines = []
    lo, hi = data["band_hz"]
    for s in data["systems"]:
        head = (f"{s['label']}" + (f" (IBR in place of {s['ibr']})" if s["ibr"] else "")
                + f": {s['n_states']} states, {len(s['modes'])} mode(s) in {lo:g}-{hi:g} Hz "
                  f"({s['method']}; {s['wall_time_s']['eigen']:.2f} s)")
        lines.append(head)
        lines.append(f"  {'f (Hz)':>8} {'zeta':>8}  {'type':<10} top participants")
        for m in s["modes"]:
            top = ", ".join(f"{k} {v:.2f}" for k, v in list(m["participation"].items())[:n_top])
            lines.append(f"  {m['frequency_hz']:8.4f} {m['damping_ratio']:8.4f}  "
                         f"{m['kind']:<10} {top}")
        d = s["dominant_inter_area"]
        lines.append("  dominant inter-area mode: " + ("none" if d is None else
                     f"{d['frequency_hz']:.4f} Hz, zeta {d['damping_ratio']:.4f}"))
    for c, why in data.get("skipped", {}).items():
        lines.append(f"{c}: not run ({why})")
    return "\n".join(lines)


def modes_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Handler of ``etadesign modes`` (module docstring); returns the exit code."""
    from etadesign.cases import BUILTIN_CASES

    name = args.case
    if name not in BUILTIN_CASES and not name.lower().endswith((".raw", ".m")):
        parser.error(f"argument --case: invalid choice: {name!r} (choose a built-in case "
                     f"{', '.join(BUILTIN_CASES)} or a .raw/.m file)")
    if name not in BUILTIN_CASES and not Path(name).is_file():
        parser.error(f"argument --case: {name!r}: no such file")
    if name == "thevenin":
        parser.error("argument --case: 'thevenin' has no machines of its own; accepted: a "
                     "network case")
    if args.dyr is not None and not Path(args.dyr).is_file():
        parser.error(f"argument --dyr: {args.dyr!r}: no such file")
    if args.json is not None:
        p = Path(args.json)
        if not args.json.strip() or p.is_dir() or not p.parent.is_dir() \
                or not os.access(p.parent, os.W_OK):
            parser.error(f"argument --json: cannot write to {args.json!r}")
    if args.no_original and args.ibr is None:
        parser.error("argument --no-original: needs --ibr (nothing else to analyse)")
    if args.control is not None and args.ibr is None:
        parser.error("argument --control: needs --ibr (the unit the IBR replaces)")
    from etadesign.studies.system_modes import system_modes

    opts = {} if args.gencls_x_d_prime is None else {"gencls_x_d_prime": args.gencls_x_d_prime}
    try:
        res = system_modes(name, ibr=args.ibr, controls=args.control,
                           original=not args.no_original, band=args.band, dyr=args.dyr,
                           method=args.method, plant_options=opts or None)
    except (ValueError, TypeError) as err:
        msg = str(err).removeprefix("system_modes: ")
        where = next((f"argument --{k.replace('_', '-')}: " for k in
                      ("ibr", "controls", "dyr", "band") if f"'{k}'" in msg), "")
        where = where.replace("--controls", "--control")
        parser.error(where + msg)
    data = res.to_dict()
    print(modes_text(data))
    if args.json is not None:
        Path(args.json).write_text(json.dumps(data, indent=1) + "\n")
        print(f"written {args.json}", file=sys.stdout)
    return 0
