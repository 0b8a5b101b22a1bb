"""``etadesign sweep SPEC.toml --out DIR``: a sweep described by a TOML spec.

Registered by :func:`etadesign.cli.build_parser` (:func:`add_sweep_parser`).  Every mistake
(the spec file, a key or value of the spec, a parameter outside its range, an unwritable
``--out``, a store of another sweep, conflicting options, a scheduler that cannot be
reached) is one line on stderr and exit code 2, before any point runs.  Points whose task
fails are recorded; the command then exits 1 after the sweep, naming how many failed.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_sweep_parser", "sweep_command"]


def _count(what: str, low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{text!r} is outside the accepted range "
                                             f"[{low}, inf) ({what})")
        return v

    return parse


def add_sweep_parser(sub: Any, **kwargs: Any) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to ``sub`` (an argparse subparsers action)."""
    sw = sub.add_parser(
        "sweep", help="run a parameter sweep described by a TOML spec (serial or on dask)",
        description="Run every point of a sweep spec (study, case, parameter grid, seeds) "
                    "and write one JSON record per point to DIR/points/ as it completes, "
                    "plus DIR/results.csv at the end. A re-run with the same --out resumes "
                    "(finished points are skipped). Points whose run fails are recorded "
                    "with their error; the command then exits 1.", **kwargs)
    sw.add_argument("spec", metavar="SPEC.toml",
                    help="the sweep spec: study, case, control, seeds, [options], [grid]")
    sw.add_argument("--out", required=True, metavar="DIR",
                    help="results store (created; resumed when it holds this sweep)")
    sw.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="address of an existing dask scheduler (e.g. tcp://host:8786); "
                         "default: a local cluster, one process per core")
    sw.add_argument("--workers", type=_count("worker processes", 1), default=None,
                    metavar="N", help="processes of the local cluster (default: one per core)")
    sw.add_argument("--serial", action="store_true",
                    help="run every point in this process, in order (no dask)")
    sw.add_argument("--retries", type=_count("retries", 0), default=3, metavar="N",
                    help="how often a point is retried when its worker dies")
    sw.add_argument("--rerun-errors", action="store_true",
                    help="run again the points the store records as failed")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.set_defaults(func=sweep_command, command_parser=sw)
    return sw


def sweep_command(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """Handler of ``etadesign sweep`` (module docstring); returns the exit code."""
    from etadesign.sweep.runner import run_sweep
    from etadesign.sweep.spec import load_spec
    from etadesign.sweep.store import ResultStore

    if args.serial and args.scheduler is not None:
        parser.error("argument --serial: not allowed with --scheduler (choose one)")
    if args.serial and args.workers is not None:
        parser.error("argument --workers: not allowed with --serial (one process)")
    if args.scheduler is not None and args.workers is not None:
        parser.error("argument --workers: not allowed with --scheduler (an existing cluster "
                     "has its own workers)")
    if not Path(args.spec).is_file():
        parser.error(f"argument SPEC.toml: {args.spec!r}: no such file")
    try:
        spec = load_spec(args.spec)
        task = spec.task()
        points = spec.points()
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    try:
        store = ResultStore(args.out)
    except (ValueError, TypeError) as err:
        parser.error(f"argument --out: {err}")
    scheduler = "serial" if args.serial else args.scheduler
    try:
        res = run_sweep(task, points, store=store, scheduler=scheduler, workers=args.workers,
                        progress=not args.quiet, retries=args.retries,
                        rerun_errors=args.rerun_errors)
    except (ValueError, TypeError) as err:
        parser.error(str(err))
    except OSError as err:
        parser.error(f"argument --scheduler: {err}")
    except KeyboardInterrupt:
        done = sum(1 for _ in store.records())
        print(f"{parser.prog}: interrupted; {done} record(s) in {args.out}/points/ (run the "
              "same command again to resume)", file=sys.stderr)
        return 130
    spec_copy = store.path / "spec.toml"
    if Path(args.spec).resolve() != spec_copy.resolve():
        shutil.copyfile(args.spec, spec_copy)
    csv_path = res.write_csv(store.path / "results.csv")
    print(f"{spec.name}: {len(res)} point(s), {res.n_ok} ok, {res.n_error} failed, "
          f"{res.n_resumed} resumed from the store; {res.scheduler} ({res.workers} "
          f"worker(s)), {res.wall_time:.1f} s wall; written {store.path}/points/, {csv_path}")
    if res.n_error:
        first = res.errors[0]["error"]
        print(f"{parser.prog}: {res.n_error} point(s) failed; first: {first['type']}: "
              f"{first['message']}", file=sys.stderr)
        return 1
    return 0
