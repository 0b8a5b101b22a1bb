"""The report section of the system modes (:func:`etadesign.studies.system_modes.system_modes`).

Render only: one Markdown table per system (the all-machine system, then each control with
the IBR), a row per band mode -- frequency, damping ratio, type (local, inter-area, other) and
the top participants by machine -- and a summary table of the dominant inter-area mode of
each system.  No figures.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from etadesign.report.tables import markdown_table

__all__ = ["system_modes_markdown", "system_modes_section"]

_LABELS = {"original": "all-machine system", "standard": "Standard", "eta": "η-control",
           "regfm_a1": "REGFM_A1"}


def _label(s: Mapping[str, Any]) -> str:
    name = _LABELS.get(s["label"], s["label"])
    return name + (f", IBR in place of {s['ibr']}" if s.get("ibr") else "")


def _top(m: Mapping[str, Any], n: int) -> str:
    return ", ".join(f"{k} ({v:.2f})" for k, v in list(m["participation"].items())[:n])


def system_modes_markdown(result: Any, *, n_top: int = 3, heading: str = "###") -> list[str]:
    """Markdown lines of the section.

    Parameters
    ----------
    result : SystemModesResult or its ``to_dict()``
    n_top : int
        Participants shown per mode (>= 1).
    heading : str
        Markdown heading prefix of the section title (``"##"``, ``"###"``, ...).

    Returns
    -------
    list of str
        The title, the rule, the summary table (per system: states, band modes, the least damped
        mode and the dominant inter-area mode) and one table per system (f in Hz, ζ, type, top
        participants).
    """
    if isinstance(n_top, bool) or not isinstance(n_top, int) or n_top < 1:
        raise ValueError(f"system_modes_markdown: parameter 'n_top' = {n_top!r} is outside the "
                         "accepted range: an integer >= 1")
    data = result.to_dict() if hasattr(result, "to_dict") else dict(result)
    lo, hi = data["band_hz"]
    lines = [f"{heading} Electromechanical modes of {data['case']} ({lo:g}–{hi:g} Hz)", "",
             "Exact linearisation at each equilibrium; participation summed per machine (its "
             "rotor, flux, exciter and governor states), the IBR's control states as IBR. "
             f"Type: {data['rule']}.", ""]
    rows = []
    for s in data["systems"]:
        least = s["modes"][0] if s["modes"] else None
        dom = s["dominant_inter_area"]
        rows.append([_label(s), s["n_states"], len(s["modes"]),
                     "—" if least is None else
                     f"{least['frequency_hz']:.3f} Hz, ζ {least['damping_ratio']:.4f} "
                     f"({least['kind']})",
                     "—" if dom is None else
                     f"{dom['frequency_hz']:.3f} Hz, ζ {dom['damping_ratio']:.4f}; "
                     + _top(dom, n_top)])
    lines += markdown_table(["system", "states", "band modes", "least damped",
                             "dominant inter-area mode"], rows)
    for s in data["systems"]:
        lines += ["", f"{_label(s)}:", ""]
        lines += markdown_table(
            ["f (Hz)", "ζ", "type", "top participants"],
            [[f"{m['frequency_hz']:.4f}", f"{m['damping_ratio']:.4f}", m["kind"],
              _top(m, n_top)] for m in s["modes"]])
    for c, why in data.get("skipped", {}).items():
        lines += ["", f"{_LABELS.get(c, c)}: not analysed ({why})."]
    return lines


def system_modes_section(result: Any, *, n_top: int = 3
                         ) -> tuple[dict[str, Any], list[str], list[str]]:
    """The section as the report's other sections return it: (JSON data, Markdown lines,
    figure names); the data are ``result.to_dict()``, no figures."""
    data = result.to_dict() if hasattr(result, "to_dict") else dict(result)
    return data, system_modes_markdown(data, n_top=n_top), []
