"""Signal blocks: frame rotation, complex sums, linear systems and delays."""

from __future__ import annotations

from collections.abc import Sequence

import control as ct
import numpy as np

from blocks.core import BlockSpec, Cx, Param, check_choice, check_positive_int, factory

__all__ = ["rotation", "complex_sum", "linear_block", "pade_delay"]


def _rotation_spec(direction: str = "to_frame") -> BlockSpec:
    check_choice("rotation", "direction", direction, ("to_frame", "from_frame"))
    sign = -1 if direction == "to_frame" else 1

    def output(x, u, p, m):
        y = u.cx("x") * Cx(u.cos, sign * u.sin)
        return {"y_d": y.d, "y_q": y.q}

    return BlockSpec(name="rotation", states=(), inputs=("x_d", "x_q", "cos", "sin"),
                     outputs=("y_d", "y_q"), params=(), output=output)


@factory(_rotation_spec, options={"direction": "to_frame"})
def rotation():
    r"""Rotate a Park vector between two frames.

    ``direction="to_frame"``: :math:`\bar y = \bar x\, e^{-\jmath\theta}` (network
    frame to a frame at angle theta); ``"from_frame"``: :math:`\bar y = \bar x\,
    e^{\jmath\theta}`.  The angle enters as ``cos`` and ``sin`` so that no
    angle wrapping occurs.

    ::

        x --> [ x e^{-+j theta} ] --> y
                  ^
        cos, sin -+
    """


def _csum_spec(n_terms: int = 2) -> BlockSpec:
    n = check_positive_int("complex_sum", "n_terms", n_terms)
    inputs = tuple(s for j in range(1, n + 1) for s in (f"x{j}_d", f"x{j}_q"))

    def output(x, u, p, m):
        return {"y_d": sum(getattr(u, f"x{j}_d") for j in range(1, n + 1)),
                "y_q": sum(getattr(u, f"x{j}_q") for j in range(1, n + 1))}

    return BlockSpec(name="csum", states=(), inputs=inputs, outputs=("y_d", "y_q"),
                     params=(), output=output)


@factory(_csum_spec, options={"n_terms": 2})
def complex_sum():
    r"""Sum of ``n_terms`` complex signals, :math:`\bar y = \sum_j \bar x_j`."""


def linear_block(A, B, C, D, *, name: str = "linear", inputs: Sequence[str] | None = None,
                 outputs: Sequence[str] | None = None,
                 states: Sequence[str] | None = None) -> ct.NonlinearIOSystem:
    r"""A linear state-space system dx/dt = A x + B u, y = C x + D u as a block.

    The matrices are the block's equations; traced like every block so the
    fused right-hand side and the symbolic layer see them.  Initial state for
    constant input u: :math:`x = -A^{-1} B u` (A must be nonsingular for a
    rule to exist).
    """
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D))
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    if A.shape != (nx, nx) or B.shape[0] != nx or C.shape[1] != nx or D.shape != (ny, nu):
        raise ValueError(f"{name}: inconsistent shapes A{A.shape} B{B.shape} C{C.shape} "
                         f"D{D.shape}")
    if not all(np.all(np.isfinite(M)) for M in (A, B, C, D)):
        raise ValueError(f"{name}: state-space matrices must be finite")
    xs = tuple(states or [f"x{i}" for i in range(nx)])
    us = tuple(inputs or [f"u{i}" for i in range(nu)])
    ys = tuple(outputs or [f"y{i}" for i in range(ny)])

    def vec(v, names):
        return [getattr(v, s) for s in names]

    def dynamics(x, u, p, m):
        xv, uv = vec(x, xs), vec(u, us)
        return {xs[i]: sum(A[i, j] * xv[j] for j in range(nx)) +
                sum(B[i, j] * uv[j] for j in range(nu)) for i in range(nx)}

    def output(x, u, p, m):
        xv, uv = vec(x, xs), vec(u, us)
        return {ys[i]: sum(C[i, j] * xv[j] for j in range(nx)) +
                sum(D[i, j] * uv[j] for j in range(nu)) for i in range(ny)}

    def init(u, p):
        x0 = -np.linalg.solve(A, B @ np.array(vec(u, us)))
        return dict(zip(xs, x0, strict=True))

    spec = BlockSpec(name=name, states=xs, inputs=us, outputs=ys, params=(),
                     dynamics=dynamics if nx else None, output=output,
                     init=init if nx else None)
    blk = spec.build(name=name)
    blk.matrices = (A, B, C, D)
    return blk


_DELAY = Param("tau", 0.05, "s", "delay", low=0.0, low_open=True)


def pade_delay(*, tau: float = 0.05, order: int = 3, n_signals: int = 1,
               name: str = "delay", signals: Sequence[str] | None = None):
    r"""Padé approximation of a pure delay e^{-s tau} on each of ``n_signals`` signals.

    The rational approximation of the given order comes from
    ``control.pade(tau, order)`` (numerator and denominator of equal degree,
    hence a direct feedthrough).  Inputs ``<signal>`` and outputs
    ``<signal>_del`` (default signals ``u0``, ``u1``, ...).

    ::

        u --> [ pade(e^{-s tau}, order) ] --> u_del
    """
    tau = _DELAY.validate(tau, name)
    order = check_positive_int(name, "order", order)
    n_signals = check_positive_int(name, "n_signals", n_signals)
    sig = list(signals or [f"u{i}" for i in range(n_signals)])
    if len(sig) != n_signals:
        raise ValueError(f"{name}: {len(sig)} signal names given for n_signals = {n_signals}")
    num, den = ct.pade(tau, order)
    ss1 = ct.tf2ss(ct.tf(num, den))
    A = np.kron(np.eye(n_signals), ss1.A)
    B = np.kron(np.eye(n_signals), ss1.B)
    C = np.kron(np.eye(n_signals), ss1.C)
    D = np.kron(np.eye(n_signals), ss1.D)
    states = [f"{s}_pade{i}" for s in sig for i in range(ss1.nstates)]
    blk = linear_block(A, B, C, D, name=name, inputs=sig, outputs=[f"{s}_del" for s in sig],
                       states=states)
    blk.tau, blk.order = tau, order
    return blk
