r"""Ornstein-Uhlenbeck noise, sampled exactly on a fixed step.

The process of rate (noise speed) :math:`\alpha \ge 0` and stationary standard deviation
:math:`\sigma`,

.. math::

    d\xi = -\alpha\,\xi\,dt + \sigma\sqrt{2\alpha}\,dW,

has the exact transition over a step :math:`h`

.. math::

    \xi_{n+1} = a\,\xi_n + b\,\varepsilon_n, \qquad a = e^{-\alpha h}, \qquad
    b = \sigma\sqrt{1 - a^2}, \qquad \varepsilon_n \sim N(0, 1)\ \text{i.i.d.},

with no discretisation error in its law: started from :math:`\xi_0 = 0`,
:math:`\mathrm{Var}\,\xi_n = \sigma^2 (1 - a^{2n})` and, once stationary,
:math:`\mathrm{corr}(\xi_n, \xi_{n+k}) = a^k = e^{-\alpha k h}`.  The rate is the inverse
of the correlation time, :math:`\alpha = 1/\tau`; :math:`1/(2\alpha)` is the time
constant at which the variance reaches :math:`\sigma^2`.

Rate 0 is the limit :math:`a = 1`, :math:`b = 0`: the process keeps its initial value,
zero here, so a run at noise speed 0 is the deterministic run (the noise never starts).

==========  ==========================================  ======================
quantity    meaning                                      unit
==========  ==========================================  ======================
rate        :math:`\alpha`, noise speed                  1/s (the method's pu/s)
sigma       stationary standard deviation                the input's unit
dt          step :math:`h`                               s
a, b        transition coefficients                      -, the input's unit
==========  ==========================================  ======================
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

__all__ = ["ou_coefficients", "check_rate"]


def check_rate(owner: str, name: str, value: Any) -> float:
    """A noise speed as a float; ``ValueError``/``TypeError`` unless a finite real >= 0."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{owner}: parameter {name!r} = {value!r} has type "
                        f"{type(value).__name__}; expected a real number in the accepted "
                        "range [0, inf) 1/s")
    if not (math.isfinite(value) and value >= 0):
        raise ValueError(f"{owner}: parameter {name!r} = {value!r} is outside the accepted "
                         "range [0, inf) 1/s")
    return float(value)


def ou_coefficients(rate: Any, sigma: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact one-step coefficients :math:`a = e^{-\alpha h}`, :math:`b = \sigma\sqrt{1-a^2}`.

    Parameters
    ----------
    rate : float or array_like
        Rate :math:`\alpha \ge 0` (1/s) of each process; ``inf`` is refused (white noise
        has no value at a point).
    sigma : float or array_like
        Stationary standard deviation of each process (>= 0).
    dt : float
        Step (s, > 0).

    Returns
    -------
    a, b : ndarray
        Broadcast to a common shape (1-D).
    """
    rate = np.atleast_1d(np.asarray(rate, dtype=float))
    sigma = np.atleast_1d(np.asarray(sigma, dtype=float))
    if not (np.all(np.isfinite(rate)) and np.all(rate >= 0)):
        raise ValueError(f"ou_coefficients: parameter 'rate' = {rate.tolist()} is outside the "
                         "accepted range [0, inf) 1/s")
    if not (np.all(np.isfinite(sigma)) and np.all(sigma >= 0)):
        raise ValueError(f"ou_coefficients: parameter 'sigma' = {sigma.tolist()} is outside "
                         "the accepted range [0, inf)")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"ou_coefficients: parameter 'dt' = {dt!r} is outside the accepted "
                         "range (0, inf) s")
    a = np.exp(-rate * dt)
    # 1 - a^2 = -expm1(-2 rate dt), exact also for small rate * dt
    b = sigma * np.sqrt(-np.expm1(-2.0 * rate * dt))
    a, b = np.broadcast_arrays(a, b)
    return a.copy(), b.copy()
