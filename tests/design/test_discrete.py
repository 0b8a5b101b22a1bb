"""The sampled controller: its split, c2d, convergence, the sampled-data loop, the C code."""

from __future__ import annotations

import json
import shutil
import subprocess

import control as ct
import numpy as np
import pytest

from etadesign.analysis.linear import linearise
from etadesign.design.codegen import c_sources, harness_source, write_outputs
from etadesign.design.discrete import (
    ControllerModel,
    SamplingRequirements,
    assess_rate,
    continuous_assessment,
    controller_model,
    discretise,
    lowest_rate,
)
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

I_MAX = 1.7     # above the operating-point current 1.591 pu, so the limiter acts in a transient


@pytest.fixture(scope="module")
def loop():
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta", limiter={"i_max": I_MAX}),
                             meters=False)


@pytest.fixture(scope="module")
def model(loop) -> ControllerModel:
    return controller_model(loop, case="thevenin")


def _response(sys: ct.StateSpace, w: float) -> np.ndarray:
    A, B, C, D = (np.asarray(M) for M in (sys.A, sys.B, sys.C, sys.D))
    x = np.exp(1j * w * sys.dt) if sys.isdtime(strict=True) else 1j * w
    return C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D


def _frequency_step(model: ControllerModel, n: int, dt: float, d_omega: float) -> np.ndarray:
    """Measurements at the operating point, v_k turning at d_omega rad/s from 5 ms."""
    names = list(model.measurements)
    Y = np.tile(model.y0, (n, 1))
    t = np.arange(n) * dt
    vk = complex(model.y0[names.index("v_k_d")], model.y0[names.index("v_k_q")]) \
        * np.exp(1j * d_omega * np.maximum(t - 0.005, 0.0))
    Y[:, names.index("v_k_d")], Y[:, names.index("v_k_q")] = vk.real, vk.imag
    return Y


# --------------------------------------------------------------------------- the split
def test_the_split_closes_to_the_closed_loop(loop, model):
    """plant + pre + limiter (linearised) + post = the linearised closed loop (same roots)."""
    assert model.measurements == ("v_h_d", "v_h_q", "v_h_mag", "v_k_d", "v_k_q", "i_hk_d",
                                  "i_hk_q", "cos", "sin")
    assert model.outputs == ("i_d", "i_q")
    # inside the circle the limiter is the identity on i_lim and gives no i_wu
    np.testing.assert_array_equal(model.limiter_jacobian(), np.diag([1.0, 1.0, 0.0, 0.0]))
    # at the equilibrium the inner loop's current equals its reference, to the equilibrium's
    # residual (|di/dt| < 1e-9 1/s checked on construction) times T_d = 1 ms
    np.testing.assert_allclose(model.u0, model.z0[:2], rtol=0, atol=1e-9 * 1e-3)
    mine = np.sort_complex(np.linalg.eigvals(model.continuous_loop().A))
    # the oracle: central differences of the whole loop (about 1e-9 relative); the two
    # 1 ms filters give a double root at -1000 1/s, split by sqrt(1e-9)*1000 ~ 3e-2 at most
    ref = np.sort_complex(np.linalg.eigvals(linearise(loop, method="central-difference").A))
    assert mine.size == ref.size == loop.nstates
    # the structural zero roots (|s| < 1e-3 1/s: 1e-7 exact, 2e-5 by central differences)
    zero = np.abs(ref) < 1e-3
    assert np.sum(np.abs(mine) < 1e-3) == np.sum(zero) >= 2
    far = (np.abs(ref + 1000.0) > 1.0) & ~zero
    for r in ref[far]:
        assert np.min(np.abs(mine - r)) <= 1e-6 * max(1.0, abs(r))
    near = np.abs(ref + 1000.0) <= 1.0
    assert abs(mine[np.abs(mine + 1000.0) <= 1.0].sum() - ref[near].sum()) <= 1e-6 * 1000


# --------------------------------------------------------------------------- convergence
@pytest.mark.parametrize("method", ["tustin", "zoh"])
@pytest.mark.parametrize("w", [10.0, 300.0])
def test_frequency_response_converges_at_the_analytic_rate(model, method, w):
    r"""||P_d(e^{jwT}) - P(jw)|| -> (w^3/12)||P'(jw)|| T^2 (Tustin), (w/2)||P(jw) - D|| T (ZOH).

    Tustin: P_d(e^{jwT}) = P(j (2/T) tan(wT/2)) = P(j(w + w^3 T^2/12 + ...)).  ZOH: per mode
    b (e^{aT} - 1)/(a (e^{jwT} - e^{aT})) = b/(jw - a) (1 - jwT/2 + O(T^2)).
    """
    ny = model.n_meas
    A, B, C, D = (np.asarray(M) for M in (model.pre.A, model.pre.B, model.pre.C, model.pre.D))
    P = _response(model.pre, w)[:, :ny]
    R = np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B)
    dP = -(C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, R))[:, :ny]
    rates = (2.5e5, 5e5, 1e6)
    err = [np.linalg.norm(_response(discretise(model, f, method).pre, w)[:, :ny] - P)
           for f in rates]
    order = 2 if method == "tustin" else 1
    for a, b in zip(err[:-1], err[1:], strict=True):
        assert np.log2(a / b) == pytest.approx(order, abs=2e-3)
    T = 1 / rates[-1]
    analytic = (w**3 / 12 * np.linalg.norm(dP) * T**2 if method == "tustin"
                else w / 2 * np.linalg.norm(P - D[:, :ny]) * T)
    assert err[-1] == pytest.approx(analytic, rel=1e-3)


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_the_linear_controller_converges(model, method):
    """K_d (limiter closed, without the computation delay) -> K at the order of its method."""
    K = model.linear_controller()
    w = 30.0
    ref = _response(K, w)
    err = [np.linalg.norm(_response(discretise(model, f, method).linear(delay=False), w) - ref)
           for f in (2e5, 4e5)]
    assert np.log2(err[0] / err[1]) == pytest.approx(2 if method == "tustin" else 1, abs=0.01)


def test_the_saturating_update_converges_to_the_continuous_controller(model):
    """Through saturation, the sampled controller -> the continuous one (linear parts + the
    limiter block, integrated at rtol 1e-10): error O(T), led by the delays the sampling
    adds, T for Tustin (the computation delay; Tustin has no phase lag to first order) and
    2T for ZOH (T/2 more for each of its two sampled stages, pre and post)."""
    from scipy.integrate import solve_ivp

    ny, names = model.n_meas, list(model.measurements)
    ik, iq = names.index("v_k_d"), names.index("v_k_q")
    vk0 = complex(model.y0[ik], model.y0[iq])

    def y_of(t: float) -> np.ndarray:       # v_k's frequency rising smoothly by 2 rad/s
        v = vk0 * np.exp(2.0j * (t - 0.005 * (1 - np.exp(-t / 0.005))))
        y = model.y0.copy()
        y[ik], y[iq] = v.real, v.imag
        return y

    A, B, C, D = (np.asarray(M) for M in (model.pre.A, model.pre.B, model.pre.C, model.pre.D))
    Aq, Bq, Cq, Dq = (np.asarray(M) for M in (model.post.A, model.post.B, model.post.C,
                                              model.post.D))
    n = A.shape[0]

    def limited(t: float, xp: np.ndarray) -> np.ndarray:
        dy = y_of(t) - model.y0
        return model.limiter.output(0.0, [], model.z0 + C @ xp + D[:, :ny] @ dy), dy

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        lo, dy = limited(t, x[:n])
        return np.concatenate([A @ x[:n] + B[:, :ny] @ dy + B[:, ny:] @ (lo[2:4] - model.l0[2:4]),
                               Aq @ x[n:] + Bq @ (lo[:2] - model.l0[:2])])

    tf = 0.05
    sol = solve_ivp(rhs, (0, tf), np.zeros(n + Aq.shape[0]), method="Radau", rtol=1e-10,
                    atol=1e-12, dense_output=True)
    assert sol.status == 0

    def u_c(t: float) -> np.ndarray:
        x = sol.sol(t)
        lo, _ = limited(t, x[:n])
        return model.u0 + Cq @ x[n:] + Dq @ (lo[:2] - model.l0[:2])

    err = {}
    for method in ("tustin", "zoh"):
        err[method] = []
        for f in (1e4, 2e4, 4e4):
            dc = discretise(model, f, method)
            t = np.arange(int(round(tf * f))) / f
            r = dc.run(np.array([y_of(tk) for tk in t]))
            assert r["limiter"][:, 4].min() < 0.5
            err[method].append(np.abs(r["u"] - np.array([u_c(tk) for tk in t])).max())
        e = err[method]
        assert e[0] / e[1] == pytest.approx(2.0, abs=0.02)
        assert e[1] / e[2] == pytest.approx(2.0, abs=0.02)
    assert err["zoh"][-1] / err["tustin"][-1] == pytest.approx(2.0, rel=0.02)


# --------------------------------------------------------------------------- the sampled loop
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_the_sampled_loop_mode_converges_to_the_continuous_one(model, method):
    """The electromechanical mode ln(z)/T of the sampled loop -> its continuous root, O(T)
    (one sample of computation delay and the holds are delays proportional to T)."""
    ec = np.linalg.eigvals(model.continuous_loop().A)
    em = ec[np.argmin(np.abs(ec - 5.87j))]
    assert abs(em.imag - 5.87) < 0.01 and -0.02 < em.real < 0
    dist = []
    for f in (1e4, 2e4, 4e4):
        dc = discretise(model, f, method)
        Gd = ct.sample_system(model.plant, dc.dt, "zoh")
        z = np.linalg.eigvals(ct.feedback(Gd, dc.linear(), sign=1).A)
        dist.append(np.min(np.abs(np.log(z.astype(complex)) / dc.dt - em)))
    assert dist[0] / dist[1] == pytest.approx(2.0, abs=0.02)
    assert dist[1] / dist[2] == pytest.approx(2.0, abs=0.02)


def test_sampled_loop_against_the_continuous_margins(model):
    c = continuous_assessment(model)
    assert c.stable and c.delay_margin_s == pytest.approx(7.08e-4, rel=1e-2)
    # the loop stays stable while the sampling delays (below 2T) are far under the delay
    # margin; at 1 kHz one sample of computation delay alone exceeds it
    for method in ("tustin", "zoh"):
        fast = assess_rate(model, 4 / c.delay_margin_s, method)
        assert fast.stable and fast.spectral_radius < 1
        assert fast.phase_margin_deg <= c.phase_margin_deg + 1e-6
        assert assess_rate(model, 1000.0, method).stable is False


def test_lowest_rate_is_the_edge_of_the_requirements(model):
    req = SamplingRequirements(zeta_min=0.0, gain_margin_db_min=6.0, phase_margin_deg_min=0.0)
    rate, trail = lowest_rate(model, "tustin", req, low_hz=1500.0, high_hz=4000.0, rtol=0.05)
    assert rate is not None and 1500.0 < rate < 4000.0
    assert assess_rate(model, rate, "tustin", req).meets
    below = assess_rate(model, rate / 1.05, "tustin", req)
    assert not below.meets
    assert trail[0].rate_hz == 4000.0 and trail[0].meets and not trail[1].meets
    none, _ = lowest_rate(model, "tustin", SamplingRequirements(phase_margin_deg_min=30.0),
                          low_hz=1000.0, high_hz=20000.0)
    assert none is None     # the continuous loop's PM is 0.85 deg: no rate reaches 30


# --------------------------------------------------------------------------- the update step
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_update_step_equals_the_discrete_state_space_inside_the_circle(model, method):
    """Small deviations: the nonlinear update = the StateSpace(dt) K_d with z^-1."""
    dc = discretise(model, 5000.0, method)
    Y = _frequency_step(model, 200, dc.dt, 1e-3)
    r = dc.run(Y)
    assert np.all(r["limiter"][:, 4] == 1.0)
    lin = ct.forced_response(dc.linear(), U=(Y - model.y0).T, X0=0)
    assert np.abs(lin.outputs).max() > 1e-5
    # the limiter acts on the absolute currents (|i| = 1.59 pu): rounding at eps |i| per step
    np.testing.assert_allclose(r["u"] - model.u0, lin.outputs.T, rtol=0,
                               atol=1e-12 * np.abs(r["u"]).max())


def test_update_step_saturates_on_the_circle(model):
    dc = discretise(model, 5000.0, "tustin")
    r = dc.run(_frequency_step(model, 400, dc.dt, 2.0))
    lim = r["limiter"]
    assert lim[:, 4].min() < 0.5
    mag = np.hypot(lim[:, 0], lim[:, 1])
    sat = lim[:, 4] < 1
    np.testing.assert_allclose(mag[sat], I_MAX, rtol=1e-14)
    assert np.all(mag <= I_MAX * (1 + 1e-14))
    # the back-calculation is -K_wu (1 - sigma) i_eta, parallel to i_eta
    k_wu = dc.limits()["K_wu"]
    np.testing.assert_allclose(lim[:, 2:4], -k_wu * (1 - lim[:, 4:5]) * r["z"][:, 2:4],
                               rtol=1e-14, atol=1e-300)


def test_the_standard_controls_split_closes_too():
    """Droop + voltage PI through the limiter (its i_eta fed by a zero source)."""
    loop = build_closed_loop(thevenin_plant(), IBRConfig(control="standard"), meters=False)
    model = controller_model(loop)
    assert model.measurements == ("v_h_d", "v_h_q", "v_h_mag")
    mine = np.linalg.eigvals(model.continuous_loop().A)
    ref = np.linalg.eigvals(linearise(loop, method="central-difference").A)
    assert mine.size == ref.size == loop.nstates
    for r in ref[np.abs(ref) >= 1e-3]:
        assert np.min(np.abs(mine - r)) <= 1e-6 * max(1.0, abs(r))
    assert assess_rate(model, 10000.0, "zoh").stable


def test_loops_without_a_sampled_form_are_refused(loop):
    import dataclasses

    with pytest.raises(TypeError, match="'cl' = 'thevenin' has type str"):
        controller_model("thevenin")
    delayed = dataclasses.replace(loop, config=IBRConfig(control="eta", delay=0.01))
    with pytest.raises(ValueError, match="measurement delay of 0.01 s"):
        controller_model(delayed)
    gfm = dataclasses.replace(loop, config=IBRConfig(control="regfm_a1"))
    with pytest.raises(ValueError, match="control 'regfm_a1'; accepted: 'eta', 'standard'"):
        controller_model(gfm)


def test_bad_arguments_are_refused(model):
    with pytest.raises(ValueError, match="'rate_hz' = 5.0 is outside the accepted range"):
        discretise(model, 5.0)
    with pytest.raises(ValueError, match="'method' = 'euler' is not one of"):
        discretise(model, 1000.0, "euler")
    with pytest.raises(TypeError, match="'model'"):
        discretise("thevenin", 1000.0)
    with pytest.raises(ValueError, match="'zeta_min' = 2"):
        SamplingRequirements(zeta_min=2)
    with pytest.raises(ValueError, match=r"'y' must be a finite array of shape \(N, 9\)"):
        discretise(model, 1000.0).run(np.zeros((3, 4)))


# --------------------------------------------------------------------------- the C code
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_generated_c_reproduces_the_python_update(model, method, tmp_path):
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler (gcc or cc) on PATH to build the generated code")
    dc = discretise(model, 5000.0, method)
    files = write_outputs(dc, tmp_path)
    assert [f.name for f in files] == ["controller.json", "controller.h", "controller.c"]
    (tmp_path / "harness.c").write_text(harness_source())
    exe = tmp_path / "harness"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror",
                    "-o", str(exe), str(tmp_path / "controller.c"), str(tmp_path / "harness.c"),
                    "-lm"], check=True, capture_output=True)
    # the compiler's default dialect too (GNU extensions declare y0, j0, ... in <math.h>)
    subprocess.run([cc, "-Wall", "-Wextra", "-Werror", "-c", "-o", str(tmp_path / "gnu.o"),
                    str(tmp_path / "controller.c")], check=True, capture_output=True)
    Y = _frequency_step(model, 400, dc.dt, 2.0)
    text = f"{len(Y)}\n" + "\n".join(" ".join(repr(float(v)) for v in row) for row in Y)
    out = subprocess.run([str(exe)], input=text + "\n", capture_output=True, text=True,
                         check=True).stdout
    got = np.array([[float(v) for v in line.split()] for line in out.strip().splitlines()])
    r = dc.run(Y)
    want = np.hstack([r["u"], r["z"], r["limiter"]])
    assert got.shape == want.shape
    assert r["limiter"][:, 4].min() < 0.5                 # the limiter saturates
    scale = np.abs(want).max(axis=0)
    assert np.max(np.abs(got - want) / scale) <= 1e-12
    # the coefficients file holds the same numbers
    data = json.loads((tmp_path / "controller.json").read_text())
    for name, value in dc.matrices().items():
        np.testing.assert_array_equal(np.array(data["matrices"][name]).reshape(value.shape),
                                      value)
    assert data["limits"] == {"i_max": I_MAX, "K_wu": 100.0}
    assert data["rate_hz"] == 5000.0 and data["method"] == method


def test_c_source_holds_the_limiter_once_from_its_trace(model):
    header, source = c_sources(discretise(model, 2000.0, "zoh"))
    assert "#define ETACTL_I_MAX 1.7" in header and "#define ETACTL_K_WU 100.0" in header
    assert source.count("p_i_max") >= 2 and "malloc" not in source
    with pytest.raises(ValueError, match="'prefix' = '1x' is not a C identifier"):
        c_sources(discretise(model, 2000.0, "zoh"), prefix="1x")


@pytest.mark.slow
def test_wscc9_controller_split_and_sampled_loop():
    from etadesign.design.discrete import closed_loop_for_case

    cl = closed_loop_for_case("wscc9")
    model = controller_model(cl, case="wscc9")
    mine = np.linalg.eigvals(model.continuous_loop().A)
    ref = np.linalg.eigvals(linearise(cl, method="central-difference").A)
    assert mine.size == ref.size == cl.nstates
    zero = np.abs(ref) < 1e-3
    assert np.sum(np.abs(mine) < 1e-3) == np.sum(zero)
    for r in ref[(np.abs(ref + 1000.0) > 1.0) & ~zero]:
        assert np.min(np.abs(mine - r)) <= 1e-6 * max(1.0, abs(r))
    c = continuous_assessment(model)
    for method in ("tustin", "zoh"):
        fast = assess_rate(model, 4 / c.delay_margin_s, method)
        assert fast.stable and fast.phase_margin_deg <= c.phase_margin_deg + 1e-6
        assert assess_rate(model, 1000.0, method).stable is False
