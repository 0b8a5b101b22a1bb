"""Case-file readers: PSS/E RAW, PSS/E DYR and MATPOWER into the one validated Case."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from etadesign.cases import builtin_path
from etadesign.network import build_ybus, solve_power_flow
from etadesign.network.io_dyr import DYR_MODELS, read_dyr
from etadesign.network.io_matpower import read_matpower
from etadesign.network.io_psse import read_raw, split_record
from etadesign.network.ybus import branch_admittances

CASE39 = builtin_path("ieee39")
#: NPCC 140-bus files (not shipped, see etadesign/cases/data/README.md): a local folder holding
#: npcc.raw and npcc_full.dyr (e.g. andes/cases/npcc of an ANDES installation), if any.
NPCC_DIR = Path(os.environ["ETADESIGN_NPCC_DIR"]) if os.environ.get("ETADESIGN_NPCC_DIR") \
    else None

# A small RAW v33 file exercising every record the reader converts. SBASE = 50 MVA.
RAW33 = """\
0,   50.00, 33, 0, 1, 50.00     / PSS(R)E 33 RAW test
SMALL TEST CASE
SECOND TITLE LINE
     1,'SLACK       ', 230.0000,3,   1,   1,   1,1.02000,   0.0000,1.1,0.9,1.1,0.9
     2,'LOAD        ', 230.0000,1,   1,   1,   1,1.00000,  -2.0000,1.1,0.9,1.1,0.9
     3,'GEN         ',  20.0000,2,   1,   1,   1,1.01000,   1.0000,1.1,0.9,1.1,0.9
     4,'TAP2        ', 115.0000,1,   1,   1,   1,1.00000,  -3.0000,1.1,0.9,1.1,0.9
     5,'TAP3        ',  69.0000,1,   1,   1,   1,1.00000,  -3.0000,1.1,0.9,1.1,0.9
     6,'ISOLATED    ',  69.0000,4,   1,   1,   1,1.00000,   0.0000,1.1,0.9,1.1,0.9
0 / END OF BUS DATA, BEGIN LOAD DATA
     2,'1 ',1,   1,   1,    40.000,    10.000,     0.000,     0.000,     5.000,    -2.500,   1,1,0
     4,'1 ',1,   1,   1,    20.000,     5.000,     0.000,     0.000,     0.000,     0.000,   1,1,0
     4,'2 ',0,   1,   1,    99.000,    99.000,     0.000,     0.000,     0.000,     0.000,   1,1,0
0 / END OF LOAD DATA, BEGIN FIXED SHUNT DATA
     2,'1 ',1,     1.000,    15.000
0 / END OF FIXED SHUNT DATA, BEGIN GENERATOR DATA
 3,'1 ', 30.000, 5.0, 40.0, -40.0,1.01000, 0, 100.0, 0, 0.2, 0, 0, 1,1,100, 60, 0,1,1
 3,'2 ', 10.000, 2.0, 20.0, -20.0,1.01000, 0, 100.0, 0, 0.2, 0, 0, 1,1,100, 60, 0,1,1
 1,'1 ', 0.000, 0.0, 999.0, -999.0,1.02000, 0, 100.0, 0, 0.2, 0, 0, 1,1,100, 999, 0,1,1
0 / END OF GENERATOR DATA, BEGIN BRANCH DATA
     1,      2,'1 ', 0.01, 0.10, 0.20, 0, 0, 0, 0.01, 0.02, 0.0, 0.03,1,1, 0, 1,1
     1,      2,'2 ', 0.02, 0.20, 0.00, 0, 0, 0, 0.00, 0.00, 0.0, 0.00,0,1, 0, 1,1
0 / END OF BRANCH DATA, BEGIN TRANSFORMER DATA
     3,     2,     0,'1 ',1,1,1, 0.00000E+0, 0.00000E+0,2,'CW1 CZ1     ',1,   1,1.0000
 0.00200, 0.04000,   100.00
1.05000,0.000,0.000,0.00,0.00,0.00,0,0,1.10000,0.90000,1.10000,0.90000,33,0,0.00000,0.00000,0.000
0.98000,   0.000
     2,     4,     0,'1 ',2,2,1, 0.00000E+0, 0.00000E+0,2,'CW2 CZ2     ',1,   1,1.0000
 0.00400, 0.10000,   100.00
235.750,230.000,3.000,0.00,0.00,0.00,0,0,1.10000,0.90000,1.10000,0.90000,33,0,0.00000,0.00000,0.000
113.000, 115.000
     4,     5,     0,'1 ',3,3,1, 0.00100E+0,-0.00500E+0,2,'CW3 CZ3     ',1,   1,1.0000
 30000.0, 0.08000,    40.00
1.02000,120.000,0.000,0.00,0.00,0.00,0,0,1.10000,0.90000,1.10000,0.90000,33,0,0.00000,0.00000,0.000
1.01000,  69.000
0 / END OF TRANSFORMER DATA, BEGIN AREA DATA
   1,     0,     0.000,    10.000,'AREA1       '
0 / END OF AREA DATA, BEGIN TWO-TERMINAL DC DATA
0 / END OF TWO-TERMINAL DC DATA, BEGIN VSC DC LINE DATA
0 / END OF VSC DC LINE DATA, BEGIN IMPEDANCE CORRECTION DATA
0 / END OF IMPEDANCE CORRECTION DATA, BEGIN MULTI-TERMINAL DC DATA
0 / END OF MULTI-TERMINAL DC DATA, BEGIN MULTI-SECTION LINE DATA
0 / END OF MULTI-SECTION LINE DATA, BEGIN ZONE DATA
   1,'ZONE1       '
0 / END OF ZONE DATA, BEGIN INTER-AREA TRANSFER DATA
0 / END OF INTER-AREA TRANSFER DATA, BEGIN OWNER DATA
0 / END OF OWNER DATA, BEGIN FACTS DEVICE DATA
0 / END OF FACTS DEVICE DATA, BEGIN SWITCHED SHUNT DATA
     5,1,0,1,1.05,0.95,0,100.0,'            ',  10.00, 1, 10.0
0 / END OF SWITCHED SHUNT DATA, BEGIN GNE DATA
0 / END OF GNE DATA, BEGIN INDUCTION MACHINE DATA
0 / END OF INDUCTION MACHINE DATA
Q
"""


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture
def raw33(tmp_path):
    return read_raw(_write(tmp_path, "small.raw", RAW33))


def _two_port(t1: complex, t2: complex, z: complex) -> np.ndarray:
    """PSS/E's two-winding model bus I --[t1:1]-- z --[1:t2]-- bus J, derived directly:
    internal voltages v_I/t1, v_J/t2; the ideal windings conserve power, so the current into
    the transformer at I is (1/t1*) times the series current."""
    y = 1.0 / z
    return np.array([[y / (t1 * np.conj(t1)), -y / (np.conj(t1) * t2)],
                     [-y / (np.conj(t2) * t1), y / (t2 * np.conj(t2))]])


def _branch_matrix(case, k: int) -> np.ndarray:
    ba = branch_admittances(case)
    return np.array([[ba.yff[k], ba.yft[k]], [ba.ytf[k], ba.ytt[k]]])


# --------------------------------------------------------------------------- RAW
def test_raw_counts_and_per_unit(raw33):
    c = raw33.case
    assert raw33.format == "psse-raw-33"
    assert c.base_mva == 50.0 and c.f_hz == 50.0 and c.name == "SMALL TEST CASE"
    assert [b.number for b in c.buses] == [1, 2, 3, 4, 5]           # IDE 4 left out
    assert [b.kind for b in c.buses] == ["slack", "pq", "pv", "pq", "pq"]
    assert len(c.branches) == 4                                     # ST 0 branch left out
    assert len(c.loads) == 2                                        # STATUS 0 load left out
    assert c.loads[0].p == pytest.approx(40 / 50) and c.loads[0].q == pytest.approx(10 / 50)
    names = [g.name for g in c.generators]
    assert names == ["G3_1", "G3_2", "G1"]                          # two units at bus 3
    assert raw33.units["G3_2"] == (3, "2")
    g = c.generator("G3_1")
    assert (g.p, g.q_min, g.q_max, g.v_set) == pytest.approx((0.6, -0.8, 0.8, 1.01))
    assert raw33.stored_vm[2] == 1.0 and raw33.stored_va_deg[3] == 1.0
    assert raw33.mbase_mva["G3_1"] == 100.0
    assert any("out of service" in n for n in raw33.notes)


def test_raw_shunts(raw33):
    """Fixed shunt (GL + jBL), the load's constant-admittance part (YP + jYQ), the line-end
    shunts (GI + jBI, GJ + jBJ) and the switched shunt at BINIT: each y/SBASE at its bus."""
    by_bus: dict[int, complex] = {}
    for s in raw33.case.shunts:
        by_bus[s.bus] = by_bus.get(s.bus, 0) + complex(s.g, s.b)
    assert by_bus[2] == pytest.approx((1 + 15j) / 50 + (5 - 2.5j) / 50 + 0.03j)
    assert by_bus[1] == pytest.approx(0.01 + 0.02j)
    assert by_bus[5] == pytest.approx(10j / 50)
    # and they enter Ybus's diagonal: Ybus with the shunts minus Ybus without
    from dataclasses import replace
    y1, idx = build_ybus(raw33.case)
    y0, _ = build_ybus(replace(raw33.case, shunts=()))
    d = (y1 - y0).toarray()
    assert np.count_nonzero(d - np.diag(np.diag(d))) == 0
    assert d[idx[2], idx[2]] == pytest.approx(by_bus[2])


def test_raw_transformer_codes(raw33):
    """Each transformer's π model equals the two-port of PSS/E's model derived directly."""
    c = raw33.case
    kv = {1: 230.0, 2: 230.0, 3: 20.0, 4: 115.0, 5: 69.0}
    sb, names = 50.0, [b.name for b in c.branches]
    # CW = 1, CZ = 1: ratios in pu, impedance on SBASE
    k = names.index("3-2#1")
    np.testing.assert_allclose(_branch_matrix(c, k), _two_port(1.05, 0.98, 0.002 + 0.04j),
                               rtol=1e-12)
    br = c.branches[k]
    assert br.tap == pytest.approx(1.05 / 0.98)
    assert complex(br.r, br.x) == pytest.approx((0.002 + 0.04j) * 0.98**2)
    # CW = 2 (kV), CZ = 2 (pu on SBASE1-2 = 100 MVA and NOMV1 = bus base), ANG1 = 3 deg
    k = names.index("2-4#1")
    t1 = 235.75 / kv[2] * np.exp(3j * np.pi / 180)
    t2 = 113.0 / kv[4]
    z = (0.004 + 0.1j) * sb / 100.0
    np.testing.assert_allclose(_branch_matrix(c, k), _two_port(t1, t2, z), rtol=1e-12)
    assert c.branches[k].phase_deg == 3.0
    # CW = 3 (pu of NOMV), CZ = 3 (load loss W, |Z| pu on SBASE1-2 = 40 MVA, NOMV1 = 120 kV)
    k = names.index("4-5#1")
    t1 = 1.02 * 120.0 / kv[4]
    t2 = 1.01 * 69.0 / kv[5]
    r_w = 30000.0 / (1e6 * 40.0)
    z = complex(r_w, math.sqrt(0.08**2 - r_w**2)) * (sb / 40.0) * (120.0 / kv[4]) ** 2
    np.testing.assert_allclose(_branch_matrix(c, k), _two_port(t1, t2, z), rtol=1e-12)
    # the magnetising admittance (CM = 1) is a shunt at the winding-1 bus
    mag = [s for s in c.shunts if s.name.startswith("magnetising")]
    assert [(s.bus, s.g, s.b) for s in mag] == [(4, 0.001, -0.005)]


def test_raw_power_flow_solves_with_two_units(raw33):
    res = solve_power_flow(raw33.flat_start())
    # both units at bus 3 hold their own P; Q shared by their Q ranges (80 : 40 Mvar)
    assert res.gen_p["G3_1"] == pytest.approx(0.6) and res.gen_p["G3_2"] == pytest.approx(0.2)
    q1, q2 = res.gen_q["G3_1"], res.gen_q["G3_2"]
    assert q1 + q2 == pytest.approx(res.s_bus[res.bus_index[3]].imag, abs=1e-12)
    assert (q1 + 0.8) / 1.6 == pytest.approx((q2 + 0.4) / 0.8, abs=1e-12)


def test_split_record():
    assert split_record("  1,'MILL, PT', 345.0,1,,  2 / comment") == \
        ["1", "MILL, PT", "345.0", "1", None, "2"]
    assert split_record("21 'GENROU' 1  5.7 0.03 /x") == ["21", "GENROU", "1", "5.7", "0.03"]


@pytest.mark.parametrize("old, new, words", [
    ("     2,'LOAD        ', 230.0000,1,   1,   1,   1,1.00000",
     "     2,'LOAD        ', 230.0000,1,   1,   1,   1,1.0x000", ["small.raw", "line 5", "'VM'",
                                                                "'1.0x000'"]),
    ("     4,     5,     0,'1 ',3,3,1", "     4,     5,     1,'1 ',3,3,1",
     ["small.raw", "line 32", "'K'", "three-winding transformer 4-5-1"]),
    ("     2,'1 ',1,   1,   1,    40.000,    10.000,     0.000",
     "     2,'1 ',1,   1,   1,    40.000,    10.000,     3.000", ["line 11", "'IP'",
                                                                 "constant-current"]),
    ("0,   50.00, 33,", "0,   50.00, 30,", ["line 1", "'REV'", "[32, 33]"]),
    (" 3,'1 ', 30.000, 5.0, 40.0, -40.0,1.01000, 0,",
     " 3,'1 ', 30.000, 5.0, 40.0, -40.0,1.01000, 2,",
     ["line 17", "'IREG'", "remote voltage regulation"]),
])
def test_raw_malformed(tmp_path, old, new, words):
    text = RAW33.replace(old, new, 1)
    assert text != RAW33
    p = _write(tmp_path, "small.raw", text)
    with pytest.raises(ValueError) as exc:
        read_raw(p)
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_raw_refuses_dc_line_section(tmp_path):
    text = RAW33.replace("0 / END OF AREA DATA, BEGIN TWO-TERMINAL DC DATA\n",
                         "0 / END OF AREA DATA, BEGIN TWO-TERMINAL DC DATA\n'DC1', 1, 5\n")
    with pytest.raises(ValueError, match=r"line \d+: two-terminal dc line data, field "
                                         r"'two-terminal dc line'"):
        read_raw(_write(tmp_path, "dc.raw", text))


# --------------------------------------------------------------------------- MATPOWER
def test_matpower_ieee39_counts_and_stored_solution():
    cf = read_matpower(CASE39)
    c = cf.case
    assert (len(c.buses), len(c.branches), len(c.loads), len(c.generators)) == (39, 46, 21, 10)
    assert c.slack_bus.number == 31 and c.base_mva == 100.0
    assert c.generator("G39").p == pytest.approx(10.0)             # Pg 1000 MW / 100 MVA
    assert c.generator("G34").q_max == pytest.approx(1.67)
    assert set(cf.mbase_mva.values()) == {100.0}
    br = next(b for b in c.branches if (b.from_bus, b.to_bus) == (12, 11))
    assert (br.tap, br.r, br.x, br.b_half) == (1.006, 0.0016, 0.0435, 0.0)
    line = next(b for b in c.branches if (b.from_bus, b.to_bus) == (1, 2))
    assert (line.tap, line.b_half) == (1.0, pytest.approx(0.6987 / 2))


@pytest.mark.parametrize("flat", [False, True])
def test_matpower_ieee39_power_flow_matches_stored(flat):
    """MATPOWER's stored solution of case39 (Vm to 1e-7 pu, Va to 1e-6 deg in the file):
    within 1e-6 pu and 1e-5 deg, from the stored start or a flat start."""
    cf = read_matpower(CASE39)
    res = solve_power_flow(cf.flat_start() if flat else cf.case)
    for n in cf.stored_vm:
        assert res.vm_by_bus[n] == pytest.approx(cf.stored_vm[n], abs=1e-6)
        assert res.va_deg_by_bus[n] == pytest.approx(cf.stored_va_deg[n], abs=1e-5)
    # the file's generator outputs (MW, Mvar)
    assert res.gen_p["G31"] * 100 == pytest.approx(677.871, abs=1e-3)
    assert res.gen_q["G37"] * 100 == pytest.approx(-1.36945, abs=1e-3)


MPC = """function mpc = t3
mpc.version = '2';
mpc.baseMVA = 100;
%% bus data
mpc.bus = [
	1	3	0	0	0	0	1	1.0	0	230	1	1.1	0.9;
	2	1	50	20	10	30	1	1.0	0	230	1	1.1	0.9;  % a shunt at bus 2
	3	2	0	0	0	0	1	1.0	0	230	1	1.1	0.9
];
mpc.gen = [
	1	0	0	100	-100	1.0	100	1	200	0;
	3	40	0	100	-100	1.01	100	1	200	0;
];
mpc.branch = [
	1, 2, 0.01, 0.1, 0.02, 0, 0, 0, 0, 0, 1, -360, 360;
	2	3	0.01	0.1	0.02	0	0	0	0.95	2	1	-360	360;
];
mpc.bus_name = {
	'A';
	'B';
};
"""


def test_matpower_shunt_and_tap(tmp_path):
    cf = read_matpower(_write(tmp_path, "t3.m", MPC))
    (sh,) = cf.case.shunts
    assert (sh.bus, sh.g, sh.b) == (2, 0.1, 0.3)
    br = cf.case.branches[1]
    assert (br.tap, br.phase_deg, br.b_half) == (0.95, 2.0, 0.01)
    assert cf.case.loads[0].p == 0.5


@pytest.mark.parametrize("old, new, words", [
    ("	2	1	50	20", "	2	1	5O	20", ["t3.m", "line 7", "'Pd'", "'5O'"]),
    ("mpc.baseMVA = 100;", "mpc.baseMVA = system('rm x');", ["line 3", "'mpc.baseMVA'"]),
    ("	3	2	0	0	0	0	1	1.0	0	230	1	1.1	0.9\n",
     "	3	2	0	0	0	0	1	1.0\n", ["line 8", "'Va'", "at least 10 columns"]),
    ("mpc.version = '2';", "mpc.version = '1';", ["line 2", "'mpc.version'"]),
    ("	2	3	0.01", "	2	4	0.01", ["line 16", "'tbus'", "4"]),
])
def test_matpower_malformed(tmp_path, old, new, words):
    text = MPC.replace(old, new, 1)
    assert text != MPC
    with pytest.raises(ValueError) as exc:
        read_matpower(_write(tmp_path, "t3.m", text))
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_matpower_unclosed_matrix(tmp_path):
    with pytest.raises(ValueError, match=r"t3.m, line 5: field 'mpc.bus'"):
        read_matpower(_write(tmp_path, "t3.m", MPC.split("mpc.gen")[0].replace("];", "")))


# --------------------------------------------------------------------------- RAW vs MATPOWER
def _raw_from_case39() -> str:
    """case39 written as RAW v33 with its transformers in codes CW = 2 (kV) and CZ = 2 (pu on a
    50 MVA winding base), so the reader's conversions must undo them."""
    cf = read_matpower(CASE39)
    c = cf.case
    out = ["0, 100.0, 33, 0, 1, 60.0 / case39 as RAW", "CASE39", ""]
    ide = {"slack": 3, "pv": 2, "pq": 1}
    for b in c.buses:
        out.append(f"{b.number},'B{b.number}',{b.base_kv},{ide[b.kind]},1,1,1,"
                   f"{cf.stored_vm[b.number]!r},{cf.stored_va_deg[b.number]!r}")
    out.append("0 / END OF BUS DATA")
    for ld in c.loads:
        out.append(f"{ld.bus},'1',1,1,1,{ld.p * 100!r},{ld.q * 100!r},0,0,0,0,1,1,0")
    out.append("0 / END OF LOAD DATA")
    out.append("0 / END OF FIXED SHUNT DATA")
    for g in c.generators:
        out.append(f"{g.bus},'1',{g.p * 100!r},0,{g.q_max * 100!r},{g.q_min * 100!r},"
                   f"{g.v_set!r},0,100,0,1,0,0,1,1,100,9999,-9999")
    out.append("0 / END OF GENERATOR DATA")
    xf = []
    for k, br in enumerate(c.branches):
        if br.tap == 1.0 and br.b_half != 0.0:
            out.append(f"{br.from_bus},{br.to_bus},'{k}',{br.r!r},{br.x!r},{2 * br.b_half!r},"
                       "0,0,0,0,0,0,0,1")
        else:
            xf.append((k, br))
    out.append("0 / END OF BRANCH DATA")
    for k, br in xf:
        kv_f, kv_t = c.bus(br.from_bus).base_kv, c.bus(br.to_bus).base_kv
        out += [f"{br.from_bus},{br.to_bus},0,'{k}',2,2,1,0,0,2,'T',1",
                f"{br.r * 0.5!r},{br.x * 0.5!r},50.0",
                f"{br.tap * kv_f!r},0,{br.phase_deg!r},0,0,0,0,0,1.1,0.9,1.1,0.9,33,0,0,0",
                f"{kv_t!r},0"]
    out.append("0 / END OF TRANSFORMER DATA")
    out.append("Q")
    return "\n".join(out) + "\n"


def test_raw_and_matpower_readers_agree_on_ieee39(tmp_path):
    m = read_matpower(CASE39)
    r = read_raw(_write(tmp_path, "case39.raw", _raw_from_case39()))
    y_m, _ = build_ybus(m.case)
    y_r, _ = build_ybus(r.case)
    assert abs(y_m - y_r).max() < 1e-9 * abs(y_m).max()
    res = solve_power_flow(r.flat_start())
    for n in m.stored_vm:
        assert res.vm_by_bus[n] == pytest.approx(m.stored_vm[n], abs=1e-6)
        assert res.va_deg_by_bus[n] == pytest.approx(m.stored_va_deg[n], abs=1e-5)


# --------------------------------------------------------------------------- DYR
DYR = """\
  3 'GENROU' 1   6.0  0.05  0.9  0.06  4.0  0.0  1.8  1.7  0.3
       0.55  0.25  0.2  0.1  0.4 /
  3 'IEEEX1' 1   0.0 50.0 0.06 0.0 0.0 1.0 -1.0 -0.02 0.5 0.08 1.0 0.0 2.0 0.0016 3.0 1.73 /
  3 'TGOV1'  1   0.05 0.5 1.0 0.3 6.0 6.0 0.0 / comment
  3 'GENCLS' 2   5.0 0.0 /
  3 'SEXS'   2   0.1 10.0 100.0 0.05 0.0 4.0 /
  3 'IEEET1' 2   0.0 400 0.04 7.3 -7.3 1.0 0.8 0.03 1.0 0 2.47 0.035 3.5 0.47 /
  3 'IEEEG1' 2   0 0 20 0 0 0.1 1 -1 1 0 0.3 0.3 0 7 0.4 0 0.6 0 0 0 0 0 /
  1 'GENSAL' 1   5.0 0.05 0.1 3.0 0.0 1.0 0.6 0.3 0.2 0.15 0.1 0.3 /
"""


def test_dyr_every_model_by_name(tmp_path):
    d = read_dyr(_write(tmp_path, "t.dyr", DYR))
    assert [r.model for r in d] == ["GENROU", "IEEEX1", "TGOV1", "GENCLS", "SEXS", "IEEET1",
                                    "IEEEG1", "GENSAL"]
    for r in d:
        assert tuple(r.params()) == DYR_MODELS[r.model]
    g = d.records[0]
    assert (g.bus, g.id, g.line, g.tpdo, g.h, g.xd, g.xppd, g.s12) == \
        (3, "1", 1, 6.0, 4.0, 1.8, 0.25, 0.4)
    assert d.of_model("TGOV1")[0].r == 0.05 and d.of_model("SEXS")[0].emax == 4.0
    assert d.of_model("IEEEG1")[0].k == 20.0 and isinstance(d.of_model("IEEEG1")[0].jbus, int)
    assert d.of_model("GENSAL")[0].line == 9
    raw = read_raw(_write(tmp_path, "small.raw", RAW33))
    by_gen = d.check_against(raw)
    assert [r.model for r in by_gen["G3_2"]] == ["GENCLS", "SEXS", "IEEET1", "IEEEG1"]


def test_dyr_unsupported_models_listed_in_one_error(tmp_path):
    text = DYR + "  1 'ESST4B' 1 1 2 3 /\n  3 'PSS2A' 2 1 2 /\n  1 'EXST1' 1 1 2 /\n"
    p = _write(tmp_path, "t.dyr", text)
    with pytest.raises(ValueError) as exc:
        read_dyr(p)
    msg = str(exc.value)
    for w in ["ESST4B, EXST1, PSS2A", "3 record(s)", "ESST4B (t.dyr, line 10, bus 1, id '1')",
              "PSS2A (t.dyr, line 11, bus 3, id '2')", "EXST1 (t.dyr, line 12, bus 1, id '1')",
              "unsupported='ignore'"]:
        assert w in msg, msg
    d = read_dyr(p, unsupported="ignore")
    assert len(d) == 8 and [u.model for u in d.ignored] == ["ESST4B", "PSS2A", "EXST1"]


@pytest.mark.parametrize("old, new, words", [
    ("0.06  4.0  0.0", "0.06  4.O  0.0", ["t.dyr", "line 1", "'h'", "'4.O'", "GENROU"]),
    ("6.0 6.0 0.0 / comment", "6.0 6.0 / comment", ["line 4", "'dt'", "7 parameters"]),
    ("5.0 0.0 /", "5.0 0.0 1.0 /", ["line 5", "'parameters'", "'1.0'"]),
    ("0.1 0.3 /\n", "0.1 0.3\n", ["line 9", "'/'", "end of file"]),
])
def test_dyr_malformed(tmp_path, old, new, words):
    text = DYR.replace(old, new, 1)
    assert text != DYR
    with pytest.raises(ValueError) as exc:
        read_dyr(_write(tmp_path, "t.dyr", text))
    for w in words:
        assert w in str(exc.value), str(exc.value)


def test_dyr_record_for_a_missing_machine(tmp_path):
    d = read_dyr(_write(tmp_path, "t.dyr", DYR + "  2 'GENCLS' 1 3.0 0.0 /\n"))
    raw = read_raw(_write(tmp_path, "small.raw", RAW33))
    with pytest.raises(ValueError, match=r"t.dyr: 1 record\(s\).*GENCLS \(line 10, bus 2"):
        d.check_against(raw)


def test_dyr_option_checked():
    with pytest.raises(ValueError, match="'unsupported' = 'skip'"):
        read_dyr("x.dyr", unsupported="skip")


# --------------------------------------------------------------------------- NPCC (local)
@pytest.mark.skipif(NPCC_DIR is None or not (NPCC_DIR / "npcc.raw").is_file(),
                    reason="no local NPCC 140-bus files (set ETADESIGN_NPCC_DIR)")
def test_npcc140_reads_and_matches_stored_solution():
    """The file stores |V| to 1e-5 pu and angles to 1e-4 deg, and its own solution leaves a
    mismatch of up to 4e-3 pu (0.4 Mvar): agreement within 2e-5 pu and 2e-3 deg."""
    cf = read_raw(NPCC_DIR / "npcc.raw")
    c = cf.case
    assert cf.format == "psse-raw-32"
    assert (len(c.buses), len(c.branches), len(c.generators), len(c.loads)) == (140, 233, 48, 92)
    res = solve_power_flow(cf.flat_start())
    for n in cf.stored_vm:
        assert res.vm_by_bus[n] == pytest.approx(cf.stored_vm[n], abs=2e-5)
        assert res.va_deg_by_bus[n] == pytest.approx(cf.stored_va_deg[n], abs=2e-3)
    d = read_dyr(NPCC_DIR / "npcc_full.dyr")
    assert {m: len(d.of_model(m)) for m in ("GENCLS", "GENROU", "IEEEX1", "TGOV1")} == \
        {"GENCLS": 21, "GENROU": 27, "IEEEX1": 24, "TGOV1": 29}
    assert len(d.check_against(cf)) == 48


def test_raw_renewable_control_mode_is_noted(tmp_path):
    old = " 3,'2 ', 10.000, 2.0, 20.0, -20.0,1.01000, 0, 100.0, 0, 0.2, 0, 0, 1,1,100, 60, 0,1,1"
    assert old in RAW33
    text = RAW33.replace(old, old + ",0,1,0,1,0,1,2,0.9")
    cf = read_raw(_write(tmp_path, "wmod.raw", text))
    assert any("'2' at bus 3" in n and "WMOD = 2" in n for n in cf.notes), cf.notes
    assert cf.case.generator("G3_2").q_max == pytest.approx(20 / 50)
