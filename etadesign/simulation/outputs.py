"""Outputs derived from a run: the output rates, the exact CF and mu of every bus.

:func:`output_rate` is the directional derivative of the output map along the vector field;
:func:`derived_outputs` turns it into ``rho_<bus>``, ``omega_<bus>``, ``mu_<bus>``, ``mu``
and the measured ``mu_meas_<bus>``, ``mu_meas`` (:mod:`etadesign.metrics`).
"""

from __future__ import annotations

import numpy as np

from etadesign.ibr import ClosedLoop
from etadesign.metrics import complex_frequency, cumulative_mu, log_voltage

__all__ = ["output_rate", "derived_outputs"]


def output_rate(cl: ClosedLoop, xs: np.ndarray, us: np.ndarray, fused=None) -> np.ndarray:
    """dy/dt along a segment: the directional derivative of the output map along f.

    Central differences, :math:`(y(x + h f) - y(x - h f)) / 2h` with
    :math:`h = 10^{-6} / \\max(1, |f|_\\infty)` per sample.  Evaluated with the network
    of the segment (before the next event changes it); on the compiled model in one
    compiled loop per evaluation (``rhs_many``, ``out_many``), on python-control by its
    public ``dynamics`` and ``output``.
    """
    sys = cl.sys
    n = xs.shape[1]
    if n == 0:
        return np.zeros((sys.noutputs, 0))
    if fused is not None:
        F = fused.rhs_many(xs, us)
        h = 1e-6 / np.maximum(1.0, np.max(np.abs(F), axis=0, initial=0.0))
        return (fused.out_many(xs + h * F, us) - fused.out_many(xs - h * F, us)) / (2 * h)
    cols = []
    for i in range(n):
        f = np.asarray(sys.dynamics(0.0, xs[:, i], us[:, i]), dtype=float)
        h = 1e-6 / max(1.0, float(np.max(np.abs(f), initial=0.0)))
        cols.append((np.asarray(sys.output(0.0, xs[:, i] + h * f, us[:, i]))
                     - np.asarray(sys.output(0.0, xs[:, i] - h * f, us[:, i]))) / (2 * h))
    return np.column_stack(cols)


def derived_outputs(cl: ClosedLoop, t: np.ndarray, ys: np.ndarray, dy: np.ndarray,
                    labels: list[str]) -> tuple[np.ndarray, list[str]]:
    """Exact CF and mu of every bus, and the measured mu.

    ``ys`` are the outputs at the times ``t`` (one column each), ``dy`` their rates
    (:func:`output_rate`), ``labels`` the output names. Returns the derived rows
    (``rho_<bus>``, ``omega_<bus>``, ``mu_<bus>``, ... and the totals) and their names.
    """
    omega_o = float(cl.plant.values["omega_o"])
    n = t.size
    out, names = [], []
    mu_tot = np.zeros(n)
    mu_meas_tot = np.zeros(n)
    have_meters = all(f"rho_meas_{b}" in labels for b in cl.buses)
    for bus in cl.buses:
        jd, jq = labels.index(f"v_{bus}_d"), labels.index(f"v_{bus}_q")
        vd, vq = ys[jd], ys[jq]
        rho, omega = complex_frequency(vd, vq, dy[jd], dy[jq], omega_o)
        chords = np.abs(np.diff(log_voltage(vd, vq)))
        mu = cumulative_mu(t, rho, omega - omega_o, jumps=chords)
        out += [rho, omega, mu]
        names += [f"rho_{bus}", f"omega_{bus}", f"mu_{bus}"]
        mu_tot += mu
        if have_meters:
            mm = cumulative_mu(t, ys[labels.index(f"rho_meas_{bus}")],
                               ys[labels.index(f"omega_meas_{bus}")] - omega_o)
            out.append(mm)
            names.append(f"mu_meas_{bus}")
            mu_meas_tot += mm
    out.append(mu_tot)
    names.append("mu")
    if have_meters:
        out.append(mu_meas_tot)
        names.append("mu_meas")
    return np.vstack(out), names
