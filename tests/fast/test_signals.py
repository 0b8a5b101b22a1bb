"""Subsystem signals and trajectories on the compiled model; the equilibrium on either model.

References: :func:`etadesign.ibr.subsystem_inputs` (python-control's public ``output`` of
every subsystem, swept to a fixed point over ``connect_map``), the pointwise ``rhs``, and
the closed loop's own equilibrium rule solved on the python-control system.
"""

from __future__ import annotations

import numpy as np
import pytest

from blocks.core import BlockSpec, Param
from etadesign.ibr import IBRConfig, build_closed_loop, subsystem_inputs
from etadesign.plants import thevenin_plant

from .test_compile import _closed_loop, _fused, _max_rel, _points
from .test_network_fused import _loop as network_loop
from .test_network_fused import _points as network_points


def test_signals_equal_the_public_sweep_of_the_interconnection():
    cl, fs = _closed_loop("eta"), _fused("eta")
    pts = _points(cl, 20, seed=11)
    got = np.array([fs.signals(x, u) for x, u in pts])
    ref = np.array([subsystem_inputs(cl.sys, x, u) for x, u in pts])
    assert got.shape == (20, cl.sys.connect_map.shape[0]) == (20, fs.n_signals)
    assert _max_rel(got, ref) < 1e-10


@pytest.mark.slow
def test_signals_of_the_network_loop_equal_the_public_sweep():
    cl, shared = network_loop("eta")
    fs = shared.with_params({})         # its own network solve: the shared model untouched
    pts = network_points(cl, 4, seed=3)
    got = np.array([fs.signals(x, u) for x, u in pts])
    ref = np.array([subsystem_inputs(cl.sys, x, u) for x, u in pts])
    assert _max_rel(got, ref) < 1e-9


def test_rhs_many_equals_pointwise():
    cl, fs = _closed_loop("standard"), _fused("standard")
    pts = _points(cl, 7, seed=4)
    X = np.column_stack([x for x, _ in pts])
    U = np.column_stack([u for _, u in pts])
    F = fs.rhs_many(X, U)
    np.testing.assert_array_equal(F, np.column_stack([fs.rhs(x, u) for x, u in pts]))
    cl9, shared = network_loop("eta")
    fs9 = shared.with_params({})
    pts = network_points(cl9, 5, seed=6)
    X = np.column_stack([x for x, _ in pts])
    F = fs9.rhs_many(X, np.column_stack([u for _, u in pts]))
    for k, (x, u) in enumerate(pts):     # each row's network solved to 1e-12 from its own start
        np.testing.assert_allclose(F[:, k], fs9.rhs(x, u), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("control", ["standard", "regfm_a1"])
def test_the_equilibrium_does_not_depend_on_the_engine(control):
    """Solved on the python-control system at construction, bit for bit the same whether
    the loop is compiled or not, and an equilibrium of the compiled model too."""
    source = "voltage" if control == "regfm_a1" else "current"
    plant = thevenin_plant(source=source)
    a = build_closed_loop(plant, IBRConfig(control=control))
    fs = a.fused()
    b = build_closed_loop(plant, IBRConfig(control=control))
    np.testing.assert_array_equal(a.x0, b.x0)
    assert a.residual == b.residual < 1e-9
    assert np.max(np.abs(fs.rhs(a.x0, a.u0))) < 1e-9


def test_a_block_generates_its_functions_when_first_called():
    spec = BlockSpec(name="lag1", states=("y",), inputs=("u",), outputs=("y",),
                     params=(Param("T", 0.5, "s", "time constant", low=0, low_open=True),),
                     dynamics=lambda x, u, p, m: {"y": (u.u - x.y) / p.T},
                     output=lambda x, u, p, m: {"y": x.y})
    blk = spec.build(T=0.5)
    assert blk._numeric is None and blk._trace is None        # nothing traced yet
    assert blk.dynamics(0.0, [1.0], [3.0])[0] == pytest.approx(4.0, rel=1e-15)
    assert blk._numeric is not None
    blk.set_parameters(T=0.25)                                # regenerated on the next call
    assert blk._numeric is None
    assert blk.dynamics(0.0, [1.0], [3.0])[0] == pytest.approx(8.0, rel=1e-15)
    np.testing.assert_array_equal(blk.evaluate([1.0], [3.0])[0], [8.0])
