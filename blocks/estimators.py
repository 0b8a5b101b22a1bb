"""Complex-frequency (CF) estimators of a Park vector v = v_d + j v_q.

All estimators take the voltage in a frame rotating at ``omega_o`` (the
network frame) and return ``rho`` (1/s) and ``omega`` (rad/s, absolute), so
that eta = rho + j omega and eta_ref = 0 + j omega_o.
"""

from __future__ import annotations

import math

from blocks.core import BlockSpec, Cx, Param, factory
from blocks.outer import OMEGA_O

__all__ = ["cf_filter", "cf_meter_bank", "srf_pll", "rho_pll", "cf_pll"]

_OMEGA_O = Param("omega_o", OMEGA_O, "rad/s", "frame angular frequency", low=0.0, low_open=True)


# --------------------------------------------------------------------------- ideal / filtered
def _cf_filter_eqs(v: Cx, z: Cx, p, m) -> tuple[Cx, dict]:
    """dz/dt and (rho, omega, |v|) of the derivative-filter CF measurement."""
    vdot = (v - z).scale(1 / p.T_m)
    r = vdot * v.conj()
    den = m.abs2(v)
    return vdot, {"rho": r.d / den, "omega": p.omega_o + r.q / den, "v_mag": m.mag(v)}


_T_M = Param("T_m", 1e-3, "s", "derivative-filter time constant (bandwidth 1/T_m)", low=0.0,
             low_open=True)


def _cf_filter_spec() -> BlockSpec:
    def output(x, u, p, m):
        return _cf_filter_eqs(u.cx("v"), x.cx("z"), p, m)[1]

    def dynamics(x, u, p, m):
        d = _cf_filter_eqs(u.cx("v"), x.cx("z"), p, m)[0]
        return {"z_d": d.d, "z_q": d.q}

    return BlockSpec(
        name="cf_filter", states=("z_d", "z_q"), inputs=("v_d", "v_q"),
        outputs=("rho", "omega", "v_mag"), params=(_T_M, _OMEGA_O),
        dynamics=dynamics, output=output,
        init=lambda u, p: {"z_d": u.v_d, "z_q": u.v_q},
    )


def _meter_bank_spec(buses: tuple[str, ...] = ("h", "k")) -> BlockSpec:
    buses = tuple(str(b) for b in buses)
    if not buses or len(set(buses)) != len(buses):
        raise ValueError(f"cf_meter_bank: option 'buses' = {buses!r} must be distinct names")

    def each(x, u, p, m):
        for b in buses:
            yield b, _cf_filter_eqs(u.cx(f"v_{b}"), x.cx(f"z_{b}"), p, m)

    def dynamics(x, u, p, m):
        out = {}
        for b, (d, _) in each(x, u, p, m):
            out[f"z_{b}_d"], out[f"z_{b}_q"] = d.d, d.q
        return out

    def output(x, u, p, m):
        out = {}
        for b, (_, y) in each(x, u, p, m):
            out[f"rho_{b}"], out[f"omega_{b}"] = y["rho"], y["omega"]
        return out

    def init(u, p):
        return {f"z_{b}_{a}": getattr(u, f"v_{b}_{a}") for b in buses for a in "dq"}

    return BlockSpec(
        name="meters", states=tuple(f"z_{b}_{a}" for b in buses for a in "dq"),
        inputs=tuple(f"v_{b}_{a}" for b in buses for a in "dq"),
        outputs=tuple(f"{k}_{b}" for b in buses for k in ("rho", "omega")),
        params=(_T_M, _OMEGA_O), dynamics=dynamics, output=output, init=init,
    )


@factory(_meter_bank_spec, options={"buses": ("h", "k")})
def cf_meter_bank():
    r"""A bank of :func:`cf_filter` CF meters, one per bus voltage (one block, same equations).

    Inputs ``v_<bus>_d``, ``v_<bus>_q``; outputs ``rho_<bus>``, ``omega_<bus>``.  Used to
    observe the measured complex frequency of every bus without a block per bus.
    """


@factory(_cf_filter_spec)
def cf_filter():
    r"""CF measurement through a first-order derivative filter (the "ideal" estimator).

    .. math::

        T_m \dot z = v - z, \qquad \hat{\dot v} = \frac{v - z}{T_m}
        = \frac{s}{1 + s T_m} v, \qquad
        \hat\eta - \jmath\omega_o = \frac{\hat{\dot v}}{v}
        = \frac{\hat{\dot v}\, v^*}{|v|^2},

    so :math:`\hat\rho = \Re(\hat{\dot v} v^*)/|v|^2` and
    :math:`\hat\omega = \omega_o + \Im(\hat{\dot v} v^*)/|v|^2`, the Park
    identities of the CF with the dq derivative replaced by its filtered
    value.  Bandwidth: 1/T_m rad/s (159 Hz for the default 1 ms); below it the
    estimate equals the exact CF to first order in :math:`\omega T_m`.
    Filtering v rather than ln v avoids unwrapping the angle; the two agree
    to first order.

    ::

        v --+--------------------------+
            |                          v
            +--> [ s/(1 + s T_m) ] --> (x conj(v)/|v|^2) --> rho, omega - omega_o
    """


# --------------------------------------------------------------------------- SRF-PLL (omega)
def _srf_error(x, u, m):
    v = u.cx("v")
    # phase detector: q component of v in the PLL frame, normalised: sin(theta_v - theta)
    vq_pll = -v.d * m.sin(x.theta) + v.q * m.cos(x.theta)
    return vq_pll / m.mag(v)


def _srf_eqs(x, u, p, m):
    e = _srf_error(x, u, m)
    dw = p.Kp_w * e + x.xi_w            # loop-filter output: frequency deviation, pu
    return ({"theta": p.omega_o * dw, "xi_w": p.Ki_w * e},
            {"omega": p.omega_o * (1 + dw), "theta": x.theta})


_SRF_PARAMS = (Param("Kp_w", 0.05, "pu/rad", "loop-filter proportional gain", low=0.0,
                     low_open=True),
               Param("Ki_w", 0.1, "pu/(rad s)", "loop-filter integral gain", low=0.0,
                     low_open=True))


def _srf_init(u, p):
    return {"theta": math.atan2(u.v_q, u.v_d), "xi_w": 0.0}


def _srf_spec() -> BlockSpec:
    return BlockSpec(
        name="srf_pll", states=("theta", "xi_w"), inputs=("v_d", "v_q"),
        outputs=("omega", "theta"), params=_SRF_PARAMS + (_OMEGA_O,),
        dynamics=lambda x, u, p, m: _srf_eqs(x, u, p, m)[0],
        output=lambda x, u, p, m: _srf_eqs(x, u, p, m)[1],
        init=_srf_init,
    )


@factory(_srf_spec)
def srf_pll():
    r"""Synchronous-reference-frame PLL estimating the angular frequency.

    Phase detector :math:`e = (-v_d \sin\theta + v_q \cos\theta)/|v|
    = \sin(\theta_v - \theta)`, PI loop filter and VCO integrator:

    .. math::

        \Delta\hat\omega = K_P e + \xi, \quad \dot\xi = K_I e, \quad
        \dot\theta = \omega_o \Delta\hat\omega, \quad
        \hat\omega = \omega_o (1 + \Delta\hat\omega).

    The loop-filter output is the estimate (in pu, times omega_o).  Linearised,
    :math:`\hat\omega/\omega_v = \omega_o (K_P s + K_I)/(s^2 + \omega_o K_P s
    + \omega_o K_I)`: type 2, zero steady-state error to a frequency step.
    The defaults (0.05, 0.1) at 60 Hz give real poles at -2.27 and -16.6
    rad/s (natural frequency 6.14 rad/s, damping ratio 1.53).

    ::

        v --> [ PD ] --e--> [ K_P + K_I/s ] --dw--> [ omega_o/s ] --theta--+
                ^                            |                            |
                +------------------------------------ theta --------------+
                                             +--> omega = omega_o (1 + dw)
    """


# --------------------------------------------------------------------------- rho loop
def _rho_eqs(x, u, p, m):
    e = m.log(m.abs2(u.cx("v"))) / 2 - x.ell
    rho = p.Kp_r * e + x.xi_r
    return {"ell": rho, "xi_r": p.Ki_r * e}, {"rho": rho}


_RHO_PARAMS = (Param("Kp_r", 250.0, "1/s", "loop-filter proportional gain", low=0.0,
                     low_open=True),
               Param("Ki_r", 500.0, "1/s^2", "loop-filter integral gain", low=0.0,
                     low_open=True))


def _rho_init(u, p):
    return {"ell": 0.5 * math.log(u.v_d**2 + u.v_q**2), "xi_r": 0.0}


def _rho_spec() -> BlockSpec:
    return BlockSpec(
        name="rho_pll", states=("ell", "xi_r"), inputs=("v_d", "v_q"), outputs=("rho",),
        params=_RHO_PARAMS,
        dynamics=lambda x, u, p, m: _rho_eqs(x, u, p, m)[0],
        output=lambda x, u, p, m: _rho_eqs(x, u, p, m)[1],
        init=_rho_init,
    )


@factory(_rho_spec)
def rho_pll():
    r"""PLL-like tracking loop for rho = d ln|v| / dt.

    .. math::

        e = \ln|v| - \ell, \quad \hat\rho = K_P e + \xi, \quad
        \dot\xi = K_I e, \quad \dot\ell = \hat\rho.

    Type 2 in ln|v|: for |v| = e^{rho t} the estimate converges to rho with
    zero steady-state error.  Characteristic polynomial s^2 + K_P s + K_I
    (defaults 250, 500: poles -2.02 and -248 1/s).

    ::

        ln|v| --(-)--> e --> [ K_P + K_I/s ] --rho--> [ 1/s ] --ell--+
                 ^                                                    |
                 +----------------------------------------------------+
    """


# --------------------------------------------------------------------------- both loops
def _cf_pll_spec() -> BlockSpec:
    def dynamics(x, u, p, m):
        return {**_srf_eqs(x, u, p, m)[0], **_rho_eqs(x, u, p, m)[0]}

    def output(x, u, p, m):
        return {"rho": _rho_eqs(x, u, p, m)[1]["rho"],
                "omega": _srf_eqs(x, u, p, m)[1]["omega"],
                "v_mag": m.mag(u.cx("v"))}

    return BlockSpec(
        name="cf_pll", states=("theta", "xi_w", "ell", "xi_r"), inputs=("v_d", "v_q"),
        outputs=("rho", "omega", "v_mag"), params=_SRF_PARAMS + _RHO_PARAMS + (_OMEGA_O,),
        dynamics=dynamics, output=output,
        init=lambda u, p: {**_srf_init(u, p), **_rho_init(u, p)},
    )


@factory(_cf_pll_spec)
def cf_pll():
    r"""CF estimator made of the SRF-PLL (omega) and the rho loop side by side.

    Same ports as :func:`blocks.estimators.cf_filter` so the two are
    interchangeable; equations as in :func:`srf_pll` and :func:`rho_pll`.
    """
