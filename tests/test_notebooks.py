"""The design notebooks execute, show their figures and end with a computed conclusion.

Each notebook runs in a fresh kernel with the kernel's own matplotlib backend
(inline): a code cell that draws a figure must carry an image output, and the
last code cell must print a line starting with ``Conclusion:`` whose numbers
come from the notebook's results (at least one of them is not written in the
cell's source).
"""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))

# A cell that draws: the toolkit's plot functions, pyplot, or a displayed image file.
_DRAWS = re.compile(r"\bplot_\w+\(|\bplt\.(subplots|figure|plot)\(|\bImage\(")
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def _text(output) -> str:
    if output.get("output_type") == "stream":
        return output.get("text", "")
    return output.get("data", {}).get("text/plain", "")


@pytest.mark.notebook
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path, monkeypatch):
    # the kernel picks its own (inline) backend; one BLAS thread: the matrices are small and
    # threads that spin on a shared 2-core machine cost far more than they gain
    monkeypatch.delenv("MPLBACKEND", raising=False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    errors = [o for c in code for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors

    # every cell that draws shows its figure
    blind = [i for i, c in enumerate(code) if _DRAWS.search(c.source)
             and not any("image/png" in o.get("data", {}) for o in c.get("outputs", []))]
    assert not blind, f"code cells {blind} draw but show no image"

    # the last code cell prints a conclusion computed from the notebook's numbers
    last = code[-1]
    lines = [ln for o in last.get("outputs", []) for ln in _text(o).splitlines()]
    conclusion = [ln for ln in lines if ln.startswith("Conclusion:")]
    assert conclusion, "the last code cell prints no 'Conclusion:' line"
    numbers = _NUMBER.findall(" ".join(conclusion))
    assert numbers, f"the conclusion quotes no number: {conclusion}"
    assert any(n not in last.source for n in numbers), \
        f"every number of the conclusion is written in its cell: {conclusion}"
