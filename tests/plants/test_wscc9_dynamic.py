"""WSCC 9-bus dynamic cases: equilibria, drift-free runs, a load step against the analytical
initial rotor acceleration, and the electromechanical modes.

References: the classical-model rotor acceleration and synchronising-torque matrix computed
here from the branch data with the machines' internal voltages (independent of the plant's
network solution), and the known 9-bus modes (classical: 8.69 and 13.36 rad/s, Anderson &
Fouad; two-axis with exciters near 1.3 and 2.0 Hz).
"""

from __future__ import annotations

import math
import time

import control as ct
import numpy as np
import pytest

from etadesign.cases import WSCC9_MACHINES, wscc9
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.network import solve_power_flow
from etadesign.plants.wscc9 import wscc9_plant

EQ_TOL = 1e-8        # max |dx/dt| at t = 0
DRIFT_TOL = 1e-8     # max |x(t) - x0| over a 10 s run without event
SOLVER = dict(solve_ivp_method="LSODA", solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-11})
#: The drift run's own solver: at rtol 1e-9 LSODA's global error on the voltage-source loop
#: reaches the bound itself (1.5e-8 to 1.7e-8 for some 1e-15 relative perturbations of x0,
#: measured on the nodal and on the former port form of the network alike)
DRIFT_SOLVER = dict(solve_ivp_method="LSODA", solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
W_S = 2 * math.pi * 60

CONFIGS = {
    "paper/two-axis/current-aligned": dict(),
    "paper/two-axis/current-fixed": dict(frame="fixed"),
    "paper/two-axis/voltage-source": dict(control_source="voltage"),
    "paper/two-axis/no-governors": dict(governors=False),
    "paper/two-axis/governors-no-agc": dict(agc=False),
    "paper/two-axis/no-exciters": dict(exciters=False),
    "paper/two-axis/power-loads": dict(load_model="power"),
    "paper/two-axis/zip-loads": dict(load_model="zip"),
    "paper/classical/current-aligned": dict(machine="classical"),
    "paper/classical/voltage-source": dict(machine="classical", control_source="voltage"),
    "paper/classical/no-governors": dict(machine="classical", governors=False),
    "original/two-axis": dict(original=True),
    "original/two-axis/no-governors": dict(original=True, governors=False),
    "original/classical": dict(original=True, machine="classical"),
    "original/classical/no-governors": dict(original=True, machine="classical",
                                            governors=False),
    "original/two-axis/power-loads": dict(original=True, load_model="power"),
}


@pytest.fixture(scope="module")
def configs():
    return {k: wscc9_plant(**kw) for k, kw in CONFIGS.items()}


@pytest.mark.parametrize("key", list(CONFIGS))
def test_equilibrium_at_t0(configs, key):
    plant = configs[key]
    dx = plant.evaluate(plant.x0, plant.u0)[0]
    assert np.max(np.abs(dx)) < EQ_TOL
    assert plant.residual < EQ_TOL
    # the machines' electrical torques equal their power-flow generation (lossless stators)
    out = plant.outputs_dict()
    for name in plant.machines:
        assert out[f"P_{name}"] == pytest.approx(
            plant.operating_point.power_flow.gen_p[name], abs=1e-10)
    assert out["omega_coi"] == 1.0


@pytest.mark.parametrize("key", list(CONFIGS))
def test_no_drift_over_10s_with_constant_inputs(configs, key):
    plant = configs[key]
    T = np.linspace(0.0, 10.0, 21)
    U = np.tile(plant.u0[:, None], (1, T.size))
    res = ct.input_output_response(plant, T, U, plant.x0, **DRIFT_SOLVER)
    assert res.success
    assert np.max(np.abs(res.states - plant.x0[:, None])) < DRIFT_TOL


@pytest.mark.parametrize("machine", ["two-axis", "classical"])
@pytest.mark.parametrize("control", ["standard", "eta", "regfm_a1"])
def test_closed_loop_equilibrium_for_every_control(control, machine):
    src = "voltage" if control == "regfm_a1" else "current"
    plant = wscc9_plant(control_source=src, machine=machine)
    cl = build_closed_loop(plant, IBRConfig(control=control))
    assert cl.residual < EQ_TOL
    assert np.max(np.abs(cl.rhs(cl.x0))) < EQ_TOL
    out = cl.outputs(cl.x0)
    assert out["P"] == pytest.approx(1.63, abs=1e-9)
    assert out["v_h_mag"] == pytest.approx(1.025, abs=1e-9)


def _closed_loop_run(control):
    src = "voltage" if control == "regfm_a1" else "current"
    cl = build_closed_loop(wscc9_plant(control_source=src), IBRConfig(control=control))
    T = np.linspace(0.0, 10.0, 11)
    t0 = time.perf_counter()
    res = ct.input_output_response(cl.sys, T, np.zeros((cl.sys.ninputs, T.size)), cl.x0,
                                   **SOLVER)
    return cl, res, time.perf_counter() - t0


def test_closed_loop_regfm_no_drift_10s():
    cl, res, _ = _closed_loop_run("regfm_a1")
    assert np.max(np.abs(res.states - cl.x0[:, None])) < DRIFT_TOL


@pytest.mark.slow
@pytest.mark.parametrize("control", ["standard", "eta"])
def test_closed_loop_no_drift_10s_slow(control):
    """The current-source loops: tens of seconds (standard) to minutes (eta) in LSODA."""
    cl, res, _ = _closed_loop_run(control)
    assert np.max(np.abs(res.states - cl.x0[:, None])) < DRIFT_TOL


# --------------------------------------------------------------------------- load step
def _ybus_dense(case):
    idx = case.bus_index
    Y = np.zeros((len(idx), len(idx)), dtype=complex)
    for br in case.branches:
        f, t = idx[br.from_bus], idx[br.to_bus]
        ys = 1 / complex(br.r, br.x)
        Y[f, f] += ys + 1j * br.b_half
        Y[t, t] += ys + 1j * br.b_half
        Y[f, t] -= ys
        Y[t, f] -= ys
    return Y


def _classical_powers(case, pf, emf, extra_load=None):
    """Electrical powers of classical machines with frozen internal EMFs ``emf`` (by name)."""
    idx = case.bus_index
    Y = _ybus_dense(case)
    for ld in case.loads:
        r = idx[ld.bus]
        Y[r, r] += complex(ld.p, -ld.q) / pf.vm[r] ** 2
    if extra_load is not None:
        bus, dp, dq = extra_load
        r = idx[bus]
        Y[r, r] += complex(dp, -dq) / pf.vm[r] ** 2          # at the pre-event voltage
    rhs = np.zeros(len(idx), dtype=complex)
    for name, e in emf.items():
        m = WSCC9_MACHINES[name]
        r = idx[m.bus]
        Y[r, r] += 1 / (1j * m.x_d_prime)
        rhs[r] += e / (1j * m.x_d_prime)
    v = np.linalg.solve(Y, rhs)
    out = {}
    for name, e in emf.items():
        m = WSCC9_MACHINES[name]
        i = (e - v[idx[m.bus]]) / (1j * m.x_d_prime)
        out[name] = (e * i.conjugate()).real
    return out


def _emf(pf, names):
    out = {}
    for name in names:
        m = WSCC9_MACHINES[name]
        v = pf.voltage(m.bus)
        i = (complex(pf.gen_p[name], pf.gen_q[name]) / v).conjugate()
        out[name] = v + 1j * m.x_d_prime * i
    return out


@pytest.mark.parametrize("dp,dq", [(0.504, 0.0), (0.504, 0.2)])
def test_load_step_initial_rotor_acceleration_classical(dp, dq):
    """d omega_i/dt right after a load step = -Delta P_e,i / (2 H_i), EMFs frozen."""
    case = wscc9(original=True)
    pf = solve_power_flow(case, tol=1e-12)
    names = ("G1", "G2", "G3")
    emf = _emf(pf, names)
    p0 = _classical_powers(case, pf, emf)
    p1 = _classical_powers(case, pf, emf, extra_load=(5, dp, dq))
    plant = wscc9_plant(original=True, machine="classical", governors=False)
    plant.apply_load_change(5, dp=dp, dq=dq, x=plant.x0)
    dx = plant.evaluate(plant.x0)[0]
    total = 0.0
    for name in names:
        h = WSCC9_MACHINES[name].h
        expected = -(p1[name] - p0[name]) / (2 * h)              # pu speed per second
        got = dx[plant.state_labels.index(f"{name}_omega")]
        assert got == pytest.approx(expected, abs=1e-11)
        assert got * W_S == pytest.approx(-(p1[name] - p0[name]) * W_S / (2 * h), abs=1e-8)
        assert got < 0                                          # every machine decelerates
        assert dx[plant.state_labels.index(f"{name}_delta")] == 0.0
        total += p1[name] - p0[name]
    if dq == 0:
        # the machines together pick up about the added load (the network losses and the
        # other loads' voltage dependence take the rest)
        assert total == pytest.approx(dp, rel=0.15)


# --------------------------------------------------------------------------- modes
def _electromechanical_modes(plant):
    A = plant.state_jacobian()
    lam, vr = np.linalg.eig(A)
    vl = np.linalg.inv(vr)
    mech = [j for j, s in enumerate(plant.state_labels)
            if s.endswith("_delta") or s.endswith("_omega")]
    modes = []
    for i, z in enumerate(lam):
        if z.imag <= 2 * math.pi * 0.5:                       # oscillatory, above 0.5 Hz
            continue
        part = np.abs(vr[:, i] * vl[i, :])
        part /= part.sum()
        if part[mech].sum() > 0.5:
            modes.append((z.imag / (2 * math.pi), -z.real / abs(z)))
    return sorted(modes)


def test_electromechanical_modes_two_axis_with_exciters():
    plant = wscc9_plant(original=True, governors=False)
    modes = _electromechanical_modes(plant)
    assert len(modes) == 2
    (f1, z1), (f2, z2) = modes
    assert 1.2 < f1 < 1.5
    assert 1.9 < f2 < 2.3
    # no stabilisers, D = 0: positively but lightly damped
    assert 0 < z1 < 0.1 and 0 < z2 < 0.15


def test_classical_modes_match_synchronising_torque_matrix():
    """Plant Jacobian vs. M^-1 K built here from the internal-node network."""
    case = wscc9(original=True)
    pf = solve_power_flow(case, tol=1e-12)
    names = ("G1", "G2", "G3")
    emf = _emf(pf, names)
    K = np.zeros((3, 3))
    h = 1e-6
    for j, nj in enumerate(names):
        plus = dict(emf)
        minus = dict(emf)
        plus[nj] = emf[nj] * np.exp(1j * h)
        minus[nj] = emf[nj] * np.exp(-1j * h)
        pp, pm = _classical_powers(case, pf, plus), _classical_powers(case, pf, minus)
        for i, ni in enumerate(names):
            K[i, j] = (pp[ni] - pm[ni]) / (2 * h)
    M = np.diag([2 * WSCC9_MACHINES[n].h / W_S for n in names])
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(M, K)).real)
    w_ref = np.sqrt(w2[w2 > 1e-6])                            # 8.69 and 13.36 rad/s
    plant = wscc9_plant(original=True, machine="classical", governors=False)
    lam = np.linalg.eigvals(plant.state_jacobian())
    w_plant = np.sort(lam.imag[lam.imag > 1.0])
    np.testing.assert_allclose(w_plant, w_ref, rtol=1e-6)
    np.testing.assert_allclose(w_ref, [8.69, 13.36], atol=0.01)
    # D = 0: the oscillatory modes are undamped (the remaining pair is the defective double
    # zero of the common rotor angle and speed, split to +-sqrt(eps) by the differences)
    assert np.max(np.abs(lam.real[np.abs(lam.imag) > 1.0])) < 1e-6
    assert np.max(np.abs(lam[np.abs(lam.imag) <= 1.0])) < 1e-4


# --------------------------------------------------------------------------- governors, AGC
def test_governors_and_agc_restore_frequency_after_load_step():
    """Primary response arrests the fall, the AGC brings omega_coi back to 1.

    A 10 s integral time (instead of the default 30 s) keeps the run short; the structure
    is the same.
    """
    plant = wscc9_plant(original=True, machine="classical", agc_data={"T_I": 10.0})
    plant.apply_load_change(5, dp=0.504, x=plant.x0)
    T = np.linspace(0.0, 60.0, 121)
    U = np.tile(plant.u0[:, None], (1, T.size))
    res = ct.input_output_response(plant, T, U, plant.x0, solve_ivp_method="BDF",
                                   solve_ivp_kwargs={"rtol": 1e-7, "atol": 1e-9})
    w = res.outputs[plant.output_labels.index("omega_coi")]
    z = res.states[plant.state_labels.index("agc_z")]
    p_e = res.outputs[plant.output_labels.index("p_e_g")]
    nadir = w.min()
    assert 1 - nadir > 1e-4                                   # the frequency did fall
    assert abs(w[-1] - 1) < 0.05 * (1 - nadir)                # and is restored
    # the AGC set-point shift carries the whole change of the machines' output (their
    # governors are back at zero speed deviation)
    p_pre = sum(plant.operating_point.power_flow.gen_p.values())
    assert z[-1] == pytest.approx(p_e[-1] - p_pre, rel=0.02)
    assert z[-1] > 0.8 * 0.504
