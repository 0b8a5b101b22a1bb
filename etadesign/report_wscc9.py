"""The 9-bus section of the design report: the method's studies beside its tables."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from etadesign.comparison import CONTROL_LABELS
from etadesign.plotting import PAPER_STYLE
from etadesign.studies import (
    eta_estimator_sensitivity,
    fault_current_response,
    ibr_currents,
    paper_comparison,
    regfm_sensitivity,
    wscc9_study,
)

__all__ = ["wscc9_section", "plot_panels"]

_LABELS = {**CONTROL_LABELS, "original": "Original (all SM)"}
_COLORS = {"original": "0.4", "standard": "tab:blue", "regfm_a1": "tab:orange",
           "eta": "tab:green"}


def plot_panels(responses: dict, left: tuple, right: tuple, title: str) -> plt.Figure:
    """Two panels side by side, one line per control (the method's figure layout).

    ``left``/``right``: (function resp -> array or None, y label).
    """
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(1, 2, figsize=(8, 3.0), constrained_layout=True)
        for ax, (fn, label) in zip(axes, (left, right), strict=True):
            for c, r in responses.items():
                y = fn(r)
                if y is not None:
                    ax.plot(r.time, y, color=_COLORS.get(c), label=_LABELS.get(c, c))
            ax.set_xlabel("Time (s)")
            ax.set_ylabel(label)
        axes[0].legend(loc="best")
        fig.suptitle(title)
    return fig


def _sig(name: str, scale: float = 1.0):
    def get(r):
        if name not in r.output_labels:
            return None
        return r.outputs[r.output_labels.index(name)] * scale
    return get


def _v2(r):
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    return np.hypot(y["v_2_d"], y["v_2_q"])


def _sm_power(r):
    return sum(r.outputs[i] for i, n in enumerate(r.output_labels)
               if n.startswith("P_G") and n != "P_G2")


def _ibr(fn):
    def get(r):
        return fn(r) if "P" in r.output_labels and "v_h_mag" in r.output_labels \
            and "i_net_d" in r.output_labels else None
    return get


def _table(rows: list[dict], title: str) -> list[str]:
    lines = [f"### {title}", "", "| control | μ_2@5s meas. | μ@5s meas. | μ_2@5s exact | "
             "μ@5s exact | nadir (Hz) | peak |i| (pu) |", "|---|---|---|---|---|---|---|"]
    for s in rows:
        r = s.ratios
        peak = "–" if not np.isfinite(s.peak_current_pu) else f"{s.peak_current_pu:.3f}"
        lines.append(f"| {_LABELS[s.control]} | {r['mu_meas_h']:.4g} | {r['mu_meas']:.4g} | "
                     f"{r['mu_h']:.4g} | {r['mu']:.4g} | {s.nadir_hz:.4f} | {peak} |")
    return lines + ["", "μ normalised to the Standard control."]


def wscc9_section(out: Path, *, t_load: float = 30.0, t_fault: float = 5.0,
                  progress: bool = True) -> tuple[dict[str, Any], list[str], list[str], Any]:
    """Run the load-step and fault studies.

    Returns (json data, markdown lines, figure names, the load-step result).
    """
    load = wscc9_study("load_step", t_final=t_load, progress=progress)
    fault = wscc9_study("fault", t_final=t_fault, progress=progress)
    figs = []
    f = 1 / (2 * np.pi)
    for study, res in (("load_step", load), ("fault", fault)):
        plot_panels(res.responses, (_v2, "Voltage at bus 2 (pu)"),
                    (_sig("omega_meas_2", f), "Frequency at bus 2 (Hz, 10 ms meter)"),
                    f"WSCC 9-bus — {res.scenario.name}").savefig(out / f"wscc9_{study}_v_f.png")
        figs.append(f"wscc9_{study}_v_f.png")
    plot_panels(load.responses, (_sm_power, "Active power of the SMs (pu)"),
                (_sig("P"), "Active power of the IBR (pu)"),
                "WSCC 9-bus — load step: active power").savefig(out / "wscc9_load_step_P.png")
    plot_panels(fault.responses, (_ibr(lambda r: ibr_currents(r)[0]), "IBR i_d (pu)"),
                (_ibr(lambda r: ibr_currents(r)[1]), "IBR i_q (pu)"),
                "WSCC 9-bus — fault: IBR currents").savefig(out / "wscc9_fault_i.png")
    plt.close("all")
    figs += ["wscc9_load_step_P.png", "wscc9_fault_i.png"]
    rows = paper_comparison([load, fault])
    currents = {c: fault_current_response(r) for c, r in fault.responses.items()
                if c != "original"}
    sens = regfm_sensitivity()
    est = eta_estimator_sensitivity()
    data = {
        "wscc9": {
            "load_step": [s.as_dict() for s in load.summaries],
            "fault": [s.as_dict() for s in fault.summaries],
            "fault_current_change": currents,
            "regfm_a1_m_p_sensitivity": sens,
            "eta_estimator_sensitivity": est,
        },
        "paper_comparison": rows,
    }
    eta_lowers = currents["eta"]["delta_i_d"] < 0 and all(
        v["delta_i_d"] > 0 for c, v in currents.items() if c != "eta")
    md = ["## WSCC 9-bus studies (full network, IBR at bus 2)", "",
          *_table(load.summaries, load.scenario.name), "",
          *_table(fault.summaries, fault.scenario.name), "",
          "### Paper vs toolkit (μ normalised to Standard)", "",
          "| study | quantity | control | variant | paper | toolkit | ratio | note |",
          "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['study']} | {r['quantity']} | {_LABELS[r['control']]} | "
                  f"{r['variant']} | {r['paper']:g} | {r['toolkit']:.4g} | {r['ratio']:.3g} | "
                  f"{r['note']} |")
    md += ["", "Change of the IBR currents during the fault (mean over the fault minus the "
           "pre-fault value; i_d = P/|v|, i_q = −Q/|v|): " + "; ".join(
               f"{_LABELS[c]}: Δi_d = {v['delta_i_d']:+.3f}, Δi_q = {v['delta_i_q']:+.3f} pu"
               for c, v in currents.items()) + ". "
           + ("η-control lowers i_d during the fault while the others raise it, as the method "
              "reports." if eta_lowers else "The method reports that η-control lowers i_d "
              "while the others raise it; this run does not show that pattern."), "",
           "REGFM_A1 sensitivity to m_p (load step, measured μ@5s / Standard): " + "; ".join(
               f"m_p = {s['m_p']:g} (M = {s['inertia_M_s']:.0f} s): "
               f"μ_2 {s['mu_2_ratio_meas']:.3g}, μ {s['mu_ratio_meas']:.3g}" for s in sens)
           + ".", "",
           "η-control sensitivity to the controls' CF estimator (load step, 5 s, measured "
           "μ@5s / Standard with the same estimator): " + "; ".join(
               f"{s['estimator']}: μ_2 {s['mu_2_ratio_meas']:.3g}, μ {s['mu_ratio_meas']:.3g}"
               for s in est) + ".", ""]
    md += [f"![{name}]({name})" for name in figs] + [""]
    from etadesign.study_rx import rx_section  # the R/X study (reuses the base load step)
    data["wscc9"]["rx"], md_rx, figs_rx = rx_section(out, t_final=t_load, progress=progress,
                                                     base=load)
    md, figs = md + md_rx, figs + figs_rx
    from etadesign.study_delay import delay_section  # the method's study 4
    from etadesign.study_limits import limits_section  # the method's study 3
    data["wscc9"]["current_limits"], md_lim, figs_lim = limits_section(
        out, t_final=t_load, progress=progress)
    data["wscc9"]["delay"], md_dly, figs_dly = delay_section(out, t_final=t_load,
                                                             progress=progress)
    md, figs = md + md_lim + md_dly, figs + figs_lim + figs_dly
    json.dumps(data)  # fail early if not serialisable
    return data, md, figs, load
