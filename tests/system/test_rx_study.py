"""The 9-bus R/X study: the modified case, the plant option, and the load step per ratio."""

import math

import numpy as np
import pytest

from etadesign.cases import wscc9
from etadesign.network import PowerFlowError, is_transformer, with_line_rx
from etadesign.plants import wscc9_plant
from etadesign.report import rx_section
from etadesign.studies import power_flow_summary, rx_label, rx_study

RATIOS = (10.0, 2.0, 1.0, 0.5)


@pytest.mark.parametrize("original", [False, True])
@pytest.mark.parametrize("rho", RATIOS)
def test_lines_keep_abs_z_and_take_the_ratio(rho, original):
    case = wscc9(original=original)
    mod = with_line_rx(case, rho)
    assert len(mod.branches) == len(case.branches)
    n_lines = 0
    for a, b in zip(case.branches, mod.branches, strict=True):
        assert (a.from_bus, a.to_bus, a.b_half, a.tap, a.phase_deg, a.name) == \
            (b.from_bus, b.to_bus, b.b_half, b.tap, b.phase_deg, b.name)
        if is_transformer(case, a):
            assert b == a                               # pure reactances, kept
            continue
        n_lines += 1
        assert abs(math.hypot(b.r, b.x) - math.hypot(a.r, a.x)) < 1e-12
        assert b.x / b.r == pytest.approx(rho, rel=1e-12)
        assert b.x > 0
    assert n_lines == 6
    assert (mod.buses, mod.loads, mod.generators) == (case.buses, case.loads, case.generators)


def test_transformers_change_only_on_request():
    case = wscc9()
    mod = with_line_rx(case, 1.0, transformers=True)
    for a, b in zip(case.branches, mod.branches, strict=True):
        assert abs(math.hypot(b.r, b.x) - math.hypot(a.r, a.x)) < 1e-12
        assert b.x / b.r == pytest.approx(1.0, rel=1e-12)
    assert [is_transformer(case, b) for b in case.branches].count(True) == 3


def test_base_reproduces_the_case_exactly():
    case = wscc9()
    assert with_line_rx(case, "base") is case
    ref, base = wscc9_plant(), wscc9_plant(x_over_r="base")
    assert base.case == ref.case == case
    np.testing.assert_array_equal(base.x0, ref.x0)
    np.testing.assert_array_equal(base.u0, ref.u0)
    assert (base.ybus != ref.ybus).nnz == 0
    for i in (0, 1):                                    # right-hand side and outputs
        np.testing.assert_array_equal(base.evaluate(base.x0)[i], ref.evaluate(ref.x0)[i])


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf"), "X>>R", True, None])
def test_bad_ratio_rejected(bad):
    with pytest.raises(ValueError, match=r"with_line_rx: parameter 'x_over_r' = .*\(0, inf\)"):
        with_line_rx(wscc9(), bad)
    if bad is not None:                                 # None: the plant's own data
        with pytest.raises(ValueError, match=r"wscc9_plant: parameter 'x_over_r'"):
            wscc9_plant(x_over_r=bad)
    with pytest.raises(ValueError, match=r"rx_study: parameter 'x_over_r'"):
        rx_study(("base", bad))


def test_modified_plant_is_an_equilibrium_and_deterministic():
    """The plant is initialised from the re-solved power flow: dx/dt = 0 at x0."""
    a, b = wscc9_plant(x_over_r=1.0), wscc9_plant(x_over_r=1.0)
    assert "X/R = 1" in a.case.name
    assert a.residual < 1e-9
    np.testing.assert_array_equal(a.x0, b.x0)
    assert not np.array_equal(a.x0, wscc9_plant().x0)  # the operating point moved


def test_power_flow_losses_grow_as_x_over_r_falls():
    """At fixed |Z|, R = |Z|/sqrt(1 + (X/R)^2) grows as X/R falls, and so do the I^2 R
    losses; the slack supplies them: P_G1 + P_IBR + P_G3 = P_load + losses."""
    rows = [power_flow_summary(r) for r in ("base", 2.0, 1.0)]
    losses = [r["losses_pu"] for r in rows]
    print(rows)
    assert losses[0] < losses[1] < losses[2]
    for r in rows:
        assert r["slack_p_pu"] + 1.63 + 0.85 == pytest.approx(3.15 + r["losses_pu"], abs=1e-8)


def test_power_flow_failure_names_the_ratio(monkeypatch):
    import etadesign.plants.network as net

    def fail(case, tol):
        raise PowerFlowError("no convergence", 30, 1.0)

    monkeypatch.setattr(net, "solve_power_flow", fail)
    with pytest.raises(PowerFlowError, match="lines X/R = 1"):
        wscc9_plant(x_over_r=1.0)


def test_power_flow_summary_failure_names_the_ratio(monkeypatch):
    import etadesign.studies.rx as mod

    def fail(case):
        raise PowerFlowError("no convergence", 30, 1.0)

    monkeypatch.setattr(mod, "solve_power_flow", fail)
    with pytest.raises(PowerFlowError, match=r"X/R = 0\.5.*x_over_r = 0\.5.*no convergence"):
        power_flow_summary(0.5)


@pytest.mark.parametrize("ratios", [(), ("base", "base"), (1.0, 1)])
def test_empty_or_repeated_ratios_rejected(ratios):
    with pytest.raises(ValueError, match="rx_study: parameter 'ratios'"):
        rx_study(ratios)


def test_labels():
    assert [rx_label(r) for r in ("base", 2.0, 1.0, 0.5)] == \
        ["X ≫ R (base)", "X = 2R", "X = R", "X/R = 0.5"]


@pytest.fixture(scope="module")
def short():
    return rx_study(("base", 1.0), ("standard", "eta"), t_final=6.0, t_mu=5.0)


def test_eta_keeps_its_advantage_at_x_equal_r(short):
    """eta-control holds the bus-2 complex frequency through the known admittance of
    transformer 2-7, which the line change leaves alone: its mu stays below Standard's
    for every variant, and its bus-2 voltage and frequency deviations after the step
    stay below Standard's, at X = R as in the base case."""
    for ratio in short.ratios:
        std, eta = short.row(ratio, "standard"), short.row(ratio, "eta")
        print(ratio, {k: round(v, 5) for k, v in eta.items() if isinstance(v, float)})
        for k in ("mu_2", "mu", "mu_meas_2", "mu_meas"):
            assert std[f"{k}_ratio"] == 1.0
            assert eta[f"{k}_ratio"] == pytest.approx(eta[k] / std[k])
            assert eta[f"{k}_ratio"] < 1
        assert eta["max_dv_2_pu"] < std["max_dv_2_pu"]
        assert eta["max_df_2_hz"] < std["max_df_2_hz"]
        assert abs(eta["nadir_hz"]) < abs(std["nadir_hz"])


def test_short_study_structure(short):
    assert short.ratios == ("base", 1.0)
    assert set(short.results) == {"base", 1.0}
    assert [(r["x_over_r"], r["control"]) for r in short.rows] == \
        [("base", "standard"), ("base", "eta"), (1.0, "standard"), (1.0, "eta")]
    assert set(short.power_flow) == {"base", "1"}
    assert short.t_mu == 5.0
    assert all(r["status"] == "normal" and r["normal"] and r["status_note"] == ""
               for r in short.rows)
    # each run starts from its own re-solved power flow (the IBR's Q moves with X/R)
    for ratio, key in (("base", "base"), (1.0, "1")):
        for c in ("standard", "eta"):
            r = short.results[ratio].responses[c]
            q0 = r.outputs[r.output_labels.index("Q")][0]
            assert q0 == pytest.approx(short.power_flow[key]["ibr_q_pu"], abs=1e-6)
    assert short.power_flow["1"]["ibr_q_pu"] < short.power_flow["base"]["ibr_q_pu"] - 0.1


def test_base_result_reused(short):
    again = rx_study(("base",), ("standard", "eta"), t_final=6.0,
                     base=short.results["base"])
    assert again.results["base"] is short.results["base"]
    assert again.rows == short.rows[:2]


@pytest.mark.slow
def test_full_rx_study_ordering(tmp_path):
    """30 s, every control and the method's three ratios (minutes; -m slow)."""
    data, md, figs = rx_section(tmp_path, t_final=30.0, progress=False)
    assert {r["x_over_r"] for r in data["rows"]} == {"base", "2", "1"}
    for ratio in data["ratios"]:
        by = {r["control"]: r for r in data["rows"] if r["x_over_r"] == ratio}
        for k in ("mu_meas_2", "mu_meas", "mu_2", "mu"):
            assert by["eta"][k] < by["regfm_a1"][k] < by["standard"][k]
        assert by["eta"]["mu_meas_2_ratio"] < 0.1
    for name in figs:
        assert (tmp_path / name).stat().st_size > 0
    assert any(line.startswith("| X = R | η-control") for line in md)
