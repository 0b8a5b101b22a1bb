"""The method's two-panel figures of the 9-bus studies (a zoom beside the whole run)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from etadesign.report.plotting import CONTROL_AND_ORIGINAL_LABELS, Panel, plot_time_panels

__all__ = ["plot_panels", "signal", "bus2_voltage", "control_label"]


def control_label(control: str) -> str:
    """The label of a control (or of the original system) in tables and legends."""
    return CONTROL_AND_ORIGINAL_LABELS.get(control, control)


def plot_panels(responses: dict, left: tuple, right: tuple, title: str, *,
                t_event: float | None = 1.0, t_mu: float | None = 5.0,
                ibr_only: tuple[bool, bool] = (False, False)) -> plt.Figure:
    """Two quantities, one line per control: a zoom on the first 2 s beside the whole run.

    ``left``/``right``: (function resp -> array or None, y label with unit); the
    layout of :func:`etadesign.report.plot_time_panels` (the event's spike kept off the
    y range and stated, ``t_mu`` marked).  ``ibr_only``: leave the all-machine system
    out of that quantity's axes (it has no IBR).
    """
    panels = [Panel(fn, label, ibr_only=only)
              for (fn, label), only in zip((left, right), ibr_only, strict=True)]
    return plot_time_panels(responses, panels, t_event=t_event, t_mu=t_mu, title=title,
                            labels=CONTROL_AND_ORIGINAL_LABELS, row_height=1.9)


def signal(name: str, scale: float = 1.0):
    """resp -> the output ``name`` times ``scale`` (None if the response has none)."""
    def get(r):
        if name not in r.output_labels:
            return None
        return r.outputs[r.output_labels.index(name)] * scale
    return get


def bus2_voltage(r):
    """|v_2| (pu) of a 9-bus response."""
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    return np.hypot(y["v_2_d"], y["v_2_q"])
