r"""Central-difference Jacobians of any python-control system (the oracle of the exact ones).

For :math:`\dot x = f(x, u)`, :math:`y = g(x, u)` at :math:`(x_0, u_0)`, column j of
:math:`A = \partial f/\partial x` is

.. math::

    A_{:,j} = \frac{f(x_0 + h_j e_j, u_0) - f(x_0 - h_j e_j, u_0)}{2 h_j},
    \qquad h_j = \epsilon \max(1, |x_{0,j}|),

error :math:`O(h^2)`; B, C and D alike.  The compiled engine's forward-mode Jacobians
(:meth:`etadesign.fast.FusedSystem.linearize`) are exact; these need no compiler, so the
python-control engine of :func:`etadesign.simulate.simulate` and the ``central-difference``
method of :func:`etadesign.analysis.linear.jacobians` use them.

=========  ==========================================  =================
port       meaning                                     shape
=========  ==========================================  =================
``sys``    a python-control system (``dynamics``,      nx states, nu
           ``output``)                                 inputs, ny outputs
``x0``     state                                       (nx,)
``u0``     input                                       (nu,)
returns    A, B, C, D                                  (nx, nx), (nx, nu),
                                                       (ny, nx), (ny, nu)
=========  ==========================================  =================
"""

from __future__ import annotations

import control as ct
import numpy as np

__all__ = ["central_jacobians"]


def central_jacobians(sys: ct.NonlinearIOSystem, x0: np.ndarray, u0: np.ndarray,
                      eps: float = 1e-6) -> tuple[np.ndarray, ...]:
    """A, B, C, D of ``sys`` at (x0, u0) by central differences of ``sys.dynamics`` and
    ``sys.output`` (relative step ``eps``; the caller checks it lies in (0, 1))."""
    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(sys.dynamics(0.0, x, u), dtype=float).reshape(-1) if x.size \
            else np.zeros(0)

    def g(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.asarray(sys.output(0.0, x, u), dtype=float).reshape(-1)

    x0 = np.asarray(x0, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    nx, nu = x0.size, u0.size
    ny = sys.noutputs
    A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
    C, D = np.zeros((ny, nx)), np.zeros((ny, nu))
    for j in range(nx):
        e = np.zeros(nx)
        e[j] = h = eps * max(1.0, abs(x0[j]))
        A[:, j] = (f(x0 + e, u0) - f(x0 - e, u0)) / (2 * h)
        C[:, j] = (g(x0 + e, u0) - g(x0 - e, u0)) / (2 * h)
    for j in range(nu):
        e = np.zeros(nu)
        e[j] = h = eps * max(1.0, abs(u0[j]))
        B[:, j] = (f(x0, u0 + e) - f(x0, u0 - e)) / (2 * h)
        D[:, j] = (g(x0, u0 + e) - g(x0, u0 - e)) / (2 * h)
    return A, B, C, D
