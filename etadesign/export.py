"""Export of simulated responses."""

from __future__ import annotations

import csv
from pathlib import Path

import control as ct
import numpy as np

__all__ = ["result_columns", "write_result_csv"]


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


def write_result_csv(resp: ct.TimeResponseData, path: str | Path) -> Path:
    """Write :func:`result_columns` as CSV (header row, one row per sample)."""
    cols = result_columns(resp)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(cols)
    data = np.column_stack([cols[n] for n in names])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in data:
            w.writerow([f"{v:.10g}" for v in row])
    return path
