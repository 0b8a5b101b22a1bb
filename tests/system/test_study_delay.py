"""Exact-delay time-domain runs: analytical DDE, linearised loop, zero delay, map verdicts."""

import dataclasses
import math
import warnings

import control as ct
import numpy as np
import pytest

from blocks.core import BlockSpec, Param
from etadesign.analysis.delay_gain import simulate_dde
from etadesign.analysis.linear import delayed_model
from etadesign.ibr import ClosedLoop, IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.scenario import Scenario, load_step_scenario
from etadesign.simulate import simulate
from etadesign.studies import (
    DELAY_PLACEMENTS,
    delay_study,
    delayed_links,
    envelope_growth_rate,
    eta_loop_factory,
    network_plant_supported,
    simulate_delayed,
)


# --------------------------------------------------------------------------- scalar DDE
def _scalar_loop(b: float, d: float) -> ClosedLoop:
    """x' = b w, y = x + d u, w = y(t - tau) once the connection is delayed."""
    plant = BlockSpec(name="plant", states=("x",), inputs=("w", "u"), outputs=("y",),
                      params=(Param("b", b, "1/s", "delayed gain"),
                              Param("d", d, "-", "feedthrough of the input into y")),
                      dynamics=lambda x, u, p, m: {"x": p.b * u.w},
                      output=lambda x, u, p, m: {"y": x.x + p.d * u.u}).build(name="plant")
    wire = BlockSpec(name="wire", states=(), inputs=("x",), outputs=("y",), params=(),
                     output=lambda x, u, p, m: {"y": u.x}).build(name="wire")
    conn = [["plant.w", "wire.y"], ["wire.x", "plant.y"]]
    sys = ct.interconnect([plant, wire], connections=conn, inplist=["plant.u"], inputs=["u"],
                          outlist=["plant.y"], outputs=["y"], name="dde", check_unused=False)
    return ClosedLoop(sys=sys, x0=np.zeros(1), u0=np.zeros(1),
                      config=IBRConfig(control="none"), plant=plant, buses=(),
                      systems=[plant, wire], connections=conn,
                      ext_inputs=[("plant.u", "u")], ext_outputs=[("plant.y", "y")])


@dataclasses.dataclass(frozen=True)
class _Step:
    t: float
    du: float

    def apply(self, cl, u, x):
        return u + self.du

    def describe(self):
        return f"input step {self.du:g} at {self.t:g} s"


def _method_of_steps(t, b, d, U, t_e, tau):
    """x' = b (x(t - tau) + d u(t - tau)), x = 0 before the step u = U at t_e.

    By the method of steps, x(t) = d U sum_k b^k (t - t_e - k tau)_+^k / k!.
    """
    x = np.zeros_like(t)
    for k in range(1, 80):
        x += d * U * b ** k * np.clip(t - t_e - k * tau, 0, None) ** k / math.factorial(k)
    return x


@pytest.mark.parametrize("method", ["trapezoid", "bdf2"])
@pytest.mark.parametrize("tau,interpolation", [(0.25, "hermite"), (0.2371, "hermite"),
                                               (0.2371, "linear")])
def test_scalar_dde_second_order_against_method_of_steps(method, tau, interpolation):
    """The delayed input jumps at t_e + tau (y feeds the step through): order 2 all the same.

    tau = 0.25 is a multiple of every step (history read at its samples), 0.2371
    is not (interpolated).  Errors at dt = 10 ms are below 2e-4 of the unit
    response and halving the step divides them by 4 +- 25 %.
    """
    b, d, U, t_e = -1.5, 1.0, 1.0, 0.3
    cl = _scalar_loop(b, d)
    sc = Scenario(events=(_Step(t_e, U),), t_final=3.0)
    errs = []
    for dt in (0.01, 0.005):
        r = simulate_delayed(cl, sc, {"plant.y": tau}, dt=dt, fine=(dt, 0.0), method=method,
                             interpolation=interpolation, derived=False)
        assert not r.diverged
        errs.append(np.max(np.abs(r.states[0] - _method_of_steps(r.time, b, d, U, t_e, tau))))
    print(method, tau, interpolation, errs)
    assert errs[0] < 2e-4
    assert 3.0 < errs[0] / errs[1] < 5.0


def test_delayed_signal_reported_as_output():
    """Output ``plant_y_delayed`` is y(t - tau): the exact x(t - tau) + d u(t - tau) to the
    integration error (2e-4 at dt = 10 ms, as above), away from its jump at t_e + tau."""
    b, d, U, t_e, tau = -1.5, 1.0, 1.0, 0.3, 0.25
    cl = _scalar_loop(b, d)
    sc = Scenario(events=(_Step(t_e, U),), t_final=1.5)
    r = simulate_delayed(cl, sc, {"plant.y": tau}, dt=0.01, fine=(0.01, 0.0), derived=False)
    w = r.outputs[r.output_labels.index("plant_y_delayed")]
    s = r.time - tau
    exact = _method_of_steps(s, b, d, U, t_e, tau) + d * U * (s >= t_e)
    away = np.abs(s - t_e) > 1e-9
    assert np.max(np.abs(w - exact)[away]) < 2e-4
    assert np.all(w[s < t_e - 1e-9] == 0.0)      # the equilibrium history before the step


# --------------------------------------------------------------------------- eta loop
@pytest.mark.parametrize("placement,K", [("remote", 0.1), ("aligned", 0.25)])
def test_small_perturbation_follows_the_linearised_delayed_model(placement, K):
    """x0 + eps v (eps = 1e-6), 0.3 s, against simulate_dde of A0 x + A1 x(t - tau).

    The history z(t <= 0) = z(x0 + eps v) is the DDE's x(t <= 0) = x0 + eps v.
    Tolerance 1e-3 of the largest deviation: linearisation O(eps), trapezoid
    and RK4 errors at 0.1 ms are measured at 4e-5 - 1.2e-4.
    """
    tau = 0.01
    cl = eta_loop_factory()(K)
    signals, dests = DELAY_PLACEMENTS[placement]
    model = delayed_model(cl, signals, tau, destinations=dests)
    v = np.random.default_rng(0).normal(size=cl.x0.size)
    v /= np.linalg.norm(v)
    eps = 1e-6
    r = simulate_delayed(dataclasses.replace(cl, x0=cl.x0 + eps * v), Scenario(t_final=0.3),
                         {placement: tau}, dt=1e-4, fine=(1e-4, 0.0), derived=False,
                         check_stability=False)  # points beyond K* are meant to grow
    td, X = simulate_dde(model.A0, model.A1, tau, v, 0.3)
    lin = np.array([np.interp(r.time, td, X[:, j]) for j in range(X.shape[1])])
    dx = (r.states - cl.x0[:, None]) / eps
    err = np.max(np.abs(dx - lin)) / np.max(np.abs(lin))
    print(placement, K, f"relative error {err:.2e}")
    assert err < 1e-3


def test_zero_delay_reproduces_the_fast_engine():
    """Every output within 2e-3 of its range (the trapezoid at 50 us over the 1 ms
    transients after the step: measured up to 9e-4, halving with the step squared)."""
    sc = load_step_scenario(t=0.5, t_final=2.0)
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    ref = simulate(cl, sc, engine="fast")
    r = simulate_delayed(cl, sc, {"remote": 0.0}, t_grid=ref.time)
    np.testing.assert_allclose(r.time, ref.time, atol=1e-12)
    worst = {}
    for n in ref.output_labels:
        a = ref.outputs[ref.output_labels.index(n)]
        b = r.outputs[r.output_labels.index(n)]
        worst[n] = np.max(np.abs(a - b)) / max(np.ptp(a), 1e-9)
    print(sorted(worst.items(), key=lambda kv: -kv[1])[:5])
    assert max(worst.values()) < 2e-3
    assert r.output_labels[:len(ref.output_labels)] == ref.output_labels


def test_links_of_the_placements():
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    remote = delayed_links(cl, {"remote": 0.05})
    assert {lk.source for lk in remote} == {"plant.v_k_d", "plant.v_k_q"}
    # the CF meters observe the true voltage: never delayed
    assert all(not d.startswith("meters.") for lk in remote for d in lk.destinations)
    aligned = delayed_links(cl, {"aligned": 0.05})
    assert {d for lk in aligned for d in lk.destinations} == set(DELAY_PLACEMENTS["aligned"][1])
    assert delayed_links(cl, {"remote": 0.0}) == []


def test_bad_input_is_refused():
    cl = _scalar_loop(-1.0, 0.0)
    sc = Scenario(t_final=1.0)
    with pytest.raises(ValueError, match=r"'dt' = -0.001"):
        simulate_delayed(cl, sc, {"plant.y": 0.1}, dt=-1e-3)
    with pytest.raises(ValueError, match=r"delays\['plant.y'\].*\[0, inf\)"):
        simulate_delayed(cl, sc, {"plant.y": -0.1})
    with pytest.raises(ValueError, match="neither a placement"):
        simulate_delayed(cl, sc, {"nowhere": 0.1})
    with pytest.raises(ValueError, match="'method'"):
        simulate_delayed(cl, sc, {"plant.y": 0.1}, method="euler")
    with pytest.raises(ValueError, match="'placement'"):
        delay_study(placement="everywhere")
    with pytest.raises(ValueError, match="'t_final'"):
        delay_study(t_final=0.5)
    with pytest.raises(ValueError, match="point"):
        delay_study(points=((-0.01, 1.0),))
    with pytest.raises(ValueError, match="'plant'"):
        delay_study(plant="ieee14")


def test_growth_rate_of_a_known_envelope():
    t = np.linspace(0, 10, 20001)
    s = np.exp(0.3 * t) * np.sin(8 * t) + 0.1 * t          # a drifting mean is ignored
    assert envelope_growth_rate(t, s, window=1.0, t_from=1.0, t_to=10.0) == \
        pytest.approx(0.3, abs=0.01)


# --------------------------------------------------------------------------- verdicts
@pytest.fixture(scope="module")
def thevenin_delay():
    """The method's points on the Thevenin plant, 8 s; the warnings that reach the caller."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        remote = delay_study(((0.0, 1.0), (0.05, 0.2)), placement="remote", t_final=8.0,
                             limits=False)
        aligned = delay_study(((0.05, 0.2),), placement="aligned", t_final=8.0,
                              limits=False)
    responses = {("remote", *k): r for k, r in remote["responses"].items()}
    responses |= {("aligned", *k): r for k, r in aligned["responses"].items()}
    return {"rows": remote["rows"] + aligned["rows"], "responses": responses,
            "caught": list(caught)}


@pytest.fixture(scope="module")
def thevenin_verdicts(thevenin_delay):
    return thevenin_delay["rows"]


def test_time_domain_agrees_with_the_delay_gain_map(thevenin_verdicts):
    """The method's points on the Thevenin plant, 8 s runs.

    Map: stable at (0, 1), unstable at (50 ms, 0.2) in both placements.  Time
    domain: the oscillation envelope of |i| decays (rate < -0.005 1/s, i.e.
    more than 3 % over the 6 s fit) or the run diverges / the envelope grows
    (rate > +0.005 1/s).  Where it grows in its linear phase the rate is the
    rightmost root's real part to 25 % (measured: 1-21 %; the aligned case
    saturates in the current limit after 5 s, which shortens its fit).
    """
    for row in thevenin_verdicts:
        print({k: row[k] for k in ("placement", "tau_s", "k_eta", "map_rightmost_root",
                                    "verdict", "growth_rate_1_s", "t_stop_s")})
        expected = "stable" if row["map_stable"] else "unstable"
        assert row["verdict"] == expected
        assert row["agrees"]
        sigma = row["map_rightmost_root"][0]
        if sigma > 0:
            assert row["growth_rate_1_s"] == pytest.approx(sigma, rel=0.25)
    by = {(r["placement"], r["tau_s"]): r for r in thevenin_verdicts}
    # the remote placement at 50 ms leaves its equilibrium before the event, from rounding:
    # it diverges (reported rather than raised) or its current saturates in the limit first,
    # which of the two depending on that rounding
    bad = by["remote", 0.05]
    if bad["diverged"]:
        assert np.isfinite(bad["t_stop_s"]) and bad["stop_reason"]
    else:
        assert bad["limiter_active_from_s"] is not None and bad["limiter_active_from_s"] < 1.0
        assert bad["status"] == "linearly unstable"


def test_unstable_points_are_recorded_not_shown(thevenin_delay):
    """The study runs unstable points on purpose: their SimulationWarnings are captured
    into the rows, none reaches the caller; each row carries the run's status, the
    time-domain verdict follows it and no mu is given for an abnormal run."""
    from etadesign.simulate import SimulationWarning

    assert not [w for w in thevenin_delay["caught"]
                if issubclass(w.category, SimulationWarning)]
    by = {(r["placement"], r["tau_s"]): r for r in thevenin_delay["rows"]}
    ok, bad = by["remote", 0.0], by["remote", 0.05]
    assert ok["status"] == "normal" and ok["normal"] and not ok["simulation_warnings"]
    assert ok["mu@5s"] > 0
    # unstable at rest: it diverges, or saturates in the current limit and is flagged by the
    # map's exact root (which of the two depends on rounding; see the test above)
    assert bad["status"] in ("diverged", "linearly unstable") and not bad["normal"]
    if bad["status"] == "diverged":
        assert bad["status_note"] == f"diverged at {bad['t_stop_s']:.3g} s"
    else:
        root = bad["map_rightmost_root"]
        assert bad["status_note"] == f"unstable: {root[0]:+.3g}±{abs(root[1]):.4g}j 1/s"
    assert bad["verdict"] == "unstable" and bad["mu@5s"] is None and bad["mu_meas@5s"] is None
    assert any(bad["status"] in m or "unstable" in m for m in bad["simulation_warnings"])
    for r in thevenin_delay["rows"]:
        assert r["agrees"] == (r["verdict"] == ("stable" if r["map_stable"] else "unstable")
                               or (not r["map_stable"] and r["verdict"] == "out of bounds"))
        assert (r["verdict"] == r["growth_verdict"]) or not r["normal"]


def test_delay_figure_off_scale_note_matches_its_final_y_range(thevenin_delay):
    """The note above each whole-run panel names exactly the runs that leave the panel's
    final y range, with their extremes there, and the y label of the frequency is short."""
    import matplotlib.pyplot as plt

    from etadesign.report import plot_delay_runs, point_label

    rows, responses = thevenin_delay["rows"], thevenin_delay["responses"]
    fig = plot_delay_runs(rows, responses, "Thevenin plant")
    n_cols = len(fig.axes) // 2
    bus = responses["remote", 0.0, 1.0].ibr_bus
    assert fig.axes[0].get_ylabel() == f"$f_{{{bus}}}$ (Hz)"
    for k, (name, scale) in enumerate(((f"omega_meas_{bus}", 1 / (2 * np.pi)),
                                       ("i_mag", 1.0))):
        ax = fig.axes[(k + 1) * n_cols - 1]
        lo, hi = ax.get_ylim()
        t0, t1 = ax.get_xlim()
        note = ax.get_title(loc="left")
        for row in rows:
            r = responses[row["placement"], row["tau_s"], row["k_eta"]]
            y = r.outputs[r.output_labels.index(name)] * scale
            sel = (r.time >= t0) & (r.time <= t1)
            off = y[sel].min() < lo or y[sel].max() > hi
            label = point_label(row)
            assert (label + ":" in note) == off, (label, note, lo, hi)
            if y[sel].max() > hi:
                assert f"{y[sel].max():.4g}" in note
            if y[sel].min() < lo:
                assert f"{y[sel].min():.4g}" in note
        if any(r["diverged"] for r in rows):      # a diverging run leaves every panel
            assert "(diverges, × at " in note
    from etadesign.studies import STATUS_WORDS

    texts = [tx.get_text() for leg in [*fig.legends, *(a.get_legend() for a in fig.axes)]
             if leg is not None for tx in leg.get_texts()]
    assert texts
    for row in rows:        # the legend marks every run that is not normal, and only those
        word = STATUS_WORDS.get(row["status"] or "normal")
        marked = f"{point_label(row)} [{word}]"
        assert (marked in texts) == (word is not None), (row["status"], texts)
        assert word is not None or point_label(row) in texts
    assert any(r["status"] != "normal" for r in rows)
    plt.close(fig)


# --------------------------------------------------------------------------- 9-bus
@pytest.fixture(scope="module")
def network_compiles():
    """The 9-bus delayed runs need the fast compiler's support of the network plant."""
    if not network_plant_supported():
        pytest.skip("the fast compiler does not support the network plant (compile_system "
                    "raises TypeError): the 9-bus delayed runs cannot be compiled")


@pytest.mark.slow
def test_wscc9_zero_delay_reproduces_the_fast_engine(network_compiles):
    """As on the Thevenin plant: 2e-3 of each output's range (measured 1.3e-3, omega_2)."""
    from etadesign.plants import wscc9_plant

    sc = load_step_scenario(t_final=3.0)
    cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))
    ref = simulate(cl, sc, engine="fast")
    r = simulate_delayed(cl, sc, {"remote": 0.0}, t_grid=ref.time)
    for n in ref.output_labels:
        a = ref.outputs[ref.output_labels.index(n)]
        b = r.outputs[r.output_labels.index(n)]
        assert np.max(np.abs(a - b)) <= 2e-3 * max(np.ptp(a), 1e-9), n


@pytest.mark.slow
@pytest.mark.parametrize("placement", ["remote", "aligned"])
def test_wscc9_method_points_30s(network_compiles, placement):
    """The method's points on the 9-bus plant, 30 s: the time domain agrees with the map."""
    st = delay_study(placement=placement, plant="wscc9", t_final=30.0, limits=False)
    for row in st["rows"]:
        print({k: row[k] for k in ("placement", "tau_s", "k_eta", "map_rightmost_root",
                                    "verdict", "growth_rate_1_s", "t_stop_s")})
        assert row["agrees"]
