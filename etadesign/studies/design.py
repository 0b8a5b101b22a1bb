"""Linear design study of eta-control on the Thevenin plant (or the 9-bus network).

What it computes (every number goes to ``report.json``):

* the operating point;
* the mode table of the eta closed loop (frequency, damping, dominant states
  by participation), the electromechanical mode singled out;
* stability margins of the loop opened at the eta current reference
  (characteristic loci of the 2x2 return ratio), for a grid of (K_eta, tau)
  with tau an exact delay :math:`e^{-s\\tau}` on that path, gated on the
  stability of the delayed closed loop (its exact rightmost root): an
  unstable loop has no margins.  A delay on the eta current is the
  ``aligned`` placement of the delay-gain map (the law, its wash-out and
  integrator are linear, so delaying all the law's inputs delays its output;
  the back-calculation input is zero to first order with the limiter
  inactive).  Scaling the eta current is scaling K_eta, so the gain margin
  reads as K*/K_eta.  (Opened at the remote-voltage measurement instead, the
  loop has a gain margin of almost exactly 1: a gain or angle error in the
  measured v_k breaks the cancellation :math:`Y v_h \\eta^{ref} -
  j\\omega_o i_{hk} = j\\omega_o Y v_k` at steady state, a sensitivity of the
  law itself);
* the delay-gain map: the largest stable K_eta for each delay, by bisection
  on the rightmost exact root, for the placements of :data:`MAP_PLACEMENTS`:

  - ``remote``: only the remote voltage (and the CF estimated from it) is
    delayed, the known-admittance law with the measured branch current.  The
    law then mixes the delayed v_k with the undelayed v_h and i_hk, and its
    cancellation :math:`Y v_h \\eta^{ref} - j\\omega_o i_{hk} = j\\omega_o Y v_k`
    fails by :math:`j\\omega_o Y (v_k - v_k(t-\\tau)) \\approx
    j\\omega_o\\tau Y \\dot v_k`: a term omega_o tau times the intended one (19
    at 50 ms);
  - ``aligned``: every input of the eta law is delayed by the same tau (the
    local measurements time-aligned with the remote one), which keeps the
    cancellation and leaves a plain delay in the loop;
  - ``estimated_admittance``: only v_k delayed, the law with the admittance
    estimated from the measured current,
    :math:`\\hat Y = \\bar\\imath_{hk}/(\\bar v_h - \\bar v_k(t-\\tau))`.  Then
    :math:`\\hat Y (\\bar v_h\\eta^{ref} - \\bar v_k^\\tau\\eta_k^\\tau) -
    \\jmath\\omega_o\\bar\\imath_{hk} = -\\hat Y \\bar v_k^\\tau(\\eta_k^\\tau -
    \\jmath\\omega_o)` exactly: the cancellation holds, and to first order
    (:math:`\\eta_k = \\jmath\\omega_o` and :math:`\\hat Y = Y` at the
    equilibrium) the law is the aligned one;
  - ``reduced_law``: only v_k delayed, the branch current computed from the
    two voltages, :math:`Y(\\bar v_h - \\bar v_k(t-\\tau))`, instead of measured:
    the known-admittance law is then exactly the reduced law
    :math:`-Y\\bar v_k(\\eta_k - \\jmath\\omega_o)` of the delayed voltage, the
    aligned placement again.

  The delay breaks the cancellation only where a fresh measured current
  meets a delayed voltage in the known-admittance law (``remote``).
* the aligned verdict's dependence on the machines' damping D
  (:func:`damping_sweep`).
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from blocks.signals import linear_block
from etadesign.analysis.delay_gain import delay_gain_map, gain_family, rightmost_root
from etadesign.analysis.linear import delayed_model, linearise, open_loop_at
from etadesign.analysis.margins import json_safe, mimo_margins
from etadesign.analysis.modes import electromechanical_modes, mode_table
from etadesign.cases import WSCC9_EXCITER, WSCC9_MACHINES, wscc9
from etadesign.ibr import ClosedLoop, IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.plants.network import network_plant
from etadesign.plants.wscc9 import (
    WSCC9_LOAD_STEP_BUS,
    WSCC9_RATINGS_MVA,
    wscc9_governor_data,
)
from etadesign.studies.result import StudyRecord

__all__ = ["DELAY_PLACEMENTS", "ETA_CURRENT", "ETA_LAWS", "MAP_PLACEMENTS", "MARGIN_OMEGA",
           "MARGIN_PLACEMENT", "PAPER_DELAY_POINTS", "DelayPlacement", "DesignStudyResult",
           "damping_sweep", "delay_gain_maps", "design_study", "eta_loop_factory", "margin_omega",
           "margins_table", "with_computed_branch_current", "wscc9_plant_with_damping"]

_V_K = ("plant.v_k_d", "plant.v_k_q")
_LAW_SOURCES = ("plant.v_k_d", "plant.v_k_q", "plant.v_h_d", "plant.v_h_q", "plant.i_hk_d",
                "plant.i_hk_q")
_LAW_DESTINATIONS = ("est_k.v_d", "est_k.v_q", "eta.v_k_d", "eta.v_k_q", "eta.v_h_d",
                     "eta.v_h_q", "eta.i_hk_d", "eta.i_hk_q")

#: Where the delay acts on the default (known-admittance) loop: the opened signals and, for
#: each, the inputs they feed (``None``: all).  The map's full list, with the law each
#: placement acts on, is :data:`MAP_PLACEMENTS`.
DELAY_PLACEMENTS: dict[str, tuple[list[str], list[str] | None]] = {
    "remote": (list(_V_K), None),
    "aligned": (list(_LAW_SOURCES), list(_LAW_DESTINATIONS)),
}

#: The eta laws a placement can act on: the known admittance with the measured branch
#: current, the estimated admittance, and the known admittance with the branch current
#: computed from the two voltages (the reduced law -Y v_k (eta_k - j omega_o)).
ETA_LAWS = ("known", "estimated", "reduced")


@dataclass(frozen=True)
class DelayPlacement:
    """A delay placement of the delay-gain map.

    Attributes
    ----------
    law : {"known", "estimated", "reduced"}
        The eta law of the closed loop (:data:`ETA_LAWS`, :func:`eta_loop_factory`).
    signals : tuple of str
        Source signals delayed.
    destinations : tuple of str or None
        The inputs they feed that see the delay (``None``: every one).
    description : str
        One line for the report.
    """

    law: str
    signals: tuple[str, ...]
    destinations: tuple[str, ...] | None
    description: str


#: The placements of the delay-gain map (see the module docstring).
MAP_PLACEMENTS: dict[str, DelayPlacement] = {
    "remote": DelayPlacement("known", _V_K, None,
                             "only v_k (and its CF estimate) delayed, known admittance and "
                             "measured i_hk: the law mixes delayed and undelayed signals and "
                             "gains a term ω_o τ times the intended one"),
    "aligned": DelayPlacement("known", _LAW_SOURCES, _LAW_DESTINATIONS,
                              "all inputs of the η law delayed together (equivalently, a "
                              "delay on the η current)"),
    "estimated_admittance": DelayPlacement("estimated", _V_K, None,
                                           "only v_k delayed, admittance estimated from the "
                                           "measured i_hk: the cancellation holds, equal to "
                                           "aligned to first order"),
    "reduced_law": DelayPlacement("reduced", _V_K, None,
                                  "only v_k delayed, i_hk computed from the two voltages "
                                  "(the reduced law −Y v_k (η_k − jω_o)): exactly aligned"),
}

#: The eta current reference, where the loop is opened for the margins.
ETA_CURRENT = ["eta.i_eta_d", "eta.i_eta_q"]

#: The map placement a delay on the eta current equals (the margins table's placement).
MARGIN_PLACEMENT = "aligned"

#: Frequency grid of the margins (rad/s).
MARGIN_OMEGA = np.logspace(-1, 4, 3000)

#: Phase of the delay per grid step (rad) added to the margins grid for tau > 0.
_DELAY_PHASE_STEP = 0.2

#: The method's (tau, K_eta) points: no delay with K = 1, 50 ms with K = 0.2.
PAPER_DELAY_POINTS = ((0.0, 1.0), (0.05, 0.2))


def with_computed_branch_current(cl: ClosedLoop) -> ClosedLoop:
    r"""The same closed loop with the eta law's branch current computed, not measured.

    A static block ``ihk`` forms :math:`\bar\imath_{hk} = Y(\bar v_h - \bar v_k)` from
    the plant's two voltages (Y the eta block's known admittance) and feeds the eta law's
    ``i_hk`` inputs; with it the known-admittance law is the reduced law
    :math:`-Y\bar v_k(\eta_k - \jmath\omega_o)` identically (for
    :math:`\eta^{ref} = \jmath\omega_o`).  The equilibrium is unchanged (the computed
    current equals the measured one there); checked on construction.
    """
    eta = next(s for s in cl.systems if s.name == "eta")
    y = complex(eta.values["Y"])
    D = np.array([[y.real, -y.imag, -y.real, y.imag], [y.imag, y.real, -y.imag, -y.real]])
    ihk = linear_block(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((2, 0)), D, name="ihk",
                       inputs=["v_h_d", "v_h_q", "v_k_d", "v_k_q"], outputs=["i_d", "i_q"])
    conn = [c for c in cl.connections if c[0] not in ("eta.i_hk_d", "eta.i_hk_q")]
    conn += [["ihk.v_h_d", "plant.v_h_d"], ["ihk.v_h_q", "plant.v_h_q"],
             ["ihk.v_k_d", "plant.v_k_d"], ["ihk.v_k_q", "plant.v_k_q"],
             ["eta.i_hk_d", "ihk.i_d"], ["eta.i_hk_q", "ihk.i_q"]]
    systems = list(cl.systems) + [ihk]          # stateless: the state vector is unchanged
    sys = ct.interconnect(
        systems, connections=conn, inplist=[[p] for p, _ in cl.ext_inputs],
        inputs=[n for _, n in cl.ext_inputs], outlist=[p for p, _ in cl.ext_outputs],
        outputs=[n for _, n in cl.ext_outputs], name=f"{cl.sys.name}_computed_ihk",
        check_unused=False)
    res = float(np.max(np.abs(sys.dynamics(0.0, cl.x0, cl.u0)), initial=0.0))
    if res > 1e-9:
        raise RuntimeError(f"with_computed_branch_current: the equilibrium moved (max |dx/dt| "
                           f"= {res:.3g}); the plant's i_hk is not Y (v_h - v_k)")
    return dataclasses.replace(cl, sys=sys, systems=systems, connections=conn, residual=res,
                               undo=[])


def eta_loop_factory(plant_params: dict[str, Any] | None = None,
                     config: dict[str, Any] | None = None, *,
                     plant_factory: Callable[..., Any] = thevenin_plant,
                     law: str = "known") -> Callable[[float], ClosedLoop]:
    """K_eta -> eta closed loop on a plant (no meters, no Padé delay).

    ``plant_factory`` is :func:`etadesign.plants.thevenin_plant` (default) or
    :func:`etadesign.plants.wscc9_plant`; both expose the IBR bus h and its
    adjacent bus k under the same signal names.  ``law`` (:data:`ETA_LAWS`):
    ``"known"`` admittance with the measured branch current, ``"estimated"``
    admittance, or ``"reduced"`` (known admittance, branch current computed from
    the voltages, :func:`with_computed_branch_current`).
    """
    if law not in ETA_LAWS:
        raise ValueError(f"eta_loop_factory: parameter 'law' = {law!r}; accepted: "
                         f"{list(ETA_LAWS)}")

    def make(K: float) -> ClosedLoop:
        cfg = dict(config or {})
        eta = {**cfg.pop("eta", {}), "K_eta": K}
        if law == "estimated":
            cfg["eta_options"] = {**cfg.get("eta_options", {}), "admittance": "estimated"}
        cl = build_closed_loop(plant_factory(**(plant_params or {})),
                               IBRConfig(control="eta", eta=eta, **cfg), meters=False)
        return with_computed_branch_current(cl) if law == "reduced" else cl
    return make


def _built_once(make: Callable[[float], ClosedLoop]) -> Callable[[float], ClosedLoop]:
    """``make`` with each gain's closed loop built once and shared.

    Sharing is safe: opening a loop (:func:`etadesign.analysis.linear.open_loop_at`)
    builds a new interconnection of the same subsystems and modifies none of them.
    """
    loops: dict[float, ClosedLoop] = {}

    def shared(K: float) -> ClosedLoop:
        if K not in loops:
            loops[K] = make(K)
        return loops[K]
    return shared


def margin_omega(tau: float) -> np.ndarray:
    """The margins grid, with a linear part resolving the delay's phase for tau > 0."""
    if tau <= 0:
        return MARGIN_OMEGA
    top = float(MARGIN_OMEGA[-1])
    n = int(math.ceil(top * tau / _DELAY_PHASE_STEP)) + 1
    return np.union1d(MARGIN_OMEGA, np.linspace(float(MARGIN_OMEGA[0]), top, n))


def margins_table(make: Callable[[float], ClosedLoop], gains: Sequence[float],
                  delays: Sequence[float], *,
                  on_loop: Callable[[Any, float, list[dict[str, Any]]], None] | None = None
                  ) -> list[dict[str, Any]]:
    r"""Margins of the loop opened at the eta current, per (K_eta, tau), stability-gated.

    For each gain the loop :math:`L(s)` opened at :data:`ETA_CURRENT` is linearised; for
    each delay the exact rightmost root of the delayed closed loop
    :math:`\dot x = A x + B_w C_z x(t-\tau)` (:func:`etadesign.analysis.delay_gain.
    rightmost_root`, structural zero roots left out) decides stability, and
    :func:`etadesign.analysis.margins.mimo_margins` gives the margins of
    :math:`L e^{-s\tau}`, blanked (``None`` in JSON) for an unstable loop.  ``on_loop(L,
    K, rows)``, if given, is called once per gain with the loop and that gain's rows (the
    report draws the loop's figures with it and records their names in the rows).

    Returns
    -------
    list of dict
        One row per (K_eta, tau): ``k_eta``, ``tau_s``, ``placement`` (``"aligned"``,
        :data:`MARGIN_PLACEMENT`), ``closed_loop_stable``, ``rightmost_root`` ([re, im],
        1/s), ``gain_margin``, ``gain_margin_db``, ``phase_crossover_rad_s``,
        ``phase_margin_deg`` with its crossover ``gain_crossover_rad_s`` and the delay
        margin at that crossover ``delay_margin_at_crossover_s``, the critical
        ``delay_margin_s`` with its crossover ``delay_margin_crossover_rad_s`` and phase
        margin there ``delay_margin_phase_margin_deg``, ``stability_margin``, ``method``.
    """
    for name, vals in (("gains", gains), ("delays", delays)):
        bad = [v for v in vals if not (isinstance(v, (int, float)) and math.isfinite(v)
                                       and v >= 0)]
        if bad:
            raise ValueError(f"margins_table: parameter {name!r} has {bad!r}; accepted: "
                             "finite values >= 0")
    rows = []
    for K in gains:
        ol = open_loop_at(make(K), ETA_CURRENT)
        L = ol.loop_transfer()
        k_rows = []
        for tau in delays:
            dm = delayed_model(None, ETA_CURRENT, tau, open_loop=ol)
            root = rightmost_root(dm.A0, dm.A1, tau)
            # below 0.1 rad/s the loop is dominated by the structural zero modes
            # (det(I + L(0)) = 0), where crossings carry no design information
            m = mimo_margins(L, delay=tau, omega=margin_omega(tau), rightmost_root=root)
            row = {"k_eta": K, "tau_s": tau, "placement": MARGIN_PLACEMENT,
                   **json_safe(_margin_summary(m))}
            k_rows.append(row)
        if on_loop is not None:
            on_loop(L, K, k_rows)
        rows += k_rows
    return rows


def delay_gain_maps(taus: Sequence[float], placements: Sequence[str] = ("remote", "aligned"),
                    *, plant_params: dict[str, Any] | None = None,
                    plant_factory: Callable[..., Any] = thevenin_plant, k_max: float = 5.0,
                    points: Sequence[tuple[float, float]] = PAPER_DELAY_POINTS,
                    rtol: float = 1e-2, progress: bool = False,
                    loop_factories: dict[str, Callable[[float], ClosedLoop]] | None = None
                    ) -> dict[str, dict[str, Any]]:
    """The delay-gain map K*(tau) for each named placement of :data:`MAP_PLACEMENTS`.

    Returns ``{placement: DelayGainMap.as_dict() + affinity_error, law, description}``;
    K* is bracketed to the relative tolerance ``rtol``.  ``loop_factories`` maps a law of
    :data:`ETA_LAWS` to its K -> closed loop (default: :func:`eta_loop_factory` of the
    plant, each closed loop built once for the placements sharing the law).
    """
    unknown = [p for p in placements if p not in MAP_PLACEMENTS]
    if unknown:
        raise ValueError(f"delay_gain_maps: parameter 'placements' has {unknown!r}; accepted: "
                         f"{list(MAP_PLACEMENTS)}")
    factories = dict(loop_factories or {})
    maps = {}
    for name in placements:
        pl = MAP_PLACEMENTS[name]
        if pl.law not in factories:
            factories[pl.law] = _built_once(eta_loop_factory(plant_params,
                                                             plant_factory=plant_factory,
                                                             law=pl.law))
        make = factories[pl.law]
        fam = gain_family(make, list(pl.signals),
                          destinations=None if pl.destinations is None else list(pl.destinations))
        dg = delay_gain_map(fam, taus, k_max=k_max, points=points,
                            progress=f"delay-gain map ({name} placement)" if progress else False,
                            rtol=rtol)
        maps[name] = {**dg.as_dict(), "affinity_error": fam.affinity_error, "law": pl.law,
                      "description": pl.description}
    return maps


@dataclass(frozen=True)
class DesignStudyResult(StudyRecord):
    """Result of :func:`design_study` (every field JSON-ready; ``result["margins"]`` reads
    a field).

    Attributes
    ----------
    operating_point : dict
        ``v_h_pu``, ``v_k_pu``, ``i_pu`` ([re, im]), ``P_pu``, ``Q_pu``,
        ``equilibrium_residual`` (and ``E_grid_pu``, ``delta_grid_deg`` on the Thevenin plant).
    modes, electromechanical_modes : list of dict
        The mode table of the eta closed loop (K_eta = 1), the structural zeros left out.
    margins : list of dict
        :func:`margins_table` rows (placement ``"aligned"``).
    delay_gain_map : dict
        :func:`delay_gain_maps` by placement.
    """

    operating_point: dict[str, Any]
    modes: list[dict[str, Any]]
    electromechanical_modes: list[dict[str, Any]]
    margins: list[dict[str, Any]]
    delay_gain_map: dict[str, dict[str, Any]]


def design_study(*, taus: Sequence[float] = (0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1),
                 gains: Sequence[float] = (0.2, 1.0), margin_delays: Sequence[float] = (0.0, 0.05),
                 k_max: float = 5.0,
                 placements: Sequence[str] = ("remote", "aligned", "estimated_admittance",
                                              "reduced_law"),
                 plant_params: dict[str, Any] | None = None,
                 plant_factory: Callable[..., Any] = thevenin_plant,
                 on_loop: Callable[[Any, float, list[dict[str, Any]]], None] | None = None,
                 progress: bool = False) -> DesignStudyResult:
    """Run the linear study (see the module docstring).

    Returns a :class:`DesignStudyResult`: ``operating_point``, ``modes``,
    ``electromechanical_modes``, ``margins`` (:func:`margins_table`, placement ``"aligned"``;
    ``on_loop`` is passed to it), ``delay_gain_map`` (:func:`delay_gain_maps`).
    """
    # one closed loop per gain, shared by the mode table, the margins and the maps
    make = _built_once(eta_loop_factory(plant_params, plant_factory=plant_factory))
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
    margins = margins_table(make, gains, margin_delays, on_loop=on_loop)
    maps = delay_gain_maps(taus, placements, plant_params=plant_params,
                           plant_factory=plant_factory, k_max=k_max, progress=progress,
                           loop_factories={"known": make})
    return DesignStudyResult(operating_point=opd, modes=[_mode_row(m) for m in modes],
                             electromechanical_modes=[_mode_row(m) for m in em],
                             margins=margins, delay_gain_map=maps)


def wscc9_plant_with_damping(D: float):
    """The 9-bus study plant (:func:`etadesign.plants.wscc9_plant` defaults) with damping D.

    D is the swing equation's damping (pu torque per pu speed, 100 MVA), the same on G1 and
    G3 (the data give none: D = 0); the rest is ``wscc9_plant()``'s assembly: two-axis
    machines, IEEE Type-1 exciters, TGOV1 governors, AGC, constant-impedance loads.
    """
    if not (isinstance(D, (int, float)) and math.isfinite(D) and D >= 0):
        raise ValueError(f"wscc9_plant_with_damping: parameter 'D' = {D!r} is outside the "
                         "accepted range [0, inf) pu")
    names = ("G1", "G3")
    machines = {n: dataclasses.replace(WSCC9_MACHINES[n], d=float(D)) for n in names}
    return network_plant(wscc9(original=False), machines, WSCC9_EXCITER,
                         wscc9_governor_data(names),
                         {"participation": {n: WSCC9_RATINGS_MVA[n] for n in names}},
                         ibr_bus=2, ibr_adjacent_bus=7, load_input_bus=WSCC9_LOAD_STEP_BUS)


def damping_sweep(dampings: Sequence[float], *, k_eta: float = 0.2, tau: float = 0.05,
                  placement: str = "aligned", plant: str = "thevenin") -> list[dict[str, Any]]:
    """Rightmost exact root of the delayed eta loop against the machines' damping D.

    Parameters
    ----------
    dampings : sequence of float
        D values (pu torque per pu speed on 100 MVA, >= 0): the Thevenin grid source's
        ``D`` (``plant="thevenin"``) or every 9-bus machine's (``plant="wscc9"``).
    k_eta, tau : float
        The point (default: the method's 50 ms with K_eta = 0.2).
    placement : str
        A placement of :data:`MAP_PLACEMENTS`.
    plant : {"thevenin", "wscc9"}

    Returns
    -------
    list of dict
        ``{"D": D, "rightmost_root": [re, im], "growth_rate_1_s": re, "stable": re < 0}``
        per D (structural zero roots left out).
    """
    if plant not in ("thevenin", "wscc9"):
        raise ValueError(f"damping_sweep: parameter 'plant' = {plant!r}; accepted: "
                         "['thevenin', 'wscc9']")
    if placement not in MAP_PLACEMENTS:
        raise ValueError(f"damping_sweep: parameter 'placement' = {placement!r}; accepted: "
                         f"{list(MAP_PLACEMENTS)}")
    for name, v in (("k_eta", k_eta), ("tau", tau)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ValueError(f"damping_sweep: parameter {name!r} = {v!r} is outside the "
                             "accepted range [0, inf)")
    bad = [d for d in dampings if not (isinstance(d, (int, float)) and math.isfinite(d)
                                       and d >= 0)]
    if bad:
        raise ValueError(f"damping_sweep: parameter 'dampings' has {bad!r}; accepted: finite "
                         "values >= 0 pu")
    pl = MAP_PLACEMENTS[placement]
    rows = []
    for D in dampings:
        if plant == "thevenin":
            make = eta_loop_factory({"D": float(D)}, law=pl.law)
        else:
            make = eta_loop_factory(plant_factory=lambda D=D: wscc9_plant_with_damping(D),
                                    law=pl.law)
        dm = delayed_model(make(k_eta), list(pl.signals), tau,
                           destinations=None if pl.destinations is None
                           else list(pl.destinations))
        r = rightmost_root(dm.A0, dm.A1, tau)
        rows.append({"D": float(D), "rightmost_root": [r.real, r.imag],
                     "growth_rate_1_s": r.real, "stable": bool(r.real < 0)})
    return rows


def _modes_without_structural_zeros(lin, zero_tol: float = 1e-3) -> list:
    """Mode table of ``lin`` without the structural zero modes (see :mod:`delay_gain`).

    The zero modes are repeated (defective) eigenvalues at the origin, which the
    mode table reports with a warning; that warning is expected here and kept
    back.  So is the note on a repeated *semisimple* eigenvalue (two identical
    filters, e.g. the 1 ms pair of the CF estimator at -1000 1/s): its cluster
    is one row of the table, with the joint participation.  Any other warning
    (a defective cluster away from the origin) is passed on.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        modes = mode_table(lin.A, list(lin.state_labels), n_dominant=3)
    for w in caught:
        near = re.search(r"near ([-+0-9.e]+)", str(w.message))
        if "(semisimple)" in str(w.message):
            continue
        if not (near and abs(float(near.group(1))) < zero_tol):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return [m for m in modes if abs(m.eigenvalue) > zero_tol]


def _mode_row(m) -> dict[str, Any]:
    """A mode without its full participation vector (kept: the dominant states)."""
    d = m.as_dict()
    d.pop("participation", None)
    return d


def _margin_summary(m) -> dict[str, Any]:
    """The table row of a Margins: every margin None for an unstable loop."""
    return {"closed_loop_stable": m.closed_loop_stable, "rightmost_root": m.rightmost_root,
            "gain_margin": m.gain_margin, "gain_margin_db": m.gain_margin_db,
            "phase_crossover_rad_s": m.phase_crossover_frequency,
            "phase_margin_deg": m.phase_margin_deg,
            "gain_crossover_rad_s": m.gain_crossover_frequency,
            "delay_margin_at_crossover_s": m.delay_margin_at_crossover,
            "delay_margin_s": m.delay_margin,
            "delay_margin_crossover_rad_s": m.delay_margin_frequency,
            "delay_margin_phase_margin_deg": m.delay_margin_phase_margin_deg,
            "stability_margin": m.stability_margin, "method": m.method}
