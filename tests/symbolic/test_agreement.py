"""The implemented blocks and closed loop against the derivation."""

import dataclasses

import control as ct
import numpy as np
import pytest
import sympy as sp

from blocks.core import BlockSpec
from blocks.eta import eta_control
from blocks.filters import lag
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants.thevenin import thevenin_plant
from etadesign.symbolic import agreement, smallsignal
from etadesign.symbolic.agreement import TOL_AGREEMENT, agreement_check, expected_eta


# --------------------------------------------------------------------------- blocks
@pytest.mark.parametrize("case", agreement.CASES, ids=[c.name for c in agreement.CASES])
def test_block_agrees_with_derivation(case):
    c = agreement.run_case(case)
    assert c.holds and c.max_residual <= TOL_AGREEMENT, c.detail


def test_cases_cover_every_eta_variant():
    names = {c.name for c in agreement.CASES}
    for adm in ("known", "estimated"):
        assert {f"eta_{adm}_local_n1", f"eta_{adm}_remote1_n1", f"eta_{adm}_local_n2",
                f"eta_{adm}_remote1_n2", f"eta_{adm}_remote2_n2"} <= names
    assert {"limiter_eta", "limiter_reference", "washout", "lag", "srf_pll", "rho_pll",
            "cf_filter", "regfm_a1"} <= names


def test_checker_rejects_a_sign_flipped_law():
    """Can fail: the same checker, a deliberately wrong expected law."""
    c = agreement.sign_flip_demonstration()
    assert not c.expect_holds and c.ok
    assert not c.holds and c.max_residual > 1e-2


def _mutant_eta(**params):
    """The eta block with the frame term's sign flipped in its equations (a broken block)."""
    spec = eta_control.spec(1, 0, "known")

    def bump(u, p):
        # +2 j omega_dq i_hk turns -j omega_dq i_hk into +j omega_dq i_hk
        return -2 * p.omega_dq * u.i_hk_q, 2 * p.omega_dq * u.i_hk_d

    def output(x, u, p, m):
        y = dict(spec.output(x, u, p, m))
        dd, dq = bump(u, p)
        y["L_d"], y["L_q"] = y["L_d"] + dd, y["L_q"] + dq
        return y

    def dynamics(x, u, p, m):
        f = dict(spec.dynamics(x, u, p, m))
        dd, dq = bump(u, p)
        f["w_d"], f["w_q"] = f["w_d"] + dd / p.T_wo, f["w_q"] + dq / p.T_wo
        f["i_eta_d"], f["i_eta_q"] = f["i_eta_d"] + p.K_eta * dd, f["i_eta_q"] + p.K_eta * dq
        return f

    mutant = dataclasses.replace(spec, output=output, dynamics=dynamics)
    assert isinstance(mutant, BlockSpec)
    return mutant.build(name="eta_mutant", **params)


def test_a_broken_block_fails_its_agreement_check():
    """A change to the block's equations that breaks the derivation is caught."""
    case = next(c for c in agreement.CASES if c.name == "eta_known_local_n1")
    broken = dataclasses.replace(case, make=_mutant_eta)
    good = agreement.run_case(case, n=40)
    bad = agreement.run_case(broken, n=40)
    assert good.holds
    assert not bad.holds and bad.max_residual > 1e-2


def test_agreement_check_compares_states_and_outputs():
    blk = lag(T=2.0, K=3.0)

    def right(x, u, p):
        return {"x": (p["K"] * u["u"] - x["x"]) / p["T"]}, {"y": x["x"]}

    def wrong_output(x, u, p):
        return {"x": (p["K"] * u["u"] - x["x"]) / p["T"]}, {"y": 1.001 * x["x"]}

    def pts(r):
        return {"x": r.uniform(0.5, 1.0)}, {"u": r.uniform(-1, 1)}

    assert agreement_check("lag", blk, right, pts, n=20).holds
    c = agreement_check("lag", blk, wrong_output, pts, n=20)
    assert not c.holds and c.max_residual == pytest.approx(1e-3 / 1.001, rel=1e-6)


def test_expected_eta_flip_changes_only_the_frame_term():
    f_ok, f_flip = expected_eta(1, 0, "known"), expected_eta(1, 0, "known", flip=True)
    x = {"w_d": 0.0, "w_q": 0.0, "i_eta_d": 0.0, "i_eta_q": 0.0}
    p = {"K_eta": 1.0, "T_wo": 50.0, "rho_ref": 0.0, "omega_ref": 377.0, "omega_dq": 377.0,
         "Y": -16j, "Y_sh": 0j}
    u = {"v_h_d": 1.0, "v_h_q": 0.0, "v_k_d": 1.0, "v_k_q": -0.1, "i_hk_d": 1.6, "i_hk_q": 0.0,
         "rho_k": 0.0, "omega_k": 377.0, "i_wu_d": 0.0, "i_wu_q": 0.0}
    _, y_ok = f_ok(x, u, p)
    _, y_flip = f_flip(x, u, p)
    assert y_ok["L_q"] - y_flip["L_q"] == pytest.approx(-2 * 377.0 * 1.6)


# --------------------------------------------------------------------------- closed loop
@pytest.fixture(scope="module")
def cl():
    return smallsignal.eta_closed_loop()


def test_symbolic_jacobian_equals_numerical_linearisation(cl):
    c = smallsignal.smallsignal_jacobian(cl)
    assert c.holds and c.max_residual < 1e-6, c.detail
    # control.linearize's forward differences agree to their own accuracy only
    fwd = ct.linearize(cl.sys, cl.x0, cl.u0)
    A = c.extra["A"]
    assert np.max(np.abs(A - fwd.A)) / np.max(np.abs(A)) < 1e-6


def test_loop_transfer_function_matches_frequency_response(cl):
    c = smallsignal.smallsignal_loop_tf(cl)
    assert c.holds, c.detail
    ex = c.extra
    assert ex["L_sym"].shape == ex["L_num"].shape == ex["L_reduced"].shape == (2, 2, 8)


def test_eta_path_closed_form():
    c = smallsignal.smallsignal_eta_path()
    assert c.holds and c.symbolic, c.detail


@pytest.mark.parametrize("fn", [smallsignal.srf_pll_transfer, smallsignal.rho_pll_transfer])
def test_estimator_transfer_functions(fn):
    c = fn()
    assert c.holds and c.symbolic, c.detail


def test_substitution_of_a_small_interconnection():
    """Two lags in a loop: the substituted right-hand side is the hand-written one."""
    a = lag(name="a", T=2.0, K=3.0)
    b = lag(name="b", T=0.5, K=-1.0)
    sys = ct.interconnect([a, b], connections=[["a.u", "b.y"], ["b.u", "a.y"]],
                          inplist=[], outlist=["a.y"], check_unused=False)
    sym = smallsignal.SymbolicInterconnect(sys)
    xa, xb = sym.x
    F = sym.substituted()
    assert sp.simplify(F[0] - (3 * xb - xa) / 2) == 0
    assert sp.simplify(F[1] - (-xa - xb) / 0.5) == 0
    lm = sym.linearize([0.3, -0.2])
    assert np.allclose(lm.A, [[-0.5, 1.5], [-2.0, -2.0]], atol=1e-14)
    cut = smallsignal.SymbolicInterconnect(sys, cut=["a.u"])
    lm2 = cut.linearize([0.0, 0.0], [0.0], outputs=["b.y"])
    assert np.allclose(lm2.B, [[1.5], [0.0]]) and np.allclose(lm2.C, [[0.0, 1.0]])


def test_algebraic_loop_is_reported():
    gain = BlockSpec(name="g", states=(), inputs=("u",), outputs=("y",), params=(),
                     output=lambda x, u, p, m: {"y": 2 * u.u})
    g1, g2 = gain.build(name="g1"), gain.build(name="g2")
    sys = ct.interconnect([g1, g2], connections=[["g1.u", "g2.y"], ["g2.u", "g1.y"]],
                          inplist=[], outlist=["g1.y"], check_unused=False)
    with pytest.raises(RuntimeError, match="algebraic loop"):
        smallsignal.SymbolicInterconnect(sys)


def test_known_admittance_of_the_assembly_is_the_plant_transformer():
    """The assembly gives eta-control the plant's own transformer admittance 1/(R_t + jX_t)."""
    plant = thevenin_plant(R_t=0.01, X_t=0.08)
    loop = build_closed_loop(plant, IBRConfig(control="eta"))
    eta = next(s for s in loop.sys.syslist if s.name == "eta")
    assert complex(eta.values["Y"]) == pytest.approx(1 / complex(0.01, 0.08))
    # the identity eta_steady_state on the assembled loop: no law at the equilibrium
    w = [loop.x0[loop.state_index(f"eta_w_{a}")] for a in "dq"]
    assert np.max(np.abs(w)) < 1e-9
