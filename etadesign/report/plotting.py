"""Publication-quality figures of simulated responses."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import control as ct

# No backend is chosen here: the user's (or the notebook's) stays in force, and without a
# display matplotlib falls back to Agg by itself.
import matplotlib.pyplot as plt
import numpy as np

from etadesign.studies.comparison import CONTROL_LABELS

__all__ = ["plot_comparison", "plot_time_panels", "robust_limits", "Panel", "PAPER_STYLE",
           "SPIKE_S", "CONTROL_COLORS", "CONTROL_AND_ORIGINAL_LABELS"]

PAPER_STYLE = {"font.size": 9, "axes.labelsize": 9, "legend.fontsize": 8, "lines.linewidth": 1.2,
               "axes.grid": True, "grid.alpha": 0.3, "savefig.dpi": 200}

#: Line colour of each control (and of the all-machine original system) in every figure.
CONTROL_COLORS = {"original": "0.4", "standard": "tab:blue", "regfm_a1": "tab:orange",
                  "eta": "tab:green"}

#: Labels of the controls, the all-machine original system included.
CONTROL_AND_ORIGINAL_LABELS = {**CONTROL_LABELS, "original": "Original (all SM)"}

#: Time after an event whose samples are left out of a panel's y range (s): the algebraic
#: jump of a bus voltage at the event and the 10 ms meters' response to it (five meter time
#: constants) would otherwise set the scale and flatten the response.
SPIKE_S = 0.05


@dataclass(frozen=True)
class Panel:
    """One quantity of a time-response figure.

    ``fn(response) -> array or None`` (None: the response has no such signal), the y label
    (with its unit), ``log`` for a logarithmic axis, ``ibr_only`` to leave out the
    all-machine system (``"original"``), which has no IBR.
    """

    fn: Callable[[Any], Any]
    label: str
    log: bool = False
    ibr_only: bool = False


def robust_limits(series: Sequence[tuple[np.ndarray, np.ndarray]], events: Sequence[float], *,
                  t_range: tuple[float, float] | None = None, log: bool = False,
                  spike_s: float = SPIKE_S) -> tuple[float, float] | None:
    """y limits of a set of (t, y) lines without the ``spike_s`` after each event.

    ``t_range`` restricts the samples to a time window (a zoom).  Linear axes get 8 %
    padding (at least 1e-6 of the level, so that a flat line stays readable); log axes
    use the positive samples from ``spike_s`` after the first event on, widened by a factor
    1.5.  None if no sample qualifies.
    """
    vals = []
    for t, y in series:
        keep = np.isfinite(y)
        for te in events:
            keep &= ~((t >= te) & (t < te + spike_s))
        if t_range is not None:
            keep &= (t >= t_range[0]) & (t <= t_range[1])
        if log:             # a cumulative index: its level after the first event
            keep &= y > 0
            if events:
                keep &= t >= min(events) + spike_s
        if keep.any():
            vals.append(y[keep])
    if not vals:
        return None
    lo = float(min(v.min() for v in vals))
    hi = float(max(v.max() for v in vals))
    if log:
        return lo / 1.5, hi * 1.5
    pad = max(0.08 * (hi - lo), 1e-6 * max(abs(hi), abs(lo), 1e-12))
    return lo - pad, hi + pad


def _off_scale(ax, lines, lim, events, t_range, unit: str) -> str:
    """Mark samples outside ``lim`` in the first instants after an event; state the extremes."""
    lo, hi = lim
    below, above = [], []
    for (t, y), color, _ in lines:
        sel = np.isfinite(y) & (t >= t_range[0]) & (t <= t_range[1])
        near = np.zeros_like(sel)
        for te in events:
            near |= (t >= te) & (t < te + SPIKE_S)
        near &= sel
        if not near.any():
            continue
        yy, tt = y[near], t[near]
        for k, edge, up in ((int(np.argmin(yy)), lo, False), (int(np.argmax(yy)), hi, True)):
            if (up and yy[k] > hi) or (not up and yy[k] < lo):
                ax.plot([tt[k]], [edge], marker="^" if up else "v", color=color, ms=5,
                        clip_on=False, zorder=5)
                (above if up else below).append(yy[k])
    parts = ([f"min {min(below):.4g}"] if below else []) + \
        ([f"max {max(above):.4g}"] if above else [])
    if not parts:
        return ""
    return (f"off scale within {SPIKE_S * 1e3:g} ms of an event (▲▼): " + ", ".join(parts)
            + unit)


def plot_time_panels(responses: Mapping[str, ct.TimeResponseData], panels: Sequence[Panel], *,
                     t_event: float | Sequence[float] | None = None, t_mu: float | None = None,
                     zoom: float | None = 2.0, title: str | None = None,
                     colors: Mapping[str, str] | None = None,
                     labels: Mapping[str, str] | None = None,
                     width: float = 7.5, row_height: float = 1.75) -> plt.Figure:
    """Time responses, one row per panel: a zoom on the first seconds beside the whole run.

    Parameters
    ----------
    responses : mapping of str to TimeResponseData
        One line per entry (the key picks its colour and legend label).
    panels : sequence of Panel
        The quantities, one row each.
    t_event : float or sequence of float, optional
        Event times (s).  The ``SPIKE_S`` after each are kept off the y range; a
        sample there beyond it is marked at the axis edge and its value stated above
        the panel.  The zoom starts 0.2 s before the first event.
    t_mu : float, optional
        Read-out time of the tables' mu (s), marked by a dotted line in the full view and,
        on log panels, by a dot on each line.
    zoom : float, optional
        Length of the zoom after the first event (s); None for the full view only.
    title : str, optional
        Figure title.
    colors, labels : mapping, optional
        Line colours and legend labels by key (defaults: the controls').

    Returns
    -------
    matplotlib.figure.Figure
        Time in s; one legend above the axes, off the data.
    """
    colors = {**CONTROL_COLORS, **(colors or {})}
    labels = {**CONTROL_AND_ORIGINAL_LABELS, **(labels or {})}
    events = [] if t_event is None else \
        [float(t_event)] if np.isscalar(t_event) else [float(t) for t in t_event]
    t_end = max(float(r.time[-1]) for r in responses.values())
    t_start = min(float(r.time[0]) for r in responses.values())
    views = [(t_start, t_end)]
    if zoom is not None and events:
        views.insert(0, (max(t_start, events[0] - 0.2), min(t_end, events[0] + zoom)))
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    key_color = {k: colors.get(k, cycle[i % len(cycle)]) for i, k in enumerate(responses)}
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(len(panels), len(views), squeeze=False, layout="constrained",
                                 figsize=(width, 0.9 + row_height * len(panels)),
                                 width_ratios=[1.0] * (len(views) - 1) + [1.6])
        handles: dict[str, Any] = {}
        for row, panel in zip(axes, panels, strict=True):
            lines = []
            for k, r in responses.items():
                if panel.ibr_only and k == "original":
                    continue
                y = panel.fn(r)
                if y is None:
                    continue
                lines.append(((np.asarray(r.time), np.asarray(y, float)), key_color[k],
                              labels.get(k, k)))
            unit = ""
            if panel.label.endswith(")") and "(" in panel.label:
                u = panel.label[panel.label.rindex("(") + 1:-1].split(",")[0].strip()
                unit = "" if u in ("–", "-") else f" {u}"
            for ax, view in zip(row, views, strict=True):
                for (t, y), color, label in lines:
                    yy = np.where(y > 0, y, np.nan) if panel.log else y
                    h, = ax.plot(t, yy, color=color, label=label)
                    handles.setdefault(label, h)
                if panel.log:
                    ax.set_yscale("log")
                lim = robust_limits([s for s, _, _ in lines], events, t_range=view,
                                    log=panel.log)
                if lim is not None:
                    ax.set_ylim(*lim)
                    if not panel.log:
                        ax.ticklabel_format(axis="y", useOffset=False)
                    note = "" if panel.log else _off_scale(ax, lines, lim, events, view, unit)
                    if note and view is views[-1]:
                        ax.set_title(note, fontsize=6.5, loc="left")
                ax.set_xlim(*view)
                if t_mu is not None and view[0] <= t_mu <= view[1]:
                    h = ax.axvline(t_mu, color="k", ls=":", lw=0.8,
                                   label=f"t = {t_mu:g} s (tables' μ read-out)")
                    handles.setdefault(h.get_label(), h)
                    if panel.log:
                        for (t, y), color, _ in lines:
                            ax.plot([t_mu], [np.interp(t_mu, t, y)], "o", color=color, ms=3.5)
            row[0].set_ylabel(panel.label)
        for ax in axes[-1]:
            ax.set_xlabel("Time (s)")
        if len(views) > 1:
            axes[-1, 0].set_xlabel(f"Time (s), first {views[0][1] - events[0]:g} s")
            axes[-1, -1].set_xlabel("Time (s), whole run")
        fig.legend(list(handles.values()), list(handles.keys()), loc="outside lower center",
                   ncols=min(len(handles), 5), frameon=False)
        if title:
            fig.suptitle(title)
    return fig


def _sig(name: str, scale: float = 1.0) -> Callable[[Any], Any]:
    def get(r):
        if name not in r.output_labels:
            return None
        return r.outputs[r.output_labels.index(name)] * scale
    return get


def plot_comparison(responses: Mapping[str, ct.TimeResponseData], *, f_nom: float = 60.0,
                    title: str | None = None, t_event: float | None = None,
                    t_mu: float | None = None) -> plt.Figure:
    """Six quantities: bus-h voltage and measured frequency, IBR P and |i|, grid frequency, mu_h.

    One line per control; a zoom on the first 2 s after ``t_event`` beside the whole run
    (:func:`plot_time_panels`); mu on a log axis with ``t_mu`` marked.  Time in s, voltages
    and powers in pu on 100 MVA, frequencies in Hz.
    """
    h = getattr(next(iter(responses.values())), "ibr_bus", "h")
    panels = [
        Panel(_sig("v_h_mag"), f"$|v_{{{h}}}|$ (pu)"),
        Panel(_sig(f"omega_meas_{h}", 1 / (2 * np.pi)), f"$f_{{{h}}}$ (Hz, 10 ms meter)"),
        Panel(_sig("omega_g", f_nom), "Grid frequency (Hz)"),
        Panel(_sig("P"), "IBR $P$ (pu)", ibr_only=True),
        Panel(_sig("i_mag"), "IBR $|\\bar\\imath|$ (pu)", ibr_only=True),
        Panel(_sig(f"mu_{h}"), f"$\\mu_{{{h}}}$ (exact, –)", log=True),
    ]
    return plot_time_panels(responses, panels, t_event=t_event, t_mu=t_mu, title=title)
