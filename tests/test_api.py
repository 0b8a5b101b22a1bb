"""The Python API as a notebook user meets it.

* importing the package never changes the matplotlib backend, and the
  figure-writing code still writes PNG files on a machine without a display;
* a simulation result is indexed by signal name (python-control's
  ``NamedSignal``) and converts to a pandas data frame;
* a ``ClosedLoop`` answers the python-control system attributes of its
  interconnection (``input_labels``, ``nstates``, ...).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import control as ct
import numpy as np
import pytest

from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant
from etadesign.scenario import load_step_scenario
from etadesign.simulate import simulate

# Every module of both packages, imported by name (a new module is covered without editing this).
_IMPORT_ALL = """
import importlib, pkgutil
import blocks, etadesign
for pkg in (blocks, etadesign):
    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        importlib.import_module(m.name)
"""


def _run(code: str, env: dict[str, str]) -> str:
    """Run ``code`` in a fresh interpreter; its last stdout line."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout.strip().splitlines()[-1]


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("MPLBACKEND", "DISPLAY",
                                                             "WAYLAND_DISPLAY")}
    env.update(extra)
    return env


@pytest.mark.parametrize("how", ["environment", "use"])
def test_import_keeps_the_backend(how):
    # the backend chosen by the user, by MPLBACKEND or by matplotlib.use() before the import
    if how == "environment":
        env, pre = _env(MPLBACKEND="svg"), "import matplotlib\n"
    else:
        env, pre = _env(), "import matplotlib\nmatplotlib.use('pdf')\n"
    code = pre + "before = matplotlib.get_backend()\n" + _IMPORT_ALL + \
        "print(before, matplotlib.get_backend())\n"
    before, after = _run(code, env).split()
    assert before == ("svg" if how == "environment" else "pdf")
    assert after == before


def test_figures_are_written_without_a_display(tmp_path):
    # no DISPLAY and no MPLBACKEND: matplotlib falls back to Agg by itself and the
    # response figure is saved as a PNG
    code = f"""
    import numpy as np, control as ct, matplotlib
    from etadesign.report import plot_comparison
    t = np.linspace(0.0, 2.0, 201)
    names = ["v_h_mag", "omega_meas_h", "P", "omega_g", "i_mag", "mu_h"]
    y = np.vstack([1.0 + 0.01 * np.sin(t), 2 * np.pi * 60 + 0 * t, 1.6 + 0 * t,
                   1.0 + 0 * t, 1.6 + 0 * t, 0.1 * t])
    r = ct.TimeResponseData(t, y, output_labels=names, issiso=False, squeeze=False)
    fig = plot_comparison({{"eta": r}}, title="headless")
    fig.savefig({str(tmp_path / "f.png")!r})
    print(matplotlib.get_backend().lower())
    """
    # a configuration folder of its own, so that no user matplotlibrc names a backend
    assert _run(code, _env(MPLCONFIGDIR=str(tmp_path / "mpl"))) == "agg"
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def eta_run():
    cl = build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))
    return cl, simulate(cl, load_step_scenario(t_final=1.5))


def test_outputs_indexed_by_name(eta_run):
    cl, resp = eta_run
    assert isinstance(resp, ct.TimeResponseData)
    labels = list(resp.output_labels)
    for name in ("mu_h", "i_mag", "v_h_mag"):
        np.testing.assert_array_equal(resp.outputs[name], resp.outputs[labels.index(name)])
    # states and inputs too, under the interconnection's names
    s = cl.sys.state_labels[3]
    np.testing.assert_array_equal(resp.states[s], resp.states[3])
    assert resp.inputs["dG_load"][0] == 0.0 < resp.inputs["dG_load"][-1]   # the load step
    # mu_h is the integral of a magnitude: non-decreasing, zero at the start
    mu = resp.outputs["mu_h"]
    assert mu[0] == 0.0 and np.all(np.diff(mu) >= -1e-12) and mu[-1] > 0.0
    with pytest.raises((KeyError, ValueError)):
        resp.outputs["no_such_signal"]


def test_to_pandas(eta_run):
    pd = pytest.importorskip("pandas")
    _, resp = eta_run
    df = resp.to_pandas()
    assert isinstance(df, pd.DataFrame)
    assert len(df) == resp.time.size
    assert {"time", "mu_h", "dG_load"} <= set(df.columns)
    np.testing.assert_array_equal(df["time"].to_numpy(), resp.time)
    np.testing.assert_array_equal(df["mu_h"].to_numpy(), resp.outputs["mu_h"])
    # no signal lost to a name clash between inputs, outputs and states
    assert df.shape[1] == 1 + resp.ninputs + resp.noutputs + resp.nstates


def test_closed_loop_answers_the_system_attributes(eta_run):
    cl, _ = eta_run
    assert cl.input_labels == cl.sys.input_labels == ["dG_load", "dB_load"]
    assert cl.output_labels == cl.sys.output_labels
    assert cl.state_labels == cl.sys.state_labels
    assert (cl.nstates, cl.ninputs, cl.noutputs) == (cl.sys.nstates, cl.sys.ninputs,
                                                     cl.sys.noutputs)
    assert cl.nstates == cl.x0.size
    # the closed loop's own attributes come first
    assert callable(cl.outputs) and cl.outputs(cl.x0)["v_h_d"] == pytest.approx(
        cl.plant.operating_point.v_h.real, abs=1e-12)
    assert "input_labels" in dir(cl)
    with pytest.raises(AttributeError, match="no_such_attribute"):
        _ = cl.no_such_attribute
    r = repr(cl)
    assert len(r) < 300 and "eta" in r and f"{cl.nstates} states" in r
