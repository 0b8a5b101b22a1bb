r"""Full-network plant: every bus of a case, its machines, exciters, governors, AGC and one IBR.

::

        machines (two-axis / classical /     IBR at bus h (current source in its control
        GENROU / GENSAL) + exciters (IEEE    frame, or voltage source behind X_L)
        T1 / IEEEX1 / SEXS) + governors
        (TGOV1 / IEEEG1)
        + AGC on the CoI frequency                      |
                 |  i_m(x, v)                           |  i_ibr(u, v)
                 v                                      v
        +------------------------------------------------------------------+
        |  network: Y_bus of the branches in service, constant-impedance   |
        |  loads and fault shunts folded in, every bus kept                |
        +------------------------------------------------------------------+

One python-control ``NonlinearIOSystem`` (:class:`NetworkPlant`).  Its state is the
concatenation of the device blocks' states (machine, then its exciter and governor, for each
machine; the AGC last); its update function evaluates the device blocks' own lambdified
functions (:mod:`blocks.machines`, :mod:`blocks.exciters`, :mod:`blocks.governors`), and its
output function solves the network.  Per unit on the case base (100 MVA), network frame
rotating at :math:`\omega_s = 2\pi f` and turned so that the IBR terminal voltage (bus h) has
angle zero at the operating point: the power-flow angles minus the angle of bus h.

Network solution
----------------
The network is written once, as the residual of the plant's DAE form
(:mod:`etadesign.plants.network_trace`): Kirchhoff's current law at every bus in sparse
nodal form, :math:`h_b = r_b(\sum_j Y_{bj}\bar v_j - \sum_{d\,@\,b}\bar\imath_d(x, u,
\bar v_b) - \dots) = 0`, the unknowns :math:`z` the voltages of all buses, the values of
:math:`Y` (branches in service, bus shunts, constant-impedance loads and fault shunts, on a
fixed pattern that covers every branch and every diagonal) parameters of the form, and the
device currents :math:`\bar\imath_d` those of the machines and the IBR.  The compiled engine
compiles that residual; this plant's python-control update and output functions evaluate
the same expressions, lambdified once, and solve :math:`z` by the same Newton iteration
(:func:`~etadesign.plants.network_trace.newton_solve`: the nonzero entries of
:math:`\partial h/\partial z` from the symbolic derivative, a dense LU up to
:data:`SPARSE_Z_MIN` unknowns and SuperLU above, step halving, to :math:`\max|h| <
10^{-12}` pu) from the operating point's solution.  No second numeric copy of the network
equations exists.

* A machine's stator equations are affine in its terminal voltage (checked symbolically on
  the block's trace); the residual carries its whole law :math:`\bar\imath_m(x, \bar v)`,
  and its admittance is not folded into :math:`Y` (a trip is its in-service flag alone).
  The rotor-invariant part :math:`a` of its Norton admittance (:math:`1/(\jmath x'')` with
  :math:`2/x'' = 1/x'_d + 1/x'_q` for :math:`R_s = 0`) serves two ends: a network state
  whose matrix :math:`Y - \mathrm{diag}(a)` (every bus kept, no Kron reduction) is
  singular is refused when it is made (``scipy.sparse.linalg.splu``, once per state), and
  :math:`|a|` enters the row scale of its bus.
* The numeric :math:`Y` of a :class:`NetworkState` (``scipy.sparse``) is assembled per
  branch (:func:`~etadesign.plants.network_trace.stamp_branches`) on the fixed pattern and
  its values are the form's parameters (:meth:`NetworkPlant.network_parameters`, once per
  state, cached): every event is a change of parameter values, never of the form.

The IBR:

* ``source="current"``: :math:`\bar\imath = \bar\imath_c e^{\jmath\theta_c}` with the
  control-frame current :math:`\bar\imath_c = i_d + \jmath i_q` (inputs).  ``frame="voltage"``
  aligns the control frame with the IBR bus voltage, :math:`e^{\jmath\theta_c} =
  \bar v_h/|\bar v_h|` (an ideal PLL; the Newton problem above), ``frame="fixed"`` keeps it at
  the initial angle of :math:`\bar v_h`, zero.
* ``source="voltage"`` (REGFM_A1): inputs :math:`\bar e = e_d + \jmath e_q` (network frame),
  current :math:`\bar\imath_u = (\bar e - \bar v_h)/(\jmath X_L)`; if :math:`|\bar\imath_u| >
  I_{max}` it is scaled to :math:`I_{max}` at the same angle and the network is solved again
  with that current injected (the REGFM_A1 rule, as in the Thevenin plant).

If Newton does not converge -- the voltage-aligned problem has no solution, e.g. real current
pushed into a purely reactive path behind a bolted fault, or voltage collapse -- or the IBR
bus voltage vanishes, the output ``solvable`` drops to 0 and the best iterate (smallest
residual) is returned, which the simulator reports.

Loads
-----
Constant power at the power-flow stage, then ``load_model``:

* ``"impedance"`` (default): :math:`y = S_0^*/|V_0|^2` with the power-flow voltage;
* ``"power"``: constant :math:`S_0` for :math:`|V| \ge 0.7` pu and constant impedance below
  (:math:`S = S_0 |V|^2/0.7^2`, the usual low-voltage conversion that keeps a faulted
  network solvable);
* ``"zip"``: :math:`S = S_0 [f_Z (|V|/V_0)^2 + f_I |V|/V_0 + f_P]` with
  ``zip_fractions`` :math:`(f_Z, f_I, f_P)` (default one third each; the study gives none),
  the P part converted as in ``"power"`` below 0.7 pu.

The inputs ``dG_load``, ``dB_load`` add an admittance :math:`\Delta G + \jmath\Delta B` at
``load_input_bus`` (the first load bus unless given), as in the Thevenin plant.

Fused form
----------
:meth:`NetworkPlant.algebraic_trace` is that DAE form (bus voltages as algebraic unknowns,
the admittance values, flags and load data of a network state as parameters), which
:func:`etadesign.fast.compile_system` compiles with the rest of the closed loop.

Events
------
What an event changes -- the loads, the fault shunts, the branches and devices in service --
is a value, :class:`NetworkState`, and the network matrices of a state are parameters of the
DAE form (:meth:`NetworkPlant.network_parameters`, factorised once per state and cached).
The maps :meth:`NetworkPlant.with_load_change`, :meth:`~NetworkPlant.with_fault`,
:meth:`~NetworkPlant.without_fault`, :meth:`~NetworkPlant.with_branch_tripped` and
:meth:`~NetworkPlant.with_generator_tripped` return a new state (validated: a trip that would
split the network is refused); the simulator writes its parameters into the compiled model's
registers, or evaluates the plant in it (:meth:`~NetworkPlant.with_network`, a view), so no
event changes the plant or needs a new compiled model.  The states are continuous across an
event; the algebraic variables (all voltages and currents) jump, and the next evaluation
solves for them.  ``apply_load_change``, ``apply_fault``, ``clear_fault``, ``trip_branch``,
``trip_generator`` and ``reset`` are the in-place forms: they set the plant's own state (the
one it evaluates with when given none).
"""

from __future__ import annotations

import cmath
import copy
import inspect
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import control as ct
import numpy as np
import scipy.sparse as sps
import sympy as sp
from scipy.sparse.linalg import splu

from blocks.core import Block, check_choice
from blocks.exciters import (
    exciter_values,
    ieee_t1_exciter,
    ieee_t1_setpoint,
    ieeex1_exciter,
    ieeex1_setpoint,
    sexs_exciter,
    sexs_setpoint,
)
from blocks.genrou import (
    genrou_initial_conditions,
    genrou_machine,
    gensal_initial_conditions,
    gensal_machine,
)
from blocks.governors import AGC_T_I, agc, ieeeg1, ieeeg1_setpoint, tgov1
from blocks.interfaces import ibr_current_source, regfm_a1_interface
from blocks.machines import (
    MACHINE_MODELS,
    build_machine,
    classical_initial_conditions,
    classical_machine,
    machine_values,
    two_axis_initial_conditions,
    two_axis_machine,
)
from etadesign.network import Case, PowerFlowError, PowerFlowResult, solve_power_flow
from etadesign.network.ybus import branch_admittances
from etadesign.plants.network_trace import (
    NEWTON_TOL,
    V_BREAK,
    Y_ROW_SCALE,
    YPattern,
    newton_solve,
    stamp_branches,
)

__all__ = ["network_plant", "NetworkPlant", "NetworkOperatingPoint", "NetworkSolution",
           "NetworkState", "BlockData", "LOAD_MODELS", "V_BREAK", "MACHINE_BLOCKS",
           "EXCITER_BLOCKS", "GOVERNOR_BLOCKS", "SPARSE_Z_MIN"]

FRAMES = ("voltage", "fixed")
SOURCES = ("current", "voltage")
LOAD_MODELS = ("impedance", "power", "zip")

#: Convergence tolerance of the network solution, max |h| of the DAE form's residual (pu).
NETWORK_TOL = NEWTON_TOL
#: Largest residual max|dx/dt| accepted at the operating point.
EQUILIBRIUM_TOL = 1e-8
#: Algebraic unknowns from which the python-control evaluation solves the network with a
#: sparse Jacobian (SuperLU) instead of a dense LU.
SPARSE_Z_MIN = 64

#: Machine model -> (block factory, initial conditions ``(values, v, s) -> (states, inputs)``).
MACHINE_BLOCKS: Mapping[str, tuple[Any, Any]] = {
    "two-axis": (two_axis_machine, two_axis_initial_conditions),
    "classical": (classical_machine, classical_initial_conditions),
    "genrou": (genrou_machine, genrou_initial_conditions),
    "gensal": (gensal_machine, gensal_initial_conditions),
}
#: Exciter model -> (block factory, set point ``(E_fd, |v_t|, values) -> V_ref``).
EXCITER_BLOCKS: Mapping[str, tuple[Any, Any]] = {
    "ieee-t1": (ieee_t1_exciter, ieee_t1_setpoint),
    "ieeex1": (ieeex1_exciter, ieeex1_setpoint),
    "sexs": (sexs_exciter, sexs_setpoint),
}
#: Governor model -> block factory (output ``P_m``, inputs ``omega``, ``P_ref``).
GOVERNOR_BLOCKS: Mapping[str, Any] = {"tgov1": tgov1, "ieeeg1": ieeeg1}


@dataclass(frozen=True)
class BlockData:
    """A device given by its block model and parameters (system base).

    Accepted wherever :func:`network_plant` takes the data of one machine, exciter or
    governor, so that the machines of one plant may differ in model.

    Attributes
    ----------
    model : str
        A key of :data:`MACHINE_BLOCKS`, :data:`EXCITER_BLOCKS` or :data:`GOVERNOR_BLOCKS`.
    values : mapping
        The block's parameters and structural options (e.g. IEEEX1's ``transducer``,
        IEEEG1's ``stages``), as :func:`blocks.dyr.block_from_dyr` returns them; set points
        (``V_ref``, ``P_ref``) come from the operating point and must not be given.
    """

    model: str
    values: Mapping[str, Any] = field(default_factory=dict)


def _split_options(fac: Any, values: Mapping[str, Any]) -> tuple[dict, dict]:
    """``(options, parameters)`` of a block factory's keyword values."""
    names = set(inspect.signature(fac.spec).parameters)
    opts = {k: v for k, v in values.items() if k in names}
    return opts, {k: v for k, v in values.items() if k not in names}


def _device_model(data: Any, table: Mapping[str, Any], default: str, what: str,
                  owner: str) -> tuple[str, dict]:
    """``(model, values)`` of a device entry: :class:`BlockData` or plain parameters."""
    if isinstance(data, BlockData):
        check_choice(owner, f"{what} model", data.model, tuple(table))
        return data.model, dict(data.values)
    return default, dict(data)


def _droop_gain(gov: Block) -> float:
    """Steady-state governor gain dP_m/d(-omega), pu power per pu speed."""
    if "K" in gov.values:                                  # IEEEG1: K times the fractions
        return gov.values["K"] * sum(gov.values[f"K_{j}"] for j in range(1, 9))
    return 1.0 / gov.values["R"]


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class NetworkOperatingPoint:
    """Operating point of the plant (network frame: the IBR bus voltage on the real axis).

    Attributes
    ----------
    bus_numbers : tuple of int
        Bus order of ``v``.
    v : numpy.ndarray of complex
        Bus voltages.
    theta_ref : float
        Power-flow angle of the IBR bus (rad), subtracted from every power-flow angle.
    v_h, v_k : complex
        Voltages of the IBR bus h and of the adjacent bus k.
    i : complex
        Device current injected at bus h (the IBR's, network frame).
    P, Q : float
        Power injected at bus h.
    v_load : complex
        Voltage of the bus of the ``dG_load``, ``dB_load`` inputs.
    generation : dict
        Complex generation of each generator, by name.
    power_flow : PowerFlowResult
        The power flow the point comes from.
    """

    bus_numbers: tuple[int, ...]
    v: np.ndarray
    theta_ref: float
    v_h: complex
    v_k: complex
    i: complex
    P: float
    Q: float
    v_load: complex
    generation: Mapping[str, complex]
    power_flow: PowerFlowResult

    def voltage(self, bus: int) -> complex:
        """Voltage of bus number ``bus`` (network frame)."""
        return complex(self.v[self.bus_numbers.index(bus)])


@dataclass(frozen=True)
class NetworkSolution:
    """Network solution at one state and input.

    Attributes
    ----------
    v : numpy.ndarray of complex
        Every bus voltage (network frame, case bus order).
    machine_currents : dict
        Stator current injected by each machine in service (network frame).
    ibr_current : complex
        Current injected by the IBR (0 without an IBR or when tripped).
    rotation : complex
        :math:`e^{\\jmath\\theta_c}` of the IBR control frame.
    converged : bool
        Whether the network residual met the tolerance.
    iterations : int
        Newton iterations (0: the start already solved it).
    residual : float
        :math:`\\max|h|` of the nodal residual (each bus's current mismatch times its row
        scale, about a voltage error in pu) at the returned point.
    """

    v: np.ndarray
    machine_currents: Mapping[str, complex]
    ibr_current: complex
    rotation: complex
    converged: bool
    iterations: int
    residual: float


@dataclass(frozen=True)
class NetworkState:
    """What events change in a network plant, as a value (immutable, hashable).

    A run's events map one state to the next (:meth:`NetworkPlant.with_fault`,
    :meth:`~NetworkPlant.with_branch_tripped`, ...); the plant's evaluation takes it as a
    parameter (:meth:`NetworkPlant.network_parameters`: the DAE form's ``p``), so no event
    changes the plant.

    Attributes
    ----------
    loads : tuple of (int, complex)
        Base complex power :math:`S_0` (pu, consumed) of the load at each bus, by bus number.
    faults : tuple of (int, complex)
        Fault admittance at each faulted bus (pu).
    branches : tuple of bool
        In-service flag of each branch of the case (case order).
    machines : tuple of bool
        In-service flag of each machine (:attr:`NetworkPlant.machines` order).
    ibr : bool
        Whether the IBR is in service.
    """

    loads: tuple[tuple[int, complex], ...]
    faults: tuple[tuple[int, complex], ...] = ()
    branches: tuple[bool, ...] = ()
    machines: tuple[bool, ...] = ()
    ibr: bool = False


@dataclass
class _Slot:
    """A machine and the blocks attached to it."""

    name: str
    bus: int
    row: int
    model: str
    block: Block
    xs: slice
    a_fold: complex
    H: float
    T_M0: float
    E_fd0: float
    out: dict[str, int]
    exciter: Block | None = None
    xe: slice | None = None
    governor: Block | None = None
    xg: slice | None = None
    P_ref0: float = 0.0
    agc_output: int = -1
    oy: tuple[int, int, int, int] = (0, 0, 0, 0)
    om: tuple[int, int, int, int] = (0, 0, 0, 0)
    oir: tuple[int, int, int, int] = (0, 0, 0, 0)


@dataclass
class _Topology:
    """The network matrices of one :class:`NetworkState` (:meth:`NetworkPlant._topology`)."""

    ybus: sps.csr_matrix
    shunt: np.ndarray
    Y: sps.csr_matrix
    c_hk: tuple[complex, complex]
    branches: tuple[int, ...]
    p: np.ndarray
    p_list: list[float]


class _NumericForm:
    """The DAE form's residual, its z-Jacobian and the right-hand side, outputs and device
    currents, lambdified from the expressions the compiled engine compiles (each generated on
    first use: a plant that is only ever compiled, from the cache, never pays for them)."""

    def __init__(self, tr: Any) -> None:
        self.tr = tr
        self.args = [tr.x, tr.u, tr.z, tr.p]
        self._h = self._h_z = self._fgx = None

    @property
    def h(self) -> Any:
        if self._h is None:
            self._h = sp.lambdify(self.args, list(self.tr.h), modules="math", cse=True)
        return self._h

    @property
    def h_z(self) -> Any:
        """``(x, u, z, p) -> dh/dz``: a dense array up to :data:`SPARSE_Z_MIN` unknowns, a
        CSC matrix above; only the nonzero entries are generated."""
        if self._h_z is None:
            tr = self.tr
            col = {s: j for j, s in enumerate(tr.z)}
            rows, cols, exprs = [], [], []
            for i, e in enumerate(tr.h):
                for s in sorted(e.free_symbols & col.keys(), key=col.__getitem__):
                    d = sp.diff(e, s)
                    if d != 0:
                        rows.append(i)
                        cols.append(col[s])
                        exprs.append(d)
            fn = sp.lambdify(self.args, exprs, modules="math", cse=True)
            n = len(tr.z)
            rows_a, cols_a = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
            if n < SPARSE_Z_MIN:
                def h_z(*a: Any) -> np.ndarray:
                    out = np.zeros((n, n))
                    out[rows_a, cols_a] = fn(*a)
                    return out
            else:
                order = np.lexsort((rows_a, cols_a))
                indptr = np.searchsorted(cols_a[order], np.arange(n + 1)).astype(np.int64)
                indices = rows_a[order]

                def h_z(*a: Any) -> sps.csc_matrix:
                    vals = np.asarray(fn(*a), dtype=float)[order]
                    return sps.csc_matrix((vals, indices, indptr), shape=(n, n))
            self._h_z = h_z
        return self._h_z

    @property
    def fgx(self) -> Any:
        if self._fgx is None:
            tr = self.tr
            self._fgx = sp.lambdify(self.args + [[tr.ok]], list(tr.f) + list(tr.g)
                                    + list(tr.aux), modules="math", cse=True)
        return self._fgx


# --------------------------------------------------------------------------- the plant
class NetworkPlant(ct.NonlinearIOSystem):
    """Full-network plant as one python-control system (module docstring).

    Build it with :func:`network_plant` or :func:`etadesign.plants.wscc9_plant`.

    Attributes
    ----------
    case : Case
        The network data.
    operating_point : NetworkOperatingPoint
        The initialisation point.
    devices : dict
        The device blocks (machines ``<G>``, exciters ``<G>_exc``, governors ``<G>_gov``,
        ``agc``), each a :class:`blocks.core.Block`.
    traces : dict
        Their traces (symbolic equations with the parameter values substituted).
    source, frame : str or None
        The IBR's interface (``None`` without an IBR).
    values : dict
        Plant parameters: ``X_L``, ``I_max``, ``omega_o`` and ``R_t``, ``X_t`` (series
        impedance of the branch h-k, parallel branches combined; the eta-control's known
        admittance is its inverse).
    x0, u0 : numpy.ndarray
        Equilibrium state and the matching constant input.
    residual : float
        ``max |dx/dt|`` at ``(x0, u0)``.
    """

    def __init__(self, case: Case, machine_data: Mapping[str, Any],
                 exciter_data: Any = None, governor_data: Mapping[str, Mapping] | None = None,
                 agc_data: Mapping[str, Any] | None = None, *, frame: str = "voltage",
                 source: str = "current", machine: str = "two-axis",
                 exciters: bool | None = None, governors: bool = True,
                 agc_on: bool | None = None, load_model: str = "impedance",
                 zip_fractions: Sequence[float] = (1 / 3, 1 / 3, 1 / 3), ibr_bus: int = 2,
                 ibr_adjacent_bus: int = 7, load_input_bus: int | None = None,
                 X_L: float = 0.15, I_max: float = 2.4, pf_tol: float = 1e-12,
                 name: str = "plant") -> None:
        owner = name
        check_choice(owner, "frame", frame, FRAMES)
        check_choice(owner, "source", source, SOURCES)
        check_choice(owner, "machine", machine, MACHINE_MODELS)
        check_choice(owner, "load_model", load_model, LOAD_MODELS)
        if not isinstance(case, Case):
            raise TypeError(f"{owner}: 'case' must be a Case, got {type(case).__name__}")
        if exciters is None:
            exciters = machine == "two-axis"
        if exciters and machine == "classical":
            raise ValueError(f"{owner}: the classical machine has a constant EMF and no field "
                             "winding; exciters need machine='two-axis' (or exciters=False)")
        if agc_on is None:
            agc_on = governors
        if agc_on and not governors:
            raise ValueError(f"{owner}: the AGC acts on the governors' set points; it needs "
                             "governors=True (or agc=False)")
        for nm, val in (("X_L", X_L), ("I_max", I_max)):
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ValueError(f"{owner}: parameter {nm!r} = {val!r} is outside the accepted "
                                 "range (0, inf) pu")
        fz = tuple(float(f) for f in zip_fractions)
        if len(fz) != 3 or any(f < 0 or not math.isfinite(f) for f in fz) \
                or abs(sum(fz) - 1) > 1e-12:
            raise ValueError(f"{owner}: option 'zip_fractions' = {tuple(zip_fractions)!r}; "
                             "accepted: three non-negative fractions (f_Z, f_I, f_P) summing to 1")
        if load_model == "power":
            fz = (0.0, 0.0, 1.0)

        self.case = case
        self.machine_model = machine
        self.load_model = load_model
        self.zip_fractions = fz
        self.values = {"X_L": float(X_L), "I_max": float(I_max),
                       "omega_o": 2 * math.pi * case.f_hz}
        index = case.bus_index
        self._index = index
        self.bus_numbers = case.bus_numbers
        for what, bus in (("ibr_bus", ibr_bus), ("ibr_adjacent_bus", ibr_adjacent_bus)):
            if bus not in index:
                raise ValueError(f"{owner}: option {what!r} = {bus!r} is not a bus of case "
                                 f"{case.name!r} (buses {sorted(index)})")
        if not any({b.from_bus, b.to_bus} == {ibr_bus, ibr_adjacent_bus} for b in case.branches):
            raise ValueError(f"{owner}: no branch connects ibr_bus {ibr_bus} and "
                             f"ibr_adjacent_bus {ibr_adjacent_bus}")
        self.h, self.k = ibr_bus, ibr_adjacent_bus
        y_hk = sum(1 / complex(b.r, b.x) for b in case.branches
                   if {b.from_bus, b.to_bus} == {ibr_bus, ibr_adjacent_bus})
        z_hk = 1 / y_hk
        self.values["R_t"], self.values["X_t"] = z_hk.real, z_hk.imag

        # ---- devices: which generator is what
        machine_data = dict(machine_data)
        gen_names = [g.name for g in case.generators]
        for nm, data in machine_data.items():
            if nm not in gen_names:
                raise ValueError(f"{owner}: machine data {nm!r} names no generator of case "
                                 f"{case.name!r} (generators {gen_names})")
            gen = case.generator(nm)
            bus = getattr(data, "bus", gen.bus)
            if bus not in index:
                raise ValueError(f"{owner}: machine {nm!r}: field 'bus' = {bus!r} is not a bus "
                                 f"of case {case.name!r} (buses {sorted(index)})")
            if bus != gen.bus:
                raise ValueError(f"{owner}: machine {nm!r}: field 'bus' = {bus!r} but generator "
                                 f"{nm!r} is at bus {gen.bus}")
        self.ibr_name: str | None = None
        for g in case.generators:
            if g.name in machine_data:
                continue
            if g.bus == ibr_bus and self.ibr_name is None:
                self.ibr_name = g.name
            else:
                raise ValueError(f"{owner}: generator {g.name!r} at bus {g.bus} has no machine "
                                 f"data and is not the IBR at bus {ibr_bus}")
        has_ibr = self.ibr_name is not None
        self.source = source if has_ibr else None
        self.frame = frame if (has_ibr and source == "current") else None
        # the IBR's network interface: a device with its own trace (blocks.interfaces)
        self._interface: Block | None = None
        if has_ibr and source == "current":
            self._interface = _cached(_build, ibr_current_source, "ibr_interface",
                                      {"frame": frame})
        elif has_ibr:
            self._interface = _cached(_build, regfm_a1_interface, "ibr_interface",
                                      {"X_L": float(X_L), "I_max": float(I_max)})

        # ---- power flow, network frame
        try:
            pf = solve_power_flow(case, tol=pf_tol)
        except PowerFlowError as err:
            raise PowerFlowError(
                f"{owner}: the power flow of case {case.name!r} did not converge, so there is "
                f"no operating point to initialise from: {err}", err.iterations,
                err.mismatch) from err
        theta_ref = float(np.angle(pf.v[index[ibr_bus]]))
        rot0 = cmath.exp(-1j * theta_ref)
        v0 = np.asarray(pf.v) * rot0
        self._v0 = v0.copy()
        gen_s = {g.name: complex(pf.gen_p[g.name], pf.gen_q[g.name]) for g in case.generators}

        # ---- loads (per bus, aggregated)
        s_load: dict[int, complex] = {}
        for ld in case.loads:
            s_load[ld.bus] = s_load.get(ld.bus, 0j) + complex(ld.p, ld.q)
        if load_input_bus is None:
            load_input_bus = case.loads[0].bus if case.loads else ibr_adjacent_bus
        if load_input_bus not in index:
            raise ValueError(f"{owner}: option 'load_input_bus' = {load_input_bus!r} is not a "
                             f"bus of case {case.name!r} (buses {sorted(index)})")
        self.load_input_bus = load_input_bus

        # ---- machines and their controls
        self.devices: dict[str, Block] = {}
        self._slots: list[_Slot] = []
        state_names: list[str] = []
        x0: list[float] = []
        ex_data = exciter_data
        governed: list[_Slot] = []
        for nm, data in machine_data.items():
            gen = case.generator(nm)
            row = index[gen.bus]
            if isinstance(data, BlockData):
                model, vals = _device_model(data, MACHINE_BLOCKS, machine, "machine",
                                            f"{owner}: machine {nm!r}")
            else:
                model = machine
                vals = machine_values(data, machine) if not isinstance(data, Mapping) \
                    else dict(data)
            v_t, s_g = complex(v0[row]), gen_s[nm]
            fac_m, init_m = MACHINE_BLOCKS[model]
            st, ins = init_m(_resolved(model, vals, nm), v_t, s_g)
            if model == "classical":
                blk = _cached(build_machine, model, nm, {**vals, "E": ins["E"]})
                e_fd0 = float("nan")
            elif model == "two-axis":
                blk = _cached(build_machine, model, nm, vals)
                e_fd0 = ins["E_fd"]
            else:
                blk = _cached(_build, fac_m, nm, vals)
                e_fd0 = ins["E_fd"]
            self.devices[nm] = blk
            start = len(x0)
            x0 += [st[s] for s in blk.spec.states]
            state_names += [f"{nm}_{s}" for s in blk.spec.states]
            a_fold = _norton(blk, np.array([st[s] for s in blk.spec.states]))
            slot = _Slot(name=nm, bus=gen.bus, row=row, model=model, block=blk,
                         xs=slice(start, len(x0)), a_fold=a_fold,
                         H=blk.values["H"], T_M0=ins["T_M"], E_fd0=e_fd0,
                         out={o: j for j, o in enumerate(blk.spec.outputs)})
            ed = ex_data.get(nm) if isinstance(ex_data, Mapping) else ex_data
            # an explicit None: this machine has no exciter (constant field voltage)
            no_exc = isinstance(ex_data, Mapping) and nm in ex_data and ed is None
            if exciters and "E_fd" not in blk.spec.inputs and not no_exc:
                if ed is not None:
                    raise ValueError(f"{owner}: machine {nm!r} ({model}) has no field winding; "
                                     "an exciter needs a machine with an E_fd input")
                no_exc = True
            if exciters and not no_exc:
                if ed is None:
                    raise ValueError(f"{owner}: exciters=True but no exciter data for {nm!r}")
                if isinstance(ed, BlockData) or isinstance(ed, Mapping):
                    em, ev = _device_model(ed, EXCITER_BLOCKS, "ieee-t1", "exciter",
                                           f"{owner}: exciter of {nm!r}")
                else:
                    em, ev = "ieee-t1", exciter_values(ed)
                fac_e, setpoint = EXCITER_BLOCKS[em]
                opts, params = _split_options(fac_e, ev)
                full = fac_e.spec(**opts).resolve(params, owner=f"{nm}_exc")
                v_ref = setpoint(e_fd0, abs(v_t), full)
                exc = _cached(_build, fac_e, f"{nm}_exc", {**ev, "V_ref": v_ref})
                xe = exc.initial_state([abs(v_t)])
                k_fd = exc.spec.states.index("E_fd")
                if abs(xe[k_fd] - e_fd0) > 1e-9 * max(1.0, abs(e_fd0)):
                    raise RuntimeError(f"{owner}: exciter of {nm!r} cannot hold E_fd = {e_fd0}")
                self.devices[exc.name] = exc
                s0 = len(x0)
                x0 += list(xe)
                state_names += [f"{exc.name}_{s}" for s in exc.spec.states]
                slot.exciter, slot.xe = exc, slice(s0, len(x0))
            gmap = governor_data or {}
            gd = gmap.get(nm)
            if governors and not (nm in gmap and gd is None):
                if gd is None:
                    raise ValueError(f"{owner}: governors=True but no governor data for {nm!r}")
                gm, gv = _device_model(gd, GOVERNOR_BLOCKS, "tgov1", "governor",
                                       f"{owner}: governor of {nm!r}")
                fac_g = GOVERNOR_BLOCKS[gm]
                slot.P_ref0 = ins["T_M"]
                if gm == "tgov1":
                    full = fac_g.spec().resolve(gv, owner=f"{nm}_gov")
                    if not full["V_min"] <= slot.P_ref0 <= full["V_max"]:
                        raise ValueError(f"{owner}: governor of {nm!r}: the operating valve "
                                         f"position {slot.P_ref0:.6g} pu lies outside "
                                         f"[V_min, V_max] = [{full['V_min']:.6g}, "
                                         f"{full['V_max']:.6g}] pu (system base)")
                elif gm == "ieeeg1":
                    opts, params = _split_options(fac_g, gv)
                    full = fac_g.spec(**opts).resolve(params, owner=f"{nm}_gov")
                    slot.P_ref0 = ieeeg1_setpoint(ins["T_M"], full)
                gov = _cached(_build, fac_g, f"{nm}_gov", gv)
                xg = gov.initial_state([1.0, slot.P_ref0])
                self.devices[gov.name] = gov
                s0 = len(x0)
                x0 += list(xg)
                state_names += [f"{gov.name}_{s}" for s in gov.spec.states]
                slot.governor, slot.xg = gov, slice(s0, len(x0))
                governed.append(slot)
            self._slots.append(slot)
        if not self._slots:
            raise ValueError(f"{owner}: the plant needs at least one synchronous machine")
        self._agc: Block | None = None
        self._xa: slice | None = None
        if agc_on:
            ad = dict(agc_data or {})
            unknown = sorted(set(ad) - {"B", "T_I", "participation"})
            if unknown:
                raise TypeError(f"{owner}: unknown AGC data {unknown}; accepted: "
                                "['B', 'T_I', 'participation']")
            part = dict(ad.get("participation") or {s.name: 1.0 for s in governed})
            missing = [s.name for s in governed if s.name not in part]
            if missing or set(part) - {s.name for s in governed}:
                raise ValueError(f"{owner}: AGC participation {part} must name exactly the "
                                 f"governed machines {[s.name for s in governed]}")
            total = sum(part.values())
            if not total > 0:
                raise ValueError(f"{owner}: AGC participation factors must sum to > 0")
            bias = ad.get("B", sum(_droop_gain(s.governor) for s in governed))
            params = {"B": bias, "T_I": ad.get("T_I", AGC_T_I)}
            params.update({f"alpha_{j + 1}": part[s.name] / total
                           for j, s in enumerate(governed)})
            a = _cached(_build, agc, "agc", {"n_units": len(governed), **params})
            for j, s in enumerate(governed):
                s.agc_output = j
            self.devices["agc"] = a
            s0 = len(x0)
            x0 += list(a.initial_state([1.0]))
            state_names += [f"agc_{s}" for s in a.spec.states]
            self._agc, self._xa = a, slice(s0, len(x0))

        # ---- IBR operating point and inputs
        row_h, row_k = index[ibr_bus], index[ibr_adjacent_bus]
        if has_ibr:
            s_ibr = gen_s[self.ibr_name]
            i_ibr0 = (s_ibr / v0[row_h]).conjugate()
            if source == "current":
                inputs = ["i_d", "i_q"]
                u_ibr = [i_ibr0.real, i_ibr0.imag]      # control frame = network frame at t=0
            else:
                inputs = ["e_d", "e_q"]
                e0 = v0[row_h] + 1j * X_L * i_ibr0
                u_ibr = [e0.real, e0.imag]
                if abs(i_ibr0) > I_max:
                    raise ValueError(f"{owner}: the IBR operating current {abs(i_ibr0):.4g} pu "
                                     f"exceeds I_max = {I_max} pu")
        else:
            inputs, u_ibr, i_ibr0 = [], [], 0j
            s_ibr = sum((gen_s[g.name] for g in case.generators if g.bus == ibr_bus), 0j)
            i_ibr0 = (s_ibr / v0[row_h]).conjugate()
        inputs += ["dG_load", "dB_load"]
        self.has_ibr = has_ibr
        self.operating_point = NetworkOperatingPoint(
            bus_numbers=self.bus_numbers, v=v0, theta_ref=theta_ref, v_h=complex(v0[row_h]),
            v_k=complex(v0[row_k]), i=complex(i_ibr0), P=float(s_ibr.real),
            Q=float(s_ibr.imag), v_load=complex(v0[index[load_input_bus]]), generation=gen_s,
            power_flow=pf)

        # ---- outputs
        outputs = ["v_h_d", "v_h_q", "v_k_d", "v_k_q", "i_hk_d", "i_hk_q", "v_h_mag", "P", "Q",
                   "i_mag", "omega_g", "p_e_g", "solvable"]
        if has_ibr and source == "current":
            outputs += ["cos", "sin"]
        outputs += ["i_inj_d", "i_inj_q"]
        outputs += [f"V_{b}_{a}" for b in self.bus_numbers for a in ("d", "q")]
        for s in self._slots:
            outputs += [f"omega_{s.name}", f"P_{s.name}", f"Q_{s.name}", f"delta_{s.name}",
                        f"i_d_{s.name}", f"i_q_{s.name}"]
        outputs += ["omega_coi"]
        self._oi = {o: j for j, o in enumerate(outputs)}
        for s in self._slots:
            s.oy = tuple(self._oi[f"{q}_{s.name}"] for q in ("omega", "P", "Q", "delta"))
            s.om = tuple(s.out[q] for q in ("i_d", "i_q", "P", "Q"))
            # stator current in the rotor (d, q) frame of Sauer & Pai, from the block itself
            s.oir = (self._oi[f"i_d_{s.name}"], self._oi[f"i_q_{s.name}"],
                     s.out["i_rd"], s.out["i_rq"])

        # ---- network: the fixed pattern of Y (every branch, every diagonal), each
        # branch's two-port, the case's bus shunts; the pre-event state, its matrices
        self._ba = branch_admittances(case, index)
        self._pattern = YPattern(len(self.bus_numbers), self._ba.f, self._ba.t)
        self._bus_shunt = np.zeros(len(self.bus_numbers), dtype=complex)
        for sh in case.shunts:
            self._bus_shunt[index[sh.bus]] += complex(sh.g, sh.b)
        self._nominal = NetworkState(loads=tuple(sorted(s_load.items())),
                                     branches=(True,) * len(case.branches),
                                     machines=(True,) * len(self._slots), ibr=has_ibr)
        self._state = self._nominal
        self._topologies: dict[NetworkState, _Topology] = {}
        self._cache_key: tuple | None = None
        self._cache_val: tuple | None = None
        self.events: list[tuple] = []
        self._topology(self._nominal)

        super().__init__(self._updfcn, self._outfcn, inputs=inputs, outputs=outputs,
                         states=state_names, name=name)
        self.x0 = np.array(x0, dtype=float)
        self.u0 = np.array(u_ibr + [0.0, 0.0], dtype=float)
        # the DAE form's unknowns at the operating point: the power-flow bus voltages
        zp = np.empty(2 * v0.size)
        zp[0::2], zp[1::2] = v0.real, v0.imag
        self._z_op = np.concatenate([zp] * (2 if (has_ibr and source == "voltage") else 1))
        self._z_last = self._z_op
        self._residual: float | None = None

    @property
    def residual(self) -> float:
        """``max |dx/dt|`` at ``(x0, u0)``, evaluated on first use (the DAE form is then
        built and lambdified: a plant only ever compiled from the cache never needs it).

        Raises ``RuntimeError`` naming the worst state if it is not below
        :data:`EQUILIBRIUM_TOL` (no equilibrium at the power-flow point).
        """
        if self._residual is None:
            dx = self._evaluate(self.x0, self.u0, self._nominal)[0]
            res = float(np.max(np.abs(dx))) if dx.size else 0.0
            if not res < EQUILIBRIUM_TOL:
                worst = int(np.argmax(np.abs(dx)))
                raise RuntimeError(f"{self.name}: no equilibrium at the power-flow point; max "
                                   f"|dx/dt| = {res:.3g} at state "
                                   f"{self.state_labels[worst]!r}")
            self._residual = res
        return self._residual

    # ------------------------------------------------------------------ properties
    @property
    def traces(self) -> dict[str, Any]:
        """Traces of the device blocks, by device name."""
        return {nm: blk.trace for nm, blk in self.devices.items()}

    @property
    def machines(self) -> tuple[str, ...]:
        """Machine names, in state order."""
        return tuple(s.name for s in self._slots)

    @property
    def ybus(self) -> sps.csr_matrix:
        """Admittance matrix of the branches in service and the case's bus shunts (no loads,
        faults or devices) of the plant's own network state."""
        y = self._topology(self._state).ybus.copy()
        y.eliminate_zeros()
        return y

    def shunt_admittance(self, network: NetworkState | None = None) -> dict[int, complex]:
        """Shunt admittance folded at each bus for loads and faults, by bus number."""
        state = self._state if network is None else network
        out: dict[int, complex] = {}
        loads, faults = dict(state.loads), dict(state.faults)
        for b in self._index:
            y = self._load_fold(loads.get(b, 0j), b) + faults.get(b, 0j)
            if y != 0:
                out[b] = y
        return out

    def initial_state(self, u: Sequence[float] | None = None) -> np.ndarray:
        """Equilibrium state from the power flow (independent of ``u``)."""
        return self.x0.copy()

    def evaluate(self, x: Sequence[float], u: Sequence[float] | None = None, *,
                 network: NetworkState | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Right-hand side and outputs at ``(x, u)`` (default input ``u0``) in the network
        state ``network`` (default the plant's own)."""
        x = np.asarray(x, float)
        u = self.u0 if u is None else np.asarray(u, float)
        dx, y, _ = self._evaluate(x, u, network)
        return dx.copy(), y.copy()

    def outputs_dict(self, x: Sequence[float] | None = None,
                     u: Sequence[float] | None = None, *,
                     network: NetworkState | None = None) -> dict[str, float]:
        """Named outputs at ``(x, u)`` (defaults: the operating point)."""
        y = self.evaluate(self.x0 if x is None else x, u, network=network)[1]
        return dict(zip(self.output_labels, y, strict=True))

    def network_solution(self, x: Sequence[float] | None = None,
                         u: Sequence[float] | None = None, *,
                         network: NetworkState | None = None) -> NetworkSolution:
        """The network solution at ``(x, u)`` (defaults: the operating point) in the network
        state ``network`` (default the plant's own)."""
        x = self.x0 if x is None else np.asarray(x, float)
        u = self.u0 if u is None else np.asarray(u, float)
        v, currents, i_ibr, rot, converged, it, res = self._evaluate(x, u, network)[2]
        return NetworkSolution(v=v.copy(), machine_currents=dict(currents), ibr_current=i_ibr,
                               rotation=rot, converged=bool(converged), iterations=it,
                               residual=float(res))

    def state_jacobian(self, x: Sequence[float] | None = None, u: Sequence[float] | None = None,
                       step: float = 1e-6) -> np.ndarray:
        """:math:`\\partial f/\\partial x` by central differences (step ``step*max(1,|x_i|)``)."""
        x = np.array(self.x0 if x is None else x, float)
        u = self.u0 if u is None else np.asarray(u, float)
        n = x.size
        A = np.empty((n, n))
        for j in range(n):
            hj = step * max(1.0, abs(x[j]))
            xp, xm = x.copy(), x.copy()
            xp[j] += hj
            xm[j] -= hj
            A[:, j] = (self._evaluate(xp, u)[0] - self._evaluate(xm, u)[0]) / (2 * hj)
        return A

    # ------------------------------------------------------------------ events (as data)
    @property
    def network(self) -> NetworkState:
        """The network state the plant evaluates with when no other is given."""
        return self._state

    @property
    def nominal_network(self) -> NetworkState:
        """The pre-event network state of the case (loads, no fault, everything in service)."""
        return self._nominal

    def with_load_change(self, state: NetworkState, bus: int, scale: float | None = None,
                         dp: float | None = None, dq: float | None = None, *,
                         x: Sequence[float] | None = None,
                         u: Sequence[float] | None = None) -> NetworkState:
        """``state`` with the load at ``bus`` changed (a new state; nothing is mutated).

        ``scale`` multiplies the load (its admittance for ``load_model="impedance"``, its
        base power :math:`S_0` otherwise).  ``dp``, ``dq`` add a load :math:`\\Delta P +
        \\jmath\\Delta Q` (pu, consumed): with constant-impedance loads it is converted to the
        admittance :math:`\\Delta y = (\\Delta P - \\jmath\\Delta Q)/|V_{pre}|^2` at the
        pre-event voltage, the voltage of the network solution at ``(x, u)`` in ``state`` --
        the driver passes the state at the end of the previous segment -- or, without ``x``,
        the operating-point voltage; the added load draws exactly :math:`\\Delta S` at that
        voltage.  With ``"power"``/``"zip"`` loads it is added to :math:`S_0` directly.
        ``scale`` is applied first.  A bus without a load accepts ``dp``/``dq`` only.
        """
        self._check_bus(bus, "apply_load_change")
        if scale is None and dp is None and dq is None:
            raise ValueError("apply_load_change: give scale, dp or dq")
        loads = dict(state.loads)
        if scale is not None:
            if not (isinstance(scale, (int, float)) and math.isfinite(scale) and scale >= 0):
                raise ValueError(f"apply_load_change: scale = {scale!r}; accepted: a finite "
                                 "number >= 0")
            if bus not in loads:
                raise ValueError(f"apply_load_change: bus {bus} has no load to scale (loads at "
                                 f"buses {sorted(loads)})")
        ds = complex(dp or 0.0, dq or 0.0)
        if not (math.isfinite(ds.real) and math.isfinite(ds.imag)):
            raise ValueError(f"apply_load_change: dp, dq must be finite, got {dp!r}, {dq!r}")
        row = self._index[bus]
        if ds != 0 and self.load_model == "impedance":
            if x is None:
                v_pre = abs(self._v0[row])
            else:
                v_pre = abs(self.network_solution(x, u, network=state).v[row])
            if v_pre < 1e-6:
                raise ValueError(f"apply_load_change: pre-event voltage at bus {bus} is "
                                 f"{v_pre:.3g} pu; cannot convert a power to an admittance")
            ds = ds * (abs(self._v0[row]) / v_pre) ** 2   # same admittance, held at V0 scale
        s0 = loads.get(bus, 0j)
        if scale is not None:
            s0 *= scale
        loads[bus] = s0 + ds
        new = replace(state, loads=tuple(sorted(loads.items())))
        self._topology(new)                       # refused here if it cannot be solved
        return new

    def with_fault(self, state: NetworkState, bus: int, r: float, x: float) -> NetworkState:
        """``state`` with a shunt fault of impedance ``r + jx`` (pu) at ``bus`` (replacing one
        there)."""
        self._check_bus(bus, "apply_fault")
        z = complex(r, x)
        if not (math.isfinite(r) and math.isfinite(x) and r >= 0 and x >= 0 and abs(z) > 0):
            raise ValueError(f"apply_fault: fault impedance r = {r!r}, x = {x!r}; accepted: "
                             "finite, r >= 0, |r + jx| > 0 and x >= 0 (no capacitive "
                             "fault; use a small value for a bolted fault)")
        faults = dict(state.faults)
        faults[bus] = 1 / z
        return replace(state, faults=tuple(sorted(faults.items())))

    def without_fault(self, state: NetworkState, bus: int) -> NetworkState:
        """``state`` with the fault at ``bus`` removed."""
        self._check_bus(bus, "clear_fault")
        faults = dict(state.faults)
        if bus not in faults:
            raise ValueError(f"clear_fault: no fault at bus {bus} (faults at "
                             f"{sorted(faults)})")
        del faults[bus]
        return replace(state, faults=tuple(sorted(faults.items())))

    def with_branch_tripped(self, state: NetworkState, from_bus: int,
                            to_bus: int) -> NetworkState:
        """``state`` with the first in-service branch between the two buses open.

        Raises ``ValueError`` if there is none, or if the trip would split the network.
        """
        for b in (from_bus, to_bus):
            self._check_bus(b, "trip_branch")
        for j, br in enumerate(self.case.branches):
            if state.branches[j] and {br.from_bus, br.to_bus} == {from_bus, to_bus}:
                flags = list(state.branches)
                flags[j] = False
                new = replace(state, branches=tuple(flags))
                try:
                    self._topology(new)
                except ValueError as err:
                    raise ValueError(f"trip_branch({from_bus}, {to_bus}): the remaining "
                                     f"network would not be connected: {err}") from err
                return new
        raise ValueError(f"trip_branch: no branch in service between buses {from_bus} and "
                         f"{to_bus}")

    def with_generator_tripped(self, state: NetworkState, name: str) -> NetworkState:
        """``state`` with a machine or the IBR disconnected.

        A tripped machine injects nothing; its states and those of its exciter and governor
        are frozen (zero derivative) and it leaves the CoI average; the AGC keeps the
        participation factors of the other units.  A tripped IBR injects no current.
        """
        names = [s.name for s in self._slots] + ([self.ibr_name] if self.has_ibr else [])
        if name not in names:
            raise ValueError(f"trip_generator: unknown generator {name!r} (devices {names})")
        if name == self.ibr_name:
            if not state.ibr:
                raise ValueError(f"trip_generator: {name!r} is already out of service")
            return replace(state, ibr=False)
        j = [s.name for s in self._slots].index(name)
        if not state.machines[j]:
            raise ValueError(f"trip_generator: {name!r} is already out of service")
        if sum(state.machines) == 1:
            raise ValueError(f"trip_generator: {name!r} is the last machine in service")
        flags = list(state.machines)
        flags[j] = False
        return replace(state, machines=tuple(flags))

    def with_network(self, state: NetworkState) -> NetworkPlant:
        """A view of this plant that evaluates in ``state``: a new python-control system
        sharing the devices, the generated residual and the matrices; this plant is not
        changed."""
        if not isinstance(state, NetworkState):
            raise TypeError(f"with_network: state = {state!r} is not a NetworkState")
        self._topology(state)
        self._numeric()                  # built once, on this plant, and shared by its views
        view = copy.copy(self)
        view._state = state
        view.updfcn, view.outfcn = view._updfcn, view._outfcn
        view._cache_key = view._cache_val = None
        view._z_last = self._z_op
        view.events = []
        return view

    # in-place forms: set the plant's own network state (the default of its evaluation)
    def set_network(self, state: NetworkState) -> None:
        """Make ``state`` the network the plant evaluates with by default."""
        if not isinstance(state, NetworkState):
            raise TypeError(f"set_network: state = {state!r} is not a NetworkState")
        self._topology(state)
        self._state = state

    def apply_load_change(self, bus: int, scale: float | None = None, dp: float | None = None,
                          dq: float | None = None, *, x: Sequence[float] | None = None,
                          u: Sequence[float] | None = None) -> None:
        """:meth:`with_load_change` on the plant's own network state."""
        self.set_network(self.with_load_change(self._state, bus, scale, dp, dq, x=x, u=u))
        self.events.append(("load", bus, scale, dp, dq))

    def apply_fault(self, bus: int, r: float, x: float) -> None:
        """:meth:`with_fault` on the plant's own network state."""
        self.set_network(self.with_fault(self._state, bus, r, x))
        self.events.append(("fault", bus, r, x))

    def clear_fault(self, bus: int) -> None:
        """:meth:`without_fault` on the plant's own network state."""
        self.set_network(self.without_fault(self._state, bus))
        self.events.append(("clear", bus))

    def trip_branch(self, from_bus: int, to_bus: int) -> None:
        """:meth:`with_branch_tripped` on the plant's own network state."""
        self.set_network(self.with_branch_tripped(self._state, from_bus, to_bus))
        self.events.append(("trip_branch", from_bus, to_bus))

    def trip_generator(self, name: str) -> None:
        """:meth:`with_generator_tripped` on the plant's own network state."""
        self.set_network(self.with_generator_tripped(self._state, name))
        self.events.append(("trip_generator", name))

    def reset(self) -> None:
        """Make the pre-event network the plant's own network state again."""
        self._state = self._nominal
        self._z_last = self._z_op
        self.events.clear()

    # ------------------------------------------------------------------ network build
    def _check_bus(self, bus: int, where: str) -> None:
        if bus not in self._index:
            raise ValueError(f"{where}: bus {bus!r} is not a bus of case {self.case.name!r} "
                             f"(buses {sorted(self._index)})")

    def _load_fold(self, s0: complex, bus: int) -> complex:
        """Admittance folded into the matrix for a load of base power ``s0`` at ``bus``."""
        return s0.conjugate() / abs(self._v0[self._index[bus]]) ** 2

    def network_parameters(self, state: NetworkState | None = None) -> np.ndarray:
        """The DAE form's parameter vector ``p`` for a network state (default the plant's own).

        Raises ``ValueError`` if the state's network cannot be solved (split, singular).
        """
        return self._topology(self._state if state is None else state).p.copy()

    def _topology(self, state: NetworkState) -> _Topology:
        """The network matrices of ``state`` (cached by state) and the DAE form's ``p``.

        ``p``: the values of :math:`Y` on the fixed pattern (real and imaginary part of
        each entry, CSR order), the row scales :math:`1/\\max(1, (\\sum_j|Y_{bj}| +
        \\sum_{m@b}|a_m|)/Y_s)` (:data:`~etadesign.plants.network_trace.Y_ROW_SCALE`), the
        h-k branch coefficients, the in-service flags of the machines and the IBR, the data
        of the voltage-dependent loads (:mod:`etadesign.plants.network_trace`).
        """
        topo = self._topologies.get(state)
        if topo is not None:
            return topo
        case = self.case
        active = tuple(j for j, on in enumerate(state.branches) if on)
        if len(active) != len(case.branches):
            replace(case, branches=[case.branches[j] for j in active])  # validates (islands)
        nb = len(self.bus_numbers)
        pat, ba = self._pattern, self._ba
        on = np.asarray(state.branches, dtype=bool)
        net = stamp_branches(pat, ba.yff, ba.yft, ba.ytf, ba.ytt, on, self._bus_shunt)
        shunt = np.zeros(nb, dtype=complex)
        for b, s0 in state.loads:
            shunt[self._index[b]] += self._load_fold(s0, b)
        for b, y in state.faults:
            shunt[self._index[b]] += y
        vals = net.copy()
        vals[pat.diag] += shunt
        # the network with the machines' rotor-invariant admittances must be solvable
        aug = vals.copy()
        for sl, m_on in zip(self._slots, state.machines, strict=True):
            if m_on:
                aug[pat.diag[sl.row]] -= sl.a_fold
        try:
            lu = splu(pat.matrix(aug).tocsc())
            probe = lu.solve(np.ones(nb, dtype=complex))
        except RuntimeError as err:
            raise ValueError(f"network matrix is singular: {err}") from err
        if not np.all(np.isfinite(probe)):
            raise ValueError("network matrix is singular (non-finite solution)")
        # branch h-k current at the h end, summed over parallel branches in service
        rh, rk = self._index[self.h], self._index[self.k]
        fwd = on & (ba.f == rh) & (ba.t == rk)
        rev = on & (ba.f == rk) & (ba.t == rh)
        c_h = complex(ba.yff[fwd].sum() + ba.ytt[rev].sum())
        c_k = complex(ba.yft[fwd].sum() + ba.ytf[rev].sum())
        # row scales: what a row's rounding grows with, |Y| and the machines' admittances
        row_sum = np.add.reduceat(np.abs(vals), pat.indptr[:-1])
        for sl, m_on in zip(self._slots, state.machines, strict=True):
            if m_on:
                row_sum[sl.row] += abs(sl.a_fold)
        yv = np.empty((pat.nnz, 2))
        yv[:, 0], yv[:, 1] = vals.real, vals.imag
        out = [yv.ravel(), 1.0 / np.maximum(1.0, row_sum / Y_ROW_SCALE),
               [c_h.real, c_h.imag, c_k.real, c_k.imag],
               [1.0 if m_on else 0.0 for m_on in state.machines], [1.0 if state.ibr else 0.0]]
        loads = dict(state.loads)
        fixed = self._fast_load_buses()
        extra = sorted(set(loads) - set(fixed)) if self.load_model != "impedance" else []
        if extra:
            raise ValueError(f"{self.name}: a {self.load_model!r} load was added at bus(es) "
                             f"{extra}, which had none; the DAE form has load data for "
                             "every load bus of the case only")
        for b in fixed:
            s0 = loads.get(b, 0j)
            y0 = self._load_fold(s0, b)
            out.append([s0.real, s0.imag, abs(self._v0[self._index[b]]), y0.real, y0.imag])
        p = np.concatenate([np.asarray(o, dtype=float) for o in out])
        topo = _Topology(ybus=pat.matrix(net), shunt=shunt, Y=pat.matrix(vals),
                         c_hk=(c_h, c_k), branches=active, p=p, p_list=p.tolist())
        if len(self._topologies) >= 64:
            self._topologies.pop(next(iter(self._topologies)))
        self._topologies[state] = topo
        return topo

    # ------------------------------------------------------------------ fused form
    def algebraic_trace(self):
        """The plant as a semi-explicit DAE over the device traces (cached).

        See :mod:`etadesign.plants.network_trace`; used by
        :func:`etadesign.fast.compile_system`.
        """
        if getattr(self, "_algebraic_trace", None) is None:
            from etadesign.plants.network_trace import network_trace

            self._algebraic_trace = network_trace(self)
        return self._algebraic_trace

    def algebraic_trace_inputs(self) -> dict:
        """The data :meth:`algebraic_trace` is built from (the compiled-model cache's key).

        See :func:`etadesign.plants.network_trace.network_trace_inputs`.
        """
        from etadesign.plants.network_trace import network_trace_inputs

        return network_trace_inputs(self)

    def algebraic_runtime(self) -> tuple:
        """``(p_values, z_values)`` of :meth:`algebraic_trace` without building it."""
        from etadesign.plants.network_trace import network_runtime

        return network_runtime(self)

    def _y_pattern(self) -> YPattern:
        """The fixed structural pattern of :math:`Y` (every branch, every diagonal)."""
        return self._pattern

    def _fast_load_buses(self) -> list[int]:
        if not hasattr(self, "_fast_loads_fixed"):
            self._fast_loads_fixed = [] if self.load_model == "impedance" \
                else [b for b, _ in self._nominal.loads]
        return self._fast_loads_fixed

    def _fast_loads(self) -> list[int]:
        """Bus rows of the voltage-dependent loads (fixed whatever the events)."""
        return [self._index[b] for b in self._fast_load_buses()]

    def _fast_parameters(self) -> np.ndarray:
        """The fused form's parameters ``p`` of the plant's own network state."""
        return self.network_parameters(self._state)

    # ------------------------------------------------------------------ evaluation
    def _numeric(self) -> _NumericForm:
        """The numeric form of :meth:`algebraic_trace` (built on first use)."""
        num = self.__dict__.get("_num")
        if num is None:
            num = self._num = _NumericForm(self.algebraic_trace())
        return num

    def _network_z(self, x: np.ndarray, u: np.ndarray, p: list[float] | None = None
                   ) -> tuple[np.ndarray, int, float]:
        """The algebraic unknowns of the DAE form at ``(x, u)``: ``(z, iterations, max|h|)``.

        :func:`~etadesign.plants.network_trace.newton_solve` from the last solution of
        this plant (or view, :meth:`with_network`), restarted from the operating point's
        solution if that fails -- the compiled engine's strategy.
        """
        num = self._numeric()
        xl, ul = x.tolist(), u.tolist()
        if p is None:
            p = self._topology(self._state).p_list

        def h(z: np.ndarray) -> list:
            return num.h(xl, ul, z.tolist(), p)

        def h_z(z: np.ndarray) -> list:
            return num.h_z(xl, ul, z.tolist(), p)

        z, it, err = newton_solve(h, h_z, self._z_last)
        if not err <= NETWORK_TOL and self._z_last is not self._z_op:
            z2, it2, err2 = newton_solve(h, h_z, self._z_op)
            it += it2
            if err2 < err:
                z, err = z2, err2
        if err <= NETWORK_TOL:
            self._z_last = z
        return z, it, err

    def _evaluate(self, x: np.ndarray, u: np.ndarray, network: NetworkState | None = None
                  ) -> tuple:
        state = self._state if network is None else network
        key = (state, x.tobytes(), u.tobytes())
        if key == self._cache_key:
            return self._cache_val
        num = self._numeric()
        p = self._topology(state).p_list
        z, it, res = self._network_z(x, u, p)
        converged = res <= NETWORK_TOL
        vals = np.asarray(num.fgx(x.tolist(), u.tolist(), z.tolist(), p,
                                  [1.0 if converged else 0.0]), dtype=float)
        nx, ny = self.nstates, len(self._oi)
        dx, y, aux = vals[:nx], vals[nx:nx + ny], vals[nx + ny:]
        j0 = self._oi[f"V_{self.bus_numbers[0]}_d"]
        v = y[j0:j0 + 2 * len(self.bus_numbers):2] + 1j * y[j0 + 1:j0 + 2 * len(self.bus_numbers):2]
        currents = {s.name: complex(aux[2 * j], aux[2 * j + 1])
                    for j, s in enumerate(self._slots) if state.machines[j]}
        m = 2 * len(self._slots)
        i_ibr = complex(aux[m], aux[m + 1]) if self.has_ibr else 0j
        rot = complex(y[self._oi["cos"]], y[self._oi["sin"]]) if "cos" in self._oi else 1 + 0j
        self._cache_key = key
        self._cache_val = (dx, y, (v, currents, i_ibr, rot, converged, it, res))
        return self._cache_val


    def _updfcn(self, t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        return self._evaluate(np.asarray(x, float), np.asarray(u, float))[0]

    def _outfcn(self, t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        return self._evaluate(np.asarray(x, float), np.asarray(u, float))[1]


# --------------------------------------------------------------------------- helpers
#: Device blocks by (builder, kind, name, parameter values).  A block is a stateless
#: function of (x, u) once built, so plants with the same device data share it; this saves
#: the symbolic tracing and lambdification (a quarter of a second per block) on every rebuild.
_BLOCK_CACHE: dict[tuple, Block] = {}
_BLOCK_CACHE_SIZE = 256


def _build(factory_fn: Any, name: str, values: Mapping[str, Any]) -> Block:
    return factory_fn(name=name, **values)


def _cached(builder: Any, kind: Any, name: str, values: Mapping[str, Any]) -> Block:
    # numbers by value; structural options (booleans, tuples) by their repr
    key = (builder.__name__, getattr(kind, "__name__", kind), name,
           tuple(sorted((k, float(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                         else repr(v)) for k, v in values.items())))
    blk = _BLOCK_CACHE.get(key)
    if blk is None:
        blk = builder(kind, name, values)
        if len(_BLOCK_CACHE) >= _BLOCK_CACHE_SIZE:
            _BLOCK_CACHE.pop(next(iter(_BLOCK_CACHE)))
        _BLOCK_CACHE[key] = blk
    return blk


def _resolved(model: str, values: Mapping[str, float], owner: str) -> dict[str, float]:
    """Validated machine parameters (defaults filled) for the initial-condition formulas."""
    fac = MACHINE_BLOCKS[model][0]
    vals = dict(values)
    if model == "classical":
        vals.setdefault("E", 1.0)
    return fac.spec().resolve(vals, owner=owner)


def _norton(blk: Block, x0: np.ndarray) -> complex:
    r"""Complex-linear part ``a`` of a machine's affine current law at ``x0``.

    The stator current of the block's trace is :math:`\bar\imath = \bar\imath_0(x) +
    G(x)\,\bar v` (checked here symbolically: affine in the terminal voltage, no other
    input); ``a = (G_{11} + G_{22})/2 + \jmath (G_{21} - G_{12})/2`` is the rotor-invariant
    Norton admittance with which a network state is checked to be solvable (the residual
    carries the whole law, so nothing depends on the choice of ``a``).
    """
    fn = getattr(blk, "_network_norton", None)
    if fn is None:
        tr = blk.trace
        names_u = list(blk.spec.inputs)
        vd, vq = tr.u[names_u.index("v_d")], tr.u[names_u.index("v_q")]
        outs = list(blk.spec.outputs)
        g = [tr.g[outs.index("i_d")], tr.g[outs.index("i_q")]]
        G = [sp.diff(e, v) for e in g for v in (vd, vq)]
        for e in G:
            for v in (vd, vq):
                d2 = sp.diff(e, v)
                if d2 != 0 and sp.simplify(d2) != 0:
                    raise ValueError(f"{blk.name}: stator current is not affine in the "
                                     "terminal voltage; the network solution needs an affine "
                                     "law")
        for other in tr.u:
            if other in (vd, vq):
                continue
            if any(sp.diff(e, other) != 0 for e in g):
                raise ValueError(f"{blk.name}: stator current depends on input {other}")
        fn = sp.lambdify([tr.x], G, modules="math", cse=True)
        blk._network_norton = fn
    g11, g12, g21, g22 = fn(x0)
    return complex((g11 + g22) / 2, (g21 - g12) / 2)


def network_plant(case: Case, machine_data: Mapping[str, Any], exciter_data: Any = None,
                  governor_data: Mapping[str, Mapping[str, float]] | None = None,
                  agc_data: Mapping[str, Any] | None = None, *, frame: str = "voltage",
                  source: str = "current", machine: str = "two-axis",
                  exciters: bool | None = None, governors: bool = True,
                  agc: bool | None = None, load_model: str = "impedance",
                  zip_fractions: Sequence[float] = (1 / 3, 1 / 3, 1 / 3), ibr_bus: int = 2,
                  ibr_adjacent_bus: int = 7, load_input_bus: int | None = None,
                  X_L: float = 0.15, I_max: float = 2.4, pf_tol: float = 1e-12,
                  name: str = "plant") -> NetworkPlant:
    """Build the full-network plant of a case (module docstring).

    Parameters
    ----------
    case : Case
        Network, loads and generators; solved by :func:`etadesign.network.solve_power_flow`
        for the operating point.
    machine_data : mapping
        Generator name -> :class:`etadesign.cases.MachineData` (or a dict of block
        parameters) of the model ``machine``, or a :class:`BlockData` naming its own model
        (:data:`MACHINE_BLOCKS`: ``"two-axis"``, ``"classical"``, ``"genrou"``,
        ``"gensal"``).  Every generator needs an entry except the IBR: the one generator at
        ``ibr_bus`` without machine data.
    exciter_data : ExciterData or mapping, optional
        One record for every machine, or name -> record: an IEEE-T1 ``ExciterData`` or
        parameter dict, or a :class:`BlockData` (:data:`EXCITER_BLOCKS`).  ``None`` for a
        name: that machine has no exciter (constant field voltage); a machine without an
        ``E_fd`` input (classical) takes none.
    governor_data : mapping, optional
        Name -> TGOV1 parameters on the system base (see
        :func:`blocks.governors.tgov1_values`) or a :class:`BlockData`
        (:data:`GOVERNOR_BLOCKS`); ``None`` for a name: constant mechanical torque.  Needed
        with ``governors=True``.  A TGOV1 whose operating valve position lies outside
        ``[V_min, V_max]`` is refused.
    agc_data : mapping, optional
        ``B`` (frequency bias, default the sum of the governed units' steady-state gains:
        1/R of TGOV1, K times the sum of the K_i of IEEEG1), ``T_I``
        (default :data:`blocks.governors.AGC_T_I`), ``participation`` (name -> factor,
        normalised; default equal).
    frame : {"voltage", "fixed"}
        Control frame of a current-source IBR (ideal PLL, or fixed at the initial angle).
    source : {"current", "voltage"}
        IBR interface: current source (inputs ``i_d``, ``i_q``) or voltage source behind
        ``X_L`` with the current limit ``I_max`` (inputs ``e_d``, ``e_q``).
    machine : {"two-axis", "classical"}
        Machine model of every machine not given as a :class:`BlockData`.
    exciters : bool, optional
        IEEE Type-1 exciters on every machine; default True for the two-axis model and False
        for the classical one (which has no field winding; True with it is an error).
    governors : bool
        TGOV1 on every machine.
    agc : bool, optional
        Integral AGC on the CoI frequency acting on the governors; default ``governors``.
    load_model : {"impedance", "power", "zip"}
        Dynamic load model (module docstring); ``zip_fractions`` for ``"zip"``.
    ibr_bus, ibr_adjacent_bus : int
        Buses h and k of the interface (the frame is turned so that v_h has angle 0).
    load_input_bus : int, optional
        Bus of the ``dG_load``, ``dB_load`` inputs (default: the first load's bus).
    X_L, I_max : float
        Coupling reactance and current limit of a voltage-source IBR, pu.
    pf_tol : float
        Power-flow tolerance (pu); the equilibrium residual follows from it.
    name : str
        System name.

    Returns
    -------
    NetworkPlant
        Inputs ``i_d, i_q`` (or ``e_d, e_q``; none without an IBR), ``dG_load``,
        ``dB_load``.  Outputs ``v_h_d, v_h_q, v_k_d, v_k_q, i_hk_d, i_hk_q`` (branch h-k
        current at h), ``v_h_mag, P, Q, i_mag`` (injection at h), ``omega_g`` (= CoI speed),
        ``p_e_g`` (total machine power), ``solvable``, ``cos, sin`` (current source),
        ``i_inj_d, i_inj_q`` (device injection at h), ``V_<bus>_d, V_<bus>_q``,
        ``omega_<G>, P_<G>, Q_<G>, delta_<G>`` and ``omega_coi``.

    Raises
    ------
    ValueError
        Unknown option, unknown bus, a generator without a model, bad device data (e.g.
        H <= 0), a missing exciter/governor record.
    PowerFlowError
        If the power flow does not converge.
    """
    return NetworkPlant(case, machine_data, exciter_data, governor_data, agc_data,
                        frame=frame, source=source, machine=machine, exciters=exciters,
                        governors=governors, agc_on=agc, load_model=load_model,
                        zip_fractions=zip_fractions, ibr_bus=ibr_bus,
                        ibr_adjacent_bus=ibr_adjacent_bus, load_input_bus=load_input_bus,
                        X_L=X_L, I_max=I_max, pf_tol=pf_tol, name=name)
