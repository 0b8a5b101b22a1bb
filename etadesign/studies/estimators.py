r"""CF estimators compared: bias, lag and noise rejection, and what each leaves in the eta loops.

Estimators (each a block with the ports of :func:`blocks.estimators.cf_filter`):

* ``"kalman"``: :func:`blocks.kalman.cf_kalman` at its defaults (omega_n = 1000 rad/s);
* ``"kalman_pll"``: the same filter tuned to the SRF-PLL pair's error polynomials
  (:func:`kalman_matched_to_pll`: same poles, so the same transient; the measurement
  density r from the noise of the comparison);
* ``"pll"``: the SRF-PLL pair :func:`blocks.estimators.cf_pll` at its defaults;
* ``"filter"``: the derivative filter :func:`blocks.estimators.cf_filter` (T_m = 1 ms).

Figures, each for rho (1/s) and omega (rad/s):

* **bias**: steady error of the estimate for a constant CF offset,
  :math:`v = e^{(\rho_0 + \jmath\Delta\omega_0)t}`, read at ``t_settle``;
* **lag**: steady error for a ramp of the CF (:math:`\dot\rho = a_\rho`,
  :math:`\dot\omega = a_\omega`) divided by the ramp rate, in s (the estimate
  equals the truth ``lag`` seconds earlier); analytic values beside it (Kalman
  :math:`k_1/k_2`; a type-2 PLL whose estimate is the loop filter's output, 0);
* **noise**: standard deviation of the estimate for white noise of standard deviation
  ``sigma`` on each of v_d, v_q, held over samples of ``T_s`` (zero-order hold) on
  v = 1: measured on the nonlinear block (fixed-step RK4 with ``substeps`` per sample,
  ``t_noise`` s after ``t_noise_skip`` s of settling) and exact for its linearisation
  (discrete Lyapunov equation of the ZOH-sampled linear block);
* **bandwidth**: the -3 dB frequency of the linearised estimate/truth transfer.

The loops (:func:`eta_loop_figures`): the Thevenin and 9-bus eta loops with each
estimator, their equilibrium, linearisation, rightmost mode and margins of the loop
opened at the eta current.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from blocks.estimators import cf_filter, cf_pll
from blocks.kalman import bandwidth_tuning, cf_kalman, measurement_density, steady_state_gain
from blocks.outer import OMEGA_O
from etadesign.analysis.linear import jacobians, linearise, open_loop_at
from etadesign.analysis.margins import json_safe, mimo_margins
from etadesign.analysis.modes import mode_table
from etadesign.studies.design import ETA_CURRENT, MARGIN_OMEGA

__all__ = ["ESTIMATOR_KINDS", "EstimatorRow", "EstimatorComparison", "LoopRow",
           "EtaLoopFigures", "kalman_matched_to_pll", "make_estimator", "compare_estimators",
           "eta_loop_figures", "KalmanThreshold", "kalman_stability_threshold"]

ESTIMATOR_KINDS = ("kalman", "kalman_pll", "pll", "filter")


_LABELS = {"kalman": "Kalman",
           "kalman_pll": "Kalman tuned to the SRF-PLL poles",
           "pll": "SRF-PLL pair (defaults)", "filter": "derivative filter (T_m = 1 ms)"}


def kalman_matched_to_pll(r: float, **pll_values: Any) -> dict[str, float]:
    r"""Parameters of :func:`blocks.kalman.cf_kalman` with the SRF-PLL pair's error poles.

    The PLL pair's error polynomials are :math:`s^2 + \omega_o K_{Pw} s + \omega_o K_{Iw}`
    (phase) and :math:`s^2 + K_{Pr} s + K_{Ir}` (ln|v|); the Kalman filter's are
    :math:`s^2 + k_1 s + k_2` with :math:`k_2 = \sqrt{q/r}`, :math:`k_1 = \sqrt{q_x/r +
    2k_2}`, so for a given r: :math:`q = r k_2^2`, :math:`q_x = r(k_1^2 - 2k_2)`
    (possible when :math:`k_1^2 \ge 2k_2`, damping at least :math:`1/\sqrt 2`).

    Parameters
    ----------
    r : float
        Measurement-noise density (s), > 0.
    **pll_values
        Parameters of :func:`blocks.estimators.cf_pll` (defaults otherwise).

    Raises
    ------
    ValueError
        ``r`` not positive, or a PLL loop damped below :math:`1/\sqrt 2`.
    """
    if not (isinstance(r, (int, float)) and math.isfinite(r) and r > 0):
        raise ValueError(f"kalman_matched_to_pll: parameter 'r' = {r!r} is outside the "
                         "accepted range (0, inf) s")
    p = cf_pll.spec().resolve(pll_values, owner="kalman_matched_to_pll")
    out = {"r": float(r), "omega_o": p["omega_o"]}
    for (k1, k2), (qx, q) in (((p["omega_o"] * p["Kp_w"], p["omega_o"] * p["Ki_w"]),
                               ("q_theta", "q_omega")),
                              ((p["Kp_r"], p["Ki_r"]), ("q_ell", "q_rho"))):
        if k1**2 < 2 * k2:
            raise ValueError(f"kalman_matched_to_pll: the PLL loop with k1 = {k1:g}, k2 = "
                             f"{k2:g} is damped below 1/sqrt(2) (k1^2 < 2 k2); no Kalman "
                             "filter of this model has its poles")
        out[q], out[qx] = r * k2**2, r * (k1**2 - 2 * k2)
    return out


def make_estimator(kind: str, *, noise_density: float = 1e-7, name: str | None = None,
                   **values: Any):
    """The block of an estimator kind (:data:`ESTIMATOR_KINDS`) with parameters ``values``.

    ``noise_density`` is the r of ``"kalman_pll"`` (:func:`kalman_matched_to_pll`, whose
    ``values`` are the PLL's).
    """
    if kind not in ESTIMATOR_KINDS:
        raise ValueError(f"make_estimator: parameter 'kind' = {kind!r} is not one of "
                         f"{list(ESTIMATOR_KINDS)}")
    name = name or kind
    if kind == "kalman":
        return cf_kalman(name=name, **values)
    if kind == "kalman_pll":
        return cf_kalman(name=name, **kalman_matched_to_pll(noise_density, **values))
    if kind == "pll":
        return cf_pll(name=name, **values)
    return cf_filter(name=name, **values)


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class EstimatorRow:
    """Figures of one estimator (rho in 1/s, omega in rad/s, times in s)."""

    kind: str
    label: str
    values: Mapping[str, float]
    bandwidth_rho_rad_s: float
    bandwidth_omega_rad_s: float
    bias_rho: float
    bias_omega: float
    lag_rho_s: float
    lag_omega_s: float
    lag_rho_analytic_s: float | None
    lag_omega_analytic_s: float | None
    noise_std_rho: float
    noise_std_omega: float
    noise_std_rho_linear: float
    noise_std_omega_linear: float


@dataclass(frozen=True)
class EstimatorComparison:
    """Result of :func:`compare_estimators` (settings, one row per estimator, traces).

    ``traces`` holds the arrays of the figure: ``t_ramp`` with the true and estimated
    omega deviation of the frequency ramp per kind (``omega_ramp_<kind>``, rad/s), and
    ``t_noise`` with a window of the noisy estimates (``omega_noise_<kind>``,
    ``rho_noise_<kind>``).
    """

    sigma: float
    T_s: float
    substeps: int
    t_noise: float
    rho0: float
    domega0: float
    a_rho: float
    a_omega: float
    t_settle: float
    seed: int
    rows: tuple[EstimatorRow, ...]
    traces: Mapping[str, np.ndarray] = field(default_factory=dict, repr=False)

    def row(self, kind: str) -> EstimatorRow:
        """The row of one estimator kind."""
        for r in self.rows:
            if r.kind == kind:
                return r
        raise KeyError(f"EstimatorComparison.row: no row {kind!r}; rows: "
                       f"{[r.kind for r in self.rows]}")

    def to_dict(self, *, traces: bool = False) -> dict[str, Any]:
        """JSON-ready dictionary (``inf``/``nan`` as None); arrays only with ``traces``."""
        d = {k: getattr(self, k) for k in ("sigma", "T_s", "substeps", "t_noise", "rho0",
                                          "domega0", "a_rho", "a_omega", "t_settle", "seed")}
        d["rows"] = [asdict(r) for r in self.rows]
        if traces:
            d["traces"] = {k: np.asarray(v).tolist() for k, v in self.traces.items()}
        return json_safe(d)


# --------------------------------------------------------------------------- the runs
def _drive(blk, v: Callable[[float], complex], t: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """Outputs (rho, omega) of ``blk`` for the exact input v(t), at the times t."""
    def f(tt, x):
        vv = v(tt)
        return blk.dynamics(tt, x, np.array([vv.real, vv.imag]))

    sol = solve_ivp(f, (t[0], t[-1]), x0, method="LSODA", t_eval=t, rtol=1e-10, atol=1e-12)
    if not sol.success:
        raise RuntimeError(f"compare_estimators: the run of {blk.name!r} failed: {sol.message}")
    y = np.array([blk.output(tt, sol.y[:, i], np.array([v(tt).real, v(tt).imag]))
                  for i, tt in enumerate(sol.t)])
    names = list(blk.output_labels)
    return np.column_stack([y[:, names.index("rho")], y[:, names.index("omega")]])


def _rk4_held(blk, u: np.ndarray, T_s: float, substeps: int, x0: np.ndarray) -> np.ndarray:
    """(rho, omega) at each sample, the input u[k] (N x 2) held over [k T_s, (k+1) T_s)."""
    rhs, out = blk.dynamics, blk.output
    names = list(blk.output_labels)
    i_r, i_w = names.index("rho"), names.index("omega")
    h = T_s / substeps
    x = np.array(x0, dtype=float)
    y = np.empty((u.shape[0], 2))
    for k, uk in enumerate(u):
        yk = out(0.0, x, uk)
        y[k] = yk[i_r], yk[i_w]
        for _ in range(substeps):
            k1 = rhs(0.0, x, uk)
            k2 = rhs(0.0, x + 0.5 * h * k1, uk)
            k3 = rhs(0.0, x + 0.5 * h * k2, uk)
            k4 = rhs(0.0, x + h * k3, uk)
            x = x + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def _linear_block(blk) -> tuple[np.ndarray, ...]:
    x0 = blk.initial_state([1.0, 0.0])
    A, B, C, D = jacobians(blk, x0, np.array([1.0, 0.0]), method="central-difference")
    names = list(blk.output_labels)
    rows = [names.index("rho"), names.index("omega")]
    return A, B, C[rows], D[rows]


def _zoh_output_std(A, B, C, D, sigma: float, T_s: float) -> np.ndarray:
    """Exact output std at the samples of the linear block under ZOH white noise."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * T_s)
    Phi, Gam = E[:n, :n], E[:n, n:]
    S = sigma**2 * np.eye(m)
    X = sla.solve_discrete_lyapunov(Phi, Gam @ S @ Gam.T)
    return np.sqrt(np.diag(C @ X @ C.T + D @ S @ D.T))


def _bandwidth(A, B, C, D, out: int, inp: int) -> float:
    """-3 dB frequency of estimate/truth: G(s)/s from ln v's component to the output."""
    def mag(w):
        s = 1j * w
        G = C[out] @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B[:, inp]) + D[out, inp]
        return abs(G / s)

    dc = mag(1e-6)
    w = np.logspace(-3, 6, 1200)
    vals = np.array([mag(x) for x in w]) - dc / math.sqrt(2)
    idx = np.nonzero(vals < 0)[0]
    if idx.size == 0:
        return math.inf
    i = int(idx[0])
    return float(brentq(lambda x: mag(x) - dc / math.sqrt(2), w[i - 1], w[i], xtol=1e-9,
                        rtol=1e-12))


def _analytic_lag(kind: str, blk) -> tuple[float | None, float | None]:
    if kind.startswith("kalman"):
        K = steady_state_gain(**blk.values)
        return K[0, 0] / K[2, 0], K[1, 1] / K[3, 1]
    if kind == "pll":
        return 0.0, 0.0
    return None, None


def _label(kind: str, blk) -> str:
    if kind != "kalman":
        return _LABELS[kind]
    K = steady_state_gain(**blk.values)
    return f"Kalman (ω_n = {math.sqrt(K[3, 1]):.4g} rad/s)"


def _check(owner: str, name: str, value: Any, low: float, *, strict: bool = True) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        rng = f"({low:g}, inf)" if strict else f"[{low:g}, inf)"
        raise ValueError(f"{owner}: parameter {name!r} = {value!r} is outside the accepted "
                         f"range {rng}")
    return float(value)


def compare_estimators(kinds: Sequence[str] = ESTIMATOR_KINDS, *, sigma: float = 0.01,
                       T_s: float = 1e-3, substeps: int = 4, t_noise: float = 10.0,
                       t_noise_skip: float = 1.0, rho0: float = 0.05, domega0: float = 1.0,
                       a_rho: float = 0.01, a_omega: float = 0.2 * math.pi,
                       t_settle: float = 12.0, seed: int = 0,
                       kalman: Mapping[str, Any] | None = None,
                       progress: Callable[[str], None] | None = None) -> EstimatorComparison:
    """Bias, lag, noise and bandwidth of the CF estimators (module docstring).

    Parameters
    ----------
    kinds : sequence of str
        Estimators, from :data:`ESTIMATOR_KINDS`.
    sigma : float
        Noise standard deviation on each of v_d, v_q (pu), > 0.
    T_s : float
        Noise sample period (s), > 0; ``"kalman_pll"`` takes r = sigma^2 T_s.
    substeps : int
        RK4 steps per sample of the noise runs, >= 1.
    t_noise, t_noise_skip : float
        Length of the noise statistics (s) and the settling before it (s).
    rho0, domega0 : float
        The constant CF offset of the bias runs (1/s, rad/s).
    a_rho, a_omega : float
        The ramp rates of the lag runs (1/s^2, rad/s^2; default 0.1 Hz/s), nonzero;
        each ramp runs alone (the other CF component held at 0).
    t_settle : float
        Length of the bias and lag runs (s); the error is read at its end.
    seed : int
        Seed of the noise (``numpy.random.default_rng``).
    kalman : mapping, optional
        Parameters of the ``"kalman"`` estimator (:func:`blocks.kalman.cf_kalman`;
        defaults otherwise), checked before any run.

    Returns
    -------
    EstimatorComparison

    Raises
    ------
    ValueError
        Unknown kind, a parameter outside its range.
    """
    owner = "compare_estimators"
    kinds = tuple(kinds)
    for k in kinds:
        if k not in ESTIMATOR_KINDS:
            raise ValueError(f"{owner}: parameter 'kinds' has {k!r}, not one of "
                             f"{list(ESTIMATOR_KINDS)}")
    if not kinds:
        raise ValueError(f"{owner}: parameter 'kinds' is empty; give at least one of "
                         f"{list(ESTIMATOR_KINDS)}")
    sigma, T_s = _check(owner, "sigma", sigma, 0.0), _check(owner, "T_s", T_s, 0.0)
    t_noise = _check(owner, "t_noise", t_noise, 0.0)
    t_noise_skip = _check(owner, "t_noise_skip", t_noise_skip, 0.0, strict=False)
    t_settle = _check(owner, "t_settle", t_settle, 0.0)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"{owner}: parameter 'substeps' = {substeps!r} is outside the "
                         "accepted range [1, inf) (an integer)")
    for name, val in (("rho0", rho0), ("domega0", domega0)):
        if not (isinstance(val, (int, float)) and math.isfinite(val)):
            raise ValueError(f"{owner}: parameter {name!r} = {val!r} must be finite")
    for name, val in (("a_rho", a_rho), ("a_omega", a_omega)):
        if not (isinstance(val, (int, float)) and math.isfinite(val) and val != 0):
            raise ValueError(f"{owner}: parameter {name!r} = {val!r} must be finite and "
                             "nonzero")
    kalman = dict(kalman or {})
    cf_kalman.spec().resolve(kalman, owner=f"{owner}: kalman")
    r = measurement_density(sigma, T_s)
    n_skip, n_stat = int(round(t_noise_skip / T_s)), int(round(t_noise / T_s))
    rng = np.random.default_rng(seed)
    noise = sigma * rng.standard_normal((n_skip + n_stat, 2))
    u_noise = noise + np.array([1.0, 0.0])
    t_run = np.linspace(0.0, t_settle, 2001)
    lam = rho0 + 1j * domega0
    rows, traces = [], {"t_ramp": t_run, "omega_ramp_true": a_omega * t_run,
                        "t_noise": T_s * np.arange(min(n_stat, 500))}
    for kind in kinds:
        if progress is not None:
            progress(kind)
        blk = make_estimator(kind, noise_density=r, **(kalman if kind == "kalman" else {}))
        x0 = blk.initial_state([1.0, 0.0])
        yb = _drive(blk, lambda tt, lam=lam: np.exp(lam * tt), t_run, x0)
        bias = (yb[-1, 0] - rho0, yb[-1, 1] - OMEGA_O - domega0)

        # the two ramps run apart (a rho ramp alone, then an omega ramp alone): the
        # derivative filter's quadratic error would otherwise mix them
        y_rho = _drive(blk, lambda tt: np.exp(0.5 * a_rho * tt**2) + 0j, t_run, x0)
        y_om = _drive(blk, lambda tt: np.exp(0.5j * a_omega * tt**2), t_run, x0)
        lag = ((a_rho * t_settle - y_rho[-1, 0]) / a_rho,
               (a_omega * t_settle - (y_om[-1, 1] - OMEGA_O)) / a_omega)
        yn = _rk4_held(blk, u_noise, T_s, substeps, x0)[n_skip:]
        std = np.std(yn, axis=0, ddof=1)
        A, B, C, D = _linear_block(blk)
        std_lin = _zoh_output_std(A, B, C, D, sigma, T_s)
        lag_a = _analytic_lag(kind, blk)
        rows.append(EstimatorRow(
            kind=kind, label=_label(kind, blk), values=dict(blk.values),
            bandwidth_rho_rad_s=_bandwidth(A, B, C, D, 0, 0),
            bandwidth_omega_rad_s=_bandwidth(A, B, C, D, 1, 1),
            bias_rho=float(bias[0]), bias_omega=float(bias[1]),
            lag_rho_s=float(lag[0]), lag_omega_s=float(lag[1]),
            lag_rho_analytic_s=lag_a[0], lag_omega_analytic_s=lag_a[1],
            noise_std_rho=float(std[0]), noise_std_omega=float(std[1]),
            noise_std_rho_linear=float(std_lin[0]), noise_std_omega_linear=float(std_lin[1])))
        traces[f"omega_ramp_{kind}"] = y_om[:, 1] - OMEGA_O
        traces[f"omega_noise_{kind}"] = yn[:500, 1] - OMEGA_O
        traces[f"rho_noise_{kind}"] = yn[:500, 0]
    return EstimatorComparison(sigma=sigma, T_s=T_s, substeps=substeps, t_noise=t_noise,
                               rho0=float(rho0), domega0=float(domega0), a_rho=float(a_rho),
                               a_omega=float(a_omega), t_settle=t_settle, seed=int(seed),
                               rows=tuple(rows), traces=traces)


# --------------------------------------------------------------------------- the eta loops
@dataclass(frozen=True)
class LoopRow:
    """One eta loop with one estimator: equilibrium, linearisation, rightmost mode, margins."""

    plant: str
    estimator: str
    estimator_params: Mapping[str, float]
    nstates: int
    residual: float
    rightmost_root: complex
    rightmost_damping: float
    rightmost_frequency_hz: float
    rightmost_dominant: tuple[tuple[str, float], ...]
    estimator_poles: tuple[complex, ...]
    closed_loop_stable: bool
    margins: Mapping[str, Any]
    label: str = ""
    mode_warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class EtaLoopFigures:
    """Result of :func:`eta_loop_figures`."""

    rows: tuple[LoopRow, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (complex numbers as [re, im])."""
        return json_safe({"rows": [asdict(r) for r in self.rows]})


def eta_loop_figures(plants: Sequence[str] = ("thevenin", "wscc9"),
                     estimators: Sequence[tuple[str, str, Mapping[str, Any]]] = (
                         ("filter", "filter", {}), ("pll", "pll", {}),
                         ("kalman", "kalman", {})),
                     *, progress: Callable[[str], None] | None = None) -> EtaLoopFigures:
    """Build each eta loop with each estimator, linearise it, report its modes and margins.

    Parameters
    ----------
    plants : sequence of {"thevenin", "wscc9"}
    estimators : sequence of (label, kind, params)
        A row label, ``IBRConfig.estimator`` and ``IBRConfig.estimator_params``.

    Returns
    -------
    EtaLoopFigures
        One row per (plant, estimator): states, equilibrium residual, the rightmost
        mode (structural zero modes |s| < 1e-3 left out) with its damping, frequency
        and dominant states, the poles of the estimator states' own block (est_k),
        and the margins of the loop opened at the eta current
        (:func:`etadesign.analysis.margins.mimo_margins` on the design study's grid
        :data:`etadesign.studies.design.MARGIN_OMEGA`, gated on stability).
    """
    from etadesign.ibr import ESTIMATORS, IBRConfig, build_closed_loop
    from etadesign.plants import thevenin_plant, wscc9_plant

    makers = {"thevenin": thevenin_plant, "wscc9": wscc9_plant}
    for p in plants:
        if p not in makers:
            raise ValueError(f"eta_loop_figures: parameter 'plants' has {p!r}, not one of "
                             f"{sorted(makers)}")
    for _, kind, _ in estimators:
        if kind not in ESTIMATORS:
            raise ValueError(f"eta_loop_figures: estimator {kind!r} is not one of "
                             f"{list(ESTIMATORS)}")
    rows = []
    for pname in plants:
        plant = makers[pname]()
        for label, kind, params in estimators:
            if progress is not None:
                progress(f"{pname}/{label}")
            cl = build_closed_loop(plant, IBRConfig(control="eta", estimator=kind,
                                                    estimator_params=dict(params)))
            lin = linearise(cl)
            ev = np.linalg.eigvals(lin.A)
            ev = ev[np.abs(ev) >= 1e-3]                 # structural zero modes left out
            root = complex(ev[np.argmax(ev.real)])
            f_hz = abs(root.imag) / (2 * math.pi)
            # the rightmost mode's row (the band keeps the repeated real filter poles out)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                band = mode_table(lin.A, list(lin.state_labels), sort="real",
                                  f_min_hz=0.999 * f_hz, f_max_hz=1.001 * f_hz) \
                    if f_hz > 0 else []
            top = min(band, key=lambda md: abs(md.eigenvalue - root), default=None)
            est = [s for s in cl.sys.syslist if s.name == "est_k"][0]
            ea = jacobians(est, est.initial_state([1.0, 0.0]), np.array([1.0, 0.0]),
                           method="central-difference")[0]
            ol = open_loop_at(cl, list(ETA_CURRENT))
            m = mimo_margins(ol.loop_transfer(), omega=MARGIN_OMEGA, zero_tol=1e-3,
                             rightmost_root=root)
            rows.append(LoopRow(
                plant=pname, estimator=kind, estimator_params=dict(est.values),
                nstates=int(cl.nstates), residual=float(cl.residual),
                rightmost_root=root, rightmost_damping=-root.real / abs(root),
                rightmost_frequency_hz=f_hz,
                rightmost_dominant=() if top is None else
                tuple((str(n), float(v)) for n, v in top.dominant),
                estimator_poles=tuple(sorted((complex(z) for z in np.linalg.eigvals(ea)),
                                             key=lambda z: (z.real, z.imag))),
                closed_loop_stable=bool(root.real < 0), label=label,
                mode_warnings=tuple(str(w.message) for w in caught),
                margins=m.as_dict()))
    return EtaLoopFigures(tuple(rows))


# --------------------------------------------------------------------------- bandwidth
@dataclass(frozen=True)
class KalmanThreshold:
    """Result of :func:`kalman_stability_threshold`.

    Attributes
    ----------
    plant : str
    omega_n : tuple of float
        The natural frequencies tried (rad/s), in the order tried.
    rightmost_real : tuple of float
        The eta loop's rightmost real part at each (1/s; structural zero modes left out).
    threshold_rad_s : float
        The smallest omega_n found stable (the bracket's upper end).
    bracket_rad_s : tuple of float
        (unstable, stable) natural frequencies around the threshold.
    """

    plant: str
    omega_n: tuple[float, ...]
    rightmost_real: tuple[float, ...]
    threshold_rad_s: float
    bracket_rad_s: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return json_safe(asdict(self))


def kalman_stability_threshold(plant: str = "thevenin", *, r: float = 1e-7,
                               low: float = 10.0, high: float = 1e4,
                               rel_tol: float = 0.02) -> KalmanThreshold:
    r"""Smallest Kalman natural frequency that keeps the eta loop stable (bisection).

    The Kalman estimator with :math:`q_\rho = q_\omega = r\,\omega_n^4` (damping
    :math:`1/\sqrt 2`, :func:`blocks.kalman.bandwidth_tuning`) replaces both estimators
    of the eta assembly; the loop is linearised (central differences) and its rightmost
    root, the structural zero modes left out, decides.  Bisection in
    :math:`\log\omega_n` until the bracket is narrower than ``rel_tol``.

    Raises
    ------
    ValueError
        Unknown plant, bad bounds, or no sign change between ``low`` and ``high``.
    """
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import thevenin_plant, wscc9_plant

    makers = {"thevenin": thevenin_plant, "wscc9": wscc9_plant}
    if plant not in makers:
        raise ValueError(f"kalman_stability_threshold: parameter 'plant' = {plant!r} is not "
                         f"one of {sorted(makers)}")
    r = _check("kalman_stability_threshold", "r", r, 0.0)
    low = _check("kalman_stability_threshold", "low", low, 0.0)
    high = _check("kalman_stability_threshold", "high", high, low)
    rel_tol = _check("kalman_stability_threshold", "rel_tol", rel_tol, 0.0)
    pl = makers[plant]()
    tried: list[tuple[float, float]] = []

    def right(wn: float) -> float:
        cl = build_closed_loop(pl, IBRConfig(control="eta", estimator="kalman",
                                             estimator_params=bandwidth_tuning(wn, r=r)))
        ev = np.linalg.eigvals(linearise(cl, method="central-difference").A)
        val = float(ev[np.abs(ev) >= 1e-3].real.max())
        tried.append((wn, val))
        return val

    lo_v, hi_v = right(low), right(high)
    if not (lo_v >= 0 > hi_v):
        raise ValueError(f"kalman_stability_threshold: no stability change between 'low' = "
                         f"{low:g} (rightmost {lo_v:+.3g}) and 'high' = {high:g} (rightmost "
                         f"{hi_v:+.3g}) rad/s")
    while high / low > 1 + rel_tol:
        mid = math.sqrt(low * high)
        if right(mid) < 0:
            high = mid
        else:
            low = mid
    return KalmanThreshold(plant=plant, omega_n=tuple(w for w, _ in tried),
                           rightmost_real=tuple(v for _, v in tried), threshold_rad_s=high,
                           bracket_rad_s=(low, high))
