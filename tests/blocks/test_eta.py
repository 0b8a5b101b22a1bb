"""eta-control block: reduced forms, steady state, estimated admittance, variants."""

import numpy as np
import pytest

from blocks.eta import eta_control
from blocks.outer import OMEGA_O

rng = np.random.default_rng(7)
Y = 1 / (0.01 + 0.0625j)


def _cx(a):
    return complex(a[0], a[1])


def _law(blk, **signals):
    u = []
    for name in blk.input_labels:
        stem, part = (name[:-2], name[-1]) if name.endswith(("_d", "_q")) else (name, None)
        val = signals[stem]
        u.append(val if part is None else (val.real if part == "d" else val.imag))
    _, y = blk.evaluate(np.zeros(blk.nstates), u)
    out = dict(zip(blk.output_labels, y, strict=True))
    return complex(out["L_d"], out["L_q"])


@pytest.mark.parametrize("admittance", ["known", "estimated"])
def test_local_law_reduces_to_remote_cf_deviation(admittance):
    """With i_hk = Y (v_h - v_k), L = -Y v_k (eta_k - j omega_o)."""
    blk = eta_control(Y=Y, admittance=admittance, dv_min=1e-9) if admittance == "estimated" \
        else eta_control(Y=Y)
    for _ in range(20):
        vh, vk = complex(*rng.normal(1, 0.1, 2)), complex(*rng.normal(1, 0.1, 2))
        rho, w = rng.normal(0, 2), OMEGA_O + rng.normal(0, 5)
        L = _law(blk, v_h=vh, v_k=vk, i_hk=Y * (vh - vk), rho_k=rho, omega_k=w, i_wu=0j)
        expected = -Y * vk * complex(rho, w - OMEGA_O)
        assert L == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_law_vanishes_at_steady_state():
    blk = eta_control(Y1=Y, n_branches=2, Y2=2 - 5j, Y_sh=0.3j)
    vh, vk1, vk2 = 1.02, 1.0 - 0.1j, 0.98 + 0.05j
    L = _law(blk, v_h=vh, v_k1=vk1, v_k2=vk2, i_hk1=Y * (vh - vk1),
             i_hk2=(2 - 5j) * (vh - vk2), rho_k1=0.0, omega_k1=OMEGA_O, rho_k2=0.0,
             omega_k2=OMEGA_O, i_wu=0j)
    assert abs(L) < 1e-10


def test_estimated_admittance_regular_at_zero_voltage_difference():
    """v_h = v_k (no current): the estimate falls back on the nominal admittance."""
    blk = eta_control(Y=Y, admittance="estimated")
    v = 1.0 + 0.1j
    L = _law(blk, v_h=v, v_k=v, i_hk=0j, rho_k=0.5, omega_k=OMEGA_O + 1.0, i_wu=0j)
    assert np.isfinite(L.real) and np.isfinite(L.imag)
    assert L == pytest.approx(-Y * v * complex(0.5, 1.0), rel=1e-12)


def test_remote_variant_integrates_local_cf():
    """Holding eta_k: L = Y v_h (eta_h - j omega_o) when i_hk = Y (v_h - v_k)."""
    blk = eta_control(Y=Y, target=1)
    vh, vk = 1.03 + 0.02j, 0.99 - 0.08j
    L = _law(blk, v_h=vh, v_k=vk, i_hk=Y * (vh - vk), rho_h=-0.4, omega_h=OMEGA_O + 3.0,
             i_wu=0j)
    assert L == pytest.approx(Y * vh * complex(-0.4, 3.0), rel=1e-12)


def test_washout_and_integrator():
    blk = eta_control(K_eta=0.7, T_wo=5.0)
    x = [0.2, -0.1, 0.3, 0.4]
    vh, vk = 1.02, 1.0 - 0.1j
    u = dict(v_h=vh, v_k=vk, i_hk=0.5j, rho_k=0.3, omega_k=OMEGA_O - 2.0, i_wu=0.05 - 0.02j)
    L = _law(blk, **u)
    dx, y = blk.evaluate(x, [vh.real, vh.imag, vk.real, vk.imag, 0.0, 0.5, 0.3, OMEGA_O - 2.0,
                             0.05, -0.02])
    np.testing.assert_allclose(dx[:2], [(L.real - 0.2) / 5.0, (L.imag + 0.1) / 5.0])
    np.testing.assert_allclose(dx[2:], [0.7 * (L.real - 0.2) + 0.05,
                                        0.7 * (L.imag + 0.1) - 0.02])
    np.testing.assert_allclose(y[:2], [0.3, 0.4])
