r"""Symbolic verification of the eta-control derivation and of its implementation.

Modules, one job each:

* :mod:`~etadesign.symbolic.checks`: the :class:`Check` object, the symbolic
  and numerical residual tools, the table and JSON renderers;
* :mod:`~etadesign.symbolic.identities`: the method's identities (complex
  frequency, Park derivative, branch current dynamics, eta-control
  reductions, limiter and back-calculation, REGFM_A1 P-f, mu as arc length),
  gathered from :mod:`~etadesign.symbolic.cf_identities`,
  :mod:`~etadesign.symbolic.eta_identities`, :mod:`~etadesign.symbolic.limiter_identities`
  and :mod:`~etadesign.symbolic.regfm_identities`, on the symbols and CF forms of
  :mod:`~etadesign.symbolic.cf_forms`;
* :mod:`~etadesign.symbolic.errata`: the paper's printed forms against their
  corrections;
* :mod:`~etadesign.symbolic.smallsignal`: the symbolic closed loop built from
  the subsystems' traces along python-control's connection maps
  (:mod:`~etadesign.symbolic.interconnect`), its Jacobian and loop transfer function
  against the numerical linearisation, and the estimators' transfer functions
  (:mod:`~etadesign.symbolic.estimator_transfer`);
* :mod:`~etadesign.symbolic.agreement`: every block's generated update and
  output functions against independently written expected equations.

:func:`run_all` returns every check; :func:`verify_main` is the command-line
entry (``etadesign verify [--json FILE]``).  A check either holds (symbolic
proof and numerical residual within tolerance) or fails; a few are expected
non-identities (``expect_holds=False``): the printed typos and the "can fail"
demonstrations, which show that the checkers do reject a wrong statement.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence

from etadesign.symbolic.checks import Check, checks_json, checks_table

__all__ = ["Check", "run_all", "checks_table", "checks_json", "verify_main", "check_functions"]


def check_functions() -> list[tuple[str, Callable[[], list[Check]]]]:
    """The groups of checks, in report order, as (group name, function) pairs."""
    from etadesign.symbolic import agreement, errata, identities, smallsignal

    def ident() -> list[Check]:
        return [f() for f in identities.IDENTITIES]

    def small() -> list[Check]:
        cl = smallsignal.eta_closed_loop()
        return [smallsignal.smallsignal_jacobian(cl), smallsignal.smallsignal_eta_path(),
                smallsignal.smallsignal_loop_tf(cl), smallsignal.srf_pll_transfer(),
                smallsignal.rho_pll_transfer()]

    def agree() -> list[Check]:
        return [*agreement.agreement_checks(), agreement.sign_flip_demonstration()]

    return [("identities", ident), ("errata", errata.errata_checks),
            ("small signal", small), ("block agreement", agree)]


def run_all(groups: Sequence[str] | None = None) -> list[Check]:
    """Run every check (or the named groups of :func:`check_functions`).

    Returns
    -------
    list of Check
        In report order; names are unique.
    """
    out: list[Check] = []
    for name, fn in check_functions():
        if groups is None or name in groups:
            out += fn()
    names = [c.name for c in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise RuntimeError(f"run_all: duplicate check names {dup}")
    return out


def verify_main(argv: list[str] | None = None) -> int:
    """Command-line entry: print the table of checks, optionally write JSON.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``): ``--json FILE`` writes the list
        of ``{name, statement, holds, max_residual, expected, ...}`` records,
        ``expected`` being ``"holds"`` or ``"fails"`` (an expected non-identity).

    Returns
    -------
    int
        0 when every check has its expected outcome; 1 when a check that
        should hold fails (or an expected non-identity holds, which means its
        checker has stopped discriminating).
    """
    parser = argparse.ArgumentParser(
        prog="etadesign verify",
        description="Symbolic and numerical verification of the eta-control derivation, "
                    "the paper's errata and the blocks' agreement with the derivation.")
    parser.add_argument("--json", metavar="FILE", help="write the checks as JSON to FILE")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    checks = run_all()
    print(checks_table(checks))
    print(f"({time.perf_counter() - t0:.1f} s)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(checks_json(checks) + "\n")
    bad = [c.name for c in checks if not c.ok]
    if bad:
        print("unexpected outcome: " + ", ".join(bad), file=sys.stderr)
        return 1
    return 0
