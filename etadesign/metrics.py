"""Metrics of a simulated response: complex frequency, the index mu, nadir, RoCoF.

Conventions: rho in 1/s, omega in rad/s, the CF deviation from the steady
state is :math:`\\eta - \\jmath\\omega_o = \\rho + \\jmath(\\omega - \\omega_o)`, so mu is
dimensionless (DESIGN: rho and omega on the same scale).

The index of bus r,

.. math::

    \\mu_r(t) = \\int_0^t |\\eta_r - \\jmath\\omega_o|\\, d\\tau
             = \\int_0^t \\sqrt{\\rho_r^2 + (\\omega_r - \\omega_o)^2}\\, d\\tau,

is the arc length of :math:`\\ln \\bar v_r(t)` in the complex plane (the
network frame rotates at omega_o, so :math:`d \\ln \\bar v/dt = \\eta - \\jmath\\omega_o`).
That reading defines it across the jumps of algebraic voltages at an event:
a jump counts by its chord :math:`|\\Delta \\ln \\bar v|`.  Two variants:

* ``exact``: the model's own CF (the time derivative of the algebraic
  voltage along the trajectory) integrated by the trapezoidal rule, plus the
  chords at event jumps;
* ``measured``: the CF of a meter, a first-order derivative filter of
  time constant 10 ms on the bus voltage (``blocks.estimators.cf_filter``),
  integrated by the trapezoidal rule; it sees no jumps.
"""

from __future__ import annotations

import numpy as np

__all__ = ["complex_frequency", "cumulative_mu", "arc_length_mu", "frequency_nadir", "rocof",
           "signed_rocof", "value_at", "mu_split"]


def complex_frequency(v_d: np.ndarray, v_q: np.ndarray, dv_d: np.ndarray, dv_q: np.ndarray,
                      omega_o: float) -> tuple[np.ndarray, np.ndarray]:
    """rho and omega of a Park vector from its value and dq-frame derivative.

    :math:`\\rho = (v_d\\dot v_d + v_q\\dot v_q)/|v|^2`,
    :math:`\\omega = \\omega_o + (v_d\\dot v_q - v_q\\dot v_d)/|v|^2`.
    """
    den = np.asarray(v_d) ** 2 + np.asarray(v_q) ** 2
    if np.any(den <= 0):
        raise ValueError("complex_frequency: the voltage vanishes; the CF is undefined there")
    return (v_d * dv_d + v_q * dv_q) / den, omega_o + (v_d * dv_q - v_q * dv_d) / den


def cumulative_mu(t: np.ndarray, rho: np.ndarray, d_omega: np.ndarray,
                  jumps: np.ndarray | None = None) -> np.ndarray:
    """Cumulative mu(t) by the trapezoidal rule, plus chords at repeated time points.

    Parameters
    ----------
    t : array
        Time, non-decreasing; a repeated time marks an event (left and right
        values of the algebraic signals).
    rho, d_omega : array
        rho (1/s) and omega - omega_o (rad/s).
    jumps : array, optional
        ``|Δ ln v|`` for each interval; used where ``dt == 0``.
    """
    t = np.asarray(t, float)
    mag = np.hypot(rho, d_omega)
    dt = np.diff(t)
    if np.any(dt < 0):
        raise ValueError("cumulative_mu: time must be non-decreasing")
    inc = 0.5 * dt * (mag[1:] + mag[:-1])
    if jumps is not None:
        inc = np.where(dt == 0, jumps, inc)
    return np.concatenate([[0.0], np.cumsum(inc)])


def log_voltage(v_d: np.ndarray, v_q: np.ndarray) -> np.ndarray:
    """ln v = ln|v| + j angle, the angle unwrapped along the samples."""
    return np.log(np.hypot(v_d, v_q)) + 1j * np.unwrap(np.arctan2(v_q, v_d))


def arc_length_mu(v_d: np.ndarray, v_q: np.ndarray) -> np.ndarray:
    """Cumulative arc length of the sampled ln v (polyline), the mu identity's other side."""
    lv = log_voltage(v_d, v_q)
    return np.concatenate([[0.0], np.cumsum(np.abs(np.diff(lv)))])


def value_at(t: np.ndarray, y: np.ndarray, t_at: float) -> float:
    """Linear interpolation of ``y`` at ``t_at`` (right value at a repeated time)."""
    t = np.asarray(t, float)
    if t_at < t[0] or t_at > t[-1]:
        raise ValueError(f"value_at: t = {t_at} s is outside the response [{t[0]}, {t[-1]}] s")
    i = int(np.searchsorted(t, t_at, side="right")) - 1
    i = min(max(i, 0), len(t) - 2)
    t0, t1 = t[i], t[i + 1]
    if t1 == t0:
        return float(y[i + 1])
    return float(y[i] + (y[i + 1] - y[i]) * (t_at - t0) / (t1 - t0))


def frequency_nadir(t: np.ndarray, f_pu: np.ndarray, f_nom: float = 60.0,
                    t_from: float = 0.0) -> float:
    """Nadir *deviation*: the lowest frequency after ``t_from`` minus nominal, in Hz (<= 0).

    Sign convention (shared with :func:`signed_rocof`): negative below nominal.
    """
    sel = np.asarray(t) >= t_from
    return float(min(0.0, (np.min(np.asarray(f_pu)[sel]) - 1.0) * f_nom))


def _windowed_slopes(t: np.ndarray, f_pu: np.ndarray, window: float, f_nom: float
                     ) -> np.ndarray:
    """(f(t + window) - f(t)) / window on a grid of window/10 (Hz/s), right values at events."""
    t = np.asarray(t, float)
    f = np.asarray(f_pu, float) * f_nom
    if not (window > 0):
        raise ValueError(f"rocof: parameter 'window' = {window!r} is outside (0, inf) s")
    tg = np.arange(t[0], t[-1] - window, window / 10)
    if tg.size == 0:
        return np.zeros(1)
    _, keep = np.unique(t[::-1], return_index=True)        # last sample at a repeated time
    idx = len(t) - 1 - keep
    fa = np.interp(tg, t[idx], f[idx])
    fb = np.interp(tg + window, t[idx], f[idx])
    return (fb - fa) / window


def signed_rocof(t: np.ndarray, f_pu: np.ndarray, window: float = 0.1,
                 f_nom: float = 60.0) -> float:
    """RoCoF of largest magnitude over a sliding window (default 100 ms), signed, in Hz/s.

    :math:`\\max_{|\\cdot|} (f(t+T_w) - f(t))/T_w`: negative for a falling frequency, the
    sign convention of :func:`frequency_nadir` (a load step gives a negative nadir
    deviation and a negative RoCoF).  The window mirrors how protection measures RoCoF;
    with a window it stays finite where an algebraic bus frequency jumps.
    """
    slopes = _windowed_slopes(t, f_pu, window, f_nom)
    return float(slopes[np.argmax(np.abs(slopes))])


def rocof(t: np.ndarray, f_pu: np.ndarray, window: float = 0.1, f_nom: float = 60.0) -> float:
    """Largest |RoCoF| in Hz/s over a sliding window (default 100 ms): ``|signed_rocof|``."""
    return abs(signed_rocof(t, f_pu, window, f_nom))


def mu_split(t: np.ndarray, mu: np.ndarray, t_event: float, t_fast: float,
             t_mu: float) -> dict[str, float]:
    """Where a cumulative mu comes from: the event's jump, the first ``t_fast`` s, the rest.

    ``jump``: mu's step at the repeated time ``t_event`` (the chord |Δ ln v| of the
    algebraic jump; 0 for a meter, which sees no jump); ``fast``: the growth over
    (t_event, t_event + t_fast]; ``rest``: from there to ``t_mu``; ``before``: mu at the
    event.  ``before + jump + fast + rest = mu(t_mu)``.
    """
    t = np.asarray(t, float)
    mu = np.asarray(mu, float)
    if not (t[0] <= t_event < t_event + t_fast <= t_mu <= t[-1]):
        raise ValueError(f"mu_split: need t[0] <= t_event < t_event + t_fast <= t_mu <= t[-1]; "
                         f"got t_event = {t_event}, t_fast = {t_fast}, t_mu = {t_mu}, "
                         f"run [{t[0]}, {t[-1]}] s")
    i_left = int(np.searchsorted(t, t_event, side="left"))
    i_right = int(np.searchsorted(t, t_event, side="right")) - 1
    before = float(mu[i_left]) if t[i_left] == t_event else value_at(t, mu, t_event)
    after = float(mu[i_right]) if t[i_right] == t_event else before
    fast = value_at(t, mu, t_event + t_fast)
    end = value_at(t, mu, t_mu)
    return {"before": before, "jump": after - before, "fast": fast - after, "rest": end - fast}
