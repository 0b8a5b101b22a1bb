"""A tuned eta loop meets its requirements when checked again from scratch.

The tuner's own evaluation uses the compiled loop with run-time parameters and its own
root continuation; the check here builds the loop again with the tuned values as block
parameters, linearises it (exact Jacobians of its own compiled model) and reads the
eigenvalues with numpy, and runs the load step in the time domain.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from etadesign.analysis.linear import linearise
from etadesign.design import RequirementError, Requirements, tune
from etadesign.design.model import loop_model
from etadesign.design.verify import decaying, verify
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.report.tuning import TUNE_JSON_KEYS, write_tune


@pytest.fixture(scope="module")
def tuned():
    req = Requirements(zeta_min=0.08, gain_margin=2.0)
    return req, tune("thevenin", req, params=("eta.K_eta", "eta.T_wo"), starts=1, maxiter=40)


@pytest.mark.slow
def test_the_tuned_thevenin_loop_meets_its_requirements_from_scratch(tuned):
    req, res = tuned
    assert res.verified
    assert all(r["met"] for r in res.requirements.values())
    # an independent reading: fresh loop, eigenvalues by numpy
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta", eta={
        "K_eta": res.params["eta.K_eta"], "T_wo": res.params["eta.T_wo"]}), meters=False)
    lam = np.linalg.eigvals(linearise(cl).A)
    lam = lam[np.abs(lam) > 1e-3]
    assert lam.real.max() < 0
    f = lam.imag / (2 * np.pi)
    em = lam[(f >= 0.1) & (f <= 3.0)]
    assert em.size and np.min(-em.real / np.abs(em)) >= req.zeta_min - 1e-6
    # the gain margin: twice the gain is still stable
    cl2 = build_closed_loop(thevenin_plant(), IBRConfig(control="eta", eta={
        "K_eta": 2 * res.params["eta.K_eta"], "T_wo": res.params["eta.T_wo"]}), meters=False)
    lam2 = np.linalg.eigvals(linearise(cl2).A)
    assert lam2[np.abs(lam2) > 1e-3].real.max() < 0
    # the time-domain run of the verification is the objective's run, to 1e-5 relative
    run = res.verification["time_domain"]["load_step"]
    assert run["ok"] and run["decaying"]
    assert run["mu_local"] == pytest.approx(res.objective["value"], rel=1e-5)


@pytest.mark.slow
def test_the_objective_is_not_worse_than_where_the_descent_started(tuned):
    """SLSQP starts at a feasible point (the start, or the feasibility phase's result):
    the tuned mu is not above mu there."""
    req, res = tuned
    best = res.candidates[0]
    v = verify("thevenin", best.feasible_start, req, time_domain=False)
    assert all(r["met"] for r in v["requirements"].values())
    mu_start = loop_model("thevenin", req.placement).load_step(best.feasible_start).mu_local
    assert res.objective["value"] <= mu_start * (1 + 1e-6)
    assert math.isfinite(res.objective["value"])


@pytest.mark.slow
def test_tune_json_has_exactly_its_keys(tuned, tmp_path):
    _, res = tuned
    paths = write_tune(res, tmp_path)
    d = json.loads(paths["json"].read_text())
    assert tuple(d) == TUNE_JSON_KEYS
    assert set(d["params"]) == {"eta.K_eta", "eta.T_wo"}
    for r in d["requirements"].values():
        assert {"required", "achieved", "met"} <= set(r)
    assert "| `eta.K_eta` |" in paths["markdown"].read_text()


def test_decaying_tells_a_decaying_from_a_growing_oscillation():
    t = np.linspace(0, 30, 3001)
    assert decaying(t, np.exp(-0.1 * t) * np.sin(5 * t))
    assert not decaying(t, np.exp(0.02 * t) * np.sin(5 * t))


def test_requirements_the_loop_cannot_have_are_refused():
    with pytest.raises(RequirementError, match="i_max"):
        tune("thevenin", Requirements(i_max=1.0))        # below the operating current
    with pytest.raises(RequirementError, match="not a real run-time parameter"):
        tune("thevenin", params=("eta.K_eta",), bounds=None,
             requirements=Requirements(corners={"eta.nonsense": (0, 1)}))
