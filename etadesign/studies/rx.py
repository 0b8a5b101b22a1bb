r"""The method's R/X study on the WSCC 9-bus system: the load step with lossier lines.

Every transmission line keeps the magnitude of its series impedance |R + jX| and has its
X/R set to 2 and to 1 (beside the case's own data, X >> R: X/R between 4.4 and 8.5), as in
the method's "Impact of R/X ratio".  What is changed, and what is not
(:func:`etadesign.network.with_line_rx`):

* the three step-up transformers (1-4, 2-7, 3-9) are pure reactances and are kept unchanged:
  the ratio is a property of the lines, and the eta-control's known admittance, that of
  transformer 2-7, stays the same;
* the lines' shunt charging B/2 is unchanged;
* loads, generation set points and machine data are unchanged; the power flow is solved
  again for each ratio (the losses, the slack output and the voltages change with it), and
  the constant-impedance loads are taken from the new voltages.

For each ratio the load step of :func:`etadesign.studies.wscc9_study` (+16 % of the total
load P at bus 5, t = 1 s) runs for every control, the all-machine original system included
(its lines modified alike).  mu is normalised to the Standard control of the same ratio.
Per unit on 100 MVA, 60 Hz; mu (rad, shown as a pure number) read at ``t_mu``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from etadesign.cases import wscc9
from etadesign.network import (
    PowerFlowError,
    check_x_over_r,
    solve_power_flow,
    with_line_rx,
)
from etadesign.studies.result import StudyRecord
from etadesign.studies.wscc9 import STUDY_CONTROLS, StudyResult, wscc9_study

__all__ = ["RX_RATIOS", "SETTLE_S", "RXStudyResult", "rx_study", "rx_label", "rx_key",
           "power_flow_summary"]

#: The method's ratios: the case's own lines (X >> R), X = 2R and X = R.
RX_RATIOS: tuple[float | str, ...] = ("base", 2.0, 1.0)

#: Row fields taken from each control's summary: row key -> ControlSummary field.
_FIELDS = {"mu_2": "mu_h", "mu": "mu", "mu_meas_2": "mu_meas_h", "mu_meas": "mu_meas"}


def rx_label(x_over_r: float | str) -> str:
    """Label of a ratio: ``"X ≫ R (base)"``, ``"X = 2R"``, ``"X = R"``, else ``"X/R = <v>"``."""
    if x_over_r == "base":
        return "X ≫ R (base)"
    v = float(x_over_r)
    if v == 1.0:
        return "X = R"
    if v.is_integer():
        return f"X = {v:g}R"
    return f"X/R = {v:g}"


def rx_key(x_over_r: float | str) -> str:
    """JSON key / file name part of a ratio: ``"base"``, ``"2"``, ``"0.5"``."""
    return "base" if x_over_r == "base" else f"{float(x_over_r):g}"


def power_flow_summary(x_over_r: float | str = "base") -> dict[str, float]:
    """Power flow of the study's 9-bus case with the lines at the given X/R.

    Parameters
    ----------
    x_over_r : float or "base"
        X/R of every line (:func:`etadesign.network.with_line_rx`).

    Returns
    -------
    dict
        ``losses_pu`` (total series and shunt losses), ``slack_p_pu``, ``slack_q_pu`` (G1),
        ``ibr_q_pu`` (reactive output of the IBR), ``v_min_pu`` and ``v_min_bus``, the
        Newton ``iterations``; pu on 100 MVA.

    Raises
    ------
    ValueError
        Bad ``x_over_r``.
    PowerFlowError
        If the power flow does not converge.
    """
    case = with_line_rx(wscc9(), x_over_r)
    try:
        pf = solve_power_flow(case)
    except PowerFlowError as err:
        raise PowerFlowError(f"power_flow_summary: the power flow of case {case.name!r} "
                             f"(x_over_r = {x_over_r!r}) did not converge: {err}",
                             err.iterations, err.mismatch) from err
    i = int(np.argmin(pf.vm))
    return {"losses_pu": float(np.sum(pf.s_bus.real)), "slack_p_pu": float(pf.slack_p),
            "slack_q_pu": float(pf.slack_q), "ibr_q_pu": float(pf.gen_q["IBR"]),
            "v_min_pu": float(pf.vm[i]), "v_min_bus": int(pf.bus_numbers[i]),
            "iterations": int(pf.iterations)}


@dataclass(frozen=True)
class RXStudyResult(StudyRecord):
    """Results of the R/X study.

    Attributes
    ----------
    ratios : tuple
        The X/R ratios, in the order run (``"base"`` or a float).
    results : dict
        Ratio -> :class:`etadesign.studies.StudyResult` of the load step.
    rows : list of dict
        One row per ratio and control: ``x_over_r``, ``control``, mu (``mu_2``, ``mu``,
        ``mu_meas_2``, ``mu_meas``), the same normalised to the Standard control of the same
        ratio (``*_ratio``, NaN without a Standard run), ``nadir_hz`` (CoI), and the largest
        deviations from the pre-step values of the bus-2 voltage magnitude ``max_dv_2_pu`` and
        of its 10 ms-meter frequency ``max_df_2_hz``, from :data:`SETTLE_S` after the step;
        ``status``, ``normal``, ``status_note`` of the run
        (:func:`etadesign.studies.run_status`): an abnormal run's figures are NaN
        (withheld), and so are the ratios against an abnormal Standard run.
    power_flow : dict
        Ratio key (``"base"``, ``"2"``, ...) -> :func:`power_flow_summary`.
    t_mu : float
        Time of the mu reading, s.
    """

    ratios: tuple[float | str, ...]
    results: dict[float | str, StudyResult]
    rows: list[dict[str, Any]]
    power_flow: dict[str, dict[str, float]] = field(default_factory=dict)
    t_mu: float = 5.0
    NOT_JSON: ClassVar[tuple[str, ...]] = ("results",)

    def to_dict(self) -> dict[str, Any]:
        """``ratios`` and the rows' ``x_over_r`` as keys (:func:`rx_key`), ``rows``,
        ``power_flow``, ``t_mu_s``; the load steps' responses are left out."""
        return {"ratios": [rx_key(r) for r in self.ratios],
                "rows": [{**r, "x_over_r": rx_key(r["x_over_r"])} for r in self.rows],
                "power_flow": {k: dict(v) for k, v in self.power_flow.items()},
                "t_mu_s": self.t_mu}

    def row(self, x_over_r: float | str, control: str) -> dict[str, Any]:
        """The row of one ratio and control (``KeyError`` if absent)."""
        key = rx_key(x_over_r)
        for r in self.rows:
            if rx_key(r["x_over_r"]) == key and r["control"] == control:
                return r
        raise KeyError((x_over_r, control))


#: Start of the deviation window after the event, s: five time constants of the 10 ms
#: meter, past the algebraic jump of the voltage at the step (the converter current is a
#: state, so no control changes that jump).
SETTLE_S = 0.05


def _deviations(resp, t_event: float) -> tuple[float, float]:
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    t = resp.time
    v = np.hypot(y["v_2_d"], y["v_2_q"])
    f = y["omega_meas_2"] / (2 * np.pi)
    pre = np.flatnonzero(t < t_event)
    i0 = pre[-1] if pre.size else 0
    after = t >= t_event + SETTLE_S
    return (float(np.max(np.abs(v[after] - v[i0]))),
            float(np.max(np.abs(f[after] - f[i0]))))


def _reusable(base: StudyResult, controls: Sequence[str], t_final: float,
              t_mu: float, engine: str) -> bool:
    if base.study != "load_step":
        return False
    if not math.isclose(base.scenario.t_final, t_final) or \
            not set(controls) <= set(base.responses):
        return False
    t_read = min(t_mu, t_final)
    return all(math.isclose(s.t_mu, t_read) for s in base.summaries) and all(
        getattr(r, "engine", engine) == engine for r in base.responses.values())


def rx_study(ratios: Sequence[float | str] = RX_RATIOS,
             controls: Sequence[str] = STUDY_CONTROLS, *, t_final: float = 30.0,
             t_mu: float = 5.0, engine: str = "fast", progress: bool = False,
             base: StudyResult | None = None) -> RXStudyResult:
    """The load step on the 9-bus system for several X/R ratios of its lines.

    Parameters
    ----------
    ratios : sequence of float or "base"
        X/R of every line (|R + jX| and B kept, transformers unchanged; module docstring);
        ``"base"`` is the case's own data.
    controls : sequence of str
        Controls of :data:`etadesign.studies.STUDY_CONTROLS`; ``"original"`` is the
        all-machine system with the same lines.
    t_final : float
        Horizon, s.
    t_mu : float
        Time of the mu reading, s.
    engine : str
        Simulation engine (:func:`etadesign.simulate.simulate`).
    progress : bool
        Progress bars.
    base : StudyResult, optional
        A load-step result of the unmodified case, reused for ``"base"`` when its horizon,
        mu time, engine and controls match (otherwise ``"base"`` is run).

    Returns
    -------
    RXStudyResult

    Raises
    ------
    ValueError
        A ratio that is not ``"base"`` or a finite real number > 0, an unknown control, an
        empty ``ratios`` or a repeated ratio.
    PowerFlowError
        If the power flow of a modified case does not converge (the message names the case
        and the ratio).
    """
    checked = tuple(check_x_over_r(r, "rx_study") for r in ratios)
    if not checked or len({rx_key(r) for r in checked}) != len(checked):
        raise ValueError(f"rx_study: parameter 'ratios' = {tuple(ratios)!r}; accepted: at "
                         "least one ratio, none repeated")
    controls = tuple(controls)
    results: dict[float | str, StudyResult] = {}
    rows: list[dict[str, Any]] = []
    pf: dict[str, dict[str, float]] = {}
    for ratio in checked:
        pf[rx_key(ratio)] = power_flow_summary(ratio)
        if ratio == "base" and base is not None and _reusable(base, controls, t_final, t_mu,
                                                              engine):
            res = base
        else:
            res = wscc9_study("load_step", controls, t_final=t_final, t_mu=t_mu,
                              plant_options={"x_over_r": ratio}, progress=progress,
                              engine=engine)
        results[ratio] = res
        by = {s.control: s for s in res.summaries}
        ref = by.get("standard") if "standard" in controls else None
        t_event = res.scenario.events[0].t
        for c in controls:
            s = by[c]
            row: dict[str, Any] = {"x_over_r": ratio, "control": c}
            row.update({k: float(getattr(s, a)) for k, a in _FIELDS.items()})
            row.update({f"{k}_ratio": (float(getattr(s, a) / getattr(ref, a))
                                       if ref is not None and ref.normal and s.normal
                                       else float("nan"))
                        for k, a in _FIELDS.items()})
            row["nadir_hz"] = float(s.nadir_hz)
            row["max_dv_2_pu"], row["max_df_2_hz"] = _deviations(res.responses[c], t_event) \
                if s.normal else (math.nan, math.nan)
            row.update(status=s.status, normal=s.normal, status_note=s.status_note)
            rows.append(row)
    return RXStudyResult(checked, results, rows, pf, min(t_mu, t_final))
