r"""The sampled controller: c2d of the controller's linear parts, the limiter kept, one
sample of computation delay.

The continuous parts ``pre`` and ``post`` of a :class:`ControllerModel`
(:mod:`etadesign.design.controller_split`) are discretised; the limiter is evaluated at
every sample.

Discretisation at :math:`T = 1/f_s` (``control.sample_system``):

* ``method="zoh"``: :math:`\Phi = e^{AT}`, :math:`\Gamma = \int_0^T e^{A\tau}d\tau\,B` for
  every input of ``pre`` and ``post``;
* ``method="tustin"``: :math:`s = \frac{2}{T}\frac{z-1}{z+1}` for the measurement input of
  ``pre`` and for ``post``.  The back-calculation :math:`\bar\imath_{wu}`, a nonlinear signal
  computed at the sample from :math:`\bar\imath^{ref}` (which a Tustin channel would feed
  straight through, an algebraic loop through the limiter), enters ``pre`` through a parallel
  zero-order-hold channel (same A, B_wu, C; no feedthrough) in both methods.

One sample of computation delay: the current computed from the sample at :math:`kT` is applied
over :math:`[(k+1)T, (k+2)T)`, :math:`u_k = \hat u_{k-1}` (a factor :math:`z^{-1}`).
The update step, in the order the generated C code runs it::

    u_apply = u_next                       (computed at the previous sample)
    dy = y - y0
    dz = Cp xp + Dp_y dy                   z = z0 + dz = (i_ref, i_eta)
    (i_lim, i_wu, sigma) = limiter(z)      dl = i_lim - l0,  dw = i_wu - w0
    u_next = u0 + Cq xq + Dq dl
    xp = Ap xp + Bp_y dy + Bp_w dw ;  xq = Aq xq + Bq dl

Functions
---------
discretise
    Sample the controller at a rate.
check_rate, check_method
    The accepted sample rates and methods.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np

from etadesign.design.controller_split import ControllerModel, close_limiter, limiter_outputs

__all__ = ["METHODS", "RATE_RANGE", "DiscreteController", "check_method", "check_rate",
           "discretise"]

#: Discretisation methods.
METHODS = ("tustin", "zoh")
#: Sample rates (Hz) accepted.
RATE_RANGE = (10.0, 1e7)


# --------------------------------------------------------------------------- checks
def check_rate(owner: str, rate: Any, name: str = "rate") -> float:
    """A sample rate in :data:`RATE_RANGE` Hz, as a float (TypeError, ValueError naming
    ``owner`` and the parameter ``name`` otherwise)."""
    if isinstance(rate, (bool, np.bool_)) or not isinstance(rate, numbers.Real):
        raise TypeError(f"{owner}: parameter {name!r} = {rate!r} has type "
                        f"{type(rate).__name__}; expected a real number in "
                        f"[{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
    r = float(rate)
    if not (math.isfinite(r) and RATE_RANGE[0] <= r <= RATE_RANGE[1]):
        raise ValueError(f"{owner}: parameter {name!r} = {rate!r} is outside the accepted "
                         f"range [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
    return r


def check_method(owner: str, method: Any) -> str:
    """A discretisation method of :data:`METHODS` (ValueError naming ``owner`` otherwise)."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"{owner}: parameter 'method' = {method!r} is not one of "
                         f"{list(METHODS)}")
    return method


# --------------------------------------------------------------------------- c2d
@dataclass(frozen=True)
class DiscreteController:
    r"""The sampled controller: discrete linear parts, the limiter, one sample of delay.

    .. math::

        z_k = z_0 + C_p x_{p,k} + D_{py}\Delta y_k, \quad
        (l_k, w_k, \sigma_k) = \mathrm{lim}(z_k), \quad
        \hat u_k = u_0 + C_q x_{q,k} + D_q (l_k - l_0), \quad u_{k+1} = \hat u_k,

        x_{p,k+1} = A_p x_{p,k} + B_{py}\Delta y_k + B_{pw}(w_k - w_0), \quad
        x_{q,k+1} = A_q x_{q,k} + B_q (l_k - l_0).

    Ports
    -----
    =========  ==============================================================
    input      ``model.measurements``: v_h_d, v_h_q, v_h_mag, v_k_d, v_k_q,
               i_hk_d, i_hk_q, cos, sin (pu, network frame; cos, sin of the
               control-frame angle)
    output     ``model.outputs``: i_d, i_q (pu, control frame), applied over
               the next sample interval
    internal   z = (i_ref_d, i_ref_q, i_eta_d, i_eta_q); limiter outputs
               (i_lim_d, i_lim_q, i_wu_d, i_wu_q, sigma)
    =========  ==============================================================

    Attributes
    ----------
    pre, post : control.StateSpace
        Discrete (``dt = 1/rate_hz``); ports as :class:`ControllerModel`'s.
    rate_hz, dt : float
    method : {"tustin", "zoh"}
    model : ControllerModel
        The continuous controller it was sampled from.
    """

    pre: ct.StateSpace
    post: ct.StateSpace
    rate_hz: float
    dt: float
    method: str
    model: ControllerModel

    # -- linear views -------------------------------------------------------
    def linear(self, *, delay: bool = True) -> ct.StateSpace:
        """K_d(z): measurements -> current input, limiter linearised, z^-1 if ``delay``."""
        m = self.model
        K = close_limiter(self.pre, self.post, m.limiter_jacobian_matrix, m.n_meas,
                           m.measurements, m.outputs, dt=self.dt)
        if not delay:
            return K
        A, B, C, D = (np.asarray(M, dtype=float) for M in (K.A, K.B, K.C, K.D))
        n, nu, ny = A.shape[0], C.shape[0], B.shape[1]
        Ad = np.block([[A, np.zeros((n, nu))], [C, np.zeros((nu, nu))]])
        Bd = np.vstack([B, D])
        Cd = np.hstack([np.zeros((nu, n)), np.eye(nu)])
        return ct.ss(Ad, Bd, Cd, np.zeros((nu, ny)), self.dt, inputs=list(m.measurements),
                     outputs=list(m.outputs), name="K_d")

    def matrices(self) -> dict[str, np.ndarray]:
        """The update step's coefficients (names as in the module docstring and the C code)."""
        m = self.model
        ny = m.n_meas
        Bp, Dp = np.asarray(self.pre.B, dtype=float), np.asarray(self.pre.D, dtype=float)
        return {"Ap": np.asarray(self.pre.A, dtype=float), "Bpy": Bp[:, :ny], "Bpw": Bp[:, ny:],
                "Cp": np.asarray(self.pre.C, dtype=float), "Dpy": Dp[:, :ny],
                "Aq": np.asarray(self.post.A, dtype=float),
                "Bq": np.asarray(self.post.B, dtype=float),
                "Cq": np.asarray(self.post.C, dtype=float),
                "Dq": np.asarray(self.post.D, dtype=float),
                "y0": m.y0, "z0": m.z0, "l0": m.l0, "u0": m.u0}

    def limits(self) -> dict[str, float]:
        """The limiter's parameter values."""
        return {k: float(v) for k, v in self.model.limiter.values.items()}

    # -- the nonlinear update -------------------------------------------------
    def run(self, y: Any) -> dict[str, np.ndarray]:
        """Run the update step over measurement samples from the operating point.

        Parameters
        ----------
        y : array_like, shape (N, n_meas)
            Absolute measurements at the samples (columns ``model.measurements``).

        Returns
        -------
        dict
            ``u`` (N, n_out): current input applied over each sample interval (the previous
            sample's result); ``z`` (N, 4): ``i_ref_d, i_ref_q, i_eta_d, i_eta_q``;
            ``limiter`` (N, 5): ``i_lim_d, i_lim_q, i_wu_d, i_wu_q, sigma``.
        """
        Y = np.asarray(y, dtype=float)
        m = self.model
        if Y.ndim != 2 or Y.shape[1] != m.n_meas or not np.all(np.isfinite(Y)):
            raise ValueError(f"DiscreteController.run: parameter 'y' must be a finite array "
                             f"of shape (N, {m.n_meas}); got shape {Y.shape}")
        M = self.matrices()
        xp = np.zeros(M["Ap"].shape[0])
        xq = np.zeros(M["Aq"].shape[0])
        u_next = m.u0.copy()
        U, Z, L = np.zeros((len(Y), len(m.u0))), np.zeros((len(Y), 4)), np.zeros((len(Y), 5))
        for k, yk in enumerate(Y):
            U[k] = u_next
            dy = yk - m.y0
            z = m.z0 + (M["Cp"] @ xp + M["Dpy"] @ dy)
            lo = limiter_outputs(m.limiter, z)
            dl = lo[:2] - m.l0[:2]
            dw = lo[2:4] - m.l0[2:4]
            u_next = m.u0 + (M["Cq"] @ xq + M["Dq"] @ dl)
            xp = M["Ap"] @ xp + M["Bpy"] @ dy + M["Bpw"] @ dw
            xq = M["Aq"] @ xq + M["Bq"] @ dl
            Z[k], L[k] = z, lo
        return {"u": U, "z": Z, "limiter": L}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready coefficients and limits (the content of ``controller.json``)."""
        m = self.model
        return {
            "format": "etadesign discrete controller 1",
            "case": m.case, "method": self.method, "rate_hz": self.rate_hz, "dt_s": self.dt,
            "computation_delay_samples": 1,
            "measurements": list(m.measurements), "outputs": list(m.outputs),
            "limiter_inputs": ["i_ref_d", "i_ref_q", "i_eta_d", "i_eta_q"],
            "limiter_outputs": list(m.limiter.output_labels),
            "limits": self.limits(), "params": dict(m.params),
            "update": ("u_apply = u_next; dy = y - y0; z = z0 + Cp xp + Dpy dy; "
                       "(i_lim, i_wu, sigma) = limiter(z); dl = i_lim - l0[0:2]; "
                       "dw = i_wu - l0[2:4]; u_next = u0 + Cq xq + Dq dl; "
                       "xp = Ap xp + Bpy dy + Bpw dw; xq = Aq xq + Bq dl"),
            "matrices": {k: np.asarray(v).tolist() for k, v in self.matrices().items()},
        }


def discretise(model: ControllerModel, rate_hz: float, method: str = "tustin"
               ) -> DiscreteController:
    """Sample the controller at ``rate_hz`` (module docstring).

    Parameters
    ----------
    model : ControllerModel
    rate_hz : float
        Sample rate, in [10, 1e7] Hz.
    method : {"tustin", "zoh"}

    Returns
    -------
    DiscreteController
    """
    if not isinstance(model, ControllerModel):
        raise TypeError(f"discretise: parameter 'model' = {model!r} has type "
                        f"{type(model).__name__}; expected a ControllerModel")
    rate = check_rate("discretise", rate_hz, "rate_hz")
    method = check_method("discretise", method)
    T = 1.0 / rate
    ny = model.n_meas
    p = model.pre
    A, B, C, D = (np.asarray(M, dtype=float) for M in (p.A, p.B, p.C, p.D))
    if method == "zoh":
        pre_d = ct.sample_system(p, T, "zoh")
    else:
        by = ct.sample_system(ct.ss(A, B[:, :ny], C, D[:, :ny]), T, "tustin")
        bw = ct.sample_system(ct.ss(A, B[:, ny:], C, np.zeros((C.shape[0], B.shape[1] - ny))),
                              T, "zoh")
        n, nw = A.shape[0], B.shape[1] - ny
        pre_d = ct.ss(np.block([[by.A, np.zeros((n, n))], [np.zeros((n, n)), bw.A]]),
                      np.block([[by.B, np.zeros((n, nw))], [np.zeros((n, ny)), bw.B]]),
                      np.hstack([by.C, bw.C]), np.hstack([by.D, np.zeros((C.shape[0], nw))]),
                      T, inputs=list(p.input_labels), outputs=list(p.output_labels),
                      name="pre")
    post_d = ct.sample_system(model.post, T, method)
    return DiscreteController(pre=pre_d, post=post_d, rate_hz=rate, dt=T, method=method,
                              model=model)

