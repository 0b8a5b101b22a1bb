"""The 9-bus section of the design report: the method's studies beside its tables."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from etadesign.report.delay import delay_section
from etadesign.report.limits import limits_section
from etadesign.report.panels import (
    bus2_voltage,
    control_label,
    plot_panels,
    signal,
)
from etadesign.report.progress import tick
from etadesign.report.rx import rx_section
from etadesign.report.tables import markdown_table, number_cell, status_cell
from etadesign.studies.wscc9 import (
    REGFM_I_MAX,
    eta_estimator_sensitivity,
    fault_current_response,
    ibr_currents,
    paper_comparison,
    regfm_sensitivity,
    wscc9_study,
)

__all__ = ["wscc9_section", "WSCC9_STAGES", "study_table"]

#: Studies the 9-bus section runs (the overall progress count): load step, fault, the
#: m_p and estimator sensitivities, R/X, current limits, delay.
WSCC9_STAGES = 7


def _sm_power(r):
    return sum(r.outputs[i] for i, n in enumerate(r.output_labels)
               if n.startswith("P_G") and n != "P_G2")


def _ibr(fn):
    def get(r):
        return fn(r) if "P" in r.output_labels and "v_h_mag" in r.output_labels \
            and "i_net_d" in r.output_labels else None
    return get


def study_table(rows: list, title: str, t_mu: float = 5.0) -> list[str]:
    """Markdown of one study's summaries: mu ratios (both variants), nadir deviation, |i|,
    and the run status.

    An abnormal run (diverged, linearly unstable, out of bounds) shows its status in
    place of its numbers; no ratio is shown against an abnormal Standard run ("–").
    """
    t = f"{t_mu:g}s"
    head = ["control", f"μ_2@{t} meas.", f"μ@{t} meas.", f"μ_2@{t} exact", f"μ@{t} exact",
            "nadir deviation (Hz)", "RoCoF (Hz/s, signed)", "peak |i| (pu)", "run status"]
    body = []
    for s in rows:
        r = s.ratios
        body.append([control_label(s.control),
                     *(number_cell(s, r.get(k, float("nan")), ".4g")
                       for k in ("mu_meas_h", "mu_meas", "mu_h", "mu")),
                     number_cell(s, s.nadir_deviation_hz, "+.4f"),
                     number_cell(s, s.rocof_signed_hz_s, "+.4f"),
                     number_cell(s, s.peak_current_pu, ".3f"), status_cell(s)])
    std = next((s for s in rows if s.control == "standard"), None)
    foot = ("" if std is None or std.normal else
            f" The Standard run is {std.status} ({std.status_note}): no ratio is computed.")
    return [f"### {title}", "", *markdown_table(head, body), "",
            "μ normalised to the Standard control; nadir deviation (lowest CoI frequency "
            "minus 60 Hz) and RoCoF (100 ms window) negative for a falling frequency. A run "
            "that diverged, is linearly unstable at t = 0 or ends out of the operating bounds "
            "shows its status in place of its numbers." + foot]


def wscc9_section(out: Path, *, t_load: float = 30.0, t_fault: float = 5.0,
                  progress: bool = True, overall: Any = None
                  ) -> tuple[dict[str, Any], list[str], list[str], Any]:
    """Run the load-step and fault studies and the 9-bus studies after them.

    ``overall``: a progress bar counting the :data:`WSCC9_STAGES` studies (or None).
    Returns (json data, markdown lines, figure names, the load-step result).
    """
    load = wscc9_study("load_step", t_final=t_load, progress=progress)
    tick(overall, "load step")
    fault = wscc9_study("fault", t_final=t_fault, progress=progress)
    tick(overall, "fault")
    figs = []
    f = 1 / (2 * np.pi)
    t_mu = min(5.0, t_load)
    for study, res in (("load_step", load), ("fault", fault)):
        ev = [res.scenario.events[0].t]
        if study == "fault":
            ev.append(res.scenario.events[0].clear)
        plot_panels(res.responses, (bus2_voltage, "$|v_2|$ (pu)"),
                    (signal("omega_meas_2", f), "$f_2$ (Hz, 10 ms meter)"),
                    f"WSCC 9-bus — {res.scenario.name}", t_event=ev,
                    t_mu=min(5.0, res.scenario.t_final)).savefig(out / f"wscc9_{study}_v_f.png")
        figs.append(f"wscc9_{study}_v_f.png")
    plot_panels(load.responses, (_sm_power, "SMs' $P$ (pu)"),
                (signal("P"), "IBR $P$ (pu)"),
                "WSCC 9-bus — load step: active power", t_mu=t_mu,
                ibr_only=(False, True)).savefig(out / "wscc9_load_step_P.png")
    fault_ev = [fault.scenario.events[0].t, fault.scenario.events[0].clear]
    plot_panels(fault.responses, (_ibr(lambda r: ibr_currents(r)[0]), "IBR $i_d$ (pu)"),
                (_ibr(lambda r: ibr_currents(r)[1]), "IBR $i_q$ (pu)"),
                "WSCC 9-bus — fault: IBR currents in the terminal-voltage frame",
                t_event=fault_ev, t_mu=None,
                ibr_only=(True, True)).savefig(out / "wscc9_fault_i.png")
    plt.close("all")
    figs += ["wscc9_load_step_P.png", "wscc9_fault_i.png"]
    ev0 = fault.scenario.events[0]
    # the fault currents of the normal runs only: an abnormal run's are not its response
    currents = {c: fault_current_response(r, t_on=ev0.t, t_off=ev0.clear)
                for c, r in fault.responses.items()
                if c != "original" and getattr(r, "normal", True)}
    not_read = {c: s.status_note for c in fault.responses for s in fault.summaries
                if s.control == c and c != "original" and not s.normal}
    sens = regfm_sensitivity()
    tick(overall, "REGFM_A1 m_p sensitivity")
    est = eta_estimator_sensitivity()
    tick(overall, "η estimator sensitivity")
    rows = paper_comparison([load, fault], est)
    peak = {st: next(s.peak_current_pu for s in res.summaries if s.control == "regfm_a1")
            for st, res in (("load_step", load), ("fault", fault))}
    known = [v for v in peak.values() if np.isfinite(v)]   # NaN: the run is not normal
    regfm_lim = {"i_max_pu": REGFM_I_MAX, "peak_load_step_pu": peak["load_step"],
                 "peak_fault_pu": peak["fault"],
                 "active": bool(max(known) >= REGFM_I_MAX * (1 - 1e-6)) if known else None}
    data = {
        "wscc9": {
            "load_step": [s.as_dict() for s in load.summaries],
            "fault": [s.as_dict() for s in fault.summaries],
            "fault_current_change": currents,
            "regfm_a1_current_limit": regfm_lim,
            "regfm_a1_m_p_sensitivity": sens,
            "eta_estimator_sensitivity": est,
        },
        "paper_comparison": rows,
    }
    md = ["## WSCC 9-bus studies (full network, IBR at bus 2)", "",
          *study_table(load.summaries, load.scenario.name, t_mu), "",
          *study_table(fault.summaries, fault.scenario.name, min(5.0, t_fault)), "",
          "### Paper vs toolkit (μ normalised to Standard)", "",
          *markdown_table(
              ["study", "quantity", "control", "variant", "paper", "toolkit", "ratio", "note"],
              [[r["study"], r["quantity"], control_label(r["control"]), r["variant"],
                f"{r['paper']:g}", number_cell(r, r["toolkit"], ".4g"),
                number_cell(r, r["ratio"], ".3g"), r["note"]]
               for r in rows]), "",
          f"REGFM_A1 current limit: {REGFM_I_MAX:g} pu in these studies (peak |i| "
          f"{_peak_text(peak['load_step'])} in the load step, {_peak_text(peak['fault'])} in "
          "the fault: " + {False: "inactive", True: "ACTIVE", None: "not assessed"}[
              regfm_lim["active"]]
          + "). The plant's default of 2.4 pu saturates it during the fault and lowers its "
          "fault ratios; the published runs state no REGFM_A1 limit.", "",
          *_fault_current_lines(currents), *(
              ["Not in the fault-current table (the run is not normal): " + "; ".join(
                  f"{control_label(c)} {n}" for c, n in not_read.items()) + "."] if not_read
              else []), "",
          "REGFM_A1 sensitivity to m_p (load step, measured μ@5s / Standard): " + "; ".join(
              f"m_p = {s['m_p']:g} (M = {s['inertia_M_s']:.0f} s): "
              + (f"μ_2 {s['mu_2_ratio_meas']:.3g}, μ {s['mu_ratio_meas']:.3g}" if s["normal"]
                 else f"{s['status']} ({s['status_note']}), ratio withheld") for s in sens)
          + ".", "",
          *_estimator_lines(est), ""]
    md += [f"![{name}]({name})" for name in figs] + [""]
    # the R/X study (reuses the base load step)
    data["wscc9"]["rx"], md_rx, figs_rx = rx_section(out, t_final=t_load, progress=progress,
                                                     base=load)
    tick(overall, "R/X")
    md, figs = md + md_rx, figs + figs_rx
    # the method's studies 3 (current limits) and 4 (delay)
    data["wscc9"]["current_limits"], md_lim, figs_lim = limits_section(
        out, t_final=t_load, progress=progress)
    tick(overall, "current limits")
    data["wscc9"]["delay"], md_dly, figs_dly = delay_section(out, t_final=t_load,
                                                             progress=progress)
    tick(overall, "delay")
    md, figs = md + md_lim + md_dly, figs + figs_lim + figs_dly
    json.dumps(data)  # fail early if not serialisable
    return data, md, figs, load


def _peak_text(v: float) -> str:
    return f"{v:.3f} pu" if np.isfinite(v) else "withheld (the run is not normal)"


_ESTIMATOR_LABELS = {"filter": "derivative filter (1 ms)", "pll": "SRF-PLL"}


def _estimator_lines(est: list[dict[str, Any]]) -> list[str]:
    """The estimator sensitivity: a table with the run status, and what it shows."""
    body = [[_ESTIMATOR_LABELS.get(r["estimator"], r["estimator"]),
             *(number_cell(r, r[k], ".3g") for k in ("mu_2_ratio_meas", "mu_ratio_meas",
                                                      "mu_2_ratio_exact", "mu_ratio_exact")),
             status_cell(r)] for r in est]
    bad = [r for r in est if not r["normal"]]
    text = ("The ratio of an unstable run read at 5 s is not a result: "
            + "; ".join(f"with the {_ESTIMATOR_LABELS.get(r['estimator'], r['estimator'])} "
                        f"estimator and the default gains the 9-bus loop is {r['status']} "
                        f"({r['status_note']}), its ratios are withheld" for r in bad)
            + "." if bad else "Every run of the estimator sensitivity is normal.")
    return ["η-control sensitivity to the controls' CF estimator (load step, 5 s, μ@5s / "
            "Standard with the same estimator):", "",
            *markdown_table(["estimator", "μ_2 meas. / Std", "μ meas. / Std",
                             "μ_2 exact / Std", "μ exact / Std", "run status"], body),
            "", text]


def _fault_current_lines(currents: dict[str, dict[str, float]]) -> list[str]:
    """The fault-current table in both frames and what it shows about the method's claim."""
    body = [[control_label(c), f"{v['delta_i_d']:+.3f}", f"{v['delta_i_q']:+.3f}",
             f"{v['delta_i_d_fixed']:+.3f}", f"{v['delta_i_q_fixed']:+.3f}",
             f"{v['angle_swing_deg']:+.2f}"] for c, v in currents.items()]
    lines = ["Change of the IBR currents during the fault (mean over the fault minus the "
             "pre-fault value, pu; current into the grid, i_q < 0 reactive injection), in the "
             "frame of the terminal voltage (i_d = P/|v|, i_q = −Q/|v|) and in axes fixed at "
             "the pre-fault angle of the bus-2 voltage:", "",
             *markdown_table(["control", "Δi_d (voltage frame)", "Δi_q (voltage frame)",
                              "Δi_d (fixed axes)", "Δi_q (fixed axes)",
                              "bus-2 angle swing (°)"], body), ""]
    if "eta" not in currents or "standard" not in currents:
        return lines

    def frame_text(key):
        return ", ".join(f"{control_label(c)} {'raises' if v[key] > 0 else 'lowers'} it "
                         f"({v[key]:+.3f})" for c, v in currents.items())

    std, eta = currents["standard"], currents["eta"]
    fixed_agrees = std["delta_i_d_fixed"] > 0 > eta["delta_i_d_fixed"]
    volt_agrees = std["delta_i_d"] > 0 > eta["delta_i_d"]
    swing = max(abs(v["angle_swing_deg"]) for v in currents.values())
    text = (f"i_d in fixed axes: {frame_text('delta_i_d_fixed')}; in the terminal-voltage "
            f"frame: {frame_text('delta_i_d')}. The method reports that η-control lowers its "
            "direct current during the fault while the conventional control raises it: "
            + ("the fixed axes show that" if fixed_agrees else "the fixed axes do not show that")
            + (" and so does the voltage frame." if volt_agrees else
               ", the voltage frame does not." if fixed_agrees else "."))
    if fixed_agrees and not volt_agrees:
        text += (f" The difference is a frame effect: the terminal-voltage frame turns with the "
                 f"bus-2 voltage during the fault (up to {swing:.2g}° on average, last column), "
                 "which moves part of the current from i_d into i_q.")
    return lines + [text]
