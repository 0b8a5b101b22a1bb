r"""Independent verification of a tuned eta loop: a fresh loop, fresh linearisations, runs.

Nothing of the tuner is reused: the loop is built again with the tuned values as its block
parameters (:class:`etadesign.ibr.IBRConfig`), linearised by
:func:`etadesign.analysis.linear.linearise` and :func:`~etadesign.analysis.linear.
delayed_model` (exact Jacobians of its own compiled model), its modes read by
:func:`etadesign.analysis.modes.mode_table` and :func:`~etadesign.analysis.modes.
electromechanical_modes`, the delayed roots by :func:`etadesign.analysis.delay_gain.
rightmost_root` and :func:`etadesign.analysis.delay.delay_eigenvalues` (the tuner continues
the undelayed roots by Newton's method instead), and the loop is run in the time domain:

* the nonlinear load step (fast engine, 30 s): completed, not diverged, not linearly
  unstable at t = 0, the oscillation of the IBR bus's measured frequency decaying (its
  peak deviation from the final value over the last third of the run below that over the
  middle third), the peak converter current;
* with a delay requirement, the delayed loop in time: for ``remote`` and
  ``estimated_admittance`` the nonlinear loop with a Padé delay of order 6 on the remote
  voltage through the same load step; for every placement the linear retarded system
  :math:`\dot x = A_0 x + A_1 x(t-\tau)` by the method of steps
  (:func:`etadesign.analysis.delay_gain.simulate_dde`, 10 s from a perturbation of every
  state) and its fitted growth rate.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from etadesign.design.model import loop_model, placement_signals, run_bounds, with_law
from etadesign.design.requirements import SIGMA_MIN, RequirementError, Requirements, corner_points
from etadesign.design.spectral import tolerated_delay

__all__ = ["CONFIG_BLOCKS", "verify", "decaying"]

#: Blocks whose parameters a verification sets through IBRConfig (block -> field).
CONFIG_BLOCKS = {"eta": "eta", "limiter": "limiter", "droop": "droop", "vpi": "vpi",
                 "inner": "inner"}

#: Padé order of the delayed time-domain check.
PADE_ORDER = 6


def _config(params: Mapping[str, float], req: Requirements) -> dict[str, Any]:
    cfg: dict[str, dict[str, float]] = {}
    for name, v in params.items():
        block, _, p = name.partition(".")
        if block not in CONFIG_BLOCKS or not p:
            raise RequirementError(f"verify: parameter {name!r} cannot be set on a fresh "
                                   f"loop; accepted blocks: {sorted(CONFIG_BLOCKS)}")
        cfg.setdefault(CONFIG_BLOCKS[block], {})[p] = float(v)
    if req.i_max is not None:
        cfg.setdefault("limiter", {})["i_max"] = req.i_max
    if placement_signals(req.placement)[2] == "estimated":
        cfg["eta_options"] = {"admittance": "estimated"}
    return cfg


def decaying(t: np.ndarray, y: np.ndarray, t_event: float = 1.0) -> bool:
    """Whether the response after ``t_event`` settles: the peak of :math:`|y - y(t_f)|` over
    the last third of the rest of the run is below that over its middle third (or both are
    below 1e-9)."""
    t_end = float(t[-1])
    span = t_end - t_event
    mid = (t >= t_event + span / 3) & (t < t_event + 2 * span / 3)
    last = t >= t_event + 2 * span / 3
    dev = np.abs(y - y[-1])
    a, b = float(np.max(dev[mid])), float(np.max(dev[last]))
    return bool(b < a or max(a, b) < 1e-9)


def _run(cl: Any, t_final: float, t_mu: float) -> dict[str, Any]:
    from etadesign.metrics import value_at
    from etadesign.scenario import load_step_scenario
    from etadesign.simulate import SimulationError, SimulationWarning, simulate

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SimulationWarning)
            r = simulate(cl, load_step_scenario(t_final=t_final), engine="fast",
                         bounds=run_bounds())
    except SimulationError as exc:
        return {"ok": False, "note": str(exc).splitlines()[0]}
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    b = cl.ibr_bus
    t_end = float(r.time[-1])
    if t_end < min(t_mu, t_final) - 1e-9:       # stopped (diverged) before t_mu
        return {"ok": False, "diverged": bool(r.diverged),
                "linearly_unstable": bool(r.linearly_unstable), "decaying": False,
                "note": f"stopped at {t_end:.3g} s: {r.stop_reason}", "t_final_s": t_end,
                "peak_current_pu": float(np.max(np.hypot(y["i_d"], y["i_q"])))}
    dec = decaying(r.time, y[f"omega_meas_{b}"])
    ok = bool(not r.diverged and not r.linearly_unstable and dec
              and np.all(np.isfinite(r.outputs)))
    return {"ok": ok, "diverged": bool(r.diverged),
            "linearly_unstable": bool(r.linearly_unstable), "decaying": dec,
            "mu_local": value_at(r.time, y[f"mu_{b}"], t_mu),
            "mu_total": value_at(r.time, y["mu"], t_mu),
            "peak_current_pu": float(np.max(np.hypot(y["i_d"], y["i_q"]))),
            "t_final_s": float(r.time[-1]), "wall_time_s": float(r.wall_time)}


def verify(case: str, params: Mapping[str, float], requirements: Requirements, *,
           plant_params: Mapping[str, Any] | None = None, t_mu: float = 5.0,
           t_final: float = 30.0, time_domain: bool = True) -> dict[str, Any]:
    """Check tuned values against the requirements from scratch (module docstring).

    Parameters
    ----------
    case : {"thevenin", "wscc9"}
    params : mapping
        Tuned values ``"<block>.<param>"`` of the blocks in :data:`CONFIG_BLOCKS`.
    requirements : Requirements
    plant_params : mapping, optional
        Keywords of the plant factory.
    t_mu, t_final : float
        Time at which mu is read, and the length of the runs (s).
    time_domain : bool
        Run the time-domain checks (default True).

    Returns
    -------
    dict
        ``requirements`` (name -> ``required``, ``achieved``, ``met``, ``unit``),
        ``verified`` (all met, the runs included), ``modes`` (the electromechanical modes),
        ``time_domain`` (the runs' records).
    """
    from etadesign.analysis.delay import delay_eigenvalues
    from etadesign.analysis.delay_gain import growth_rate, rightmost_root, simulate_dde
    from etadesign.analysis.linear import delayed_model, linearise
    from etadesign.analysis.modes import electromechanical_modes, mode_table
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import thevenin_plant, wscc9_plant

    req = requirements
    cfg = _config(params, req)
    plant = {"thevenin": thevenin_plant, "wscc9": wscc9_plant}[case]
    pp = dict(plant_params or {})

    def fresh(extra: Mapping[str, Any] | None = None, **kw: Any) -> Any:
        c = {k: dict(v) for k, v in cfg.items()}
        for k, v in (extra or {}).items():
            c.setdefault("eta", {})[k] = v
        loop = build_closed_loop(plant(**pp), IBRConfig(control="eta", **c, **kw), meters=True)
        return loop if kw.get("delay") else with_law(loop, law)

    signals, dest, law = placement_signals(req.placement)
    dest = None if dest is None else list(dest)
    cl = fresh()
    lin = linearise(cl)
    with warnings.catch_warnings():   # two identical CF filters: a repeated semisimple pair
        warnings.filterwarnings("ignore", message="mode_table: .* repeated", category=UserWarning)
        modes = mode_table(lin)
    structural = 1e-3
    live = [m for m in modes if abs(m.eigenvalue) >= structural]
    rightmost = max(live, key=lambda m: m.real)
    em = electromechanical_modes(live, req.em_band)
    out: dict[str, dict[str, Any]] = {
        "stability": {"required": f"Re s < -{SIGMA_MIN:g}", "achieved": rightmost.real,
                      "unit": "1/s", "met": rightmost.real < -SIGMA_MIN}}
    if req.zeta_min is not None:
        z = min((m.damping_ratio for m in em), default=1.0)
        out["zeta_min"] = {"required": req.zeta_min, "achieved": z, "unit": "-",
                           "met": z >= req.zeta_min - 1e-6}
    tau = req.tau
    td: dict[str, Any] = {}
    if tau > 0:
        dm = delayed_model(cl, list(signals), tau, destinations=dest)
        s = rightmost_root(dm.A0, dm.A1, tau)
        tol = tolerated_delay(dm.A0, dm.A1, tau_max=max(0.2, 2 * tau), sigma_min=SIGMA_MIN)
        # met: stable at tau_req and at every delay below it (the scan of tolerated_delay)
        out["delay_margin"] = {"required": tau, "unit": "s", "achieved": tol,
                               "rightmost_root_at_required": [s.real, s.imag],
                               "met": bool(s.real < -SIGMA_MIN and tol >= tau)}
        if req.zeta_min is not None and req.damping_with_delay:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                roots = delay_eigenvalues(dm.A0, [(dm.A1, tau)], n_roots=24)
            f = np.abs(roots.imag) / (2 * np.pi)
            band = roots[(roots.imag > 0) & (f >= req.em_band[0]) & (f <= req.em_band[1])]
            zd = float(min(-band.real / np.abs(band), default=1.0)) if band.size else 1.0
            out["zeta_min_delayed"] = {"required": req.zeta_min, "achieved": zd, "unit": "-",
                                       "met": zd >= req.zeta_min - 1e-6}
        if time_domain:
            rng = np.random.default_rng(0)
            x0 = 1e-4 * rng.standard_normal(dm.A0.shape[0])
            t, X = simulate_dde(dm.A0, dm.A1, tau, x0, 10.0)
            g = growth_rate(t, X)
            td["dde_growth_rate_per_s"] = g
            td["dde_rightmost_root_real_per_s"] = s.real
    if req.gain_margin is not None:
        k = float(cfg.get("eta", {}).get("K_eta", 1.0)) * req.gain_margin
        clg = fresh({"K_eta": k})
        if tau > 0:
            dmg = delayed_model(clg, list(signals), tau, destinations=dest)
            sg = rightmost_root(dmg.A0, dmg.A1, tau)
        else:
            A = linearise(clg).A
            lam = np.linalg.eigvals(A)
            lam = lam[np.abs(lam) >= structural]
            sg = complex(lam[np.argmax(lam.real)])
        out["gain_margin"] = {"required": req.gain_margin, "unit": "-",
                              "achieved": f"Re s = {sg.real:.4g} 1/s at K_eta = {k:.4g}",
                              "met": sg.real < -SIGMA_MIN}
    if req.corners:
        m = loop_model(case, req.placement, t_mu=t_mu, plant_params=pp,
                       config={k: v for k, v in cfg.items()})
        worst, worst_c = -math.inf, None
        for c in corner_points(req.corners):
            A0, A1 = m.matrices(c)
            r = rightmost_root(A0, A1, tau).real
            if r > worst:
                worst, worst_c = r, c
        out["corners"] = {"required": "stable at every corner", "achieved": worst,
                          "worst_corner": worst_c, "unit": "1/s", "met": worst < -SIGMA_MIN}
    if time_domain:
        run = _run(cl, t_final, t_mu)
        td["load_step"] = run
        if req.i_max is not None:
            out["i_max"] = {"required": req.i_max, "achieved": run.get("peak_current_pu"),
                            "unit": "pu", "met": bool(run["ok"] and run["peak_current_pu"]
                                                      <= req.i_max * (1 + 1e-3))}
        if tau > 0 and req.placement in ("remote", "estimated_admittance"):
            cld = fresh(delay=tau, delay_order=PADE_ORDER)
            td["load_step_pade_delay"] = _run(cld, t_final, t_mu)
    met = all(r["met"] for r in out.values())
    td_ok = (not time_domain) or (td["load_step"]["ok"] and td.get(
        "load_step_pade_delay", {"ok": True})["ok"] and td.get("dde_growth_rate_per_s",
                                                              -1.0) < 1e-3)
    return {"requirements": out, "verified": bool(met and td_ok), "time_domain": td,
            "modes": [m.as_dict() for m in em], "params": dict(params),
            "case": case, "placement": req.placement}
