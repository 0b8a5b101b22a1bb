r"""Kalman complex-frequency (CF) estimator of a Park vector v = v_d + j v_q.

Process model
-------------
The complex logarithm of the bus voltage in the network frame (rotating at
``omega_o``) is :math:`\ln v = \ln|v| + \jmath\theta`, and its derivative is
the CF deviation, :math:`\tfrac{d}{dt}\ln v = \rho + \jmath(\omega - \omega_o)`.
The estimator's state is

.. math::

    x = [\ell,\ \theta,\ \rho,\ \Delta\omega]^T
      = [\ln|v|,\ \arg v,\ \rho,\ \omega - \omega_o]^T

with the CF a random walk (white noise on its derivative) and the level a
random walk of its own (densities ``q_ell``, ``q_theta``, 0 by default):

.. math::

    \dot x = A x + w, \qquad
    A = \begin{bmatrix} 0 & I_2 \\ 0 & 0 \end{bmatrix}, \qquad
    E[w w^T] = \mathrm{diag}(q_\ell, q_\theta, q_\rho, q_\omega)\,\delta(t - \tau),

    z = \ln v = C x + n, \qquad C = [I_2\ 0], \qquad
    E[n n^T] = \mathrm{diag}(r, r)\,\delta(t - \tau).

Why ln v is the measurement (and not (v_d, v_q))
    * The model is then linear and time-invariant: the Kalman filter is exact
      (no extended filter), its steady-state gain is a constant computed from
      the parameters, and the block is a linear observer in (ln|v|, theta).
      With (v_d, v_q) measured, :math:`h(x) = e^{\ell}(\cos\theta, \sin\theta)`
      is nonlinear and the gain would depend on the state.
    * Isotropic white noise on (v_d, v_q), variance :math:`\sigma^2` per
      component, maps to first order (:math:`\delta\ln v = \delta v / v`)
      onto *uncorrelated* noise of variance :math:`\sigma^2/|v|^2` on each of
      ln|v| and theta, whatever the angle of v: R stays diagonal and
      constant.  For samples every :math:`T_s` the continuous density is
      :math:`r = \sigma^2 T_s/|v|^2` (:func:`measurement_density`).
    * The model splits into two independent double integrators, (ln|v|, rho)
      and (theta, omega - omega_o), whose continuous Riccati equation has a
      closed-form solution (:func:`steady_state_gain`), written once and
      traced with the parameters as symbols (so they stay run-time
      parameters of the compiled loop).
    * theta is never unwrapped: the innovation is the principal value
      :math:`\ln(v/\hat v)`, :math:`\hat v = e^{\hat\ell + \jmath\hat\theta}`,
      i.e. :math:`(\ln|v| - \hat\ell,\ \mathrm{atan2}(\Im(v e^{-\jmath\hat\theta}),
      \Re(v e^{-\jmath\hat\theta})))`, exact for :math:`|\theta - \hat\theta| < \pi`.

Steady-state gain
-----------------
For each pair :math:`\dot\ell = \rho + w_1`, :math:`\dot\rho = w_2`,
:math:`z = \ell + n` the continuous algebraic Riccati equation
:math:`AP + PA^T + Q - PC^TR^{-1}CP = 0` gives
:math:`P_{12} = \sqrt{q_2 r}`, :math:`P_{11} = \sqrt{r(q_1 + 2\sqrt{q_2 r})}`, so

.. math::

    K = P C^T R^{-1}: \qquad k_1 = \sqrt{q_1/r + 2\sqrt{q_2/r}}, \qquad
    k_2 = \sqrt{q_2/r}.

Error dynamics :math:`s^2 + k_1 s + k_2`: for :math:`q_1 = 0` a natural
frequency :math:`\omega_n = (q_2/r)^{1/4}` and damping :math:`1/\sqrt2`.
Transfer from the true rate to the estimate: :math:`k_2/(s^2 + k_1 s + k_2)`
(no zero: the estimate is the filter's state, without feedthrough of the
measurement noise).  To a ramp of the rate, :math:`\dot\rho = a`, the
estimate lags by :math:`\tau = k_1/k_2` (steady error :math:`a k_1/k_2`);
to a constant rate the steady error is zero.

The discrete sampled filter (:class:`DiscreteKalmanCF`) on the same model,
exactly discretised (:func:`discrete_model`), is the checking form: its gain
converges to the solution of the discrete Riccati equation
(:func:`discrete_steady_state_gain`), and :math:`K_d/T_s \to K` as
:math:`T_s \to 0`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
import scipy.linalg as sla

from blocks.core import BlockSpec, Cx, Param, factory
from blocks.ops import EPS2, abs2
from blocks.outer import OMEGA_O

__all__ = ["cf_kalman", "KALMAN_STATES", "BLOCK_STATES", "KalmanModel", "process_model",
           "steady_state_gain", "discrete_model", "discrete_steady_state_gain",
           "measurement_density", "bandwidth_tuning", "DiscreteKalmanCF", "DiscreteRun"]

#: State order of the process model: [ln|v|, theta, rho, omega - omega_o] (1, rad, 1/s,
#: rad/s), the order of :class:`KalmanModel`, :func:`steady_state_gain` and the sampled filter.
KALMAN_STATES = ("ell", "theta", "rho", "dw")

#: States of the block: the same, the two rates in pu of omega_o (rho/omega_o and
#: (omega - omega_o)/omega_o, the SRF-PLL's scale), so that their transients at the voltage
#: jumps of an RMS network (hundreds of 1/s) stay of order one.
BLOCK_STATES = ("ell", "theta", "rho_pu", "dw_pu")

#: The process model's structure (written once): d/dt [ell, theta] = [rho, dw], the CF a
#: random walk; measurement z = [ell, theta].
_A = ((0, 0, 1, 0), (0, 0, 0, 1), (0, 0, 0, 0), (0, 0, 0, 0))
_C = ((1, 0, 0, 0), (0, 1, 0, 0))

_PARAMS = (
    Param("r", 1e-7, "s", "measurement-noise density of ln|v| and of theta (sigma^2 T_s/|v|^2 "
          "for (d, q) noise of variance sigma^2 sampled every T_s)", low=0.0, low_open=True),
    Param("q_rho", 1e5, "1/s^3", "process-noise density of the rho random walk", low=0.0,
          low_open=True),
    Param("q_omega", 1e5, "rad^2/s^3", "process-noise density of the omega random walk",
          low=0.0, low_open=True),
    Param("q_ell", 0.0, "1/s", "process-noise density of ln|v| itself", low=0.0),
    Param("q_theta", 0.0, "rad^2/s", "process-noise density of theta itself", low=0.0),
    Param("omega_o", OMEGA_O, "rad/s", "frame angular frequency", low=0.0, low_open=True),
)


def _pair_gain(q_level: Any, q_rate: Any, r: Any, sqrt: Any) -> tuple[Any, Any]:
    """Closed-form Kalman-Bucy gain (k1, k2) of one double integrator (module docstring)."""
    k2 = sqrt(q_rate / r)
    return sqrt(q_level / r + 2 * k2), k2


def _gain(p: Any, sqrt: Any) -> tuple[tuple[Any, Any], ...]:
    """The 4 x 2 steady-state gain K = P C^T R^-1, rows in :data:`KALMAN_STATES` order."""
    k1r, k2r = _pair_gain(p.q_ell, p.q_rho, p.r, sqrt)
    k1w, k2w = _pair_gain(p.q_theta, p.q_omega, p.r, sqrt)
    return ((k1r, 0), (0, k1w), (k2r, 0), (0, k2w))


def _innovation(x: Any, u: Any, m: Any) -> tuple[Any, Any]:
    """Principal value of ln(v / v_hat): (ln|v| - ell, wrapped theta_v - theta)."""
    v = u.cx("v")
    w = v * Cx(m.cos(x.theta), -m.sin(x.theta))          # v e^{-j theta_hat}
    return m.log(m.abs2(v)) / 2 - x.ell, m.atan2(w.q, w.d)


#: The math namespace of :func:`_innovation` evaluated on floats (the sampled filter).
_NUMERIC = SimpleNamespace(log=math.log, cos=math.cos, sin=math.sin, atan2=math.atan2,
                           abs2=abs2)


def _kalman_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        # the model's state from the block's (rates from pu), its derivative back to pu
        scale = (1, 1, p.omega_o, p.omega_o)
        xs = [getattr(x, n) * c for n, c in zip(BLOCK_STATES, scale, strict=True)]
        e = _innovation(x, u, m)
        K = _gain(p, m.sqrt)
        return {n: (sum(a * s for a, s in zip(_A[i], xs, strict=True))
                    + sum(k * ei for k, ei in zip(K[i], e, strict=True))) / scale[i]
                for i, n in enumerate(BLOCK_STATES)}

    def output(x, u, p, m):
        return {"rho": p.omega_o * x.rho_pu, "omega": p.omega_o * (1 + x.dw_pu),
                "v_mag": m.mag(u.cx("v"))}

    def init(u, p):
        # the regularised |v|^2 of the dynamics: the exact rest point, finite at v = 0
        return {"ell": 0.5 * math.log(u.v_d**2 + u.v_q**2 + EPS2),
                "theta": math.atan2(u.v_q, u.v_d), "rho_pu": 0.0, "dw_pu": 0.0}

    return BlockSpec(
        name="cf_kalman", states=BLOCK_STATES, inputs=("v_d", "v_q"),
        outputs=("rho", "omega", "v_mag"), params=_PARAMS,
        dynamics=dynamics, output=output, init=init,
    )


@factory(_kalman_spec)
def cf_kalman():
    r"""Steady-state Kalman(-Bucy) CF estimator: a linear observer of ln v.

    .. math::

        \dot{\hat x} = A\hat x + K e, \qquad
        e = \ln(v/\hat v) = \begin{bmatrix} \ln|v| - \hat\ell \\
        \mathrm{atan2}(\Im(v e^{-\jmath\hat\theta}), \Re(v e^{-\jmath\hat\theta}))
        \end{bmatrix},

        \hat\rho = \hat x_3, \qquad \hat\omega = \omega_o + \hat x_4,

    the rates held as states in pu of omega_o (``rho_pu`` = :math:`\hat x_3/\omega_o`,
    ``dw_pu`` = :math:`\hat x_4/\omega_o`; :data:`BLOCK_STATES`),

    with the process model and the closed-form gain K of the module
    docstring (:mod:`blocks.kalman`): per pair
    :math:`k_1 = \sqrt{q_x/r + 2\sqrt{q/r}}`, :math:`k_2 = \sqrt{q/r}`
    ((q_x, q) = (q_ell, q_rho) or (q_theta, q_omega)).  Defaults (r = 1e-7 s,
    i.e. 1 % noise per component sampled at 1 ms; q_rho = q_omega = 1e5,
    q_ell = q_theta = 0): :math:`\omega_n = 1000` rad/s, the bandwidth of
    :func:`blocks.estimators.cf_filter`'s default (the eta loops need it:
    their lightly damped electromechanical mode goes unstable below
    omega_n = 400 rad/s on the Thevenin plant, 128 rad/s on the 9-bus
    system), damping 0.707, ramp lag
    :math:`k_1/k_2 = 1.41` ms, zero steady error to
    a constant CF.  Same ports as :func:`blocks.estimators.cf_filter`.

    ::

        v --> [ ln(v / v_hat) ] --e--> [ K ] --+--> d/dt [ell, theta, rho, dw]
                   ^                           |             |
                   +--- v_hat = e^{ell + j theta} <----------+--> rho, omega_o + dw
                                                 (states ell, theta, rho/omega_o, dw/omega_o)
    """


# --------------------------------------------------------------------------- numerical forms
@dataclass(frozen=True)
class KalmanModel:
    """Continuous process model :math:`\\dot x = Ax + w`, :math:`z = Cx + n`.

    Attributes
    ----------
    A, C, Q, R : ndarray
        Shapes (4, 4), (2, 4), (4, 4), (2, 2); Q and R are spectral densities.
    values : dict
        The validated parameter values of :func:`cf_kalman`.
    """

    A: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    values: Mapping[str, float]


def _resolve(values: Mapping[str, Any], owner: str) -> dict[str, float]:
    return _kalman_spec().resolve(values, owner=owner)


def process_model(**values: Any) -> KalmanModel:
    """The process model of :func:`cf_kalman` at the given parameters (defaults otherwise).

    Raises
    ------
    TypeError, ValueError
        Unknown parameter name, value of the wrong type or outside its range.
    """
    p = _resolve(values, "process_model")
    A = np.array(_A, dtype=float)
    C = np.array(_C, dtype=float)
    Q = np.diag([p["q_ell"], p["q_theta"], p["q_rho"], p["q_omega"]])
    R = p["r"] * np.eye(2)
    return KalmanModel(A, C, Q, R, p)


def steady_state_gain(**values: Any) -> np.ndarray:
    """The block's constant gain K (4 x 2), the closed form it is traced with, as numbers."""
    p = _resolve(values, "steady_state_gain")
    return np.array(_gain(SimpleNamespace(**p), math.sqrt), dtype=float)


def measurement_density(sigma: float, T_s: float, v_mag: float = 1.0) -> float:
    """Density r = sigma^2 T_s / |v|^2 of ln v for white (d, q) noise sampled every T_s.

    Parameters
    ----------
    sigma : float
        Standard deviation of the noise on each of v_d and v_q (pu), > 0.
    T_s : float
        Sample period (s), > 0.
    v_mag : float
        Voltage magnitude (pu), > 0.
    """
    for name, val in (("sigma", sigma), ("T_s", T_s), ("v_mag", v_mag)):
        _check_positive("measurement_density", name, val)
    return float(sigma) ** 2 * float(T_s) / float(v_mag) ** 2


def bandwidth_tuning(omega_n: float, *, r: float = 1e-7,
                     omega_n_rho: float | None = None) -> dict[str, float]:
    r"""Noise densities giving the error poles :math:`\omega_n` with damping :math:`1/\sqrt2`.

    With :math:`q_\ell = q_\theta = 0` the closed-form gain gives
    :math:`k_2 = \sqrt{q/r} = \omega_n^2`, :math:`k_1 = \sqrt{2k_2} = \sqrt2\,\omega_n`,
    so :math:`q = r\,\omega_n^4`.

    Parameters
    ----------
    omega_n : float
        Natural frequency of the omega pair (rad/s), > 0.
    r : float
        Measurement-noise density (s), > 0.
    omega_n_rho : float, optional
        Natural frequency of the rho pair (rad/s), > 0; default ``omega_n``.

    Returns
    -------
    dict
        ``{"r", "q_rho", "q_omega", "q_ell", "q_theta"}``, parameters of :func:`cf_kalman`.
    """
    w = _check_positive("bandwidth_tuning", "omega_n", omega_n)
    wr = w if omega_n_rho is None else _check_positive("bandwidth_tuning", "omega_n_rho",
                                                       omega_n_rho)
    r = _check_positive("bandwidth_tuning", "r", r)
    return {"r": r, "q_rho": r * wr**4, "q_omega": r * w**4, "q_ell": 0.0, "q_theta": 0.0}


def _check_positive(owner: str, name: str, val: Any) -> float:
    if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
        raise TypeError(f"{owner}: parameter {name!r} = {val!r} has type {type(val).__name__}; "
                        "expected a real number in the accepted range (0, inf)")
    if not (math.isfinite(val) and val > 0):
        raise ValueError(f"{owner}: parameter {name!r} = {val!r} is outside the accepted "
                         "range (0, inf)")
    return float(val)


def discrete_model(T_s: float, **values: Any) -> tuple[np.ndarray, ...]:
    r"""Exact sampling of the process model at period ``T_s``: F, H, Q_d, R_d.

    :math:`F = e^{AT_s}`, :math:`Q_d = \int_0^{T_s} e^{A\tau} Q e^{A^T\tau} d\tau`
    (Van Loan's block exponential), :math:`H = C`, :math:`R_d = R/T_s` (white
    noise of density R averaged over one sample).  Per pair, :math:`Q_d` is
    ``filterpy.common.Q_continuous_white_noise(2, T_s, q)`` plus :math:`q_x T_s` on the
    level; ``Q_discrete_white_noise`` (a rate increment held over each sample) is
    another process model, not the sampling of this one.
    """
    T_s = _check_positive("discrete_model", "T_s", T_s)
    mod = process_model(**values)
    n = mod.A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -mod.A, mod.Q, mod.A.T
    E = sla.expm(M * T_s)
    F = E[n:, n:].T
    Qd = F @ E[:n, n:]
    return F, mod.C.copy(), 0.5 * (Qd + Qd.T), mod.R / T_s


def discrete_steady_state_gain(T_s: float, **values: Any) -> tuple[np.ndarray, np.ndarray]:
    """Gain and a-priori covariance of the sampled filter in steady state (discrete Riccati).

    Returns
    -------
    K : ndarray (4, 2)
        :math:`K = P^- H^T (H P^- H^T + R_d)^{-1}`.
    P : ndarray (4, 4)
        :math:`P^-`, the stabilising solution of the discrete algebraic Riccati equation
        (``scipy.linalg.solve_discrete_are(F.T, H.T, Q_d, R_d)``).
    """
    F, H, Qd, Rd = discrete_model(T_s, **values)
    P = sla.solve_discrete_are(F.T, H.T, Qd, Rd)
    return P @ H.T @ np.linalg.inv(H @ P @ H.T + Rd), P


@dataclass(frozen=True)
class DiscreteRun:
    """Result of :meth:`DiscreteKalmanCF.run`.

    Attributes
    ----------
    x : ndarray (N, 4)
        A-posteriori estimates after each sample (:data:`KALMAN_STATES` order).
    rho, omega : ndarray (N,)
        The CF estimate: ``x[:, 2]`` and ``omega_o + x[:, 3]``.
    K : ndarray (4, 2)
        Gain of the last update.
    P : ndarray (4, 4)
        A-posteriori covariance after the last sample.
    """

    x: np.ndarray
    rho: np.ndarray
    omega: np.ndarray
    K: np.ndarray
    P: np.ndarray


class DiscreteKalmanCF:
    """The sampled Kalman filter on the process model of :func:`cf_kalman` (checking form).

    Each sample: predict :math:`x^- = F x`, :math:`P^- = F P F^T + Q_d`; update
    :math:`S = H P^- H^T + R_d`, :math:`K = P^- H^T S^{-1}`,
    :math:`x = x^- + K e`, :math:`P = (I - KH) P^- (I - KH)^T + K R_d K^T`
    (Joseph form), with the wrapped innovation
    :math:`e = \\ln(v_k/\\hat v^-)` of the block.

    Parameters
    ----------
    T_s : float
        Sample period (s).
    **values
        Parameters of :func:`cf_kalman` (``r`` is the continuous density; the
        filter uses R_d = r/T_s).
    """

    def __init__(self, T_s: float, **values: Any):
        self.T_s = _check_positive("DiscreteKalmanCF", "T_s", T_s)
        self.values = _resolve(values, "DiscreteKalmanCF")
        self.F, self.H, self.Q, self.R = discrete_model(self.T_s, **values)

    def run(self, v: Any, x0: Any = None, P0: Any = None) -> DiscreteRun:
        """Filter the complex samples ``v`` (v_d + j v_q, one every T_s).

        ``x0`` defaults to [ln|v_0|, arg v_0, 0, 0] and ``P0`` to the steady
        a-priori covariance (:func:`discrete_steady_state_gain`); the first
        sample is predicted from ``x0`` one period earlier.
        """
        v = np.asarray(v, dtype=complex).ravel()
        if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v == 0):
            raise ValueError("DiscreteKalmanCF.run: parameter 'v' must hold finite, nonzero "
                             "samples (at least one)")
        x = (np.array([math.log(abs(v[0])), float(np.angle(v[0])), 0.0, 0.0]) if x0 is None
             else np.array(x0, dtype=float).reshape(4))
        P = (discrete_steady_state_gain(self.T_s, **self.values)[1] if P0 is None
             else np.array(P0, dtype=float).reshape(4, 4))
        F, H, Q, R = self.F, self.H, self.Q, self.R
        eye = np.eye(4)
        out = np.empty((v.size, 4))
        K = np.zeros((4, 2))
        for k, vk in enumerate(v):
            x = F @ x
            P = F @ P @ F.T + Q
            S = H @ P @ H.T + R
            K = np.linalg.solve(S.T, (P @ H.T).T).T
            e = np.array(_innovation(SimpleNamespace(ell=x[0], theta=x[1]),
                                     SimpleNamespace(cx=lambda _s, z=vk: Cx(z.real, z.imag)),
                                     _NUMERIC))
            x = x + K @ e
            IKH = eye - K @ H
            P = IKH @ P @ IKH.T + K @ R @ K.T
            out[k] = x
        return DiscreteRun(out, out[:, 2].copy(), self.values["omega_o"] + out[:, 3], K, P)
