r"""Turbine-governors and the automatic generation control (AGC).

The eta-control study states that its machines carry "turbine governors" and that "an AGC ...
exclusively linked to the SMs governors" restores the frequency, but gives no model or value
for either.  This module supplies standard choices, with every value documented:

* :func:`tgov1` -- the TGOV1 steam turbine-governor (PSS/E; IEC 61970-302 ``GovSteam0``);
* :func:`agc` -- a single-area integral AGC on the centre-of-inertia (CoI) frequency, acting
  on the governors' load set points only.

Values not given by the study (all of them)
-------------------------------------------
TGOV1, on the machine's own MVA rating (converted to the 100 MVA system base by
:func:`tgov1_values`):

========  =======  ===========================================================================
R         0.05     5 % permanent droop: the usual primary-control setting, and the typical
                   value of IEC 61970-302 GovSteam0 / PSS/E TGOV1 data
T_1       0.5 s    steam-chest / valve time constant (same typical data)
T_2       3.0 s    lead of the reheat lead-lag (same typical data)
T_3       10.0 s   reheater time constant (same typical data)
V_max     1.0      valve limits in pu of the rating (same typical data); at the 9-bus
V_min     0.0      operating point (P/rating 0.29 for G1, 0.66 for G3) neither limit is active
D_t       0.0      turbine damping (typical 0; the study's machines have no damping either)
========  =======  ===========================================================================

The WSCC 9-bus machine ratings are 247.5, 192 and 128 MVA (Anderson & Fouad, table 2.1; the
inertia constants of :data:`etadesign.cases.WSCC9_MACHINES` are those machines' H on 247.5,
192, 128 MVA times rating/100, which confirms them).  Anderson & Fouad give G1 as a hydro
unit; a steam model is used for both remaining machines because the study names only
"turbine governors", and the hydro water-column (non-minimum-phase) response is then not
represented.  With the ratings, R on the system base is 0.05*100/247.5 = 0.0202 for G1 and
0.05*100/128 = 0.0391 for G3.

AGC: frequency bias :math:`B = \sum_i 1/R_i` on the system base (the natural primary
response of the governed units, the standard bias setting; 75.1 pu for G1 + G3), integral
time :math:`T_I = 30` s, participation factors proportional to the units' ratings.
Reason for 30 s: secondary control must be much slower than the primary response (a few
seconds with the TGOV1 constants above) so the two do not interact, and fast enough that the
recovery of the frequency is visible within the study's 30 s window, as its figure shows.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from blocks.core import (
    BlockSpec,
    Param,
    check_choice,
    check_ordered,
    check_positive_int,
    factory,
)

__all__ = ["tgov1", "agc", "tgov1_values", "TGOV1_TYPICAL", "AGC_T_I", "tgov1_values_from_dyr",
           "ieeeg1", "ieeeg1_setpoint", "ieeeg1_values", "IEEEG1_STAGES"]

_POS = dict(low=0.0, low_open=True)

#: TGOV1 typical data on the machine rating (see the module docstring for the sources).
TGOV1_TYPICAL: Mapping[str, float] = {"R": 0.05, "T_1": 0.5, "T_2": 3.0, "T_3": 10.0,
                                      "V_max": 1.0, "V_min": 0.0, "D_t": 0.0}

#: AGC integral time (s), see the module docstring.
AGC_T_I = 30.0


def _tgov1_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        f_v = (u.P_ref - (u.omega - 1) / p.R - x.x_v) / p.T_1
        at_limit = ((x.x_v >= p.V_max) & (f_v > 0)) | ((x.x_v <= p.V_min) & (f_v < 0))
        return {"x_v": m.where(at_limit, 0, f_v), "x_t": (x.x_v - x.x_t) / p.T_3}

    def output(x, u, p, m):
        return {"P_m": x.x_t + p.T_2 / p.T_3 * (x.x_v - x.x_t) - p.D_t * (u.omega - 1),
                "x_v": x.x_v}

    def init(u, p):
        x_v = u.P_ref - (u.omega - 1) / p.R
        return {"x_v": x_v, "x_t": x_v}

    return BlockSpec(
        name="governor", states=("x_v", "x_t"), inputs=("omega", "P_ref"),
        outputs=("P_m", "x_v"),
        params=(
            Param("R", 0.05, "pu/pu", "permanent droop, pu speed per pu power", **_POS),
            Param("T_1", 0.5, "s", "valve / steam-chest time constant", **_POS),
            Param("T_2", 3.0, "s", "lead time constant of the reheat lead-lag", low=0.0),
            Param("T_3", 10.0, "s", "lag (reheater) time constant", **_POS),
            Param("V_max", 1.0, "pu", "upper valve limit"),
            Param("V_min", 0.0, "pu", "lower valve limit"),
            Param("D_t", 0.0, "pu/pu", "turbine damping, pu power per pu speed", low=0.0),
        ),
        dynamics=dynamics, output=output, init=init,
        check=lambda values, owner: check_ordered(values, owner, "V_min", "V_max"),
    )


@factory(_tgov1_spec)
def tgov1():
    r"""TGOV1 steam turbine-governor: droop, valve lag with non-windup limits, reheat lead-lag.

    .. math::

        T_1\,\dot x_v = P_{ref} - \frac{\omega - 1}{R} - x_v
        \quad (V_{min} \le x_v \le V_{max},\ \text{non-windup}),

        T_3\,\dot x_t = x_v - x_t, \qquad
        P_m = x_t + \frac{T_2}{T_3}(x_v - x_t) - D_t(\omega - 1),

    so that :math:`P_m = \frac{1 + sT_2}{1 + sT_3}\,x_v - D_t\Delta\omega`.  ``omega`` is the
    rotor speed in pu, ``P_ref`` the load set point (pu of the block's power base), ``P_m``
    the mechanical power, which the plant applies as the mechanical torque :math:`T_M`
    (Sauer & Pai's governor convention, exact at :math:`\omega = 1`).  At steady state
    :math:`x_v = x_t = P_{ref} - (\omega - 1)/R`.  Values: module docstring.

    ::

                                           V_max
        P_ref --(+)--> [ 1/(1 + sT_1) ] --x_v--> [ (1 + sT_2)/(1 + sT_3) ] --(+)--> P_m
                 ^ (-)     V_min                                           ^ (-)
        omega --(-1)--> [ 1/R ]                          omega - 1 --[ D_t ]+
    """


def tgov1_values(rating_mva: float, base_mva: float = 100.0,
                 **overrides: float) -> dict[str, float]:
    """TGOV1 parameters on the system base from data on the machine rating.

    The droop scales as :math:`R_{sys} = R\\,S_{base}/S_{rating}` and the valve limits as
    :math:`V_{sys} = V\\,S_{rating}/S_{base}`; time constants are unchanged and ``D_t`` scales
    like a power, :math:`D_{t,sys} = D_t S_{rating}/S_{base}`.  ``overrides`` are given on
    the machine rating, before the conversion.
    """
    if not (rating_mva > 0 and base_mva > 0):
        raise ValueError(f"tgov1_values: ratings must be > 0, got rating_mva={rating_mva!r}, "
                         f"base_mva={base_mva!r}")
    unknown = sorted(set(overrides) - set(TGOV1_TYPICAL))
    if unknown:
        raise TypeError(f"tgov1_values: unknown parameter(s) {unknown}; accepted: "
                        f"{sorted(TGOV1_TYPICAL)}")
    v = {**TGOV1_TYPICAL, **overrides}
    k = rating_mva / base_mva
    return {"R": v["R"] / k, "T_1": v["T_1"], "T_2": v["T_2"], "T_3": v["T_3"],
            "V_max": v["V_max"] * k, "V_min": v["V_min"] * k, "D_t": v["D_t"] * k}


def _agc_spec(n_units: int = 2) -> BlockSpec:
    n = check_positive_int("agc", "n_units", n_units)

    def ace(u: Any, p: Any) -> Any:
        return p.B * (u.omega_coi - p.omega_ref)

    def dynamics(x, u, p, m):
        return {"z": -ace(u, p) / p.T_I}

    def output(x, u, p, m):
        out = {f"dP_ref_{j}": getattr(p, f"alpha_{j}") * x.z for j in range(1, n + 1)}
        return {**out, "z": x.z, "ace": ace(u, p)}

    params = [Param("B", 1.0, "pu/pu", "frequency bias, pu power per pu frequency "
                    "(set from the governors' droops)", **_POS),
              Param("T_I", AGC_T_I, "s", "integral time of the secondary control", **_POS),
              Param("omega_ref", 1.0, "pu", "frequency set point", **_POS)]
    params += [Param(f"alpha_{j}", 1.0 / n, "-", f"participation factor of unit {j}", low=0.0)
               for j in range(1, n + 1)]
    return BlockSpec(
        name="agc", states=("z",), inputs=("omega_coi",),
        outputs=tuple(f"dP_ref_{j}" for j in range(1, n + 1)) + ("z", "ace"),
        params=tuple(params), dynamics=dynamics, output=output,
        init=lambda u, p: {"z": 0.0}, check=_check_participation,
    )


#: Tolerance on the sum of the AGC participation factors (they must sum to one).
AGC_PARTICIPATION_TOL = 1e-9


def _check_participation(values: Mapping[str, Any], owner: str) -> None:
    """The participation factors share the whole correction: sum_j alpha_j = 1."""
    alphas = {k: v for k, v in values.items() if k.startswith("alpha_")}
    total = sum(alphas.values())
    if abs(total - 1.0) > AGC_PARTICIPATION_TOL:
        raise ValueError(f"{owner}: parameters {sorted(alphas)} = "
                         f"{[alphas[k] for k in sorted(alphas)]} sum to {total!r}; accepted: "
                         f"participation factors >= 0 summing to 1 (within "
                         f"{AGC_PARTICIPATION_TOL:g})")


@factory(_agc_spec, options={"n_units": 2})
def agc():
    r"""Single-area integral AGC on the centre-of-inertia frequency.

    .. math::

        \mathrm{ACE} = B\,(\omega_{coi} - \omega_{ref}), \qquad
        T_I\,\dot z = -\mathrm{ACE}, \qquad \Delta P_{ref,j} = \alpha_j z,

    with :math:`\omega_{coi} = \sum_i H_i\omega_i / \sum_i H_i` (pu) over the synchronous
    machines, computed by the plant.  One area and no tie lines: the ACE is the frequency
    term alone.  The outputs ``dP_ref_j`` are added to the governors' load set points and to
    nothing else (the IBR is not on AGC).  With primary control settled
    (:math:`\Delta\omega \approx -(\Delta P_L - z)/B`), :math:`z` closes on a load change
    :math:`\Delta P_L` as :math:`1/(1 + sT_I)`: ``T_I`` is the secondary-control time
    constant.  The start value is :math:`z = 0` (the set points carry the operating point).
    The participation factors must sum to one (each unit takes its share of the whole
    correction, so the frequency returns to ``omega_ref``; checked on construction).
    Option ``n_units``: number of governed units.  Values: module docstring.

    ::

        omega_coi --(+)--> [ B ] --ACE--> [ -1/(s T_I) ] --z--+--> [ alpha_1 ] --> dP_ref_1
                     ^ (-)                                     +--> [ alpha_2 ] --> dP_ref_2
        omega_ref ---+                                         +--> ...
    """


# --------------------------------------------------------------------------- TGOV1 DYR data
def tgov1_values_from_dyr(record: Any, mbase_mva: float, sbase_mva: float = 100.0
                          ) -> dict[str, float]:
    """:func:`tgov1` parameters on the system base from a TGOV1 DYR record.

    The DYR order R, T1, VMAX, VMIN, T2, T3, Dt maps one to one onto ``R``, ``T_1``,
    ``V_max``, ``V_min``, ``T_2``, ``T_3``, ``D_t`` (PSS/E's TGOV1 applies the valve limits to
    the valve lag's output and subtracts :math:`D_t\\Delta\\omega` from the turbine power, as
    :func:`tgov1` does); the data are on the machine base and :func:`tgov1_values` converts
    them.  PSS/E writes the droop as :math:`(P_{ref} - \\Delta\\omega)/R`, this block as
    :math:`P_{ref} - \\Delta\\omega/R`: the same law, with ``P_ref`` the valve position at rest.
    """
    r = record.params()
    return tgov1_values(mbase_mva, sbase_mva, R=r["r"], T_1=r["t1"], V_max=r["vmax"],
                        V_min=r["vmin"], T_2=r["t2"], T_3=r["t3"], D_t=r["dt"])


# --------------------------------------------------------------------------- IEEEG1
#: IEEEG1 stage time constants, in order (option ``stages`` says which are present).
IEEEG1_STAGES = ("T_4", "T_5", "T_6", "T_7")


def _ieeeg1_spec(lead_lag: bool = True, stages: tuple = (True, True, True, True)) -> BlockSpec:
    check_choice("ieeeg1", "lead_lag", lead_lag, (True, False))
    stages = tuple(stages)
    if len(stages) != 4 or any(s not in (True, False) for s in stages):
        raise ValueError(f"ieeeg1: option 'stages' = {stages!r}; accepted: 4 booleans (T_4, "
                         "T_5, T_6, T_7 present)")
    names = [f"x_{j}" for j, on in zip(range(4, 8), stages, strict=True) if on]

    def stage_outputs(x: Any, gv: Any) -> list[Any]:
        outs, prev = [], gv
        for j, on in zip(range(4, 8), stages, strict=True):
            prev = getattr(x, f"x_{j}") if on else prev
            outs.append(prev)
        return outs

    def dynamics(x, u, p, m):
        dw = u.omega - 1
        out = {}
        if lead_lag:
            y = x.x_ll + p.T_2 / p.T_1 * (dw - x.x_ll)
            out["x_ll"] = (dw - x.x_ll) / p.T_1
        else:
            y = dw
        rate = m.minimum(m.maximum((u.P_ref - p.K * y - x.GV) / p.T_3, p.U_c), p.U_o)
        out["GV"] = _valve_limit(m, x.GV, rate, p.P_min, p.P_max)
        prev = x.GV
        for j, on in zip(range(4, 8), stages, strict=True):
            if on:
                s = getattr(x, f"x_{j}")
                out[f"x_{j}"] = (prev - s) / getattr(p, f"T_{j}")
                prev = s
        return out

    def output(x, u, p, m):
        o = stage_outputs(x, x.GV)
        p_m = sum((getattr(p, f"K_{2 * j + 1}") + getattr(p, f"K_{2 * j + 2}")) * o[j]
                  for j in range(4))
        return {"P_m": p_m, "GV": x.GV}

    def init(u, p):
        dw = u.omega - 1
        gv = u.P_ref - p.K * dw
        out = {"GV": gv, **{n: gv for n in names}}
        if lead_lag:
            out["x_ll"] = dw
        return out

    def check(values, owner):
        check_ordered(values, owner, "P_min", "P_max")
        if not values["U_c"] < 0 < values["U_o"]:
            raise ValueError(f"{owner}: parameters 'U_c' = {values['U_c']!r}, 'U_o' = "
                             f"{values['U_o']!r}; accepted: U_c < 0 < U_o (valve closing and "
                             "opening rates, pu/s)")
        if lead_lag and not values["T_1"] > 0:
            raise ValueError(f"{owner}: parameter 'T_1' = {values['T_1']!r} must be > 0 with "
                             "lead_lag=True (use lead_lag=False to bypass it)")
        if not lead_lag and (values["T_1"] != 0 or values["T_2"] != 0):
            raise ValueError(f"{owner}: parameters ['T_1', 'T_2'] = "
                             f"{[values['T_1'], values['T_2']]} must be 0 with lead_lag=False")
        for t, on in zip(IEEEG1_STAGES, stages, strict=True):
            if on and not values[t] > 0:
                raise ValueError(f"{owner}: parameter {t!r} = {values[t]!r} must be > 0 when its "
                                 "stage is present (option 'stages')")
            if not on and values[t] != 0:
                raise ValueError(f"{owner}: parameter {t!r} = {values[t]!r} must be 0 when its "
                                 "stage is absent (option 'stages')")
        total = sum(values[f"K_{j}"] for j in range(1, 9))
        if not total > 0:
            raise ValueError(f"{owner}: parameters K_1..K_8 sum to {total!r}; accepted: > 0 "
                             "(the turbine's power fractions)")

    k_default = {1: 0.3, 2: 0.0, 3: 0.4, 4: 0.0, 5: 0.3, 6: 0.0, 7: 0.0, 8: 0.0}
    params = [
        Param("K", 20.0, "pu/pu", "governor gain 1/R, pu power per pu speed", **_POS),
        Param("T_1", 0.1, "s", "lag of the speed lead-lag (0 with lead_lag=False)", low=0.0),
        Param("T_2", 0.0, "s", "lead of the speed lead-lag", low=0.0),
        Param("T_3", 0.1, "s", "valve servo time constant", **_POS),
        Param("U_o", 0.1, "pu/s", "maximum valve opening rate"),
        Param("U_c", -0.2, "pu/s", "maximum valve closing rate (< 0)"),
        Param("P_max", 1.0, "pu", "maximum valve position"),
        Param("P_min", 0.0, "pu", "minimum valve position"),
        Param("T_4", 0.3, "s", "steam-chest time constant", low=0.0),
        Param("T_5", 7.0, "s", "reheater time constant", low=0.0),
        Param("T_6", 0.6, "s", "second reheater / crossover time constant", low=0.0),
        Param("T_7", 0.5, "s", "crossover time constant", low=0.0),
    ]
    params += [Param(f"K_{j}", k_default[j], "-", f"power fraction after stage "
                     f"{(j + 1) // 2} ({'high' if j % 2 else 'low'}-pressure shaft)", low=0.0)
               for j in range(1, 9)]
    return BlockSpec(
        name="governor", states=(("x_ll",) if lead_lag else ()) + ("GV",) + tuple(names),
        inputs=("omega", "P_ref"), outputs=("P_m", "GV"), params=tuple(params),
        dynamics=dynamics, output=output, init=init, check=check,
    )


def _valve_limit(m: Any, state: Any, rate: Any, low: Any, high: Any) -> Any:
    """Non-windup position limit: the rate is held at zero at a limit it pushes against."""
    at_limit = ((state >= high) & (rate > 0)) | ((state <= low) & (rate < 0))
    return m.where(at_limit, 0, rate)


@factory(_ieeeg1_spec, options={"lead_lag": True, "stages": (True, True, True, True)})
def ieeeg1():
    r"""IEEEG1 (PSS/E): IEEE type 1 steam turbine-governor, single shaft.

    .. math::

        T_1\dot x_{ll} = \Delta\omega - x_{ll}, \quad
        y = x_{ll} + \frac{T_2}{T_1}(\Delta\omega - x_{ll})
        \;\bigl(= \tfrac{1 + sT_2}{1 + sT_1}\Delta\omega\bigr),

        \dot{GV} = \min\Bigl(\max\Bigl(\frac{P_{ref} - K y - GV}{T_3}, U_c\Bigr), U_o\Bigr)
        \quad (P_{min} \le GV \le P_{max},\ \text{non-windup}),

        T_4\dot x_4 = GV - x_4, \quad T_5\dot x_5 = x_4 - x_5, \quad
        T_6\dot x_6 = x_5 - x_6, \quad T_7\dot x_7 = x_6 - x_7,

        P_m = (K_1 + K_2)x_4 + (K_3 + K_4)x_5 + (K_5 + K_6)x_6 + (K_7 + K_8)x_7,

    :math:`\Delta\omega = \omega - 1`; the valve servo (gain :math:`1/T_3` on the error, rate
    limits :math:`U_o`, :math:`U_c`, integrator with the position limits) and four turbine
    stages whose outputs the fractions :math:`K_i` weight.  Single shaft: the high-pressure
    (:math:`K_1, K_3, K_5, K_7`) and low-pressure (:math:`K_2, \ldots, K_8`) powers both drive
    this machine (PSS/E with JBUS = 0).  Options: ``lead_lag`` (:math:`T_1 > 0`) and
    ``stages`` (which of :math:`T_4 \ldots T_7` are present; an absent stage passes its input
    through, as PSS/E treats a zero time constant).  At rest
    :math:`GV = x_j = P_{ref} - K\Delta\omega` and :math:`P_m = (\sum K_i)(P_{ref} -
    K\Delta\omega)`: with :math:`\sum K_i = 1` the power equals the reference and the droop is
    :math:`1/R = K`.  Set point: :func:`ieeeg1_setpoint`; DYR data: :func:`ieeeg1_values`.

    ::

                                              U_o        P_max
        P_ref --(+)-->[ 1/T_3 ]-->[ rate limit ]-->[ 1/s ]--GV--[1/(1+sT_4)]--[1/(1+sT_5)]--...
        dw -->[ K(1+sT_2)/(1+sT_1) ]--(-)     U_c        P_min      |K_1+K_2      |K_3+K_4
                                   ^ (-) GV                         +-----(+)-----+---> P_m
    """


def ieeeg1_setpoint(p_m: float, values: Mapping[str, float], omega: float = 1.0) -> float:
    r"""``P_ref`` that holds the mechanical power ``p_m`` at speed ``omega``.

    :math:`GV = p_m/\sum K_i`, :math:`P_{ref} = GV + K(\omega - 1)`; ``ValueError`` naming the
    limit when :math:`GV` lies outside ``[P_min, P_max]``.
    """
    gv = p_m / sum(values[f"K_{j}"] for j in range(1, 9))
    for lim, ok in (("P_max", gv <= values["P_max"]), ("P_min", gv >= values["P_min"])):
        if not ok:
            raise ValueError(f"ieeeg1: parameter {lim!r} = {values[lim]!r}: the operating valve "
                             f"position GV = {gv:.6g} pu (P_m = {p_m:.6g}) lies outside "
                             "[P_min, P_max]")
    return gv + values["K"] * (omega - 1.0)


def ieeeg1_values(record: Any, mbase_mva: float, sbase_mva: float = 100.0) -> dict[str, Any]:
    """Options and system-base parameters of :func:`ieeeg1` from an IEEEG1 DYR record.

    With :math:`k = S_{mbase}/S_{sbase}`: the gain :math:`K` (pu power per pu speed), the valve
    rates :math:`U_o, U_c` and positions :math:`P_{max}, P_{min}` (pu power) are multiplied by
    k; time constants and the fractions :math:`K_i` are unchanged.  A cross-compound unit
    (JBUS != 0, the low-pressure shaft on another machine) is refused.
    """
    r = record.params()
    if r["jbus"] != 0:
        raise ValueError(f"ieeeg1_values: field 'jbus' = {r['jbus']!r} (line {record.line}): a "
                         "cross-compound unit is not supported; accepted: 0 (single shaft)")
    if not (mbase_mva > 0 and sbase_mva > 0):
        raise ValueError(f"ieeeg1_values: 'mbase_mva' = {mbase_mva!r}, 'sbase_mva' = "
                         f"{sbase_mva!r}; accepted: > 0")
    k = mbase_mva / sbase_mva
    out: dict[str, Any] = {
        "lead_lag": r["t1"] > 0, "stages": tuple(r[t] > 0 for t in ("t4", "t5", "t6", "t7")),
        "K": r["k"] * k, "T_1": r["t1"], "T_2": r["t2"], "T_3": r["t3"], "U_o": r["uo"] * k,
        "U_c": r["uc"] * k, "P_max": r["pmax"] * k, "P_min": r["pmin"] * k,
        "T_4": r["t4"], "T_5": r["t5"], "T_6": r["t6"], "T_7": r["t7"]}
    out.update({f"K_{j}": r[f"k{j}"] for j in range(1, 9)})
    return out
