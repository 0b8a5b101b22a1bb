r"""Agreement of the implemented blocks with the derivation.

For each block with a symbolic counterpart the expected equations are
written here a second time, independently of the block's spec: in plain
complex arithmetic (Python ``complex``), from the statements of the method
(:mod:`etadesign.symbolic.identities`), never by calling the block's
equations.  :func:`agreement_check` evaluates the block's generated update
and output functions (``blk.dynamics``, ``blk.output``, the lambdified trace that
python-control integrates) and the expected equations at random points and
parameter values (fixed seed) and requires

.. math::

    \frac{\max_i |a_i - b_i|}{\max(\|a\|_\infty, \|b\|_\infty)} \le 10^{-10}

for the state derivatives and for the outputs at every point.  A change to a
block's equations that breaks the derivation makes its check fail; the same
checker applied to a deliberately wrong expected law (a sign flipped) fails,
which :func:`sign_flip_demonstration` reports.

Expected equations (``j`` the imaginary unit, complex signals ``x_d + j x_q``):

========================  ==================================================================
block                     expected
========================  ==================================================================
eta (known)               L = sum_k [Y_k (v_h eta_h - v_k eta_k) - j w_dq i_hk]
                          + Y_sh v_h eta_h - j w_dq Y_sh v_h, eta of the held bus = eta_ref;
                          T_wo w' = L - w, i_eta' = K_eta (L - w) + i_wu
eta (estimated)           Y_k -> (i_hk dv* + dv_min^2 Y_k)/(|dv|^2 + dv_min^2), dv = v_h - v_k;
                          with dv_min -> 0 the paper's ((v_h eta_h - v_k eta_k)/dv - j w) i_hk
circle limiter            sigma = min(1, i_max/|i_ref|), i_lim = sigma i_ref,
                          i_wu = -K_wu (1 - sigma) i_eta  or  K_wu (i_lim - i_ref)
lag, wash-out             T x' = K u - x, y = x;  T x' = u - x, y = K (u - x)
PI with anti-windup       y = clip(K_p e + xi), xi' = K_i e + K_aw (y - K_p e - xi)
cf_filter                 v' = (v - z)/T_m, rho + j (omega - w_o) = v'/v, z' = v'
SRF-PLL                   e = sin(arg v - theta), dw = K_P e + xi, theta' = w_o dw,
                          xi' = K_I e, omega = w_o (1 + dw)
rho loop                  e = ln|v| - l, rho = K_P e + xi, l' = rho, xi' = K_I e
REGFM_A1                  P-f as a swing equation M dw' = P_ref - P_f - D dw,
                          M = T_w/m_p, D = 1/m_p; filters, Q-V PI, e = E exp(j delta)
========================  ==================================================================
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from blocks.converter import inner_current_loop
from blocks.estimators import cf_filter, cf_pll, rho_pll, srf_pll
from blocks.eta import eta_control
from blocks.filters import lag, pi_controller, washout
from blocks.limiter import circle_limiter
from blocks.outer import frequency_droop, voltage_pi
from blocks.regfm import regfm_a1
from etadesign.symbolic.checks import N_POINTS, SEED, Check

__all__ = ["TOL_AGREEMENT", "AgreementCase", "agreement_check", "run_case", "CASES",
           "agreement_checks", "sign_flip_demonstration", "expected_eta"]

#: Relative tolerance of block/derivation agreement.
TOL_AGREEMENT = 1e-10

Values = dict[str, float]
Expected = Callable[[Values, Values, Mapping[str, Any]], tuple[Values, Values]]
Sampler = Callable[[np.random.Generator], dict[str, Any]]
PointSampler = Callable[[np.random.Generator, Mapping[str, Any]], tuple[Values, Values]]


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    scale = max(float(np.max(np.abs(a), initial=0.0)), float(np.max(np.abs(b), initial=0.0)))
    if scale == 0.0:
        return 0.0
    return float(np.max(np.abs(a - b)) / scale)


def agreement_check(name: str, blk: Any, expected: Expected,
                    points: Callable[[np.random.Generator], tuple[Values, Values]], *,
                    n: int = N_POINTS, rng: np.random.Generator | None = None,
                    statement: str = "", tol: float = TOL_AGREEMENT,
                    expect_holds: bool = True) -> Check:
    """Compare ``blk.dynamics``/``blk.output`` with ``expected`` at ``n`` random points.

    Parameters
    ----------
    name : str
        Check name.
    blk : Block
        The implemented block (python-control system generated from its spec).
    expected : callable
        ``expected(x, u, p) -> (dxdt, y)`` with dicts by signal name; ``p`` is
        ``blk.values``.
    points : callable
        ``points(rng) -> (x, u)``, dicts by state and input name.
    n : int
        Number of points.
    rng : numpy.random.Generator
        Random source (default: seeded with :data:`SEED`).
    tol : float
        Relative tolerance (see the module docstring).

    Returns
    -------
    Check
        ``max_residual`` is the worst relative difference over the points and
        over (dx/dt, y).
    """
    rng = rng or np.random.default_rng(SEED)
    states, inputs, outputs = list(blk.state_labels), list(blk.input_labels), \
        list(blk.output_labels)
    worst = 0.0
    for _ in range(n):
        x, u = points(rng)
        xv = np.array([x[s] for s in states], dtype=float)
        uv = np.array([u[s] for s in inputs], dtype=float)
        dx_b = np.asarray(blk.dynamics(0.0, xv, uv), dtype=float) if states else np.zeros(0)
        y_b = np.asarray(blk.output(0.0, xv, uv), dtype=float)
        dx_e, y_e = expected(x, u, blk.values)
        if set(dx_e) != set(states) or set(y_e) != set(outputs):
            raise ValueError(f"{name}: expected equations give {sorted(dx_e)}/{sorted(y_e)}, "
                             f"block has {states}/{outputs}")
        worst = max(worst, _rel(dx_b, np.array([dx_e[s] for s in states])),
                    _rel(y_b, np.array([y_e[s] for s in outputs])))
    holds = bool(np.isfinite(worst) and worst <= tol)
    return Check(name, statement, holds, worst,
                 f"{n} random points; blk.dynamics/output against the independent expected "
                 f"equations; relative tolerance {tol:g}.", expect_holds, tol, None)


@dataclass(frozen=True)
class AgreementCase:
    """A block variant, its parameter sampler, its point sampler and its expected equations.

    ``make(**params)`` builds the block; ``params(rng)`` draws parameter values;
    ``points(rng, p)`` draws (x, u) for parameter values ``p``.
    """

    name: str
    statement: str
    make: Callable[..., Any]
    params: Sampler
    points: PointSampler
    expected: Expected


def run_case(case: AgreementCase, *, n: int = N_POINTS, n_param_sets: int = 2,
             seed: int = SEED, expected: Expected | None = None,
             expect_holds: bool = True) -> Check:
    """Agreement over ``n_param_sets`` parameter draws with ``n`` points in total."""
    rng = np.random.default_rng([seed, _stable_hash(case.name)])
    per = max(1, n // n_param_sets)
    worst, holds = 0.0, True
    for _ in range(n_param_sets):
        blk = case.make(**case.params(rng))
        c = agreement_check(case.name, blk, expected or case.expected,
                            lambda r, blk=blk: case.points(r, blk.values), n=per, rng=rng)
        worst, holds = max(worst, c.max_residual), holds and c.holds
    return Check(f"agreement_{case.name}", case.statement, holds, worst,
                 f"{n_param_sets} parameter draws x {per} random points; blk.dynamics/output "
                 f"against the independent expected equations; relative tolerance "
                 f"{TOL_AGREEMENT:g}.", expect_holds, TOL_AGREEMENT, None)


def _stable_hash(s: str) -> int:
    return sum((i + 1) * ord(c) for i, c in enumerate(s))


# --------------------------------------------------------------------------- helpers
def _c(v: Mapping[str, float], stem: str) -> complex:
    return complex(v[stem + "_d"], v[stem + "_q"])


def _put(out: dict[str, float], stem: str, z: complex) -> None:
    out[stem + "_d"], out[stem + "_q"] = z.real, z.imag


def _crand(rng: np.random.Generator, lo: float, hi: float) -> complex:
    return complex(cmath.rect(rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)))


def _suffix(j: int, n: int) -> str:
    return "" if n == 1 else str(j)


# --------------------------------------------------------------------------- eta-control
def _eta_rest(x: Values, u: Values, p: Mapping[str, Any], L: complex) -> tuple[Values, Values]:
    """Wash-out, integrator and outputs of eta-control for the law value L."""
    w = _c(x, "w")
    dx: Values = {}
    _put(dx, "w", (L - w) / p["T_wo"])
    _put(dx, "i_eta", p["K_eta"] * (L - w) + _c(u, "i_wu"))
    y: Values = {}
    _put(y, "i_eta", _c(x, "i_eta"))
    _put(y, "L", L)
    return dx, y


def expected_eta(n: int, target: int, admittance: str, *, flip: bool = False) -> Expected:
    """Expected eta-control equations (``flip`` flips the sign of the frame term)."""
    buses = ["h"] + [f"k{_suffix(j, n)}" for j in range(1, n + 1)]
    held = buses[target]
    sgn = 1.0 if flip else -1.0

    def law(u: Values, p: Mapping[str, Any]) -> complex:
        eta_ref = complex(p["rho_ref"], p["omega_ref"])
        eta = {b: eta_ref if b == held else complex(u["rho_" + b], u["omega_" + b])
               for b in buses}
        w = p["omega_dq"]
        vh = _c(u, "v_h")
        total = 0j
        for jj in range(1, n + 1):
            s = _suffix(jj, n)
            vk, i = _c(u, "v_k" + s), _c(u, "i_hk" + s)
            Y = complex(p["Y" + s])
            if admittance == "estimated":
                dv = vh - vk
                Y = (i * dv.conjugate() + p["dv_min"] ** 2 * Y) / (abs(dv) ** 2 + p["dv_min"] ** 2)
            total += Y * (vh * eta["h"] - vk * eta["k" + s]) + sgn * 1j * w * i
        ysh = complex(p["Y_sh"])
        total += ysh * vh * eta["h"] + sgn * 1j * w * (ysh * vh)   # shunt: branch to ground
        return total

    def f(x: Values, u: Values, p: Mapping[str, Any]) -> tuple[Values, Values]:
        return _eta_rest(x, u, p, law(u, p))

    return f


def _eta_params(n: int, admittance: str, dv_min: tuple[float, float] | None = None) -> Sampler:
    def draw(rng: np.random.Generator) -> dict[str, Any]:
        p: dict[str, Any] = {"K_eta": rng.uniform(0.1, 5.0), "T_wo": rng.uniform(1.0, 100.0),
                             "rho_ref": rng.uniform(-1.0, 1.0),
                             "omega_ref": rng.uniform(300.0, 450.0),
                             "omega_dq": rng.uniform(300.0, 450.0),
                             "Y_sh": _crand(rng, 0.01, 1.0)}
        for jj in range(1, n + 1):
            p["Y" + _suffix(jj, n)] = _crand(rng, 5.0, 30.0)
        if admittance == "estimated":
            lo, hi = dv_min or (1e-3, 0.05)
            p["dv_min"] = rng.uniform(lo, hi)
        return p
    return draw


def _eta_points(n: int, target: int) -> PointSampler:
    buses = ["h"] + [f"k{_suffix(j, n)}" for j in range(1, n + 1)]
    held = buses[target]

    def draw(rng: np.random.Generator, p: Mapping[str, Any]) -> tuple[Values, Values]:
        u: Values = {}
        vh = cmath.rect(rng.uniform(0.7, 1.3), rng.uniform(-0.5, 0.5))
        _put(u, "v_h", vh)
        for jj in range(1, n + 1):
            s = _suffix(jj, n)
            _put(u, "v_k" + s, vh - _crand(rng, 0.05, 0.3))
            _put(u, "i_hk" + s, _crand(rng, 0.1, 3.0))
        for b in buses:
            if b != held:
                u["rho_" + b] = rng.uniform(-5.0, 5.0)
                u["omega_" + b] = rng.uniform(350.0, 400.0)
        _put(u, "i_wu", _crand(rng, 0.0, 5.0))
        x: Values = {}
        _put(x, "w", _crand(rng, 0.0, 50.0))
        _put(x, "i_eta", _crand(rng, 0.0, 3.0))
        return x, u
    return draw


def _eta_case(n: int, target: int, admittance: str, tag: str = "",
              dv_min: tuple[float, float] | None = None,
              expected: Expected | None = None) -> AgreementCase:
    where = "local" if target == 0 else f"remote k{target}"
    name = f"eta_{admittance}_{'local' if target == 0 else 'remote' + str(target)}_n{n}{tag}"
    return AgreementCase(
        name, f"\\eta\\text{{-control}}\\ ({admittance}, {where}, {n} branch"
              f"{'es' if n > 1 else ''} + shunt{', ' + tag.strip('_') if tag else ''})",
        lambda **kw: eta_control(n_branches=n, target=target, admittance=admittance, **kw),
        _eta_params(n, admittance, dv_min), _eta_points(n, target),
        expected or expected_eta(n, target, admittance))


def _paper_estimated_law(n: int, target: int) -> Expected:
    """The paper's unregularised estimated-admittance law (for dv_min -> 0)."""
    buses = ["h"] + [f"k{_suffix(j, n)}" for j in range(1, n + 1)]
    held = buses[target]

    def f(x: Values, u: Values, p: Mapping[str, Any]) -> tuple[Values, Values]:
        eta_ref = complex(p["rho_ref"], p["omega_ref"])
        eta = {b: eta_ref if b == held else complex(u["rho_" + b], u["omega_" + b])
               for b in buses}
        w, vh = p["omega_dq"], _c(u, "v_h")
        L = 0j
        for jj in range(1, n + 1):
            s = _suffix(jj, n)
            vk, i = _c(u, "v_k" + s), _c(u, "i_hk" + s)
            L += ((vh * eta["h"] - vk * eta["k" + s]) / (vh - vk) - 1j * w) * i
        ysh = complex(p["Y_sh"])
        L += ysh * vh * eta["h"] - 1j * w * ysh * vh
        return _eta_rest(x, u, p, L)

    return f


# --------------------------------------------------------------------------- limiter
def _sigma(i_ref: complex, i_max: float) -> float:
    return min(1.0, i_max / abs(i_ref)) if i_ref != 0 else 1.0


def _expected_limiter(backcalc: str) -> Expected:
    def f(x: Values, u: Values, p: Mapping[str, Any]) -> tuple[Values, Values]:
        i_ref = _c(u, "i_ref")
        s = _sigma(i_ref, p["i_max"])
        i_lim = s * i_ref
        if backcalc == "eta":
            i_wu = -p["K_wu"] * (1 - s) * _c(u, "i_eta")
        else:
            i_wu = p["K_wu"] * (i_lim - i_ref)
        y: Values = {"sigma": s}
        _put(y, "i_lim", i_lim)
        _put(y, "i_wu", i_wu)
        return {}, y
    return f


def _limiter_case(backcalc: str) -> AgreementCase:
    def params(rng: np.random.Generator) -> dict[str, Any]:
        return {"i_max": rng.uniform(1.0, 2.5), "K_wu": rng.uniform(1.0, 200.0)}

    def points(rng: np.random.Generator, p: Mapping[str, Any]) -> tuple[Values, Values]:
        u: Values = {}
        _put(u, "i_ref", _crand(rng, 0.1 * p["i_max"], 3.0 * p["i_max"]))
        if backcalc == "eta":
            _put(u, "i_eta", _crand(rng, 0.0, 3.0))
        return {}, u
    return AgreementCase(f"limiter_{backcalc}",
                         f"\\text{{circle limiter, backcalc='{backcalc}'}}",
                         lambda **kw: circle_limiter(backcalc=backcalc, **kw), params, points,
                         _expected_limiter(backcalc))


# --------------------------------------------------------------------------- filters
def _scalar_points(states: tuple[str, ...], inputs: tuple[str, ...], lo: float = -3.0,
                   hi: float = 3.0) -> PointSampler:
    def draw(rng: np.random.Generator, p: Mapping[str, Any]) -> tuple[Values, Values]:
        return ({s: rng.uniform(lo, hi) for s in states}, {s: rng.uniform(lo, hi) for s in inputs})
    return draw


def _lag_case() -> AgreementCase:
    def exp(x, u, p):
        return {"x": (p["K"] * u["u"] - x["x"]) / p["T"]}, {"y": x["x"]}
    return AgreementCase("lag", r"T\dot x = Ku - x,\ y = x", lag,
                         lambda r: {"T": r.uniform(0.01, 10.0), "K": r.uniform(-3.0, 3.0)},
                         _scalar_points(("x",), ("u",)), exp)


def _washout_case() -> AgreementCase:
    def exp(x, u, p):
        return {"x": (u["u"] - x["x"]) / p["T"]}, {"y": p["K"] * (u["u"] - x["x"])}
    return AgreementCase("washout", r"y = K\frac{sT}{1+sT}u", washout,
                         lambda r: {"T": r.uniform(0.01, 100.0), "K": r.uniform(-3.0, 3.0)},
                         _scalar_points(("x",), ("u",)), exp)


def _pi_case() -> AgreementCase:
    def exp(x, u, p):
        ybar = p["Kp"] * u["e"] + x["xi"]
        y = min(max(ybar, p["y_min"]), p["y_max"])
        return {"xi": p["Ki"] * u["e"] + p["Kaw"] * (y - ybar)}, {"y": y}
    return AgreementCase(
        "pi_controller", r"y = \mathrm{sat}(K_p e + \xi),\ \dot\xi = K_i e + K_{aw}(y - \bar y)",
        pi_controller,
        lambda r: {"Kp": r.uniform(0.1, 5.0), "Ki": r.uniform(0.1, 5.0),
                   "Kaw": r.uniform(0.0, 10.0), "y_min": r.uniform(-3.0, -0.5),
                   "y_max": r.uniform(0.5, 3.0)},
        _scalar_points(("xi",), ("e",), -2.0, 2.0), exp)


# --------------------------------------------------------------------------- estimators
def _v_points(states: Callable[[np.random.Generator, complex], Values]) -> PointSampler:
    def draw(rng: np.random.Generator, p: Mapping[str, Any]) -> tuple[Values, Values]:
        v = cmath.rect(rng.uniform(0.3, 1.5), rng.uniform(-math.pi, math.pi))
        u: Values = {}
        _put(u, "v", v)
        return states(rng, v), u
    return draw


def _cf_filter_case() -> AgreementCase:
    def exp(x, u, p):
        v, z = _c(u, "v"), _c(x, "z")
        vdot = (v - z) / p["T_m"]
        dev = vdot / v                      # eta - j omega_o = v'/v (Park identity)
        dx: Values = {}
        _put(dx, "z", vdot)
        return dx, {"rho": dev.real, "omega": p["omega_o"] + dev.imag, "v_mag": abs(v)}

    def states(rng, v):
        x: Values = {}
        _put(x, "z", v - _crand(rng, 0.0, 0.05))
        return x
    return AgreementCase("cf_filter", r"\hat\eta - \jmath\omega_o = \frac{s}{1+sT_m}\bar v"
                         r"\,/\,\bar v", cf_filter,
                         lambda r: {"T_m": r.uniform(1e-4, 0.05),
                                    "omega_o": r.uniform(300.0, 400.0)},
                         _v_points(states), exp)


def _srf(x: Values, v: complex, p: Mapping[str, Any]) -> tuple[Values, Values]:
    e = math.sin(cmath.phase(v) - x["theta"])          # phase detector
    dw = p["Kp_w"] * e + x["xi_w"]
    return ({"theta": p["omega_o"] * dw, "xi_w": p["Ki_w"] * e},
            {"omega": p["omega_o"] * (1 + dw), "theta": x["theta"]})


def _rho(x: Values, v: complex, p: Mapping[str, Any]) -> tuple[Values, Values]:
    e = math.log(abs(v)) - x["ell"]
    rho = p["Kp_r"] * e + x["xi_r"]
    return {"ell": rho, "xi_r": p["Ki_r"] * e}, {"rho": rho}


def _srf_states(rng, v):
    return {"theta": cmath.phase(v) + rng.uniform(-1.0, 1.0), "xi_w": rng.uniform(-0.05, 0.05)}


def _rho_states(rng, v):
    return {"ell": math.log(abs(v)) + rng.uniform(-0.2, 0.2), "xi_r": rng.uniform(-2.0, 2.0)}


def _srf_params(r):
    return {"Kp_w": r.uniform(0.01, 1.0), "Ki_w": r.uniform(0.01, 1.0),
            "omega_o": r.uniform(300.0, 400.0)}


def _rho_params(r):
    return {"Kp_r": r.uniform(10.0, 500.0), "Ki_r": r.uniform(10.0, 1000.0)}


def _srf_case() -> AgreementCase:
    return AgreementCase(
        "srf_pll", r"e = \sin(\arg\bar v - \theta),\ \dot\theta = \omega_o(K_Pe + \xi)", srf_pll,
        _srf_params, _v_points(_srf_states), lambda x, u, p: _srf(x, _c(u, "v"), p))


def _rho_case() -> AgreementCase:
    return AgreementCase(
        "rho_pll", r"e = \ln|\bar v| - \ell,\ \hat\rho = K_Pe + \xi,\ \dot\ell = \hat\rho",
        rho_pll, _rho_params, _v_points(_rho_states), lambda x, u, p: _rho(x, _c(u, "v"), p))


def _cf_pll_case() -> AgreementCase:
    def exp(x, u, p):
        v = _c(u, "v")
        (d1, y1), (d2, y2) = _srf(x, v, p), _rho(x, v, p)
        return {**d1, **d2}, {"rho": y2["rho"], "omega": y1["omega"], "v_mag": abs(v)}
    return AgreementCase(
        "cf_pll", r"\text{SRF-PLL} + \rho\text{ loop}", cf_pll,
        lambda r: {**_srf_params(r), **_rho_params(r)},
        _v_points(lambda rng, v: {**_srf_states(rng, v), **_rho_states(rng, v)}), exp)


# --------------------------------------------------------------------------- REGFM_A1
def _regfm_case() -> AgreementCase:
    def exp(x, u, p):
        M, D = p["T_omega"] / p["m_p"], 1.0 / p["m_p"]           # swing-equation form
        e_v = p["V_ref"] + p["m_q"] * (p["Q_ref"] - x["Q_f"]) - x["V_f"]
        E = p["E0"] + p["K_p"] * e_v + x["xi_v"]
        e = E * cmath.exp(1j * x["delta"])
        dx = {"P_f": (u["P"] - x["P_f"]) / p["T_Pf"], "Q_f": (u["Q"] - x["Q_f"]) / p["T_Qf"],
              "V_f": (u["v_mag"] - x["V_f"]) / p["T_Vf"],
              "d_omega": (p["P_ref"] - x["P_f"] - D * x["d_omega"]) / M,
              "delta": p["omega_o"] * x["d_omega"], "xi_v": p["K_i"] * e_v}
        y = {"e_d": e.real, "e_q": e.imag, "E": E, "omega": p["omega_o"] * (1 + x["d_omega"]),
             "delta": x["delta"]}
        return dx, y

    def params(r):
        return {"T_omega": r.uniform(0.1, 30.0), "m_p": r.uniform(1e-3, 0.1),
                "K_p": r.uniform(0.0, 10.0), "K_i": r.uniform(0.0, 5.0),
                "m_q": r.uniform(0.0, 0.1), "T_Pf": r.uniform(0.005, 0.1),
                "T_Qf": r.uniform(0.005, 0.1), "T_Vf": r.uniform(0.005, 0.1),
                "P_ref": r.uniform(-2.0, 2.0), "Q_ref": r.uniform(-1.0, 1.0),
                "V_ref": r.uniform(0.9, 1.1), "E0": r.uniform(0.9, 1.3),
                "delta0": r.uniform(-0.5, 0.5), "omega_o": r.uniform(300.0, 400.0)}

    def points(r, p):
        x = {"P_f": r.uniform(-2, 2), "Q_f": r.uniform(-1, 1), "V_f": r.uniform(0.8, 1.2),
             "d_omega": r.uniform(-0.05, 0.05), "delta": r.uniform(-math.pi, math.pi),
             "xi_v": r.uniform(-0.2, 0.2)}
        u = {"P": r.uniform(-2, 2), "Q": r.uniform(-1, 1), "v_mag": r.uniform(0.8, 1.2)}
        return x, u
    return AgreementCase("regfm_a1", r"M\dot{\Delta\omega} = P^{ref} - P_f - D\Delta\omega,\ "
                         r"M = T_\omega/m_p,\ D = 1/m_p", regfm_a1, params, points, exp)


# --------------------------------------------------------------------------- others
def _inner_case() -> AgreementCase:
    def exp(x, u, p):
        return ({"i_d": (u["i_ref_d"] - x["i_d"]) / p["T_d"],
                 "i_q": (u["i_ref_q"] - x["i_q"]) / p["T_q"]}, {"i_d": x["i_d"], "i_q": x["i_q"]})
    return AgreementCase("inner_current_loop", r"T_d\dot\imath_d = \imath_d^{ref} - \imath_d",
                         inner_current_loop,
                         lambda r: {"T_d": r.uniform(1e-4, 0.01), "T_q": r.uniform(1e-4, 0.01)},
                         _scalar_points(("i_d", "i_q"), ("i_ref_d", "i_ref_q")), exp)


def _droop_case() -> AgreementCase:
    def exp(x, u, p):
        return ({"x": (-(u["omega"] / p["omega_o"] - 1) / p["R"] - x["x"]) / p["T_f"]},
                {"i_d_ref": p["i_d0"] + x["x"]})

    def points(r, p):
        return {"x": r.uniform(-2, 2)}, {"omega": p["omega_o"] * (1 + r.uniform(-0.05, 0.05))}
    return AgreementCase("frequency_droop", r"T_f\dot x = -(\omega/\omega_o - 1)/R - x",
                         frequency_droop,
                         lambda r: {"R": r.uniform(0.01, 0.1), "T_f": r.uniform(0.1, 5.0),
                                    "i_d0": r.uniform(-2, 2), "omega_o": r.uniform(300, 400)},
                         points, exp)


def _vpi_case() -> AgreementCase:
    def exp(x, u, p):
        e = p["v_ref"] - u["v_mag"]
        return {"xi": p["K_i"] * e}, {"i_q_ref": p["i_q0"] - (p["K_p"] * e + x["xi"])}

    def points(r, p):
        return {"xi": r.uniform(-1, 1)}, {"v_mag": r.uniform(0.5, 1.3)}
    return AgreementCase("voltage_pi", r"\imath_q^{ref} = \imath_{q0} - (K_pe + \xi)",
                         voltage_pi,
                         lambda r: {"K_p": r.uniform(0, 20), "K_i": r.uniform(0, 10),
                                    "v_ref": r.uniform(0.9, 1.1), "i_q0": r.uniform(-1, 1)},
                         points, exp)


def _all_cases() -> tuple[AgreementCase, ...]:
    eta = [_eta_case(n, tgt, adm) for adm in ("known", "estimated") for n in (1, 2)
           for tgt in range(n + 1)]
    eta.append(_eta_case(1, 0, "estimated", "_paper_form", dv_min=(1e-9, 1e-8),
                         expected=_paper_estimated_law(1, 0)))
    eta.append(_eta_case(2, 1, "estimated", "_paper_form", dv_min=(1e-9, 1e-8),
                         expected=_paper_estimated_law(2, 1)))
    return (*eta, _limiter_case("eta"), _limiter_case("reference"), _washout_case(),
            _lag_case(), _pi_case(), _cf_filter_case(), _srf_case(), _rho_case(),
            _cf_pll_case(), _regfm_case(), _inner_case(), _droop_case(), _vpi_case())


#: Every agreement case (block variant) of the layer.
CASES: tuple[AgreementCase, ...] = _all_cases()


def agreement_checks(n: int = N_POINTS) -> list[Check]:
    """Run every case of :data:`CASES`."""
    return [run_case(c, n=n) for c in CASES]


def sign_flip_demonstration(n: int = N_POINTS) -> Check:
    r"""The checker rejects a wrong derivation: the frame term's sign flipped.

    The known-admittance law with :math:`+\jmath\omega_{dq}\bar\imath_{hk}` in place of
    :math:`-\jmath\omega_{dq}\bar\imath_{hk}`, checked against the implemented
    block by the same :func:`run_case`: an expected failure.
    """
    case = _eta_case(1, 0, "known")
    c = run_case(case, n=n, expected=expected_eta(1, 0, "known", flip=True), expect_holds=False)
    return Check("agreement_detects_sign_flip",
                 r"L = \bar Y(\bar v_h\bar\eta^{ref} - \bar v_k\bar\eta_k) "
                 r"\mathbf{+}\,\jmath\omega_{dq}\bar\imath_{hk}\ \text{(wrong)}",
                 c.holds, c.max_residual,
                 "expected failure: the eta block (known, local, 1 branch) against a law with "
                 "the sign of the frame term flipped. " + c.detail, False, c.tolerance, None)
