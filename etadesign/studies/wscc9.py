"""The method's WSCC 9-bus studies on the full-network plant, beside the published numbers.

Load step (+16 % of the total load P at bus 5, t = 1 s) and three-phase fault
(bus 7 through 0.03 + j0.3 pu, 200 ms) for the Standard, REGFM_A1 and eta
controls at bus 2 and the all-machine original system as a fourth reference.
mu is read at 5 s in both variants; the measured one is the one compared with
the published tables, where mu is normalised to the Standard control.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import control as ct
import numpy as np

from blocks.governors import AGC_T_I
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.metrics import frequency_nadir, signed_rocof, value_at
from etadesign.plants import wscc9_plant
from etadesign.plants.wscc9 import wscc9_governor_data
from etadesign.scenario import Fault, LoadStep, Scenario
from etadesign.simulate import SimulationWarning, simulate
from etadesign.studies.comparison import (
    CONTROL_LABELS,
    ControlSummary,
    normalise_to_standard,
    run_status,
    summarise,
    with_status,
)
from etadesign.studies.result import StudyRecord, scenario_dict

__all__ = ["PAPER_TABLES", "STUDY_CONTROLS", "wscc9_study", "study_closed_loop",
           "paper_comparison", "StudyResult", "LimitStudyResult", "eta_estimator_sensitivity",
           "ibr_currents", "fault_current_response", "regfm_sensitivity", "reserve_of_limit",
           "current_limit_study", "REGFM_I_MAX", "governor_droop_sum", "estimator_note",
           "pair_status"]

#: Published mu@5s, normalised to Standard: (study, quantity) -> control -> value.
PAPER_TABLES: dict[tuple[str, str], dict[str, float]] = {
    ("load_step", "mu_2@5s"): {"standard": 1.0, "regfm_a1": 0.806, "eta": 0.020},
    ("load_step", "mu@5s"): {"standard": 1.0, "regfm_a1": 0.806, "eta": 0.022},
    ("fault", "mu_2@5s"): {"standard": 1.0, "regfm_a1": 0.416, "eta": 0.19},
    ("fault", "mu@5s"): {"standard": 1.0, "regfm_a1": 0.441, "eta": 0.178},
}

#: Controls of the studies; "original" is the all-machine system (G2 a machine).
STUDY_CONTROLS = ("original", "standard", "regfm_a1", "eta")

#: Current limit of REGFM_A1 in the base studies (pu).  The plant's default, 2.4 pu
#: (:func:`etadesign.plants.network_plant` ``I_max``, the Thevenin plant's too), is active in
#: the fault (|i| = 2.400 pu for the whole 200 ms; unlimited it peaks at 2.56 pu) and pulls
#: REGFM_A1's fault ratios down to 0.24 / 0.37 (measured mu_2 / mu at 5 s); the published
#: runs state no REGFM_A1 limit and their 0.416 / 0.441 are those of the unlimited
#: converter (0.27 / 0.44 here).  The base studies therefore give REGFM_A1 the same 3 pu as
#: the current-source controls' limiter default, inactive in every base study; a study of
#: the limit sets ``plant_options={"I_max": ...}``.
REGFM_I_MAX = 3.0


def governor_droop_sum() -> float:
    """Sum of 1/R of the 9-bus study's governors (pu on 100 MVA; G1 and G3, 5 % droop each).

    The Standard control's mu, the denominator of every ratio, is that of the frequency
    the governors and the AGC restore.
    """
    return float(sum(1.0 / g["R"] for g in wscc9_governor_data(("G1", "G3")).values()))


def _likely_causes() -> dict[tuple[str, str], str]:
    """Why the toolkit may differ from the published ratios, per (study, control)."""
    gov = (f"the Standard control's mu, the denominator of every ratio, is that of the "
           f"frequency excursion the governors and the AGC shape, and their data are "
           f"unstated in the published runs: here TGOV1 at 5 % droop on each machine's rating "
           f"(sum 1/R = {governor_droop_sum():.1f} pu on 100 MVA) and an integral AGC "
           f"(T_i = {AGC_T_I:g} s) on the CoI frequency")
    return {
        ("load_step", "regfm_a1"):
            "REGFM_A1 taken with the paper's literal T_omega = 20 s, m_p = 0.001 "
            "(M = 20 000 s, D = 1000 pu): almost an infinite bus at bus 2, so its mu is far "
            "below the published ratio; the m_p sensitivity run moves it towards it "
            "(filters unstated).",
        ("fault", "regfm_a1"):
            f"REGFM_A1 runs with a {REGFM_I_MAX:g} pu current limit here (inactive); with the "
            "plant's 2.4 pu limit it saturates during the fault and its ratio drops (m_p does "
            "not set the fault ratio).",
        ("load_step", "eta"):
            gov + "; loads constant impedance and the controls' CF estimator an ideal 1 ms "
            "filter.",
        ("fault", "eta"):
            gov + "; loads constant impedance and the controls' CF estimator an ideal 1 ms "
            "filter.",
    }


#: Notes of :func:`paper_comparison` rows outside 0.5-2, per (study, control).
LIKELY_CAUSES: dict[tuple[str, str], str] = _likely_causes()

JUMP_CAUSE = ("exact variant: the algebraic voltage jumps at fault inception and clearing "
              "(the same for every current-source control, whose current is a state) dominate "
              "it and pull the ratio towards 1; the published simulator measures frequency "
              "through filters, as the measured variant does.")


#: The summary field behind each published quantity and mu variant.
_ATTR = {("mu_2@5s", "measured"): "mu_meas_h", ("mu_2@5s", "exact"): "mu_h",
         ("mu@5s", "measured"): "mu_meas", ("mu@5s", "exact"): "mu"}


@dataclass(frozen=True)
class StudyResult(StudyRecord):
    """Responses and summaries of one study (:func:`wscc9_study`).

    :meth:`to_dict`: ``study``, ``scenario`` (name, events, horizon) and ``summaries`` (one
    :meth:`ControlSummary.as_dict` per control); the responses are left out.
    """

    study: str
    scenario: Scenario
    responses: dict[str, ct.TimeResponseData]
    summaries: list[ControlSummary]
    NOT_JSON: ClassVar[tuple[str, ...]] = ("responses",)

    def to_dict(self) -> dict[str, Any]:
        return {"study": self.study, "scenario": scenario_dict(self.scenario),
                "summaries": [s.as_dict() for s in self.summaries]}


@dataclass(frozen=True)
class LimitStudyResult(StudyRecord):
    """Result of :func:`current_limit_study`: ``rows`` (one per limit, JSON-ready) and
    ``responses`` (limit -> response, not in :meth:`to_dict`)."""

    rows: list[dict[str, Any]]
    responses: dict[float, ct.TimeResponseData]
    NOT_JSON: ClassVar[tuple[str, ...]] = ("responses",)


def _scenario(study: str, t_final: float | None) -> Scenario:
    if study == "load_step":
        return Scenario(events=(LoadStep(t=1.0, dP=0.16 * 3.15),), t_final=t_final or 30.0,
                        name="load step +16 % at bus 5")
    if study == "fault":
        return Scenario(events=(Fault(t=1.0, bus=7, r=0.03, x=0.3, clear=1.2),),
                        t_final=t_final or 5.0, name="fault at bus 7, 200 ms")
    raise ValueError(f"wscc9_study: study {study!r} is not one of ['load_step', 'fault']")


def wscc9_study(study: str = "load_step", controls: Sequence[str] = STUDY_CONTROLS, *,
                t_final: float | None = None, t_mu: float = 5.0, machine: str = "two-axis",
                configs: dict[str, dict[str, Any]] | None = None,
                plant_options: dict[str, Any] | None = None,
                progress: bool = False, engine: str = "fast") -> StudyResult:
    """Run one of the method's 9-bus studies for the given controls.

    ``engine`` is passed to :func:`etadesign.simulate.simulate` (default the compiled
    engine; ``"python-control"`` for the reference, which agrees within the solver
    tolerances and is 30-100x slower here).  Returns the
    responses and summaries; ``summary.ratios`` normalise mu to the Standard
    control (when it ran; NaN against an abnormal run,
    :func:`~etadesign.studies.normalise_to_standard`).  Each summary carries its
    run's ``status``; an abnormal run's figures are withheld (NaN) and its warning is
    issued as usual.
    """
    scenario = _scenario(study, t_final)
    it: Any = list(controls)
    if progress:
        from tqdm.auto import tqdm
        rx = (plant_options or {}).get("x_over_r")
        it = tqdm(it, desc=f"wscc9 {study}" + ("" if rx is None else f" (lines X/R = {rx})"),
                  unit="run", leave=False)
    responses, summaries = {}, []
    for c in it:
        if c not in STUDY_CONTROLS:
            raise ValueError(f"wscc9_study: control {c!r} is not one of {list(STUDY_CONTROLS)}")
        cl = study_closed_loop(c, machine=machine, config=(configs or {}).get(c, {}),
                               plant_options=plant_options)
        resp = simulate(cl, scenario, engine=engine)
        responses[c] = resp
        summaries.append(_summary(c, resp, min(t_mu, scenario.t_final), scenario.events[0].t))
    normalise_to_standard(summaries)
    return StudyResult(study, scenario, responses, summaries)


#: Closed loops of the studies by their definition: a run resets the plant and restores
#: changed parameters, so a loop (and its compiled form) serves every study that asks for
#: it again.
_LOOPS: dict[str, Any] = {}
_LOOPS_MAX = 24


def study_closed_loop(control: str, *, machine: str = "two-axis",
                      config: dict[str, Any] | None = None,
                      plant_options: dict[str, Any] | None = None) -> Any:
    """The 9-bus closed loop of a study control (cached by its definition).

    ``control`` is one of :data:`STUDY_CONTROLS` ("original": the all-machine system);
    ``config`` the :class:`~etadesign.ibr.IBRConfig` options, ``plant_options`` those of
    :func:`~etadesign.plants.wscc9_plant`.  REGFM_A1 gets ``I_max`` =
    :data:`REGFM_I_MAX` unless ``plant_options`` sets it.
    """
    if control not in STUDY_CONTROLS:
        raise ValueError(f"study_closed_loop: control {control!r} is not one of "
                         f"{list(STUDY_CONTROLS)}")
    plant_options = dict(plant_options or {})
    if control == "regfm_a1":
        plant_options.setdefault("I_max", REGFM_I_MAX)
    key = repr((control, machine, sorted((config or {}).items()),
                sorted(plant_options.items())))
    cl = _LOOPS.get(key)
    if cl is None:
        original = control == "original"
        plant = wscc9_plant(original=original,
                            control_source="voltage" if control == "regfm_a1" else "current",
                            machine=machine, **plant_options)
        cl = build_closed_loop(plant, IBRConfig(control="none" if original else control,
                                                **(config or {})))
        if len(_LOOPS) >= _LOOPS_MAX:
            _LOOPS.pop(next(iter(_LOOPS)))
        _LOOPS[key] = cl
    return cl


def _summary(control: str, resp, t_mu: float, t_event: float) -> ControlSummary:
    if control != "original":
        return summarise(control, resp, t_mu=t_mu, t_event=t_event)
    # no IBR: the same figures with the bus-2 machine's terminal in place of the IBR bus
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    t = resp.time
    return with_status(ControlSummary(
        control=control, mu_h=value_at(t, y["mu_2"], t_mu), mu=value_at(t, y["mu"], t_mu),
        mu_meas_h=value_at(t, y["mu_meas_2"], t_mu), mu_meas=value_at(t, y["mu_meas"], t_mu),
        nadir_deviation_hz=frequency_nadir(t, y["omega_coi"], t_from=t_event),
        rocof_signed_hz_s=signed_rocof(t, y["omega_coi"]), peak_current_pu=float("nan"),
        max_eta_deviation=float("nan"), rms_eta_deviation=float("nan"), t_mu=t_mu,
        wall_time_s=resp.wall_time), resp)


def paper_comparison(results: Sequence[StudyResult],
                     estimator_rows: Sequence[dict[str, Any]] | None = None
                     ) -> list[dict[str, Any]]:
    """Rows {study, quantity, control, variant, paper, toolkit, ratio, note, status, normal}.

    One row per published number and mu variant; ``ratio`` = toolkit / paper;
    ``note`` explains the likely cause wherever the ratio lies outside 0.5-2.
    ``status``: that of the control's run, or of the Standard run the ratio is
    normalised to when that one is not normal; an abnormal row has ``toolkit`` and
    ``ratio`` NaN and its note says why.  ``estimator_rows``
    (:func:`eta_estimator_sensitivity`): the load-step eta notes also say what the
    estimator sensitivity found (:func:`estimator_note`).
    """
    rows = []
    causes = LIKELY_CAUSES
    for res in results:
        by = {s.control: s for s in res.summaries}
        for (study, quantity), paper in PAPER_TABLES.items():
            if study != res.study:
                continue
            for control, p in paper.items():
                if control not in by:
                    continue
                s = by[control]
                ref = by.get("standard")
                bad = s if not s.normal else ref if ref is not None and not ref.normal \
                    else None
                for variant in ("measured", "exact"):
                    tk = s.ratios.get(_ATTR[quantity, variant], float("nan"))
                    ratio = tk / p
                    note = ""
                    if bad is not None:
                        what = "its run" if bad is s else "the Standard run"
                        note = (f"not compared: {what} is {bad.status} "
                                f"({bad.status_note}); the ratio is withheld.")
                    elif not 0.5 <= ratio <= 2:
                        note = JUMP_CAUSE if (study == "fault" and variant == "exact"
                                              and control == "eta") \
                            else causes.get((study, control), "")
                        if study == "load_step" and control == "eta" and estimator_rows:
                            note = f"{note} {estimator_note(estimator_rows)}".strip()
                    rows.append({"study": study, "quantity": quantity, "control": control,
                                 "variant": variant, "paper": p, "toolkit": tk,
                                 "ratio": ratio, "note": note,
                                 "status": "normal" if bad is None else bad.status,
                                 "normal": bad is None})
    return rows


def ibr_currents(resp: ct.TimeResponseData) -> tuple:
    """IBR active and reactive currents in the frame of its terminal voltage (pu).

    :math:`i_d = P/|v_h|`, :math:`i_q = -Q/|v_h|` (i_q < 0 is reactive
    injection), the same definition for every control, REGFM_A1 included.
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    return y["P"] / y["v_h_mag"], -y["Q"] / y["v_h_mag"]


def fault_current_response(resp: ct.TimeResponseData, t_on: float = 1.0,
                           t_off: float = 1.2) -> dict[str, float]:
    r"""Mean change of the IBR's i_d and i_q during the fault against the pre-fault value.

    In two frames (pu, current positive into the grid, i_q < 0 reactive injection):

    * ``delta_i_d``, ``delta_i_q``: the frame of the terminal voltage at each instant
      (:func:`ibr_currents`, :math:`i_d + \jmath i_q = \bar\imath\,\bar v^*/|\bar v|`).
      A fault turns the bus-2 voltage, so this frame turns with it;
    * ``delta_i_d_fixed``, ``delta_i_q_fixed``: axes fixed at the pre-fault angle
      :math:`\theta_0` of the bus-2 voltage,
      :math:`i_d + \jmath i_q = \bar\imath\, e^{-\jmath\theta_0}` (the network-frame current
      ``i_net``), the frame of a converter whose synchronisation holds its pre-fault angle.

    ``angle_swing_deg``: the mean angle of the bus-2 voltage during the fault minus
    :math:`\theta_0`, the rotation between the two frames.
    """
    i_d, i_q = ibr_currents(resp)
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    t = resp.time
    pre = t < t_on
    on = (t > t_on) & (t < t_off)
    if not pre.any() or not on.any():
        raise ValueError(f"fault_current_response: the run [{t[0]}, {t[-1]}] s holds no "
                         f"sample before t_on = {t_on} s or inside ({t_on}, {t_off}) s")
    out = {"delta_i_d": float(i_d[on].mean() - i_d[pre][-1]),
           "delta_i_q": float(i_q[on].mean() - i_q[pre][-1])}
    bus = getattr(resp, "ibr_bus", 2)
    v = y[f"v_{bus}_d"] + 1j * y[f"v_{bus}_q"] if f"v_{bus}_d" in y else \
        y["v_h_d"] + 1j * y["v_h_q"]
    theta0 = float(np.angle(v[pre][-1]))
    i_fixed = (y["i_net_d"] + 1j * y["i_net_q"]) * np.exp(-1j * theta0)
    out.update(delta_i_d_fixed=float(i_fixed.real[on].mean() - i_fixed.real[pre][-1]),
               delta_i_q_fixed=float(i_fixed.imag[on].mean() - i_fixed.imag[pre][-1]),
               angle_swing_deg=float(np.degrees(np.mean(np.unwrap(np.angle(v[on])) - theta0))))
    return out


def regfm_sensitivity(m_p_values: Sequence[float] = (0.001, 0.01, 0.05), *,
                      t_final: float = 5.0, engine: str = "fast"
                      ) -> list[dict[str, float]]:
    """mu@5s of REGFM_A1 on the load step as its droop m_p varies (T_omega kept).

    Normalised to a Standard run of the same scenario.  Supports (or refutes)
    the reading that the literal m_p = 0.001 makes REGFM_A1 an infinite bus.
    Each row carries the status of the pair (:func:`pair_status`); the ratios are NaN
    when either run is not normal.
    """
    std = wscc9_study("load_step", ("standard",), t_final=t_final,
                      engine=engine).summaries[0]
    rows = []
    for mp in m_p_values:
        s = wscc9_study("load_step", ("regfm_a1",), t_final=t_final, engine=engine,
                        configs={"regfm_a1": {"regfm": {"m_p": mp}}}).summaries[0]
        rows.append({"m_p": mp, "inertia_M_s": 20.0 / mp, "damping_D_pu": 1 / mp,
                     "mu_2_ratio_meas": s.mu_meas_h / std.mu_meas_h,
                     "mu_ratio_meas": s.mu_meas / std.mu_meas, **pair_status(std, s)})
    return rows


def pair_status(std: ControlSummary, other: ControlSummary) -> dict[str, Any]:
    """Status of a ratio ``other / std`` (two summaries).

    ``status``, ``normal``, ``status_note`` of the first abnormal run (``other``
    first; the note names the control: "η-control run unstable: +0.0697±4.812j 1/s"),
    ``status_standard`` and ``status_<control>``.
    The summaries' figures of an abnormal run are NaN already, so is the ratio.
    """
    bad = next((x for x in (other, std) if not x.normal), None)
    label = CONTROL_LABELS.get(bad.control, bad.control) if bad is not None else ""
    return {"status": "normal" if bad is None else bad.status, "normal": bad is None,
            "status_note": "" if bad is None else f"{label} run {bad.status_note}",
            "status_standard": std.status, f"status_{other.control}": other.status}


def estimator_note(rows: Sequence[dict[str, Any]]) -> str:
    """What :func:`eta_estimator_sensitivity` found, for the notes: every abnormal row
    named with its status (its ratio withheld), every normal one with its ratio."""
    parts = []
    for r in rows:
        if r["normal"]:
            parts.append(f"with the {r['estimator']} estimator the measured μ_2 ratio is "
                         f"{r['mu_2_ratio_meas']:.3g}")
        else:
            parts.append(f"with the {r['estimator']} estimator the 9-bus loop is "
                         f"{r['status']} with the default gains ({r['status_note']}) and its "
                         "ratio is withheld")
    return ("Estimator sensitivity (load step): " + "; ".join(parts) + ".") if parts else ""


def eta_estimator_sensitivity(estimators: Sequence[str] = ("filter", "pll"), *,
                              t_final: float = 5.0, engine: str = "fast"
                              ) -> list[dict[str, Any]]:
    """mu@5s of eta-control on the load step for each CF estimator of the controls.

    Standard and eta run with the same estimator (the derivative filter, or the
    SRF-PLL-based estimator, :class:`~etadesign.ibr.IBRConfig` ``estimator``), and
    eta's mu is normalised to that Standard run.  The published runs do not state
    their estimator; this shows how much the eta ratios depend on it.

    Each row carries the pair's status (:func:`pair_status`: ``status``, ``normal``,
    ``status_note``, ``status_standard``, ``status_eta``) and, for a linearly unstable
    run, ``rightmost_eigenvalue`` [re, im] (1/s) and ``mode_hz``; its ratios are NaN
    (withheld): the ratio an unstable run gives at 5 s is not a result.  With the
    default gains the SRF-PLL estimator makes the 9-bus eta loop linearly unstable.
    """
    rows = []
    for est in estimators:
        cfg = {"estimator": est}
        # an unstable pair is a finding of this study: its warning is kept in the row
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SimulationWarning)
            res = wscc9_study("load_step", ("standard", "eta"), t_final=t_final,
                              engine=engine, configs={"standard": cfg, "eta": cfg})
        flagged = [w for w in caught if issubclass(w.category, SimulationWarning)]
        for w in caught:
            if w not in flagged:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        std, eta = res.summaries
        row = {"estimator": est, "mu_2_ratio_meas": eta.mu_meas_h / std.mu_meas_h,
               "mu_ratio_meas": eta.mu_meas / std.mu_meas,
               "mu_2_ratio_exact": eta.mu_h / std.mu_h, "mu_ratio_exact": eta.mu / std.mu,
               **pair_status(std, eta), "rightmost_eigenvalue": None, "mode_hz": None,
               "simulation_warnings": [str(w.message) for w in flagged]}
        bad = next((r for r in (res.responses["eta"], res.responses["standard"])
                    if getattr(r, "linearly_unstable", False)), None)
        if bad is not None:
            lam = complex(bad.rightmost_eigenvalue)
            row["rightmost_eigenvalue"] = [lam.real, lam.imag]
            row["mode_hz"] = abs(lam.imag) / (2 * np.pi)
            row["status_note"] += f", a {row['mode_hz']:.2g} Hz mode"
        rows.append(row)
    return rows


def reserve_of_limit(i_max: float, p0: float = 1.63, v0: float = 1.025) -> dict[str, float]:
    """Power reserve a current limit corresponds to.

    ``reserve_paper = 1 - P0 / i_max`` (the method's reading: the limit taken as
    the maximum output power in pu, 14 % at 1.9 pu and 32 % at 2.4 pu) and
    ``reserve_at_v0 = 1 - P0 / (v0 i_max)`` (the apparent-power capability at the
    operating voltage).
    """
    if not (i_max > 0):
        raise ValueError(f"reserve_of_limit: parameter 'i_max' = {i_max!r} is outside (0, inf)")
    return {"i_max_pu": i_max, "reserve_paper": 1 - p0 / i_max,
            "reserve_at_v0": 1 - p0 / (v0 * i_max)}


def current_limit_study(i_max_values: Sequence[float] = (1.9, 2.0, 2.1, 2.2, 2.3, 2.4), *,
                        K_wu: float = 100.0, t_final: float = 30.0,
                        progress: bool = False, engine: str = "fast"
                        ) -> LimitStudyResult:
    """eta-control through the load step for a range of current limits (back-calculation K_wu).

    Returns per limit: the reserve, mu@5s (both variants), the largest |i|, the
    largest |i_eta| and the time with the limit active, and the run's ``status``,
    ``normal``, ``status_note`` (:func:`~etadesign.studies.run_status`; the figures
    of an abnormal run are NaN, withheld); and the responses.
    """
    out, responses = [], {}
    it: Any = list(i_max_values)
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(it, desc="current limits (η-control, load step)", unit="run", leave=False)
    for i_max in it:
        res = wscc9_study("load_step", ("eta",), t_final=t_final, engine=engine,
                          configs={"eta": {"limiter": {"i_max": i_max, "K_wu": K_wu}}})
        r = res.responses["eta"]
        y = dict(zip(r.output_labels, r.outputs, strict=True))
        s = res.summaries[0]
        active = y["sigma"] < 1 - 1e-9
        dt = np.diff(r.time)
        st = run_status(r)
        nan = float("nan")
        ok = st["normal"]
        out.append({**reserve_of_limit(i_max), "K_wu": K_wu, "mu_2": s.mu_h, "mu": s.mu,
                    "mu_meas_2": s.mu_meas_h, "mu_meas": s.mu_meas,
                    "max_current_pu": float(np.max(y["i_mag"])) if ok else nan,
                    "max_i_eta_pu": float(np.max(np.hypot(y["i_eta_d"], y["i_eta_q"])))
                    if ok else nan,
                    "time_limited_s": float(np.sum(dt[active[:-1]])) if ok else nan, **st})
        responses[i_max] = r
    return LimitStudyResult(rows=out, responses=responses)
