"""The ``etadesign discretise`` command: sample the eta controller of a case and write it.

Its options are checked first (one line, exit 2), then the model is built; the files are
those of :func:`etadesign.design.codegen.write_outputs` (``controller.json``,
``controller.h``, ``controller.c``) and ``discrete.json`` (the rates' assessment,
:func:`etadesign.design.discrete.discretisation_study`).  Kept apart from the sampled
controller (:mod:`etadesign.design.discrete`) so that the code generator, which reads the
controller, is not imported back by it.
"""

from __future__ import annotations

import argparse
import json
import math
import numbers
from pathlib import Path
from typing import Any

from etadesign.design.codegen import write_outputs
from etadesign.design.discrete import (
    CASES,
    METHODS,
    RATE_RANGE,
    SamplingRequirements,
    closed_loop_for_case,
    controller_model,
    discretisation_study,
    discretise,
)

__all__ = ["add_cli_parser", "discretise_command"]


def _rates(text: str) -> list[float]:
    out = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{part.strip()!r} is not a number "
                                             "(HZ[,HZ...])") from None
        if not (math.isfinite(v) and RATE_RANGE[0] <= v <= RATE_RANGE[1]):
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r} is outside the accepted range "
                f"[{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
        out.append(v)
    return out


def _read_params(text: str) -> dict[str, float]:
    path = Path(text)
    src = path.read_text() if not text.lstrip().startswith("{") and path.is_file() else text
    try:
        data = json.loads(src)
    except json.JSONDecodeError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a JSON file nor a JSON "
                                         "object") from None
    if isinstance(data, dict) and isinstance(data.get("params"), dict):
        data = data["params"]
    if not isinstance(data, dict) or not all(
            isinstance(v, numbers.Real) and not isinstance(v, bool) for v in data.values()):
        raise argparse.ArgumentTypeError(f"{text!r} must hold an object of numbers by "
                                         "'<block>.<param>' (e.g. {\"eta.K_eta\": 0.5})")
    return {str(k): float(v) for k, v in data.items()}


def add_cli_parser(sub: Any, formatter_class: Any) -> argparse.ArgumentParser:
    """Register ``etadesign discretise`` on the ``etadesign`` command's subparsers."""
    p = sub.add_parser(
        "discretise", help="sample the eta controller; C code, coefficients, margins per rate",
        formatter_class=formatter_class,
        description="Discretise the eta controller of a case at sample rates (one sample of "
                    "computation delay); writes DIR/controller.json (coefficients, limits), "
                    "DIR/controller.h, DIR/controller.c (C99 update step, first rate) and "
                    "DIR/discrete.json (stability and margins per rate beside the continuous "
                    "loop, the lowest rate meeting the requirements).")
    p.add_argument("--case", default="thevenin", choices=list(CASES), help="plant")
    p.add_argument("--rate", type=_rates, default="10000,5000,2000,1000", metavar="HZ[,HZ...]",
                   help="sample rates in Hz, comma-separated; the first is exported")
    p.add_argument("--method", default="tustin", choices=list(METHODS),
                   help="discretisation of the controller's linear parts")
    p.add_argument("--params", type=_read_params, default=None, metavar="JSON",
                   help="block parameters '<block>.<param>' (a JSON file or object), e.g. "
                        "tuned values")
    d = SamplingRequirements()
    p.add_argument("--zeta-min", type=float, default=d.zeta_min,
                   help="required damping ratio of every mode, in [-1, 1]")
    p.add_argument("--gm-min", type=float, default=d.gain_margin_db_min,
                   help="required gain margin (dB), in [0, 60]")
    p.add_argument("--pm-min", type=float, default=d.phase_margin_deg_min,
                   help="required phase margin (deg), in [0, 90]")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.set_defaults(func=discretise_command, command_parser=p)
    return p


def discretise_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Handler of ``etadesign discretise`` (checks first, then the model)."""
    flags = {"zeta_min": "--zeta-min", "gain_margin_db_min": "--gm-min",
             "phase_margin_deg_min": "--pm-min"}
    values = {"zeta_min": args.zeta_min, "gain_margin_db_min": args.gm_min,
              "phase_margin_deg_min": args.pm_min}
    for name, (lo, hi) in SamplingRequirements.RANGES.items():
        if not (math.isfinite(values[name]) and lo <= values[name] <= hi):
            parser.error(f"argument {flags[name]}: {values[name]!r} is outside the accepted "
                         f"range [{lo:g}, {hi:g}]")
    req = SamplingRequirements(**values)
    out = Path(args.out)
    if not str(args.out).strip() or (out.exists() and not out.is_dir()):
        parser.error(f"argument --out: cannot write to {args.out!r}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        parser.error(f"argument --out: cannot create {args.out!r} ({e.strerror})")
    try:
        cl = closed_loop_for_case(args.case, args.params)
    except (TypeError, ValueError) as e:
        parser.error(f"argument --params: {' '.join(str(e).split())}")
    model = controller_model(cl, case=args.case)
    result = discretisation_study(model, args.rate, args.method, req)
    dc = discretise(model, args.rate[0], args.method)
    files = write_outputs(dc, out, study={**result.to_dict(), "exported_rate_hz": dc.rate_hz})
    low = result.lowest_rate_hz
    print(f"{args.case}, {args.method}: continuous PM {result.continuous.phase_margin_deg:.1f}"
          f" deg, GM {result.continuous.gain_margin_db:.1f} dB; "
          + "; ".join(f"{r.rate_hz:g} Hz: " + (f"PM {r.phase_margin_deg:.1f} deg, GM "
                                                f"{r.gain_margin_db:.1f} dB" if r.stable
                                                else "unstable")
                      for r in result.rates)
          + "; lowest rate meeting the requirements "
          + ("none up to 100 kHz" if low is None else f"{low:.0f} Hz") + "; "
          f"written {', '.join(str(f) for f in files)}")
    return 0
