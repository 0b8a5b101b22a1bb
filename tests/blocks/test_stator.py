"""Machines with stator flux dynamics: equilibria equal the algebraic-stator machines', the
fast stator modes against their frozen-rotor closed form, no feedthrough from the voltage."""

import cmath
import functools

import numpy as np
import pytest

from blocks.genrou import genrou_machine, gensal_machine
from blocks.machines import classical_machine, two_axis_machine
from blocks.outer import OMEGA_O
from blocks.stator import (
    STATOR_MODELS,
    stator_flux_machine,
    stator_flux_spec,
    stator_initial_conditions,
)

W = OMEGA_O
# WSCC 9-bus G3 (Sauer & Pai) with a stator resistance; a GENROU and a GENSAL unit
TWO_AXIS = dict(H=3.01, x_d=1.3125, x_d_prime=0.1813, x_q=1.2578, x_q_prime=0.25,
                T_d0_prime=5.89, T_q0_prime=0.6, R_s=0.005)
ROUND = dict(H=4.0, D=0.5, x_d=1.8, x_q=1.7, x_d_prime=0.3, x_q_prime=0.55,
             x_d_double_prime=0.25, x_l=0.15, T_d0_prime=6.0, T_d0_double_prime=0.05,
             T_q0_prime=0.8, T_q0_double_prime=0.07, S_10=0.05, S_12=0.3, R_s=0.003)
SALIENT = dict(H=3.5, D=0.0, x_d=1.0, x_q=0.6, x_d_prime=0.3, x_d_double_prime=0.2,
               x_l=0.12, T_d0_prime=5.0, T_d0_double_prime=0.05, T_q0_double_prime=0.1,
               S_10=0.1, S_12=0.45, R_s=0.002)
CLASSICAL = dict(H=6.4, D=1.0, x_d_prime=0.1198, R_s=0.004)
CASES = {"two-axis": (two_axis_machine, TWO_AXIS), "genrou": (genrou_machine, ROUND),
         "gensal": (gensal_machine, SALIENT), "classical": (classical_machine, CLASSICAL)}
TERMINALS = [(1.025 * cmath.exp(0.08j), 0.85 - 0.109j), (0.98 * cmath.exp(-0.3j), 0.6 + 0.4j)]
TOL = 1e-12


@functools.cache
def _block(model, R_s=None):
    """One block per case (the lambdified equations take a second or two to generate)."""
    values = dict(CASES[model][1])
    if R_s is not None:
        values["R_s"] = R_s
    if model == "classical":                 # E from the first operating point
        values["E"] = _inputs(model, values, *TERMINALS[0])["E"]
    return stator_flux_machine(model, **values)


def _inputs(model, values, v, s):
    resolved = stator_flux_spec(model).resolve(values)
    return stator_initial_conditions(model, resolved, v, s)[1]


def _point(model, v, s, R_s=None):
    blk = _block(model, R_s)
    st, ins = stator_initial_conditions(model, blk.values, v, s)
    x = np.array([st[n] for n in blk.state_labels])
    u = np.array([ins[n] for n in blk.input_labels])
    return blk, x, u


def _jacobian(blk, x, u, h=1e-6):
    """Central differences of the block's right-hand side (relative error ~ 1e-9 here)."""
    cols = []
    for k in range(x.size):
        e = np.zeros(x.size)
        e[k] = h
        cols.append((blk.evaluate(x + e, u)[0] - blk.evaluate(x - e, u)[0]) / (2 * h))
    return np.array(cols).T


@functools.cache
def _algebraic(model, E=None):
    return CASES[model][0](**CASES[model][1], **({} if E is None else {"E": E}))


@pytest.mark.parametrize("model,k", [(m, k) for m in STATOR_MODELS for k in (0, 1)
                                     if not (m == "classical" and k == 1)])
def test_equilibrium_is_the_algebraic_stator_machines(model, k):
    """(The classical model's E is a parameter of the operating point: one terminal.)"""
    v, s = TERMINALS[k]
    blk, x, u = _point(model, v, s)
    dx, y = blk.evaluate(x, u)
    alg = _algebraic(model, blk.values["E"] if model == "classical" else None)
    assert np.max(np.abs(dx)) < 1e-11
    n = alg.nstates
    dx_alg, y_alg = alg.evaluate(x[:n], u)
    assert np.max(np.abs(dx_alg)) < 1e-11
    out = dict(zip(blk.output_labels, y, strict=True))
    for name, val in zip(alg.output_labels, y_alg, strict=True):
        assert out[name] == pytest.approx(val, abs=TOL), name
    i = (s / v).conjugate()
    assert complex(out["i_d"], out["i_q"]) == pytest.approx(i, abs=TOL)
    assert complex(out["P"], out["Q"]) == pytest.approx(s, abs=TOL)


@pytest.mark.parametrize("model", STATOR_MODELS)
def test_current_is_a_function_of_the_states_alone(model):
    """No feedthrough: the machine is a current injection into a dynamic-phasor node."""
    blk = _block(model)
    g = dict(zip(blk.output_labels, blk.trace.g, strict=True))
    v = {s for s in blk.trace.u if s.name in ("v_d", "v_q")}
    assert not (g["i_d"].free_symbols | g["i_q"].free_symbols) & v
    assert {s.name for s in g["i_d"].free_symbols} & {"psi_d", "psi_q"}


def _fast(lam):
    lam = np.asarray(lam)
    return lam[np.abs(lam.imag) > W / 2]


@pytest.mark.parametrize("R_s", [0.005, 0.0])
def test_two_axis_fast_stator_modes_against_the_frozen_rotor_closed_form(R_s):
    """Frozen rotor, stiff bus: s^2 + w R_s (1/x'_d + 1/x'_q) s + w^2 (1 + R_s^2/(x'_d x'_q))
    = 0.  The rotor coupling moves them by 2.2e-4 relative (G3 data, R_s = 0.005; tolerance
    1e-3), and the slow modes are the algebraic-stator machine's within 5.5e-4 (tolerance
    5e-3: the stator transients shift the electromechanical damping slightly).  With
    R_s = 0 the flux is driven by the stiff bus alone (d psi/dt = w (v - j psi)), the rotor
    sees v_eq = v exactly, and both agree to rounding (tolerance 1e-8)."""
    values = {**TWO_AXIS, "R_s": R_s}
    blk, x, u = _point("two-axis", *TERMINALS[0], R_s=(None if R_s == TWO_AXIS["R_s"] else R_s))
    lam = np.linalg.eigvals(_jacobian(blk, x, u))
    xd, xq = values["x_d_prime"], values["x_q_prime"]
    sigma = -R_s * W / 2 * (1 / xd + 1 / xq)
    wd = W * np.sqrt(1 - R_s**2 / 4 * (1 / xd - 1 / xq) ** 2)
    fast = np.sort_complex(_fast(lam))
    expected = np.sort_complex(np.array([sigma - 1j * wd, sigma + 1j * wd]))
    assert fast.size == 2
    rtol = 1e-3 if R_s > 0 else 1e-8
    np.testing.assert_allclose(fast, expected, rtol=rtol)
    # the slow (electromechanical and field) modes are the algebraic-stator machine's
    alg = two_axis_machine(**values)
    slow = np.sort_complex(lam[np.abs(lam.imag) <= W / 2])
    slow_alg = np.sort_complex(np.linalg.eigvals(_jacobian(alg, x[:4], u)))
    np.testing.assert_allclose(slow, slow_alg, rtol=5e-3 if R_s > 0 else 1e-8)


@pytest.mark.parametrize("model", ["genrou", "gensal", "classical"])
def test_round_stator_fast_modes_are_the_rl_branch_modes(model):
    """x''_d = x''_q: the stator is the RL branch -R_s w/x'' +- j w (rotor frozen);
    tolerance 1e-3 relative for the rotor coupling."""
    blk, x, u = _point(model, *TERMINALS[0])
    values = blk.values
    xpp = values.get("x_d_double_prime", values["x_d_prime"])
    lam = np.sort_complex(_fast(np.linalg.eigvals(_jacobian(blk, x, u))))
    sigma = -values["R_s"] * W / xpp
    np.testing.assert_allclose(lam, [sigma - 1j * W, sigma + 1j * W], rtol=1e-3)


def test_bad_model_and_parameters_are_refused():
    with pytest.raises(ValueError, match=r"option 'model' = 'sixth-order' is not one of"):
        stator_flux_machine("sixth-order")
    with pytest.raises(ValueError, match=r"'x_d_prime' = 2.0 exceeds 'x_d'"):
        stator_flux_machine("two-axis", **{**TWO_AXIS, "x_d_prime": 2.0})
    with pytest.raises(TypeError, match=r"unknown parameter"):
        stator_flux_machine("classical", x_d=1.0)


def test_machine_as_a_current_injection_into_a_dynamic_phasor_node():
    """G3 with stator flux states at bus 3, its node (shunt B) and the dynamic transformer
    3-9 to a stiff bus 9: at the phasor solution every rate vanishes, and the assembled
    dynamic-phasor system is stable, with the stator/transformer/node resonance fast."""
    from blocks.dynphasor import shunt_capacitor, transformer

    blk, xm, um = _point("two-axis", *TERMINALS[0])
    v3, s = TERMINALS[0]
    B, X_t, tap = 0.1, 0.0586, 1.0
    node = shunt_capacitor(B=B, injections=("gen", "tr"))
    tr = transformer(X=X_t, tap=tap)
    i_m = (s / v3).conjugate()
    i_t = i_m - 1j * B * v3                     # drawn by the transformer at a = bus 3
    v9 = v3 / tap - 1j * X_t * i_t
    x0 = np.concatenate([xm, [v3.real, v3.imag], [i_t.real, i_t.imag]])
    n = blk.nstates

    def rates(x):
        m_out = dict(zip(blk.output_labels, blk.evaluate(x[:n], um)[1], strict=True))
        v = x[n:n + 2]
        t_in = [v[0], v[1], v9.real, v9.imag]
        t_out = dict(zip(tr.output_labels, tr.evaluate(x[n + 2:], t_in)[1], strict=True))
        inj = [m_out["i_d"], m_out["i_q"], -t_out["i_a_d"], -t_out["i_a_q"]]
        return np.concatenate([blk.evaluate(x[:n], [v[0], v[1], *um[2:]])[0],
                               node.evaluate(v, inj)[0], tr.evaluate(x[n + 2:], t_in)[0]])

    assert np.max(np.abs(rates(x0))) < 1e-10
    h = 1e-6
    J = np.array([(rates(x0 + h * e) - rates(x0 - h * e)) / (2 * h)
                  for e in np.eye(x0.size)]).T
    lam = np.linalg.eigvals(J)
    assert np.all(lam.real < 0)
    # the node between two inductive branches resonates at w_r = w_o / sqrt(B (x' || X_t))
    # (x' between x'_d and x'_q under saliency: 14.51 to 15.03 w_o), seen at w_r -+ w_o in dq
    fast = np.sort(lam.imag[lam.imag > 5 * W]) / W
    assert fast.size == 2
    bounds = [1 / np.sqrt(B * x * X_t / (x + X_t)) for x in (TWO_AXIS["x_q_prime"],
                                                            TWO_AXIS["x_d_prime"])]
    assert bounds[0] < fast.mean() < bounds[1]
    assert fast[1] - fast[0] == pytest.approx(2.0, abs=0.1)
