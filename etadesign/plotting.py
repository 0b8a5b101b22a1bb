"""Publication-quality figures of simulated responses."""

from __future__ import annotations

from collections.abc import Mapping

import control as ct

# No backend is chosen here: the user's (or the notebook's) stays in force, and without a
# display matplotlib falls back to Agg by itself.
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_comparison", "PAPER_STYLE"]

PAPER_STYLE = {"font.size": 9, "axes.labelsize": 9, "legend.fontsize": 8, "lines.linewidth": 1.2,
               "axes.grid": True, "grid.alpha": 0.3, "savefig.dpi": 200}

_COLORS = {"standard": "tab:blue", "regfm_a1": "tab:orange", "eta": "tab:green"}
_LABELS = {"standard": "Standard", "regfm_a1": "REGFM_A1", "eta": "η-control"}


def plot_comparison(responses: Mapping[str, ct.TimeResponseData], *, f_nom: float = 60.0,
                    title: str | None = None) -> plt.Figure:
    """Six panels: bus-h voltage and measured frequency, IBR P and |i|, grid frequency, mu_h.

    One line per control; time in s, voltages and powers in pu on 100 MVA,
    frequencies in Hz.
    """
    with plt.rc_context(PAPER_STYLE):
        fig, axes = plt.subplots(2, 3, figsize=(10, 5.2), sharex=True, constrained_layout=True)
        h = getattr(next(iter(responses.values())), "ibr_bus", "h")
        panels = [
            ("v_h_mag", 1.0, f"Voltage $|v_{{{h}}}|$ (pu)"),
            (f"omega_meas_{h}", 1 / (2 * np.pi), f"Frequency at bus {h} (Hz, 10 ms meter)"),
            ("P", 1.0, "IBR active power $P$ (pu)"),
            ("omega_g", f_nom, "Grid frequency (Hz)"),
            ("i_mag", 1.0, "IBR current $|\\bar\\imath|$ (pu)"),
            (f"mu_{h}", 1.0, f"Index $\\mu_{{{h}}}$ (exact, –)"),
        ]
        for ax, (sig, scale, label) in zip(axes.flat, panels, strict=True):
            for c, r in responses.items():
                y = dict(zip(r.output_labels, r.outputs, strict=True))
                ax.plot(r.time, y[sig] * scale, color=_COLORS.get(c), label=_LABELS.get(c, c))
            ax.set_ylabel(label)
        for ax in axes[1]:
            ax.set_xlabel("Time (s)")
        axes[0, 0].legend(loc="best")
        if title:
            fig.suptitle(title)
    return fig
