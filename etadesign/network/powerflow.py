r"""Newton–Raphson power flow in polar coordinates.

Unknowns are the angles :math:`\theta` of the PV and PQ buses and the magnitudes :math:`|V|` of
the PQ buses. With the complex bus injections

.. math::

    S(V) = \operatorname{diag}(V)\,(Y_{bus} V)^*, \qquad V = |V| e^{j\theta},

and the specified injections :math:`S^{sp} = S_{gen} - S_{load}` (generation P at PV buses,
minus the constant-power loads), the mismatch is

.. math::

    F(x) = \begin{bmatrix} \operatorname{Re}(S - S^{sp})_{pv,pq} \\
                           \operatorname{Im}(S - S^{sp})_{pq} \end{bmatrix}

and each iteration solves :math:`J\,\Delta x = -F` with the analytic sparse Jacobian

.. math::

    \frac{\partial S}{\partial \theta} = j\,\operatorname{diag}(V)\,
        \big(\operatorname{diag}(I) - Y_{bus}\operatorname{diag}(V)\big)^*, \qquad
    \frac{\partial S}{\partial |V|} = \operatorname{diag}(V)\,
        \big(Y_{bus}\operatorname{diag}(V/|V|)\big)^* +
        \operatorname{diag}(I)^*\operatorname{diag}(V/|V|),

(:math:`I = Y_{bus} V`; from :math:`dS = \operatorname{diag}(dV) I^* +
\operatorname{diag}(V)(Y_{bus}\,dV)^*` with :math:`dV = jV\,d\theta` and
:math:`dV = (V/|V|)\,d|V|`), taking rows ``Re`` at PV+PQ and ``Im`` at PQ buses and columns
θ at PV+PQ and |V| at PQ buses. The iteration stops when :math:`\max|F| <` ``tol`` (pu).

Optional Q-limit enforcement: after convergence, each PV generator whose reactive output lies
outside ``[q_min, q_max]`` is fixed at the violated limit and its bus becomes PQ, and the power
flow is solved again (one-way switching, as MATPOWER's ``ENFORCE_Q_LIMS``). The slack
generator's limits are not enforced. Where several generators share a bus, the bus's limits
are the sums of theirs.

Several generators at one bus: each PV unit produces its scheduled ``p``; at the slack bus the
first listed unit takes the balance. The bus's reactive output is shared as MATPOWER does, in
proportion to the units' Q ranges, :math:`Q_i = Q_{min,i} + (Q - \sum Q_{min})\,
(Q_{max,i} - Q_{min,i}) / \sum (Q_{max} - Q_{min})`, when every range is finite and their
sum positive, and in equal shares otherwise.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import MatrixRankWarning, spsolve

from .case import Case
from .ybus import build_branch_ybus, build_ybus

__all__ = [
    "PowerFlowError",
    "PowerFlowResult",
    "power_flow_jacobian",
    "power_flow_to_dict",
    "power_mismatch",
    "solve_power_flow",
]


class PowerFlowError(RuntimeError):
    """The Newton–Raphson power flow did not converge.

    Attributes
    ----------
    iterations : int
        Newton iterations performed (Jacobian solves).
    mismatch : float
        Largest absolute power mismatch at the last iterate, pu (``nan`` if it was not finite).
    """

    def __init__(self, message: str, iterations: int, mismatch: float) -> None:
        super().__init__(message)
        self.iterations = iterations
        self.mismatch = mismatch


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class PowerFlowResult:
    """A converged power-flow solution (all quantities pu on ``case.base_mva``).

    Arrays are read-only and follow the case's bus (or branch) storage order.

    Attributes
    ----------
    case : Case
        The solved case.
    bus_numbers : tuple of int
        Bus number of each array entry.
    bus_index : dict
        Map bus number -> array index.
    v : numpy.ndarray of complex
        Bus voltages :math:`|V| e^{j\\theta}`.
    vm, va_deg : numpy.ndarray
        Voltage magnitudes (pu) and angles (degrees).
    vm_by_bus, va_deg_by_bus : dict
        The same keyed by bus number.
    s_bus : numpy.ndarray of complex
        Net injection :math:`S = V (Y_{bus} V)^*` at each bus (generation minus load).
    gen_p, gen_q : dict
        Active and reactive output of each generator, by generator name (units sharing a bus:
        see the module docstring).
    slack_p, slack_q : float
        Total generation at the slack bus (its one generator's output, or the sum of several).
    branch_s_from, branch_s_to : numpy.ndarray of complex
        Power flowing into each branch at its from and to end,
        :math:`S_f = V_f (Y_f V)^*`, :math:`S_t = V_t (Y_t V)^*`; the branch loss is their sum.
    iterations : int
        Newton iterations performed (summed over Q-limit passes).
    mismatch : float
        Largest absolute mismatch at the solution, pu.
    converged : bool
        Always True: a non-converged solve raises :class:`PowerFlowError`.
    pv_to_pq : tuple of int
        Buses switched from PV to PQ by Q-limit enforcement.
    """

    case: Case
    bus_numbers: tuple[int, ...]
    bus_index: dict[int, int]
    v: np.ndarray
    vm: np.ndarray
    va_deg: np.ndarray
    vm_by_bus: dict[int, float]
    va_deg_by_bus: dict[int, float]
    s_bus: np.ndarray
    gen_p: dict[str, float]
    gen_q: dict[str, float]
    slack_p: float
    slack_q: float
    branch_s_from: np.ndarray
    branch_s_to: np.ndarray
    iterations: int
    mismatch: float
    converged: bool
    pv_to_pq: tuple[int, ...] = ()

    def voltage(self, bus: int) -> complex:
        """Complex voltage of bus number ``bus``."""
        return complex(self.v[self.bus_index[bus]])


def power_mismatch(
    ybus: sp.spmatrix, v: np.ndarray, s_spec: np.ndarray, pvpq: np.ndarray, pq: np.ndarray
) -> np.ndarray:
    r"""Mismatch vector :math:`F = [\mathrm{Re}\,\Delta S_{pv,pq};\ \mathrm{Im}\,\Delta S_{pq}]`.

    Parameters
    ----------
    ybus : sparse matrix
        Bus admittance matrix.
    v : numpy.ndarray of complex
        Bus voltages.
    s_spec : numpy.ndarray of complex
        Specified net injections.
    pvpq, pq : numpy.ndarray of int
        Indices of the PV and PQ buses (PV first, as in the Jacobian), and of the PQ buses.

    Returns
    -------
    numpy.ndarray
        :math:`\Delta S = V (Y_{bus} V)^* - S^{sp}` split as above.
    """
    ds = v * np.conj(ybus @ v) - s_spec
    return np.concatenate([ds[pvpq].real, ds[pq].imag])


def power_flow_jacobian(
    ybus: sp.spmatrix, v: np.ndarray, pvpq: np.ndarray, pq: np.ndarray
) -> sp.csr_matrix:
    r"""Analytic Jacobian of :func:`power_mismatch` w.r.t. :math:`[\theta_{pv,pq}; |V|_{pq}]`.

    .. math::

        J = \begin{bmatrix}
            \operatorname{Re}\,\partial S_{pvpq}/\partial\theta_{pvpq} &
            \operatorname{Re}\,\partial S_{pvpq}/\partial|V|_{pq} \\
            \operatorname{Im}\,\partial S_{pq}/\partial\theta_{pvpq} &
            \operatorname{Im}\,\partial S_{pq}/\partial|V|_{pq}
        \end{bmatrix}

    with the derivatives of the module docstring.

    Returns
    -------
    scipy.sparse.csr_matrix
        Square real matrix of size ``len(pvpq) + len(pq)``.
    """
    ybus = sp.csr_matrix(ybus)
    i_bus = ybus @ v
    v_norm = v / np.abs(v)
    d_v = sp.diags(v)
    d_i = sp.diags(i_bus)
    ds_dva = 1j * d_v @ (d_i - ybus @ d_v).conj()
    ds_dvm = d_v @ (ybus @ sp.diags(v_norm)).conj() + d_i.conj() @ sp.diags(v_norm)
    ds_dva = sp.csr_matrix(ds_dva)
    ds_dvm = sp.csr_matrix(ds_dvm)
    j11 = ds_dva[pvpq][:, pvpq].real
    j12 = ds_dvm[pvpq][:, pq].real
    j21 = ds_dva[pq][:, pvpq].imag
    j22 = ds_dvm[pq][:, pq].imag
    return sp.bmat([[j11, j12], [j21, j22]], format="csr")


def _newton(
    ybus: sp.csr_matrix,
    v0: np.ndarray,
    s_spec: np.ndarray,
    pv: np.ndarray,
    pq: np.ndarray,
    tol: float,
    max_iter: int,
    done: int,
) -> tuple[np.ndarray, int, float]:
    """Newton–Raphson iterations from ``v0``; return (v, iterations, max |F|) or raise."""
    pvpq = np.concatenate([pv, pq])
    n_ang = pvpq.size
    va = np.angle(v0)
    vm = np.abs(v0)
    v = v0.astype(complex)
    norm = np.inf
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("error", MatrixRankWarning)
        for it in range(max_iter + 1):
            f = power_mismatch(ybus, v, s_spec, pvpq, pq)
            norm = float(np.max(np.abs(f))) if f.size else 0.0
            if not np.isfinite(norm):
                raise PowerFlowError(
                    f"power flow diverged: non-finite mismatch after {done + it} iterations",
                    done + it, float("nan"))
            if norm < tol:
                return v, it, norm
            if it == max_iter:
                break
            jac = power_flow_jacobian(ybus, v, pvpq, pq)
            try:
                dx = spsolve(jac.tocsc(), -f)
            except MatrixRankWarning:
                raise PowerFlowError(
                    f"power flow failed: singular Jacobian after {done + it} iterations "
                    f"(max mismatch {norm:.3e} pu)", done + it, norm) from None
            dx = np.atleast_1d(dx)
            if not np.all(np.isfinite(dx)):
                raise PowerFlowError(
                    f"power flow failed: non-finite Newton step after {done + it} iterations "
                    f"(max mismatch {norm:.3e} pu)", done + it, norm)
            va[pvpq] += dx[:n_ang]
            vm[pq] += dx[n_ang:]
            v = vm * np.exp(1j * va)
    raise PowerFlowError(
        f"power flow did not converge in {done + max_iter} iterations: max mismatch "
        f"{norm:.3e} pu > tol {tol:.1e} pu", done + max_iter, norm)


def _share_units(case: Case, index: dict[int, int], s_gen: np.ndarray
                 ) -> tuple[dict[str, float], dict[str, float]]:
    """Each generator's (P, Q) from its bus's total generation (module docstring)."""
    at: dict[int, list] = {}
    for g in case.generators:
        at.setdefault(index[g.bus], []).append(g)
    slack_row = index[case.slack_bus.number]
    p_out: dict[str, float] = {}
    q_out: dict[str, float] = {}
    for row, units in at.items():
        s = s_gen[row]
        if len(units) == 1:
            p_out[units[0].name] = float(s.real)
            q_out[units[0].name] = float(s.imag)
            continue
        for g in units:
            p_out[g.name] = float(g.p)
        if row == slack_row:
            p_out[units[0].name] = float(s.real - sum(g.p for g in units[1:]))
        qmin = np.array([g.q_min for g in units])
        rng = np.array([g.q_max - g.q_min for g in units])
        if np.all(np.isfinite(rng)) and rng.sum() > 0:
            q = qmin + (s.imag - qmin.sum()) * rng / rng.sum()
        else:
            q = np.full(len(units), s.imag / len(units))
        for g, qi in zip(units, q, strict=True):
            q_out[g.name] = float(qi)
    return p_out, q_out


def solve_power_flow(
    case: Case,
    tol: float = 1e-10,
    max_iter: int = 30,
    *,
    enforce_q_limits: bool = False,
) -> PowerFlowResult:
    """Solve the power flow of ``case`` by Newton–Raphson (polar, analytic sparse Jacobian).

    The start is each bus's ``v_set`` and ``angle_set_deg`` (flat start for the defaults);
    slack and PV magnitudes are held at their set points.

    Parameters
    ----------
    case : Case
        The network, loads and generators.
    tol : float, default 1e-10
        Convergence tolerance on the largest absolute P/Q mismatch, pu.
    max_iter : int, default 30
        Maximum Newton iterations (per Q-limit pass).
    enforce_q_limits : bool, default False
        Switch PV generators that violate ``q_min``/``q_max`` to PQ at the limit and re-solve.

    Returns
    -------
    PowerFlowResult
        The converged solution.

    Raises
    ------
    PowerFlowError
        If Newton–Raphson does not reach ``tol`` in ``max_iter`` iterations, its step is not
        finite or the Jacobian is singular; the error carries ``iterations`` and ``mismatch``.
    ValueError
        If ``tol`` or ``max_iter`` is not positive.
    """
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"solve_power_flow: field 'tol' = {tol!r}; accepted: a finite tol > 0")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(
            f"solve_power_flow: field 'max_iter' = {max_iter!r}; accepted: an integer >= 1")

    ybus, index = build_ybus(case)
    nb = len(index)
    kind = np.array([b.kind for b in case.buses])
    s_load = np.zeros(nb, dtype=complex)
    for ld in case.loads:
        s_load[index[ld.bus]] += complex(ld.p, ld.q)
    gen_row = {g.name: index[g.bus] for g in case.generators}
    p_gen = np.zeros(nb)
    for g in case.generators:
        p_gen[index[g.bus]] += g.p
    s_spec = p_gen - s_load

    pv = np.flatnonzero(kind == "pv")
    pq = np.flatnonzero(kind == "pq")
    vm0 = np.array([b.v_set for b in case.buses], dtype=float)
    va0 = np.deg2rad([b.angle_set_deg for b in case.buses])
    v = vm0 * np.exp(1j * va0)

    iterations = 0
    switched: list[int] = []
    while True:
        v, it, norm = _newton(ybus, v, s_spec, pv, pq, tol, max_iter, iterations)
        iterations += it
        if not enforce_q_limits:
            break
        q_gen = (v * np.conj(ybus @ v)).imag + s_load.imag
        q_hi: dict[int, float] = {}
        q_lo: dict[int, float] = {}
        for g in case.generators:       # a bus's limits: the sums over its units
            i = gen_row[g.name]
            q_hi[i] = q_hi.get(i, 0.0) + g.q_max
            q_lo[i] = q_lo.get(i, 0.0) + g.q_min
        violated = []
        for i in q_hi:
            if i not in pv:
                continue
            if q_gen[i] > q_hi[i] + tol:
                violated.append((i, q_hi[i]))
            elif q_gen[i] < q_lo[i] - tol:
                violated.append((i, q_lo[i]))
        if not violated:
            break
        for i, q_lim in violated:
            s_spec[i] = complex(s_spec[i].real, q_lim - s_load[i].imag)
            switched.append(case.buses[i].number)
        rows = [i for i, _ in violated]
        pv = np.setdiff1d(pv, rows)
        pq = np.sort(np.concatenate([pq, rows]))

    s_bus = v * np.conj(ybus @ v)
    s_gen = s_bus + s_load
    yf, yt = build_branch_ybus(case, index)
    f = np.array([index[b.from_bus] for b in case.branches], dtype=np.int64)
    t = np.array([index[b.to_bus] for b in case.branches], dtype=np.int64)
    sf = v[f] * np.conj(yf @ v) if f.size else np.zeros(0, dtype=complex)
    st = v[t] * np.conj(yt @ v) if t.size else np.zeros(0, dtype=complex)
    vm = np.abs(v)
    va_deg = np.rad2deg(np.angle(v))
    numbers = case.bus_numbers
    slack_row = index[case.slack_bus.number]
    gen_p, gen_q = _share_units(case, index, s_gen)
    return PowerFlowResult(
        case=case,
        bus_numbers=numbers,
        bus_index=dict(index),
        v=_frozen(v),
        vm=_frozen(vm),
        va_deg=_frozen(va_deg),
        vm_by_bus={n: float(vm[i]) for n, i in index.items()},
        va_deg_by_bus={n: float(va_deg[i]) for n, i in index.items()},
        s_bus=_frozen(s_bus),
        gen_p=gen_p,
        gen_q=gen_q,
        slack_p=float(s_gen[slack_row].real),
        slack_q=float(s_gen[slack_row].imag),
        branch_s_from=_frozen(sf),
        branch_s_to=_frozen(st),
        iterations=iterations,
        mismatch=norm,
        converged=True,
        pv_to_pq=tuple(switched),
    )


def power_flow_to_dict(result: PowerFlowResult) -> dict[str, Any]:
    """JSON-ready summary of a power-flow result (plain Python numbers, pu and degrees).

    Returns
    -------
    dict
        ``{"case", "base_mva", "buses": [{"bus", "vm_pu", "va_deg"}, ...],
        "generators": [{"name", "bus", "p_pu", "q_pu"}, ...],
        "branches": [{"name", "from_bus", "to_bus", "p_from_pu", "q_from_pu", "p_to_pu",
        "q_to_pu"}, ...], "pv_to_pq", "converged", "iterations", "max_mismatch_pu"}``.
    """
    case = result.case
    return {
        "case": case.name,
        "base_mva": float(case.base_mva),
        "buses": [
            {"bus": int(n), "vm_pu": float(result.vm[i]), "va_deg": float(result.va_deg[i])}
            for i, n in enumerate(result.bus_numbers)
        ],
        "generators": [
            {"name": g.name, "bus": int(g.bus), "p_pu": result.gen_p[g.name],
             "q_pu": result.gen_q[g.name]}
            for g in case.generators
        ],
        "branches": [
            {"name": br.name, "from_bus": int(br.from_bus), "to_bus": int(br.to_bus),
             "p_from_pu": float(sf.real), "q_from_pu": float(sf.imag),
             "p_to_pu": float(st.real), "q_to_pu": float(st.imag)}
            for br, sf, st in zip(case.branches, result.branch_s_from, result.branch_s_to,
                                  strict=True)
        ],
        "pv_to_pq": [int(n) for n in result.pv_to_pq],
        "converged": bool(result.converged),
        "iterations": int(result.iterations),
        "max_mismatch_pu": float(result.mismatch),
    }
