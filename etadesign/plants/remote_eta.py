r"""The gain bound of the remote eta-control variant on a current-source IBR.

The remote variant holds the CF of the adjacent bus k at eta_ref and measures eta_h.  With
:math:`\bar\imath_{hk} = Y(\bar v_h - \bar v_k)` its law
:math:`Y(\bar v_h\eta_h - \bar v_k\eta^{ref}) - \jmath\omega_o\bar\imath_{hk}` reduces to
:math:`Y\bar v_h(\eta_h - \jmath\omega_o) = Y\,d\bar v_h/dt` (network frame), so past the
wash-out (:math:`\omega \gg 1/T_{wo}`) the eta current is

.. math::

    \Delta\bar\imath_\eta = +K_\eta\, Y\, \Delta\bar v_h ,

positive feedback through the network's quasi-static driving-point impedance at h,
:math:`\Delta\bar v_h = Z_{hh}\Delta\bar\imath`, :math:`Z_{hh} = Z_t + Z_k` (:math:`Z_t =
1/Y` the transformer, :math:`Z_k` the grid's Thevenin impedance seen from bus k, machines
behind their transient reactances, loads as admittances).  The static loop gain is
:math:`g = K_\eta Y Z_{hh}`; with the current-loop and CF-filter lags
:math:`(1 + sT_d)(1 + sT_m) = g` and, for real g, a root crosses s = 0 at g = 1:

.. math::

    K_\eta < \frac{1}{\Re(Y Z_{hh})} = \frac{X_t}{X_t + X_k}
    \qquad (Y = 1/(\jmath X_t)).

A resistive part of :math:`Z_k` makes g complex (:math:`\Im(Y Z_{hh}) = -R_k/X_t`) and
lowers the limit: the lag pair alone crosses the imaginary axis at
:math:`K\Re c + \tfrac{T_dT_m}{(T_d+T_m)^2}K^2(\Im c)^2 = 1`, :math:`c = Y Z_{hh}`, at
:math:`\omega = K\Im c/(T_d+T_m)`.  The bound is therefore a *necessary* condition.  It is
not sufficient either: the same law injects active current
:math:`\Delta P \approx K_\eta |v_h|^2\theta/X_t` when the grid's angle :math:`\theta`
advances, a negative synchronising coefficient; with a finite-inertia grid and no angle
restoring force the closed loop has an unstable real root for every :math:`K_\eta > 0`, of
the order of :math:`\sqrt{\omega_o K_\eta |v_h|^2/(2 H X_t)}` (Thevenin plant, fixed frame:
1.85, 3.43 and 7.06 1/s at K_eta = 0.05, 0.1 and 0.2, against 2.44, 3.45 and 4.88 from the
formula); it leaves the right half-plane for a stiff grid (H -> inf).  Measured here (exact
eigenvalues of the closed loop built by :func:`etadesign.ibr.build_closed_loop`): with the
voltage PI off, a fixed frame, a stiff and purely reactive Thevenin grid the eigenvalues
change sign at 0.275795 against the bound 0.275789; with the default Thevenin data and a
stiff grid the full closed loop (voltage PI, aligned frame) loses stability at K_eta = 0.292
(bound 0.335; the lag-pair formula 0.323).  On the 9-bus network the bound is 0.2545.

A property of the plant (its driving-point impedance), so it lives with the plants: the
closed-loop assembly (:mod:`etadesign.ibr`) warns with it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["RemoteEtaGainWarning", "driving_point_impedance", "remote_eta_gain_bound"]


class RemoteEtaGainWarning(UserWarning):
    """The remote eta-control's K_eta is at or above the plant's bound 1/Re(Y Z_hh)."""


def driving_point_impedance(plant: Any) -> complex:
    r"""Quasi-static driving-point impedance :math:`Z_{hh}` of a plant at the IBR bus.

    Network frame, for a current injected at h: the Thevenin plant's
    :math:`Z = 1/(Y_L + Y_s) + 1/Y_t` (source EMF behind :math:`Z_{th}`, load admittance at
    bus k); a network plant's :math:`[(Y_{bus} + Y_{sh} + Y_m)^{-1}]_{hh}` with the loads and
    faults :math:`Y_{sh}` (``shunt_admittance``) and each machine behind its rotor-invariant
    transient admittance :math:`Y_m = 1/(R_s + \jmath x'')`, :math:`2/x'' = 1/x'_d + 1/x'_q`
    (two-axis) or :math:`x'' = x'_d` (classical).

    Raises
    ------
    TypeError
        For a plant of neither kind.
    """
    v = getattr(plant, "values", {})
    if hasattr(plant, "ybus") and hasattr(plant, "shunt_admittance"):
        buses = list(plant.bus_numbers)
        Y = np.asarray(plant.ybus.todense(), dtype=complex)
        for b, y in plant.shunt_admittance().items():
            Y[buses.index(b), buses.index(b)] += y
        for nm in plant.machines:
            mv = plant.devices[nm].values
            xd = float(mv["x_d_prime"])
            xq = float(mv.get("x_q_prime", xd))
            x2 = 2.0 / (1.0 / xd + 1.0 / xq)
            row = buses.index(plant.case.generator(nm).bus)
            Y[row, row] += 1.0 / complex(float(mv.get("R_s", 0.0)), x2)
        e = np.zeros(len(buses), dtype=complex)
        h = buses.index(plant.h)
        e[h] = 1.0
        return complex(np.linalg.solve(Y, e)[h])
    if all(k in v for k in ("R_th", "X_th", "G_L", "B_L", "R_t", "X_t")):
        y_s = 1.0 / complex(v["R_th"], v["X_th"])
        return 1.0 / (complex(v["G_L"], v["B_L"]) + y_s) + complex(v["R_t"], v["X_t"])
    raise TypeError(f"driving_point_impedance: plant of type {type(plant).__name__} is neither "
                    "the Thevenin plant nor a network plant")


def remote_eta_gain_bound(plant: Any, Y: complex | None = None) -> float:
    r"""Largest K_eta of the remote eta-control variant: :math:`1/\Re(Y Z_{hh})`.

    Parameters
    ----------
    plant : Block or NetworkPlant
        The Thevenin plant or a network plant (:func:`driving_point_impedance`).
    Y : complex, optional
        The law's known admittance (default: the plant's transformer,
        :math:`1/(R_t + \jmath X_t)`).

    Returns
    -------
    float
        :math:`1/\Re(YZ_{hh})`, :math:`X_t/(X_t + X_k)` for a reactive transformer;
        ``inf`` if :math:`\Re(YZ_{hh}) \le 0` (no static loss of stability).  A necessary
        condition only (see the module docstring).
    """
    v = plant.values
    y = 1.0 / complex(v["R_t"], v["X_t"]) if Y is None else complex(Y)
    c = (y * driving_point_impedance(plant)).real
    return 1.0 / c if c > 0 and math.isfinite(c) else math.inf
