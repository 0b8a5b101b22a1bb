"""The report section of the delay study: its table, its figure and its text.

:func:`delay_section` runs :func:`etadesign.studies.delay_study` for each placement and
renders it (:func:`delay_table`, :func:`plot_delay_runs`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from etadesign.report.panels import plot_panels, signal
from etadesign.report.plotting import robust_limits
from etadesign.report.tables import markdown_table, status_cell
from etadesign.studies.comparison import STATUS_WORDS
from etadesign.studies.delay import GROWTH_TOL, delay_study, network_plant_supported, plant_name

__all__ = ["delay_section", "delay_table", "plot_delay_runs", "point_label"]

_PLANT_TITLES = {"wscc9": "WSCC 9-bus", "thevenin": "Thevenin plant"}


def _instability_note(row: dict[str, Any], t_event: float) -> str:
    """One sentence on how an unstable run behaved."""
    what = f"At {point_label(row)}"
    lim = row.get("limiter_active_from_s")
    if row["diverged"]:
        early = lim is not None and lim < t_event
        return (f"{what} the run diverges (stopped at {row['t_stop_s']:.3f} s: "
                f"{row['stop_reason']}), growing at {row['growth_rate_1_s']:.3g} 1/s"
                + (" from rounding errors before the step: the equilibrium itself is unstable."
                   if early else "."))
    return (f"{what} the oscillation grows at {row['growth_rate_1_s']:.3g} 1/s"
            + (f" until the current limiter saturates it (from {lim:.2f} s) into a limit cycle."
               if lim is not None else "."))


def point_label(row: dict[str, Any]) -> str:
    """``"τ = 50 ms (remote), K_η = 0.2"``: the label of a :func:`delay_study` row."""
    tau_ms = 1e3 * row["tau_s"]
    where = "" if tau_ms == 0 else f" ({row['placement']})"
    return f"τ = {tau_ms:g} ms{where}, K_η = {row['k_eta']:g}"


def plot_delay_runs(rows: Sequence[dict[str, Any]], responses: Mapping[tuple, Any],
                    title: str) -> Any:
    """IBR-bus frequency (10 ms meter) and IBR current magnitude of each run.

    Two panels in the method's layout (:func:`etadesign.report.plot_panels`);
    a run that diverged ends with a cross at its stop time (at the axis edge when
    off scale), and the axes are scaled to the runs that did not (the diverging ones
    leave them within a few tens of ms).  Above each whole-run panel, the runs that
    leave its final y range and their extremes there.  A run whose status is not normal
    has its status word in the legend (``"... K_η = 1 [unstable]"``).

    Parameters
    ----------
    rows : sequence of dict
        Rows of :func:`delay_study` (``placement``, ``tau_s``, ``k_eta``).
    responses : mapping
        ``(placement, tau, K) -> TimeResponseData``.
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    by_label = {}
    for row in rows:
        by_label[point_label(row)] = responses[row["placement"], row["tau_s"], row["k_eta"]]
    first = next(iter(by_label.values()))
    bus = first.ibr_bus
    t_ev = 1.0
    fig = plot_panels(by_label, (signal(f"omega_meas_{bus}", 1 / (2 * np.pi)),
                                 f"$f_{{{bus}}}$ (Hz)"),
                      (signal("i_mag"), "IBR $|\\bar\\imath|$ (pu)"),
                      f"{title}\nbus-{bus} frequency through the 10 ms CF meter",
                      t_event=t_ev, t_mu=None)
    calm = [r for r in by_label.values() if not getattr(r, "diverged", False)]
    n_cols = len(fig.axes) // 2
    for k, (name, scale, unit) in enumerate(((f"omega_meas_{bus}", 1 / (2 * np.pi), "Hz"),
                                             ("i_mag", 1.0, "pu"))):
        for ax in fig.axes[k * n_cols:(k + 1) * n_cols]:
            if calm:          # the diverging runs leave the axes within a few tens of ms
                lim = robust_limits([(r.time, r.outputs[r.output_labels.index(name)] * scale)
                                     for r in calm], [t_ev], t_range=ax.get_xlim())
                if lim is not None:
                    ax.set_ylim(*lim)
            # the off-scale marks and note of the first y range no longer hold: redo them
            for line in list(ax.get_lines()):
                if line.get_marker() in ("^", "v") and len(line.get_xdata()) == 1:
                    line.remove()
            ax.set_title("")
            lo, hi = ax.get_ylim()
            t0, t1 = ax.get_xlim()
            parts = []
            for line, (label, r) in zip(list(ax.get_lines()), by_label.items(), strict=False):
                y = r.outputs[r.output_labels.index(name)] * scale
                diverged = getattr(r, "diverged", False)
                if diverged:
                    ax.plot(r.time[-1], np.clip(y[-1], lo, hi), "x", color=line.get_color(),
                            ms=8, clip_on=False, zorder=5)
                sel = (r.time >= t0) & (r.time <= t1) & np.isfinite(y)
                if not sel.any() or (y[sel].min() >= lo and y[sel].max() <= hi):
                    continue
                y_lo, y_hi = float(y[sel].min()), float(y[sel].max())
                ext = (f"{y_lo:.4g} to {y_hi:.4g}" if y_lo < lo and y_hi > hi else
                       f"min {y_lo:.4g}" if y_lo < lo else f"max {y_hi:.4g}")
                parts.append(f"{label}: {ext} {unit}"
                             + (f" (diverges, × at {r.time[-1]:.3g} s)" if diverged else ""))
            if parts and ax in fig.axes[(k + 1) * n_cols - 1:(k + 1) * n_cols]:
                ax.set_title("off scale: " + "; ".join(parts), fontsize=6.5, loc="left",
                             wrap=True)
    words = {point_label(r): STATUS_WORDS.get(r.get("status") or "normal") for r in rows}
    for legend in [*fig.legends, *(ax.get_legend() for ax in fig.axes)]:
        for text in legend.get_texts() if legend is not None else ():
            if words.get(text.get_text()):
                text.set_text(f"{text.get_text()} [{words[text.get_text()]}]")
    return fig


def delay_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown table of :func:`delay_study` rows (one line per point), as a list of lines.

    The time-domain column is the run status where the run is not normal, the
    growth-rate verdict otherwise (:func:`delay_study`); the run status is shown.
    """
    body = []
    for r in rows:
        re_, im_ = r["map_rightmost_root"]
        k_lim = "–" if r.get("k_eta_limit") is None else f"{r['k_eta_limit']:.3g}"
        stop = (f"{r['t_stop_s']:.3f}" if r["diverged"]
                else "–")
        g = r["growth_rate_1_s"]
        body.append([r["placement"], f"{1e3 * r['tau_s']:g}", f"{r['k_eta']:g}",
                     f"{re_:+.4g} {im_:+.4g}j", "stable" if r["map_stable"] else "unstable",
                     k_lim, r["verdict"], "–" if not np.isfinite(g) else f"{g:+.4g}", stop,
                     status_cell(r), "yes" if r["agrees"] else "NO"])
    return markdown_table(["placement", "τ (ms)", "K_η", "map: rightmost root (1/s)", "map",
                           "K*(τ)", "time domain", "growth rate (1/s)", "diverged at (s)",
                           "run status", "map and time domain agree"], body)


def delay_section(out: Path | str, *, plant: str | Callable[..., Any] = "wscc9",
                  t_final: float = 30.0,
                  points: Sequence[tuple[float, float]] = ((0.0, 1.0), (0.05, 0.2)),
                  placements: Sequence[str] = ("remote", "aligned"), dt: float = 1e-3,
                  limits: bool = False, progress: bool = True,
                  prefix: str = "wscc9_delay") -> tuple[dict[str, Any], list[str], list[str]]:
    r"""Run the delay study for the placements and write its report section.

    Parameters
    ----------
    out : path
        Folder of the figure.
    plant : {"wscc9", "thevenin"} or callable
        Plant of :func:`delay_study`.  If the 9-bus plant cannot be compiled
        (:func:`network_plant_supported` is False) the section says so and
        holds no runs.
    t_final : float
        Horizon (s).
    points : sequence of (float, float)
        ``(tau, K_eta)`` points (default: the method's).
    placements : sequence of str
        Delay placements (:data:`etadesign.studies.DELAY_PLACEMENTS`).
    dt : float
        Step of the delayed simulation (s).
    limits : bool
        Also compute :math:`K^*(\tau)` for each point (minutes per delay on the
        9-bus plant; the report's delay-gain map gives it on a grid).
    progress : bool
        Progress bar.
    prefix : str
        Figure file name prefix (``<prefix>_f_i.png``).

    Returns
    -------
    json_data : dict
        ``{"plant", "t_final_s", "dt_s", "rows", "supported"}``; the report
        stores it under ``data["wscc9"]["delay"]``.
    md_lines : list of str
    fig_names : list of str
    """
    out = Path(out)
    name = plant_name(plant)
    md = ["### Remote-measurement delay in the time domain (exact delay)", ""]
    if name == "wscc9" and not network_plant_supported():
        md += ["Not run: the fast compiler does not support the network plant, which the "
               "exact-delay simulation compiles.", ""]
        return {"plant": name, "supported": False, "rows": []}, md, []
    rows, responses = [], {}
    for placement in placements:
        st = delay_study(points, placement=placement, t_final=t_final, plant=plant, dt=dt,
                         limits=limits, progress=progress)
        for row in st["rows"]:
            if placement != placements[0] and row["tau_s"] == 0.0:
                continue               # no delay: the same run in every placement
            rows.append(row)
            responses[placement, row["tau_s"], row["k_eta"]] = \
                st["responses"][row["tau_s"], row["k_eta"]]
    fig = plot_delay_runs(rows, responses, f"{_PLANT_TITLES.get(name, name)} — η-control "
                          "load step with a delayed remote measurement")
    figs = [f"{prefix}_f_i.png"]
    fig.savefig(out / figs[0])
    import matplotlib.pyplot as plt
    plt.close(fig)
    agree = all(r["agrees"] for r in rows)
    notes = [_instability_note(r, t_event=1.0) for r in rows if r["verdict"] == "unstable"]
    notes += [f"At {point_label(r)} the run ends out of the operating bounds "
              f"({r['status_note']}) although the envelope of |i| "
              + ("decays" if r["growth_verdict"] == "stable" else
                 "neither grows nor decays" if r["growth_verdict"] == "marginal" else
                 "has no fitted growth rate")
              + f" (growth rate {r['growth_rate_1_s']:+.3g} 1/s): the status sets the verdict."
              for r in rows
              if r["verdict"] == "out of bounds" and r["growth_verdict"] != "unstable"]
    n_warn = sum(len(r["simulation_warnings"]) for r in rows)
    if n_warn:
        notes.append(f"The runs issued {n_warn} simulation warning(s) (recorded in the rows of "
                     "report.json, not shown while the study ran): the unstable points are run "
                     "on purpose.")
    md += [f"The load step with the remote bus voltage delayed by an exact τ (history buffer, "
           f"trapezoidal rule, {dt * 1e3:g} ms steps, {t_final:g} s), beside the delay–gain "
           "map's verdict (the rightmost root of the linearised delayed model). *remote*: "
           "only v_k and its CF estimate are delayed; *aligned*: every input of the η law. "
           "Time-domain verdict: the growth rate of the oscillation envelope of |i| "
           f"(stable below −{GROWTH_TOL:g} 1/s, unstable above +{GROWTH_TOL:g} 1/s), fitted "
           "before the current limiter saturates; a run that diverges is stopped and "
           "reported with its growth over the linear phase.", "",
           *delay_table(rows), "",
           ("The time domain agrees with the map at every point." if agree else
            "The time domain and the map DISAGREE at " + "; ".join(
                f"{point_label(r)} (map {'stable' if r['map_stable'] else 'unstable'}, "
                f"time domain {r['verdict']})" for r in rows if not r["agrees"]) + ".")
           + "".join(" " + n for n in notes), ""]
    md += [f"![{n}]({n})" for n in figs] + [""]
    data = {"plant": name, "supported": True, "t_final_s": float(t_final), "dt_s": dt,
            "rows": rows}
    return data, md, figs
