r"""The 9-bus current-limit study of the method: figures, table and report section.

The eta-control IBR at bus 2 goes through the load step (+16 % of the total
load P at bus 5, 1 s) with its circle limiter at :math:`i_{max}` = 1.9 ... 2.4 pu
and back-calculation gain :math:`K_{wu}` = 100 1/s
(:func:`etadesign.studies.current_limit_study`).  The limiter

.. math::

    \sigma = \min\left(1, \frac{i_{max}}{|\bar\imath^{ref}|}\right), \qquad
    \bar\imath_{lim} = \sigma\,\bar\imath^{ref}, \qquad
    \bar\imath_{wu} = -K_{wu}(1-\sigma)\,\bar\imath_\eta

bounds the current reference and feeds the excess back into the eta
integrator, so that it does not wind up.  With equal time constants of the
inner current loop, :math:`T\dot{\bar\imath} = \bar\imath_{lim} - \bar\imath`,
the current is a convex average of past limited references and
:math:`|\bar\imath| \le i_{max}` holds exactly: the largest excess over
:math:`i_{max}` is a measure of the integration error only.

The reserve a limit corresponds to (:func:`etadesign.studies.reserve_of_limit`)
is read in two ways: the method's :math:`1 - P_0/i_{max}` (about 14 % at
1.9 pu and 32 % at 2.4 pu) and :math:`1 - P_0/(|v_0|\,i_{max})`, the apparent
power capability at the operating voltage.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from etadesign import studies
from etadesign.report.panels import bus2_voltage, plot_panels, signal
from etadesign.report.tables import markdown_table, number_cell, status_cell
from etadesign.studies.wscc9 import ibr_currents

__all__ = ["limits_section", "limits_table", "plot_limits"]

#: The method's reading of the reserves (%, at 1.9 and 2.4 pu).
PAPER_RESERVES = {1.9: 14.0, 2.4: 32.0}


def _label(i_max: float) -> str:
    return f"i_max = {i_max:g} pu"


def plot_limits(responses: dict[float, Any], out: Path, *, prefix: str = "wscc9_limits"
                ) -> list[str]:
    """The study's two figures, one line per limit, in the method's two-panel layout.

    ``<prefix>_v_f.png``: voltage magnitude at bus 2 (pu) and frequency at bus
    2 (Hz, 10 ms CF meter); ``<prefix>_i.png``: IBR active and reactive
    currents :math:`i_d = P/|v|`, :math:`i_q = -Q/|v|` (pu).

    Parameters
    ----------
    responses : dict of float to TimeResponseData
        ``i_max -> response`` (the ``responses`` of
        :func:`etadesign.studies.current_limit_study`).
    out : Path
        Folder the PNG files are written to.
    prefix : str
        File name prefix.

    Returns
    -------
    list of str
        The file names.
    """
    import matplotlib.pyplot as plt

    by_label = {_label(k): r for k, r in sorted(responses.items())}
    f = 1 / (2 * np.pi)
    names = [f"{prefix}_v_f.png", f"{prefix}_i.png"]
    plot_panels(by_label, (bus2_voltage, "$|v_2|$ (pu)"),
                (signal("omega_meas_2", f), "$f_2$ (Hz, 10 ms meter)"),
                "WSCC 9-bus — η-control with current limits, load step"
                ).savefig(out / names[0])
    plot_panels(by_label, (lambda r: ibr_currents(r)[0], "IBR $i_d$ (pu)"),
                (lambda r: ibr_currents(r)[1], "IBR $i_q$ (pu)"),
                "WSCC 9-bus — η-control with current limits: IBR currents"
                ).savefig(out / names[1])
    plt.close("all")
    return names


def limits_table(rows: list[dict[str, Any]], t_mu: float = 5.0) -> list[str]:
    """Markdown table of :func:`etadesign.studies.current_limit_study` rows, one per limit.

    ``t_mu``: the time mu was read at (s), for the headers.  A run that is not normal
    shows its status in place of its numbers (run status column).
    """
    t = f"{t_mu:g}"
    head = ["i_max (pu)", "reserve 1 − P0/i_max", "reserve 1 − P0/(v0 i_max)", f"μ@{t}s meas.",
            f"μ@{t}s exact", f"μ_2@{t}s meas.", "max |i| (pu)", "max |i| − i_max (pu)",
            "max |i_η| (pu)", "limit active (s)", "run status"]
    body = [[f"{r['i_max_pu']:g}", f"{100 * r['reserve_paper']:.1f} %",
             f"{100 * r['reserve_at_v0']:.1f} %", number_cell(r, r["mu_meas"], ".4g"),
             number_cell(r, r["mu"], ".4g"), number_cell(r, r["mu_meas_2"], ".4g"),
             number_cell(r, r["max_current_pu"], ".4f"),
             number_cell(r, r["max_current_pu"] - r["i_max_pu"], "+.2e"),
             number_cell(r, r["max_i_eta_pu"], ".4f"),
             number_cell(r, r["time_limited_s"], ".3f"), status_cell(r)] for r in rows]
    return markdown_table(head, body)


def limits_section(out: Path, *, t_final: float = 30.0, engine: str = "fast",
                   progress: bool = True,
                   i_max_values: tuple[float, ...] = (1.9, 2.0, 2.1, 2.2, 2.3, 2.4),
                   K_wu: float = 100.0) -> tuple[dict[str, Any], list[str], list[str]]:
    """Run the current-limit study and write its report section.

    Parameters
    ----------
    out : Path
        Folder of the figures.
    t_final : float
        Horizon of each run (s, > 1; the load step is at 1 s).
    engine : {"python-control", "fast"}
        Simulation engine (:func:`etadesign.simulate.simulate`).
    progress : bool
        Progress bar.
    i_max_values : tuple of float
        Current limits (pu, > 0).
    K_wu : float
        Back-calculation gain (1/s, >= 0).

    Returns
    -------
    json_data : dict
        ``{"K_wu", "t_final_s", "engine", "rows", "max_excess_pu", "bound"}``,
        ``rows`` as :func:`etadesign.studies.current_limit_study`; the report
        stores it under ``data["wscc9"]["current_limits"]``.
    md_lines : list of str
        Markdown of the section.
    fig_names : list of str
        Figures written into ``out``.

    Raises
    ------
    ValueError
        For a horizon not after the load step, a non-positive limit or a
        negative gain.
    """
    if not (isinstance(t_final, (int, float)) and np.isfinite(t_final) and t_final > 1.0):
        raise ValueError(f"limits_section: parameter 't_final' = {t_final!r} is outside the "
                         "accepted range (1, inf) s (the load step is at 1 s)")
    if not i_max_values or any(not (np.isfinite(i) and i > 0) for i in i_max_values):
        raise ValueError(f"limits_section: parameter 'i_max_values' = {i_max_values!r}; "
                         "accepted: limits in (0, inf) pu")
    if not (np.isfinite(K_wu) and K_wu >= 0):
        raise ValueError(f"limits_section: parameter 'K_wu' = {K_wu!r} is outside the "
                         "accepted range [0, inf) 1/s")
    out = Path(out)
    study = studies.current_limit_study(tuple(i_max_values), K_wu=K_wu, t_final=t_final,
                                        progress=progress, engine=engine)
    rows = study["rows"]
    figs = plot_limits(study["responses"], out)
    ok = [r for r in rows if r.get("normal", True)]     # the bound is read on normal runs
    bad = [r for r in rows if not r.get("normal", True)]
    excess = max((r["max_current_pu"] - r["i_max_pu"] for r in ok), default=float("nan"))
    never = [r["i_max_pu"] for r in ok if r["time_limited_s"] == 0.0]
    data = {"K_wu": K_wu, "t_final_s": float(t_final), "engine": engine, "rows": rows,
            "max_excess_pu": float(excess),
            "bound": "|i| <= i_max: the inner loop (T_d = T_q) averages the limited reference"}
    paper = "; ".join(f"{k:g} pu: {v:g} %" for k, v in PAPER_RESERVES.items())
    md = ["### Current limits (η-control, load step)", "",
          f"Circle limiter with back-calculation K_wu = {K_wu:g} 1/s into the η integrator; "
          f"{t_final:g} s runs ({engine} engine). Reserve: the method's reading 1 − P0/i_max "
          f"(it reports {paper}) and the apparent-power reading at the operating voltage "
          "1 − P0/(v0 i_max), P0 = 1.63 pu, v0 = 1.025 pu.", "",
          *limits_table(rows, min(5.0, float(t_final))), ""]
    if ok:
        worst = max(ok, key=lambda r: r["max_current_pu"] - r["i_max_pu"])
        md += [f"Bound: with equal inner-loop time constants the current is an average of "
               f"limited references, so |i| ≤ i_max exactly; the largest excess over "
               f"{'all' if not bad else 'the normal'} runs is {excess:+.2e} pu (i_max = "
               f"{worst['i_max_pu']:g} pu), the integration error. No wind-up: |i_η| stays at "
               f"most {max(r['max_i_eta_pu'] for r in ok):.3f} pu."
               + (f" The limit is never reached for i_max = "
                  f"{', '.join(f'{v:g}' for v in never)} pu." if never else "")
               + ("" if not bad else " Not normal, so not read: " + "; ".join(
                   f"i_max = {r['i_max_pu']:g} pu ({r['status_note']})" for r in bad) + "."),
               ""]
    else:
        md += ["No run of the study is normal: " + "; ".join(
            f"i_max = {r['i_max_pu']:g} pu ({r['status_note']})" for r in bad)
            + "; the bound is not read.", ""]
    md += [f"![{name}]({name})" for name in figs] + [""]
    return data, md, figs
