"""Tests for etadesign.analysis.modes against closed-form modal data.

References: second-order blocks with given natural frequency and damping
(eigenvalues -zeta*wn +- j*wn*sqrt(1 - zeta^2), participation 1/2 per state
of any real 2x2 block with complex eigenvalues), and a 3-state matrix
A = T B T^-1 built from a chosen real-Jordan form B and a rational T, whose
eigenvectors and participation factors are derived by hand.
"""

from __future__ import annotations

import json
import math
import warnings

import control
import numpy as np
import pytest
import scipy.linalg

from etadesign.analysis import (
    Mode,
    electromechanical_modes,
    format_mode_table,
    mode_table,
)


def second_order(wn: float, zeta: float) -> np.ndarray:
    """Companion form of s^2 + 2 zeta wn s + wn^2 (states: angle, speed)."""
    return np.array([[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]])


# three oscillatory blocks and one real mode, with the states interleaved
BLOCKS = [(2 * math.pi * 0.5, 0.05), (2 * math.pi * 1.5, 0.2), (2 * math.pi * 5.0, 0.3)]
REAL_POLE = -3.0
BASE_LABELS = ["d1", "w1", "d2", "w2", "d3", "w3", "v"]
PERM = [4, 0, 6, 2, 1, 5, 3]  # new state k is old state PERM[k]


@pytest.fixture
def block_system() -> tuple[np.ndarray, list[str]]:
    A = scipy.linalg.block_diag(*(second_order(wn, z) for wn, z in BLOCKS), [[REAL_POLE]])
    P = np.eye(len(PERM))[PERM]
    labels = [BASE_LABELS[i] for i in PERM]
    return P @ A @ P.T, labels


def expected_block_modes():
    """(eigenvalue, f_hz, zeta, states) of each block, in block order."""
    out = []
    for k, (wn, z) in enumerate(BLOCKS, start=1):
        wd = wn * math.sqrt(1 - z * z)
        out.append((complex(-z * wn, wd), wd / (2 * math.pi), z, {f"d{k}", f"w{k}"}))
    return out


def test_block_diagonal_frequency_damping_participation(block_system):
    A, labels = block_system
    modes = mode_table(A, labels)
    assert len(modes) == 4  # one row per conjugate pair plus the real mode
    # sorted by damping ratio: 0.05, 0.2, 0.3, then the real mode (zeta = 1)
    for mode, (lam, f, z, states) in zip(modes[:3], expected_block_modes(), strict=True):
        assert mode.eigenvalue == pytest.approx(lam, rel=1e-12)
        assert mode.frequency_hz == pytest.approx(f, rel=1e-12)
        assert mode.damping_ratio == pytest.approx(z, rel=1e-12)
        assert mode.natural_frequency == pytest.approx(abs(lam), rel=1e-12)
        assert mode.time_constant is None and mode.oscillatory and mode.paired
        for name in labels:
            expected = 0.5 if name in states else 0.0
            assert mode.participation_of(name) == pytest.approx(expected, abs=1e-12)
        assert math.fsum(mode.participation) == pytest.approx(1.0, abs=1e-14)
        assert {name for name, _ in mode.dominant[:2]} == states
        assert [p for _, p in mode.dominant[:2]] == pytest.approx([0.5, 0.5], abs=1e-12)
        assert len(mode.dominant) == 3
        assert mode.dominant[2][1] == pytest.approx(0.0, abs=1e-12)
        assert mode.multiplicity == 1 and not mode.defective
    real = modes[3]
    assert real.eigenvalue == pytest.approx(REAL_POLE, abs=1e-12)
    assert real.damping_ratio == 1.0 and real.frequency_hz == 0.0
    assert real.time_constant == pytest.approx(-1.0 / REAL_POLE, rel=1e-12)
    assert real.dominant[0] == ("v", pytest.approx(1.0, abs=1e-12))
    assert not real.paired and not real.oscillatory and real.stable


def test_sorting_and_frequency_filters(block_system):
    A, labels = block_system
    by_real = mode_table(A, labels, sort="real")
    reals = [m.real for m in by_real]
    assert reals == sorted(reals, reverse=True)
    assert by_real[0].damping_ratio == pytest.approx(0.05)  # -0.157 is rightmost
    assert by_real[-1].real == pytest.approx(-0.3 * 2 * math.pi * 5.0)  # -9.42 < -3
    band = mode_table(A, labels, f_min_hz=1.0, f_max_hz=2.0)
    assert [m.frequency_hz for m in band] == pytest.approx([expected_block_modes()[1][1]])
    assert len(mode_table(A, labels, f_min_hz=1e-9)) == 3  # drops the real mode
    em = electromechanical_modes(mode_table(A, labels))
    assert [round(m.frequency_hz, 1) for m in em] == [0.5, 1.5]
    assert electromechanical_modes(mode_table(A, labels), f_range=(4.0, 6.0))[0].damping_ratio == (
        pytest.approx(0.3)
    )
    top1 = mode_table(A, labels, n_dominant=1)
    assert all(len(m.dominant) == 1 for m in top1)
    assert len(mode_table(A, labels, n_dominant=50)[0].dominant) == len(labels)


def test_known_eigenvector_structure():
    """A = T B T^-1 with B = [[s, w], [-w, s]] (+) [mu].

    For lambda = s + jw: v = T [1, j, 0]^T = [1+2j, j, 1] and
    w = [1/2, -j/2, 0] T^-1 = [3-j, -6-3j, 2+j]/10, so v_k w_k =
    [5+5j, 3-6j, 2+j]/10 (sum 1) and p = [5 sqrt2, 3 sqrt5, sqrt5]/(5 sqrt2 + 4 sqrt5).
    For mu: v = T e3 = [0, 1, 3], w = e3^T T^-1 = [-1, 2, 1]/5, p = [0, 2/5, 3/5].
    """
    s, w, mu = -0.5, 4.0, -2.0
    T = np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 1.0], [1.0, 0.0, 3.0]])
    T_inv = np.array([[3.0, -6.0, 2.0], [1.0, 3.0, -1.0], [-1.0, 2.0, 1.0]]) / 5.0
    np.testing.assert_allclose(T @ T_inv, np.eye(3), atol=1e-15)
    B = np.array([[s, w, 0.0], [-w, s, 0.0], [0.0, 0.0, mu]])
    A = T @ B @ T_inv
    osc, real = mode_table(A, ["a", "b", "c"])
    assert osc.eigenvalue == pytest.approx(complex(s, w), rel=1e-13)
    assert osc.damping_ratio == pytest.approx(-s / math.hypot(s, w), rel=1e-13)
    assert osc.frequency_hz == pytest.approx(w / (2 * math.pi), rel=1e-13)
    den = 5 * math.sqrt(2) + 4 * math.sqrt(5)
    expected = [5 * math.sqrt(2) / den, 3 * math.sqrt(5) / den, math.sqrt(5) / den]
    np.testing.assert_allclose(osc.participation, expected, rtol=1e-12)
    assert [name for name, _ in osc.dominant] == ["a", "b", "c"]
    assert real.eigenvalue == pytest.approx(mu, rel=1e-13)
    np.testing.assert_allclose(real.participation, [0.0, 0.4, 0.6], atol=1e-13)
    assert [name for name, _ in real.dominant[:2]] == ["c", "b"]
    assert real.time_constant == pytest.approx(0.5, rel=1e-13)
    # the eigenvalue condition number |v||w|/|w v| of lambda, from the same vectors
    v = T @ np.array([1, 1j, 0]) / math.sqrt(6)
    wl = np.array([0.5, -0.5j, 0]) @ T_inv
    kappa = np.linalg.norm(v) * np.linalg.norm(wl) / abs(wl @ v)
    assert osc.condition == pytest.approx(kappa, rel=1e-10)


def test_modes_of_a_loop_built_from_blocks():
    """PI Kp + Ki/s around the lag K/(1 + sT), linearised exactly from the blocks:
    T s^2 + (1 + K Kp) s + K Ki = 0, so wn^2 = K Ki/T, 2 zeta wn = (1 + K Kp)/T, and
    the mode's eigenvector [x_c, x_p] of the companion structure involves both states."""
    from blocks.filters import lag, pi_controller
    from etadesign.analysis.linear import linearise

    Kp, Ki, K, T = 0.5, 20.0, 2.0, 0.4
    sys = control.interconnect(
        [pi_controller(name="c", Kp=Kp, Ki=Ki), lag(name="p", T=T, K=K)],
        connections=[["p.u", "c.y"], ["c.e", "-p.y"]], inplist=["c.e"], outlist=["p.y"],
        inputs=["r"], outputs=["y"])
    lin = linearise(sys, np.zeros(sys.nstates), [0.0])
    (mode,) = mode_table(lin)
    wn = math.sqrt(K * Ki / T)
    zeta = (1 + K * Kp) / (2 * T * wn)
    assert mode.natural_frequency == pytest.approx(wn, rel=1e-13)
    assert mode.damping_ratio == pytest.approx(zeta, rel=1e-13)
    assert mode.frequency_hz == pytest.approx(wn * math.sqrt(1 - zeta**2) / (2 * math.pi),
                                              rel=1e-13)
    assert mode.paired and mode.state_labels == tuple(sys.state_labels)
    assert math.fsum(mode.participation) == pytest.approx(1.0, abs=1e-14)
    # a real 2x2 block with complex eigenvalues: participation 1/2 per state
    np.testing.assert_allclose(mode.participation, [0.5, 0.5], atol=1e-12)


def test_state_space_input_uses_state_names():
    A = scipy.linalg.block_diag(second_order(2.0, 0.1), [[-1.0]])
    sys = control.ss(A, np.ones((3, 1)), np.eye(3), 0, states=["delta", "omega", "v_f"])
    modes = mode_table(sys)
    assert modes[0].state_labels == ("delta", "omega", "v_f")
    assert {n for n, _ in modes[0].dominant[:2]} == {"delta", "omega"}
    override = mode_table(sys, ["a", "b", "c"])
    assert override[1].dominant[0][0] == "c"
    default = mode_table(A)
    assert default[0].state_labels == ("x[0]", "x[1]", "x[2]")


def test_complex_matrix_has_one_row_per_eigenvalue():
    A = np.diag([-1 + 2j, -1 - 3j, -2 + 0j])
    modes = mode_table(A, ["p", "q", "r"])
    assert len(modes) == 3 and not any(m.paired for m in modes)
    by_freq = sorted(modes, key=lambda m: m.frequency_hz)
    assert [m.frequency_hz * 2 * math.pi for m in by_freq] == pytest.approx([0.0, 2.0, 3.0])
    assert [m.dominant[0][0] for m in by_freq] == ["r", "p", "q"]


@pytest.mark.parametrize(
    ("A", "eig", "kind"),
    [
        (np.array([[0.0, 1.0], [0.0, 0.0]]), 0.0, "defective"),
        (second_order(2.0, 1.0), -2.0, "defective"),  # critically damped: Jordan block
        (np.array([[2.0, 1.0, 0.0], [0.0, 2.0, 1.0], [0.0, 0.0, 2.0]]), 2.0, "defective"),
        (np.zeros((3, 3)), 0.0, "semisimple"),
    ],
)
def test_defective_and_repeated_eigenvalues_warn_and_stay_finite(A, eig, kind):
    n = A.shape[0]
    with pytest.warns(UserWarning, match="coincident eigenvalues") as record:
        modes = mode_table(A)
    assert kind in str(record[0].message)
    assert len(modes) == n
    for m in modes:
        assert m.eigenvalue == pytest.approx(eig, abs=1e-12)
        assert m.multiplicity == n
        assert m.defective == (kind == "defective")
        assert np.all(np.isfinite(m.participation))
        # a single Jordan block (or A = 0) involves all states equally
        np.testing.assert_allclose(m.participation, np.full(n, 1.0 / n), atol=1e-10)
    if eig == -2.0:
        assert modes[0].damping_ratio == pytest.approx(1.0, abs=1e-12)
        assert modes[0].time_constant == pytest.approx(0.5, rel=1e-12)


def test_repeated_blocks_share_the_participation_of_their_subspace():
    A = scipy.linalg.block_diag(second_order(3.0, 0.1), second_order(3.0, 0.1))
    with pytest.warns(UserWarning, match="repeated"):
        modes = mode_table(A, ["d1", "w1", "d2", "w2"])
    assert len(modes) == 2
    for m in modes:
        assert m.damping_ratio == pytest.approx(0.1, rel=1e-12)
        np.testing.assert_allclose(m.participation, [0.25] * 4, atol=1e-12)


def test_one_warning_per_cluster():
    """Two repeated eigenvalues, 0 and -5: two warnings, each naming its own cluster."""
    A = scipy.linalg.block_diag(np.zeros((2, 2)), -5.0 * np.eye(2), [[-1.0]])
    with pytest.warns(UserWarning) as record:
        modes = mode_table(A)
    texts = sorted(str(w.message) for w in record)
    assert len(texts) == 2
    assert "near -5 " in texts[0] and "near 0 " in texts[1]
    assert all("2 numerically coincident" in t and "semisimple" in t for t in texts)
    assert sorted(m.multiplicity for m in modes) == [1, 2, 2, 2, 2]


def test_no_warning_for_well_conditioned_matrix(block_system):
    A, labels = block_system
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mode_table(A, labels)


def test_unstable_and_zero_modes():
    A = scipy.linalg.block_diag([[0.5]], [[0.0]], second_order(1.0, -0.1))
    modes = mode_table(A, ["u", "z", "d", "w"])
    zetas = [m.damping_ratio for m in modes]
    assert zetas == sorted(zetas)
    assert zetas == pytest.approx([-1.0, -0.1, 0.0])
    assert modes[0].time_constant == pytest.approx(-2.0)  # growing real mode
    assert modes[2].time_constant == math.inf and not modes[2].stable


def test_as_dict_is_json_safe_and_format(block_system):
    A, labels = block_system
    modes = mode_table(np.diag([0.0, -1.0]), ["z|a", "b"]) + mode_table(A, labels)
    for m in modes:
        d = m.as_dict()
        json.dumps(d, allow_nan=False)
        assert d["participation"].keys() == set(m.state_labels)
    assert modes[0].as_dict()["time_constant"] is None  # inf for lambda = 0
    text = format_mode_table(modes)
    lines = text.splitlines()
    assert len(lines) == 2 + len(modes)
    assert lines[0].startswith("| # |")
    assert "±" in text and "z\\|a (1.00)" in text and "—" in text
    assert format_mode_table([]).count("\n") == 1
    with pytest.raises(TypeError, match="Mode"):
        format_mode_table([1])
    assert isinstance(modes[0], Mode)
    with pytest.raises(KeyError, match="nope"):
        modes[0].participation_of("nope")


@pytest.mark.parametrize(
    ("call", "exc", "name"),
    [
        (lambda: mode_table(np.ones((2, 3))), ValueError, "A"),
        (lambda: mode_table(np.array([[np.nan]])), ValueError, "A"),
        (lambda: mode_table("abc"), TypeError, "A"),
        (lambda: mode_table(control.tf([1], [1, 1])), TypeError, "A"),
        (lambda: mode_table(control.ss([[0.5]], [[1]], [[1]], 0, dt=0.1)), ValueError, "A"),
        (lambda: mode_table(np.eye(2), ["a"]), ValueError, "state_labels"),
        (lambda: mode_table(np.eye(2), ["a", "a"]), ValueError, "state_labels"),
        (lambda: mode_table(np.eye(2), "ab"), TypeError, "state_labels"),
        (lambda: mode_table(np.eye(2), n_dominant=0), ValueError, "n_dominant"),
        (lambda: mode_table(np.eye(2), n_dominant=1.5), TypeError, "n_dominant"),
        (lambda: mode_table(np.eye(2), f_min_hz=-1), ValueError, "f_min_hz"),
        (lambda: mode_table(np.eye(2), f_min_hz=2, f_max_hz=1), ValueError, "f_max_hz"),
        (lambda: mode_table(np.eye(2), sort="freq"), ValueError, "sort"),
        (lambda: electromechanical_modes([], f_range=(3, 1)), ValueError, "f_range"),
        (lambda: electromechanical_modes([], f_range=1.0), TypeError, "f_range"),
    ],
)
def test_bad_input_names_the_parameter(call, exc, name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # np.eye(2) is a repeated eigenvalue
        with pytest.raises(exc, match=name):
            call()
