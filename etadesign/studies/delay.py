r"""The method's study 4: the eta-control load step with a delayed remote measurement.

:func:`delay_study` runs the load step at given :math:`(\tau, K_\eta)` points with the
exact delay (:func:`etadesign.studies.delayed.simulate_delayed`) beside the verdict of the
delay-gain map (:mod:`etadesign.analysis.delay_gain`); :func:`time_domain_verdict` reads
stable / unstable / marginal from a run (the growth rate of its oscillation envelope,
:func:`envelope_growth_rate`).  The report section is :func:`etadesign.report.delay_section`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import control as ct
import numpy as np

from etadesign.analysis.delay_gain import (
    envelope_rate,
    gain_family,
    rightmost_root,
    stable_gain_limit,
    window_maxima,
)
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.metrics import value_at
from etadesign.plants import thevenin_plant, wscc9_plant
from etadesign.scenario import LoadStep, Scenario
from etadesign.simulate import SimulationWarning
from etadesign.studies.comparison import run_status
from etadesign.studies.delayed import simulate_delayed
from etadesign.studies.design import DELAY_PLACEMENTS, eta_loop_factory
from etadesign.studies.result import StudyRecord, scenario_dict

__all__ = ["DelayStudyResult", "oscillation_envelope", "envelope_growth_rate", "delay_study",
           "network_plant_supported", "plant_name", "time_domain_verdict", "GROWTH_TOL",
           "PLANTS"]


def oscillation_envelope(t: np.ndarray, s: np.ndarray, *, window: float, t_from: float,
                         t_to: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Envelope of the oscillation in a signal: the largest :math:`|\dot s|` per window.

    The derivative removes a slowly moving mean (a new operating point, a
    frequency offset), so a decaying oscillation gives a decaying envelope
    and a steady state a vanishing one.

    Parameters
    ----------
    t, s : ndarray
        Samples (times may repeat at events; repeated samples are skipped).
    window : float
        Window length (s); at least half a period of the oscillation of
        interest, so that each window holds a peak of :math:`|\dot s|`.
    t_from, t_to : float
        Span (s).

    Returns
    -------
    tc, env : ndarray
        Window centres (s) and envelope (units of s per second); windows
        without samples are left out.
    """
    if not (window > 0):
        raise ValueError(f"oscillation_envelope: parameter 'window' = {window!r} is outside "
                         "(0, inf) s")
    t = np.asarray(t, float)
    s = np.asarray(s, float)
    keep = np.concatenate([np.diff(t) > 0, [True]])
    t, s = t[keep], s[keep]
    ds = np.gradient(s, t) if t.size > 2 else np.zeros_like(s)
    return window_maxima(t, np.abs(ds), window=window, t_from=t_from, t_to=t_to)


def envelope_growth_rate(t: np.ndarray, s: np.ndarray, *, window: float, t_from: float,
                         t_to: float, band: float | None = None) -> float:
    r"""Exponential growth rate (1/s) of the oscillation envelope of ``s``.

    Least-squares slope of :math:`\ln e_j` against the window centres, with
    :math:`e_j` from :func:`oscillation_envelope`: in the linear regime a
    mode :math:`e^{\sigma t}` gives :math:`\sigma` (the rightmost root's real
    part once the other modes have decayed).  ``band``: keep only the windows
    before the envelope first comes within ``band`` decades of its largest
    value and that lie more than ``band`` decades above the smallest of
    them (the linear phase of a run that grows from rounding errors into
    saturation).

    Parameters
    ----------
    t, s : ndarray
        Samples of the signal.
    window : float
        Window length (s), see :func:`oscillation_envelope`.
    t_from, t_to : float
        Span of the fit (s).
    band : float, optional
        Decades that bound the linear phase (see above); None: every window.

    Returns
    -------
    float
        Growth rate (1/s); NaN with fewer than three windows.
    """
    tc, env = oscillation_envelope(t, s, window=window, t_from=t_from, t_to=t_to)
    ok = env > 0
    tc, env = tc[ok], env[ok]
    if band is not None and env.size:
        le = np.log10(env)
        first_high = int(np.argmax(le >= le.max() - band))     # saturation from here on
        tc, le = tc[:first_high], le[:first_high]
        if le.size:
            sel = le > le.min() + band
            tc, env = tc[sel], 10.0 ** le[sel]
        else:
            env = le
    return envelope_rate(tc, env)


# --------------------------------------------------------------------------- study
#: Growth rates within +-GROWTH_TOL (1/s) are "marginal": the envelope changes by
#: less than e^(0.005 * 29) = 1.16 over the 29 s after the load step, less than the
#: difference between the envelope rate of a mode and the real part of the rightmost
#: root measured on the Thevenin loop (up to 3e-3 1/s, when the rightmost root is a
#: slow real one that the oscillation envelope does not carry).
GROWTH_TOL = 0.005

PLANTS = ("thevenin", "wscc9")


def network_plant_supported() -> bool:
    """Whether :func:`etadesign.fast.compile_system` compiles a closed loop on the 9-bus plant.

    The delayed simulation compiles the closed loop; until the compiler
    supports the network plant it raises ``TypeError`` and the 9-bus delay
    runs are not possible.
    """
    try:
        eta_loop_factory(plant_factory=wscc9_plant)(1.0).fused()
    except TypeError:
        return False
    return True


def plant_name(plant: str | Callable[..., Any]) -> str:
    """The name of a plant of :func:`delay_study` (a name of :data:`PLANTS` or a factory's)."""
    return _plant_factory(plant)[0]


def _plant_factory(plant: str | Callable[..., Any]) -> tuple[str, Callable[..., Any]]:
    if callable(plant):
        return getattr(plant, "__name__", "plant"), plant
    if plant not in PLANTS:
        raise ValueError(f"delay_study: parameter 'plant' = {plant!r} is not one of "
                         f"{list(PLANTS)} or a plant factory")
    return plant, {"thevenin": thevenin_plant, "wscc9": wscc9_plant}[plant]


def time_domain_verdict(resp: ct.TimeResponseData, t_event: float, *,
                        signal: str = "i_mag", window: float = 1.0, fast_window: float = 0.05,
                        tol: float = GROWTH_TOL) -> dict[str, Any]:
    """Stable / unstable / marginal from a (delayed) run of the load step.

    * A run that stopped (``resp.diverged``) is unstable; its divergence time
      is ``t_stop`` and its growth rate is fitted on ``fast_window`` windows
      (50 ms: at least half a period of oscillations above 31 rad/s, those of
      the delay instabilities) over the linear phase (the windows more than
      two decades above the smallest and below the largest envelope).
    * A run whose current limiter engages before the event (from rest: rounding grew into
      saturation) is unstable if the envelope grew up to that time (fitted as a divergence's,
      from 0 to the limiter's activation), undetermined otherwise.
    * Otherwise the growth rate of the oscillation envelope of ``signal``
      (the IBR current magnitude by default, :func:`envelope_growth_rate`,
      1 s windows) is fitted from 1 s after the event to the end of the run
      or to the first activation of the current limiter (``sigma`` < 1),
      whichever is first: saturation ends the linear regime.  Unstable above
      ``tol``, stable below ``-tol``, marginal in between.

    Parameters
    ----------
    resp : control.TimeResponseData
        A run of :func:`simulate_delayed` (or of :func:`etadesign.simulate.simulate`).
    t_event : float
        Time of the load step (s).
    signal : str
        Output whose oscillation envelope is fitted.
    window, fast_window : float
        Envelope windows (s) of a completed and of a diverged run.
    tol : float
        Growth rate (1/s) below which in magnitude the verdict is "marginal".

    Returns
    -------
    dict
        ``verdict`` ("stable", "unstable", "marginal" or "undetermined"),
        ``growth_rate_1_s``, ``fit_window_s``, ``diverged``, ``t_stop_s``,
        ``stop_reason``, ``divergence_after_event_s``,
        ``limiter_active_from_s`` (first time sigma < 1, or None),
        ``growth_signal``.
    """
    y = dict(zip(resp.output_labels, resp.outputs, strict=True))
    t = resp.time
    s = y[signal]
    out: dict[str, Any] = {"diverged": bool(getattr(resp, "diverged", False)),
                           "t_stop_s": float(getattr(resp, "t_stop", math.nan)),
                           "stop_reason": getattr(resp, "stop_reason", ""),
                           "growth_signal": signal}
    limited = np.nonzero(y["sigma"] < 1 - 1e-9)[0] if "sigma" in y else np.array([], int)
    out["limiter_active_from_s"] = float(t[limited[0]]) if limited.size else None
    if out["diverged"]:
        out["divergence_after_event_s"] = out["t_stop_s"] - t_event
        rate = envelope_growth_rate(t, s, window=fast_window, t_from=0.0, t_to=out["t_stop_s"],
                                    band=2.0)
        out.update(growth_rate_1_s=rate, fit_window_s=[0.0, out["t_stop_s"]],
                   verdict="unstable")
        return out
    if limited.size and out["limiter_active_from_s"] <= t_event:
        # the current reached its limit from rest, before the event: the equilibrium is
        # unstable and rounding grew into saturation; that growth is fitted as a divergence's
        t_lim = out["limiter_active_from_s"]
        rate = envelope_growth_rate(t, s, window=fast_window, t_from=0.0, t_to=t_lim, band=2.0)
        out.update(divergence_after_event_s=None, growth_rate_1_s=rate,
                   fit_window_s=[0.0, t_lim],
                   verdict="unstable" if rate > tol else "undetermined")
        return out
    t_end = float(t[-1]) if not limited.size else float(t[limited[0]])
    t_from = t_event + 1.0
    if t_end - t_from < 3 * window:     # saturated early: fit what precedes saturation
        t_from = t_event + 0.1 * window
    rate = envelope_growth_rate(t, s, window=window, t_from=t_from, t_to=t_end)
    out.update(divergence_after_event_s=None, growth_rate_1_s=rate, fit_window_s=[t_from, t_end])
    if not np.isfinite(rate):
        out["verdict"] = "undetermined"
    else:
        out["verdict"] = "unstable" if rate > tol else "stable" if rate < -tol else "marginal"
    return out


@dataclass(frozen=True)
class DelayStudyResult(StudyRecord):
    """Result of :func:`delay_study` (``result["rows"]`` reads a field).

    Attributes
    ----------
    rows : list of dict
        One JSON-ready row per point (see :func:`delay_study`).
    responses : dict
        ``(tau, K) -> TimeResponseData`` (not in :meth:`to_dict`).
    scenario : Scenario
        The load step (:meth:`to_dict`: its name, events and horizon).
    affinity_error : float
        Of the gain family behind the map's verdicts.
    """

    rows: list[dict[str, Any]]
    responses: dict[tuple[float, float], Any]
    scenario: Scenario
    affinity_error: float
    NOT_JSON: ClassVar[tuple[str, ...]] = ("responses",)

    def to_dict(self) -> dict[str, Any]:
        return {**super().to_dict(), "scenario": scenario_dict(self.scenario)}


def delay_study(points: Sequence[tuple[float, float]] = ((0.0, 1.0), (0.05, 0.2)), *,
                placement: str = "remote", t_final: float = 30.0,
                plant: str | Callable[..., Any] = "thevenin", dt: float = 1e-3,
                k_max: float = 5.0, limits: bool = True, progress: bool = False
                ) -> DelayStudyResult:
    r"""The eta-control load step at each :math:`(\tau, K_\eta)` point, beside the delay-gain map.

    For each point:

    * **map**: the rightmost exact root of the linearised delayed model
      :math:`\dot x = A_0(K) x + A_1(K) x(t-\tau)` (built from the loop opened at
      the placement's signals, :func:`etadesign.analysis.delay_gain.gain_family`)
      and its verdict, and the stability limit :math:`K^*(\tau)`
      (:func:`etadesign.analysis.delay_gain.stable_gain_limit`, bisection to
      1 %);
    * **time domain**: :func:`simulate_delayed` of the load step (+16 % of the
      9-bus total load, 0.504 pu, at 1 s) with the exact delay, and its
      :func:`time_domain_verdict` (growth rate, or divergence time).

    Parameters
    ----------
    points : sequence of (float, float)
        ``(tau, K_eta)``: delay (s, >= 0) and gain (>= 0).  Default: the
        method's two points, 0 ms with K = 1 and 50 ms with K = 0.2.
    placement : {"remote", "aligned"}
        Which inputs of the eta law the delay acts on
        (:data:`etadesign.studies.DELAY_PLACEMENTS`).
    t_final : float
        Horizon (s), > 1 (the load step is at 1 s).
    plant : {"thevenin", "wscc9"} or callable
        Plant (a factory taking no argument).  The 9-bus plant needs the
        compiler's support of the network plant (:func:`network_plant_supported`).
    dt : float
        Step of the delayed simulation (s).
    k_max : float
        Largest gain of the K* search.
    limits : bool
        Also compute K*(tau) for each point's delay.
    progress : bool
        Progress bar.

    Returns
    -------
    DelayStudyResult
        ``rows`` (one JSON-ready dict per point: ``tau_s``, ``k_eta``,
        ``placement``, ``plant``, ``map_rightmost_root`` [re, im],
        ``map_stable``, ``k_eta_limit`` (K*(tau), None if above ``k_max``),
        the :func:`time_domain_verdict` fields, ``agrees``, ``mu_meas_2@5s``
        style summary ``mu_meas@5s``, ``wall_time_s``) and ``responses``
        (``(tau, K) -> TimeResponseData``).

        Each row also carries the run's status (``status``, ``normal``,
        ``status_note``, :func:`etadesign.studies.run_status`; ``bound_violations``)
        and ``simulation_warnings``, the messages of the
        :class:`~etadesign.simulate.SimulationWarning` s the run issued: the study
        runs unstable points on purpose, so they are recorded, not shown.  The
        time-domain ``verdict`` is the run status where the run is not normal
        ("unstable" for a run that diverged, "out of bounds" for one that ended
        outside the operating bounds) and the growth-rate verdict otherwise; the
        latter is kept as ``growth_verdict``.  ``agrees``: the map's verdict and the
        time domain's are the same (an out-of-bounds run counts as unstable);
        ``mu@5s`` and ``mu_meas@5s`` are None for an abnormal run.

    Raises
    ------
    ValueError
        For a bad point, placement, horizon or plant.
    TypeError
        If the plant cannot be compiled (the 9-bus plant before the compiler
        supports it).
    """
    if placement not in DELAY_PLACEMENTS:
        raise ValueError(f"delay_study: parameter 'placement' = {placement!r} is not one of "
                         f"{list(DELAY_PLACEMENTS)}")
    if not (isinstance(t_final, (int, float)) and math.isfinite(t_final) and t_final > 1.0):
        raise ValueError(f"delay_study: parameter 't_final' = {t_final!r} is outside the "
                         "accepted range (1, inf) s (the load step is at 1 s)")
    pts = []
    for p in points:
        try:
            tau, K = (float(v) for v in p)
        except (TypeError, ValueError):
            raise ValueError(f"delay_study: point {p!r} of 'points' is not a (tau, K_eta) "
                             "pair") from None
        if not (math.isfinite(tau) and tau >= 0 and math.isfinite(K) and K >= 0):
            raise ValueError(f"delay_study: point {p!r} of 'points' is outside the accepted "
                             "range tau in [0, inf) s, K_eta in [0, inf)")
        pts.append((tau, K))
    name, factory = _plant_factory(plant)
    make = eta_loop_factory(plant_factory=factory)
    signals, dests = DELAY_PLACEMENTS[placement]
    fam = gain_family(make, signals, destinations=dests)
    scenario = Scenario(events=(LoadStep(t=1.0, dP=0.16 * 3.15),), t_final=float(t_final),
                        name="load step +16 % (0.504 pu) at 1 s")
    t_ev = scenario.events[0].t
    it: Any = pts
    if progress:
        from tqdm.auto import tqdm
        it = tqdm(pts, desc=f"delay study ({name}, {placement} placement)", unit="run",
                  leave=False)
    rows, responses = [], {}
    for tau, K in it:
        root = rightmost_root(*fam.at(K), tau)
        k_lim = stable_gain_limit(fam, tau, k_max=k_max, rtol=1e-2) if limits else None
        cl = build_closed_loop(factory(), IBRConfig(control="eta", eta={"K_eta": K}))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            resp = simulate_delayed(cl, scenario, {placement: tau}, dt=dt,
                                    rightmost_root=root)   # the map's exact root, computed once
        flagged = [w for w in caught if issubclass(w.category, SimulationWarning)]
        for w in caught:              # anything else reaches the user as it came
            if not issubclass(w.category, SimulationWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        v = time_domain_verdict(resp, t_ev)
        st = run_status(resp)
        # a run flagged only by the map's root is judged in the time domain like a normal one
        verdict = v["verdict"] if st["status"] in ("normal", "diverged", "linearly unstable") \
            else st["status"]
        y = dict(zip(resp.output_labels, resp.outputs, strict=True))
        t5 = 5.0 if resp.time[-1] >= 5.0 and st["normal"] else None
        map_stable = bool(root.real < 0)
        row = {"tau_s": tau, "k_eta": K, "placement": placement, "plant": name,
               "map_rightmost_root": [root.real, root.imag], "map_stable": map_stable,
               "k_eta_limit": None if k_lim is None or not np.isfinite(k_lim) else float(k_lim),
               **v, "growth_verdict": v["verdict"], "verdict": verdict,
               "agrees": verdict == "stable" if map_stable else verdict in ("unstable",
                                                                          "out of bounds"),
               **st, "bound_violations": list(resp.bound_violations),
               "simulation_warnings": [str(w.message) for w in flagged],
               "mu@5s": None if t5 is None else value_at(resp.time, y["mu"], t5),
               "mu_meas@5s": None if t5 is None or "mu_meas" not in y
               else value_at(resp.time, y["mu_meas"], t5),
               "step_s": resp.step, "wall_time_s": resp.wall_time}
        rows.append(row)
        responses[(tau, K)] = resp
    return DelayStudyResult(rows=rows, responses=responses, scenario=scenario,
                            affinity_error=fam.affinity_error)
