r"""The worked case: the 9-bus eta loop tuned for :math:`\zeta \ge 5\,\%` and a 50 ms delay.

For each delay placement asked for, the loop is tuned (:func:`etadesign.design.tune`,
K_eta, T_wo, K_wu) for the requirements :math:`\zeta_{min} = 0.05` on every
electromechanical mode (undelayed and delayed loop) and a delay margin of 50 ms, and both
the tuned loop and the method's hand-picked :math:`K_\eta = 0.2` (with the loop's other
values, T_wo = 50 s, K_wu = 100) are verified from fresh loops and in the time domain
(:func:`etadesign.design.verify.verify`: the nonlinear load step, the Padé-delayed load step
for the remote and estimated-admittance placements, the linear retarded loop by the method
of steps).

Run as ``python -m etadesign.design.worked_case --out DIR [--placements aligned,remote]``;
writes DIR/worked_case.json and DIR/worked_case.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from etadesign.design.requirements import Requirements
from etadesign.design.tune import tune
from etadesign.design.verify import verify

__all__ = ["REFERENCE", "worked_case", "worked_case_markdown", "main"]

#: The method's hand-picked design for a 50 ms delay.
REFERENCE = {"eta.K_eta": 0.2}


def worked_case(placements: Sequence[str] = ("aligned", "remote"), *, zeta_min: float = 0.05,
                tau: float = 0.05, starts: int = 3,
                em_band: tuple[float, float] = (0.1, 3.0),
                damping_with_delay: bool = False) -> dict[str, Any]:
    """Tune and verify per placement; returns a JSON-ready record (module docstring).

    ``em_band`` (Hz) selects the modes the damping requirement applies to.
    """
    out: dict[str, Any] = {"case": "wscc9", "zeta_min": zeta_min, "tau_s": tau,
                           "em_band_hz": list(em_band), "damping_with_delay": damping_with_delay,
                           "reference_params": REFERENCE, "placements": {}}
    for pl in placements:
        req = Requirements(zeta_min=zeta_min, delay_margin=tau, placement=pl, em_band=em_band,
                           damping_with_delay=damping_with_delay)
        res = tune("wscc9", req, starts=starts)
        ref = verify("wscc9", REFERENCE, req)
        out["placements"][pl] = {"tuned": res.to_dict(), "reference": ref}
    return out


def _ach(rec: dict[str, Any], name: str) -> str:
    r = rec.get(name)
    if r is None:
        return "—"
    a = r.get("achieved")
    a = f"{a:.4g}" if isinstance(a, float) else str(a)
    return f"{a} ({'met' if r['met'] else '**not met**'})"


def _g(x: float | None) -> str:
    return "—" if x is None else f"{x:.3g}"


def worked_case_markdown(record: dict[str, Any]) -> str:
    """Tuned against reference, per placement: values, requirements, time-domain runs."""
    lines = [f"### Worked case: 9-bus eta loop, ζ ≥ {100 * record['zeta_min']:g} %, "
             f"delay {1e3 * record['tau_s']:g} ms (modes "
             f"{record['em_band_hz'][0]:g}-{record['em_band_hz'][1]:g} Hz)", ""]
    for pl, r in record["placements"].items():
        t, ref = r["tuned"], r["reference"]
        vals = ", ".join(f"{k} = {v:.4g}" for k, v in t["params"].items())
        lines += [f"**{pl}**: tuned {vals} (verified: {t['verified']}); reference "
                  f"K_η = 0.2 (verified: {ref['verified']})", "",
                  "| | tuned | K_η = 0.2 |", "|---|---|---|"]
        for name in ("stability", "zeta_min", "zeta_min_delayed", "delay_margin"):
            lines.append(f"| {name} | {_ach(t['requirements'], name)} | "
                         f"{_ach(ref['requirements'], name)} |")
        for run in ("load_step", "load_step_pade_delay"):
            a = t["verification"].get("time_domain", {}).get(run)
            b = ref.get("time_domain", {}).get(run)
            if a or b:
                def fmt(x: dict | None) -> str:
                    if not x:
                        return "—"
                    if "mu_local" not in x:
                        return f"failed: {x.get('note', '')}"
                    return (f"μ_2(5 s) = {x['mu_local']:.4g}, peak |i| = "
                            f"{x['peak_current_pu']:.4g} pu, "
                            f"{'settles' if x['ok'] else 'does not settle'}")
                lines.append(f"| {run} | {fmt(a)} | {fmt(b)} |")
        ga = t["verification"].get("time_domain", {}).get("dde_growth_rate_per_s")
        gb = ref.get("time_domain", {}).get("dde_growth_rate_per_s")
        if ga is not None or gb is not None:
            lines.append(f"| delayed linear loop, growth rate (1/s) | {_g(ga)} | {_g(gb)} |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m etadesign.design.worked_case --out DIR [--placements P,P]``."""
    from etadesign.design.requirements import PLACEMENTS
    from etadesign.studies.result import json_ready

    p = argparse.ArgumentParser(prog="python -m etadesign.design.worked_case")
    p.add_argument("--out", required=True)
    p.add_argument("--placements", default="aligned,remote")
    p.add_argument("--starts", type=int, default=3)
    p.add_argument("--em-band", default="0.1,3", metavar="LOW,HIGH")
    p.add_argument("--damping-with-delay", action="store_true")
    a = p.parse_args(argv)
    pls = [s.strip() for s in a.placements.split(",")]
    bad = [s for s in pls if s not in PLACEMENTS]
    if bad or a.starts < 1:
        p.error(f"argument --placements: {bad}; accepted: {list(PLACEMENTS)}" if bad
                else "argument --starts: accepted: an integer >= 1")
    lo, hi = (float(x) for x in a.em_band.split(","))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rec: dict[str, Any] = {}
    for pl in pls:            # written after each placement
        one = worked_case([pl], starts=a.starts, em_band=(lo, hi),
                          damping_with_delay=a.damping_with_delay)
        rec = {**one, "placements": {**rec.get("placements", {}), **one["placements"]}}
        (out / "worked_case.json").write_text(json.dumps(json_ready(rec), indent=2) + "\n")
        (out / "worked_case.md").write_text(worked_case_markdown(rec))
    print(worked_case_markdown(rec))
    return 0


if __name__ == "__main__":
    sys.exit(main())
