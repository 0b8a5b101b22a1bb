"""The one network residual (:mod:`etadesign.plants.network_trace`) against physics.

The plant's numeric evaluation is generated from the DAE form the compiled engine compiles,
so the checks here are not a second copy of the law: a two-bus case against its closed-form
Thevenin solution (the voltage-aligned current source and the REGFM_A1 limit), and the
conservation of complex power over the whole network at the solution (Tellegen: what the
devices inject is what the branches, loads and faults absorb).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest

from etadesign.network import Branch, Bus, Case, Generator, Load
from etadesign.plants import network_plant, wscc9_plant

X_D1 = 0.12                      # the classical machine's transient reactance (pu)
LINE = (0.02, 0.25)              # line 1-2 (pu)
LOAD = complex(0.4, 0.15)        # load at bus 1 (pu)


def _two_bus(source: str = "current", I_max: float = 2.4):
    case = Case(name="two-bus",
                buses=(Bus(1, "slack", v_set=1.02), Bus(2, "pv", v_set=1.0)),
                branches=(Branch(1, 2, *LINE),),
                loads=(Load(1, LOAD.real, LOAD.imag),),
                generators=(Generator(1, "G1", 0.0, 1.02), Generator(2, "IBR", 0.5, 1.0)))
    machine = {"G1": {"H": 5.0, "x_d_prime": X_D1, "D": 0.0}}
    return network_plant(case, machine, machine="classical", governors=False, source=source,
                         ibr_bus=2, ibr_adjacent_bus=1, I_max=I_max, name="two_bus")


def _thevenin(plant, x):
    """(A, Z) of bus 2: v_2 = A + Z i for the current i injected there (closed form)."""
    delta = x[plant.state_labels.index("G1_delta")]
    e = plant.devices["G1"].values["E"] * cmath.exp(1j * delta)
    v1 = abs(plant.operating_point.voltage(1))
    y_l = LOAD.conjugate() / v1 ** 2                  # constant impedance at the pf voltage
    y_s = 1 / (1j * X_D1)
    y_line = 1 / complex(*LINE)
    return y_s * e / (y_s + y_l), 1 / (y_s + y_l) + 1 / y_line


@pytest.fixture(scope="module")
def two_bus():
    return _two_bus()


def test_two_bus_aligned_current_source_is_the_closed_form(two_bus):
    """v_h = r e^{j theta}, |r - Z i_c| = |A|: r = Re(Z i_c) + sqrt(|A|^2 - Im(Z i_c)^2)."""
    plant = two_bus
    rng = np.random.default_rng(4)
    for _ in range(4):
        x = plant.x0.copy()
        x[plant.state_labels.index("G1_delta")] += rng.uniform(-0.3, 0.3)
        u = plant.u0 + np.r_[rng.uniform(-0.3, 0.3, 2), 0.0, 0.0]
        A, Z = _thevenin(plant, x)
        ic = complex(u[0], u[1])
        r = (Z * ic).real + math.sqrt(abs(A) ** 2 - (Z * ic).imag ** 2)
        v_h = r * A / (r - Z * ic)
        sol = plant.network_solution(x, u)
        assert sol.converged
        assert abs(sol.v[1] - v_h) < 1e-11
        assert abs(sol.ibr_current - ic * v_h / abs(v_h)) < 1e-11
        y = plant.outputs_dict(x, u)
        assert y["cos"] + 1j * y["sin"] == pytest.approx(v_h / abs(v_h), abs=1e-11)


@pytest.mark.parametrize("I_max", [2.4, 0.7])
def test_two_bus_voltage_source_and_its_limit_are_the_closed_form(I_max):
    """i_u = (e - A)/(j X_L + Z); above I_max, i = I_max i_u/|i_u| and v_h = A + Z i."""
    plant = _two_bus("voltage", I_max)
    x = plant.x0.copy()
    x[plant.state_labels.index("G1_delta")] -= 0.2
    u = plant.u0 * np.r_[1.15, 1.0, 0.0, 0.0] + np.r_[0.0, 0.1, 0.0, 0.0]
    A, Z = _thevenin(plant, x)
    i_u = (complex(u[0], u[1]) - A) / (1j * plant.values["X_L"] + Z)
    i = i_u if abs(i_u) <= I_max else I_max * i_u / abs(i_u)
    sol = plant.network_solution(x, u)
    assert (abs(i_u) > I_max) == (I_max < 1)          # both branches of the rule are met
    assert abs(sol.ibr_current - i) < 1e-11
    assert abs(sol.v[1] - (A + Z * i)) < 1e-11


def _power_balance(plant, x, u) -> tuple[complex, float]:
    """Sum of device injections minus what branches, loads and faults absorb; the scale."""
    sol = plant.network_solution(x, u)
    assert sol.converged, plant.events
    v = sol.v
    idx = plant.case.bus_index
    s_dev = sum(v[idx[plant.case.generator(n).bus]] * np.conj(i)
                for n, i in sol.machine_currents.items())
    s_dev += v[idx[plant.h]] * np.conj(sol.ibr_current)
    # absorbed: branches in service (Y_bus) and the folded shunts (loads, faults), the
    # dG_load + j dB_load input at its bus
    s_abs = complex(v @ np.conj(plant.ybus @ v))
    for bus, y in plant.shunt_admittance().items():
        s_abs += abs(v[idx[bus]]) ** 2 * np.conj(y)
    y_in = complex(u[-2], u[-1])
    s_abs += abs(v[idx[plant.load_input_bus]]) ** 2 * np.conj(y_in)
    return s_dev - s_abs, max(abs(s_dev), 1.0)


@pytest.mark.parametrize("kind", ["eta", "regfm"])
def test_complex_power_is_conserved_at_the_solution(kind):
    """Tellegen's theorem at random states and inputs, before and after a fault, with a
    branch out and a machine tripped: injected = absorbed to 1e-10 (relative)."""
    plant = wscc9_plant(control_source="voltage" if kind == "regfm" else "current")
    rng = np.random.default_rng(7)
    events = [None, ("apply_fault", (7, 0.03, 0.3)), ("trip_branch", (5, 7)),
              ("trip_generator", ("G3",))]
    try:
        for ev in events:
            plant.reset()
            if ev is not None:
                getattr(plant, ev[0])(*ev[1])
            for _ in range(2):
                x = plant.x0 + 0.01 * np.maximum(np.abs(plant.x0), 1) \
                    * rng.standard_normal(plant.nstates)
                u = plant.u0 + np.r_[rng.uniform(-0.05, 0.05, 2), rng.uniform(0, 0.2, 2)]
                ds, scale = _power_balance(plant, x, u)
                assert abs(ds) < 1e-10 * scale, (ev, ds)
    finally:
        plant.reset()
