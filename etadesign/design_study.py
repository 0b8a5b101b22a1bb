"""Linear design study of eta-control on the Thevenin plant.

What it computes (every number goes to ``report.json``):

* the operating point;
* the mode table of the eta closed loop (frequency, damping, dominant states
  by participation), the electromechanical mode singled out;
* stability margins of the loop opened at the eta current reference
  (characteristic loci of the 2x2 return ratio), for a grid of (K_eta, tau)
  with tau an exact delay :math:`e^{-s\\tau}` on that path.  Scaling the eta
  current is scaling K_eta, so the gain margin reads directly as K*/K_eta.
  (Opened at the remote-voltage measurement instead, the loop has a gain
  margin of almost exactly 1: a gain or angle error in the measured v_k
  breaks the cancellation :math:`Y v_h \\eta^{ref} - j\\omega_o i_{hk} =
  j\\omega_o Y v_k` at steady state, a sensitivity of the law itself);
* the delay-gain map: the largest stable K_eta for each delay, by bisection
  on the rightmost exact root, for two placements of the delay:

  - ``remote``: only the remote voltage (and the CF estimated from it) is
    delayed, as the method's study describes.  The eta law then mixes the
    delayed v_k with the undelayed v_h and i_hk, and its cancellation
    :math:`Y v_h \\eta^{ref} - j\\omega_o i_{hk} = jω_o Y v_k` fails by
    :math:`j\\omega_o Y (v_k - v_k(t-\\tau)) \\approx j\\omega_o\\tau Y \\dot v_k`:
    a term omega_o tau times the intended one (19 at 50 ms);
  - ``aligned``: every input of the eta law is delayed by the same tau (the
    local measurements time-aligned with the remote one), which keeps the
    cancellation and leaves a plain delay in the loop.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from etadesign.analysis.delay_gain import delay_gain_map, gain_family
from etadesign.analysis.linear import linearise, open_loop_at
from etadesign.analysis.margins import json_safe, mimo_margins
from etadesign.analysis.modes import electromechanical_modes, mode_table
from etadesign.ibr import ClosedLoop, IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

__all__ = ["DELAY_PLACEMENTS", "ETA_CURRENT", "MARGIN_OMEGA", "PAPER_DELAY_POINTS", "design_study",
           "eta_loop_factory", "plot_delay_gain", "plot_loop"]

#: Where the delay acts: the opened signals and, for each, the inputs they feed.
DELAY_PLACEMENTS: dict[str, tuple[list[str], list[str] | None]] = {
    "remote": (["plant.v_k_d", "plant.v_k_q"], None),
    "aligned": (["plant.v_k_d", "plant.v_k_q", "plant.v_h_d", "plant.v_h_q",
                 "plant.i_hk_d", "plant.i_hk_q"],
                ["est_k.v_d", "est_k.v_q", "eta.v_k_d", "eta.v_k_q", "eta.v_h_d", "eta.v_h_q",
                 "eta.i_hk_d", "eta.i_hk_q"]),
}

#: The eta current reference, where the loop is opened for the margins.
ETA_CURRENT = ["eta.i_eta_d", "eta.i_eta_q"]

#: Frequency grid of the margins (rad/s).
MARGIN_OMEGA = np.logspace(-1, 4, 3000)

#: The method's (tau, K_eta) points: no delay with K = 1, 50 ms with K = 0.2.
PAPER_DELAY_POINTS = ((0.0, 1.0), (0.05, 0.2))


def eta_loop_factory(plant_params: dict[str, Any] | None = None,
                     config: dict[str, Any] | None = None, *,
                     plant_factory: Callable[..., Any] = thevenin_plant
                     ) -> Callable[[float], ClosedLoop]:
    """K_eta -> eta closed loop on a plant (no meters, no Padé delay).

    ``plant_factory`` is :func:`etadesign.plants.thevenin_plant` (default) or
    :func:`etadesign.plants.wscc9_plant`; both expose the IBR bus h and its
    adjacent bus k under the same signal names.
    """
    def make(K: float) -> ClosedLoop:
        cfg = dict(config or {})
        eta = {**cfg.pop("eta", {}), "K_eta": K}
        return build_closed_loop(plant_factory(**(plant_params or {})),
                                 IBRConfig(control="eta", eta=eta, **cfg), meters=False)
    return make


def design_study(*, taus: Sequence[float] = (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1),
                 gains: Sequence[float] = (0.2, 1.0), margin_delays: Sequence[float] = (0.0, 0.05),
                 k_max: float = 5.0, placements: Sequence[str] = ("remote", "aligned"),
                 plant_params: dict[str, Any] | None = None,
                 plant_factory: Callable[..., Any] = thevenin_plant,
                 figures_to: Any = None, progress: bool = False) -> dict[str, Any]:
    """Run the linear study; returns a JSON-ready dict (see the module docstring).

    With ``figures_to`` (a folder), the loop figure of K_eta = 1
    (``loop_eta.png``: characteristic-loci gain and phase against frequency,
    and the loci in the Nyquist plane) is written there.
    """
    make = eta_loop_factory(plant_params, plant_factory=plant_factory)
    cl = make(1.0)
    op = cl.plant.operating_point
    lin = linearise(cl.sys, cl.x0, cl.u0)
    modes = _modes_without_structural_zeros(lin)
    # electromechanical: in the 0.1-3 Hz band and carried by rotor angles and speeds
    em = [m for m in electromechanical_modes(modes)
          if any(("omega" in n or "delta" in n) for n, _ in m.dominant[:2])]
    opd = {"v_h_pu": [op.v_h.real, op.v_h.imag], "v_k_pu": [op.v_k.real, op.v_k.imag],
           "i_pu": [op.i.real, op.i.imag], "P_pu": op.P, "Q_pu": op.Q,
           "equilibrium_residual": cl.residual}
    if hasattr(op, "E"):
        opd.update({"E_grid_pu": abs(op.E), "delta_grid_deg": float(np.degrees(op.delta))})
    out: dict[str, Any] = {
        "operating_point": opd,
        "modes": [_mode_row(m) for m in modes],
        "electromechanical_modes": [_mode_row(m) for m in em],
    }
    margins = []
    for K in gains:
        ol = open_loop_at(make(K), ETA_CURRENT)
        L = ol.loop_transfer()
        if figures_to is not None and K == 1.0:
            fig = plot_loop(L, title=f"Loop opened at the η current reference, K_η = {K:g}")
            fig.savefig(f"{figures_to}/loop_eta.png")
            out["loop_figure"] = "loop_eta.png"
        for tau in margin_delays:
            # below 0.1 rad/s the loop is dominated by the structural zero modes
            # (det(I + L(0)) = 0), where crossings carry no design information
            m = mimo_margins(L, delay=tau, omega=MARGIN_OMEGA)
            margins.append({"k_eta": K, "tau_s": tau, "placement": "eta_current",
                            **json_safe(_margin_summary(m))})
    out["margins"] = margins
    maps = {}
    for name in placements:
        signals, dests = DELAY_PLACEMENTS[name]
        fam = gain_family(make, signals, destinations=dests)
        dg = delay_gain_map(fam, taus, k_max=k_max, points=PAPER_DELAY_POINTS,
                            progress=f"delay-gain map ({name} placement)" if progress else False,
                            rtol=1e-2)
        maps[name] = {**dg.as_dict(), "affinity_error": fam.affinity_error}
    out["delay_gain_map"] = maps
    return out


def _modes_without_structural_zeros(lin, zero_tol: float = 1e-3) -> list:
    """Mode table of ``lin`` without the structural zero modes (see :mod:`delay_gain`).

    The zero modes are repeated (defective) eigenvalues at the origin, which the
    mode table reports with a warning; that warning is expected here and kept
    back, any other is passed on.
    """
    import re
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        modes = mode_table(lin.A, list(lin.state_labels), n_dominant=3)
    for w in caught:
        near = re.search(r"near ([-+0-9.e]+)", str(w.message))
        if not (near and abs(float(near.group(1))) < zero_tol):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return [m for m in modes if abs(m.eigenvalue) > zero_tol]


def _mode_row(m) -> dict[str, Any]:
    """A mode without its full participation vector (kept: the dominant states)."""
    d = m.as_dict()
    d.pop("participation", None)
    return d


def _margin_summary(m) -> dict[str, Any]:
    return {"gain_margin": m.gain_margin, "gain_margin_db": m.gain_margin_db,
            "phase_margin_deg": m.phase_margin_deg, "delay_margin_s": m.delay_margin,
            "gain_crossover_rad_s": m.gain_crossover_frequency,
            "phase_crossover_rad_s": m.phase_crossover_frequency,
            "stability_margin": m.stability_margin, "method": m.method}


def plot_loop(L, *, omega: np.ndarray = MARGIN_OMEGA, title: str = ""):
    """Characteristic loci of a 2x2 loop: gain and phase against frequency, Nyquist plane."""
    import matplotlib.pyplot as plt

    from etadesign.analysis.margins import characteristic_loci, plot_loci
    from etadesign.plotting import PAPER_STYLE

    loci = characteristic_loci(L, omega)
    with plt.rc_context(PAPER_STYLE):
        fig = plt.figure(figsize=(10, 3.4), constrained_layout=True)
        ax_g, ax_p, ax_n = (fig.add_subplot(1, 3, k) for k in (1, 2, 3))
        for i, lam in enumerate(loci.loci):
            ax_g.semilogx(loci.omega, 20 * np.log10(np.abs(lam)), label=f"λ{i + 1}")
            ax_p.semilogx(loci.omega, np.degrees(np.unwrap(np.angle(lam))), label=f"λ{i + 1}")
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

    from etadesign.plotting import PAPER_STYLE

    with plt.rc_context(PAPER_STYLE):
        fig, ax = plt.subplots(figsize=(5.0, 3.4), constrained_layout=True)
        for name, d in maps.items():
            tau = np.array(d["tau_s"]) * 1e3
            k = np.array([np.nan if v is None else v for v in d["k_eta_limit"]], float)
            none = ~np.isfinite(k)
            line, = ax.semilogy(tau[~none], k[~none], "o-",
                                label=f"stability limit, delay on {name} inputs")
            if np.any(none):
                ax.semilogy(tau[none], np.full(none.sum(), d["k_max_searched"]), "^",
                            color=line.get_color(), label=f"stable up to K = "
                            f"{d['k_max_searched']:g} ({name})")
        for tau, K in PAPER_DELAY_POINTS:
            ax.plot(tau * 1e3, K, "k*", ms=10)
            ax.annotate(f"paper (τ = {tau * 1e3:g} ms, K$_\\eta$ = {K:g})", (tau * 1e3, K),
                        textcoords="offset points", xytext=(6, 4), fontsize=7)
        ax.set_xlabel("Delay of the remote measurement τ (ms)")
        ax.set_ylabel("Largest stable K$_\\eta$ (–)")
        ax.legend(loc="lower left")
    return fig
