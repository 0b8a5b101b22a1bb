"""IBR assemblies: an inverter composed of swappable parts, closed around a plant.

An IBR is the composition of

* an **outer control** (frequency droop + voltage PI, giving the slow
  reference :math:`\\bar\\imath^{ref_o}`), or the REGFM_A1 voltage controller;
* an optional **eta-control** adding :math:`\\bar\\imath_\\eta` to the reference;
* a **limiter** (circle limiter with back-calculation);
* an **inner control** (current-loop lags);
* **estimators** of the complex frequency at the buses it measures;
* optionally a **delay** on the remote measurement.

The three ready assemblies are ``"standard"`` (droop + PI), ``"eta"``
(Standard's outer loops plus eta-control, K_eta = 1, T_wo = 50 s) and
``"regfm_a1"`` (grid-forming voltage source behind X_L).  Signal flow of the
current-source assemblies (network frame ``_net``, control frame ``_c``)::

     plant.v_h --[est_h]--omega_h--[droop]--i_d_o--+
     plant.|v_h| --------------[voltage PI]--i_q_o-+--(+)--i_ref_c--[limiter]--i_lim
     plant.v_k --[delay]--[est_k]--eta_k--[eta]--i_eta--[to c]--+       |        |
                                            ^------- i_wu ---------------+   [inner]
                                                                              i_c --> plant
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import control as ct
import numpy as np

from blocks.converter import inner_current_loop
from blocks.core import check_choice, check_positive_int
from blocks.estimators import cf_filter, cf_meter_bank, cf_pll
from blocks.eta import eta_control
from blocks.kalman import cf_kalman
from blocks.limiter import circle_limiter
from blocks.outer import frequency_droop, voltage_pi
from blocks.regfm import regfm_a1
from blocks.signals import complex_sum, pade_delay, rotation

if TYPE_CHECKING:
    from etadesign.fast.compile import ParameterInfo

__all__ = ["CONTROLS", "ESTIMATORS", "IBRConfig", "build_closed_loop", "ClosedLoop",
           "subsystem_inputs"]

CONTROLS = ("standard", "eta", "regfm_a1", "none")
ESTIMATORS = ("filter", "pll", "kalman")
#: Engines :func:`initialise` evaluates the equilibrium with.
INIT_ENGINES = ("python-control", "fast")

#: Time constant of the CF meters that give the "measured" mu variant (s).
METER_T = 0.01


@dataclass
class IBRConfig:
    """Choice of parts and their parameters for one IBR.

    Parameters
    ----------
    control : {"standard", "eta", "regfm_a1", "none"}
        Assembly; ``"none"`` for a plant without an IBR (the all-machine
        original system).
    estimator : {"filter", "pll", "kalman"}
        CF estimator of the controls: the derivative filter ``cf_filter``
        (an "ideal" measurement of bandwidth 1/T_m), the SRF-PLL pair
        ``cf_pll`` or the steady-state Kalman estimator ``cf_kalman``
        (:mod:`blocks.kalman`; ``estimator_params`` takes its noise densities).
    delay : float
        Delay of the remote measurement (s); 0 for none.  Represented by a
        Padé approximation of order ``delay_order`` in this closed loop.
    droop, vpi, eta, limiter, inner, estimator_params, regfm : dict
        Parameter overrides of each part (see the block factories).
    backcalc : {"eta", "reference"}
        Back-calculation form of the limiter.
    """

    control: str = "eta"
    estimator: str = "filter"
    delay: float = 0.0
    delay_order: int = 3
    droop: Mapping[str, Any] = field(default_factory=dict)
    vpi: Mapping[str, Any] = field(default_factory=dict)
    eta: Mapping[str, Any] = field(default_factory=dict)
    eta_options: Mapping[str, Any] = field(default_factory=dict)
    limiter: Mapping[str, Any] = field(default_factory=dict)
    backcalc: str = "eta"
    inner: Mapping[str, Any] = field(default_factory=dict)
    estimator_params: Mapping[str, Any] = field(default_factory=dict)
    regfm: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice("IBRConfig", "control", self.control, CONTROLS)
        check_choice("IBRConfig", "estimator", self.estimator, ESTIMATORS)
        check_choice("IBRConfig", "backcalc", self.backcalc, ("eta", "reference"))
        d = self.delay
        if isinstance(d, (bool, np.bool_)) or not isinstance(d, numbers.Real):
            raise TypeError(f"IBRConfig: parameter 'delay' = {d!r} has type {type(d).__name__}; "
                            "expected a real number in the accepted range [0, inf) s")
        if not (np.isfinite(d) and d >= 0):
            raise ValueError(f"IBRConfig: parameter 'delay' = {d!r} is outside the "
                             "accepted range [0, inf) s")
        self.delay = float(d)
        self.delay_order = check_positive_int("IBRConfig", "delay_order", self.delay_order)
        for name in ("droop", "vpi", "eta", "eta_options", "limiter", "inner",
                     "estimator_params", "regfm"):
            v = getattr(self, name)
            if not isinstance(v, Mapping):
                raise TypeError(f"IBRConfig: parameter {name!r} = {v!r} has type "
                                f"{type(v).__name__}; expected a mapping of parameter names to "
                                "values (e.g. {'R': 0.05})")
            bad = [k for k in v if not isinstance(k, str)]
            if bad:
                raise TypeError(f"IBRConfig: parameter {name!r} has key(s) {bad}; expected "
                                "parameter names (str)")


@dataclass
class ClosedLoop:
    """An IBR closed around a plant, with its equilibrium.

    Attributes
    ----------
    sys : control.InterconnectedSystem
        The interconnection, with external inputs ``dG_load``, ``dB_load``.
    x0 : ndarray
        Equilibrium state (``max |dx/dt| < 1e-9`` is checked on construction), solved
        by :func:`initialise` with the engine the loop was built for: the python-control
        system (its public ``output`` and ``dynamics``) or the compiled model
        (:meth:`fused`).  The two points agree to the rounding of the evaluations (the same
        rule from the same seed).
    residual : float
        max |dx/dt| at ``x0``, on that engine's evaluation.
    u0 : ndarray
        Nominal external input (zeros).
    config : IBRConfig
    plant : Block
    buses : tuple of str
        Buses whose voltages are outputs ``v_<bus>_d``, ``v_<bus>_q`` (``h``,
        ``k`` for the Thevenin plant, the bus numbers for a network plant).
    ibr_bus : str
        Which of them is the IBR's terminal bus.
    systems, connections, ext_inputs, ext_outputs : list
        The recipe of the interconnection (subsystems, ``[destination,
        source]`` pairs, ``(subsystem input, name)`` and ``(subsystem output,
        name)``), so that it can be rebuilt with loops opened.

    Notes
    -----
    A closed loop answers the attributes of its python-control system:
    any public attribute it does not define itself is read from ``sys``
    (``cl.input_labels``, ``cl.output_labels``, ``cl.state_labels``,
    ``cl.nstates``, ``cl.ninputs``, ``cl.noutputs``, ``cl.name``, ...), so
    ``cl.nstates == cl.sys.nstates``.  Its own attributes and methods come
    first: ``cl.outputs(x)`` is the named outputs at a state, not the
    system's ``outputs``; the python-control functions take ``cl.sys``
    (``control.linearize(cl.sys, cl.x0, cl.u0)``).
    """

    sys: ct.InterconnectedSystem
    x0: np.ndarray
    u0: np.ndarray
    config: IBRConfig
    plant: Any
    buses: tuple[str, ...] = ("h", "k")
    ibr_bus: str = "h"
    residual: float = float("nan")
    systems: list = field(default_factory=list)
    connections: list = field(default_factory=list)
    ext_inputs: list = field(default_factory=list)
    ext_outputs: list = field(default_factory=list)
    undo: list = field(default_factory=list)

    def __getattr__(self, name: str) -> Any:
        # called only for attributes the closed loop lacks: read them from its system
        sys = self.__dict__.get("sys")
        if name.startswith("_") or sys is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        try:
            return getattr(sys, name)
        except AttributeError:
            raise AttributeError(f"{type(self).__name__!r} object and its system have no "
                                 f"attribute {name!r}") from None

    def __dir__(self) -> list[str]:
        sys = self.__dict__.get("sys")
        extra = [] if sys is None else [n for n in dir(sys) if not n.startswith("_")]
        return sorted(set(super().__dir__()) | set(extra))

    def __repr__(self) -> str:
        sys = self.__dict__.get("sys")
        if sys is None:
            return f"{type(self).__name__}(control={self.config.control!r}, not built)"
        return (f"{type(self).__name__}(control={self.config.control!r}, "
                f"buses={list(self.buses)}, ibr_bus={self.ibr_bus!r}, "
                f"{sys.nstates} states, inputs={list(sys.input_labels)}, "
                f"{sys.noutputs} outputs, residual={self.residual:.1e})")

    def interconnect(self, *, extra_inputs: list[tuple[list[str], str]] = (),
                     extra_outputs: list[tuple[str, str]] = (),
                     drop: set[tuple[str, str]] = frozenset(),
                     name: str | None = None) -> ct.InterconnectedSystem:
        """The same interconnection with connections dropped and signals added.

        Parameters
        ----------
        extra_inputs : list of (destinations, name)
            New external inputs, each feeding the listed subsystem inputs.
        extra_outputs : list of (source, name)
            New external outputs.
        drop : set of (destination, source)
            Connections to remove (to open a loop).

        The subsystems and their order are unchanged, so the state vector is
        the same as ``self.sys``'s.
        """
        conn = [c for c in self.connections if (c[0], c[1]) not in drop]
        known = {(c[0], c[1]) for c in self.connections}
        missing = sorted(set(drop) - known)
        if missing:
            raise ValueError(f"interconnect: no such connection(s) {missing}")
        return ct.interconnect(             # False: python-control reads [] as one empty link
            self.systems, connections=conn or False,
            inplist=[[p] for p, _ in self.ext_inputs] + [list(d) for d, _ in extra_inputs],
            inputs=[n for _, n in self.ext_inputs] + [n for _, n in extra_inputs],
            outlist=[p for p, _ in self.ext_outputs] + [p for p, _ in extra_outputs],
            outputs=[n for _, n in self.ext_outputs] + [n for _, n in extra_outputs],
            name=name or f"{self.sys.name}_modified", check_unused=False)

    def fused(self):
        """The interconnection compiled into one right-hand side (cached).

        See :func:`etadesign.fast.compile_system` (the network plant enters
        through its DAE form, :meth:`NetworkPlant.algebraic_trace`).
        """
        if getattr(self, "_fused", None) is None:
            from etadesign.fast import compile_system

            self._fused = compile_system(self.sys)
        return self._fused

    def parameters(self) -> list[ParameterInfo]:
        """Every block parameter of the loop, as the fast engine addresses it.

        Returns
        -------
        list of etadesign.fast.compile.ParameterInfo
            One record per parameter: ``name`` (``"<block>.<param>"``, the key of
            ``simulate(..., params=...)`` and ``FusedSystem.with_params``), ``value``,
            ``unit``, ``range`` (interval text), ``low``, ``high``, ``kind``
            (``"real"`` or ``"complex"``) and ``description``.
        """
        from etadesign.fast.compile import parameter_table

        return parameter_table(self.sys)

    def rhs(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """dx/dt of the closed loop."""
        return np.asarray(self.sys.dynamics(0.0, x, self.u0 if u is None else u), dtype=float)

    def outputs(self, x: np.ndarray, u: np.ndarray | None = None) -> dict[str, float]:
        """Named outputs at state ``x``."""
        y = self.sys.output(0.0, x, self.u0 if u is None else u)
        return dict(zip(self.sys.output_labels, y, strict=True))

    def signals(self, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The input of every subsystem at ``(x, u)`` (python-control's internal order:
        the subsystems in turn, each its inputs); on the compiled model when it exists
        (:meth:`FusedSystem.signals`), else :func:`subsystem_inputs`."""
        u = self.u0 if u is None else u
        fused = self.__dict__.get("_fused")
        if fused is not None:
            return fused.signals(np.asarray(x, dtype=float), np.asarray(u, dtype=float))
        return subsystem_inputs(self.sys, x, u)

    def state_index(self, name: str) -> int:
        """Index of a state given as ``'<subsystem>_<state>'``."""
        return self.sys.state_labels.index(name)


def subsystem_inputs(sys: ct.InterconnectedSystem, x: np.ndarray, u: np.ndarray,
                     t: float = 0.0) -> np.ndarray:
    """The input of every subsystem of an interconnection at ``(t, x, u)``.

    :math:`s = C y(x, s) + B u` (``connect_map``, ``input_map``) by sweeps over the
    subsystems' public ``output`` functions until it stops changing (at most one sweep
    per subsystem, plus one, when there is no algebraic loop).  The order is
    python-control's: the subsystems of ``sys.syslist`` in turn, each its inputs.

    Raises
    ------
    RuntimeError
        If the sweeps do not settle (an algebraic loop).
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    bu = sys.input_map @ np.asarray(u, dtype=float).reshape(-1)
    s = bu.copy()
    for _ in range(len(sys.syslist) + 1):
        ys, ix, iu = [], 0, 0
        for sub in sys.syslist:
            ys.append(np.asarray(sub.output(t, x[ix:ix + sub.nstates],
                                            s[iu:iu + sub.ninputs]), dtype=float).reshape(-1))
            ix, iu = ix + sub.nstates, iu + sub.ninputs
        new = sys.connect_map @ np.concatenate(ys) + bu if ys else bu
        if np.array_equal(new, s):
            return s
        s = new
    raise RuntimeError(f"subsystem_inputs: the signals of {sys.name!r} do not settle "
                       "(algebraic loop)")


def _estimator(kind: str, name: str, params: Mapping[str, Any]):
    make = {"filter": cf_filter, "pll": cf_pll, "kalman": cf_kalman}[kind]
    return make(name=name, **params)


def build_closed_loop(plant, config: IBRConfig | None = None, *,
                      meters: bool = True, engine: str = "python-control") -> ClosedLoop:
    """Close an IBR assembly around a plant and initialise it.

    Parameters
    ----------
    plant : Block
        A plant with the interface of :func:`etadesign.plants.thevenin_plant`
        (``source="current"`` for Standard/eta, ``"voltage"`` for REGFM_A1).
    config : IBRConfig
        Parts and parameters (default: eta-control, ideal estimator).
    meters : bool
        Add CF meters (``cf_filter`` with T_m = 10 ms) on every bus voltage;
        their outputs ``rho_meas_<bus>``, ``omega_meas_<bus>`` give the
        measured mu variant.  They observe only and never feed back.
    engine : {"python-control", "fast"}
        The engine the loop will run on, which :func:`initialise` evaluates the
        equilibrium with: python-control's public ``output`` and ``dynamics``, or the
        compiled model (:meth:`ClosedLoop.fused`, loaded from the model cache when it is
        there, compiled and stored otherwise), so that a loop run on the compiled engine
        never generates the python-control functions of its blocks or its plant.  The
        two equilibria agree to the network solve's rounding.

    Returns
    -------
    ClosedLoop
    """
    if config is not None and not isinstance(config, IBRConfig):
        raise TypeError(f"build_closed_loop: parameter 'config' = {config!r} has type "
                        f"{type(config).__name__}; expected an IBRConfig (or None)")
    if engine not in INIT_ENGINES:
        raise ValueError(f"build_closed_loop: parameter 'engine' = {engine!r} is not one of "
                         f"{list(INIT_ENGINES)}")
    cfg = config or IBRConfig()
    op = plant.operating_point
    want = {"regfm_a1": "voltage", "none": None}.get(cfg.control, "current")
    if plant.source != want:
        raise ValueError(f"build_closed_loop: control {cfg.control!r} needs a plant with "
                         f"source={want!r}, got {plant.source!r}")
    if cfg.control in ("standard", "eta"):
        # the limiter must pass the operating-point current, or no equilibrium exists
        lim_values = circle_limiter.spec(backcalc=cfg.backcalc).resolve(cfg.limiter,
                                                                        owner="limiter")
        _check_current_limit("limiter", "i_max", lim_values["i_max"], op.i)
    elif cfg.control == "regfm_a1" and "I_max" in getattr(plant, "values", {}):
        _check_current_limit("plant", "I_max", plant.values["I_max"], op.i)
    systems = [plant]
    conn: list[list[str]] = []
    labels = list(plant.output_labels)
    network_buses = [lab[2:-2] for lab in labels if lab.startswith("V_") and lab.endswith("_d")]
    if network_buses:
        buses = tuple(network_buses)
        bus_src = {b: (f"plant.V_{b}_d", f"plant.V_{b}_q") for b in buses}
        ibr_bus = str(getattr(plant, "ibr_bus", "2"))
    else:
        buses = ("h", "k")
        bus_src = {b: (f"plant.v_{b}_d", f"plant.v_{b}_q") for b in buses}
        ibr_bus = "h"
    outs: list[tuple[str, str]] = []
    for b in buses:
        outs += [(bus_src[b][0], f"v_{b}_d"), (bus_src[b][1], f"v_{b}_q")]
    if network_buses and cfg.control != "none":
        # the IBR bus and its adjacent bus under the assembly's own names too
        outs += [(f"plant.{n}", n) for n in ("v_h_d", "v_h_q", "v_k_d", "v_k_q")]
    for name in ("v_h_mag", "P", "Q", "i_mag", "omega_g", "solvable"):
        if name in labels:
            outs.append((f"plant.{name}", name))
    if "i_hk_d" in labels and cfg.control != "none":
        outs += [("plant.i_hk_d", "i_net_d"), ("plant.i_hk_q", "i_net_q")]
    machine_outs = [lab for lab in labels
                    if lab.startswith(("omega_G", "P_G", "Q_G", "delta_G", "i_d_G", "i_q_G"))
                    or lab == "omega_coi"]
    outs += [(f"plant.{lab}", lab) for lab in machine_outs]

    def link(dst: str, src: str) -> None:
        conn.append([dst, src])

    if cfg.control == "none":
        pass
    elif cfg.control == "regfm_a1":
        v_h = op.v_h
        e0 = v_h + 1j * plant.values["X_L"] * op.i
        gfm = regfm_a1(name="gfm", **{"P_ref": op.P, "Q_ref": op.Q, "V_ref": abs(v_h),
                                      "E0": abs(e0), "delta0": float(np.angle(e0)),
                                      **cfg.regfm})
        systems.append(gfm)
        link("plant.e_d", "gfm.e_d")
        link("plant.e_q", "gfm.e_q")
        link("gfm.P", "plant.P")
        link("gfm.Q", "plant.Q")
        link("gfm.v_mag", "plant.v_h_mag")
        outs += [("gfm.omega", "omega_ctrl"), ("gfm.E", "E")]
    else:
        i_c0 = op.i  # control frame = network frame at the operating point (v_h on the d axis)
        est_h = _estimator(cfg.estimator, "est_h", cfg.estimator_params)
        droop = frequency_droop(name="droop", **{"i_d0": i_c0.real, **cfg.droop})
        vpi = voltage_pi(name="vpi", **{"v_ref": abs(op.v_h), "i_q0": i_c0.imag, **cfg.vpi})
        lim = circle_limiter(name="limiter", backcalc=cfg.backcalc, **cfg.limiter)
        inner = inner_current_loop(name="inner", **cfg.inner)
        systems += [est_h, droop, vpi, lim, inner]
        link("est_h.v_d", "plant.v_h_d")
        link("est_h.v_q", "plant.v_h_q")
        link("droop.omega", "est_h.omega")
        link("vpi.v_mag", "plant.v_h_mag")
        link("inner.i_ref_d", "limiter.i_lim_d")
        link("inner.i_ref_q", "limiter.i_lim_q")
        link("plant.i_d", "inner.i_d")
        link("plant.i_q", "inner.i_q")
        outs += [("inner.i_d", "i_d"), ("inner.i_q", "i_q"), ("est_h.omega", "omega_ctrl"),
                 ("limiter.sigma", "sigma")]
        if cfg.control == "standard":
            link("limiter.i_ref_d", "droop.i_d_ref")
            link("limiter.i_ref_q", "vpi.i_q_ref")
            if cfg.backcalc == "eta":
                # no eta integrator to act on: feed a zero eta current
                systems.append(_zero_source())
                link("limiter.i_eta_d", "zero.y")
                link("limiter.i_eta_q", "zero.y")
        else:
            # the known admittance is the plant's transformer h-k unless overridden
            y_t = 1 / complex(plant.values["R_t"], plant.values["X_t"])
            eta = eta_control(name="eta", **cfg.eta_options, **{"Y": y_t, **cfg.eta})
            cf_in = {n for n in eta.spec.inputs if n.startswith(("rho_", "omega_"))}
            # local variant (target=0) measures eta_k; remote (1) holds eta_k, measures eta_h
            remote = cf_in == {"rho_h", "omega_h"}
            if "v_k_d" not in eta.spec.inputs or not (remote or cf_in == {"rho_k", "omega_k"}):
                raise ValueError("build_closed_loop: the assembly takes the single-branch "
                                 "eta-control (n_branches=1, target=0 local or 1 remote)")
            if remote:  # i_eta = +K_eta Y dv_h: positive feedback through the network
                import warnings

                from etadesign.plants.remote_eta import (
                    RemoteEtaGainWarning,
                    remote_eta_gain_bound,
                )
                k_eta, bound = float(eta.values["K_eta"]), remote_eta_gain_bound(
                    plant, eta.values["Y"])
                if k_eta >= bound:
                    warnings.warn(RemoteEtaGainWarning(
                        f"build_closed_loop: remote eta-control parameter 'K_eta' = {k_eta:g} "
                        f"is at or above this plant's bound 1/Re(Y Z_hh) = {bound:.4g} "
                        "(X_t/(X_t + X_k) for a reactive path): the closed loop is unstable"),
                        stacklevel=2)
            est_k = _estimator(cfg.estimator, "est_k", cfg.estimator_params)
            rot = rotation(name="rot_eta", direction="to_frame")
            add = complex_sum(name="iref_sum", n_terms=2)
            systems += [eta, rot, add] if remote else [eta, est_k, rot, add]
            vk = ("plant.v_k_d", "plant.v_k_q")
            if cfg.delay > 0:
                dly = pade_delay(tau=cfg.delay, order=cfg.delay_order, n_signals=2,
                                 name="delay", signals=["v_d", "v_q"])
                systems.append(dly)
                link("delay.v_d", "plant.v_k_d")
                link("delay.v_q", "plant.v_k_q")
                vk = ("delay.v_d_del", "delay.v_q_del")
            if not remote:
                link("est_k.v_d", vk[0])
                link("est_k.v_q", vk[1])
            link("eta.v_k_d", vk[0])
            link("eta.v_k_q", vk[1])
            for a in ("d", "q"):
                link(f"eta.v_h_{a}", f"plant.v_h_{a}")
                link(f"eta.i_hk_{a}", f"plant.i_hk_{a}")
                link(f"eta.i_wu_{a}", f"limiter.i_wu_{a}")
                link(f"rot_eta.x_{a}", f"eta.i_eta_{a}")
                link(f"iref_sum.x2_{a}", f"rot_eta.y_{a}")
                link(f"limiter.i_ref_{a}", f"iref_sum.y_{a}")
                if cfg.backcalc == "eta":
                    link(f"limiter.i_eta_{a}", f"eta.i_eta_{a}")
            cf_src, cf_bus = ("est_h", "h") if remote else ("est_k", "k")
            link(f"eta.rho_{cf_bus}", f"{cf_src}.rho")
            link(f"eta.omega_{cf_bus}", f"{cf_src}.omega")
            link("rot_eta.cos", "plant.cos")
            link("rot_eta.sin", "plant.sin")
            link("iref_sum.x1_d", "droop.i_d_ref")
            link("iref_sum.x1_q", "vpi.i_q_ref")
            if cfg.backcalc == "reference":
                raise ValueError("build_closed_loop: backcalc='reference' acts in the control "
                                 "frame; use backcalc='eta' with eta-control")
            outs += [("eta.i_eta_d", "i_eta_d"), ("eta.i_eta_q", "i_eta_q")]
    if meters:
        systems.append(cf_meter_bank(name="meters", buses=buses, T_m=METER_T))
        for b in buses:
            link(f"meters.v_{b}_d", bus_src[b][0])
            link(f"meters.v_{b}_q", bus_src[b][1])
            outs += [(f"meters.rho_{b}", f"rho_meas_{b}"),
                     (f"meters.omega_{b}", f"omega_meas_{b}")]
    ext_inputs = [("plant.dG_load", "dG_load"), ("plant.dB_load", "dB_load")]
    sys = ct.interconnect(      # False: python-control reads [] as one empty connection
        systems, connections=conn or False,
        inplist=[p for p, _ in ext_inputs], inputs=[n for _, n in ext_inputs],
        outlist=[o[0] for o in outs], outputs=[o[1] for o in outs],
        name=f"{cfg.control}_closed_loop", check_unused=False,
    )
    cl = ClosedLoop(sys=sys, x0=np.zeros(sys.nstates), u0=np.zeros(sys.ninputs),
                    config=cfg, plant=plant, buses=buses, ibr_bus=ibr_bus, systems=systems,
                    connections=conn, ext_inputs=ext_inputs, ext_outputs=outs)
    if cfg.control == "none":
        seed = {}
    elif cfg.control == "regfm_a1":
        seed = {"gfm_P_f": op.P, "gfm_Q_f": op.Q, "gfm_V_f": abs(op.v_h),
                "gfm_delta": gfm.values["delta0"]}
    else:
        seed = {"inner_i_d": op.i.real, "inner_i_q": op.i.imag}
    initialise(cl, seed, engine=engine)
    return cl


def _check_current_limit(owner: str, name: str, limit: float, i_op: complex) -> None:
    """Refuse a current limit below the operating-point current |i| of the power flow."""
    i_mag = abs(complex(i_op))
    if limit < i_mag:
        raise ValueError(f"build_closed_loop: {owner} parameter {name!r} = {limit!r} pu is "
                         f"below the operating-point current |i| = {i_mag:.6g} pu; accepted: "
                         f"{name} >= {i_mag:.6g} pu (no equilibrium exists with the current "
                         "limited at the operating point)")


def _zero_source():
    from blocks.core import BlockSpec
    spec = BlockSpec(name="zero", states=(), inputs=(), outputs=("y",), params=(),
                     output=lambda x, u, p, m: {"y": 0})
    return spec.build(name="zero")


def initialise(cl: ClosedLoop, seed: Mapping[str, float] | None = None, tol: float = 1e-9,
               sweeps: int = 20, *, engine: str = "python-control") -> None:
    """Set ``cl.x0`` to the equilibrium by propagating each block's steady-state rule.

    ``seed`` holds states known from the plant's power flow (the converter
    current): they are kept, which cuts the algebraic loops of the steady
    state (propagating through a proportional gain above one would diverge).
    The other blocks are visited in order and each block's states are set
    from its present inputs (``Block.initial_state``, Gauss-Seidel: later
    blocks see the updates of earlier ones); sweeps repeat until the states
    stop changing.  The result is checked:
    ``max |dx/dt| < tol``, otherwise a ``RuntimeError`` names the worst state.

    ``engine`` says what evaluates the subsystems' inputs and the residual:

    * ``"python-control"``: :func:`subsystem_inputs` and ``sys.dynamics``
      (python-control's public evaluations);
    * ``"fast"``: the compiled model :meth:`ClosedLoop.fused` (loaded from the model
      cache when it is there), its :meth:`~etadesign.fast.FusedSystem.signals` and
      :meth:`~etadesign.fast.FusedSystem.rhs`, with the network's algebraic solve
      restarted from the operating point's solution before and after, so that the
      point does not depend on earlier evaluations and no run on the compiled engine
      starts from the initialisation's warm start.

    The rule is the same, and so is the point, to the rounding of the evaluations
    (1.1e-11 on the 9-bus eta loop, 3.3e-12 on the Thevenin one; ``tests/test_warm_start.py``).
    On the compiled model a point the rule leaves above ``tol`` is polished by Newton's
    method with the exact Jacobian (:meth:`~etadesign.fast.FusedSystem.equilibrium`,
    least-squares steps from it) before the check.
    """
    if engine not in INIT_ENGINES:
        raise ValueError(f"initialise: parameter 'engine' = {engine!r} is not one of "
                         f"{list(INIT_ENGINES)}")
    sys = cl.sys
    u0 = np.asarray(cl.u0, dtype=float)
    if engine == "fast":
        model = cl.fused()
        model.refresh_parameters(reseed=True)

        def inputs(x: np.ndarray) -> np.ndarray:
            return model.signals(x, u0)

        def rhs(x: np.ndarray) -> np.ndarray:
            return model.rhs(x, u0)
    else:
        def inputs(x: np.ndarray) -> np.ndarray:
            return subsystem_inputs(sys, x, u0)

        def rhs(x: np.ndarray) -> np.ndarray:
            return cl.rhs(x, u0)

    x = np.zeros(sys.nstates)
    fixed = np.zeros(sys.nstates, dtype=bool)
    for name, val in (seed or {}).items():
        x[sys.state_labels.index(name)] = val
        fixed[sys.state_labels.index(name)] = True
    blocks, off, iu = [], 0, 0
    for s in sys.syslist:
        blocks.append((s, off, iu))
        off, iu = off + s.nstates, iu + s.ninputs
    for _ in range(sweeps):
        x_old = x.copy()
        for s, off, iu in blocks:
            if not s.nstates:
                continue
            ulist = inputs(x)
            xs = s.initial_state(ulist[iu:iu + s.ninputs])
            if xs is None:
                raise RuntimeError(f"initialise: block {s.name!r} has no steady-state rule")
            keep = fixed[off:off + s.nstates]
            x[off:off + s.nstates] = np.where(keep, x[off:off + s.nstates], xs)
        if np.max(np.abs(x - x_old)) < 1e-15:
            break
    res = np.abs(rhs(x))
    if engine == "fast" and res.size and not res.max() <= tol:
        # the network's solve stops at max|h| <= 1e-12, and a 1 ms lag turns that into
        # 1e-9 of dx/dt: polish by Newton's method with the compiled model's exact Jacobian
        try:
            x, _ = model.equilibrium(x, u0, tol=tol)
        except RuntimeError:            # EquilibriumError: the check below names the state
            pass
        res = np.abs(rhs(x))
    if engine == "fast":
        model.refresh_parameters(reseed=True)
    worst = int(np.argmax(res)) if res.size else 0
    cl.x0, cl.residual = x, float(res.max() if res.size else 0.0)
    if cl.residual > tol:
        raise RuntimeError(f"initialise: no equilibrium; max |dx/dt| = {cl.residual:.3g} at "
                           f"state {sys.state_labels[worst]!r}")
