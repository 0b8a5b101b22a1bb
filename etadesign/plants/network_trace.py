r"""The full-network plant's one network residual: a semi-explicit DAE over device traces.

The plant is written here once, as

.. math::

    \dot x = f(x, u, z; p), \qquad y = g(x, u, z; p), \qquad 0 = h(x, u, z; p),

over the device blocks' own traces (machines, exciters, governors, the AGC, the IBR's
network interface of :mod:`blocks.interfaces`).  :func:`etadesign.fast.compile_system`
compiles it with the rest of the closed loop; :class:`~etadesign.plants.network.NetworkPlant`
lambdifies the same expressions (and the symbolic :math:`\partial h/\partial z`) for its
python-control update and output functions and solves :math:`z` with :func:`newton_solve`.

The algebraic unknowns :math:`z` are the port voltages (real and imaginary part of the
voltage of every *port* bus: every machine's bus, the IBR bus, the load-input bus and, for
voltage-dependent loads, every load bus); the parameters :math:`p` are everything an event
changes (:class:`~etadesign.plants.network.NetworkState`): the columns :math:`W = A^{-1}E_p`
of the augmented network matrix at the ports (for every bus), the branch h-k current
coefficients, the in-service flags of the devices and the load data.  The residual is
Kirchhoff's law in port form,

.. math::

    h = z_p - W_{pp}\,J_p(x, u, z), \qquad
    J_p = \sum_{m\,@\,p} s_m\,(\bar\imath_m(x, \bar v_p) - a_m\bar v_p)
          + s_{IBR}\,\bar\imath_{IBR}(u, \bar v_p) - (\Delta G + \jmath\Delta B)\,\bar v_p
          + \dots

(:math:`s` the in-service flags, :math:`a_m` the machine admittance folded into
:math:`A`).  The voltage-source IBR (REGFM_A1) keeps its two-stage rule: a first set of port
voltages :math:`z^a` solves the network with the unlimited current
:math:`(\bar e - \bar v_h)/(\jmath X_L)`; the interface limits it to :math:`I_{max}` at the
angle of that solution; the second set :math:`z` solves the network with it injected.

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
import sympy as sp

from blocks.ops import EPS2

__all__ = ["AlgebraicTrace", "network_trace", "network_runtime", "network_trace_inputs",
           "newton_solve", "NEWTON_TOL", "NEWTON_MAXIT"]

#: Voltage (pu) below which constant-power load parts turn into constant impedance.
V_BREAK = 0.7
#: Convergence tolerance of the algebraic solve, max |h| (pu), as in the compiled engine.
NEWTON_TOL = 1e-12
#: Newton iterations before the restart from the operating-point solution.
NEWTON_MAXIT = 30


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
                 h_z: Callable[[np.ndarray], np.ndarray], z: np.ndarray, *,
                 tol: float = NEWTON_TOL, maxit: int = NEWTON_MAXIT
                 ) -> tuple[np.ndarray, int, float]:
    r"""Newton's method on a residual :math:`h(z) = 0` with its dense Jacobian.

    The iteration of the compiled engine's algebraic solve
    (:mod:`etadesign.fast.algebraic`): :math:`H_z\,\Delta z = -h` by LU with partial
    pivoting, the step halved (up to 12 times) until :math:`\max|h|` decreases, stopped at
    ``max|h| <= tol``, after ``maxit`` steps, or when a step no longer decreases the
    residual (the best iterate is kept).

    Parameters
    ----------
    h, h_z : callable
        ``z -> h(z)`` (length n) and ``z -> dh/dz`` (n x n, or row-major flat).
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
        try:
            dz = np.linalg.solve(np.asarray(h_z(z), dtype=float).reshape(n, n), -hv)
        except np.linalg.LinAlgError:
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

    ports = plant._fast_ports()
    npt = len(ports)
    port_of = {row: k for k, row in enumerate(ports)}
    nb = len(plant.bus_numbers)
    # W[b, k] = Wr + j Wi: column k of A^-1 at bus b
    W = [[(P.new(f"Wr_{b}_{k}"), P.new(f"Wi_{b}_{k}")) for k in range(npt)] for b in range(nb)]
    c_h = (P.new("ch_r"), P.new("ch_i"))
    c_k = (P.new("ck_r"), P.new("ck_i"))
    on = {s.name: P.new(f"on_{s.name}") for s in slots}
    on_ibr = P.new("on_ibr")
    loads = plant._fast_loads()          # [(bus row, port)] of voltage-dependent loads
    load_p = [(P.new(f"s0r_{j}"), P.new(f"s0i_{j}"), P.new(f"v0_{j}"), P.new(f"y0r_{j}"),
               P.new(f"y0i_{j}")) for j in range(len(loads))]

    regfm = plant.has_ibr and plant.source == "voltage"
    nsets = 2 if regfm else 1
    Z = [sp.Symbol(f"{plant.name}_z{i}", real=True) for i in range(2 * npt * nsets)]
    zb = [(Z[2 * k], Z[2 * k + 1]) for k in range(npt)]                  # the solution
    za = [(Z[2 * npt + 2 * k], Z[2 * npt + 2 * k + 1]) for k in range(npt)] if regfm else zb

    names_u = list(plant.input_labels)
    dg, db = U[names_u.index("dG_load")], U[names_u.index("dB_load")]
    kh = port_of[index[plant.h]] if plant.has_ibr else -1
    kl = port_of[index[plant.load_input_bus]]
    f_z, f_i, f_p = plant.zip_fractions
    v_break = V_BREAK

    def machine_current(s, xm: list, v: tuple) -> tuple:
        # the stator current depends on the terminal voltage only (checked by the plant)
        um = [v[0], v[1], sp.Integer(0)] + ([sp.Integer(0)] if "E_fd" in s.block.spec.inputs
                                            else [])
        _, g = _device(s.block, xm, um)
        o = s.out
        return g[o["i_d"]], g[o["i_q"]]

    def injections(z: list, i_ibr: tuple | None) -> list[tuple]:
        J = [[sp.Integer(0), sp.Integer(0)] for _ in range(npt)]
        for s in slots:
            k = port_of[s.row]
            v = z[k]
            i0 = machine_current(s, X[s.xs], v)
            a = s.a_fold
            av = (a.real * v[0] - a.imag * v[1], a.real * v[1] + a.imag * v[0])
            J[k][0] += on[s.name] * (i0[0] - av[0])
            J[k][1] += on[s.name] * (i0[1] - av[1])
        if i_ibr is not None:
            J[kh][0] += on_ibr * i_ibr[0]
            J[kh][1] += on_ibr * i_ibr[1]
        v = z[kl]
        J[kl][0] += -(dg * v[0] - db * v[1])
        J[kl][1] += -(db * v[0] + dg * v[1])
        for (_row, k), (s0r, s0i, v0, y0r, y0i) in zip(loads, load_p, strict=True):
            v = z[k]
            r = sp.sqrt(v[0] ** 2 + v[1] ** 2 + EPS2)
            pp = sp.Piecewise((1 / r ** 2, r >= v_break), (1 / v_break ** 2, True))
            hval = (f_z / v0 ** 2 + f_i / (v0 * r) + f_p * pp)
            yr, yi = y0r - s0r * hval, y0i + s0i * hval        # y0 - conj(s0) * h
            J[k][0] += yr * v[0] - yi * v[1]
            J[k][1] += yr * v[1] + yi * v[0]
        return J

    def residual(z: list, J: list) -> list:
        out = []
        for k, row in enumerate(ports):
            wr = sum((_cx_mul(W[row][j], J[j])[0] for j in range(npt)), sp.Integer(0))
            wi = sum((_cx_mul(W[row][j], J[j])[1] for j in range(npt)), sp.Integer(0))
            out += [z[k][0] - wr, z[k][1] - wi]
        return out

    # the IBR interface is a device with its own trace (blocks.interfaces)
    i_ibr: tuple | None = None
    rotation = (sp.Integer(1), sp.Integer(0))
    h: list = []
    if plant.has_ibr:
        dev = plant._interface
        o = {n: j for j, n in enumerate(dev.spec.outputs)}
        if plant.source == "current":
            _, gi = _device(dev, [], [U[0], U[1], *zb[kh]])
            rotation = (gi[o["cos"]], gi[o["sin"]])
        else:           # REGFM_A1: i_u at the first solution z^a, the limited current in z
            _, gi = _device(dev, [], [U[0], U[1], *za[kh]])
            h = residual(za, injections(za, (gi[o["i_u_d"]], gi[o["i_u_q"]])))
        i_ibr = (gi[o["i_net_d"]], gi[o["i_net_q"]])
    J = injections(zb, i_ibr)
    h = residual(zb, J) + h

    # bus voltages V = W J, at every bus
    V = []
    for b in range(nb):
        V.append((sum((_cx_mul(W[b][j], J[j])[0] for j in range(npt)), sp.Integer(0)),
                  sum((_cx_mul(W[b][j], J[j])[1] for j in range(npt)), sp.Integer(0))))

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
    rh = index[plant.h]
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
                      "has_ibr", "source", "frame", "h", "k", "load_input_bus",
                      "zip_fractions", "values", "_agc", "_xa", "_oi", "_slots", "_interface")
TRACE_SLOT_FIELDS = ("name", "bus", "row", "model", "block", "xs", "a_fold", "H", "T_M0",
                     "E_fd0", "out", "exciter", "xe", "governor", "xg", "P_ref0", "agc_output",
                     "oy", "om", "oir")
#: Plant methods :func:`network_trace` calls (their results, or run-time callables).
TRACE_PLANT_METHODS = ("_fast_ports", "_fast_loads", "_fast_parameters", "_network_z")


def network_trace_inputs(plant) -> dict:
    """Everything :func:`network_trace` is built from, as plain data and blocks.

    Equal inputs give the same DAE form; :func:`etadesign.fast.compile_system` keys its
    cache on them, so that a loaded model needs no symbolic work at all.  The source of
    this module is part of them.
    """
    d = {f: getattr(plant, f) for f in TRACE_PLANT_FIELDS if f != "_slots"}
    d["_slots"] = [{f: getattr(s, f) for f in TRACE_SLOT_FIELDS} for s in plant._slots]
    d["ports"], d["loads"] = plant._fast_ports(), plant._fast_loads()
    d["constants"] = {"V_BREAK": V_BREAK, "EPS2": EPS2}
    d["source"] = Path(__file__).read_bytes()
    return d

