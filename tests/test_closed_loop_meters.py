"""A closed loop without the CF meters: the all-machine system has no connection at all."""

from __future__ import annotations

import numpy as np

from etadesign.analysis.linear import linearise
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import wscc9_plant


def test_all_machine_loop_without_meters_is_the_plant_and_has_the_meters_loops_modes():
    """With ``control="none"`` and ``meters=False`` the loop is the plant alone (no
    connection: python-control would read an empty list as one empty connection).  The
    meters only observe, so the loop with them has the same equilibrium in the plant's
    states and the same eigenvalues plus the meters' own (-1/T_m, twice per bus)."""
    plant = wscc9_plant(original=True)
    bare = build_closed_loop(plant, IBRConfig(control="none"), meters=False)
    metered = build_closed_loop(plant, IBRConfig(control="none"))
    assert bare.sys.nstates == plant.nstates
    labels = list(metered.sys.state_labels)
    idx = [labels.index(s) for s in bare.sys.state_labels]
    np.testing.assert_allclose(metered.x0[idx], bare.x0, rtol=0, atol=1e-12)
    ev_bare = np.linalg.eigvals(np.asarray(linearise(bare).A))
    ev_met = np.linalg.eigvals(np.asarray(linearise(metered).A))
    extra = np.delete(np.arange(len(labels)), idx)
    assert ev_met.size == ev_bare.size + extra.size
    # every eigenvalue of the bare loop is one of the metered loop's (to rounding)
    dist = np.abs(ev_bare[:, None] - ev_met[None, :]).min(axis=1)
    assert dist.max() < 1e-8 * max(1.0, np.abs(ev_bare).max())
