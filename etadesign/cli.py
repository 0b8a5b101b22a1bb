"""The ``etadesign`` command.

Commands: ``report`` (the design report), ``simulate`` (a network case through events),
``powerflow`` (Newton-Raphson power flow), ``sweep`` (a parameter sweep of a TOML spec,
:mod:`etadesign.sweep.cli`), ``tune`` (the control tuned under requirements,
:mod:`etadesign.commands.tune`), ``discretise`` (the sampled controller and its C
update step, :mod:`etadesign.commands.discretise`), ``modes`` (the electromechanical modes
of a whole system for each control, :mod:`etadesign.commands.modes`) and ``verify`` (the
symbolic checks).

A user mistake (a malformed or out-of-range option, an event naming a bus, branch or
generator the case does not have, an output folder that cannot be written) is reported on
one line, ``etadesign <command>: error: ...``, with exit code 2, before any model is built;
a run that fails (the network loses its solution) exits with code 1 and one line.  A run
that is computed but not a normal operating trajectory (``simulate``: diverged, linearly
unstable at t = 0, or out of the operating bounds at the end) is written as any other and
exits with code 0: its files are the record of what happened, and its status is in
``run.json`` (``status``, ``status_text``, ``run_record``) and ends the printed line.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from etadesign.scenario import read_number

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults shown after every option's help (not for a required option or a default of
    None, which the help text explains); descriptions kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.required or action.default is None:
            return action.help or ""
        return super()._get_help_string(action)


# --------------------------------------------------------------------------- argument types
def _number_type(unit: str, *, positive: bool, high: float = math.inf, inf_ok: bool = False,
                 note: str = "") -> Callable[[str], float]:
    """An argparse type: a number > 0 (``positive``) or >= 0, at most ``high``, in ``unit``;
    finite unless ``inf_ok`` (then ``inf`` is accepted); ``note`` says what the range means."""
    upper = ("inf]" if inf_ok else "inf)") if high == math.inf else f"{high:g}]"
    accepted = (f"{'(0' if positive else '[0'}, {upper}" + (f" {unit}" if unit else "")
                + (f" ({note})" if note else ""))

    def parse(text: str) -> float:
        try:
            v = read_number(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not ((v > 0 if positive else v >= 0) and v <= high
                and (math.isfinite(v) or (inf_ok and v == math.inf))):
            raise argparse.ArgumentTypeError(f"{text!r} is outside the accepted range "
                                             f"{accepted}")
        return v

    return parse


_positive_float = _number_type("s", positive=True)
_positive_float_mva = _number_type("MVA", positive=True)
_nonnegative_float = _number_type("s", positive=False)


def _delays_ms(text: str) -> tuple[float, ...]:
    """``--taus``: comma-separated delays in ms, each finite and >= 0 (returned in s)."""
    items = [item.strip() for item in text.split(",")]
    if not items or any(not item for item in items):
        raise argparse.ArgumentTypeError(f"{text!r}: expected delays in ms separated by commas, "
                                         "e.g. 0,5,10")
    out = []
    for item in items:
        try:
            v = read_number(item)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{item!r} in {text!r} is not a number (ms)") \
                from None
        if not (math.isfinite(v) and v >= 0):
            raise argparse.ArgumentTypeError(f"{item!r} in {text!r} is outside the accepted "
                                             "range [0, inf) ms")
        out.append(v * 1e-3)
    return tuple(out)


def _sections(text: str) -> tuple[str, ...]:
    """``--include``: comma-separated section names (checked against the case later)."""
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names no section")
    return names


def _prepare_out(parser: argparse.ArgumentParser, out: str, files: str) -> Path:
    """Create the output folder and prove it writable, before any work."""
    if not isinstance(out, str) or not out.strip():
        parser.error(f"argument --out: {out!r} is not a folder name; accepted: a writable "
                     f"folder (it receives {files})")
    path = Path(out)
    if path.exists() and not path.is_dir():
        parser.error(f"argument --out: {out!r} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        parser.error(f"argument --out: cannot write to {out!r} ({err.strerror or err})")
    return path


def _user_error(parser: argparse.ArgumentParser, err: Exception, where: str = "") -> NoReturn:
    parser.error(f"{where}{err}")


# --------------------------------------------------------------------------- IBR siting
def _names(text: str) -> tuple[str, ...]:
    """``--ibr``: comma-separated generator names (checked against the case later)."""
    names = tuple(t.strip() for t in text.split(","))
    if not names or any(not n for n in names):
        raise argparse.ArgumentTypeError(f"{text!r}: expected generator names separated by "
                                         "commas, e.g. G30,G32")
    return names


#: ``--ibr-share``: a share of the dispatched generation in (0, 1].
_share = _number_type("", positive=True, high=1.0,
                      note="a share of the dispatched generation")
#: ``--ibr-x-over-r``: X/R > 0, ``inf`` for a lossless transformer.
_x_over_r = _number_type("", positive=True, inf_ok=True, note="inf: no resistance")


def _add_ibr_options(p: argparse.ArgumentParser, *, by_share: bool) -> None:
    """The siting options (``etadesign.network.siting``) of ``powerflow`` and ``simulate``."""
    if by_share:
        p.add_argument("--ibr", type=_names, default=None, metavar="G<bus>,...",
                       help="replace these generators by IBRs, each on a terminal bus of its "
                            "own behind a step-up transformer to the unit's bus (its remote "
                            "bus k); exclusive with --ibr-share")
        p.add_argument("--ibr-share", type=_share, default=None, metavar="S",
                       help="replace this share (0, 1] of the dispatched generation by IBRs, "
                            "the units chosen by --ibr-rule (the slack bus's units stay "
                            "machines)")
        p.add_argument("--ibr-rule", default="largest", choices=["largest", "nearest"],
                       help="share rule: the largest units first until the share is reached, "
                            "or as many of them as come nearest to it")
    else:
        p.add_argument("--ibr", type=_names, default=None, metavar="G<bus>",
                       help="imported case: replace this generator by the IBR (--control), "
                            "on a terminal bus of its own behind a step-up transformer to the "
                            "unit's bus (its remote bus k); time-domain runs take one IBR in "
                            "this version")
    p.add_argument("--ibr-regulate", default="terminal", choices=["terminal", "grid"],
                   help="with --ibr: the bus each IBR holds at the unit's voltage set point "
                        "(its terminal, or the transformer's grid side)")
    p.add_argument("--ibr-x-t", type=_number_type("pu", positive=True), default=0.1,
                   metavar="PU", help="with --ibr: step-up transformer reactance, pu on its "
                                      "rating max(machine base, unit output)")
    p.add_argument("--ibr-x-over-r", type=_x_over_r, default=40.0, metavar="X/R",
                   help="with --ibr: the transformer's X/R (inf: lossless)")


def _site(parser: argparse.ArgumentParser, args: argparse.Namespace, loaded: Any) -> Any:
    """The :class:`~etadesign.network.siting.SitedCase` the ``--ibr`` options ask for, or
    None; every mistake one line and exit code 2."""
    share = getattr(args, "ibr_share", None)
    if args.ibr is None and share is None:
        given = [f for f, v, d in (("--ibr-regulate", args.ibr_regulate, "terminal"),
                                   ("--ibr-x-t", args.ibr_x_t, 0.1),
                                   ("--ibr-x-over-r", args.ibr_x_over_r, 40.0),
                                   ("--ibr-rule", getattr(args, "ibr_rule", "largest"),
                                    "largest")) if v != d]
        if given:
            parser.error(f"argument {given[0]}: only with --ibr"
                         + (" or --ibr-share" if hasattr(args, "ibr_share") else ""))
        return None
    if args.ibr is not None and share is not None:
        parser.error("argument --ibr-share: not allowed with argument --ibr (give the "
                     "generators or a share)")
    from etadesign.network.siting import StepUpTransformer, site_ibrs

    try:
        return site_ibrs(loaded.case_file if loaded.case_file is not None else loaded.case,
                         ibr=args.ibr, share=share, rule=getattr(args, "ibr_rule", "largest"),
                         transformer=StepUpTransformer(x_pu=args.ibr_x_t,
                                                       x_over_r=args.ibr_x_over_r),
                         regulate=args.ibr_regulate)
    except ValueError as err:
        parser.error(f"argument {'--ibr' if args.ibr is not None else '--ibr-share'}: {err}")


def _ibr_params(parser: argparse.ArgumentParser, items: list[str] | None,
                ibr_names: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """``--param PART.NAME=VALUE`` (or ``G<bus>.PART.NAME=VALUE`` for the IBR ``G<bus>``):
    the IBR's part overrides (:class:`etadesign.ibr.IBRConfig`), by part."""
    if not items:
        return {}
    flat: dict[str, float] = {}
    for item in items:
        key, eq, val = item.partition("=")
        key = key.strip()
        try:
            v = read_number(val) if eq else math.nan
        except ValueError:
            v = math.nan
        if not eq or not key or not math.isfinite(v):
            parser.error(f"argument --param: {item!r}; accepted: PART.NAME=NUMBER (finite), "
                         f"PART one of {', '.join(_PARTS)}")
        flat[key] = v
    from etadesign.network.siting import ibr_parameters

    try:
        per = ibr_parameters(ibr_names or ("IBR",), flat)
    except ValueError as err:
        parser.error(f"argument --param: {err}")
    out: dict[str, dict[str, float]] = {}
    for key, v in next(iter(per.values())).items():
        part, _, name = key.partition(".")
        if part not in _PARTS or not name or "." in name:
            parser.error(f"argument --param: {key!r}; accepted: PART.NAME with PART one of "
                         f"{', '.join(_PARTS)}")
        out.setdefault(_PARTS[part], {})[name] = v
    return out


#: ``--param`` parts -> the :class:`etadesign.ibr.IBRConfig` field of their overrides.
_PARTS = {"droop": "droop", "vpi": "vpi", "eta": "eta", "limiter": "limiter",
          "inner": "inner", "estimator": "estimator_params", "regfm": "regfm"}


# --------------------------------------------------------------------------- cases
def _resolve_case(parser: argparse.ArgumentParser, name: str, dyr: str | None, *,
                  original: bool = False, dyr_ignore_unsupported: bool = False) -> tuple:
    """``--case NAME|FILE [--dyr FILE]``: the loaded case and its dynamic data (or None).

    A built-in name or a ``.raw``/``.m`` file; ``--dyr`` replaces a built-in case's shipped
    dynamic data.  Every mistake is one line and exit code 2 (``parser.error``).
    """
    from etadesign.cases import BUILTIN_CASES, load_case

    if name not in BUILTIN_CASES and not name.lower().endswith((".raw", ".m")):
        parser.error(f"argument --case: invalid choice: {name!r} (choose a built-in case "
                     f"{', '.join(BUILTIN_CASES)} or a .raw/.m file)")
    if dyr is not None and name == "wscc9":
        parser.error("argument --dyr: only for a case read from a file (not wscc9)")
    if name not in BUILTIN_CASES and not Path(name).is_file():
        parser.error(f"argument --case: {name!r}: no such file")
    if dyr is not None and not Path(dyr).is_file():
        parser.error(f"argument --dyr: {dyr!r}: no such file")
    try:
        loaded = load_case(name, original=original and name == "wscc9")
    except ValueError as err:
        parser.error(f"argument --case: {err}")
    dynamic = loaded.dynamic          # a built-in case's shipped dynamic data, if any
    if dyr is not None:
        from etadesign.network.io_dyr import read_dyr
        try:
            dynamic = read_dyr(dyr, unsupported="ignore" if dyr_ignore_unsupported
                               else "error")
            dynamic.check_against(loaded.case_file)
        except ValueError as err:
            parser.error(f"argument --dyr: {err}")
    return loaded, dynamic


# --------------------------------------------------------------------------- commands
def _report(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from etadesign.scenario import load_step_scenario

    try:        # the report's load step (both cases) must lie inside the horizon
        load_step_scenario(t_final=args.tf)
    except ValueError as err:
        parser.error(f"argument --tf: {args.tf:g} s is too short for the report's load step "
                     f"({err})")
    if args.t_mu > args.tf:
        parser.error(f"argument --t-mu: {args.t_mu:g} s is beyond the horizon --tf = "
                     f"{args.tf:g} s; accepted: 0 <= t_mu <= tf")
    from etadesign.report.extra import check_include

    try:
        include = check_include(args.include, args.case)
    except ValueError as err:
        parser.error(f"argument --include: {err}")
    out = _prepare_out(parser, args.out, "report.md, report.html, report.json, figures")

    from etadesign.report import comparison_markdown, write_report

    kw = {}
    if args.taus is not None:
        kw["taus"] = args.taus
    data = write_report(out, case=args.case, t_final=args.tf, t_mu=args.t_mu,
                        analysis=not args.no_analysis, progress=not args.quiet,
                        include=include, **kw)
    print(comparison_markdown(data["comparison"], args.t_mu))
    print(f"\nreport written to {args.out}/ (report.md, report.html, report.json, "
          f"{', '.join(data['figures'])}, comparison.csv)")
    return 0


#: Newton-Raphson tolerance of ``etadesign powerflow`` (pu mismatch).
POWERFLOW_TOL = 1e-10


def _powerflow(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    import json

    from etadesign.network import PowerFlowError, power_flow_to_dict, solve_power_flow

    if args.original and args.case != "wscc9":
        parser.error(f"argument --original: only for --case wscc9 (got {args.case!r})")
    loaded, dynamic = _resolve_case(parser, args.case, args.dyr, original=args.original,
                                    dyr_ignore_unsupported=args.dyr_ignore_unsupported)
    try:
        sited = _site(parser, args, loaded)
        result = solve_power_flow(loaded.case if sited is None else sited.case,
                                  tol=POWERFLOW_TOL)
    except PowerFlowError as err:
        print(f"etadesign powerflow: {err}", file=sys.stderr)
        return 1
    res = power_flow_to_dict(result)
    res["method"] = "newton-raphson"
    res["tolerance_pu"] = POWERFLOW_TOL
    if sited is not None:
        from etadesign.network.siting import ibr_summary

        res["ibrs"] = ibr_summary(sited, result)
        res["siting"] = sited.to_dict()
    cf = loaded.case_file
    if cf is not None:
        res["source"] = {"path": cf.path, "format": cf.format, "notes": list(cf.notes)}
        res["stored_solution"] = {
            "max_abs_vm_diff_pu": max(abs(result.vm_by_bus[n] - v)
                                      for n, v in cf.stored_vm.items()),
            "max_abs_va_diff_deg": max(abs(result.va_deg_by_bus[n] - v)
                                       for n, v in cf.stored_va_deg.items()),
        }
        from etadesign.cases.stored import with_stored_q_limits
        try:
            pinned_case, pinned = with_stored_q_limits(cf)
        except ValueError:      # a unit off its set point without a finite limit there
            pinned_case, pinned = cf.case, []
        pinned = [n for n in pinned if " at q_m" in n]
        if pinned:          # the stored state has units at a Q limit: compare that state too
            try:
                lim = solve_power_flow(pinned_case, tol=POWERFLOW_TOL)
            except PowerFlowError as err:
                print(f"etadesign powerflow: {err}", file=sys.stderr)
                return 1
            res["stored_solution"]["at_stored_q_limits"] = {
                "buses_at_a_limit": len(pinned),
                "max_abs_vm_diff_pu": max(abs(lim.vm_by_bus[n] - v)
                                          for n, v in cf.stored_vm.items()),
                "max_abs_va_diff_deg": max(abs(lim.va_deg_by_bus[n] - v)
                                           for n, v in cf.stored_va_deg.items()),
            }
    if dynamic is not None:
        models: dict[str, int] = {}
        for r in dynamic.records:
            models[r.model] = models.get(r.model, 0) + 1
        res["dynamic"] = {"path": dynamic.path, "records": len(dynamic.records),
                          "models": models, "ignored": [str(u) for u in dynamic.ignored]}
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"{res['case']}: Newton-Raphson converged in {res['iterations']} iteration(s), "
              f"max mismatch {res['max_mismatch_pu']:.3g} pu (tolerance {POWERFLOW_TOL:g} pu)")
        for b in res["buses"]:
            print(f"bus {b['bus']}: |V| = {b['vm_pu']:.4f} pu, angle = {b['va_deg']:8.3f} deg")
        for g in res["generators"]:
            print(f"{g['name']}: P = {g['p_pu']:.4f} pu, Q = {g['q_pu']:.4f} pu")
        if sited is not None:
            st = res["siting"]
            share = "" if st["share_requested"] is None else \
                f"share {st['share_requested']:g} by rule {st['rule']!r}: "
            print(f"IBRs ({share}{len(res['ibrs'])}, {100 * st['share_achieved']:.2f} % of "
                  f"the dispatched generation; regulate {st['regulate']!r}):")
            for b in res["ibrs"]:
                print(f"{b['name']}: terminal bus {b['terminal_bus']} -> bus {b['bus']}: "
                      f"P = {b['p_pu']:.4f} pu, Q = {b['q_pu']:.4f} pu, |V| = "
                      f"{b['vm_pu']:.4f} pu ({b['va_deg']:.3f} deg); at bus {b['bus']}: "
                      f"|V| = {b['grid_vm_pu']:.4f} pu")
        if "stored_solution" in res:
            st = res["stored_solution"]
            print(f"against the file's stored solution: max |dV| = "
                  f"{st['max_abs_vm_diff_pu']:.2e} pu, max |d angle| = "
                  f"{st['max_abs_va_diff_deg']:.2e} deg")
            if "at_stored_q_limits" in st:
                q = st["at_stored_q_limits"]
                print(f"with the {q['buses_at_a_limit']} bus(es) the stored solution holds at "
                      f"a Q limit made PQ there: max |dV| = {q['max_abs_vm_diff_pu']:.2e} pu, "
                      f"max |d angle| = {q['max_abs_va_diff_deg']:.2e} deg")
        if "dynamic" in res:
            dyn = res["dynamic"]
            models = ", ".join(f"{m} x{k}" for m, k in dyn["models"].items())
            print(f"dynamic data: {dyn['records']} record(s) ({models})"
                  + (f"; ignored: {'; '.join(dyn['ignored'])}" if dyn["ignored"] else ""))
    return 0


def _simulate(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    import json

    from etadesign.cases import wscc9
    from etadesign.scenario import (
        Scenario,
        SetpointChange,
        check_events_against_case,
        parse_event,
    )

    # ---- everything the user gave, checked before any model is built
    control = "none" if args.original else args.control
    specs = args.event or []
    events = []
    for spec in specs:
        try:
            events += parse_event(spec)
        except (ValueError, TypeError) as err:
            _user_error(parser, err, f"argument --event {spec!r}: ")
    imported = args.case != "wscc9"
    dynamic = loaded = sited = None
    if args.ibr is not None and len(args.ibr) > 1:
        parser.error(f"argument --ibr: time-domain runs take one IBR in this version (got "
                     f"{len(args.ibr)}: {','.join(args.ibr)}); etadesign powerflow --ibr "
                     "takes any number")
    if args.param and args.original:
        parser.error("argument --param: the --original system has no IBR")
    if imported:            # an imported case: its own machines and controls (and the IBR)
        loaded, dynamic = _resolve_case(parser, args.case, args.dyr)
        if args.ibr is not None and args.original:
            parser.error("argument --ibr: not allowed with argument --original (the "
                         "all-machine system has no IBR)")
        if not args.original and args.ibr is None:
            parser.error(f"argument --original: required for an imported case ({args.case!r}) "
                         "unless --ibr G<bus> replaces one of its generators by the IBR")
        for flag, given, instead in (("--machine", args.machine is not None, "its .dyr records"),
                                     ("--no-exciters", args.no_exciters, "--exciters none"),
                                     ("--no-governors", args.no_governors, "--governors none")):
            if given:
                parser.error(f"argument {flag}: only for --case wscc9; an imported case "
                             f"uses {instead}")
        if args.governor_rating is not None and args.governors != "typical":
            parser.error("argument --governor-rating: only with --governors typical")
        if dynamic is None:
            parser.error(f"argument --dyr: case {args.case!r} has no dynamic data; give its "
                         "machines' .dyr file")
        sited = _site(parser, args, loaded)
        case = loaded.case if sited is None else sited.case
    else:
        for flag, val in (("--dyr", args.dyr), ("--exciters", args.exciters),
                          ("--governors", args.governors),
                          ("--governor-rating", args.governor_rating),
                          ("--ibr", args.ibr)):
            if val is not None:
                parser.error(f"argument {flag}: only for an imported case (not wscc9"
                             + (", whose IBR replaces its bus-2 unit)" if flag == "--ibr"
                                else ")"))
        _site(parser, args, None)       # the siting options without --ibr: refused
        case = wscc9(original=args.original)
    parts = _ibr_params(parser, args.param, () if sited is None else sited.names)
    machine = "dyr" if imported else (args.machine or "two-axis")
    devices = None if sited is None else \
        [g.name for g in case.generators if g.name not in sited.names] + ["IBR"]
    try:
        check_events_against_case(events, case, devices)
    except ValueError as err:
        _user_error(parser, err, "argument --event: ")
    if control == "none" and any(isinstance(ev, SetpointChange) for ev in events):
        parser.error("argument --event: setpoint events act on the IBR's blocks; the "
                     "--original system has no IBR")
    try:
        scenario = Scenario(events=events, t_final=args.tf, name="cli")
    except (ValueError, TypeError) as err:
        _user_error(parser, err, "argument --event/--tf: ")
    out = _prepare_out(parser, args.out, "result.csv, run.json")

    from etadesign.export import column_units, result_columns, write_columns_csv
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import imported_plant, wscc9_plant
    from etadesign.simulate import SimulationError, simulate

    exciters = args.exciters or "dyr"
    governors = args.governors or "dyr"
    try:
        if imported:
            ratings = None if args.governor_rating is None else \
                {g.name: args.governor_rating for g in case.generators}
            try:
                plant = imported_plant(loaded.case_file, dynamic, exciters=exciters,
                                       governors=governors, governor_rating_mva=ratings,
                                       siting=sited)
            except ValueError as err:
                if governors == "typical" and "governor" in str(err):
                    raise ValueError(f"argument --governors: {err} (give the typical "
                                     "governors' rating with --governor-rating MVA)") from None
                raise
        else:
            plant = wscc9_plant(original=args.original,
                                control_source="voltage" if control == "regfm_a1"
                                else "current",
                                machine=machine, exciters=False if args.no_exciters else None,
                                governors=not args.no_governors,
                                agc=False if args.no_agc else None, frame=args.frame)
        # initialised on the engine it runs on: with the compiled engine the equilibrium
        # comes from the cached compiled model, and nothing is generated for python-control
        cl = build_closed_loop(plant, IBRConfig(control=control, **parts), engine=args.engine)
        blocks = {s.name: s for s in cl.sys.syslist if hasattr(s, "set_parameters")}
        for ev in events:        # set-point events: block and values checked before the run
            if isinstance(ev, SetpointChange):
                if ev.block not in blocks:
                    raise ValueError(f"setpoint: no block {ev.block!r} with parameters; "
                                     f"accepted: {sorted(blocks)}")
                blk = blocks[ev.block]
                blk.spec.resolve({**blk.values, **dict(ev.values)}, owner=blk.name)
    except (ValueError, TypeError) as err:
        _user_error(parser, err)
    try:
        resp = simulate(cl, scenario, engine=args.engine)
    except SimulationError as err:
        print(f"{parser.prog}: the run failed: {' '.join(str(err).split())}", file=sys.stderr)
        return 1
    cols = result_columns(resp)
    csv_path = write_columns_csv(cols, out / "result.csv")
    t_end = float(resp.time[-1])
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    mu_exact = float(y["mu"][-1])
    mu_meas = float(y["mu_meas"][-1]) if "mu_meas" in y else None
    if imported:
        cf = loaded.case_file
        head: dict[str, Any] = {
            "case": args.case, "original": sited is None, "control": control,
            "machine": machine,
            "exciters": exciters, "governors": governors, "agc": False, "frame": args.frame,
            "source": {"path": cf.path, "format": cf.format, "dyr": dynamic.path,
                       "governor_rating_mva": args.governor_rating,
                       "notes": list(cf.notes) + list(getattr(plant, "notes", ()))}}
        if sited is not None:
            from etadesign.network import solve_power_flow
            from etadesign.network.siting import ibr_summary

            head["ibr"] = ibr_summary(sited, solve_power_flow(sited.case))[0]
            head["siting"] = sited.to_dict()
    else:
        head = {
            "case": "wscc9", "original": args.original, "control": control,
            "machine": machine, "exciters": not args.no_exciters,
            "governors": not args.no_governors, "agc": not args.no_agc,
            "frame": args.frame}
    if parts:
        head["params"] = parts
    label = f"{control} on {args.case} ({machine})" + ("" if sited is None else
                                                        f", IBR in place of {sited.names[0]}")
    meta: dict[str, Any] = {
        **head, "events": resp.events, "t_final_s": args.tf,
        "engine": resp.engine, "solver": resp.method, "wall_time_s": resp.wall_time,
        "equilibrium_residual": cl.residual,
        "columns": column_units(cols),
        "mu_time_s": t_end, "mu_exact": mu_exact, "mu_measured": mu_meas,
        # the run's status: a flagged run (diverged, linearly unstable at t = 0, out of the
        # operating bounds at the end) is written and exits 0, its status said here
        "status": resp.status, "status_text": resp.status_text(),
        "run_record": resp.run_record(),
    }
    figure = None
    note = ""
    if not resp.normal:        # the studies package only for a flagged run's note
        from etadesign.studies import status_note

        note = status_note(resp)
    if args.plot:
        from etadesign.export import save_result_figure

        figure = save_result_figure(cols, out / "result.png",
                                    title=label
                                    + ("" if resp.normal else f" — {note}"))
        meta["figure"] = figure.name
    (out / "run.json").write_text(json.dumps(meta, indent=2) + "\n")
    measured = f", {mu_meas:.4g} (measured)" if mu_meas is not None else ""
    print(f"{label}, {len(events)} event(s), {t_end:g} s: "
          f"mu = {mu_exact:.4g} (exact){measured}; {resp.wall_time:.1f} s wall; written "
          f"{csv_path}" + (f", {figure}" if figure else "")
          + ("" if resp.normal else f"; status: {note}"))
    return 0


# --------------------------------------------------------------------------- parser
#: Every command of ``etadesign``.
_KNOWN_COMMANDS = ("report", "simulate", "powerflow", "sweep", "tune", "discretise", "modes",
                   "verify")
#: Commands whose parsers import their packages (python-control, the analysis layer, the
#: sweep runner); they are left out of the parser of another command, which then starts
#: faster.
_HEAVY_COMMANDS = ("discretise", "tune", "sweep", "modes")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``etadesign`` command (``verify`` is dispatched first).

    ``command``: the command about to be parsed; the parsers of :data:`_HEAVY_COMMANDS` are
    built only for themselves or when it is None (every command: ``etadesign --help``).
    """
    from etadesign import __version__

    parser = _Parser(prog="etadesign", description=__doc__, formatter_class=_Formatter)
    parser.add_argument("--version", action="version", version=f"etadesign {__version__}")
    sub = parser.add_subparsers(dest="command",
                                metavar="{report,simulate,powerflow,sweep,tune,discretise,"
                                        "modes,verify}")
    fmt = {"formatter_class": _Formatter}

    rep = sub.add_parser("report", help="run the design study and write the report", **fmt,
                         description="Run the design study and write the report files.")
    rep.add_argument("--case", default="thevenin", choices=["thevenin", "wscc9"],
                     help="plant: the Thevenin equivalent or the full WSCC 9-bus network")
    rep.add_argument("--out", default="report", help="output folder (created)")
    rep.add_argument("--tf", type=_positive_float, default=30.0,
                     help="simulation horizon (s), after the load step at 1 s")
    rep.add_argument("--t-mu", type=_nonnegative_float, default=5.0,
                     help="time at which mu is read (s), at most --tf")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.add_argument("--no-analysis", action="store_true",
                     help="only the time-domain comparison (no modes, margins, delay-gain map)")
    rep.add_argument("--taus", type=_delays_ms, default=None, metavar="MS,MS,...",
                     help="delays of the delay-gain map in ms, comma-separated, each >= 0 "
                          "(default: 0,5,10,20,50,100)")
    rep.add_argument("--include", type=_sections, default=(), metavar="SECTION,...",
                     help="optional sections, comma-separated: estimators (the CF estimators "
                          "compared, ~40 s), noise (wscc9: noisy loads, ~1 min), tuning (the "
                          "design tuned for zeta >= 5 %% and a 50 ms delay, 1-4 min), modes "
                          "(wscc9: the band modes of each control, ~30 s)")
    rep.set_defaults(func=_report, command_parser=rep)

    pf = sub.add_parser("powerflow", help="Newton-Raphson power flow of a case", **fmt,
                        description="Newton-Raphson power flow: bus voltages, generator "
                                    "outputs, the iterations and the final mismatch.")
    pf.add_argument("--case", default="wscc9",
                    metavar="{wscc9,ieee39,npcc140,activsg2000}|FILE",
                    help="network case: a built-in name or a PSS/E RAW (.raw, revision 32/33), "
                         "MATPOWER (.m) or PST (.m) file")
    pf.add_argument("--dyr", metavar="FILE", default=None,
                    help="PSS/E dynamic data of a case read from a file, or in place of a "
                         "built-in case's own (records checked against its generators)")
    pf.add_argument("--dyr-ignore-unsupported", action="store_true",
                    help="list unsupported dynamic models in the JSON instead of refusing them")
    pf.add_argument("--original", action="store_true",
                    help="wscc9 only: the all-machine original system (G2 instead of the IBR)")
    pf.add_argument("--json", action="store_true",
                    help="print JSON (buses, generators, branches, iterations, "
                         "max_mismatch_pu, tolerance_pu; with --ibr/--ibr-share also ibrs "
                         "and siting)")
    _add_ibr_options(pf, by_share=True)
    pf.set_defaults(func=_powerflow, command_parser=pf)

    sim = sub.add_parser("simulate", help="simulate a network case through events", **fmt,
                         description="Simulate a network case through events; writes "
                                     "DIR/result.csv, DIR/run.json (and DIR/result.png with "
                                     "--plot). A run that diverges, is linearly unstable at "
                                     "t = 0 or ends out of the operating bounds is written "
                                     "too and exits 0; run.json 'status' says which (and the "
                                     "printed line ends with it).")
    sim.add_argument("--case", default="wscc9", metavar="{wscc9,ieee39,npcc140}|FILE",
                     help="network case: wscc9, or an imported case (the built-ins ieee39 "
                          "and npcc140, a PSS/E RAW .raw / MATPOWER .m file with --dyr, or a "
                          "PST .m file with its own dynamic data); an imported case needs "
                          "--original (its all-machine system, every generator a machine of "
                          "its dynamic records) or --ibr G<bus> (that generator replaced by "
                          "the IBR)")
    sim.add_argument("--dyr", metavar="FILE", default=None,
                     help="imported case: PSS/E dynamic data of its machines (ieee39: its "
                          "shipped ieee39.dyr unless given)")
    sim.add_argument("--original", action="store_true",
                     help="the all-machine original system (no IBR); an imported case needs "
                          "it or --ibr")
    sim.add_argument("--machine", default=None, choices=["classical", "two-axis"],
                     help="wscc9: synchronous-machine model (default: two-axis)")
    sim.add_argument("--no-exciters", action="store_true",
                     help="wscc9: no IEEE Type-1 exciters")
    sim.add_argument("--no-governors", action="store_true", help="wscc9: no TGOV1 governors")
    sim.add_argument("--exciters", default=None, choices=["dyr", "typical", "none"],
                     help="imported case: the .dyr exciters; typical: SEXS where a unit has "
                          "none; none: constant field voltages (default: dyr)")
    sim.add_argument("--governors", default=None, choices=["dyr", "typical", "none"],
                     help="imported case: the .dyr governors; typical: TGOV1 where a unit "
                          "has none (on --governor-rating); none: constant torques "
                          "(default: dyr)")
    sim.add_argument("--governor-rating", type=_positive_float_mva, default=None,
                     metavar="MVA",
                     help="imported case, --governors typical: the rating of every typical "
                          "TGOV1 (default: each unit's machine base); it must cover the "
                          "unit's output")
    sim.add_argument("--no-agc", action="store_true",
                     help="no AGC (an imported case has none)")
    sim.add_argument("--control", default="eta", choices=["standard", "regfm_a1", "eta"],
                     help="IBR control (ignored with --original)")
    sim.add_argument("--frame", default="voltage", choices=["voltage", "fixed"],
                     help="IBR synchronisation frame (ideal PLL, or fixed at the initial angle)")
    sim.add_argument("--event", action="append", metavar="SPEC", nargs="+",
                     help="events (repeatable): load:bus=5,scale=1.2,t=1 | "
                          "load:bus=5,dp=0.504,dq=0,t=1 | fault:bus=7,r=0.03,x=0.3,t=1,clear=1.2 "
                          "(r, x >= 0 pu) | trip:branch=5-7,t=1 | trip:gen=G3,t=1 (gen=IBR: the "
                          "IBR) | setpoint:block=vpi,v_ref=1.03,t=1 (any parameter of a block of "
                          "the IBR's closed loop: droop, vpi, eta, limiter, inner, ...); times in "
                          "s, before --tf (default: no event)")
    _add_ibr_options(sim, by_share=False)
    sim.add_argument("--param", action="append", metavar="PART.NAME=VALUE",
                     help="a parameter of the IBR's closed loop (repeatable): PART one of "
                          "droop, vpi, eta, limiter, inner, estimator, regfm, e.g. "
                          "limiter.i_max=9.5 (pu on the case base); G<bus>.PART.NAME=VALUE "
                          "addresses the IBR in place of G<bus>")
    sim.add_argument("--tf", type=_positive_float, default=30.0, help="final time (s)")
    sim.add_argument("--engine", default="fast", choices=["fast", "python-control"],
                     help="compiled engine or python-control's reference")
    sim.add_argument("--plot", action="store_true",
                     help="also write DIR/result.png (bus voltages, machine speeds, IBR and "
                          "machine powers, mu)")
    sim.add_argument("--out", required=True, metavar="DIR",
                     help="output folder (result.csv, run.json)")
    sim.set_defaults(func=_simulate, command_parser=sim)

    if command is None or command == "sweep":
        from etadesign.sweep.cli import add_sweep_parser

        add_sweep_parser(sub, **fmt)

    ver = sub.add_parser("verify", help="symbolic verification of the derivations "
                         "(etadesign verify [--json FILE])", **fmt)
    ver.add_argument("--json", metavar="FILE", help="write the checks as JSON to FILE")
    ver.set_defaults(command_parser=ver)

    if command is None or command == "discretise":
        from etadesign.commands.discretise import add_cli_parser as add_discretise_parser

        add_discretise_parser(sub, _Formatter)
    if command is None or command == "tune":
        from etadesign.commands.tune import add_tune_parser

        add_tune_parser(sub, _Formatter)
    if command is None or command == "modes":
        from etadesign.commands.modes import add_modes_parser

        add_modes_parser(sub, _Formatter)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``etadesign`` console command.

    Returns the exit code (0 success, 1 a run that failed); a user mistake exits with code 2
    and one line on stderr (``SystemExit``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    first = argv[0] if argv and not argv[0].startswith("-") else None
    # a mistyped command gets the whole parser, and so argparse's list of choices
    parser = build_parser(first if first in _KNOWN_COMMANDS else None)
    if argv[:1] == ["verify"]:
        from etadesign.symbolic import verify_main

        args, _ = parser.parse_known_args(argv)
        if args.json is not None:   # the JSON file must be writable before the checks run
            path = Path(args.json)
            if not args.json.strip() or path.is_dir() or not path.parent.is_dir() \
                    or not os.access(path.parent, os.W_OK):
                args.command_parser.error(f"argument --json: cannot write to {args.json!r}")
        return verify_main(argv[1:])
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    if args.command is None:
        parser.error("give a command: report, simulate, powerflow, sweep, tune, discretise, "
                     "modes or verify")
    if getattr(args, "event", None):
        args.event = [spec for group in args.event for spec in group]
    return args.func(args, args.command_parser)


if __name__ == "__main__":
    sys.exit(main())
