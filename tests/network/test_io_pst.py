"""The PST data-file reader: the two accepted statements, refusals with file and line, the
mapping of PST rows to the Case and its dynamic records, and the shipped NPCC 140-bus file.

References: the statements of a small file written here (every value checked against the
text), PST's own conventions (``loadflow``/``mac_indx``/``exc_dc12``: bus types, MVA scaling,
machine model by its reactances, the saturation fit), the headers of ``datanp48.m`` (counts,
machine 8 on 1000 MVA) and the power-flow equations (mismatch at a voltage vector).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from etadesign.cases.builtin import builtin_path, case_format, load_case
from etadesign.network import solve_power_flow
from etadesign.network.io_pst import (
    NO_MACHINE,
    PstDynamicData,
    read_pst,
    read_pst_dynamic,
    read_pst_matrices,
)
from etadesign.network.ybus import build_ybus

SMALL = """\
% a three-bus PST file: two machines share bus 2
bus = [ ...
  1 1.04  0.0   0.    0.    0.    0.   0.  0.    1  99  -99;
  2 1.02  2.5  80.0  10.0  20.0  5.0   0.  0.10  2  50  -50;   % PV, two machines
  3 0.98 -3.0   0.    0.  150.0 40.0  0.5 0.     3   0    0];
bus(:,4:7) = bus(:,4:7)/100;   % MVA to pu
line = [1 2 0.01 0.10 0.20 0    0;
        2 3 0.00 0.05 0.   1.05 0 ;
        1 3, 0.02, 0.20, 0.10, 0, 0];
mac_con = [
 1 1 100 0 0.002 0    0.30 0 0    0 ...
           0    0    0 0    0 ...
          5.0  1.0   0 1 0 0 1 1;
 2 2 200 0.1 0.004 1.8 0.30 0 6.0 0 ...
           1.7 0.50 0 0.4 0 ...
          3.0 2.0  0 2 0 0 0.75 0.6;
 3 2 100 0.1 0 1.2 0.25 0 5.0 0 ...
           1.1 0.25 0 0.5 0 ...
          4.0 0 0 2 0 0 0.25 0.4];
exc_con = [1 2 0 50 0.05 0 0 5 -5 1.0 0.5 2 0.0016 3 1.73 0.08 1.0];
tg_con = [1 2 1 20 1.2 0.1 0.5 0 0 1];
tg_con = [];
"""


@pytest.fixture
def small(tmp_path: Path) -> Path:
    path = tmp_path / "small.m"
    path.write_text(SMALL)
    return path


@pytest.fixture(scope="module")
def npcc():
    return load_case("npcc140")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.m"
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- statements
def test_matrices_comments_continuations_scaling_and_reassignment(small):
    pm = read_pst_matrices(small)
    assert pm.matrices["bus"].shape == (3, 12)
    assert pm.matrices["bus"][1, 3:7].tolist() == pytest.approx([0.8, 0.1, 0.2, 0.05])
    assert pm.matrices["bus"][1, 8] == 0.10             # column 9 is not scaled
    assert pm.scalings == ("line 6: bus(:,4:7) / 100",)
    assert pm.matrices["line"][2].tolist() == [1, 3, 0.02, 0.20, 0.10, 0, 0]
    assert pm.matrices["mac_con"].shape == (3, 23)      # '...' rows joined
    assert pm.rows["mac_con"] == (11, 14, 17)
    assert pm.matrices["tg_con"].shape == (0, 0)
    (old, rows, line), = pm.superseded["tg_con"]
    assert old.shape == (1, 10) and rows == (21,) and line == 21


@pytest.mark.parametrize("text, line, words", [
    ("bus = [1 2 3];\nx = 2*bus;\n", 2, "not a matrix literal"),
    ("bus = [1 2 3];\ndisp(bus)\n", 2, "not a matrix literal"),
    ("bus = [1 pi 3];\n", 1, "'pi' of matrix 'bus' is not a number"),
    ("bus = [1 2 3;\n 4 5];\n", 2, "row 2 has 2 entries"),
    ("bus = [1 2 3;\n 4 5 6\n", 1, "not closed"),
    ("bus = [1 2 3];\nbus(:,2:4) = bus(:,2:4)/100;\n", 2, "outside the 3 columns"),
    ("bus = [1 2 3];\nbus(:,2:3) = bus(:,2:3)/0;\n", 2, "zero"),
    ("bus = [1 2 3];\nbus(:,2:3) = line(:,2:3)/10;\n", 2, "same columns of the same"),
    ("function d = f\nbus = [1 2 3];\n", 1, "not a matrix literal"),
    ("name = 'npcc';\n", 1, "not a matrix literal"),
    ("bus = [1 2 3] + 1;\n", 1, "text after the closing bracket"),
    ("bus = [1 [2] 3];\n", 1, "nested bracket"),
    ("bus = [1 Inf 3];\n", 1, "is not a number"),
])
def test_anything_else_is_refused_with_file_and_line(tmp_path, text, line, words):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as err:
        read_pst_matrices(path)
    msg = str(err.value)
    assert msg.startswith(f"bad.m, line {line}:"), msg
    assert words in msg, msg


def test_missing_file_and_missing_matrices(tmp_path):
    with pytest.raises(ValueError, match="field 'path'"):
        read_pst_matrices(tmp_path / "none.m")
    with pytest.raises(ValueError, match="'line = \\[ ... \\];' matrix"):
        read_pst(_write(tmp_path, "bus = [1 1.0 0 0 0 0 0 0 0 1];\n"))


# --------------------------------------------------------------------------- the Case
def test_small_file_maps_every_field(small):
    cf = read_pst(small)
    c = cf.case
    assert cf.format == "pst" and case_format(small) == "pst"
    assert [b.kind for b in c.buses] == ["slack", "pv", "pq"]
    assert [b.v_set for b in c.buses] == [1.04, 1.02, 0.98]        # PQ: the start value
    assert dict(cf.stored_va_deg) == {1: 0.0, 2: 2.5, 3: -3.0}
    loads = {(ld.bus, ld.p, ld.q) for ld in c.loads}
    assert loads == {(2, 0.2, 0.05), (3, 1.5, 0.4)}
    assert [(s.bus, s.g, s.b) for s in c.shunts] == [(2, 0.0, 0.10), (3, 0.5, 0.0)]
    b12, b23, b13 = c.branches
    assert (b12.r, b12.x, b12.b_half, b12.tap) == (0.01, 0.10, 0.10, 1.0)
    assert (b23.tap, b23.b_half) == (1.05, 0.0)
    assert (b13.x, b13.b_half) == (0.20, 0.05)
    names = [g.name for g in c.generators]
    assert names == ["G1", "G2_2", "G2_3"]
    assert dict(cf.units) == {"G1": (1, "1"), "G2_2": (2, "2"), "G2_3": (2, "3")}
    assert dict(cf.mbase_mva) == {"G1": 100.0, "G2_2": 200.0, "G2_3": 100.0}
    g2, g3 = c.generator("G2_2"), c.generator("G2_3")
    assert (g2.p, g3.p) == pytest.approx((0.6, 0.2))               # 0.8 pu x 0.75 / 0.25
    # Q shared by the reactive fractions 0.6 / 0.4 through the limits' proportion
    pf = solve_power_flow(c, tol=1e-12)
    q2, q3 = pf.gen_q["G2_2"], pf.gen_q["G2_3"]
    assert q2 / (q2 + q3) == pytest.approx(0.6, rel=1e-12)
    assert pf.vm_by_bus[2] == pytest.approx(1.02, abs=1e-12)


def test_bare_pv_bus_and_fixed_injection_at_a_pq_bus(tmp_path):
    text = SMALL.replace("3 0.98 -3.0   0.    0.", "3 0.98 -3.0  30.   12.")
    text = text.replace("1 2 0.01 0.10 0.20 0    0;",
                        "1 2 0.01 0.10 0.20 0    0;\n 3 4 0 0.1 0 0 0;")
    text = text.replace("0.5 0.     3   0    0];", "0.5 0.     3   0    0;\n"
                        " 4 1.01 0 25 0 0 0 0 0 2 9 -9];")
    cf = read_pst(_write(tmp_path, text))
    assert cf.units["G4"] == (4, NO_MACHINE) and cf.mbase_mva["G4"] == 0.0
    ld3 = [ld for ld in cf.case.loads if ld.bus == 3]
    assert [(ld.p, ld.q) for ld in ld3] == [pytest.approx((1.2, 0.28))]   # 1.5 - 0.3, 0.4 - 0.12
    assert any("bus 3" in n and "netted" in n for n in cf.notes)
    assert any("[4] have no machine" in n for n in cf.notes)


def test_case_refusals(tmp_path):
    with pytest.raises(ValueError, match=r"bad.m, line 14: machine 2, field 'frac_p' = 0.75; "
                                         r"accepted: active fractions .* add to 1"):
        read_pst(_write(tmp_path, SMALL.replace("0 0 0.75 0.6", "0 0 0.75 0.6 ")
                        .replace("0 0 0.25 0.4", "0 0 0.35 0.4")))
    with pytest.raises(ValueError, match=r"line 4: bus 2, field 'type' = 4.0"):
        read_pst(_write(tmp_path, SMALL.replace("0.10  2  50", "0.10  4  50")))
    with pytest.raises(ValueError, match=r"machine 3, field 'bus' = 3; accepted: a swing or PV"):
        read_pst(_write(tmp_path, SMALL.replace("4.0 0 0 2 0 0 0.25", "4.0 0 0 2 0 0 0.25")
                        .replace(" 3 2 100 0.1 0 1.2", " 3 3 100 0.1 0 1.2")
                        .replace("0.75 0.6", "1 1")))


# --------------------------------------------------------------------------- dynamic data
def test_dynamic_records_and_disabled_governors(small):
    cf = read_pst(small)
    d = read_pst_dynamic(small)
    assert isinstance(d, PstDynamicData)
    assert [(r.model, r.id) for r in d.records] == [("classical", "1"), ("two-axis", "2"),
                                                    ("two-axis", "3"), ("DC1", "2")]
    assert d.records[1].values["x_q_prime"] == 0.50 and d.records[1].values["mbase"] == 200
    assert [r.model for r in d.governor_data] == ["TG"]            # kept, though disabled
    assert d.governor_data[0].values["inv_R"] == 20
    by = d.check_against(cf)
    assert [r.model for r in by["G2_2"]] == ["two-axis", "DC1"]


def test_unsupported_dynamic_data(tmp_path):
    text = SMALL.replace("1 2 0 50 0.05", "2 2 0 50 0.05") + "pss_con = [1 2 3];\n"
    text = text.replace(" 3 2 100 0.1 0 1.2 0.25 0 5.0", " 3 2 100 0.1 0 1.2 0.25 0.2 5.0")
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as err:
        read_pst_dynamic(path)
    msg = str(err.value)
    for words in ("3 place(s)", "machine 3 is subtransient", "exciter type 2",
                  "matrix 'pss_con' (line 23) is not read", "unsupported='ignore'"):
        assert words in msg, msg
    d = read_pst_dynamic(path, unsupported="ignore")
    assert len(d.ignored) == 3 and [r.model for r in d.records] == ["classical", "two-axis"]


# --------------------------------------------------------------------------- datanp48.m
def test_npcc140_file_counts(npcc):
    cf, d = npcc.case_file, npcc.dynamic
    c = cf.case
    assert case_format(builtin_path("npcc140")) == "pst"
    assert (len(c.buses), len(c.branches), len(c.generators)) == (140, 233, 49)
    assert c.slack_bus.number == 78
    assert {m: len(d.of_model(m)) for m in ("two-axis", "classical", "DC1", "TG")} == \
        {"two-axis": 27, "classical": 21, "DC1": 24, "TG": 0}
    assert len(d.governor_data) == 24                    # tg_con data, then 'tg_con = [];'
    assert cf.mbase_mva["G26"] == 1000.0                 # machine 8
    assert cf.units["G46"] == (46, NO_MACHINE)           # PV bus 46 has no machine
    assert sum(1 for nm in cf.units if nm.startswith(("G23_", "G54_"))) == 4


def _mismatch(case, v: np.ndarray) -> np.ndarray:
    """Power mismatch S(v) - S_spec at PV (P) and PQ (P, Q) buses, pu."""
    ybus, _ = build_ybus(case)
    s = v * np.conj(ybus @ v)
    idx = case.bus_index
    spec = np.zeros(len(case.buses), complex)
    for ld in case.loads:
        spec[idx[ld.bus]] -= complex(ld.p, ld.q)
    for g in case.generators:
        spec[idx[g.bus]] += g.p
    d = s - spec
    kind = np.array([b.kind for b in case.buses])
    return np.where(kind == "slack", 0, np.abs(d.real)) + np.where(kind == "pq", np.abs(d.imag), 0)


def test_npcc140_power_flow_and_the_stored_voltages(npcc):
    """The Newton solution solves the network to 1e-10 pu; the file's stored voltages are
    PST's load-flow start values, not a solution of its data: at them buses 134 and 66 are
    off by 49 and 40 pu (line 134-66, x = 0.0114 pu, across the stored 30.6 deg).  Agreement
    therefore is only at the regulated buses (exact), within 0.19 pu / 15.1 deg elsewhere."""
    cf = npcc.case_file
    c = cf.case
    pf = solve_power_flow(c, tol=1e-10)
    nb = c.bus_numbers
    v_sol = np.array([pf.voltage(n) for n in nb])
    v_file = np.array([cf.stored_vm[n] * np.exp(1j * math.radians(cf.stored_va_deg[n]))
                       for n in nb])
    assert _mismatch(c, v_sol).max() < 1e-9
    bad = _mismatch(c, v_file)
    assert {nb[k] for k in np.argsort(bad)[-2:]} == {66, 134} and bad.max() > 40
    for b in c.buses:
        if b.kind != "pq":
            assert pf.vm_by_bus[b.number] == pytest.approx(cf.stored_vm[b.number], abs=1e-12)
    dv = max(abs(pf.vm_by_bus[n] - cf.stored_vm[n]) for n in nb)
    da = max(abs(pf.va_deg_by_bus[n] - cf.stored_va_deg[n]) for n in nb)
    assert 0.17 < dv < 0.19 and 14.9 < da < 15.1
