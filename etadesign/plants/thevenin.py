r"""Reduced Thevenin plant: the IBR bus h, its transformer, bus k and the grid behind it.

::

      IBR          Y_t = 1/(R_t + jX_t)          Z_th = R_th + jX_th
    (h) o---->----[ transformer ]----o (k)----[ grid impedance ]----( E e^{j delta} )
        i_net                        |                               swing + governor
                                   [Y_L + dY]  load at bus k

Per unit on 100 MVA, network frame rotating at omega_o and oriented so that
the IBR terminal voltage has angle zero at the operating point.  The source
stands for the rest of the grid: a classical machine (inertia H, damping D)
with a first-order turbine-governor (droop R_g, time constant T_g).
Network equations (solved in closed form at every evaluation):

.. math::

    \bar v_k = \frac{\bar\imath + Y_s \bar E}{Y_L + Y_s}, \quad
    \bar v_h = \bar v_k + \bar\imath / Y_t = \bar A + Z \bar\imath, \quad
    \bar A = \frac{Y_s \bar E}{Y_L + Y_s}, \quad Z = \frac{1}{Y_L + Y_s} + \frac{1}{Y_t},

with :math:`Y_s = 1/Z_{th}`.  For a current-source IBR the control-frame
current :math:`\bar\imath_c = i_d + \jmath i_q` enters as
:math:`\bar\imath = \bar\imath_c e^{\jmath\theta_c}`:

* ``frame="voltage"`` (ideal synchronisation, the default): the control frame
  is aligned with :math:`\bar v_h = r e^{\jmath\theta_c}`, which gives
  :math:`|r - Z\bar\imath_c| = |\bar A|`, i.e.
  :math:`r = \Re(Z\bar\imath_c) + \sqrt{|\bar A|^2 - \Im(Z\bar\imath_c)^2}`
  and :math:`e^{\jmath\theta_c} = \bar A/(r - Z\bar\imath_c)`;
* ``frame="fixed"``: the control frame stays at the initial angle of
  :math:`\bar v_h` (zero), :math:`\bar\imath = \bar\imath_c`.

For a voltage-source IBR (``source="voltage"``, REGFM_A1) the internal
voltage :math:`\bar e` (network frame) is behind :math:`jX_L`: the unlimited
current is :math:`\bar\imath_u = (\bar e - \bar A)/(jX_L + Z)`; when
:math:`|\bar\imath_u| > I_{max}` it is scaled to :math:`I_{max}` at the same
angle and the network is solved with that current (the internal voltage
that would produce it is :math:`\bar v_h + jX_L\bar\imath`).  If
:math:`|\bar A|^2 < \Im(Z\bar\imath_c)^2` the aligned solution does not exist
(voltage collapse): the square root is clipped at zero and the output
``solvable`` drops to 0, which the simulator reports.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

from blocks.core import Block, BlockSpec, Cx, Param, check_choice
from blocks.outer import OMEGA_O

__all__ = ["thevenin_plant", "TheveninOperatingPoint", "THEVENIN_PARAMS"]

_POS = dict(low=0.0, low_open=True)

#: Declared once: the plant's data and operating point (defaults documented).
THEVENIN_PARAMS = (
    Param("P0", 1.63, "pu", "IBR active power at the operating point (9-bus G2)"),
    Param("Q0", 0.067, "pu", "IBR reactive power at the operating point (9-bus G2)"),
    Param("V0", 1.025, "pu", "IBR terminal voltage magnitude at the operating point", **_POS),
    Param("R_t", 0.0, "pu", "transformer resistance", low=0.0),
    Param("X_t", 0.0625, "pu", "transformer reactance (9-bus transformer 2-7)", **_POS),
    Param("P_L", 3.15, "pu", "load at bus k, active (the 9-bus total load)", low=0.0),
    Param("Q_L", 1.15, "pu", "load at bus k, reactive (the 9-bus total load)"),
    Param("R_th", 0.02, "pu", "grid Thevenin resistance seen from bus k", low=0.0),
    Param("X_th", 0.2, "pu", "grid Thevenin reactance seen from bus k (9-bus machines G1, "
          "G3 behind x'_d, in parallel, approx.)", **_POS),
    Param("H", 26.65, "s", "grid inertia constant on 100 MVA (9-bus G1 + G3)", **_POS),
    Param("D", 0.0, "pu", "grid damping (pu power per pu speed)", low=0.0),
    Param("R_g", 0.05, "pu", "governor droop", **_POS),
    Param("T_g", 0.5, "s", "governor time constant", **_POS),
    Param("X_L", 0.15, "pu", "coupling reactance of a voltage-source IBR", **_POS),
    Param("I_max", 2.4, "pu", "current limit of a voltage-source IBR", **_POS),
    Param("omega_o", OMEGA_O, "rad/s", "nominal angular frequency", **_POS),
)

FRAMES = ("voltage", "fixed")
SOURCES = ("current", "voltage")


@dataclass(frozen=True)
class TheveninOperatingPoint:
    """Closed-form operating point of the Thevenin plant (network frame)."""

    v_h: complex
    v_k: complex
    i: complex
    E: complex
    Y_L: complex
    p_m: float
    P: float
    Q: float

    @property
    def delta(self) -> float:
        return cmath.phase(self.E)


def operating_point(p: dict) -> TheveninOperatingPoint:
    """Power flow of the plant: IBR at (P0, Q0, V0) with v_h on the real axis."""
    v_h = complex(p["V0"], 0.0)
    i = ((p["P0"] + 1j * p["Q0"]) / v_h).conjugate()
    z_t = complex(p["R_t"], p["X_t"])
    v_k = v_h - i * z_t
    y_l = complex(p["P_L"], -p["Q_L"]) / abs(v_k) ** 2
    i_s = y_l * v_k - i                       # current from the source into bus k
    E = v_k + complex(p["R_th"], p["X_th"]) * i_s
    p_e = (E * i_s.conjugate()).real
    if not (math.isfinite(abs(E)) and abs(v_k) > 0):
        raise ValueError(f"thevenin_plant: no operating point for P0={p['P0']}, Q0={p['Q0']}")
    return TheveninOperatingPoint(v_h, v_k, i, E, y_l, p_e, p["P0"], p["Q0"])


def _spec(frame: str, source: str, op: TheveninOperatingPoint) -> BlockSpec:
    inputs = ("i_d", "i_q") if source == "current" else ("e_d", "e_q")
    inputs += ("dG_load", "dB_load")

    def network(x, u, p, m):
        E = Cx(p.E_mag * m.cos(x.delta), p.E_mag * m.sin(x.delta))
        y_s = Cx(1, 0) / Cx(p.R_th, p.X_th)
        y_t = Cx(1, 0) / Cx(p.R_t, p.X_t)
        y_l = Cx(p.G_L + u.dG_load, p.B_L + u.dB_load)
        ysum = y_l + y_s
        A = y_s * E / ysum
        Z = Cx(1, 0) / ysum + Cx(1, 0) / y_t
        ok = 1
        if source == "current":
            ic = u.cx("i")
            if frame == "voltage":
                zi = Z * ic
                disc = A.abs2() - zi.q**2
                ok = m.where(disc >= 0, 1, 0)
                r = zi.d + m.sqrt(m.maximum(disc, 0))
                rot = A / (Cx(r, 0) - zi)
                v_h, i_net = Cx(r * rot.d, r * rot.q), ic * rot
            else:
                rot = Cx(1, 0)
                i_net = ic
                v_h = A + Z * i_net
        else:
            i_u = (u.cx("e") - A) / (Cx(0, p.X_L) + Z)
            mag2 = i_u.abs2()
            s = m.where(mag2 <= p.I_max**2, 1, p.I_max / m.sqrt(mag2 + m.EPS2))
            i_net = i_u.scale(s)
            v_h = A + Z * i_net
            rot = None
        v_k = v_h - i_net / y_t
        i_s = (E - v_k) * y_s
        return dict(E=E, v_h=v_h, v_k=v_k, i=i_net, i_s=i_s, rot=rot, ok=ok)

    def dynamics(x, u, p, m):
        n = network(x, u, p, m)
        p_e = (n["E"] * n["i_s"].conj()).d
        return {"delta": p.omega_o * (x.omega - 1),
                "omega": (x.p_m - p_e - p.D * (x.omega - 1)) / (2 * p.H),
                "p_m": (p.P_ref - (x.omega - 1) / p.R_g - x.p_m) / p.T_g}

    def output(x, u, p, m):
        n = network(x, u, p, m)
        v_h, v_k, i = n["v_h"], n["v_k"], n["i"]
        s = v_h * i.conj()
        out = {"v_h_d": v_h.d, "v_h_q": v_h.q, "v_k_d": v_k.d, "v_k_q": v_k.q,
               "i_hk_d": i.d, "i_hk_q": i.q, "v_h_mag": m.mag(v_h), "P": s.d, "Q": s.q,
               "i_mag": m.sqrt(i.abs2()), "omega_g": x.omega,
               "p_e_g": (n["E"] * n["i_s"].conj()).d, "solvable": n["ok"]}
        if source == "current":
            out.update({"cos": n["rot"].d, "sin": n["rot"].q})
        return out

    outputs = ["v_h_d", "v_h_q", "v_k_d", "v_k_q", "i_hk_d", "i_hk_q", "v_h_mag", "P", "Q",
               "i_mag", "omega_g", "p_e_g", "solvable"]
    if source == "current":
        outputs += ["cos", "sin"]
    derived = (
        Param("E_mag", abs(op.E), "pu", "grid source EMF magnitude (from the operating point)",
              **_POS),
        Param("G_L", op.Y_L.real, "pu", "load conductance at bus k (from the operating point)"),
        Param("B_L", op.Y_L.imag, "pu", "load susceptance at bus k (from the operating point)"),
        Param("P_ref", op.p_m, "pu", "governor set point (from the operating point)"),
    )
    return BlockSpec(
        name="plant", states=("delta", "omega", "p_m"), inputs=inputs, outputs=tuple(outputs),
        params=THEVENIN_PARAMS + derived, dynamics=dynamics, output=output,
        init=lambda u, p: {"delta": op.delta, "omega": 1.0, "p_m": op.p_m},
    )


def thevenin_plant(*, frame: str = "voltage", source: str = "current", name: str = "plant",
                   **params: float) -> Block:
    """Build the reduced Thevenin plant as a python-control I/O system.

    Parameters
    ----------
    frame : {"voltage", "fixed"}
        Synchronisation frame of a current-source IBR (see module docstring).
    source : {"current", "voltage"}
        Current source in the control frame (inputs ``i_d``, ``i_q``) or a
        voltage source behind X_L with a circle current limit (inputs
        ``e_d``, ``e_q`` in the network frame).
    name : str
        System name.
    **params
        Any of :data:`THEVENIN_PARAMS`; the source EMF, the load admittance
        and the governor set point follow from the operating point.

    Returns
    -------
    Block
        Inputs: ``i_d, i_q`` (or ``e_d, e_q``), ``dG_load``, ``dB_load`` (load
        admittance added at bus k).  Outputs: ``v_h_d, v_h_q, v_k_d, v_k_q``
        (network frame), ``i_hk_d, i_hk_q`` (the IBR current, network frame),
        ``v_h_mag``, ``P``, ``Q``, ``i_mag``, ``omega_g`` (grid speed, pu),
        ``p_e_g``, ``solvable`` and for a current source ``cos``, ``sin`` of the
        control-frame angle.  States: ``delta``, ``omega``, ``p_m``.  The
        attribute ``operating_point`` holds the power-flow solution.
    """
    check_choice(name, "frame", frame, FRAMES)
    check_choice(name, "source", source, SOURCES)
    base = {p.name: p for p in THEVENIN_PARAMS}
    unknown = sorted(set(params) - set(base))
    if unknown:
        raise TypeError(f"{name}: unknown parameter(s) {unknown}; accepted: {sorted(base)}")
    values = {k: base[k].validate(params.get(k, base[k].default), name) for k in base}
    op = operating_point(values)
    spec = _spec(frame, source, op)
    blk = spec.build(name=name, **values)
    blk.operating_point = op
    blk.frame, blk.source = frame, source
    return blk
