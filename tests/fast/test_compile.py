"""The fused system against python-control's evaluation of the same interconnection.

References: ``InterconnectedSystem._rhs`` / ``_out`` (python-control's fixed-point
sweep over the blocks' own lambdified traces), central finite differences of
``_rhs`` for the Jacobians, and ``control.input_output_response`` for a load
step.  The compiled backend is ``"auto"`` (numba when installed, plain Python
otherwise), so the suite runs with and without numba.
"""

from __future__ import annotations

from functools import cache

import control as ct
import numpy as np
import pytest

from blocks.core import BlockSpec, Param
from blocks.filters import lag
from etadesign.fast import AlgebraicLoopError, compile_system, numba_available
from etadesign.fast import compile as fast_compile
from etadesign.fast.integrate import (
    NoiseSpec,
    StiffnessWarning,
    euler_maruyama,
    explicit_amplification,
    integrate,
    integrate_piecewise,
)
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

CONTROLS = ("standard", "eta", "regfm_a1")
N_POINTS = 50
LOAD_STEP = 0.16


@cache
def _closed_loop(control: str):
    source = "voltage" if control == "regfm_a1" else "current"
    return build_closed_loop(thevenin_plant(source=source), IBRConfig(control=control))


@cache
def _fused(control: str, backend: str = "auto"):
    """Compiled once per test process (numba compiles in memory only)."""
    return compile_system(_closed_loop(control).sys, backend=backend)


@pytest.fixture(scope="module", params=CONTROLS)
def compiled(request):
    return request.param, _closed_loop(request.param), _fused(request.param)


def _points(cl, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """States and inputs around the equilibrium: 2 % of each state (0.02 absolute near 0)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        x = cl.x0 + 0.02 * np.maximum(np.abs(cl.x0), 1.0) * rng.standard_normal(cl.x0.size)
        u = rng.uniform(-0.2, 0.2, cl.sys.ninputs)
        out.append((x, u))
    return out


def _max_rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest error of each component relative to that component's magnitude over the sample.

    ``a`` and ``b`` have one row per sample point.  Components identically zero
    in the reference are compared absolutely.
    """
    scale = np.max(np.abs(b), axis=0)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(a - b) / scale))


# --------------------------------------------------------------------------- values
def test_labels_follow_the_interconnection(compiled):
    _, cl, fs = compiled
    assert fs.state_labels == list(cl.sys.state_labels)
    assert fs.input_labels == list(cl.sys.input_labels)
    assert fs.output_labels == list(cl.sys.output_labels)
    assert (fs.nx, fs.nu, fs.ny) == (cl.sys.nstates, cl.sys.ninputs, cl.sys.noutputs)


def test_rhs_and_outputs_equal_python_control(compiled):
    control, cl, fs = compiled
    pts = _points(cl, N_POINTS, seed=1)
    f_fast = np.array([fs.rhs(x, u) for x, u in pts])
    f_ref = np.array([cl.sys._rhs(0.0, x, u) for x, u in pts])
    y_fast = np.array([fs.out(x, u) for x, u in pts])
    y_ref = np.array([cl.sys._out(0.0, x, u) for x, u in pts])
    assert _max_rel(f_fast, f_ref) < 1e-10, control
    assert _max_rel(y_fast, y_ref) < 1e-10, control
    assert fs.n_rhs >= N_POINTS and fs.n_out >= N_POINTS


def test_equilibrium_is_an_equilibrium(compiled):
    _, cl, fs = compiled
    assert np.max(np.abs(fs.rhs(cl.x0, cl.u0))) < 1e-9


def test_out_many_equals_pointwise(compiled):
    _, cl, fs = compiled
    pts = _points(cl, 5, seed=2)
    X = np.column_stack([x for x, _ in pts])
    U = np.column_stack([u for _, u in pts])
    Y = fs.out_many(X, U)
    for k, (x, u) in enumerate(pts):
        np.testing.assert_array_equal(Y[:, k], fs.out(x, u))


# --------------------------------------------------------------------------- Jacobians
def _central_fd(fun, z: np.ndarray) -> np.ndarray:
    """Central differences with one Richardson extrapolation (error O(h^4))."""
    cols = []
    for i in range(z.size):
        h = 1e-3 * max(1.0, abs(z[i]))
        e = np.zeros(z.size)
        e[i] = 1.0
        d1 = (fun(z + h * e) - fun(z - h * e)) / (2 * h)
        d2 = (fun(z + 0.5 * h * e) - fun(z - 0.5 * h * e)) / h
        cols.append((4.0 * d2 - d1) / 3.0)
    return np.column_stack(cols)


def _row_rel(J: np.ndarray, J_ref: np.ndarray) -> float:
    """Largest entry error relative to the largest entry of its row."""
    scale = np.max(np.abs(J_ref), axis=1, keepdims=True)
    scale[scale == 0] = 1.0
    return float(np.max(np.abs(J - J_ref) / scale))


def test_jacobians_equal_central_differences(compiled):
    control, cl, fs = compiled
    for x, u in _points(cl, 6, seed=3):
        A, B = fs.linearize(x, u)
        A_fd = _central_fd(lambda z, u=u: cl.sys._rhs(0.0, z, u), x)
        B_fd = _central_fd(lambda v, x=x: cl.sys._rhs(0.0, x, v), u)
        assert _row_rel(A, A_fd) < 1e-6, control
        assert _row_rel(B, B_fd) < 1e-6, control
        np.testing.assert_array_equal(fs.jac_x(x, u), A)
        np.testing.assert_array_equal(fs.jac_u(x, u), B)


def test_sparse_jacobian_and_pattern(compiled):
    _, cl, fs = compiled
    x, u = _points(cl, 1, seed=4)[0]
    Js = fs.jac_x_sparse(x, u)
    np.testing.assert_array_equal(Js.toarray(), fs.jac_x(x, u))
    assert fs.nnz == fs.jac_pattern_x.nnz == Js.nnz
    # structural zeros are zeros of the finite-difference Jacobian too
    A_fd = _central_fd(lambda z: cl.sys._rhs(0.0, z, u), x)
    outside = fs.jac_pattern_x.toarray() == 0
    assert np.all(A_fd[outside] == 0)
    assert 0 < fs.jac_density < 1 and not fs.sparse_pays


# --------------------------------------------------------------------------- backends
def test_python_backend_equals_python_control():
    cl = _closed_loop("eta")
    fs = _fused("eta", "numpy")
    pts = _points(cl, 10, seed=5)
    f = np.array([fs.rhs(x, u) for x, u in pts])
    f_ref = np.array([cl.sys._rhs(0.0, x, u) for x, u in pts])
    assert _max_rel(f, f_ref) < 1e-10
    src = fs.sources
    assert set(src) == {"rhs", "out", "sig", "jac", "jac_p"}
    assert "def fused_rhs(x, u, out):" in src["rhs"]
    if numba_available():
        fn = _fused("eta", "numba")
        for x, u in pts:
            np.testing.assert_allclose(fn.rhs(x, u), fs.rhs(x, u), rtol=1e-13, atol=1e-9)
            np.testing.assert_allclose(fn.jac_x(x, u), fs.jac_x(x, u), rtol=1e-13, atol=1e-9)


def test_python_backend_gives_ieee_results_where_python_raises():
    # sqrt of a negative argument in a branch the Piecewise discards: the voltage-collapse
    # region of the plant (no network solution, output 'solvable' = 0)
    cl = _closed_loop("eta")
    fs = _fused("eta", "numpy")
    x = cl.x0.copy()
    x[cl.state_index("inner_i_q")] = -40.0        # far beyond the network's transfer limit
    y = fs.out(x, cl.u0)
    assert y[fs.index("solvable", "output")] == 0.0
    assert np.isfinite(y[fs.index("P", "output")])


def test_auto_backend_falls_back_without_numba(monkeypatch):
    monkeypatch.setattr(fast_compile, "_import_numba", lambda: None)
    cl = _closed_loop("regfm_a1")
    fs = compile_system(cl.sys, backend="auto", jacobian=False)
    assert fs.backend == "numpy" and not fs.has_jacobian
    with pytest.raises(ImportError, match="needs numba"):
        compile_system(cl.sys, backend="numba")
    with pytest.raises(RuntimeError, match="without Jacobians"):
        fs.jac_x(cl.x0, cl.u0)
    with pytest.raises(ValueError, match="backend"):
        compile_system(cl.sys, backend="fortran")


def _every_operation_block():
    """A block using every operation the tape encodes (not all occur in the IBR blocks)."""
    import sympy as sp

    def output(x, u, p, m):
        a, b = u.a, u.b
        return {
            "y1": m.atan2(a, b) + m.exp(a / 4) * m.log(b**2 + 1) - m.sqrt(a**2 + 2),
            "y2": m.minimum(a, b) * m.maximum(a, 2 * b) + sp.tan(a / 3) * sp.Abs(b - 1),
            "y3": m.where(sp.And(a > 0, b <= 1), a**3 / b**2,
                          m.where(sp.Or(a < -1, b > 2), (b**2 + 1) ** sp.Rational(3, 2), -a / 2)),
            "y4": sp.asin(a / 5) + sp.acos(b / 5) + sp.atan(a) + sp.sinh(a / 3)
            + sp.cosh(b / 3) + sp.tanh(a * b) + sp.sign(a) * x.s + 1 / sp.sqrt(b**2 + 1),
        }

    spec = BlockSpec(name="ops", states=("s",), inputs=("a", "b"),
                     outputs=("y1", "y2", "y3", "y4"), params=(),
                     dynamics=lambda x, u, p, m: {"s": -x.s + m.sin(u.a) * m.cos(u.b)},
                     output=output)
    return spec.build(name="ops")


@pytest.mark.parametrize("backend", ["auto", "numpy"])
def test_every_encoded_operation_equals_python_control(backend):
    sys = ct.interconnect([_every_operation_block()], inplist=["ops.a", "ops.b"],
                          inputs=["a", "b"], outlist=["ops.y1", "ops.y2", "ops.y3", "ops.y4"],
                          outputs=["y1", "y2", "y3", "y4"])
    fs = compile_system(sys, backend=backend)
    rng = np.random.default_rng(8)
    pts = [(rng.uniform(-1, 1, 1), rng.uniform(-3, 3, 2)) for _ in range(200)]
    pts = [(x, u) for x, u in pts if abs(u[1]) > 0.1]
    y = np.array([fs.out(x, u) for x, u in pts])
    y_ref = np.array([sys._out(0.0, x, u) for x, u in pts])
    assert _max_rel(y, y_ref) < 1e-13
    # every branch of the nested Piecewise is visited
    assert len({round(v, 12) for v in y[:, 2]}) > 100
    x, u = pts[0]
    np.testing.assert_allclose(fs.jac_u(x, u), _central_fd(lambda v: sys._rhs(0.0, x, v), u),
                               rtol=1e-8, atol=1e-10)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_straight_line_numba_backend_on_a_small_loop():
    sys = ct.interconnect(
        [_gain("a", 0.5), lag(name="f", T=0.2)],
        connections=[["a.u", "f.y"], ["f.u", "a.y"]],
        inplist=[], outlist=["f.y", "a.y"], outputs=["y", "z"], check_unused=False)
    src = compile_system(sys, backend="numba-source")
    tape = compile_system(sys, backend="numba")
    for x in ([1.0], [-3.0]):
        np.testing.assert_array_equal(src.rhs(x, []), tape.rhs(x, []))
        np.testing.assert_array_equal(src.out(x, []), tape.out(x, []))
        np.testing.assert_array_equal(src.jac_x(x, []), tape.jac_x(x, []))


# --------------------------------------------------------------------------- errors
def _gain(name: str, k: float = 2.0):
    spec = BlockSpec(name="gain", states=(), inputs=("u",), outputs=("y",),
                     params=(Param("k", 1.0, "-", "gain"),),
                     output=lambda x, u, p, m: {"y": p.k * u.u})
    return spec.build(name=name, k=k)


def test_algebraic_loop_is_reported_with_its_signals():
    sys = ct.interconnect(
        [_gain("a"), _gain("b"), lag(name="f")],
        connections=[["b.u", "a.y"], ["a.u", "b.y"], ["f.u", "a.y"]],
        inplist=[], outlist=["f.y"], outputs=["y"], check_unused=False)
    with pytest.raises(AlgebraicLoopError, match="algebraic loop") as err:
        compile_system(sys)
    msg = str(err.value)
    for signal in ("a.u", "a.y", "b.u", "b.y"):
        assert signal in msg


def test_loop_through_a_state_is_not_algebraic():
    sys = ct.interconnect(
        [_gain("a", 0.5), lag(name="f")],
        connections=[["a.u", "f.y"], ["f.u", "a.y"]],
        inplist=[], outlist=["f.y"], outputs=["y"], check_unused=False)
    fs = compile_system(sys, backend="numpy")
    np.testing.assert_allclose(fs.rhs([1.0], []), sys._rhs(0.0, [1.0], []), rtol=1e-15)
    np.testing.assert_allclose(fs.jac_x([1.0], []), [[-0.5]], rtol=1e-15)


def test_non_block_subsystem_is_named():
    other = ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], name="legacy", inputs="u",
                  outputs="y", states="x")
    sys = ct.interconnect([lag(name="f"), other], connections=[["legacy.u", "f.y"]],
                          inplist=["f.u"], inputs=["r"], outlist=["legacy.y"], outputs=["y"])
    with pytest.raises(TypeError, match="'legacy'.*not a blocks.core.Block"):
        compile_system(sys)
    with pytest.raises(TypeError, match="InterconnectedSystem"):
        compile_system(lag(name="f"))


# --------------------------------------------------------------------------- simulation
@pytest.fixture(scope="module")
def eta_loop():
    return _closed_loop("eta"), _fused("eta")


def test_load_step_equals_input_output_response(eta_loop):
    cl, fs = eta_loop
    T = np.linspace(0.0, 2.0, 201)
    U = np.zeros((cl.sys.ninputs, T.size))
    U[cl.sys.input_labels.index("dG_load")] = LOAD_STEP
    ref = ct.input_output_response(cl.sys, T, U, cl.x0, solve_ivp_method="LSODA",
                                   solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
    u = U[:, 0]
    tr = integrate(fs, cl.x0, u, (0.0, 2.0), T, method="LSODA", rtol=1e-10, atol=1e-12)
    assert tr.stats.success and tr.stats.n_jac > 0
    assert np.max(np.abs(tr.y - ref.outputs)) < 1e-6
    assert np.max(np.abs(tr.x - ref.states)) < 1e-6
    # the load step moves the system: the comparison is not between two constants
    assert np.ptp(tr.output("omega_g")) > 1e-4
    for method in ("BDF", "Radau", "odeint"):
        tr_m = integrate(fs, cl.x0, u, (0.0, 2.0), T, method=method, rtol=1e-9, atol=1e-11)
        assert tr_m.stats.success, method
        assert np.max(np.abs(tr_m.y - ref.outputs)) < 1e-6, method


def test_piecewise_integration_splits_at_the_step(eta_loop):
    cl, fs = eta_loop
    step = np.array([LOAD_STEP, 0.0])
    tr = integrate_piecewise(fs, cl.x0, [0.0, 0.5, 1.0], [cl.u0, step],
                             [np.linspace(0, 0.5, 11), np.linspace(0.5, 1.0, 11)],
                             method="LSODA", rtol=1e-9, atol=1e-11)
    assert tr.t.size == 22 and tr.t[10] == tr.t[11] == 0.5
    # before the step the equilibrium holds; at the step the state is continuous
    assert np.max(np.abs(tr.x[:, :11] - cl.x0[:, None])) < 1e-8
    np.testing.assert_allclose(tr.x[:, 10], tr.x[:, 11], rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(tr.u[:, 11], step)
    direct = integrate(fs, cl.x0, step, (0.0, 0.5), np.linspace(0, 0.5, 11), method="LSODA",
                       rtol=1e-9, atol=1e-11)
    assert np.max(np.abs(tr.y[:, 11:] - direct.y)) < 1e-6


def test_fixed_step_methods_are_second_order(eta_loop):
    cl, fs = eta_loop
    step = np.array([LOAD_STEP, 0.0])
    t_eval = np.linspace(0.0, 0.05, 11)
    ref = integrate(fs, cl.x0, step, (0.0, 0.05), t_eval, method="odeint", rtol=1e-11,
                    atol=1e-13)
    for method in ("trapezoid", "bdf2"):
        err = []
        for dt in (2e-4, 1e-4):
            tr = integrate(fs, cl.x0, step, (0.0, 0.05), t_eval, method=method, dt=dt,
                           rtol=1e-10, atol=1e-12)
            assert tr.stats.success and tr.stats.n_steps == round(0.05 / dt)
            err.append(np.max(np.abs(tr.x - ref.x)))
        assert 3.0 < err[0] / err[1] < 5.0, (method, err)


def test_euler_maruyama_schemes(eta_loop):
    cl, fs = eta_loop
    # deterministic, at the equilibrium: the implicit schemes keep it
    tr = euler_maruyama(fs, cl.x0, cl.u0, 1e-3, 200, seed=0)
    assert tr.stats.success and np.max(np.abs(tr.x - cl.x0[:, None])) < 1e-8
    # explicit Euler at dt = 1 ms is unstable for the 1 ms current loop; the
    # semi-implicit scheme is not
    noise = NoiseSpec(input_sigma={"dG_load": 0.02}, input_tau=0.2)
    assert explicit_amplification(fs, cl.x0, cl.u0, 1e-3) > 1.5
    with pytest.warns(StiffnessWarning, match="explicit"):
        ex = euler_maruyama(fs, cl.x0, noise, 1e-3, 300, seed=7, scheme="explicit")
    si = euler_maruyama(fs, cl.x0, noise, 1e-3, 300, seed=7)
    th = euler_maruyama(fs, cl.x0, noise, 1e-3, 300, seed=7, scheme="theta")
    dev = [np.max(np.abs(r.x - cl.x0[:, None])) for r in (ex, si, th)]
    assert dev[1] < 0.05 and dev[2] < 0.05 and (not ex.stats.success or dev[0] > 10 * dev[1])
    # the same noise path for all schemes and reproducible from the seed
    np.testing.assert_array_equal(si.u, th.u)
    again = euler_maruyama(fs, cl.x0, noise, 1e-3, 300, seed=7, save_every=7)
    np.testing.assert_array_equal(again.x, si.x[:, np.r_[np.arange(0, 301, 7), 300]])
    assert si.stats.n_jac == 30 and si.stats.n_rhs == 300


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_compiled_euler_maruyama_follows_the_python_loop(eta_loop):
    """The compiled loop: the same scheme, noise path and counts as the Python loop."""
    cl, fs = eta_loop
    noise = NoiseSpec(u_mean=cl.u0, input_sigma={"dG_load": 0.02, "dB_load": 0.01},
                      input_tau=0.3, state_sigma={cl.sys.state_labels[0]: 1e-3})
    py = euler_maruyama(fs, cl.x0, noise, 1e-3, 400, seed=11, compiled=False, save_every=3)
    co = euler_maruyama(fs, cl.x0, noise, 1e-3, 400, seed=11, save_every=3)
    assert co.stats.method.endswith("/compiled") and not py.stats.method.endswith("compiled")
    np.testing.assert_array_equal(co.u, py.u)
    np.testing.assert_array_equal(co.t, py.t)
    # 1e-10 of each state's own size, with a floor of 1e-13 of the largest state: the two
    # loops factorise I - h J differently (LAPACK, the compiled LU), and the rounding of the
    # O(1) states reaches the near-zero ones (vpi_xi peaks at 6e-6) through the coupling
    scale = np.max(np.abs(py.x), axis=1, keepdims=True) + 1e-3 * np.max(np.abs(py.x))
    assert np.max(np.abs(co.x - py.x) / scale) < 1e-10
    assert (co.stats.n_rhs, co.stats.n_jac) == (py.stats.n_rhs, py.stats.n_jac) == (400, 40)
    with pytest.raises(ValueError, match="compiled=True"):
        euler_maruyama(fs, cl.x0, noise, 1e-3, 10, seed=1, scheme="theta", compiled=True)


def test_ornstein_uhlenbeck_input_statistics():
    fs = compile_system(ct.interconnect([lag(name="f", T=0.01)], inplist=["f.u"], inputs=["u"],
                                        outlist=["f.y"], outputs=["y"]), backend="numpy")
    tr = euler_maruyama(fs, [0.0], NoiseSpec(input_sigma={"u": 0.5}, input_tau=0.02), 2e-3,
                        10_000, seed=3, save_every=5)
    assert abs(np.std(tr.u[0]) - 0.5) < 0.05
    assert abs(np.mean(tr.u[0])) < 0.08
