r"""Tests of :mod:`etadesign.studies.system_modes`: the band modes of a whole system.

Analytic case: two classical machines (GENCLS) joined by a lossless line, no load.  With
:math:`E_i\angle\delta_i` behind :math:`x'_i` and the series reactance
:math:`X = x'_1 + x + x'_2`, :math:`P_{e1} = -P_{e2} = E_1E_2\sin\delta_{12}/X`.  The blocks'
swing equation :math:`2H_i\dot\omega_i = T_{M,i} - T_{E,i} - D_i(\omega_i - 1)`,
:math:`\dot\delta_i = \omega_s(\omega_i - 1)` linearised, with
:math:`K = E_1E_2\cos\delta_{12}/X` and a common ratio :math:`D_1/H_1 = D_2/H_2 = D/H`:

.. math::

    \Delta\ddot\delta_{12} = -\omega_s K\Big(\frac{1}{2H_1} + \frac{1}{2H_2}\Big)
    \Delta\delta_{12} - \frac{D}{2H}\Delta\dot\delta_{12}
    \;\Rightarrow\;
    \lambda = -\frac{D}{4H} \pm j\sqrt{\frac{K\omega_s}{2H_{eq}} - \Big(\frac{D}{4H}\Big)^2},
    \quad \frac{1}{H_{eq}} = \frac{1}{H_1} + \frac{1}{H_2},

which for :math:`H_2 \to \infty` (machine 2 an infinite bus) is the single-machine
infinite-bus mode :math:`-D/4H \pm j\sqrt{K_s\omega_o/2H - (D/4H)^2}` with :math:`K_s = K`.  The
other two eigenvalues are the common rotation (0, structural) and the centre-of-inertia speed
:math:`-D/2H`.
"""

from __future__ import annotations

import cmath
import importlib.util
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from etadesign.studies.system_modes import (
    CLASSIFICATION_RULE,
    band_modes,
    case_areas,
    classify_mode,
    system_modes,
)

# ---- the two-machine case
P1, X_LINE, XD1, XD2 = 0.8, 0.2, 0.3, 0.1
H1, D1, H2, D2 = 4.0, 2.0, 40.0, 20.0
OMEGA_S = 2 * math.pi * 60.0

_CASE = """function mpc = two_machines
mpc.version = '2';
mpc.baseMVA = 100;
mpc.bus = [
\t1\t2\t0\t0\t0\t0\t{a1}\t1.0\t9.2\t230\t1\t1.1\t0.9;
\t2\t3\t0\t0\t0\t0\t{a2}\t1.0\t0\t230\t1\t1.1\t0.9;
];
mpc.gen = [
\t1\t{p}\t0\t300\t-300\t1.0\t100\t1\t250\t0;
\t2\t-{p}\t0\t300\t-300\t1.0\t100\t1\t250\t-250;
];
mpc.branch = [
\t1\t2\t0\t{x}\t0\t250\t250\t250\t0\t0\t1\t-360\t360;
];
"""
_DYR = f"""  1 'GENCLS' 1 {H1} {D1} /
  2 'GENCLS' 1 {H2} {D2} /
"""


def _two_machine_files(tmp: Path, areas: tuple[int, int] = (1, 1)) -> tuple[Path, Path]:
    m = tmp / "two_machines.m"
    m.write_text(_CASE.format(p=100 * P1, x=X_LINE, a1=areas[0], a2=areas[1]))
    d = tmp / "two_machines.dyr"
    d.write_text(_DYR)
    return m, d


def _closed_form() -> complex:
    """The swing mode of the module docstring, from a hand-solved power flow."""
    th1 = math.asin(P1 * X_LINE)                 # |V1| = |V2| = 1, lossless line
    v1, v2 = cmath.rect(1.0, th1), 1.0 + 0j
    i1 = (v1 - v2) / (1j * X_LINE)               # injected by machine 1, absorbed by 2
    e1, e2 = v1 + 1j * XD1 * i1, v2 - 1j * XD2 * i1
    d12 = cmath.phase(e1) - cmath.phase(e2)
    X = XD1 + X_LINE + XD2
    assert abs(e1) * abs(e2) * math.sin(d12) / X == pytest.approx(P1, rel=1e-12)
    K = abs(e1) * abs(e2) * math.cos(d12) / X
    h_eq = H1 * H2 / (H1 + H2)
    a = D1 / (4 * H1)
    return complex(-a, math.sqrt(K * OMEGA_S / (2 * h_eq) - a * a))


_XDP = {"gencls_x_d_prime": {"G1": XD1, "G2": XD2}}


@pytest.fixture(scope="module")
def two_machine(tmp_path_factory):
    m, d = _two_machine_files(tmp_path_factory.mktemp("two"))
    return m, d, system_modes(str(m), dyr=str(d), plant_options=_XDP)


def test_two_machine_mode_matches_closed_form(two_machine):
    _, _, res = two_machine
    s = res.system("original")
    assert s.method == "dense" and s.control == "none"
    assert len(s.modes) == 1
    lam = s.modes[0].eigenvalue
    ref = _closed_form()
    assert abs(lam - ref) <= 1e-8 * abs(ref)
    assert s.modes[0].damping_ratio == pytest.approx(-ref.real / abs(ref), rel=1e-8)
    # the common rotation is the one structural zero mode; of the others (the swing pair and
    # the centre-of-inertia speed -D/2H) the swing pair is the rightmost
    assert s.n_structural_zero == 1
    assert s.rightmost == pytest.approx(lam, rel=1e-12)
    assert s.equilibrium_residual < 1e-9


def test_two_machine_participation_and_type(two_machine):
    _, _, res = two_machine
    m = res.system("original").modes[0]
    assert sum(m.participation.values()) == pytest.approx(1.0, abs=1e-12)
    assert set(m.participation) == {"G1", "G2"}
    # relative motion: speeds in antiphase, amplitudes in the ratio H1/H2
    mag, ph = m.speed_shape["G2"]
    assert mag == pytest.approx(H1 / H2, rel=1e-8)
    assert abs(abs(ph) - 180.0) < 1e-6
    assert m.rotor_participation == pytest.approx(1.0, abs=1e-12)   # all states are rotor
    assert m.kind == "local"          # a machine against an (almost) infinite bus
    assert res.rule == CLASSIFICATION_RULE
    d = res.to_dict()
    json.dumps(d)
    assert d["systems"][0]["modes"][0]["kind"] == "local"


def test_sparse_path_finds_the_dense_modes(two_machine):
    m, d, dense = two_machine
    sp = system_modes(str(m), dyr=str(d), plant_options=_XDP, method="sparse")
    a, b = dense.system("original").modes, sp.system("original").modes
    assert sp.system("original").method == "sparse" and len(a) == len(b) == 1
    assert abs(a[0].eigenvalue - b[0].eigenvalue) <= 1e-10 * abs(a[0].eigenvalue)
    for k, v in a[0].participation.items():
        assert b[0].participation[k] == pytest.approx(v, abs=1e-10)


def test_case_areas_matpower_and_raw(tmp_path):
    m, _ = _two_machine_files(tmp_path, areas=(3, 7))
    assert case_areas(m) == {1: 3, 2: 7}
    raw = tmp_path / "a.raw"
    raw.write_text("0, 100.00, 33, 0, 1, 60.00 /\nt1\nt2\n"
                   "1,'B1', 230.0,3, 4, 1, 1,1.0,0.0\n"
                   "2,'B 2', 230.0,1, 5, 1, 1,1.0,0.0\n0 / END OF BUS DATA\n")
    assert case_areas(raw) == {1: 4, 2: 5}
    assert case_areas(None) == {}


# ---- the classification rule on made-up speed shapes
def test_rule_two_areas_in_antiphase_is_inter_area():
    shape = {"A1": 1.0, "A2": 0.9 + 0.1j, "B1": -0.8, "B2": -0.7 - 0.05j}
    areas = {"A1": 1, "A2": 1, "B1": 2, "B2": 2}
    kind, (ga, gb), (aa, ab) = classify_mode(shape, areas)
    assert kind == "inter-area"
    assert ga == ("A1", "A2") and gb == ("B1", "B2") and aa == (1,) and ab == (2,)


def test_rule_still_area_centre_is_local():
    # machines of areas 1 and 2 swing against each other, but area 1's centre of inertia is
    # held by a large machine that hardly moves: local
    shape = {"A1": 1.0, "BIG": -0.01, "B1": -0.9}
    areas = {"A1": 1, "BIG": 1, "B1": 2}
    assert classify_mode(shape, areas, inertia={"A1": 30, "BIG": 500, "B1": 30})[0] == "local"
    # with equal inertias the same shape is inter-area
    assert classify_mode(shape, areas)[0] == "inter-area"


def test_rule_one_area_group_against_group():
    shape = {"G1": 1.0, "G2": 0.8, "G3": -0.9, "G4": -0.5}
    assert classify_mode(shape)[0] == "inter-area"
    assert classify_mode({"G1": 1.0, "G2": -0.8, "G3": -0.9})[0] == "local"   # one vs two
    assert classify_mode({"G1": 1.0, "G2": 0.5, "G3": -0.1})[0] == "local"   # G3 below 0.2
    assert classify_mode({"G1": 1.0, "G2": 0.7j + 0.1})[0] == "local"         # in phase


def test_rule_refuses_bad_threshold():
    with pytest.raises(ValueError, match="threshold"):
        classify_mode({"G1": 1.0}, threshold=0.0)
    with pytest.raises(ValueError, match="speed_shape"):
        classify_mode({})


def test_band_modes_participation_sums_to_one():
    # two coupled oscillators of the label form the study reads
    labels = ["plant_G1_delta", "plant_G1_omega", "plant_G2_delta", "plant_G2_omega", "ctl"]
    A = np.array([[0, 377, 0, 0, 0], [-0.2, -0.25, 0.2, 0, 0.1], [0, 0, 0, 377, 0],
                  [0.1, 0, -0.1, -0.125, 0], [0, 0.5, 0, 0, -3.0]])
    modes, method, _, n0, _ = band_modes(A, labels, ["G1", "G2"])
    assert method == "dense" and modes
    for m in modes:
        assert sum(m.participation.values()) == pytest.approx(1.0, abs=1e-12)
        assert set(m.participation) <= {"G1", "G2", "IBR"}
    assert n0 == 1


@pytest.mark.parametrize("kw, match", [
    ({"band": (3.0, 0.1)}, "band"), ({"band": (0.0, 3.0)}, "band"),
    ({"method": "arnoldi"}, "method"), ({"zeta_max": 1.0}, "zeta_max"),
    ({"shape_threshold": 0}, "shape_threshold"), ({"n_shifts": 0}, "n_shifts"),
    ({"controls": ("eta", "droop")}, "controls"), ({"ibr": "G99"}, "ibr"),
    ({"ibr": "G30", "controls": ("regfm_a1",)}, "regfm_a1"),
    ({"original": False}, "nothing to analyse")])
def test_refusals_before_any_model(kw, match):
    t = time.perf_counter()
    with pytest.raises((ValueError, TypeError), match=match):
        system_modes("ieee39", **kw)
    assert time.perf_counter() - t < 5.0


# ---- command line
def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "etadesign.cli", "modes", *args],
                          capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("args, match", [
    (["--case", "nosuch.m"], "no such file"),
    (["--case", "ieee39", "--band", "3,1"], "--band"),
    (["--case", "ieee39", "--control", "eta,droop"], "--control"),
    (["--case", "ieee39", "--ibr", "G99"], "--ibr"),
    (["--case", "ieee39", "--ibr", "G30", "--control", "regfm_a1"], "regfm_a1"),
    (["--case", "ieee39", "--json", "/nonexistent/dir/x.json"], "--json")])
def test_cli_one_line_errors(args, match, capsys):
    from etadesign.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["modes", *args])
    err = capsys.readouterr().err
    assert exc.value.code == 2, err
    assert match in err and len(err.strip().splitlines()) == 1
    assert err.startswith("etadesign modes: error: ")


@pytest.mark.slow
def test_cli_two_machines(tmp_path, two_machine):
    m, d, res = two_machine
    out = tmp_path / "modes.json"
    r = _cli("--case", str(m), "--dyr", str(d), "--gencls-x-d-prime", f"G1={XD1},G2={XD2}",
             "--json", str(out))
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    lam = data["systems"][0]["modes"][0]
    ref = res.system("original").modes[0].eigenvalue
    assert complex(lam["eigenvalue_real"], lam["eigenvalue_imag"]) == pytest.approx(ref,
                                                                                    rel=1e-12)
    assert "original" in r.stdout and "local" in r.stdout


# ---- the IEEE 39-bus system (slow: three compiled models)
def _central(fused, x0, u0, eps=1e-6):
    n = x0.size
    J = np.empty((n, n))
    for j in range(n):
        h = eps * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        J[:, j] = (fused.rhs(xp, u0) - fused.rhs(xm, u0)) / (2 * h)
    return J


@pytest.fixture(scope="module")
def ieee39():
    return system_modes("ieee39", ibr="G30", controls=("standard", "eta"))


@pytest.mark.slow
def test_ieee39_all_machine_modes(ieee39):
    s = ieee39.system("original")
    assert s.n_states == 59 and len(s.modes) == 9          # ten machines: nine swing modes
    inter = [m for m in s.modes if m.kind == "inter-area"]
    assert len(inter) == 1
    dom = s.dominant_inter_area
    assert dom is inter[0]
    assert dom.frequency_hz == pytest.approx(0.614, abs=1e-3)    # G39 against the rest
    assert dom.groups[1] == ("G39",) and dom.top(1)[0][0] == "G39"
    for m in s.modes:
        assert sum(m.participation.values()) == pytest.approx(1.0, abs=1e-12)
    assert ieee39.machine_areas["G39"] == 1 and ieee39.machine_areas["G37"] == 2
    assert "G30" not in ieee39.machine_areas              # the IBR's unit is no machine


@pytest.mark.slow
def test_ieee39_against_finite_differences_and_sparse(ieee39):
    from etadesign.cases import load_case
    from etadesign.ibr import IBRConfig, build_closed_loop
    from etadesign.plants import imported_plant

    lc = load_case("ieee39")
    plant = imported_plant(lc.case_file, lc.dynamic)
    cl = build_closed_loop(plant, IBRConfig(control="none"), engine="fast")
    fused = cl.fused()
    fused.refresh_parameters(reseed=True)
    labels = list(fused.state_labels)
    keep = [i for i, lab in enumerate(labels) if not lab.startswith("meters_")]
    J = _central(fused, cl.x0, cl.u0)[np.ix_(keep, keep)]
    modes, *_ = band_modes(J, [labels[i] for i in keep], list(plant.machines))
    exact = ieee39.system("original").modes
    assert len(modes) == len(exact)
    for a, b in zip(sorted(exact, key=lambda m: m.frequency_hz),
                    sorted(modes, key=lambda m: m.frequency_hz), strict=True):
        assert abs(a.eigenvalue - b.eigenvalue) <= 1e-7 * abs(a.eigenvalue)   # 1.9e-9
    sparse = system_modes("ieee39", method="sparse")
    sm = sparse.system("original").modes
    assert sparse.system("original").method == "sparse" and len(sm) == len(exact)
    for a, b in zip(sorted(exact, key=lambda m: m.frequency_hz),
                    sorted(sm, key=lambda m: m.frequency_hz), strict=True):
        assert abs(a.eigenvalue - b.eigenvalue) <= 1e-8 * abs(a.eigenvalue)
        assert a.kind == b.kind


@pytest.mark.slow
def test_ieee39_controls(ieee39):
    assert [s.label for s in ieee39.systems] == ["original", "standard", "eta"]
    for s in ieee39.systems[1:]:
        assert s.ibr == "G30" and s.equilibrium_residual < 1e-8
        assert "G30" not in {g for m in s.modes for g in m.speed_shape}
        for m in s.modes:
            assert sum(m.participation.values()) == pytest.approx(1.0, abs=1e-12)


def test_report_section_renders_each_system(two_machine):
    from etadesign.report.system_modes import system_modes_markdown, system_modes_section

    _, _, res = two_machine
    data, lines, figs = system_modes_section(res)
    assert figs == [] and data == res.to_dict()
    f = res.system("original").modes[0].frequency_hz
    text = "\n".join(lines)
    assert f"{f:.4f}" in text and "all-machine system" in text and "local" in text
    tables = [ln for ln in lines if ln.startswith("|")]
    # every row of each table has its header's number of cells
    assert {ln.count(" | ") for ln in tables if not ln.startswith("|---")} == {3, 4}
    with pytest.raises(ValueError, match="n_top"):
        system_modes_markdown(res, n_top=0)


# ---- ANDES 2.0.0's eigenvalue analysis of the same files (tests/data/andes/ieee39_eig.json)
ANDES_DATA = Path(__file__).resolve().parents[1] / "data" / "andes"


def _ieee39_files(tmp: Path):
    spec = importlib.util.spec_from_file_location("make_ieee39_eig",
                                                  ANDES_DATA / "make_ieee39_eig.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.ieee39_files(tmp)


def _nearest(modes, lam):
    return min(modes, key=lambda m: abs(m.eigenvalue - lam))


@pytest.mark.slow
def test_ieee39_against_andes(tmp_path):
    ref = json.loads((ANDES_DATA / "ieee39_eig.json").read_text())
    assert ref["andes_version"] == "2.0.0"
    raw, shipped, variant = _ieee39_files(tmp_path)
    # G30 a regular GENROU on both sides: every band mode, same count, within 5e-7 relative
    tk = system_modes(str(raw), dyr=str(variant)).system("original").modes
    ref_modes = ref["g30_genrou"]["modes"]
    assert len(tk) == len(ref_modes) == 9
    for m in ref_modes:
        lam = complex(m["re"], m["im"])
        assert abs(_nearest(tk, lam).eigenvalue - lam) <= 5e-7 * abs(lam)
    # the shipped record has T'q0 = 0 for G30, modelled here as GENSAL: the modes G30 takes
    # (almost) no part in agree within 5e-3, the two where it takes part do not
    tk = system_modes(str(raw), dyr=str(shipped)).system("original").modes
    far = 0
    for m in ref["shipped_dyr"]["modes"]:
        lam = complex(m["re"], m["im"])
        rel = abs(_nearest(tk, lam).eigenvalue - lam) / abs(lam)
        if m["participation"].get("G30", 0.0) < 0.05:
            assert rel <= 5e-3
        else:
            far += rel > 1e-2
    assert far == 2
