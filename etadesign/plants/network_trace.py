r"""The full-network plant's one network residual: a semi-explicit DAE in sparse nodal form.

The plant is written here once, as

.. math::

    \dot x = f(x, u, z; p), \qquad y = g(x, u, z; p), \qquad 0 = h(x, u, z; p),

over the device blocks' own traces (machines, exciters, governors, the AGC, the IBR's
network interface of :mod:`blocks.interfaces`).  :func:`etadesign.fast.compile_system`
compiles it with the rest of the closed loop; :class:`~etadesign.plants.network.NetworkPlant`
lambdifies the same expressions (and the nonzero entries of :math:`\partial h/\partial z`)
for its python-control update and output functions and solves :math:`z` with
:func:`newton_solve`.

Unknowns, parameters, residual
------------------------------
The algebraic unknowns :math:`z` are the real and imaginary parts of the voltage of *every*
bus, :math:`z = (\Re\bar v_1, \Im\bar v_1, \dots, \Re\bar v_n, \Im\bar v_n)` in the case's
bus order.  The parameters :math:`p` are everything an event changes, in this order
(:meth:`~etadesign.plants.network.NetworkPlant.network_parameters` writes them from a
:class:`~etadesign.plants.network.NetworkState`):

=====================  ==================================================================
``G_<i>_<j>, B_<i>_<j>``  :math:`Y_{ij} = G_{ij} + \jmath B_{ij}` on a fixed structural
                       pattern: every bus diagonal and both off-diagonal entries of every
                       branch of the case, in service or not (CSR order)
``r_<b>``              row scale of bus b, :math:`1/\max(1, s_b/Y_s)` (below)
``ch_*, ck_*``         :math:`c_h, c_k` of the branch current :math:`\bar\imath_{hk} =
                       c_h\bar v_h + c_k\bar v_k` (the h-k branches in service)
``on_<G>, on_ibr``     in-service flags :math:`s` of the machines and the IBR
``s0*, v0, y0*``       the voltage-dependent loads: :math:`S_0`, :math:`|V_0|`, the folded
                       :math:`y_0 = S_0^*/|V_0|^2` (``load_model`` other than impedance)
=====================  ==================================================================

so a fault shunt at any bus, a branch trip or a load change is a change of values, never of
the form.  :math:`Y` is the bus admittance matrix of the branches in service, the case's
bus shunts, the constant-impedance loads :math:`y_0` (all loads, folded at the power-flow
voltage) and the fault admittances.  The residual is Kirchhoff's current law at every bus,

.. math::

    h_b = r_b\Big(\sum_j Y_{bj}\bar v_j - \sum_{d\,@\,b} s_d\,\bar\imath_d(x, u, \bar v_b)
          + (\Delta G + \jmath\Delta B)\,\bar v_b\,[b = b_{in}]
          - (y_{0} - S_0^*\,\phi(|\bar v_b|))\,\bar v_b\,[b\ \text{a load bus}]\Big) = 0

with the devices :math:`d` at bus b: each machine's stator current
:math:`\bar\imath_m(x, \bar v)` from its own block (affine in :math:`\bar v`; its admittance
is *not* folded into :math:`Y`: the residual carries the whole law, so a machine trip is its
flag alone and :math:`Y` does not depend on the rotor), each IBR interface's current from
:mod:`blocks.interfaces` (a list of interfaces, each at its bus: the plant has one), the
``dG_load``, ``dB_load`` input at ``load_input_bus``, and :math:`\phi = f_Z/V_0^2 + f_I/(V_0
|v|) + f_P/\max(|v|, 0.7)^2` of the ZIP and constant-power loads.  The residual is a current (pu):
:math:`\max|h| \le 10^{-12}` bounds the voltage error by the driving-point impedances
(below 1 pu) times :math:`10^{-12}`.  A row's rounding grows with
:math:`s_b = \sum_j|Y_{bj}| + \sum_{m@b}|a_m|` (:math:`a_m` a machine's rotor-invariant
admittance, :math:`1/x''`); where it would come near the tolerance -- :math:`s_b` above
:math:`Y_s` = :data:`Y_ROW_SCALE` = 100 pu: a short line or bus tie, a machine of
:math:`x'' = 10^{-4}` (npcc140 has both), a very large unit -- the row scale :math:`r_b`
brings the row back to :math:`Y_s`, a rounding floor near :math:`10^{-13}`; elsewhere
:math:`r_b = 1` (all rows of the 9-bus case).  Every bus-voltage output is :math:`z` itself,
the branch current h-k is :math:`c_h\bar v_h + c_k\bar v_k`, and the symbolic size of
:math:`h` is
:math:`O(n_{bus} + n_{branch} + n_{device})` (:math:`\partial h/\partial z` has the
pattern of :math:`Y`).

The voltage-source IBR (REGFM_A1) keeps its two-stage rule: a first set of bus voltages
:math:`z^a` (also nodal, after :math:`z`) solves the network with the unlimited current
:math:`(\bar e - \bar v_h)/(\jmath X_L)`; the interface limits it to :math:`I_{max}` at the
angle of that solution; the second set :math:`z` solves the network with it injected.

Branches and the dynamic-phasor network
---------------------------------------
:math:`Y` is assembled per branch (:func:`stamp_branches`): branch :math:`k` from bus f to
bus t adds its two-port :math:`(y_{ff}, y_{ft}, y_{tf}, y_{tt})` of
:func:`etadesign.network.ybus.branch_admittances` at four fixed slots of the pattern, times
its in-service flag.  A dynamic-phasor network (:mod:`blocks.dynphasor`: the RL series
current of a branch and the pi section's shunt voltages as states) comes out of the same
builder by leaving a dynamic branch's series part out of the stamp (its shunt arms stay on
the diagonals) and adding its state current :math:`\bar\imath_k` as a device at f and
:math:`-\bar\imath_k` at t, with :math:`L\,d\bar\imath_k/dt = \bar v_f - \bar v_t - (R +
\jmath\omega L)\bar\imath_k`; the algebraic nodal network above is its singular limit
:math:`L \to 0` (:math:`\bar\imath_k = y_s(\bar v_f - \bar v_t)`, the stamp).

Every device equation comes from the device block's trace; only the wiring (which signal
feeds which input) and Kirchhoff's law are written here.  ``solvable`` is the solver's
convergence flag ``ok`` times :math:`|\bar v_h| > 10^{-6}`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sps
import sympy as sp
from scipy.sparse.linalg import splu

from blocks.ops import EPS2

__all__ = ["AlgebraicTrace", "YPattern", "stamp_branches", "network_trace",
           "network_runtime", "network_trace_inputs", "newton_solve", "NEWTON_TOL",
           "NEWTON_MAXIT", "Y_ROW_SCALE"]

#: Voltage (pu) below which constant-power load parts turn into constant impedance.
V_BREAK = 0.7
#: Convergence tolerance of the algebraic solve, max |h| (pu), as in the compiled engine.
NEWTON_TOL = 1e-12
#: Newton iterations before the restart from the operating-point solution.
NEWTON_MAXIT = 30
#: Row sum of |Y| and the machine admittances (pu) above which a bus's residual is scaled
#: down to it (module docstring).
Y_ROW_SCALE = 100.0


@dataclass
class AlgebraicTrace:
    """A subsystem written as a semi-explicit DAE over sympy symbols.

    Attributes
    ----------
    x, u : list of sympy.Symbol
        States and inputs (python-control order of the subsystem).
    z : list of sympy.Symbol
        Algebraic unknowns.
    p : list of sympy.Symbol
        Parameters that events change (values from ``p_values``).
    ok : sympy.Symbol
        Convergence flag of the algebraic solve (1.0 or 0.0), set by the solver.
    f, g, h : list of sympy.Expr
        Right-hand side, outputs and residuals (``len(h) == len(z)``).
    p_values : callable
        ``() -> ndarray``: the current parameter values.
    z_values : callable
        ``(x, u) -> ndarray``: a solution of ``h = 0`` (the subsystem's own solver), the
        starting point of the compiled Newton iteration.
    aux : list of sympy.Expr
        Further signals of the solution that are not outputs (for the network plant: each
        machine's and the IBR's injected current, network frame, real and imaginary parts).
    """

    x: list[sp.Symbol]
    u: list[sp.Symbol]
    z: list[sp.Symbol]
    p: list[sp.Symbol]
    ok: sp.Symbol
    f: list[sp.Expr]
    g: list[sp.Expr]
    h: list[sp.Expr]
    p_values: Callable[[], np.ndarray]
    z_values: Callable[[np.ndarray, np.ndarray], np.ndarray]
    aux: list[sp.Expr] = field(default_factory=list)


class YPattern:
    """The fixed structural pattern of a bus admittance matrix (module docstring).

    Every bus diagonal and the two off-diagonal entries of every branch, whatever is in
    service, in CSR order (``indptr``, ``indices``; parallel branches share their slots).

    Attributes
    ----------
    n : int
        Buses.
    indptr, indices : numpy.ndarray of int
        CSR structure (columns sorted within each row).
    diag : numpy.ndarray of int
        Slot (index into the values) of each diagonal entry (b, b).
    ff, ft, tf, tt : numpy.ndarray of int
        Slots of each branch's entries (f, f), (f, t), (t, f), (t, t).
    """

    def __init__(self, n: int, f: np.ndarray, t: np.ndarray) -> None:
        f, t = np.asarray(f, dtype=np.int64), np.asarray(t, dtype=np.int64)
        d = np.arange(n, dtype=np.int64)
        rows, cols = np.concatenate([d, f, t]), np.concatenate([d, t, f])
        m = sps.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
        m.sum_duplicates()
        m.sort_indices()
        self.n = int(n)
        self.indptr = m.indptr.astype(np.int64)
        self.indices = m.indices.astype(np.int64)
        self.diag = self.slots(d, d)
        self.ff, self.ft = self.slots(f, f), self.slots(f, t)
        self.tf, self.tt = self.slots(t, f), self.slots(t, t)

    @property
    def nnz(self) -> int:
        """Entries of the pattern."""
        return int(self.indices.size)

    def slots(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Slot of each entry ``(rows[k], cols[k])`` (each one of the pattern)."""
        out = np.empty(len(rows), dtype=np.int64)
        for k, (r, c) in enumerate(zip(rows, cols, strict=True)):
            lo, hi = self.indptr[r], self.indptr[r + 1]
            out[k] = lo + int(np.searchsorted(self.indices[lo:hi], c))
        return out

    def row_entries(self) -> list[list[tuple[int, int]]]:
        """Per row: ``(column, slot)`` of each entry."""
        return [[(int(self.indices[s]), s) for s in range(self.indptr[r], self.indptr[r + 1])]
                for r in range(self.n)]

    def matrix(self, values: np.ndarray) -> sps.csr_matrix:
        """The complex matrix with ``values`` on the pattern (explicit zeros kept)."""
        return sps.csr_matrix((np.asarray(values, dtype=complex), self.indices, self.indptr),
                              shape=(self.n, self.n))


def stamp_branches(pattern: YPattern, yff: np.ndarray, yft: np.ndarray, ytf: np.ndarray,
                   ytt: np.ndarray, on: np.ndarray, diag: np.ndarray | None = None
                   ) -> np.ndarray:
    r"""Values of :math:`Y` on ``pattern``: each branch in service stamped, plus ``diag``.

    .. math::

        Y_{ff} \mathrel{+}= s_k y_{ff,k},\ Y_{ft} \mathrel{+}= s_k y_{ft,k},\
        Y_{tf} \mathrel{+}= s_k y_{tf,k},\ Y_{tt} \mathrel{+}= s_k y_{tt,k},\qquad
        Y_{bb} \mathrel{+}= d_b

    Parameters
    ----------
    pattern : YPattern
        The fixed pattern (its branch slots in the order of the arrays).
    yff, yft, ytf, ytt : ndarray of complex
        Two-port admittances per branch (:func:`etadesign.network.ybus.branch_admittances`).
    on : ndarray of bool
        In-service flag :math:`s_k` per branch.
    diag : ndarray of complex, optional
        Shunt admittance per bus (bus shunts, loads, faults).

    Returns
    -------
    ndarray of complex
        ``pattern.nnz`` values.
    """
    on = np.asarray(on, dtype=bool)
    vals = np.zeros(pattern.nnz, dtype=complex)
    for slots, y in ((pattern.ff, yff), (pattern.ft, yft), (pattern.tf, ytf),
                     (pattern.tt, ytt)):
        np.add.at(vals, slots[on], np.asarray(y, dtype=complex)[on])
    if diag is not None:
        np.add.at(vals, pattern.diag, np.asarray(diag, dtype=complex))
    return vals


class _Params:
    """Named parameter symbols in declaration order."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.symbols: list[sp.Symbol] = []
        self.names: list[str] = []

    def new(self, name: str) -> sp.Symbol:
        s = sp.Symbol(f"{self.prefix}{name}", real=True)
        self.symbols.append(s)
        self.names.append(name)
        return s


def _cx_mul(a: tuple, b: tuple) -> tuple:
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _device(blk, x: list, u: list) -> tuple[list, list]:
    """A device block's (f, g) with its states and inputs replaced."""
    tr = blk.trace
    sub = dict(zip(tr.x, x, strict=True))
    sub.update(zip(tr.u, u, strict=True))
    return ([sp.sympify(e).xreplace(sub) for e in tr.f],
            [sp.sympify(e).xreplace(sub) for e in tr.g])


def newton_solve(h: Callable[[np.ndarray], np.ndarray],
                 h_z: Callable[[np.ndarray], np.ndarray | sps.spmatrix], z: np.ndarray, *,
                 tol: float = NEWTON_TOL, maxit: int = NEWTON_MAXIT
                 ) -> tuple[np.ndarray, int, float]:
    r"""Newton's method on a residual :math:`h(z) = 0` with its dense or sparse Jacobian.

    The iteration of the compiled engine's algebraic solve
    (:mod:`etadesign.fast.algebraic`): :math:`H_z\,\Delta z = -h` by LU with partial
    pivoting (dense: LAPACK; a ``scipy.sparse`` :math:`H_z`: SuperLU,
    ``scipy.sparse.linalg.splu``), the step halved (up to 12 times) until :math:`\max|h|`
    decreases, stopped at ``max|h| <= tol``, after ``maxit`` steps, or when a step no longer
    decreases the residual or the Jacobian is singular (the best iterate is kept).

    Parameters
    ----------
    h, h_z : callable
        ``z -> h(z)`` (length n) and ``z -> dh/dz``: an n x n array (or row-major flat) or
        a ``scipy.sparse`` matrix.
    z : ndarray
        Start.

    Returns
    -------
    (z, iterations, residual) : (ndarray, int, float)
        The last iterate, the steps taken and its :math:`\max|h|`.
    """
    z = np.array(z, dtype=float)
    n = z.size
    hv = np.asarray(h(z), dtype=float)
    err = float(np.max(np.abs(hv))) if n else 0.0
    it = 0
    while err > tol and it < maxit:
        jac = h_z(z)
        try:
            if sps.issparse(jac):
                dz = splu(sps.csc_matrix(jac, dtype=float)).solve(-hv)
            else:
                dz = np.linalg.solve(np.asarray(jac, dtype=float).reshape(n, n), -hv)
        except (np.linalg.LinAlgError, RuntimeError):
            break
        if not np.all(np.isfinite(dz)):
            break
        t, errn, zn, hn = 1.0, math.inf, z, hv
        for _ in range(12):
            zn = z + t * dz
            hn = np.asarray(h(zn), dtype=float)
            errn = float(np.max(np.abs(hn)))
            if errn < err:
                break
            t *= 0.5
        if not errn < err:
            break
        z, hv, err = zn, hn, errn
        it += 1
    return z, it, err


def network_trace(plant) -> AlgebraicTrace:
    """The plant's semi-explicit DAE form (module docstring)."""
    X = [sp.Symbol(f"{plant.name}_x{i}", real=True) for i in range(plant.nstates)]
    U = [sp.Symbol(f"{plant.name}_u{i}", real=True) for i in range(plant.ninputs)]
    P = _Params(f"{plant.name}_p_")
    ok = sp.Symbol(f"{plant.name}_ok", real=True)
    index = plant._index
    slots = plant._slots
    nb = len(plant.bus_numbers)

    # parameters, in the order of NetworkPlant.network_parameters
    pattern = plant._y_pattern()
    entries = pattern.row_entries()
    Y = [None] * pattern.nnz
    for r, row in enumerate(entries):
        for c, s in row:
            Y[s] = (P.new(f"G_{r}_{c}"), P.new(f"B_{r}_{c}"))
    scale = [P.new(f"r_{b}") for b in range(nb)]
    c_h = (P.new("ch_r"), P.new("ch_i"))
    c_k = (P.new("ck_r"), P.new("ck_i"))
    on = {s.name: P.new(f"on_{s.name}") for s in slots}
    on_ibr = P.new("on_ibr")
    loads = plant._fast_loads()          # bus rows of the voltage-dependent loads
    load_p = [(P.new(f"s0r_{j}"), P.new(f"s0i_{j}"), P.new(f"v0_{j}"), P.new(f"y0r_{j}"),
               P.new(f"y0i_{j}")) for j in range(len(loads))]

    regfm = plant.has_ibr and plant.source == "voltage"
    nsets = 2 if regfm else 1
    Z = [sp.Symbol(f"{plant.name}_z{i}", real=True) for i in range(2 * nb * nsets)]
    zb = [(Z[2 * b], Z[2 * b + 1]) for b in range(nb)]                    # the solution
    za = [(Z[2 * nb + 2 * b], Z[2 * nb + 2 * b + 1]) for b in range(nb)] if regfm else zb

    names_u = list(plant.input_labels)
    dg, db = U[names_u.index("dG_load")], U[names_u.index("dB_load")]
    rh = index[plant.h]
    rl = index[plant.load_input_bus]
    f_z, f_i, f_p = plant.zip_fractions
    v_break = V_BREAK

    def machine_current(s, xm: list, v: tuple) -> tuple:
        # the stator current depends on the terminal voltage only (checked by the plant)
        um = [v[0], v[1], sp.Integer(0)] + ([sp.Integer(0)] if "E_fd" in s.block.spec.inputs
                                            else [])
        _, g = _device(s.block, xm, um)
        o = s.out
        return g[o["i_d"]], g[o["i_q"]]

    def residual(z: list, ibrs: list[tuple[int, sp.Symbol, tuple]]) -> list:
        """KCL at every bus; ``ibrs``: (bus row, flag, current) of each IBR interface."""
        # what leaves bus b into the network and its shunts, minus what the devices inject
        out_r: list[list] = [[] for _ in range(nb)]
        out_i: list[list] = [[] for _ in range(nb)]
        for b, row in enumerate(entries):
            for c, s in row:
                yv = _cx_mul(Y[s], z[c])
                out_r[b].append(yv[0])
                out_i[b].append(yv[1])
        for s in slots:
            i0 = machine_current(s, X[s.xs], z[s.row])
            out_r[s.row].append(-on[s.name] * i0[0])
            out_i[s.row].append(-on[s.name] * i0[1])
        for row, flag, cur in ibrs:
            out_r[row].append(-flag * cur[0])
            out_i[row].append(-flag * cur[1])
        v = z[rl]
        out_r[rl].append(dg * v[0] - db * v[1])
        out_i[rl].append(db * v[0] + dg * v[1])
        for row, (s0r, s0i, v0, y0r, y0i) in zip(loads, load_p, strict=True):
            v = z[row]
            r = sp.sqrt(v[0] ** 2 + v[1] ** 2 + EPS2)
            pp = sp.Piecewise((1 / r ** 2, r >= v_break), (1 / v_break ** 2, True))
            hval = (f_z / v0 ** 2 + f_i / (v0 * r) + f_p * pp)
            yr, yi = y0r - s0r * hval, y0i + s0i * hval        # y0 - conj(s0) * h
            out_r[row].append(-(yr * v[0] - yi * v[1]))
            out_i[row].append(-(yr * v[1] + yi * v[0]))
        out = []
        for b in range(nb):
            out += [scale[b] * sp.Add(*out_r[b]), scale[b] * sp.Add(*out_i[b])]
        return out

    # the IBR interfaces are devices with their own traces (blocks.interfaces), each at its
    # bus; the plant has one
    i_ibr: tuple | None = None
    rotation = (sp.Integer(1), sp.Integer(0))
    h: list = []
    ibrs: list[tuple[int, sp.Symbol, tuple]] = []
    if plant.has_ibr:
        dev = plant._interface
        o = {n: j for j, n in enumerate(dev.spec.outputs)}
        if plant.source == "current":
            _, gi = _device(dev, [], [U[0], U[1], *zb[rh]])
            rotation = (gi[o["cos"]], gi[o["sin"]])
        else:           # REGFM_A1: i_u at the first solution z^a, the limited current in z
            _, gi = _device(dev, [], [U[0], U[1], *za[rh]])
            h = residual(za, [(rh, on_ibr, (gi[o["i_u_d"]], gi[o["i_u_q"]]))])
        i_ibr = (gi[o["i_net_d"]], gi[o["i_net_q"]])
        ibrs.append((rh, on_ibr, i_ibr))
    h = residual(zb, ibrs) + h

    V = zb                                  # every bus voltage is an unknown
    nx = plant.nstates
    f: list = [sp.Integer(0)] * nx
    oi = plant._oi
    y: list = [sp.Integer(0)] * len(oi)
    h_tot = sum((on[s.name] * s.H for s in slots), sp.Integer(0))
    w_coi = sum((on[s.name] * s.H * X[s.xs.start + 1] for s in slots), sp.Integer(0)) / h_tot
    y_agc: list = []
    if plant._agc is not None:
        fa, ga = _device(plant._agc, X[plant._xa], [w_coi])
        f[plant._xa] = fa
        y_agc = ga
    p_e_total = sp.Integer(0)
    i_dev_h = (sp.Integer(0), sp.Integer(0))
    aux: list = []
    for s in slots:
        xm = X[s.xs]
        w_m = xm[1]
        sw = on[s.name]
        jw, jp, jq, jd = s.oy
        vb = V[s.row]
        t_m = s.T_M0
        if s.governor is not None:
            p_ref = s.P_ref0 + (y_agc[s.agc_output] if s.agc_output >= 0 else 0)
            fg, gg = _device(s.governor, X[s.xg], [w_m, p_ref])
            f[s.xg] = [sw * e for e in fg]
            t_m = gg[s.governor.spec.outputs.index("P_m")]
        if "E_fd" in s.block.spec.inputs:
            e_fd = s.E_fd0
            if s.exciter is not None:
                xe = X[s.xe]
                e_fd = xe[s.exciter.spec.states.index("E_fd")]
                fe, _ = _device(s.exciter, xe, [sp.sqrt(vb[0] ** 2 + vb[1] ** 2)])
                f[s.xe] = [sw * e for e in fe]
            um = [vb[0], vb[1], t_m, e_fd]
        else:
            um = [vb[0], vb[1], t_m]
        fm, gm = _device(s.block, xm, um)
        f[s.xs] = [sw * e for e in fm]
        ki, kq, kp, kr = s.om
        aux += [sw * gm[ki], sw * gm[kq]]
        if s.bus == plant.h:
            i_dev_h = (i_dev_h[0] + sw * gm[ki], i_dev_h[1] + sw * gm[kq])
        p_e_total += sw * gm[kp]
        y[jw], y[jp], y[jq], y[jd] = w_m, sw * gm[kp], sw * gm[kr], xm[0]
        y[s.oir[0]], y[s.oir[1]] = sw * gm[s.oir[2]], sw * gm[s.oir[3]]
    vh, vk = V[rh], V[index[plant.k]]
    if plant.has_ibr:
        i_dev_h = (i_dev_h[0] + on_ibr * i_ibr[0], i_dev_h[1] + on_ibr * i_ibr[1])
        aux += [on_ibr * i_ibr[0], on_ibr * i_ibr[1]]
    i_hk = tuple(a + b for a, b in zip(_cx_mul(c_h, vh), _cx_mul(c_k, vk), strict=True))
    s_h = _cx_mul(vh, (i_dev_h[0], -i_dev_h[1]))
    vh_mag = sp.sqrt(vh[0] ** 2 + vh[1] ** 2)
    y[oi["v_h_d"]], y[oi["v_h_q"]] = vh
    y[oi["v_k_d"]], y[oi["v_k_q"]] = vk
    y[oi["i_hk_d"]], y[oi["i_hk_q"]] = i_hk
    y[oi["v_h_mag"]] = vh_mag
    y[oi["P"]], y[oi["Q"]] = s_h
    y[oi["i_mag"]] = sp.sqrt(i_dev_h[0] ** 2 + i_dev_h[1] ** 2)
    y[oi["omega_g"]] = w_coi
    y[oi["p_e_g"]] = p_e_total
    y[oi["solvable"]] = sp.Piecewise((ok, vh_mag > 1e-6), (sp.Integer(0), True))
    if "cos" in oi:
        y[oi["cos"]], y[oi["sin"]] = rotation
    y[oi["i_inj_d"]], y[oi["i_inj_q"]] = i_dev_h
    for b, bus in enumerate(plant.bus_numbers):
        y[oi[f"V_{bus}_d"]], y[oi[f"V_{bus}_q"]] = V[b]
    y[oi["omega_coi"]] = w_coi

    p_values, z_values = network_runtime(plant)
    return AlgebraicTrace(x=X, u=U, z=Z, p=P.symbols, ok=ok, f=f, g=y, h=h,
                          p_values=p_values, z_values=z_values, aux=aux)


def network_runtime(plant) -> tuple[Callable[[], np.ndarray],
                                    Callable[[np.ndarray, np.ndarray], np.ndarray]]:
    """The DAE form's run-time callables without the form itself: ``(p_values, z_values)``
    (:class:`AlgebraicTrace`), for a compiled form loaded from the cache."""
    def z_values(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        x, u = np.asarray(x, float), np.asarray(u, float)
        if plant.network == plant.nominal_network and np.array_equal(x, plant.x0) \
                and np.array_equal(u, plant.u0):
            return plant._z_op.copy()           # the power flow's solution (no sympy work)
        return plant._network_z(x, u)[0]

    return plant._fast_parameters, z_values


#: What :func:`network_trace` reads of the plant and of each machine slot (the slots'
#: in-service flags and the network matrices are parameters ``p``, read at run time).
#: ``tests/fast/test_cache.py`` records every attribute :func:`network_trace` touches and
#: checks that it is listed here.
TRACE_PLANT_FIELDS = ("name", "nstates", "ninputs", "input_labels", "_index", "bus_numbers",
                      "has_ibr", "source", "h", "k", "load_input_bus", "zip_fractions",
                      "_agc", "_xa", "_oi", "_slots", "_interface")
TRACE_SLOT_FIELDS = ("name", "bus", "row", "block", "xs", "H", "T_M0", "E_fd0", "out",
                     "exciter", "xe", "governor", "xg", "P_ref0", "agc_output", "oy", "om",
                     "oir")
#: Plant methods :func:`network_trace` calls (their results, or run-time callables).
TRACE_PLANT_METHODS = ("_y_pattern", "_fast_loads", "_fast_parameters", "_network_z")


def network_trace_inputs(plant) -> dict:
    """Everything :func:`network_trace` is built from, as plain data and blocks.

    Equal inputs give the same DAE form; :func:`etadesign.fast.compile_system` keys its
    cache on them, so that a loaded model needs no symbolic work at all.  The source of
    this module is part of them.
    """
    d = {f: getattr(plant, f) for f in TRACE_PLANT_FIELDS if f != "_slots"}
    d["_slots"] = [{f: getattr(s, f) for f in TRACE_SLOT_FIELDS} for s in plant._slots]
    pat = plant._y_pattern()
    d["pattern"] = (pat.n, pat.indptr, pat.indices)
    d["loads"] = plant._fast_loads()
    d["constants"] = {"V_BREAK": V_BREAK, "EPS2": EPS2}
    d["source"] = Path(__file__).read_bytes()
    return d
