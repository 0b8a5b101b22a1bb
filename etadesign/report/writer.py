"""The design report: the time-domain comparison of the three controls.

Writes into an output folder: ``comparison.png`` (the response figure),
``comparison.csv`` and ``comparison.md`` (the table), ``delay_gain.png``,
``report.md``, ``report.html`` (figures embedded) and ``report.json`` (every
number shown, layout in ``report_schema.json``).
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
from etadesign.plants import wscc9_plant
from etadesign.report.design import loop_figures, plot_delay_gain
from etadesign.report.extra import check_include, extra_sections
from etadesign.report.page import html_page
from etadesign.report.plotting import plot_comparison
from etadesign.report.progress import stages, tick
from etadesign.report.tables import comparison_markdown
from etadesign.report.verdict import gap_sentence, mu_variant_gap, report_verdict, verdict_markdown
from etadesign.report.wscc9 import WSCC9_STAGES, wscc9_section
from etadesign.scenario import load_step_scenario
from etadesign.studies.comparison import METER_SETTLE_S, compare_controls
from etadesign.studies.design import design_study

__all__ = ["write_report", "TABLE_COLUMNS", "SCHEMA_VERSION", "schema_path", "STATUS_COLUMNS"]

#: Version of the report.json layout described by ``report_schema.json``.
SCHEMA_VERSION = 1


def schema_path() -> Path:
    """Path of the JSON schema of ``report.json`` (``etadesign/report/report_schema.json``)."""
    return Path(__file__).with_name("report_schema.json")

#: Columns of the comparison table (CSV header and JSON keys).  ``nadir_deviation_hz`` and
#: ``rocof_signed_hz_s`` are negative for a falling frequency; ``nadir_hz`` (the same
#: number) and ``rocof_hz_s`` (its magnitude) are kept for earlier readers.  ``status``,
#: ``normal``, ``status_note``: the run's status (:func:`etadesign.studies.run_status`);
#: the numbers of an abnormal run are withheld (empty in the CSV, null in the JSON).
STATUS_COLUMNS = ("status", "normal", "status_note")
TABLE_COLUMNS = ("control", "mu_h", "mu", "mu_meas_h", "mu_meas", "mu_h_ratio", "mu_ratio",
                 "mu_meas_h_ratio", "mu_meas_ratio", "nadir_deviation_hz", "rocof_signed_hz_s",
                 "nadir_hz", "rocof_hz_s", "peak_current_pu", "max_eta_deviation",
                 "rms_eta_deviation", *STATUS_COLUMNS)


def _rows(summaries) -> list[dict[str, Any]]:
    rows = []
    for s in summaries:
        d = s.as_dict()
        row = {k: d[k] for k in TABLE_COLUMNS if k in d}
        for k in ("mu_h", "mu", "mu_meas_h", "mu_meas"):
            row[f"{k}_ratio"] = s.ratios.get(k, float("nan"))
        rows.append({k: row[k] for k in TABLE_COLUMNS})
    return rows


def _header(case: str, scenario, frame: str | None, t_final: float,
            t_mu: float) -> dict[str, Any]:
    """The provenance and conventions block of report.json."""
    return {
        "schema_version": SCHEMA_VERSION, "etadesign_version": __version__,
        "python_control_version": ct.__version__, "python": platform.python_version(),
        "case": case,
        "scenario": {"name": scenario.name, "events": [e.describe() for e in scenario.events],
                     "t_final_s": t_final},
        "synchronisation_frame": frame, "mu_time_s": t_mu,
        "mu_variants": {"exact": "model CF, chords |Δ ln v| at jumps",
                        "measured": "CF through a 10 ms first-order derivative filter"},
    }


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=TABLE_COLUMNS)
        w.writeheader()
        w.writerows([{k: "" if isinstance(v, float) and not np.isfinite(v) else v
                      for k, v in r.items()} for r in rows])


def write_report(out: str | Path = "report", *, case: str = "thevenin", t_final: float = 30.0,
                 t_mu: float = 5.0, analysis: bool = True, progress: bool = True,
                 taus: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1),
                 include: tuple[str, ...] = ()) -> dict[str, Any]:
    """Run the default design study and write the report files into ``out``.

    Parameters
    ----------
    out : path
        Output folder (created).
    case : {"thevenin", "wscc9"}
        Plant.
    t_final : float
        Horizon of the load-step simulations (s).
    t_mu : float
        Time at which mu is read (s).
    analysis : bool
        Include the linear study (modes, margins, delay-gain map).
    progress : bool
        Progress bars: one per study, named, and an overall count of the studies.
    taus : tuple of float
        Delays of the delay-gain map (s).
    include : tuple of str
        Optional sections after the default report (:mod:`etadesign.report.extra`):
        ``"estimators"``, ``"noise"`` (wscc9 only), ``"tuning"``.

    Returns
    -------
    dict
        The content of ``report.json`` (schema: ``etadesign/report/report_schema.json``).
    """
    if case not in ("thevenin", "wscc9"):
        raise ValueError(f"write_report: case {case!r} is not one of ['thevenin', 'wscc9']")
    include = check_include(include, case)      # before any run
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if case == "wscc9":
        return _write_wscc9(out, t_final, t_mu, progress, analysis, taus, include)
    bar = stages(progress, 2 if analysis else 1, "report (thevenin)")
    scenario = load_step_scenario(t_final=t_final)
    responses, summaries = compare_controls(scenario=scenario, t_mu=t_mu, progress=progress)
    tick(bar, "load step")
    rows = _rows(summaries)
    t_ev = scenario.events[0].t
    t_read = min(t_mu, t_final)
    fig = plot_comparison(responses, title=f"Thevenin plant — {scenario.name} at t = "
                          f"{t_ev:g} s", t_event=t_ev, t_mu=t_read)
    fig.savefig(out / "comparison.png")
    import matplotlib.pyplot as plt
    plt.close(fig)
    figures = ["comparison.png"]
    _write_csv(out / "comparison.csv", rows)
    table = comparison_markdown(rows, t_mu)
    (out / "comparison.md").write_text(table + "\n")
    gap = None
    if t_read >= t_ev + METER_SETTLE_S and "eta" in responses:
        gap = mu_variant_gap(responses["eta"], t_read, t_ev)
    data: dict[str, Any] = {
        **_header(case, scenario, next(iter(responses.values())).frame, t_final, t_mu),
        "comparison": rows,
        "engine": next(iter(responses.values())).engine,
        "solver": next(iter(responses.values())).method,
        "wall_time_s": {s.control: s.wall_time_s for s in summaries},
    }
    if gap is not None:
        data["mu_variant_gap"] = {"eta": gap}
    sections = ["## Time-domain comparison of the three controls", "", table, "",
                "μ is dimensionless (ρ in 1/s, ω in rad/s); ratios are to the Standard control. "
                "Nadir deviation (lowest grid frequency minus 60 Hz) and RoCoF (largest slope "
                "over a 100 ms window) of the grid frequency, both negative for a falling "
                "frequency.", ""]
    if gap is not None:
        sections += [gap_sentence(gap, "Exact vs measured μ of η-control", t_read), ""]
    sections += ["![comparison](comparison.png)", ""]
    if analysis:
        study = design_study(taus=taus, progress=progress, on_loop=loop_figures(out)).to_dict()
        tick(bar, "linear study")
        study["loop_figure"] = "loop_eta.png"
        data.update(study)
        plot_delay_gain(study["delay_gain_map"]).savefig(out / "delay_gain.png")
        figures += [study.pop("loop_figure"), *_delayed_figures(study), "delay_gain.png"]
        sections += _analysis_markdown(study)
    if bar is not None:
        bar.close()
    extra, extra_md, extra_figs = extra_sections(out, case, include)
    data.update(extra)
    sections += extra_md
    figures += extra_figs
    data["figures"] = figures
    data["verdict"] = report_verdict(data, analysis=analysis)
    data = _finite(data)
    (out / "report.json").write_text(json.dumps(data, indent=2) + "\n")
    md = [f"# etadesign report — {case}", "",
          f"Scenario: {scenario.name} ({'; '.join(data['scenario']['events'])}), "
          f"{t_final:g} s; IBR synchronisation frame: {data['synchronisation_frame']}.", "",
          *verdict_markdown(data["verdict"]), *sections]
    text = "\n".join(md)
    (out / "report.md").write_text(text)
    (out / "report.html").write_text(html_page(text, out))
    return data


def _write_wscc9(out: Path, t_final: float, t_mu: float, progress: bool, analysis: bool,
                 taus: tuple[float, ...], include: tuple[str, ...] = ()) -> dict[str, Any]:
    """The 9-bus report: the method's studies beside its tables, and the linear study."""
    bar = stages(progress, WSCC9_STAGES + (1 if analysis else 0), "report (wscc9)")
    data9, md9, figs, load = wscc9_section(out, t_load=t_final, progress=progress,
                                           overall=bar)
    if analysis:
        study = design_study(taus=taus, plant_factory=wscc9_plant, progress=progress,
                             on_loop=loop_figures(out)).to_dict()
        tick(bar, "linear study")
        plot_delay_gain(study["delay_gain_map"]).savefig(out / "delay_gain.png")
        figs = figs + ["loop_eta.png", *_delayed_figures(study), "delay_gain.png"]
        data9.update(study)
        md9 = md9 + _analysis_markdown(study)
    if bar is not None:
        bar.close()
    extra, extra_md, extra_figs = extra_sections(out, "wscc9", include)
    data9.update(extra)
    md9 = md9 + extra_md
    figs = figs + extra_figs
    rows = _rows(load.summaries)
    _write_csv(out / "comparison.csv", rows)
    first = load.responses.get("eta", next(iter(load.responses.values())))
    data: dict[str, Any] = {
        **_header("wscc9", load.scenario, first.frame, t_final, t_mu),
        "comparison": rows, "engine": first.engine, "solver": first.method,
        "figures": figs, **data9,
    }
    data["verdict"] = report_verdict(data, analysis=analysis)
    data = _finite(data)
    (out / "report.json").write_text(json.dumps(data, indent=2) + "\n")
    text = "\n".join([
        "# etadesign report — wscc9", "",
        f"WSCC 9-bus system, the IBR at bus 2 through transformer 2–7 (η-control's adjacent "
        f"bus 7); two-axis machines with IEEE Type-1 exciters, TGOV1 governors and AGC; "
        f"constant-impedance loads; IBR frame: {first.frame}.", "",
        *verdict_markdown(data["verdict"]), *md9])
    (out / "report.md").write_text(text)
    (out / "report.html").write_text(html_page(text, out))
    return data


def _delayed_figures(study: dict[str, Any]) -> list[str]:
    """The delayed loops' figures of the design study (one per delayed margins row)."""
    return [r["loop_figure"] for r in study["margins"] if "loop_figure" in r]


def _analysis_markdown(study: dict[str, Any]) -> list[str]:
    op = study["operating_point"]
    grid = (f" grid EMF {op['E_grid_pu']:.4f} pu at {op['delta_grid_deg']:.2f}°;"
            if "E_grid_pu" in op else "")
    lines = ["## Operating point", "",
             f"IBR terminal v_h = {op['v_h_pu'][0]:.4f}{op['v_h_pu'][1]:+.4f}j pu, remote bus "
             f"v_k = {op['v_k_pu'][0]:.4f}{op['v_k_pu'][1]:+.4f}j pu, P = {op['P_pu']:.3f} pu, "
             f"Q = {op['Q_pu']:.3f} pu;{grid} max |dx/dt| at t = 0: "
             f"{op['equilibrium_residual']:.1e}.", "",
             "## Modes of the η closed loop (K_η = 1, no delay)", "",
             "Structural zero modes (|λ| < 1e-3 1/s) left out.", "",
             "| eigenvalue (1/s) | f (Hz) | ζ | dominant states (participation) |",
             "|---|---|---|---|"]
    for m in study["modes"]:
        re, im = m["eigenvalue_real"], m["eigenvalue_imag"]
        dom = ", ".join(f"{d['state']} ({d['participation']:.2f})" for d in m["dominant"])
        lines.append(f"| {re:.4g} {im:+.4g}j | {m['frequency_hz']:.3f} | "
                     f"{m['damping_ratio']:.4f} | {dom} |")
    em = study["electromechanical_modes"]
    if em:
        lines += ["", "Electromechanical mode(s): " + "; ".join(
            f"{m['frequency_hz']:.3f} Hz, ζ = {m['damping_ratio']:.4f}" for m in em)
            + ". With the stiff IBR bus and undamped machines (D = 0, no stabiliser), the swing "
            "mode is barely damped; the delay–gain boundary below is set by it at larger delays."]
    lines += ["", "## Margins of the loop opened at the η current reference", "",
              "Characteristic loci of the 2×2 return ratio, τ an exact delay (e^{-sτ}) on the "
              "η current path (the delay–gain map's *aligned* placement), ω from 0.1 rad/s. "
              "Every margin is gated on the delayed closed loop's stability (its exact "
              "rightmost root): an unstable loop has none. The gain margin is K*/K_η for that "
              "loop. PM, ω_c and DM(ω_c) belong to one crossover (the smallest |PM|); the "
              "critical delay margin (smallest over the crossovers) is given with its own "
              "crossover.", "",
              "| K_η | τ (ms) | placement | closed loop | rightmost root (1/s) | GM (dB) | "
              "PM (°) | ω_c (rad/s) | DM at ω_c (ms) | critical DM (ms) | at ω (rad/s) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in study["margins"]:
        stable = r.get("closed_loop_stable")

        def f(v, scale=1.0, fmt=".3g", stable=stable):
            if stable is False:
                return "unstable"
            return "∞" if v is None else format(v * scale, fmt)
        root = r.get("rightmost_root")
        root_txt = "–" if root is None else f"{root[0]:.3g} {root[1]:+.3g}j"
        verdict = {True: "stable", False: "**unstable**"}.get(stable, "not checked")
        lines.append(f"| {r['k_eta']:g} | {r['tau_s'] * 1e3:g} | {r['placement']} | {verdict} | "
                     f"{root_txt} | {f(r['gain_margin_db'])} | {f(r['phase_margin_deg'])} | "
                     f"{f(r['gain_crossover_rad_s'])} | "
                     f"{f(r.get('delay_margin_at_crossover_s'), 1e3)} | "
                     f"{f(r['delay_margin_s'], 1e3)} | "
                     f"{f(r.get('delay_margin_crossover_rad_s'))} |")
    lines += ["", "![loop](loop_eta.png)", ""]
    for r in study["margins"]:
        if r.get("loop_figure"):
            lines += [f"![loop, K_η = {r['k_eta']:g}, τ = {r['tau_s'] * 1e3:g} ms]"
                      f"({r['loop_figure']})", ""]
    lines += ["## Delay–gain map", "",
              "Largest stable K_η for each delay (bisection on the rightmost exact root).", "",
              "| τ (ms) | " + " | ".join(f"K* ({k})" for k in study["delay_gain_map"]) + " |",
              "|---|" + "---|" * len(study["delay_gain_map"])]
    maps = study["delay_gain_map"]
    first = next(iter(maps.values()))
    for i, tau in enumerate(first["tau_s"]):
        cells = []
        for d in maps.values():
            v = d["k_eta_limit"][i]
            cells.append(f"≥ {d['k_max_searched']:g}" if v is None else f"{v:.4g}")
        lines.append(f"| {tau * 1e3:g} | " + " | ".join(cells) + " |")
    lines += ["", "The method's points: " + "; ".join(
        f"{name}: (τ = {p['tau_s'] * 1e3:g} ms, K_η = {p['k_eta']:g}) "
        f"{'stable' if p['stable'] else 'unstable'} (rightmost root "
        f"{p['rightmost_root'][0]:.3g}{p['rightmost_root'][1]:+.3g}j)"
        for name, d in maps.items() for p in d["points"]) + ".", "",
        " ".join(f"*{name}* ({d.get('law', 'known')} law): {d['description']}."
                 if "description" in d else f"*{name}*." for name, d in maps.items()),
        "", "![delay-gain](delay_gain.png)", ""]
    return lines


def _finite(obj: Any) -> Any:
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj
