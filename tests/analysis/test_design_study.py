"""The design study's margins table and delay-gain map: one placement, one verdict.

* A delay on the eta current equals the map's ``aligned`` placement (the law, its wash-out
  and integrator are linear): the two delayed models have the same rightmost root.
* Every (K, tau) shared by the margins table and the map: stable in the table iff
  K < K*(tau) in the map.
* A v_k-only delay keeps the law's cancellation when the admittance is estimated or the
  branch current is computed from the voltages: those placements equal ``aligned``
  (``reduced_law`` exactly, ``estimated_admittance`` to the regularisation
  delta^2/|v_h - v_k|^2 ~ 1e-4 of the admittance estimate), unlike ``remote``.
* The swing mode that the aligned 50 ms / K = 0.2 point destabilises moves left by D/(4H)
  with the grid's damping D (the swing equation 2H d(omega)/dt = ... - D (omega - 1)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from etadesign.analysis.delay_gain import gain_family, rightmost_root, stable_gain_limit
from etadesign.analysis.linear import delayed_model
from etadesign.studies import (
    MAP_PLACEMENTS,
    damping_sweep,
    delay_gain_maps,
    eta_loop_factory,
    margins_table,
    with_computed_branch_current,
    wscc9_plant_with_damping,
)

TAU = 0.05


def _family(name: str):
    pl = MAP_PLACEMENTS[name]
    return gain_family(eta_loop_factory(law=pl.law), list(pl.signals),
                       destinations=None if pl.destinations is None else list(pl.destinations))


@pytest.fixture(scope="module")
def aligned():
    return _family("aligned")


@pytest.mark.slow
def test_unstable_row_of_the_margins_table_has_no_margins(aligned):
    """Thevenin, K = 0.2, 50 ms: unstable (root 0.228 + j4.0), no PM/GM/DM printed."""
    (row,) = margins_table(eta_loop_factory(), (0.2,), (TAU,))
    assert row["placement"] == "aligned" and row["closed_loop_stable"] is False
    for key in ("gain_margin", "gain_margin_db", "phase_margin_deg", "delay_margin_s",
                "delay_margin_at_crossover_s", "gain_crossover_rad_s", "stability_margin"):
        assert row[key] is None, key
    # the loop opened at the eta current, delayed, has the aligned family's spectrum
    r = rightmost_root(*aligned.at(0.2), TAU)
    assert row["rightmost_root"] == pytest.approx([r.real, r.imag], rel=1e-6)
    assert r.real == pytest.approx(0.228, abs=1e-3) and abs(r.imag) == pytest.approx(4.0, abs=0.01)


@pytest.mark.slow
def test_margins_table_and_map_agree_on_every_shared_point():
    make = eta_loop_factory()
    rows = margins_table(make, (0.2, 1.0), (0.0, TAU))
    maps = delay_gain_maps((0.0, TAU), ("aligned",), rtol=1e-3)["aligned"]
    k_star = dict(zip(maps["tau_s"], maps["k_eta_limit"], strict=True))
    for r in rows:
        assert r["placement"] == "aligned"
        ks = k_star[r["tau_s"]]
        assert r["closed_loop_stable"] == (r["k_eta"] < (math.inf if ks is None else ks)), r
    by = {(r["k_eta"], r["tau_s"]): r for r in rows}
    # the delay margin shown at K = 1, tau = 0 is where the exact delayed loop loses stability
    m = by[(1.0, 0.0)]
    assert m["delay_margin_at_crossover_s"] == pytest.approx(
        math.radians(m["phase_margin_deg"]) / m["gain_crossover_rad_s"], rel=1e-9)
    ol_fam = _family("aligned")
    dm = m["delay_margin_s"]
    assert rightmost_root(*ol_fam.at(1.0), 0.97 * dm).real < 0
    assert rightmost_root(*ol_fam.at(1.0), 1.03 * dm).real > 0


@pytest.mark.slow
def test_v_k_delay_keeps_the_cancellation_with_estimated_admittance_or_computed_current(aligned):
    r_al = rightmost_root(*aligned.at(0.2), TAU)
    r_red = rightmost_root(*_family("reduced_law").at(0.2), TAU)
    r_est = rightmost_root(*_family("estimated_admittance").at(0.2), TAU)
    r_rem = rightmost_root(*_family("remote").at(0.2), TAU)
    assert abs(r_red - r_al) < 1e-8 * abs(r_al)
    assert abs(r_est - r_al) < 1e-3 * abs(r_al)
    assert r_rem.real > 100 * r_al.real                  # the broken cancellation: 47 + j91


@pytest.mark.slow
def test_estimated_admittance_v_k_delay_has_the_aligned_gain_limit(aligned):
    """K*(50 ms) of the two placements within 1e-3 (bisection to 1e-4)."""
    k_al = stable_gain_limit(aligned, TAU, k_max=0.1, n_scan=4, rtol=1e-4)
    k_est = stable_gain_limit(_family("estimated_admittance"), TAU, k_max=0.1, n_scan=4,
                              rtol=1e-4)
    assert 0.03 < k_al < 0.06
    assert k_est == pytest.approx(k_al, rel=1e-3)


#: K*(tau) of the Thevenin study at tau = 0, 2, 5, 10, 20, 50, 100 ms (None: stable up to
#: the k_max = 5 searched), computed with the full collocation of the generator before it
#: was reduced to the delayed signals' history; the map brackets K* to rtol = 1e-2.
THEVENIN_K_STAR = {
    "remote": [None, 0.4928, 0.2748, 0.1746, 0.002021, 1.471e-4, 4.623e-5],
    "aligned": [None, 0.7350, 0.2512, 0.1396, 0.08289, 0.04267, 0.02583],
}


@pytest.mark.slow
def test_thevenin_delay_gain_map_equals_the_full_generator_one():
    maps = delay_gain_maps((0.0, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1), tuple(THEVENIN_K_STAR))
    for name, ref in THEVENIN_K_STAR.items():
        for k, r in zip(maps[name]["k_eta_limit"], ref, strict=True):
            assert (k is None) == (r is None), (name, k, r)
            if r is not None:
                assert k == pytest.approx(r, rel=1e-2), (name, k, r)


def test_computed_branch_current_keeps_the_equilibrium_and_reduces_the_law():
    cl = eta_loop_factory()(1.0)
    red = with_computed_branch_current(cl)
    assert red.residual < 1e-9 and list(red.sys.state_labels) == list(cl.sys.state_labels)
    # the law sees no v_h: its row of the opened loop at v_h is zero
    dm = delayed_model(red, ["plant.v_h_d", "plant.v_h_q"], 0.0,
                       destinations=["ihk.v_h_d", "ihk.v_h_q", "eta.v_h_d", "eta.v_h_q"])
    w = [red.sys.state_labels.index(f"eta_w_{a}") for a in "dq"]
    assert np.max(np.abs(dm.A1[w])) < 1e-6 * max(1.0, np.max(np.abs(dm.A0)))


def test_thevenin_swing_growth_falls_by_d_over_4h():
    """Aligned 50 ms, K = 0.2: growth 0.228 1/s at D = 0, slope -1/(4H), stable at D = 30."""
    rows = damping_sweep([0.0, 10.0, 30.0])
    g0, g10 = rows[0]["growth_rate_1_s"], rows[1]["growth_rate_1_s"]
    assert g0 > 0 and not rows[0]["stable"]
    assert (g10 - g0) / 10.0 == pytest.approx(-1 / (4 * 26.65), rel=0.02)
    assert rows[2]["stable"] and rows[2]["growth_rate_1_s"] < 0
    with pytest.raises(ValueError, match="'dampings'"):
        damping_sweep([-1.0])
    with pytest.raises(ValueError, match="'plant'"):
        damping_sweep([0.0], plant="ieee14")


@pytest.mark.slow
def test_wscc9_aligned_verdict_changes_sign_with_machine_damping():
    """9-bus, aligned 50 ms, K = 0.2: growth 0.134 1/s without damping, the sign change
    between D = 8 and 10 pu on 100 MVA (0.021 and -0.007 1/s)."""
    rows = damping_sweep([0.0, 8.0, 10.0], plant="wscc9")
    assert rows[0]["growth_rate_1_s"] == pytest.approx(0.134, abs=0.005)
    assert not rows[0]["stable"] and not rows[1]["stable"] and rows[2]["stable"]


@pytest.mark.slow
def test_damped_wscc9_plant_at_d0_is_the_study_plant():
    from etadesign.plants import wscc9_plant

    a, b = wscc9_plant(), wscc9_plant_with_damping(0.0)
    assert np.allclose(a.x0, b.x0, rtol=0, atol=1e-12)
    for fa, fb in zip(a.evaluate(a.x0), b.evaluate(b.x0), strict=True):
        assert np.allclose(fa, fb, rtol=0, atol=1e-12)
