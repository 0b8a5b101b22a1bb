"""Markdown tables of the report: escaped GFM cells, the run status in place of numbers."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from etadesign.studies.comparison import CONTROL_LABELS, STATUS_WORDS

__all__ = ["markdown_table", "comparison_markdown", "escape_cell", "status_cell", "number_cell"]


def _fmt(v: Any, spec: str) -> str:
    """A table cell: '–' for a missing or non-finite number."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return format(v, spec)


def status_cell(row: Any) -> str:
    """The status column of a table row: ``"normal"`` or the short account of the status.

    ``row``: a dict or an object with ``status`` (and ``status_note``); a row without
    one counts as normal.
    """
    get = row.get if isinstance(row, dict) else lambda k, d=None: getattr(row, k, d)
    status = get("status", "normal") or "normal"
    return "normal" if status == "normal" else (get("status_note", "") or status)


def number_cell(row: Any, v: Any, spec: str) -> str:
    """A number of a table row, or the row's status word when its run is not normal.

    Never a plain number under the normal columns for a diverged, unstable or
    out-of-bounds run (:data:`etadesign.studies.STATUS_WORDS`).
    """
    get = row.get if isinstance(row, dict) else lambda k, d=None: getattr(row, k, d)
    status = get("status", "normal") or "normal"
    if status != "normal":
        return STATUS_WORDS.get(status, status)
    return _fmt(v, spec)


def escape_cell(text: Any) -> str:
    """A Markdown table cell: ``|`` escaped (GFM), newlines folded into spaces."""
    return str(text).replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """GFM table lines: every header and data cell escaped, one delimiter row.

    Raises ValueError if a row has not as many cells as the header.
    """
    for r in rows:
        if len(r) != len(header):
            raise ValueError(f"markdown_table: a row has {len(r)} cells, the header "
                             f"{len(header)}: {list(r)!r}")
    lines = ["| " + " | ".join(escape_cell(h) for h in header) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(escape_cell(c) for c in r) + " |" for r in rows]
    return lines


def comparison_markdown(rows: list[dict[str, Any]], t_mu: float) -> str:
    """The comparison table (Markdown), ``rows`` as in ``report.json`` ``comparison``."""
    t = f"{t_mu:g}s"
    head = ["control", f"μ_h@{t} (exact)", f"μ@{t} (exact)", f"μ_h@{t} (meas.)",
            f"μ@{t} (meas.)", "μ_h / Std", "μ / Std", "μ_h / Std (meas.)",
            "nadir deviation (Hz)", "RoCoF (Hz/s, signed)", "peak |i| (pu)", "run status"]
    body = []
    for r in rows:
        cells = [CONTROL_LABELS.get(r["control"], r["control"])]
        cells += [number_cell(r, r[k], ".4g") for k in ("mu_h", "mu", "mu_meas_h", "mu_meas")]
        cells += [number_cell(r, r[k], ".3g")
                  for k in ("mu_h_ratio", "mu_ratio", "mu_meas_h_ratio")]
        cells += [number_cell(r, r["nadir_deviation_hz"], "+.4f"),
                  number_cell(r, r["rocof_signed_hz_s"], "+.4f"),
                  number_cell(r, r["peak_current_pu"], ".3f"), status_cell(r)]
        body.append(cells)
    return "\n".join(markdown_table(head, body))
