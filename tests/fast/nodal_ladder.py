"""A synthetic nodal network for the sparse algebraic solver: an n-bus ladder with machines.

Buses 0 ... n-1 joined in a ladder (line b - b+1) with a cross link b - b+3 at every fifth bus
(a meshed, not banded, pattern), each line a series r + jx with its charging; at every bus a
constant-power load S_b = P_b + jQ_b (current :math:`\\overline{S_b / V_b}`), at bus 0 a
conductance input ``dG``; machines at ``n_machines`` buses spread along the ladder, each a
voltage E behind a reactance x' whose angle follows a swing equation (states delta, omega),
the mechanical power scaled by the input ``dPm``.  The residual is Kirchhoff's current law at
every bus in nodal form,

.. math::

    h_b = \\sum_j Y_{bj} V_j + \\overline{S_b / V_b} + dG\\,V_0[b = 0]
          - \\sum_{m @ b} (E_m e^{j\\delta_m} - V_b) / (j x'_m) = 0,

with z = (Re V_0, Im V_0, Re V_1, ...), so dh/dz has the pattern of Y in 2 x 2 blocks.

``nodal_matrix`` is a random network's H_z alone (for the factor kernels).
``LadderNetwork`` is the DAE subsystem (an :class:`~etadesign.plants.network_trace.AlgebraicTrace`
from ``algebraic_trace()``); ``Ladder`` holds the same network as numpy data and its own
residual and Newton solve: the independent oracle the tests compare the compiled solve with.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.sparse as sps
import sympy as sp

from etadesign.plants.network_trace import AlgebraicTrace

OMEGA_B = 2 * np.pi * 60.0


@dataclass
class Ladder:
    """Numeric data of the ladder (module docstring) and its residual (the oracle)."""

    n: int
    lines: list[tuple[int, int, complex, float]]     # (f, t, series z, charging b/2)
    S: np.ndarray                                    # constant-power loads (complex)
    mbus: np.ndarray                                 # machine buses
    E: np.ndarray
    xd: np.ndarray
    H: np.ndarray
    D: np.ndarray
    Pm: np.ndarray

    @property
    def Y(self) -> np.ndarray:
        Y = np.zeros((self.n, self.n), dtype=complex)
        for f, t, z, bh in self.lines:
            y = 1.0 / z
            Y[f, f] += y + 1j * bh
            Y[t, t] += y + 1j * bh
            Y[f, t] -= y
            Y[t, f] -= y
        return Y

    def residual(self, V: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """h as a complex vector (numpy, dense Y)."""
        delta = x[0::2]
        h = self.Y @ V + np.conj(self.S / V)
        h[0] += u[0] * V[0]
        i_m = (self.E * np.exp(1j * delta) - V[self.mbus]) / (1j * self.xd)
        np.add.at(h, self.mbus, -i_m)
        return h

    def solve(self, x: np.ndarray, u: np.ndarray, V0: np.ndarray | None = None,
              tol: float = 1e-14) -> np.ndarray:
        """V with |h| <= tol by Newton's method on a central-difference Jacobian (dense)."""
        V = np.ones(self.n, dtype=complex) if V0 is None else V0.astype(complex)

        def real(v):
            r = self.residual(v[0::2] + 1j * v[1::2], x, u)
            return np.column_stack([r.real, r.imag]).ravel()

        v = np.column_stack([V.real, V.imag]).ravel()
        for _ in range(60):
            r = real(v)
            if np.max(np.abs(r)) <= tol:
                break
            J = np.empty((v.size, v.size))
            for k in range(v.size):
                e = np.zeros(v.size)
                e[k] = 1e-7
                J[:, k] = (real(v + e) - real(v - e)) / 2e-7
            v = v - np.linalg.solve(J, r)
        return v[0::2] + 1j * v[1::2]

    def x0(self, seed: int = 0) -> np.ndarray:
        rng = np.random.default_rng(seed)
        x = np.zeros(2 * self.mbus.size)
        x[0::2] = rng.uniform(0.05, 0.3, self.mbus.size)
        x[1::2] = rng.uniform(-0.01, 0.01, self.mbus.size)
        return x


def ladder(n: int, n_machines: int | None = None, *, lossless: bool = False,
           seed: int = 0) -> Ladder:
    """The ladder's data: random line impedances and loads of a seeded generator."""
    if n < 4:
        raise ValueError(f"ladder: parameter 'n' = {n}; accepted: n >= 4")
    rng = np.random.default_rng(seed)
    m = n_machines if n_machines is not None else max(2, n // 5)
    lines = []
    for b in range(n - 1):
        lines.append((b, b + 1, complex(0 if lossless else rng.uniform(0.005, 0.02),
                                        rng.uniform(0.04, 0.12)), 0.01))
    for b in range(0, n - 3, 5):
        lines.append((b, b + 3, complex(0 if lossless else 0.01, rng.uniform(0.1, 0.2)), 0.02))
    P = rng.uniform(0.01, 0.04, n)
    mbus = np.unique(np.linspace(0, n - 1, m).round().astype(int))
    k = mbus.size
    return Ladder(n=n, lines=lines, S=P + 1j * 0.3 * P, mbus=mbus,
                  E=rng.uniform(1.02, 1.08, k), xd=rng.uniform(0.15, 0.3, k),
                  H=rng.uniform(3.0, 6.0, k), D=np.full(k, 2.0),
                  Pm=np.full(k, P.sum() / k))


class LadderNetwork(ct.NonlinearIOSystem):
    """The ladder as a DAE subsystem for :func:`etadesign.fast.compile_system`.

    States (delta_m, omega_m) per machine, inputs ``dG``, ``dPm``, outputs the voltage of
    every machine bus (``V<b>_d``, ``V<b>_q``).  Only the compiled engine evaluates it (its
    python-control functions are not provided).
    """

    def __init__(self, data: Ladder, name: str = "ladder") -> None:
        self.data = data
        k = data.mbus.size
        states = [s for m in range(k) for s in (f"delta{m}", f"omega{m}")]
        outputs = [s for b in data.mbus for s in (f"V{b}_d", f"V{b}_q")]
        super().__init__(self._no_python, None, inputs=["dG", "dPm"], outputs=outputs,
                         states=states, name=name)
        self.x0 = data.x0()
        self.u0 = np.zeros(2)

    @staticmethod
    def _no_python(t, x, u, params):  # pragma: no cover - not used
        raise NotImplementedError("the ladder is evaluated by the compiled engine only")

    def algebraic_trace(self) -> AlgebraicTrace:
        d = self.data
        n, k = d.n, d.mbus.size
        X = [sp.Symbol(f"{self.name}_x{i}", real=True) for i in range(2 * k)]
        U = [sp.Symbol(f"{self.name}_u{i}", real=True) for i in range(2)]
        Z = [sp.Symbol(f"{self.name}_z{i}", real=True) for i in range(2 * n)]
        ok = sp.Symbol(f"{self.name}_ok", real=True)
        Vr, Vi = Z[0::2], Z[1::2]
        Y = d.Y
        hr: list[sp.Expr] = []
        hi: list[sp.Expr] = []
        for b in range(n):
            cols = np.flatnonzero(Y[b])
            hr.append(sp.Add(*[sp.Float(Y[b, j].real) * Vr[j] - sp.Float(Y[b, j].imag) * Vi[j]
                               for j in cols]))
            hi.append(sp.Add(*[sp.Float(Y[b, j].real) * Vi[j] + sp.Float(Y[b, j].imag) * Vr[j]
                               for j in cols]))
            v2 = Vr[b] ** 2 + Vi[b] ** 2
            P, Q = sp.Float(d.S[b].real), sp.Float(d.S[b].imag)
            hr[b] += (P * Vr[b] + Q * Vi[b]) / v2
            hi[b] += (P * Vi[b] - Q * Vr[b]) / v2
        hr[0] += U[0] * Vr[0]
        hi[0] += U[0] * Vi[0]
        f: list[sp.Expr] = []
        g: list[sp.Expr] = []
        for m, b in enumerate(d.mbus):
            delta, omega = X[2 * m], X[2 * m + 1]
            E, x = sp.Float(d.E[m]), sp.Float(d.xd[m])
            er, ei = E * sp.cos(delta), E * sp.sin(delta)
            i_r, i_i = (ei - Vi[b]) / x, -(er - Vr[b]) / x     # (E e^{j delta} - V) / (j x')
            hr[b] -= i_r
            hi[b] -= i_i
            pe = er * i_r + ei * i_i
            f += [sp.Float(OMEGA_B) * omega,
                  (sp.Float(d.Pm[m]) * (1 + U[1]) - pe - sp.Float(d.D[m]) * omega)
                  / sp.Float(2 * d.H[m])]
            g += [Vr[b], Vi[b]]
        h = [e for pair in zip(hr, hi, strict=True) for e in pair]

        def z_values(x, u):
            return np.ones(2 * n) * np.tile([1.0, 0.0], n)

        return AlgebraicTrace(x=X, u=U, z=Z, p=[], ok=ok, f=f, g=g, h=h,
                              p_values=lambda: np.zeros(0), z_values=z_values)


def ladder_system(data: Ladder) -> ct.InterconnectedSystem:
    """The ladder alone as an interconnection (what :func:`compile_system` takes)."""
    net = LadderNetwork(data)
    return ct.interconnect([net], inplist=[f"{net.name}.dG", f"{net.name}.dPm"],
                           inputs=["dG", "dPm"],
                           outlist=[f"{net.name}.{s}" for s in net.output_labels],
                           outputs=list(net.output_labels), name="ladder_loop")


def nodal_matrix(nb: int, seed: int, lossy: float = 0.1) -> sps.csc_matrix:
    """A random meshed network's H_z: the admittance matrix of a ladder with a chord from
    every third bus to one 2-7 buses on (a local, near-planar mesh, as a grid's), in real
    2 x 2 blocks [[G, -B], [B, G]] per entry (G = lossy * B per branch), a shunt on every
    bus, z ordered (Re, Im) per bus."""
    rng = np.random.default_rng(seed)
    edges = [(b, b + 1) for b in range(nb - 1)]
    edges += [(b, min(nb - 1, b + int(rng.integers(2, 8)))) for b in range(0, nb - 2, 3)]
    Y = sps.lil_matrix((nb, nb), dtype=complex)
    for f, t in edges:
        y = (lossy - 1j) * rng.uniform(5, 30)
        Y[f, f] += y
        Y[t, t] += y
        Y[f, t] -= y
        Y[t, f] -= y
    for b in range(nb):
        Y[b, b] += rng.uniform(0.05, 0.3) - 1j * rng.uniform(0.5, 2.0)
    Y = sps.csr_matrix(Y)
    blocks = sps.bmat([[Y.real, -Y.imag], [Y.imag, Y.real]]).tocsr()
    order = np.column_stack([np.arange(nb), nb + np.arange(nb)]).ravel()   # (re, im) per bus
    A = sps.csc_matrix(blocks[order][:, order])
    A.sort_indices()
    return A
