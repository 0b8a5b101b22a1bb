r"""The controller of a closed loop, split at its circle limiter and linearised exactly.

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

:func:`controller_model` returns a :class:`ControllerModel`; the sampled controller
(:mod:`etadesign.design.sampled_controller`) and the sampled-data loop
(:mod:`etadesign.design.sampled_loop`) are built from it.

Functions
---------
controller_model
    Split and linearise the controller of a closed loop.
close_limiter
    The series ``pre`` -> linearised limiter -> ``post``.
limiter_outputs
    The limiter block evaluated at its absolute inputs.
operating_signals
    Every subsystem output of a closed loop at its equilibrium.
state_slice
    A subsystem's slice of the closed loop's state vector.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

__all__ = ["ControllerModel", "close_limiter", "controller_model", "limiter_outputs",
           "operating_signals", "state_slice"]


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
        return close_limiter(self.pre, self.post, self.limiter_jacobian_matrix, self.n_meas,
                              self.measurements, self.outputs, dt=0)

    def continuous_loop(self) -> ct.StateSpace:
        """The linear closed loop plant + K(s) (positive interconnection u = K y)."""
        return ct.feedback(self.plant, self.linear_controller(), sign=1)


def limiter_outputs(limiter: Any, z: np.ndarray) -> np.ndarray:
    """(i_lim_d, i_lim_q, i_wu_d, i_wu_q, sigma) of the limiter block at z.

    Parameters
    ----------
    limiter : blocks.core.Block
        The circle limiter (no states).
    z : array_like, shape (4,)
        Its absolute inputs ``i_ref_d, i_ref_q, i_eta_d, i_eta_q``.

    Returns
    -------
    numpy.ndarray, shape (5,)
    """
    return np.asarray(limiter.output(0.0, np.zeros(0), np.asarray(z, dtype=float)),
                      dtype=float)


def close_limiter(pre: ct.StateSpace, post: ct.StateSpace, J: np.ndarray, ny: int,
                   inputs: Sequence[str], outputs: Sequence[str], dt: Any) -> ct.StateSpace:
    r"""The series pre -> linearised limiter -> post (states [pre; post]).

    With :math:`\Delta z = C_z x_p + D_y\Delta y` (``pre`` has no feedthrough from i_wu) and
    :math:`(\Delta l, \Delta w) = J \Delta z`:
    :math:`A = [[A_p + B_w J_w C_z, 0], [B_q J_l C_z, A_q]]`,
    :math:`B = [[B_y + B_w J_w D_y], [B_q J_l D_y]]`, :math:`C = [D_q J_l C_z, C_q]`,
    :math:`D = D_q J_l D_y`.

    Parameters
    ----------
    pre, post : control.StateSpace
        The parts before and after the limiter (continuous or discrete, same ``dt``).
    J : numpy.ndarray, shape (4, 4)
        Jacobian of ``(i_lim, i_wu)`` with respect to ``(i_ref, i_eta)``.
    ny : int
        Number of measurements (the first inputs of ``pre``).
    inputs, outputs : sequence of str
        Names of the result's inputs and outputs.
    dt : Any
        Sampling time of the result (0: continuous).

    Returns
    -------
    control.StateSpace
        Measurements -> plant current input, states ``[pre; post]``.

    Raises
    ------
    ValueError
        If ``pre`` feeds ``i_wu`` straight through.
    """
    Ap, Bp, Cp, Dp = (np.asarray(M, dtype=float) for M in (pre.A, pre.B, pre.C, pre.D))
    Aq, Bq, Cq, Dq = (np.asarray(M, dtype=float) for M in (post.A, post.B, post.C, post.D))
    By, Bw, Dy = Bp[:, :ny], Bp[:, ny:], Dp[:, :ny]
    if np.any(Dp[:, ny:]):
        raise ValueError("close_limiter: pre has a feedthrough from i_wu (algebraic loop)")
    Jl, Jw = J[:2], J[2:4]
    npre, npost = Ap.shape[0], Aq.shape[0]
    A = np.block([[Ap + Bw @ Jw @ Cp, np.zeros((npre, npost))], [Bq @ Jl @ Cp, Aq]])
    B = np.vstack([By + Bw @ Jw @ Dy, Bq @ Jl @ Dy])
    C = np.hstack([Dq @ Jl @ Cp, Cq])
    D = Dq @ Jl @ Dy
    return ct.ss(A, B, C, D, dt, inputs=list(inputs), outputs=list(outputs), name="K")


def operating_signals(cl: Any) -> dict[str, float]:
    """Every subsystem output at the equilibrium, by ``'<block>.<output>'`` (public calls).

    Parameters
    ----------
    cl : etadesign.ibr.ClosedLoop
        A closed loop at its equilibrium ``x0``, ``u0``.

    Returns
    -------
    dict
        ``'<block>.<output>'`` -> value, iterated over the blocks until the values settle.
    """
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
    sig = operating_signals(cl)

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
        x0 = np.concatenate([cl.x0[state_slice(cl, b)] for b in blocks]) if blocks \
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
    xpl = cl.x0[state_slice(cl, "plant")]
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


def state_slice(cl: Any, block: str) -> slice:
    """The slice of the closed loop's state vector held by the subsystem ``block``
    (ValueError if there is none)."""
    off = 0
    for s in cl.systems:
        if s.name == block:
            return slice(off, off + s.nstates)
        off += s.nstates
    raise ValueError(f"no block {block!r}")

