"""df/dp of the 9-bus loops (DAEs: the network's port voltages are algebraic).

The total derivative at the network solution, F_p - F_z H_z^-1 H_p, against central
differences of the compiled right-hand side at shifted run-time parameters (each
evaluation solves the network again, to 1e-12 pu).  In the eta loop the controllers reach
the network only through states (H_p = 0); REGFM_A1's voltage source E at angle delta
feeds it directly, so there the term through dz/dp acts.
"""

from __future__ import annotations

import numpy as np
import pytest

from .test_network_fused import _loop as network_loop
from .test_network_fused import _points as network_points


def _column(fs, reg: str):
    """(parameter name, the step of register ``reg`` as a value of that parameter)."""
    if reg in fs.param_values:
        return reg, 1.0
    name, part = reg.rsplit("_", 1)                  # a complex parameter's _re / _im
    return name, (1j if part == "im" else 1.0)


#: Registers checked by the fast test (the eta law, the voltage PI, the droop, the meters).
FEW = ("eta.K_eta", "eta.T_wo", "vpi.v_ref", "vpi.K_p", "droop.R", "meters.T_m")


def test_parameter_sensitivity_of_the_eta_network_loop_against_central_differences():
    _check("eta", FEW)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["eta", "regfm_a1"])
def test_every_parameter_sensitivity_of_a_network_loop_against_central_differences(name):
    acting, through_network = _check(name)
    assert acting >= 5                                # the parameters act on dx/dt
    assert (through_network > 0) == (name == "regfm_a1")


def _check(name: str, registers: tuple[str, ...] | None = None) -> tuple[int, int]:
    cl, shared = network_loop(name)
    fs = shared.with_params({})         # its own network solve: the shared model untouched
    x, u = network_points(cl, 1, seed=9)[0]
    J = fs.jac_p(x, u)
    assert J.shape == (fs.nx, len(fs.param_names))
    assert not np.any(J[~(fs.jac_pattern_p.toarray() != 0)])   # nothing off the pattern
    acting = through_network = checked = 0
    j_v = [fs.output_labels.index(f"v_{b}_d") for b in cl.buses]
    for col, reg in enumerate(fs.param_names):
        if registers is not None and reg not in registers:
            continue
        pname, unit = _column(fs, reg)
        checked += 1
        v = fs.param_values[pname]
        h = 1e-6 * max(1.0, abs(v))
        up = fs.with_params({pname: v + h * unit})
        try:
            down = fs.with_params({pname: v - h * unit})
            fd = (up.rhs(x, u) - down.rhs(x, u)) / (2 * h)
        except ValueError:                           # at its lower bound: one-sided, O(h^2)
            down, up2 = fs, fs.with_params({pname: v + 2 * h * unit})
            fd = (4 * up.rhs(x, u) - 3 * fs.rhs(x, u) - up2.rhs(x, u)) / (2 * h)
            h = h / 2                                # dv below: (up - down) / h
        scale = max(float(np.max(np.abs(fd))), 1.0)
        assert np.max(np.abs(J[:, col] - fd)) <= 1e-6 * scale, reg
        acting += bool(np.any(fd))
        dv = (up.out(x, u)[j_v] - down.out(x, u)[j_v]) / (2 * h)
        through_network += bool(np.max(np.abs(dv)) > 1e-6)
    assert checked == (len(fs.param_names) if registers is None else len(registers))
    return acting, through_network
