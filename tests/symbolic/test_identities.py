"""The identities of the derivation, the errata, the verify entry point and the notebook."""

import json
from pathlib import Path

import nbformat
import numpy as np
import pytest
import sympy as sp
from nbclient import NotebookClient

import etadesign.symbolic as symbolic
from etadesign.symbolic import Check, checks_table, errata, identities
from etadesign.symbolic.checks import identity_check, is_zero, sample_residual, to_jets

NOTEBOOK = Path(__file__).resolve().parents[2] / "notebooks" / "02_symbolic_verification.ipynb"


# --------------------------------------------------------------------------- identities
@pytest.mark.parametrize("fn", identities.IDENTITIES, ids=lambda f: f.__name__)
def test_identity(fn):
    c = fn()
    assert isinstance(c, Check) and c.name == fn.__name__
    assert c.statement_latex
    assert c.ok, c.detail
    if c.expect_holds:
        assert c.holds and c.max_residual <= c.tolerance, c.detail
        assert c.symbolic in (True, None)
    else:
        # an expected non-identity must fail clearly, not marginally
        assert not c.holds and c.max_residual > 1e-2, c.detail


def test_backcalc_reference_is_the_can_fail_demonstration():
    c = identities.backcalc_reference_turns()
    assert not c.expect_holds and not c.holds and c.symbolic is False
    assert "proven" in c.detail and "NOT proven" not in c.detail


def test_identity_checker_rejects_a_wrong_statement():
    """The Park derivative with the frame term's sign flipped is reported as failing."""
    t = identities.t
    vd, vq, th = (sp.Function(n, real=True)(t) for n in ("v_d", "v_q", "theta_dq"))
    v = vd + sp.I * vq
    eta = identities.cf_from_definition(vd, vq, th)
    wrong = identity_check("wrong_park", "", eta * v, sp.diff(v, t) - sp.I * sp.diff(th, t) * v,
                           t=t)
    right = identity_check("park", "", eta * v, sp.diff(v, t) + sp.I * sp.diff(th, t) * v, t=t)
    assert right.holds and right.symbolic
    assert not wrong.holds and wrong.symbolic is False and wrong.max_residual > 1e-2


def test_jets_and_residual_tools():
    t = identities.t
    f = sp.Function("f", real=True)(t)
    e = to_jets(sp.diff(f**2, t, 2), t)
    assert e == 2 * sp.Symbol("d_f", real=True) ** 2 + 2 * sp.Symbol("f", real=True) * \
        sp.Symbol("dd_f", real=True)
    x = sp.Symbol("x", real=True)
    assert is_zero(sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1)
    assert not is_zero(x - 1)
    assert sample_residual(sp.exp(sp.I * x), sp.cos(x) + sp.I * sp.sin(x)) < 1e-14
    assert sample_residual(x, x + 1) > 0.3


# --------------------------------------------------------------------------- errata
@pytest.fixture(scope="module")
def errata_checks():
    return errata.errata_checks()


def test_errata_printed_forms_fail_and_corrections_hold(errata_checks):
    by = {c.name: c for c in errata_checks}
    for e in errata.ERRATA:
        printed, corrected = by[f"erratum_{e.key}_printed"], by[f"erratum_{e.key}_corrected"]
        assert not printed.expect_holds and not printed.holds and printed.max_residual > 0.1
        assert printed.symbolic is False
        assert corrected.holds and corrected.symbolic and corrected.max_residual < 1e-9
    # each of the two typos of the Park omega expression breaks it on its own
    assert "numerator_only: fails" in by["erratum_park_omega_printed"].detail
    assert "denominator_only: fails" in by["erratum_park_omega_printed"].detail


def test_errata_table_rows(errata_checks):
    rows = errata.errata_table(errata_checks)
    assert len(rows) == len(errata.ERRATA) == 3
    for r in rows:
        assert {"equation", "printed", "corrected", "printed_holds", "corrected_holds"} <= set(r)
        assert r["printed_holds"] is False and r["corrected_holds"] is True
    assert "v_{q}^2 + v_{q}^2" in rows[0]["printed"]


# --------------------------------------------------------------------------- verify entry point
def _fake(name, holds, expect=True):
    return Check(name, r"a = b", holds, 0.0 if holds else 1.0, "d", expect)


def test_checks_table_lists_every_check():
    cs = [_fake("one", True), _fake("two", False, expect=False)]
    text = checks_table(cs)
    assert "one" in text and "two" in text and "fails" in text
    assert "0 unexpected" in text


@pytest.mark.parametrize("checks,rc", [
    ([_fake("a", True), _fake("typo", False, expect=False)], 0),
    ([_fake("a", False)], 1),                          # should hold, fails
    ([_fake("typo", True, expect=False)], 1),          # a non-identity that holds: checker broken
])
def test_verify_main_exit_code_and_json(monkeypatch, tmp_path, capsys, checks, rc):
    monkeypatch.setattr(symbolic, "run_all", lambda: checks)
    out = tmp_path / "checks.json"
    assert symbolic.verify_main(["--json", str(out)]) == rc
    data = json.loads(out.read_text())
    assert [d["name"] for d in data] == [c.name for c in checks]
    for d, c in zip(data, checks, strict=True):
        assert set(d) >= {"name", "statement", "holds", "max_residual", "expected"}
        assert d["expected"] == ("holds" if c.expect_holds else "fails")
        assert d["holds"] is c.holds
    assert checks[0].name in capsys.readouterr().out


def test_run_all_group_selection_has_unique_names():
    cs = symbolic.run_all(groups=["errata"])
    assert [c.name for c in cs] == [c.name for c in errata.errata_checks()]
    assert all(c.ok for c in cs)


# --------------------------------------------------------------------------- notebook
def test_notebook_executes(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors, errors
    latex = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
             if "text/latex" in o.get("data", {})]
    assert latex, "the walk-through renders its derivations as LaTeX"
    assert np.any(["errata" in c.source.lower() for c in nb.cells])
