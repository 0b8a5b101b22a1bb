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
    noise_study,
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
    sweep runner: every run normal, no width at speed 0, widths growing with the speed."""
    res = noise_study(speeds=(0.0, 2.0, 20.0), seeds=2, controls=("standard_pll", "eta_pll"),
                      t_final=20.0)
    assert len(res.rows) == 6 and all(r["status"] == "normal" for r in res.rows)
    for c in ("standard_pll", "eta_pll"):
        w = [res.row(c, s)["v2_std"] for s in (0.0, 2.0, 20.0)]
        assert w[0] < 1e-9 and 0 < w[1] and 0 < w[2], (c, w)
        assert res.row(c, 20.0)["f2_std_hz"] > res.row(c, 2.0)["f2_std_hz"]
    d = res.to_dict()
    assert d["rows"] == res.rows and len(d["points"]) == 12
