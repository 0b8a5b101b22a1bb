r"""The sampled controller: c2d of the IBR's control blocks, the sampled-data loop, the lowest rate.

The controller is every block of a closed loop between the plant's measurements and the
plant's current input (the CF estimators, the outer loops, the eta-control with its wash-out
and integrator, the rotation and sum of the references, the circle limiter and the inner
current loop; the CF meters only observe and are left out).  It is split at the limiter::

    y (measurements) --> [ pre ] --> i_ref, i_eta --> [ limiter ] --> i_lim --> [ post ] --> u
                           ^                             |                   (inner loop)
                           +----------- i_wu ------------+

* ``pre`` and ``post`` are linearised exactly (:func:`etadesign.analysis.linear.linearise`)
  at the operating point of the closed loop, in deviation variables
  :math:`\Delta y = y - y_0`;
* the limiter stays nonlinear: its block (:func:`blocks.limiter.circle_limiter`) is evaluated
  on the absolute :math:`\bar\imath^{ref} = z_0 + \Delta z` at every sample.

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

Sampled-data loop: the plant linearised exactly, discretised by ZOH at the same T, closed
with the discrete controller (limiter linearised at its operating point, inside the circle:
:math:`\bar\imath_{lim} = \bar\imath^{ref}`, :math:`\bar\imath_{wu} = 0`).  Stable when every
eigenvalue lies inside the unit circle; modes :math:`s = \ln(z)/T`, damping
:math:`\zeta = -\Re s/|s|`; the structural zero modes of the continuous loop (rotation
invariance, the voltage-PI and q-axis eta integrators on one reference, :math:`|s| < 10^{-3}`
1/s) map to :math:`z = 1` and are left out.  Margins: the loop opened at the plant's current
input, :math:`L(z) = -K_d(z)\,z^{-1} G_d(z)` (continuous :math:`L(s) = -K(s) G(s)`), by
characteristic loci (:func:`etadesign.analysis.margins.mimo_margins`).
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

__all__ = ["METHODS", "CASES", "SamplingRequirements", "ControllerModel", "DiscreteController",
           "RateAssessment", "DiscretisationResult", "controller_model", "discretise",
           "assess_rate", "continuous_assessment", "lowest_rate", "discretisation_study",
           "closed_loop_for_case"]

#: Discretisation methods.
METHODS = ("tustin", "zoh")
#: Plants of the command line.
CASES = ("thevenin", "wscc9")
#: Structural zero modes (1/s), left out of every verdict (README, "Structural zero modes").
ZERO_TOL = 1e-3
#: Sample rates (Hz) accepted.
RATE_RANGE = (10.0, 1e7)


# --------------------------------------------------------------------------- checks
def _check_rate(owner: str, rate: Any, name: str = "rate") -> float:
    if isinstance(rate, (bool, np.bool_)) or not isinstance(rate, numbers.Real):
        raise TypeError(f"{owner}: parameter {name!r} = {rate!r} has type "
                        f"{type(rate).__name__}; expected a real number in "
                        f"[{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
    r = float(rate)
    if not (math.isfinite(r) and RATE_RANGE[0] <= r <= RATE_RANGE[1]):
        raise ValueError(f"{owner}: parameter {name!r} = {rate!r} is outside the accepted "
                         f"range [{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] Hz")
    return r


def _check_method(owner: str, method: Any) -> str:
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"{owner}: parameter 'method' = {method!r} is not one of "
                         f"{list(METHODS)}")
    return method


@dataclass(frozen=True)
class SamplingRequirements:
    """What a sample rate must keep.

    The defaults ask only for what sampling takes away from any stable design: stability,
    no negatively damped mode and 6 dB of gain margin (the continuous eta loop at
    K_eta = 1 has no phase crossover, its phase margin of 0.85 deg is set by its barely
    damped electromechanical mode, which sampling does not move much).  State damping and
    phase margin for a tuned design.

    Parameters
    ----------
    zeta_min : float, default 0.0
        Smallest damping ratio of every (non-structural) mode of the sampled-data loop,
        in [-1, 1].
    gain_margin_db_min : float, default 6.0
        Smallest gain margin (dB) of the loop opened at the plant's current input, in
        [0, 60].
    phase_margin_deg_min : float, default 0.0
        Smallest phase margin (deg) there, in [0, 90].
    """

    zeta_min: float = 0.0
    gain_margin_db_min: float = 6.0
    phase_margin_deg_min: float = 0.0

    #: Accepted range of each field.
    RANGES = {"zeta_min": (-1.0, 1.0), "gain_margin_db_min": (0.0, 60.0),
              "phase_margin_deg_min": (0.0, 90.0)}

    def __post_init__(self) -> None:
        for name, (lo, hi) in self.RANGES.items():
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real) \
                    or not (math.isfinite(float(v)) and lo <= float(v) <= hi):
                raise ValueError(f"SamplingRequirements: parameter {name!r} = {v!r} is "
                                 f"outside the accepted range [{lo:g}, {hi:g}]")

    def to_dict(self) -> dict[str, float]:
        return {"zeta_min": float(self.zeta_min),
                "gain_margin_db_min": float(self.gain_margin_db_min),
                "phase_margin_deg_min": float(self.phase_margin_deg_min)}


# --------------------------------------------------------------------------- the controller
@dataclass(frozen=True)
class ControllerModel:
    """The controller of a closed loop at its operating point, linear parts exact.

    Attributes
    ----------
    pre : control.StateSpace
        Continuous; inputs the measurements (``measurements``) then ``i_wu_d, i_wu_q``;
        outputs the limiter's inputs ``i_ref_d, i_ref_q, i_eta_d, i_eta_q`` (deviations).
    post : control.StateSpace
        Continuous; inputs ``i_lim_d, i_lim_q``; outputs the plant's current input
        (``outputs``, deviations).
    plant : control.StateSpace
        The plant linearised exactly: inputs ``outputs``, outputs ``measurements``.
    limiter : blocks.core.Block
        The circle limiter (its equations; evaluated at every sample).
    y0, z0, l0, u0 : ndarray
        Operating point: measurements, limiter inputs, limiter outputs (``i_lim``, ``i_wu``),
        plant current input.
    measurements, outputs : tuple of str
        Names of the controller's inputs (plant outputs) and outputs (plant inputs).
    case : str
        Label of the plant.
    params : dict
        The block parameters the closed loop was built with (``"<block>.<param>"``).
    """

    pre: ct.StateSpace
    post: ct.StateSpace
    plant: ct.StateSpace
    limiter: Any
    y0: np.ndarray
    z0: np.ndarray
    l0: np.ndarray
    u0: np.ndarray
    measurements: tuple[str, ...]
    outputs: tuple[str, ...]
    case: str = ""
    params: Mapping[str, float] = field(default_factory=dict)

    @property
    def n_meas(self) -> int:
        return len(self.measurements)

    @functools.cached_property
    def limiter_jacobian_matrix(self) -> np.ndarray:
        """:meth:`limiter_jacobian`, computed once."""
        return self.limiter_jacobian()

    def limiter_jacobian(self) -> np.ndarray:
        """d(i_lim, i_wu)/d(i_ref, i_eta) of the limiter at the operating point (4 x 4).

        Differentiated on the limiter block's trace (sympy; the branch of the piecewise
        sigma that holds at the point), so exact: inside the circle the identity on
        ``i_lim`` and zero on ``i_wu``.
        """
        import sympy as sp

        tr = self.limiter.trace
        at = dict(zip(tr.u, (sp.Float(float(v), 17) for v in self.z0), strict=True))
        return np.array([[float(sp.diff(g, u).subs(at)) for u in tr.u] for g in tr.g[:4]])

    def linear_controller(self) -> ct.StateSpace:
        """K(s): measurements -> plant current input, limiter linearised (continuous)."""
        return _close_limiter(self.pre, self.post, self.limiter_jacobian_matrix, self.n_meas,
                              self.measurements, self.outputs, dt=0)

    def continuous_loop(self) -> ct.StateSpace:
        """The linear closed loop plant + K(s) (positive interconnection u = K y)."""
        return ct.feedback(self.plant, self.linear_controller(), sign=1)


def _limiter_eval(limiter: Any, z: np.ndarray) -> np.ndarray:
    """(i_lim_d, i_lim_q, i_wu_d, i_wu_q, sigma) of the limiter block at z."""
    return np.asarray(limiter.output(0.0, np.zeros(0), np.asarray(z, dtype=float)),
                      dtype=float)


def _close_limiter(pre: ct.StateSpace, post: ct.StateSpace, J: np.ndarray, ny: int,
                   inputs: Sequence[str], outputs: Sequence[str], dt: Any) -> ct.StateSpace:
    r"""The series pre -> linearised limiter -> post (states [pre; post]).

    With :math:`\Delta z = C_z x_p + D_y\Delta y` (``pre`` has no feedthrough from i_wu) and
    :math:`(\Delta l, \Delta w) = J \Delta z`:
    :math:`A = [[A_p + B_w J_w C_z, 0], [B_q J_l C_z, A_q]]`,
    :math:`B = [[B_y + B_w J_w D_y], [B_q J_l D_y]]`, :math:`C = [D_q J_l C_z, C_q]`,
    :math:`D = D_q J_l D_y`.
    """
    Ap, Bp, Cp, Dp = (np.asarray(M, dtype=float) for M in (pre.A, pre.B, pre.C, pre.D))
    Aq, Bq, Cq, Dq = (np.asarray(M, dtype=float) for M in (post.A, post.B, post.C, post.D))
    By, Bw, Dy = Bp[:, :ny], Bp[:, ny:], Dp[:, :ny]
    if np.any(Dp[:, ny:]):
        raise ValueError("_close_limiter: pre has a feedthrough from i_wu (algebraic loop)")
    Jl, Jw = J[:2], J[2:4]
    npre, npost = Ap.shape[0], Aq.shape[0]
    A = np.block([[Ap + Bw @ Jw @ Cp, np.zeros((npre, npost))], [Bq @ Jl @ Cp, Aq]])
    B = np.vstack([By + Bw @ Jw @ Dy, Bq @ Jl @ Dy])
    C = np.hstack([Dq @ Jl @ Cp, Cq])
    D = Dq @ Jl @ Dy
    return ct.ss(A, B, C, D, dt, inputs=list(inputs), outputs=list(outputs), name="K")


def _operating_signals(cl: Any) -> dict[str, float]:
    """Every subsystem output at the equilibrium, by ``'<block>.<output>'`` (public calls)."""
    x_of, off = {}, 0
    for s in cl.systems:
        x_of[s.name] = cl.x0[off:off + s.nstates]
        off += s.nstates
    ext = {dst: float(cl.u0[i]) for i, (dst, _) in enumerate(cl.ext_inputs)}
    src_of = {dst: src for dst, src in cl.connections}
    sig: dict[str, float] = {}
    for _ in range(len(cl.systems) + 2):
        old = dict(sig)
        for s in cl.systems:
            u = [sig.get(src_of.get(f"{s.name}.{n}", ""), ext.get(f"{s.name}.{n}", 0.0))
                 for n in s.input_labels]
            y = np.asarray(s.output(0.0, x_of[s.name], np.asarray(u, dtype=float)),
                           dtype=float).reshape(-1)
            for n, v in zip(s.output_labels, y, strict=True):
                sig[f"{s.name}.{n}"] = float(v)
        if old and all(abs(sig[k] - old[k]) <= 1e-14 * max(1.0, abs(sig[k])) for k in sig):
            break
    return sig


def controller_model(cl: Any, *, case: str = "") -> ControllerModel:
    """Split the controller of ``cl`` at its limiter and linearise its parts exactly.

    Parameters
    ----------
    cl : etadesign.ibr.ClosedLoop
        A current-source assembly (``control="eta"`` or ``"standard"``), built with or
        without meters (they are left out).
    case : str
        Label kept with the model.

    Returns
    -------
    ControllerModel

    Raises
    ------
    TypeError
        ``cl`` is not a closed loop.
    ValueError
        Its control has no circle limiter (``regfm_a1``, ``none``), it has a measurement
        delay (``IBRConfig.delay > 0``), or a signal crosses from ``pre`` to the plant or
        ``post`` other than through the limiter.
    """
    from etadesign.analysis.linear import linearise
    from etadesign.ibr import ClosedLoop

    if not isinstance(cl, ClosedLoop):
        raise TypeError(f"controller_model: parameter 'cl' = {cl!r} has type "
                        f"{type(cl).__name__}; expected an etadesign.ibr.ClosedLoop")
    if cl.config.control not in ("eta", "standard"):
        raise ValueError(f"controller_model: parameter 'cl' has control "
                         f"{cl.config.control!r}; accepted: 'eta', 'standard' (a current "
                         "reference through the circle limiter)")
    if cl.config.delay > 0:
        raise ValueError(f"controller_model: parameter 'cl' has a measurement delay of "
                         f"{cl.config.delay!r} s (a Pade filter of the continuous loop); "
                         "accepted: delay = 0 (a sampled delay is a number of samples, not a "
                         "filter to discretise)")
    names = [s.name for s in cl.systems]
    by_name = dict(zip(names, cl.systems, strict=True))
    ctrl = [n for n in names if n not in ("plant", "meters")]
    lim = "limiter"
    # post: blocks reached from the limiter's i_lim without passing the plant
    post: list[str] = []
    frontier = [lim]
    while frontier:
        b = frontier.pop()
        for dst, src in cl.connections:
            d, s = dst.split(".")[0], src.split(".")[0]
            if s == b and d in ctrl and d != lim and d not in post and \
                    not (b == lim and not src.endswith(("i_lim_d", "i_lim_q"))):
                post.append(d)
                frontier.append(d)
    pre = [n for n in ctrl if n not in post and n != lim]
    post = [n for n in ctrl if n in post]
    lim_in = [f"{lim}.{n}" for n in by_name[lim].input_labels]          # i_ref, i_eta
    src_of = {dst: src for dst, src in cl.connections}
    for dst, src in cl.connections:
        d, s = dst.split(".")[0], src.split(".")[0]
        if s in pre and (d in post or d == "plant"):
            raise ValueError(f"controller_model: {src!r} feeds {dst!r} around the limiter")
    plant_in = [f"plant.{n}" for n in cl.plant.input_labels if f"plant.{n}" in src_of]
    meas: list[str] = []
    for dst, src in cl.connections:
        if src.startswith("plant.") and dst.split(".")[0] in ctrl and src not in meas:
            meas.append(src)
    if any(src_of[dst].split(".")[0] not in post for dst in plant_in):
        raise ValueError("controller_model: the plant's input is not fed by the blocks after "
                         "the limiter")
    sig = _operating_signals(cl)

    def sub(blocks: list[str], ins: list[str], outs: list[str], out_names: list[str],
            name: str) -> tuple:
        systems = [by_name[b] for b in blocks]
        conn = [[d, s] for d, s in cl.connections
                if d.split(".")[0] in blocks and s.split(".")[0] in blocks]
        inplist = [[d for d, s in cl.connections if s == src and d.split(".")[0] in blocks]
                   for src in ins]
        sys = ct.interconnect(systems, connections=conn or False, inplist=inplist,
                              inputs=[s.split(".", 1)[1] for s in ins], outlist=outs,
                              outputs=out_names, name=name,
                              check_unused=False)
        x0 = np.concatenate([cl.x0[_state_slice(cl, b)] for b in blocks]) if blocks \
            else np.zeros(0)
        u0 = np.array([sig[s] for s in ins])
        return sys, x0, u0

    wu = [s for s in (f"{lim}.i_wu_d", f"{lim}.i_wu_q")]
    pre_sys, xp0, up0 = sub(pre, meas + wu, [src_of[d] for d in lim_in],
                            [d.split(".", 1)[1] for d in lim_in], "pre")
    post_in = [f"{lim}.i_lim_d", f"{lim}.i_lim_q"]
    post_sys, xq0, uq0 = sub(post, post_in, [src_of[d] for d in plant_in],
                             [d.split(".", 1)[1] for d in plant_in], "post")
    pre_lin = linearise(pre_sys, xp0, up0)
    post_lin = linearise(post_sys, xq0, uq0)
    xpl = cl.x0[_state_slice(cl, "plant")]
    upl = np.array([sig.get(src_of.get(f"plant.{n}", ""), 0.0) for n in cl.plant.input_labels])
    plant_lin = linearise(cl.plant, xpl, upl)
    i_u = [list(cl.plant.input_labels).index(p.split(".", 1)[1]) for p in plant_in]
    i_y = [list(cl.plant.output_labels).index(m.split(".", 1)[1]) for m in meas]
    G = ct.ss(plant_lin.A, plant_lin.B[:, i_u], plant_lin.C[i_y], plant_lin.D[np.ix_(i_y, i_u)],
              inputs=[p.split(".", 1)[1] for p in plant_in],
              outputs=[m.split(".", 1)[1] for m in meas], name="plant")
    params = {p.name: p.value for p in cl.parameters()
              if p.name.split(".")[0] in ctrl and p.kind == "real"}
    return ControllerModel(
        pre=pre_lin, post=post_lin, plant=G, limiter=by_name[lim],
        y0=np.array([sig[m] for m in meas]), z0=np.array([sig[src_of[d]] for d in lim_in]),
        l0=np.array([sig[p] for p in post_in + wu]), u0=np.array([sig[src_of[d]] for d in
                                                                   plant_in]),
        measurements=tuple(m.split(".", 1)[1] for m in meas),
        outputs=tuple(p.split(".", 1)[1] for p in plant_in), case=case, params=params)


def _state_slice(cl: Any, block: str) -> slice:
    off = 0
    for s in cl.systems:
        if s.name == block:
            return slice(off, off + s.nstates)
        off += s.nstates
    raise ValueError(f"no block {block!r}")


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
        K = _close_limiter(self.pre, self.post, m.limiter_jacobian_matrix, m.n_meas,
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
            lo = _limiter_eval(m.limiter, z)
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
    rate = _check_rate("discretise", rate_hz, "rate_hz")
    method = _check_method("discretise", method)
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


# --------------------------------------------------------------------------- the loops
def _modes(eigs: np.ndarray, dt: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(s-plane roots without the structural zeros, their damping ratios).

    A discrete root at z = 0 (a pure delay) is s = -inf: damping 1.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.log(eigs.astype(complex)) / dt if dt else eigs.astype(complex)
        s = s[np.abs(s) >= ZERO_TOL]
        zeta = np.where(np.isfinite(s), -s.real / np.abs(s), 1.0)
    return s, zeta


@dataclass(frozen=True)
class RateAssessment:
    """Stability and margins of one loop (continuous: ``rate_hz`` None).

    Attributes
    ----------
    rate_hz : float or None
    method : str
    stable : bool
        Every non-structural root in the open left half-plane (discrete: inside the unit
        circle).
    spectral_radius : float or None
        Largest |z| of the non-structural discrete roots.
    rightmost_s : complex
        Rightmost root in s (discrete: ln(z)/T).
    zeta_min : float
        Smallest damping ratio of the non-structural roots.
    gain_margin_db, phase_margin_deg, gain_crossover_rad_s, delay_margin_s : float
        Critical characteristic-loci margins of the loop opened at the plant input
        (``nan`` when unstable).
    meets : bool or None
        Whether the requirements hold.
    """

    rate_hz: float | None
    method: str
    stable: bool
    spectral_radius: float | None
    rightmost_s: complex
    zeta_min: float
    gain_margin_db: float
    phase_margin_deg: float
    gain_crossover_rad_s: float
    delay_margin_s: float
    meets: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        from etadesign.analysis.margins import json_safe

        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["rightmost_s"] = [self.rightmost_s.real, self.rightmost_s.imag]
        return json_safe(d)


def _assess(L: ct.StateSpace, CL: ct.StateSpace, dt: float | None, method: str,
            rate: float | None, req: SamplingRequirements | None) -> RateAssessment:
    from etadesign.analysis.margins import mimo_margins

    eigs = np.linalg.eigvals(np.asarray(CL.A, dtype=float))
    if dt:
        with np.errstate(divide="ignore"):
            keep = np.abs(np.log(eigs.astype(complex)) / dt) >= ZERO_TOL
    else:
        keep = np.abs(eigs) >= ZERO_TOL
    roots = eigs[keep]
    s, zeta = _modes(eigs, dt)
    if dt:
        rho = float(np.max(np.abs(roots)))
        stable = rho < 1.0
        root = complex(roots[np.argmax(np.abs(roots))])
    else:
        rho = None
        stable = bool(np.max(roots.real) < 0)
        root = complex(roots[np.argmax(roots.real)])
    right = complex(s[np.argmax(s.real)])
    gm = pm = wc = dm = math.nan
    if stable:
        # the controller's integrators put poles of L at s = 0 (z = 1): keep the grid off them
        w_hi = 0.999 * math.pi / dt if dt else 1e5
        mg = mimo_margins(L, rightmost_root=root, zero_tol=0.0,
                          omega=np.logspace(-2, math.log10(w_hi), 600))
        gm, pm = mg.gain_margin_db, mg.phase_margin_deg
        wc, dm = mg.gain_crossover_frequency, mg.delay_margin
    meets = None
    if req is not None:
        meets = bool(stable and float(np.min(zeta)) >= req.zeta_min
                     and gm >= req.gain_margin_db_min and pm >= req.phase_margin_deg_min)
    return RateAssessment(rate, method, bool(stable), rho, right, float(np.min(zeta)),
                          float(gm), float(pm), float(wc), float(dm), meets)


def continuous_assessment(model: ControllerModel, requirements: SamplingRequirements | None = None
                          ) -> RateAssessment:
    """Stability, damping and margins of the continuous loop (no delay)."""
    K = model.linear_controller()
    L = -ct.series(model.plant, K)
    return _assess(L, model.continuous_loop(), None, "continuous", None, requirements)


def assess_rate(model: ControllerModel, rate_hz: float, method: str = "tustin",
                requirements: SamplingRequirements | None = None) -> RateAssessment:
    """Stability, damping and margins of the sampled-data loop at ``rate_hz``.

    The plant discretised by ZOH at T = 1/rate_hz, the controller by ``method`` with one
    sample of computation delay (module docstring).
    """
    dc = discretise(model, rate_hz, method)
    Kd = dc.linear(delay=True)
    Gd = ct.sample_system(model.plant, dc.dt, "zoh")
    CL = ct.feedback(Gd, Kd, sign=1)
    L = -ct.series(Gd, Kd)
    return _assess(L, CL, dc.dt, method, dc.rate_hz, requirements)


def lowest_rate(model: ControllerModel, method: str = "tustin",
                requirements: SamplingRequirements | None = None, *, low_hz: float = 100.0,
                high_hz: float = 100e3, rtol: float = 0.01
                ) -> tuple[float | None, list[RateAssessment]]:
    """Lowest sample rate that meets ``requirements``, by bisection on log(rate).

    Assumes that a rate meeting the requirements keeps meeting them above it (checked at
    both ends of the bracket, not in between).

    Returns
    -------
    rate : float or None
        The lowest rate found (within ``rtol``, the upper end of the last bracket); ``None``
        if ``high_hz`` does not meet the requirements; ``low_hz`` if it already does.
    trail : list of RateAssessment
        Every rate evaluated, in order.
    """
    req = requirements or SamplingRequirements()
    lo = _check_rate("lowest_rate", low_hz, "low_hz")
    hi = _check_rate("lowest_rate", high_hz, "high_hz")
    if not lo < hi:
        raise ValueError(f"lowest_rate: parameters 'low_hz' = {low_hz!r} and 'high_hz' = "
                         f"{high_hz!r}: accepted low_hz < high_hz")
    if isinstance(rtol, bool) or not isinstance(rtol, numbers.Real) or not 1e-6 <= rtol <= 1:
        raise ValueError(f"lowest_rate: parameter 'rtol' = {rtol!r} is outside the accepted "
                         "range [1e-6, 1]")
    trail = [assess_rate(model, hi, method, req)]
    if not trail[-1].meets:
        return None, trail
    trail.append(assess_rate(model, lo, method, req))
    if trail[-1].meets:
        return lo, trail
    while hi / lo > 1 + rtol:
        mid = math.sqrt(lo * hi)
        a = assess_rate(model, mid, method, req)
        trail.append(a)
        lo, hi = (lo, mid) if a.meets else (mid, hi)
    return hi, trail


# --------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class DiscretisationResult:
    """The continuous loop beside the sampled-data loop at each rate, and the lowest rate."""

    case: str
    method: str
    requirements: SamplingRequirements
    continuous: RateAssessment
    rates: tuple[RateAssessment, ...]
    lowest_rate_hz: float | None
    bisection: tuple[RateAssessment, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"case": self.case, "method": self.method,
                "requirements": self.requirements.to_dict(),
                "margins_loop": "opened at the plant's current input (characteristic loci)",
                "continuous": self.continuous.to_dict(),
                "rates": [r.to_dict() for r in self.rates],
                "lowest_rate_hz": self.lowest_rate_hz,
                "bisection": [r.to_dict() for r in self.bisection]}


def discretisation_study(model: ControllerModel, rates: Sequence[float],
                         method: str = "tustin",
                         requirements: SamplingRequirements | None = None, *,
                         low_hz: float = 100.0, high_hz: float = 100e3, rtol: float = 0.01
                         ) -> DiscretisationResult:
    """Assess each rate and find the lowest one meeting ``requirements``."""
    req = requirements or SamplingRequirements()
    method = _check_method("discretisation_study", method)
    rs = [_check_rate("discretisation_study", r) for r in rates]
    if not rs:
        raise ValueError("discretisation_study: parameter 'rates' is empty; give at least "
                         "one rate in Hz")
    cont = continuous_assessment(model, req)
    per = tuple(assess_rate(model, r, method, req) for r in rs)
    low, trail = lowest_rate(model, method, req, low_hz=low_hz, high_hz=high_hz, rtol=rtol)
    return DiscretisationResult(model.case, method, req, cont, per, low, tuple(trail))


def closed_loop_for_case(case: str, params: Mapping[str, Any] | None = None) -> Any:
    """The eta closed loop of ``case`` (no meters), with ``params`` ``"<block>.<param>"``.

    Blocks: ``eta``, ``droop``, ``vpi``, ``limiter``, ``inner``, and ``est_h``/``est_k``
    (both estimators take the value).
    """
    from blocks.converter import inner_current_loop
    from blocks.estimators import cf_filter
    from blocks.eta import eta_control
    from blocks.limiter import circle_limiter
    from blocks.outer import frequency_droop, voltage_pi
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import thevenin_plant, wscc9_plant

    if case not in CASES:
        raise ValueError(f"closed_loop_for_case: parameter 'case' = {case!r} is not one of "
                         f"{list(CASES)}")
    parts: dict[str, dict[str, Any]] = {k: {} for k in ("eta", "droop", "vpi", "limiter",
                                                          "inner", "estimator_params")}
    for key, value in (params or {}).items():
        block, _, name = str(key).partition(".")
        target = "estimator_params" if block in ("est_h", "est_k") else block
        if not name or target not in parts:
            raise ValueError(f"closed_loop_for_case: parameter name {key!r} is not "
                             "'<block>.<param>' with block one of "
                             "['eta', 'droop', 'vpi', 'limiter', 'inner', 'est_h', 'est_k']")
        parts[target][name] = value
    specs = {"eta": eta_control.spec(), "droop": frequency_droop.spec(),
             "vpi": voltage_pi.spec(), "limiter": circle_limiter.spec(backcalc="eta"),
             "inner": inner_current_loop.spec(), "estimator_params": cf_filter.spec()}
    for part, values in parts.items():      # names and ranges, before any model is built
        specs[part].resolve(values, owner="est_h/est_k" if part == "estimator_params"
                            else part)
    plant = thevenin_plant() if case == "thevenin" else wscc9_plant()
    return build_closed_loop(plant, IBRConfig(control="eta", **parts), meters=False)
