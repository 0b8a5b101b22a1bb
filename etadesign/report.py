"""The design report: the time-domain comparison of the three controls.

Writes into an output folder: ``comparison.png`` (the response figure),
``comparison.csv`` and ``comparison.md`` (the table), ``report.md`` and
``report.json`` (every number shown).
"""

from __future__ import annotations

import csv
import json
import platform
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from etadesign import __version__
from etadesign.comparison import CONTROL_LABELS, compare_controls
from etadesign.plotting import plot_comparison
from etadesign.scenario import load_step_scenario

__all__ = ["write_report", "TABLE_COLUMNS"]

#: Columns of the comparison table (CSV header and JSON keys).
TABLE_COLUMNS = ("control", "mu_h", "mu", "mu_meas_h", "mu_meas", "mu_h_ratio", "mu_ratio",
                 "mu_meas_h_ratio", "mu_meas_ratio", "nadir_hz", "rocof_hz_s",
                 "peak_current_pu", "max_eta_deviation", "rms_eta_deviation")


def _rows(summaries) -> list[dict[str, Any]]:
    rows = []
    for s in summaries:
        d = s.as_dict()
        row = {k: d[k] for k in TABLE_COLUMNS if k in d}
        for k in ("mu_h", "mu", "mu_meas_h", "mu_meas"):
            row[f"{k}_ratio"] = s.ratios.get(k, float("nan"))
        rows.append({k: row[k] for k in TABLE_COLUMNS})
    return rows


def _markdown(rows, t_mu: float) -> str:
    head = ("| control | μ_h@{t} (exact) | μ@{t} (exact) | μ_h@{t} (meas.) | μ@{t} (meas.) | "
            "μ_h / Std | μ / Std | μ_h / Std (meas.) | nadir (Hz) | RoCoF (Hz/s) | "
            "peak |i| (pu) |").format(t=f"{t_mu:g}s")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lines.append(
            f"| {CONTROL_LABELS.get(r['control'], r['control'])} | {r['mu_h']:.4g} | "
            f"{r['mu']:.4g} | {r['mu_meas_h']:.4g} | {r['mu_meas']:.4g} | "
            f"{r['mu_h_ratio']:.3g} | {r['mu_ratio']:.3g} | {r['mu_meas_h_ratio']:.3g} | "
            f"{r['nadir_hz']:.4f} | {r['rocof_hz_s']:.4f} | {r['peak_current_pu']:.3f} |")
    return "\n".join(lines)


def write_report(out: str | Path = "report", *, case: str = "thevenin", t_final: float = 30.0,
                 t_mu: float = 5.0, progress: bool = True) -> dict[str, Any]:
    """Run the default design study and write the report files into ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    case : {"thevenin"}
        Plant.
    t_final : float
        Horizon of the load-step simulations (s).
    t_mu : float
        Time at which mu is read (s).

    Returns
    -------
    dict
        The content of ``report.json``.
    """
    if case != "thevenin":
        raise ValueError(f"write_report: case {case!r} is not one of ['thevenin']")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_step_scenario(t_final=t_final)
    responses, summaries = compare_controls(scenario=scenario, t_mu=t_mu, progress=progress)
    rows = _rows(summaries)
    fig = plot_comparison(responses, title=f"Thevenin plant — {scenario.name} at t = "
                          f"{scenario.events[0].t:g} s")
    fig.savefig(out / "comparison.png")
    with open(out / "comparison.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=TABLE_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    table = _markdown(rows, t_mu)
    (out / "comparison.md").write_text(table + "\n")
    data = {
        "etadesign_version": __version__, "python_control_version": ct.__version__,
        "python": platform.python_version(), "case": case,
        "scenario": {"name": scenario.name, "events": [e.describe() for e in scenario.events],
                     "t_final_s": t_final},
        "synchronisation_frame": next(iter(responses.values())).frame,
        "mu_time_s": t_mu,
        "mu_variants": {"exact": "model CF, chords |Δ ln v| at jumps",
                        "measured": "CF through a 10 ms first-order derivative filter"},
        "comparison": rows,
        "wall_time_s": {s.control: s.wall_time_s for s in summaries},
    }
    (out / "report.json").write_text(json.dumps(_finite(data), indent=2) + "\n")
    md = [f"# etadesign report — {case}", "",
          f"Scenario: {scenario.name} ({'; '.join(data['scenario']['events'])}), "
          f"{t_final:g} s; IBR synchronisation frame: {data['synchronisation_frame']}.", "",
          "## Time-domain comparison of the three controls", "", table, "",
          "μ is dimensionless (ρ in 1/s, ω in rad/s); ratios are to the Standard control. "
          "Nadir and RoCoF (100 ms window) of the grid frequency.", "",
          "![comparison](comparison.png)", ""]
    (out / "report.md").write_text("\n".join(md))
    return data


def _finite(obj: Any) -> Any:
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj
