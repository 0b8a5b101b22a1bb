"""The report section of the R/X study: the method's figure, the mu figure, the table."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from etadesign.cases import wscc9
from etadesign.network import is_transformer
from etadesign.report.panels import bus2_voltage, control_label, plot_panels
from etadesign.report.plotting import CONTROL_COLORS, PAPER_STYLE
from etadesign.report.tables import markdown_table, number_cell, status_cell
from etadesign.studies.rx import RX_RATIOS, SETTLE_S, RXStudyResult, rx_key, rx_label, rx_study
from etadesign.studies.wscc9 import STUDY_CONTROLS, StudyResult

__all__ = ["rx_section", "plot_rx_panels"]

def _f2(r):
    return r.outputs[r.output_labels.index("omega_meas_2")] / (2 * np.pi)


def plot_rx_panels(study: RXStudyResult, control: str = "eta"):
    """Bus-2 voltage and measured frequency of one control, one line per X/R (the method's
    figure of the R/X study, :func:`etadesign.report.plot_panels` layout).

    Parameters
    ----------
    study : RXStudyResult
        The study.
    control : str
        A control the study ran.

    Returns
    -------
    matplotlib.figure.Figure
        Time in s, voltage in pu, frequency in Hz; a zoom on the first 2 s beside the whole
        run; the algebraic jump at the step is kept off the y range and its value stated
        (:func:`etadesign.report.plot_time_panels`).
    """
    by_ratio = {rx_label(r): study.results[r].responses[control] for r in study.ratios}
    t_event = study.results[study.ratios[0]].scenario.events[0].t
    return plot_panels(by_ratio, (bus2_voltage, "$|v_2|$ (pu)"), (_f2, "$f_2$ (Hz, 10 ms meter)"),
                       f"WSCC 9-bus — load step at bus 5, {control_label(control)}, per X/R of the "
                       "lines", t_event=t_event, t_mu=study.t_mu)


def _plot_mu(study: RXStudyResult, controls: Sequence[str]):
    import matplotlib.pyplot as plt

    x = np.arange(len(study.ratios))
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(1, 2, figsize=(8, 3.0), constrained_layout=True)
        t = f"{study.t_mu:g} s"
        for ax, (k, label) in zip(axes, (("mu_meas_2", f"μ_2 at {t}, bus 2 (measured, –)"),
                                         ("mu_meas", f"μ at {t}, all buses (measured, –)")),
                                  strict=True):
            for c in controls:
                ax.plot(x, [study.row(r, c)[k] for r in study.ratios], "o-",
                        color=CONTROL_COLORS.get(c), label=control_label(c))
            ax.set_yscale("log")
            ax.yaxis.set_minor_formatter(plt.NullFormatter())
            ax.set_xticks(x, [rx_label(r) for r in study.ratios])
            ax.set_xlabel("X/R of the lines (|Z| kept)")
            ax.set_ylabel(label)
        axes[0].legend(loc="best")
        fig.suptitle(f"WSCC 9-bus — load step: μ at {study.t_mu:g} s against the lines' X/R")
    return fig


def _finding(study: RXStudyResult, controls: Sequence[str]) -> str:
    first, last = study.ratios[0], study.ratios[-1]
    parts = []
    for c in controls:
        a, b = study.row(first, c), study.row(last, c)
        if not (a["normal"] and b["normal"]):
            bad = "; ".join(f"{rx_label(r['x_over_r'])} {r['status_note']}"
                            for r in (a, b) if not r["normal"])
            parts.append(f"{control_label(c)} not compared ({bad})")
            continue
        change = (b["mu_meas_2"] / a["mu_meas_2"] - 1) * 100
        parts.append(f"{control_label(c)} μ_2 {a['mu_meas_2']:.4g} → {b['mu_meas_2']:.4g} "
                     f"({change:+.1f} %)")
    text = (f"From {rx_label(first)} to {rx_label(last)} (measured μ_2@{study.t_mu:g}s): "
            + "; ".join(parts) + ".")
    if "eta" in controls and "standard" in controls:
        ratios = ", ".join(
            f"{number_cell(study.row(r, 'eta'), study.row(r, 'eta')['mu_meas_2_ratio'], '.3g')}"
            f" ({rx_label(r)})" for r in study.ratios)
        text += f" η-control / Standard, measured μ_2: {ratios}."
    if "eta" in controls:
        etas = [study.row(r, "eta") for r in study.ratios]
        dv = ", ".join(number_cell(e, e["max_dv_2_pu"] * 1e3, ".3g") for e in etas)
        df = ", ".join(number_cell(e, e["max_df_2_hz"] * 1e3, ".3g") for e in etas)
        text += (f" Under η-control the largest bus-2 voltage deviation after the step "
                 f"(from {SETTLE_S * 1e3:g} ms on) is {dv} mpu and the largest bus-2 frequency "
                 f"deviation {df} mHz for " + ", ".join(rx_label(r) for r in study.ratios)
                 + ".")
        a, b = study.row(first, "eta"), study.row(last, "eta")
    if "eta" in controls and a["normal"] and b["normal"]:
        v_better = b["max_dv_2_pu"] < a["max_dv_2_pu"]
        f_same = abs(b["max_df_2_hz"] / a["max_df_2_hz"] - 1) < 0.5
        text += (" The method reports an almost unchanged frequency and a better voltage "
                 f"transient at {rx_label(last)}: here the voltage deviation "
                 + ("shrinks" if v_better else "does not shrink")
                 + " and the frequency deviation "
                 + ("stays within 50 %" if f_same else "changes by more than 50 %")
                 + f" of its value at {rx_label(first)}.")
    losses = ", ".join(f"{study.power_flow[rx_key(r)]['losses_pu']:.4f}" for r in study.ratios)
    text += (f" The lossier lines raise the network losses ({losses} pu), which the slack G1 "
             "supplies; the power flow converges for every ratio.")
    return text


def rx_section(out: Path, *, t_final: float = 30.0, t_mu: float = 5.0,
               ratios: Sequence[float | str] = RX_RATIOS,
               controls: Sequence[str] = STUDY_CONTROLS, engine: str = "fast",
               progress: bool = True, base: StudyResult | None = None
               ) -> tuple[dict[str, Any], list[str], list[str]]:
    """Run the R/X study and write its figures for the 9-bus report.

    Parameters
    ----------
    out : Path
        Directory of the figures.
    t_final, t_mu, ratios, controls, engine, progress, base
        As in :func:`rx_study`.

    Returns
    -------
    tuple
        (json data, markdown lines, figure names).  Figures: ``wscc9_rx_eta_v_f.png`` and
        ``wscc9_rx_standard_v_f.png`` (bus-2 voltage and measured frequency, one line per
        ratio, the method's figure being the first; y limits from the response outside the
        first :data:`SETTLE_S` after the step, whose algebraic jump would hide it),
        ``wscc9_rx_mu.png`` (measured mu against
        the ratio, one line per control).
    """
    import matplotlib.pyplot as plt

    out = Path(out)
    study = rx_study(ratios, controls, t_final=t_final, t_mu=t_mu, engine=engine,
                     progress=progress, base=base)
    figs = []
    for c in ("eta", "standard"):
        if c in controls:
            plot_rx_panels(study, c).savefig(out / f"wscc9_rx_{c}_v_f.png")
            figs.append(f"wscc9_rx_{c}_v_f.png")
    _plot_mu(study, controls).savefig(out / "wscc9_rx_mu.png")
    figs.append("wscc9_rx_mu.png")
    plt.close("all")

    rows = [{**r, "x_over_r": rx_key(r["x_over_r"])} for r in study.rows]
    data = {"ratios": [rx_key(r) for r in study.ratios], "t_final_s": t_final,
            "t_mu_s": study.t_mu, "transformers": "unchanged (pure reactances)",
            "charging": "unchanged", "rows": rows, "power_flow": study.power_flow}
    md = ["### R/X of the lines (load step; |R + jX| and charging kept, transformers "
          "unchanged)", "",
          *markdown_table(
              ["X/R", "control", "μ_2 meas.", "μ meas.", "μ_2 exact", "μ exact",
               "μ_2 meas. / Std", "μ meas. / Std", "μ_2 exact / Std", "μ exact / Std",
               "nadir deviation (Hz)", "run status"],
              [[rx_label(r["x_over_r"]), control_label(r["control"]),
                *(number_cell(r, r[k], ".4g") for k in (
                    "mu_meas_2", "mu_meas", "mu_2", "mu", "mu_meas_2_ratio", "mu_meas_ratio",
                    "mu_2_ratio", "mu_ratio")),
                number_cell(r, r["nadir_hz"], "+.4f"), status_cell(r)]
               for r in study.rows])]
    case = wscc9()
    base_rx = [br.x / br.r for br in case.branches if not is_transformer(case, br)]
    md += ["", f"μ at {study.t_mu:g} s, normalised (/ Std) to the Standard control of the "
           f"same X/R; the case's own lines have X/R between {min(base_rx):.2g} and "
           f"{max(base_rx):.2g}.", "",
           _finding(study, controls), ""]
    md += [f"![{name}]({name})" for name in figs] + [""]
    json.dumps(data)  # fail early if not serialisable
    return data, md, figs
