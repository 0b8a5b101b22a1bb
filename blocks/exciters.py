r"""Excitation systems: the IEEE Type-1 (DC1) exciter of Sauer & Pai.

The exciter of every machine of the WSCC 9-bus example (Sauer & Pai, example 7.1) is the IEEE
Type-1 rotating exciter with a rate-feedback stabiliser, written in the book's state form

.. math::

    T_E\,\dot E_{fd} = -(K_E + S_E(E_{fd}))\,E_{fd} + V_R,

    T_F\,\dot R_f = -R_f + \frac{K_F}{T_F} E_{fd},

    T_A\,\dot V_R = -V_R + K_A R_f - \frac{K_A K_F}{T_F} E_{fd} + K_A (V_{ref} - V_t),

with the saturation function :math:`S_E(E_{fd}) = A\,e^{B E_{fd}}`
(:math:`A = 0.0039`, :math:`B = 1.555`).  The rate feedback :math:`K_F s/(1 + sT_F)` of
:math:`E_{fd}` appears as the state :math:`R_f`: :math:`R_f - (K_F/T_F)E_{fd}` is the
feedback signal.

**Self-excited fields** (:math:`K_E < 0`, common in DC1 data).  At rest the regulator output
holds :math:`V_R = g(E_{fd}) = (K_E + S_E(E_{fd}))E_{fd}`.  For :math:`B \ge 0` the slope
:math:`g'(E) = K_E + S_E(E)(1 + BE)` rises with E on :math:`E \ge 0`, so g has one minimum
(the knee :math:`E^*`, :math:`g'(E^*) = 0`) and two monotone branches: the rising branch
:math:`E > E^*` (the field's own loop stable) and the falling branch :math:`0 \le E < E^*`
(only with :math:`K_E + S_E(0) < 0`: the field alone is unstable, pole :math:`-g'/T_E > 0`,
and the regulator's feedback through the machine holds it, with :math:`V_R < 0`).  The
parameter ``branch`` (+1 rising, -1 falling) says on which branch the steady state lies; on
each branch the root of :math:`g(E) = V_R` is unique and regular.  Accepted: any finite
:math:`K_E` whose operating :math:`E_{fd}` lies on the named branch, i.e. every :math:`K_E`
except the knee value :math:`K_E = -S_E(E_{fd})(1 + BE_{fd})`, where the steady state is a
double root (:math:`dE_{fd}/dV_R` infinite, no regular initial state).  Whether the falling
branch is stable is the closed loop's property (machine and network included): check it on
the plant's linearisation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from blocks.core import BlockSpec, Param, check_choice, check_ordered, factory
from blocks.saturation import check_saturation_points, saturation_line, saturation_product

__all__ = ["ieee_t1_exciter", "exciter_values", "ieee_t1_setpoint", "field_slope",
           "field_branch", "ieeex1_field_slope", "k_e_lower_bound", "ieeex1_exciter",
           "ieeex1_setpoint", "ieeex1_field_voltage",
           "ieeex1_values", "ieeet1_values", "sexs_exciter", "sexs_setpoint", "sexs_values"]

_POS = dict(low=0.0, low_open=True)


def _saturation(p: Any, e_fd: Any, exp: Any) -> Any:
    return p.A_sat * exp(p.B_sat * e_fd)


def field_slope(values: Any, e_fd: float) -> float:
    r"""Slope of the exciter's steady-state field characteristic at ``e_fd``.

    :math:`g(E_{fd}) = (K_E + S_E(E_{fd}))E_{fd}` is the regulator output that holds
    :math:`E_{fd}` at rest; its slope
    :math:`g'(E_{fd}) = K_E + S_E(E_{fd})(1 + B E_{fd})` is the gain of the field's own
    (open-regulator) equation :math:`T_E\dot E_{fd} = -g(E_{fd}) + V_R`.  ``values`` is a
    mapping or an attribute namespace with ``K_E``, ``A_sat``, ``B_sat``.
    """
    get = values.__getitem__ if isinstance(values, Mapping) else values.__getattr__
    if not math.isfinite(get("B_sat") * e_fd) or get("B_sat") * e_fd > 700.0:
        return math.inf
    return get("K_E") + get("A_sat") * math.exp(get("B_sat") * e_fd) * (1.0 + get("B_sat") * e_fd)


def k_e_lower_bound(values: Mapping[str, float], e_fd: float) -> float:
    r"""The smallest accepted :math:`K_E` for the operating field voltage ``e_fd``.

    The steady state :math:`(K_E + S_E(E_{fd}))E_{fd} = V_R` is a regular, locally unique
    root, and the field equation is stable at it, when :math:`g'(E_{fd}) > 0`
    (:func:`field_slope`), i.e. :math:`K_E > -S_E(E_{fd})(1 + B E_{fd})`.  Below the bound the
    initialisation has no such root (a self-excited field whose own loop is unstable at the
    operating point): :func:`ieee_t1_setpoint` refuses it.
    """
    return -values["A_sat"] * math.exp(values["B_sat"] * e_fd) * (1.0 + values["B_sat"] * e_fd)


def field_branch(slope: float) -> float:
    r"""The ``branch`` value of a steady state whose field slope :math:`g'(E_{fd})` is ``slope``.

    +1.0 on the rising branch (:math:`g' > 0`), -1.0 on the falling branch (:math:`g' < 0`);
    ``ValueError`` at the knee (:math:`g' = 0`, or not finite), where the steady state is not
    a regular root.  ``slope``: :func:`field_slope` (IEEE-T1) or :func:`ieeex1_field_slope`.
    """
    if not (math.isfinite(slope) and slope != 0.0):
        raise ValueError(f"field_branch: field slope g'(E_fd) = {slope!r}; accepted: finite "
                         "and nonzero (at the knee g' = 0 the steady state is a double root)")
    return 1.0 if slope > 0 else -1.0


def _check_branch(values: Any, owner: str) -> None:
    if values["branch"] not in (1.0, -1.0):
        raise ValueError(f"{owner}: parameter 'branch' = {values['branch']!r}; accepted: +1 "
                         "(rising branch of the field characteristic) or -1 (falling branch)")


def _solve_e_fd_falling(p: Any, v_r: float) -> float:
    r"""E_fd on the falling branch :math:`0 \le E < E^*` with :math:`g(E) = V_R` (bisection).

    g decreases strictly from g(0) = 0 to its minimum at the knee :math:`E^*` (found by
    bisection on the increasing slope g'), so the root exists and is unique when
    :math:`g(E^*) < V_R \le 0`; otherwise ``ValueError`` naming K_E.
    """
    def g(z: float) -> float:
        return (p.K_E + p.A_sat * math.exp(p.B_sat * z)) * z

    if p.B_sat == 0:
        slope = p.K_E + p.A_sat
        if slope < 0:
            return v_r / slope
        knee, g_min = 0.0, 0.0
    else:
        knee, g_min = 0.0, 0.0
        if field_slope(p, 0.0) < 0:
            lo, hi = 0.0, 1.0 / p.B_sat
            while field_slope(p, hi) < 0:
                lo, hi = hi, 2.0 * hi
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if field_slope(p, mid) < 0 else (lo, mid)
                if hi - lo <= 1e-16 * hi:
                    break
            knee = lo
            g_min = g(knee)
        if g_min < v_r <= 0:
            lo, hi = 0.0, knee                    # g(lo) >= v_r > g(hi)
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if g(mid) >= v_r else (lo, mid)
                if hi - lo <= 1e-16 * max(hi, 1e-300):
                    break
            e = 0.5 * (lo + hi)
            for _ in range(3):                    # polish (g' < 0 away from the knee)
                d = field_slope(p, e)
                if d < 0:
                    e_new = e - (g(e) - v_r) / d
                    if 0.0 <= e_new < knee:
                        e = e_new
            return e
    raise ValueError(f"ieee_t1_exciter: parameter 'K_E' = {p.K_E!r} with branch = -1: no steady "
                     f"state with (K_E + S_E(E_fd)) E_fd = V_R = {v_r:.6g} on the falling branch "
                     f"(accepted: K_E + A_sat < 0 and g(knee) = {g_min:.6g} < V_R <= 0, knee "
                     f"E_fd = {knee:.6g} pu)")


def _solve_e_fd(p: Any, v_r: float) -> float:
    """E_fd with (K_E + S_E(E_fd)) E_fd = V_R (damped Newton).

    The start is v_r/(K_E + A_sat) when that slope is not small; each step is limited to
    1/B_sat (the exponential grows by at most e per step), so a small K_E + A_sat cannot
    throw the iterate to where exp overflows.  A root that is not reached, or where the
    slope of the characteristic is not positive, raises ``ValueError`` naming K_E.
    """
    slope0 = p.K_E + p.A_sat
    cap = 1.0 / p.B_sat if p.B_sat > 0 else math.inf
    e = v_r / slope0 if slope0 > 1e-3 else 0.0
    if slope0 <= 1e-3 and p.B_sat > 0:
        # a (nearly) self-excited field: start right of the root on the rising, convex branch
        # of g(E) = (K_E + S_E(E)) E, from where Newton descends monotonically onto the root
        e = cap

        def g(z: float) -> float:
            return (p.K_E + p.A_sat * math.exp(p.B_sat * z)) * z

        while e * p.B_sat < 700.0 and not (g(e) >= v_r and field_slope(p, e) > 0):
            e *= 2.0
    f = math.inf
    for _ in range(200):
        s = p.A_sat * math.exp(min(p.B_sat * e, 700.0))
        f = (p.K_E + s) * e - v_r
        df = p.K_E + s + s * p.B_sat * e
        step = f / df if df != 0 else math.copysign(cap, f)
        step = max(-cap, min(cap, step))
        e -= step
        if abs(step) < 1e-15 * max(1.0, abs(e)):
            break
    s = p.A_sat * math.exp(min(p.B_sat * e, 700.0))
    f = (p.K_E + s) * e - v_r
    if not (abs(f) <= 1e-10 * max(1.0, abs(v_r)) and field_slope(p, e) > 0):
        raise ValueError(f"ieee_t1_exciter: parameter 'K_E' = {p.K_E!r} gives no steady state "
                         f"with (K_E + S_E(E_fd)) E_fd = V_R = {v_r:.6g} on the rising branch "
                         "of the field characteristic; accepted: K_E > -S_E(E_fd)(1 + B_sat "
                         "E_fd) at the operating E_fd")
    return e


def _ieee_t1_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        # V_R's input K_A (V_ref - v_t - V_F); V_F = K_F/T_F E_fd - R_f (the rate feedback)
        f_vr = (-x.V_R + p.K_A * (p.V_ref - u.v_t - _rate_feedback(x, p))) / p.T_A
        # non-windup limit on V_R: the derivative is held at zero at a limit it pushes against
        return {**_dc_field(x, p, _saturation(p, x.E_fd, m.exp) * x.E_fd),
                "V_R": _non_windup(m, x.V_R, f_vr, p.V_R_min, p.V_R_max)}

    def output(x, u, p, m):
        return {"E_fd": x.E_fd, "V_R": x.V_R}

    def init(u, p):
        v_r = p.K_A * (p.V_ref - u.v_t)
        e_fd = _solve_e_fd(p, v_r) if p.branch > 0 else _solve_e_fd_falling(p, v_r)
        return {"E_fd": e_fd, "R_f": p.K_F / p.T_F * e_fd, "V_R": v_r}

    return BlockSpec(
        name="exciter", states=("E_fd", "R_f", "V_R"), inputs=("v_t",),
        outputs=("E_fd", "V_R"),
        params=(
            Param("K_A", 20.0, "pu/pu", "amplifier gain", **_POS),
            Param("T_A", 0.2, "s", "amplifier time constant", **_POS),
            Param("K_E", 1.0, "pu/pu", "exciter constant (self-excited field: may be < 0)"),
            Param("T_E", 0.314, "s", "exciter time constant", **_POS),
            Param("K_F", 0.063, "pu/pu", "rate-feedback gain", low=0.0),
            Param("T_F", 0.35, "s", "rate-feedback time constant", **_POS),
            Param("A_sat", 0.0039, "-", "saturation S_E = A_sat exp(B_sat E_fd): factor",
                  low=0.0),
            Param("B_sat", 1.555, "1/pu", "saturation exponent", low=0.0),
            Param("V_ref", 1.0, "pu", "voltage set point (from the operating point)"),
            Param("V_R_max", 1e9, "pu", "upper limit of V_R (example 7.1 gives none)"),
            Param("V_R_min", -1e9, "pu", "lower limit of V_R (example 7.1 gives none)"),
            Param("branch", 1.0, "-", "branch of the field characteristic at rest: +1 rising, "
                  "-1 falling (self-excited field below the knee)", low=-1.0, high=1.0),
        ),
        dynamics=dynamics, output=output, init=init,
        check=_check_t1,
    )


def _check_t1(values: Mapping[str, Any], owner: str) -> None:
    check_ordered(values, owner, "V_R_min", "V_R_max")
    _check_branch(values, owner)


@factory(_ieee_t1_spec)
def ieee_t1_exciter():
    r"""IEEE Type-1 exciter (Sauer & Pai form, module docstring) with a non-windup V_R limit.

    Input ``v_t``: terminal-voltage magnitude (pu).  Outputs ``E_fd`` (field voltage, pu of
    the machine's :math:`E_{fd}` base) and ``V_R`` (regulator output).  Defaults are the
    constants of the WSCC 9-bus example (:math:`K_A = 20`, :math:`T_A = 0.2` s,
    :math:`K_E = 1`, :math:`T_E = 0.314` s, :math:`K_F = 0.063`, :math:`T_F = 0.35` s,
    :math:`S_E = 0.0039\,e^{1.555 E_{fd}}`).  The example gives no regulator limits, so the
    defaults of ``V_R_max``/``V_R_min`` (+-1e9) leave V_R free; the limit, when set, is of
    the non-windup kind (:math:`\dot V_R = 0` while V_R sits at a limit and its derivative
    points outwards).  Steady state for a given ``V_ref`` and ``v_t``:
    :math:`V_R = K_A(V_{ref} - V_t)`, :math:`(K_E + S_E(E_{fd}))E_{fd} = V_R`,
    :math:`R_f = (K_F/T_F)E_{fd}`; conversely :func:`ieee_t1_setpoint` gives the ``V_ref``
    that holds a required :math:`E_{fd}`.  A self-excited field (:math:`K_E < 0`) may rest on
    the falling branch of :math:`(K_E + S_E(E))E` (``branch = -1``, module docstring).

    ::

                                  V_R_max
        V_ref --(+)--(+)-->[ K_A/(1 + sT_A) ]--V_R-->(+)-->[ 1/(K_E + sT_E) ]--+--> E_fd
        v_t ----(-)   ^ (-)       V_R_min              ^ (-)                   |
                      |                                +---[ S_E(E_fd) ]<------+
                      +---------------[ sK_F/(1 + sT_F) ]<---------------------+
    """


def exciter_values(data: Any) -> dict[str, float]:
    """Block parameters from a :class:`etadesign.cases.ExciterData` record."""
    return {"K_A": data.k_a, "T_A": data.t_a, "K_E": data.k_e, "T_E": data.t_e,
            "K_F": data.k_f, "T_F": data.t_f, "A_sat": data.s_e_a, "B_sat": data.s_e_b}


def ieee_t1_setpoint(e_fd: float, v_t: float, values: Mapping[str, float]) -> float:
    r"""Voltage set point that holds the field voltage ``e_fd`` at terminal voltage ``v_t``.

    :math:`V_{ref} = V_t + (K_E + S_E(E_{fd}))E_{fd}/K_A`.

    Raises ``ValueError`` naming ``K_E`` when ``e_fd`` does not lie on the branch of the field
    characteristic that ``values["branch"]`` names (default +1): on the rising branch K_E must
    be above :func:`k_e_lower_bound` at ``e_fd``, on the falling branch (-1) below it with
    :math:`E_{fd} \ge 0` (module docstring).
    """
    branch = values.get("branch", 1.0)
    slope = field_slope(values, e_fd)
    bound = k_e_lower_bound(values, e_fd)
    if branch > 0 and not slope > 0:
        raise ValueError(f"ieee_t1_exciter: parameter 'K_E' = {values['K_E']!r} is outside the "
                         f"accepted range ({bound:.6g}, inf) at the "
                         f"operating field voltage E_fd = {e_fd:.6g} pu (K_E > -S_E(E_fd)(1 + "
                         "B_sat E_fd): the field characteristic must rise at the steady state; "
                         "below the bound, on the falling branch, give branch = -1)")
    if branch < 0 and not (slope < 0 and (e_fd >= 0 or values["B_sat"] == 0)):
        raise ValueError(f"ieee_t1_exciter: parameter 'K_E' = {values['K_E']!r} with branch = "
                         f"-1 is outside the accepted range (-inf, {bound:.6g}) at the operating "
                         f"field voltage E_fd = {e_fd:.6g} pu (the falling branch: K_E < "
                         "-S_E(E_fd)(1 + B_sat E_fd), E_fd >= 0)")
    s_e = values["A_sat"] * math.exp(values["B_sat"] * e_fd)
    return v_t + (values["K_E"] + s_e) * e_fd / values["K_A"]


# --------------------------------------------------------------------------- shared DC-exciter laws
def _rate_feedback(x: Any, p: Any) -> Any:
    r"""Output :math:`V_F = (K_F/T_F)E_{fd} - R_f` of the rate feedback :math:`sK_F/(1 + sT_F)`."""
    return p.K_F / p.T_F * x.E_fd - x.R_f


def _dc_field(x: Any, p: Any, v_x: Any) -> dict[str, Any]:
    r"""The DC exciter's field and rate-feedback states, with the saturation voltage ``v_x``.

    :math:`T_E\dot E_{fd} = V_R - K_E E_{fd} - V_X`, :math:`V_X = S_E(E_{fd})E_{fd}`;
    :math:`T_F\dot R_f = -R_f + (K_F/T_F)E_{fd}`.
    """
    return {"E_fd": (-p.K_E * x.E_fd - v_x + x.V_R) / p.T_E,
            "R_f": (-x.R_f + p.K_F / p.T_F * x.E_fd) / p.T_F}


def _non_windup(m: Any, state: Any, rate: Any, low: Any, high: Any) -> Any:
    """Non-windup limit: the rate is held at zero at a limit it pushes against."""
    at_limit = ((state >= high) & (rate > 0)) | ((state <= low) & (rate < 0))
    return m.where(at_limit, 0, rate)


# --------------------------------------------------------------------------- IEEEX1
def _ieeex1_spec(transducer: bool = True, lead_lag: bool = True) -> BlockSpec:
    check_choice("ieeex1_exciter", "transducer", transducer, (True, False))
    check_choice("ieeex1_exciter", "lead_lag", lead_lag, (True, False))

    def dynamics(x, u, p, m):
        v_m = x.V_m if transducer else u.v_t
        err = p.V_ref - v_m - _rate_feedback(x, p)
        out = {}
        if lead_lag:
            y = x.x_ll + p.T_C / p.T_B * (err - x.x_ll)
            out["x_ll"] = (err - x.x_ll) / p.T_B
        else:
            y = err
        if transducer:
            out["V_m"] = (u.v_t - x.V_m) / p.T_R
        v_x = saturation_product(x.E_fd, p.E_1, p.S_E1, p.E_2, p.S_E2, m)
        return {**out, **_dc_field(x, p, v_x),
                "V_R": _non_windup(m, x.V_R, (p.K_A * y - x.V_R) / p.T_A, p.V_R_min, p.V_R_max)}

    def output(x, u, p, m):
        return {"E_fd": x.E_fd, "V_R": x.V_R}

    def init(u, p):
        v_r = p.K_A * (p.V_ref - u.v_t)
        e_fd = ieeex1_field_voltage(v_r, p, branch=p.branch)
        out = {"E_fd": e_fd, "R_f": p.K_F / p.T_F * e_fd, "V_R": v_r}
        if transducer:
            out["V_m"] = u.v_t
        if lead_lag:
            out["x_ll"] = p.V_ref - u.v_t
        return out

    def check(values, owner):
        check_ordered(values, owner, "V_R_min", "V_R_max")
        _check_branch(values, owner)
        check_saturation_points(owner, values["E_1"], values["S_E1"], values["E_2"],
                                values["S_E2"], ("E_1", "S_E1", "E_2", "S_E2"))
        for opt, names in (("transducer", ("T_R",)), ("lead_lag", ("T_B", "T_C"))):
            on = transducer if opt == "transducer" else lead_lag
            if on and not values[names[0]] > 0:
                raise ValueError(f"{owner}: parameter {names[0]!r} = {values[names[0]]!r} must "
                                 f"be > 0 with {opt}=True (use {opt}=False to bypass it)")
            if not on and any(values[n] != 0 for n in names):
                raise ValueError(f"{owner}: parameter(s) {list(names)} = "
                                 f"{[values[n] for n in names]} must be 0 with {opt}=False")

    states = ("E_fd", "R_f", "V_R") + (("V_m",) if transducer else ()) \
        + (("x_ll",) if lead_lag else ())
    return BlockSpec(
        name="exciter", states=states, inputs=("v_t",), outputs=("E_fd", "V_R"),
        params=(
            Param("T_R", 0.02, "s", "voltage transducer time constant (0 with transducer=False)",
                  low=0.0),
            Param("K_A", 20.0, "pu/pu", "amplifier gain", **_POS),
            Param("T_A", 0.2, "s", "amplifier time constant", **_POS),
            Param("T_B", 1.0, "s", "lag of the lead-lag (0 with lead_lag=False)", low=0.0),
            Param("T_C", 1.0, "s", "lead of the lead-lag", low=0.0),
            Param("V_R_max", 1e9, "pu", "upper limit of V_R"),
            Param("V_R_min", -1e9, "pu", "lower limit of V_R"),
            Param("K_E", 1.0, "pu/pu", "exciter constant (self-excited field: may be < 0)"),
            Param("T_E", 0.314, "s", "exciter time constant", **_POS),
            Param("K_F", 0.063, "pu/pu", "rate-feedback gain", low=0.0),
            Param("T_F", 0.35, "s", "rate-feedback time constant", **_POS),
            Param("E_1", 1.0, "pu", "first field voltage of the saturation data", **_POS),
            Param("S_E1", 0.0, "-", "saturation S_E(E_1)", low=0.0),
            Param("E_2", 2.0, "pu", "second field voltage of the saturation data", **_POS),
            Param("S_E2", 0.0, "-", "saturation S_E(E_2)", low=0.0),
            Param("V_ref", 1.0, "pu", "voltage set point (from the operating point)"),
            Param("branch", 1.0, "-", "branch of the field characteristic at rest: +1 rising, "
                  "-1 falling (self-excited field below the knee)", low=-1.0, high=1.0),
        ),
        dynamics=dynamics, output=output, init=init, check=check,
    )


@factory(_ieeex1_spec, options={"transducer": True, "lead_lag": True})
def ieeex1_exciter():
    r"""IEEEX1 (PSS/E): IEEE Type 1 / DC1A rotating exciter with transducer and lead-lag.

    .. math::

        T_R\dot V_m = V_t - V_m, \qquad e = V_{ref} - V_m - V_F, \qquad
        V_F = \frac{K_F}{T_F}E_{fd} - R_f \;\bigl(= \tfrac{sK_F}{1 + sT_F}E_{fd}\bigr),

        T_B\dot x_{ll} = e - x_{ll}, \quad y = x_{ll} + \frac{T_C}{T_B}(e - x_{ll})
        \;\bigl(= \tfrac{1 + sT_C}{1 + sT_B}e\bigr), \qquad
        T_A\dot V_R = K_A y - V_R \quad (V_{Rmin} \le V_R \le V_{Rmax},\ \text{non-windup}),

        T_E\dot E_{fd} = V_R - K_E E_{fd} - S_E(E_{fd})E_{fd}, \qquad
        T_F\dot R_f = -R_f + \frac{K_F}{T_F}E_{fd}.

    The field equation and the rate feedback are those of :func:`ieee_t1_exciter` (the same
    functions of this module); IEEEX1 differs from it by the transducer :math:`T_R`, the
    lead-lag :math:`T_C, T_B` (the feedback enters ahead of it, not at the amplifier), and the
    saturation: PSS/E's quadratic :math:`S_E(E) = B(E - A)^2/E` through
    :math:`(E_1, S_E(E_1))`, :math:`(E_2, S_E(E_2))` (:mod:`blocks.saturation`), where
    IEEE-T1 has Sauer & Pai's :math:`A e^{BE}`.  Options ``transducer`` (:math:`T_R > 0`) and
    ``lead_lag`` (:math:`T_B > 0`) select the structure; off, their states are absent and the
    time constants must be 0 (PSS/E bypasses a zero :math:`T_R` or :math:`T_B`).  The regulator
    limits are constants (not scaled by :math:`V_t`).  PSS/E's rule that computes
    :math:`K_E` when the data give 0 is not applied: :math:`K_E = 0` is a plain value.
    Steady state: :math:`V_R = K_A(V_{ref} - V_t) = K_E E_{fd} + S_E(E_{fd})E_{fd}`
    (:func:`ieeex1_field_voltage`), the inverse :func:`ieeex1_setpoint`; with
    :math:`K_E < 0` below the saturation knee it lies on the falling branch (``branch = -1``,
    :math:`E_{fd} = V_R/K_E`, :math:`V_R < 0`; module docstring).

    ::

        v_t -->[ 1/(1+sT_R) ]--V_m--(-)                              V_Rmax
        V_ref ---------------------(+)-->(+)-->[ (1+sT_C)/(1+sT_B) ]-->[ K_A/(1+sT_A) ]--V_R
                                          ^ (-) V_F                  V_Rmin              |
                                          +--[ sK_F/(1+sT_F) ]<--+                       v
                                                                 +--E_fd--[ 1/(K_E+sT_E) ]<-(+)
                                                                      ^ -S_E(E_fd) E_fd
    """


def _dc1_line(get: Any) -> tuple[float, float]:
    """(a, b) of IEEEX1's saturation line r(E) = a + b E (blocks.saturation); ``get(name)``."""
    pts = (get("E_1"), get("S_E1"), get("E_2"), get("S_E2"))
    a = saturation_line(0.0, *pts)
    return a, saturation_line(1.0, *pts) - a


def ieeex1_field_slope(values: Any, e_fd: float) -> float:
    r"""Slope :math:`g'(E) = K_E + 2b\max(a + bE, 0)` of IEEEX1's field characteristic
    :math:`g(E) = K_E E + \max(a + bE, 0)^2` at ``e_fd`` (``values``: mapping or namespace)."""
    get = values.__getitem__ if isinstance(values, Mapping) else values.__getattr__
    a, b = _dc1_line(get)
    return get("K_E") + 2 * b * max(a + b * e_fd, 0.0)


def ieeex1_field_voltage(v_r: float, values: Any, branch: float = 1.0) -> float:
    r"""Steady-state :math:`E_{fd}` of IEEEX1 for the regulator output ``v_r`` (closed form).

    Solves :math:`K_E E + \max(a + bE, 0)^2 = V_R` (the saturation line of
    :mod:`blocks.saturation`): :math:`E = V_R/K_E` below the saturation knee, else the root of
    :math:`b^2E^2 + (K_E + 2ab)E + a^2 - V_R = 0`, on the branch ``branch`` names: +1 the
    rising branch (:func:`ieeex1_field_slope` > 0), -1 the falling one (< 0, a self-excited
    field, :math:`K_E < 0`).  g' increases with E, so each branch is an interval on which g
    is monotone and the root is unique.  Raises ``ValueError`` naming ``K_E`` when the branch
    has no root.  ``values``: mapping or parameter namespace.
    """
    get = values.__getitem__ if isinstance(values, Mapping) else values.__getattr__
    a, b = _dc1_line(get)
    k_e = get("K_E")
    cands = []
    if k_e != 0 and a + b * v_r / k_e <= 0:
        cands.append(v_r / k_e)
    if b > 0:
        qa, qb, qc = b * b, k_e + 2 * a * b, a * a - v_r
        disc = qb * qb - 4 * qa * qc
        if disc >= 0:
            for sgn in (1.0, -1.0):
                e = (-qb + sgn * math.sqrt(disc)) / (2 * qa)
                if a + b * e > 0:
                    cands.append(e)
    ok = [e for e in cands if (k_e + 2 * b * max(a + b * e, 0.0)) * branch > 0]
    if not ok:
        side = "a rising" if branch > 0 else "the falling"
        raise ValueError(f"ieeex1_exciter: parameter 'K_E' = {k_e!r} gives no steady state with "
                         f"K_E E_fd + S_E(E_fd) E_fd = V_R = {v_r:.6g} on {side} field "
                         f"characteristic (branch = {branch:g}); accepted: K_E + d(S_E E)/dE "
                         f"{'>' if branch > 0 else '<'} 0 at the operating E_fd")
    return max(ok)


def ieeex1_setpoint(e_fd: float, v_t: float, values: Mapping[str, float]) -> float:
    r"""Voltage set point of IEEEX1 that holds ``e_fd`` at terminal voltage ``v_t``.

    :math:`V_{ref} = V_t + (K_E E_{fd} + S_E(E_{fd})E_{fd})/K_A`.  Raises ``ValueError`` when
    ``e_fd`` does not lie on the branch ``values["branch"]`` names (default +1: the field
    characteristic must rise there; -1: fall, naming ``K_E``) or the regulator output
    :math:`V_R` lies outside ``[V_R_min, V_R_max]`` (naming the limit).
    """
    branch = values.get("branch", 1.0)
    if not ieeex1_field_slope(values, e_fd) * branch > 0:
        trend = "rise" if branch > 0 else "fall"
        raise ValueError(f"ieeex1_exciter: parameter 'K_E' = {values['K_E']!r}: the field "
                         f"characteristic does not {trend} at E_fd = {e_fd:.6g} pu (branch = "
                         f"{branch:g}); accepted: K_E + d(S_E E)/dE "
                         f"{'>' if branch > 0 else '<'} 0 there"
                         + ("; on the falling branch give branch = -1" if branch > 0 else ""))
    v_r = values["K_E"] * e_fd + saturation_product(e_fd, values["E_1"], values["S_E1"],
                                                    values["E_2"], values["S_E2"])
    for lim, ok in (("V_R_max", v_r <= values["V_R_max"]), ("V_R_min", v_r >= values["V_R_min"])):
        if not ok:
            raise ValueError(f"ieeex1_exciter: parameter {lim!r} = {values[lim]!r}: the "
                             f"operating regulator output V_R = {v_r:.6g} pu (E_fd = {e_fd:.6g}) "
                             "lies outside [V_R_min, V_R_max]")
    return v_t + v_r / values["K_A"]


# --------------------------------------------------------------------------- SEXS
def _sexs_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        err = p.V_ref - u.v_t
        y = x.x_ll + p.T_A_T_B * (err - x.x_ll)
        return {"E_fd": _non_windup(m, x.E_fd, (p.K * y - x.E_fd) / p.T_E, p.E_min, p.E_max),
                "x_ll": (err - x.x_ll) / p.T_B}

    def output(x, u, p, m):
        return {"E_fd": x.E_fd}

    def init(u, p):
        return {"E_fd": p.K * (p.V_ref - u.v_t), "x_ll": p.V_ref - u.v_t}

    return BlockSpec(
        name="exciter", states=("E_fd", "x_ll"), inputs=("v_t",), outputs=("E_fd",),
        params=(
            Param("T_A_T_B", 0.1, "-", "lead-lag ratio T_A/T_B", low=0.0),
            Param("T_B", 10.0, "s", "lag of the lead-lag", **_POS),
            Param("K", 100.0, "pu/pu", "gain", **_POS),
            Param("T_E", 0.05, "s", "exciter time constant", **_POS),
            Param("E_min", -1e9, "pu", "lower limit of E_fd"),
            Param("E_max", 1e9, "pu", "upper limit of E_fd"),
            Param("V_ref", 1.0, "pu", "voltage set point (from the operating point)"),
        ),
        dynamics=dynamics, output=output, init=init,
        check=lambda values, owner: check_ordered(values, owner, "E_min", "E_max"),
    )


@factory(_sexs_spec)
def sexs_exciter():
    r"""SEXS (PSS/E): simplified excitation system, lead-lag and a limited gain-lag.

    .. math::

        e = V_{ref} - V_t, \qquad T_B\dot x_{ll} = e - x_{ll}, \qquad
        y = x_{ll} + \frac{T_A}{T_B}(e - x_{ll})\;\bigl(= \tfrac{1 + sT_A}{1 + sT_B}e\bigr),

        T_E\dot E_{fd} = K y - E_{fd}\quad(E_{min} \le E_{fd} \le E_{max},\ \text{non-windup}).

    Parameters as the DYR record (``T_A_T_B`` = :math:`T_A/T_B`).  :math:`T_E > 0` is required
    (PSS/E accepts 0, an algebraic gain).  Steady state :math:`E_{fd} = K(V_{ref} - V_t)`; the
    set point :func:`sexs_setpoint`.

    ::

                                                        E_max
        V_ref --(+)-->[ (1 + sT_A)/(1 + sT_B) ]-->[ K/(1 + sT_E) ]--> E_fd
        v_t ----(-)                                     E_min
    """


def sexs_setpoint(e_fd: float, v_t: float, values: Mapping[str, float]) -> float:
    r""":math:`V_{ref} = V_t + E_{fd}/K` holding ``e_fd``; ``ValueError`` naming the limit
    when ``e_fd`` lies outside ``[E_min, E_max]``."""
    for lim, ok in (("E_max", e_fd <= values["E_max"]), ("E_min", e_fd >= values["E_min"])):
        if not ok:
            raise ValueError(f"sexs_exciter: parameter {lim!r} = {values[lim]!r}: the operating "
                             f"field voltage E_fd = {e_fd:.6g} pu lies outside [E_min, E_max]")
    return v_t + e_fd / values["K"]


# --------------------------------------------------------------------------- DYR data
def ieeex1_values(record: Any) -> dict[str, Any]:
    """Options and parameters of :func:`ieeex1_exciter` from an IEEEX1 DYR record.

    Exciter quantities are voltages (the field voltage in the machine's :math:`X_{ad}I_{fd}`
    base), identical on the machine and the system base: no conversion.  ``transducer`` and
    ``lead_lag`` follow from :math:`T_R > 0`, :math:`T_B > 0`.  Without saturation data
    (:math:`S_E(E_1) = S_E(E_2) = 0`) the points ``E_1``, ``E_2`` keep their (unused) defaults.
    A nonzero SWITCH is refused (PSS/E requires 0).
    """
    r = record.params()
    if r["switch"] != 0:
        raise ValueError(f"ieeex1_values: field 'switch' = {r['switch']!r} (line {record.line}); "
                         "accepted: 0")
    out: dict[str, Any] = {
        "transducer": r["tr"] > 0, "lead_lag": r["tb"] > 0,
        "T_R": r["tr"], "K_A": r["ka"], "T_A": r["ta"], "T_B": r["tb"], "T_C": r["tc"],
        "V_R_max": r["vrmax"], "V_R_min": r["vrmin"], "K_E": r["ke"], "T_E": r["te"],
        "K_F": r["kf"], "T_F": r["tf1"]}
    if r["se_e1"] != 0 or r["se_e2"] != 0:
        out.update(E_1=r["e1"], S_E1=r["se_e1"], E_2=r["e2"], S_E2=r["se_e2"])
    return out


def sexs_values(record: Any) -> dict[str, float]:
    """Parameters of :func:`sexs_exciter` from a SEXS DYR record (no base conversion)."""
    r = record.params()
    return {"T_A_T_B": r["ta_tb"], "T_B": r["tb"], "K": r["k"], "T_E": r["te"],
            "E_min": r["emin"], "E_max": r["emax"]}


def ieeet1_values(record: Any) -> dict[str, Any]:
    """Options and parameters of :func:`ieeex1_exciter` from a PSS/E IEEET1 DYR record.

    PSS/E's IEEET1 is IEEEX1 without the lead-lag (same transducer, amplifier with its
    limits, field with the quadratic saturation through its two points, rate feedback): it
    maps onto :func:`ieeex1_exciter` with ``lead_lag=False``.  (The Sauer & Pai IEEE-T1 block,
    :func:`ieee_t1_exciter`, keeps its exponential saturation for the 9-bus data.)  A nonzero
    SWITCH is refused.
    """
    r = record.params()
    x1 = {**r, "tb": 0.0, "tc": 0.0, "tf1": r["tf"]}
    rec = type("IEEEX1", (), {"params": lambda self: x1, "line": record.line})()
    return ieeex1_values(rec)
