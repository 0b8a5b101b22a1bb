"""Circle limiter: magnitude bound, angle, back-calculation forms (property-based)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from blocks.limiter import circle_limiter

finite = st.floats(min_value=-50, max_value=50, allow_nan=False)
imax = st.floats(min_value=0.05, max_value=10)

LIM = {}


def _lim(form):
    if form not in LIM:
        LIM[form] = circle_limiter(backcalc=form, i_max=1.0, K_wu=100.0)
    return LIM[form]


def _eval(form, i_max, u):
    blk = _lim(form)
    # the limiter is static and linear-homogeneous: scale the inputs to i_max = 1
    _, y = blk.evaluate([], np.asarray(u) / i_max)
    out = dict(zip(blk.output_labels, y, strict=True))
    return {k: (v * i_max if k != "sigma" else v) for k, v in out.items()}


@settings(max_examples=300, deadline=None)
@given(d=finite, q=finite, im=imax, ed=finite, eq=finite)
def test_circle_limiter_properties(d, q, im, ed, eq):
    out = _eval("eta", im, [d, q, ed, eq])
    mag = math.hypot(d, q)
    lim = math.hypot(out["i_lim_d"], out["i_lim_q"])
    assert lim <= im * (1 + 1e-12)
    assert lim == pytest.approx(min(mag, im), rel=1e-12, abs=1e-15)
    if mag <= im:
        assert out["sigma"] == 1.0
        assert out["i_wu_d"] == 0.0 and out["i_wu_q"] == 0.0
    if mag > 1e-9:
        # angle unchanged: cross product zero, dot product positive
        assert abs(d * out["i_lim_q"] - q * out["i_lim_d"]) <= 1e-10 * mag * max(lim, 1e-300)
        assert d * out["i_lim_d"] + q * out["i_lim_q"] > 0
    # eta back-calculation is anti-parallel to i_eta: shrinks it without turning it
    cross = ed * out["i_wu_q"] - eq * out["i_wu_d"]
    dot = ed * out["i_wu_d"] + eq * out["i_wu_q"]
    assert abs(cross) <= 1e-9 * (1 + abs(dot))
    assert dot <= 0


def test_reference_backcalc_is_parallel_to_total_reference():
    out = _eval("reference", 1.0, [3.0, 4.0])
    sigma = 1.0 / 5.0
    assert out["sigma"] == pytest.approx(sigma)
    np.testing.assert_allclose([out["i_wu_d"], out["i_wu_q"]],
                               [100.0 * (sigma - 1) * 3.0, 100.0 * (sigma - 1) * 4.0])
