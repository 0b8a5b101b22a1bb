"""Figures of the linear design study: the loop's characteristic loci and the delay-gain map.

:func:`loop_figures` is the ``on_loop`` hook of :func:`etadesign.studies.design_study`: it
draws the loop opened at the eta current (``loop_eta.png`` at K_eta = 1, one figure per
delayed margins row) and records each figure's name in its row (``loop_figure``).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from etadesign.analysis.margins import characteristic_loci, plot_loci
from etadesign.report.plotting import PAPER_STYLE
from etadesign.studies.design import MARGIN_OMEGA, PAPER_DELAY_POINTS, margin_omega

__all__ = ["plot_loop", "plot_delay_gain", "delayed_loop_figure_name", "loop_figures"]


def delayed_loop_figure_name(k_eta: float, tau: float) -> str:
    """File name of the delayed loop's figure written by :func:`loop_figures`."""
    return f"loop_eta_K{k_eta:g}_tau{tau * 1e3:g}ms.png"


def loop_figures(out: Path | str) -> Callable[[Any, float, list[dict[str, Any]]], None]:
    """The ``on_loop`` hook of :func:`etadesign.studies.margins_table` writing into ``out``.

    For K_eta = 1 the undelayed loop's figure ``loop_eta.png``; for every row with
    tau > 0 the delayed loop's (:func:`delayed_loop_figure_name`, with the closed loop's
    verdict in its title), named in the row as ``loop_figure``.  Figures made only to be
    saved are closed (notebooks do not show them twice).
    """
    import matplotlib.pyplot as plt

    out = Path(out)

    def draw(L: Any, K: float, rows: list[dict[str, Any]]) -> None:
        if K == 1.0:
            fig = plot_loop(L, title=f"Loop opened at the η current reference, K_η = {K:g}")
            fig.savefig(out / "loop_eta.png")
            plt.close(fig)
        for row in rows:
            tau = row["tau_s"]
            if tau <= 0:
                continue
            root = row["rightmost_root"]
            verdict = ("stable" if row["closed_loop_stable"] else
                       f"unstable, rightmost root {root[0]:.3g} {root[1]:+.3g}j 1/s")
            fig = plot_loop(L, omega=margin_omega(tau), delay=tau,
                            title=f"Loop opened at the η current reference, K_η = {K:g}, "
                                  f"exact delay τ = {tau * 1e3:g} ms ({verdict})")
            row["loop_figure"] = delayed_loop_figure_name(K, tau)
            fig.savefig(out / row["loop_figure"])
            plt.close(fig)
    return draw


def _phase_deg(lam: np.ndarray, *, wrap: bool) -> np.ndarray:
    """Phase in degrees: unwrapped, or (with a delay, whose phase winds without bound)
    wrapped to [-180, 180) with the line broken at each wrap."""
    ph = np.degrees(np.angle(lam))
    if not wrap:
        return np.degrees(np.unwrap(np.angle(lam)))
    ph[1:][np.abs(np.diff(ph)) > 180.0] = np.nan
    return ph




def plot_loop(L, *, omega: np.ndarray = MARGIN_OMEGA, title: str = "", delay: float = 0.0):
    r"""Characteristic loci of a 2x2 loop: gain and phase against frequency, Nyquist plane.

    ``delay`` (s): the loci of :math:`L(j\omega) e^{-j\omega\tau}` (the exact delay).
    """
    import matplotlib.pyplot as plt

    loci = characteristic_loci(L, omega, delay=delay)
    with plt.rc_context(PAPER_STYLE):
        fig = plt.figure(figsize=(10, 3.4), constrained_layout=True)
        ax_g, ax_p, ax_n = (fig.add_subplot(1, 3, k) for k in (1, 2, 3))
        for i, lam in enumerate(loci.loci):
            ax_g.semilogx(loci.omega, 20 * np.log10(np.abs(lam)), label=f"λ{i + 1}")
            ax_p.semilogx(loci.omega, _phase_deg(lam, wrap=delay > 0), label=f"λ{i + 1}")
        ax_g.axhline(0.0, color="k", lw=0.6)
        ax_g.set_xlabel("Frequency (rad/s)")
        ax_g.set_ylabel("|λ(jω)| (dB)")
        ax_p.set_xlabel("Frequency (rad/s)")
        ax_p.set_ylabel("arg λ(jω) (deg)")
        ax_g.legend()
        plot_loci(loci, ax=ax_n, title="Nyquist plane (characteristic loci)")
        ax_n.set_xlim(-3, 3)                 # the neighbourhood of -1 decides the margins
        ax_n.set_ylim(-3, 3)
        if title:
            fig.suptitle(title)
    return fig


def plot_delay_gain(maps: dict[str, Any]):
    """K*(tau) per delay placement, with the method's two points."""
    import matplotlib.pyplot as plt

    with plt.rc_context(PAPER_STYLE):
        fig, ax = plt.subplots(figsize=(6.4, 3.6), constrained_layout=True)
        styles = [("o", "-"), ("s", "--"), ("^", ":"), ("x", "-.")]
        searched = False
        for i, (name, d) in enumerate(maps.items()):
            tau = np.array(d["tau_s"]) * 1e3
            k = np.array([np.nan if v is None else v for v in d["k_eta_limit"]], float)
            none = ~np.isfinite(k)
            marker, ls = styles[i % len(styles)]   # coinciding placements stay visible
            line, = ax.semilogy(tau[~none], k[~none], marker=marker, linestyle=ls,
                                mfc="none", label=f"K* ({name})")
            if np.any(none):
                ax.semilogy(tau[none], np.full(none.sum(), d["k_max_searched"]), marker,
                            color=line.get_color(), label=None if searched else
                            f"stable up to the K = {d['k_max_searched']:g} searched")
                searched = True
        for tau, K in PAPER_DELAY_POINTS:
            ax.plot(tau * 1e3, K, "k*", ms=10)
            ax.annotate(f"paper (τ = {tau * 1e3:g} ms, K$_\\eta$ = {K:g})", (tau * 1e3, K),
                        textcoords="offset points", xytext=(6, 4), fontsize=7)
        ax.set_xlabel("Delay of the remote measurement τ (ms)")
        ax.set_ylabel("Largest stable K$_\\eta$ (–)")
        ax.legend(loc="lower left", fontsize=7)
    return fig
