"""The noisy-load study (:mod:`etadesign.studies.noise`): the load noise, one run's summary,
the pooling of seeds, the sweep task and the refusals.

The fast tests use the 9-bus eta loop with the derivative-filter estimator (the loop the
engine tests compile anyway) over short horizons; the study's PLL loops over 100 s are in
the slow test.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant, wscc9_plant
from etadesign.studies.noise import (
    EM_SETTINGS,
    NOISE_SPEEDS,
    LoadNoise,
    NoiseTask,
    available_controls,
    load_noise_spec,
    loop_stability,
    noise_study,
    pll_stability_boundary,
    pool_rows,
    run_summary,
    simulate_load_noise,
    sweep_task,
)
from etadesign.sweep.spec import SweepSpec


@cache
def _eta_loop():
    return build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))


def test_load_noise_is_five_percent_of_the_bus_5_load():
    """sigma_G = 0.05 P_5/|V_5|^2, sigma_B = 0.05 Q_5/|V_5|^2 (P_5 + jQ_5 = 1.25 + j0.5 pu),
    correlation time 1/speed; speed 0: no correlation time (the noise never moves)."""
    cl = _eta_loop()
    v5 = abs(cl.plant.operating_point.v_load)
    assert v5 == pytest.approx(0.996, abs=1e-3)              # the published power flow
    spec = load_noise_spec(cl, 20.0)
    assert spec.input_sigma["dG_load"] == pytest.approx(0.05 * 1.25 / v5 ** 2, rel=1e-12)
    assert spec.input_sigma["dB_load"] == pytest.approx(0.05 * 0.5 / v5 ** 2, rel=1e-12)
    assert spec.input_tau == pytest.approx(0.05)
    assert math.isinf(load_noise_spec(cl, 0.0).input_tau)
    with pytest.raises(ValueError, match=r"'speed' = -1"):
        load_noise_spec(cl, -1)
    th = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    with pytest.raises(ValueError, match="no load at its load input bus"):
        load_noise_spec(th, 1.0)


def test_speed_zero_is_the_equilibrium_and_its_envelope_has_no_width():
    cl = _eta_loop()
    run = simulate_load_noise(cl, LoadNoise(speed=0.0, seed=3, t_final=0.3))
    tr = run.trajectory
    assert np.all(tr.u == 0.0)
    assert np.max(np.abs(tr.x - cl.x0[:, None])) < 1e-8
    s = run_summary(cl, run)
    assert s["v2"]["m2"] < 1e-16 and s["f2_hz"]["m2"] < 1e-12
    # the estimators read the exact CF of a constant voltage: rho 0, omega omega_o
    for est in ("rho_h", "omega_h", "rho_k", "omega_k"):
        assert abs(s["errors"][est]["mean"]) < 1e-6, est
    assert s["mu"] < 1e-9


def test_a_run_is_reproducible_from_its_seed():
    cl = _eta_loop()
    run = simulate_load_noise(cl, LoadNoise(speed=20.0, seed=1, t_final=0.3))
    one = run_summary(cl, run)
    again = run_summary(cl, simulate_load_noise(cl, LoadNoise(speed=20.0, seed=1,
                                                              t_final=0.3)))
    other = run_summary(cl, simulate_load_noise(cl, LoadNoise(speed=20.0, seed=2,
                                                              t_final=0.3)))
    # the state path is the same to the bit; the outputs are evaluated with a network solve
    # that starts from the previous evaluation's solution (fused.out_many): equal to 1e-12
    np.testing.assert_array_equal(run.trajectory.x, simulate_load_noise(
        cl, LoadNoise(speed=20.0, seed=1, t_final=0.3)).trajectory.x)
    for key in ("v2", "f2_hz"):
        assert one[key] == pytest.approx(again[key], rel=1e-12)
        assert one[key]["m2"] != other[key]["m2"]
    assert one["v2"]["m2"] > 0 and one["mu"] > 0
    # the exact mu of bus 2 is the arc length of ln v_2: at least the chord from start to end
    lv = np.log(run.output("v_2_d") + 1j * run.output("v_2_q"))
    assert one["mu_ibr"] >= abs(lv[-1] - lv[0]) > 0
    assert one["integration"]["method"].endswith("/compiled")


def test_pooled_moments_equal_the_moments_of_all_samples():
    """pool_rows of per-seed moments against numpy on the concatenated samples."""
    rng = np.random.default_rng(0)
    parts = [rng.normal(m, s, n) for m, s, n in ((1.0, 0.01, 400), (1.002, 0.02, 300))]
    f = [rng.normal(60, 0.05, p.size) for p in parts]

    def mom(x):
        return {"n": x.size, "mean": float(np.mean(x)),
                "m2": float(np.sum((x - np.mean(x)) ** 2)), "min": float(np.min(x)),
                "max": float(np.max(x))}

    errs = {"n": 10, "mean": 0.5, "sq": 10 * 0.5 ** 2}
    recs = [{"params": {"noise_speed": 2.0}, "seed": i, "status": "ok", "error": None,
             "results": {"v2": mom(p), "f2_hz": mom(q), "f2_est_hz": mom(q),
                         "errors": {"rho_k": errs, "omega_k": errs}, "mu": 1.0 + i,
                         "mu_ibr": 0.5, "mu_meas": 0.8, "integration": {"wall_s": 1.0}}}
            for i, (p, q) in enumerate(zip(parts, f, strict=True))]
    recs.append({"params": {"noise_speed": 2.0}, "seed": 9, "status": "error",
                 "error": {"message": "boom"}, "results": None})
    (row,) = pool_rows("eta_pll", recs)
    allv = np.concatenate(parts)
    assert row["v2_mean"] == pytest.approx(np.mean(allv), rel=1e-12)
    assert row["v2_std"] == pytest.approx(np.std(allv), rel=1e-10)
    assert row["v2_env_high"] - row["v2_env_low"] == pytest.approx(6 * np.std(allv), rel=1e-10)
    assert row["f2_std_hz"] == pytest.approx(np.std(np.concatenate(f)), rel=1e-10)
    assert row["rho_k_err_rms"] == pytest.approx(0.5) and row["rho_h_err_rms"] is None
    assert row["mu"] == pytest.approx(1.5) and row["mu_std"] == pytest.approx(math.sqrt(0.5))
    assert (row["n_seeds"], row["n_errors"]) == (2, 1) and "boom" in row["status"]


def test_the_study_refuses_bad_input_before_any_run():
    with pytest.raises(ValueError, match="'control'"):
        noise_study(controls=["droop"])
    with pytest.raises(ValueError, match="'speeds'"):
        noise_study(speeds=[1.0, -2.0])
    with pytest.raises(ValueError, match="'speeds'"):
        noise_study(speeds=[1.0, 1.0])
    with pytest.raises(ValueError, match="'seeds'"):
        noise_study(seeds=0)
    with pytest.raises(ValueError, match="'load_bus'"):
        NoiseTask(load_bus=7)
    with pytest.raises(ValueError, match="'t_final'"):
        NoiseTask(t_final=0.0)
    with pytest.raises(ValueError, match="'dt'"):
        LoadNoise(speed=1.0, dt=0.1)
    with pytest.raises(TypeError, match="'seed'"):
        LoadNoise(speed=1.0, seed=1.5)
    with pytest.raises(ValueError, match="'settings'"):
        LoadNoise(speed=1.0, settings={"rtol": 1e-3})
    with pytest.raises(ValueError, match="noise_speed"):
        NoiseTask().check([{"params": {"K": 1.0}, "seed": 0}])


def test_sweep_task_factory():
    spec = SweepSpec(study="noise", case="wscc9", control="standard_pll",
                     options={"t_final": 10.0, "load_bus": 6}, grid={"noise_speed": (0, 20)})
    task = sweep_task(spec)
    assert (task.control, task.t_final, task.load_bus) == ("standard_pll", 10.0, 6)
    assert task.describe()["em_settings"] == dict(EM_SETTINGS)
    with pytest.raises(ValueError, match="unknown option"):
        sweep_task(SweepSpec(study="noise", options={"tf": 1.0}))
    with pytest.raises(ValueError, match="case"):
        sweep_task(SweepSpec(study="noise", case="thevenin"))
    assert {"standard_pll", "eta_pll"} <= set(available_controls())
    assert NOISE_SPEEDS[0] == 0.0 and NOISE_SPEEDS[-1] == 20.0


@pytest.mark.slow
def test_the_study_on_the_pll_loops():
    """Standard and eta with their PLLs, 20 s, speeds 0, 2, 20, two seeds, through the
    sweep runner: Standard's runs normal, every eta run and row flagged linearly unstable
    with the loop's root (+0.0697 +- 4.812j 1/s), no width at speed 0, widths growing with
    the speed."""
    res = noise_study(speeds=(0.0, 2.0, 20.0), seeds=2, controls=("standard_pll", "eta_pll"),
                      t_final=20.0)
    assert len(res.rows) == 6
    for s in (0.0, 2.0, 20.0):
        std, eta = res.row("standard_pll", s), res.row("eta_pll", s)
        assert std["status"] == "normal" and not std["linearly_unstable"]
        assert std["rightmost_eigenvalue"][0] == pytest.approx(-0.0287, abs=1e-4)
        assert eta["status"] == "linearly unstable" and eta["linearly_unstable"]
        assert eta["rightmost_eigenvalue"] == pytest.approx([0.0697, 4.812], abs=1e-3)
        assert "0.06966+4.812j" in eta["status_note"]
    assert res.stability["eta_pll"]["linearly_unstable"]
    assert not res.stability["standard_pll"]["linearly_unstable"]
    pts = [p for p in res.points if p["control"] == "eta_pll"]
    assert len(pts) == 6 and all(p["status"] == "linearly unstable" for p in pts)
    assert [b["parameter"] for b in res.boundaries] == ["omega_pll_gain", "K_eta", "K_eta"]
    for c in ("standard_pll", "eta_pll"):
        w = [res.row(c, s)["v2_std"] for s in (0.0, 2.0, 20.0)]
        assert w[0] < 1e-9 and 0 < w[1] and 0 < w[2], (c, w)
        assert res.row(c, 20.0)["f2_std_hz"] > res.row(c, 2.0)["f2_std_hz"]
    d = res.to_dict()
    assert d["rows"] == res.rows and len(d["points"]) == 12


# --------------------------------------------------------------- the eta_pll loop's stability
@cache
def _eta_pll_loop():
    return NoiseTask(control="eta_pll").model()


def _rightmost_built(cl, **config):
    """The rightmost eigenvalue of a loop built afresh on ``cl``'s plant (python-control
    route: the exact Jacobian of ``cl.sys``, not the compiled model), zero modes excluded."""
    from etadesign.analysis.linear import jacobians

    config = {"control": "eta", "estimator": "pll", **config}
    other = build_closed_loop(cl.plant, IBRConfig(**config))
    lam = np.linalg.eigvals(jacobians(other.sys, other.x0, other.u0)[0])
    lam = lam[np.abs(lam) >= 1e-3]
    return lam[np.argmax(lam.real)]


@pytest.mark.slow       # compiles the 9-bus eta_pll loop (about 18 s of CPU)
def test_the_eta_pll_loop_is_linearly_unstable_and_every_run_says_so():
    """loop_stability against numpy's eigenvalues of the exact python-control linearisation
    (1e-9 1/s); a run carries it (result, DivergenceWarning, summary); computed once."""
    from etadesign.simulate import DivergenceWarning

    cl = _eta_pll_loop()
    st = loop_stability(cl)
    ref = _rightmost_built(cl)
    assert st["rightmost"] == pytest.approx(ref, abs=1e-9)
    assert st["rightmost_eigenvalue"] == pytest.approx([0.06966, 4.8120], abs=1e-4)
    assert st["linearly_unstable"] and st["stability"] == "linearly unstable"
    assert loop_stability(cl) == st                     # the cached record
    with pytest.warns(DivergenceWarning, match="linearly unstable at t = 0"):
        run = simulate_load_noise(cl, LoadNoise(speed=20.0, seed=1, t_final=0.05))
    assert run.result.linearly_unstable and run.result.rightmost_eigenvalue == st["rightmost"]
    s = run_summary(cl, run)
    assert s["status"] == "linearly unstable" and s["linearly_unstable"]
    assert s["rightmost_eigenvalue"] == st["rightmost_eigenvalue"]
    assert "0.06966+4.812j" in s["status_text"]
    # the sweep task records the flag in the summary instead of warning per run
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", DivergenceWarning)
        rec = NoiseTask(control="eta_pll", t_final=0.05)({"params": {"noise_speed": 2.0},
                                                          "seed": 0})
    assert rec["status"] == "linearly unstable" and rec["linearly_unstable"]


@pytest.mark.slow
def test_the_omega_pll_gain_boundary_against_loops_built_at_plus_minus_one_percent():
    """The crossing of the omega-PLL gains (factor k on K_P = 0.05, K_I = 0.1 of both
    estimators): bisected on the compiled loop at run time, checked on loops built with
    estimator_params at 0.99 k (unstable) and 1.01 k (stable)."""
    cl = _eta_pll_loop()
    b = pll_stability_boundary(cl, "omega_pll_gain", (1.0, 8.0))
    assert 4.0 < b.value < 4.4 and b.stable_side == "above"
    assert abs(b.root_at[0]) < 1e-4 and b.root_low[0] == pytest.approx(0.06966, abs=1e-4)
    assert b.params["est_k.Kp_w"] == pytest.approx(0.05 * b.value, rel=1e-12)
    assert b.params["est_h.Ki_w"] == pytest.approx(0.1 * b.value, rel=1e-12)
    for f, unstable in ((0.99, True), (1.01, False)):
        k = f * b.value
        lam = _rightmost_built(cl, estimator_params={"Kp_w": 0.05 * k, "Ki_w": 0.1 * k})
        assert bool(lam.real > 0) is unstable, (f, lam)
        assert abs(lam.imag - b.root_at[1]) < 0.01
    with pytest.raises(ValueError, match="same side of the axis"):
        pll_stability_boundary(cl, "omega_pll_gain", (5.0, 8.0))
    with pytest.raises(ValueError, match="'parameter' = 'T_wo'"):
        pll_stability_boundary(cl, "T_wo")
    with pytest.raises(ValueError, match=r"'bracket\[1\]'"):
        pll_stability_boundary(cl, "K_eta", (1.0, 0.5))


def test_pool_rows_flag_an_unstable_loop():
    """An unstable loop's row: status 'linearly unstable', the root in status_note (with the
    failed runs), the stability fields; from the argument when no run finished."""
    def mom(x):
        x = np.asarray(x, dtype=float)
        return {"n": x.size, "mean": float(np.mean(x)),
                "m2": float(np.sum((x - np.mean(x)) ** 2)), "min": float(np.min(x)),
                "max": float(np.max(x))}

    stab = {"rightmost_eigenvalue": [0.0697, 4.812], "linearly_unstable": True,
            "stability": "linearly unstable",
            "stability_text": "linearly unstable at t = 0 (rightmost eigenvalue "
                              "0.0697+4.812j 1/s)"}
    res = {"v2": mom([1.0, 1.1]), "f2_hz": mom([60.0, 60.1]), "f2_est_hz": mom([60, 60.2]),
           "errors": {}, "mu": 1.0, "mu_ibr": 0.5, "mu_meas": 0.8,
           "integration": {"wall_s": 1.0}, **stab}
    recs = [{"params": {"noise_speed": 2.0}, "seed": 0, "status": "ok", "results": res},
            {"params": {"noise_speed": 2.0}, "seed": 1, "status": "error",
             "error": {"message": "boom"}, "results": None},
            {"params": {"noise_speed": 5.0}, "seed": 0, "status": "error",
             "error": {"message": "boom"}, "results": None}]
    r2, r5 = pool_rows("eta_pll", recs, stab)
    for r in (r2, r5):
        assert r["status"] == "linearly unstable" and r["linearly_unstable"]
        assert r["rightmost_eigenvalue"] == [0.0697, 4.812]
        assert "0.0697+4.812j" in r["status_note"] and "boom" in r["status_note"]
    assert r2["v2_std"] == pytest.approx(0.05)           # kept as data, flagged
    stable = dict(stab, rightmost_eigenvalue=[-0.02, 0.0], linearly_unstable=False,
                  stability="stable", stability_text="linearly stable")
    (row,) = pool_rows("standard_pll", [dict(recs[0], results={**res, **stable})])
    assert row["status"] == "normal" and "status_note" not in row


@pytest.mark.slow
def test_the_k_eta_boundaries_against_loops_built_at_plus_minus_one_percent():
    """With the method's PLL gains the loop is stable for K_eta below the lower crossing and
    above the upper one; each checked on loops built with IBRConfig(eta={"K_eta": ...})."""
    cl = _eta_pll_loop()
    for bracket, side, lo, hi in (((0.05, 1.0), "below", 0.05, 0.06),
                                  ((1.0, 10.0), "above", 6.4, 6.8)):
        b = pll_stability_boundary(cl, "K_eta", bracket)
        assert b.stable_side == side and lo < b.value < hi, b
        for f in (0.99, 1.01):
            lam = _rightmost_built(cl, eta={"K_eta": f * b.value})
            stable = (f < 1) == (side == "below")
            assert bool(lam.real < 0) is stable, (b.value, f, lam)


def test_a_stable_loop_s_run_carries_its_root():
    """The 9-bus eta loop with the derivative filter (stable, -0.0193 +- 4.780j 1/s against
    the python-control linearisation to 1e-9): its run, summary and rows say 'stable'."""
    cl = _eta_loop()
    st = loop_stability(cl)
    assert st["rightmost"] == pytest.approx(_rightmost_built(cl, estimator="filter"),
                                            abs=1e-9)
    assert st["rightmost_eigenvalue"] == pytest.approx([-0.01931, 4.7798], abs=1e-4)
    assert not st["linearly_unstable"] and st["stability"] == "stable"
    run = simulate_load_noise(cl, LoadNoise(speed=20.0, seed=1, t_final=0.05))
    assert run.result.rightmost_eigenvalue == st["rightmost"]
    assert not run.result.linearly_unstable
    s = run_summary(cl, run)
    assert s["status"] == "normal" and s["stability"] == "stable"
    assert s["rightmost_eigenvalue"] == st["rightmost_eigenvalue"]
    off = simulate_load_noise(cl, LoadNoise(speed=20.0, seed=1, t_final=0.05),
                              check_stability=False)
    assert math.isnan(off.result.rightmost_eigenvalue.real)
    assert run_summary(cl, off)["rightmost_eigenvalue"] == st["rightmost_eigenvalue"]


def test_the_k_eta_crossing_of_the_thevenin_eta_pll_loop():
    """pll_stability_boundary on a small loop (the Thevenin eta loop with its PLLs, unstable
    at K_eta = 1: +0.223 +- 5.92j 1/s): the crossing in K_eta, checked on loops built with
    IBRConfig(eta={"K_eta": ...}) at -1 % (stable) and +1 % (unstable)."""
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta", estimator="pll"))
    assert loop_stability(cl)["rightmost_eigenvalue"] == pytest.approx([0.2229, 5.9244],
                                                                       abs=1e-4)
    b = pll_stability_boundary(cl, "K_eta", (0.05, 0.1))
    assert b.stable_side == "below" and 0.05 < b.value < 0.1 and abs(b.root_at[0]) < 1e-4
    for f, stable in ((0.99, True), (1.01, False)):
        lam = _rightmost_built(cl, eta={"K_eta": f * b.value})
        assert bool(lam.real < 0) is stable, (f, lam)
        assert abs(lam.imag - b.root_at[1]) < 0.05
    with pytest.raises(ValueError, match="same side of the axis"):
        pll_stability_boundary(cl, "K_eta", (0.2, 1.0))
    with pytest.raises(ValueError, match="'parameter' = 'T_wo'"):
        pll_stability_boundary(cl, "T_wo")
    with pytest.raises(ValueError, match=r"'bracket\[1\]'"):
        pll_stability_boundary(cl, "K_eta", (1.0, 0.5))
