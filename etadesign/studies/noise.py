r"""CF estimation under noisy loads: the 9-bus IBR's controls with their estimators.

The method's study: the loads carry additive Ornstein-Uhlenbeck noise (zero mean, standard
deviation 5 % of the load's power) whose "noise speed" goes from 0 to 20 pu/s; runs of
100 s at a 1 ms step with one seed per realisation; the envelope mean :math:`\pm 3\sigma` of
the voltage magnitude and of the frequency at bus 2, per control, against the noise speed.
Here also: the estimators' own error against the exact CF of the simulated voltage, and
:math:`\mu` of each run.

Load noise
----------
For the load of a network plant at its load-input bus :math:`b` (power-flow power
:math:`P_b + jQ_b`, voltage :math:`V_{b,0}`, constant impedance
:math:`y_b = (P_b - jQ_b)/|V_{b,0}|^2`):

.. math::

    \Delta G(t) = \frac{P_b}{|V_{b,0}|^2}\,\xi_P(t), \qquad
    \Delta B(t) = -\frac{Q_b}{|V_{b,0}|^2}\,\xi_Q(t),

on the plant's inputs ``dG_load``, ``dB_load``, with :math:`\xi_P, \xi_Q` independent
Ornstein-Uhlenbeck processes of rate :math:`\alpha` (the noise speed, 1/s; the method's
pu/s) and stationary deviation ``sigma_rel`` (0.05), started at 0 and sampled exactly
(:mod:`etadesign.fast.ou`: :math:`\xi_{n+1} = e^{-\alpha h}\xi_n +
\sigma\sqrt{1 - e^{-2\alpha h}}\,\varepsilon_n`).  At the power-flow voltage the load's P
and Q then deviate by ``sigma_rel`` of their own values.

Choices (the method states none of them):

* **which loads**: the plant's load inputs act at one bus (``load_input_bus``; 9-bus: bus
  5, the largest load, 1.25 + j0.5 pu, where the load step acts); the other loads stay
  constant.  ``load_bus`` moves the noise to bus 6 or 8; noise on several loads at once
  needs a load input per bus in the plant.
* **P and Q**: independent processes of the same speed; the process of P is drawn first.
* **noise speed 0**: the limit :math:`a = 1, b = 0` of the exact transition: the noise
  keeps its initial value 0 and the run is the deterministic one (the loop stays at its
  equilibrium, the envelope has zero width).  A noise drawn once from its stationary law
  and held would be the other reading (a random constant load offset per seed).
* **start**: the closed loop's equilibrium and the noise at 0: the first
  :math:`1/(2\alpha)` s hold the noise's rise to its deviation (25 ms at 20 1/s, 1 s at
  0.5 1/s); nothing is discarded.
* **bus-2 frequency**: the 10 ms CF meter of the closed loop (``omega_meas_2``), the
  instrument every study of the package reads; the IBR's own PLL estimate beside it.
* **exact CF of the simulated voltage**: on the step grid,
  :math:`\eta_n = \ln(v_n/v_{n-1})/h` (the CF of the piecewise-exponential voltage through
  the samples, so :math:`\sum_n h|\eta_n - j\omega_o|` is the exact :math:`\mu`, the arc length
  of :math:`\ln v`); an estimator's error at step n is its output at :math:`(x_n, v_n)`
  minus :math:`\eta_n`, read every ``est_every`` steps.  The input noise makes
  :math:`\eta_n` rough (its one-step jumps grow as :math:`\sqrt{\alpha h}`), which no
  causal estimator follows: the error is what the controls act on.

Integration: the semi-implicit Euler-Maruyama scheme on the compiled loop
(:func:`etadesign.fast.integrate.euler_maruyama`) with :data:`EM_SETTINGS`: trapezoidal in
the drift (:math:`\theta = 1/2`), its Jacobian refreshed every 50 steps, the network solved
to 1e-9 pu from the first-order prediction of its voltages.  Why :math:`\theta = 1/2`: the
eta loops keep their 0.76 Hz electromechanical mode lightly damped (``eta_kalman``,
-0.0185 1/s) or growing (``eta_pll``, +0.0697 1/s), which backward Euler
(:math:`\theta = 1`) damps numerically by about :math:`h\omega/2` per unit of time.
Measured on one path (eta with its PLLs, 20 1/s, seed 1, 100 s; the same OU path
sampled at 1, 0.5 and 0.25 ms, ``benchmarks/bench_noise.py``): at 1 ms, :math:`\theta = 1`
gives a standard deviation of |v_2| 12 % below the 0.25 ms run, :math:`\theta = 1/2` 1 %;
the bus-2 frequency's is 3-5 % above it with both.  Pointwise, the runs part after a few
seconds (the phase of the lightly damped or growing mode drifts), so the comparisons are
of statistics.  A run is reproducible from ``(control, speed, seed)``.

The study
---------
:func:`noise_study` runs controls x speeds x seeds through the sweep runner
(:func:`etadesign.sweep.run_sweep`; one :class:`NoiseTask` per control, points
``{"params": {"noise_speed": a}, "seed": s}``) and pools the seeds: the envelope of a signal
is mean :math:`\pm 3\sigma` over every step of every seed's run.  Controls
(:data:`NOISE_CONTROLS`): ``standard_pll`` (Standard, droop on the SRF-PLL's frequency),
``eta_pll`` (eta-control, the SRF-PLL pair at bus 7 and at bus 2, the method's gains
K_P = 0.05, K_I = 0.1 for omega, 250, 500 for rho) and, when the package has it,
``eta_kalman`` (the Kalman CF estimator, ``IBRConfig(estimator="kalman")``).

Stability first.  Each loop's linear stability at its equilibrium (:func:`loop_stability`,
once per loop: the noise is an input and does not move the equilibrium) is carried by every
run's summary, every row and the result (``stability``).  On the 9-bus case ``eta_pll`` is
linearly unstable, rightmost eigenvalue +0.0697 +- 4.812j 1/s (``standard_pll``
-0.0287 1/s, ``eta_kalman`` -0.0185 +- 4.780j 1/s): its runs are the noise building up a
mode that grows as :math:`e^{0.0697 t}` (x 1060 over 100 s), and its pooled numbers are
not stationary statistics; the rows say "linearly unstable" and the report withholds them.
What moves the root (:func:`pll_stability_boundary`, exact linearisation, bisection): the
omega-PLL gains of the estimator at bus 7 (``est_k``; the one at bus 2 moves it by
< 1e-4 1/s, the rho loops' gains by < 4e-4 1/s over x0.25-x4): the loop is stable for
K_P, K_I >= 4.17 x the method's 0.05, 0.1 (pu of :math:`\omega_o`; the other reading of
the method's gains, in rad/s, is 377 x slower and puts the root at +1.16 +- 1.80j 1/s);
with the method's gains it is stable for K_eta <= 0.055 or K_eta >= 6.61 only (within
[0.05, 10]).

======================  =======================================================  =======
row field               meaning                                                  unit
======================  =======================================================  =======
``v2_mean``/``_std``    mean, standard deviation of :math:`|v_2|`                pu
``v2_env_low/high``     envelope mean :math:`\mp 3\sigma`                        pu
``f2_mean_hz``/``std``  bus-2 frequency (10 ms meter)                            Hz
``f2_env_low/high_hz``  its envelope                                             Hz
``f2_pll_std_hz``       standard deviation of the IBR's own frequency estimate   Hz
``rho_k_err_*``         est. at bus 7 minus the exact rho_7: mean, rms           1/s
``omega_k_err_*``       est. at bus 7 minus the exact omega_7: mean, rms         rad/s
``rho_h_err_rms``,      the same for the estimator at bus 2                      1/s,
``omega_h_err_rms``                                                              rad/s
``mu``, ``mu_ibr``      exact :math:`\mu` over the run, all buses and bus 2      -
``mu_meas``             measured :math:`\mu` (10 ms meters), all buses            -
======================  =======================================================  =======
"""

from __future__ import annotations

import math
import numbers
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from etadesign.fast.integrate import NoiseSpec, Trajectory
from etadesign.fast.ou import check_rate
from etadesign.scenario import Scenario
from etadesign.simulation.checks import UNSTABLE_REAL_PART, rightmost_mode
from etadesign.simulation.driver import run_segments
from etadesign.simulation.result import DivergenceWarning, SimulationError, SimulationResult
from etadesign.simulation.segments import EulerMaruyamaSegments

__all__ = ["LoadNoise", "load_noise_spec", "simulate_load_noise", "StochasticRun",
           "EM_SETTINGS", "SIGMA_REL", "DT", "NOISE_SPEEDS", "NOISE_CONTROLS",
           "available_controls", "NoiseTask", "run_summary", "pool_rows", "noise_study",
           "NoiseStudyResult", "sweep_task", "loop_stability", "StabilityBoundary",
           "pll_stability_boundary", "BOUNDARY_PARAMETERS", "BOUNDARY_SEARCHES"]

#: Standard deviation of the load noise, fraction of the load's power.
SIGMA_REL = 0.05
#: Step of the stochastic runs (s).
DT = 1e-3
#: Integrator settings of the stochastic runs (see :mod:`etadesign.fast.compiled_em`; the
#: benchmark ``benchmarks/bench_noise.py`` measures them against the tight settings).
EM_SETTINGS: Mapping[str, Any] = MappingProxyType({"theta": 0.5, "jac_every": 50,
                                                   "network_tol": 1e-9, "predict": True})


def _real(owner: str, name: str, v: Any, low: float, high: float = math.inf, *,
          low_open: bool = False) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"{owner}: parameter {name!r} = {v!r} has type {type(v).__name__}; "
                        "expected a real number")
    v = float(v)
    ok = math.isfinite(v) and (v > low if low_open else v >= low) and v <= high
    if not ok:
        rng = f"{'(' if low_open else '['}{low:g}, {high:g}{']' if high < math.inf else ')'}"
        raise ValueError(f"{owner}: parameter {name!r} = {v!r} is outside the accepted range "
                         f"{rng}")
    return v


@dataclass(frozen=True)
class LoadNoise:
    """One stochastic run's noise and horizon (module docstring).

    Parameters
    ----------
    speed : float
        Noise speed, the OU rate (1/s, the method's pu/s), >= 0.
    seed : int
        Seed of the noise (>= 0).
    t_final : float
        Horizon (s, > 0).
    dt : float
        Step (s, in (0, 0.01]).
    sigma_rel : float
        Standard deviation as a fraction of the load's power, in [0, 1].
    save_every : int
        Store every n-th step (>= 1).
    settings : mapping
        Keywords of :func:`~etadesign.fast.integrate.euler_maruyama` (default
        :data:`EM_SETTINGS`).
    """

    speed: float
    seed: int = 0
    t_final: float = 100.0
    dt: float = DT
    sigma_rel: float = SIGMA_REL
    save_every: int = 1
    settings: Mapping[str, Any] = field(default_factory=lambda: dict(EM_SETTINGS))

    def __post_init__(self) -> None:
        owner = "LoadNoise"
        object.__setattr__(self, "speed", check_rate(owner, "speed", self.speed))
        for name in ("seed", "save_every"):
            v = getattr(self, name)
            low = 0 if name == "seed" else 1
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral):
                raise TypeError(f"{owner}: parameter {name!r} = {v!r} has type "
                                f"{type(v).__name__}; expected an int >= {low}")
            if v < low:
                raise ValueError(f"{owner}: parameter {name!r} = {v!r} is outside the "
                                 f"accepted range [{low}, inf)")
            object.__setattr__(self, name, int(v))
        object.__setattr__(self, "t_final", _real(owner, "t_final", self.t_final, 0.0,
                                                  low_open=True))
        object.__setattr__(self, "dt", _real(owner, "dt", self.dt, 0.0, 0.01, low_open=True))
        object.__setattr__(self, "sigma_rel", _real(owner, "sigma_rel", self.sigma_rel,
                                                    0.0, 1.0))
        if self.t_final < self.dt:
            raise ValueError(f"LoadNoise: parameter 't_final' = {self.t_final!r} is outside "
                             f"the accepted range [dt, inf) = [{self.dt:g}, inf) s")
        if not isinstance(self.settings, Mapping):
            raise TypeError(f"LoadNoise: parameter 'settings' = {self.settings!r} is not a "
                            "mapping of euler_maruyama keywords")
        bad = sorted(set(self.settings) - {"jac_every", "network_tol", "predict", "theta"})
        if bad:
            raise ValueError(f"LoadNoise: parameter 'settings' has key(s) {bad}; accepted: "
                             "['jac_every', 'network_tol', 'predict', 'theta']")

    @property
    def n_steps(self) -> int:
        """Steps of the run."""
        return int(round(self.t_final / self.dt))


def load_noise_spec(cl: Any, speed: float, sigma_rel: float = SIGMA_REL) -> NoiseSpec:
    """The excitation of the load noise on a closed loop around a network plant.

    Parameters
    ----------
    cl : ClosedLoop
        A closed loop whose plant has a load at its ``load_input_bus``.
    speed : float
        Noise speed (1/s), >= 0.
    sigma_rel : float
        Standard deviation, fraction of the load's P and Q.

    Returns
    -------
    NoiseSpec
        OU noise on ``dG_load`` (deviation :math:`\\sigma P_b/|V_{b,0}|^2`) and ``dB_load``
        (:math:`\\sigma |Q_b|/|V_{b,0}|^2`) around the closed loop's nominal input.
    """
    speed = check_rate("load_noise_spec", "speed", speed)
    sigma_rel = _real("load_noise_spec", "sigma_rel", sigma_rel, 0.0, 1.0)
    plant = cl.plant
    bus = getattr(plant, "load_input_bus", None)
    case = getattr(plant, "case", None)
    loads = [ld for ld in getattr(case, "loads", ()) if ld.bus == bus]
    if bus is None or not loads:
        raise ValueError(f"load_noise_spec: the closed loop's plant has no load at its load "
                         f"input bus ({bus!r}); the load noise needs a network plant with a "
                         "load there")
    p = sum(ld.p for ld in loads)
    q = sum(ld.q for ld in loads)
    v2 = abs(complex(plant.operating_point.v_load)) ** 2
    tau = 1.0 / speed if speed > 0 else math.inf
    return NoiseSpec(u_mean=np.asarray(cl.u0, dtype=float),
                     input_sigma={"dG_load": sigma_rel * abs(p) / v2,
                                  "dB_load": sigma_rel * abs(q) / v2},
                     input_tau=tau)


#: The loops whose stability was computed: id -> (loop, record) (:func:`loop_stability`).
_STABILITY: dict[int, tuple[Any, dict[str, Any]]] = {}


def _stability_record(lam: complex) -> dict[str, Any]:
    """JSON fields of a rightmost eigenvalue: the root, the verdict, the status text."""
    finite = math.isfinite(lam.real)
    unstable = bool(finite and lam.real > UNSTABLE_REAL_PART)
    text = (f"linearly unstable at t = 0 (rightmost eigenvalue {lam.real:.4g}"
            f"{lam.imag:+.4g}j 1/s)" if unstable else
            f"linearly stable at t = 0 (rightmost eigenvalue {lam.real:.4g}{lam.imag:+.4g}j "
            "1/s)" if finite else "stability at t = 0 not computed")
    return {"rightmost_eigenvalue": [lam.real, lam.imag] if finite else None,
            "linearly_unstable": unstable,
            "stability": "linearly unstable" if unstable else "stable" if finite else
            "not computed", "stability_text": text}


def loop_stability(cl: Any) -> dict[str, Any]:
    r"""The closed loop's linear stability at its equilibrium, computed once per loop.

    The rightmost eigenvalue of the exact Jacobian :math:`A = \partial f/\partial x` of the
    compiled loop at :math:`(x_0, u_0)` (the driver's start check,
    :func:`etadesign.simulate.rightmost_mode`: the structural zero modes,
    :math:`|s| < 10^{-3}`, excluded); linearly unstable above ``UNSTABLE_REAL_PART``.  The
    load noise is an input: it does not move the equilibrium, so one value holds for every
    speed and seed of the loop.

    Returns
    -------
    dict
        ``rightmost_eigenvalue`` ([re, im], 1/s, None if not computable),
        ``linearly_unstable`` (bool), ``stability`` ("stable", "linearly unstable"),
        ``stability_text`` (one line with the root) and ``rightmost`` (the complex root).
    """
    hit = _STABILITY.get(id(cl))
    if hit is not None and hit[0] is cl:
        return dict(hit[1])
    lam = rightmost_mode(np.asarray(cl.fused().jac_x(cl.x0, cl.u0), dtype=float))
    rec = {**_stability_record(lam), "rightmost": lam}
    _STABILITY[id(cl)] = (cl, rec)
    return dict(rec)


@dataclass(frozen=True)
class StochasticRun:
    """A stochastic run: its noise, where it acted and the run's result.

    Attributes
    ----------
    noise : LoadNoise
    spec : NoiseSpec
        The excitation (deviations of ``dG_load``, ``dB_load`` in pu).
    load_bus : int
        Bus of the noisy load.
    result : etadesign.simulate.SimulationResult
        The run (engine ``"stochastic"``): states, the sampled inputs and the closed loop's
        outputs at every stored step, the solver's statistics, the status; ``excitation``
        and ``seed`` are the noise's.
    """

    noise: LoadNoise
    spec: NoiseSpec
    load_bus: int
    result: SimulationResult

    @property
    def trajectory(self) -> Trajectory:
        """The stored steps as a :class:`~etadesign.fast.integrate.Trajectory` (views of the
        result's arrays)."""
        r = self.result
        return Trajectory(r.time, r.states, r.outputs, r.inputs, r.stats,
                          list(r.state_labels), list(r.input_labels), list(r.output_labels))

    @property
    def t(self) -> np.ndarray:
        """Time of the stored steps (s)."""
        return self.result.time

    def output(self, name: str) -> np.ndarray:
        """An output of the closed loop by name."""
        return self.result.output(name)


def simulate_load_noise(cl: Any, noise: LoadNoise, *,
                        check_stability: bool = True) -> StochasticRun:
    """Integrate the closed loop under the load noise from its equilibrium.

    One run of the simulation driver (:func:`etadesign.simulation.driver.run_segments`) with
    the semi-implicit Euler-Maruyama integrator
    (:class:`etadesign.simulation.segments.EulerMaruyamaSegments`, :data:`EM_SETTINGS` or
    ``noise.settings``): the checks of every run (the divergence bound, the network's
    solvability, the operating bounds at the end) and the loop's linear stability at the
    start, :func:`loop_stability` (computed once per loop, not per run): the result's
    ``rightmost_eigenvalue`` and ``linearly_unstable`` (with its ``DivergenceWarning``).  The
    9-bus ``eta_pll`` loop is linearly unstable (+0.0697 +- 4.812j 1/s): its runs grow from
    the noise instead of holding a stationary spread.

    Parameters
    ----------
    cl : ClosedLoop
        Closed loop around a network plant (its fused model is compiled or loaded).
    noise : LoadNoise
    check_stability : bool
        Compute (or reuse) the rightmost eigenvalue at the start; False: NaN, not checked.

    Returns
    -------
    StochasticRun

    Raises
    ------
    etadesign.simulate.SimulationError
        If the integration fails (state not finite, network without solution); a
        ``RuntimeError``.
    """
    import time

    if not isinstance(noise, LoadNoise):
        raise TypeError(f"simulate_load_noise: parameter 'noise' = {noise!r} has type "
                        f"{type(noise).__name__}; expected a LoadNoise")
    spec = load_noise_spec(cl, noise.speed, noise.sigma_rel)
    started = time.perf_counter()
    integrator = EulerMaruyamaSegments(cl, spec, noise.dt, noise.seed,
                                       save_every=noise.save_every, settings=noise.settings)
    scenario = Scenario(t_final=noise.n_steps * noise.dt,
                        name=f"load noise {noise.speed:g} 1/s, seed {noise.seed}")
    lam = complex(loop_stability(cl)["rightmost"]) if check_stability else None
    try:
        res = run_segments(cl, scenario, integrator, grid=None, derived=False,
                           rightmost=lam, owner="simulate_load_noise",
                           record={"excitation": spec, "seed": noise.seed, "step": noise.dt},
                           started=started)
    except SimulationError as err:
        raise SimulationError(f"simulate_load_noise: speed {noise.speed:g} 1/s, seed "
                              f"{noise.seed}: {err}", t=err.t, cause=err.cause,
                              engine=err.engine) from err
    return StochasticRun(noise=noise, spec=spec, load_bus=int(cl.plant.load_input_bus),
                         result=res)


# --------------------------------------------------------------------------- the study
#: Noise speeds of the study (1/s), the method's range 0-20.
NOISE_SPEEDS: tuple[float, ...] = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
#: Control name -> (``IBRConfig.control``, ``IBRConfig.estimator``).
NOISE_CONTROLS: Mapping[str, tuple[str, str]] = MappingProxyType({
    "standard_pll": ("standard", "pll"), "eta_pll": ("eta", "pll"),
    "eta_kalman": ("eta", "kalman")})
#: Estimator outputs read every this many steps for their error.
EST_EVERY = 10


def available_controls() -> tuple[str, ...]:
    """The controls of :data:`NOISE_CONTROLS` this package can build (the Kalman estimator
    only where ``IBRConfig`` accepts ``estimator="kalman"``)."""
    from etadesign.ibr import ESTIMATORS

    return tuple(k for k, (_, est) in NOISE_CONTROLS.items() if est in ESTIMATORS)


def _moments(x: np.ndarray) -> dict[str, float]:
    """Count, mean, sum of squared deviations, min and max (poolable over runs)."""
    x = np.asarray(x, dtype=float)
    m = float(np.mean(x))
    return {"n": int(x.size), "mean": m, "m2": float(np.sum((x - m) ** 2)),
            "min": float(np.min(x)), "max": float(np.max(x))}


def _error_moments(e: np.ndarray) -> dict[str, float]:
    return {"n": int(e.size), "mean": float(np.mean(e)), "sq": float(np.sum(e * e))}


def _estimator_errors(cl: Any, run: StochasticRun, eta_exact: Mapping[str, np.ndarray],
                      omega_o: float, every: int) -> dict[str, dict[str, float]]:
    """Each estimator block's (``est_h``, ``est_k``) rho and omega minus the exact CF."""
    tr = run.trajectory
    labels = list(tr.state_labels)
    blocks = {s.name: s for s in cl.sys.syslist}
    out = {}
    idx = np.arange(1, tr.t.size, every)
    for name, bus in (("est_h", "h"), ("est_k", "k")):
        blk = blocks.get(name)
        if blk is None or not {"rho", "omega"} <= set(blk.output_labels):
            continue
        rows = [labels.index(f"{name}_{s}") for s in blk.state_labels]
        vd, vq = tr.output(f"v_{bus}_d"), tr.output(f"v_{bus}_q")
        i_rho, i_om = blk.output_labels.index("rho"), blk.output_labels.index("omega")
        est = np.array([blk.evaluate(tr.x[rows, n], (vd[n], vq[n]))[1] for n in idx])
        rho, omega = eta_exact[bus]
        out[f"rho_{bus}"] = _error_moments(est[:, i_rho] - rho[idx - 1])
        out[f"omega_{bus}"] = _error_moments(est[:, i_om] - omega[idx - 1])
    return out


def run_summary(cl: Any, run: StochasticRun, est_every: int = EST_EVERY) -> dict[str, Any]:
    """The JSON numbers of one stochastic run (stored every step).

    The run's status (``status``: "normal", "linearly unstable", "diverged", ...;
    ``status_text``) and the loop's stability at t = 0 (:func:`loop_stability`:
    ``rightmost_eigenvalue``, ``linearly_unstable``, ``stability``, ``stability_text``).
    Moments (count, mean, sum of squared deviations, min, max) of |v_h| (pu) and of the
    bus-h frequency by its 10 ms meter and by the IBR's estimator (Hz); the estimators'
    errors against the exact CF on the step grid (count, mean, sum of squares); exact
    :math:`\\mu` of every bus and of bus h, measured :math:`\\mu`; the work of the run.
    """
    from etadesign.metrics import cumulative_mu, log_voltage

    tr = run.trajectory
    if run.noise.save_every != 1:
        raise ValueError("run_summary: the run must store every step (save_every = 1), got "
                         f"{run.noise.save_every}")
    h = run.noise.dt
    omega_o = float(cl.plant.values["omega_o"])
    bus_h = str(cl.ibr_bus)
    vh = np.hypot(tr.output("v_h_d"), tr.output("v_h_q"))
    f_meter = tr.output(f"omega_meas_{bus_h}") / (2 * math.pi)
    f_est = tr.output("omega_ctrl") / (2 * math.pi)
    eta_exact = {}
    for bus in ("h", "k"):
        dl = np.diff(log_voltage(tr.output(f"v_{bus}_d"), tr.output(f"v_{bus}_q"))) / h
        eta_exact[bus] = (dl.real, omega_o + dl.imag)
    mu = mu_meas = 0.0
    mu_ibr = math.nan
    for bus in cl.buses:
        lv = log_voltage(tr.output(f"v_{bus}_d"), tr.output(f"v_{bus}_q"))
        m = float(np.sum(np.abs(np.diff(lv))))
        mu += m
        if bus == bus_h:
            mu_ibr = m
        mu_meas += float(cumulative_mu(tr.t, tr.output(f"rho_meas_{bus}"),
                                       tr.output(f"omega_meas_{bus}") - omega_o)[-1])
    st = tr.stats
    lam = run.result.rightmost_eigenvalue
    stab = _stability_record(lam) if math.isfinite(lam.real) else \
        {k: v for k, v in loop_stability(cl).items() if k != "rightmost"}
    return {"status": run.result.status, "status_text": run.result.status_text(),
            **stab, "noise_speed": run.noise.speed, "seed": run.noise.seed,
            "t_final_s": float(tr.t[-1] - tr.t[0]), "dt_s": h, "load_bus": run.load_bus,
            "sigma_dG_pu": float(run.spec.input_sigma["dG_load"]),
            "sigma_dB_pu": float(run.spec.input_sigma["dB_load"]),
            "v2": _moments(vh), "f2_hz": _moments(f_meter), "f2_est_hz": _moments(f_est),
            "errors": _estimator_errors(cl, run, eta_exact, omega_o, est_every),
            "mu": mu, "mu_ibr": mu_ibr, "mu_meas": mu_meas,
            "integration": {"wall_s": st.wall_s, "jac_evals": st.n_jac,
                            "network_iterations": st.n_newton, "method": st.method}}


def _check_control(owner: str, control: Any) -> str:
    ok = available_controls()
    if control not in ok:
        raise ValueError(f"{owner}: parameter 'control' = {control!r} is not one of "
                         f"{list(ok)}")
    return control


@dataclass(frozen=True)
class NoiseTask:
    """One control's stochastic runs for the sweep runner (:mod:`etadesign.sweep`).

    ``task(point)`` with ``point = {"params": {"noise_speed": a}, "seed": s}`` runs the load
    noise of speed ``a`` (1/s) and seed ``s`` (None: 0) and returns :func:`run_summary`.

    Parameters
    ----------
    control : str
        A key of :data:`NOISE_CONTROLS` (:func:`available_controls`).
    t_final, dt, sigma_rel : float
        Horizon (s), step (s), deviation (fraction of the load's power).
    load_bus : int
        Bus of the noisy load (a load bus of the 9-bus case: 5, 6 or 8).
    """

    control: str = "eta_pll"
    t_final: float = 100.0
    dt: float = DT
    sigma_rel: float = SIGMA_REL
    load_bus: int = 5

    def __post_init__(self) -> None:
        _check_control("NoiseTask", self.control)
        probe = LoadNoise(speed=0.0, t_final=self.t_final, dt=self.dt,
                          sigma_rel=self.sigma_rel)       # checks the numbers
        object.__setattr__(self, "t_final", probe.t_final)
        object.__setattr__(self, "dt", probe.dt)
        object.__setattr__(self, "sigma_rel", probe.sigma_rel)
        if isinstance(self.load_bus, bool) or self.load_bus not in (5, 6, 8):
            raise ValueError(f"NoiseTask: parameter 'load_bus' = {self.load_bus!r} is not one "
                             "of the 9-bus load buses [5, 6, 8]")

    @property
    def name(self) -> str:
        return f"noise wscc9 {self.control}"

    @property
    def cache_key(self) -> str:
        return f"noise_loop:wscc9:{self.control}:load{self.load_bus}"

    def describe(self) -> dict[str, Any]:
        return {"study": "noise", "case": "wscc9", **asdict(self),
                "em_settings": dict(EM_SETTINGS)}

    def build(self) -> Any:
        from etadesign.ibr import IBRConfig, build_closed_loop
        from etadesign.plants import wscc9_plant

        control, estimator = NOISE_CONTROLS[self.control]
        return build_closed_loop(wscc9_plant(load_input_bus=self.load_bus),
                                 IBRConfig(control=control, estimator=estimator))

    def model(self) -> Any:
        from etadesign.sweep import worker_model

        return worker_model(self.cache_key, self.build)

    def check(self, points: Sequence[Mapping[str, Any]]) -> None:
        for i, p in enumerate(points):
            extra = sorted(set(p["params"]) - {"noise_speed"})
            if extra or "noise_speed" not in p["params"]:
                raise ValueError(f"{self.name}: point {i}: parameters {sorted(p['params'])}; "
                                 "accepted: ['noise_speed']")
            check_rate(f"{self.name}: point {i}", "noise_speed", p["params"]["noise_speed"])

    def prepare(self) -> None:
        self.model().fused()

    def __call__(self, point: Mapping[str, Any]) -> dict[str, Any]:
        import warnings

        cl = self.model()
        seed = point.get("seed")
        noise = LoadNoise(speed=point["params"]["noise_speed"],
                          seed=0 if seed is None else seed, t_final=self.t_final,
                          dt=self.dt, sigma_rel=self.sigma_rel)
        with warnings.catch_warnings():     # the flag is in the summary (status, stability)
            warnings.simplefilter("ignore", DivergenceWarning)
            return run_summary(cl, simulate_load_noise(cl, noise))


def _pool(parts: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Pooled count, mean, standard deviation, min and max of several runs' moments."""
    n = sum(p["n"] for p in parts)
    mean = sum(p["n"] * p["mean"] for p in parts) / n
    m2 = sum(p["m2"] + p["n"] * (p["mean"] - mean) ** 2 for p in parts)
    return {"n": n, "mean": mean, "std": math.sqrt(m2 / n),
            "min": min(p["min"] for p in parts), "max": max(p["max"] for p in parts)}


def _pool_errors(parts: Sequence[Mapping[str, float]]) -> tuple[float, float]:
    n = sum(p["n"] for p in parts)
    return (sum(p["n"] * p["mean"] for p in parts) / n,
            math.sqrt(sum(p["sq"] for p in parts) / n))


_STAB_KEYS = ("rightmost_eigenvalue", "linearly_unstable", "stability", "stability_text")


def pool_rows(control: str, records: Sequence[Mapping[str, Any]],
              stability: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """One row per noise speed from a control's sweep records (module docstring's fields).

    The seeds are pooled: mean and standard deviation over every step of every run;
    ``*_std_se`` is the standard error of the per-seed standard deviation (its spread
    over the seeds over sqrt(seeds); None for one seed).

    The loop's stability at t = 0 (from the runs' summaries, else ``stability``, a
    :func:`loop_stability` record): ``rightmost_eigenvalue``, ``linearly_unstable``,
    ``stability``, ``stability_text``.  A linearly unstable loop's row has ``status``
    "linearly unstable" (``status_note``: the root and any failed runs): its moments are
    those of a growing response over the horizon, not stationary statistics, and are kept
    in the row only as data.
    """
    by_speed: dict[float, list[Mapping[str, Any]]] = {}
    for rec in records:
        by_speed.setdefault(float(rec["params"]["noise_speed"]), []).append(rec)
    rows = []
    for speed in sorted(by_speed):
        recs = by_speed[speed]
        ok = [r["results"] for r in recs if r["status"] == "ok"]
        row: dict[str, Any] = {"control": control, "noise_speed": speed,
                               "n_seeds": len(ok), "n_errors": len(recs) - len(ok),
                               "status": "normal" if len(ok) == len(recs) else
                               f"{len(recs) - len(ok)} of {len(recs)} runs failed: " +
                               "; ".join(str((r.get("error") or {}).get("message", ""))
                                         for r in recs if r["status"] != "ok")}
        stab = next(({k: r[k] for k in _STAB_KEYS} for r in ok
                     if r.get("rightmost_eigenvalue") is not None), None)
        if stab is None and stability is not None:
            stab = {k: stability.get(k) for k in _STAB_KEYS}
        stab = stab or {"rightmost_eigenvalue": None, "linearly_unstable": False,
                        "stability": "not computed",
                        "stability_text": "stability at t = 0 not computed"}
        row.update(stab)
        if stab["linearly_unstable"]:
            row["status_note"] = "; ".join([stab["stability_text"]] + (
                [row["status"]] if row["status"] != "normal" else []))
            row["status"] = "linearly unstable"
        if not ok:
            rows.append(row)
            continue
        for key, name, unit in (("v2", "v2", ""), ("f2_hz", "f2", "_hz")):
            p = _pool([r[key] for r in ok])
            row.update({f"{name}_mean{unit}": p["mean"], f"{name}_std{unit}": p["std"],
                        f"{name}_env_low{unit}": p["mean"] - 3 * p["std"],
                        f"{name}_env_high{unit}": p["mean"] + 3 * p["std"],
                        f"{name}_min{unit}": p["min"], f"{name}_max{unit}": p["max"]})
            per_seed = [math.sqrt(r[key]["m2"] / r[key]["n"]) for r in ok]
            row[f"{name}_std{unit}_se"] = (float(np.std(per_seed, ddof=1) /
                                                 math.sqrt(len(ok))) if len(ok) > 1 else None)
        row["f2_pll_std_hz"] = _pool([r["f2_est_hz"] for r in ok])["std"]
        for est in ("rho_k", "omega_k", "rho_h", "omega_h"):
            parts = [r["errors"][est] for r in ok if est in r["errors"]]
            mean, rms = _pool_errors(parts) if parts else (None, None)
            row[f"{est}_err_mean"], row[f"{est}_err_rms"] = mean, rms
        for key in ("mu", "mu_ibr", "mu_meas"):
            vals = [r[key] for r in ok]
            row[key] = float(np.mean(vals))
            row[f"{key}_std"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else None
        row["wall_s_per_run"] = float(np.mean([r["integration"]["wall_s"] for r in ok]))
        rows.append(row)
    return rows


#: The parameters :func:`pll_stability_boundary` moves: name -> (what it scales, the
#: run-time parameters and their nominal values are read from the loop).
BOUNDARY_PARAMETERS: Mapping[str, str] = MappingProxyType({
    "omega_pll_gain": "factor k on the omega-PLL gains Kp_w, Ki_w of both CF estimators "
                      "(est_h at bus 2, est_k at bus 7; the method's 0.05, 0.1 at k = 1)",
    "K_eta": "eta.K_eta, the eta-control gain"})


@dataclass(frozen=True)
class StabilityBoundary:
    """Where the loop's rightmost root crosses the imaginary axis (:func:`pll_stability_boundary`).

    Attributes
    ----------
    parameter : str
        A key of :data:`BOUNDARY_PARAMETERS`.
    value : float
        The crossing (the factor k for ``omega_pll_gain``, K_eta for ``K_eta``).
    bracket : (float, float)
        The interval bisected, one end stable and one unstable.
    stable_side : str
        ``"above"`` or ``"below"`` the crossing (within the bracket).
    params : dict
        The run-time parameters at the crossing (``"<block>.<param>"`` -> value).
    root_at, root_low, root_high : list of float
        Rightmost eigenvalue [re, im] (1/s) at the crossing and at the bracket's ends.
    tol : float
        Relative width of the final interval.
    """

    parameter: str
    value: float
    bracket: tuple[float, float]
    stable_side: str
    params: dict[str, float]
    root_at: list[float]
    root_low: list[float]
    root_high: list[float]
    tol: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {**asdict(self), "bracket": list(self.bracket)}


def _boundary_params(cl: Any, parameter: str, value: float) -> dict[str, float]:
    names = {p.name: p.value for p in cl.parameters()}
    if parameter == "K_eta":
        if "eta.K_eta" not in names:
            raise ValueError("pll_stability_boundary: the loop has no parameter 'eta.K_eta' "
                             "(an eta-control loop is needed)")
        return {"eta.K_eta": float(value)}
    out = {n: float(value) * float(names[n]) for n in names
           if n.split(".")[0] in ("est_h", "est_k") and n.split(".")[1] in ("Kp_w", "Ki_w")}
    if not out:
        raise ValueError("pll_stability_boundary: the loop has no omega-PLL gains "
                         "(est_h/est_k.Kp_w, Ki_w): it needs IBRConfig(estimator='pll')")
    return out


def pll_stability_boundary(cl: Any = None, parameter: str = "omega_pll_gain",
                           bracket: tuple[float, float] = (1.0, 8.0), *,
                           tol: float = 1e-4) -> StabilityBoundary:
    r"""The value of a loop parameter at which its rightmost root crosses the imaginary axis.

    Bisection on the sign of :math:`\max\operatorname{Re} s` (:func:`loop_stability`'s rule:
    the rightmost eigenvalue of the exact Jacobian at the equilibrium, zero modes excluded)
    with the parameters set at run time on the compiled loop (``FusedSystem.with_params``;
    the equilibrium solved again if they move it).

    Parameters
    ----------
    cl : ClosedLoop, optional
        The loop (default: the study's ``eta_pll`` loop, 9-bus, noise at bus 5).
    parameter : str
        A key of :data:`BOUNDARY_PARAMETERS`: ``"omega_pll_gain"`` (a factor on the
        omega-PLL gains of both estimators) or ``"K_eta"``.
    bracket : (float, float)
        The interval (low < high, low > 0 for the gain factor, >= 0 for K_eta); one end
        stable and the other unstable.
    tol : float
        Relative width of the final interval, in (0, 0.1].

    Returns
    -------
    StabilityBoundary

    Raises
    ------
    ValueError
        Unknown parameter, a bad bracket, or both ends on the same side of the axis.
    """
    owner = "pll_stability_boundary"
    if parameter not in BOUNDARY_PARAMETERS:
        raise ValueError(f"{owner}: parameter 'parameter' = {parameter!r} is not one of "
                         f"{list(BOUNDARY_PARAMETERS)}")
    if not isinstance(bracket, Sequence) or len(bracket) != 2:
        raise TypeError(f"{owner}: parameter 'bracket' = {bracket!r} is not a pair of "
                        "numbers (low, high)")
    lo = _real(owner, "bracket[0]", bracket[0], 0.0, low_open=parameter != "K_eta")
    hi = _real(owner, "bracket[1]", bracket[1], lo, low_open=True)
    tol = _real(owner, "tol", tol, 0.0, 0.1, low_open=True)
    if cl is None:
        cl = NoiseTask(control="eta_pll").model()
    base = cl.fused()
    x0, u0 = np.asarray(cl.x0, dtype=float), np.asarray(cl.u0, dtype=float)

    def root(v: float) -> complex:
        f = base.with_params(_boundary_params(cl, parameter, v))
        f.refresh_parameters(reseed=True)
        x = x0
        if float(np.max(np.abs(f.rhs(x0, u0)))) > 1e-8:
            x, _ = f.equilibrium(x0, u0)
        lam = rightmost_mode(np.asarray(f.jac_x(x, u0), dtype=float))
        base.refresh_parameters(reseed=True)
        return lam

    r_lo, r_hi = root(lo), root(hi)
    if (r_lo.real > 0) == (r_hi.real > 0):
        raise ValueError(f"{owner}: parameter 'bracket' = {(lo, hi)!r}: the rightmost root is "
                         f"on the same side of the axis at both ends ({r_lo:.4g}, "
                         f"{r_hi:.4g} 1/s)")
    a, b, ra = lo, hi, r_lo
    while b - a > tol * max(abs(a), abs(b)):
        m = 0.5 * (a + b)
        rm = root(m)
        if (rm.real > 0) == (ra.real > 0):
            a, ra = m, rm
        else:
            b = m
    v = 0.5 * (a + b)
    r_v = root(v)
    return StabilityBoundary(parameter=parameter, value=v, bracket=(lo, hi),
                             stable_side="below" if r_lo.real < 0 else "above",
                             params=_boundary_params(cl, parameter, v),
                             root_at=[r_v.real, r_v.imag], root_low=[r_lo.real, r_lo.imag],
                             root_high=[r_hi.real, r_hi.imag], tol=tol)


#: The crossings :func:`noise_study` reports for ``eta_pll``: (parameter, bracket).
BOUNDARY_SEARCHES: tuple[tuple[str, tuple[float, float]], ...] = (
    ("omega_pll_gain", (1.0, 8.0)), ("K_eta", (0.05, 1.0)), ("K_eta", (1.0, 10.0)))


@dataclass(frozen=True)
class NoiseStudyResult:
    """What :func:`noise_study` returns (``to_dict()``: its JSON).

    Attributes
    ----------
    controls : tuple of str
    speeds : tuple of float
    seeds : tuple of int
    settings : dict
        Horizon, step, deviation, load bus, integrator settings, the controls' setup.
    rows : list of dict
        One per (control, noise speed) (:func:`pool_rows`), controls in order.
    points : list of dict
        Every run's summary (:func:`run_summary`) with its control.
    kalman_available : bool
        Whether the package offers the Kalman estimator (the ``eta_kalman`` control).
    wall_s : float
        Wall time of the study (s).
    stability : dict
        Control -> the loop's stability at t = 0 (:func:`loop_stability`, JSON fields).
    boundaries : list of dict
        For ``eta_pll``: the crossings of :data:`BOUNDARY_SEARCHES`
        (:meth:`StabilityBoundary.to_dict`, with ``control``).
    """

    controls: tuple[str, ...]
    speeds: tuple[float, ...]
    seeds: tuple[int, ...]
    settings: dict[str, Any]
    rows: list[dict[str, Any]]
    points: list[dict[str, Any]] = field(default_factory=list)
    kalman_available: bool = False
    wall_s: float = 0.0
    stability: dict[str, dict[str, Any]] = field(default_factory=dict)
    boundaries: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready numbers (a deep copy)."""
        import copy

        return copy.deepcopy({"controls": list(self.controls), "speeds": list(self.speeds),
                              "seeds": list(self.seeds), "settings": self.settings,
                              "rows": self.rows, "points": self.points,
                              "kalman_available": self.kalman_available,
                              "wall_s": self.wall_s, "stability": self.stability,
                              "boundaries": self.boundaries})

    def row(self, control: str, speed: float) -> dict[str, Any]:
        """The row of one control at one speed."""
        for r in self.rows:
            if r["control"] == control and r["noise_speed"] == float(speed):
                return r
        raise KeyError(f"no row for control {control!r} at noise speed {speed!r}")


def _seeds(owner: str, seeds: Any) -> tuple[int, ...]:
    if isinstance(seeds, numbers.Integral) and not isinstance(seeds, bool):
        if seeds < 1:
            raise ValueError(f"{owner}: parameter 'seeds' = {seeds!r} is outside the accepted "
                             "range [1, inf) (a count) or a sequence of ints >= 0")
        return tuple(range(int(seeds)))
    if not isinstance(seeds, Iterable):
        raise TypeError(f"{owner}: parameter 'seeds' = {seeds!r} is not a count or a sequence "
                        "of ints >= 0")
    out = tuple(seeds)
    if not out or any(isinstance(s, bool) or not isinstance(s, numbers.Integral) or s < 0
                      for s in out) or len(set(out)) != len(out):
        raise ValueError(f"{owner}: parameter 'seeds' = {seeds!r}: expected distinct ints "
                         ">= 0, at least one")
    return tuple(int(s) for s in out)


def noise_study(speeds: Sequence[float] = NOISE_SPEEDS, seeds: int | Sequence[int] = 5,
                controls: Sequence[str] | None = None, *, t_final: float = 100.0,
                dt: float = DT, sigma_rel: float = SIGMA_REL, load_bus: int = 5,
                store: str | Path | None = None, scheduler: str | None = "serial",
                workers: int | None = None, progress: bool = False,
                boundaries: bool = True) -> NoiseStudyResult:
    """Controls x noise speeds x seeds of the load noise on the 9-bus IBR (module docstring).

    Parameters
    ----------
    speeds : sequence of float
        Noise speeds (1/s, each >= 0, distinct).
    seeds : int or sequence of int
        A count (seeds 0..n-1) or the seeds (ints >= 0).
    controls : sequence of str, optional
        Keys of :data:`NOISE_CONTROLS` (default: :func:`available_controls`).
    t_final, dt, sigma_rel, load_bus
        As in :class:`NoiseTask`.
    store : path, optional
        Results store of the sweeps (one sub-folder per control; a finished point is not
        run again).  Default: a temporary folder, removed after the study.
    scheduler, workers, progress
        Of :func:`etadesign.sweep.run_sweep` (``"serial"``: this process; None: a local
        dask cluster; an address: that cluster).
    boundaries : bool
        Compute the ``eta_pll`` loop's stability crossings (:func:`pll_stability_boundary`,
        :data:`BOUNDARY_SEARCHES`).

    Each loop's stability at t = 0 is computed once in this process (:func:`loop_stability`)
    and carried by every row and run.

    Returns
    -------
    NoiseStudyResult
    """
    import time

    from etadesign.sweep import run_sweep

    owner = "noise_study"
    boundaries_ = bool(boundaries)
    if isinstance(speeds, (str, bytes)) or not isinstance(speeds, Iterable):
        raise TypeError(f"{owner}: parameter 'speeds' = {speeds!r} is not a sequence of noise "
                        "speeds (1/s, >= 0)")
    sp = tuple(check_rate(owner, "speeds", s) for s in speeds)
    if not sp or len(set(sp)) != len(sp):
        raise ValueError(f"{owner}: parameter 'speeds' = {list(speeds)!r}: expected distinct "
                         "noise speeds, at least one")
    sd = _seeds(owner, seeds)
    ctrl = available_controls() if controls is None else tuple(controls)
    if not ctrl:
        raise ValueError(f"{owner}: parameter 'controls' is empty")
    tasks = [NoiseTask(control=_check_control(owner, c), t_final=t_final, dt=dt,
                       sigma_rel=sigma_rel, load_bus=load_bus) for c in ctrl]
    points = [{"params": {"noise_speed": s}, "seed": k} for s in sp for k in sd]
    start = time.perf_counter()
    rows, summaries, stability, boundaries = [], [], {}, []
    with tempfile.TemporaryDirectory(prefix="etadesign-noise-") as tmp:
        root = Path(store) if store is not None else Path(tmp)
        for task in tasks:
            cl = task.model()
            stab = loop_stability(cl)        # once per loop: the noise does not move it
            stability[task.control] = {k: stab[k] for k in _STAB_KEYS}
            if task.control == "eta_pll" and boundaries_:
                boundaries += [{"control": task.control,
                                **pll_stability_boundary(cl, name, br).to_dict()}
                               for name, br in BOUNDARY_SEARCHES]
            res = run_sweep(task, points, store=root / task.control, scheduler=scheduler,
                            workers=workers, progress=progress)
            rows += pool_rows(task.control, res.records, stability[task.control])
            summaries += [{"control": task.control, "status": r["status"],
                           "error": r.get("error"), **(r.get("results") or {})}
                          for r in res.records]
    t0 = tasks[0]
    settings = {"case": "wscc9", "t_final_s": t0.t_final, "dt_s": t0.dt,
                "sigma_rel": t0.sigma_rel, "load_bus": t0.load_bus,
                "em_settings": dict(EM_SETTINGS), "est_every": EST_EVERY,
                "controls": {c: dict(zip(("control", "estimator"), NOISE_CONTROLS[c],
                                         strict=True)) for c in ctrl},
                "scheduler": scheduler}
    return NoiseStudyResult(controls=ctrl, speeds=sp, seeds=sd, settings=settings, rows=rows,
                            points=summaries,
                            kalman_available="eta_kalman" in available_controls(),
                            wall_s=time.perf_counter() - start, stability=stability,
                            boundaries=boundaries)


def sweep_task(spec: Any) -> NoiseTask:
    """The ``noise`` study's factory for ``etadesign sweep SPEC.toml``: its task for ``spec``.

    ``case`` "wscc9" (or absent), ``control`` a key of :data:`NOISE_CONTROLS` (default
    ``eta_pll``), options ``t_final``, ``dt``, ``sigma_rel``, ``load_bus``; the grid is
    ``noise_speed`` (1/s).
    """
    from etadesign.sweep.spec import option_number, reject_unknown_options

    reject_unknown_options(spec, ("t_final", "dt", "sigma_rel", "load_bus"))
    if spec.case not in (None, "wscc9"):
        raise ValueError(f"{spec.owner}: case = {spec.case!r} is not one of ['wscc9'] "
                         "(study 'noise')")
    control = spec.control or "eta_pll"
    if control not in available_controls():
        raise ValueError(f"{spec.owner}: control = {control!r} is not one of "
                         f"{list(available_controls())} (study 'noise')")
    bus = option_number(spec, "load_bus", 5)
    if bus not in (5, 6, 8):
        raise ValueError(f"{spec.owner}: options.load_bus = {bus!r} is not one of [5, 6, 8]")
    return NoiseTask(control=control,
                     t_final=option_number(spec, "t_final", 100.0, low=0, low_open=True,
                                           unit="s"),
                     dt=option_number(spec, "dt", DT, low=0, high=0.01, low_open=True,
                                      unit="s"),
                     sigma_rel=option_number(spec, "sigma_rel", SIGMA_REL, low=0, high=1),
                     load_bus=int(bus))
