"""Time-domain comparison of the three IBR controls on a plant and a scenario."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.metrics import frequency_nadir, rocof, value_at
from etadesign.plants import thevenin_plant
from etadesign.scenario import Scenario, load_step_scenario
from etadesign.simulate import simulate

__all__ = ["ControlSummary", "compare_controls", "summarise", "CONTROL_LABELS"]

CONTROL_LABELS = {"standard": "Standard", "regfm_a1": "REGFM_A1", "eta": "η-control"}


@dataclass
class ControlSummary:
    """Figures of one control's response (mu at ``t_mu``, normalised later)."""

    control: str
    mu_h: float
    mu: float
    mu_meas_h: float
    mu_meas: float
    nadir_hz: float
    rocof_hz_s: float
    peak_current_pu: float
    max_eta_deviation: float
    rms_eta_deviation: float
    t_mu: float
    wall_time_s: float
    ratios: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def summarise(control: str, resp: ct.TimeResponseData, t_mu: float = 5.0,
              t_event: float = 0.0) -> ControlSummary:
    r"""Figures of a response: mu (both variants) at ``t_mu``, grid nadir and RoCoF, peak |i|.

    The nadir and RoCoF are those of the grid source speed (the frequency of
    the rest of the system); the RoCoF over a 100 ms window.  The CF deviation
    of bus h after the event, :math:`|\eta_h - \eta^{ref}|` (rad/s scale), is
    reported as the largest value a 10 ms meter sees and as the RMS of the
    exact CF over the rest of the run.  The meter's peak is set by the
    algebraic jump of the voltage at the event, which the control cannot
    change (the converter current is a state); the RMS measures the tracking.
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    h = getattr(resp, "ibr_bus", "h")
    t = resp.time
    omega_o = resp.omega_o
    sel = t >= t_event
    eta_meas = np.hypot(y[f"rho_meas_{h}"][sel], y[f"omega_meas_{h}"][sel] - omega_o)
    eta_exact = np.hypot(y[f"rho_{h}"][sel], y[f"omega_{h}"][sel] - omega_o)
    span = max(t[-1] - t_event, 1e-12)
    rms = float(np.sqrt(np.trapezoid(eta_exact**2, t[sel]) / span))
    return ControlSummary(
        control=control,
        mu_h=value_at(t, y[f"mu_{h}"], t_mu), mu=value_at(t, y["mu"], t_mu),
        mu_meas_h=value_at(t, y[f"mu_meas_{h}"], t_mu), mu_meas=value_at(t, y["mu_meas"], t_mu),
        nadir_hz=frequency_nadir(t, y["omega_g"], t_from=t_event),
        rocof_hz_s=rocof(t, y["omega_g"]),
        peak_current_pu=float(np.max(y["i_mag"])),
        max_eta_deviation=float(np.max(eta_meas)), rms_eta_deviation=rms,
        t_mu=t_mu, wall_time_s=resp.wall_time,
    )


def compare_controls(controls: Sequence[str] = ("standard", "regfm_a1", "eta"), *,
                     scenario: Scenario | None = None,
                     plant_factory: Callable[..., Any] = thevenin_plant,
                     plant_params: Mapping[str, Any] | None = None,
                     configs: Mapping[str, Mapping[str, Any]] | None = None,
                     t_mu: float = 5.0, progress: bool = False, engine: str = "fast",
                     ) -> tuple[dict[str, ct.TimeResponseData], list[ControlSummary]]:
    """Simulate each control through ``scenario`` and summarise.

    ``engine`` selects the integration path of :func:`etadesign.simulate.simulate`
    (default the compiled one; ``"python-control"`` is the reference).

    mu ratios (``summary.ratios``) are normalised to the Standard control
    when it is among ``controls``.
    """
    scenario = scenario or load_step_scenario()
    t_event = scenario.events[0].t if scenario.events else 0.0
    responses, summaries = {}, []
    iterator: Any = controls
    if progress:
        from tqdm.auto import tqdm
        iterator = tqdm(controls, desc="simulating controls", unit="run")
    for c in iterator:
        plant = plant_factory(source="voltage" if c == "regfm_a1" else "current",
                              **(plant_params or {}))
        cl = build_closed_loop(plant, IBRConfig(control=c, **(configs or {}).get(c, {})))
        resp = simulate(cl, scenario, engine=engine)
        responses[c] = resp
        summaries.append(summarise(c, resp, t_mu=min(t_mu, scenario.t_final), t_event=t_event))
    ref = next((s for s in summaries if s.control == "standard"), None)
    if ref is not None:
        for s in summaries:
            s.ratios = {k: getattr(s, k) / getattr(ref, k)
                        for k in ("mu_h", "mu", "mu_meas_h", "mu_meas")}
    return responses, summaries
