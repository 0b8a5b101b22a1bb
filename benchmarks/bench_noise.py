"""Benchmark: the 100 s, 1 ms stochastic 9-bus run on the compiled Euler-Maruyama loop.

Cases (WSCC 9-bus, eta-control, from its equilibrium, seed 1):

* ``wscc9_eta_stochastic_100s``: the engine benchmark's case
  (``benchmarks/bench_engines.py``): OU noise on ``dG_load``, ``dB_load`` (sigma 0.02 /
  0.01 pu, tau 0.5 s), CF derivative-filter estimator;
* ``wscc9_eta_pll_load_noise_20``: the noise study's run at its fastest noise speed
  (:mod:`etadesign.stochastic`: 5 % of the bus-5 load, 20 1/s), PLL estimators.

Configurations of the same loop, path and seed:

* ``tight``: backward Euler in the drift (theta = 1), its Jacobian at every step, network
  to 1e-12 pu, no prediction (the linearly implicit scheme with its exact Jacobian);
* ``before``: the previous settings (theta = 1, Jacobian every 10 steps, 1e-12 pu, no
  prediction);
* ``after``: :data:`etadesign.studies.noise.EM_SETTINGS` (theta = 1/2, every 50 steps,
  1e-9 pu, the network solve started from the first-order prediction of z);
  ``after_theta1`` the same with theta = 1.

Accuracy rows (``--accuracy``, the study's case): the same OU path sampled exactly at 1,
0.5 and 0.25 ms (two steps of h/2 aggregated into one of h: ``eps_h = (a eps_1 + eps_2) /
sqrt(1 + a^2)`` with ``a = exp(-alpha h/2)``), integrated with theta = 1 and 1/2 and the
Jacobian every 1, 10, 50 steps: the standard deviations of |v_2| and f_2 relative to the
0.25 ms, theta = 1/2 run (pointwise the runs part after a few seconds: the phase of the
barely damped electromechanical mode drifts).

Each row: the median wall and CPU time of ``--repeats`` runs of
:func:`etadesign.fast.integrate.euler_maruyama` (outputs of the stored steps included,
every 10th step stored), the network iterations per step, the Jacobian refreshes, and the
difference from ``tight`` of the same case: largest state difference, largest output
difference (each output scaled by max(1, its peak)), the largest difference of |v_2| over the
first 2 s (after a few seconds the runs part: the phase of the barely damped electromechanical
mode drifts), and the relative change of the standard deviations of |v_2| and of the bus-2
frequency (10 ms meter) over the run.

Usage::

    python benchmarks/bench_noise.py [--repeats N] [--t-final S] [--accuracy] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from typing import Any

import numpy as np

from etadesign.fast.compiled_em import run_compiled_em
from etadesign.fast.integrate import NoiseSpec, euler_maruyama
from etadesign.fast.ou import ou_coefficients
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import wscc9_plant
from etadesign.studies.noise import DT, EM_SETTINGS, NoiseTask, load_noise_spec

CONFIGS: dict[str, dict[str, Any]] = {
    "tight": {"theta": 1.0, "jac_every": 1, "network_tol": 1e-12, "predict": False},
    "before": {"theta": 1.0, "jac_every": 10, "network_tol": 1e-12, "predict": False},
    "after_theta1": {**EM_SETTINGS, "theta": 1.0},
    "after": dict(EM_SETTINGS),
}
CASES = ("wscc9_eta_stochastic_100s", "wscc9_eta_pll_load_noise_20")
SEED = 1


def case_loop(case: str) -> tuple[Any, NoiseSpec]:
    """The closed loop and the excitation of a case."""
    if case == "wscc9_eta_stochastic_100s":
        cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))
        return cl, NoiseSpec(u_mean=cl.u0, input_sigma={"dG_load": 0.02, "dB_load": 0.01},
                             input_tau=0.5)
    cl = NoiseTask(control="eta_pll").build()
    return cl, load_noise_spec(cl, 20.0)


def one_run(cl: Any, spec: NoiseSpec, n: int, config: dict[str, Any]) -> dict[str, Any]:
    fs = cl.fused()
    w0, c0 = time.perf_counter(), time.process_time()
    tr = euler_maruyama(fs, cl.x0, spec, DT, n, seed=SEED, save_every=10, **config)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    if not tr.stats.success:
        raise RuntimeError(f"stochastic run failed: {tr.stats.message}")
    return {"wall_s": wall, "cpu_s": cpu, "tr": tr}


def _v2(tr: Any) -> np.ndarray:
    return np.hypot(tr.output("v_2_d"), tr.output("v_2_q"))


def _stats(tr: Any) -> dict[str, float]:
    v2 = _v2(tr)
    f2 = tr.output("omega_meas_2") / (2 * np.pi)
    return {"std_v2_pu": float(np.std(v2)), "std_f2_hz": float(np.std(f2))}


def bench(repeats: int, t_final: float) -> list[dict[str, Any]]:
    rows = []
    n = int(round(t_final / DT))
    for case in CASES:
        cl, spec = case_loop(case)
        fs = cl.fused()
        euler_maruyama(fs, cl.x0, spec, DT, 50, seed=SEED)        # kernels loaded
        ref = None
        for name, config in CONFIGS.items():
            runs = [one_run(cl, spec, n, config) for _ in range(1 if name == "tight"
                                                                 else repeats)]
            tr = runs[-1]["tr"]
            if ref is None:
                ref = tr
            st, st_ref = _stats(tr), _stats(ref)
            scale = np.maximum(1.0, np.max(np.abs(ref.y), axis=1, keepdims=True))
            row = {"case": case, "config": name, **config, "t_final_s": t_final, "dt_s": DT,
                   "seed": SEED, "repeats": len(runs),
                   "wall_s_median": statistics.median(r["wall_s"] for r in runs),
                   "wall_s_all": [r["wall_s"] for r in runs],
                   "cpu_s_median": statistics.median(r["cpu_s"] for r in runs),
                   "network_iterations_per_step": tr.stats.n_newton / n,
                   "jac_evals": tr.stats.n_jac,
                   "max_abs_state_diff_vs_tight": float(np.max(np.abs(tr.x - ref.x))),
                   "max_output_diff_vs_tight": float(np.max(np.abs(tr.y - ref.y) / scale)),
                   "max_v2_diff_first_2s_vs_tight": float(np.max(np.abs(
                       _v2(tr)[tr.t <= 2.0] - _v2(ref)[ref.t <= 2.0]))),
                   **st,
                   "std_v2_rel_change_vs_tight": st["std_v2_pu"] / st_ref["std_v2_pu"] - 1,
                   "std_f2_rel_change_vs_tight": st["std_f2_hz"] / st_ref["std_f2_hz"] - 1}
            rows.append(row)
            print(f"{case:30s} {name:7s} wall {row['wall_s_median']:.3f} s  cpu "
                  f"{row['cpu_s_median']:.3f} s  it/step "
                  f"{row['network_iterations_per_step']:.2f}  dx "
                  f"{row['max_abs_state_diff_vs_tight']:.2e}  d|v2|(2 s) "
                  f"{row['max_v2_diff_first_2s_vs_tight']:.1e}  dstd(v2) "
                  f"{row['std_v2_rel_change_vs_tight']:+.1e}  dstd(f2) "
                  f"{row['std_f2_rel_change_vs_tight']:+.1e}", flush=True)
    return rows


def accuracy(t_final: float, speed: float = 20.0) -> list[dict[str, Any]]:
    """Statistics of one OU path at 1, 0.5, 0.25 ms, theta 1 and 1/2 (module docstring)."""
    cl = NoiseTask(control="eta_pll").build()
    fs = cl.fused()
    spec = load_noise_spec(cl, speed)
    sig = np.array([spec.input_sigma["dG_load"], spec.input_sigma["dB_load"]])
    h_fine = DT / 4
    rng = np.random.default_rng(SEED)
    levels = {h_fine: rng.standard_normal((int(round(t_final / h_fine)), 2))}
    e, h = levels[h_fine], h_fine
    while h < DT * (1 - 1e-9):
        a = float(np.exp(-speed * h))
        e = (a * e[0::2] + e[1::2]) / np.sqrt(1 + a * a)
        h *= 2
        levels[round(h, 12)] = e
    idx = np.array([fs.index("dG_load", "input"), fs.index("dB_load", "input")])
    out, ref = [], None
    for h, theta, je in ((h_fine, 0.5, 10), (h_fine, 1.0, 10), (2 * h_fine, 0.5, 10),
                         (2 * h_fine, 1.0, 10), (DT, 0.5, 1), (DT, 0.5, 10), (DT, 0.5, 50),
                         (DT, 1.0, 1), (DT, 1.0, 10), (DT, 1.0, 50)):
        n = int(round(t_final / h))
        keep = np.zeros(n + 1, dtype=bool)
        keep[::int(round(DT / h))] = True
        a, b = ou_coefficients(speed, sig, h)
        c0 = time.process_time()
        X, U, failed, _, n_fail, _ = run_compiled_em(
            fs, cl.x0, cl.u0, idx, a, b, np.zeros(0, np.int64), np.zeros(0),
            levels[round(h, 12)], h, n, theta, je, keep, network_tol=1e-12)
        if failed >= 0 or n_fail:
            raise RuntimeError(f"accuracy run h = {h:g} s failed")
        Y = fs.out_many(X.T, U.T)
        st = {"std_v2_pu": float(np.std(np.hypot(Y[fs.index("v_2_d", "output")],
                                                 Y[fs.index("v_2_q", "output")]))),
              "std_f2_hz": float(np.std(Y[fs.index("omega_meas_2", "output")] / (2 * np.pi)))}
        ref = ref or st
        row = {"case": f"accuracy_eta_pll_speed_{speed:g}", "dt_s": h, "theta": theta,
               "jac_every": je, "t_final_s": t_final, "seed": SEED, **st,
               "cpu_s": time.process_time() - c0,
               "std_v2_rel_vs_fine": st["std_v2_pu"] / ref["std_v2_pu"] - 1,
               "std_f2_rel_vs_fine": st["std_f2_hz"] / ref["std_f2_hz"] - 1}
        out.append(row)
        print(f"accuracy h {h * 1e3:.2f} ms theta {theta} J/{je}: std v2 "
              f"{st['std_v2_pu']:.4e} ({row['std_v2_rel_vs_fine']:+.1%}), std f2 "
              f"{st['std_f2_hz']:.4e} ({row['std_f2_rel_vs_fine']:+.1%})", flush=True)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs per configuration (>= 1)")
    ap.add_argument("--t-final", type=float, default=100.0, help="horizon (s, > 0)")
    ap.add_argument("--accuracy", action="store_true",
                    help="also the accuracy rows (the same path at 1, 0.5, 0.25 ms)")
    ap.add_argument("--json", default=None, help="write the rows to this file")
    args = ap.parse_args(argv)
    if args.repeats < 1 or not args.t_final > 0:
        ap.error("--repeats must be >= 1 and --t-final > 0")
    rows = bench(args.repeats, args.t_final)
    if args.accuracy:
        rows += accuracy(args.t_final)
    meta = {"python": sys.version.split()[0], "machine": platform.machine()}
    if args.json:
        with open(args.json, "w") as fh:
            json.dump([{**r, **meta} for r in rows], fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
