"""Time-domain comparison of the three IBR controls on a plant and a scenario."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from etadesign.ibr import METER_T, IBRConfig, build_closed_loop
from etadesign.metrics import frequency_nadir, signed_rocof, value_at
from etadesign.plants import thevenin_plant
from etadesign.scenario import Scenario, load_step_scenario
from etadesign.simulate import simulate

__all__ = ["ControlSummary", "compare_controls", "summarise", "CONTROL_LABELS",
           "METER_SETTLE_S"]

CONTROL_LABELS = {"standard": "Standard", "regfm_a1": "REGFM_A1", "eta": "η-control"}


#: Time after an event from which the CF meter's reading counts towards
#: ``max_eta_deviation``: ten meter time constants, so that the meter's response to the
#: algebraic voltage jump at the event (about |Δv|/|v| / T_meter, the same for every
#: current-source control, whose current is a state) has decayed below e^-10 of itself.
METER_SETTLE_S = 10 * METER_T


@dataclass
class ControlSummary:
    """Figures of one control's response (mu at ``t_mu``, normalised later).

    Sign convention: ``nadir_deviation_hz`` (lowest frequency minus nominal) and
    ``rocof_signed_hz_s`` are negative for a falling frequency.  ``nadir_hz`` (the same
    number) and ``rocof_hz_s`` (``|rocof_signed_hz_s|``) are kept for earlier readers.
    """

    control: str
    mu_h: float
    mu: float
    mu_meas_h: float
    mu_meas: float
    nadir_deviation_hz: float
    rocof_signed_hz_s: float
    peak_current_pu: float
    max_eta_deviation: float
    rms_eta_deviation: float
    t_mu: float
    wall_time_s: float
    ratios: dict[str, float] = field(default_factory=dict)

    @property
    def nadir_hz(self) -> float:
        """The nadir deviation (Hz, <= 0); earlier name of ``nadir_deviation_hz``."""
        return self.nadir_deviation_hz

    @property
    def rocof_hz_s(self) -> float:
        """``|rocof_signed_hz_s|`` (Hz/s)."""
        return abs(self.rocof_signed_hz_s)

    def as_dict(self) -> dict[str, Any]:
        return {**self.__dict__, "nadir_hz": self.nadir_hz, "rocof_hz_s": self.rocof_hz_s}


def summarise(control: str, resp: ct.TimeResponseData, t_mu: float = 5.0,
              t_event: float = 0.0) -> ControlSummary:
    r"""Figures of a response: mu (both variants) at ``t_mu``, grid nadir and RoCoF, peak |i|.

    The nadir deviation and the signed RoCoF are those of the grid source speed
    (the frequency of the rest of the system); the RoCoF over a 100 ms window.
    The CF deviation of bus h after the event,
    :math:`|\eta_h - \jmath\omega_o|` (rad/s scale), is reported as the
    largest value a 10 ms meter sees from :data:`METER_SETTLE_S` after the
    event on (``max_eta_deviation``) and as the RMS of the exact CF over the
    rest of the run.  The meter's reading in the first instants is its
    response to the algebraic jump of the voltage at the event, about
    :math:`|\Delta v|/(|v| T_{meter})`, which the control cannot change (the
    converter current is a state): counted from the event, the peak was the
    same for every current-source control to 12 digits.
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    h = getattr(resp, "ibr_bus", "h")
    t = resp.time
    omega_o = resp.omega_o
    sel = t >= t_event
    late = t >= t_event + METER_SETTLE_S
    eta_meas = np.hypot(y[f"rho_meas_{h}"][late], y[f"omega_meas_{h}"][late] - omega_o)
    eta_exact = np.hypot(y[f"rho_{h}"][sel], y[f"omega_{h}"][sel] - omega_o)
    span = max(t[-1] - t_event, 1e-12)
    rms = float(np.sqrt(np.trapezoid(eta_exact**2, t[sel]) / span))
    return ControlSummary(
        control=control,
        mu_h=value_at(t, y[f"mu_{h}"], t_mu), mu=value_at(t, y["mu"], t_mu),
        mu_meas_h=value_at(t, y[f"mu_meas_{h}"], t_mu), mu_meas=value_at(t, y["mu_meas"], t_mu),
        nadir_deviation_hz=frequency_nadir(t, y["omega_g"], t_from=t_event),
        rocof_signed_hz_s=signed_rocof(t, y["omega_g"]),
        peak_current_pu=float(np.max(y["i_mag"])),
        max_eta_deviation=float(np.max(eta_meas)) if eta_meas.size else float("nan"),
        rms_eta_deviation=rms,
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
        iterator = tqdm(controls, desc=f"{scenario.name}: controls", unit="run", leave=False)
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
