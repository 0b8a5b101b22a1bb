"""Export of simulated responses: the result table of a network run, its CSV and its figure.

Imports only what writing a table needs (numpy, csv): python-control appears in type hints
only, and matplotlib is imported by :func:`result_figure` when a figure is drawn, on its
object API and an Agg canvas, so that importing this module neither costs the plotting
stack nor touches matplotlib's global backend.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import control as ct

__all__ = ["result_columns", "write_result_csv", "write_columns_csv", "column_unit",
           "column_units", "result_figure", "save_result_figure"]


def result_columns(resp: ct.TimeResponseData) -> dict[str, np.ndarray]:
    """The result table of a network run, by column name.

    ``t`` (s); per bus ``V_<bus>`` (pu) and ``angle_<bus>`` (deg, network frame,
    unwrapped); per machine ``omega_<G>`` (pu); per device ``P_<dev>``,
    ``Q_<dev>`` (pu on 100 MVA, devices ``G1``.. and ``IBR``); per machine
    ``i_d_<G>``, ``i_q_<G>`` (stator current in its rotor frame, pu); per bus
    ``mu_<bus>`` (exact) and ``mu_meas_<bus>`` (measured).  A repeated time is
    an event (left and right values).
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    buses = getattr(resp, "buses", ())
    cols: dict[str, np.ndarray] = {"t": resp.time}
    for b in buses:
        v = y[f"v_{b}_d"] + 1j * y[f"v_{b}_q"]
        cols[f"V_{b}"] = np.abs(v)
        cols[f"angle_{b}"] = np.degrees(np.unwrap(np.angle(v)))
    machines = sorted(k[6:] for k in y if k.startswith("omega_G"))
    for g in machines:
        cols[f"omega_{g}"] = y[f"omega_{g}"]
    for g in machines:
        cols[f"P_{g}"], cols[f"Q_{g}"] = y[f"P_{g}"], y[f"Q_{g}"]
    for g in machines:
        if f"i_d_{g}" in y:      # stator current in the machine's rotor (d, q) frame
            cols[f"i_d_{g}"], cols[f"i_q_{g}"] = y[f"i_d_{g}"], y[f"i_q_{g}"]
    if "i_net_d" in y:
        cols["P_IBR"], cols["Q_IBR"] = y["P"], y["Q"]
    if "omega_coi" in y:
        cols["omega_coi"] = y["omega_coi"]
    for b in buses:
        cols[f"mu_{b}"] = y[f"mu_{b}"]
        if f"mu_meas_{b}" in y:
            cols[f"mu_meas_{b}"] = y[f"mu_meas_{b}"]
    cols["mu"] = y["mu"]
    if "mu_meas" in y:
        cols["mu_meas"] = y["mu_meas"]
    return cols


#: Unit of each column family of :func:`result_columns` (by name prefix, longest first).
_UNITS = (("mu_meas", "-"), ("mu", "-"), ("angle_", "deg"), ("omega_", "pu"),
          ("i_d_", "pu"), ("i_q_", "pu"), ("V_", "pu"), ("P_", "pu"), ("Q_", "pu"))


def column_unit(name: str) -> str:
    """Unit of a column of :func:`result_columns`.

    ``t``: s; ``V_<bus>``: pu (of the bus base voltage); ``angle_<bus>``: deg (network
    frame); ``omega_<G>``, ``omega_coi``: pu (of the synchronous speed); ``P_<dev>``,
    ``Q_<dev>``: pu on 100 MVA; ``i_d_<G>``, ``i_q_<G>``: pu; ``mu``, ``mu_<bus>``,
    ``mu_meas``, ``mu_meas_<bus>``: dimensionless (``-``).

    Raises
    ------
    ValueError
        For a name that is not a column of the result table.
    """
    if name == "t":
        return "s"
    for prefix, unit in _UNITS:
        if name == prefix or name.startswith(prefix):
            return unit
    raise ValueError(f"column_unit: {name!r} is not a column of the result table")


def column_units(cols: dict[str, np.ndarray] | list[str]) -> dict[str, str]:
    """Map column name -> unit, in table order (``run.json``'s ``columns``)."""
    return {n: column_unit(n) for n in cols}


def write_columns_csv(cols: dict[str, np.ndarray], path: str | Path) -> Path:
    """Write a table of equal-length columns as CSV (header row, one row per sample).

    Values with 10 significant digits (``%.10g``), rows ended by ``\\r\\n`` (the csv
    module's dialect, which writes the header); each row is formatted by one format
    string, about 3x faster than a writer call per row.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(cols)
    data = np.column_stack([np.asarray(cols[n], dtype=float) for n in names])
    row_format = ",".join(["%.10g"] * len(names))
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerow(names)
        fh.writelines(row_format % tuple(row) + "\r\n" for row in data.tolist())
    return path


def write_result_csv(resp: ct.TimeResponseData, path: str | Path) -> Path:
    """Write :func:`result_columns` as CSV (header row, one row per sample)."""
    return write_columns_csv(result_columns(resp), path)


def result_figure(cols: dict[str, np.ndarray], *, title: str | None = None):
    """Four panels of a network run: bus voltages, machine speeds, device powers, mu.

    Built with matplotlib's object API on a non-interactive (Agg) canvas, so it never
    touches the global backend.  Time in s; voltages in pu, speeds in Hz (60 Hz times the
    per-unit speed), active powers in pu on 100 MVA, mu dimensionless (exact per bus,
    and total, solid; measured total, dashed).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = cols["t"]
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True)
    panels = [
        (axes[0, 0], [n for n in cols if n.startswith("V_")], 1.0, "bus ",
         "Bus voltage |V| (pu)"),
        (axes[0, 1], [n for n in cols if n.startswith("omega_")], 60.0, "",
         "Machine speed (Hz)"),
        (axes[1, 0], [n for n in cols if n.startswith("P_")], 1.0, "",
         "Active power P (pu on 100 MVA)"),
        (axes[1, 1], [n for n in cols if n.startswith("mu_") and not n.startswith("mu_meas")],
         1.0, "bus ", "Index μ (–)"),
    ]
    for ax, names, scale, prefix, label in panels:
        for n in names:
            ax.plot(t, cols[n] * scale, linewidth=1.0, label=prefix + n.split("_", 1)[1])
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
        if names:
            ax.legend(fontsize=7, ncol=3 if len(names) > 4 else 1, loc="best")
    if "mu" in cols:
        axes[1, 1].plot(t, cols["mu"], "k-", linewidth=1.4, label="total, exact")
    if "mu_meas" in cols:
        axes[1, 1].plot(t, cols["mu_meas"], "k--", linewidth=1.0, label="total, measured")
    axes[1, 1].legend(fontsize=7, ncol=3, loc="best")
    for ax in axes[1]:
        ax.set_xlabel("Time (s)", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def save_result_figure(cols: dict[str, np.ndarray], path: str | Path, *,
                       title: str | None = None, dpi: int = 200) -> Path:
    """Write :func:`result_figure` as PNG."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    result_figure(cols, title=title).savefig(path, dpi=dpi)
    return path
