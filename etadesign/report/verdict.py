"""The report's verdict: what the run's numbers say, in JSON and in a few sentences.

Also the account of the exact against the measured mu (:func:`mu_variant_gap`,
:func:`gap_sentence`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from blocks.eta import eta_control
from etadesign.metrics import mu_split, value_at
from etadesign.studies.comparison import CONTROL_LABELS, METER_SETTLE_S

__all__ = ["report_verdict", "verdict_markdown", "abnormal_runs", "mu_variant_gap",
           "gap_sentence", "default_k_eta"]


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


def gap_sentence(gap: dict[str, Any], label: str, t_mu: float) -> str:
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
