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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import control as ct
import numpy as np

from etadesign import __version__
from etadesign.comparison import (
    CONTROL_LABELS,
    METER_SETTLE_S,
    STATUS_WORDS,
    compare_controls,
)
from etadesign.metrics import mu_split, value_at
from etadesign.plotting import plot_comparison
from etadesign.scenario import load_step_scenario

__all__ = ["write_report", "TABLE_COLUMNS", "SCHEMA_VERSION", "schema_path", "markdown_table",
           "comparison_markdown", "escape_cell", "report_verdict", "verdict_markdown",
           "mu_variant_gap",
           "status_cell", "number_cell", "abnormal_runs", "STATUS_COLUMNS"]

#: Version of the report.json layout described by ``report_schema.json``.
SCHEMA_VERSION = 1


def schema_path() -> Path:
    """Path of the JSON schema of ``report.json``."""
    return Path(__file__).with_name("report_schema.json")

#: Columns of the comparison table (CSV header and JSON keys).  ``nadir_deviation_hz`` and
#: ``rocof_signed_hz_s`` are negative for a falling frequency; ``nadir_hz`` (the same
#: number) and ``rocof_hz_s`` (its magnitude) are kept for earlier readers.  ``status``,
#: ``normal``, ``status_note``: the run's status (:func:`etadesign.comparison.run_status`);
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


def _fmt(v: Any, spec: str) -> str:
    """A table cell: '–' for a missing or non-finite number."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return format(v, spec)


def status_cell(row: Any) -> str:
    """The status column of a table row: ``"normal"`` or the short account of the status.

    ``row``: a dict or an object with ``status`` (and ``status_note``); a row without
    one counts as normal.
    """
    get = row.get if isinstance(row, dict) else lambda k, d=None: getattr(row, k, d)
    status = get("status", "normal") or "normal"
    return "normal" if status == "normal" else (get("status_note", "") or status)


def number_cell(row: Any, v: Any, spec: str) -> str:
    """A number of a table row, or the row's status word when its run is not normal.

    Never a plain number under the normal columns for a diverged, unstable or
    out-of-bounds run (:data:`etadesign.comparison.STATUS_WORDS`).
    """
    get = row.get if isinstance(row, dict) else lambda k, d=None: getattr(row, k, d)
    status = get("status", "normal") or "normal"
    if status != "normal":
        return STATUS_WORDS.get(status, status)
    return _fmt(v, spec)


def escape_cell(text: Any) -> str:
    """A Markdown table cell: ``|`` escaped (GFM), newlines folded into spaces."""
    return str(text).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """GFM table lines: every header and data cell escaped, one delimiter row.

    Raises ValueError if a row has not as many cells as the header.
    """
    for r in rows:
        if len(r) != len(header):
            raise ValueError(f"markdown_table: a row has {len(r)} cells, the header "
                             f"{len(header)}: {list(r)!r}")
    lines = ["| " + " | ".join(escape_cell(h) for h in header) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(escape_cell(c) for c in r) + " |" for r in rows]
    return lines


def comparison_markdown(rows: list[dict[str, Any]], t_mu: float) -> str:
    """The comparison table (Markdown), ``rows`` as in ``report.json`` ``comparison``."""
    t = f"{t_mu:g}s"
    head = ["control", f"μ_h@{t} (exact)", f"μ@{t} (exact)", f"μ_h@{t} (meas.)",
            f"μ@{t} (meas.)", "μ_h / Std", "μ / Std", "μ_h / Std (meas.)",
            "nadir deviation (Hz)", "RoCoF (Hz/s, signed)", "peak |i| (pu)", "run status"]
    body = []
    for r in rows:
        cells = [CONTROL_LABELS.get(r["control"], r["control"])]
        cells += [number_cell(r, r[k], ".4g") for k in ("mu_h", "mu", "mu_meas_h", "mu_meas")]
        cells += [number_cell(r, r[k], ".3g")
                  for k in ("mu_h_ratio", "mu_ratio", "mu_meas_h_ratio")]
        cells += [number_cell(r, r["nadir_deviation_hz"], "+.4f"),
                  number_cell(r, r["rocof_signed_hz_s"], "+.4f"),
                  number_cell(r, r["peak_current_pu"], ".3f"), status_cell(r)]
        body.append(cells)
    return "\n".join(markdown_table(head, body))


def mu_variant_gap(resp, t_mu: float, t_event: float, t_fast: float = METER_SETTLE_S
                   ) -> dict[str, Any]:
    """Where the exact and measured mu_h of a response come from (:func:`mu_split`).

    Also |v_h| just before and after the event and at ``t_event + t_fast`` (pu).
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    h = getattr(resp, "ibr_bus", "h")
    t = resp.time
    i_left = int(np.searchsorted(t, t_event, side="left"))
    i_right = int(np.searchsorted(t, t_event, side="right")) - 1
    v = y["v_h_mag"]
    return {"t_fast_s": t_fast,
            "exact": mu_split(t, y[f"mu_{h}"], t_event, t_fast, t_mu),
            "measured": mu_split(t, y[f"mu_meas_{h}"], t_event, t_fast, t_mu),
            "v_h_before_pu": float(v[i_left]), "v_h_after_pu": float(v[i_right]),
            "v_h_fast_pu": value_at(t, v, t_event + t_fast)}


def _gap_sentence(gap: dict[str, Any], label: str, t_mu: float) -> str:
    """One line: why the exact mu_h of a control exceeds its measured one."""
    ex, me = gap["exact"], gap["measured"]
    tot_e = sum(ex.values())
    tot_m = sum(me.values())
    ms = f"{gap['t_fast_s'] * 1e3:g} ms"
    back = abs(gap["v_h_fast_pu"] - gap["v_h_before_pu"]) < \
        0.1 * abs(gap["v_h_after_pu"] - gap["v_h_before_pu"])
    return (f"{label}: exact μ_h@{t_mu:g}s = {tot_e:.3g} against {tot_m:.3g} measured. Of the "
            f"exact value, {ex['jump']:.3g} is the chord of the algebraic jump of v_h at the "
            f"step (|v_h| {gap['v_h_before_pu']:.4f} → {gap['v_h_after_pu']:.4f} pu) and "
            f"{ex['fast']:.3g} the path of v_h in the next {ms} "
            + (f"(back to {gap['v_h_fast_pu']:.4f} pu)" if back else
               f"(to {gap['v_h_fast_pu']:.4f} pu)")
            + f"; the 10 ms meter sees no jump and averages that out-and-back excursion to "
            f"{me['fast']:.3g}. After {ms} the variants add {ex['rest']:.3g} (exact) and "
            f"{me['rest']:.3g} (measured).")


def default_k_eta() -> float:
    """K_eta of the eta-control block by default (the gain of the mode table)."""
    from blocks.eta import eta_control

    return float(next(p.default for p in eta_control.spec().params if p.name == "K_eta"))


def _delay_limit(maps: dict[str, Any], k: float) -> dict[str, Any]:
    """Per placement: the largest grid delay with K*(tau) > k and the first with K* <= k."""
    out = {}
    for name, d in maps.items():
        stable, unstable, k_at = None, None, None
        for tau, lim in zip(d["tau_s"], d["k_eta_limit"], strict=True):
            ok = lim is None or lim > k        # None: stable up to k_max_searched >= k
            if ok and unstable is None:
                stable = tau
            elif not ok and unstable is None:
                unstable, k_at = tau, lim
        out[name] = {"k_eta": k, "tau_stable_s": stable, "tau_unstable_s": unstable,
                     "k_limit_at_unstable": k_at,
                     "k_max_searched": d["k_max_searched"]}
    return out


def _ratio_block(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    by = {r["control"]: r for r in rows}
    std = by.get("standard", {})
    out = {}
    for c in ("regfm_a1", "eta"):
        if c not in by:
            continue
        out[c] = {k: by[c][k] for k in ("mu_h_ratio", "mu_ratio", "mu_meas_h_ratio",
                                         "mu_meas_ratio")}
        bad = by[c] if by[c].get("status", "normal") != "normal" else \
            std if std.get("status", "normal") != "normal" else None
        out[c]["status"] = "normal" if bad is None else bad["status"]
        out[c]["status_note"] = "" if bad is None else (
            ("" if bad is by[c] else "Standard: ") + (bad.get("status_note") or bad["status"]))
    return out


def abnormal_runs(data: dict[str, Any]) -> tuple[int, list[dict[str, Any]]]:
    """The runs of a report that are not normal operating trajectories.

    Reads the per-run rows of ``data`` (as written to ``report.json``): the comparison
    (or, for the 9-bus case, its load step and fault), the sensitivities, the R/X,
    current-limit and delay studies.  Returns the number of runs read and a list of
    ``{"where", "run", "status", "status_note"}`` for the abnormal ones.  A sensitivity
    row stands for its pair of runs and counts as one.
    """
    groups: list[tuple[str, list[dict[str, Any]], Any]] = []
    w9 = data.get("wscc9") or {}

    def label(r):
        return CONTROL_LABELS.get(r.get("control"), r.get("control", "?"))
    if w9:
        groups += [("load step", w9.get("load_step") or [], label),
                   ("fault", w9.get("fault") or [], label),
                   ("REGFM_A1 m_p sensitivity", w9.get("regfm_a1_m_p_sensitivity") or [],
                    lambda r: f"m_p = {r['m_p']:g}"),
                   ("η estimator sensitivity", w9.get("eta_estimator_sensitivity") or [],
                    lambda r: f"{r['estimator']} estimator"),
                   ("R/X", (w9.get("rx") or {}).get("rows") or [],
                    lambda r: f"X/R {r['x_over_r']}, {label(r)}"),
                   ("current limits", (w9.get("current_limits") or {}).get("rows") or [],
                    lambda r: f"i_max = {r['i_max_pu']:g} pu"),
                   ("delay", (w9.get("delay") or {}).get("rows") or [],
                    lambda r: f"τ = {1e3 * r['tau_s']:g} ms ({r['placement']}), "
                              f"K_η = {r['k_eta']:g}")]
    else:
        groups.append(("load step", data.get("comparison") or [], label))
    n, bad = 0, []
    for where, rows, name in groups:
        for r in rows:
            n += 1
            st = r.get("status", "normal") or "normal"
            if st != "normal":
                bad.append({"where": where, "run": name(r), "status": st,
                            "status_note": r.get("status_note") or st})
    return n, bad


def report_verdict(data: dict[str, Any], *, analysis: bool) -> dict[str, Any]:
    """The verdict at the top of the report, computed from the run's own numbers.

    Reads ``data`` as written to ``report.json``: the comparison rows (mu ratios to
    Standard), for the 9-bus case the fault study and the paper comparison, and (with
    ``analysis``) the mode table, the electromechanical modes, the margins and the
    delay-gain map.  Returns the ``verdict`` object of ``report.json``: the numbers and
    ``lines``, the sentences of the report (nothing in them is written by hand).
    """
    t_mu = data["mu_time_s"]
    v: dict[str, Any] = {"mu_time_s": t_mu, "load_step_ratios": _ratio_block(data["comparison"])}
    lines = []

    def ratios_text(block, what):
        parts = [f"{CONTROL_LABELS[c]} {r['mu_meas_h_ratio']:.3g} measured / "
                 f"{r['mu_h_ratio']:.3g} exact at the IBR bus (whole network "
                 f"{r['mu_meas_ratio']:.3g} / {r['mu_ratio']:.3g})"
                 if r.get("status", "normal") == "normal" else
                 f"{CONTROL_LABELS[c]} not compared ({r['status_note']})"
                 for c, r in block.items()]
        return f"**μ@{t_mu:g}s relative to Standard, {what}:** " + "; ".join(parts) + "."

    n_runs, bad = abnormal_runs(data)
    v["runs_read"], v["abnormal_runs"] = n_runs, bad
    if bad:
        lines.append(f"**Runs that are not normal: {len(bad)} of {n_runs}** (their numbers are "
                     "withheld from the tables, their ratios not computed): " + "; ".join(
                         f"{b['where']}, {b['run']}: {b['status_note']}" for b in bad) + ".")
    else:
        lines.append(f"**Every run is normal** ({n_runs} runs: none diverged, none linearly "
                     "unstable at t = 0, none out of the operating bounds at the end).")
    lines.append(ratios_text(v["load_step_ratios"], "load step"))
    w9 = data.get("wscc9")
    if w9:
        fault = [{"control": s["control"], **{f"{k}_ratio": s["ratios"].get(k, float("nan"))
                                              for k in ("mu_h", "mu", "mu_meas_h", "mu_meas")},
                  "status": s.get("status", "normal"), "status_note": s.get("status_note", "")}
                 for s in w9["fault"]]
        v["fault_ratios"] = _ratio_block(fault)
        lines.append(ratios_text(v["fault_ratios"], "fault"))
        paper = [r for r in data.get("paper_comparison", []) if r["variant"] == "measured"]
        held = [r for r in paper if not r.get("normal", True)]
        paper = [r for r in paper if r.get("normal", True)]
        off = [r for r in paper if not 0.5 <= r["ratio"] <= 2]
        v["paper_rows_outside_half_to_double"] = len(off)
        v["paper_rows_withheld"] = len(held)
        lines.append(f"**Against the published ratios** (measured variant): "
                     f"{len(paper) - len(off)} of {len(paper)} within a factor 2"
                     + (": outside, " + "; ".join(
                         f"{r['study']} {r['quantity']} {CONTROL_LABELS[r['control']]} "
                         f"{r['toolkit']:.3g} vs {r['paper']:g}" for r in off) if off else "")
                     + (f"; {len(held)} withheld (abnormal run: " + "; ".join(
                         f"{r['study']} {r['quantity']} {CONTROL_LABELS[r['control']]} "
                         f"{r['status']}" for r in held) + ")" if held else "")
                     + " (table and notes below).")
        lim = w9.get("regfm_a1_current_limit")
        if lim:
            def peak(x):
                return "withheld (the run is not normal)" if x is None or not np.isfinite(x) \
                    else f"{x:.3f} pu"
            lines.append(f"**REGFM_A1 current limit** in the base studies: "
                         f"{lim['i_max_pu']:g} pu; its peak |i| is "
                         f"{peak(lim['peak_load_step_pu'])} (load step) and "
                         f"{peak(lim['peak_fault_pu'])} (fault): "
                         + {False: "inactive.", True: "ACTIVE.", None: "not assessed."}[
                             lim["active"]])
        dly = (w9.get("delay") or {}).get("rows") or []
        if dly:
            v["delay_time_domain"] = [{k: r.get(k) for k in ("placement", "tau_s", "k_eta",
                                                             "verdict", "agrees", "status")}
                                      for r in dly]
            lines.append("**Exact delay in the time domain** (load step): " + "; ".join(
                f"τ = {1e3 * r['tau_s']:g} ms ({r['placement']}), K_η = {r['k_eta']:g}: "
                f"{r['verdict']}" + ("" if r.get("status", "normal") == "normal"
                                     else f" (run {r.get('status_note') or r['status']})")
                for r in dly) + (
                "; the delay–gain map's verdict agrees at every point." if all(
                    r["agrees"] for r in dly) else "; the map DISAGREES at some point."))
    if not analysis:
        v.update(eta_loop_stable=None, not_assessed=[
            "stability of the η closed loop and its modes", "the electromechanical mode",
            "stability margins", "the delay–gain map and the delay limit at the default gain"])
        lines.append("**Not assessed in this run** (--no-analysis): " + "; ".join(
            v["not_assessed"]) + ". Run the report without --no-analysis for them.")
        v["lines"] = lines
        return v
    k0 = default_k_eta()
    modes = data["modes"]
    right = max(modes, key=lambda m: m["eigenvalue_real"])
    stable = bool(right["eigenvalue_real"] < 0)
    v.update(eta_loop_stable=stable, k_eta_default=k0,
             rightmost_mode={k: right[k] for k in ("eigenvalue_real", "eigenvalue_imag",
                                                    "frequency_hz", "damping_ratio")})
    rm = f"{right['eigenvalue_real']:.3g} ± {abs(right['eigenvalue_imag']):.4g}j 1/s"
    em = data.get("electromechanical_modes") or []
    is_em = any(abs(m["eigenvalue_real"] - right["eigenvalue_real"]) < 1e-9
                and abs(abs(m["eigenvalue_imag"]) - abs(right["eigenvalue_imag"])) < 1e-9
                for m in em)
    lines.append(f"**η closed loop (K_η = {k0:g}, no delay): "
                 + ("stable" if stable else "UNSTABLE") + f"**; rightmost mode {rm} "
                 f"({right['frequency_hz']:.3g} Hz, ζ = {100 * right['damping_ratio']:.2g} %)"
                 + (", the electromechanical swing mode." if is_em else "."))
    dl = _delay_limit(data["delay_gain_map"], k0)
    v["delay_limit_at_default_gain"] = dl
    parts = []
    for name, d in dl.items():
        if d["tau_unstable_s"] is None:
            parts.append(f"{name}: stable over the whole grid (to "
                         f"{1e3 * data['delay_gain_map'][name]['tau_s'][-1]:g} ms)")
        elif d["tau_stable_s"] is None:
            parts.append(f"{name}: unstable already at τ = {1e3 * d['tau_unstable_s']:g} ms")
        else:
            parts.append(f"{name}: the limit lies between τ = {1e3 * d['tau_stable_s']:g} ms "
                         f"(stable) and {1e3 * d['tau_unstable_s']:g} ms "
                         f"(K* = {d['k_limit_at_unstable']:.3g} < {k0:g})")
    m0 = next((m for m in data.get("margins", []) if m["k_eta"] == k0 and m["tau_s"] == 0.0),
              None)
    margin_txt = ""
    if stable and m0 is not None and m0.get("delay_margin_s") is not None:
        v["delay_margin_eta_current_s"] = m0["delay_margin_s"]
        # the critical delay margin is attained at its own crossover, which need not be
        # the crossover of the reported phase margin
        w_dm = m0.get("delay_margin_crossover_rad_s")
        margin_txt = (f" Opened at the η current reference the loop has a delay margin of "
                      f"{1e3 * m0['delay_margin_s']:.3g} ms"
                      + (f" (critical, at the crossover ω = {w_dm:.3g} rad/s)" if w_dm else "")
                      + ".")
        dm_c = m0.get("delay_margin_at_crossover_s")
        w_c = m0.get("gain_crossover_rad_s")
        if dm_c is not None and w_c and w_dm and abs(w_c - w_dm) > 1e-9 * w_c:
            margin_txt += (f" At the phase-margin crossover ω_c = {w_c:.3g} rad/s it is "
                           f"{1e3 * dm_c:.3g} ms.")
    lines.append(f"**Delay limit at the default gain K_η = {k0:g}** (delay–gain map grid): "
                 + "; ".join(parts) + "." + margin_txt)
    if em:
        worst = min(em, key=lambda m: m["damping_ratio"])
        v["electromechanical_mode"] = {k: worst[k] for k in
                                       ("eigenvalue_real", "eigenvalue_imag", "frequency_hz",
                                        "damping_ratio")}
        pts = [(name, p) for name, d in data["delay_gain_map"].items() for p in d["points"]]
        near = [f"{name} τ = {1e3 * p['tau_s']:g} ms, K_η = {p['k_eta']:g}: "
                f"{p['rightmost_root'][0]:.3g}{p['rightmost_root'][1]:+.3g}j "
                f"({abs(p['rightmost_root'][1]) / (2 * np.pi):.2g} Hz)" for name, p in pts]
        band = [n for (name, p), n in zip(pts, near, strict=True)
                if 0.1 <= abs(p["rightmost_root"][1]) / (2 * np.pi) <= 3.0]
        crossover = (m0 is not None and m0.get("gain_crossover_rad_s") is not None
                     and abs(m0["gain_crossover_rad_s"] / abs(worst["eigenvalue_imag"]) - 1)
                     < 0.05)
        v["electromechanical_mode"]["sets_loop_crossover"] = bool(crossover)
        lines.append(
            f"**Caveat:** with η-control the electromechanical mode is barely damped: "
            f"{worst['frequency_hz']:.3g} Hz, ζ = {100 * worst['damping_ratio']:.2g} % "
            "(machines without damping, D = 0, and no stabiliser)."
            + (" The loop's gain crossover at the η current is that mode, so its margins are "
               "the mode's." if crossover else "")
            + (" Rightmost roots at the method's points in the electromechanical band "
               "(0.1–3 Hz): " + "; ".join(band) + "." if band else "")
            + (" Outside it: " + "; ".join(n for n in near if n not in band) + "."
               if len(band) < len(near) else ""))
    v["lines"] = lines
    return v


def verdict_markdown(verdict: dict[str, Any]) -> list[str]:
    """The verdict section (Markdown lines)."""
    return ["## Verdict", "", *[f"- {line}" for line in verdict["lines"]], ""]


def _stages(progress: bool, total: int, desc: str):
    """The overall progress bar of a report (None without progress)."""
    if not progress:
        return None
    from tqdm.auto import tqdm
    return tqdm(total=total, desc=desc, unit="study", position=0)


def tick(bar, what: str) -> None:
    """Advance the overall progress bar (if any) past a finished study."""
    if bar is not None:
        bar.set_postfix_str(what, refresh=False)
        bar.update(1)


def write_report(out: str | Path = "report", *, case: str = "thevenin", t_final: float = 30.0,
                 t_mu: float = 5.0, analysis: bool = True, progress: bool = True,
                 taus: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1),
                 ) -> dict[str, Any]:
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

    Returns
    -------
    dict
        The content of ``report.json`` (schema: ``etadesign/report_schema.json``).
    """
    if case not in ("thevenin", "wscc9"):
        raise ValueError(f"write_report: case {case!r} is not one of ['thevenin', 'wscc9']")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if case == "wscc9":
        return _write_wscc9(out, t_final, t_mu, progress, analysis, taus)
    bar = _stages(progress, 2 if analysis else 1, "report (thevenin)")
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
        sections += [_gap_sentence(gap, "Exact vs measured μ of η-control", t_read), ""]
    sections += ["![comparison](comparison.png)", ""]
    if analysis:
        from etadesign.design_study import design_study, plot_delay_gain

        study = design_study(taus=taus, progress=progress, figures_to=out)
        tick(bar, "linear study")
        delayed_figures = study.pop("delayed_loop_figures", [])
        data.update(study)
        plot_delay_gain(study["delay_gain_map"]).savefig(out / "delay_gain.png")
        figures += [study.pop("loop_figure"), *delayed_figures, "delay_gain.png"]
        sections += _analysis_markdown(study)
    if bar is not None:
        bar.close()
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
    (out / "report.html").write_text(_html(text, out))
    return data


def _write_wscc9(out: Path, t_final: float, t_mu: float, progress: bool, analysis: bool,
                 taus: tuple[float, ...]) -> dict[str, Any]:
    """The 9-bus report: the method's studies beside its tables, and the linear study."""
    from etadesign.report_wscc9 import WSCC9_STAGES, wscc9_section

    bar = _stages(progress, WSCC9_STAGES + (1 if analysis else 0), "report (wscc9)")
    data9, md9, figs, load = wscc9_section(out, t_load=t_final, progress=progress,
                                           overall=bar)
    if analysis:
        from etadesign.design_study import design_study, plot_delay_gain
        from etadesign.plants import wscc9_plant

        study = design_study(taus=taus, plant_factory=wscc9_plant, progress=progress,
                             figures_to=out)
        tick(bar, "linear study")
        plot_delay_gain(study["delay_gain_map"]).savefig(out / "delay_gain.png")
        delayed_figures = study.pop("delayed_loop_figures", [])
        figs = figs + [study.pop("loop_figure"), *delayed_figures, "delay_gain.png"]
        data9.update(study)
        md9 = md9 + _analysis_markdown(study)
    if bar is not None:
        bar.close()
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
    (out / "report.html").write_text(_html(text, out))
    return data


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


def _split_row(line: str) -> list[str]:
    """Cells of a GFM table row: split at unescaped ``|``, then unescape."""
    import re

    inner = line.strip()
    inner = inner[1:] if inner.startswith("|") else inner
    inner = inner[:-1] if inner.endswith("|") and not inner.endswith("\\|") else inner
    cells = re.split(r"(?<!\\)\|", inner)
    return [c.strip().replace("\\|", "|").replace("\\\\", "\\") for c in cells]


def _inline(text: str) -> str:
    """HTML of a line: escaped, ``**bold**`` and ``*em*`` marked up."""
    import html
    import re

    t = html.escape(text)
    t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
    return re.sub(r"(?<![\w*])\*([^*\s][^*]*?)\*(?![\w*])", r"<em>\1</em>", t)


def _html(markdown_text: str, out: Path) -> str:
    """A self-contained HTML page from the report's Markdown (figures embedded).

    Tables: the first row a header (``<th>``), the delimiter row dropped, cells split at
    unescaped ``|`` as GFM does; ``- `` lines a list.
    """
    import base64
    import html
    import re

    body = []
    block = None                  # "table" or "ul" while one is open
    head = False
    for line in markdown_text.splitlines():
        img = re.match(r"!\[(.*)\]\((.*)\)", line)
        kind = "table" if line.startswith("|") else "ul" if line.startswith("- ") else None
        if block and kind != block:
            body.append(f"</{'tbody></table' if block == 'table' else 'ul'}>")
            block = None
        if kind == "table":
            cells = _split_row(line)
            if all(re.fullmatch(r":?-+:?", c) for c in cells):
                body.append("</thead><tbody>")
                head = False
                continue
            if block is None:
                body.append("<table><thead>")
                block, head = "table", True
            tag = "th" if head else "td"
            body.append("<tr>" + "".join(f"<{tag}>{_inline(c)}</{tag}>" for c in cells)
                        + "</tr>")
            continue
        if kind == "ul":
            if block is None:
                body.append("<ul>")
                block = "ul"
            body.append(f"<li>{_inline(line[2:])}</li>")
            continue
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            body.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
        elif img:
            data = base64.b64encode((out / img.group(2)).read_bytes()).decode()
            body.append(f'<p><img alt="{html.escape(img.group(1))}" '
                        f'src="data:image/png;base64,{data}" style="max-width:100%"></p>')
        elif line.strip():
            body.append(f"<p>{_inline(line)}</p>")
    if block:
        body.append(f"</{'tbody></table' if block == 'table' else 'ul'}>")
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto}"
             "table{border-collapse:collapse}td,th{border:1px solid #999;padding:2px 6px}")
    return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>etadesign report</title>"
            f"<style>{style}</style></head><body>{''.join(body)}</body></html>\n")


def _finite(obj: Any) -> Any:
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    return obj
