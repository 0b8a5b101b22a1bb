"""The toolkit against ANDES 2.0.0 on the same PSS/E files, from stored ANDES trajectories.

``tests/data/andes/andes_<case>_<event>.npz`` hold ANDES's machine speeds and bus voltages
(float32 on the grid ``t = 0.01 + 0.04 k`` s, generator buses and faulted buses) and its power
flow, written by ``benchmarks/bench_andes.py --reference`` (each file's ``meta`` records ANDES's
version and settings, the command and the SHA-256 of both input files).  The input files are
ANDES's own (``andes/cases``: GPL-3.0, not shipped here): set ``ETADESIGN_ANDES_CASES`` to that
folder of an ANDES installation.  Without a reference file or the case files the tests skip;
a case file whose SHA-256 differs from the reference's is an error.

Tolerances (max |difference| over the stored samples; the measured values beside them, the
causes in the README's "Validation against ANDES"):

* power flow, toolkit vs ANDES on the same RAW file: 1e-6 pu, 1e-4 deg;
* trajectories: per case and event in ``TOLERANCE``.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

REF = Path(__file__).resolve().parents[1] / "data" / "andes"
BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_andes.py"
REFERENCES = sorted(p.stem for p in REF.glob("andes_*.npz"))

#: (speed tolerance pu, voltage tolerance pu after the last event, voltage tolerance pu
#: during a fault) per reference.  The differences come from ANDES's trapezoidal rule at its
#: 1/240 s step (halving ANDES's step from 1/120 s divides them by about 2.5-3) beside the
#: toolkit's LSODA at rtol 1e-6.
TOLERANCE = {
    # measured: 1.85e-6 pu (G3, 1.01 s; swings of 3.6e-3 pu), 3.0e-5 pu (bus 3, 1.13 s),
    # 1.15e-4 pu (bus 3, 1.01 s)
    "andes_kundur_fault": (5e-6, 1e-4, 1e-3),
    # GENCLS + TGOV1, G4 (700 MW) trips: measured 2.4e-6 pu (G3, 9.25 s; swings of 8.5e-3
    # pu), 2.7e-5 pu (bus 4, 8.61 s)
    "andes_kundur-gencls_trip": (1e-5, 1e-4, None),
    # NPCC 140-bus (GENROU, GENCLS, IEEEX1 with 14 self-excited fields on the falling branch,
    # TGOV1), G21 trips: measured 1.5e-5 pu (G23_2, 1.73 s; swings of 1.8e-3 pu), 6.9e-5 pu
    # (bus 23, 2.01 s)
    "andes_npcc_trip": (5e-5, 2e-4, None),
    # the fault at bus 30 (x = 0.05 pu, 100 ms): 1.9e-5 pu (G23_2, 2.01 s; swings of 2.6e-3
    # pu), 1.04e-4 pu (bus 23, 1.21 s) after clearing, the same during the fault
    "andes_npcc_fault": (5e-5, 3e-4, 3e-4),
}


def _bench():
    spec = importlib.util.spec_from_file_location("bench_andes", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _reference(name: str) -> tuple[dict, dict]:
    with np.load(REF / f"{name}.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads(str(arrays.pop("meta")))


def _case_files(name: str, meta: dict, tmp_path: Path) -> tuple[str, str]:
    """The reference's input files from ``ETADESIGN_ANDES_CASES``, checked by SHA-256."""
    root = os.environ.get("ETADESIGN_ANDES_CASES")
    if not root:
        pytest.skip("ETADESIGN_ANDES_CASES (ANDES's andes/cases folder) is not set")
    bench = _bench()
    case = name.removeprefix("andes_").rsplit("_", 1)[0]
    try:
        raw, dyr = bench.case_pair(Path(root), case, tmp_path)
    except FileNotFoundError as err:
        pytest.skip(f"{err.filename} not found under ETADESIGN_ANDES_CASES")
    for which, path in (("raw", raw), ("dyr", dyr)):
        if not Path(path).exists():
            pytest.skip(f"{path} not found under ETADESIGN_ANDES_CASES")
        assert bench._sha256(path) == meta["files"][which]["sha256"], \
            f"{path} is not the file the reference was computed from"
    return raw, dyr


pytestmark = pytest.mark.skipif(not REFERENCES, reason="no stored ANDES reference")


@pytest.mark.parametrize("name", REFERENCES)
def test_reference_is_compact_and_says_how_it_was_made(name):
    arrays, meta = _reference(name)
    assert meta["andes_version"] == "2.0.0"
    assert meta["command"].startswith("python benchmarks/bench_andes.py")
    assert meta["settings"]["method"] == "trapezoid" and meta["settings"]["fixt"] == 1
    n_t = arrays["t"].size
    assert arrays["omega_dev"].shape == (arrays["machines"].size, n_t)
    assert arrays["v"].shape == (arrays["buses"].size, n_t)
    assert (REF / f"{name}.npz").stat().st_size < 300_000


@pytest.mark.parametrize("name", REFERENCES)
def test_power_flow_agrees_with_andes_and_the_stored_solution(name, tmp_path):
    """The toolkit's Newton power flow of the RAW file against ANDES's (same file)."""
    from etadesign.network import read_raw, solve_power_flow

    arrays, meta = _reference(name)
    raw, _ = _case_files(name, meta, tmp_path)
    cf = read_raw(raw)
    pf = solve_power_flow(cf.case, tol=1e-12)
    idx = {b.number: k for k, b in enumerate(cf.case.buses)}
    k = [idx[int(b)] for b in arrays["pf_bus"]]
    vm, va = np.abs(np.asarray(pf.v))[k], np.degrees(np.angle(np.asarray(pf.v)))[k]
    assert np.max(np.abs(vm - arrays["pf_vm"])) < 1e-6
    assert np.max(np.abs(va - arrays["pf_va_deg"])) < 1e-4
    stored_vm = np.array([cf.stored_vm[int(b)] for b in arrays["pf_bus"]])
    # both solutions against the file's stored voltages: its 4-5 digit rounding
    assert np.max(np.abs(vm - stored_vm)) < 2e-5
    assert np.max(np.abs(arrays["pf_vm"] - stored_vm)) < 2e-5


@pytest.mark.slow
@pytest.mark.parametrize("name", REFERENCES)
def test_trajectories_agree_with_andes(name, tmp_path):
    """Machine speeds and bus voltages of the toolkit's run of the same files and events
    against ANDES's, on the reference's grid (the toolkit's output interpolated linearly)."""
    if name not in TOLERANCE:
        pytest.skip(f"no tolerance stated for {name}")
    tol_w, tol_v, tol_v_fault = TOLERANCE[name]
    arrays, meta = _reference(name)
    raw, dyr = _case_files(name, meta, tmp_path)
    bench = _bench()
    _, cl, lc = bench.toolkit_closed_loop(raw, dyr)
    tk = bench.toolkit_trajectories(cl, lc, meta["events"], meta["tf_s"])
    assert tk["status"] == "normal"
    t = np.asarray(tk["t"])
    keep = np.r_[np.diff(t) > 0, True]
    grid = arrays["t"]

    def on_grid(y):
        return np.interp(grid, t[keep], np.asarray(y)[keep])

    d_w = np.array([np.abs(on_grid(tk["omega"][str(g)]) - 1.0 - arrays["omega_dev"][i])
                    for i, g in enumerate(arrays["machines"])])
    d_v = np.array([np.abs(on_grid(tk["v"][str(int(b))]) - arrays["v"][i])
                    for i, b in enumerate(arrays["buses"])])
    assert d_w.max() < tol_w
    t_last = max(float(kv.split("=")[1]) for e in meta["events"]
                 for kv in e.split(":")[1].split(",") if kv.split("=")[0] in ("t", "clear"))
    assert d_v[:, grid > t_last].max() < tol_v
    if tol_v_fault is not None:
        assert d_v.max() < tol_v_fault
