r"""Built-in sweep tasks: the load-step :math:`\mu` grid over run-time parameters.

:class:`LoadStepMuTask` runs the method's load step (+``load_step`` of the 9-bus total load
of 3.15 pu at ``t_event``, as a constant-impedance change at the load bus) on one closed
loop (the Thevenin plant or the WSCC 9-bus network, with the ``eta`` or ``standard``
control) at each point's run-time parameters (``simulate(..., engine="fast",
params=point["params"])``).  Its results per point:

==========================  =============================================================
``status``, ``status_text``  the run's status (``"normal"``, ``"diverged"``, ...)
``mu``, ``mu_meas``          cumulative :math:`\mu` of all buses at ``t_mu``, exact and
                             measured (-)
``mu_ibr``, ``mu_meas_ibr``  the same at the IBR bus (-)
``nadir_deviation_hz``       lowest grid frequency minus nominal after the event (Hz, <= 0)
``rocof_signed_hz_s``        RoCoF of largest magnitude over 100 ms (Hz/s, signed)
``peak_current_pu``          max :math:`|i|` of the IBR over the run (pu)
``equilibrium_residual``     max :math:`|dx/dt|` at the initial state (after a new
                             equilibrium for the point's parameters)
``warnings``                 the simulation warnings of the run (text)
==========================  =============================================================

The figures of a run that is not normal are withheld (None), as in every study of the
package.  The seed is not used (the run is deterministic).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from etadesign.sweep.spec import SweepSpec, option_number, reject_unknown_options
from etadesign.sweep.worker import worker_model

__all__ = ["LoadStepMuTask", "load_step_mu_task", "TOTAL_LOAD_PU", "LOAD_STEP_CASES",
           "LOAD_STEP_CONTROLS"]

#: The 9-bus total load the load step is a fraction of (pu on 100 MVA).
TOTAL_LOAD_PU = 3.15
LOAD_STEP_CASES = ("thevenin", "wscc9")
LOAD_STEP_CONTROLS = ("eta", "standard")
#: Results withheld (None) for a run that is not normal.
WITHHELD = ("mu", "mu_meas", "mu_ibr", "mu_meas_ibr", "nadir_deviation_hz",
            "rocof_signed_hz_s", "peak_current_pu")


@dataclass(frozen=True)
class LoadStepMuTask:
    """The load step on one closed loop at a point's run-time parameters (module docstring).

    Parameters
    ----------
    case : {"thevenin", "wscc9"}
    control : {"eta", "standard"}
    t_final : float
        Horizon (s), after the event.
    t_mu : float
        Time at which :math:`\\mu` is read (s), in [0, ``t_final``].
    load_step : float
        Added load as a fraction of :data:`TOTAL_LOAD_PU`, in (-1, 1], not 0.
    t_event : float
        Time of the load step (s), in [0, ``t_final``).
    """

    case: str = "thevenin"
    control: str = "eta"
    t_final: float = 30.0
    t_mu: float = 5.0
    load_step: float = 0.16
    t_event: float = 1.0

    def __post_init__(self) -> None:
        for name, choices in (("case", LOAD_STEP_CASES), ("control", LOAD_STEP_CONTROLS)):
            v = getattr(self, name)
            if v not in choices:
                raise ValueError(f"LoadStepMuTask: parameter {name!r} = {v!r} is not one of "
                                 f"{list(choices)}")
        for name in ("t_final", "t_mu", "load_step", "t_event"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) \
                    or not math.isfinite(v):
                raise TypeError(f"LoadStepMuTask: parameter {name!r} = {v!r} is not a finite "
                                "number")
            object.__setattr__(self, name, float(v))
        checks = (("t_final", self.t_final > 0, "(0, inf) s"),
                  ("t_event", 0 <= self.t_event < self.t_final, f"[0, {self.t_final:g}) s"),
                  ("t_mu", 0 <= self.t_mu <= self.t_final, f"[0, {self.t_final:g}] s"),
                  ("load_step", -1 < self.load_step <= 1 and self.load_step != 0,
                   "(-1, 1], not 0"))
        for name, ok, rng in checks:
            if not ok:
                raise ValueError(f"LoadStepMuTask: parameter {name!r} = "
                                 f"{getattr(self, name)!r} is outside the accepted range {rng}")

    # ---- the task contract
    @property
    def name(self) -> str:
        """Label of the progress bar and the store."""
        return f"load_step_mu {self.case} {self.control}"

    @property
    def cache_key(self) -> str:
        """The closed loop's key in a worker's model cache (the scenario is not part of it)."""
        return f"closed_loop:{self.case}:{self.control}"

    def describe(self) -> dict[str, Any]:
        """Everything the results depend on besides the point (kept in the store)."""
        return {"study": "load_step_mu", **asdict(self)}

    def build(self) -> Any:
        """The closed loop (compiled, or loaded from the disk cache, at its first run)."""
        from etadesign.ibr import IBRConfig, build_closed_loop
        from etadesign.plants import thevenin_plant, wscc9_plant

        plant = thevenin_plant() if self.case == "thevenin" else wscc9_plant()
        return build_closed_loop(plant, IBRConfig(control=self.control))

    def model(self) -> Any:
        """This process's closed loop (:func:`~etadesign.sweep.worker.worker_model`)."""
        return worker_model(self.cache_key, self.build)

    def check(self, points: Sequence[Mapping[str, Any]]) -> None:
        """Refuse an unknown parameter or a value out of its range, before any run."""
        from etadesign.fast.compile import check_param_overrides

        sys = self.model().sys
        for i, p in enumerate(points):
            check_param_overrides(sys, p["params"], owner=f"{self.name}: point {i}")

    def prepare(self) -> None:
        """Compile the loop (or load it) here, so that workers load it from the disk cache."""
        self.model().fused()

    def scenario(self) -> Any:
        from etadesign.scenario import load_step_scenario

        return load_step_scenario(fraction=self.load_step, total_load=TOTAL_LOAD_PU,
                                  t=self.t_event, t_final=self.t_final)

    def __call__(self, point: Mapping[str, Any]) -> dict[str, Any]:
        from etadesign.metrics import frequency_nadir, signed_rocof, value_at
        from etadesign.simulate import simulate

        cl = self.model()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            resp = simulate(cl, self.scenario(), engine="fast",
                            params=dict(point["params"]) or None)
        y = dict(zip(resp.output_labels, resp.outputs, strict=True))
        t, h = resp.time, resp.ibr_bus
        out: dict[str, Any] = {"status": resp.status, "status_text": resp.status_text(),
                               "t_mu": self.t_mu,
                               "equilibrium_residual": float(resp.equilibrium_residual),
                               "warnings": [" ".join(str(w.message).split()) for w in caught]}
        if not resp.normal:
            return {**out, **dict.fromkeys(WITHHELD)}
        return {**out,
                "mu": value_at(t, y["mu"], self.t_mu),
                "mu_meas": value_at(t, y["mu_meas"], self.t_mu),
                "mu_ibr": value_at(t, y[f"mu_{h}"], self.t_mu),
                "mu_meas_ibr": value_at(t, y[f"mu_meas_{h}"], self.t_mu),
                "nadir_deviation_hz": frequency_nadir(t, y["omega_g"], t_from=self.t_event),
                "rocof_signed_hz_s": signed_rocof(t, y["omega_g"]),
                "peak_current_pu": float(np.max(y["i_mag"]))}


def load_step_mu_task(spec: SweepSpec) -> LoadStepMuTask:
    """The ``load_step_mu`` study's factory: its task for ``spec`` (case, control, options
    ``t_final``, ``t_mu``, ``load_step``, ``t_event``), every field checked."""
    reject_unknown_options(spec, ("t_final", "t_mu", "load_step", "t_event"))
    for name, choices in (("case", LOAD_STEP_CASES), ("control", LOAD_STEP_CONTROLS)):
        v = getattr(spec, name)
        if v is not None and v not in choices:
            raise ValueError(f"{spec.owner}: {name} = {v!r} is not one of {list(choices)} "
                             f"(study {spec.study!r})")
    t_final = option_number(spec, "t_final", 30.0, low=0, low_open=True, unit="s")
    load_step = option_number(spec, "load_step", 0.16, low=-1, high=1, low_open=True)
    if load_step == 0:
        raise ValueError(f"{spec.owner}: options.load_step = 0.0 is outside the accepted "
                         "range (-1, 1], not 0")
    return LoadStepMuTask(
        case=spec.case or "thevenin", control=spec.control or "eta", t_final=t_final,
        t_mu=option_number(spec, "t_mu", min(5.0, t_final), low=0, high=t_final, unit="s"),
        load_step=load_step,
        t_event=option_number(spec, "t_event", min(1.0, t_final / 2), low=0, high=t_final,
                              high_open=True, unit="s"))
