r"""Bus admittance matrix and branch admittance blocks.

Each branch is a π model behind an ideal transformer on the from side (MATPOWER's convention).
With series admittance :math:`y_s = 1/(r + jx)`, shunt arm :math:`j b_h` (``b_half``, half the
total charging) at each end and complex ratio :math:`t = \tau e^{j\varphi}` (``tap``,
``phase_deg``), the internal from node has voltage :math:`v_f/t` and the ideal transformer
conserves power, so the current into the branch at each end is

.. math::

    i_f = \frac{1}{t^*}\Big[y_s\big(\tfrac{v_f}{t} - v_t\big) + j b_h \tfrac{v_f}{t}\Big],
    \qquad
    i_t = y_s\big(v_t - \tfrac{v_f}{t}\big) + j b_h v_t,

i.e. :math:`[i_f; i_t] = [[y_{ff}, y_{ft}]; [y_{tf}, y_{tt}]]\,[v_f; v_t]` with

.. math::

    y_{tt} = y_s + j b_h,\quad y_{ff} = \frac{y_{tt}}{\tau^2},\quad
    y_{ft} = -\frac{y_s}{t^*},\quad y_{tf} = -\frac{y_s}{t}.

Stacking the branches, :math:`I_f = Y_f V`, :math:`I_t = Y_t V` and the bus injections are
:math:`I = Y_{bus} V` with :math:`Y_{bus} = C_f^T Y_f + C_t^T Y_t`, where :math:`C_f, C_t` are
the branch-bus incidence matrices of the from and to ends. A fixed bus shunt ``g + j b``
(:class:`~etadesign.network.case.Shunt`) adds to its bus's diagonal entry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .case import Case

__all__ = ["BranchAdmittances", "branch_admittances", "build_branch_ybus", "build_ybus"]


@dataclass(frozen=True)
class BranchAdmittances:
    """Two-port admittances of every branch, in the case's branch order.

    Attributes
    ----------
    f, t : numpy.ndarray of int
        Row indices (into the bus admittance matrix) of each branch's from and to bus.
    ys : numpy.ndarray of complex
        Series admittance :math:`1/(r + jx)`.
    yff, yft, ytf, ytt : numpy.ndarray of complex
        Two-port entries: :math:`i_f = y_{ff} v_f + y_{ft} v_t`, :math:`i_t = y_{tf} v_f +
        y_{tt} v_t` (currents into the branch).
    """

    f: np.ndarray
    t: np.ndarray
    ys: np.ndarray
    yff: np.ndarray
    yft: np.ndarray
    ytf: np.ndarray
    ytt: np.ndarray


def branch_admittances(case: Case, bus_index: dict[int, int] | None = None) -> BranchAdmittances:
    """Compute the two-port admittances of each branch of ``case``.

    Parameters
    ----------
    case : Case
        The network.
    bus_index : dict, optional
        Map bus number -> row; defaults to ``case.bus_index`` (storage order).

    Returns
    -------
    BranchAdmittances
        See the module docstring for the equations.
    """
    index = case.bus_index if bus_index is None else bus_index
    brs = case.branches
    f = np.array([index[b.from_bus] for b in brs], dtype=np.int64)
    t = np.array([index[b.to_bus] for b in brs], dtype=np.int64)
    z = np.array([complex(b.r, b.x) for b in brs], dtype=complex)
    bh = np.array([b.b_half for b in brs], dtype=float)
    tau = np.array([b.tap for b in brs], dtype=float)
    ratio = tau * np.exp(1j * np.deg2rad([b.phase_deg for b in brs]))
    ys = 1.0 / z if z.size else np.zeros(0, dtype=complex)
    ytt = ys + 1j * bh
    yff = ytt / tau**2
    yft = -ys / np.conj(ratio)
    ytf = -ys / ratio
    return BranchAdmittances(f=f, t=t, ys=ys, yff=yff, yft=yft, ytf=ytf, ytt=ytt)


def build_branch_ybus(
    case: Case, bus_index: dict[int, int] | None = None
) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    r"""Branch admittance blocks :math:`Y_f, Y_t` (n_branch × n_bus, complex, CSR).

    :math:`I_f = Y_f V` and :math:`I_t = Y_t V` are the currents flowing into each branch at
    its from and to end; the branch flows are :math:`S_f = V_f I_f^*` and :math:`S_t = V_t I_t^*`.
    """
    index = case.bus_index if bus_index is None else bus_index
    ba = branch_admittances(case, index)
    nl, nb = ba.f.size, len(index)
    rows = np.concatenate([np.arange(nl), np.arange(nl)])
    cols = np.concatenate([ba.f, ba.t])
    yf = sp.csr_matrix((np.concatenate([ba.yff, ba.yft]), (rows, cols)), shape=(nl, nb))
    yt = sp.csr_matrix((np.concatenate([ba.ytf, ba.ytt]), (rows, cols)), shape=(nl, nb))
    return yf, yt


def build_ybus(case: Case) -> tuple[sp.csr_matrix, dict[int, int]]:
    r"""Build the bus admittance matrix of ``case``.

    .. math::

        Y_{bus} = C_f^T Y_f + C_t^T Y_t,\qquad
        Y_{bus}[f,f] \mathrel{+}= y_{ff},\ Y_{bus}[f,t] \mathrel{+}= y_{ft},\
        Y_{bus}[t,f] \mathrel{+}= y_{tf},\ Y_{bus}[t,t] \mathrel{+}= y_{tt},\qquad
        Y_{bus}[k,k] \mathrel{+}= g_s + j b_s

    summed over branches (parallel branches add) and fixed bus shunts ``case.shunts``.
    Off-nominal taps and phase shifts are on the from side; line charging ``b_half`` is placed
    at each end (module docstring).

    Parameters
    ----------
    case : Case
        The network.

    Returns
    -------
    ybus : scipy.sparse.csr_matrix
        Complex n_bus × n_bus matrix, :math:`I = Y_{bus} V` with I injected into the network.
    bus_index : dict
        Map bus number -> row/column of ``ybus`` (the case's bus storage order).
    """
    index = case.bus_index
    ba = branch_admittances(case, index)
    nb = len(index)
    sh = np.array([index[s.bus] for s in case.shunts], dtype=np.int64)
    ysh = np.array([complex(s.g, s.b) for s in case.shunts], dtype=complex)
    rows = np.concatenate([ba.f, ba.f, ba.t, ba.t, sh])
    cols = np.concatenate([ba.f, ba.t, ba.f, ba.t, sh])
    vals = np.concatenate([ba.yff, ba.yft, ba.ytf, ba.ytt, ysh])
    # coo -> csr sums duplicate entries (parallel branches, several branches per bus)
    ybus = sp.coo_matrix((vals, (rows, cols)), shape=(nb, nb), dtype=complex).tocsr()
    ybus.sum_duplicates()
    return ybus, index
