r"""Design models: parameter values -> the delayed linear loop and its time-domain run.

A design model maps a dict of parameter values :math:`p` to the matrices of the retarded
linearisation of the loop with one delayed signal path,

.. math::

    \dot x = A_0(p)\, x + A_1(p)\, x(t - \tau), \qquad A_{cl}(p) = A_0(p) + A_1(p),

(:math:`A_{cl}` the undelayed closed loop), and, for a controller, to the nonlinear
load-step run whose local-bus :math:`\mu` the tuner minimises.

* :class:`MatrixModel` takes :math:`A_0(p)`, :math:`A_1(p)` and an objective as functions
  (closed-form loops: the tests' scalar and second-order loops with known optima).
* :class:`LoopModel` is an eta closed loop of :func:`etadesign.ibr.build_closed_loop` on the
  Thevenin or 9-bus plant.  The closed loop and the loop opened at the delayed signals
  (:func:`etadesign.analysis.linear.open_loop_at`) are compiled once; a parameter point is
  applied with :meth:`etadesign.fast.FusedSystem.with_params` (no recompilation), the
  equilibrium re-solved by Newton's method when the values move it (an admittance error in
  the eta law moves the wash-out state), and :math:`A_0 = \partial f/\partial x` of the
  opened loop, :math:`A_1 = B_w C_z` from the exact Jacobians.  The opened signals are plant
  outputs, so :math:`C_z` depends on the plant's states only; it is taken once from the exact
  linearisation (:meth:`~etadesign.analysis.linear.OpenLoop.matrices`) and taken again by
  central differences of the compiled outputs when a parameter point moves a plant state.

Derivatives :math:`\partial A_i/\partial p_j` (:meth:`DesignModel.derivatives`) are central
differences of these exact Jacobians in :math:`p_j` (relative step 1e-6): exact to rounding
for parameters the Jacobian is affine in (the gain :math:`K_\eta`, every gain of a linear
block), :math:`O(h^2)` otherwise (a time constant such as :math:`T_{wo}` enters as
:math:`1/T_{wo}`), and the total derivative, equilibrium shift included, where the
equilibrium moves.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from etadesign.design.requirements import PLACEMENTS, RequirementError

__all__ = ["CASES", "DesignModel", "MatrixModel", "LoopModel", "LoadStepRun", "UNCERTAINTIES",
           "RUN_STATE_BOUND", "loop_model", "placement_signals", "plant_factory", "run_bounds",
           "with_law"]

#: Built-in cases of :func:`loop_model`.
CASES = ("thevenin", "wscc9")

def placement_signals(placement: str) -> tuple[tuple[str, ...], tuple[str, ...] | None, str]:
    """(delayed source signals, the inputs that see the delay or None for all, eta law) of a
    placement: the delay-gain map's :data:`etadesign.studies.design.MAP_PLACEMENTS`."""
    from etadesign.studies.design import MAP_PLACEMENTS

    p = MAP_PLACEMENTS[placement]
    return tuple(p.signals), (None if p.destinations is None else tuple(p.destinations)), p.law


def with_law(cl: Any, law: str) -> Any:
    """The loop with the eta law of a placement (``"reduced"``: the branch current computed
    from the two voltages, :func:`etadesign.studies.design.with_computed_branch_current`)."""
    if law != "reduced":
        return cl
    from etadesign.studies.design import with_computed_branch_current

    return with_computed_branch_current(cl)


#: Uncertainty names a design model understands beside the loop's own run-time parameters:
#: name -> (unit, description).  They act on the eta law's assumed admittance and on the
#: remote CF estimator ``est_k``.
UNCERTAINTIES: dict[str, tuple[str, str]] = {
    "Y_mag_error": ("-", "relative error of |Y_hk| assumed by the eta law: Y = Y_0 (1 + e) "
                         "e^{j theta}"),
    "Y_angle_error_deg": ("deg", "angle error theta of Y_hk assumed by the eta law"),
    "omega_bias": ("rad/s", "bias of the remote CF estimate omega_k (est_k.omega_o = "
                            "omega_o + b)"),
    "estimator_T_m": ("s", "time constant of the remote CF estimator (bandwidth 1/T_m), "
                           "est_k.T_m"),
}

#: Divergence bound of the design runs: the eta wash-out state w carries the law's value
#: (about omega_o |Y| |dv|, 20 for the 0.5 pu load step once T_wo is below a second), which
#: the simulator's default bound (20 max(1, |x0|)) would read as a divergence; the
#: voltage and frequency bounds are the default ones.
RUN_STATE_BOUND = 1000.0

#: Relative step of the central differences in the parameters.
_REL_STEP = 1e-6


class DesignModel:
    """Parameter values -> delayed linear loop (base class; see the module docstring).

    Subclasses define :meth:`matrices`; ``gain_name`` is the parameter a gain margin scales.
    """

    gain_name: str = ""
    zero_tol: float = 1e-3
    #: Whether the model has a time-domain run (:meth:`load_step`).
    has_time_domain: bool = False

    def matrices(self, values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """``(A0, A1)`` at the parameter values (unlisted ones at their nominal values)."""
        raise NotImplementedError

    def derivatives(self, values: Mapping[str, float], names: Sequence[str]
                    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """:math:`\\partial A_0/\\partial p_j`, :math:`\\partial A_1/\\partial p_j` for ``names``.

        Central differences of :meth:`matrices` (module docstring).
        """
        d0, d1 = [], []
        for n in names:
            v = float(values[n])
            h = _REL_STEP * max(1.0, abs(v))
            a0p, a1p = self.matrices({**values, n: v + h})
            a0m, a1m = self.matrices({**values, n: v - h})
            d0.append((a0p - a0m) / (2 * h))
            d1.append((a1p - a1m) / (2 * h))
        return d0, d1


@dataclass
class MatrixModel(DesignModel):
    """A design model given by its matrices as functions of the parameters.

    Parameters
    ----------
    a0, a1 : callable
        ``values -> ndarray (n, n)``: :math:`A_0(p)` and :math:`A_1(p)` (the delayed part;
        return zeros for a loop without a delay path).
    objective : callable, optional
        ``values -> float`` to minimise (a gradient is taken by central differences).
    gain_name : str
        The parameter a gain margin scales.
    zero_tol : float
        Roots with :math:`|s|` below it are structural and ignored (rad/s).
    """

    a0: Callable[[Mapping[str, float]], np.ndarray] = None  # type: ignore[assignment]
    a1: Callable[[Mapping[str, float]], np.ndarray] = None  # type: ignore[assignment]
    objective: Callable[[Mapping[str, float]], float] | None = None
    gain_name: str = ""
    zero_tol: float = 1e-9
    nominal_values: Mapping[str, float] = field(default_factory=dict)

    def nominal(self, name: str) -> float:
        """The nominal value of a parameter (``nominal_values``)."""
        if name not in self.nominal_values:
            raise RequirementError(f"MatrixModel: parameter {name!r} has no nominal value; "
                                   f"known: {sorted(self.nominal_values)}")
        return float(self.nominal_values[name])

    def check_names(self, names: Sequence[str], what: str) -> None:
        """Refuse names without a nominal value."""
        for n in names:
            self.nominal(n)

    def matrices(self, values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        return (np.atleast_2d(np.asarray(self.a0(values), dtype=float)),
                np.atleast_2d(np.asarray(self.a1(values), dtype=float)))


@dataclass(frozen=True)
class LoadStepRun:
    """The load-step run of a loop at a parameter point (the tuner's objective and current).

    Attributes
    ----------
    mu_local, mu_total : float
        :math:`\\mu` (exact variant) of the IBR bus and of all buses at ``t_mu`` (-).
    peak_current : float
        :math:`\\max_t |\\bar\\imath|` of the converter current (pu).
    ok : bool
        The run completed, did not diverge and was not linearly unstable at t = 0.
    note : str
        Why not, when not ``ok``.
    """

    mu_local: float
    mu_total: float
    peak_current: float
    ok: bool
    note: str = ""


def run_bounds() -> Any:
    """The RunBounds of the design runs (:data:`RUN_STATE_BOUND`)."""
    from etadesign.simulate import RunBounds

    return RunBounds(state_bound=RUN_STATE_BOUND)


def plant_factory(case: str) -> Callable[..., Any]:
    """The plant factory of a built-in case (:data:`CASES`)."""
    from etadesign.plants import thevenin_plant, wscc9_plant

    return {"thevenin": thevenin_plant, "wscc9": wscc9_plant}[case]


@dataclass
class LoopModel(DesignModel):
    """An eta closed loop as a design model (see the module docstring).

    Build with :func:`loop_model`.  ``values`` may name any run-time parameter of the loop
    (``cl.parameters()``) and the names of :data:`UNCERTAINTIES`.
    """

    case: str
    placement: str
    cl: Any
    ol: Any
    fused_cl: Any
    fused_ol: Any
    cz: np.ndarray
    y_nominal: complex
    t_mu: float = 5.0
    load_step_fraction: float = 0.16
    gain_name: str = "eta.K_eta"
    zero_tol: float = 1e-3
    has_time_domain: bool = True
    _runs: dict = field(default_factory=dict, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def parameter_names(self) -> list[str]:
        """Run-time parameters (``<block>.<param>``) and uncertainty names accepted."""
        return sorted(self.fused_cl.param_values) + list(UNCERTAINTIES)

    def nominal(self, name: str) -> float:
        """Nominal value of a real parameter or an uncertainty (0 for an error or bias)."""
        self.check_names([name], "LoopModel")
        if name in ("Y_mag_error", "Y_angle_error_deg", "omega_bias"):
            return 0.0
        if name == "estimator_T_m":
            return float(self.fused_cl.param_values["est_k.T_m"])
        return float(self.fused_cl.param_values[name])

    def check_names(self, names: Sequence[str], what: str) -> None:
        """Refuse names that are not real parameters of the loop (the message lists them)."""
        real = [n for n, v in self.fused_cl.param_values.items() if not isinstance(v, complex)]
        for n in names:
            if n not in UNCERTAINTIES and n not in real:
                raise RequirementError(f"{what}: parameter {n!r} is not a real run-time "
                                       f"parameter of the {self.case} eta loop; accepted: "
                                       f"{sorted(real) + list(UNCERTAINTIES)}")

    def loop_values(self, values: Mapping[str, float]) -> dict[str, Any]:
        """``values`` in the loop's own parameter names (uncertainties mapped)."""
        out: dict[str, Any] = {}
        e = th = 0.0
        for n, v in values.items():
            if n == "Y_mag_error":
                e = float(v)
            elif n == "Y_angle_error_deg":
                th = float(v)
            elif n == "omega_bias":
                out["est_k.omega_o"] = float(self.fused_cl.param_values["est_k.omega_o"]) + v
            elif n == "estimator_T_m":
                out["est_k.T_m"] = float(v)
            else:
                out[n] = v
        if e or th:
            out["eta.Y"] = self.y_nominal * (1 + e) * complex(math.cos(math.radians(th)),
                                                              math.sin(math.radians(th)))
        return out

    def state(self, values: Mapping[str, float]) -> tuple[Any, Any, np.ndarray]:
        """Compiled closed and opened loops at ``values`` and their equilibrium state."""
        key = tuple(sorted(values.items()))
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        lv = self.loop_values(values)
        fcl = self.fused_cl.with_params(lv) if lv else self.fused_cl
        fol = self.fused_ol.with_params(lv) if lv else self.fused_ol
        x = self.cl.x0
        f = fcl.rhs(x, self.cl.u0)
        if float(np.max(np.abs(f))) > 1e-9:
            # the eta law's offset moves its wash-out states (T_wo dw/dt = L - w): w = L
            # first, then Newton's method for the rest
            x = x.copy()
            t_wo = float(fcl.param_values.get("eta.T_wo", 0.0))
            if self._w_states.size and t_wo > 0:
                x[self._w_states] += t_wo * f[self._w_states]
            if float(np.max(np.abs(fcl.rhs(x, self.cl.u0)))) > 1e-9:
                x, _ = fcl.equilibrium(x, self.cl.u0)
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[key] = (fcl, fol, x)
        return fcl, fol, x

    def matrices(self, values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        _, fol, x = self.state(values)
        ol = self.ol
        u = ol.u0.copy()
        u[ol.w] = fol.out(x, u)[ol.z]          # z does not depend on w
        A0 = fol.jac_x(x, u)
        Bw = fol.jac_u(x, u)[:, ol.w]
        cz = self.cz
        moved = np.abs(x - self.cl.x0) > 1e-12
        if np.any(moved & self._plant_states):
            cz = np.zeros_like(self.cz)
            for j in range(x.size):
                h = 1e-7 * max(1.0, abs(x[j]))
                xp, xm = x.copy(), x.copy()
                xp[j] += h
                xm[j] -= h
                cz[:, j] = (fol.out(xp, u)[ol.z] - fol.out(xm, u)[ol.z]) / (2 * h)
        return A0, Bw @ cz

    @property
    def _w_states(self) -> np.ndarray:
        return np.array([i for i, s in enumerate(self.cl.state_labels)
                         if s in ("eta_w_d", "eta_w_q")], dtype=int)

    @property
    def _plant_states(self) -> np.ndarray:
        return np.array([s.startswith("plant_") for s in self.cl.state_labels])

    def load_step(self, values: Mapping[str, float], *, t_final: float | None = None,
                  rtol: float = 1e-8, atol: float = 1e-10) -> LoadStepRun:
        """The nonlinear load-step run (fast engine) at ``values`` (cached by value)."""
        from etadesign.metrics import value_at
        from etadesign.scenario import load_step_scenario
        from etadesign.simulate import SimulationError, SimulationWarning, simulate

        tf = float(t_final if t_final is not None else self.t_mu)
        key = (tuple(sorted(values.items())), tf, rtol, atol)
        if key in self._runs:
            return self._runs[key]
        sc = load_step_scenario(fraction=self.load_step_fraction, t_final=tf)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", SimulationWarning)
                r = simulate(self.cl, sc, engine="fast", params=self.loop_values(values),
                             rtol=rtol, atol=atol, bounds=run_bounds())
        except (SimulationError, ValueError, RuntimeError) as exc:
            run = LoadStepRun(math.inf, math.inf, math.inf, False, str(exc).splitlines()[0])
        else:
            y = dict(zip(r.output_labels, r.outputs, strict=True))
            t_mu = min(self.t_mu, float(r.time[-1]))
            i = np.hypot(y["i_d"], y["i_q"])
            ok = not (r.diverged or r.linearly_unstable) and np.all(np.isfinite(r.outputs))
            note = "" if ok else ("diverged" if r.diverged else
                                  f"linearly unstable (rightmost {r.rightmost_eigenvalue:.3g})")
            run = LoadStepRun(value_at(r.time, y[f"mu_{self.cl.ibr_bus}"], t_mu),
                              value_at(r.time, y["mu"], t_mu), float(np.max(i)), bool(ok), note)
        if len(self._runs) > 512:
            self._runs.clear()
        self._runs[key] = run
        return run


def loop_model(case: str = "wscc9", placement: str = "remote", *, t_mu: float = 5.0,
               plant_params: Mapping[str, Any] | None = None,
               config: Mapping[str, Any] | None = None) -> LoopModel:
    """The eta closed loop of a case as a :class:`LoopModel`.

    Parameters
    ----------
    case : {"thevenin", "wscc9"}
        The plant (:func:`etadesign.plants.thevenin_plant`, :func:`~etadesign.plants.
        wscc9_plant`).
    placement : str
        Delay placement (:data:`etadesign.design.requirements.PLACEMENTS`); it fixes the
        opened signals and, for ``"estimated_admittance"``, the eta law.
    t_mu : float
        Time at which mu is read in the load-step run (s), > 1 (the step is at 1 s).
    plant_params : mapping, optional
        Keywords of the plant factory (operating point, X/R).
    config : mapping, optional
        Further :class:`etadesign.ibr.IBRConfig` fields (parameter overrides of the parts).
    """
    from etadesign.analysis.linear import open_loop_at
    from etadesign.fast import compile_system
    from etadesign.ibr import IBRConfig, build_closed_loop

    if case not in CASES:
        raise RequirementError(f"loop_model: parameter 'case' = {case!r} is not one of "
                               f"{list(CASES)}")
    if placement not in PLACEMENTS:
        raise RequirementError(f"loop_model: parameter 'placement' = {placement!r} is not one "
                               f"of {list(PLACEMENTS)}")
    if not (isinstance(t_mu, (int, float)) and math.isfinite(t_mu) and t_mu > 1.0):
        raise RequirementError(f"loop_model: parameter 't_mu' = {t_mu!r} is outside the "
                               "accepted range (1, inf) s (the load step is at 1 s)")
    signals, dest, law = placement_signals(placement)
    cfg = dict(config or {})
    if law == "estimated":
        cfg["eta_options"] = {**cfg.get("eta_options", {}), "admittance": "estimated"}
    cl = with_law(build_closed_loop(plant_factory(case)(**dict(plant_params or {})),
                                    IBRConfig(control="eta", **cfg), meters=True), law)
    ol = open_loop_at(cl, list(signals), None if dest is None else list(dest))
    _, _, cz, _ = ol.matrices()
    eta = next(s for s in cl.systems if s.name == "eta")
    return LoopModel(case=case, placement=placement, cl=cl, ol=ol, fused_cl=cl.fused(),
                     fused_ol=compile_system(ol.sys), cz=cz,
                     y_nominal=complex(eta.values["Y"]), t_mu=float(t_mu))
