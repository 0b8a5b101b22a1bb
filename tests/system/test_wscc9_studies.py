"""The method's 9-bus studies: orderings the physics implies, identities, determinism."""

import numpy as np
import pytest

from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import wscc9_plant
from etadesign.scenario import LoadStep, Scenario
from etadesign.simulate import simulate
from etadesign.studies import PAPER_TABLES, paper_comparison, wscc9_study


@pytest.fixture(scope="module")
def load_step():
    return wscc9_study("load_step", t_final=5.0)


def test_load_step_ordering(load_step):
    s = {x.control: x for x in load_step.summaries}
    for var in ("mu_meas", "mu", "mu_meas_h", "mu_h"):
        print(var, {c: round(x.ratios[var], 4) for c, x in s.items()})
        assert getattr(s["eta"], var) < getattr(s["regfm_a1"], var) < getattr(s["standard"], var)
    nadirs = {c: x.nadir_hz for c, x in s.items()}
    print("nadir (Hz)", nadirs)
    assert abs(nadirs["eta"]) == min(abs(v) for v in nadirs.values())


def test_paper_comparison_rows(load_step):
    rows = paper_comparison([load_step])
    published = [(q, c) for (st, q), tab in PAPER_TABLES.items() if st == "load_step" for c in tab]
    assert len(rows) == 2 * len(published)
    for r in rows:
        assert set(r) == {"study", "quantity", "control", "variant", "paper", "toolkit",
                          "ratio", "note", "status", "normal"}
        assert r["status"] == "normal" and r["normal"]      # every run of the load step
        assert r["ratio"] == pytest.approx(r["toolkit"] / r["paper"])
        assert (0.5 <= r["ratio"] <= 2) or r["note"]


def test_zero_gain_eta_reproduces_standard():
    sc = Scenario(events=(LoadStep(t=0.5, dP=0.504),), t_final=1.5)
    std = simulate(build_closed_loop(wscc9_plant(), IBRConfig(control="standard")), sc)
    eta0 = simulate(build_closed_loop(wscc9_plant(), IBRConfig(control="eta",
                                                               eta={"K_eta": 0.0})), sc)
    common = [n for n in std.output_labels if n in eta0.output_labels]
    a = np.array([std.outputs[std.output_labels.index(n)] for n in common])
    b = np.array([eta0.outputs[eta0.output_labels.index(n)] for n in common])
    assert np.max(np.abs(a - b)) < 1e-6 * max(1.0, np.max(np.abs(a)))


def test_results_are_deterministic():
    sc = Scenario(events=(LoadStep(t=0.2, dP=0.504),), t_final=0.6)
    runs = [simulate(build_closed_loop(wscc9_plant(), IBRConfig(control="eta")), sc)
            for _ in range(2)]
    np.testing.assert_array_equal(runs[0].outputs, runs[1].outputs)


def test_reserve_of_limit_matches_the_method():
    from etadesign.studies import reserve_of_limit
    assert reserve_of_limit(1.9)["reserve_paper"] == pytest.approx(0.14, abs=0.005)
    assert reserve_of_limit(2.4)["reserve_paper"] == pytest.approx(0.32, abs=0.005)
    with pytest.raises(ValueError, match="i_max"):
        reserve_of_limit(0.0)


def test_current_limit_holds_and_eta_integrator_does_not_wind_up():
    """i_max = 1.9 pu, K_wu = 100 on the load step.

    Bound: with T_d = T_q the inner loop is a convex average of the limited
    reference, so |i| <= i_max exactly (up to the solver tolerance, 1e-6 here).
    No wind-up: |i_eta| stays bounded and the reference returns inside the
    circle once the demand falls.
    """
    from etadesign.studies import current_limit_study
    study = current_limit_study((1.9,), t_final=4.0)
    row = study["rows"][0]
    print(row)
    assert row["time_limited_s"] > 0.1              # the limit is reached
    assert row["max_current_pu"] <= 1.9 + 1e-6
    assert row["max_i_eta_pu"] < 2.0                # bounded (it is ~0.6 pu unlimited)


def test_eta_estimator_sensitivity(load_step):
    """The filter row is the base study.  With the SRF-PLL estimator and the default gains
    the 9-bus eta loop is linearly unstable at its equilibrium (rightmost eigenvalue
    +0.0697 +- 4.812j 1/s, a 0.77 Hz mode; the eigenvalue of the loop's Jacobian, to 1e-3):
    the row says so and withholds its ratios."""
    from etadesign.studies import eta_estimator_sensitivity

    rows = {r["estimator"]: r for r in eta_estimator_sensitivity(t_final=5.0)}
    base = {x.control: x for x in load_step.summaries}["eta"].ratios
    f, p = rows["filter"], rows["pll"]
    assert f["normal"] and f["status"] == "normal" and f["rightmost_eigenvalue"] is None
    assert f["mu_2_ratio_meas"] == pytest.approx(base["mu_meas_h"], rel=1e-6)
    assert f["mu_ratio_meas"] == pytest.approx(base["mu_meas"], rel=1e-6)
    assert all(0 < f[k] < 1 for k in f if k.startswith("mu_"))
    assert not p["normal"] and p["status"] == "linearly unstable"
    # the run's warning is kept in its row, not shown
    assert f["simulation_warnings"] == []
    assert any("linearly unstable" in m for m in p["simulation_warnings"])
    assert (p["status_standard"], p["status_eta"]) == ("normal", "linearly unstable")
    re_, im_ = p["rightmost_eigenvalue"]
    assert re_ == pytest.approx(0.0697, abs=1e-3) and abs(im_) == pytest.approx(4.812, abs=1e-3)
    assert p["mode_hz"] == pytest.approx(0.766, abs=1e-3)
    assert all(np.isnan(p[k]) for k in p if k.startswith("mu_"))          # withheld
    assert "unstable: +0.0697±4.812j 1/s" in p["status_note"]
