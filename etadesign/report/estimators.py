"""Rendering of the CF-estimator comparison: Markdown tables and a figure (no computing)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from etadesign.report.tables import markdown_table
from etadesign.studies.estimators import (
    ESTIMATOR_KINDS,
    EstimatorComparison,
    EtaLoopFigures,
    KalmanThreshold,
    compare_estimators,
    eta_loop_figures,
    kalman_matched_to_pll,
    kalman_stability_threshold,
)

__all__ = ["estimator_table_markdown", "loop_table_markdown", "estimator_figure",
           "estimator_markdown", "estimator_section", "ESTIMATOR_FIGURE"]

#: File name of the section's figure.
ESTIMATOR_FIGURE = "estimators.png"


def _cell(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return format(v, spec)


def estimator_table_markdown(res: EstimatorComparison) -> str:
    """One row per estimator: bandwidth, bias, lag (measured / analytic), noise std."""
    head = ["estimator", "bandwidth ρ / ω (rad/s)", "bias ρ (1/s)", "bias ω (rad/s)",
            "lag ρ (ms)", "lag ω (ms)", "lag analytic ρ / ω (ms)",
            "noise std ρ (1/s)", "noise std ω (rad/s)", "noise std exact (linear) ρ / ω"]
    rows = []
    for r in res.rows:
        ana = ("–" if r.lag_rho_analytic_s is None else
               f"{1e3 * r.lag_rho_analytic_s:.4g} / {1e3 * r.lag_omega_analytic_s:.4g}")
        rows.append([r.label,
                     f"{_cell(r.bandwidth_rho_rad_s, '.4g')} / "
                     f"{_cell(r.bandwidth_omega_rad_s, '.4g')}",
                     _cell(r.bias_rho, '.2e'), _cell(r.bias_omega, '.2e'),
                     _cell(1e3 * r.lag_rho_s, '.4g'), _cell(1e3 * r.lag_omega_s, '.4g'), ana,
                     _cell(r.noise_std_rho, '.4g'), _cell(r.noise_std_omega, '.4g'),
                     f"{_cell(r.noise_std_rho_linear, '.4g')} / "
                     f"{_cell(r.noise_std_omega_linear, '.4g')}"])
    return "\n".join(markdown_table(head, rows))


def loop_table_markdown(res: EtaLoopFigures) -> str:
    """One row per (plant, estimator): states, rightmost mode, margins (stable loops only)."""
    head = ["plant", "estimator", "states", "equilibrium max|dx/dt|", "rightmost root (1/s)",
            "damping", "dominant states", "GM @ ω_pc (rad/s)", "PM (deg) @ ω_c (rad/s)",
            "delay margin (ms)", "stability margin"]
    rows = []
    for r in res.rows:
        z = r.rightmost_root
        m = r.margins
        stable = bool(m.get("closed_loop_stable"))
        dom = ", ".join(f"{n} {p:.2f}" for n, p in r.rightmost_dominant[:3]) or "–"
        if stable:
            # a stable loop's missing margin is an infinite one (no crossover)
            pm = ("∞ (no gain crossover)" if m.get("phase_margin_deg") is None else
                  f"{_cell(m.get('phase_margin_deg'), '.3g')} @ "
                  f"{_cell(m.get('gain_crossover_frequency'), '.4g')}")
            gm = ("∞ (no phase crossover)" if m.get("gain_margin") is None else
                  f"{_cell(m.get('gain_margin'), '.3g')} @ "
                  f"{_cell(m.get('phase_crossover_frequency'), '.4g')}")
            dm = m.get("delay_margin")
            margins = [gm, pm, "∞" if dm is None else _cell(1e3 * dm, ".3g"),
                       _cell(m.get("stability_margin"), ".3g")]
        else:
            margins = ["unstable"] * 4
        rows.append([r.plant, r.label or r.estimator, str(r.nstates), f"{r.residual:.1e}",
                     f"{z.real:+.4g} {z.imag:+.4g}j", f"{r.rightmost_damping:+.4f}", dom,
                     *margins])
    return "\n".join(markdown_table(head, rows))


def estimator_figure(res: EstimatorComparison) -> Figure:
    """Left: the omega error on a frequency ramp; right: noise std against steady lag.

    A ``matplotlib.figure.Figure`` (no pyplot: the backend is left alone).
    """
    fig = Figure(figsize=(11, 4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    tr = res.traces
    t = np.asarray(tr["t_ramp"])
    true = np.asarray(tr["omega_ramp_true"])
    for r in res.rows:
        ax1.plot(t, np.asarray(tr[f"omega_ramp_{r.kind}"]) - true, lw=1, label=r.label)
    ax1.set_yscale("symlog", linthresh=1e-4)
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("ω̂ − ω (rad/s)")
    ax1.set_title(f"Error on a frequency ramp of {res.a_omega / (2 * math.pi):g} Hz/s")
    ax1.legend(fontsize=7)
    for r in res.rows:
        ax2.plot([1e3 * r.lag_omega_s], [r.noise_std_omega], "o")
        ax2.annotate(r.label, (1e3 * r.lag_omega_s, r.noise_std_omega), fontsize=7,
                     xytext=(4, 4), textcoords="offset points")
    ax2.set_xscale("symlog", linthresh=1e-2)
    ax2.set_yscale("log")
    ax2.set_xlabel("steady lag on the ramp (ms)")
    ax2.set_ylabel("ω̂ noise std (rad/s)")
    ax2.set_title(f"White (d, q) noise σ = {res.sigma:g} pu, T_s = {1e3 * res.T_s:g} ms")
    return fig


def estimator_markdown(res: EstimatorComparison, loops: EtaLoopFigures | None = None, *,
                       figure: str | None = None,
                       thresholds: Sequence[KalmanThreshold] = ()) -> str:
    """The section: settings, the estimator table, the loops' table, the figure's link."""
    lines = ["## CF estimators: bias, lag and noise", "",
             f"Bias: constant CF offset ρ₀ = {res.rho0:g} 1/s, Δω₀ = {res.domega0:g} rad/s, "
             f"error read at {res.t_settle:g} s. Lag: steady error over the ramp rate "
             f"(ρ ramp {res.a_rho:g} 1/s², ω ramp {res.a_omega:.4g} rad/s², run apart). "
             f"Noise: white noise σ = {res.sigma:g} pu on each of v_d, v_q, held over "
             f"T_s = {1e3 * res.T_s:g} ms, on v = 1; std over {res.t_noise:g} s of the "
             f"nonlinear block (RK4, {res.substeps} steps per sample, seed {res.seed}) and "
             "exact for its linearisation.", "", estimator_table_markdown(res)]
    if loops is not None:
        lines += ["", "### The eta loops with each estimator", "",
                  "Loop opened at the eta current; margins only for a stable closed loop.",
                  "", loop_table_markdown(loops)]
    for th in thresholds:
        lo, hi = th.bracket_rad_s
        lines += ["", f"Smallest Kalman ω_n keeping the {th.plant} eta loop stable: "
                  f"{hi:.4g} rad/s (unstable at {lo:.4g} rad/s; {len(th.omega_n)} loops "
                  "linearised)."]
    if figure:
        lines += ["", f"![CF estimators on a frequency ramp and under noise]({figure})"]
    return "\n".join(lines) + "\n"


def estimator_section(out: Path | str, *, plants: Sequence[str] = ("thevenin", "wscc9"),
                      kinds: Sequence[str] = ESTIMATOR_KINDS, loops: bool = True,
                      thresholds: bool = True, noise_density: float = 1e-7,
                      **options: Any) -> tuple[dict[str, Any], list[str], list[str]]:
    """Run the estimator comparison (and the loops) and write its figure to ``out``.

    Parameters
    ----------
    out : Path
        Directory of the figure (:data:`ESTIMATOR_FIGURE`); created if missing.
    plants : sequence of str
        Plants of the loops' table and of the thresholds.
    kinds : sequence of str
        Estimators of the comparison (:data:`etadesign.studies.ESTIMATOR_KINDS`).
    loops, thresholds : bool
        Whether to add the eta loops' table (filter, SRF-PLL, Kalman, PLL-matched Kalman
        with r = ``noise_density``) and the threshold bandwidths.
    **options
        Keywords of :func:`etadesign.studies.compare_estimators` (``sigma``, ``T_s``, ...).

    Returns
    -------
    tuple
        (json data, markdown lines, figure names).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = compare_estimators(kinds, **options)
    loop_res = eta_loop_figures(plants, (
        ("derivative filter (T_m = 1 ms)", "filter", {}), ("SRF-PLL pair", "pll", {}),
        ("Kalman (ω_n = 1000 rad/s)", "kalman", {}),
        ("Kalman, SRF-PLL poles", "kalman", kalman_matched_to_pll(noise_density)))) \
        if loops else None
    ths = [kalman_stability_threshold(p, r=noise_density) for p in plants] if thresholds \
        else []
    fig = estimator_figure(res)
    fig.savefig(out / ESTIMATOR_FIGURE, dpi=110)
    md = estimator_markdown(res, loop_res, figure=ESTIMATOR_FIGURE, thresholds=ths)
    data = {"comparison": res.to_dict(),
            "loops": None if loop_res is None else loop_res.to_dict(),
            "thresholds": [t.to_dict() for t in ths]}
    return data, md.splitlines(), [ESTIMATOR_FIGURE]
