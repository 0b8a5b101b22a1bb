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
           "METER_SETTLE_S", "run_status", "status_note", "WITHHELD_FIELDS",
           "normalise_to_standard", "MU_FIELDS", "STATUS_WORDS", "with_status"]

CONTROL_LABELS = {"standard": "Standard", "regfm_a1": "REGFM_A1", "eta": "η-control"}


#: Time after an event from which the CF meter's reading counts towards
#: ``max_eta_deviation``: ten meter time constants, so that the meter's response to the
#: algebraic voltage jump at the event (about |Δv|/|v| / T_meter, the same for every
#: current-source control, whose current is a state) has decayed below e^-10 of itself.
METER_SETTLE_S = 10 * METER_T

#: The mu fields of a summary (normalised to Standard in ``ratios``).
MU_FIELDS = ("mu_h", "mu", "mu_meas_h", "mu_meas")

#: Figures of a summary withheld (NaN) when its run is not a normal operating trajectory
#: (diverged, linearly unstable at t = 0 or out of the operating bounds at the end): they
#: would describe a trajectory that is not the operating response.
WITHHELD_FIELDS = (*MU_FIELDS, "nadir_deviation_hz", "rocof_signed_hz_s", "peak_current_pu",
                   "max_eta_deviation", "rms_eta_deviation")

#: The word a table shows in place of an abnormal run's numbers, per ``status``.
STATUS_WORDS = {"diverged": "diverged", "linearly unstable": "unstable",
                "out of bounds": "out of bounds"}


def status_note(resp: Any) -> str:
    """A short account of an abnormal run's status ("" for a normal run).

    ``"diverged at 1.02 s"``, ``"unstable: +0.0697±4.812j 1/s"`` (the rightmost
    eigenvalue at the initial equilibrium), ``"out of bounds: |v_5| = 0.41 pu outside
    [0.5, 1.5] pu"`` (the first violation, and how many more).  A response without a
    status (not a :class:`~etadesign.simulate.SimulationResult`) counts as normal.
    """
    status = getattr(resp, "status", "normal")
    if status == "diverged":
        return f"diverged at {resp.t_stop:.3g} s"
    if status == "linearly unstable":
        lam = complex(resp.rightmost_eigenvalue)
        return f"unstable: {lam.real:+.3g}±{abs(lam.imag):.4g}j 1/s"
    if status == "out of bounds":
        v = list(getattr(resp, "bound_violations", ()))
        more = f" (+{len(v) - 1} more)" if len(v) > 1 else ""
        return "out of bounds" + (f": {v[0]}{more}" if v else "")
    return ""


def run_status(resp: Any) -> dict[str, Any]:
    """``{"status", "normal", "status_note"}`` of a run (:func:`status_note`)."""
    status = getattr(resp, "status", "normal")
    return {"status": status, "normal": status == "normal", "status_note": status_note(resp)}


@dataclass
class ControlSummary:
    """Figures of one control's response (mu at ``t_mu``, normalised later).

    Sign convention: ``nadir_deviation_hz`` (lowest frequency minus nominal) and
    ``rocof_signed_hz_s`` are negative for a falling frequency.  ``nadir_hz`` (the same
    number) and ``rocof_hz_s`` (``|rocof_signed_hz_s|``) are kept for earlier readers.

    ``status``, ``normal``, ``status_note``: the run's status (:func:`run_status`); for
    an abnormal run the :data:`WITHHELD_FIELDS` are NaN and ``ratios`` are NaN.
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
    status: str = "normal"
    normal: bool = True
    status_note: str = ""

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

    A run that is not normal (``resp.status``) keeps its status and has the
    :data:`WITHHELD_FIELDS` set to NaN.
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
    return with_status(ControlSummary(
        control=control,
        mu_h=value_at(t, y[f"mu_{h}"], t_mu), mu=value_at(t, y["mu"], t_mu),
        mu_meas_h=value_at(t, y[f"mu_meas_{h}"], t_mu), mu_meas=value_at(t, y["mu_meas"], t_mu),
        nadir_deviation_hz=frequency_nadir(t, y["omega_g"], t_from=t_event),
        rocof_signed_hz_s=signed_rocof(t, y["omega_g"]),
        peak_current_pu=float(np.max(y["i_mag"])),
        max_eta_deviation=float(np.max(eta_meas)) if eta_meas.size else float("nan"),
        rms_eta_deviation=rms,
        t_mu=t_mu, wall_time_s=resp.wall_time,
    ), resp)


def with_status(s: ControlSummary, resp: Any) -> ControlSummary:
    """``s`` with the status of ``resp`` (:func:`run_status`); the :data:`WITHHELD_FIELDS`
    set to NaN for an abnormal run."""
    st = run_status(resp)
    s.status, s.normal, s.status_note = st["status"], st["normal"], st["status_note"]
    if not s.normal:
        for k in WITHHELD_FIELDS:
            setattr(s, k, float("nan"))
    return s


def normalise_to_standard(summaries: Sequence[ControlSummary]) -> None:
    """Set each summary's ``ratios``: its mu fields over those of the Standard control.

    Nothing is set without a Standard summary; NaN when the Standard run or the
    summary's own run is not normal (no ratio against an abnormal run).
    """
    ref = next((s for s in summaries if s.control == "standard"), None)
    if ref is None:
        return
    for s in summaries:
        ok = ref.normal and s.normal
        s.ratios = {k: getattr(s, k) / getattr(ref, k) if ok else float("nan")
                    for k in MU_FIELDS}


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
    when it is among ``controls`` (:func:`normalise_to_standard`).  A flagged run's
    warning is issued as usual; its summary carries the status.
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
    normalise_to_standard(summaries)
    return responses, summaries
