r"""Dynamic-phasor network devices: series RL branches, shunt capacitance, pi sections, loads
and transformers in the dq frame rotating at :math:`\omega_o`.

Frame and units
---------------
Every complex quantity is a Park vector :math:`z = z_d + \jmath z_q` of the network frame
rotating at :math:`\omega_o` (the frame of the RMS network, :mod:`blocks.machines`), held as a
``(_d, _q)`` pair of real signals.  Per unit, with time in seconds, reactance
:math:`X = \omega_o L` and susceptance :math:`B = \omega_o C`.  A stationary-frame circuit
law :math:`L\,di/dt = v - Ri` becomes, for :math:`z_{dq} = z_{\alpha\beta}e^{-\jmath\omega_o t}`,

.. math::

    \frac{X}{\omega_o}\frac{d\bar\imath}{dt} = \bar v_a - \bar v_b - R\,\bar\imath
    - \jmath X\,\bar\imath \quad\text{(series RL)}, \qquad
    \frac{B}{\omega_o}\frac{d\bar v}{dt} = \sum\bar\imath_{in} - (G + \jmath B)\,\bar v
    \quad\text{(shunt)}.

The device contract (what the network builder uses)
---------------------------------------------------
Each device is written once as residuals of its *flow variables*,

.. math::

    \varepsilon_k\,\frac{dz_k}{dt} = r_k(z, u; p), \qquad
    \varepsilon_k = X_k/\omega_o \;(= L_k)\ \text{for a series current},\quad
    \varepsilon_k = B_k/\omega_o \;(= C_k)\ \text{for a node voltage},

and the option ``form`` chooses what the block makes of them:

========== ========================================= =========================================
form        flow variables ``z`` (``i_d, i_q`` ...)   equations
========== ========================================= =========================================
dynamic     **states**                                :math:`dz_k/dt = r_k/\varepsilon_k`
algebraic   **inputs** (the network's algebraic       outputs ``r_<flow>`` :math:`= r_k`, to be
            unknowns)                                 driven to 0 by the network solver
========== ========================================= =========================================

The algebraic form is the singular limit :math:`\varepsilon_k \to 0` (:math:`L, C \to 0`
in the coefficient of the derivative) with :math:`X` and :math:`B` kept fixed in
:math:`r_k`: the quasi-stationary phasor network :math:`0 = \bar v_a - \bar v_b -
(R + \jmath X)\bar\imath`, :math:`0 = \sum\bar\imath_{in} - (G + \jmath B)\bar v`, i.e. the
admittance-matrix network of the RMS model.  Both forms call the same residual function, so
the dynamic network's equilibrium *is* the algebraic network's solution (tested).  The other
outputs (terminal currents, voltages) are the same expressions of the flow variables in both
forms.  Naming: in the algebraic form the dynamic form's states become inputs of the same
names and the residual of state ``s`` is the output ``r_s``.

=================== ======================= =========================== =======================
device              flow variables          other inputs                outputs
=================== ======================= =========================== =======================
``rl_branch``       ``i`` (a -> b)          ``v_a``, ``v_b``            ``i``, ``i_a``, ``i_b``
``transformer``     ``i`` (impedance side)  ``v_a`` (tap), ``v_b``      ``i``, ``i_a``, ``i_b``
``rl_load``         ``i`` (drawn)           ``v``                       ``i``
``shunt_capacitor`` ``v`` (node voltage)    ``i_<inj>`` (injected)      ``v``
``pi_section``      ``v_a``, ``i``, ``v_b`` ``i_a``, ``i_b`` (injected) ``v_a``, ``i``, ``v_b``
=================== ======================= =========================== =======================

``i_a``, ``i_b`` of a two-port are the currents it *draws from* nodes a and b
(:math:`\bar\imath_a = \bar\imath`, :math:`\bar\imath_b = -\bar\imath` for a branch); the
inputs ``i_<inj>`` of a node are currents *injected into* it.

How the network builder assembles a dynamic-phasor network
----------------------------------------------------------
* **Nodes.**  One :func:`shunt_capacitor` per bus, its voltage the node's state: :math:`B`
  is the sum of the half line charging :math:`B_{line}/2` of every pi section at the bus
  and the bus shunts; node KCL is its residual, the injections are the devices' currents
  (generator and IBR currents in, branch and load currents drawn out with a minus sign).
  A capacitive constant-impedance load (:math:`Q < 0`) is a parallel :math:`G + \jmath B`
  added to the node (``G``, ``B`` of the node).
* **Branches.**  One :func:`rl_branch` (line: the series part of the pi section) or
  :func:`transformer` per branch, its series current the state.  :func:`pi_section` is the
  same equations as a self-contained two-port (its own end nodes), for single-line studies
  and the closed-form checks; in a network the half shunts go to the bus nodes instead, so
  that every bus voltage is one state.
* **Loads.**  An inductive constant-impedance load is a series RL to ground
  (:func:`rl_load`, :math:`R + \jmath X = |V_0|^2/S_0^*`, :func:`load_impedance`); its
  current is a state.  Chosen over parallel RL because it is the branch equation with
  :math:`v_b = 0` (no new law), stays defined for :math:`Q \to 0^+` as a limit and has the
  damped dc-offset mode :math:`-R\omega_o/X \pm \jmath\omega_o` of a real load (a parallel
  RL has an undamped inductor current).  A load with :math:`X = 0` is algebraic (its
  ``form="algebraic"``, local to the node).
* **Devices.**  Machines with stator flux dynamics (:mod:`blocks.stator`) and current-source
  IBRs inject currents that are functions of their states only, with no feedthrough from the
  terminal voltage, so the dynamic network is an ODE, with no algebraic loop.  An IBR's
  control frame is :func:`blocks.pll.frame_pll`'s :math:`e^{\jmath\hat\theta}` (outputs
  ``cos``, ``sin``) in place of the ideal voltage-aligned frame.
* **Buses without capacitance.**  Where only inductive devices meet (a generator bus:
  machine stator and step-up transformer, as buses 1-3 of the 9-bus case), node KCL with
  :math:`B = 0` forces a sum of inductor currents to zero (an inductor cut set): the node
  cannot be a state.  Give such a bus a small shunt :math:`B`; the node then resonates at
  :math:`\omega_r = \omega_o/\sqrt{B\,(x'' \parallel X_t)}`, seen at
  :math:`\omega_r \pm \omega_o` in dq (e.g. :math:`B = 0.1`, G3 behind 3-9:
  :math:`\omega_r \approx 14.8\,\omega_o`, tested), so choose :math:`B` to keep
  :math:`\omega_r` within the step's reach (below about :math:`20\,\omega_o` at 50 µs).
  The alternatives are to merge the stator and transformer inductances into one branch, or
  to keep that node algebraic (``form="algebraic"`` for it and an algebraic-stator machine).
* **The algebraic network** is the same device list with ``form="algebraic"`` everywhere:
  the unknowns are all the flow variables (bus voltages and branch currents), the equations
  all the residuals; eliminating the branch currents gives :math:`Y_{bus}\bar v =
  \bar\imath_{inj}` exactly (tested against the hand-built admittance of each device).
  Mixed forms (dynamic lines, algebraic loads) follow from the same contract.

Eigenvalue expectations and the integration step
------------------------------------------------
A stationary-frame mode :math:`\lambda` of the network appears in the dq frame as the pair
:math:`\lambda - \jmath\omega_o` and its conjugate :math:`\bar\lambda + \jmath\omega_o`
(the real dq equations carry both): for a conjugate pair
:math:`\lambda, \bar\lambda = \sigma \pm \jmath\omega_d` the dq system has the four
eigenvalues :math:`\sigma \pm \jmath(\omega_d \pm \omega_o)`.

* RL branch fed by stiff nodes (the dc-offset mode, :math:`\lambda = -R/L`):
  :math:`-R\omega_o/X \pm \jmath\omega_o`; for the 9-bus lines :math:`-R\omega_o/X`
  is 44 to 87 1/s, and a transformer with :math:`R = 0` is undamped on its own (the
  network damps it through the loads and lines).
* Series RL fed by a stiff source with a shunt :math:`C` at the open end:
  :math:`\lambda^2 + (R/L)\lambda + 1/(LC) = 0`, i.e.
  :math:`\sigma = -R\omega_o/(2X)`, :math:`\omega_d = \omega_o\sqrt{1/(XB) -
  R^2/(4X^2)}`: the 9-bus lines alone (:math:`XB` = 0.011 to 0.061 with their full
  charging) resonate at :math:`\omega_d` = 4 to 10 :math:`\omega_o`.
* The WSCC 9-bus network assembled as above (generator buses 1-3 stiff behind their
  transformers, loads series RL; computed with these blocks): the line-charging resonances at
  dq frequencies 5 to 17.5 :math:`\omega_o` (up to :math:`6.6\cdot10^3` rad/s, 1.05 kHz),
  damped at only 23 to 125 1/s; the dc-offset modes at :math:`\pm\jmath\omega_o`, damped at
  25 to 950 1/s.  Machine stators add :math:`-R_a\omega_o/X'' \pm \jmath\omega_o`
  (:mod:`blocks.stator`).
* Step: with :math:`|\lambda| \le 6.6\cdot10^3` 1/s, :math:`h = 50\,\mu s` gives
  :math:`|h\lambda| \le 0.33` (19 steps per period of the fastest resonance,
  :math:`\omega_o h = 0.019` rad per step).  On an undamped mode :math:`\jmath\omega` the
  trapezoidal rule keeps the amplitude and turns at :math:`(2/h)\arctan(\omega h/2)`
  (-0.9 % at 1.05 kHz); RK4 loses :math:`\approx(\omega h)^6/144 = 9\cdot10^{-6}` of the
  amplitude per step (a time constant of 5.6 s against the modes' own 1/23 s) with a
  frequency error of -1e-4: both resolve the fast modes at 50 µs, as the dynamic-phasor
  study uses; 100 µs already costs the trapezoidal rule 3.4 % of frequency.  The algebraic
  network has none of these modes; its RMS step (ms) is set by the controls.
* Taps with charging: a half shunt on the tap side of an ideal transformer :math:`t` is seen
  at the bus as :math:`\jmath b/|t|^2`, exactly and dynamically (:math:`C/|t|^2`), so the
  builder adds it to the bus node so scaled (the project's :class:`Branch` places the
  from-end charging behind the tap, as MATPOWER does).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from blocks.core import BlockSpec, Cx, Param, check_choice, factory
from blocks.outer import OMEGA_O

__all__ = ["FORMS", "rl_branch", "transformer", "rl_load", "shunt_capacitor", "pi_section",
           "load_impedance", "flow_variables"]

#: The two forms of every device: the flow variables as states, or as algebraic unknowns.
FORMS = ("dynamic", "algebraic")

_OMEGA = Param("omega_o", OMEGA_O, "rad/s", "frame (nominal) angular frequency", low=0.0,
               low_open=True)
_R = Param("R", 0.01, "pu", "series resistance", low=0.0)
_X = Param("X", 0.1, "pu", "series reactance X = omega_o L (> 0 in the dynamic form)", low=0.0)


def _dq(stem: str) -> tuple[str, str]:
    return (f"{stem}_d", f"{stem}_q")


class _Flows:
    """Names looked up among the states first, then the inputs (the flow variables are the
    one or the other, by form)."""

    def __init__(self, x: Any, u: Any) -> None:
        self._x, self._u = x, u

    def __getattr__(self, name: str) -> Any:
        try:
            return getattr(self._x, name)
        except AttributeError:
            return getattr(self._u, name)

    def cx(self, stem: str) -> Cx:
        return Cx(getattr(self, stem + "_d"), getattr(self, stem + "_q"))


# --------------------------------------------------------------------------- the two laws
def _series_residual(v_a: Cx, v_b: Cx, i: Cx, p: Any) -> Cx:
    r"""Series RL: :math:`r = \bar v_a - \bar v_b - (R + \jmath X)\bar\imath` (pu voltage)."""
    return v_a - v_b - Cx(p.R, p.X) * i


def _shunt_residual(i_in: Cx, v: Cx, g: Any, b: Any) -> Cx:
    r"""Node KCL: :math:`r = \sum\bar\imath_{in} - (G + \jmath B)\bar v` (pu current)."""
    return i_in - Cx(g, b) * v


# --------------------------------------------------------------------------- the generator
def _device_spec(name: str, form: str, flows: tuple[str, ...], inputs: tuple[str, ...],
                 outputs: tuple[str, ...], params: tuple[Param, ...],
                 residuals: Callable[..., Mapping[str, Cx]],
                 eps: Callable[[Any], Mapping[str, Any]],
                 out: Callable[..., Mapping[str, Any]],
                 positive: tuple[str, ...]) -> BlockSpec:
    """Build the dynamic or algebraic form of a device from its residuals (module docstring).

    ``residuals(w, p, m)`` returns ``{flow stem: Cx}``, ``eps(p)`` the derivative coefficient
    of each flow, ``out(w, p, m)`` the outputs; ``w`` holds the flows and inputs by name.
    ``positive``: parameters that must be > 0 in the dynamic form (they divide the rates).
    """
    check_choice(name, "form", form, FORMS)
    flow_vars = tuple(n for s in flows for n in _dq(s))

    def dynamics(x, u, p, m):
        w = _Flows(x, u)
        r, e = residuals(w, p, m), eps(p)
        rates = {}
        for s in flows:
            rates[f"{s}_d"], rates[f"{s}_q"] = r[s].d / e[s], r[s].q / e[s]
        return rates

    def output(x, u, p, m):
        w = _Flows(x, u)
        y = dict(out(w, p, m))
        if form == "algebraic":
            for s, r in residuals(w, p, m).items():
                y[f"r_{s}_d"], y[f"r_{s}_q"] = r.d, r.q
        return y

    def check(values, owner):
        if form != "dynamic":
            return
        for n in positive:
            if not values[n] > 0:
                raise ValueError(f"{owner}: parameter {n!r} = {values[n]!r} must be > 0 in "
                                 f"the dynamic form ({n}/omega_o multiplies a derivative); "
                                 f"accepted range (0, inf) pu, or form='algebraic'")

    if form == "dynamic":
        return BlockSpec(name=name, states=flow_vars, inputs=inputs, outputs=outputs,
                         params=params, dynamics=dynamics, output=output, check=check)
    return BlockSpec(name=name, states=(), inputs=inputs + flow_vars,
                     outputs=outputs + tuple(f"r_{n}" for n in flow_vars), params=params,
                     output=output, check=check)


def flow_variables(block: Any) -> tuple[str, ...]:
    """The flow variables of a device block: its states (dynamic form) or, in the algebraic
    form, the inputs whose residual ``r_<name>`` is an output."""
    if block.nstates:
        return tuple(block.state_labels)
    outs = set(block.output_labels)
    return tuple(n for n in block.input_labels if f"r_{n}" in outs)


def _two_port_out(i: Cx, i_a: Cx) -> dict[str, Any]:
    return {"i_d": i.d, "i_q": i.q, "i_a_d": i_a.d, "i_a_q": i_a.q, "i_b_d": -i.d,
            "i_b_q": -i.q}


_TWO_PORT_IN = _dq("v_a") + _dq("v_b")
_TWO_PORT_OUT = _dq("i") + _dq("i_a") + _dq("i_b")


# --------------------------------------------------------------------------- RL branch
def _rl_branch_spec(form: str = "dynamic") -> BlockSpec:
    return _device_spec(
        "rl_branch", form, ("i",), _TWO_PORT_IN, _TWO_PORT_OUT, (_R, _X, _OMEGA),
        residuals=lambda w, p, m: {"i": _series_residual(w.cx("v_a"), w.cx("v_b"), w.cx("i"),
                                                         p)},
        eps=lambda p: {"i": p.X / p.omega_o},
        out=lambda w, p, m: _two_port_out(w.cx("i"), w.cx("i"))
        , positive=("X",))


@factory(_rl_branch_spec, options={"form": "dynamic"})
def rl_branch():
    r"""Series RL branch from node a to node b (a line's series part).

    .. math::

        \frac{X}{\omega_o}\frac{d\bar\imath}{dt} = \bar v_a - \bar v_b
        - (R + \jmath X)\,\bar\imath
        \qquad\text{(form="algebraic": } 0 = \text{the right-hand side)}.

    ``i`` flows from a to b; ``i_a = i`` and ``i_b = -i`` are drawn from the nodes.  Fed by
    stiff nodes the eigenvalues are :math:`-R\omega_o/X \pm \jmath\omega_o` (the dc-offset
    mode :math:`-R/L` seen from the frame); the equilibrium is the phasor
    :math:`(\bar v_a - \bar v_b)/(R + \jmath X)`.

    ::

        v_a o---[ R ]---[ L = X/omega_o ]---o v_b
                 i -->
    """


# --------------------------------------------------------------------------- transformer
def _tap(p: Any, m: Any) -> Cx:
    return Cx(p.tap * m.cos(p.shift), p.tap * m.sin(p.shift))


def _transformer_spec(form: str = "dynamic") -> BlockSpec:
    def residuals(w, p, m):
        return {"i": _series_residual(w.cx("v_a") / _tap(p, m), w.cx("v_b"), w.cx("i"), p)}

    def out(w, p, m):
        i = w.cx("i")
        return _two_port_out(i, i / _tap(p, m).conj())

    return _device_spec(
        "transformer", form, ("i",), _TWO_PORT_IN, _TWO_PORT_OUT,
        (Param("R", 0.0, "pu", "winding resistance", low=0.0),
         Param("X", 0.06, "pu", "leakage reactance X = omega_o L (> 0 in the dynamic "
                   "form)", low=0.0),
         Param("tap", 1.0, "pu", "off-nominal turns ratio |t| (tap on side a)", low=0.0,
               low_open=True),
         Param("shift", 0.0, "rad", "phase shift arg t"), _OMEGA),
        residuals=residuals, eps=lambda p: {"i": p.X / p.omega_o}, out=out, positive=("X",))


@factory(_transformer_spec, options={"form": "dynamic"})
def transformer():
    r"""Transformer: ideal :math:`t:1` on side a, then the series leakage RL to side b.

    Tap placement (MATPOWER's and PSS/E's "tap on the from side"): the ideal transformer
    :math:`t = |t|e^{\jmath\phi}` (``tap``, ``shift``) sits at terminal a and the impedance on
    the b side of it, so

    .. math::

        \frac{X}{\omega_o}\frac{d\bar\imath}{dt} = \frac{\bar v_a}{t} - \bar v_b
        - (R + \jmath X)\,\bar\imath, \qquad
        \bar\imath_a = \frac{\bar\imath}{t^*}, \qquad \bar\imath_b = -\bar\imath,

    lossless in the ideal part (:math:`\bar v_a\bar\imath_a^* = (\bar v_a/t)\bar\imath^*`).
    At rest, with :math:`y = 1/(R + \jmath X)`, the two-port admittance is MATPOWER's
    :math:`[[y/|t|^2, -y/t^*], [-y/t, y]]` (tested).

    ::

        v_a o--( t:1 )--[ R ]--[ L ]--o v_b
               i_a = i/t*   i -->
    """


# --------------------------------------------------------------------------- load
def _rl_load_spec(form: str = "dynamic") -> BlockSpec:
    return _device_spec(
        "rl_load", form, ("i",), _dq("v"), _dq("i"),
        (Param("R", 1.0, "pu", "load resistance (series)", low=0.0),
         Param("X", 0.3, "pu", "load reactance X = omega_o L (series; > 0 in the dynamic "
               "form)", low=0.0), _OMEGA),
        residuals=lambda w, p, m: {"i": _series_residual(w.cx("v"), Cx(0, 0), w.cx("i"), p)},
        eps=lambda p: {"i": p.X / p.omega_o},
        out=lambda w, p, m: {"i_d": w.i_d, "i_q": w.i_q}, positive=("X",))


@factory(_rl_load_spec, options={"form": "dynamic"})
def rl_load():
    r"""Constant-impedance load as a series RL to ground (the branch law with :math:`v_b = 0`).

    .. math::

        \frac{X}{\omega_o}\frac{d\bar\imath}{dt} = \bar v - (R + \jmath X)\,\bar\imath,

    ``i`` drawn from the node.  :math:`R + \jmath X = |V_0|^2/S_0^*` draws :math:`S_0` at
    :math:`|V_0|` at rest (:func:`load_impedance`).  A capacitive load (:math:`Q_0 < 0`) is a
    parallel :math:`G + \jmath B` at its node instead (:func:`shunt_capacitor`).

    ::

        v o---[ R ]---[ L = X/omega_o ]---| ground      i -->
    """


def load_impedance(s: complex, v_mag: float = 1.0) -> tuple[float, float]:
    r"""Series :math:`(R, X)` of a constant-impedance load drawing ``s`` at ``v_mag``.

    :math:`R + \jmath X = |V_0|^2/S_0^*`.  Raises ``ValueError`` unless :math:`P_0 \ge 0`,
    :math:`Q_0 \ge 0`, :math:`S_0 \ne 0` and ``v_mag`` > 0 (a capacitive load is a node shunt:
    :math:`G = P_0/|V_0|^2`, :math:`B = -Q_0/|V_0|^2`).
    """
    s = complex(s)
    if not (v_mag > 0):
        raise ValueError(f"load_impedance: 'v_mag' = {v_mag!r}; accepted range (0, inf) pu")
    if s == 0 or s.real < 0 or s.imag < 0:
        raise ValueError(f"load_impedance: 's' = {s!r}; accepted: P >= 0, Q >= 0, s != 0 "
                         "(a capacitive load is a node shunt G + jB)")
    z = v_mag ** 2 / s.conjugate()
    return z.real, z.imag


# --------------------------------------------------------------------------- shunt / node
def _shunt_spec(form: str = "dynamic", injections: tuple[str, ...] = ("in",)) -> BlockSpec:
    injections = tuple(str(n) for n in injections)
    if not injections or len(set(injections)) != len(injections):
        raise ValueError(f"shunt_capacitor: option 'injections' = {injections!r} must be one "
                         "or more distinct names")

    def residuals(w, p, m):
        i_in = Cx(0, 0)
        for n in injections:
            i_in = i_in + w.cx(f"i_{n}")
        return {"v": _shunt_residual(i_in, w.cx("v"), p.G, p.B)}

    return _device_spec(
        "shunt", form, ("v",), tuple(c for n in injections for c in _dq(f"i_{n}")), _dq("v"),
        (Param("B", 0.1, "pu", "shunt susceptance B = omega_o C (> 0 in the dynamic form)",
               low=0.0),
         Param("G", 0.0, "pu", "shunt conductance", low=0.0), _OMEGA),
        residuals=residuals, eps=lambda p: {"v": p.B / p.omega_o},
        out=lambda w, p, m: {"v_d": w.v_d, "v_q": w.v_q}, positive=("B",))


@factory(_shunt_spec, options={"form": "dynamic", "injections": ("in",)})
def shunt_capacitor():
    r"""Shunt capacitance (with an optional parallel conductance): a network node.

    .. math::

        \frac{B}{\omega_o}\frac{d\bar v}{dt} = \sum_n \bar\imath_n - (G + \jmath B)\,\bar v,

    the node's KCL with the currents ``i_<n>`` (option ``injections``, default ``("in",)``)
    injected into it.  Its voltage is the node state of the dynamic network; in the
    algebraic form the residual is the node's row of :math:`Y_{bus}\bar v = \bar\imath`.

    ::

        sum i_n --> o v
                    |
                  [ C = B/omega_o ] || [ G ]
                    |
                  ground
    """


# --------------------------------------------------------------------------- pi section
def _pi_spec(form: str = "dynamic") -> BlockSpec:
    def residuals(w, p, m):
        i, v_a, v_b = w.cx("i"), w.cx("v_a"), w.cx("v_b")
        return {"v_a": _shunt_residual(w.cx("i_a") - i, v_a, 0, p.B / 2),
                "i": _series_residual(v_a, v_b, i, p),
                "v_b": _shunt_residual(w.cx("i_b") + i, v_b, 0, p.B / 2)}

    return _device_spec(
        "pi_section", form, ("v_a", "i", "v_b"), _dq("i_a") + _dq("i_b"),
        _dq("v_a") + _dq("i") + _dq("v_b"),
        (_R, _X, Param("B", 0.15, "pu", "total shunt susceptance (B/2 at each end; > 0 in the "
                       "dynamic form)", low=0.0), _OMEGA),
        residuals=residuals,
        eps=lambda p: {"v_a": p.B / (2 * p.omega_o), "i": p.X / p.omega_o,
                       "v_b": p.B / (2 * p.omega_o)},
        out=lambda w, p, m: {n: getattr(w, n) for n in _dq("v_a") + _dq("i") + _dq("v_b")},
        positive=("X", "B"))


@factory(_pi_spec, options={"form": "dynamic"})
def pi_section():
    r"""Pi section as a self-contained two-port: half shunts at its own end nodes.

    .. math::

        \frac{B}{2\omega_o}\frac{d\bar v_a}{dt} = \bar\imath_a - \bar\imath
        - \jmath\frac{B}{2}\bar v_a, \qquad
        \frac{X}{\omega_o}\frac{d\bar\imath}{dt} = \bar v_a - \bar v_b
        - (R + \jmath X)\bar\imath, \qquad
        \frac{B}{2\omega_o}\frac{d\bar v_b}{dt} = \bar\imath_b + \bar\imath
        - \jmath\frac{B}{2}\bar v_b,

    ``i_a``, ``i_b``: currents injected into the ends from outside.  The equations are those
    of :func:`rl_branch` and :func:`shunt_capacitor` (the same residual functions); a network
    puts the half shunts on its bus nodes instead (module docstring).  Open at both ends the
    stationary-frame modes are :math:`0` and the roots of
    :math:`L\lambda^2 + R\lambda + 4/C = 0`, each seen at :math:`\pm\jmath\omega_o` in dq.

    ::

        i_a --> o v_a ---[ R ]---[ L ]--- v_b o <-- i_b
                |          i -->              |
              [ C/2 ]                       [ C/2 ]
    """
