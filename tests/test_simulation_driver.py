"""The one simulation driver with a pluggable segment integrator, against closed forms.

A first-order loop x' = -a x + b u, y = x, integrated by an exact segment integrator (the
closed form between events): the driver's segmentation, its events as data, its output grid
and its divergence bound are checked against the analytical response; every run of the
package returns a SimulationResult with the same declared fields.
"""

import dataclasses
import math
import warnings
from types import SimpleNamespace

import control as ct
import numpy as np
import pytest

from blocks.core import BlockSpec, Param
from etadesign.fast.integrate import IntegrationStats, NoiseSpec
from etadesign.ibr import ClosedLoop, IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.scenario import Scenario, load_step_scenario
from etadesign.simulate import (
    DivergenceWarning,
    SimulationResult,
    SimulationWarning,
    simulate,
)
from etadesign.simulation.driver import run_segments
from etadesign.simulation.result import OutputGrid, RunBounds
from etadesign.simulation.segments import EulerMaruyamaSegments, Segment
from etadesign.studies.delayed import simulate_delayed


def _lag(a: float, b: float) -> ClosedLoop:
    plant = BlockSpec(name="plant", states=("x",), inputs=("u",), outputs=("y",),
                      params=(Param("a", a, "1/s", "rate"), Param("b", b, "1/s", "gain")),
                      dynamics=lambda x, u, p, m: {"x": -p.a * x.x + p.b * u.u},
                      output=lambda x, u, p, m: {"y": x.x}).build(name="plant")
    sys = ct.interconnect([plant], inplist=["plant.u"], inputs=["u"],
                          outlist=["plant.y"], outputs=["y"], name="lag", check_unused=False)
    return ClosedLoop(sys=sys, x0=np.zeros(1), u0=np.zeros(1),
                      config=IBRConfig(control="none"), plant=plant, buses=(),
                      systems=[plant], connections=[], ext_inputs=[("plant.u", "u")],
                      ext_outputs=[("plant.y", "y")])


@dataclasses.dataclass(frozen=True)
class _Step:
    t: float
    du: float

    def apply(self, cl, u, x):
        return u + self.du

    def describe(self):
        return f"input step {self.du:g} at {self.t:g} s"


class _Exact:
    """The closed form of x' = -a x + b u between events: a segment integrator."""

    engine, method, checks_steps = "exact", "closed form", False
    nu_loop = ny_loop = 1
    output_labels, extra_outputs, state_labels = ["y"], [], ["plant_x"]

    def __init__(self, a, b):
        self.a, self.b, self.calls = a, b, []

    def prepare(self, x, u, p):
        return x, u

    def rhs(self, x, u):
        return -self.a * x + self.b * u

    def jac_x(self, x, u):
        return np.array([[-self.a]])

    def set_parameters(self, p, reseed=False):
        pass

    def start(self, monitor, event_times, t_final):
        return []

    def begin(self, t0, x, u):
        return u

    def out(self, x, u):
        return np.asarray(x, float)

    def segment(self, t0, t1, x, u, t_out):
        self.calls.append((t0, t1, float(u[0])))
        xe = self.b * u[0] / self.a
        xs = (xe + (x[0] - xe) * np.exp(-self.a * (t_out - t0)))[None, :]
        return Segment(t_out, xs, np.tile(u[:, None], (1, t_out.size)), xs.copy(),
                       IntegrationStats(method="closed form", n_steps=t_out.size), True, "",
                       t1)

    def output_rate(self, x, u):
        return self.rhs(x, u)

    def finish(self):
        pass


def test_driver_segments_events_and_grid_against_the_closed_form():
    """Two input steps: one segment per event, the input of each segment the events' sum,
    both ends of each segment sampled (left and right values), the response exact."""
    a, b = 2.0, 3.0
    cl = _lag(a, b)
    integ = _Exact(a, b)
    sc = Scenario(events=(_Step(0.5, 1.0), _Step(1.25, -0.5)), t_final=3.0)
    grid = OutputGrid(fine=0.01, fine_span=0.05, medium=0.05, medium_span=0.5, coarse=0.1)
    r = run_segments(cl, sc, integ, grid=grid, derived=False, rightmost=-a)
    assert isinstance(r, SimulationResult) and r.normal and r.engine == "exact"
    assert [c for c in integ.calls] == [(0.0, 0.5, 0.0), (0.5, 1.25, 1.0), (1.25, 3.0, 0.5)]
    t = r.time
    starts = [0] + [int(np.flatnonzero(t == te)[1]) for te in (0.5, 1.25)] + [t.size]
    x0, u_k = 0.0, (0.0, 1.0, 0.5)
    for k, t0 in enumerate((0.0, 0.5, 1.25)):       # each event time twice: left and right
        seg = slice(starts[k], starts[k + 1])
        xe = b * u_k[k] / a
        exact = xe + (x0 - xe) * np.exp(-a * (t[seg] - t0))
        np.testing.assert_allclose(r.states[0, seg], exact, rtol=0, atol=1e-14)
        assert np.all(r.inputs[0, seg] == u_k[k]) and t[seg][0] == t0
        x0 = float(exact[-1])
    assert r.stats.n_steps == t.size and r.rightmost_eigenvalue == -a
    assert r.events == ["input step 1 at 0.5 s", "input step -0.5 at 1.25 s"]


def test_driver_divergence_bound_stops_at_the_first_sample_beyond_it():
    """x' = x + u from x0 = 1 (a = -1): |x - 1| > 20 first after t = ln 21; the run stops at
    the first grid sample past it, flagged diverged with the state named."""
    cl = dataclasses.replace(_lag(-1.0, 1.0), x0=np.ones(1))
    grid = OutputGrid(fine=0.01, fine_span=0.0, medium=0.01, medium_span=0.0, coarse=0.01)
    with pytest.warns(DivergenceWarning, match="diverged"):
        r = run_segments(cl, Scenario(t_final=10.0), _Exact(-1.0, 1.0), grid=grid,
                         derived=False, bounds=RunBounds(state_bound=20.0))
    t_cross = math.log(21.0)
    assert r.diverged and r.status == "diverged"
    assert t_cross < r.t_stop <= t_cross + 0.01 + 1e-12 and r.time[-1] == r.t_stop
    assert r.stop_reason.startswith("state plant_x = ") and "left the divergence bound" \
        in r.stop_reason


def _fields(r: SimulationResult) -> set[str]:
    return set(vars(r))


@pytest.fixture(scope="module")
def eta_loop() -> ClosedLoop:
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))


def test_every_run_has_the_declared_fields_only(eta_loop):
    """No attribute is added to a result after its construction: simulate, simulate_delayed
    and a hand-built result carry the same attribute names."""
    cl = eta_loop
    ref = SimulationResult(np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
                           output_labels=["y"], state_labels=["x"], input_labels=["u"],
                           sysname="s", title="t")
    sc = load_step_scenario(t=0.1, t_final=0.2)
    r1 = simulate(cl, sc, engine="fast", params={"eta.K_eta": 0.5})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SimulationWarning)     # K_eta = 1 with a delay
        r2 = simulate_delayed(cl, sc, {"remote": 0.01}, derived=False, check_stability=False)
    assert _fields(r1) == _fields(r2) == _fields(ref)
    assert r1.params == {"eta.K_eta": 0.5} and r1.equilibrium_residual < 1e-8
    assert r2.delays == {"plant.v_k_d": 0.01, "plant.v_k_q": 0.01} and r2.step == 1e-3
    assert r2.engine == "delayed" and r2.stats.method == "delayed/trapezoid"


def test_stochastic_integrator_refuses_events():
    cl = _lag(1.0, 1.0)
    model = SimpleNamespace(rhs=lambda x, u: -x, algebraic=None,     # no step is taken
                            refresh_parameters=lambda reseed=False: None)
    integ = EulerMaruyamaSegments(cl, NoiseSpec(), 1e-3, 0, fused=model)
    with pytest.raises(ValueError, match="without events"):
        run_segments(cl, Scenario(events=(_Step(0.1, 1.0),), t_final=0.2), integ, grid=None,
                     derived=False)


def _dde_exact(t: np.ndarray, b: float, tau: float) -> np.ndarray:
    """x' = b x(t - tau), x = 1 for t <= 0, by the method of steps:
    x(t) = sum_k b^k (t - (k - 1) tau)_+^k / k!."""
    x = np.zeros_like(t)
    for k in range(0, 60):
        x += b ** k * np.clip(t - (k - 1) * tau, 0, None) ** k / math.factorial(k)
    return x


@pytest.mark.parametrize("tau", [0.5, 0.37])
def test_linear_dde_is_second_order_against_the_method_of_steps(tau):
    """simulate_dde (the delayed runs' method of steps on A0 x + A1 x(t - tau)) against the
    closed form: below 1e-4 at 10 ms, divided by 4 +- 25 % when the step halves."""
    from etadesign.analysis.delay_gain import simulate_dde

    b = -1.2
    errs = []
    for dt in (0.01, 0.005):
        t, X = simulate_dde(np.zeros((1, 1)), np.array([[b]]), tau, np.ones(1), 4.0, dt=dt)
        assert t[-1] >= 4.0 - 1e-12
        errs.append(float(np.max(np.abs(X[:, 0] - _dde_exact(t, b, tau)))))
    assert errs[0] < 1e-4
    assert 3.0 < errs[0] / errs[1] < 5.0


def test_fixed_step_integrator_through_the_driver_follows_lsoda(eta_loop):
    """The compiled model's trapezoidal rule (5e-5 s) as the driver's segment integrator
    against the LSODA run, both on the driver's output grid: every output within 2e-3 of
    its range (the trapezoid's error over the 1 ms transients after the step, as for the
    zero-delay run of the method of steps)."""
    from etadesign.simulation.segments import CompiledSegments

    cl = eta_loop
    sc = load_step_scenario(t=0.05, t_final=0.15)
    ref = simulate(cl, sc, engine="fast", derived=False)
    r = run_segments(cl, sc, CompiledSegments(cl, "trapezoid", dt=5e-5), derived=False)
    assert r.engine == "fast" and r.method == "trapezoid" and r.stats.n_newton > 0
    np.testing.assert_array_equal(r.time, ref.time)
    span = np.ptp(ref.outputs, axis=1) + 1e-9
    err = np.max(np.abs(r.outputs - ref.outputs), axis=1) / span
    print(f"largest relative output error {err.max():.2e}")
    assert err.max() < 2e-3
