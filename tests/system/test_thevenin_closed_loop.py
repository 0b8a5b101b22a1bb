"""Whole-system evaluations on the reduced Thevenin plant."""

import numpy as np
import pytest

from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.metrics import arc_length_mu, value_at
from etadesign.plants import thevenin_plant
from etadesign.scenario import Scenario, load_step_scenario
from etadesign.simulate import simulate
from etadesign.studies import compare_controls

CONFIGS = [
    ("standard", "voltage", "filter", 0.0),
    ("standard", "fixed", "pll", 0.0),
    ("eta", "voltage", "filter", 0.0),
    ("eta", "fixed", "filter", 0.0),
    ("eta", "voltage", "pll", 0.0),
    ("eta", "voltage", "filter", 0.05),
    ("regfm_a1", "voltage", "filter", 0.0),
]


@pytest.mark.parametrize("control,frame,estimator,delay", CONFIGS)
def test_every_closed_loop_starts_at_an_exact_equilibrium(control, frame, estimator, delay):
    plant = thevenin_plant(frame=frame, source="voltage" if control == "regfm_a1" else "current")
    cl = build_closed_loop(plant, IBRConfig(control=control, estimator=estimator, delay=delay))
    assert np.max(np.abs(cl.rhs(cl.x0))) < 1e-9
    y = cl.outputs(cl.x0)
    op = plant.operating_point
    assert y["P"] == pytest.approx(op.P, abs=1e-9)
    assert y["Q"] == pytest.approx(op.Q, abs=1e-9)
    assert y["v_h_mag"] == pytest.approx(abs(op.v_h), abs=1e-12)


def test_no_event_run_stays_at_equilibrium():
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    r = simulate(cl, Scenario(events=(), t_final=2.0), engine="fast", rtol=1e-9, atol=1e-11)
    drift = np.max(np.abs(r.states - cl.x0[:, None]))
    assert drift < 1e-8
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    assert np.max(y["mu"]) < 1e-7


@pytest.fixture(scope="module")
def comparison():
    return compare_controls(scenario=load_step_scenario(t_final=5.0), t_mu=5.0)


def test_eta_holds_local_cf_far_better_than_standard(comparison):
    """|eta_h - eta_ref| through the load step (exact CF, ideal measurements).

    L1 norm over the run (the index mu_h) and sup norm after the converter's
    fast transient (t > t_step + 0.1 s = 100 T_d); the algebraic jump at the
    step itself is the same for every control (the current is a state).
    """
    responses, _ = comparison
    norms = {}
    for c, r in responses.items():
        y = dict(zip(r.output_labels, r.outputs, strict=True))
        dev = np.hypot(y["rho_h"], y["omega_h"] - r.omega_o)
        late = r.time > 1.1
        norms[c] = (y["mu_h"][-1], float(np.max(dev[late])))
    l1 = norms["eta"][0] / norms["standard"][0]
    sup = norms["eta"][1] / norms["standard"][1]
    print(f"|eta_h - eta_ref|: L1 ratio {l1:.3g}, sup ratio (t > 1.1 s) {sup:.3g}; "
          f"eta {norms['eta']}, standard {norms['standard']}")
    assert l1 < 0.05
    assert sup < 0.05


def test_mu_ordering_on_the_load_step(comparison):
    _, summaries = comparison
    s = {x.control: x for x in summaries}
    for var in ("mu_h", "mu_meas_h", "mu", "mu_meas"):
        print(var, {c: round(s[c].ratios[var], 4) for c in s})
        assert getattr(s["eta"], var) < getattr(s["regfm_a1"], var)
        assert getattr(s["eta"], var) < getattr(s["standard"], var)
    # eta-control also keeps the grid frequency closest to nominal
    assert abs(s["eta"].nadir_hz) < abs(s["regfm_a1"].nadir_hz) < abs(s["standard"].nadir_hz)


def test_exact_mu_equals_arc_length_of_log_voltage(comparison):
    """mu_r = integral |eta_r - j omega_o| dt = arc length of ln v_r (chords at the jump)."""
    responses, _ = comparison
    for r in responses.values():
        y = dict(zip(r.output_labels, r.outputs, strict=True))
        arc = arc_length_mu(y["v_h_d"], y["v_h_q"])
        # both sides converge at O(dt^2) on the output grid (0.1 ms for 20 ms after the
        # step, then 1 ms and 10 ms); measured: 0.2 % apart on it, 0.04 % at 50 us
        assert arc[-1] == pytest.approx(y["mu_h"][-1], rel=5e-3)


def test_droop_raises_the_active_current_after_the_step(comparison):
    """Standard control: the frequency falls, the droop raises i_d (sign of -(f - 1)/R)."""
    responses, _ = comparison
    r = responses["standard"]
    y = dict(zip(r.output_labels, r.outputs, strict=True))
    t = r.time
    assert value_at(t, y["omega_g"], 5.0) < 1.0
    assert value_at(t, y["i_d"], 5.0) > value_at(t, y["i_d"], 0.5)


@pytest.mark.parametrize("control", ["standard", "eta", "regfm_a1"])
def test_fast_engine_equals_python_control(control):
    """Same equations, same segments: the compiled path reproduces the reference path."""
    plant = thevenin_plant(source="voltage" if control == "regfm_a1" else "current")
    cl = build_closed_loop(plant, IBRConfig(control=control))
    sc = load_step_scenario(t_final=2.0)
    kw = {"rtol": 1e-9, "atol": 1e-11}
    ref = simulate(cl, sc, engine="python-control", method="LSODA", **kw)
    fast = simulate(cl, sc, engine="fast", **kw)
    np.testing.assert_array_equal(ref.time, fast.time)
    assert ref.output_labels == fast.output_labels
    pu = [i for i, n in enumerate(ref.output_labels)
          if n.startswith(("v_", "P", "Q", "i_", "omega_g", "mu"))]
    assert np.max(np.abs(ref.outputs[pu] - fast.outputs[pu])) < 1e-6
    assert np.max(np.abs(ref.states - fast.states)) < 1e-6
